"""Ligament force-elongation curves of the model (the seed paper's Fig. 11), ROM operating points.

For each ligament (ALL, PLL, LF, CL, ISL, SSL, ITL) and level, the law the Segment uses
(config.ligaments.law(name, level): data set and calibration factors of the configuration) on the
ligament's landmark fibres: every fibre i stretched by the same elongation d beyond its slack
length l0_i = L_i (1 + reference strain), the ligament force F(d) = (1/n) sum_i F_i(l0_i + d)
(the element's force with n parallel fibres). With --from-rom DIR (a `spinefem rom` or
`spinefem stepwise` result), the elongations and forces the ligaments reached at every converged
increment of that run are added as points.

Writes DIR/ligaments.csv (level,ligament,elongation_mm,force_N,stiffness_N_per_mm),
DIR/operating_points.csv (level,ligament,stage,direction,moment_Nm,elongation_mm,force_N; with
--from-rom), DIR/ligaments.png and DIR/summary.json (laws, reference and slack lengths, peak
operating forces, provenance).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

log = logging.getLogger(__name__)

#: Labels of the seed paper's Fig. 11.
PAPER_LABELS = {"CL": "L-C", "LF": "L-F", "ISL": "L-I", "ITL": "L-IT", "ALL": "L-A",
                "SSL": "L-S", "PLL": "L-P"}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``spinefem ligaments``."""
    parser.add_argument("--levels", default="L4-L5,L5-S1",
                        help="comma-separated levels (default L4-L5,L5-S1)")
    parser.add_argument("--max-elongation-mm", type=float, default=None,
                        help="largest elongation beyond the slack length plotted (default 5 mm, "
                             "or beyond the largest operating point of --from-rom)")
    parser.add_argument("--points", type=int, default=101,
                        help="points per curve (default 101)")
    parser.add_argument("--from-rom", metavar="DIR", action="append", default=[],
                        help="a rom or stepwise result directory whose ligament states are "
                             "added as operating points; may be repeated")


def ligament_curves(config: Any, levels: tuple[str, ...] = ("L4-L5", "L5-S1"),
                    max_elongation_mm: float = 5.0, points: int = 101) -> list[dict[str, Any]]:
    """Force-elongation curve of every ligament and level (see the module docstring).

    Returns one dict per (level, ligament): ``level, ligament, law, fibres,
    reference_length_mm, slack_length_mm, elongation_mm (array), force_N, stiffness_N_per_mm``.
    """
    from spinefem.geometry.landmarks import build_landmarks
    from spinefem.mechanics.ligaments import LIGAMENT_NAMES, Ligament
    from spinefem.segment import LEVEL_BODIES

    lm = build_landmarks(config.anatomy, tuple(levels))
    d = np.linspace(0.0, max_elongation_mm, points)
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
        data = json.loads(path.read_text())
        summary = path.parent.parent / "summary.json"
        stage = json.loads(summary.read_text()).get("stage", "") if summary.exists() else ""
        direction = data.get("direction", path.stem)
        index, sign = primary_index(direction)
        for state in data.get("states", []):
            moment = sign * state["applied_moment_Nm"][index]
            for key, lig in state.get("ligaments", {}).items():
                level, name = key.split(" ", 1)
                out.append({"level": level, "ligament": name, "stage": stage,
                            "direction": direction, "moment_Nm": moment,
                            "elongation_mm": lig["elongation_mm"], "force_N": lig["force_N"]})
    return out


PINTAR_SOURCE = ("Pintar et al. 1992, J Biomech 25:1351 (mean stiffness and failure strain per "
                 "ligament and level, via the AnyBody repository; ITL from Chazal et al. 1985; "
                 "no CL data)")


