"""The lifting study: a task's postures on the swollen FE segment, resumable."""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Sequence
from typing import Any

from mpi4py import MPI

import numpy as np

from spinefem.occupational.lifting import (
    LEVELS,
    MARKS,
    TIMED_OUT,
    LiftingModel,
    LiftingOptions,
    PostureResult,
    TissueLimits,
    load_model_summary,
    margins,
)
from spinefem.occupational.loadmodel import LoadModelParameters, PostureLoads, loads_for_task
from spinefem.occupational.task import Task

log = logging.getLogger(__name__)


def run_task(task: Task, out: Any, config: Any = None, comm: MPI.Comm = MPI.COMM_WORLD,
             fe: bool = True, options: LiftingOptions | None = None,
             params: LoadModelParameters | None = None, force: bool = False,
             model: LiftingModel | None = None,
             max_seconds: float | None = None, resume: bool = False) -> dict[str, Any]:
    """Run a task and write ``out``: summary.json, postures CSV, one CSV per posture, figures.

    Returns the summary (the same on every rank). ``model`` reuses a built LiftingModel.
    With ``fe=False`` only the load model runs (``idp_MPa`` and the sector peaks are absent).
    ``max_seconds``: wall-time budget from the call; a ramp still running then stops at its
    last converged increment and is reported as not converged (``error`` says so).

    While it runs, ``out/cases`` holds the run record ``lifting.json`` (its options), one
    record ``posture_<i>.json`` per posture, the swollen state (``swelling.state``) and the
    state at the last converged mark of the posture being solved (``posture_<i>.state<k>``),
    each written then renamed. ``resume``: continue the run in ``out`` (the same options, else
    an InputError): completed postures (converged or not) are kept, an interrupted one (killed,
    or stopped by the time budget) continues from its last mark, with the same numbers as an
    uninterrupted run. Once every posture is complete the states are removed.
    """
    from pathlib import Path

    from spinefem.io.outputs import (
        atomic_write_csv,
        atomic_write_json,
        prepare_output_dir,
        provenance,
    )
    from spinefem.study.runner import remove_states, save_mark_state

    options = options or (model.options if model is not None else LiftingOptions())
    out = prepare_output_dir(out, force=force, resume=resume, comm=comm)
    cases = Path(out) / "cases"
    if model is not None:
        config = model.config
    elif config is None:
        from spinefem.config import load_config

        config = load_config()
    start = time.perf_counter()
    deadline = None if max_seconds is None else time.time() + float(max_seconds)
    postures = loads_for_task(task, params)
    run_params = _run_params(task, config, fe, options, params,
                             model.marks if model is not None else MARKS if fe else None)
    stored, previous = _stored_postures(cases, run_params, resume, comm)
    summary: dict[str, Any] = {"task": task.to_dict(), "fe": bool(fe), "postures": []}
    results: list[PostureResult | None] = []
    todo = [pl for pl in postures if not (stored.get(pl.index) or {}).get("complete")]
    if fe and model is None and todo:
        model = LiftingModel(config, comm=comm, options=options, swollen=cases / "swelling.state")
    interrupted = False
    for pl in postures:
        entry: dict[str, Any] = {"index": pl.index, "posture": pl.to_dict()["posture"],
                                 "load_distance_mm": pl.load_distance_mm,
                                 "loads": load_model_summary(pl)}
        record = stored.get(pl.index) or {}
        name = f"posture_{pl.index}"
        res = None
        if record.get("complete"):
            entry = record["entry"]
            if fe and comm.rank == 0:
                increments = record["increments"]
                atomic_write_csv(Path(out) / f"{name}.csv",
                                 list(increments[0]) if increments else ["load_factor"],
                                 [list(r.values()) for r in increments])
            summary["postures"].append(entry)
            log.info("posture %d kept from the earlier run", pl.index)
            continue
        if fe:
            resume_from = None
            if record.get("resume"):
                resume_from = {**record["resume"],
                               "state_dir": cases / record["resume"]["state_dir"]}

            def save(k: int, progress: dict[str, Any], pl=pl, name=name) -> None:
                state = f"{name}.state{k}"
                save_mark_state(model.seg, cases / state)
                if comm.rank == 0:
                    atomic_write_json(cases / f"{name}.json",
                                      {"complete": False, "index": pl.index,
                                       "resume": {"state_dir": state, "mark": k, **progress}})
                    remove_states(cases, name, keep=state)
                _after_mark(pl.index, k)

            res = model.run_posture(pl, deadline=deadline, on_mark=save, resume=resume_from)
            entry.update({"converged": res.converged, "load_factor": res.load_factor,
                          "error": res.error, "seconds": res.seconds,
                          "iterations": res.iterations, "idp_MPa": res.idp_MPa,
                          "sectors": res.sectors, "ligaments_N": {
                              k: v["force_N"] for k, v in res.ligaments.items()},
                          "facets_N": {k: v["force_N"] for k, v in res.facets.items()},
                          "level_rotation_deg": res.level_rotation_deg,
                          "applied": res.applied.to_dict(),
                          "margins": margins(res, options.limits)})
            if comm.rank == 0:
                rows = [list(r.values()) for r in res.increments]
                header = list(res.increments[0]) if res.increments else ["load_factor"]
                atomic_write_csv(Path(out) / f"posture_{pl.index}.csv", header, rows)
        # a posture stopped by the time budget stays open (--resume continues it)
        open_ = res is not None and res.error.startswith(TIMED_OUT)
        interrupted = interrupted or open_
        if comm.rank == 0 and not open_:
            atomic_write_json(cases / f"{name}.json",
                              {"complete": True, "index": pl.index, "entry": entry,
                               "increments": res.increments if res is not None else []})
            remove_states(cases, name)
        results.append(res)
        summary["postures"].append(entry)
        log.info("posture %d done", pl.index)
    first = summary["postures"][0]
    summary["loads"] = {lv: {k: first["loads"][lv][k]
                             for k in ("compression_N", "shear_N", "moment_Nm")}
                        for lv in LEVELS}
    if fe:
        summary["idp_MPa"] = first["idp_MPa"]
        summary["sectors"] = first["sectors"]
        summary["margins"] = first["margins"]
        summary["converged"] = all(p["converged"] for p in summary["postures"])
    summary["limits"] = {"niosh_N": {"action_limit": postures[0]["L5-S1"].limits.action_limit_N,
                                     "maximum_permissible_limit":
                                         postures[0]["L5-S1"].limits.maximum_permissible_limit_N},
                         "tissue": dataclasses.asdict(options.limits),
                         "sources": {f.name: f.metadata.get("source", "")
                                     for f in dataclasses.fields(options.limits)}}
    summary["options"] = {"axial_moment_cap_Nm": options.axial_moment_cap_Nm}
    mesh = (previous or {}).get("mesh")  # all postures kept: the model was not built
    if model is not None:
        mesh = {"dofs": model.dofs, "refine": model.seg.refine,
                "setup_seconds": model.setup_seconds,
                "idp_swollen_MPa": model.idp_swollen}
    summary["seconds"] = time.perf_counter() - start
    summary["provenance"] = provenance(config, mesh=mesh, comm=comm)
    if comm.rank == 0:
        atomic_write_json(Path(out) / "summary.json", summary)
        if not interrupted:
            atomic_write_json(cases / "lifting.json", {"params": run_params, "complete": True,
                                                       "mesh": mesh})
            remove_states(cases, "swelling")
        header = ["posture", "kind", "trunk_flexion_deg", "load_distance_mm", "level",
                  "compression_N", "shear_N", "moment_Nm", "idp_MPa", "fibre_stretch_max",
                  "converged", "load_factor"]
        rows = []
        for p in summary["postures"]:
            for lv in LEVELS:
                peak = max((s["fibre_stretch"] for s in p.get("sectors", {}).get(lv, {}).values()),
                           default=float("nan"))
                rows.append([p["index"], p["posture"].get("kind", ""),
                             p["posture"].get("trunk_flexion_deg", 0.0), p["load_distance_mm"],
                             lv, p["loads"][lv]["compression_N"], p["loads"][lv]["shear_N"],
                             p["loads"][lv]["moment_Nm"], p.get("idp_MPa", {}).get(lv, ""),
                             peak, p.get("converged", ""), p.get("load_factor", "")])
        atomic_write_csv(Path(out) / "postures.csv", header, rows)
        try:
            plot_posture(task, postures, Path(out) / "posture.png")
            if fe:
                plot_sectors(summary, Path(out) / "sectors.png", options.limits)
        except Exception as exc:  # figures must not lose the numbers
            log.warning("figures not written: %s", exc)
    comm.Barrier()
    return summary


