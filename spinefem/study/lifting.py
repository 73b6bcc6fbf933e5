"""The lifting study: a task's postures on the swollen FE segment, resumable.

The load model (:mod:`spinefem.occupational.loadmodel`) gives each posture's disc loads; the FE
model (:class:`spinefem.occupational.lifting.LiftingModel`, on all ranks) is swollen once and
ramps every posture from the swollen state. ``DIR/cases`` holds the run record
``lifting.json`` (what defines the run: its ``params``), one record per posture
(:class:`PostureRecord`), the swollen state and the state of the last mark of the posture
being solved.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mpi4py import MPI

from spinefem.occupational.lifting import (
    LEVELS,
    MARKS,
    TIMED_OUT,
    LiftingModel,
    LiftingOptions,
    PostureResult,
    load_model_summary,
    margins,
)
from spinefem.occupational.loadmodel import LoadModelParameters, PostureLoads, loads_for_task
from spinefem.occupational.task import Task
from spinefem.plots.lifting import plot_posture, plot_sectors
from spinefem.study.base import Run, Study
from spinefem.study.store import CaseStore

log = logging.getLogger(__name__)

__all__ = ["LiftingStudy", "PostureRecord", "RunRecord", "run_task"]

#: the name of the run record in DIR/cases
RUN_RECORD = "lifting"


@dataclass(frozen=True)
class PostureRecord:
    """The record of one posture, as ``DIR/cases/posture_<i>.json`` holds it.

    While the ramp runs (``complete`` false): ``resume``, where the state of its last mark is
    (``state_dir``, ``mark``, then the ramp's ``load_factor``, ``increments`` and
    ``iterations`` so far). Once complete (converged or not): the posture's summary ``entry``
    and its ``increments`` (the rows of ``posture_<i>.csv``).
    """

    index: int
    complete: bool
    resume: dict[str, Any] | None = None
    entry: dict[str, Any] | None = None
    increments: tuple[dict[str, Any], ...] = ()

    def to_json(self) -> dict[str, Any]:
        """The record as written (the keys in the order of the file)."""
        if not self.complete:
            return {"complete": False, "index": self.index, "resume": self.resume}
        return {"complete": True, "index": self.index, "entry": self.entry,
                "increments": list(self.increments)}


@dataclass(frozen=True)
class RunRecord:
    """The run record ``DIR/cases/lifting.json``.

    What defines the run, whether it completed, and (once complete) the model's mesh,
    reported by a resumed run that builds no model.
    """

    params: Mapping[str, Any]
    complete: bool
    mesh: dict[str, Any] | None = None

    def to_json(self) -> dict[str, Any]:
        """The record as written."""
        out: dict[str, Any] = {"params": self.params, "complete": self.complete}
        if self.complete:
            out["mesh"] = self.mesh
        return out


def _posture_csv(path: Path, increments: Sequence[Mapping[str, Any]]) -> None:
    """``posture_<i>.csv``: every increment of a posture's ramp (rank 0)."""
    from spinefem.io.outputs import atomic_write_csv

    atomic_write_csv(path, list(increments[0]) if increments else ["load_factor"],
                     [list(r.values()) for r in increments])


