"""What every study shares: its output directory, its case store, the order of a run.

A study (:class:`Study`) runs in five steps, collective on ``MPI.COMM_WORLD``:

1. :meth:`Study.open`: prepare ``--out`` (never over results without ``--force``), and on rank 0
   (:func:`spinefem.study.runner.on_root`) read and check the stored case records on
   ``--resume`` (before any file changes) or clear the states of an earlier run;
2. :meth:`Study.solve`: the cases not kept, dealt to groups of ranks
   (:func:`spinefem.study.runner.run_cases`), each writing its record and mark states through
   the :class:`~spinefem.study.store.CaseStore`;
3. :meth:`Study.collect`: the summary, the same on every rank;
4. :meth:`Study.write`: the tables, ``summary.json`` and the figures, on rank 0;
5. a barrier, so that every rank returns once the files are there.

With ``fields`` (``--fields``) each case a run solves also writes its fields as a ParaView time
series, ``DIR/fields/NAME.bp`` with ``NAME.bodies.csv`` and ``NAME.json`` beside it
(:class:`spinefem.io.fields.FieldSeries`): a study's solve taps its per-increment callback with
:meth:`Study.tap_fields` and closes the series with :meth:`Study.close_fields` when the case
ends. An interrupted case is then solved again from its start (not from its last mark), so that
its series holds every increment; the cases kept on ``--resume`` keep their series untouched.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, ClassVar

from mpi4py import MPI

from spinefem.study.store import CaseStore

__all__ = ["Run", "Study"]


@dataclasses.dataclass(frozen=True)
class Run:
    """One run of a study: where it writes, as what it was asked, what it found there.

    ``path``: the output directory (None: nothing is written); ``store``: its case store;
    ``done``: the complete case records kept from an earlier run, by case name; ``partial``:
    the interrupted ones that continue from their last saved mark.
    """

    path: Path | None
    force: bool
    resume: bool
    comm: Any
    store: CaseStore
    done: Mapping[str, dict[str, Any]] = dataclasses.field(default_factory=dict)
    partial: Mapping[str, dict[str, Any]] = dataclasses.field(default_factory=dict)


class Study:
    """The run of a study; subclasses give :attr:`params`, the cases and the four steps."""

    summary: dict[str, Any]
    #: where the cases' field series go (``DIR/fields``); None: no series (no ``--fields``)
    fields_dir: Path | None = None

    @property
    def params(self) -> dict[str, Any]:
        """What defines the run's cases (the options and the configuration's sha256)."""
        raise NotImplementedError

    def case_names(self) -> list[str]:
        """The names of the case records the run writes (``DIR/cases/NAME.json``)."""
        raise NotImplementedError

    #: the entries every complete case record holds (non-empty lists or tables), checked on
    #: --resume so that a damaged record is an error, not a result
    record_keys: ClassVar[tuple[str, ...]] = ()

    def keep(self, record: dict[str, Any]) -> bool:
        """Whether a complete stored ``record`` is kept on --resume (else solved again)."""
        return True

    def open(self, out: str | Path | None, force: bool, resume: bool, comm: Any) -> Run:
        """Prepare ``out`` and its case store (collective on ``comm``).

        ``resume``: the stored records of :meth:`case_names` are read and checked on rank 0
        (an InputError on every rank, before any file changes, if they are of other params)
        and a killed run's temporaries are removed; without it, no state of an earlier run of
        these cases remains.
        """
        from spinefem.io.outputs import prepare_output_dir
        from spinefem.study.runner import on_root

        if out is None:
            return Run(None, force, resume, comm, CaseStore(None, self.params, comm))
        path = prepare_output_dir(out, force=force, resume=resume, comm=comm)
        store = CaseStore(path / "cases", self.params, comm, self.record_keys)
        done, partial = on_root(comm, lambda: store.prepare(self.case_names(), resume,
                                                            self.keep))
        return Run(path, force, resume, comm, store, done, partial)

    def solve(self, run: Run) -> None:
        """Solve the cases ``run`` did not keep (collective on ``run.comm``)."""
        raise NotImplementedError

    def collect(self, wall: float, ranks: int) -> None:
        """Set :attr:`summary` from the cases (every rank)."""
        raise NotImplementedError

    def write(self, path: Path) -> None:
        """Write the result files to ``path`` (rank 0)."""
        raise NotImplementedError

    def tap_fields(self, seg: Any, name: str, callback: Callable[[Any], None] | None,
                   time_name: str, time: Callable[[Any], float] = lambda state: state.load,
                   ) -> Callable[[Any], None] | None:
        """``callback``, also writing case ``name``'s field series at each increment.

        Without ``fields`` it is ``callback`` itself. Otherwise the series of ``name`` on
        ``seg`` is opened (collective on ``seg.comm``) and the returned callback writes the
        step at ``time(item)`` (``time_name``: what that is, with its unit), then calls
        ``callback``.
        """
        if self.fields_dir is None:
            return callback
        from spinefem.io.fields import FieldSeries

        series = FieldSeries(seg, self.fields_dir / f"{name}.bp", time_name)
        self._open_series()[name] = series

        def tapped(item: Any) -> None:
            series.write(time(item))
            if callback is not None:
                callback(item)

        return tapped

    def close_fields(self, name: str) -> None:
        """Close case ``name``'s field series, if open (collective on its communicator)."""
        series = self._open_series().pop(name, None)
        if series is not None:
            series.close()

    def _open_series(self) -> dict[str, Any]:
        if "_series" not in self.__dict__:
            self._series: dict[str, Any] = {}
        return self._series

    def run(self, out: str | Path | None = None, force: bool = False, resume: bool = False,
            comm: Any = None, fields: bool = False) -> dict[str, Any]:
        """Run the study, write it to ``out``, return the summary (the same on every rank).

        Collective on ``comm`` (default COMM_WORLD).

        ``force``: write over earlier results in ``out``. ``resume``: continue the run in
        ``out`` (the same options and configuration, else an InputError before any file
        changes): the complete cases are kept, an interrupted one continues from its last
        saved mark with the same numbers as an uninterrupted run. ``fields``: write each solved
        case's field series to ``out/fields`` (see the module docstring); needs ``out``.
        """
        comm = MPI.COMM_WORLD if comm is None else comm
        if fields and out is None:
            from spinefem.errors import InputError

            raise InputError("--fields needs --out DIR (the series go to DIR/fields)")
        start = time.perf_counter()
        run = self.open(out, force, resume, comm)
        self.fields_dir = run.path / "fields" if fields and run.path is not None else None
        if self.fields_dir is not None:
            run = dataclasses.replace(run, partial={})  # a redone case's series is whole
        try:
            self.solve(run)
        finally:  # the series of a case that failed: closed, not marked complete
            for series in self._open_series().values():
                series.close(complete=False)
            self._open_series().clear()
        self.collect(time.perf_counter() - start, comm.size)
        if run.path is not None and comm.rank == 0:
            self.write(run.path)
        comm.barrier()
        return self.summary