def _after_mark(posture: int, mark: int) -> None:
    """Called once the state of a posture's mark is on disk (a hook for tests of interruption)."""


def _run_params(task: Task, config: Any, fe: bool, options: LiftingOptions,
                params: LoadModelParameters | None, marks: Sequence[float] | None
                ) -> dict[str, Any]:
    """What defines a lifting run (checked on --resume), as JSON-ready values."""
    import json

    from spinefem.study.runner import config_sha256

    record = {"task": task.to_dict(), "fe": bool(fe), "options": dataclasses.asdict(options),
              "load_model": dataclasses.asdict(params or LoadModelParameters()),
              "marks": None if marks is None else list(marks),
              "config_sha256": config_sha256(config)}
    return json.loads(json.dumps(record, default=str))


def _stored_postures(cases: Any, run_params: dict[str, Any], resume: bool, comm: MPI.Comm
                     ) -> tuple[dict[int, dict[str, Any]], dict[str, Any] | None]:
    """The posture records of the run in ``cases`` to keep or continue, and its run record.

    Collective. Without ``resume`` the earlier records and states are removed and the run
    record is written. With it, a run record of other options or another configuration is an
    InputError (every rank), raised before any file changes.
    """
    import json

    from spinefem.io.outputs import atomic_write_json
    from spinefem.study.runner import (
        check_resume_params,
        on_root,
        remove_states,
        remove_temporaries,
    )

    def check() -> tuple[dict[int, Any], Any]:
        cases.mkdir(exist_ok=True)
        run_file = cases / "lifting.json"
        previous = json.loads(run_file.read_text()) if resume and run_file.exists() else None
        stored: dict[int, Any] = {}
        if previous is not None:
            check_resume_params(run_file, previous.get("params"), run_params)
        if resume:
            remove_temporaries(cases.parent, cases)
        if previous is not None:
            for path in sorted(cases.glob("posture_*.json")):
                data = json.loads(path.read_text())
                stored[int(data["index"])] = data
        else:
            for path in cases.glob("posture_*.json"):
                path.unlink()
            remove_states(cases, "posture_*")
            remove_states(cases, "swelling")
            atomic_write_json(run_file, {"params": run_params, "complete": False})
        return stored, previous

    return on_root(comm, check)


