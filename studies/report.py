"""The validation report: every study's figures and the table of model against experiment.

    mpirun -n 2 .venv/bin/python studies/report.py --out DIR [OPTIONS]

``spinefem report`` with the options given (``--config FILE``, ``--force``, ``--from D``
(repeatable), ``--run``, ``--run-stepwise``, ``--refine K``, ``--no-stress``, ...; see
``spinefem report --help``): reads the given study directories, with --run runs the missing
ones (intact L4-S1 ROM without and with a 100 N preload, disc-alone L4-L5 ROM, 2000 N
compression, ligament curves; --run-stepwise the step-wise protocol) into DIR/runs/, adds the
mid-height stress sections and writes DIR/report.md (the targets the calibration must meet and
the predictions against other published data), DIR/report.json and DIR/figures/.
"""

from __future__ import annotations

import sys

from spinefem.cli import script_main

COMMAND = ["report"]

if __name__ == "__main__":
    sys.exit(script_main(COMMAND))
