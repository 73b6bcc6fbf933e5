"""The FE half of the lifting study on the coarse mesh (spinefem.study.lifting).

One LiftingModel (L4-S1 intact, swollen once) serves every test of the module; each FE test runs
one light task (10-20 kg) so that the whole file stays near a minute. The same numbers come out
serially and under ``mpirun -n 2`` (a subprocess run compared with the serial one).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from spinefem.config import load_config
from spinefem.occupational.lifting import LiftingModel, applied_loads
from spinefem.occupational.loadmodel import loads_for_task
from spinefem.occupational.task import Task, task_from_options
from spinefem.study.lifting import run_task

COARSE = Path(__file__).resolve().parents[1] / "data" / "coarse.toml"


def _task(mass_kg=10.0, flexion=30.0, distance=300.0, kind="squat", hold="both_hands_front",
          lean=0.0):
    return task_from_options(None, mass_kg=mass_kg, trunk_flexion_deg=flexion,
                             load_distance_mm=distance, posture=kind, hold=hold,
                             lateral_lean_deg=lean)


@pytest.fixture(scope="module")
def model():
    from mpi4py import MPI

    return LiftingModel(load_config(COARSE), comm=MPI.COMM_WORLD)


@pytest.fixture(scope="module")
def runs(model):
    """FE results of the light tasks, run once: base, heavier, more flexed, stoop far."""
    tasks = {"base": _task(), "heavier": _task(mass_kg=20.0), "flexed": _task(flexion=60.0),
             "stoop_far": _task(flexion=60.0, distance=450.0, kind="stoop")}
    out = {}
    for name, task in tasks.items():
        posture = loads_for_task(task)[0]
        out[name] = (posture, model.run_posture(posture))
    return out


def test_applied_loads_reproduce_the_load_model(model):
    """Statics of the applied loads: the load model's compression at both levels, AP/lateral
    shear at L4-L5, no bending moment about either disc centre, and the capped axial moment."""
    task = Task.carry_shoulder_50kg()  # asymmetric: lateral shear and an axial moment
    posture = loads_for_task(task)[0]
    pairs = [(f.point_a.copy(), f.point_b.copy()) for f in model.seg.followers]
    a = applied_loads(posture, model.geometry, pairs, axial_moment_cap_Nm=10.0)
    for lv in ("L4-L5", "L5-S1"):
        st = a.statics[lv]
        assert st["compression_N"] == pytest.approx(posture[lv].compression_N, rel=1e-9)
        assert np.allclose(st["moment_Nm"][:2], 0.0, atol=1e-9)
        assert abs(a.axial_moment_uncapped_Nm[lv]) > 20.0  # the load model's twist ...
        assert st["moment_Nm"][2] == pytest.approx(np.sign(a.axial_moment_uncapped_Nm[lv]) * 10)
    st = a.statics["L4-L5"]
    assert st["shear_N"] == pytest.approx(posture["L4-L5"].shear_N, rel=1e-9)
    assert st["shear_lateral_N"] == pytest.approx(posture["L4-L5"].shear_lateral_N, rel=1e-9)
    uncapped = applied_loads(posture, model.geometry, pairs, axial_moment_cap_Nm=1e6)
    assert uncapped.statics["L5-S1"]["moment_Nm"][2] == pytest.approx(
        uncapped.axial_moment_uncapped_Nm["L5-S1"])


def test_fe_run_converges_with_sensible_outputs(runs):
    _posture, res = runs["base"]
    assert res.converged and res.load_factor == pytest.approx(1.0)
    for lv in ("L4-L5", "L5-S1"):
        # compression raises the nucleus pressure well above the swollen state's ~0.02 MPa
        assert 0.3 < res.idp_MPa[lv] < 3.0
        assert set(res.sectors[lv]) == {"anterior", "antero-lateral", "lateral",
                                        "postero-lateral", "posterior"}
        for vals in res.sectors[lv].values():
            assert vals["fibre_stretch"] > 1.0
            assert vals["von_mises_MPa"] >= 0.0
    assert res.increments and res.increments[-1]["load_factor"] == pytest.approx(1.0)
    assert any(v["force_N"] > 0 for v in res.facets.values())


@pytest.mark.parametrize("other", ["heavier", "flexed"])
def test_heavier_load_and_more_flexion_raise_pressure_and_stretch(runs, other):
    p0, base = runs["base"]
    p1, res = runs[other]
    assert res.converged
    for lv in ("L4-L5", "L5-S1"):
        assert p1[lv].compression_N > p0[lv].compression_N
        assert res.idp_MPa[lv] > base.idp_MPa[lv]
    assert res.peak("fibre_stretch")[2] > base.peak("fibre_stretch")[2]


def test_margins_judge_the_volume_quantile_and_report_the_largest_value(runs):
    from spinefem.occupational.lifting import TissueLimits, margins

    _posture, res = runs["base"]
    limits = TissueLimits()
    m = margins(res, limits)
    for q, zero, limit in (("fibre_stretch", 1.0, limits.fibre_failure_stretch),
                           ("fibre_stress_MPa", 0.0, limits.lamella_strength_MPa)):
        lv, sector, p95 = res.peak(f"{q}_p95")
        assert (m[q]["level"], m[q]["sector"], m[q]["value"]) == (lv, sector, p95)
        assert m[q]["measure"] == "p95" and m[q]["margin"] == pytest.approx(limit - p95)
        assert m[q]["fraction_of_limit"] == pytest.approx((p95 - zero) / (limit - zero))
        assert m[q]["raw_max"]["value"] == res.peak(q)[2] >= p95
    for lv in ("L4-L5", "L5-S1"):
        for vals in res.sectors[lv].values():
            assert 1.0 < vals["fibre_stretch_p95"] <= vals["fibre_stretch"]
            assert 0.0 <= vals["fibre_stretch_peak_s"] <= 1.0


def test_surface_strain_of_a_compressed_disc(runs):
    # compression bulges the outer wall, stretching it around
    _posture, res = runs["base"]
    for lv in ("L4-L5", "L5-S1"):
        e = res.surface_strain_pct[lv]
        assert e["circumferential_max"] > 0.0
        assert e["axial_min"] < e["axial_max"] and \
            e["circumferential_min"] < e["circumferential_max"]


def test_squat_close_loads_L5S1_less_than_stoop_far(runs):
    ps, squat = runs["base"]
    pf, stoop = runs["stoop_far"]
    assert ps["L5-S1"].compression_N < pf["L5-S1"].compression_N
    assert squat.idp_MPa["L5-S1"] < stoop.idp_MPa["L5-S1"]
    assert max(v["fibre_stretch"] for v in squat.sectors["L5-S1"].values()) < \
        max(v["fibre_stretch"] for v in stoop.sectors["L5-S1"].values())


def _numbers(summary):
    p = summary["postures"][0]
    vals = [p["idp_MPa"][lv] for lv in ("L4-L5", "L5-S1")]
    vals += [p["sectors"][lv][s][q] for lv in ("L4-L5", "L5-S1") for s in sorted(p["sectors"][lv])
             for q in ("fibre_stretch", "max_principal_MPa", "fibre_stress_MPa",
                       "fibre_stretch_p95", "fibre_stress_MPa_p95")]
    vals += [p["annulus_surface_strain_pct"][lv][k] for lv in ("L4-L5", "L5-S1")
             for k in ("axial_max", "axial_min", "circumferential_max", "circumferential_min")]
    vals += [p["facets_N"][k] for k in sorted(p["facets_N"])]
    return np.array(vals)


@pytest.mark.serial
def test_serial_and_two_ranks_give_the_same_numbers(model, runs, tmp_path):
    """The command under mpirun -n 2 reproduces the serial FE numbers of the base task."""
    serial = run_task(_task(), tmp_path / "serial", config=load_config(COARSE), model=model)
    _, base = runs["base"]
    assert serial["idp_MPa"]["L4-L5"] == pytest.approx(base.idp_MPa["L4-L5"], rel=1e-6)
    mpirun = Path(sys.executable).with_name("mpirun")
    out = tmp_path / "mpi"
    cmd = [str(mpirun), "-n", "2", sys.executable, "-m", "spinefem", "lifting",
           "--config", str(COARSE), "--out", str(out), "--mass-kg", "10",
           "--trunk-flexion-deg", "30", "--load-distance-mm", "300", "--posture", "squat"]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=1200)
    assert result.returncode == 0, result.stderr[-2000:]
    parallel = json.loads((out / "summary.json").read_text())
    assert parallel["provenance"]["ranks"] == 2
    for lv, loads in serial["loads"].items():
        assert parallel["loads"][lv] == pytest.approx(loads, rel=1e-12)
    assert np.allclose(_numbers(parallel), _numbers(serial), rtol=1e-5, atol=1e-6)
    for name in ("summary.json", "postures.csv", "posture_0.csv", "posture.png", "sectors.png"):
        assert (out / name).is_file(), name


def test_compression_first_ramp_reaches_the_proportional_equilibrium(model, runs):
    """Compression first (default), then shear and moments: the same state at lambda = 1."""
    import dataclasses

    from mpi4py import MPI

    assert model.options.compression_first == 0.5
    posture, staged = runs["base"]
    # half way the compression is complete and nothing else is on yet
    half = [r for r in staged.increments if abs(r["load_factor"] - 0.5) < 1e-12]
    assert half, "the ramp lands on lambda = 0.5"
    proportional = LiftingModel(model.config, comm=MPI.COMM_WORLD,
                                options=dataclasses.replace(model.options, compression_first=0.0))
    res = proportional.run_posture(posture)
    assert res.converged and staged.converged
    for lv in ("L4-L5", "L5-S1"):
        assert res.idp_MPa[lv] == pytest.approx(staged.idp_MPa[lv], rel=1e-6)
        np.testing.assert_allclose(res.level_rotation_deg[lv], staged.level_rotation_deg[lv],
                                   atol=1e-6)
    # and the two paths differ on the way: at lambda = 0.5 the proportional ramp carries half of
    # every load, the staged one the whole compression only
    p_half = next(r for r in res.increments if abs(r["load_factor"] - 0.5) < 1e-12)
    assert p_half["idp_L4-L5_MPa"] != pytest.approx(half[0]["idp_L4-L5_MPa"], rel=1e-3)
