"""The validation report: every study's figures and the table of model against experiment.

    mpirun -n 2 .venv/bin/python studies/report.py --out DIR [--config FILE] [--from D ...] [--run]

Reads the given study directories, with --run runs the missing ones (intact and disc-alone
L4-L5 ROM, 2000 N compression, ligament curves) into DIR/runs/, adds the mid-height stress
sections and writes DIR/report.md (see ``spinefem report --help``).
"""

from __future__ import annotations

import argparse
import sys

import spinefem  # noqa: F401  (orders the FEniCSx stack)
from spinefem.config import load_config
from spinefem.validation.report import build_report


def main(argv: list[str] | None = None) -> int:
    """Build the report."""
    from mpi4py import MPI

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True)
    parser.add_argument("--config", default=None)
    parser.add_argument("--force", action="store_true")
    parser.add_argument("--from", dest="from_dirs", action="append", default=[])
    parser.add_argument("--run", action="store_true")
    parser.add_argument("--run-stepwise", action="store_true")
    parser.add_argument("--refine", type=int, default=None)
    args = parser.parse_args(argv)
    content = build_report(load_config(args.config), args.out, from_dirs=args.from_dirs,
                           run=args.run, stepwise=args.run_stepwise, refine=args.refine,
                           force=args.force)
    if MPI.COMM_WORLD.rank == 0:
        for row in content.rows:
            print(" | ".join(row.cells()[:7]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
