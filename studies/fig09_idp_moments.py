"""Seed paper Fig. 9: intradiscal pressure of the L4-L5 and L5-S1 discs under 7.5 N*m.

    mpirun -n 2 .venv/bin/python studies/fig09_idp_moments.py --out DIR [OPTIONS]

``spinefem disc-response --segment L4-S1 --stages intact --moment-Nm 7.5 --quantity idp`` with
the options given (``--config FILE``, ``--force``, ``--resume``, ``--directions ...``,
``--refine K``, ...; see ``spinefem disc-response --help``): the intact L4-S1 segment (sacrum
fixed, L4 loaded), a pure moment in each direction after the swelling pre-step. Writes
DIR/disc_response.csv, DIR/idp.png and DIR/summary.json. The experimental median and range
(Heuer et al. 2007) are not shipped (the figure says so).
"""

from __future__ import annotations

import sys

from spinefem.cli import script_main

COMMAND = ["disc-response", "--segment", "L4-S1", "--stages", "intact", "--moment-Nm", "7.5",
           "--quantity", "idp"]

if __name__ == "__main__":
    sys.exit(script_main(COMMAND))
