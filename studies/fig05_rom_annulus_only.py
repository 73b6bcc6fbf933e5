"""Seed paper Fig. 5: ROM of the reduced L4-L5 segment (annulus only: no nucleus, ligaments, arch).

    mpirun -n 2 .venv/bin/python studies/fig05_rom_annulus_only.py --out DIR [--config FILE]

Pure moments to 10 N*m in the six directions, L5 fixed, L4 loaded, after the swelling pre-step.
No experimental data of this stage ship with spinefem; pass the reduced-segment data of Heuer et
al. 2007 (or others) with --experiments CSV (format of spinefem/data/rom_*.csv).
Writes DIR/rom.csv, DIR/summary.json and DIR/rom.png (see ``spinefem rom --help``).
"""

from __future__ import annotations

import sys

import spinefem  # noqa: F401  (orders the FEniCSx stack)
from spinefem.study.rom import study_main

SEGMENT, STAGE = "L4-L5", "annulus_only"

if __name__ == "__main__":
    sys.exit(study_main(SEGMENT, STAGE, __doc__.splitlines()[0]))
