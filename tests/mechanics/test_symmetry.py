"""Left-right mirror symmetry: reflecting states, checking a built model, ROM sweeps using it.

On the coarse mesh (tests/data/coarse.toml), L4-L5 at stage ``disc`` to 2.5 N*m: a whole
six-direction sweep takes a few seconds.
"""

from __future__ import annotations

import copy
import json
import shutil
import tempfile
from pathlib import Path

from mpi4py import MPI

import numpy as np
import pytest

from spinefem.cli import main
from spinefem.config import load_config
from spinefem.mechanics.symmetry import (
    mirror_direction,
    mirror_name,
    mirror_state,
    model_is_mirror_symmetric,
)
from spinefem.segment import Segment
from spinefem.study.rom import RomCase, RomStudy

ROOT = Path(__file__).resolve().parents[2]
COARSE = str(ROOT / "tests" / "data" / "coarse.toml")
SIX = ("flexion", "extension", "lateral_bending_left", "lateral_bending_right",
       "axial_rotation_left", "axial_rotation_right")
ROM = ["--config", COARSE, "--segment", "L4-L5", "--stage", "disc", "--moment-Nm", "2.5"]


def _state() -> dict:
    """A State.to_dict() with every component distinct and nonzero."""
    return {"step": "lateral_bending_left", "load_factor": 0.5, "load": 1.25, "iterations": 4,
            "level_rotation_deg": {"L4-L5": [1.0, 2.0, 3.0], "L5-S1": [4.0, 5.0, 6.0]},
            "applied_moment_Nm": [-2.5, 0.1, 0.2], "applied_force_N": [0.3, 0.4, 0.5],
            "idp_MPa": {"L4-L5": 0.17},
            "bodies": {"L4": {"translation_mm": [0.1, 0.2, 0.3],
                              "rotation_deg": [0.4, 0.5, 0.6]}},
            "ligaments": {"L4-L5 CL": {"length_mm": 5.0, "force_N": 3.0}},
            "facets": {"L4-L5 left_compression": {"gap_mm": 0.1, "force_N": 1.0},
                       "L4-L5 right_compression": {"gap_mm": 0.2, "force_N": 2.0}},
            "extra": [7.0]}


def test_mirror_state_reflects_and_is_an_involution():
    s = _state()
    original = copy.deepcopy(s)
    m = mirror_state(s)
    assert s == original  # not modified in place
    assert m["step"] == "lateral_bending_right"
    # axial vectors (-x, y, -z), polar vectors (x, -y, z)
    assert m["level_rotation_deg"] == {"L4-L5": [-1.0, 2.0, -3.0], "L5-S1": [-4.0, 5.0, -6.0]}
    assert m["applied_moment_Nm"] == [2.5, 0.1, -0.2]
    assert m["applied_force_N"] == [0.3, -0.4, 0.5]
    assert m["bodies"]["L4"] == {"translation_mm": [0.1, -0.2, 0.3],
                                 "rotation_deg": [-0.4, 0.5, -0.6]}
    assert m["facets"]["L4-L5 right_compression"] == {"gap_mm": 0.1, "force_N": 1.0}
    assert m["facets"]["L4-L5 left_compression"] == {"gap_mm": 0.2, "force_N": 2.0}
    for key in ("idp_MPa", "ligaments", "extra", "load", "load_factor", "iterations"):
        assert m[key] == s[key]
    assert mirror_state(m) == s


def test_mirror_direction_and_names():
    assert [mirror_direction(d) for d in SIX] == [
        "flexion", "extension", "lateral_bending_right", "lateral_bending_left",
        "axial_rotation_right", "axial_rotation_left"]
    assert mirror_name("ANNULUS_LATERAL_LEFT") == "ANNULUS_LATERAL_RIGHT"
    assert mirror_name("facets L4-L5 right") == "facets L4-L5 left"
    assert mirror_name("leftover lateral") == "leftover lateral"


@pytest.fixture(scope="module")
def config():
    return load_config(COARSE)


@pytest.fixture(scope="module")
def disc(config):
    return Segment(config, segment="L4-L5", stage="disc", comm=MPI.COMM_WORLD)


