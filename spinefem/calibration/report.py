"""The report of a calibration: ``report.md`` with a table per stage and ``fit_<stage>.png``.

For every stage: its parameters, evaluations, objective before and after, stop reason and data;
for every fitted stage the starting and fitted values within their bounds, the residuals of the
first and the best evaluation, and the moment-rotation curves of both beside the data
(:func:`spinefem.plots.calibration.plot_stage_fit`). Last, the targets of the acceptance table
(:func:`spinefem.validation.acceptance.calibration_checks`) on the best evaluations.
"""

from __future__ import annotations

import dataclasses
import datetime
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from spinefem.validation.acceptance import calibration_checks

from .data import rom_case
from .forward import computed_case
from .optimiser import Calibration, StageResult

__all__ = ["mesh_label", "mesh_of", "plot_stage", "write_report"]


def mesh_label(config: Any, dofs: int | None) -> str:
    """A one-line description of the mesh of a configuration."""
    d = config.mesh.divisions
    parts = ", ".join(f"{f.name} {getattr(d, f.name)}" for f in dataclasses.fields(d))
    return (f"{dofs if dofs is not None else '?'} dofs per disc ({config.mesh.element}, refine "
            f"{config.mesh.refine}; divisions {parts})")


def mesh_of(cal: Calibration, config: Any) -> str:
    """:func:`mesh_label` of ``config`` with the dofs of the first stage's best evaluation."""
    dofs = None
    for r in cal.results:
        if r.best_key:
            rec = cal.load_evaluation(r.best_key, collective=False) or {}
            dofs = next((c.get("dofs") for c in rec.get("cases", []) if c.get("dofs")), None)
            break
    return mesh_label(config, dofs)


def _curve_of(rec: dict[str, Any], case: str, one_side: bool) -> tuple[list, list]:
    for c in rec.get("cases", []):
        if c["case"] == f"rom:{computed_case(case, one_side)}":
            return c.get("moment_Nm", []), c.get("rotation_deg", [])
    return [], []


def plot_stage(cal: Calibration, result: StageResult, path: Path) -> None:
    """Moment-rotation curves before (starting values) and after the fit, with the data."""
    from spinefem.plots.calibration import FitCurve, FitPanel, plot_stage_fit

    data = cal.data[result.stage]
    before = cal.load_evaluation(result.initial_key, collective=False)
    after = cal.load_evaluation(result.best_key, collective=False)
    panels = []
    for case in data.rom_cases():
        curves = [FitCurve(f"spinefem {name}", style, *_curve_of(rec, case, cal.one_side))
                  for rec, style, name in ((before, "--", "first"), (after, "-", "best"))
                  if rec is not None]
        points = [p for i, p in enumerate(data.rom)
                  if rom_case(p.direction, data.preload_of(i)) == case]
        panels.append(FitPanel(case, curves, points))
    plot_stage_fit(f"{data.level} {result.stage}", panels, path)


def _fmt(v: Any, digits: int = 3) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return "nan" if not math.isfinite(v) else f"{v:.{digits}g}"
    return str(v)


def _stage_lines(cal: Calibration, r: StageResult, path: Path) -> tuple[list[str], list[Any]]:
    """The section of a fitted stage (and its figure), and the residuals of its best evaluation."""
    lines = ["", f"## Stage {r.stage}", "", "| parameter | start | fitted | bounds |",
             "|---|---|---|---|"]
    params = cal.known_parameters()
    for name, a, b in zip(r.parameters, r.initial, r.best, strict=True):
        p = params[name]
        lines.append(f"| {name} [{p.unit}] | {a:.5g} | {b:.5g} | [{p.lo:g}, {p.hi:g}] |")
    before = cal.load_evaluation(r.initial_key, collective=False) or {}
    after = cal.load_evaluation(r.best_key, collective=False) or {}
    lines += ["", "| target | experiment | first evaluation | best | error of best | "
              "in tolerances |", "|---|---|---|---|---|---|"]
    for rb, ra in zip(before.get("residuals", []), after.get("residuals", []), strict=True):
        unit = "deg" if ra["kind"] == "rom" else "MPa"
        pre = f" + {ra['preload_N']:g} N" if ra.get("preload_N") else ""
        what = (f"{ra['kind'] if ra['kind'] != 'rom' else 'ROM'} {ra['direction']} at "
                f"{ra['moment_Nm']:g} N*m{pre} ({unit})" if ra["moment_Nm"] is not None
                else f"{ra['direction']} ({unit})")
        lines.append(f"| {what} | {ra['experiment']:.3g} | {_fmt(rb['model'])} | "
                     f"{_fmt(ra['model'])} | {100 * ra['relative_error']:+.0f} % | "
                     f"{_fmt(ra.get('residual'), 2)} |")
    png = path / f"fit_{r.stage}.png"
    plot_stage(cal, r, png)
    lines += ["", f"![{r.stage}]({png.name})"]
    return lines, after.get("residuals", [])


def write_report(cal: Calibration, path: Path, mesh: str, extra: Sequence[str] = ()) -> None:
    """Write DIR/report.md and DIR/fit_<stage>.png (rank 0)."""
    from spinefem.io.outputs import atomic_write_text

    lines = [f"# spinefem calibration ({datetime.date.today().isoformat()})", "",
             f"Mesh: {mesh}. Budget {cal.budget} evaluations per stage; objective: {cal.norm} "
             "of the squared ROM misses in tolerances (max(0.5 deg, 25 %); one SD at L5-S1) + "
             "pressure weight "
             f"x {cal.norm} of the squared pressure misses in tolerances (max(0.05 MPa, 30 %)); "
             "a residual within +-1 meets its target.",
             *extra, "", "## Stages", "",
             "| stage | parameters | evaluations (replayed) | objective before -> after | "
             "stop | data |", "|---|---|---|---|---|---|"]
    rows_by_stage: dict[str, list[dict[str, Any]]] = {}
    for r in cal.results:
        lines.append(f"| {r.stage} | {', '.join(r.parameters) or '-'} | {r.evaluations} "
                     f"({r.replayed}) | {_fmt(r.objective_initial, 4)} -> "
                     f"{_fmt(r.objective_best, 4)} | {r.stop} | "
                     f"{'; '.join(r.sources) or 'none: values kept'} |")
    for r in cal.results:
        if r.objective_best is None:
            continue
        section, rows_by_stage[r.stage] = _stage_lines(cal, r, path)
        lines += section
    checks = calibration_checks(rows_by_stage)
    if checks:
        lines += ["", "## Acceptance checks (best evaluation of each stage)", "",
                  "| check | model | verdict |", "|---|---|---|"]
        lines += [f"| {a} | {b} | {c} |" for a, b, c in checks]
    atomic_write_text(path / "report.md", "\n".join(lines) + "\n")
