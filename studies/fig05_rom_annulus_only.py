"""Seed paper Fig. 5: ROM of the reduced L4-L5 segment (annulus only: no nucleus, ligaments, arch).

    mpirun -n 2 .venv/bin/python studies/fig05_rom_annulus_only.py --out DIR [OPTIONS]

``spinefem rom --segment L4-L5 --stage annulus_only`` with the options given (``--config FILE``,
``--force``, ``--resume``, ``--refine K``, ``--moment-Nm M``, ``--directions ...``,
``--experiments CSV``, ...: its defaults and checks, see ``spinefem rom --help``).
Pure moments to 10 N*m in the six directions, L5 fixed, L4 loaded, after the swelling pre-step.
No experimental data of this stage ship with spinefem; pass the reduced-segment data of Heuer et
al. 2007 (or others) with --experiments CSV (format of spinefem/data/rom_*.csv).
Writes DIR/rom.csv, DIR/summary.json and DIR/rom.png.
"""

from __future__ import annotations

import sys

from spinefem.cli import script_main

COMMAND = ["rom", "--segment", "L4-L5", "--stage", "annulus_only"]

if __name__ == "__main__":
    sys.exit(script_main(COMMAND))
