"""One rank of ``mpirun -n 2`` killed (SIGKILL, from outside) in the middle of a study: the other
stops within seconds (mpirun ends the job, none is left waiting in a collective), and --resume
continues to the numbers of an uninterrupted run.

The study solves flexion on rank 0 and extension on rank 1 at the same time; rank 1 is killed
once extension's first mark is saved (its case record points to a state), while both ranks are
still solving. This test launches mpirun itself, so it is skipped when the suite runs under
mpirun, and when mpirun is absent.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

from mpi4py import MPI

import pytest
from faulting import HERE, MPIRUN, numbers, rom_args, spinefem

pytestmark = [
    pytest.mark.serial,
    pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="launches mpirun itself"),
    pytest.mark.skipif(not MPIRUN.exists(), reason="no mpirun beside the Python executable"),
]

#: how long the surviving rank may take to stop once the other is killed (seconds)
STOP_SECONDS = 20.0


def _wait_for(predicate, proc, timeout=300.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        if proc.poll() is not None:
            return False
        time.sleep(0.02)
    return False


def _mark_saved(record):
    def saved():
        try:
            return bool(json.loads(record.read_text()).get("resume"))
        except (OSError, ValueError):
            return False
    return saved


def test_killed_rank_stops_the_job_and_resume_continues(tmp_path, reference_10):
    out, pids = tmp_path / "out", tmp_path / "pids"
    pids.mkdir()
    proc = subprocess.Popen(
        [str(MPIRUN), "-n", "2", sys.executable, str(HERE / "pid_then_run.py"), str(pids), "--",
         "-q", *rom_args(out, 10.0)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert _wait_for(_mark_saved(out / "cases" / "extension.json"), proc), \
            proc.communicate()[1][-2000:]
        assert proc.poll() is None, "the run ended before a rank could be killed"
        os.kill(int((pids / "rank1.pid").read_text()), signal.SIGKILL)
        killed = time.monotonic()
        _, stderr = proc.communicate(timeout=120)
        stopped = time.monotonic() - killed
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode != 0, stderr[-2000:]
    print(f"the surviving rank stopped {stopped:.2f} s after the kill")
    assert stopped < STOP_SECONDS, stopped
    assert not (out / "rom.csv").exists()  # rank 0 was stopped too, before the tables

    resumed = spinefem([*rom_args(out, 10.0), "--resume"], ranks=2)

    assert resumed.returncode == 0, resumed.stderr
    assert numbers(out) == numbers(reference_10)
    left = [p.name for p in out.rglob("*") if ".tmp" in p.name or ".state" in p.name]
    assert not left, left
