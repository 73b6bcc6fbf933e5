"""Canonical lifting task carry_shoulder_50kg: 50 kg bag carried on the right shoulder.

    mpirun -n 2 .venv/bin/python studies/carry_shoulder_50kg.py [--out DIR] [OPTIONS]

``spinefem lifting --canonical carry_shoulder_50kg`` with the options given (``--config FILE``,
``--no-fe``, ``--force``, ``--resume``, ``--max-minutes M``, ``--axial-moment-cap-Nm M``, ...;
see ``spinefem lifting --help``): the load model, then the FE segment. Writes summary.json,
the CSVs, posture.png and sectors.png to DIR (default results/lifting/carry_shoulder_50kg, where
studies/lifting_comparison.py reads it).
"""

from __future__ import annotations

import sys

from spinefem.cli import script_main

NAME = "carry_shoulder_50kg"

if __name__ == "__main__":
    sys.exit(script_main(["lifting", "--canonical", NAME],
                         defaults=["--out", f"results/lifting/{NAME}"]))
