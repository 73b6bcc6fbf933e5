"""spinefem.study.runner helpers that every study's output handling relies on."""

from __future__ import annotations

import pytest


def test_on_root_gives_rank_0s_result_or_error_to_every_rank():
    """study.on_root: the work runs on rank 0 alone; every rank gets its result, or its
    exception (so all ranks stop together)."""
    from mpi4py import MPI

    from spinefem.errors import InputError
    from spinefem.study.runner import on_root

    comm = MPI.COMM_WORLD
    calls = []
    assert on_root(comm, lambda: calls.append(comm.rank) or ("done", comm.rank)) == ("done", 0)
    assert calls == ([0] if comm.rank == 0 else [])

    def fail():
        raise InputError("--resume: the check failed")

    with pytest.raises(InputError, match="check failed"):
        on_root(comm, fail)
