"""Seed paper Fig. 9: intradiscal pressure of the L4-L5 and L5-S1 discs under 7.5 N*m.

The intact L4-S1 segment (sacrum fixed, L4 loaded), a pure moment in each direction after the
swelling pre-step. Writes DIR/disc_response.csv, DIR/idp.png and DIR/summary.json. The
experimental median and range (Heuer et al. 2007) are not shipped (the figure says so).

Run: mpirun -n 2 .venv/bin/python studies/fig09_idp_moments.py --out DIR [--config FILE]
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
    study = DiscResponseStudy(load_config(args.config), segment="L4-S1", stages=("intact",),
                              moment_Nm=7.5, quantity="idp")
    study.run(args.out, force=args.force, resume=args.resume)


if __name__ == "__main__":
    main()
