"""Seed paper Fig. 11: force-elongation curves of the model's ligaments, with ROM operating points.

    python studies/fig11_ligaments.py --out DIR [OPTIONS]

``spinefem ligaments --levels L4-L5,L5-S1`` with the options given (``--config FILE``,
``--force``, ``--from-rom ROM_DIR`` (repeatable), ``--max-elongation-mm D``, ``--points N``;
see ``spinefem ligaments --help``): the laws the Segment uses (data set and calibration factors
of the configuration) on the landmark fibres of each level. Writes DIR/ligaments.csv,
DIR/ligaments.png, DIR/summary.json and, with --from-rom, DIR/operating_points.csv.
"""

from __future__ import annotations

import sys

from spinefem.cli import script_main

COMMAND = ["ligaments", "--levels", "L4-L5,L5-S1"]

if __name__ == "__main__":
    sys.exit(script_main(COMMAND))
