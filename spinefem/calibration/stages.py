"""Step-wise calibration of the L4-L5 model to range-of-motion curves and disc pressures.

The seed paper (section 2.4) calibrated L4-L5 in the order opposite to the step-wise reduction
experiments: the annulus alone first, then the nucleus, each ligament, the facet springs, each
stage varying only the structure it adds, the earlier ones frozen. :class:`Calibration` does the
same over :data:`spinefem.names.STAGES`:

- ``annulus_only``: ``annulus.a1_scale``, ``annulus.a2_scale`` (multiply a1, a2 of the five
  sectors of ``materials.annulus.sectors``), optionally a factor per sector
  (``annulus.k_<sector>``, multiplying a1 and a2 of that sector) and scales of the matrix
  coefficients (``annulus.c1_scale``, ``annulus.c3_scale``);
- ``disc``: the swelling ``swelling.dT``;
- ``ALL``, ``PLL``, ``CL``, ``LF``, ``ISL``, ``SSL``, ``intact`` (ITL): ``ligaments.scale_<NAME>``;
- ``facets``: the five spring stiffnesses ``facets.l4_l5.<label>`` (N/mm), optionally the gap
  of each spring (``facets.l4_l5.gap_offset_<label>``, mm from the anatomy's facet gap: with
  one gap for all five, the spring at the posterolateral edge always closes first in axial
  rotation and the others never touch).

Stages without data. A stage keeps its parameters at their starting values when no data is given
for it; with ``carry=True`` (default) those parameters are varied at the next stage that has data,
together with that stage's own (with the shipped data: a1/a2 scales and dT at ``disc``; every
ligament scale and facet spring at ``intact``). ``carry=False`` keeps them at their defaults.

Objective of a stage, from the residuals r_i (relative errors)::

    f = (1/N_rom) sum_i ((phi_model(M_i) - phi_i) / phi_i)^2
        + w_p (1/N_p) sum_j ((p_model,j - p_j) / p_j)^2

(``norm="max"``, ``--objective max``: the largest squared error of each sum instead of the
mean, so that the worst point is what the fit lowers) over every ROM point (level L4-L5, any
direction and moment given, or those from ``--min-moment-Nm``) and, where given, the nucleus
pressure targets (``compression_2000N_nucleus_pressure``: follower load of 2000 N;
``unloaded_lying_prone``: after the swelling pre-step). The model ROM is computed in rotation
control (prescribed rotation beyond the target, reaction moment read out, rotation interpolated
at the target moments; linear extrapolation from the last two increments if the target moment is
not reached). Rotation control converges in a few Newton iterations per increment; pure moment
control from the neutral state cuts back in the soft neutral zone.

Optimiser: :func:`scipy.optimize.minimize` (Nelder-Mead with bounds) on the unit cube, each
parameter mapped to its bounds (logarithmically for scale factors and stiffnesses). Stops on
``xatol``/``fatol`` or when the budget of evaluations per stage is used up (a hard limit: the best
point seen is returned). Every evaluation is deterministic: a fresh :class:`Segment` per case,
cases dealt to fixed rank groups by :func:`spinefem.study.runner.run_cases`.

Parallel: the cases of one parameter vector (each ROM direction, the pressure case) are
independent and run at the same time on the rank groups.

Restart: each evaluation is written as it completes to ``OUT/evaluations/<stage>-<hash>.json``
(atomic write), keyed by a SHA-256 of the stage, the base configuration and the parameter
vector. With ``resume`` the optimiser replays stored evaluations instead of recomputing them; as
the optimiser is deterministic it follows the same path and ends at the same parameters.

L5-S1 shares the disc materials and ligament scales of L4-L5 (one set in the configuration);
its facet springs (``facets.l5_s1``) are not fitted here, and data for level L5-S1 is ignored.
"""

from __future__ import annotations

import copy
import dataclasses
import datetime
import fnmatch
import hashlib
import json
import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spinefem.config import FACET_SPRING_LABELS
from spinefem.errors import ConvergenceError, InputError
from spinefem.io.experiments import PressureTarget, RomPoint
from spinefem.names import STAGES

log = logging.getLogger(__name__)

__all__ = ["Calibration", "Parameter", "StageData", "StageResult", "config_with",
           "evaluate_cases", "objective", "stage_parameters", "write_overlay"]

SECTORS = ("anterior", "antero_lateral", "lateral", "postero_lateral", "posterior")
FACET_LABELS = FACET_SPRING_LABELS
LIGAMENT_OF_STAGE = {"ALL": "ALL", "PLL": "PLL", "CL": "CL", "LF": "LF", "ISL": "ISL",
                     "SSL": "SSL", "intact": "ITL"}
PRESSURE_CASES = ("compression_2000N_nucleus_pressure", "unloaded_lying_prone")
LEVEL = "L4-L5"


# ------------------------------------------------------------------------------------------------
# Parameters


@dataclass(frozen=True)
class Parameter:
    """One calibration parameter: a value in [lo, hi] written into the configuration.

    ``scale``: the value multiplies the base values of ``keys`` (start 1); otherwise it sets
    ``keys`` (start: the base value of the first key). ``log``: mapped logarithmically.
    """

    name: str
    stage: str
    keys: tuple[str, ...]
    lo: float
    hi: float
    unit: str = "-"
    scale: bool = False
    log: bool = True

    def initial(self, base: dict[str, Any]) -> float:
        """Starting value from the base configuration (clipped to the bounds)."""
        value = 1.0 if self.scale else float(_get(base, self.keys[0]))
        return float(min(max(value, self.lo), self.hi))

    def to_unit(self, value: float) -> float:
        """Value -> u in [0, 1]."""
        if self.log:
            return math.log(value / self.lo) / math.log(self.hi / self.lo)
        return (value - self.lo) / (self.hi - self.lo)

    def from_unit(self, u: float) -> float:
        """Unit coordinate u in [0, 1] (clipped) -> value."""
        u = min(max(float(u), 0.0), 1.0)
        if self.log:
            return float(self.lo * (self.hi / self.lo) ** u)
        return float(self.lo + u * (self.hi - self.lo))


