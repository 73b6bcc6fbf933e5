"""The case store of a study: case records, mark states and the parameter check of --resume.

A study writes, in ``DIR/cases``:

- ``NAME.json``, the record of case NAME (write then rename, by rank 0 of the ranks that solve
  it): while the case runs, ``complete`` is false and ``resume`` says where the model state of
  its last converged mark is (``state_dir``, then what the study needs to continue from it);
  once complete, its result. The records (or, for a study with a run record, that one) carry
  ``params``: what defines the run (the options, and :func:`config_sha256` of the
  configuration), checked before a resumed run changes any file.
- ``NAME.state<k>/``, the model state at mark ``k`` (:meth:`spinefem.segment.Segment.save_state`,
  with study arrays beside it); only the one the record points to is kept, and a completed case
  removes it.

:class:`CaseStore` is the one implementation of this protocol; every study uses it.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import shutil
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

from mpi4py import MPI

from spinefem.checkpoint import (
    damaged_state_error,
    load_mark_state,
    save_mark_state,
    unreadable_state,
)
from spinefem.errors import InputError

log = logging.getLogger(__name__)

__all__ = ["CaseStore", "check_resume_params", "config_sha256", "damaged_record",
           "remove_temporaries"]


# ------------------------------------------------------------------------------------------------
# What defines a run, checked on --resume.


def config_sha256(config: Any) -> str:
    """The sha256 of ``config`` as canonical JSON, for a run record's ``config_sha256``.

    It is taken of the resolved configuration (the --config file over the shipped calibration
    and the defaults), so a changed value in either changes it; comments and key order do not.
    """
    import hashlib

    from spinefem.config import config_to_dict

    text = json.dumps(config_to_dict(config), sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def check_resume_params(record: Any, stored: Mapping[str, Any] | None,
                        params: Mapping[str, Any]) -> None:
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


def damaged_record(path: Path, reason: str) -> InputError:
    """The one-line error of a case or run record that cannot be read (truncated, overwritten)."""
    return InputError(f"--resume: {path} is damaged ({reason[:120]}); delete it (its case is "
                      "then solved again), or run without --resume into a new --out")


# ------------------------------------------------------------------------------------------------
# The model state at a converged mark.


def remove_temporaries(*directories: str | Path) -> None:
    """Remove the temporary files of writes a killed run left in ``directories`` (one rank).

    :func:`spinefem.io.outputs.atomic_write_bytes` writes ``.NAME.tmp-PID`` beside ``NAME`` and
    renames it; a run killed in between leaves it behind. Call before a resumed run writes.
    """
    for directory in directories:
        for path in Path(directory).glob(".*.tmp-*"):
            path.unlink(missing_ok=True)


def _json(record: Any) -> Any:
    """A record as JSON-ready values: its ``to_json()`` if it has one, else itself."""
    to_json = getattr(record, "to_json", None)
    return to_json() if callable(to_json) else record


# ------------------------------------------------------------------------------------------------
# The store.


@dataclasses.dataclass(frozen=True)
class CaseStore:
    """The case records and mark states of one run in ``directory`` (``DIR/cases``).

    ``directory`` None: a run that keeps nothing (every write is skipped, no mark is saved).
    ``params``: what defines the run, checked against the stored records on --resume.
    ``comm``: the ranks that solve the cases written through this store (:meth:`on` gives the
    store of a group of ranks); records are written by its rank 0.
    ``required``: the entries a complete record must hold, each a non-empty list or table (the
    study's :attr:`~spinefem.study.base.Study.record_keys`); a complete record without them is
    damaged, not a result.

    The methods marked *rank 0* touch files only and are called on one rank (inside
    :func:`spinefem.study.runner.on_root`); the others are collective on ``comm``.
    """

    directory: Path | None
    params: Mapping[str, Any]
    comm: Any = dataclasses.field(default_factory=lambda: MPI.COMM_WORLD)
    required: tuple[str, ...] = ()

    @property
    def active(self) -> bool:
        """Whether the run keeps records and states (it has a directory)."""
        return self.directory is not None

    def on(self, comm: Any) -> CaseStore:
        """The same store for the cases solved on ``comm`` (a group of :func:`run_cases`)."""
        return dataclasses.replace(self, comm=comm)

    def record_path(self, name: str) -> Path:
        """The file of case ``name``'s record."""
        assert self.directory is not None
        return self.directory / f"{name}.json"

    @staticmethod
    def state_name(name: str, mark: int) -> str:
        """The directory name of case ``name``'s state at mark ``mark`` (``NAME.state<k>``)."""
        return f"{name}.state{mark}"

    # -------------------------------------------------------------- rank 0: reading, cleaning
    def read(self, name: str, check: bool = True) -> dict[str, Any] | None:
        """The stored record of ``name`` (None if there is none) (rank 0).

        ``check``: its ``params`` must be :attr:`params`, else an InputError of one line
        (:func:`check_resume_params`).
        """
        path = self.record_path(name)
        if not path.exists():
            return None
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise damaged_record(path, f"{type(exc).__name__}: {exc}") from None
        if not isinstance(data, dict):
            raise damaged_record(path, f"a JSON {type(data).__name__}, not a record")
        if check:
            check_resume_params(path, data.get("params"), self.params)
        return data

    def read_cases(self, names: Iterable[str],
                   keep: Callable[[dict[str, Any]], bool] = lambda record: True,
                   check: bool = True) -> tuple[dict[str, dict], dict[str, dict]]:
        """The stored records of ``names`` to keep and to continue, by name (rank 0, read only).

        Every record found is checked (:meth:`read`; ``check`` False: a study whose run record
        carries the params). Kept: the complete ones that ``keep`` accepts; continued: the
        incomplete ones that point to a saved state (``resume``). The others are solved again.
        """
        done: dict[str, dict] = {}
        partial: dict[str, dict] = {}
        for name in names:
            data = self.read(name, check=check)
            if data is None:
                continue
            if data.get("complete"):
                self.check_complete(name, data)
            if data.get("complete") and keep(data):
                done[name] = data
            elif not data.get("complete") and data.get("resume"):
                self.check_state(name, data)
                partial[name] = data
        return done, partial

    def check_complete(self, name: str, record: Mapping[str, Any]) -> None:
        """Refuse a complete record of case ``name`` without :attr:`required` (rank 0)."""
        missing = [k for k in self.required
                   if not isinstance(record.get(k), (list, dict)) or not record.get(k)]
        if missing:
            raise damaged_record(self.record_path(name),
                                 f"a complete record without {', '.join(missing)}")

    def check_state(self, name: str, record: Mapping[str, Any]) -> None:
        """Refuse to continue case ``name`` from a saved state that is damaged (rank 0).

        The record's ``resume`` must name a state directory; every file of it there is read
        whole (:func:`spinefem.checkpoint.unreadable_state`). A missing state is no error: the
        case starts again.
        """
        assert self.directory is not None
        info = record["resume"]
        state = info.get("state_dir") if isinstance(info, dict) else None
        if not isinstance(state, str) or Path(state).name != state or state in ("", ".", ".."):
            raise damaged_record(self.record_path(name), "its 'resume' names no state")
        directory = self.directory / state
        bad = unreadable_state(directory) if directory.is_dir() else None
        if bad is not None:
            raise InputError(f"--resume: {damaged_state_error(bad[0], bad[1], directory)}")

    def prepare(self, names: Iterable[str], resume: bool,
                keep: Callable[[dict[str, Any]], bool] = lambda record: True,
                ) -> tuple[dict[str, dict], dict[str, dict]]:
        """Make the directory ready for the cases ``names`` (rank 0).

        ``resume``: the stored records are read and checked (:meth:`read_cases`, before any
        file changes), then the temporaries of a killed run are removed. Otherwise (a fresh run)
        no state of an earlier run of these cases may remain. Returns (kept, continued).
        """
        assert self.directory is not None
        names = list(names)
        self.directory.mkdir(exist_ok=True)
        if not resume:
            for name in names:
                self.remove_states(name)
            return {}, {}
        stored = self.read_cases(names, keep)
        self.remove_temporaries()
        return stored

    def remove_states(self, stem: str, keep: str | None = None) -> None:
        """Remove the state directories ``stem.state*`` except ``keep`` (rank 0).

        ``stem`` may hold glob patterns (``posture_*``).
        """
        if self.directory is None:
            return
        for path in self.directory.glob(f"{stem}.state*"):
            if path.name != keep and path.is_dir():
                shutil.rmtree(path, ignore_errors=True)

    def remove_records(self, pattern: str) -> None:
        """Remove the records ``pattern.json`` (a glob pattern) (rank 0)."""
        if self.directory is None:
            return
        for path in self.directory.glob(f"{pattern}.json"):
            path.unlink()

    def remove_temporaries(self) -> None:
        """Remove a killed run's temporary files (rank 0), in the run directory and here."""
        if self.directory is not None:
            remove_temporaries(self.directory.parent, self.directory)

    # -------------------------------------------------------------- collective on comm
    def write(self, name: str, record: Any) -> None:
        """Write the record of case ``name`` (rank 0 of :attr:`comm`; atomic)."""
        from spinefem.io.outputs import atomic_write_json

        if self.directory is not None and self.comm.rank == 0:
            atomic_write_json(self.record_path(name), _json(record))

    def save_mark(self, seg: Any, name: str, mark: int, record: Any,
                  extra: Mapping[str, Any] | None = None) -> None:
        """Save case ``name``'s state at mark ``mark``, write its record, drop older states.

        Collective on ``seg.comm`` (the ranks of :attr:`comm`).

        ``record``: the case record to write, whose ``resume`` points to
        :meth:`state_name` ``(name, mark)``; ``extra``: arrays of this rank saved beside the
        state (:func:`spinefem.checkpoint.save_mark_state`). When the record is written the state
        is complete, so a run killed at any moment leaves a record that points to a whole state.
        """
        if self.directory is None:
            return
        state = self.state_name(name, mark)
        save_mark_state(seg, self.directory / state, extra)
        self.write(name, record)
        if self.comm.rank == 0:  # the record points to the new state: the earlier ones can go
            self.remove_states(name, keep=state)

    def load_mark(self, seg: Any, resume: Mapping[str, Any],
                  extra: bool = False) -> dict[str, Any] | None:
        """Load the state a record's ``resume`` points to into ``seg`` (collective).

        Returns the extra arrays of this rank (see :func:`spinefem.checkpoint.load_mark_state`),
        or None, the model unchanged, when the state is missing or does not fit this model.
        """
        if self.directory is None:
            return None
        return load_mark_state(seg, self.directory / resume["state_dir"], extra=extra)

    def continue_from_mark(self, seg: Any, record: Mapping[str, Any], name: str,
                           what: str = "case") -> tuple[list[Any], dict[str, Any], dict | None]:
        """Load the state of an interrupted moment ramp's last saved mark (collective).

        ``record``: the stored case record, with ``states`` and ``resume`` = {"state_dir",
        "n_states", "progress", ...}. Returns (the states recorded up to that mark, the
        ``resume`` record, the progress for ``Segment.moment(resume=...)``), or
        ``([], {}, None)``, the model unchanged, when the state does not fit this run.
        """
        info = record["resume"]
        if self.load_mark(seg, info) is not None:
            states = list(record["states"][: info["n_states"]])
            if seg.comm.rank == 0:
                log.info("%s: continuing from the pure moment %g N*m (%d states kept)", name,
                         info["progress"]["moment_Nm"], len(states))
            return states, dict(info), dict(info["progress"])
        if seg.comm.rank == 0:
            log.info("%s: the saved state does not fit this run (another number of ranks?); "
                     "the %s starts again", name, what)
        return [], {}, None

    def complete(self, name: str, record: Any) -> None:
        """Write the complete record of ``name``, remove its states (rank 0 of :attr:`comm`)."""
        if self.directory is not None and self.comm.rank == 0:
            self.write(name, record)
            self.remove_states(name)
