"""Seed paper Figs. 5-6 as a protocol: L4-L5 ROM at every stage, from the annulus alone to intact.

    mpirun -n 2 .venv/bin/python studies/stepwise.py --out DIR [--config FILE] [--stages ...]

Writes DIR/rom.csv (all stages), DIR/summary.json, DIR/stepwise_DIRECTION.png (a curve per stage
with the shipped disc and intact data) and DIR/stages/STAGE/ (see ``spinefem stepwise --help``).
"""

from __future__ import annotations

import argparse
import sys

import spinefem  # noqa: F401  (orders the FEniCSx stack)
from spinefem.config import load_config
from spinefem.io.experiments import DIRECTIONS, STAGES, load_rom_csv
from spinefem.study.stepwise import StepwiseStudy


def main(argv: list[str] | None = None) -> int:
    """Run the study."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True)
    parser.add_argument("--config", default=None)
    parser.add_argument("--force", action="store_true")
    parser.add_argument("--resume", action="store_true")
    parser.add_argument("--refine", type=int, default=None)
    parser.add_argument("--moment-Nm", type=float, default=10.0)
    parser.add_argument("--stages", default=",".join(STAGES))
    parser.add_argument("--directions", default=",".join(DIRECTIONS))
    parser.add_argument("--experiments", action="append", default=[],
                        help="ROM CSV with a stage column; may be repeated")
    args = parser.parse_args(argv)
    study = StepwiseStudy(load_config(args.config), stages=args.stages.split(","),
                          directions=args.directions.split(","), moment_Nm=args.moment_Nm,
                          refine=args.refine,
                          experiments=[p for f in args.experiments for p in load_rom_csv(f)])
    summary = study.run(args.out, force=args.force, resume=args.resume)
    if summary["stage_order_violations"]:
        print("stage order violated:", summary["stage_order_violations"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