def stage_parameters(stage: str, sector_factors: bool = False,
                     facet_gaps: bool = False, matrix: bool = False) -> list[Parameter]:
    """The parameters of the structure ``stage`` adds (see the module docstring).

    ``sector_factors``: also a factor per annulus sector; ``facet_gaps``: also the gap offset
    of each facet spring (mm, from the anatomy's facet_gap); ``matrix``: also scales of the
    annulus matrix coefficients c1 and c3.
    """
    if stage not in STAGES:
        raise InputError(f"stage {stage!r} is not one of {', '.join(STAGES)}")
    if stage == "annulus_only":
        sec = "materials.annulus.sectors"
        out = [Parameter("annulus.a1_scale", stage, tuple(f"{sec}.{s}.a1" for s in SECTORS),
                         0.2, 5.0, scale=True),
               Parameter("annulus.a2_scale", stage, tuple(f"{sec}.{s}.a2" for s in SECTORS),
                         0.2, 5.0, scale=True)]
        if sector_factors:
            out += [Parameter(f"annulus.k_{s}", stage, (f"{sec}.{s}.a1", f"{sec}.{s}.a2"),
                              0.5, 2.0, scale=True) for s in SECTORS]
        if matrix:
            out += [Parameter(f"annulus.{c}_scale", stage, (f"materials.annulus.{c}",), 0.2,
                              5.0, scale=True) for c in ("c1", "c3")]
        return out
    if stage == "disc":
        return [Parameter("swelling.dT", stage, ("swelling.dT",), 0.0, 0.5, unit="degC",
                          log=False)]
    if stage == "facets":
        out = [Parameter(f"facets.l4_l5.{k}", stage, (f"facets.l4_l5.{k}",), 5.0, 5000.0,
                         unit="N/mm") for k in FACET_LABELS]
        if facet_gaps:
            out += [Parameter(f"facets.l4_l5.gap_offset_{k}", stage,
                              (f"facets.l4_l5.gap_offset_{k}",), -0.45, 0.5, unit="mm",
                              log=False) for k in FACET_LABELS]
        return out
    name = LIGAMENT_OF_STAGE[stage]
    out = [Parameter(f"ligaments.scale_{name}", stage, (f"ligaments.scale_{name}",), 0.05, 20.0)]
    if name == "CL":
        # the slack of the capsule fibres, a factor on the data set's (see LigamentOptions)
        out.append(Parameter("ligaments.reference_strain_scale_CL", stage,
                             ("ligaments.reference_strain_scale_CL",), -0.2, 1.1, log=False))
    return out


def _get(tree: dict[str, Any], key: str) -> Any:
    for part in key.split("."):
        tree = tree[part]
    return tree


def _set(tree: dict[str, Any], key: str, value: Any) -> None:
    *head, last = key.split(".")
    for part in head:
        tree = tree[part]
    tree[last] = value


def config_values(base: dict[str, Any], params: Sequence[Parameter],
                  values: Sequence[float]) -> dict[str, float]:
    """The dotted configuration keys and values a parameter vector sets (scales compounded)."""
    out: dict[str, float] = {}
    for p, v in zip(params, values, strict=True):
        for key in p.keys:
            if p.scale:
                out[key] = out.get(key, float(_get(base, key))) * float(v)
            else:
                out[key] = float(v)
    return out


def config_with(config: Any, params: Sequence[Parameter], values: Sequence[float]) -> Any:
    """A copy of ``config`` with a parameter vector applied (validated by the config schema)."""
    from spinefem.config import config_to_dict, parse_config

    base = config_to_dict(config)
    tree = copy.deepcopy(base)
    for key, value in config_values(base, params, values).items():
        _set(tree, key, value)
    return parse_config(tree)


# ------------------------------------------------------------------------------------------------
# Data


@dataclass(frozen=True)
class StageData:
    """The targets of one stage: ROM points (L4-L5) and nucleus pressure targets."""

    stage: str
    rom: tuple[RomPoint, ...] = ()
    pressures: tuple[PressureTarget, ...] = ()

    @property
    def empty(self) -> bool:
        """True when the stage has nothing to fit."""
        return not self.rom and not self.pressures

    @property
    def directions(self) -> list[str]:
        """The directions of the ROM points, in the order of :data:`DIRECTIONS`."""
        from spinefem.io.experiments import DIRECTIONS

        present = {p.direction for p in self.rom}
        return [d for d in DIRECTIONS if d in present]

    def sources(self) -> list[str]:
        """Sources of the data (for provenance)."""
        out = []
        for s in [p.source for p in self.rom] + [p.source for p in self.pressures]:
            if s not in out:
                out.append(s)
        return out


def collect_data(stages: Sequence[str], extra: Sequence[RomPoint] = (), shipped: bool = True,
                 pressures: bool = True, min_moment_Nm: float = 0.0) -> dict[str, StageData]:
    """Targets per stage: shipped ROM (disc, intact) plus ``extra``; pressures at ``disc``.

    ROM points below ``min_moment_Nm`` are left out (e.g. 2.5 to fit outside the neutral zone,
    where the relative errors of the small rotations would dominate the objective).
    """
    from spinefem.io.experiments import pressure_targets, shipped_rom

    if not 0.0 <= min_moment_Nm <= 50.0:
        raise InputError(f"--min-moment-Nm {min_moment_Nm:g} is out of range [0, 50] N*m")

    out = {}
    ignored = [p for p in extra if p.level != LEVEL]
    if ignored:
        log.warning("calibration: %d data points of level L5-S1 ignored (only L4-L5 is "
                    "fitted; L5-S1 takes the L4-L5 disc and ligament parameters)", len(ignored))
    for stage in stages:
        rom = [p for p in (shipped_rom(stage) if shipped else []) if p.level == LEVEL]
        rom += [p for p in extra if p.stage == stage and p.level == LEVEL]
        rom = [p for p in rom if p.moment_Nm >= min_moment_Nm]
        press = ()
        if pressures and stage == "disc":
            targets = pressure_targets()
            press = tuple(targets[c] for c in PRESSURE_CASES if c in targets)
        out[stage] = StageData(stage, tuple(rom), press)
    return out


# ------------------------------------------------------------------------------------------------
# Evaluation of one parameter vector


class _Reached(Exception):
    """Raised from a rotation-control callback once the largest target moment is reached."""


def _max_rotation(points: Sequence[RomPoint]) -> float:
    """Rotation-control limit (deg): well beyond the largest target rotation."""
    return float(min(45.0, max(4.0, 1.6 * max(abs(p.rotation_deg) for p in points))))


