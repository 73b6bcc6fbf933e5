"""spinefem.study helpers that every study's output handling relies on."""

from __future__ import annotations

import pytest


def test_on_root_gives_rank_0s_result_or_error_to_every_rank():
    """study.on_root: the work runs on rank 0 alone; every rank gets its result, or its
    exception (so all ranks stop together)."""
    from mpi4py import MPI

    from spinefem.errors import InputError
    from spinefem.study import on_root

    comm = MPI.COMM_WORLD
    calls = []
    assert on_root(comm, lambda: calls.append(comm.rank) or ("done", comm.rank)) == ("done", 0)
    assert calls == ([0] if comm.rank == 0 else [])

    def fail():
        raise InputError("--resume: the check failed")

    with pytest.raises(InputError, match="check failed"):
        on_root(comm, fail)


def _busy(seconds: float) -> None:
    """Wait like a solver: the between-evaluation hooks every few milliseconds."""
    import time

    from spinefem import solver

    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        for hook in solver.BETWEEN_EVALUATIONS:
            hook()
        time.sleep(0.005)


def test_dynamic_schedule_gives_the_next_case_to_the_group_that_asks():
    """One long case and five short ones on two groups: round-robin leaves the long case's
    group two more; dynamic lets the other group take every short one."""
    from mpi4py import MPI

    from spinefem.study import run_cases

    comm = MPI.COMM_WORLD
    cases = list(range(6))

    def work(case, sub):
        _busy(1.5 if case == 0 else 0.05)
        return (case, comm.rank)

    for schedule in ("round_robin", "dynamic"):
        results = run_cases(cases, work, comm=comm, schedule=schedule)
        assert [r[0] for r in results] == cases
        ran_by = [r[1] for r in results]
        if comm.size == 1:
            assert ran_by == [0] * 6
        elif schedule == "round_robin":
            assert ran_by == [0, 1, 0, 1, 0, 1]
        else:
            assert ran_by == [0, 1, 1, 1, 1, 1]


@pytest.mark.parametrize("failing", [0, 1])
def test_dynamic_schedule_raises_a_case_error_on_every_rank(failing):
    """A failing case (on the dealer's group or the other) stops every rank, none waits."""
    from mpi4py import MPI

    from spinefem.errors import ConvergenceError, InputError
    from spinefem.study import run_cases

    def work(case, sub):
        _busy(0.02)
        if case == failing:
            raise ConvergenceError(f"case {case} failed")
        return case

    with pytest.raises(ConvergenceError, match=f"case {failing} failed"):
        run_cases(list(range(5)), work, comm=MPI.COMM_WORLD, schedule="dynamic")
    with pytest.raises(InputError, match="schedule"):
        run_cases([1], work, schedule="fastest")
