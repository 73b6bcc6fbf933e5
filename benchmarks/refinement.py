"""Mesh refinement of the sector fibre measures: the largest cell value against the 95 % quantile.

    mpirun -n 2 .venv/bin/python benchmarks/refinement.py --out DIR [--refines 1,2]
        [--radial-height 4,8,12] [--force-N 2000] [--segment L4-L5] [--stage intact]
        [--marks 10] [--config FILE] [--previous FILE] [--verbose]

For each refinement (``--refines``: ``mesh.refine``, every division multiplied; or
``--radial-height``: the annulus radial and the disc height divisions both set to each value,
the circumferential, nucleus and endplate divisions kept, so the cells shrink in the plane of
the outer rim and the endplate corner, where the peaks sit), the segment (``--stage``, default
intact; ``disc`` leaves out the posterior elements) is swollen
and compressed by a follower load (``--marks`` equal marks up to ``--force-N``), then measured: per
level and annulus sector the largest cell fibre stretch and fibre stress, their 95 % volume
quantiles (:mod:`spinefem.measures.sectors`) and the same quantiles over the cells of the middle
80 % of the disc height (``_p95_mid``: the endplate corner left out), the nucleus pressure and
the outer-annulus surface strain (:mod:`spinefem.measures.surface`). Prints a table and writes
``DIR/refinement.json`` (every number and the provenance of each refinement, rewritten after
each, so a run stopped later keeps the finished ones) and ``DIR/refinement.csv``. The change
from the coarsest to each finer mesh is printed in percent of the finer value.

``--from-coarser`` (mesh sequencing) starts each refinement after the first from the one
before it: the coarser swollen and compressed equilibria are interpolated onto the finer mesh
(``Segment.start_from``: displacements and cell pressures; the vertebrae's six dofs as they
are), and each load step is solved in one increment from its interpolated state, cut back like
any other should Newton fail there. The model is elastic without history, so the equilibrium
is the one the ramp reaches (the two agree to 4e-11 on the coarse mesh's refinements); it saves
the ramp's increments on fine meshes, where a Newton iteration costs minutes.

``--previous DIR/refinement.json`` starts from the refinements of an earlier run of the same
case (segment, stage, force, marks), so a fine mesh that needs its own configuration (its MUMPS
factors out of core, ``[solver] out_of_core = true``) joins the table of the coarser ones.
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import sys
import time
from pathlib import Path
from typing import Any

import spinefem  # noqa: F401  (orders the FEniCSx stack before mpi4py and dolfinx)

QUANTITIES = ("fibre_stretch", "fibre_stretch_p95", "fibre_stretch_p95_mid",
              "fibre_stress_MPa", "fibre_stress_MPa_p95", "fibre_stress_MPa_p95_mid")


def mid_height_quantiles(seg: Any, sectors: Any, values: dict[Any, Any]
                         ) -> dict[str, dict[str, dict[str, float]]]:
    """Per sector the 95 % volume quantiles of the cells away from the endplates (collective).

    ``values``: ``sectors.cell_values()`` of the current state.

    The cells whose centre lies in the middle 80 % of the soft disc height (the window of
    :mod:`spinefem.measures.surface`, 10 % left out next to each bony endplate): the quantile
    without the annulus-endplate corner, whose cells hold the sector's largest values.
    """
    import dolfinx
    import numpy as np

    from spinefem.measures.disc import level_geometries
    from spinefem.measures.quantile import volume_quantiles
    from spinefem.measures.sectors import QUANTILE
    from spinefem.measures.surface import ENDPLATE_MARGIN, soft_fraction

    mesh = seg.formulation.mesh
    geos = level_geometries(seg)
    columns = {"fibre_stretch_p95_mid": 0, "fibre_stress_MPa_p95_mid": 3}
    samples = {}
    for (lv, name), cells in sectors.cells.items():
        geo = geos[lv]
        t = float(seg.config.anatomy.disc(lv).endplate_thickness)
        s = soft_fraction(geo, geo.to_level(dolfinx.mesh.compute_midpoints(mesh, 3, cells)),
                          t) if cells.size else np.zeros(0)
        keep = (s >= ENDPLATE_MARGIN) & (s <= 1.0 - ENDPLATE_MARGIN)
        for key, j in columns.items():
            samples[(lv, name, key)] = (values[(lv, name)][keep, j],
                                        sectors.volume[(lv, name)][keep])
    quant = volume_quantiles(samples, QUANTILE, seg.comm)
    out: dict[str, dict[str, dict[str, float]]] = {}
    for (lv, name, key), v in quant.items():
        out.setdefault(lv, {}).setdefault(name, {})[key] = float(v)
    return out


def run_one(config: Any, segment: str, refine: int, force_N: float,
            label: str, stage: str = "intact", marks: int = 10,
            coarse: dict[str, Any] | None = None) -> dict[str, Any]:
    """Swell, compress, measure one refinement (collective on COMM_WORLD).

    ``coarse``: the ``states`` of a coarser run (``--from-coarser``), each load step then solved
    in one increment from the coarser state interpolated. The result keeps its own ``states``
    (swollen, compressed) under the key ``_states``, for the next refinement, and the
    configuration it ran with under ``_config``.
    """
    from mpi4py import MPI

    from spinefem.measures.disc import DiscMeasures
    from spinefem.measures.sectors import SectorFields
    from spinefem.segment import Segment

    start = time.perf_counter()
    if coarse is not None:  # one increment per load step, from the interpolated state
        config = dataclasses.replace(config, solver=dataclasses.replace(
            config.solver, initial_increment=1.0), swelling=dataclasses.replace(
            config.swelling, increment=1.0))
    seg = Segment(config, segment=segment, stage=stage, comm=MPI.COMM_WORLD, refine=refine)
    meas = DiscMeasures(seg)
    sectors = SectorFields(seg)
    iterations0 = seg.solver.total_iterations
    if coarse is not None:
        seg.start_from(coarse["swollen"])
    seg.swell()
    swollen = seg.field_state()
    ref = meas.snapshot()
    if coarse is not None:
        seg.start_from(coarse["compressed"])
    states = seg.compression(force_N, follower=True,
                             marks=[1.0] if coarse is not None else
                             [k / marks for k in range(1, marks + 1)])
    values = sectors.cell_values()
    measured = sectors.measure(values)
    for lv, secs in mid_height_quantiles(seg, sectors, values).items():
        for name, rec in secs.items():
            measured[lv][name].update(rec)
    div = config.mesh.divisions.scaled(refine)
    return {"label": label, "refine": refine, "dofs": seg.dofs, "force_N": states[-1].load,
            "divisions": {"radial": div.radial, "height": div.height,
                          "circumferential": div.circumferential,
                          "nucleus_ring": div.nucleus_ring, "endplate": div.endplate},
            "idp_MPa": seg.nucleus_pressure(), "height_loss_mm": meas.height_loss_mm(ref),
            "sectors": measured,
            "annulus_surface_strain_pct": meas.surface_strain_pct(ref),
            "newton_iterations": seg.solver.total_iterations - iterations0,
            "increments": len(seg.solver.records),
            "factorisations": seg.solver.factorisations,
            "started_from_coarser": coarse is not None,
            "seconds": time.perf_counter() - start,
            "_states": {"swollen": swollen, "compressed": seg.field_state()},
            "_config": config}


def table(results: list[dict[str, Any]]) -> tuple[list[str], list[list[Any]]]:
    """One row per (level, sector, quantity): the value at each refinement and the changes."""
    header = ["level", "sector", "quantity", *[r["label"] for r in results],
              *[f"change_{results[0]['label']}_to_{r['label']}_pct" for r in results[1:]]]
    rows = []
    first = results[0]
    for lv, secs in first["sectors"].items():
        for sec in secs:
            for q in QUANTITIES:
                vals = [r["sectors"][lv][sec][q] for r in results]
                # strains as stretch - 1 so the change is relative to the strain itself
                base = [v - 1.0 if q.startswith("fibre_stretch") else v for v in vals]
                changes = [100.0 * (b - base[0]) / b if b else float("nan") for b in base[1:]]
                rows.append([lv, sec, q, *vals, *changes])
    return header, rows


def previous_results(args: argparse.Namespace) -> list[dict[str, Any]]:
    """The results of ``args.previous``, checked to be of the case ``args`` asks for.

    Raises:
        ValueError: the file cannot be read or holds another case (the message names it).

    """
    import json

    try:
        old = json.loads(args.previous.read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"--previous {args.previous}: cannot read it ({exc}); give the "
                         "refinement.json of an earlier run") from None
    want = {"segment": args.segment, "stage": args.stage, "force_N": args.force_N,
            "marks": args.marks}
    diff = [f"{k} {old.get(k)!r} (asked {v!r})" for k, v in want.items() if old.get(k) != v]
    if diff:
        raise ValueError(f"--previous {args.previous} is another case: {', '.join(diff)}; give "
                         "the same --segment, --stage, --force-N and --marks")
    return list(old["results"])


def main(argv: list[str] | None = None) -> int:
    """Run the refinements and write the table (rank 0 prints and writes)."""
    from mpi4py import MPI

    from spinefem.config import load_config
    from spinefem.io.outputs import atomic_write_csv, atomic_write_json, provenance

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--refines", default="1,2")
    ap.add_argument("--radial-height", default=None,
                    help="radial = height divisions to run at refine 1 (replaces --refines)")
    ap.add_argument("--force-N", type=float, default=2000.0)
    ap.add_argument("--segment", default="L4-L5")
    ap.add_argument("--stage", default="intact",
                    help="the stage compressed (default intact; disc: no posterior elements)")
    ap.add_argument("--marks", type=int, default=10,
                    help="equal marks of the compression ramp (default 10; the model is "
                         "elastic with no history, so fewer marks reach the same state with "
                         "fewer increments on fine meshes)")
    ap.add_argument("--config", default=None)
    ap.add_argument("--out-of-core-from", type=int, default=0, metavar="N",
                    help="refinements N and finer keep their MUMPS factors on disk "
                         "($MUMPS_OOC_TMPDIR; refine 3 does not fit 24 GiB in core); 0: none "
                         "(default)")
    ap.add_argument("--from-coarser", action="store_true",
                    help="start each refinement after the first from the one before it, "
                         "interpolated, one increment per load step (mesh sequencing)")
    ap.add_argument("--previous", type=Path, default=None,
                    help="refinement.json of an earlier run of the same case: its refinements "
                         "come first in the table (e.g. refine 1 and 2 before a refine 3 run "
                         "with its factors out of core)")
    ap.add_argument("--verbose", action="store_true",
                    help="log every increment and Newton iteration (rank 0, stderr)")
    args = ap.parse_args(argv)
    if args.marks < 1:
        ap.error(f"--marks {args.marks}: give at least 1 mark")
    if args.from_coarser and args.previous:
        ap.error("--from-coarser needs the coarser states in this run: give its refinements "
                 "in --refines instead of --previous")
    try:
        results: list[dict[str, Any]] = previous_results(args) if args.previous else []
    except ValueError as exc:
        ap.error(str(exc))
    comm = MPI.COMM_WORLD
    if args.verbose:
        import logging

        from spinefem.logs import setup_logging

        setup_logging(logging.DEBUG)
    config = load_config(args.config)
    runs = []
    if args.radial_height:
        for n in (int(v) for v in args.radial_height.split(",")):
            div = dataclasses.replace(config.mesh.divisions, radial=n, height=n)
            runs.append((f"rh{n}", dataclasses.replace(
                config, mesh=dataclasses.replace(config.mesh, divisions=div, refine=1)), 1))
    else:
        runs = [(f"refine_{r}", config, int(r)) for r in args.refines.split(",")]
    if args.out_of_core_from > 0:
        ooc = dataclasses.replace(config.solver, out_of_core=True)
        runs = [(label, dataclasses.replace(cfg, solver=ooc) if refine >= args.out_of_core_from
                 else cfg, refine) for label, cfg, refine in runs]
    if comm.rank == 0:
        args.out.mkdir(parents=True, exist_ok=True)
    done = {r["label"] for r in results}
    coarse = None
    for label, cfg, refine in runs:
        if label in done:
            continue
        res = run_one(cfg, args.segment, refine, args.force_N, label, args.stage, args.marks,
                      coarse=coarse)
        states, used = res.pop("_states"), res.pop("_config")
        coarse = states if args.from_coarser else None
        gc.collect()  # the finished model's factors go before the next is built
        res["provenance"] = provenance(used, mesh={"dofs": res["dofs"], "refine": refine,
                                                  "divisions": res["divisions"]})
        results.append(res)
        if comm.rank == 0:
            atomic_write_json(args.out / "refinement.json",
                              {"segment": args.segment, "stage": args.stage,
                               "force_N": args.force_N, "marks": args.marks,
                               "results": results})
            print(f"{label}: {res['dofs']} dofs, {res['seconds']:.0f} s", flush=True)
    header, rows = table(results)
    if comm.rank == 0:
        atomic_write_csv(args.out / "refinement.csv", header, rows, comments=[
            f"benchmarks/refinement.py: {args.segment} {args.stage}, {args.force_N:g} N follower "
            "compression after swelling; fibre_stretch (-) and fibre_stress_MPa per sector: "
            "largest cell value and 95 % volume quantile (_p95); change in % of the finer "
            "value (stretches as strains, stretch - 1); provenance in refinement.json"])
        print("  ".join(header))
        for row in rows:
            print("  ".join(f"{v:.4g}" if isinstance(v, float) else str(v) for v in row))
    return 0


if __name__ == "__main__":
    sys.exit(main())
