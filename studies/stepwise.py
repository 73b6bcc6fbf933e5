"""Seed paper Figs. 5-6 as a protocol: L4-L5 ROM at every stage, from the annulus alone to intact.

    mpirun -n 2 .venv/bin/python studies/stepwise.py --out DIR [OPTIONS]

``spinefem stepwise --segment L4-L5`` with the options given (``--config FILE``, ``--force``,
``--resume``, ``--stages ...``, ``--directions ...``, ``--moment-Nm M``, ``--refine K``,
``--experiments CSV``, ...; see ``spinefem stepwise --help``). Writes DIR/rom.csv (all stages),
DIR/summary.json (with the step-wise acceptance against Heuer et al. 2007),
DIR/stepwise_DIRECTION.png (a curve per stage with the Heuer medians), DIR/stepwise_rom.png,
DIR/stepwise_idp.png (Fig. 9: nucleus pressure per stage) and DIR/stages/STAGE/; a ROM that
rises from one stage to the next is logged.
"""

from __future__ import annotations

import sys

from spinefem.cli import script_main

COMMAND = ["stepwise", "--segment", "L4-L5"]

if __name__ == "__main__":
    sys.exit(script_main(COMMAND))
