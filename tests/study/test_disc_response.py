"""Disc measurements and the compression / disc-response studies, on the coarse test mesh.

Run serially and under ``mpirun -n 2``; the command-line comparison of 1 and 2 ranks is a
serial test that launches both itself.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from spinefem.config import load_config
from spinefem.measures.disc import DiscMeasures
from spinefem.mechanics import kinematics as kin
from spinefem.study.compression import CompressionStudy
from spinefem.study.disc_response import DiscResponseStudy

COARSE = Path(__file__).parents[1] / "data" / "coarse.toml"


def _rows(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    lines = [line for line in path.read_text().splitlines() if not line.startswith("#")]
    reader = csv.DictReader(lines)
    return list(reader.fieldnames or []), list(reader)


@pytest.fixture(scope="module")
def segment():
    from mpi4py import MPI

    from spinefem.segment import Segment

    return Segment(load_config(COARSE), segment="L4-L5", stage="disc", comm=MPI.COMM_WORLD)


def _impose(seg, u_of_x, q_by_body):
    """Set the free displacements to u_of_x(X) and the body dofs to q (slaves follow q)."""
    W = seg.formulation.W
    V, dofs = W.sub(0).collapse()
    dofs = np.concatenate([np.asarray(d).ravel() for d in dofs]) if isinstance(dofs, list) \
        else np.asarray(dofs)
    import dolfinx

    f = dolfinx.fem.Function(V)
    f.interpolate(lambda x: u_of_x(x.T).T)
    seg.formulation.w.x.array[:] = 0.0
    seg.formulation.w.x.array[dofs] = f.x.array
    seg.coupling.initial_vector(q_by_body)


def test_rigid_motion_gives_no_height_loss_or_bulge(segment):
    seg = segment
    meas = DiscMeasures(seg)
    _impose(seg, lambda X: 0.0 * X, {n: np.zeros(6) for n in seg.bodies})
    ref = meas.snapshot()
    theta = np.radians(25.0) * np.array([0.3, -0.8, 0.52]) / np.linalg.norm([0.3, -0.8, 0.52])
    R = kin.rotation_matrix(theta)
    X0, c0 = np.array([3.0, -2.0, 5.0]), np.array([1.5, -0.7, 2.0])

    def u(X):
        return c0 + (X - X0) @ (R - np.eye(3)).T

    q = {n: np.concatenate([u(b.reference_point[None, :])[0], theta])
         for n, b in seg.bodies.items()}
    _impose(seg, u, q)
    assert abs(meas.height_loss_mm(ref)["L4-L5"]) < 1e-10
    for sector, value in meas.bulge_mm(ref)["L4-L5"].items():
        assert abs(value["mean"]) < 1e-10 and abs(value["max"]) < 1e-10, sector


def test_height_loss_of_an_axial_approach(segment):
    # L4 moved by d towards L5 along the disc axis (the test frame's z): loss = d exactly.
    seg = segment
    meas = DiscMeasures(seg)
    _impose(seg, lambda X: 0.0 * X, {n: np.zeros(6) for n in seg.bodies})
    ref = meas.snapshot()
    d = 0.37
    _impose(seg, lambda X: 0.0 * X, {"L4": np.array([0, 0, -d, 0, 0, 0.0]), "L5": np.zeros(6)})
    assert abs(meas.height_loss_mm(ref)["L4-L5"] - d) < 1e-12
    # and a transverse dilatation of the free nodes bulges every sector outward
    _impose(seg, lambda X: 0.01 * X * np.array([1.0, 1.0, 0.0]),
            {n: np.zeros(6) for n in seg.bodies})
    for sector, value in meas.bulge_mm(ref)["L4-L5"].items():
        assert value["mean"] > 0.05 and value["max"] >= value["mean"], sector


def _cli(out: Path, mpi: int = 0) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "spinefem", "-q", "compression", "--config", str(COARSE),
           "--force-N", "2000", "--follower", "--segment", "L4-L5", "--out", str(out)]
    if mpi:
        cmd = [str(Path(sys.executable).with_name("mpirun")), "-n", str(mpi), *cmd]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def compression(tmp_path_factory):
    """A 2000 N follower compression of the coarse L4-L5 segment.

    Serially: ``spinefem compression`` as a subprocess, then the study object rebuilt from its
    files with --resume (no new solve). Under MPI: the study run in-process on all ranks.
    """
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    out = comm.bcast(str(tmp_path_factory.mktemp("compression")) if comm.rank == 0 else None)
    out = Path(out) / "run"
    if comm.size == 1:
        res = _cli(out)
        assert res.returncode == 0, res.stderr[-2000:]
    study = CompressionStudy(load_config(COARSE), force_N=2000.0, follower=True,
                             segment="L4-L5", stage="intact")
    study.run(out, resume=comm.size == 1)
    return study, out


def test_compression_files_and_columns(compression):
    study, out = compression
    for name in ("summary.json", "increments.csv", "stress_path.csv", "idp_force.png",
                 "stress_path.png", "bulge.png", "cases/compression.json"):
        assert (out / name).is_file(), name
    header, rows = _rows(out / "stress_path.csv")
    assert header[:4] == ["level", "x_mm", "s_horizontal_MPa", "s_vertical_MPa"]
    assert len(rows) == study.path_points
    header, rows = _rows(out / "increments.csv")
    assert header[:3] == ["level", "force_N", "idp_MPa"]
    forces = [float(r["force_N"]) for r in rows]
    assert forces[0] == 0.0 and abs(forces[-1] - 2000.0) < 1e-9
    summary = json.loads((out / "summary.json").read_text())
    for key in ("idp_MPa", "height_loss_mm", "bulge_mm"):
        assert set(summary[key]) == {"L4-L5"}, key
    assert {"lateral", "anterior", "posterior"} <= set(summary["bulge_mm"]["L4-L5"])
    assert summary["experiment"]["source"] == "Adams1996"
    assert "config" in summary and "versions" in summary


def test_compression_reports_sector_quantiles_and_surface_strain(compression):
    _study, out = compression
    summary = json.loads((out / "summary.json").read_text())
    for sector, vals in summary["sectors"]["L4-L5"].items():
        assert 1.0 < vals["fibre_stretch_p95"] <= vals["fibre_stretch"], sector
        assert vals["fibre_stress_MPa_p95"] <= vals["fibre_stress_MPa"], sector
    e = summary["annulus_surface_strain_pct"]["L4-L5"]
    assert set(e) == {"axial_max", "axial_min", "circumferential_max", "circumferential_min"}
    # 2000 N bulges the wall outward, stretching it around (along the axis the bulge can
    # lengthen the wall more than the height loss shortens it: not checked)
    assert 0.0 < e["circumferential_max"] and e["axial_min"] < e["axial_max"]
    assert "sectors" in summary["definitions"]


def test_pressure_rises_with_compression(compression):
    study, _ = compression
    idp = [row["idp_MPa"]["L4-L5"] for row in study.result.increments]
    assert len(idp) >= 6
    assert np.all(np.diff(idp) > 0), idp
    assert idp[-1] > 5 * idp[0]


def test_nucleus_is_near_hydrostatic_at_2000N(compression):
    # the seed paper's Fig. 10: horizontal and vertical nucleus stresses agree (within 20 %)
    study, _ = compression
    ns = study.summary["nucleus_stress_MPa"]["L4-L5"]
    for h, v in ((ns["horizontal_MPa"], ns["vertical_MPa"]),
                 (ns["path_horizontal_MPa"], ns["path_vertical_MPa"])):
        assert v > 0.5 and h > 0.5
        assert abs(h - v) <= 0.2 * max(h, v), ns
    assert ns["path_points_in_nucleus"] >= 5


def test_compression_bulges_outward_and_shortens(compression):
    study, _ = compression
    assert study.summary["height_loss_mm"]["L4-L5"] > 0
    for sector, value in study.summary["bulge_mm"]["L4-L5"].items():
        assert value > 0, sector


def test_disc_response_outputs(mpi_tmp_path):
    study = DiscResponseStudy(load_config(COARSE), segment="L4-L5", stages=("intact",),
                              directions=("lateral_bending_right",), moment_Nm=2.5)
    summary = study.run(mpi_tmp_path / "moments")
    header, rows = _rows(mpi_tmp_path / "moments" / "disc_response.csv")
    assert header[:6] == ["level", "stage", "direction", "moment_Nm", "rotation_deg", "idp_MPa"]
    assert "bulge_lateral_right_mm" in header and "bulge_lateral_max_mm" in header
    assert {float(r["moment_Nm"]) for r in rows} >= {1.0, 2.5}
    for name in ("bulge.png", "idp.png", "summary.json"):
        assert (mpi_tmp_path / "moments" / name).is_file()
    idp = summary["idp_MPa"]["intact"]["L4-L5"]
    assert idp["lateral_bending_right"] > summary["unloaded_idp_MPa"]["intact"]["L4-L5"]
    lateral = summary["lateral_bulge_mm"]["intact"]["L4-L5"]["lateral_bending_right"]
    assert lateral["right_mean"] > 0 > lateral["left_mean"]  # the compressed side bulges
    assert "no experimental numbers shipped" in summary["experiment"]["bulge"]
    assert "Heuer et al. 2007b" in summary["experiment"]["idp"]
    # stage -> level -> direction, as the bulge
    e = summary["annulus_surface_strain_pct"]["intact"]["L4-L5"]["lateral_bending_right"]
    assert e["axial_min"] < e["axial_max"] and e["circumferential_min"] < e["circumferential_max"]
    sectors = summary["sectors"]["intact"]["L4-L5"]["lateral_bending_right"]
    assert sectors["lateral"]["fibre_stretch_p95"] <= sectors["lateral"]["fibre_stretch"]


@pytest.mark.serial
def test_pressure_bars_carry_heuer_2007b_where_it_has_data(tmp_path):
    """idp.png: Heuer's medians at the stage, direction and moment; NaN where there are none
    (lateral bending, L5-S1, a moment not tabulated)."""
    from spinefem.io.reference import heuer_pressure
    from spinefem.plots.disc import plot_peak_bars

    study = DiscResponseStudy(load_config(COARSE), segment="L4-S1", stages=("intact", "facets"),
                              directions=("flexion", "extension", "lateral_bending_left"),
                              moment_Nm=7.5)
    heuer = study._heuer_pressure(["L4-L5", "L5-S1"])
    data = {(p.stage, p.direction): p.idp_MPa for p in heuer_pressure() if p.moment_Nm == 7.5}
    for stage in ("intact", "facets"):
        flexion, extension, bending = heuer["L4-L5"][stage]
        assert flexion == data[(stage, "flexion")] and extension == data[(stage, "extension")]
        assert np.isnan(bending) and np.isnan(heuer["L5-S1"][stage]).all()
    assert np.isnan(DiscResponseStudy(load_config(COARSE), segment="L4-L5", stages=("intact",),
                                      directions=("flexion",), moment_Nm=6.0)
                    ._heuer_pressure(["L4-L5"])["L4-L5"]["intact"]).all()
    values = {"L4-L5": {s: [0.3, 0.2, 0.25] for s in ("intact", "facets")}}
    plot_peak_bars(values, study.directions, "IDP", "test", "note", tmp_path / "idp.png",
                   experiment={"L4-L5": heuer["L4-L5"]}, experiment_label="Heuer 2007b")
    assert (tmp_path / "idp.png").stat().st_size > 1000


def _numbers(summary: dict) -> dict[str, float]:
    out = {}

    def walk(prefix, obj):
        if isinstance(obj, dict):
            for k, v in obj.items():
                walk(f"{prefix}/{k}", v)
        elif isinstance(obj, float):
            out[prefix] = obj

    for key in ("idp_MPa", "height_loss_mm", "bulge_mm", "bulge_max_mm", "nucleus_stress_MPa",
                "sectors", "annulus_surface_strain_pct"):
        walk(key, summary[key])
    return out


@pytest.mark.serial
def test_command_serial_and_two_ranks_agree(compression, tmp_path):
    study, out = compression
    res = _cli(tmp_path / "ranks2", mpi=2)
    assert res.returncode == 0, res.stderr[-2000:]
    two = json.loads((tmp_path / "ranks2" / "summary.json").read_text())
    assert two["ranks"] == 2 and study.summary["ranks"] == 1
    one, two = _numbers(study.summary), _numbers(two)
    assert one.keys() == two.keys() and len(one) > 20
    for key, value in one.items():
        assert abs(two[key] - value) <= 1e-8 * max(abs(value), 1e-3), key
    _, path_one = _rows(out / "stress_path.csv")
    _, path_two = _rows(tmp_path / "ranks2" / "stress_path.csv")
    for a, b in zip(path_one, path_two, strict=True):
        for col in ("x_mm", "s_horizontal_MPa", "s_vertical_MPa"):
            assert abs(float(a[col]) - float(b[col])) <= 1e-8 * max(abs(float(a[col])), 1e-3)
