"""Seed paper Fig. 8: lateral bulging of the L4-L5 disc under 7.5 N*m in each direction.

    mpirun -n 2 .venv/bin/python studies/fig08_bulging.py --out DIR [OPTIONS]

``spinefem disc-response --segment L4-L5 --stages disc,intact --moment-Nm 7.5 --quantity bulge``
with the options given (``--config FILE``, ``--force``, ``--resume``, ``--directions ...``,
``--refine K``, ...; see ``spinefem disc-response --help``): the L4-L5 segment (L5 fixed, L4
loaded) at the ``disc`` stage (vertebral bodies and the disc, the paper's reduced model) and
``intact``. Writes DIR/disc_response.csv, DIR/bulge.png and DIR/summary.json. No experimental
bulge numbers are shipped (the figure says so).
"""

from __future__ import annotations

import sys

from spinefem.cli import script_main

COMMAND = ["disc-response", "--segment", "L4-L5", "--stages", "disc,intact", "--moment-Nm", "7.5",
           "--quantity", "bulge"]

if __name__ == "__main__":
    sys.exit(script_main(COMMAND))
