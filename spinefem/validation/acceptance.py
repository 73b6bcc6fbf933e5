"""The acceptance table: the experimental targets of the model and their tolerances.

One definition, read by the validation report (``spinefem report``: :func:`acceptance_rows`)
and by the calibration's report (``spinefem calibrate``: :func:`calibration_checks`).

The table has two groups of rows. **Targets** (:data:`TARGET`) are what the model is
calibrated on and must meet; **predictions** (:data:`PREDICTION`) compare it with published data
the calibration did not use, which check it without having tuned it:

=================================================  ==========================  =================
target                                             data                        tolerance
=================================================  ==========================  =================
L4-L5 step-wise ROM, 9 conditions x 4 directions,  Heuer et al. 2007           >= 90 % of the
2.5-10 N*m, from each stage's own neutral                                      points within
                                                                               max(0.5 deg, 25 %)
intact L4-L5 ROM at 1-10 N*m                       Heuer et al. 2007           specimens' range
removing a structure never lowers the ROM          (model only)                every pair
nucleus pressure under flexion, 5-10 N*m           Heuer et al. 2007b          30 % or 0.05 MPa
nucleus pressure under 2000 N                      Adams et al. 1996           mean +- 1 SD
unloaded (swollen) nucleus pressure                Wilke et al. 1999 (0.10)    0.05-0.2 MPa
intact L5-S1 ROM at 10 N*m, 100 N preload          Panjabi et al. 1994         mean +- 1 SD
intact L5-S1 ROM at 0.5-4 N*m                      Guan et al. 2007            mean +- 1 SD
ligament curves at Pintar's corridor points        Pintar et al. 1992          mean +- 2 SD
ligament forces on the ROM ramps                   Pintar 1992 failure forces  below failure
=================================================  ==========================  =================

The step-wise lines are those of :mod:`spinefem.validation.stepwise`, the ligament lines those
of :mod:`spinefem.validation.ligaments`. Predictions: the intact L4-L5 ROM at 10 N*m of
Yamamoto et al. 1989 (within 20 %) and the disc alone of Han et al. 2010 at 2.5-10 N*m (within
30 %). Experimental ROM points of the user (``report --experiments``) are compared from
:data:`USER_MIN_MOMENT_NM` on, at the tolerance of their stage's prediction
(:func:`rom_target`): the disc alone 30 %, every other stage 20 %.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from spinefem.names import LEVELS

if TYPE_CHECKING:
    from spinefem.validation.results import Result

__all__ = ["L5S1_SDS", "LEVEL", "PREDICTION", "ROM_DISC", "ROM_INTACT", "ROM_TARGETS", "TARGET",
           "UNLOADED_PRESSURE_MPA", "USER", "USER_MIN_MOMENT_NM", "AcceptanceRow", "RomTarget",
           "acceptance_rows", "calibration_checks", "rom_target", "tally", "tolerance_summary"]

#: The level of the L4-L5 targets (and the level the step-wise calibration fits).
LEVEL = LEVELS[0]
#: The row groups: what the model is calibrated on, published data it was not tuned to, and the
#: user's data (``report --experiments``).
TARGET, PREDICTION, USER = "target", "prediction", "user"
#: The L5-S1 targets: the model within this many SDs of the mean.
L5S1_SDS = 1.0


@dataclass(frozen=True)
class RomTarget:
    """Range-of-motion comparison of one stage: the moments compared and a relative tolerance."""

    stage: str
    label: str
    moments_Nm: tuple[float, ...]
    tolerance: float

    def at(self, moment_Nm: float) -> bool:
        """Whether a data point at ``moment_Nm`` is one of the compared moments (to 1e-9 N*m)."""
        return any(abs(moment_Nm - m) < 1e-9 for m in self.moments_Nm)

    def met(self, model: float, experiment: float) -> bool:
        """|model - experiment| <= tolerance |experiment|."""
        return abs(model - experiment) <= self.tolerance * abs(experiment)

    @property
    def text(self) -> str:
        """The tolerance as the tables print it, e.g. ``+-20 %``."""
        return f"+-{100 * self.tolerance:.0f} %"


ROM_INTACT = RomTarget("intact", "ROM intact L4-L5", (10.0,), 0.20)
ROM_DISC = RomTarget("disc", "ROM disc alone L4-L5", (2.5, 5.0, 7.5, 10.0), 0.30)
#: The predictions of the shipped ROM data (not used by the calibration).
ROM_TARGETS = (ROM_INTACT, ROM_DISC)
#: Range (MPa) of the unloaded nucleus pressure after swelling (Wilke et al. 1999: 0.10 MPa).
UNLOADED_PRESSURE_MPA = (0.05, 0.20)
#: User data below this moment is not compared (neutral-zone points: relative errors there say
#: little, and the disc-alone comparison starts at 2.5 N*m as well).
USER_MIN_MOMENT_NM = 2.5


def rom_target(stage: str) -> RomTarget:
    """The ROM comparison whose tolerance applies to data of ``stage`` (disc alone, else intact)."""
    return ROM_DISC if stage == "disc" else ROM_INTACT


def tolerance_summary() -> str:
    """The tolerances in one line, as the validation report's first paragraph states them."""
    from spinefem.validation.stepwise import (
        IDP_ABS_MPA,
        IDP_REL,
        ROM_ABS_DEG,
        ROM_FRACTION,
        ROM_REL,
    )

    lo, hi = UNLOADED_PRESSURE_MPA
    return (f"step-wise ROM >= {100 * ROM_FRACTION:.0f} % of the points within "
            f"max({ROM_ABS_DEG:g} deg, {100 * ROM_REL:.0f} %), pressure under flexion within "
            f"{100 * IDP_REL:.0f} % or {IDP_ABS_MPA:g} MPa, under 2000 N within mean +- SD, "
            f"unloaded {lo:g}-{hi:g} MPa, L5-S1 ROM within {L5S1_SDS:g} SD, ligaments inside "
            f"mean +- 2 SD and below failure; predictions: ROM intact {ROM_INTACT.text}, disc "
            f"alone {ROM_DISC.text}")


