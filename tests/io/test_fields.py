"""The ``--fields`` time series of the studies, read back with the ADIOS2 Python module.

On the coarse mesh, serially and under ``mpirun -n 2``: ``spinefem rom --fields`` (one
direction, solved on one rank of its group) and ``spinefem compression --fields`` (one case on
all ranks, so under two ranks its series has one block per rank). The series are read on rank 0
and what was read is broadcast, so that every rank checks the same thing.
"""

from __future__ import annotations

import csv
import importlib.util
import json
import shutil
import tempfile
from pathlib import Path

from mpi4py import MPI

import numpy as np
import pytest

from spinefem.errors import InputError
from spinefem.io.fields import FIELD_UNITS

if importlib.util.find_spec("adios2") is None:  # the ``test`` extra installs it
    pytest.skip("the adios2 Python module is not installed", allow_module_level=True)

COARSE = str(Path(__file__).parents[1] / "data" / "coarse.toml")
CELL_FIELDS = ("pressure_MPa", "fibre_stretch_1", "fibre_stretch_2")
ROM = ["rom", "--directions", "flexion", "--segment", "L4-L5", "--stage", "disc",
       "--config", COARSE, "--fields"]


def _cli(argv: list[str]) -> None:
    from spinefem.cli import main

    assert main(argv) == 0


def _on_root(work):
    """``work()`` on rank 0, its result on every rank (an error fails every rank)."""
    comm = MPI.COMM_WORLD
    result, error = None, None
    if comm.rank == 0:
        try:
            result = work()
        except Exception as exc:  # re-raised on every rank
            error = exc
    error = comm.bcast(error, root=0)
    if error is not None:
        raise error
    return comm.bcast(result, root=0)


# The reader runs in its own process: the adios2 wheel's libraries and those dolfinx was built
# with share symbol names, and whichever is loaded first is used by both.
READER = r"""
import json, sys
import adios2

names = json.loads(sys.argv[2])
with adios2.FileReader(sys.argv[1]) as f:
    n = f.num_steps()
    variables = sorted(f.available_variables())
    nblocks = len(f.all_blocks_info("geometry")[0])
    # dolfinx 0.11 writes the cell count as NumberOfEntities (its schema says NumberOfCells;
    # ParaView's reader counts the cells from the connectivity)
    count = "NumberOfCells" if "NumberOfCells" in variables else "NumberOfEntities"
    out = {
        "steps": n, "names": variables,
        "times": f.read("step", step_selection=[0, n]).tolist(),
        "geometry": [f.read("geometry", step_selection=[0, 1], block_id=b).tolist()
                     for b in range(nblocks)],
        "nodes": [int(f.read("NumberOfNodes", step_selection=[0, 1], block_id=b)[0])
                  for b in range(nblocks)],
        "cells": [int(f.read(count, step_selection=[0, 1], block_id=b)[0])
                  for b in range(nblocks)],
        "data": [[{k: f.read(k, step_selection=[s, 1], block_id=b).tolist() for k in names}
                  for b in range(nblocks)] for s in range(n)],
    }
print(json.dumps(out))
"""


def _read(path: Path) -> dict:
    """Steps, times, variable names and, per step and block, the arrays (rank-local)."""
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", READER, str(path), json.dumps(list(FIELD_UNITS))],
                          capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    return {"steps": out["steps"], "times": np.asarray(out["times"], dtype=float),
            "names": set(out["names"]), "nodes": out["nodes"], "cells": out["cells"],
            "geometry": [np.asarray(g, dtype=float) for g in out["geometry"]],
            "data": [[{k: np.asarray(v, dtype=float) for k, v in block.items()}
                      for block in step] for step in out["data"]]}


def _bodies(path: Path) -> list[dict[str, str]]:
    lines = [line for line in path.read_text().splitlines() if not line.startswith("#")]
    return list(csv.DictReader(lines))