def plot_ligaments(curves: list[dict[str, Any]], points: list[dict[str, Any]],
                   path: str | Path, source: str = "") -> None:
    """One panel per ligament: force against elongation per level, and the experiment.

    Operating points of ROM runs as dots; Pintar et al. 1992's mean stiffness of each ligament
    and level as a dashed line from the slack point to the failure elongation (cross; no CL
    data).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from spinefem.mechanics.ligaments import pintar1992_measurements

    measured = pintar1992_measurements()

    names = list(dict.fromkeys(c["ligament"] for c in curves))
    levels = list(dict.fromkeys(c["level"] for c in curves))
    colours = {lv: f"C{i}" for i, lv in enumerate(levels)}
    ncol = 4
    nrow = -(-len(names) // ncol)
    fig, axes = plt.subplots(nrow, ncol, squeeze=False, figsize=(3.3 * ncol, 2.9 * nrow))
    dmax = max(float(c["elongation_mm"][-1]) for c in curves)
    for ax, name in zip(axes.flat, names, strict=False):
        for c in curves:
            if c["ligament"] == name:
                ax.plot(c["elongation_mm"], c["force_N"], "-", color=colours[c["level"]],
                        label=f"{c['level']} law")
        for level in levels:
            pts = [p for p in points if p["ligament"] == name and p["level"] == level
                   and 0.0 <= p["elongation_mm"] <= dmax]
            if pts:
                ax.plot([p["elongation_mm"] for p in pts], [p["force_N"] for p in pts], ".",
                        ms=3, color=colours[level], alpha=0.5, label=f"{level} ROM run")
        reached = [p["elongation_mm"] for p in points if p["ligament"] == name]
        xmax = min(dmax, max(5.0, 1.1 * max(reached or [0.0])))
        ax.set_xlim(0.0, xmax)
        shown = [f for c in curves if c["ligament"] == name
                 for f in np.asarray(c["force_N"])[np.asarray(c["elongation_mm"]) <= xmax]]
        for level in levels:
            if (name, level) not in measured:
                continue
            k, d_fail = measured[(name, level)]
            d_end = min(d_fail, xmax)
            ax.plot([0.0, d_end], [0.0, k * d_end], "--", lw=1, color=colours[level],
                    label=f"Pintar 1992 {level}: {k:g} N/mm")
            if d_fail <= xmax:
                ax.plot([d_fail], [k * d_fail], "x", color=colours[level])
            shown.append(k * d_end)
        ax.set_ylim(0.0, 1.05 * max(shown or [1.0]) + 1e-9)
        ax.set_title(f"{name} ({PAPER_LABELS.get(name, name)})", fontsize=9)
        ax.set_xlabel("elongation beyond slack (mm)")
        ax.set_ylabel("force (N)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    for ax in list(axes.flat)[len(names):]:
        ax.axis("off")
    fig.suptitle("Ligament force-elongation curves of the model" + (f" ({source})" if source
                                                                     else ""), fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_ligaments(config: Any, out: Path, levels: tuple[str, ...],
                    max_elongation_mm: float | None, points: int,
                    from_rom: list[str]) -> dict[str, Any]:
    """Compute and write the curves, operating points, figure and summary (rank 0 only)."""
    from spinefem.io.outputs import atomic_write_csv, atomic_write_json, provenance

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
    summary = {"study": "ligaments", "dataset": config.ligaments.dataset,
               "levels": list(levels), "max_elongation_mm": max_elongation_mm,
               "ligaments": table, "from_rom": [str(d) for d in from_rom],
               "operating_points": len(ops), "figure": "ligaments.png",
               "experiment_sources": [PINTAR_SOURCE], **provenance(config)}
    atomic_write_json(out / "summary.json", summary)
    return summary


def run(args: argparse.Namespace) -> int:
    """Plot the ligament laws of the configured model."""
    from mpi4py import MPI

    from spinefem.config import load_config
    from spinefem.errors import InputError
    from spinefem.io.outputs import prepare_output_dir

    config = load_config(args.config)
    levels = tuple(lv.strip() for lv in args.levels.split(",") if lv.strip())
    for lv in levels:
        if lv not in ("L4-L5", "L5-S1"):
            raise InputError(f"--levels: {lv!r} is not one of L4-L5, L5-S1")
    if not levels:
        raise InputError("--levels: name at least one of L4-L5, L5-S1")
    if args.max_elongation_mm is not None and not 0 < args.max_elongation_mm <= 50:
        raise InputError(f"--max-elongation-mm {args.max_elongation_mm:g} is out of range "
                         "(0, 50] mm")
    if not 2 <= args.points <= 10000:
        raise InputError(f"--points {args.points} is out of range [2, 10000]")
    comm = MPI.COMM_WORLD
    out = prepare_output_dir(args.out, force=args.force, comm=comm)
    error = None
    if comm.rank == 0:  # cheap and serial: rank 0 computes and writes
        try:
            write_ligaments(config, out, levels, args.max_elongation_mm, args.points,
                            args.from_rom)
        except InputError as exc:
            error = str(exc)
    error = comm.bcast(error, root=0)
    if error:
        raise InputError(error)
    return 0
