"""One sample of a population: inputs -> anatomy, tissues, task -> mesh, swelling, FE, measures.

:func:`sample_model` lays a sample's values over the base (the task, the configuration as
loaded, the link-segment parameters) by their targets (:mod:`spinefem.population.distributions`).
The load model's disc wedge angles follow the sampled anatomy: each level's wedge is the base
load model's plus the change of the FE disc's wedge (``DiscAnatomy.wedge_angle_deg``) from the
base anatomy, so the nominal worker gives the loads of ``spinefem lifting``. An offset on the
load distance of a task that leaves it to the posture (the stoop, the carries) is an offset
from the distance the load model derives for the sampled worker and posture.

:func:`run_sample` is the whole chain on a communicator: a :class:`LiftingModel` of the sample's
configuration (its own mesh, its own swelling pre-step), every posture of the task ramped from
the swollen state, and the measures of :func:`measures`: per level the load model's compression
(NIOSH), the nucleus pressure, the robust (95 % volume quantile) fibre strain and fibre stress of
each annulus sector and their largest sector, the outer-annulus surface strain; for a task of
several postures, the largest value over the postures. A sample whose inputs the model refuses
(an InputError: an outline that is not star-shaped, ...) or whose ramp does not converge is a
record with ``status`` ``invalid`` or ``not_converged`` and the error, never dropped.
"""

from __future__ import annotations

import dataclasses
import gc
import logging
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from spinefem.errors import ConvergenceError, InputError, SpinefemError
from spinefem.names import LEVELS

__all__ = ["OUTPUTS", "Base", "apply_values", "measures", "run_sample", "sample_model"]

log = logging.getLogger(__name__)

SECTORS = ("anterior", "antero-lateral", "lateral", "postero-lateral", "posterior")


def _lv(level: str) -> str:
    return level.replace("-", "")


def _sec(sector: str) -> str:
    return sector.replace("-", "_")


def output_names() -> list[str]:
    """The output columns of a sample, in order."""
    names = []
    for lv in LEVELS:
        v = _lv(lv)
        names += [f"compression_{v}_N", f"idp_{v}_MPa", f"fibre_strain_p95_{v}",
                  f"fibre_stress_p95_{v}_MPa", f"surface_axial_max_{v}_pct",
                  f"surface_circumferential_max_{v}_pct"]
        names += [f"fibre_strain_p95_{v}_{_sec(s)}" for s in SECTORS]
        names += [f"fibre_stress_p95_{v}_{_sec(s)}_MPa" for s in SECTORS]
    return [*names, "fibre_strain_raw_max", "fibre_strain_p95_max", "fibre_stress_p95_max_MPa",
            "idp_max_MPa"]


#: every output column of a sample record
OUTPUTS = tuple(output_names())

#: the target whose offset, on a task that leaves it unset, is from the load model's own value
DISTANCE = "task.posture.load_distance_mm"


@dataclass(frozen=True)
class Base:
    """What a sample varies around: the task, the model configuration, the load model."""

    task: Any
    config: Any
    load_params: Any = None
    axial_moment_cap_Nm: float = 10.0

    def __post_init__(self) -> None:
        if self.load_params is None:
            from spinefem.occupational.loadmodel import LoadModelParameters

            object.__setattr__(self, "load_params", LoadModelParameters())


# ------------------------------------------------------------------------------------------------
# Values onto the model.


def _get(obj: Any, path: list[str], key: str) -> Any:
    for part in path:
        if not dataclasses.is_dataclass(obj) or not hasattr(obj, part):
            raise InputError(f"distributions: target {key!r}: no key '{part}' there")
        obj = getattr(obj, part)
    return obj


def _set(obj: Any, path: list[str], value: Any, key: str) -> Any:
    if not dataclasses.is_dataclass(obj) or not hasattr(obj, path[0]):
        raise InputError(f"distributions: target {key!r}: no key '{path[0]}' there")
    if len(path) == 1:
        return dataclasses.replace(obj, **{path[0]: value})  # type: ignore[type-var]
    return dataclasses.replace(obj, **{path[0]: _set(getattr(obj, path[0]), path[1:], value,
                                                      key)})  # type: ignore[type-var]


