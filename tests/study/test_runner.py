"""The study layer: on_root, and the case store (records, mark states, the resume check)."""

from __future__ import annotations

import numpy as np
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


class _Model:
    """Stands in for a Segment: a state is one file per rank (collective on ``comm``)."""

    def __init__(self, comm):
        self.comm = comm
        self.loaded = None

    def save_state(self, directory):
        if self.comm.rank == 0:
            directory.mkdir(parents=True, exist_ok=True)
        self.comm.barrier()
        np.savez(directory / f"rank{self.comm.rank}of{self.comm.size}.npz", z=np.zeros(1))
        self.comm.barrier()

    def load_state(self, directory):
        self.loaded = directory.name
        return True


def _on_root(comm, work):
    from spinefem.study.runner import on_root

    return on_root(comm, work)


def test_case_store_marks_records_and_resume(mpi_tmp_path):
    """CaseStore: a mark's state, then the record that points to it, the older state dropped;
    a completed case removes its states; --resume reads the records back (kept, continued) and
    refuses other params in one line; a fresh run clears stale states."""
    import json

    from mpi4py import MPI

    from spinefem.errors import InputError
    from spinefem.study.store import CaseStore

    comm = MPI.COMM_WORLD
    params = {"moment_Nm": 5.0, "config_sha256": "a" * 64}
    store = CaseStore(mpi_tmp_path / "cases", params, comm)
    assert _on_root(comm, lambda: store.prepare(["a", "b"], resume=False)) == ({}, {})
    model = _Model(comm)

    def running(mark):
        return {"complete": False, "params": params,
                "resume": {"state_dir": CaseStore.state_name("a", mark), "n": mark}}

    for mark in (0, 1):
        store.save_mark(model, "a", mark, running(mark), extra={"x": [1.0, 2.0]})
        comm.barrier()
        states = sorted(p.name for p in (mpi_tmp_path / "cases").glob("a.state*"))
        assert states == [f"a.state{mark}"]
        assert json.loads(store.record_path("a").read_text()) == running(mark)
        assert (mpi_tmp_path / "cases" / f"a.state{mark}" /
                f"extra_rank{comm.rank}of{comm.size}.npz").is_file()
        comm.barrier()  # every rank has looked before the next mark changes the directory
    arrays = store.load_mark(model, running(1)["resume"], extra=True)
    assert model.loaded == "a.state1" and list(arrays["x"]) == [1.0, 2.0]
    store.complete("b", {"complete": True, "params": params, "value": 3})
    comm.barrier()

    tmp = mpi_tmp_path / "cases" / ".a.json.tmp-1"
    if comm.rank == 0:
        tmp.write_text("left by a killed run")
    comm.barrier()
    done, partial = _on_root(comm, lambda: store.prepare(["a", "b", "c"], resume=True))
    assert list(done) == ["b"] and done["b"]["value"] == 3
    assert list(partial) == ["a"] and partial["a"]["resume"]["state_dir"] == "a.state1"
    assert not tmp.exists()

    other = CaseStore(store.directory, {**params, "moment_Nm": 4.0}, comm)
    with pytest.raises(InputError) as info:
        _on_root(comm, lambda: other.prepare(["a"], resume=True))
    assert "\n" not in str(info.value) and "moment_Nm = 5.0" in str(info.value)

    store.complete("a", {"complete": True, "params": params})
    _on_root(comm, lambda: store.prepare(["a"], resume=False))
    assert not list((mpi_tmp_path / "cases").glob("*.state*"))


def test_an_inactive_store_keeps_nothing(mpi_tmp_path):
    from mpi4py import MPI

    from spinefem.study.store import CaseStore

    store = CaseStore(None, {}, MPI.COMM_WORLD)
    assert not store.active
    store.write("a", {"complete": False})
    store.save_mark(_Model(MPI.COMM_WORLD), "a", 0, {"complete": False})
    store.complete("a", {"complete": True})
    assert store.load_mark(_Model(MPI.COMM_WORLD), {"state_dir": "a.state0"}) is None
    assert not list(mpi_tmp_path.iterdir())