def plot_posture(task: Task, postures: Sequence[PostureLoads], path: Any) -> None:
    """Sagittal sketch of each posture: trunk line, load, and the L5-S1 forces (arrows)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from spinefem.occupational.loadmodel import Anthropometry, rotation

    a = Anthropometry()
    h = task.worker.stature_mm
    n = len(postures)
    fig, axes = plt.subplots(1, n, figsize=(max(4.2 * n, 5.0), 4.8), squeeze=False)
    for ax, pl in zip(axes[0], postures, strict=True):
        p = pl.posture
        rt = rotation(p.trunk_flexion_deg, p.lateral_lean_deg, p.twist_deg)
        top = rt @ np.array([0.0, 0.0, a.l5_height_mm + a.spine_length * h])
        head = rt @ np.array([0.0, 0.0, a.l5_height_mm + a.spine_length * h
                              + (a.head_com_height - a.shoulder_height) * h])
        ax.plot([0, top[0]], [0, top[2]], "k-", lw=4, label="trunk L5-S1 to C7-T1")
        ax.plot(head[0], head[2], "ko", ms=14, mfc="w")
        ax.plot([0, -60, 60, 0], [0, -500, -500, 0], color="0.7", lw=2)  # pelvis and legs
        lv = pl["L5-S1"]
        if task.load.mass_kg > 0:
            d = pl.load_distance_mm
            zl = top[2] if task.load.hold in ("shoulder", "back") else min(top[2] - 450.0, 0)
            ax.plot(d, zl, "s", color="tab:brown", ms=12, label=f"load {task.load.mass_kg:g} kg")
        e1, e3 = lv.frame[:, 0], lv.frame[:, 2]
        scale = 0.04  # mm per N
        c, s = lv.compression_N, lv.shear_N
        ax.annotate("", xy=(0, 0), xytext=(c * scale * e3[0], c * scale * e3[2]),
                    arrowprops={"arrowstyle": "->", "color": "tab:red", "lw": 2})
        ax.annotate("", xy=(0, 0), xytext=(-s * scale * e1[0], -s * scale * e1[2]),
                    arrowprops={"arrowstyle": "->", "color": "tab:blue", "lw": 2})
        ax.text(0.02, 0.02, f"L5-S1: C = {c:.0f} N\nS = {s:.0f} N\nM = "
                f"{np.linalg.norm(lv.moment_Nmm) / 1000:.0f} N*m", transform=ax.transAxes,
                fontsize=8, va="bottom")
        ax.set_title(f"{p.kind}, trunk {p.trunk_flexion_deg:g} deg", fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlim(-500, 900)
        ax.set_ylim(-550, 900)
        ax.set_xlabel("anterior (mm)")
    axes[0][0].set_ylabel("up (mm)")
    axes[0][0].legend(fontsize=7, loc="upper left")
    fig.suptitle(f"{task.name or 'task'}\ncompression (red), AP shear (blue) on L5-S1",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_sectors(summary: dict[str, Any], path: Any, limits: TissueLimits) -> None:
    """Bar charts by sector (first posture): peak fibre stretch and fibre stress per level."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sectors = summary["sectors"]
    names = list(next(iter(sectors.values())))
    x = np.arange(len(names))
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for k, lv in enumerate(LEVELS):
        w = 0.38
        vals = [sectors[lv][s] for s in names]
        axes[0].bar(x + (k - 0.5) * w, [v["fibre_stretch"] - 1 for v in vals], w, label=lv)
        axes[1].bar(x + (k - 0.5) * w, [v["fibre_stress_MPa"] for v in vals], w, label=lv)
        axes[2].bar(x + (k - 0.5) * w, [v["von_mises_MPa"] for v in vals], w, label=lv)
    axes[0].axhline(limits.fibre_failure_stretch - 1, color="r", ls="--",
                    label="failure strain (screening)")
    axes[1].axhline(limits.lamella_strength_MPa, color="r", ls="--",
                    label="weakest lamella strength")
    for ax, t in zip(axes, ("peak fibre strain (stretch - 1)", "peak fibre stress (MPa)",
                            "peak von Mises (MPa)"), strict=True):
        ax.set_xticks(x, names, rotation=30, fontsize=8)
        ax.set_title(t, fontsize=9)
        ax.legend(fontsize=7)
    idp = summary.get("idp_MPa", {})
    fig.suptitle(f"{summary['task'].get('name', '')}: IDP " + ", ".join(
        f"{k} {v:.2f} MPa" for k, v in idp.items())
        + ("" if summary.get("converged", True) else "  (NOT CONVERGED: partial load)"),
        fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def study_main(canonical: str, argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Command line of the ``studies/`` scripts: one canonical task to ``--out``.

    Options: ``--config FILE``, ``--out DIR`` (default results/lifting/<task>), ``--no-fe``,
    ``--force``, ``--resume``, ``--axial-moment-cap-Nm``, ``--max-minutes``.
    """
    import argparse

    from spinefem.config import load_config
    from spinefem.logs import setup_logging

    parser = argparse.ArgumentParser(description=f"lifting study: canonical task {canonical}")
    parser.add_argument("--config", default=None)
    parser.add_argument("--out", default=f"results/lifting/{canonical}")
    parser.add_argument("--fe", action=argparse.BooleanOptionalAction, default=True)
    parser.add_argument("--force", action="store_true")
    parser.add_argument("--resume", action="store_true",
                        help="continue the run in --out (see spinefem lifting --help)")
    parser.add_argument("--axial-moment-cap-Nm", type=float, default=10.0)
    parser.add_argument("--max-minutes", type=float, default=None,
                        help="wall-time budget; a ramp still running then stops and is "
                             "reported at its last converged load fraction")
    args = parser.parse_args(argv)
    setup_logging()
    task = Task.canonical(canonical)
    return run_task(task, args.out, config=load_config(args.config), fe=args.fe,
                    options=LiftingOptions(axial_moment_cap_Nm=args.axial_moment_cap_Nm),
                    force=args.force, resume=args.resume,
                    max_seconds=None if args.max_minutes is None else 60.0 * args.max_minutes)