@pytest.fixture(scope="module")
def out_dir():
    comm = MPI.COMM_WORLD
    path = Path(comm.bcast(tempfile.mkdtemp(prefix="spinefem-fields-") if comm.rank == 0
                           else None, root=0))
    yield path
    comm.barrier()
    if comm.rank == 0:
        shutil.rmtree(path, ignore_errors=True)


@pytest.fixture(scope="module")
def rom(out_dir):
    out = out_dir / "rom"
    _cli([*ROM, "--out", str(out)])
    record = _on_root(lambda: json.loads((out / "cases" / "flexion.json").read_text()))
    series = _on_root(lambda: _read(out / "fields" / "flexion.bp"))
    return out, record, series


def _check_layout(series: dict, blocks: int) -> None:
    assert {"geometry", "connectivity", "types", "step", *FIELD_UNITS} <= series["names"]
    assert len(series["geometry"]) == blocks
    for geometry, nodes in zip(series["geometry"], series["nodes"], strict=True):
        assert geometry.shape == (nodes, 3)
    for step in series["data"]:
        assert len(step) == blocks
        for block, nodes, cells in zip(step, series["nodes"], series["cells"], strict=True):
            assert block["displacement_mm"].shape == (nodes, 3)
            for name in CELL_FIELDS:
                assert block[name].shape == (cells, 1)  # scalars: one component
            assert block["cauchy_stress_MPa"].shape == (cells, 9)


def test_rom_series_has_one_step_per_converged_increment(rom):
    out, record, series = rom
    states = record["states"]
    assert record["complete"] and len(states) >= 5  # 1, 2.5, 5, 7.5 and 10 N*m at least
    assert series["steps"] == len(states)
    # the time of a step is the moment (N*m) of its state, ending on the peak
    np.testing.assert_allclose(series["times"], [s["load"] for s in states], rtol=1e-12)
    assert series["times"][-1] == pytest.approx(10.0)
    _check_layout(series, blocks=1)  # one direction: solved on one rank
    meta = _on_root(lambda: json.loads((out / "fields" / "flexion.json").read_text()))
    assert meta["complete"] and meta["time"] == "moment_Nm" and meta["steps"] == len(states)
    assert meta["times"] == [s["load"] for s in states]
    assert meta["mesh"]["dofs"] == record["dofs"] and "versions" in meta and "config" in meta


def test_rom_series_holds_the_state_of_each_increment(rom):
    series = rom[2]
    first, last = series["data"][0][0], series["data"][-1][0]
    # the flexion ramp moves the disc more and more
    assert np.abs(last["displacement_mm"]).max() > np.abs(first["displacement_mm"]).max() > 0
    for step in series["data"]:
        block = step[0]
        # fibre stretches: in the annulus only (NaN elsewhere: the nucleus cells)
        for name in ("fibre_stretch_1", "fibre_stretch_2"):
            lam = block[name]
            inside = np.isfinite(lam)
            assert 0 < inside.sum() < lam.size
            assert np.all((lam[inside] > 0.5) & (lam[inside] < 2.0))
        assert np.all(np.isfinite(block["cauchy_stress_MPa"]))
        sigma = block["cauchy_stress_MPa"].reshape(-1, 3, 3)
        np.testing.assert_allclose(sigma, np.swapaxes(sigma, 1, 2), atol=1e-8)
    # in flexion the annulus fibres are stretched further at the peak than at the first step
    assert np.nanmax(last["fibre_stretch_1"]) > np.nanmax(first["fibre_stretch_1"])


