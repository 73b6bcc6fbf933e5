"""Range-of-motion post-processing: ROM at a moment, neutral zone, tables and figures.

Neutral zone of an elastic model (no hysteresis): the rotation at which the elastic zone of the
curve, extended linearly, reaches zero moment (the bilinear definition of Smit et al. 1997,
Clin Biomech 12:39). The elastic zone is taken as the converged points with moment >= 50 % of
the peak (to a relative 1e-9, so that a mark at half the peak always counts); a linear
least-squares fit M = k (phi - nz) gives nz >= 0. The flexion-extension neutral zone is the sum
of the flexion and extension values (as experiments report it), and
similarly for both sides of lateral bending and of axial rotation.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spinefem.io.experiments import RomPoint

log = logging.getLogger(__name__)

__all__ = ["RomCurve", "RomStudy", "mirrored_case", "neutral_zone", "plot_rom", "rom_table",
           "rotation_at"]

#: Pairs of directions that form one neutral zone as experiments report it.
NZ_PAIRS = {"flexion_extension": ("flexion", "extension"),
            "lateral_bending": ("lateral_bending_left", "lateral_bending_right"),
            "axial_rotation": ("axial_rotation_left", "axial_rotation_right")}


@dataclass
class RomCurve:
    """A moment-rotation curve of one level in one direction (converged increments only)."""

    level: str
    direction: str
    stage: str
    moment_Nm: list[float] = field(default_factory=list)
    rotation_deg: list[float] = field(default_factory=list)
    coupled_deg: list[tuple[float, float, float]] = field(default_factory=list)

    def add(self, moment_Nm: float, rotation_deg: float,
            coupled_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        """Append a converged increment."""
        self.moment_Nm.append(float(moment_Nm))
        self.rotation_deg.append(float(rotation_deg))
        self.coupled_deg.append(tuple(float(c) for c in coupled_deg))

    @property
    def rom_deg(self) -> float:
        """Rotation at the peak moment."""
        return self.rotation_deg[int(np.argmax(np.abs(self.moment_Nm)))]


def rotation_at(moments: Sequence[float], rotations: Sequence[float], moment: float) -> float:
    """Rotation at ``moment`` by linear interpolation of a monotone curve (NaN outside)."""
    m = np.concatenate([[0.0], np.abs(np.asarray(moments, float))])
    r = np.concatenate([[0.0], np.asarray(rotations, float)])
    order = np.argsort(m)
    m, r = m[order], r[order]
    if moment < m[0] or moment > m[-1] + 1e-9:
        return float("nan")
    return float(np.interp(moment, m, r))


def neutral_zone(moments: Sequence[float], rotations: Sequence[float]) -> float:
    """Neutral zone (deg) of one branch of a curve, by the bilinear definition above."""
    m = np.abs(np.asarray(moments, float))
    r = np.asarray(rotations, float)
    if m.size < 2:
        return float("nan")
    # a point at exactly half the peak (a ramp's mark) counts whatever its round-off
    mask = m >= 0.5 * m.max() * (1.0 - 1e-9)
    if mask.sum() < 2:
        mask = np.argsort(m)[-2:]
    k, c = np.polyfit(r[mask], m[mask], 1)
    if k <= 0:
        return float("nan")
    return float(max(-c / k, 0.0))


def rom_table(curves: Sequence[RomCurve]) -> tuple[list[str], list[list[object]]]:
    """The rows of ``rom.csv``: one per converged increment and level."""
    header = ["level", "direction", "stage", "moment_Nm", "rotation_deg",
              "coupled_x_deg", "coupled_y_deg", "coupled_z_deg"]
    rows = []
    for c in curves:
        for m, r, cp in zip(c.moment_Nm, c.rotation_deg, c.coupled_deg, strict=True):
            rows.append([c.level, c.direction, c.stage, m, r, *cp])
    return header, rows


def summary_rom(curves: Sequence[RomCurve]) -> tuple[dict, dict]:
    """ROM at the peak and neutral zones, keyed by level then direction (or NZ pair)."""
    rom: dict[str, dict[str, float]] = {}
    nz_branch: dict[str, dict[str, float]] = {}
    for c in curves:
        rom.setdefault(c.level, {})[c.direction] = c.rom_deg
        nz_branch.setdefault(c.level, {})[c.direction] = neutral_zone(c.moment_Nm,
                                                                      c.rotation_deg)
    nz: dict[str, dict[str, float]] = {}
    for level, branches in nz_branch.items():
        for name, pair in NZ_PAIRS.items():
            present = [abs(branches[d]) for d in pair if d in branches]
            if present:
                nz.setdefault(level, {})[name] = float(sum(present))
        nz[level]["by_direction"] = branches
    return rom, nz


def plot_rom(curves: Sequence[RomCurve], experiments: Sequence[RomPoint], path: str | Path,
             title: str = "") -> None:
    """Moment-rotation curves of the model beside the experimental points, with sources.

    A level without any experimental point says so under the panels (and what to add).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from spinefem.io.experiments import missing_rom_note

    levels = sorted({c.level for c in curves})
    directions = [d for d in ("flexion", "extension", "lateral_bending_left",
                              "lateral_bending_right", "axial_rotation_left",
                              "axial_rotation_right") if any(c.direction == d for c in curves)]
    fig, axes = plt.subplots(len(levels), max(len(directions), 1), squeeze=False,
                             figsize=(3.2 * max(len(directions), 1), 3.0 * len(levels)))
    for i, level in enumerate(levels):
        for j, direction in enumerate(directions):
            ax = axes[i][j]
            for c in curves:
                if c.level == level and c.direction == direction:
                    ax.plot(np.concatenate([[0.0], c.rotation_deg]),
                            np.concatenate([[0.0], np.abs(c.moment_Nm)]), "-o", ms=3,
                            label=f"spinefem ({c.stage})")
            for source in sorted({p.source for p in experiments}):
                pts = [p for p in experiments if p.level == level and p.direction == direction
                       and p.source == source]
                if pts:
                    ax.plot([p.rotation_deg for p in pts], [p.moment_Nm for p in pts], "s",
                            mfc="none", label=f"exp.: {source}")
            ax.set_title(f"{level} {direction.replace('_', ' ')}", fontsize=9)
            ax.set_xlabel("rotation (deg)")
            ax.set_ylabel("moment (N m)")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=6)
    notes = [missing_rom_note(level) for level in levels
             if not any(p.level == level for p in experiments)]
    if title:
        fig.suptitle(title, fontsize=10)
    if notes:
        fig.text(0.01, 0.01, "\n".join(notes), fontsize=7, va="bottom")
    fig.tight_layout(rect=(0.0, 0.05 * len(notes) / len(levels), 1.0, 1.0))
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ------------------------------------------------------------------------------------------------
# The study: swelling, then one ramp per direction, cases spread over the ranks.


