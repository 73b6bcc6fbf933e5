"""The range-of-motion study: the swelling pre-step, then a pure-moment ramp per direction.

With ``preload_N`` > 0 an axial follower compression of that many newtons is ramped after the
swelling and held, constant, while the moment ramps (Panjabi et al. 1994 tested L5-S1 with a
100 N preload); the rotations are measured from the preloaded equilibrium.

Each direction is one case (:class:`RomCase`, ``DIR/cases/DIRECTION.json``) on its own group of
ranks; the curves, the ROM at the peak and the neutral zones are those of
:mod:`spinefem.measures.rom`, the figure that of :mod:`spinefem.plots.rom`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from spinefem.io.experiments import RomPoint
from spinefem.measures.rom import (
    RomCurve,
    rom_table,
    rotation_at,
    summary_rom,
)
from spinefem.names import DIRECTIONS
from spinefem.plots.rom import plot_rom
from spinefem.study.base import Run, Study
from spinefem.study.store import CaseStore

log = logging.getLogger(__name__)

__all__ = ["MAX_PRELOAD_N", "RomCase", "RomStudy", "mirrored_case"]

#: The largest axial preload (N) a ROM study accepts.
MAX_PRELOAD_N = 5000.0


# ------------------------------------------------------------------------------------------------
# The record of one direction.


@dataclass(frozen=True)
class RomCase:
    """The record of one direction, as ``DIR/cases/DIRECTION.json`` holds it.

    While the ramp runs (``complete`` false): the ``states`` so far (each
    :meth:`spinefem.segment.State.to_dict`) and ``resume``, where the state of the last
    pure-moment mark is (``state_dir``, ``n_states``, ``progress``) or None. Once complete: the
    swollen state (``swelling``), the solver's counts and times, and, when the case checked
    the model, ``mirror_symmetric`` and ``mirror_reason``; a case derived by reflection names
    its source in ``mirrored_from``; with a preload, ``preloaded``: the state at the end of the
    preload ramp (the neutral position of the moment ramp), with ``disc_force_N``, the force
    (N, test frame) of the disc on the loaded vertebra there.
    """

    direction: str
    complete: bool
    params: Mapping[str, Any]
    states: tuple[dict[str, Any], ...]
    resume: dict[str, Any] | None = None
    swelling: dict[str, Any] | None = None
    dofs: int | None = None
    newton_iterations: int = 0
    increments: int = 0
    seconds: float = 0.0
    timings: dict[str, Any] = field(default_factory=dict)
    mirror_symmetric: bool | None = None
    mirror_reason: str | None = None
    mirrored_from: str | None = None
    preloaded: dict[str, Any] | None = None

    def to_json(self) -> dict[str, Any]:
        """The record as written (the keys in the order of the files)."""
        out: dict[str, Any] = {"direction": self.direction, "complete": self.complete,
                               "params": self.params, "states": list(self.states)}
        if not self.complete:
            out["resume"] = self.resume
            return out
        out.update(swelling=self.swelling, dofs=self.dofs,
                   newton_iterations=self.newton_iterations, increments=self.increments,
                   seconds=self.seconds)
        if self.mirrored_from is None:
            out["timings"] = self.timings
        if self.mirror_symmetric is not None:
            out.update(mirror_symmetric=self.mirror_symmetric, mirror_reason=self.mirror_reason)
        if self.mirrored_from is not None:
            out.update(mirrored_from=self.mirrored_from, timings=self.timings)
        if self.preloaded is not None:
            out["preloaded"] = self.preloaded
        return out

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> RomCase:
        """The record read from its file (or a :class:`RomCase` itself)."""
        if isinstance(data, RomCase):
            return data
        names = {f for f in cls.__dataclass_fields__} - {"states"}
        return cls(states=tuple(data.get("states", ())),
                   **{k: v for k, v in data.items() if k in names})


def mirrored_case(case: RomCase) -> RomCase:
    """The case of the mirror direction, by reflecting every state of a solved ``case``.

    Its ``states`` and ``swelling`` are :func:`spinefem.mechanics.symmetry.mirror_state` of the
    source's; ``mirrored_from`` names the source direction; no Newton iterations, no solver
    timings.
    """
    from dataclasses import replace

    from spinefem.mechanics.symmetry import mirror_direction, mirror_polar, mirror_state

    preloaded = mirror_state(case.preloaded) if case.preloaded else None
    if preloaded and "disc_force_N" in preloaded:
        preloaded["disc_force_N"] = mirror_polar(preloaded["disc_force_N"])
    return replace(case, direction=mirror_direction(case.direction), complete=True,
                   mirrored_from=case.direction,
                   states=tuple(mirror_state(s) for s in case.states),
                   swelling=mirror_state(case.swelling) if case.swelling else case.swelling,
                   preloaded=preloaded,
                   newton_iterations=0, seconds=0.0, timings={})


class _PeakReached(Exception):
    """Raised from a rotation-control callback once the peak moment is reached."""


class _Recorder:
    """The callback of one direction's ramp: every state into the record, a mark's state saved.

    Under moment control each new pure-moment mark saves the model state and points the
    record to it (:meth:`CaseStore.save_mark`); under rotation control the ramp stops once the
    reaction reaches the peak moment.
    """

    def __init__(self, study: RomStudy, seg: Any, store: CaseStore, direction: str,
                 states: list[dict[str, Any]], saved: dict[str, Any]) -> None:
        from spinefem.names import primary_index

        self.study, self.seg, self.store, self.direction = study, seg, store, direction
        self.states, self.saved = states, saved
        self.params = study.params
        self.index, self.sign = primary_index(direction)

    def record(self) -> RomCase:
        """The record of the ramp so far."""
        return RomCase(self.direction, False, self.params, tuple(self.states),
                       resume=dict(self.saved) or None)

    def __call__(self, state: Any) -> None:
        self.states.append(state.to_dict())
        progress = self.seg.progress
        moment = self.study.control == "moment"
        if moment and self.store.active and progress and progress.get("mark_index") != \
                (self.saved.get("progress") or {}).get("mark_index"):
            k = progress["mark_index"]
            self.saved = {"state_dir": CaseStore.state_name(self.direction, k),
                          "n_states": len(self.states), "progress": dict(progress)}
            self.store.save_mark(self.seg, self.direction, k, self.record())
        else:
            self.store.write(self.direction, self.record())
        if not moment and self.sign * state.applied_moment_Nm[self.index] >= \
                self.study.moment_Nm:
            raise _PeakReached


# ------------------------------------------------------------------------------------------------
# The study.


@dataclass
class RomStudy(Study):
    """A range-of-motion study (see ``spinefem rom --help``).

    Each direction is one case: a model on its own group of ranks, swollen once per group, and
    brought back to the swollen neutral state before its next direction.

    ``mirror``: when both sides of a left/right pair are requested, solve the first one named
    and derive the other by the mid-sagittal reflection (:mod:`spinefem.mechanics.symmetry`),
    provided the built model is verified mirror-symmetric (each case that solves checks its
    group's model once); if any group finds it is not, the other sides are solved as well. A
    derived case carries ``"mirrored_from": SOURCE``; the summary lists them under
    ``"mirrored"``.

    ``preload_N``: an axial follower compression (N) ramped after the swelling and held while
    the moment ramps; the rotations are measured from the preloaded equilibrium. 0 (default):
    no preload step at all.
    """

    record_keys: ClassVar[tuple[str, ...]] = ("states",)

    config: Any
    segment: str = "L4-S1"
    stage: str = "intact"
    directions: Sequence[str] = DIRECTIONS
    moment_Nm: float = 10.0
    control: str = "moment"
    max_rotation_deg: float = 20.0
    refine: int | None = None
    swelling_dT: float | None = None
    preload_N: float = 0.0
    experiments: Sequence[RomPoint] = ()
    mirror: bool = True
    curves: list[RomCurve] = field(default_factory=list)
    summary: dict[str, Any] = field(default_factory=dict)
    #: the record of every direction of the last run, by direction
    cases: dict[str, RomCase] = field(default_factory=dict)
    #: incomplete cases found by ``run(resume=True)`` that saved a state (by direction)
    _partial: Mapping[str, dict] = field(default_factory=dict, repr=False)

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
        if not 0 <= self.preload_N <= MAX_PRELOAD_N:
            raise InputError(f"--preload {self.preload_N:g} is out of range "
                             f"[0, {MAX_PRELOAD_N:g}] N (an axial follower compression)")

    @property
    def params(self) -> dict[str, Any]:
        """The options and the configuration that define a direction's case (checked on --resume).

        Not the directions (a case is one of them), ``mirror`` (:meth:`run` solves a derived case
        again under --no-mirror) or the experiments (only plotted); ``max_rotation_deg`` only
        under rotation control, the only one it changes; ``preload_N`` only when there is one
        (so that the records of a run without a preload read the same as before it existed).
        """
        from spinefem.study.store import config_sha256

        return {"segment": self.segment, "stage": self.stage, "moment_Nm": self.moment_Nm,
                "control": self.control,
                "max_rotation_deg": self.max_rotation_deg if self.control == "rotation" else None,
                "refine": self.refine, "swelling_dT": self.swelling_dT,
                **({"preload_N": self.preload_N} if self.preload_N else {}),
                "config_sha256": config_sha256(self.config)}

    def case_names(self) -> list[str]:
        """One case per direction, named after it."""
        return list(self.directions)

    def keep(self, record: dict[str, Any]) -> bool:
        """A complete case is kept, but under --no-mirror not a derived one (solved again)."""
        return self.mirror or "mirrored_from" not in record

    # -------------------------------------------------------------- one direction
    def _model(self, comm: Any, cache: dict, check_mirror: bool) -> Any:
        """The group's swollen (and preloaded) model, built on the first call, back at neutral.

        The preload is a follower compression ramped after the swelling; its magnitude stays on
        the followers through every moment ramp (only the moments are ramped), and the
        preloaded equilibrium is the neutral position the rotations are measured from.
        """
        from spinefem.segment import Segment

        if "segment" not in cache:
            seg = Segment(self.config, segment=self.segment, stage=self.stage, comm=comm,
                          refine=self.refine)
            swell = seg.swell(self.swelling_dT)
            preloaded = None
            if self.preload_N:
                preloaded = seg.compression(self.preload_N, follower=True)[-1].to_dict()
                # the force of the disc on the loaded vertebra (N, test frame): the axial load
                # it carries (the follower acts between the vertebrae, so no support sees it)
                disc = seg.coupling.body_force_breakdown()[seg.loaded_body]["disc"][:3]
                preloaded["disc_force_N"] = (-np.asarray(disc)).tolist()
                seg.set_neutral()
            cache.update(segment=seg, neutral=seg.solver.z.copy(), swell=swell[-1].to_dict(),
                         preloaded=preloaded)
        seg = cache["segment"]
        if check_mirror and "mirror" not in cache:
            from spinefem.mechanics.symmetry import model_is_mirror_symmetric

            cache["mirror"] = model_is_mirror_symmetric(seg)
        cache["neutral"].copy(seg.solver.z)
        seg.solver.restore()
        return seg

    def run_case(self, direction: str, comm: Any, cache: dict, store: CaseStore,
                 check_mirror: bool = False) -> RomCase:
        """Solve one direction on ``comm`` (collective on it) and return its case record.

        ``cache`` is private to the group of ranks: the model is built and swollen on the
        first call and returned to the swollen state for the next ones. An active ``store``
        keeps the record ``DIRECTION.json`` as the ramp goes, with the model state at each
        pure-moment mark (for ``run(resume=True)``). ``check_mirror``: also check that the
        model is mirror-symmetric and record it (``mirror_symmetric``, ``mirror_reason``).
        """
        from spinefem.names import RECORD_MOMENTS_NM, ramp_fractions

        start = time.perf_counter()
        seg = self._model(comm, cache, check_mirror)
        its0 = seg.solver.total_iterations
        store = store.on(comm)
        states: list[dict] = []
        # where the saved state of the last mark is: {"state_dir", "n_states", "progress"}
        saved: dict[str, Any] = {}
        resume = None
        partial = self._partial.get(direction) if store.active else None
        if partial and self.control == "moment" and partial.get("resume"):
            states, saved, resume = store.continue_from_mark(seg, partial, direction,
                                                             "direction")
        recorder = self.tap_fields(seg, direction, _Recorder(self, seg, store, direction, states,
                                                             saved),
                                   "moment_Nm" if self.control == "moment" else "rotation_deg")
        if self.control == "moment":
            seg.moment(direction, self.moment_Nm, marks=ramp_fractions(self.moment_Nm,
                                                                        RECORD_MOMENTS_NM),
                       callback=recorder, resume=resume)
        else:
            try:
                seg.rotation(direction, self.max_rotation_deg,
                             marks=[i / 20 for i in range(1, 20)], callback=recorder)
            except _PeakReached:
                pass
        self.close_fields(direction)
        mirror = cache["mirror"] if check_mirror else (None, None)
        result = RomCase(direction, True, self.params, tuple(states), swelling=cache["swell"],
                         dofs=seg.dofs, newton_iterations=seg.solver.total_iterations - its0,
                         increments=len(states), seconds=time.perf_counter() - start,
                         timings=seg.solver.timings(), mirror_symmetric=mirror[0],
                         mirror_reason=mirror[1], preloaded=cache["preloaded"])
        store.complete(direction, result)
        return result

    # -------------------------------------------------------------- the directions
    def solve(self, run: Run) -> None:
        """Every direction's case: the kept ones, the others solved or reflected."""
        self._partial = dict(run.partial)
        done = {d: RomCase.from_json(r) for d, r in run.done.items()}
        self.cases = self.solve_cases(done, {}, run.store, run.comm)

    def solve_cases(self, done: Mapping[str, RomCase], cache: dict, store: CaseStore,
                    comm: Any) -> dict[str, RomCase]:
        """Every direction's case record: ``done`` kept, the rest solved or reflected.

        The directions not in ``done`` are spread over the ranks of ``comm`` (run_cases); of a
        left/right pair one side is solved and the other reflected (:meth:`mirror_plan`) once
        the solved cases report a mirror-symmetric model, otherwise it is solved too. Derived
        cases are written to the store (rank 0) like the solved ones. ``cache`` is handed to
        :meth:`run_case` (the caller may keep the group's model in it).
        """
        from spinefem.study.runner import run_cases

        todo = [d for d in self.directions if d not in done]
        derive = self.mirror_plan(todo, done)
        solve = [d for d in todo if d not in derive]
        check = bool(derive)
        results = run_cases(solve, lambda d, sub: self.run_case(d, sub, cache, store, check),
                            comm=comm)
        by_dir = {**done, **dict(zip(solve, results, strict=True))}
        asymmetric = [r for r in results if r.mirror_symmetric is False]
        if asymmetric:
            log.warning("the model is not mirror-symmetric (%s): solving %s as well",
                        asymmetric[0].mirror_reason, ", ".join(derive))
            rest = list(derive)
            derive = {}
            more = run_cases(rest, lambda d, sub: self.run_case(d, sub, cache, store, True),
                             comm=comm)
            by_dir.update(zip(rest, more, strict=True))
        store = store.on(comm)
        for target, source in derive.items():
            by_dir[target] = mirrored_case(by_dir[source])
            store.write(target, by_dir[target])
        return by_dir

    def mirror_plan(self, todo: Sequence[str], done: Mapping[str, RomCase]) -> dict[str, str]:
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
            if m in done and done[m].mirror_symmetric is not True:
                continue  # solved without a symmetry check (or on an asymmetric model)
            derive[d] = m
        return derive

    # -------------------------------------------------------------- results
    def _curves(self, results: Sequence[RomCase]) -> list[RomCurve]:
        """The curves of every direction and level (sign: the direction's positive sense)."""
        from spinefem.names import primary_index, segment_levels

        levels = segment_levels(self.segment)[0]
        curves = []
        for res in results:
            index, sign = primary_index(res.direction)
            for level in levels:
                curve = RomCurve(level, res.direction, self.stage)
                for s in res.states:
                    rot = np.asarray(s["level_rotation_deg"][level])
                    coupled = tuple(float(r) if k != index else 0.0 for k, r in enumerate(rot))
                    curve.add(sign * s["applied_moment_Nm"][index], sign * rot[index], coupled,
                              (s.get("idp_MPa") or {}).get(level))
                curves.append(curve)
        return curves

    def collect(self, wall: float, ranks: int) -> None:
        """The curves and the summary of :attr:`cases` (every rank)."""
        from spinefem.io.outputs import provenance

        results = [self.cases[d] for d in self.directions]
        self.curves = self._curves(results)
        rom, nz = summary_rom(self.curves)
        if self.control == "rotation":  # the ROM at the peak moment, interpolated
            for c in self.curves:
                rom[c.level][c.direction] = rotation_at(c.moment_Nm, c.rotation_deg,
                                                        self.moment_Nm)
        first = results[0] if results else None
        dofs = first.dofs if first is not None else None
        swelling = (first.swelling or {}) if first is not None else {}
        self.summary = {
            "rom_deg": rom, "neutral_zone_deg": nz, "peak_moment_Nm": self.moment_Nm,
            "segment": self.segment, "stage": self.stage, "control": self.control,
            "dofs": dofs, "ranks": ranks,
            "newton_iterations": {r.direction: r.newton_iterations for r in results},
            "increments": {r.direction: r.increments for r in results},
            "case_seconds": {r.direction: round(r.seconds, 2) for r in results},
            "wall_time_s": round(wall, 2),
            "swelling": {"idp_MPa": swelling.get("idp_MPa")},
            "preload_N": self.preload_N,
            **({"preloaded": {k: (first.preloaded or {}).get(k)
                              for k in ("idp_MPa", "disc_force_N")}}
               if self.preload_N and first is not None else {}),
            **provenance(self.config, mesh={"dofs": dofs,
                                            "refine": self.refine or self.config.mesh.refine}),
            "mirrored": {d: self.cases[d].mirrored_from for d in self.directions
                         if self.cases[d].mirrored_from is not None},
        }

    def write(self, path: Path) -> None:
        """Write rom.csv, summary.json and rom.png (rank 0)."""
        from spinefem.io.outputs import atomic_write_csv, atomic_write_json

        header, rows = rom_table(self.curves)
        atomic_write_csv(path / "rom.csv", header, rows,
                         comments=[f"spinefem rom: segment {self.segment}, stage {self.stage}, "
                                   f"{self.control} control{self._preload_text()}; see "
                                   "summary.json for provenance",
                                   "moment_Nm: applied moment about the primary axis; "
                                   "rotation_deg: cranial relative to caudal vertebra"])
        atomic_write_json(path / "summary.json", self.summary)
        plot_rom(self.curves, self._experiments(), path / "rom.png",
                 title=f"{self.segment} {self.stage}{self._preload_text()}: spinefem vs "
                       "experiments")

    def _experiments(self) -> list[Any]:
        """The data compared with, in order.

        The reference data of this stage and preload (:func:`spinefem.io.reference.reference_rom`),
        the shipped ROM points, the user's.
        """
        from spinefem.io.experiments import shipped_rom
        from spinefem.io.reference import reference_rom

        return [*reference_rom(self.stage, self.preload_N), *shipped_rom(self.stage),
                *self.experiments]

    def _preload_text(self) -> str:
        return f", {self.preload_N:g} N follower preload" if self.preload_N else ""

    def comparison(self) -> list[tuple[str, str, float, float | None, str]]:
        """(level, direction, model ROM, experimental ROM or None, source) at the peak moment.

        The first data point of the level and direction at the peak moment (the step-wise data
        before the shipped intact ROM of other specimens).
        """
        exps = self._experiments()
        rows = []
        for level, dirs in self.summary.get("rom_deg", {}).items():
            for direction, value in dirs.items():
                match = [p for p in exps if p.level == level and p.direction == direction
                         and abs(p.moment_Nm - self.moment_Nm) < 1e-9]
                rows.append((level, direction, value, match[0].rotation_deg if match else None,
                             match[0].source if match else ""))
        return rows

    def print_table(self) -> None:
        """Print model against experiment on rank 0.

        Beside the experiment's value, the specimens' spread where the shipped data give one
        (:func:`spinefem.io.reference.reference_band`: Heuer's intact range at L4-L5, the L5-S1
        mean +- 1 SD of the study with this preload) and whether the model lies inside it.
        """
        from mpi4py import MPI

        if MPI.COMM_WORLD.rank != 0:
            return
        from rich.console import Console
        from rich.table import Table

        from spinefem.io.reference import reference_band

        table = Table(title=f"ROM at {self.moment_Nm:g} N*m: {self.segment} {self.stage}"
                            f"{self._preload_text()}")
        for col in ("level", "direction", "model (deg)", "experiment (deg)", "difference",
                    "specimens (deg)", "model inside"):
            table.add_column(col)
        sources = []
        for level, direction, model, exp, source in self.comparison():
            diff = f"{100 * (model - exp) / exp:+.0f} %" if exp else ""
            if source and source not in sources:
                sources.append(source)
            band = reference_band(self.stage, level, direction, self.moment_Nm, self.preload_N)
            spread, inside = "-", "-"
            if band is not None and exp:
                lo, hi, what = band
                spread = f"{lo:.2f}-{hi:.2f} ({what})"
                inside = "yes" if lo <= model <= hi else "no"
            table.add_row(level, direction, f"{model:.2f}", f"{exp:.2f}" if exp else "-", diff,
                          spread, inside)
        console = Console()
        console.print(table)
        for source in sources:
            console.print(f"experiment: {source}")
