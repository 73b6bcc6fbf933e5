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

__all__ = ["check_resume_params", "config_sha256", "continue_from_mark", "load_mark_state",
           "on_root", "remove_states", "remove_temporaries", "run_cases", "save_mark_state"]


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


# ------------------------------------------------------------------------------------------------
# What defines a run, checked on --resume.


def config_sha256(config: Any) -> str:
    """The sha256 of ``config`` as canonical JSON, for a run record's ``config_sha256``.

    It is taken of the resolved configuration (the --config file over the shipped calibration
    and the defaults), so a changed value in either changes it; comments and key order do not.
    """
    import hashlib
    import json

    from spinefem.config import config_to_dict

    text = json.dumps(config_to_dict(config), sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def check_resume_params(record: Any, stored: dict[str, Any] | None,
                        params: dict[str, Any]) -> None:
    """Refuse to resume the run of record ``record`` unless its ``stored`` params are ``params``.

    ``params``: what defines the run (the options, and ``config_sha256`` from
    :func:`config_sha256`). Raises an InputError of one line that names what differs (an
    option with its stored value when that is short; a record without params says so) and the
    fix. Touches no file and no communicator: call it on rank 0 and broadcast the verdict
    before the run changes anything.
    """
    if not stored:  # a record of a version that recorded neither
        raise InputError(f"--resume: {record} records neither the options nor the configuration "
                         "it was run with (written by an earlier spinefem); use another --out, "
                         "or --force to start again")
    if stored == params:
        return
    differ = sorted(k for k in {*stored, *params} if stored.get(k) != params.get(k))
    parts = []
    options = [k if len(repr(stored.get(k))) > 40 else f"{k} = {stored.get(k)!r}"
               for k in differ if k != "config_sha256"]
    if options:
        parts.append(f"other options ({', '.join(options)})")
    if "config_sha256" in differ:
        parts.append("another configuration (the --config file or the shipped calibration "
                     "differs)" if stored.get("config_sha256") else
                     "a configuration it did not record")
    fix = ("resume with the same configuration, use another --out, or --force to start again"
           if "config_sha256" in differ else "use another --out, or --force to start again")
    raise InputError(f"--resume: {record} was run with {' and '.join(parts)}; {fix}")


# ------------------------------------------------------------------------------------------------
# The model state at the converged marks of a case, for --resume.


def save_mark_state(seg: Any, directory: Any, extra: dict[str, Any] | None = None) -> None:
    """Write the state of ``seg`` (:meth:`~spinefem.segment.Segment.save_state`) to ``directory``.

    ``extra``: arrays of this rank that the continuation needs besides the model state (for
    example a measurement reference whose values are per rank), written beside it as
    ``extra_rank{r}of{n}.npz`` (write then rename). Collective on ``seg.comm``; on return every
    rank's files are complete, so a case record that points to ``directory`` may be written.
    """
    from pathlib import Path

    import numpy as np

    directory = Path(directory)
    seg.save_state(directory)
    if extra is not None:
        name = f"extra_rank{seg.comm.rank}of{seg.comm.size}.npz"
        tmp = directory / f".{name}.tmp.npz"
        np.savez(tmp, **{k: np.asarray(v) for k, v in extra.items()})
        tmp.replace(directory / name)
        seg.comm.barrier()


def load_mark_state(seg: Any, directory: Any, extra: bool = False) -> dict[str, Any] | None:
    """Load a state written by :func:`save_mark_state` into ``seg`` (collective on ``seg.comm``).

    Returns the ``extra`` arrays of this rank (an empty dict when ``extra`` is False), or None,
    the model unchanged, when the state is missing, incomplete or does not fit this model (for
    example another number of ranks).
    """
    from pathlib import Path

    import numpy as np

    directory = Path(directory)
    arrays: dict[str, Any] = {}
    ok = directory.is_dir()
    if ok and extra:
        try:
            with np.load(directory / f"extra_rank{seg.comm.rank}of{seg.comm.size}.npz") as data:
                arrays = {k: data[k] for k in data.files}
        except (OSError, ValueError, KeyError):
            ok = False
    if not seg.comm.allreduce(ok, op=MPI.LAND):
        return None
    if not seg.load_state(directory):
        return None
    return arrays


def continue_from_mark(seg: Any, partial: dict[str, Any], cases: Any, name: str,
                       what: str = "case") -> tuple[list[Any], dict[str, Any], dict | None]:
    """Load the state of an interrupted moment ramp's last saved mark (collective).

    ``partial``: the case record, with ``states`` and ``resume`` = {"state_dir", "n_states",
    "progress", ...}; ``cases``: the directory of the state. Returns (the states recorded up to
    that mark, the ``resume`` record, the progress for ``Segment.moment(resume=...)``), or
    ``([], {}, None)``, the model unchanged, when the state does not fit this run.
    """
    import logging
    from pathlib import Path

    log = logging.getLogger(__name__)
    info = partial["resume"]
    if load_mark_state(seg, Path(cases) / info["state_dir"]) is not None:
        states = list(partial["states"][: info["n_states"]])
        if seg.comm.rank == 0:
            log.info("%s: continuing from the pure moment %g N*m (%d states kept)", name,
                     info["progress"]["moment_Nm"], len(states))
        return states, dict(info), dict(info["progress"])
    if seg.comm.rank == 0:
        log.info("%s: the saved state does not fit this run (another number of ranks?); the "
                 "%s starts again", name, what)
    return [], {}, None


def remove_states(cases: Any, stem: str, keep: str | None = None) -> None:
    """Remove the state directories ``cases/stem.state*`` except ``keep`` (call on one rank)."""
    import shutil
    from pathlib import Path

    for path in Path(cases).glob(f"{stem}.state*"):
        if path.name != keep and path.is_dir():
            shutil.rmtree(path, ignore_errors=True)


def remove_temporaries(*directories: Any) -> None:
    """Remove the temporary files of writes a killed run left in ``directories`` (one rank).

    :func:`spinefem.io.outputs.atomic_write_bytes` writes ``.NAME.tmp-PID`` beside ``NAME`` and
    renames it; a run killed in between leaves it behind. Call before a resumed run writes.
    """
    from pathlib import Path

    for directory in directories:
        for path in Path(directory).glob(".*.tmp-*"):
            path.unlink(missing_ok=True)