def mirrored_case(case: dict[str, Any]) -> dict[str, Any]:
    """The case of the mirror direction, by reflecting every state of a solved ``case``.

    Its ``states`` and ``swelling`` are :func:`spinefem.mechanics.symmetry.mirror_state` of the
    source's;
    ``mirrored_from`` names the source direction; no Newton iterations, no solver timings.
    """
    from spinefem.mechanics.symmetry import mirror_direction, mirror_state

    source = case["direction"]
    out = {k: v for k, v in case.items() if k not in ("timings",)}
    out.update(direction=mirror_direction(source), complete=True, mirrored_from=source,
               states=[mirror_state(s) for s in case["states"]],
               swelling=mirror_state(case["swelling"]) if case.get("swelling") else
               case.get("swelling"),
               newton_iterations=0, seconds=0.0, timings={})
    return out


class _PeakReached(Exception):
    """Raised from a rotation-control callback once the peak moment is reached."""


@dataclass
class RomStudy:
    """A range-of-motion study (see ``spinefem rom --help``).

    Each direction is one case: a model on its own group of ranks, swollen once per group, and
    brought back to the swollen neutral state before its next direction.

    ``mirror``: when both sides of a left/right pair are requested, solve the first one named
    and derive the other by the mid-sagittal reflection (:mod:`spinefem.mechanics.symmetry`),
    provided
    the built model is verified mirror-symmetric (each case that solves checks its group's
    model once); if any group finds it is not, the other sides are solved as well. A derived
    case carries ``"mirrored_from": SOURCE``; the summary lists them under ``"mirrored"``.
    """

    config: Any
    segment: str = "L4-S1"
    stage: str = "intact"
    directions: Sequence[str] = ("flexion", "extension", "lateral_bending_left",
                                 "lateral_bending_right", "axial_rotation_left",
                                 "axial_rotation_right")
    moment_Nm: float = 10.0
    control: str = "moment"
    max_rotation_deg: float = 20.0
    refine: int | None = None
    swelling_dT: float | None = None
    experiments: Sequence[RomPoint] = ()
    mirror: bool = True
    curves: list[RomCurve] = field(default_factory=list)
    summary: dict[str, Any] = field(default_factory=dict)
    #: incomplete cases found by ``run(resume=True)`` that saved a state (by direction)
    _partial: dict[str, dict] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        from spinefem.errors import InputError
        from spinefem.names import (
            parse_directions,
            parse_stage,
            parse_swelling_dT,
            segment_levels,
        )

        parse_stage(self.stage)
        segment_levels(self.segment)
        self.directions = parse_directions(list(self.directions))
        if not 0 < self.moment_Nm <= 50:
            raise InputError(f"--moment-Nm {self.moment_Nm:g} is out of range (0, 50] N*m")
        if self.control not in ("moment", "rotation"):
            raise InputError(f"--control {self.control!r} must be moment or rotation")
        if not 0 < self.max_rotation_deg <= 45:
            raise InputError(f"--max-rotation-deg {self.max_rotation_deg:g} is out of range "
                             "(0, 45] deg")
        parse_swelling_dT(self.swelling_dT)

    @property
    def params(self) -> dict[str, Any]:
        """The options and the configuration that define a direction's case (checked on --resume).

        Not the directions (a case is one of them), ``mirror`` (:meth:`run` solves a derived case
        again under --no-mirror) or the experiments (only plotted); ``max_rotation_deg`` only
        under rotation control, the only one it changes.
        """
        from spinefem.study.runner import config_sha256

        return {"segment": self.segment, "stage": self.stage, "moment_Nm": self.moment_Nm,
                "control": self.control,
                "max_rotation_deg": self.max_rotation_deg if self.control == "rotation" else None,
                "refine": self.refine, "swelling_dT": self.swelling_dT,
                "config_sha256": config_sha256(self.config)}

    # -------------------------------------------------------------- one direction
    def run_case(self, direction: str, comm: Any, cache: dict, out: Path | None,
                 check_mirror: bool = False) -> dict:
        """Solve one direction on ``comm`` (collective on it) and return its case record.

        ``cache`` is private to the group of ranks: the model is built and swollen on the
        first call and returned to the swollen state for the next ones. With ``out``, the
        case is written to ``out/cases/DIRECTION.json`` as it goes, with the model state at
        each pure-moment mark (for ``run(resume=True)``). ``check_mirror``: also check that
        the model is mirror-symmetric and record it (``mirror_symmetric``, ``mirror_reason``).
        """
        import time

        from spinefem.io.outputs import atomic_write_json
        from spinefem.names import RECORD_MOMENTS_NM, primary_index, ramp_fractions
        from spinefem.segment import Segment
        from spinefem.study.runner import continue_from_mark, remove_states, save_mark_state

        start = time.perf_counter()
        if "segment" not in cache:
            seg = Segment(self.config, segment=self.segment, stage=self.stage, comm=comm,
                          refine=self.refine)
            swell = seg.swell(self.swelling_dT)
            cache.update(segment=seg, neutral=seg.solver.z.copy(), swell=swell[-1].to_dict())
        seg = cache["segment"]
        if check_mirror and "mirror" not in cache:
            from spinefem.mechanics.symmetry import model_is_mirror_symmetric

            cache["mirror"] = model_is_mirror_symmetric(seg)
        cache["neutral"].copy(seg.solver.z)
        seg.solver.restore()
        its0 = seg.solver.total_iterations
        params = self.params
        index, sign = primary_index(direction)
        states: list[dict] = []
        # where the saved state of the last mark is: {"state_dir", "n_states", "progress"}
        saved: dict[str, Any] = {}
        resume = None
        partial = self._partial.get(direction) if out is not None else None
        if partial and self.control == "moment" and partial.get("resume"):
            states, saved, resume = continue_from_mark(seg, partial, out / "cases", direction,
                                                       "direction")

        def progress(state) -> None:
            states.append(state.to_dict())
            mark = (self.control == "moment" and out is not None and seg.progress
                    and seg.progress.get("mark_index") != (saved.get("progress") or {})
                    .get("mark_index"))
            if mark:
                name = f"{direction}.state{seg.progress['mark_index']}"
                save_mark_state(seg, out / "cases" / name)
                saved.update(state_dir=name, n_states=len(states), progress=dict(seg.progress))
            if out is not None and comm.rank == 0:
                atomic_write_json(out / "cases" / f"{direction}.json",
                                  {"direction": direction, "complete": False, "params": params,
                                   "states": states, "resume": dict(saved) or None})
                if mark:  # the record points to the new state: the earlier ones can go
                    remove_states(out / "cases", direction, keep=saved["state_dir"])
            if mark:
                self._after_mark(direction, seg.progress["mark_index"])
            if self.control == "rotation" and sign * state.applied_moment_Nm[index] >= \
                    self.moment_Nm:
                raise _PeakReached

        if self.control == "moment":
            seg.moment(direction, self.moment_Nm, marks=ramp_fractions(self.moment_Nm,
                                                                        RECORD_MOMENTS_NM),
                       callback=progress, resume=resume)
        else:
            try:
                seg.rotation(direction, self.max_rotation_deg,
                             marks=[i / 20 for i in range(1, 20)], callback=progress)
            except _PeakReached:
                pass
        result = {"direction": direction, "complete": True, "params": params, "states": states,
                  "swelling": cache["swell"], "dofs": seg.dofs,
                  "newton_iterations": seg.solver.total_iterations - its0,
                  "increments": len(states), "seconds": time.perf_counter() - start,
                  "timings": seg.solver.timings()}
        if check_mirror:
            result["mirror_symmetric"], result["mirror_reason"] = cache["mirror"]
        if out is not None and comm.rank == 0:
            atomic_write_json(out / "cases" / f"{direction}.json", result)
            remove_states(out / "cases", direction)
        return result

    def _after_mark(self, direction: str, mark_index: int) -> None:
        """Called once the state of a mark is on disk (a hook for tests of interruption)."""

    # -------------------------------------------------------------- the study
    def stored_cases(self, path: Path) -> tuple[dict[str, dict], dict[str, dict]]:
        """The case records in ``path/cases`` to keep and to continue, by direction (rank 0).

        Only the requested directions' records are read. Each must be of :attr:`params`, else an
        InputError (:func:`spinefem.study.runner.check_resume_params`); nothing is written. Kept:
        the
        complete cases (under --no-mirror not the derived ones, which are solved again);
        continued: the incomplete ones that saved a state.
        """
        import json

        from spinefem.study.runner import check_resume_params

        done: dict[str, dict] = {}
        partial: dict[str, dict] = {}
        params = self.params
        for direction in self.directions:
            case = path / "cases" / f"{direction}.json"
            if not case.exists():
                continue
            data = json.loads(case.read_text())
            check_resume_params(case, data.get("params"), params)
            if data.get("complete") and (self.mirror or "mirrored_from" not in data):
                done[direction] = data
            elif not data.get("complete") and data.get("resume"):
                partial[direction] = data
        return done, partial

    def run(self, out: str | Path | None = None, force: bool = False,
            resume: bool = False) -> dict[str, Any]:
        """Run every direction (collective on COMM_WORLD) and write the results to ``out``.

        ``resume``: the complete cases in ``out`` of the same options and configuration are
        kept, an interrupted one continues from its last saved mark, and the temporary files of
        a killed run are removed. Other options or another configuration: an InputError on
        every rank, before any file changes.
        """
        import time

        from mpi4py import MPI

        from spinefem.io.experiments import shipped_rom
        from spinefem.io.outputs import prepare_output_dir
        from spinefem.study.runner import on_root, remove_temporaries

        comm = MPI.COMM_WORLD
        start = time.perf_counter()
        path = None
        done: dict[str, dict] = {}
        self._partial = {}
        if out is not None:
            path = prepare_output_dir(out, force=force, resume=resume, comm=comm)

            def check() -> tuple[dict, dict]:
                (path / "cases").mkdir(exist_ok=True)
                if not resume:
                    return {}, {}
                stored = self.stored_cases(path)
                remove_temporaries(path, path / "cases")
                return stored

            done, self._partial = on_root(comm, check)
        by_dir = self.solve_directions(done, {}, path, comm)
        self._collect([by_dir[d] for d in self.directions], time.perf_counter() - start,
                      comm.size)
        self.summary["mirrored"] = {d: by_dir[d]["mirrored_from"] for d in self.directions
                                    if "mirrored_from" in by_dir[d]}
        exps = [*shipped_rom(self.stage), *self.experiments]
        if path is not None and comm.rank == 0:
            self.write(path, exps)
        comm.barrier()
        return self.summary

    def solve_directions(self, done: dict[str, dict], cache: dict, path: Path | None,
                         comm: Any) -> dict[str, dict]:
        """Every direction's case record: ``done`` kept, the rest solved or reflected.

        The directions not in ``done`` are spread over the ranks of ``comm`` (run_cases); of a
        left/right pair one side is solved and the other reflected (:meth:`mirror_plan`) once
        the solved cases report a mirror-symmetric model, otherwise it is solved too. Derived
        cases are written to ``path/cases`` (rank 0) like the solved ones. ``cache`` is handed
        to :meth:`run_case` (the caller may keep the group's model in it).
        """
        from spinefem.io.outputs import atomic_write_json
        from spinefem.study.runner import run_cases

        todo = [d for d in self.directions if d not in done]
        derive = self.mirror_plan(todo, done)
        solve = [d for d in todo if d not in derive]
        check = bool(derive)
        results = run_cases(solve, lambda d, sub: self.run_case(d, sub, cache, path, check),
                            comm=comm)
        by_dir = {**done, **dict(zip(solve, results, strict=True))}
        asymmetric = [r for r in results if r.get("mirror_symmetric") is False]
        if asymmetric:
            log.warning("the model is not mirror-symmetric (%s): solving %s as well",
                        asymmetric[0].get("mirror_reason"), ", ".join(derive))
            rest = list(derive)
            derive = {}
            more = run_cases(rest, lambda d, sub: self.run_case(d, sub, cache, path, True),
                             comm=comm)
            by_dir.update(zip(rest, more, strict=True))
        for target, source in derive.items():
            by_dir[target] = mirrored_case(by_dir[source])
            if path is not None and comm.rank == 0:
                atomic_write_json(path / "cases" / f"{target}.json", by_dir[target])
        return by_dir

    def mirror_plan(self, todo: Sequence[str], done: dict[str, dict]) -> dict[str, str]:
        """The directions of ``todo`` to derive by reflection: {derived: source}.

        Of a pair whose both sides are requested, the side named first is solved (or kept from
        ``done`` if its case recorded a symmetric model) and the other one derived.
        """
        from spinefem.mechanics.symmetry import mirror_direction

        if not self.mirror:
            return {}
        order = list(self.directions)
        derive: dict[str, str] = {}
        for d in todo:
            m = mirror_direction(d)
            if m == d or m not in order or order.index(m) > order.index(d):
                continue
            if m in done and done[m].get("mirror_symmetric") is not True:
                continue  # solved without a symmetry check (or on an asymmetric model)
            derive[d] = m
        return derive

    def _collect(self, results: list[dict], wall: float, ranks: int) -> None:
        from spinefem.io.outputs import provenance
        from spinefem.names import primary_index, segment_levels

        levels = segment_levels(self.segment)[0]
        self.curves = []
        for res in results:
            index, sign = primary_index(res["direction"])
            for level in levels:
                curve = RomCurve(level, res["direction"], self.stage)
                for s in res["states"]:
                    rot = np.asarray(s["level_rotation_deg"][level])
                    coupled = tuple(float(r) if k != index else 0.0 for k, r in enumerate(rot))
                    curve.add(sign * s["applied_moment_Nm"][index], sign * rot[index], coupled)
                self.curves.append(curve)
        rom, nz = summary_rom(self.curves)
        if self.control == "rotation":  # the ROM at the peak moment, interpolated
            for c in self.curves:
                rom[c.level][c.direction] = rotation_at(c.moment_Nm, c.rotation_deg,
                                                        self.moment_Nm)
        first = results[0] if results else {}
        self.summary = {
            "rom_deg": rom, "neutral_zone_deg": nz, "peak_moment_Nm": self.moment_Nm,
            "segment": self.segment, "stage": self.stage, "control": self.control,
            "dofs": first.get("dofs"), "ranks": ranks,
            "newton_iterations": {r["direction"]: r["newton_iterations"] for r in results},
            "increments": {r["direction"]: r["increments"] for r in results},
            "case_seconds": {r["direction"]: round(r["seconds"], 2) for r in results},
            "wall_time_s": round(wall, 2),
            "swelling": {"idp_MPa": first.get("swelling", {}).get("idp_MPa")},
            **provenance(self.config, mesh={"dofs": first.get("dofs"),
                                            "refine": self.refine or self.config.mesh.refine}),
        }

    def write(self, path: Path, experiments: Sequence[RomPoint]) -> None:
        """Write rom.csv, summary.json and rom.png (rank 0)."""
        from spinefem.io.outputs import atomic_write_csv, atomic_write_json

        header, rows = rom_table(self.curves)
        atomic_write_csv(path / "rom.csv", header, rows,
                         comments=[f"spinefem rom: segment {self.segment}, stage {self.stage}, "
                                   f"{self.control} control; see summary.json for provenance",
                                   "moment_Nm: applied moment about the primary axis; "
                                   "rotation_deg: cranial relative to caudal vertebra"])
        atomic_write_json(path / "summary.json", self.summary)
        plot_rom(self.curves, experiments, path / "rom.png",
                 title=f"{self.segment} {self.stage}: spinefem vs experiments")

    def comparison(self) -> list[tuple[str, str, float, float | None, str]]:
        """(level, direction, model ROM, experimental ROM or None, source) at the peak moment."""
        from spinefem.io.experiments import shipped_rom

        exps = [*shipped_rom(self.stage), *self.experiments]
        rows = []
        for level, dirs in self.summary.get("rom_deg", {}).items():
            for direction, value in dirs.items():
                match = [p for p in exps if p.level == level and p.direction == direction
                         and abs(p.moment_Nm - self.moment_Nm) < 1e-9]
                rows.append((level, direction, value, match[0].rotation_deg if match else None,
                             match[0].source if match else ""))
        return rows

    def print_table(self) -> None:
        """Print model against experiment on rank 0."""
        from mpi4py import MPI

        if MPI.COMM_WORLD.rank != 0:
            return
        from rich.console import Console
        from rich.table import Table

        table = Table(title=f"ROM at {self.moment_Nm:g} N*m: {self.segment} {self.stage}")
        for col in ("level", "direction", "model (deg)", "experiment (deg)", "difference"):
            table.add_column(col)
        sources = []
        for level, direction, model, exp, source in self.comparison():
            diff = f"{100 * (model - exp) / exp:+.0f} %" if exp else ""
            if source and source not in sources:
                sources.append(source)
            table.add_row(level, direction, f"{model:.2f}", f"{exp:.2f}" if exp else "-", diff)
        console = Console()
        console.print(table)
        for source in sources:
            console.print(f"experiment: {source}")


def study_main(segment: str, stage: str, description: str,
               argv: Sequence[str] | None = None) -> int:
    """Command line of a thin ROM study script (``studies/fig0*_rom_*.py``).

    Options: ``--out DIR`` (required), ``--config FILE``, ``--force``, ``--refine K``,
    ``--moment-Nm M`` (default 10) and ``--experiments CSV`` (repeatable, for this stage).
    """
    import argparse

    from spinefem.config import load_config
    from spinefem.io.experiments import load_rom_csv

    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--out", required=True)
    parser.add_argument("--config", default=None)
    parser.add_argument("--force", action="store_true")
    parser.add_argument("--refine", type=int, default=None)
    parser.add_argument("--moment-Nm", type=float, default=10.0)
    parser.add_argument("--experiments", action="append", default=[])
    args = parser.parse_args(argv)
    exps = [p for path in args.experiments for p in load_rom_csv(path, stage=stage)]
    study = RomStudy(load_config(args.config), segment=segment, stage=stage,
                     moment_Nm=args.moment_Nm, refine=args.refine, experiments=exps)
    study.run(args.out, force=args.force)
    study.print_table()
    return 0
