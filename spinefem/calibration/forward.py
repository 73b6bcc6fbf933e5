"""The forward model of the calibration: the model values of one parameter vector.

One evaluation runs independent cases: one per ROM case of the stage's data (a direction, with
a follower preload where the data has one) and, with pressure targets, one pressure case. The
:class:`~spinefem.segment.Segment` of the stage's data (``StageData.segment``: L4-L5, or L5-S1
for the L5-S1 stage) is swollen once per rank group and evaluation, and each case starts from
that swollen neutral state:

- ``("rom", case)``: the preload if any (its equilibrium the neutral position the rotations
  are measured from), then rotation control to a limit well beyond the
  largest target rotation, the reaction moment, the level's rotation and its nucleus pressure
  read out at each increment, stopped once the largest target moment is reached. Rotation
  control converges in a few Newton iterations per increment; pure moment control from the
  neutral state cuts back in the soft neutral zone.
- ``("pressure", "")``: a 2000 N follower compression; the nucleus pressure at its end, and the
  unloaded one after the swelling.

With ``one_side`` the right side of lateral bending and axial rotation is taken from the left
(the model is left-right symmetric: :func:`spinefem.mechanics.symmetry.mirror_direction`).

The cases are dealt to fixed rank groups by :func:`spinefem.study.runner.run_cases`, so every
evaluation is deterministic and gives the same numbers on any number of ranks.

A :class:`ModelCache` keeps a rank group's model from one evaluation to the next when the new
configuration differs only in what the model takes in place (:func:`updated_in_place`): the
annulus coefficients (:meth:`spinefem.forms.mixed.MixedFormulation.set_material`: Constants and
the DG0 sector fields), the swelling dT (read by :meth:`spinefem.segment.Segment.swell`) and the
ligament factors and facet springs (:meth:`spinefem.segment.Segment.set_tissue_laws`). The kept
model returns to its unloaded reference state, takes the new values and is swollen again; that
gives the numbers of a new build. Any other difference (stage, mesh, anatomy, the ligament data
set) builds a new model.
"""

from __future__ import annotations

import gc
import logging
import time
from collections.abc import Sequence
from typing import Any

from spinefem.errors import ConvergenceError
from spinefem.io.experiments import RomPoint
from spinefem.mechanics.symmetry import mirror_direction
from spinefem.names import DIRECTIONS
from spinefem.validation.acceptance import LEVEL

from .data import PRESSURE_CASES, StageData, parse_rom_case, rom_case

log = logging.getLogger(__name__)

__all__ = ["RIGHT_SIDE", "ModelCache", "cases_of", "computed_case", "computed_direction",
           "evaluate_cases", "updated_in_place"]

#: The directions that ``one_side`` takes from their mirror image.
RIGHT_SIDE = tuple(d for d in DIRECTIONS if d.endswith("_right"))


class _Reached(Exception):
    """Raised from a rotation-control callback once the largest target moment is reached."""


def _max_rotation(points: Sequence[RomPoint]) -> float:
    """Rotation-control limit (deg): well beyond the largest target rotation."""
    return float(min(45.0, max(4.0, 1.6 * max(abs(p.rotation_deg) for p in points))))


def computed_direction(direction: str, one_side: bool) -> str:
    """The direction whose curve stands for ``direction`` (its left mirror with one_side)."""
    return mirror_direction(direction) if one_side and direction in RIGHT_SIDE else direction


def computed_case(case: str, one_side: bool) -> str:
    """The ROM case whose curve stands for ``case`` (:func:`computed_direction`, same preload)."""
    direction, preload = parse_rom_case(case)
    return rom_case(computed_direction(direction, one_side), preload)


def cases_of(data: StageData, one_side: bool = False) -> list[tuple[str, str]]:
    """The independent cases of one evaluation: each ROM case, then the pressures.

    A ROM case is a direction, with a follower preload where the data has one
    (:func:`.data.rom_case`). ``one_side``: the right side of lateral bending and axial
    rotation is taken from the left (the model is left-right symmetric).
    """
    cases = [("rom", c) for c in dict.fromkeys(computed_case(c, one_side)
                                               for c in data.rom_cases())]
    if data.pressures:
        cases.append(("pressure", ""))
    return cases


