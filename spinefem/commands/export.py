"""Export a disc stage to another solver: an FEBio 4 input file (.feb) to cross-check spinefem.

  spinefem export febio --out DIR [--level L4-L5|L5-S1] [--stage disc|annulus_only]
      [--direction flexion] [--moment 7.5] [--matrix neo-hookean|yeoh] [--config FILE]

Writes DIR/disc_<level>_<stage>_<direction>.feb (febio_spec 4.0): the level's hexahedral disc in
the test frame (mm, N, MPa; x anterior, y left, z cranial), one part per region (five annulus
sectors with left and right sides, nucleus, bony endplates), the annulus as an uncoupled solid
mixture of a matrix and two fibre families (fiber-exp-pow-uncoupled, per-element fibre
directions, the sector coefficients), the interfaces tied to two rigid bodies at spinefem's
reference points (the caudal one fixed), a pure moment about the direction's axis ramped to
--moment on the cranial one, output requests and a static control section. Only the disc stages
are exported (no ligaments, no facets); the swelling pre-step is not (compare with
--swelling-dT 0). Also writes DIR/spinefem_compare.toml (the configuration under which spinefem
solves the same model: --matrix neo-hookean, the default, sets the annulus c2 = c3 = 0) and
DIR/export.json (counts, the command to compare with, provenance). Run the file with
febio4 -i FILE.feb (FEBio is not part of spinefem).
"""

from __future__ import annotations

import argparse

from spinefem.names import DIRECTIONS, LEVELS

FORMATS = ("febio",)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``spinefem export``."""
    from spinefem.export.febio import DISC_STAGES, MATRIX_LAWS

    parser.add_argument("format", choices=FORMATS, help="the input format to write (febio: "
                        "FEBio 4, febio_spec 4.0)")
    parser.add_argument("--level", choices=list(LEVELS), default="L4-L5",
                        help="the disc level (default L4-L5)")
    parser.add_argument("--stage", default="disc",
                        help=f"a disc stage: {', '.join(DISC_STAGES)} (default disc)")
    parser.add_argument("--direction", choices=list(DIRECTIONS), default="flexion",
                        help="the pure moment's direction (default flexion)")
    parser.add_argument("--moment", type=float, default=7.5, metavar="NM",
                        help="the pure moment at the end of the ramp, N*m (default 7.5)")
    parser.add_argument("--matrix", choices=list(MATRIX_LAWS), default="neo-hookean",
                        help="annulus matrix: neo-hookean (c1 only, the default for the "
                             "comparison) or yeoh (the model's c1, c2, c3, written as c1, 2 c2, "
                             "3 c3 for FEBio's Yeoh stress)")
    parser.add_argument("--bulk-MPa", type=float, default=None, dest="bulk_MPa",
                        help="FEBio's bulk modulus (penalty) of the incompressible annulus, MPa "
                             "(default 1000 times the sector's largest modulus)")
    parser.add_argument("--refine", type=int, default=None, metavar="K",
                        help="mesh refinement (default: the configuration's)")


def run(args: argparse.Namespace) -> int:
    """Write the FEBio input (collective: the model is built on every rank, written on 0)."""
    import logging

    from spinefem.config import load_config
    from spinefem.export.febio import check_options, export_febio

    check_options(args.level, args.stage, args.direction, args.moment, args.matrix)
    config = load_config(args.config)
    feb = export_febio(config, args.out, level=args.level, stage=args.stage,
                       direction=args.direction, moment_Nm=args.moment, matrix=args.matrix,
                       bulk_MPa=args.bulk_MPa, refine=args.refine, force=args.force,
                       config_path=args.config)
    logging.getLogger(__name__).info("wrote %s (run: febio4 -i %s)", feb, feb.name)
    return 0