def _combine(mode: str, base: Any, x: float, exponent: float, key: str) -> float:
    if mode == "value":
        return float(x)
    if base is None or isinstance(base, bool) or not isinstance(base, int | float):
        raise InputError(f"distributions: target {key!r} has no number to take a {mode} of "
                         f"(it is {base!r}); set it in the task or configuration, or use "
                         "mode = \"value\"")
    return float(base) * float(x) ** exponent if mode == "factor" else float(base) + float(x)


def _task_values(task: Any, key: str, mode: str, x: float, exponent: float) -> Any:
    from spinefem.occupational.task import parse_task

    parts = key.split(".")[1:]
    data = task.to_dict()
    if parts[0] == "posture":
        postures = data["posture"] if isinstance(data["posture"], list) else [data["posture"]]
        if len(parts) != 2:
            raise InputError(f"distributions: target {key!r}: task.posture.KEY expected")
        for p in postures:
            p[parts[1]] = _combine(mode, p.get(parts[1]), x, exponent, key)
    else:
        if len(parts) != 2 or parts[0] not in ("worker", "load") or \
                not isinstance(data.get(parts[0]), dict) or parts[1] not in data[parts[0]]:
            raise InputError(f"distributions: target {key!r}: task.worker.KEY, task.load.KEY "
                             "or task.posture.KEY expected")
        data[parts[0]][parts[1]] = _combine(mode, data[parts[0]][parts[1]], x, exponent, key)
    return parse_task(data)


def apply_values(base: Base, inputs: Any, values: Mapping[str, float]) -> tuple[Any, Any, Any]:
    """(config, task, load_params) of one sample: ``values`` by input name over ``base``.

    ``inputs``: the :class:`~spinefem.population.distributions.Input` list. An out-of-range
    result is an InputError naming the target (the model's own bounds).
    """
    config, task, lp = base.config, base.task, base.load_params
    derived: list[float] = []
    for inp in inputs:
        x = float(values[inp.name])
        for key in inp.targets:
            root, *path = key.split(".")
            if key == DISTANCE and inp.mode == "offset" and any(
                    p.load_distance_mm is None for p in task.postures):
                derived.append(x)
            elif root == "task":
                task = _task_values(task, key, inp.mode, x, inp.exponent)
            elif root == "config":
                value = _combine(inp.mode, _get(base.config, path, key), x, inp.exponent, key)
                config = _set(config, path, value, key)
            else:
                value = _combine(inp.mode, _get(base.load_params, path, key), x, inp.exponent,
                                 key)
                lp = _set(lp, path, value, key)
    # the load model's disc wedges follow the FE anatomy's change from the base anatomy
    alignment = lp.alignment
    for lv, name in (("L4-L5", "wedge_L4L5_deg"), ("L5-S1", "wedge_L5S1_deg")):
        change = (config.anatomy.disc(lv).wedge_angle_deg()
                  - base.config.anatomy.disc(lv).wedge_angle_deg())
        alignment = dataclasses.replace(alignment, **{name: getattr(alignment, name) + change})
    lp = dataclasses.replace(lp, alignment=alignment)
    if derived:
        task = _offset_derived_distance(task, lp, sum(derived))
    return config, task, lp


def _offset_derived_distance(task: Any, lp: Any, offset: float) -> Any:
    """``task`` with ``offset`` on each posture's load distance, an unset one the load model's.

    A task that leaves the load distance to the posture (the stoop's bag under the shoulders,
    the bag on the back) has no number to offset; its base is the distance the load model
    derives for this sample's worker and posture (after every other input is applied), so the
    nominal worker keeps the loads of ``spinefem lifting``.
    """
    from spinefem.occupational.loadmodel import loads_for_posture

    postures = tuple(dataclasses.replace(p, load_distance_mm=offset + (
        p.load_distance_mm if p.load_distance_mm is not None
        else loads_for_posture(task.worker, task.load, p, lp).load_distance_mm))
        for p in task.postures)
    return dataclasses.replace(task, postures=postures)


