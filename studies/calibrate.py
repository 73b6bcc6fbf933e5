"""The calibration, coarse to fine, installed into the package (or --install-to FILE).

Run from the repository root on the available ranks (each evaluation's cases run at once)::

    mpirun -n 2 .venv/bin/python studies/calibrate.py --out DIR [--resume] [OPTIONS]

``spinefem calibrate`` with these settings: the literature defaults as the start, 50 Nelder-Mead
evaluations per stage on the coarse test mesh, then 2 evaluations on the default mesh at the
disc stage and 1 at intact by output space mapping; lateral bending and axial rotation computed
to the left only (the model is left-right symmetric). The data are those of ``spinefem calibrate
--help`` (the step-wise experiments stage by stage, then L5-S1). The ligament stages need
``ligaments.dataset = "pintar1992_curves"`` in ``--config``; the step-wise calibration of
docs/validation/calibration was run stage by stage on the coarse mesh as its README says. Other
options of ``spinefem calibrate --help`` pass through (e.g. ``--stages``, ``--config``); one of
the settings given again replaces it here.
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
