"""Run the spinefem command line, SIGKILLed once a study has saved a given mark of a given case.

    python kill_at_mark.py CASE:MARK -- spinefem arguments...

CASE is the name of a case record (``flexion``, ``compression``, ``posture_0``,
``disc_lateral_bending_left``), MARK the index of the mark. The script wraps the case store's
real :meth:`spinefem.study.store.CaseStore.save_mark`: once it has saved the state of that mark
and written the case record that points to it, rank 0 of the ranks that solve the case (the one
that wrote the record) kills its own process, like a power cut at the worst moment for the next
write. A run that never reaches the mark is not killed, so a test must check that it was
(return code -9, or 9 from ``mpirun``).
"""

from __future__ import annotations

import os
import signal
import sys

import spinefem  # noqa: F401  (orders the FEniCSx stack before mpi4py)


def main(argv: list[str]) -> int:
    where, sep, *args = argv
    assert sep == "--", argv
    case, mark = where.rsplit(":", 1)
    from spinefem.study.store import CaseStore

    save_mark = CaseStore.save_mark

    def killing_save_mark(self, seg, name, k, record, extra=None):
        save_mark(self, seg, name, k, record, extra)
        if (name, k) == (case, int(mark)) and self.comm.rank == 0:
            os.kill(os.getpid(), signal.SIGKILL)

    CaseStore.save_mark = killing_save_mark
    from spinefem.cli import main as cli

    return cli(args)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