def _run_case(case: tuple[str, str], config: Any, stage: str, data: StageData,
              increments: int, comm: Any, cache: dict[str, Any]) -> dict[str, Any]:
    """One case on ``comm``: ("rom", direction) or ("pressure", "").

    The model is built and swollen once per rank group and evaluation (``cache``); each case
    starts from the swollen neutral state.
    """
    from spinefem.names import primary_index
    from spinefem.segment import Segment

    start = time.perf_counter()
    kind, direction = case
    out: dict[str, Any] = {"case": f"{kind}:{direction}" if direction else kind,
                           "ok": True, "message": ""}
    try:
        if "segment" not in cache:
            seg = Segment(config, segment=LEVEL, stage=stage, comm=comm)
            cache["segment"] = seg
            swell = seg.swell()
            cache["unloaded"] = swell[-1].idp_MPa.get(LEVEL) if swell else None
            cache["neutral"] = seg.checkpoint()
        seg = cache["segment"]
        seg.restore(cache["neutral"])
        for f in seg.followers:
            f.magnitude = 0.0
        out["dofs"] = seg.dofs
        out["unloaded_idp_MPa"] = cache["unloaded"]
        its0 = seg.solver.total_iterations
        if kind == "rom":
            index, sign = primary_index(direction)
            pts = [p for p in data.rom if p.direction == direction]
            peak_m = max(p.moment_Nm for p in pts)
            moments: list[float] = []
            rotations: list[float] = []

            def progress(state) -> None:
                moments.append(sign * state.applied_moment_Nm[index])
                rotations.append(sign * state.level_rotation_deg[LEVEL][index])
                if moments[-1] >= peak_m:
                    raise _Reached

            out.update(moment_Nm=moments, rotation_deg=rotations)
            try:
                seg.rotation(direction, _max_rotation(pts),
                             marks=[i / increments for i in range(1, increments)],
                             callback=progress)
            except _Reached:
                pass
        elif any(p.case == PRESSURE_CASES[0] for p in data.pressures):
            states = seg.compression(2000.0, follower=True)
            out["compression_idp_MPa"] = states[-1].idp_MPa.get(LEVEL)
        out["newton_iterations"] = seg.solver.total_iterations - its0
    except ConvergenceError as exc:
        out.update(ok=False, message=str(exc).splitlines()[0])
        log.warning("calibration case %s did not converge: %s", out["case"], out["message"])
    out["seconds"] = time.perf_counter() - start
    return out


MIRROR = {"lateral_bending_right": "lateral_bending_left",
          "axial_rotation_right": "axial_rotation_left"}


def _computed(direction: str, one_side: bool) -> str:
    """The direction whose curve stands for ``direction`` (its left mirror with one_side)."""
    return MIRROR.get(direction, direction) if one_side else direction


def cases_of(data: StageData, one_side: bool = False) -> list[tuple[str, str]]:
    """The independent cases of one evaluation: each ROM direction, then the pressures.

    ``one_side``: the right side of lateral bending and axial rotation is taken from the left
    (the model is left-right symmetric).
    """
    cases = [("rom", d) for d in dict.fromkeys(_computed(d, one_side) for d in data.directions)]
    if data.pressures:
        cases.append(("pressure", ""))
    return cases


def evaluate_cases(config: Any, stage: str, data: StageData, increments: int = 16,
                   comm: Any = None, one_side: bool = False) -> list[dict[str, Any]]:
    """Run the cases of ``data`` for ``config`` on the rank groups (collective)."""
    from mpi4py import MPI

    from spinefem.study.runner import run_cases

    comm = MPI.COMM_WORLD if comm is None else comm
    world = comm.rank

    caches: dict[int, dict[str, Any]] = {}

    cases = cases_of(data, one_side)
    # run_cases deals case i to group i % groups (one rank per group); the group frees its
    # communicator after its last case, so the model (PETSc/MUMPS objects) goes before that
    mine = cases[comm.rank::comm.size]

    def work(case, sub):
        import gc

        cache = caches.setdefault(id(sub), {})
        t0 = time.time()
        res = _run_case(case, config, stage, data, increments, sub, cache)
        res.update(world_rank=world, group_size=sub.size, started=t0, finished=time.time())
        if case == mine[-1]:
            cache.clear()
            gc.collect()
        return res

    try:
        return run_cases(cases, work, comm=comm)
    finally:
        caches.clear()
        import gc

        gc.collect()


def _rotation_at(moments: Sequence[float], rotations: Sequence[float], m: float) -> float:
    """Rotation at moment ``m``: interpolated, linearly extrapolated beyond the last point."""
    mm = np.concatenate([[0.0], np.asarray(moments, float)])
    rr = np.concatenate([[0.0], np.asarray(rotations, float)])
    # keep the monotone part of the curve
    keep = np.concatenate([[True], np.diff(np.maximum.accumulate(mm)) > 0])
    mm, rr = mm[keep], rr[keep]
    if m <= mm[-1]:
        return float(np.interp(m, mm, rr))
    if mm.size < 2:
        return float("nan")
    slope = (rr[-1] - rr[-2]) / max(mm[-1] - mm[-2], 1e-12)
    return float(rr[-1] + slope * (m - mm[-1]))


#: How the squared relative errors of a stage are combined: their mean (least squares), or their
#: maximum (minimax: the worst point, as acceptance tests such as "every direction within 20 %"
#: judge a fit).
NORMS = ("mean", "max")