# ------------------------------------------------------------------------------------------------
# the validation report's table of model against experiment


@dataclass
class AcceptanceRow:
    """One line of the model-against-experiment table.

    ``model_text``/``experiment_text`` replace the numbers in the table where a row counts
    points (the step-wise lines: ``127/144 within``) rather than compares two values.
    """

    quantity: str
    case: str
    model: float | None
    experiment: float | None
    tolerance: str
    passed: bool | None
    source: str
    unit: str = "deg"
    origin: str = ""
    group: str = TARGET
    model_text: str = ""
    experiment_text: str = ""

    def cells(self) -> list[str]:
        """The row as markdown cells."""
        have = self.model is not None and math.isfinite(self.model)
        model = self.model_text or (f"{self.model:.3g}" if have else "not run")
        experiment = self.experiment_text or ("-" if self.experiment is None
                                              else f"{self.experiment:.3g}")
        diff = ""
        if (have and self.experiment and self.model is not None
                and not (self.model_text or self.experiment_text)):
            diff = f"{100 * (self.model - self.experiment) / self.experiment:+.0f} %"
        verdict = {True: "pass", False: "**fail**", None: "-"}[self.passed]
        return [self.quantity, self.case, model, experiment, diff, self.tolerance, verdict,
                self.source, self.origin]


def tally(rows: Sequence[AcceptanceRow]) -> tuple[int, int, int]:
    """(passed, failed, not run) of ``rows``."""
    return (sum(r.passed is True for r in rows), sum(r.passed is False for r in rows),
            sum(r.passed is None for r in rows))


def _stepwise_rows(results: Sequence[Result]) -> list[AcceptanceRow]:
    """The four step-wise lines, from the first step-wise result with its rom.csv."""
    from spinefem.io.reference import HEUER_IDP, HEUER_ROM, source_of
    from spinefem.validation.results import read_rom_csv
    from spinefem.validation.stepwise import LINES, evaluate_stepwise

    found = next((r for r in results if r.kind == "stepwise" and (r.path / "rom.csv").exists()),
                 None)
    verdict = None if found is None else evaluate_stepwise(read_rom_csv(found.path / "rom.csv"))
    rows = []
    for name, (what, target) in LINES.items():
        source = source_of(HEUER_IDP if name == "idp" else HEUER_ROM)
        if name == "order":
            source = "model only (removing a structure)"
        line = None if verdict is None else verdict.line(name)
        rows.append(AcceptanceRow(
            f"step-wise {name}", what, None if line is None else line.fraction, None,
            target, None if line is None else line.passed, source,
            "MPa" if name == "idp" else "deg", "" if found is None else found.name,
            model_text="not run" if line is None else line.text, experiment_text="-"))
    return rows