@pytest.mark.parametrize("segment", ["L4-L5", "L4-S1"])
def test_the_coarse_model_is_symmetric(config, segment):
    seg = Segment(config, segment=segment, stage="intact", comm=MPI.COMM_WORLD)
    assert seg.facet_joints and seg.ligaments  # the discrete checks have something to check
    assert model_is_mirror_symmetric(seg) == (True, "")


def test_a_moved_node_breaks_the_symmetry(disc):
    assert model_is_mirror_symmetric(disc) == (True, "")
    x = disc.formulation.mesh.geometry.x
    saved = x.copy()
    try:
        if MPI.COMM_WORLD.rank == 0:
            x[0, 1] += 1e-3  # 1 um sideways, on one rank (an owned node: local index 0)
        ok, reason = model_is_mirror_symmetric(disc)
    finally:
        x[:] = saved
    assert not ok and "mesh nodes without a mirror node" in reason, reason


def test_a_facet_law_on_one_side_breaks_the_symmetry(config):
    import dataclasses

    seg = Segment(config, segment="L4-L5", stage="intact", comm=MPI.COMM_WORLD)
    # the check reads the facet joints the coupling was built from; replacing the left joint's
    # law of one spring there is what an asymmetric facet calibration would give it
    i = next(i for i, j in enumerate(seg.facet_joints) if j.name.endswith("left"))
    joint = seg.facet_joints[i]
    spring = joint.springs[0]
    seg.facet_joints[i] = joint.with_law(spring.name, dataclasses.replace(
        spring.law, stiffness=1.5 * spring.law.stiffness))
    ok, reason = model_is_mirror_symmetric(seg)
    assert not ok and f"facet spring L4-L5 {spring.name}: law" in reason, reason


def _shared_dir() -> Path:
    path = tempfile.mkdtemp(prefix="spinefem-sym-") if MPI.COMM_WORLD.rank == 0 else None
    return Path(MPI.COMM_WORLD.bcast(path, root=0))


@pytest.fixture(scope="module")
def sweeps():
    """The six-direction sweep with the mirror (default) and with --no-mirror."""
    base = _shared_dir()
    assert main(["-q", "rom", *ROM, "--out", str(base / "mirror")]) == 0
    assert main(["-q", "rom", *ROM, "--out", str(base / "full"), "--no-mirror"]) == 0
    yield base
    MPI.COMM_WORLD.barrier()
    if MPI.COMM_WORLD.rank == 0:
        shutil.rmtree(base, ignore_errors=True)


def _case(path: Path, direction: str) -> dict:
    return json.loads((path / "cases" / f"{direction}.json").read_text())


def _csv_rows(path: Path) -> list[list[str]]:
    lines = (path / "rom.csv").read_text().splitlines()
    return [ln.split(",") for ln in lines if ln and not ln.startswith("#")]


def test_mirror_sweep_solves_four_and_writes_six(sweeps):
    summary = json.loads((sweeps / "mirror" / "summary.json").read_text())
    assert summary["mirrored"] == {"lateral_bending_right": "lateral_bending_left",
                                   "axial_rotation_right": "axial_rotation_left"}
    solved = [d for d, n in summary["newton_iterations"].items() if n > 0]
    assert solved == ["flexion", "extension", "lateral_bending_left", "axial_rotation_left"]
    assert set(summary["rom_deg"]["L4-L5"]) == set(SIX)
    for d in SIX:
        case = _case(sweeps / "mirror", d)
        assert case["complete"] and case["mirror_symmetric"] is True
        assert case.get("mirrored_from") == summary["mirrored"].get(d)
    rows = _csv_rows(sweeps / "mirror")
    assert rows[0][:2] == ["level", "direction"]
    assert {r[1] for r in rows[1:]} == set(SIX)
    # the rows of a derived direction are those of the solved one, in the same form
    assert _csv_rows(sweeps / "full")[0] == rows[0]
    assert len(rows) == len(_csv_rows(sweeps / "full"))


def test_no_mirror_solves_six(sweeps):
    summary = json.loads((sweeps / "full" / "summary.json").read_text())
    assert summary["mirrored"] == {}
    assert all(summary["newton_iterations"][d] > 0 for d in SIX)
    assert all("mirrored_from" not in _case(sweeps / "full", d) for d in SIX)


@pytest.mark.parametrize("pair", [("lateral_bending_left", "lateral_bending_right"),
                                  ("axial_rotation_left", "axial_rotation_right")])
