"""Result directories are guarded and files are written atomically with provenance."""

from __future__ import annotations

import json

import pytest

from spinefem.config import ModelConfig
from spinefem.errors import InputError
from spinefem.io.outputs import atomic_write_csv, atomic_write_json, prepare_output_dir, provenance


def test_existing_results_are_not_overwritten(mpi_tmp_path, comm):
    out = mpi_tmp_path / "run"
    prepare_output_dir(out)
    if comm.rank == 0:
        (out / "rom.csv").write_text("done\n")
    comm.barrier()
    with pytest.raises(InputError, match="--force"):
        prepare_output_dir(out)
    assert prepare_output_dir(out, force=True) == out
    assert prepare_output_dir(out, resume=True) == out
    assert (out / "rom.csv").read_text() == "done\n"


def test_out_must_not_be_a_file(mpi_tmp_path, comm):
    target = mpi_tmp_path / "file"
    if comm.rank == 0:
        target.write_text("x")
    comm.barrier()
    with pytest.raises(InputError, match="is a file"):
        prepare_output_dir(target)


def test_atomic_writes_leave_no_temporary_files(tmp_path):
    atomic_write_json(tmp_path / "a.json", {"x": 1.5})
    atomic_write_csv(tmp_path / "b.csv", ["a", "b"], [(1, 0.1), (2, 0.2)], comments=["made by"])
    assert json.loads((tmp_path / "a.json").read_text()) == {"x": 1.5}
    assert (tmp_path / "b.csv").read_text() == "# made by\na,b\n1,0.1\n2,0.2\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "b.csv"]


def test_provenance_records_config_versions_and_mesh():
    record = provenance(ModelConfig(), mesh={"cells": 10})
    assert record["config"]["mesh"]["refine"] == 1
    assert record["mesh"] == {"cells": 10}
    assert "dolfinx" in record["versions"] and "ranks" in record
