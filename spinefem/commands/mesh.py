"""Mesh the L4-L5 and L5-S1 discs: tagged hexahedra, landmarks, cross-section pictures, report.

  spinefem mesh --out DIR [--config FILE] [--refine K] [--levels L4-L5 ...] [--annulus-only]

Writes into DIR: segment.xdmf/.h5 (mesh, cell_tags, facet_tags), segment.msh (the same for the
gmsh GUI), segment.json (anatomy, landmarks, divisions), landmarks.json,
cross_section_<level>.png and mesh_report.json
({"levels": {level: {cells, cell_type, volume_mm3, nucleus_area_fraction,
annulus_radial_divisions, height_divisions, sector_cells, min_scaled_jacobian, ...}}}).
Bad anatomy (self-intersecting outline, fewer than 8 points, nucleus fraction outside
(0.2, 0.8), a negative height) is reported in one line with exit code 2.
"""

from __future__ import annotations

import argparse
from typing import Any

from spinefem.names import LEVELS

LEVEL_CHOICES = LEVELS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``spinefem mesh``."""
    parser.add_argument("--refine", type=int, default=None, metavar="K",
                        help="multiply every mesh division by K (default: mesh.refine of the "
                             "configuration, 1 = 8 radial x 8 height annulus divisions)")
    parser.add_argument("--levels", nargs="+", choices=LEVEL_CHOICES, default=None,
                        help="levels to mesh (default: both)")
    parser.add_argument("--annulus-only", action="store_true",
                        help="leave the nucleus out (a cavity; the annulus_only stage)")


def effective_anatomy(cfg: Any) -> Any:
    """The SegmentAnatomy of a configuration (published defaults if it has none yet)."""
    from spinefem.geometry.anatomy import SegmentAnatomy

    anatomy = getattr(cfg, "anatomy", None)
    return anatomy if isinstance(anatomy, SegmentAnatomy) else SegmentAnatomy()


def run(args: argparse.Namespace) -> int:
    """Build, check, save and report the disc meshes (collective under MPI)."""
    import json

    from mpi4py import MPI

    from spinefem.config import load_config
    from spinefem.errors import InputError
    from spinefem.geometry.builder import build_segment
    from spinefem.geometry.io import save_segment
    from spinefem.geometry.plot import plot_cross_section
    from spinefem.io.outputs import atomic_write_json, prepare_output_dir, provenance

    comm = MPI.COMM_WORLD
    cfg = load_config(args.config)
    refine = args.refine if args.refine is not None else int(getattr(cfg.mesh, "refine", 1))
    if refine < 1 or refine > 8:
        raise InputError(f"--refine {refine} is out of range [1, 8]")
    anatomy = effective_anatomy(cfg)
    levels = tuple(args.levels) if args.levels else LEVEL_CHOICES
    out = prepare_output_dir(args.out, force=args.force, comm=comm)

    segmesh = build_segment(anatomy, refine=refine, comm=comm, levels=levels,
                            divisions=cfg.mesh.divisions,
                            include_nucleus=not args.annulus_only,
                            msh_path=str(out / "segment.msh"))
    save_segment(segmesh, out / "segment")
    report = segmesh.report()
    if comm.rank == 0:
        for level, grid in segmesh.grids.items():
            plot_cross_section(grid, out / f"cross_section_{level}.png",
                               title=f"{level}: nucleus and annulus sectors")
        (out / "landmarks.json").write_text(json.dumps(segmesh.landmarks.to_dict(), indent=1),
                                            encoding="utf-8")
        report["provenance"] = provenance(cfg, mesh={"cells": report["total_cells"]}, comm=comm)
        atomic_write_json(out / "mesh_report.json", report)
    comm.barrier()
    return 0
