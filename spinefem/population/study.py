"""The population study: a task over a sampled workforce, resumable, on MPI groups or dask.

:func:`run_population` (``spinefem population``) draws the inputs
(:mod:`spinefem.population.distributions`), runs the samples not on disk yet
(:mod:`spinefem.population.engine`; each a whole chain, :mod:`spinefem.population.chain`), then
on rank 0 writes into ``out``:

- ``samples.csv``: one row per sample, its inputs, status, error and every output (so users
  can redo any statistic), ``inputs.csv``: the drawn inputs (written before any solve);
- ``summary.csv`` (the summary table: n, mean, SD, min, quantiles, max of every output) and
  ``exceedance.csv`` (every limit: k of n above it, p, its 95 % interval, the failed-sample
  bounds, the source);
- ``summary.json``: counts by status and the failures with their errors, the distribution of
  every output per level, the exceedance probability of every limit with its 95 % interval,
  the surrogate's cross-validated errors, the Sobol indices, the distributions used (with
  sources) and provenance (configuration, versions, mesh size, engine);
- ``surrogate.pkl`` (for ``--surrogate``), ``histograms.png``, ``exceedance.png``,
  ``sobol.png``.

The tissue inputs are factors on the configuration as loaded (``load_config``: the shipped
calibration, or ``--config``), so a study samples around whichever calibration is installed.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from mpi4py import MPI

import numpy as np

from spinefem.errors import InputError
from spinefem.names import LEVELS
from spinefem.population import chain, statistics
from spinefem.population.distributions import Distributions, load_distributions
from spinefem.population.engine import ENGINES, SampleStore, run_dask, run_mpi

__all__ = ["run_population", "sample_work", "sweep"]

log = logging.getLogger(__name__)

#: outputs whose distributions and histograms the summary shows first
MAIN = ("idp_{v}_MPa", "fibre_strain_p95_{v}", "fibre_stress_p95_{v}_MPa", "compression_{v}_N",
        "surface_circumferential_max_{v}_pct")


def sample_work(base: chain.Base, inputs: Sequence[Any], index: int,
                values: Mapping[str, float], comm: Any) -> dict[str, Any]:
    """One sample's chain (module level, so that a dask worker can unpickle it)."""
    return chain.run_sample(base, inputs, index, values, comm)


def _params(base: chain.Base, dist: Distributions, samples: int, method: str, seed: int,
            ranks_per_sample: int) -> dict[str, Any]:
    """What defines the run (checked on --resume). Sobol points do not depend on n."""
    import json

    from spinefem.study.store import config_sha256

    record = {"task": base.task.to_dict(), "distributions": dist.to_dict()["inputs"],
              "correlation": dist.correlation.tolist(), "method": method, "seed": seed,
              "samples": samples if method == "lhs" else None,
              "ranks_per_sample": ranks_per_sample,
              "load_model": dataclasses.asdict(base.load_params),
              "axial_moment_cap_Nm": base.axial_moment_cap_Nm,
              "config_sha256": config_sha256(base.config)}
    return json.loads(json.dumps(record, default=str))


def run_population(task: Any, out: str | Path, samples: int = 64,
                   distributions: str | Path | Distributions | None = None, config: Any = None,
                   method: str = "sobol", seed: int = 0, engine: str = "mpi",
                   ranks_per_sample: int = 1, workers: int = 2, scheduler: str | None = None,
                   client: Any = None, resume: bool = False, force: bool = False,
                   surrogate: bool = True, sobol_n: int = 512, comm: Any = None,
                   load_params: Any = None) -> dict[str, Any]:
    """Run the population study of ``task`` into ``out``; the summary (every rank).

    Collective on ``comm`` (default COMM_WORLD). ``engine`` ``mpi``: the samples on groups of
    ``ranks_per_sample`` ranks; ``dask``: on ``client``, the scheduler at ``scheduler``, or a
    LocalCluster of ``workers`` processes (one rank only). ``resume``: the samples on disk are
    kept and never redone (the same task, distributions, method, seed and configuration, else
    an InputError before any file changes); with the Sobol method ``samples`` may grow.
    """
    from spinefem.config import load_config
    from spinefem.io.outputs import prepare_output_dir
    from spinefem.study.runner import on_root

    comm = MPI.COMM_WORLD if comm is None else comm
    if engine not in ENGINES:
        raise InputError(f"--engine = {engine!r}: expected one of {', '.join(ENGINES)}")
    if engine == "dask" and comm.size > 1:
        raise InputError("--engine dask runs its samples on dask workers: start it on one rank "
                         "(without mpirun)")
    dist = (distributions if isinstance(distributions, Distributions)
            else load_distributions(distributions))
    base = chain.Base(task, config if config is not None else load_config(), load_params)
    values = dist.sample(samples, method, seed)
    items = [(i, dict(zip(dist.names, map(float, row), strict=True)))
             for i, row in enumerate(values)]
    # a target the model does not have (or a median it refuses) is an error of the file,
    # found on every rank before anything is written; a single refused sample is recorded
    median = dist.values(np.full((1, len(dist.names)), 0.5))[0]
    chain.sample_model(base, dist.inputs, dict(zip(dist.names, median, strict=True)))
    start = time.perf_counter()
    path = prepare_output_dir(out, force=force, resume=resume, comm=comm)
    store = SampleStore(path / "samples", _params(base, dist, samples, method, seed,
                                                  ranks_per_sample))

    def open_store() -> list[int]:
        store.open(resume)
        _write_inputs(path / "inputs.csv", dist, items)
        return sorted(store.done())

    done = set(on_root(comm, open_store))
    todo = [it for it in items if it[0] not in done]
    if comm.rank == 0:
        log.info("population: %d samples, %d on disk, %d to run (%s engine)", len(items),
                 len(items) - len(todo), len(todo), engine)
    work = functools.partial(sample_work, base, dist.inputs)
    if engine == "mpi":
        run_mpi(todo, work, store, comm, ranks_per_sample)
    else:
        run_dask(todo, work, store, client=client, scheduler=scheduler, workers=workers)
    comm.barrier()
    solved = time.perf_counter() - start
    summary = _on_root_idle(comm, lambda: _finish(path, store, dist, base, len(items), engine,
                                                  (len(todo), solved), surrogate, sobol_n,
                                                  comm))
    comm.barrier()
    return summary