def updated_in_place(key: str) -> bool:
    """Whether a kept model takes a new value of the dotted configuration ``key`` in place."""
    return (key.startswith(("materials.annulus.sectors.", "ligaments.scale_", "ligaments.slack_",
                            "facets."))
            or key in ("materials.annulus.c1", "materials.annulus.c3", "swelling.dT",
                       "ligaments.reference_strain_scale_CL"))


def _flat(config: Any) -> dict[str, str]:
    """Dotted key -> repr of the value, of every value of a configuration."""
    from spinefem.config import describe

    return {key: repr(value) for key, value, _, _ in describe(config)}


class ModelCache:
    """The model of this rank's group, kept from one evaluation to the next (module docstring).

    :meth:`segment` gives the model of a configuration and stage at its unloaded reference
    state; :meth:`clear` drops it.
    """

    def __init__(self) -> None:
        self._segment: Any = None
        self._stage = ""
        self._values: dict[str, str] = {}
        self._reference: Any = None
        #: models built and models updated in place
        self.builds = 0
        self.updates = 0

    def _keeps(self, values: dict[str, str], stage: str) -> bool:
        if self._segment is None or stage != self._stage or values.keys() != self._values.keys():
            return False
        return all(updated_in_place(k) for k, v in values.items() if v != self._values[k])

    def segment(self, config: Any, stage: str, comm: Any, segment: str = LEVEL) -> Any:
        """The ``segment`` at ``stage`` for ``config`` on ``comm``, not yet swollen."""
        from spinefem.segment import Segment

        values = _flat(config)
        stage = f"{segment}:{stage}"
        if self._keeps(values, stage):
            seg = self._segment
            old = seg.config.materials.annulus
            if old != config.materials.annulus:
                seg.formulation.set_material(old, config.materials.annulus)
            if (seg.config.ligaments, seg.config.facets) != (config.ligaments, config.facets):
                seg.set_tissue_laws(config)
            seg.config = config
            seg.restore(self._reference)
            for f in seg.followers:
                f.magnitude = 0.0
            self.updates += 1
        else:
            self.clear()
            seg = Segment(config, segment=segment, stage=stage.partition(":")[2], comm=comm)
            self._reference = seg.checkpoint()
            self.builds += 1
        self._segment, self._stage, self._values = seg, stage, values
        return seg

    def clear(self) -> None:
        """Drop the kept model (and its PETSc objects)."""
        if self._segment is not None:
            self._segment = self._reference = None
            self._values = {}
            gc.collect()


def _neutral_segment(config: Any, data: StageData, comm: Any, cache: dict[str, Any],
                     models: ModelCache | None = None) -> Any:
    """The swollen segment of ``cache`` (made and swollen on first use), at its neutral state.

    The segment (``data.segment`` at ``data.model_stage``) comes from ``models`` (kept or
    built) or, without, is built.
    """
    from spinefem.segment import Segment

    if "segment" not in cache:
        seg = (models.segment(config, data.model_stage, comm, data.segment)
               if models is not None
               else Segment(config, segment=data.segment, stage=data.model_stage, comm=comm))
        cache["segment"] = seg
        swell = seg.swell()
        cache["unloaded"] = swell[-1].idp_MPa.get(data.level) if swell else None
        cache["neutral"] = seg.checkpoint()
    seg = cache["segment"]
    seg.restore(cache["neutral"])
    seg.set_neutral()  # the swollen state again (a preloaded case moves the neutral)
    for f in seg.followers:
        f.magnitude = 0.0
    return seg


