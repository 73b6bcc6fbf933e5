"""Ligament force-elongation curves of the model (the seed paper's Fig. 11), ROM operating points.

For each ligament (ALL, PLL, LF, CL, ISL, SSL, ITL) and level, the law the Segment uses
(config.ligaments.law(name, level): data set and calibration factors of the configuration) on the
ligament's landmark fibres: every fibre i stretched by the same elongation d beyond its slack
length l0_i = L_i (1 + reference strain), the ligament force F(d) = (1/n) sum_i F_i(l0_i + d)
(the element's force with n parallel fibres). From a `spinefem rom` or `spinefem stepwise`
result, :func:`operating_points` gives the elongations and forces the ligaments reached at every
converged increment of that run.

:func:`write_ligaments` writes DIR/ligaments.csv (level,ligament,elongation_mm,force_N,
stiffness_N_per_mm), DIR/operating_points.csv (level,ligament,stage,direction,moment_Nm,
elongation_mm,force_N; with ROM runs), DIR/ligaments.png and DIR/summary.json (laws, reference
and slack lengths, peak operating forces, provenance).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from spinefem.names import LEVELS

__all__ = ["PINTAR_SOURCE", "ligament_curves", "operating_points", "write_ligaments"]

PINTAR_SOURCE = ("Pintar et al. 1992, J Biomech 25:1351, Fig. 1 (mean force-elongation curves "
                 "to failure with SD, L4-S1 group); ITL from Chazal et al. 1985 (via the AnyBody "
                 "repository)")


def ligament_curves(config: Any, levels: tuple[str, ...] = LEVELS,
                    max_elongation_mm: float = 5.0, points: int = 101,
                    elongation_mm: Any = None) -> list[dict[str, Any]]:
    """Force-elongation curve of every ligament and level (see the module docstring).

    At ``points`` elongations from 0 to ``max_elongation_mm``, or at the given ``elongation_mm``
    (mm, increasing).

    Returns one dict per (level, ligament): ``level, ligament, law, fibres,
    reference_length_mm, slack_length_mm, elongation_mm (array), force_N, stiffness_N_per_mm``.
    """
    from spinefem.geometry.landmarks import build_landmarks
    from spinefem.mechanics.ligaments import LIGAMENT_NAMES, Ligament
    from spinefem.segment import LEVEL_BODIES

    lm = build_landmarks(config.anatomy, tuple(levels))
    d = (np.linspace(0.0, max_elongation_mm, points) if elongation_mm is None
         else np.asarray(elongation_mm, dtype=float))
    out = []
    for level in levels:
        cranial, caudal = LEVEL_BODIES[level]
        bodies = {n: SimpleNamespace(name=n, reference_point=np.asarray(lm.bodies[n], float))
                  for n in (cranial, caudal)}
        for name in LIGAMENT_NAMES:
            fibres = lm.ligaments[level].get(name, [])
            if not fibres:
                continue
            lig = Ligament.from_fibres(name, level, caudal=bodies[caudal],
                                       cranial=bodies[cranial], fibres=fibres,
                                       law=config.ligaments.law(name, level))
            L = lig.reference_length
            l0 = lig.law.slack_length(L)
            f, df = lig.law.force(l0[None, :] + d[:, None], L[None, :])
            out.append({"level": level, "ligament": name, "law": _law_record(lig.law),
                        "fibres": lig.n_fibres, "reference_length_mm": L.tolist(),
                        "slack_length_mm": np.asarray(l0).tolist(), "elongation_mm": d,
                        "force_N": f.sum(axis=1) / lig.n_fibres,
                        "stiffness_N_per_mm": df.sum(axis=1) / lig.n_fibres})
    return out


def _law_record(law: Any) -> dict[str, Any]:
    record: dict[str, Any] = {"type": type(law).__name__}
    if dataclasses.is_dataclass(law):
        for f in dataclasses.fields(law):
            value = getattr(law, f.name)
            record[f.name] = value.tolist() if isinstance(value, np.ndarray) else value
    return record


def operating_points(directory: str | Path) -> list[dict[str, Any]]:
    """Ligament states at every converged increment of a rom or stepwise result directory.

    Reads every ``cases/*.json`` below ``directory`` (the stage from the summary.json beside it).
    One dict per (state, ligament): ``level, ligament, stage, direction, moment_Nm,
    elongation_mm, force_N``.
    """
    from spinefem.errors import InputError
    from spinefem.names import primary_index

    directory = Path(directory)
    cases = sorted(directory.glob("**/cases/*.json"))
    if not cases:
        raise InputError(f"--from-rom {directory}: no cases/*.json found; give the --out "
                         "directory of a spinefem rom or stepwise run")
    out = []
    for path in cases:
        try:
            out += _case_points(path, primary_index)
        except (InputError, KeyError, IndexError, TypeError, ValueError, AttributeError) as exc:
            raise InputError(f"--from-rom {directory}: {path} is not the case record of a rom or "
                             f"stepwise run ({type(exc).__name__}: {exc}); give the --out "
                             "directory of a spinefem rom or stepwise run") from exc
    return out


def _case_points(path: Path, primary_index: Any) -> list[dict[str, Any]]:
    """The ligament operating points of one ROM case record (see :func:`operating_points`)."""
    data = json.loads(path.read_text())
    summary = path.parent.parent / "summary.json"
    stage = json.loads(summary.read_text()).get("stage", "") if summary.exists() else ""
    direction = data.get("direction", path.stem)
    index, sign = primary_index(direction)
    out = []
    for state in data.get("states", []):
        moment = sign * state["applied_moment_Nm"][index]
        for key, lig in state.get("ligaments", {}).items():
            level, name = key.split(" ", 1)
            out.append({"level": level, "ligament": name, "stage": stage,
                        "direction": direction, "moment_Nm": moment,
                        "elongation_mm": lig["elongation_mm"], "force_N": lig["force_N"]})
    return out


def _summary_table(curves: list[dict[str, Any]], ops: list[dict[str, Any]]
                   ) -> dict[str, dict[str, Any]]:
    """Per level and ligament: the law, lengths, force at the largest elongation, peak operation."""
    table: dict[str, dict[str, Any]] = {}
    for c in curves:
        mine = [p for p in ops if p["level"] == c["level"] and p["ligament"] == c["ligament"]]
        peak = max(mine, key=lambda p: p["force_N"]) if mine else None
        table.setdefault(c["level"], {})[c["ligament"]] = {
            "law": c["law"], "fibres": c["fibres"],
            "reference_length_mm": c["reference_length_mm"],
            "slack_length_mm": c["slack_length_mm"],
            "force_at_max_elongation_N": float(c["force_N"][-1]),
            "peak_operating_force_N": peak["force_N"] if peak else None,
            "peak_operating_elongation_mm": peak["elongation_mm"] if peak else None,
            "peak_operating_case": f"{peak['stage']} {peak['direction']}" if peak else None,
        }
    return table


def _corridor_points() -> np.ndarray:
    """0 and every elongation (mm) at which a Pintar corridor is given.

    The model curves are evaluated there exactly, not interpolated from a sampled curve.
    """
    from spinefem.io.reference import pintar_corridors

    return np.array(sorted({0.0, *(d for c in pintar_corridors().values()
                                   for d in c.elongation_mm)}))


def write_ligaments(config: Any, out: Path, levels: tuple[str, ...],
                    max_elongation_mm: float | None, points: int,
                    from_rom: Sequence[str]) -> dict[str, Any]:
    """Compute and write the curves, operating points, figure and summary (rank 0 only).

    ``max_elongation_mm`` None: 5 mm, or beyond the largest operating point of ``from_rom``
    (the ROM result directories whose ligament states are added).
    """
    from spinefem.io.outputs import atomic_write_csv, atomic_write_json, provenance
    from spinefem.plots.ligaments import plot_ligaments

    ops = [p for d in from_rom for p in operating_points(d) if p["level"] in levels]
    if max_elongation_mm is None:
        reached = max([p["elongation_mm"] for p in ops] or [0.0])
        max_elongation_mm = max(5.0, float(np.ceil(1.1 * reached)))
    curves = ligament_curves(config, levels, max_elongation_mm, points)
    rows = [[c["level"], c["ligament"], float(d), float(f), float(k)] for c in curves
            for d, f, k in zip(c["elongation_mm"], c["force_N"], c["stiffness_N_per_mm"],
                               strict=True)]
    note = (f"spinefem ligaments: data set {config.ligaments.dataset}; elongation beyond the "
            "slack length of every fibre; force of the whole ligament; see summary.json")
    atomic_write_csv(out / "ligaments.csv",
                     ["level", "ligament", "elongation_mm", "force_N", "stiffness_N_per_mm"],
                     rows, comments=[note])
    if ops:
        keys = ["level", "ligament", "stage", "direction", "moment_Nm", "elongation_mm",
                "force_N"]
        atomic_write_csv(out / "operating_points.csv", keys, [[p[k] for k in keys] for p in ops],
                         comments=[f"ligament states of the ROM runs in {', '.join(from_rom)}"])
    plot_ligaments(curves, ops, out / "ligaments.png", source=config.ligaments.dataset)
    from spinefem.validation.ligaments import corridor_rows, failure_rows

    corridor = [r.to_json() for r in corridor_rows(
        ligament_curves(config, levels, elongation_mm=_corridor_points()))]
    failure = [r.to_json() for r in failure_rows(ops)]
    summary = {"study": "ligaments", "dataset": config.ligaments.dataset,
               "levels": list(levels), "max_elongation_mm": max_elongation_mm,
               "ligaments": _summary_table(curves, ops), "from_rom": [str(d) for d in from_rom],
               "corridor": corridor, "all_inside_corridor": all(r["inside"] for r in corridor),
               "failure": failure, "all_below_failure": all(r["below"] for r in failure),
               "operating_points": len(ops), "figure": "ligaments.png",
               "experiment_sources": [PINTAR_SOURCE], **provenance(config)}
    atomic_write_json(out / "summary.json", summary)
    return summary