def sample_model(base: Base, inputs: Any, values: Mapping[str, float]) -> tuple[Any, Any, Any]:
    """:func:`apply_values`, with any refusal of the model as one InputError line."""
    try:
        return apply_values(base, inputs, values)
    except InputError:
        raise
    except (TypeError, ValueError) as exc:
        raise InputError(f"sample values refused: {exc}") from None


# ------------------------------------------------------------------------------------------------
# Measures.


def measures(loads: Any, results: list[Any]) -> dict[str, float]:
    """The output columns of a sample from its postures' loads and FE results (worst posture)."""
    out: dict[str, float] = {k: -math.inf for k in OUTPUTS}

    def take(key: str, value: float) -> None:
        out[key] = max(out[key], float(value))

    for pl, res in zip(loads, results, strict=True):
        for lv in LEVELS:
            v = _lv(lv)
            take(f"compression_{v}_N", pl[lv].compression_N)
            take(f"idp_{v}_MPa", res.idp_MPa[lv])
            secs = res.sectors[lv]
            for s in SECTORS:
                take(f"fibre_strain_p95_{v}_{_sec(s)}", secs[s]["fibre_stretch_p95"] - 1.0)
                take(f"fibre_stress_p95_{v}_{_sec(s)}_MPa", secs[s]["fibre_stress_MPa_p95"])
                take("fibre_strain_raw_max", secs[s]["fibre_stretch"] - 1.0)
            take(f"fibre_strain_p95_{v}", max(secs[s]["fibre_stretch_p95"] for s in SECTORS)
                 - 1.0)
            take(f"fibre_stress_p95_{v}_MPa", max(secs[s]["fibre_stress_MPa_p95"]
                                                  for s in SECTORS))
            surf = res.surface_strain_pct.get(lv, {})
            take(f"surface_axial_max_{v}_pct", surf.get("axial_max", math.nan))
            take(f"surface_circumferential_max_{v}_pct", surf.get("circumferential_max",
                                                                  math.nan))
    for lv in LEVELS:
        v = _lv(lv)
        take("fibre_strain_p95_max", out[f"fibre_strain_p95_{v}"])
        take("fibre_stress_p95_max_MPa", out[f"fibre_stress_p95_{v}_MPa"])
        take("idp_max_MPa", out[f"idp_{v}_MPa"])
    return {k: (v if math.isfinite(v) else math.nan) for k, v in out.items()}


def run_sample(base: Base, inputs: Any, index: int, values: Mapping[str, float],
               comm: Any) -> dict[str, Any]:
    """The whole chain for one sample on ``comm`` (collective); its record (every rank).

    ``status``: ``ok``; ``not_converged`` (a posture's ramp stopped: its outputs are those of
    the last converged load fraction, kept for inspection and left out of the statistics);
    ``invalid`` (the model refused the sampled values, or a solve failed with a spinefem error).
    """
    from spinefem.occupational.lifting import LiftingModel, LiftingOptions
    from spinefem.occupational.loadmodel import loads_for_task

    start = time.perf_counter()
    record: dict[str, Any] = {"index": int(index),
                              "inputs": {k: float(v) for k, v in values.items()},
                              "status": "ok", "error": "", "outputs": {}}
    model = None
    try:
        config, task, lp = sample_model(base, inputs, values)
        loads = loads_for_task(task, lp)
        model = LiftingModel(config, comm=comm,
                             options=LiftingOptions(axial_moment_cap_Nm=base.axial_moment_cap_Nm))
        results = [model.run_posture(p) for p in loads]
        record["outputs"] = measures(loads, results)
        bad = [r for r in results if not r.converged]
        if bad:
            record["status"] = "not_converged"
            record["error"] = (f"posture {bad[0].index} stopped at lambda = "
                               f"{bad[0].load_factor:.4g}: {bad[0].error}")
        record.update(dofs=model.dofs, iterations=sum(r.iterations for r in results),
                      load_factor=min(r.load_factor for r in results))
    except SpinefemError as exc:
        record["status"] = "not_converged" if isinstance(exc, ConvergenceError) else "invalid"
        record["error"] = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
    finally:
        del model
        gc.collect()
    record["seconds"] = time.perf_counter() - start
    record["ranks"] = int(comm.size)
    if record["status"] != "ok":
        log.warning("sample %d: %s (%s)", index, record["status"], record["error"])
    return record
