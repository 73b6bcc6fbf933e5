"""The acceptance table: the experimental targets of the model and their tolerances.

One definition, read by the validation report (``spinefem report``: :func:`acceptance_rows`)
and by the calibration's report (``spinefem calibrate``: :func:`calibration_checks`). All targets
are at level :data:`LEVEL` (L4-L5, the level with shipped data):

=========================================  ===============================  ====================
target                                     data                             tolerance
=========================================  ===============================  ====================
intact ROM at 10 N*m, each direction       Yamamoto et al. 1989             within 20 %
disc alone at 2.5, 5, 7.5 and 10 N*m       Han et al. 2010                  within 30 %
nucleus pressure under 2000 N              Adams et al. 1996                mean +- 1 SD
unloaded (swollen) nucleus pressure        Wilke et al. 1999 (0.10 MPa)     0.05-0.2 MPa
=========================================  ===============================  ====================

Experimental ROM points of the user (``report --experiments``) are compared from
:data:`USER_MIN_MOMENT_NM` on, at the tolerance of their stage's target (:func:`rom_target`):
the disc alone 30 %, every other stage 20 %.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from spinefem.names import LEVELS

if TYPE_CHECKING:
    from spinefem.validation.results import Result

__all__ = ["LEVEL", "ROM_DISC", "ROM_INTACT", "ROM_TARGETS", "UNLOADED_PRESSURE_MPA",
           "USER_MIN_MOMENT_NM", "AcceptanceRow", "RomTarget", "acceptance_rows",
           "calibration_checks", "rom_target", "tolerance_summary"]

#: The level of the targets (and the level the calibration fits).
LEVEL = LEVELS[0]


@dataclass(frozen=True)
class RomTarget:
    """Range-of-motion targets of one stage: the moments compared and a relative tolerance."""

    stage: str
    label: str
    moments_Nm: tuple[float, ...]
    tolerance: float

    def at(self, moment_Nm: float) -> bool:
        """Whether a data point at ``moment_Nm`` is one of the target moments (to 1e-9 N*m)."""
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
ROM_TARGETS = (ROM_INTACT, ROM_DISC)
#: Range (MPa) of the unloaded nucleus pressure after swelling (Wilke et al. 1999: 0.10 MPa).
UNLOADED_PRESSURE_MPA = (0.05, 0.20)
#: User data below this moment is not compared (neutral-zone points: relative errors there say
#: little, and the disc-alone target starts at 2.5 N*m as well).
USER_MIN_MOMENT_NM = 2.5


def rom_target(stage: str) -> RomTarget:
    """The ROM target whose tolerance applies to data of ``stage`` (disc alone, else intact)."""
    return ROM_DISC if stage == "disc" else ROM_INTACT


def tolerance_summary() -> str:
    """The tolerances in one line, as the validation report's first paragraph states them."""
    lo, hi = UNLOADED_PRESSURE_MPA
    return (f"ROM intact {ROM_INTACT.text}, disc alone {ROM_DISC.text}, pressure under 2000 N "
            f"within mean +- SD, unloaded pressure {lo:g}-{hi:g} MPa")


# ------------------------------------------------------------------------------------------------
# the validation report's table of model against experiment


@dataclass
class AcceptanceRow:
    """One line of the model-against-experiment table."""

    quantity: str
    case: str
    model: float | None
    experiment: float
    tolerance: str
    passed: bool | None
    source: str
    unit: str = "deg"
    origin: str = ""

    def cells(self) -> list[str]:
        """The row as markdown cells."""
        model = "not run" if self.model is None or not math.isfinite(self.model) \
            else f"{self.model:.3g}"
        diff = ""
        if self.model is not None and math.isfinite(self.model) and self.experiment:
            diff = f"{100 * (self.model - self.experiment) / self.experiment:+.0f} %"
        verdict = {True: "pass", False: "**fail**", None: "-"}[self.passed]
        return [self.quantity, self.case, model, f"{self.experiment:.3g}", diff, self.tolerance,
                verdict, self.source, self.origin]


def _shipped_rom_rows(results: Sequence[Result]) -> list[AcceptanceRow]:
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
                                      origin))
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
                                  target.text, ok, p.source, "deg", origin))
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


def acceptance_rows(results: Sequence[Result],
                    experiments: Sequence[Any] = ()) -> list[AcceptanceRow]:
    """The table of model against experiment (the targets of the module docstring).

    ``experiments``: the user's RomPoints (``report --experiments``), each compared at its moment
    (at least :data:`USER_MIN_MOMENT_NM`) with the curve of its stage and level, at the tolerance
    of :func:`rom_target`; rows of a level the calibration did not use are marked predictions.
    """
    return [*_shipped_rom_rows(results), *_user_rom_rows(results, experiments),
            *_pressure_rows(results)]


# ------------------------------------------------------------------------------------------------
# the calibration's checks of its best evaluations


def calibration_checks(rows_by_stage: dict[str, list[dict[str, Any]]]
                       ) -> list[tuple[str, str, str]]:
    """The targets checked on a calibration's residual tables: (check, model, verdict).

    ``rows_by_stage``: the residuals of the best evaluation of each stage
    (:func:`spinefem.calibration.objective.objective`). A ROM row or a pressure under a moment
    is met within its tolerance (the step-wise acceptance: max(0.5 deg, 25 %), max(0.05 MPa,
    30 %)); the pressure under 2000 N by the experiment's mean +- SD, the unloaded pressure by
    :data:`UNLOADED_PRESSURE_MPA`.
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