def _l5s1_rows(results: Sequence[Result]) -> list[AcceptanceRow]:
    """Panjabi 1994 (10 N*m, their 100 N preload) point by point; Guan 2007 per direction."""
    from spinefem.io.reference import l5s1_rom, source_of
    from spinefem.validation.results import curves_of, model_rotation

    level = LEVELS[1]
    tol = f"mean +- {L5S1_SDS:g} SD"
    rows = []
    guan: dict[str, list[Any]] = {}
    for p in l5s1_rom():
        if p.preload_N == 0.0:
            guan.setdefault(p.direction, []).append(p)
            continue
        model, origin = model_rotation(curves_of(results, "intact", level, p.preload_N),
                                       p.direction, p.moment_Nm)
        ok = None if model is None else abs(model - p.rotation_deg) <= L5S1_SDS * p.sd_deg
        rows.append(AcceptanceRow(
            f"ROM intact {level}, {p.preload_N:g} N preload",
            f"{p.direction} at {p.moment_Nm:g} N m", model, p.rotation_deg,
            f"{tol} ({p.rotation_deg - L5S1_SDS * p.sd_deg:.2f}-"
            f"{p.rotation_deg + L5S1_SDS * p.sd_deg:.2f} deg)", ok, source_of(p.study), "deg",
            origin))
    curves = curves_of(results, "intact", level, 0.0)
    for direction, points in guan.items():
        worst, origin, within, run = 0.0, "", 0, 0
        for p in points:
            model, name = model_rotation(curves, direction, p.moment_Nm)
            if model is None:
                continue
            z = (model - p.rotation_deg) / p.sd_deg
            run += 1
            within += abs(z) <= L5S1_SDS
            worst = z if abs(z) > abs(worst) else worst
            origin = name
        moments = f"{points[0].moment_Nm:g}-{points[-1].moment_Nm:g} N m"
        text = "not run" if not run else (f"{within}/{len(points)} within, farthest "
                                           f"{worst:+.1f} SD")
        ok = None if run < len(points) else within == run
        rows.append(AcceptanceRow(
            f"ROM intact {level}, no preload", f"{direction} at {moments} ({len(points)} "
            "points)", None, None, tol, ok, source_of(points[0].study), "deg", origin,
            model_text=text, experiment_text="mean +- SD per point"))
    return rows


def _ligament_rows(results: Sequence[Result]) -> list[AcceptanceRow]:
    """Pintar's corridors and the failure forces, from a ``spinefem ligaments`` result."""
    found = next((r for r in results if r.kind == "ligaments"), None)
    source = "Pintar et al. 1992, J Biomech 25:1351 (ITL: Chazal et al. 1985)"
    s = {} if found is None else found.summary
    origin = "" if found is None else found.name
    corridor = s.get("corridor") or []
    inside = sum(bool(c.get("inside")) for c in corridor)
    rows = [AcceptanceRow(
        "ligament curves in Pintar's corridors", "every ligament and level at the corridor "
        "points", None, None, "mean +- 2 SD",
        None if not corridor else inside == len(corridor), source, "N", origin,
        model_text=f"{inside}/{len(corridor)} inside" if corridor else "not run",
        experiment_text="mean +- 2 SD")]
    failure = s.get("failure") or []
    text, ok = "not run", None
    if failure:
        top = max(failure, key=lambda f: f["peak_N"] / f["failure_N"])
        below = sum(bool(f.get("below")) for f in failure)
        ok = below == len(failure)
        text = (f"{below}/{len(failure)} below; largest {top['level']} {top['ligament']} "
                f"{top['peak_N']:.0f} of {top['failure_N']:.0f} N ({top['case']})")
    cases = ", ".join(Path(p).name for p in s.get("from_rom") or []) or "no ROM run given"
    rows.append(AcceptanceRow(
        "ligament forces below failure", f"operating points of the ROM runs ({cases})", None,
        None, "below the failure force", ok, source, "N", origin, model_text=text,
        experiment_text="failure force"))
    return rows


def _pressure_rows(results: Sequence[Result]) -> list[AcceptanceRow]:
    from spinefem.io.experiments import pressure_targets
    from spinefem.validation.results import unloaded_pressure

    rows = []
    targets = pressure_targets()
    adams = targets["compression_2000N_nucleus_pressure"]
    comp = [r for r in results if r.kind == "compression"
            and abs(float(r.summary.get("force_N", 2000.0)) - 2000.0) < 1e-6]
    model = None
    origin = ""
    if comp:
        model = comp[0].summary["idp_MPa"].get(adams.level)
        origin = comp[0].name
    sd = adams.sd_MPa or 0.0
    rows.append(AcceptanceRow(
        "nucleus pressure under 2000 N", f"{adams.level}, {adams.load}", model, adams.value_MPa,
        f"mean +- SD ({adams.value_MPa - sd:.2f}-{adams.value_MPa + sd:.2f} MPa)",
        None if model is None else abs(model - adams.value_MPa) <= sd,
        "Adams et al. 1996, JBJS-Br 78:965", "MPa", origin))
    wilke = targets["unloaded_lying_prone"]
    lo, hi = UNLOADED_PRESSURE_MPA
    model, origin = unloaded_pressure(results, wilke.level)
    rows.append(AcceptanceRow(
        "unloaded nucleus pressure (after swelling)", f"{wilke.level}, {wilke.load}", model,
        wilke.value_MPa, f"{lo:g}-{hi:g} MPa", None if model is None else lo <= model <= hi,
        "Wilke et al. 1999, Spine 24:755", "MPa", origin))
    return rows