def _on_root_idle(comm: Any, work: Any) -> Any:
    """:func:`spinefem.study.runner.on_root`, the other ranks sleeping meanwhile.

    The statistics and the surrogate take minutes on rank 0; a blocking broadcast would keep
    the waiting ranks spinning on the cores rank 0 needs.
    """
    from spinefem.study.runner import on_root

    if comm.size > 1:
        request = comm.Ibarrier() if comm.rank != 0 else None
        if request is not None:
            while not request.Test():
                time.sleep(0.05)
            return on_root(comm, lambda: None)
    try:
        result = work()
    except Exception as exc:  # raised on every rank by on_root below
        error: Exception | None = exc
        result = None
    else:
        error = None
    if comm.size > 1:
        comm.Ibarrier().Wait()

    def outcome() -> Any:
        if error is not None:
            raise error
        return result

    return on_root(comm, outcome)


def _write_inputs(path: Path, dist: Distributions, items: Sequence[tuple[int, dict]]) -> None:
    from spinefem.io.outputs import atomic_write_csv

    atomic_write_csv(path, ["index", *dist.names],
                     [[i, *(v[k] for k in dist.names)] for i, v in items],
                     comments=[f"{i.name}: {i.distribution} {i.params} in {list(i.bounds)} "
                               f"({i.mode}) -> {', '.join(i.targets)}" for i in dist.inputs])


def _finish(path: Path, store: SampleStore, dist: Distributions, base: chain.Base, n: int,
            engine: str, ran: tuple[int, float], surrogate: bool, sobol_n: int, comm: Any
            ) -> dict[str, Any]:
    """Statistics, surrogate, tables, figures and the summary (rank 0).

    ``ran``: the samples this run solved and the seconds from its start to their end.
    """
    from spinefem.io.outputs import atomic_write_csv, atomic_write_json, provenance
    from spinefem.population import surrogate as sg

    records = [r for i, r in sorted(store.done().items()) if i < n]
    judged = statistics.limits()
    summary = statistics.summarise(records, chain.OUTPUTS, judged)
    summary["main"] = {lv: {m.format(v=lv.replace("-", "")): summary["distributions"][
        m.format(v=lv.replace("-", ""))] for m in MAIN} for lv in LEVELS}
    header = ["index", *dist.names, "status", "error", "seconds", *chain.OUTPUTS]
    atomic_write_csv(path / "samples.csv", header, [
        [r["index"], *(r["inputs"][k] for k in dist.names), r["status"], r["error"],
         r.get("seconds", math.nan), *(r["outputs"].get(c, math.nan) for c in chain.OUTPUTS)]
        for r in records])
    model = None
    if surrogate:
        try:
            model = sg.fit(records, dist.names)
            model.save(path / "surrogate.pkl")
            summary["surrogate"] = {"kind": "Gaussian process (scikit-learn)",
                                    "n_train": model.n_train, "cross_validated": model.cv,
                                    "training_range": {k: [float(a), float(b)] for k, a, b in
                                                       zip(model.inputs, model.lo, model.hi,
                                                           strict=True)}}
            summary["sobol"] = sg.sobol_indices(model, dist, list(model.models), n=sobol_n)
        except InputError as exc:
            summary["surrogate"] = {"error": str(exc)}
    mesh = next(({"dofs": r.get("dofs"), "refine": base.config.mesh.refine,
                  "divisions": dataclasses.asdict(base.config.mesh.divisions)}
                 for r in records if r.get("dofs")), None)
    summary["distributions_used"] = dist.to_dict()
    summary["task"] = base.task.to_dict()
    summary["this_run"] = {"samples_solved": ran[0], "seconds_to_solve": ran[1],
                           "samples_per_hour": 3600.0 * ran[0] / ran[1] if ran[0] else None}
    summary["seconds_per_sample"] = statistics.distribution(
        [r.get("seconds", math.nan) for r in records])
    summary["seconds"] = ran[1]
    summary["provenance"] = provenance(base.config, mesh=mesh, comm=comm, engine=engine)
    atomic_write_json(path / "summary.json", summary)
    for name, table in (("summary.csv", statistics.distribution_table),
                        ("exceedance.csv", statistics.exceedance_table)):
        header, rows = table(summary)
        counts = ", ".join(f"{k} {v}" for k, v in summary["status"].items())
        atomic_write_csv(path / name, header, rows, comments=[
            f"{summary['samples']} samples ({counts}); only the ok ones enter"])
    try:
        from spinefem.plots.population import plot_exceedance, plot_histograms, plot_sobol

        plot_histograms(records, path / "histograms.png", judged)
        plot_exceedance(records, path / "exceedance.png", judged)
        if "sobol" in summary:
            plot_sobol(summary["sobol"], path / "sobol.png")
    except Exception as exc:  # figures must not lose the numbers
        log.warning("figures not written: %s", exc)
    return summary


