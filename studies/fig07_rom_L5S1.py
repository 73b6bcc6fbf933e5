"""Seed paper Fig. 7: ROM of the intact L5-S1 segment (S1 fixed, L5 loaded).

    mpirun -n 2 .venv/bin/python studies/fig07_rom_L5S1.py --out DIR [OPTIONS]

``spinefem rom --segment L5-S1 --stage intact`` with the options given (``--config FILE``,
``--force``, ``--resume``, ``--refine K``, ``--moment-Nm M``, ``--directions ...``,
``--experiments CSV``, ...: its defaults and checks, see ``spinefem rom --help``).
Pure moments to 10 N*m in the six directions, after the swelling pre-step. L5-S1 takes the
L4-L5 disc and ligament parameters with its own geometry, as in the paper.
The figure and table show the shipped intact L5-S1 data tested with the same preload: Guan et
al. 2007 (curves to 4 N*m) without one, Panjabi et al. 1994 with ``--preload 100`` (the
calibration fits both). More data with --experiments CSV (format of spinefem/data/rom_*.csv).
Writes DIR/rom.csv, DIR/summary.json and DIR/rom.png.
"""

from __future__ import annotations

import sys

from spinefem.cli import script_main

COMMAND = ["rom", "--segment", "L5-S1", "--stage", "intact"]

if __name__ == "__main__":
    sys.exit(script_main(COMMAND))