def _prediction_rows(results: Sequence[Result]) -> list[AcceptanceRow]:
    """The shipped ROM data the calibration did not use: Yamamoto 1989, Han 2010."""
    from spinefem.io.experiments import shipped_rom
    from spinefem.validation.results import curves_of, model_rotation

    rows = []
    for target in ROM_TARGETS:
        curves = curves_of(results, target.stage)
        for p in shipped_rom(target.stage):
            if p.level != LEVEL or not target.at(p.moment_Nm):
                continue
            model, origin = model_rotation(curves, p.direction, p.moment_Nm)
            ok = None if model is None else target.met(model, p.rotation_deg)
            rows.append(AcceptanceRow(target.label, f"{p.direction} at {p.moment_Nm:g} N m",
                                      model, p.rotation_deg, target.text, ok, p.source, "deg",
                                      origin, group=PREDICTION))
    return rows


def _user_rom_rows(results: Sequence[Result], experiments: Sequence[Any]) -> list[AcceptanceRow]:
    from spinefem.validation.results import curves_of, model_rotation

    rows = []
    for p in experiments:
        if p.moment_Nm < USER_MIN_MOMENT_NM - 1e-9:
            continue
        target = rom_target(p.stage)
        kind = "user data" if p.level == LEVEL else "prediction, not fitted"
        model, origin = model_rotation(curves_of(results, p.stage, p.level), p.direction,
                                       p.moment_Nm)
        ok = None if model is None else target.met(model, p.rotation_deg)
        rows.append(AcceptanceRow(f"ROM {p.stage} {p.level} ({kind})",
                                  f"{p.direction} at {p.moment_Nm:g} N m", model, p.rotation_deg,
                                  target.text, ok, p.source, "deg", origin, group=USER))
    return rows


def acceptance_rows(results: Sequence[Result],
                    experiments: Sequence[Any] = ()) -> list[AcceptanceRow]:
    """The table of model against experiment (the targets and predictions of the docstring).

    ``experiments``: the user's RomPoints (``report --experiments``), each compared at its moment
    (at least :data:`USER_MIN_MOMENT_NM`) with the curve of its stage and level (no preload), at
    the tolerance of :func:`rom_target`; rows of a level the calibration did not use are marked
    predictions.
    """
    return [*_stepwise_rows(results), *_pressure_rows(results), *_l5s1_rows(results),
            *_ligament_rows(results), *_prediction_rows(results),
            *_user_rom_rows(results, experiments)]


# ------------------------------------------------------------------------------------------------
# the calibration's checks of its best evaluations


def calibration_checks(rows_by_stage: dict[str, list[dict[str, Any]]]
                       ) -> list[tuple[str, str, str]]:
    """The targets checked on a calibration's residual tables: (check, model, verdict).

    ``rows_by_stage``: the residuals of the best evaluation of each stage
    (:func:`spinefem.calibration.objective.objective`). A ROM row or a pressure under a moment
    is met within its tolerance (the step-wise acceptance: max(0.5 deg, 25 %), max(0.05 MPa,
    30 %); a point with its own SD, as at L5-S1, within 1 SD); the pressure under 2000 N by
    the experiment's mean +- SD, the unloaded pressure by :data:`UNLOADED_PRESSURE_MPA`.
    """
    from spinefem.validation.stepwise import IDP_ABS_MPA, IDP_REL, ROM_ABS_DEG, ROM_REL

    out = []
    for stage, rows in rows_by_stage.items():
        for r in rows:
            if r["moment_Nm"] is not None:
                rom = r["kind"] == "rom"
                unit, tol = (("deg", f"max({ROM_ABS_DEG:g} deg, {100 * ROM_REL:.0f} %)")
                             if rom else
                             ("MPa", f"max({IDP_ABS_MPA:g} MPa, {100 * IDP_REL:.0f} %)"))
                if rom and r.get("sd_deg"):
                    tol = f"1 SD ({r['sd_deg']:.3g} deg)"
                ok = math.isfinite(r["model"]) and abs(r.get("residual", math.inf)) <= 1.0
                what = "ROM" if rom else "pressure"
                out.append((f"{stage} {what} {r['direction']} at {r['moment_Nm']:g} N*m within "
                            f"{tol} of {r['experiment']:.3g} {unit}",
                            f"{r['model']:.3g} {unit} ({100 * r['relative_error']:+.0f} %)",
                            "met" if ok else "NOT met"))
                continue
            lo, hi = ((r["experiment"] - r["sd"], r["experiment"] + r["sd"]) if r.get("sd")
                      else UNLOADED_PRESSURE_MPA)
            ok = lo <= r["model"] <= hi
            out.append((f"{stage} {r['direction']} in [{lo:.2f}, {hi:.2f}] MPa",
                        f"{r['model']:.3f} MPa", "met" if ok else "NOT met"))
    return out
