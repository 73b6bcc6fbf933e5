"""Running independent load cases at the same time on the available ranks.

A study of several load cases (the six directions of a range-of-motion sweep, the stages of the
step-wise protocol, the evaluations of a calibration) splits ``MPI.COMM_WORLD`` into groups; each
group builds its own model on its sub-communicator and runs its share of the cases. On the two
shared cores of a workstation that means two cases at once, each on one rank (two ranks on one
model run no faster there); on a cluster, groups of several ranks each. Cases are dealt out
round-robin in a fixed order, so the assignment, and therefore every number, is independent of
timing; every case runs on a group of the same size whatever the world size, so results on 1 and
on 2 ranks agree.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from mpi4py import MPI

from spinefem.errors import InputError

__all__ = ["on_root", "run_cases"]


def run_cases[T](cases: Sequence[T], work: Callable[[T, MPI.Comm], Any],
              ranks_per_case: int = 1, comm: MPI.Comm = MPI.COMM_WORLD) -> list[Any]:
    """Run ``work(case, subcomm)`` for every case on groups of ``ranks_per_case`` ranks.

    Returns, on every rank, the list of results in the order of ``cases`` (each result as
    returned by rank 0 of the group that ran it; it must be picklable). Collective on ``comm``.
    A :class:`spinefem.errors.SpinefemError` raised by any case is re-raised on every rank after
    all groups finished their other cases, so no rank is left waiting.
    """
    if ranks_per_case < 1 or comm.size % ranks_per_case:
        raise InputError(f"ranks per case = {ranks_per_case} must divide the number of ranks "
                         f"({comm.size})")
    groups = comm.size // ranks_per_case
    color = comm.rank // ranks_per_case
    # The group communicator is not freed here: models the caller caches across cases (and
    # their PETSc/MUMPS objects) may outlive this call, and freeing their communicator under
    # them makes MUMPS fail (error -3) when they are used or destroyed.
    sub = comm.Split(color, comm.rank)
    mine: dict[int, Any] = {}
    error: BaseException | None = None
    for index in range(color, len(cases), groups):
        try:
            result = work(cases[index], sub)
        except Exception as exc:  # agreed on below, then re-raised on every rank
            error = exc
            break
        if sub.rank == 0:
            mine[index] = result
    gathered = comm.allgather(mine)
    errors = comm.allgather(None if error is None else (type(error).__name__, error))
    for item in errors:
        if item is not None:
            raise item[1]
    out: dict[int, Any] = {}
    for part in gathered:
        out.update(part)
    return [out[i] for i in range(len(cases))]


def on_root[T](comm: MPI.Comm, work: Callable[[], T]) -> T:
    """Run ``work()`` on rank 0 alone and return its result on every rank (collective).

    An exception it raises is raised on every rank, so that all ranks stop together (file
    checks and clean-ups of an output directory are done once, by rank 0).
    """
    result: Any = None
    error: Exception | None = None
    if comm.rank == 0:
        try:
            result = work()
        except Exception as exc:  # raised on every rank below
            error = exc
    error = comm.bcast(error, root=0)
    if error is not None:
        raise error
    return comm.bcast(result, root=0)
