"""The shipped calibration: L4-L5 on the default mesh, coarse to fine, installed as the defaults.

Run from the repository root on the available ranks (each evaluation's cases run at once)::

    mpirun -n 2 .venv/bin/python studies/calibrate.py --out DIR [--resume] [OPTIONS]

``spinefem calibrate`` with the settings used for ``spinefem/data/calibrated.toml``: all
stages (data at ``disc``: Han 2010 curves, Adams 1996 and Wilke 1999 pressures; at ``intact``:
Yamamoto 1989), the literature defaults as the start, 50 Nelder-Mead evaluations per stage on the
coarse test mesh, then 2 evaluations on the default mesh at the disc stage and 1 at intact by
output space mapping; lateral bending and axial rotation computed to the left only (the model is
left-right symmetric); the result installed in the package (``--install-to FILE`` writes it
there instead). Other options of ``spinefem calibrate --help`` pass through (e.g. ``--stages``,
``--config``); one of the settings given again replaces the shipped value. The shipped run
used the solver tolerances then in force (rtol 1e-9, atol 1e-8, easy_iterations 4; pass them
with --config to replay its stored evaluations).
"""

from __future__ import annotations

import sys
from pathlib import Path

from spinefem.cli import script_main

COARSE = str(Path(__file__).resolve().parents[1] / "tests" / "data" / "coarse.toml")
#: the shipped run's settings (a user's own value of an option replaces it)
SETTINGS = ["--from-defaults", "--coarse", COARSE, "--full-evaluations", "disc=2,intact=1",
            "--budget", "50", "--one-side"]

if __name__ == "__main__":
    sys.exit(script_main(["calibrate", "--install"], defaults=SETTINGS))
