"""Axial compression: nucleus pressure, disc height loss, bulge and the stress path (Fig. 10).

Swells the discs (the pre-step), then compresses the segment with the caudal vertebra fixed:
a dead load along -z of the test frame, or (--follower) a follower load along the line through
the vertebral body centres at every level. Every converged increment is recorded.

Writes DIR/summary.json (idp_MPa, height_loss_mm, bulge_mm and bulge_max_mm keyed by level and
sector, nucleus stresses, the per-sector fibre strain and stresses (largest cell value and 95 %
volume quantile), the outer-annulus surface strain, the Adams et al. 1996 comparison at 2000 N,
provenance),
DIR/increments.csv (level,force_N,idp_MPa,height_loss_mm,iterations), DIR/stress_path.csv
(level,x_mm,s_horizontal_MPa,s_vertical_MPa,region,in_nucleus: the mid-sagittal
antero-posterior path at mid-height of each disc, compression positive), DIR/idp_force.png,
DIR/stress_path.png (with the +-1 SD band of Adams et al. 1996), DIR/bulge.png and
DIR/cases/compression.json (the case record, rewritten after every increment).

While it runs, the model state is saved (write then rename) after the swelling pre-step and at
every ramp point of --increments, to DIR/cases/compression.state<k> (only the latest is kept;
a completed run removes it). --resume reuses a completed run of the same options and
configuration (and only rewrites the tables and figures), or continues an interrupted one from
its last saved point, with the same numbers as an uninterrupted run (on the same number of
ranks; with another number of ranks the saved state does not fit and the run starts again).
--resume with other options or another configuration (the values --config resolves to) than
the stored run is an error (exit code 2).
"""

from __future__ import annotations

import argparse

from spinefem.io import fields
from spinefem.names import SEGMENTS, STAGES


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``spinefem compression``."""
    parser.add_argument("--force-N", type=float, required=True, dest="force_N",
                        help="compressive force in N (e.g. 2000)")
    parser.add_argument("--follower", action="store_true",
                        help="follower load through the body centres (default: dead load)")
    parser.add_argument("--segment", choices=list(SEGMENTS), default="L4-S1",
                        help="segment to load (default L4-S1)")
    parser.add_argument("--stage", choices=list(STAGES), default="intact",
                        help="stage of the step-wise protocol (default intact)")
    parser.add_argument("--refine", type=int, default=None,
                        help="mesh refinement (default: the configuration's, 1)")
    parser.add_argument("--swelling-dT", type=float, default=None,
                        help="swelling pre-step size in degC (default: the configuration's)")
    parser.add_argument("--increments", type=int, default=10,
                        help="ramp points to land on exactly, evenly spaced (default 10); "
                             "2000 N is always one of them when below the force")
    parser.add_argument("--path-points", type=int, default=41,
                        help="points of each mid-sagittal stress path (default 41)")
    parser.add_argument("--resume", action="store_true",
                        help="continue the run in --out (same options and configuration): "
                             "a completed run is reused, an interrupted one continues from "
                             "its last saved ramp point (states in DIR/cases, removed once "
                             "complete)")
    fields.add_argument(parser, "the force in N")


def run(args: argparse.Namespace) -> int:
    """Run the compression study."""
    from spinefem.config import load_config
    from spinefem.study.compression import CompressionStudy

    config = load_config(args.config)
    study = CompressionStudy(config, force_N=args.force_N, follower=args.follower,
                             segment=args.segment, stage=args.stage, refine=args.refine,
                             swelling_dT=args.swelling_dT, increments=args.increments,
                             path_points=args.path_points)
    study.run(args.out, force=args.force, resume=args.resume, fields=args.fields)
    study.print_table()
    return 0
