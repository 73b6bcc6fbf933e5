"""Step-wise protocol: range of motion at every stage, from the annulus alone to the intact segment.

Runs ``spinefem rom`` for each stage of the protocol (annulus_only, disc, ALL, PLL, facets, CL,
LF, ISL, intact; SSL is another name of intact; or the --stages given) on the L4-L5 segment (L5
fixed, L4 loaded), each swollen first, every direction to --moment-Nm. Each stage is one
condition of the step-wise experiments of Heuer et al. 2007 (J Biomech 40:271 and 40:795), the
data every stage is compared with, in the four directions they tabulate (the default
--directions). The directions of a stage run at the same time on the available ranks.

Writes DIR/rom.csv (level,direction,stage,moment_Nm,rotation_deg,coupled_*,idp_MPa; all
stages), DIR/summary.json (ROM at the peak moment by stage, level and direction, neutral zones,
the stage-order check, model against experiment, the step-wise acceptance: Heuer ROM at 2.5-10
N*m within max(0.5 deg, 25 %) for >= 90 % of the points, the intact range, ROM never lower
after removing a structure, flexion pressure within 30 % or 0.05 MPa; each stage's neutral
flexion after the swelling and its lordosis change from intact beside Heuer's; provenance),
DIR/stepwise_DIRECTION.png (one curve per stage with the Heuer medians, from each stage's own
neutral position, and the points of --experiments), DIR/stepwise_rom.png (ROM at the peak per
stage against the medians and the intact range), DIR/stepwise_idp.png (nucleus pressure under
flexion and extension per stage against Heuer et al. 2007b) and DIR/stages/STAGE/ (each
stage's complete rom result; --resume continues from them, as ``spinefem rom --resume`` does).
--resume with other options or another configuration (the values --config resolves to) than a
stored stage is an error (exit code 2), before any stage runs.
"""

from __future__ import annotations

import argparse

from spinefem.commands.rom import add_load_options
from spinefem.io import fields
from spinefem.names import SEGMENTS, STAGES

#: The directions Heuer et al. 2007 tabulate (spinefem.study.stepwise.HEUER_DIRECTIONS).
DEFAULT_DIRECTIONS = "flexion,extension,lateral_bending_right,axial_rotation_left"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``spinefem stepwise``."""
    parser.add_argument("--segment", choices=list(SEGMENTS), default="L4-L5",
                        help="segment (default L4-L5, as in the seed paper)")
    parser.add_argument("--stages", default="all",
                        help=f"comma-separated stages or 'all' ({', '.join(STAGES)})")
    add_load_options(parser, directions=DEFAULT_DIRECTIONS)
    parser.add_argument("--experiments", metavar="CSV", action="append", default=[],
                        help="experimental ROM data with a stage column (format of "
                             "spinefem/data/rom_*.csv); may be repeated")
    parser.add_argument("--resume", action="store_true",
                        help="continue a run in --out (same options and configuration): "
                             "completed stages and directions are kept")
    fields.add_argument(parser, "the moment in N*m (rotation in deg under --control rotation)")


def parse_stages(text: str) -> list[str]:
    """Stages from 'all' or a comma-separated list (validated, protocol order)."""
    from spinefem.errors import InputError
    from spinefem.names import parse_stage

    if text.strip() == "all":
        return list(STAGES)
    names = [parse_stage(n.strip()) for n in text.split(",") if n.strip()]
    if not names:
        raise InputError(f"--stages: name at least one of {', '.join(STAGES)} (or all)")
    return [s for s in STAGES if s in names]


def run(args: argparse.Namespace) -> int:
    """Run the step-wise protocol."""
    from spinefem.config import load_config
    from spinefem.io.experiments import load_rom_csv
    from spinefem.names import parse_directions
    from spinefem.study.stepwise import StepwiseStudy
    from spinefem.validation.stepwise import evaluate_stepwise

    config = load_config(args.config)
    experiments = [p for path in args.experiments for p in load_rom_csv(path)]
    study = StepwiseStudy(config, segment=args.segment, stages=parse_stages(args.stages),
                          directions=parse_directions(args.directions),
                          moment_Nm=args.moment_Nm, control=args.control,
                          max_rotation_deg=args.max_rotation_deg, refine=args.refine,
                          swelling_dT=args.swelling_dT, experiments=experiments,
                          acceptance=evaluate_stepwise)
    study.run(args.out, force=args.force, resume=args.resume, fields=args.fields)
    return 0
