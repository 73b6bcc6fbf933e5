"""Seed paper Fig. 10: horizontal and vertical stress along the L4-L5 mid-sagittal path, 2000 N.

    mpirun -n 2 .venv/bin/python studies/fig10_stress_profile.py --out DIR [OPTIONS]

``spinefem compression --force-N 2000 --follower --segment L4-S1 --stage intact`` with the
options given (``--config FILE``, ``--force``, ``--resume``, ``--increments N``,
``--path-points N``, ``--refine K``, ...; see ``spinefem compression --help``): the intact L4-S1
segment under a 2000 N follower load after the swelling pre-step. Writes DIR/stress_path.csv,
DIR/stress_path.png (with the Adams et al. 1996 band, 1.74 +- 0.52 MPa), DIR/increments.csv,
DIR/idp_force.png, DIR/bulge.png and DIR/summary.json, and prints the nucleus stresses beside
the experiment.
"""

from __future__ import annotations

import sys

from spinefem.cli import script_main

COMMAND = ["compression", "--force-N", "2000", "--follower", "--segment", "L4-S1",
           "--stage", "intact"]

if __name__ == "__main__":
    sys.exit(script_main(COMMAND))
