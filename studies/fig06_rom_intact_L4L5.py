"""Seed paper Fig. 6: ROM of the intact L4-L5 segment beside Heuer et al. 2007 and Yamamoto 1989.

    mpirun -n 2 .venv/bin/python studies/fig06_rom_intact_L4L5.py --out DIR [OPTIONS]

``spinefem rom --segment L4-L5 --stage intact`` with the options given (``--config FILE``,
``--force``, ``--resume``, ``--refine K``, ``--moment-Nm M``, ``--directions ...``,
``--experiments CSV``, ...: its defaults and checks, see ``spinefem rom --help``).
Pure moments to 10 N*m in the six directions, L5 fixed, L4 loaded, after the swelling pre-step.
The shipped intact data are plotted and tabulated: Heuer et al. 2007's medians at 1-10 N*m
(the calibration's data; the printed table adds the specimens' range) and Yamamoto et al. 1989
at 10 N*m (a prediction: the calibration does not use it); more with --experiments CSV (format
of spinefem/data/rom_*.csv).
Writes DIR/rom.csv, DIR/summary.json and DIR/rom.png.
"""

from __future__ import annotations

import sys

from spinefem.cli import script_main

COMMAND = ["rom", "--segment", "L4-L5", "--stage", "intact"]

if __name__ == "__main__":
    sys.exit(script_main(COMMAND))