# ------------------------------------------------------------------------------------------------
# The task sweep on the surrogate.


def parse_sweep(specs: Sequence[str], names: Sequence[str]) -> dict[str, list[float]]:
    """``NAME=START:STOP:COUNT`` or ``NAME=V1,V2,...`` -> values by input name (one line errors)."""
    out: dict[str, list[float]] = {}
    for spec in specs:
        name, sep, rest = spec.partition("=")
        if not sep or name not in names:
            raise InputError(f"--sweep {spec!r}: NAME=START:STOP:COUNT or NAME=V1,V2 with NAME "
                             f"one of the sampled inputs ({', '.join(names)})")
        try:
            if ":" in rest:
                a, b, c = rest.split(":")
                if int(c) < 1:
                    raise ValueError
                vals = np.linspace(float(a), float(b), int(c)).tolist()
            else:
                vals = [float(v) for v in rest.split(",")]
        except ValueError:
            raise InputError(f"--sweep {spec!r}: START:STOP:COUNT (COUNT >= 1) or a comma list "
                             "of numbers") from None
        if not all(math.isfinite(v) for v in vals):
            raise InputError(f"--sweep {spec!r}: values must be finite")
        out[name] = vals
    if not out:
        raise InputError("--surrogate needs at least one --sweep NAME=START:STOP:COUNT")
    return out


def sweep(source: str | Path, specs: Sequence[str], out: str | Path, force: bool = False
          ) -> dict[str, Any]:
    """A task sweep on the surrogate of the population in ``source`` (rank 0's work, serial).

    Each point of the sweep (the product of the ``specs`` axes) sets those inputs for every
    worker of the FE population (the other inputs as sampled) and predicts the outputs; per
    point: mean, 5 % and 95 % quantile of each surrogate output over the workers, the mean GP
    SD, and the fraction above the fibre strain limit. Writes ``sweep.csv`` and
    ``sweep.json`` into ``out``.
    """
    import itertools
    import json

    from spinefem.io.outputs import atomic_write_csv, atomic_write_json, prepare_output_dir
    from spinefem.population.surrogate import Surrogate

    source = Path(source)
    model = Surrogate.load(source / "surrogate.pkl")
    axes = parse_sweep(specs, model.inputs)
    grid = list(itertools.product(*axes.values()))
    for point in grid:  # refuse before anything is written
        x = model.lo.copy()
        for name, v in zip(axes, point, strict=True):
            x[model.inputs.index(name)] = v
        model.check_range(x[None, :], "--sweep")
    records = [json.loads(p.read_text(encoding="utf-8"))
               for p in sorted((source / "samples").glob("sample_*.json"))]
    X0 = np.array([[r["inputs"][k] for k in model.inputs] for r in records
                   if r["status"] == "ok"], float)
    strain_limit = next(lim.value for lim in statistics.limits() if lim.name == "fibre_strain")
    path = prepare_output_dir(out, force=force, comm=MPI.COMM_SELF)
    header = [*axes]
    rows = []
    for t in model.models:
        header += [f"{t}_mean", f"{t}_p05", f"{t}_p95", f"{t}_gp_sd"]
    header.append("p_fibre_strain_above_limit")
    for point in grid:
        X = X0.copy()
        for name, v in zip(axes, point, strict=True):
            X[:, model.inputs.index(name)] = v
        row: list[Any] = list(point)
        for t in model.models:
            mean, sd = model.predict(X, t, return_std=True)
            row += [float(mean.mean()), float(np.quantile(mean, 0.05)),
                    float(np.quantile(mean, 0.95)), float(sd.mean())]
        if "fibre_strain_p95_max" in model.models:
            row.append(float(np.mean(model.predict(X, "fibre_strain_p95_max") > strain_limit)))
        else:
            row.append(math.nan)
        rows.append(row)
    atomic_write_csv(path / "sweep.csv", header, rows)
    result = {"source": str(source), "axes": axes, "workers": len(X0), "columns": header,
              "rows": rows, "cross_validated": model.cv}
    atomic_write_json(path / "sweep.json", result)
    return result