def objective(results: Sequence[dict[str, Any]], data: StageData, pressure_weight: float = 1.0,
              one_side: bool = False, offsets: Sequence[float] | None = None,
              norm: str = "mean") -> tuple[float, list[dict[str, Any]]]:
    """The stage objective (module docstring) and the table of residuals.

    ``offsets``: additive corrections of the model values, one per row (ROM points, then
    pressures), as in output space mapping: coarse model + (fine - coarse) at the last fine point.
    ``norm``: one of :data:`NORMS`, applied to the ROM and the pressure terms separately.
    """
    if norm not in NORMS:
        raise InputError(f"--objective {norm!r} is not one of {', '.join(NORMS)}")
    combine = np.mean if norm == "mean" else np.max
    by_case = {r["case"]: r for r in results}
    rows: list[dict[str, Any]] = []
    rom_sq, p_sq = [], []
    for p in data.rom:
        res = by_case[f"rom:{_computed(p.direction, one_side)}"]
        model = _rotation_at(res.get("moment_Nm", []), res.get("rotation_deg", []), p.moment_Nm)
        model += offsets[len(rows)] if offsets is not None else 0.0
        r = (model - p.rotation_deg) / p.rotation_deg if math.isfinite(model) else 10.0
        rom_sq.append(min(r * r, 100.0))
        rows.append({"kind": "rom", "direction": p.direction, "moment_Nm": p.moment_Nm,
                     "experiment": p.rotation_deg, "model": model, "relative_error": r,
                     "source": p.source})
    for t in data.pressures:
        res = by_case["pressure"]
        key = "compression_idp_MPa" if t.case == PRESSURE_CASES[0] else "unloaded_idp_MPa"
        model = res.get(key)
        model = float("nan") if model is None else float(model)
        model += offsets[len(rows)] if offsets is not None else 0.0
        r = (model - t.value_MPa) / t.value_MPa if math.isfinite(model) else 10.0
        p_sq.append(min(r * r, 100.0))
        rows.append({"kind": "pressure", "direction": t.case, "moment_Nm": None,
                     "experiment": t.value_MPa, "sd": t.sd_MPa, "model": model,
                     "relative_error": r, "source": t.source})
    f = (float(combine(rom_sq)) if rom_sq else 0.0) + \
        (pressure_weight * float(combine(p_sq)) if p_sq else 0.0)
    return f, rows


# ------------------------------------------------------------------------------------------------
# The calibration


@dataclass
class StageResult:
    """Outcome of one stage."""

    stage: str
    parameters: list[str]
    initial: list[float]
    best: list[float]
    objective_initial: float | None
    objective_best: float | None
    evaluations: int
    replayed: int
    stop: str
    sources: list[str]
    best_key: str | None = None
    initial_key: str | None = None


class _Budget(Exception):
    """The evaluation budget of a stage is used up."""


