"""The distribution of disc loads and tissue risk over a workforce doing one task.

Samples the inputs of a distributions file (anthropometry, disc area and height, lordosis,
tissue factors around the configuration's calibration, ligament factors within Pintar's SDs,
the task's load mass, distance and trunk inclination; the shipped file is
spinefem/data/population_distributions.toml, each input with its source) by scrambled Sobol
points (or a Latin hypercube), and runs each sample's whole chain: anatomy, mesh, swelling,
task loads, FE, the robust (95 % volume quantile) disc measures (spinefem lifting, per
sample).

Writes DIR/samples.csv (every sample's inputs, status and outputs), DIR/summary.csv and
DIR/exceedance.csv (the summary tables of the distributions and the limits), DIR/summary.json
(distributions per level, the exceedance probability of every tissue limit and NIOSH limit
with its 95 % interval, the surrogate's cross-validated error, first-order and total Sobol
indices, provenance), DIR/histograms.png, DIR/exceedance.png, DIR/sobol.png and
DIR/surrogate.pkl. Each finished sample is DIR/samples/sample_<i>.json, written once: --resume
runs only the samples not on disk (failed ones are kept with their error, never redone).

Engines: --engine mpi (default: under mpirun, groups of --ranks-per-sample ranks, one sample
each at a time) or --engine dask (a LocalCluster of --workers processes, or --scheduler ADDRESS,
e.g. a dask-jobqueue Slurm cluster: docs/population.md).

--surrogate DIR answers a task sweep on the Gaussian-process surrogate of the population in DIR
(--sweep NAME=START:STOP:COUNT, NAME a sampled input such as load_mass, in its own units) in
seconds; a value outside the training range is refused (exit code 2).
"""

from __future__ import annotations

import argparse

from spinefem.occupational.task import CANONICAL_TASKS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``spinefem population``."""
    src = parser.add_mutually_exclusive_group()
    src.add_argument("--task", metavar="FILE", help="task TOML file")
    src.add_argument("--canonical", choices=list(CANONICAL_TASKS),
                     help="one of the canonical tasks shipped with spinefem")
    src.add_argument("--surrogate", metavar="DIR",
                     help="answer --sweep on the surrogate of the population in DIR (no FE)")
    parser.add_argument("--sweep", action="append", default=[], metavar="NAME=START:STOP:COUNT",
                        help="with --surrogate: an input set to each of these values "
                             "(repeatable: the product of the axes)")
    parser.add_argument("--samples", type=int, default=64, help="number of samples (default 64)")
    parser.add_argument("--distributions", metavar="FILE", default=None,
                        help="input distributions TOML (default: the shipped file)")
    parser.add_argument("--method", choices=("sobol", "lhs"), default="sobol",
                        help="quasi-random Sobol points (default) or a Latin hypercube")
    parser.add_argument("--seed", type=int, default=0, help="seed of the scrambling (default 0)")
    parser.add_argument("--engine", choices=("mpi", "dask"), default="mpi",
                        help="where the samples run (default mpi)")
    parser.add_argument("--ranks-per-sample", type=int, default=1,
                        help="mpi engine: ranks per sample (must divide the ranks; default 1)")
    parser.add_argument("--workers", type=int, default=2,
                        help="dask engine: worker processes of the local cluster (default 2)")
    parser.add_argument("--scheduler", metavar="ADDRESS", default=None,
                        help="dask engine: the scheduler of a running cluster instead")
    parser.add_argument("--resume", action="store_true",
                        help="continue the run in --out: samples on disk are kept, never redone")


def run(args: argparse.Namespace) -> int:
    """Run the population study, or the surrogate sweep."""
    import logging

    from spinefem.errors import InputError

    log = logging.getLogger(__name__)
    if args.surrogate:
        from mpi4py import MPI

        from spinefem.population.study import sweep
        from spinefem.study.runner import on_root

        result = on_root(MPI.COMM_WORLD, lambda: sweep(args.surrogate, args.sweep, args.out,
                                                       force=args.force))
        log.info("sweep of %d points over %d workers written to %s", len(result["rows"]),
                 result["workers"], args.out)
        return 0
    if args.sweep:
        raise InputError("--sweep needs --surrogate DIR")
    if args.samples < 1:
        raise InputError(f"--samples = {args.samples}: must be at least 1")
    from spinefem.commands.lifting import build_task
    from spinefem.config import load_config
    from spinefem.population.study import run_population

    ns = argparse.Namespace(task=args.task, canonical=args.canonical, mass_kg=None, hold=None,
                            side=None, posture=None, trunk_flexion_deg=None,
                            load_distance_mm=None, lateral_lean_deg=None, twist_deg=None,
                            body_mass_kg=None, stature_mm=None)
    summary = run_population(build_task(ns), args.out, samples=args.samples,
                             distributions=args.distributions, config=load_config(args.config),
                             method=args.method, seed=args.seed, engine=args.engine,
                             ranks_per_sample=args.ranks_per_sample, workers=args.workers,
                             scheduler=args.scheduler, resume=args.resume, force=args.force)
    log.info("population: %s in %.0f s", summary["status"], summary["seconds"])
    for name, e in summary["exceedance"].items():
        log.info("P(%s) = %.3f [%.3f, %.3f] (%d of %d)", name, e["p"], e["ci_low"],
                 e["ci_high"], e["exceeding"], e["n"])
    return 0