def test_a_mirrored_direction_equals_the_solved_one(sweeps, pair):
    source, target = pair
    derived = _case(sweeps / "mirror", target)["states"]
    solved = _case(sweeps / "full", target)["states"]
    assert derived[0]["step"] == target
    peak = _case(sweeps / "full", source)["states"][-1]["applied_moment_Nm"]
    assert derived[-1]["applied_moment_Nm"] == pytest.approx([-peak[0], peak[1], -peak[2]])
    assert [s["load"] for s in derived] == pytest.approx([s["load"] for s in solved], abs=1e-8)
    for a, b in zip(derived, solved, strict=True):
        np.testing.assert_allclose(a["level_rotation_deg"]["L4-L5"],
                                   b["level_rotation_deg"]["L4-L5"], rtol=0, atol=1e-8)
        np.testing.assert_allclose(a["bodies"]["L4"]["rotation_deg"],
                                   b["bodies"]["L4"]["rotation_deg"], rtol=0, atol=1e-8)
        np.testing.assert_allclose(a["bodies"]["L4"]["translation_mm"],
                                   b["bodies"]["L4"]["translation_mm"], rtol=0, atol=1e-8)
        np.testing.assert_allclose(a["applied_moment_Nm"], b["applied_moment_Nm"], rtol=0,
                                   atol=1e-8)


def test_resume_keeps_derived_cases(sweeps, monkeypatch, config):
    def no_solve(*args, **kwargs):
        raise AssertionError("a completed case was solved again")

    monkeypatch.setattr(RomStudy, "run_case", no_solve)
    study = RomStudy(config, segment="L4-L5", stage="disc", moment_Nm=2.5)
    summary = study.run(sweeps / "mirror", resume=True)
    assert summary["mirrored"] == {"lateral_bending_right": "lateral_bending_left",
                                   "axial_rotation_right": "axial_rotation_left"}
    # a derived case lost since: derived again from its solved source, not solved
    MPI.COMM_WORLD.barrier()
    if MPI.COMM_WORLD.rank == 0:
        (sweeps / "mirror" / "cases" / "lateral_bending_right.json").unlink()
    MPI.COMM_WORLD.barrier()
    summary = study.run(sweeps / "mirror", resume=True)
    assert summary["mirrored"]["lateral_bending_right"] == "lateral_bending_left"
    assert _case(sweeps / "mirror", "lateral_bending_right")["mirrored_from"] == \
        "lateral_bending_left"


def test_resume_without_mirror_solves_the_derived_cases(sweeps, monkeypatch, config):
    out = sweeps / "resume-no-mirror"
    if MPI.COMM_WORLD.rank == 0:
        shutil.copytree(sweeps / "mirror", out)
    MPI.COMM_WORLD.barrier()
    calls = []

    def solved(self, direction, comm, cache, store, check=False):
        calls.append(direction)
        return RomCase.from_json(_case(sweeps / "full", direction))

    monkeypatch.setattr(RomStudy, "run_case", solved)
    summary = RomStudy(config, segment="L4-L5", stage="disc", moment_Nm=2.5,
                       mirror=False).run(out, resume=True)
    assert summary["mirrored"] == {}
    assert sorted(d for part in MPI.COMM_WORLD.allgather(calls) for d in part) == [
        "axial_rotation_right", "lateral_bending_right"]


def test_an_asymmetric_model_solves_both_sides(config, monkeypatch, mpi_tmp_path):
    import spinefem.mechanics.symmetry

    monkeypatch.setattr(spinefem.mechanics.symmetry, "model_is_mirror_symmetric",
                        lambda seg: (False, "made asymmetric by the test"))
    study = RomStudy(config, segment="L4-L5", stage="disc", moment_Nm=2.5,
                     directions=["lateral_bending_left", "lateral_bending_right"])
    summary = study.run(mpi_tmp_path / "asym")
    assert summary["mirrored"] == {}
    assert all(n > 0 for n in summary["newton_iterations"].values())
    for d in ("lateral_bending_left", "lateral_bending_right"):
        case = _case(mpi_tmp_path / "asym", d)
        assert case["mirror_symmetric"] is False and "mirrored_from" not in case
        assert case["mirror_reason"] == "made asymmetric by the test"
