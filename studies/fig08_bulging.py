"""Seed paper Fig. 8: lateral bulging of the L4-L5 disc under 7.5 N*m in each direction.

The L4-L5 segment (L5 fixed, L4 loaded) at the ``disc`` stage (vertebral bodies and the disc,
the paper's reduced model) and ``intact``. Writes DIR/disc_response.csv, DIR/bulge.png and
DIR/summary.json. No experimental bulge numbers are shipped (the figure says so).

Run: mpirun -n 2 .venv/bin/python studies/fig08_bulging.py --out DIR [--config FILE] [--force]
"""

import argparse

from spinefem.config import load_config
from spinefem.logs import setup_logging
from spinefem.study.disc_response import DiscResponseStudy


def main() -> None:
    """Parse the options and run the study."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="output directory")
    parser.add_argument("--config", default=None, help="TOML configuration file")
    parser.add_argument("--force", action="store_true", help="overwrite results in --out")
    parser.add_argument("--resume", action="store_true", help="keep completed cases")
    args = parser.parse_args()
    setup_logging()
    study = DiscResponseStudy(load_config(args.config), segment="L4-L5",
                              stages=("disc", "intact"), moment_Nm=7.5, quantity="bulge")
    study.run(args.out, force=args.force, resume=args.resume)


if __name__ == "__main__":
    main()
