"""Seed paper Fig. 11: force-elongation curves of the model's ligaments, with ROM operating points.

    python studies/fig11_ligaments.py --out DIR [--config FILE] [--from-rom ROM_DIR ...]

The laws the Segment uses (data set and calibration factors of the configuration) on the
landmark fibres of each level. Writes DIR/ligaments.csv, DIR/ligaments.png, DIR/summary.json
and, with --from-rom, DIR/operating_points.csv (see ``spinefem ligaments --help``).
"""

from __future__ import annotations

import argparse
import sys

import spinefem  # noqa: F401  (orders the FEniCSx stack)
from spinefem.commands.ligaments import write_ligaments
from spinefem.config import load_config
from spinefem.io.outputs import prepare_output_dir


def main(argv: list[str] | None = None) -> int:
    """Write the curves (rank 0; the computation is cheap)."""
    from mpi4py import MPI

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True)
    parser.add_argument("--config", default=None)
    parser.add_argument("--force", action="store_true")
    parser.add_argument("--max-elongation-mm", type=float, default=None)
    parser.add_argument("--from-rom", action="append", default=[])
    args = parser.parse_args(argv)
    config = load_config(args.config)
    out = prepare_output_dir(args.out, force=args.force)
    if MPI.COMM_WORLD.rank == 0:
        write_ligaments(config, out, ("L4-L5", "L5-S1"), args.max_elongation_mm, 101,
                        args.from_rom)
    MPI.COMM_WORLD.barrier()
    return 0


if __name__ == "__main__":
    sys.exit(main())
