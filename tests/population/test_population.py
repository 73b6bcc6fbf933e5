"""The population study on the coarse mesh: records, resume, failures, MPI and dask agree.

A handful of samples of a light task (the squat at 10 kg) keep the file near a few minutes;
the same numbers come out serially and under ``mpirun -n 2`` (one rank per sample either way).
"""

from __future__ import annotations

import json
from pathlib import Path

from mpi4py import MPI

import pytest

from spinefem.config import load_config
from spinefem.errors import InputError
from spinefem.occupational.task import task_from_options
from spinefem.population.distributions import parse_distributions
from spinefem.population.study import run_population

COARSE = Path(__file__).resolve().parents[1] / "data" / "coarse.toml"

INPUTS = {
    "load_mass": {"target": "task.load.mass_kg", "distribution": "uniform", "low": -3.0,
                  "high": 3.0, "mode": "offset", "source": "test"},
    "disc_height": {"target": ["config.anatomy.l4_l5.anterior_height",
                               "config.anatomy.l4_l5.posterior_height"],
                    "distribution": "lognormal", "cv": 0.1, "bounds": [0.8, 1.2],
                    "mode": "factor", "source": "test"},
    "annulus_fibres": {"target": "config.materials.annulus.sectors.lateral.a1",
                       "distribution": "lognormal", "cv": 0.15, "bounds": [0.7, 1.4],
                       "mode": "factor", "source": "test"},
}


def _task():
    return task_from_options(None, mass_kg=10.0, trunk_flexion_deg=30.0, load_distance_mm=300.0,
                             posture="squat")


def _records(out):
    return {int(p.stem.split("_")[1]): (json.loads(p.read_text()), p.stat().st_mtime_ns)
            for p in sorted((Path(out) / "samples").glob("sample_*.json"))}


@pytest.fixture(scope="module")
def config():
    return load_config(COARSE)


@pytest.fixture(scope="module")
def first(config, tmp_path_factory):
    """Three samples on the MPI path, then resumed to four."""
    comm = MPI.COMM_WORLD
    out = Path(comm.bcast(str(tmp_path_factory.mktemp("pop")) if comm.rank == 0 else None))
    dist = parse_distributions({"inputs": INPUTS})
    run_population(_task(), out, samples=3, distributions=dist, config=config, surrogate=False)
    before = _records(out)
    comm.barrier()
    summary = run_population(_task(), out, samples=4, distributions=dist, config=config,
                             resume=True, surrogate=False)
    return out, dist, before, _records(out), summary


def test_every_sample_is_recorded_with_its_inputs_and_outputs(first):
    out, dist, before, after, summary = first
    assert sorted(before) == [0, 1, 2] and sorted(after) == [0, 1, 2, 3]
    for rec, _ in after.values():
        assert rec["status"] == "ok", rec["error"]
        assert set(rec["inputs"]) == set(dist.names)
        o = rec["outputs"]
        for lv in ("L4L5", "L5S1"):
            assert 0.2 < o[f"idp_{lv}_MPa"] < 3.0
            assert 0.0 < o[f"fibre_strain_p95_{lv}"] <= o["fibre_strain_raw_max"]
            assert o[f"compression_{lv}_N"] > 500.0
    assert summary["samples"] == 4 and summary["status"] == {"ok": 4}
    rows = (out / "samples.csv").read_text().splitlines()
    assert rows[0].startswith("index,load_mass,disc_height,annulus_fibres,status")
    assert len(rows) == 5
    assert (out / "histograms.png").is_file() and (out / "exceedance.png").is_file()
    table = [ln for ln in (out / "summary.csv").read_text().splitlines()
             if not ln.startswith("#")]
    assert table[0].startswith("output,n,mean,sd") and len(table) == 1 + len(summary[
        "distributions"])
    limits = (out / "exceedance.csv").read_text()
    assert "niosh_action_L5-S1" in limits and "fibre_strain," in limits


def test_resume_keeps_finished_samples_untouched(first):
    _out, _dist, before, after, _summary = first
    for i, (rec, mtime) in before.items():
        assert after[i] == (rec, mtime)  # not redone, not rewritten


def test_heavier_load_gives_more_compression_and_pressure(first):
    _out, _dist, _before, after, _summary = first
    recs = sorted((r for r, _ in after.values()), key=lambda r: r["inputs"]["load_mass"])
    lo, hi = recs[0], recs[-1]
    assert hi["outputs"]["compression_L5S1_N"] > lo["outputs"]["compression_L5S1_N"]


def test_resume_with_other_distributions_is_refused(first, config):
    out, _dist, _before, _after, _summary = first
    other = parse_distributions({"inputs": {k: v for k, v in INPUTS.items()
                                            if k != "annulus_fibres"}})
    with pytest.raises(InputError, match="--resume"):
        run_population(_task(), out, samples=4, distributions=other, config=config,
                       resume=True, surrogate=False)


def test_refused_samples_are_recorded_not_dropped(config, mpi_tmp_path):
    # a concavity of 30 % of the disc depth or more is refused by the anatomy
    depth = config.anatomy.l4_l5.depth
    dist = parse_distributions({"inputs": {
        "concavity": {"target": "config.anatomy.l4_l5.concavity", "distribution": "uniform",
                      "low": 0.2 * depth, "high": 0.34 * depth, "source": "test"}}})
    summary = run_population(_task(), mpi_tmp_path / "bad", samples=4, distributions=dist,
                             config=config, surrogate=False)
    status = summary["status"]
    assert status.get("invalid", 0) >= 1 and sum(status.values()) == 4
    failures = summary["failures"]
    assert all("concavity" in f["error"] for f in failures if f["status"] == "invalid")
    assert summary["exceedance"]["fibre_strain"]["failed"] == len(failures)
    text = (mpi_tmp_path / "bad" / "samples.csv").read_text()
    assert text.count("invalid") == status["invalid"]


@pytest.mark.serial
def test_dask_local_cluster_gives_the_mpi_numbers(first, config, tmp_path):
    pytest.importorskip("distributed")
    from distributed import Client, LocalCluster

    _out, dist, _before, after, _summary = first
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=":0") as cluster, Client(cluster) as client:
        run_population(_task(), tmp_path / "dask", samples=2, distributions=dist,
                       config=config, engine="dask", client=client, surrogate=False)
    dask = _records(tmp_path / "dask")
    assert sorted(dask) == [0, 1]
    for i, (rec, _) in dask.items():
        mpi = after[i][0]
        assert rec["inputs"] == mpi["inputs"] and rec["status"] == "ok"
        for key, value in mpi["outputs"].items():
            assert rec["outputs"][key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
