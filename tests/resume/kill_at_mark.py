"""Run the spinefem command line, SIGKILLed on rank 0 once a study has saved a given mark.

    python kill_at_mark.py STUDY MARK -- spinefem arguments...

STUDY is ``compression``, ``lifting`` or ``disc-response``; MARK the index the study passes to
its ``_after_mark`` hook (for lifting and disc-response also the case: ``posture:mark`` with the
posture index, ``stage_direction:mark``). The kill comes right after the case record that points
to the saved state is written, like a power cut at the worst moment for the next write.
"""

from __future__ import annotations

import os
import signal
import sys

import spinefem  # noqa: F401  (orders the FEniCSx stack before mpi4py)


def _kill(any_rank: bool = False) -> None:
    """SIGKILL this process: on rank 0 of a model spread over all ranks (the one that writes the
    record), or on whichever rank runs the case (``any_rank``: one rank per case)."""
    from mpi4py import MPI

    if any_rank or MPI.COMM_WORLD.rank == 0:
        os.kill(os.getpid(), signal.SIGKILL)


def main(argv: list[str]) -> int:
    study, where, sep, *args = argv
    assert sep == "--", argv
    if study == "compression":
        from spinefem.study.compression import CompressionStudy

        def hook(self, mark):
            if mark == int(where):
                _kill()

        CompressionStudy._after_mark = hook
    elif study == "lifting":
        import spinefem.study.lifting as lifting

        index, mark = (int(v) for v in where.split(":"))

        def hook(posture, m):
            if (posture, m) == (index, mark):
                _kill()

        lifting._after_mark = hook
    elif study == "disc-response":
        from spinefem.study.disc_response import DiscResponseStudy

        case, mark = where.rsplit(":", 1)

        def hook(self, c, m):
            if ("_".join(c), m) == (case, int(mark)):
                _kill(any_rank=True)

        DiscResponseStudy._after_mark = hook
    else:
        raise SystemExit(f"unknown study {study}")
    from spinefem.cli import main as cli

    return cli(args)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
