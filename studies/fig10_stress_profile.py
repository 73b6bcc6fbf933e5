"""Seed paper Fig. 10: horizontal and vertical stress along the L4-L5 mid-sagittal path, 2000 N.

The intact L4-S1 segment under a 2000 N follower load after the swelling pre-step. Writes
DIR/stress_path.csv, DIR/stress_path.png (with the Adams et al. 1996 band, 1.74 +- 0.52 MPa),
DIR/increments.csv, DIR/idp_force.png, DIR/bulge.png and DIR/summary.json, and prints the
nucleus stresses beside the experiment.

Run: mpirun -n 2 .venv/bin/python studies/fig10_stress_profile.py --out DIR [--config FILE]
"""

import argparse

from spinefem.config import load_config
from spinefem.logs import setup_logging
from spinefem.study.compression import CompressionStudy


def main() -> None:
    """Parse the options and run the study."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="output directory")
    parser.add_argument("--config", default=None, help="TOML configuration file")
    parser.add_argument("--force", action="store_true", help="overwrite results in --out")
    parser.add_argument("--resume", action="store_true", help="reuse a completed run")
    args = parser.parse_args()
    setup_logging()
    study = CompressionStudy(load_config(args.config), force_N=2000.0, follower=True,
                             segment="L4-S1", stage="intact")
    study.run(args.out, force=args.force, resume=args.resume)
    study.print_table()


if __name__ == "__main__":
    main()
