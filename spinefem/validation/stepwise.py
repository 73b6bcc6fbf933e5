"""The step-wise acceptance: every stage of the model against Heuer et al. 2007.

One definition, used by ``spinefem stepwise`` (its summary), the validation report and the
calibration's report. The L4-L5 curves of the stages (:class:`~spinefem.measures.rom.RomCurve`,
with the nucleus pressure of each increment) are compared with the shipped data
(:func:`spinefem.io.reference.heuer_rom`, :func:`~spinefem.io.reference.heuer_pressure`) in four
lines:

=====  ===========================================================  ==========================
line   what                                                         target
=====  ===========================================================  ==========================
rom    every condition x 4 directions x 2.5, 5, 7.5, 10 N*m: the    >= 90 % of the points
       model rotation from the stage's own neutral position within
       max(0.5 deg, 25 %) of the median
range  every intact point (1-10 N*m): within the specimens' range   all points
order  ROM at 10 N*m non-increasing along the stages in the         every consecutive pair
       resection order (removing a structure never lowers it)       and direction
idp    nucleus pressure under flexion at 5, 7.5, 10 N*m, every      all points
       stage with data: within 30 % or 0.05 MPa of the median
=====  ===========================================================  ==========================

A point whose model curve is missing (stage or direction not run, ramp short of the moment) is
"not run" (``passed`` None): it counts against the fraction of the rom line, and a line with
no point run at all is not run itself.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

from spinefem.io.reference import HEUER_IDP, HEUER_ROM, heuer_pressure, heuer_rom, source_of
from spinefem.measures.rom import RomCurve, rotation_at
from spinefem.names import LEVELS, STAGE_CONDITIONS, STAGES
from spinefem.study.stepwise import HEUER_DIRECTIONS, ORDER_RTOL

__all__ = ["HEUER_DIRECTIONS", "IDP_ABS_MPA", "IDP_MOMENTS_NM", "IDP_REL", "LINES",
           "ORDER_MOMENT_NM", "ORDER_RTOL", "ROM_ABS_DEG", "ROM_FRACTION", "ROM_MOMENTS_NM",
           "ROM_REL", "LineResult", "StepwiseRow", "StepwiseVerdict", "evaluate_stepwise",
           "stepwise_rows_markdown"]

#: The level of the step-wise data.
LEVEL = LEVELS[0]
#: rom line: the moments compared, the tolerance max(ROM_ABS_DEG, ROM_REL |median|), the target
ROM_MOMENTS_NM = (2.5, 5.0, 7.5, 10.0)
ROM_ABS_DEG, ROM_REL, ROM_FRACTION = 0.5, 0.25, 0.90
#: order line: the moment of the ROM (the relative slack ORDER_RTOL is the study's)
ORDER_MOMENT_NM = 10.0
#: idp line: flexion at these moments, within max(IDP_ABS_MPA, IDP_REL |median|)
IDP_MOMENTS_NM = (5.0, 7.5, 10.0)
IDP_ABS_MPA, IDP_REL = 0.05, 0.30
#: The lines in the order they are reported: name -> what is checked, the target.
LINES = {
    "rom": ("Heuer 2007 ROM at 2.5-10 N m, 9 conditions x 4 directions, within "
            f"max({ROM_ABS_DEG:g} deg, {100 * ROM_REL:.0f} %) of the median",
            f">= {100 * ROM_FRACTION:.0f} % of the points"),
    "range": ("intact ROM at 1-10 N m within the specimens' range (min-max)", "every point"),
    "order": (f"ROM at {ORDER_MOMENT_NM:g} N m never lower after removing a structure",
              "every stage pair and direction"),
    "idp": (f"Heuer 2007b nucleus pressure under flexion at 5-10 N m within "
            f"{100 * IDP_REL:.0f} % or {IDP_ABS_MPA:g} MPa", "every stage with data"),
}


def _at(moment: float, targets: Sequence[float]) -> bool:
    return any(abs(moment - m) < 1e-9 for m in targets)


@dataclass(frozen=True)
class StepwiseRow:
    """One comparison of a line: model against experiment (units of the line: deg or MPa).

    ``low``/``high``: the accepted interval; ``passed`` None when the model value is missing.
    The order line compares two model values: ``model`` is the ROM of ``stage``, ``experiment``
    that of ``stage_before`` (the stage with one structure less).
    """

    line: str
    stage: str
    direction: str
    moment_Nm: float
    model: float | None
    experiment: float | None
    low: float
    high: float
    passed: bool | None
    condition: str = ""
    stage_before: str = ""

    @property
    def label(self) -> str:
        """The row as a short text, e.g. ``facets (w/oFC) flexion 10 N m``."""
        if self.line == "order":
            return f"{self.stage_before} -> {self.stage} {self.direction}"
        cond = f" ({self.condition})" if self.condition not in ("", self.stage) else ""
        return f"{self.stage}{cond} {self.direction} {self.moment_Nm:g} N m"


@dataclass(frozen=True)
class LineResult:
    """The result of one line: how many rows pass, fail, were not run, and the verdict."""

    name: str
    what: str
    target: str
    passed_rows: int
    failed_rows: int
    missing_rows: int
    #: the rom line: the fraction of its points within tolerance (missing ones count against)
    fraction: float | None
    passed: bool | None

    @property
    def text(self) -> str:
        """The result as the tables print it."""
        total = self.passed_rows + self.failed_rows + self.missing_rows
        out = f"{self.passed_rows}/{total} within"
        if self.fraction is not None:
            out += f" ({100 * self.fraction:.0f} %)"
        if self.missing_rows:
            out += f", {self.missing_rows} not run"
            run = self.passed_rows + self.failed_rows
            if self.fraction is not None and run:
                out += f" ({100 * self.passed_rows / run:.0f} % of those run)"
        return out


@dataclass(frozen=True)
class StepwiseVerdict:
    """The rows of every line and the four line results (:data:`LINES` order)."""

    rows: tuple[StepwiseRow, ...]
    lines: tuple[LineResult, ...]
    sources: tuple[str, ...] = (source_of(HEUER_ROM), source_of(HEUER_IDP))

    @property
    def passed(self) -> bool | None:
        """All four lines pass (None if any is not run and none fails)."""
        results = [ln.passed for ln in self.lines]
        if any(r is False for r in results):
            return False
        return None if any(r is None for r in results) else True

    def line(self, name: str) -> LineResult:
        """The result of the line ``name``."""
        return next(ln for ln in self.lines if ln.name == name)

    def misses(self, name: str) -> list[StepwiseRow]:
        """The rows of line ``name`` that fail."""
        return [r for r in self.rows if r.line == name and r.passed is False]

    def to_json(self) -> dict[str, Any]:
        """JSON-ready form: the verdict, the lines, every row, the sources."""
        def clean(d: dict[str, Any]) -> dict[str, Any]:
            return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                    for k, v in d.items()}

        return {"passed": self.passed,
                "lines": {ln.name: {**asdict(ln), "text": ln.text} for ln in self.lines},
                "rows": [clean(asdict(r)) for r in self.rows],
                "sources": list(self.sources)}


def _curve(curves: Sequence[RomCurve], stage: str, direction: str) -> RomCurve | None:
    return next((c for c in curves if (c.level, c.stage, c.direction) ==
                 (LEVEL, stage, direction)), None)


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


def _row(line: str, stage: str, direction: str, moment: float, model: float | None,
         experiment: float | None, low: float, high: float, **kw: Any) -> StepwiseRow:
    passed = None if model is None else bool(low <= model <= high)
    return StepwiseRow(line, stage, direction, moment, model, experiment, low, high, passed,
                       **kw)


def _rom_rows(curves: Sequence[RomCurve]) -> list[StepwiseRow]:
    rows = []
    for p in heuer_rom():
        if not _at(p.moment_Nm, ROM_MOMENTS_NM):
            continue
        c = _curve(curves, p.stage, p.direction)
        model = None if c is None else _finite(rotation_at(c.moment_Nm, c.rotation_deg,
                                                           p.moment_Nm))
        exp = p.from_own_neutral_deg
        tol = max(ROM_ABS_DEG, ROM_REL * abs(exp))
        rows.append(_row("rom", p.stage, p.direction, p.moment_Nm, model, exp, exp - tol,
                         exp + tol, condition=p.condition))
    return rows


def _range_rows(curves: Sequence[RomCurve]) -> list[StepwiseRow]:
    rows = []
    for p in heuer_rom():
        if p.stage != "intact" or p.intact_range_deg is None:
            continue
        c = _curve(curves, p.stage, p.direction)
        model = None if c is None else _finite(rotation_at(c.moment_Nm, c.rotation_deg,
                                                           p.moment_Nm))
        lo, hi = p.intact_range_deg
        rows.append(_row("range", p.stage, p.direction, p.moment_Nm, model,
                         p.from_own_neutral_deg, lo, hi, condition=p.condition))
    return rows


def _order_rows(curves: Sequence[RomCurve]) -> list[StepwiseRow]:
    """Consecutive stages present (resection order reversed: STAGES), each direction."""
    rows = []
    directions = [d for d in HEUER_DIRECTIONS if any(c.direction == d for c in curves)]
    present = [s for s in STAGES if any(c.stage == s and c.level == LEVEL for c in curves)]
    for before, after in itertools.pairwise(present):
        for d in directions:
            a, b = _curve(curves, before, d), _curve(curves, after, d)
            if a is None and b is None:
                continue
            rb = None if a is None else _finite(rotation_at(a.moment_Nm, a.rotation_deg,
                                                            ORDER_MOMENT_NM))
            ra = None if b is None else _finite(rotation_at(b.moment_Nm, b.rotation_deg,
                                                            ORDER_MOMENT_NM))
            high = math.inf if rb is None else rb + ORDER_RTOL * abs(rb)
            rows.append(_row("order", after, d, ORDER_MOMENT_NM, None if rb is None else ra,
                             rb, -math.inf, high, stage_before=before,
                             condition=STAGE_CONDITIONS[after]))
    return rows


def _idp_rows(curves: Sequence[RomCurve]) -> list[StepwiseRow]:
    rows = []
    for p in heuer_pressure():
        if p.direction != "flexion" or not _at(p.moment_Nm, IDP_MOMENTS_NM):
            continue
        c = _curve(curves, p.stage, p.direction)
        model = None if c is None else _finite(c.idp_at(p.moment_Nm))
        tol = max(IDP_ABS_MPA, IDP_REL * abs(p.idp_MPa))
        rows.append(_row("idp", p.stage, p.direction, p.moment_Nm, model, p.idp_MPa,
                         p.idp_MPa - tol, p.idp_MPa + tol, condition=p.condition))
    return rows


def _line(name: str, rows: Sequence[StepwiseRow]) -> LineResult:
    """rom: the fraction within; order: no pair fails; range, idp: every point run and within."""
    mine = [r for r in rows if r.line == name]
    ok = sum(r.passed is True for r in mine)
    bad = sum(r.passed is False for r in mine)
    missing = len(mine) - ok - bad
    what, target = LINES[name]
    fraction = ok / len(mine) if name == "rom" and mine else None
    passed: bool | None
    if ok + bad == 0:
        passed = None
    elif fraction is not None:
        passed = fraction >= ROM_FRACTION - 1e-12
    elif bad:
        passed = False
    else:
        passed = True if name == "order" or not missing else None
    return LineResult(name, what, target, ok, bad, missing, fraction, passed)


def evaluate_stepwise(curves: Sequence[RomCurve],
                      pressure_curves: Sequence[RomCurve] | None = None) -> StepwiseVerdict:
    """The step-wise acceptance of the L4-L5 ``curves`` of any stages (module docstring).

    ``pressure_curves``: the curves whose ``idp_MPa`` is compared (default ``curves``).
    """
    rows = [*_rom_rows(curves), *_range_rows(curves), *_order_rows(curves),
            *_idp_rows(curves if pressure_curves is None else pressure_curves)]
    return StepwiseVerdict(tuple(rows), tuple(_line(name, rows) for name in LINES))


def _fmt(value: float | None, unit: str) -> str:
    return "-" if value is None else f"{value:.3f}" if unit == "MPa" else f"{value:.2f}"


def _verdict(passed: bool | None) -> str:
    return {True: "pass", False: "**fail**", None: "not run"}[passed]


def stepwise_rows_markdown(verdict: StepwiseVerdict) -> str:
    """The four lines as a markdown table, then the misses of each line."""
    md = ["| line | what | target | result | verdict |", "|---|---|---|---|---|"]
    for ln in verdict.lines:
        md.append(f"| {ln.name} | {ln.what} | {ln.target} | {ln.text} | "
                  f"{_verdict(ln.passed)} |")
    md.append("")
    md.append("Experiment: model stage measured from its own neutral position against "
              + "; ".join(verdict.sources) + " (medians; rotations corrected for each "
              "condition's lordosis change).")
    for ln in verdict.lines:
        misses = verdict.misses(ln.name)
        if not misses:
            continue
        unit = "MPa" if ln.name == "idp" else "deg"
        model, exp = (("ROM with it", "ROM without it") if ln.name == "order"
                      else ("model", "experiment"))
        md += ["", f"Misses of line {ln.name} ({len(misses)}):", "",
               f"| case | {model} ({unit}) | {exp} ({unit}) | accepted ({unit}) |",
               "|---|---|---|---|"]
        for r in misses:
            accepted = (f"<= {r.high:.2f}" if ln.name == "order"
                        else f"{_fmt(r.low, unit)} to {_fmt(r.high, unit)}")
            md.append(f"| {r.label.replace('|', '/')} | {_fmt(r.model, unit)} | "
                      f"{_fmt(r.experiment, unit)} | {accepted} |")
    return "\n".join(md)