@dataclass
class Calibration:
    """The step-wise calibration (see the module docstring and ``spinefem calibrate --help``).

    Collective on COMM_WORLD: every rank runs the optimiser identically and takes part in the
    evaluations (run on the rank groups of :func:`spinefem.study.runner.run_cases`).
    """

    config: Any
    out: Path
    stages: Sequence[str] = STAGES
    data: dict[str, StageData] = field(default_factory=dict)
    budget: int = 20
    tol: float = 1e-3
    xtol: float = 1e-3
    carry: bool = True
    sector_factors: bool = False
    facet_gaps: bool = False
    matrix: bool = False
    norm: str = "mean"
    only: Sequence[str] = ()
    pressure_weight: float = 1.0
    increments: int = 16
    resume: bool = False
    one_side: bool = False
    step: float = 0.15
    bounds: dict[str, tuple[float, float]] = field(default_factory=dict)
    fine: Calibration | None = None
    refine: int | dict[str, int] = 2
    label: str = ""
    results: list[StageResult] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.out = Path(self.out)
        if self.budget < 1:
            raise InputError(f"--budget {self.budget} must be >= 1")
        if not 4 <= self.increments <= 200:
            raise InputError(f"increments {self.increments} is out of range [4, 200]")
        order = list(STAGES)
        if not 0 < self.step <= 0.5:
            raise InputError(f"simplex step {self.step:g} is out of range (0, 0.5]")
        self.stages = sorted(dict.fromkeys(self.stages), key=order.index)
        for s in self.stages:
            if s not in STAGES:
                raise InputError(f"stage {s!r} is not one of {', '.join(STAGES)}")
        self._evaluations = 0
        self._replayed = 0
        self._count = 0
        self._seen: set[str] = set()
        self.offsets: dict[str, list[float]] = {}

    # -------------------------------------------------------------- store
    def _key(self, stage: str, base: dict[str, Any], params: Sequence[Parameter],
             values: Sequence[float]) -> str:
        blob = json.dumps({"stage": stage, "base": base, "increments": self.increments,
                           "one_side": self.one_side, "pressure_weight": self.pressure_weight,
                           "data": [dataclasses.asdict(p) for p in self.data[stage].rom]
                           + [dataclasses.asdict(p) for p in self.data[stage].pressures],
                           "params": [[p.name, repr(float(v))] for p, v in
                                      zip(params, values, strict=True)]},
                          sort_keys=True, default=str)
        return f"{stage}-{hashlib.sha256(blob.encode()).hexdigest()[:16]}"

    def _path(self, key: str) -> Path:
        return self.out / "evaluations" / f"{key}.json"

    def load_evaluation(self, key: str | None, collective: bool = True
                        ) -> dict[str, Any] | None:
        """A stored evaluation, or None; collective: rank 0 reads, every rank gets it."""
        from mpi4py import MPI

        comm = MPI.COMM_WORLD
        rec = None
        if (comm.rank == 0 or not collective) and key and self._path(key).is_file():
            rec = json.loads(self._path(key).read_text())
        return comm.bcast(rec, root=0) if collective else rec

    # -------------------------------------------------------------- one evaluation
    def evaluate(self, stage: str, config: Any, params: Sequence[Parameter],
                 values: Sequence[float]) -> dict[str, Any]:
        """Evaluate (or replay) one parameter vector of ``stage``; stored as it completes."""
        from mpi4py import MPI

        from spinefem.config import config_to_dict
        from spinefem.io.outputs import atomic_write_json

        base = config_to_dict(config)
        key = self._key(stage, base, params, values)
        rec = self.load_evaluation(key) if self.resume or key in self._seen else None
        if rec is not None:
            self._replayed += 1
            self._seen.add(key)
            rec["objective"], rec["residuals"] = objective(
                rec["cases"], self.data[stage], self.pressure_weight, self.one_side,
                self.offsets.get(stage), self.norm)
            log.info("stage %s eval %d: replayed %s  f = %.6g", stage, self._count + 1, key,
                     rec["objective"])
            return rec
        start = time.perf_counter()
        trial = config_with(config, params, values)
        log.info("stage %s eval %d: %s", stage, self._count + 1,
                 ", ".join(f"{p.name}={v:.5g}" for p, v in zip(params, values, strict=True)))
        results = evaluate_cases(trial, stage, self.data[stage], self.increments,
                                 one_side=self.one_side)
        f, rows = objective(results, self.data[stage], self.pressure_weight, self.one_side,
                            self.offsets.get(stage), self.norm)
        rec = {"key": key, "stage": stage, "parameters": {p.name: float(v) for p, v in
                                                          zip(params, values, strict=True)},
               "objective": f, "residuals": rows, "cases": results,
               "seconds": time.perf_counter() - start, "ranks": MPI.COMM_WORLD.size,
               "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")}
        if MPI.COMM_WORLD.rank == 0:
            self._path(key).parent.mkdir(parents=True, exist_ok=True)
            atomic_write_json(self._path(key), {**rec, "offsets": self.offsets.get(stage)})
        self._seen.add(key)
        self._evaluations += 1
        t0 = min(r["started"] for r in results)
        for r in results:
            log.info("  %-28s world rank %d (group of %d): %6.1f s -> %6.1f s, %s Newton its%s",
                     r["case"], r["world_rank"], r["group_size"], r["started"] - t0,
                     r["finished"] - t0, r.get("newton_iterations", "?"),
                     "" if r["ok"] else f"  NOT CONVERGED: {r['message']}")
        log.info("stage %s eval %d: f = %.6g (%.1f s wall, %d cases on %d ranks)", stage,
                 self._count + 1, f, rec["seconds"], len(results), MPI.COMM_WORLD.size)
        return rec

    # -------------------------------------------------------------- one stage
    def _minimize(self, stage: str, config: Any, params: list[Parameter], x0: Sequence[float],
                  budget: int, step: float) -> tuple[list[tuple[float, list[float], str]], str]:
        """Nelder-Mead from ``x0``; returns the history (f, values, key) and the stop reason."""
        from scipy.optimize import minimize

        u0 = np.array([p.to_unit(v) for p, v in zip(params, x0, strict=True)])
        history: list[tuple[float, list[float], str]] = []
        self._count = 0

        def fun(u: np.ndarray) -> float:
            if self._count >= budget:
                raise _Budget
            values = [p.from_unit(x) for p, x in zip(params, u, strict=True)]
            rec = self.evaluate(stage, config, params, values)
            self._count += 1
            history.append((float(rec["objective"]), values, rec["key"]))
            return float(rec["objective"])

        n = len(params)
        # initial simplex: a step in the unit cube, towards the interior
        simplex = [u0.copy()]
        for i in range(n):
            v = u0.copy()
            v[i] += step if u0[i] <= 1.0 - step else -step
            simplex.append(v)
        stop = "tolerance"
        try:
            res = minimize(fun, u0, method="Nelder-Mead", bounds=[(0.0, 1.0)] * n,
                           options={"initial_simplex": np.array(simplex),
                                    "xatol": self.xtol, "fatol": self.tol,
                                    "maxfev": 10 * budget + n + 1})
            if not res.success:
                stop = f"optimiser: {res.message}"
        except _Budget:
            stop = f"budget of {budget} evaluations"
        return history, stop

    def fit_stage(self, stage: str, config: Any, params: list[Parameter],
                  fine_config: Any = None) -> tuple[Any, StageResult]:
        """Fit ``params`` at ``stage``; returns the updated config and the stage result.

        With :attr:`fine` (coarse to fine, output space mapping): after the fit on this
        (coarse) configuration, the best point is evaluated on ``fine_config``; the differences
        fine - coarse of every model value are added to the coarse model and the fit repeated
        from that point (half the budget), :attr:`refine` fine evaluations in all. The stage
        result of :attr:`fine` holds the best fine evaluation.
        """
        from spinefem.config import config_to_dict

        base = config_to_dict(config)
        x0 = [p.initial(base) for p in params]
        replayed0 = self._replayed
        self.offsets.pop(stage, None)
        history, stop = self._minimize(stage, config, params, x0, self.budget, self.step)
        f_best, best, best_key = min(history, key=lambda h: h[0])
        result = StageResult(stage, [p.name for p in params], list(x0), best,
                             history[0][0], f_best, len(history),
                             self._replayed - replayed0, stop, self.data[stage].sources(),
                             best_key=best_key, initial_key=history[0][2])
        log.info("stage %s: f %.6g -> %.6g after %d evaluations (%d replayed), stop: %s; %s",
                 stage, result.objective_initial, f_best, len(history), result.replayed, stop,
                 ", ".join(f"{p.name}={v:.5g}" for p, v in zip(params, best, strict=True)))
        if self.fine is None:
            return config_with(config, params, best), result
        fine = self.fine
        fine.data[stage] = self.data[stage]
        fine._count = 0
        fine_hist: list[tuple[float, list[float], str]] = []
        x = best
        replayed_f = fine._replayed
        refine = (self.refine if isinstance(self.refine, int)
                  else int(self.refine.get(stage, self.refine.get("*", 2))))
        for k in range(refine):
            rec_f = fine.evaluate(stage, fine_config, params, x)
            fine._count += 1
            fine_hist.append((float(rec_f["objective"]), list(x), rec_f["key"]))
            log.info("stage %s: fine evaluation %d of %d: f = %.6g", stage, k + 1, refine,
                     rec_f["objective"])
            if k == refine - 1:
                break
            self.offsets.pop(stage, None)
            rec_c = self.evaluate(stage, config, params, x)
            self.offsets[stage] = [float(a["model"]) - float(b["model"]) for a, b in zip(
                rec_f["residuals"], rec_c["residuals"], strict=True)]
            log.info("stage %s: space mapping offsets (fine - coarse): %s", stage,
                     " ".join(f"{o:+.3g}" for o in self.offsets[stage]))
            hist, stop = self._minimize(stage, config, params, x, max(self.budget // 2, 2),
                                        0.05)
            history += hist
            x = min(hist, key=lambda h: h[0])[1]
        ff, fx, fkey = min(fine_hist, key=lambda h: h[0])
        fine.results.append(StageResult(
            stage, [p.name for p in params], list(x0), fx, fine_hist[0][0], ff, len(fine_hist),
            fine._replayed - replayed_f, f"space mapping, {refine} fine evaluations",
            self.data[stage].sources(), best_key=fkey, initial_key=fine_hist[0][2]))
        self._fine_config = config_with(fine_config, params, fx)
        return config_with(config, params, fx), result

    def parameters_of(self, stage: str) -> list[Parameter]:
        """The parameters of ``stage`` with this calibration's options (before --params)."""
        return stage_parameters(stage, self.sector_factors, self.facet_gaps, self.matrix)

    def _bounded(self, p: Parameter) -> Parameter:
        """``p`` with the bounds given for it in :attr:`bounds` (within its own)."""
        if p.name not in self.bounds:
            return p
        lo, hi = (float(b) for b in self.bounds[p.name])
        if not (p.lo <= lo < hi <= p.hi):
            raise InputError(f"bounds of {p.name} [{lo:g}, {hi:g}] must be an interval within "
                             f"[{p.lo:g}, {p.hi:g}]")
        return dataclasses.replace(p, lo=lo, hi=hi)

    # -------------------------------------------------------------- all stages
    def run(self) -> Any:
        """Run the stages in order; returns the calibrated configuration (collective)."""
        from spinefem.config import config_to_dict

        config = self.config
        fine_config = self.fine.config if self.fine is not None else None
        pending: list[Parameter] = []
        for stage in self.stages:
            own = [self._bounded(p) for p in self.parameters_of(stage)]
            if self.only:
                own = [p for p in own if any(fnmatch.fnmatch(p.name, pat) for pat in self.only)]
            data = self.data.get(stage) or StageData(stage)
            self.data[stage] = data
            if data.empty:
                if own:
                    log.info("stage %s: no data; %s keep their starting values%s", stage,
                             ", ".join(p.name for p in own),
                             " (varied at the next stage with data)" if self.carry else "")
                base = config_to_dict(config)
                init = [p.initial(base) for p in own]
                for cal in (self, self.fine):
                    if cal is not None:
                        cal.results.append(StageResult(stage, [p.name for p in own], init,
                                                       init, None, None, 0, 0, "no data", []))
                if self.carry:
                    pending += own
                continue
            params = pending + own
            pending = []
            if not params:
                log.info("stage %s: data but no free parameters; skipped", stage)
                continue
            log.info("stage %s: fitting %s to %d ROM points and %d pressures (%d cases per "
                     "evaluation, budget %d)", stage, ", ".join(p.name for p in params),
                     len(data.rom), len(data.pressures), len(cases_of(data)), self.budget)
            config, result = self.fit_stage(stage, config, params, fine_config)
            self.results.append(result)
            if self.fine is not None:
                fine_config = self._fine_config
        if pending:
            log.info("calibration: %s not fitted (no later stage with data)",
                     ", ".join(p.name for p in pending))
        self.calibrated = config
        if self.fine is not None:
            self.fine.calibrated = fine_config
            return fine_config
        return config

    # -------------------------------------------------------------- outputs
    def provenance_texts(self, mesh: str) -> tuple[dict[str, float], dict[str, str]]:
        """Dotted config keys of every fitted value, their values and provenance texts."""
        from spinefem.config import config_to_dict

        start = config_to_dict(self.config)
        values: dict[str, float] = {}
        texts: dict[str, str] = {}
        date = datetime.date.today().isoformat()
        for r in self.results:
            if r.objective_best is None:
                continue
            params = [p for s in STAGES for p in self.parameters_of(s) if p.name in r.parameters]
            params.sort(key=lambda p: r.parameters.index(p.name))
            by_name = dict(zip(r.parameters, r.best, strict=True))
            for key, v in config_values(start, params, [by_name[p.name] for p in params]
                                        ).items():
                values[key] = v
                owner = [p for p in params if key in p.keys]
                how = ", ".join(f"{p.name} = {by_name[p.name]:.6g}" for p in owner)
                texts[key] = (f"spinefem calibrate {date}: stage {r.stage} ({how}), data: "
                              f"{'; '.join(r.sources)}; objective {r.objective_initial:.4g} -> "
                              f"{r.objective_best:.4g} in {r.evaluations} evaluations; mesh "
                              f"{mesh}{'; ' + self.label if self.label else ''}")
        return values, texts


def _toml_number(v: float) -> str:
    return repr(float(v))


def overlay_text(values: dict[str, float], texts: dict[str, str],
                 previous: tuple[dict[str, Any], dict[str, str]] | None = None) -> str:
    """The ``calibrated.toml`` overlay (``[values.*]`` tables and ``[provenance]``).

    ``previous``: an older overlay whose values not refitted now are kept with their provenance.
    """
    flat: dict[str, float] = {}
    prov: dict[str, str] = {}
    if previous is not None:
        old_values, old_prov = previous

        def walk(tree: dict[str, Any], prefix: str) -> None:
            for k, v in tree.items():
                key = f"{prefix}.{k}" if prefix else k
                if isinstance(v, dict):
                    walk(v, key)
                else:
                    flat[key] = v
                    prov[key] = old_prov.get(key, "earlier calibration")

        walk(old_values, "")
    flat.update(values)
    prov.update(texts)
    tables: dict[str, list[tuple[str, float]]] = {}
    for key in sorted(flat):
        table, leaf = key.rsplit(".", 1)
        tables.setdefault(table, []).append((leaf, flat[key]))
    lines = ["# Calibrated values over the literature defaults, written by "
             "`spinefem calibrate --install`.",
             "# spinefem.config.load_config() applies them as the defaults; "
             "`spinefem config show` shows the provenance.", ""]
    for table, items in tables.items():
        lines.append(f"[values.{table}]")
        lines += [f"{leaf} = {_toml_number(v)}" for leaf, v in items]
        lines.append("")
    lines.append("[provenance]")
    for key in sorted(prov):
        text = prov[key].replace("\\", "\\\\").replace('"', '\\"')
        lines.append(f'"{key}" = "{text}"')
    return "\n".join(lines) + "\n"


def config_text(config: Any, values: dict[str, float], texts: dict[str, str]) -> str:
    """A plain configuration TOML (for ``--config``) of the fitted values.

    Each value is followed by a comment line with its provenance.
    """
    tables: dict[str, list[str]] = {}
    for key in sorted(values):
        table, leaf = key.rsplit(".", 1)
        tables.setdefault(table, []).append(f"{leaf} = {_toml_number(values[key])}\n"
                                            f"# ^ {texts[key]}")
    lines = ["# Calibrated parameters written by `spinefem calibrate` (use with --config).", ""]
    for table, items in tables.items():
        lines += [f"[{table}]", *items, ""]
    return "\n".join(lines)


def write_overlay(path: str | Path, values: dict[str, float], texts: dict[str, str],
                  keep_previous: bool = True) -> Path:
    """Write the overlay read by :func:`spinefem.config.calibrated_overlay` to ``path``.

    The text is validated first: it must parse and its values must form a valid configuration.
    """
    import tomllib

    from spinefem.config import calibrated_overlay, parse_config
    from spinefem.io.outputs import atomic_write_text

    path = Path(path)
    previous = calibrated_overlay(path) if keep_previous and path.is_file() else None
    text = overlay_text(values, texts, previous)
    parse_config(tomllib.loads(text)["values"])
    atomic_write_text(path, text)
    return path


def config_set(config: Any, values: dict[str, float]) -> Any:
    """A copy of ``config`` with dotted keys set to ``values`` (validated)."""
    from spinefem.config import config_to_dict, parse_config

    tree = config_to_dict(config)
    for key, value in values.items():
        _set(tree, key, value)
    return parse_config(tree)


def mesh_label(config: Any, dofs: int | None) -> str:
    """A one-line description of the mesh of a configuration."""
    d = config.mesh.divisions
    parts = ", ".join(f"{f.name} {getattr(d, f.name)}" for f in dataclasses.fields(d))
    return (f"{dofs if dofs is not None else '?'} dofs per disc ({config.mesh.element}, refine "
            f"{config.mesh.refine}; divisions {parts})")


# ------------------------------------------------------------------------------------------------
# Report


def _curve_of(rec: dict[str, Any], direction: str, one_side: bool) -> tuple[list, list]:
    for c in rec.get("cases", []):
        if c["case"] == f"rom:{_computed(direction, one_side)}":
            return c.get("moment_Nm", []), c.get("rotation_deg", [])
    return [], []


def plot_stage(cal: Calibration, result: StageResult, path: Path) -> None:
    """Moment-rotation curves before (starting values) and after the fit, with the data."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = cal.data[result.stage]
    before = cal.load_evaluation(result.initial_key, collective=False)
    after = cal.load_evaluation(result.best_key, collective=False)
    dirs = data.directions
    fig, axes = plt.subplots(1, max(len(dirs), 1), squeeze=False,
                             figsize=(3.2 * max(len(dirs), 1), 3.0))
    for ax, d in zip(axes[0], dirs, strict=False):
        for rec, style, name in ((before, "--", "first"), (after, "-", "best")):
            if rec is None:
                continue
            m, r = _curve_of(rec, d, cal.one_side)
            ax.plot([0.0, *r], [0.0, *m], style, marker="o", ms=2, label=f"spinefem {name}")
        pts = [p for p in data.rom if p.direction == d]
        ax.plot([p.rotation_deg for p in pts], [p.moment_Nm for p in pts], "ks", mfc="none",
                label="experiment")
        ax.set_title(f"L4-L5 {result.stage}: {d.replace('_', ' ')}", fontsize=8)
        ax.set_xlabel("rotation (deg)")
        ax.set_ylabel("moment (N m)")
        ax.set_ylim(0, 1.2 * max(p.moment_Nm for p in pts))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _fmt(v: Any, digits: int = 3) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return "nan" if not math.isfinite(v) else f"{v:.{digits}g}"
    return str(v)


def acceptance(rows_by_stage: dict[str, list[dict[str, Any]]]) -> list[tuple[str, str, str]]:
    """The issue's acceptance checks from the residual tables: (check, figure, verdict)."""
    out = []
    for r in rows_by_stage.get("disc", []):
        if r["kind"] == "rom" and r["moment_Nm"] in (2.5, 5.0, 7.5, 10.0):
            ok = abs(r["relative_error"]) <= 0.30
            out.append((f"disc {r['direction']} at {r['moment_Nm']:g} N*m within 30 % of "
                        f"{r['experiment']:g} deg", f"{r['model']:.2f} deg "
                        f"({100 * r['relative_error']:+.0f} %)", "met" if ok else "NOT met"))
        elif r["kind"] == "pressure":
            lo, hi = ((r["experiment"] - r["sd"], r["experiment"] + r["sd"]) if r.get("sd")
                      else (0.05, 0.2))
            ok = lo <= r["model"] <= hi
            out.append((f"{r['direction']} in [{lo:.2f}, {hi:.2f}] MPa",
                        f"{r['model']:.3f} MPa", "met" if ok else "NOT met"))
    for r in rows_by_stage.get("intact", []):
        if r["kind"] == "rom" and r["moment_Nm"] == 10.0:
            ok = abs(r["relative_error"]) <= 0.20
            out.append((f"intact {r['direction']} at 10 N*m within 20 % of "
                        f"{r['experiment']:g} deg", f"{r['model']:.2f} deg "
                        f"({100 * r['relative_error']:+.0f} %)", "met" if ok else "NOT met"))
    return out


def write_report(cal: Calibration, path: Path, mesh: str, extra: Sequence[str] = ()) -> None:
    """Write DIR/report.md and DIR/fit_<stage>.png (rank 0)."""
    from spinefem.io.outputs import atomic_write_text

    lines = [f"# spinefem calibration ({datetime.date.today().isoformat()})", "",
             f"Mesh: {mesh}. Budget {cal.budget} evaluations per stage; objective: {cal.norm} "
             f"squared relative ROM error + pressure weight x {cal.norm} squared relative "
             "pressure error.",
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
        lines += ["", f"## Stage {r.stage}", "", "| parameter | start | fitted | bounds |",
                  "|---|---|---|---|"]
        params = {p.name: cal._bounded(p) for s in STAGES
                  for p in cal.parameters_of(s)}
        for name, a, b in zip(r.parameters, r.initial, r.best, strict=True):
            p = params[name]
            lines.append(f"| {name} [{p.unit}] | {a:.5g} | {b:.5g} | [{p.lo:g}, {p.hi:g}] |")
        before = cal.load_evaluation(r.initial_key, collective=False) or {}
        after = cal.load_evaluation(r.best_key, collective=False) or {}
        rows_by_stage[r.stage] = after.get("residuals", [])
        lines += ["", "| target | experiment | first evaluation | best | error of best |",
                  "|---|---|---|---|---|"]
        for rb, ra in zip(before.get("residuals", []), after.get("residuals", []), strict=True):
            what = (f"{ra['direction']} at {ra['moment_Nm']:g} N*m (deg)" if ra["kind"] == "rom"
                    else f"{ra['direction']} (MPa)")
            lines.append(f"| {what} | {ra['experiment']:.3g} | {_fmt(rb['model'])} | "
                         f"{_fmt(ra['model'])} | {100 * ra['relative_error']:+.0f} % |")
        png = path / f"fit_{r.stage}.png"
        plot_stage(cal, r, png)
        lines += ["", f"![{r.stage}]({png.name})"]
    checks = acceptance(rows_by_stage)
    if checks:
        lines += ["", "## Acceptance checks (best evaluation of each stage)", "",
                  "| check | model | verdict |", "|---|---|---|"]
        lines += [f"| {a} | {b} | {c} |" for a, b, c in checks]
    atomic_write_text(path / "report.md", "\n".join(lines) + "\n")


# ------------------------------------------------------------------------------------------------
# The command


def _mesh_of(cal: Calibration, config: Any) -> str:
    dofs = None
    for r in cal.results:
        if r.best_key:
            rec = cal.load_evaluation(r.best_key, collective=False) or {}
            dofs = next((c.get("dofs") for c in rec.get("cases", []) if c.get("dofs")), None)
            break
    return mesh_label(config, dofs)


def _finish(cal: Calibration, config: Any, out: Path, extra: Sequence[str] = ()) -> tuple[
        dict[str, float], dict[str, str]]:
    """Write the outputs of one calibration into ``out`` (collective; rank 0 writes)."""
    from mpi4py import MPI

    from spinefem.io.outputs import atomic_write_json, atomic_write_text, provenance

    mesh = _mesh_of(cal, config)
    values, texts = cal.provenance_texts(mesh)
    if MPI.COMM_WORLD.rank == 0:
        atomic_write_text(out / "calibrated.toml", overlay_text(values, texts))
        atomic_write_text(out / "config.toml", config_text(config, values, texts))
        atomic_write_json(out / "summary.json", {
            "stages": [dataclasses.asdict(r) for r in cal.results], "values": values,
            "provenance_of_values": texts,
            **provenance(cal.calibrated, mesh={"description": mesh})})
        write_report(cal, out, mesh, extra)
    MPI.COMM_WORLD.barrier()
    return values, texts


def run_calibration(config_path: str | None, out: str | Path, stages: Sequence[str] = STAGES,
                    data: Sequence[tuple[str | None, str]] = (), shipped: bool = True,
                    pressures: bool = True, budget: int = 20, tol: float = 1e-3,
                    only: Sequence[str] = (), carry: bool = True, sector_factors: bool = False,
                    facet_gaps: bool = False, matrix: bool = False, one_side: bool = False,
                    min_moment_Nm: float = 0.0, norm: str = "mean",
                    pressure_weight: float = 1.0, increments: int = 16,
                    from_defaults: bool = False, coarse: str | None = None,
                    refine: int | dict[str, int] = 2,
                    resume: bool = False, force: bool = False,
                    install: bool | str | Path | None = None) -> Any:
    """``spinefem calibrate`` (collective): returns the calibrated configuration.

    ``install``: True writes the package overlay ``spinefem/data/calibrated.toml``; a path writes
    the overlay there; None writes only into ``out``.
    """
    from mpi4py import MPI

    from spinefem.config import CALIBRATED, load_config
    from spinefem.io.experiments import load_rom_csv
    from spinefem.io.outputs import prepare_output_dir

    out = prepare_output_dir(out, force=force, resume=resume)
    extra = [p for stage, path in data for p in load_rom_csv(path, stage=stage)]
    full = load_config(config_path, calibrated=not from_defaults)
    common = dict(stages=stages, tol=tol, only=only, carry=carry, sector_factors=sector_factors,
                  facet_gaps=facet_gaps, matrix=matrix, norm=norm,
                  one_side=one_side, pressure_weight=pressure_weight, increments=increments,
                  resume=resume)

    def stage_data():
        return collect_data(stages, extra, shipped=shipped, pressures=pressures,
                            min_moment_Nm=min_moment_Nm)

    notes: list[str] = []
    how = []  # what the provenance of every fitted value says about this run
    if config_path is not None:
        how.append(f"started from --config {Path(config_path).name}")
    if min_moment_Nm > 0:
        notes.append(f"ROM points below {min_moment_Nm:g} N*m are left out of the objective "
                     "(--min-moment-Nm).")
        how.append(f"ROM points from {min_moment_Nm:g} N*m")
    if how:
        common["label"] = ", ".join(how)
    if coarse is not None:
        cfg_coarse = load_config(coarse, calibrated=not from_defaults)
        if MPI.COMM_WORLD.rank == 0:
            (out / "coarse").mkdir(exist_ok=True)
        MPI.COMM_WORLD.barrier()
        k_max = refine if isinstance(refine, int) else max(refine.values())
        label = "; ".join([f"coarse to fine (output space mapping, {refine} evaluations per "
                           "stage on this mesh)"] + ([common.pop("label")] if how else []))
        fine = Calibration(full, out, data=stage_data(), budget=k_max, label=label, **common)
        cal = Calibration(cfg_coarse, out / "coarse", data=stage_data(), budget=budget,
                          fine=fine, refine=refine, label=label, **common)
        cal.run()
        _finish(cal, cfg_coarse, out / "coarse")
        notes.append(f"Coarse to fine: up to {budget} evaluations per stage on "
                     f"{_mesh_of(cal, cfg_coarse)} (see coarse/report.md); then {refine} "
                     "evaluations per stage on this mesh by output space mapping (the coarse "
                     "model corrected by fine - coarse at the last fine point and refitted); "
                     "'first' is the coarse optimum evaluated on this mesh.")
        cal = fine
    else:
        cal = Calibration(full, out, data=stage_data(), budget=budget, **common)
        cal.run()
    values, texts = _finish(cal, full, out, notes)
    if install:
        from importlib import resources

        target = (Path(str(resources.files("spinefem") / "data" / CALIBRATED)) if install is True
                  else Path(install))
        if MPI.COMM_WORLD.rank == 0:
            write_overlay(target, values, texts)
            log.info("calibration: installed %d values into %s", len(values), target)
        MPI.COMM_WORLD.barrier()
    return cal.calibrated