@dataclass
class LiftingStudy(Study):
    """A task's postures: the load model, then (``fe``) the FE segment (``spinefem lifting``).

    ``model``: a built :class:`LiftingModel` to reuse (its configuration is the run's, and
    ``options`` should be its options); ``max_seconds``: wall-time budget from the start of
    the run: a ramp still running then stops at its last converged increment and is reported
    as not converged (``error`` says so); the posture stays open, and ``--resume`` continues
    it.
    """

    task: Task
    config: Any = None
    fe: bool = True
    options: LiftingOptions = field(default_factory=LiftingOptions)
    load_params: LoadModelParameters | None = None
    model: LiftingModel | None = None
    max_seconds: float | None = None
    summary: dict[str, Any] = field(default_factory=dict)
    #: the postures of the task (load model), their FE results (None: kept, or no FE)
    postures: list[PostureLoads] = field(default_factory=list)
    results: list[PostureResult | None] = field(default_factory=list)
    _entries: list[dict[str, Any]] = field(default_factory=list, repr=False)
    _deadline: float | None = field(default=None, repr=False)
    _previous: dict[str, Any] | None = field(default=None, repr=False)
    _interrupted: bool = field(default=False, repr=False)
    _mesh: dict[str, Any] | None = field(default=None, repr=False)
    _store: CaseStore | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.model is not None:
            self.config = self.model.config
        elif self.config is None:
            from spinefem.config import load_config

            self.config = load_config()

    @property
    def params(self) -> dict[str, Any]:
        """What defines a lifting run (checked on --resume), as JSON-ready values."""
        import json

        from spinefem.study.store import config_sha256

        marks = self.model.marks if self.model is not None else MARKS if self.fe else None
        record = {"task": self.task.to_dict(), "fe": bool(self.fe),
                  "options": dataclasses.asdict(self.options),
                  "load_model": dataclasses.asdict(self.load_params or LoadModelParameters()),
                  "marks": None if marks is None else list(marks),
                  "config_sha256": config_sha256(self.config)}
        return json.loads(json.dumps(record, default=str))

    def case_names(self) -> list[str]:
        """One record per posture of the task."""
        return [f"posture_{pl.index}" for pl in self.postures]

    # -------------------------------------------------------------- the run directory
    def open(self, out: str | Path | None, force: bool, resume: bool, comm: Any) -> Run:
        """Prepare ``out`` and check or start the run record (collective on ``comm``).

        Without ``resume`` (or without a run record to resume) the earlier posture records and
        states are removed and the run record is written. With it, a run record of other
        options or another configuration is an InputError (every rank), raised before any file
        changes; then the posture records are read (complete: kept; interrupted with a saved
        mark: continued).
        """
        import time

        from spinefem.errors import InputError
        from spinefem.io.outputs import prepare_output_dir
        from spinefem.study.runner import on_root

        if out is None:
            raise InputError("lifting: --out is required")
        path = prepare_output_dir(out, force=force, resume=resume, comm=comm)
        self._deadline = None if self.max_seconds is None else \
            time.time() + float(self.max_seconds)
        self.postures = loads_for_task(self.task, self.load_params)
        store = CaseStore(path / "cases", self.params, comm)

        def check() -> tuple[dict, dict, dict | None]:
            assert store.directory is not None
            store.directory.mkdir(exist_ok=True)
            previous = store.read(RUN_RECORD) if resume else None
            if resume:
                store.remove_temporaries()
            if previous is not None:
                return (*store.read_cases(self.case_names(), check=False), previous)
            store.remove_records("posture_*")
            store.remove_states("posture_*")
            store.remove_states("swelling")
            store.write(RUN_RECORD, RunRecord(store.params, False))
            return {}, {}, None

        done, partial, self._previous = on_root(comm, check)
        self._store = store
        return Run(path, force, resume, comm, store, done, partial)

    # -------------------------------------------------------------- the postures
    def solve(self, run: Run) -> None:
        """Every posture in order: kept, or solved (continued) on the FE model."""
        path, cases = run.path, run.store.directory
        assert path is not None and cases is not None
        todo = [n for n in self.case_names() if n not in run.done]
        if self.fe and self.model is None and todo:
            self.model = LiftingModel(self.config, comm=run.comm, options=self.options,
                                      swollen=cases / "swelling.state")
        self._entries, self.results, self._interrupted = [], [], False
        for pl in self.postures:
            name = f"posture_{pl.index}"
            if name in run.done:
                entry = run.done[name]["entry"]
                if self.fe and run.comm.rank == 0:
                    _posture_csv(path / f"{name}.csv", run.done[name]["increments"])
                self._entries.append(entry)
                log.info("posture %d kept from the earlier run", pl.index)
                continue
            res = self._posture(pl, run) if self.fe else None
            entry = self._entry(pl, res)
            # a posture stopped by the time budget stays open (--resume continues it)
            open_ = res is not None and res.error.startswith(TIMED_OUT)
            self._interrupted = self._interrupted or open_
            if not open_:
                run.store.complete(name, PostureRecord(
                    pl.index, True, entry=entry,
                    increments=tuple(res.increments) if res is not None else ()))
            self.results.append(res)
            self._entries.append(entry)
            log.info("posture %d done", pl.index)

    def _posture(self, pl: PostureLoads, run: Run) -> PostureResult:
        """Ramp one posture on the FE model, saving its marks; write its CSV (rank 0)."""
        name = f"posture_{pl.index}"
        store, model, path = run.store, self.model, run.path
        assert model is not None and store.directory is not None and path is not None
        partial = run.partial.get(name)
        resume_from = None
        if partial is not None:
            resume_from = {**partial["resume"],
                           "state_dir": store.directory / partial["resume"]["state_dir"]}

        def save(k: int, progress: dict[str, Any]) -> None:
            store.save_mark(model.seg, name, k, PostureRecord(
                pl.index, False, resume={"state_dir": CaseStore.state_name(name, k), "mark": k,
                                         **progress}))

        res = model.run_posture(pl, deadline=self._deadline, on_mark=save, resume=resume_from,
                                callback=self.tap_fields(model.seg, name, None, "load_factor",
                                                         lambda row: row["load_factor"]))
        self.close_fields(name)
        if run.comm.rank == 0:
            _posture_csv(path / f"{name}.csv", res.increments)
        return res

    def _entry(self, pl: PostureLoads, res: PostureResult | None) -> dict[str, Any]:
        """The summary entry of a posture: its loads, and its FE results if any."""
        entry: dict[str, Any] = {"index": pl.index, "posture": pl.to_dict()["posture"],
                                 "load_distance_mm": pl.load_distance_mm,
                                 "loads": load_model_summary(pl)}
        if res is not None:
            entry.update({"converged": res.converged, "load_factor": res.load_factor,
                          "error": res.error, "seconds": res.seconds,
                          "iterations": res.iterations, "idp_MPa": res.idp_MPa,
                          "sectors": res.sectors,
                          "annulus_surface_strain_pct": res.surface_strain_pct,
                          "ligaments_N": {
                              k: v["force_N"] for k, v in res.ligaments.items()},
                          "ligaments": res.ligaments,
                          "facets_N": {k: v["force_N"] for k, v in res.facets.items()},
                          "level_rotation_deg": res.level_rotation_deg,
                          "applied": res.applied.to_dict(),
                          "margins": margins(res, self.options.limits)})
        return entry

    # -------------------------------------------------------------- results
    def collect(self, wall: float, ranks: int) -> None:
        """The summary: every posture's entry, the first one's values, limits, provenance."""
        from spinefem.io.outputs import provenance

        summary: dict[str, Any] = {"task": self.task.to_dict(), "fe": bool(self.fe),
                                   "postures": self._entries}
        first = self._entries[0]
        summary["loads"] = {lv: {k: first["loads"][lv][k]
                                 for k in ("compression_N", "shear_N", "moment_Nm")}
                            for lv in LEVELS}
        if self.fe:
            summary["idp_MPa"] = first["idp_MPa"]
            summary["sectors"] = first["sectors"]
            summary["annulus_surface_strain_pct"] = first.get("annulus_surface_strain_pct", {})
            summary["ligaments"] = first.get("ligaments", {})
            summary["margins"] = first["margins"]
            summary["converged"] = all(p["converged"] for p in self._entries)
        limits = self.postures[0]["L5-S1"].limits
        summary["limits"] = {"niosh_N": {"action_limit": limits.action_limit_N,
                                         "maximum_permissible_limit":
                                             limits.maximum_permissible_limit_N},
                             "tissue": dataclasses.asdict(self.options.limits),
                             "sources": {f.name: f.metadata.get("source", "")
                                         for f in dataclasses.fields(self.options.limits)}}
        summary["options"] = {"axial_moment_cap_Nm": self.options.axial_moment_cap_Nm}
        self._mesh = (self._previous or {}).get("mesh")  # all kept: the model was not built
        if self.model is not None:
            self._mesh = {"dofs": self.model.dofs, "refine": self.model.seg.refine,
                          "setup_seconds": self.model.setup_seconds,
                          "idp_swollen_MPa": self.model.idp_swollen}
        summary["seconds"] = wall
        summary["provenance"] = provenance(self.config, mesh=self._mesh,
                                           comm=None if self._store is None else self._store.comm)
        self.summary = summary

    def rows(self) -> tuple[list[str], list[list[Any]]]:
        """The rows of ``postures.csv``: one per posture and level."""
        header = ["posture", "kind", "trunk_flexion_deg", "load_distance_mm", "level",
                  "compression_N", "shear_N", "moment_Nm", "idp_MPa", "fibre_stretch_max",
                  "fibre_stretch_p95", "converged", "load_factor"]
        rows = []
        for p in self.summary["postures"]:
            for lv in LEVELS:
                secs = p.get("sectors", {}).get(lv, {}).values()
                peak = max((s["fibre_stretch"] for s in secs), default=float("nan"))
                p95 = max((s.get("fibre_stretch_p95", float("nan")) for s in secs),
                          default=float("nan"))
                rows.append([p["index"], p["posture"].get("kind", ""),
                             p["posture"].get("trunk_flexion_deg", 0.0), p["load_distance_mm"],
                             lv, p["loads"][lv]["compression_N"], p["loads"][lv]["shear_N"],
                             p["loads"][lv]["moment_Nm"], p.get("idp_MPa", {}).get(lv, ""),
                             peak, p95, p.get("converged", ""), p.get("load_factor", "")])
        return header, rows

    def write(self, path: Path) -> None:
        """Write summary.json, postures.csv and the figures (rank 0).

        The run record is marked complete once every posture is (none stopped by the time
        budget), and the swollen state removed.
        """
        from spinefem.io.outputs import atomic_write_csv, atomic_write_json

        atomic_write_json(path / "summary.json", self.summary)
        store = self._store
        if store is not None and not self._interrupted:
            store.write(RUN_RECORD, RunRecord(store.params, True, self._mesh))
            store.remove_states("swelling")
        atomic_write_csv(path / "postures.csv", *self.rows())
        try:
            plot_posture(self.task, self.postures, path / "posture.png")
            if self.fe:
                plot_sectors(self.summary, path / "sectors.png", self.options.limits)
        except Exception as exc:  # figures must not lose the numbers
            log.warning("figures not written: %s", exc)


def run_task(task: Task, out: Any, config: Any = None, comm: MPI.Comm = MPI.COMM_WORLD,
             fe: bool = True, options: LiftingOptions | None = None,
             params: LoadModelParameters | None = None, force: bool = False,
             model: LiftingModel | None = None,
             max_seconds: float | None = None, resume: bool = False,
             fields: bool = False) -> dict[str, Any]:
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
    uninterrupted run. Once every posture is complete the states are removed. ``fields``:
    each posture solved writes its fields, ``out/fields/posture_<i>.bp`` (time: the load
    fraction; :mod:`spinefem.io.fields`).
    """
    options = options or (model.options if model is not None else LiftingOptions())
    study = LiftingStudy(task, config=config, fe=fe, options=options, load_params=params,
                         model=model, max_seconds=max_seconds)
    return study.run(out, force=force, resume=resume, comm=comm, fields=fields)