def test_rom_bodies_csv_follows_the_states(rom):
    out, record, _ = rom
    rows = _on_root(lambda: _bodies(out / "fields" / "flexion.bodies.csv"))
    states = record["states"]
    assert len(rows) == len(states) * 2  # L4 and L5
    for row in rows:
        state = states[int(row["step"])]
        assert float(row["time"]) == pytest.approx(state["load"], rel=1e-9)
        body = state["bodies"][row["body"]]
        got_u = [float(row[f"u{a}_mm"]) for a in "xyz"]
        got_r = [float(row[f"r{a}_deg"]) for a in "xyz"]
        np.testing.assert_allclose(got_u, body["translation_mm"], rtol=1e-8, atol=1e-12)
        np.testing.assert_allclose(got_r, body["rotation_deg"], rtol=1e-8, atol=1e-12)
    l5 = [r for r in rows if r["body"] == "L5"]
    assert all(float(r[k]) == 0.0 for r in l5 for k in ("ux_mm", "uy_mm", "uz_mm", "ry_deg"))
    l4_last = [r for r in rows if r["body"] == "L4"][-1]
    assert float(l4_last["ry_deg"]) > 1.0  # flexion: L4 turns about +y


def test_resume_keeps_a_finished_series_and_rewrites_a_redone_one(rom, out_dir):
    out, record, _ = rom
    series = out / "fields" / "flexion.bp"
    before = _on_root(lambda: (series / "md.idx").read_bytes())
    _cli([*ROM, "--out", str(out), "--resume"])  # flexion is complete: kept
    assert _on_root(lambda: (series / "md.idx").read_bytes()) == before

    def interrupt() -> None:  # the record of a case killed before its first mark
        path = out / "cases" / "flexion.json"
        data = json.loads(path.read_text())
        path.write_text(json.dumps({"direction": "flexion", "complete": False,
                                    "params": data["params"], "states": [], "resume": None}))
        (series / "md.idx").write_bytes(b"")

    _on_root(interrupt)
    _cli([*ROM, "--out", str(out), "--resume"])
    again = _on_root(lambda: _read(series))
    assert again["steps"] == len(record["states"])
    np.testing.assert_allclose(again["times"], [s["load"] for s in record["states"]],
                               rtol=1e-12)


def test_compression_series_is_written_by_every_rank(out_dir):
    out = out_dir / "compression"
    _cli(["compression", "--force-N", "300", "--increments", "2", "--segment", "L4-L5",
          "--stage", "disc", "--config", COARSE, "--fields", "--out", str(out)])
    record = _on_root(lambda: json.loads((out / "cases" / "compression.json").read_text()))
    series = _on_root(lambda: _read(out / "fields" / "compression.bp"))
    rows = record["increments"][1:]  # the first row is the swollen state (0 N)
    assert series["steps"] == len(rows) >= 2
    np.testing.assert_allclose(series["times"], [r["force_N"] for r in rows], rtol=1e-12)
    assert series["times"][-1] == pytest.approx(300.0)
    _check_layout(series, blocks=MPI.COMM_WORLD.size)  # the case ran on every rank
    # compression positive: the nucleus pressure at the last step is positive somewhere
    p = np.concatenate([b["pressure_MPa"] for b in series["data"][-1]])
    assert p.max() > 0


def test_fields_needs_out():
    from spinefem.config import load_config
    from spinefem.study.compression import CompressionStudy

    study = CompressionStudy(load_config(COARSE), force_N=100.0, segment="L4-L5")
    with pytest.raises(InputError, match="--fields needs --out"):
        study.run(None, fields=True)


def test_lifting_fields_need_the_fe_model(out_dir):
    from spinefem.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["lifting", "--canonical", "stoop_50kg", "--no-fe", "--fields",
              "--out", str(out_dir / "lifting")])
    assert exc.value.code == 2


def test_fields_change_no_number(rom, out_dir):
    out = out_dir / "rom_plain"
    _cli([a for a in ROM if a != "--fields"] + ["--out", str(out)])

    def numbers(path: Path) -> list[str]:
        return [line for line in path.read_text().splitlines() if not line.startswith("#")]

    with_fields, plain = _on_root(lambda: (numbers(rom[0] / "rom.csv"), numbers(out / "rom.csv")))
    assert with_fields == plain and len(plain) > 5
    assert not (out / "fields").exists()