def _rom_case(seg: Any, case: str, data: StageData, increments: int,
              out: dict[str, Any]) -> None:
    """Rotation control of ROM ``case`` until its largest target moment (curve into ``out``).

    A preload is applied first as a follower compression and held; its equilibrium is the
    neutral position the rotations are measured from, as in the ROM study (and in Panjabi et
    al.'s tests). The curve: moment (N*m), rotation of ``data.level`` (deg) and its nucleus
    pressure (MPa; None without a nucleus) at each converged increment. The rotation limit is
    the level's largest target rotation times the number of levels of the segment, with a
    margin.
    """
    from spinefem.names import primary_index, segment_levels

    direction, preload = parse_rom_case(case)
    index, sign = primary_index(direction)
    # the points this case's curve is read at: its own, and those of its mirror image, which it
    # stands for when the right side is taken from the left
    pts = [p for i, p in enumerate(data.rom)
           if case in (rom_case(p.direction, data.preload_of(i)),
                       computed_case(rom_case(p.direction, data.preload_of(i)), True))]
    peak_m = max([p.moment_Nm for p in pts]
                 + [p.moment_Nm for p in data.moment_pressures if preload == 0.0
                    and p.direction == direction])
    moments: list[float] = []
    rotations: list[float] = []
    pressures: list[float | None] = []

    def progress(state) -> None:
        moments.append(sign * state.applied_moment_Nm[index])
        rotations.append(sign * state.level_rotation_deg[data.level][index])
        pressures.append(state.idp_MPa.get(data.level))
        if moments[-1] >= peak_m:
            raise _Reached

    out.update(moment_Nm=moments, rotation_deg=rotations, idp_MPa=pressures)
    levels = len(segment_levels(data.segment)[0])
    limit = min(45.0, levels * _max_rotation(pts)) if pts else 20.0
    if preload > 0.0:
        seg.compression(preload, follower=True)
        seg.set_neutral()
    try:
        seg.rotation(direction, limit, marks=[i / increments for i in range(1, increments)],
                     callback=progress)
    except _Reached:
        pass


def _run_case(case: tuple[str, str], config: Any, data: StageData, increments: int,
              comm: Any, cache: dict[str, Any], models: ModelCache | None = None
              ) -> dict[str, Any]:
    """One case on ``comm``: ("rom", ROM case) or ("pressure", "").

    The model is built and swollen once per rank group and evaluation (``cache``); each case
    starts from the swollen neutral state.
    """
    start = time.perf_counter()
    kind, name = case
    out: dict[str, Any] = {"case": f"{kind}:{name}" if name else kind,
                           "ok": True, "message": ""}
    try:
        seg = _neutral_segment(config, data, comm, cache, models)
        out["dofs"] = seg.dofs
        out["unloaded_idp_MPa"] = cache["unloaded"]
        its0 = seg.solver.total_iterations
        if kind == "rom":
            _rom_case(seg, name, data, increments, out)
        elif any(p.case == PRESSURE_CASES[0] for p in data.pressures):
            states = seg.compression(2000.0, follower=True)
            out["compression_idp_MPa"] = states[-1].idp_MPa.get(data.level)
        out["newton_iterations"] = seg.solver.total_iterations - its0
    except ConvergenceError as exc:
        out.update(ok=False, message=str(exc).splitlines()[0])
        log.warning("calibration case %s did not converge: %s", out["case"], out["message"])
    out["seconds"] = time.perf_counter() - start
    return out


def evaluate_cases(config: Any, stage: str, data: StageData, increments: int = 16,
                   comm: Any = None, one_side: bool = False,
                   models: ModelCache | None = None) -> list[dict[str, Any]]:
    """Run the cases of ``data`` for ``config`` on the rank groups (collective).

    ``models``: the model of this rank's group is taken from (and kept in) it; without, each
    evaluation builds its own.
    """
    from mpi4py import MPI

    from spinefem.study.runner import run_cases

    comm = MPI.COMM_WORLD if comm is None else comm
    world = comm.rank

    caches: dict[int, dict[str, Any]] = {}

    cases = cases_of(data, one_side)
    # run_cases deals case i to group i % groups (one rank per group); after its last case of
    # this evaluation a group drops the model it does not keep (and its PETSc/MUMPS objects)
    mine = cases[comm.rank::comm.size]

    def work(case, sub):
        cache = caches.setdefault(id(sub), {})
        t0 = time.time()
        res = _run_case(case, config, data, increments, sub, cache, models)
        res.update(world_rank=world, group_size=sub.size, started=t0, finished=time.time())
        if case == mine[-1]:
            cache.clear()
            gc.collect()
        return res

    try:
        return run_cases(cases, work, comm=comm)
    finally:
        caches.clear()
        gc.collect()
