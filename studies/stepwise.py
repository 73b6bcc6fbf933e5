"""Seed paper Figs. 5-6 as a protocol: L4-L5 ROM at every stage, from the annulus alone to intact.

    mpirun -n 2 .venv/bin/python studies/stepwise.py --out DIR [OPTIONS]

``spinefem stepwise --segment L4-L5`` with the options given (``--config FILE``, ``--force``,
``--resume``, ``--stages ...``, ``--directions ...``, ``--moment-Nm M``, ``--refine K``,
``--experiments CSV``, ...; see ``spinefem stepwise --help``). Writes DIR/rom.csv (all stages),
DIR/summary.json, DIR/stepwise_DIRECTION.png (a curve per stage with the shipped disc and intact
data) and DIR/stages/STAGE/; a ROM that rises from one stage to the next is logged.
"""

from __future__ import annotations

import sys

from spinefem.cli import script_main

COMMAND = ["stepwise", "--segment", "L4-L5"]

if __name__ == "__main__":
    sys.exit(script_main(COMMAND))
