"""The calibration's evaluation records: a damaged or foreign record is one-line bad input."""

from __future__ import annotations

from mpi4py import MPI

import pytest

from spinefem.calibration.store import EvaluationStore
from spinefem.errors import InputError


@pytest.fixture
def store(tmp_path_factory):
    root = tmp_path_factory.mktemp("store") if MPI.COMM_WORLD.rank == 0 else None
    root = MPI.COMM_WORLD.bcast(str(root) if root else None, root=0)
    return EvaluationStore(root)


def _write(store: EvaluationStore, key: str, text: str) -> None:
    if MPI.COMM_WORLD.rank == 0:
        store.path(key).parent.mkdir(parents=True, exist_ok=True)
        store.path(key).write_text(text)
    MPI.COMM_WORLD.barrier()


def test_a_stored_evaluation_is_replayed_on_every_rank(store):
    record = {"key": "disc-0123", "cases": [{"case": "flexion"}], "objective": 0.5}
    store.save("disc-0123", record)
    MPI.COMM_WORLD.barrier()
    assert store.load("disc-0123") == record
    assert store.load("disc-absent") is None


@pytest.mark.parametrize("text, why", [
    ('{"key": "disc-01", "cases": [', "JSONDecodeError"),
    ("[1, 2]", "a JSON list"),
    ('{"key": "disc-other", "cases": []}', "not the evaluation its name says"),
    ('{"key": "disc-01"}', "not the evaluation its name says"),
])
def test_a_damaged_record_is_one_line_of_bad_input_on_every_rank(store, text, why):
    _write(store, "disc-01", text)
    with pytest.raises(InputError) as err:
        store.load("disc-01")
    message = str(err.value)
    assert "\n" not in message and why in message and "disc-01.json" in message
    assert "delete it" in message
