"""Run the spinefem command line after writing this process's id to DIR/rank<r>.pid.

    python pid_then_run.py DIR -- spinefem arguments...

So that a test can kill one chosen rank of an ``mpirun`` job from outside.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import spinefem  # noqa: F401  (orders the FEniCSx stack before mpi4py)


def main(argv: list[str]) -> int:
    where, sep, *args = argv
    assert sep == "--", argv
    from mpi4py import MPI

    path = Path(where) / f"rank{MPI.COMM_WORLD.rank}.pid"
    path.with_suffix(".tmp").write_text(str(os.getpid()))
    path.with_suffix(".tmp").replace(path)
    from spinefem.cli import main as cli

    return cli(args)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
