"""Range of motion under pure moments, model beside experiment.

Swells the discs (the pre-step), then loads the cranial vertebra in each direction, with the
caudal vertebra fixed: L4-L5 (L5 fixed, L4 loaded), L5-S1 (S1 fixed, L5 loaded) or L4-S1
(S1 fixed, L4 loaded, the ROM of each level reported). --preload N ramps an axial follower
compression of N newtons after the swelling and holds it while the moments ramp; the rotations
are then measured from the preloaded position. Every converged increment is recorded,
including 1, 2.5, 5, 7.5 and 10 N*m in moment control. Directions run at the same time on the
available ranks (one direction per rank).

Mirror symmetry: of the six directions, flexion, extension, lateral_bending_left and
axial_rotation_left are solved; lateral_bending_right and axial_rotation_right are derived from
them by the reflection y -> -y (rotations and moments (x, y, z) -> (-x, y, -z), translations
and forces -> (x, -y, z), left and right facets swapped), but only if the built model is
verified mirror-symmetric (mesh, tags, fibres, coefficients, bodies, ligaments, facets; see
spinefem.mechanics.symmetry); otherwise both sides are solved. Of a pair, the side named first in
--directions is solved. Derived cases say "mirrored_from" and summary.json lists them under
"mirrored". --no-mirror solves every direction.

Writes DIR/rom.csv (level,direction,stage,moment_Nm,rotation_deg,coupled_*,idp_MPa: the level's
nucleus pressure at each increment), DIR/summary.json (ROM at the peak moment, neutral zones,
the preload, provenance), DIR/rom.png (curves with the experimental
points and their sources) and DIR/cases/*.json (each direction as it goes, with the model's
state at its last pure-moment mark in DIR/cases/DIRECTION.stateN/). --resume keeps the completed
directions and continues an interrupted one from its last mark (moment control, the same number
of ranks per direction; otherwise that direction starts again). --resume with other options
(segment, stage, moment, control, refinement, swelling, preload) or another configuration (the
values --config resolves to) than a stored direction is an error (exit code 2); other
--directions only add or leave out directions.

Prints the ROM at the peak moment beside the experiment, with the specimens' spread where the
shipped data give one (Heuer et al. 2007's intact range at L4-L5 without a preload; Panjabi et
al. 1994's mean +- 1 SD at L5-S1 with --preload 100) and whether the model lies inside it.
"""

from __future__ import annotations

import argparse

from spinefem.io import fields
from spinefem.io.experiments import DIRECTIONS
from spinefem.names import SEGMENTS, STAGES


def add_load_options(parser: argparse.ArgumentParser, directions: str = "all") -> None:
    """The pure-moment loading options shared by ``rom`` and ``stepwise``."""
    parser.add_argument("--directions", default=directions,
                        help=f"comma-separated directions or 'all' ({', '.join(DIRECTIONS)}; "
                             f"default {directions})")
    parser.add_argument("--moment-Nm", type=float, default=10.0, dest="moment_Nm",
                        help="peak pure moment in N*m (default 10)")
    parser.add_argument("--control", choices=["moment", "rotation"], default="moment",
                        help="moment control, or rotation control with the reaction moment read "
                             "out (default moment)")
    parser.add_argument("--max-rotation-deg", type=float, default=20.0,
                        help="rotation control: stop at this rotation if the peak moment is "
                             "not reached first (default 20)")
    parser.add_argument("--refine", type=int, default=None,
                        help="mesh refinement (default: the configuration's, 1)")
    parser.add_argument("--swelling-dT", type=float, default=None,
                        help="swelling pre-step size in degC (default: the configuration's)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``spinefem rom``."""
    parser.add_argument("--segment", choices=list(SEGMENTS), default="L4-S1",
                        help="segment to load (default L4-S1)")
    parser.add_argument("--stage", choices=list(STAGES), default="intact",
                        help="stage of the step-wise protocol (default intact)")
    add_load_options(parser)
    parser.add_argument("--preload", type=float, default=0.0, metavar="N",
                        help="axial follower compression in N applied after the swelling and "
                             "held constant while the moments ramp (e.g. 100, as Panjabi et "
                             "al. 1994 tested L5-S1); rotations from the preloaded position "
                             "(default 0: none)")
    parser.add_argument("--experiments", metavar="CSV", action="append", default=[],
                        help="additional experimental ROM data to plot (format of "
                             "spinefem/data/rom_*.csv); may be repeated")
    parser.add_argument("--no-mirror", action="store_false", dest="mirror",
                        help="solve both sides of lateral bending and axial rotation instead of "
                             "reflecting one (to check the symmetry, or compare solver paths); "
                             "the reflection is used only on a verified mirror-symmetric model")
    parser.add_argument("--resume", action="store_true",
                        help="continue a run in --out (same options and configuration): "
                             "completed directions are kept, an interrupted one continues from "
                             "its last pure-moment mark")
    fields.add_argument(parser, "the moment in N*m (rotation in deg under --control rotation)")


def run(args: argparse.Namespace) -> int:
    """Run the range-of-motion study."""
    from spinefem.config import load_config
    from spinefem.io.experiments import load_rom_csv
    from spinefem.names import parse_directions
    from spinefem.study.rom import RomStudy

    config = load_config(args.config)
    directions = parse_directions(args.directions)
    experiments = [p for path in args.experiments for p in load_rom_csv(path,
                                                                         stage=args.stage)]
    study = RomStudy(config, segment=args.segment, stage=args.stage, directions=directions,
                     moment_Nm=args.moment_Nm, control=args.control,
                     max_rotation_deg=args.max_rotation_deg, refine=args.refine,
                     swelling_dT=args.swelling_dT, preload_N=args.preload,
                     experiments=experiments,
                     mirror=getattr(args, "mirror", True))
    study.run(args.out, force=args.force, resume=args.resume, fields=args.fields)
    study.print_table()
    return 0
