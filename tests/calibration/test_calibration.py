"""Calibration on the coarse mesh: tiny budgets, one or two directions, one or two parameters."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import tempfile
import tomllib
from pathlib import Path

from mpi4py import MPI

import pytest

import spinefem  # noqa: F401  (orders the FEniCSx stack)
from spinefem import calibration as cal
from spinefem.config import calibrated_overlay, load_config, parse_config
from spinefem.errors import InputError
from spinefem.forms.sectors import Sector
from spinefem.io.experiments import load_rom_csv
from spinefem.names import STAGES

COARSE = Path(__file__).resolve().parents[1] / "data" / "coarse.toml"

FLEXION = """# test data: two points of the Han 2010 flexion curve
level,direction,moment_Nm,rotation_deg
L4-L5,flexion,2.5,5.49
L4-L5,flexion,5.0,9.59
"""


@pytest.fixture(scope="module")
def shared_dir():
    """A directory shared by every rank, kept for the whole module."""
    comm = MPI.COMM_WORLD
    path = tempfile.mkdtemp(prefix="spinefem-cal-") if comm.rank == 0 else None
    path = Path(comm.bcast(path, root=0))
    if comm.rank == 0:
        (path / "flexion.csv").write_text(FLEXION)
    comm.barrier()
    yield path
    comm.barrier()
    if comm.rank == 0:
        shutil.rmtree(path, ignore_errors=True)


def _calibration(out: Path, data_csv: Path, budget: int, resume: bool = False,
                 only=("annulus.a1_scale",), bounds=None) -> cal.Calibration:
    points = load_rom_csv(data_csv, stage="disc")
    data = cal.collect_data(["annulus_only", "disc"], points, shipped=False, pressures=False)
    return cal.Calibration(load_config(COARSE, calibrated=False), out,
                           stages=["annulus_only", "disc"], data=data, budget=budget,
                           only=list(only), resume=resume, bounds=bounds or {})


def _prepare(path: Path) -> Path:
    from spinefem.io.outputs import prepare_output_dir

    return prepare_output_dir(path, resume=True)


@pytest.fixture(scope="module")
def full_run(shared_dir):
    """An uninterrupted calibration of the annulus a1 scale to flexion (budget 4)."""
    out = _prepare(shared_dir / "full")
    c = _calibration(out, shared_dir / "flexion.csv", budget=4)
    c.run()
    return c


# ------------------------------------------------------------------------------------------------
# parameters and configuration (no model)


def test_parameter_unit_mapping_round_trips_and_clips():
    for p in [*cal.stage_parameters("annulus_only", sector_factors=True),
              *cal.stage_parameters("disc"), *cal.stage_parameters("facets"),
              *cal.stage_parameters("intact")]:
        for v in (p.lo, p.hi, math.sqrt(p.lo * p.hi) if p.log else 0.5 * (p.lo + p.hi)):
            assert p.from_unit(p.to_unit(v)) == pytest.approx(v, rel=1e-12, abs=1e-15)
        assert p.from_unit(-0.5) == pytest.approx(p.lo)
        assert p.from_unit(1.5) == pytest.approx(p.hi)


def test_each_stage_varies_only_its_structure():
    names = {s: [p.name for p in cal.stage_parameters(s)] for s in STAGES}
    assert names["annulus_only"] == ["annulus.a1_scale", "annulus.a2_scale"]
    assert names["disc"] == ["swelling.dT"]
    assert names["facets"] == ["ligaments.scale_ITL", "ligaments.slack_ITL",
                               *(f"facets.l4_l5.{k}" for k in cal.FACET_LABELS)]
    assert names["intact"] == ["ligaments.scale_SSL", "ligaments.slack_SSL"]
    assert names["ISL"] == ["ligaments.scale_ISL", "ligaments.slack_ISL"]
    assert names["LF"] == ["ligaments.scale_LF", "ligaments.slack_LF"]
    assert names["CL"] == ["ligaments.scale_CL"]
    assert names["ALL"] == ["ligaments.scale_ALL", "ligaments.slack_ALL"]
    assert names["PLL"] == ["ligaments.scale_PLL", "ligaments.slack_PLL"]
    # the L5-S1 facet springs are free only at the L5-S1 stage, and alone
    assert not any("l5_s1" in n for ns in names.values() for n in ns)
    assert [p.name for p in cal.stage_parameters("L5-S1")] == [
        f"facets.l5_s1.{k}" for k in cal.FACET_LABELS]


def test_slack_is_bounded_by_the_first_measured_elongation():
    from spinefem.io.reference import pintar_corridors

    for stage, name in (("ISL", "ISL"), ("intact", "SSL")):
        (p,) = [p for p in cal.stage_parameters(stage) if p.name == f"ligaments.slack_{name}"]
        assert (p.lo, p.hi, p.log) == (0.0, pintar_corridors()[name].elongation_mm[0], False)
    # the ligamentum flavum: a pre-tension, down to minus its first measured elongation
    # the ligamentum flavum and the longitudinal ligaments: a pre-tension, down to minus the
    # first measured elongation
    for stage in ("LF", "ALL", "PLL"):
        (p,) = [p for p in cal.stage_parameters(stage) if p.name == f"ligaments.slack_{stage}"]
        assert (p.lo, p.hi, p.log) == (-pintar_corridors()[stage].elongation_mm[0], 0.0, False)
    # the intertransverse ligament, which Pintar did not test: down to minus 20 % of its
    # failure elongation at L4-L5 (Chazal 1985: strain 0.16 of 27.62 mm)
    (p,) = [p for p in cal.stage_parameters("facets") if p.name == "ligaments.slack_ITL"]
    assert (p.hi, p.log) == (0.0, False)
    assert p.lo == pytest.approx(-0.2 * 0.16 * 27.62, rel=1e-12)


def test_ligament_scales_keep_the_curves_in_their_corridors():
    from spinefem.io.reference import pintar_corridors

    for name, c in pintar_corridors().items():
        (p,) = cal.stage_parameters(next(s for s, lig in cal.LIGAMENT_OF_STAGE.items()
                                         if lig == name))[:1]
        lo, hi = c.band(2.0)
        for scale in (p.lo, p.hi):
            assert all(a - 1e-9 <= scale * f <= b + 1e-9
                       for a, f, b in zip(lo, c.force_N, hi, strict=True))
        # the tightest point bounds the factor: one step beyond it leaves the corridor
        assert not all(a <= 1.01 * p.hi * f <= b for a, f, b in zip(lo, c.force_N, hi,
                                                                     strict=True))


def test_facet_gaps_are_parameters_of_the_facet_stage_and_reach_the_spring_laws():
    gaps = [p for p in cal.stage_parameters("facets", facet_gaps=True) if "gap" in p.name]
    assert [p.name for p in gaps] == [f"facets.l4_l5.gap_offset_{k}" for k in cal.FACET_LABELS]
    assert all(not p.log and p.unit == "mm" for p in gaps)
    base = load_config(COARSE, calibrated=False)
    axial = next(p for p in gaps if p.name.endswith("axial"))
    cfg = cal.config_with(base, [axial], [-0.3])
    g0 = base.anatomy.facet_gap
    assert cfg.facets.l4_l5.law("axial", g0).gap == pytest.approx(g0 - 0.3)
    assert cfg.facets.l4_l5.law("lateral", g0).gap == pytest.approx(g0)
    assert cfg.facets.l5_s1.law("axial", g0).gap == pytest.approx(g0)
    with pytest.raises(InputError, match=r"gap_offset_axial.*negative"):
        cal.config_with(base, [dataclasses.replace(axial, lo=-5.0)], [-g0 - 0.1])


def test_also_fits_a_parameter_of_an_earlier_stage_with_a_later_one(tmp_path):
    def free(stage, also, only=()):
        c = cal.Calibration(load_config(COARSE), tmp_path / "also", stages=[stage],
                            also=also, only=only)
        return c._free_parameters(stage)

    lf = free("LF", ["facets.l4_l5.gap_offset_extension"])
    assert [p.name for p in lf] == ["ligaments.scale_LF", "ligaments.slack_LF",
                                    "facets.l4_l5.gap_offset_extension"]
    gap = lf[-1]
    assert gap.stage == "LF" and (gap.lo, gap.hi) == (-0.45, 0.5) and gap.unit == "mm"
    assert [p.name for p in free("LF", ["facets.l4_l5.gap_offset_extension"],
                                 only=["ligaments.slack_LF"])] == [
        "ligaments.slack_LF", "facets.l4_l5.gap_offset_extension"]
    assert [p.name for p in free("LF", [])] == ["ligaments.scale_LF", "ligaments.slack_LF"]
    for later in ("ligaments.slack_SSL", "ligaments.slack_LF", "no.such.*"):
        with pytest.raises(InputError, match="--also"):
            free("LF", [later])
    # the overlay and the report know the parameter it added
    c = cal.Calibration(load_config(COARSE), tmp_path / "also_overlay", stages=["LF"],
                        also=["facets.l4_l5.gap_offset_extension"])
    assert c.known_parameters()["facets.l4_l5.gap_offset_extension"].hi == 0.5
    names = [p.name for p in lf]
    c.results.append(cal.StageResult("LF", names, [1.0, -1.0, 0.2], [1.05, -0.5, 0.0], 1.0, 0.5,
                                     3, 0, "test", ["test data"]))
    values, texts = cal.provenance_texts(c, "test mesh")
    assert values["facets.l4_l5.gap_offset_extension"] == 0.0
    assert values["ligaments.slack_LF"] == -0.5
    assert "stage LF" in texts["facets.l4_l5.gap_offset_extension"]


def test_matrix_scales_are_parameters_of_the_annulus_stage():
    names = [p.name for p in cal.stage_parameters("annulus_only", matrix=True)]
    assert names == ["annulus.a1_scale", "annulus.a2_scale", "annulus.c1_scale",
                     "annulus.c3_scale"]
    base = load_config(COARSE, calibrated=False)
    params = cal.stage_parameters("annulus_only", matrix=True)[2:]
    cfg = cal.config_with(base, params, [3.0, 0.5])
    assert cfg.materials.annulus.c1 == pytest.approx(3.0 * base.materials.annulus.c1)
    assert cfg.materials.annulus.c3 == pytest.approx(0.5 * base.materials.annulus.c3)
    assert cfg.materials.annulus.c2 == base.materials.annulus.c2


def test_every_stage_fits_its_stepwise_condition_from_its_own_neutral_position():
    from spinefem.io.reference import heuer_rom

    data = cal.collect_data(list(STAGES))
    for stage in STAGES:
        d = data[stage]
        assert {p.moment_Nm for p in d.rom} == set(cal.FIT_MOMENTS_NM)
        assert len(d.rom) == 16 and len(cal.cases_of(d)) == 4 + bool(d.pressures)
        assert d.directions == ["flexion", "extension", "lateral_bending_right",
                                "axial_rotation_left"]
        heuer = {(p.direction, p.moment_Nm): p.from_own_neutral_deg for p in heuer_rom()
                 if p.stage == stage}
        assert all(p.rotation_deg == heuer[(p.direction, p.moment_Nm)] for p in d.rom)
        # pressure under flexion wherever there is a nucleus
        assert [q.moment_Nm for q in d.moment_pressures] == (
            [] if stage == "annulus_only" else list(cal.PRESSURE_MOMENTS_NM))
    assert [t.case for t in data["disc"].pressures] == list(cal.PRESSURE_CASES)
    assert not any(data[s].pressures for s in STAGES if s != "disc")


def test_min_moment_leaves_out_the_users_neutral_zone_points(tmp_path):
    (tmp_path / "d.csv").write_text(FLEXION.replace("2.5,5.49", "1.0,2.0"))
    points = load_rom_csv(tmp_path / "d.csv", stage="disc")
    every = cal.collect_data(["disc"], points, shipped=False, pressures=False)
    some = cal.collect_data(["disc"], points, shipped=False, pressures=False,
                            min_moment_Nm=2.5)
    assert [p.moment_Nm for p in every["disc"].rom] == [1.0, 5.0]
    assert [p.moment_Nm for p in some["disc"].rom] == [5.0]
    with pytest.raises(InputError, match="--min-moment-Nm"):
        cal.collect_data(["disc"], min_moment_Nm=-1.0)


def test_l5s1_stage_fits_panjabi_with_preload_and_guan_without_within_one_sd():
    d = cal.collect_data(["L5-S1"])["L5-S1"]
    assert (d.segment, d.level, d.model_stage) == ("L5-S1", "L5-S1", "intact")
    assert len(d.rom) == len(d.rom_preload_N) == len(d.rom_tolerance_deg) == 26
    cases = cal.cases_of(d, one_side=True)
    assert ("rom", "flexion+100N") in cases and ("rom", "flexion") in cases
    assert ("rom", "axial_rotation_right+100N") not in cases  # mirrored from the left
    assert len(cases) == 7
    # a model 1 SD above every mean: each residual is 1
    results = [{"case": f"rom:{c}", "moment_Nm": [], "rotation_deg": []} for _, c in cases]
    by = {r["case"]: r for r in results}
    for i, p in enumerate(d.rom):
        r = by[f"rom:{cal.computed_case(cal.rom_case(p.direction, d.preload_of(i)), True)}"]
        if p.direction.endswith("_right"):
            continue
        r["moment_Nm"].append(p.moment_Nm)
        r["rotation_deg"].append(p.rotation_deg + d.rom_tolerance_deg[i])
    for r in results:
        order = sorted(range(len(r["moment_Nm"])), key=r["moment_Nm"].__getitem__)
        r["moment_Nm"] = [r["moment_Nm"][k] for k in order]
        r["rotation_deg"] = [r["rotation_deg"][k] for k in order]
    _, rows = cal.objective(results, d, one_side=True)
    left = [r for r in rows if not r["direction"].endswith("_right")]
    assert [r["residual"] for r in left] == pytest.approx([1.0] * len(left))


def test_capsule_slack_reaches_the_capsular_law_only():
    base = cal.config_set(load_config(COARSE, calibrated=False),
                          {"ligaments.dataset": "remus2021"})
    remus = base.ligaments.law("CL", "L4-L5")
    assert base.ligaments.reference_strain_scale_CL == 1.0 and remus.reference_strain == 0.55
    cfg = cal.config_set(base, {"ligaments.reference_strain_scale_CL": 0.2})
    assert cfg.ligaments.law("CL", "L4-L5").reference_strain == pytest.approx(0.11)
    assert cfg.ligaments.law("CL", "L5-S1").reference_strain == pytest.approx(0.11)
    assert cfg.ligaments.law("ALL", "L4-L5") == base.ligaments.law("ALL", "L4-L5")
    with pytest.raises(InputError, match="reference_strain_scale_CL"):
        parse_config({"ligaments": {"reference_strain_scale_CL": -3.0}})


def test_objective_mean_or_max_of_the_squared_misses_in_tolerances():
    from spinefem.io.experiments import RomPoint

    points = tuple(RomPoint("L4-L5", d, "intact", 10.0, 5.0, "test")
                   for d in ("flexion", "extension"))
    data = cal.StageData("intact", points)
    # the model gives 6 deg (+20 %) in flexion and 4.5 deg (-10 %) in extension at 10 N*m
    results = [{"case": "rom:flexion", "moment_Nm": [5.0, 10.0], "rotation_deg": [3.0, 6.0]},
               {"case": "rom:extension", "moment_Nm": [5.0, 10.0], "rotation_deg": [2.0, 4.5]}]
    f_mean, rows = cal.objective(results, data)
    f_max, _ = cal.objective(results, data, norm="max")
    assert [r["relative_error"] for r in rows] == pytest.approx([0.2, -0.1])
    # tolerance max(0.5 deg, 25 % of 5 deg) = 1.25 deg: residuals 0.8 and -0.4
    assert [r["residual"] for r in rows] == pytest.approx([0.8, -0.4])
    assert f_mean == pytest.approx((0.64 + 0.16) / 2)
    assert f_max == pytest.approx(0.64)
    # both within their tolerance: the excess is only the tie-break
    f_excess, _ = cal.objective(results, data, norm="excess")
    assert f_excess == pytest.approx(0.01 * (0.64 + 0.16) / 2)
    # flexion at 7.5 deg (residual 2): (4 - 1) / 2 beyond the tolerances
    beyond = [dict(results[0], rotation_deg=[3.0, 7.5]), results[1]]
    f_excess, _ = cal.objective(beyond, data, norm="excess")
    assert f_excess == pytest.approx(1.5 + 0.01 * (4.0 + 0.16) / 2)
    # small rotations: the tolerance is 0.5 deg
    small = cal.StageData("intact", (RomPoint("L4-L5", "flexion", "intact", 10.0, 1.0, "t"),))
    _, (row,) = cal.objective([{"case": "rom:flexion", "moment_Nm": [10.0],
                                "rotation_deg": [1.4]}], small)
    assert row["residual"] == pytest.approx(0.8)
    with pytest.raises(InputError, match="--objective"):
        cal.objective(results, data, norm="median")


def test_pressure_under_flexion_is_read_along_the_flexion_ramp():
    from spinefem.io.experiments import RomPoint

    data = cal.StageData("disc", (RomPoint("L4-L5", "flexion", "disc", 10.0, 5.0, "t"),),
                         moment_pressures=(cal.MomentPressure("flexion", 5.0, 0.2, "t"),))
    res = [{"case": "rom:flexion", "moment_Nm": [2.5, 7.5, 10.0], "rotation_deg": [2, 4, 5.0],
            "idp_MPa": [0.15, 0.25, 0.3], "unloaded_idp_MPa": 0.1}]
    _, rows = cal.objective(res, data)
    assert rows[1]["kind"] == "pressure" and rows[1]["model"] == pytest.approx(0.2)
    assert rows[1]["residual"] == pytest.approx(0.0)
    # below the first increment the curve starts from the unloaded pressure
    low = dataclasses.replace(data, moment_pressures=(cal.MomentPressure("flexion", 1.25,
                                                                         0.125, "t"),))
    assert cal.objective(res, low)[1][1]["model"] == pytest.approx(0.125)


def test_config_with_scales_every_sector_and_validates():
    base = load_config(COARSE, calibrated=False)
    params = cal.stage_parameters("annulus_only")
    cfg = cal.config_with(base, params, [2.0, 0.5])
    for s in Sector:
        assert cfg.materials.annulus.sectors[s.value].a1 == pytest.approx(
            2.0 * base.materials.annulus.sectors[s.value].a1)
        assert cfg.materials.annulus.sectors[s.value].a2 == pytest.approx(
            0.5 * base.materials.annulus.sectors[s.value].a2)
    assert cfg.materials.annulus.c1 == base.materials.annulus.c1
    (dT,) = cal.stage_parameters("disc")
    with pytest.raises(InputError, match=r"swelling\.dT"):
        cal.config_with(base, [dT], [-1.0])


def test_rotation_interpolated_and_extrapolated():
    assert cal.extrapolated_rotation_at([1.0, 2.0], [2.0, 3.0], 1.5) == pytest.approx(2.5)
    assert cal.extrapolated_rotation_at([1.0, 2.0], [2.0, 3.0], 0.5) == pytest.approx(1.0)
    assert cal.extrapolated_rotation_at([1.0, 2.0], [2.0, 3.0], 4.0) == pytest.approx(5.0)


def test_one_side_takes_the_right_side_from_the_left():
    from spinefem.io.experiments import RomPoint
    from spinefem.names import DIRECTIONS

    assert cal.computed_direction("lateral_bending_right", True) == "lateral_bending_left"
    assert cal.computed_direction("axial_rotation_right", True) == "axial_rotation_left"
    for d in DIRECTIONS:
        assert cal.computed_direction(d, False) == d
        if not d.endswith("_right"):
            assert cal.computed_direction(d, True) == d
    points = tuple(RomPoint("L4-L5", d, "intact", 10.0, 5.0, "test")
                   for d in ("axial_rotation_left", "axial_rotation_right", "flexion"))
    data = cal.StageData("intact", points)
    assert cal.cases_of(data, one_side=True) == [("rom", "flexion"),
                                                 ("rom", "axial_rotation_left")]
    assert len(cal.cases_of(data)) == 3


def test_every_calibration_parameter_is_taken_in_place():
    keys = {p.name: p.keys for s in cal.CALIBRATION_STAGES
            for p in cal.stage_parameters(s, sector_factors=True, facet_gaps=True, matrix=True)}
    assert all(cal.updated_in_place(k) for ks in keys.values() for k in ks)
    assert not cal.updated_in_place("materials.annulus.c2")
    assert not cal.updated_in_place("mesh.refine")
    assert not cal.updated_in_place("ligaments.dataset")
    assert not cal.updated_in_place("anatomy.l4_l5.disc_height_anterior")


def test_a_kept_model_takes_new_ligament_and_facet_laws_like_a_new_build():
    """In place or built anew: the same rotation-control curve to 1e-10."""
    from spinefem.segment import Segment

    comm = MPI.COMM_SELF
    base = load_config(COARSE, calibrated=False)
    new = cal.config_set(base, {"ligaments.scale_ITL": 1.8, "facets.l4_l5.axial": 900.0,
                                "facets.l4_l5.gap_offset_axial": -0.3})

    def curve(seg):
        seg.swell()
        states = seg.rotation("axial_rotation_left", 3.0, marks=[0.5])
        return [s.applied_moment_Nm[2] for s in states]

    models = cal.ModelCache()
    first = models.segment(base, "facets", comm)
    before = curve(first)
    kept = models.segment(new, "facets", comm)
    assert kept is first and (models.builds, models.updates) == (1, 1)
    in_place = curve(kept)
    fresh = curve(Segment(new, segment="L4-L5", stage="facets", comm=comm))
    assert in_place == pytest.approx(fresh, rel=1e-10, abs=1e-10)
    assert in_place != pytest.approx(before, rel=1e-3)


def test_acceptance_checks_of_a_calibration_use_the_tolerances():
    from spinefem.validation.acceptance import calibration_checks

    def rom(direction, moment, residual):
        return {"kind": "rom", "direction": direction, "moment_Nm": moment, "experiment": 5.0,
                "model": 5.0 + 1.25 * residual, "relative_error": 0.25 * residual,
                "residual": residual}

    rows = {"disc": [rom("flexion", 5.0, 0.9), rom("extension", 5.0, -1.1),
                     {"kind": "pressure", "direction": "flexion", "moment_Nm": 5.0,
                      "experiment": 0.2, "model": 0.24, "relative_error": 0.2,
                      "residual": 0.67},
                     {"kind": "pressure", "direction": "unloaded_lying_prone",
                      "moment_Nm": None, "experiment": 0.1, "sd": None, "model": 0.21,
                      "relative_error": 1.1, "residual": 2.2},
                     {"kind": "pressure", "direction": "compression", "moment_Nm": None,
                      "experiment": 1.74, "sd": 0.52, "model": 1.5, "relative_error": -0.14,
                      "residual": -0.46}],
            "L5-S1": [{**rom("flexion", 10.0, -1.02), "sd_deg": 2.19}]}
    checks = calibration_checks(rows)
    assert [c[2] for c in checks] == ["met", "NOT met", "met", "NOT met", "met", "NOT met"]
    assert checks[5][0] == "L5-S1 ROM flexion at 10 N*m within 1 SD (2.19 deg) of 5 deg"
    assert checks[0][0] == "disc ROM flexion at 5 N*m within max(0.5 deg, 25 %) of 5 deg"
    assert checks[2][0] == ("disc pressure flexion at 5 N*m within max(0.05 MPa, 30 %) of "
                            "0.2 MPa")
    assert checks[3][0] == "disc unloaded_lying_prone in [0.05, 0.20] MPa"
    assert checks[4][0] == "disc compression in [1.22, 2.26] MPa"


def test_overlay_text_parses_with_provenance_for_every_value(tmp_path):
    values = {"swelling.dT": 0.07, "materials.annulus.sectors.lateral.a1": 0.9}
    texts = {k: f"test {k}" for k in values}
    path = cal.write_overlay(tmp_path / "calibrated.toml", values, texts)
    vals, prov = calibrated_overlay(path)
    cfg = parse_config(vals)
    assert cfg.swelling.dT == 0.07 and cfg.materials.annulus.sectors.lateral.a1 == 0.9
    assert set(prov) == set(values)
    with pytest.raises(InputError):
        cal.write_overlay(tmp_path / "bad.toml", {"swelling.dT": -1.0}, {"swelling.dT": "x"})


# ------------------------------------------------------------------------------------------------
# calibration runs on the coarse mesh


def test_objective_decreases_within_bounds_and_evaluations_stored(full_run):
    (result,) = [r for r in full_run.results if r.stage == "disc"]
    assert result.parameters == ["annulus.a1_scale"]
    assert result.evaluations == 4
    assert result.objective_best < result.objective_initial
    (a1,) = cal.stage_parameters("annulus_only")[:1]
    files = sorted((full_run.out / "evaluations").glob("disc-*.json"))
    assert len(files) == 4
    for f in files:
        rec = json.loads(f.read_text())
        assert f.stem == rec["key"]
        assert a1.lo <= rec["parameters"]["annulus.a1_scale"] <= a1.hi
        assert math.isfinite(rec["objective"])
        assert rec["cases"][0]["case"] == "rom:flexion"
    # the stage without data kept its values and was varied at the disc stage
    (empty,) = [r for r in full_run.results if r.stage == "annulus_only"]
    assert empty.stop == "no data" and empty.evaluations == 0
    # one model, built for the first evaluation (its one case runs on rank 0) and updated in
    # place for the other three
    models = full_run.models
    assert (models.builds, models.updates) == ((1, 3) if MPI.COMM_WORLD.rank == 0 else (0, 0))


def test_bounds_hold_when_the_optimum_lies_beyond_them(shared_dir):
    """A target rotation below the model's: the fit stiffens the annulus onto the a1 bound."""
    comm = MPI.COMM_WORLD
    if comm.rank == 0:
        (shared_dir / "stiff.csv").write_text(
            "# stiff\nlevel,direction,moment_Nm,rotation_deg\nL4-L5,flexion,5.0,7.0\n")
    comm.barrier()
    out = _prepare(shared_dir / "bounds")
    c = _calibration(out, shared_dir / "stiff.csv", budget=4,
                     bounds={"annulus.a1_scale": (0.5, 1.2)})
    c.run()
    values = [json.loads(f.read_text())["parameters"]["annulus.a1_scale"]
              for f in (out / "evaluations").glob("*.json")]
    assert len(values) >= 3
    assert all(0.5 <= v <= 1.2 for v in values)
    (r,) = [r for r in c.results if r.stage == "disc"]
    assert r.best[0] == pytest.approx(1.2)  # pushed onto the bound, as the data asks
    with pytest.raises(InputError, match=r"annulus\.a1_scale"):
        _calibration(out, shared_dir / "stiff.csv", budget=1,
                     bounds={"annulus.a1_scale": (0.1, 1.2)}).run()


def test_resume_after_a_budget_split_gives_the_same_result(full_run, shared_dir):
    out = _prepare(shared_dir / "split")
    first = _calibration(out, shared_dir / "flexion.csv", budget=2)
    first.run()
    resumed = _calibration(out, shared_dir / "flexion.csv", budget=4, resume=True)
    resumed.run()
    (a,) = [r for r in full_run.results if r.stage == "disc"]
    (b,) = [r for r in resumed.results if r.stage == "disc"]
    assert b.replayed == 2
    assert b.best == a.best
    assert b.objective_best == a.objective_best
    assert b.best_key == a.best_key
    MPI.COMM_WORLD.barrier()  # rank 0 has written every evaluation
    assert len(list((out / "evaluations").glob("*.json"))) == 4
    # the resumed run built a new model for its third evaluation, the uninterrupted one updated
    # its model in place: the same numbers
    for path in (out / "evaluations").glob("*.json"):
        mine = json.loads(path.read_text())
        ref = json.loads((full_run.out / "evaluations" / path.name).read_text())
        assert mine["objective"] == ref["objective"]
        assert [c["rotation_deg"] for c in mine["cases"]] == \
            [c["rotation_deg"] for c in ref["cases"]]


def test_command_outputs_parse_and_install_writes_a_valid_overlay(shared_dir):
    comm = MPI.COMM_WORLD
    if comm.rank == 0:
        (shared_dir / "two.csv").write_text(
            "# two directions\nlevel,direction,moment_Nm,rotation_deg,stage\n"
            "L4-L5,flexion,5.0,9.59,disc\nL4-L5,axial_rotation_left,5.0,4.40,disc\n")
    comm.barrier()
    out = shared_dir / "cmd"
    target = shared_dir / "installed" / "calibrated.toml"
    if comm.rank == 0:
        target.parent.mkdir()
    comm.barrier()
    cfg = cal.run_calibration(str(COARSE), out, stages=["disc"],
                              data=[(None, str(shared_dir / "two.csv"))], shipped=False,
                              pressures=False, budget=2, from_defaults=True, install=target)
    assert 0.0 <= cfg.swelling.dT <= 0.5
    # the plain configuration file loads with load_config and gives the fitted value
    loaded = load_config(out / "config.toml", calibrated=False)
    assert loaded.swelling.dT == pytest.approx(cfg.swelling.dT)
    assert "stage disc" in (out / "config.toml").read_text()
    # the overlay in --out and the installed one: every value has its provenance
    for path in (out / "calibrated.toml", target):
        data = tomllib.loads(path.read_text())
        vals, prov = calibrated_overlay(path)
        assert parse_config(vals).swelling.dT == pytest.approx(cfg.swelling.dT)
        assert set(prov) == {"swelling.dT"}
        for text in prov.values():
            assert "stage disc" in text and "objective" in text and "dofs" in text
        assert "values" in data
    report = (out / "report.md").read_text()
    assert "| disc |" in report and (out / "fit_disc.png").stat().st_size > 1000
    # the two directions of one evaluation ran at the same time on the two ranks
    rec = json.loads(next((out / "evaluations").glob("disc-*.json")).read_text())
    ranks = {c["world_rank"] for c in rec["cases"]}
    assert len(rec["cases"]) == 2
    assert ranks == ({0, 1} if comm.size >= 2 else {0})
    if comm.size >= 2:
        a, b = rec["cases"]
        assert a["started"] < b["finished"] and b["started"] < a["finished"]


def test_command_rejects_bad_options(mpi_tmp_path):
    from spinefem.cli import main

    for bad in (["--refine", "x"], ["--refine", "disc=0"], ["--stages", "nope"],
                ["--budget", "0"]):
        with pytest.raises(SystemExit) as exc:
            main(["-q", "calibrate", "--out", str(mpi_tmp_path / "bad"), *bad])
        assert exc.value.code == 2


def test_a_mirrored_case_is_run_to_the_moments_of_the_side_it_stands_for():
    """--one-side with data on the right side only: the left case runs to the right's moments."""
    from spinefem.io.experiments import RomPoint

    data = cal.StageData("disc", (RomPoint("L4-L5", "lateral_bending_right", "disc", 2.5, 1.0,
                                           "t"),))
    assert cal.cases_of(data, one_side=True) == [("rom", "lateral_bending_left")]
    results = cal.evaluate_cases(load_config(COARSE, calibrated=False), "disc", data,
                                 increments=4, comm=MPI.COMM_WORLD, one_side=True)
    (res,) = results
    # run to the rotation limit of the right side's points, max(4, 1.6 x 1.0) deg, short of
    # 2.5 N*m on this disc (the objective extrapolates from there)
    assert res["ok"] and len(res["moment_Nm"]) >= 2
    assert max(res["rotation_deg"]) == pytest.approx(4.0, rel=1e-6)


def test_a_preloaded_case_is_measured_from_the_preloaded_neutral():
    """As in the ROM study and Panjabi's tests: the preload's own rotation is not ROM."""
    from spinefem.io.experiments import RomPoint
    from spinefem.segment import Segment

    # a stiff contact at the tip of the inferior articular process: the 100 N preload turns
    # the level by itself
    config = cal.config_set(load_config(COARSE), {"facets.l5_s1.extension": 5000.0,
                                                  "facets.l5_s1.gap_offset_extension": -0.4})
    comm = MPI.COMM_WORLD
    seg = Segment(config, segment="L5-S1", stage="intact", comm=comm)
    seg.swell()
    seg.compression(100.0, follower=True)
    offset = float(seg.level_rotation_deg("L5-S1")[1])
    assert abs(offset) > 0.2
    # flexion with the preload, then extension without: on one rank the case without runs
    # after the preloaded one on the same model and starts again from the swollen neutral
    points = tuple(RomPoint("L5-S1", d, "intact", 2.0, 1.0, "t") for d in ("flexion",
                                                                          "extension"))
    data = cal.StageData("L5-S1", points, segment="L5-S1", level="L5-S1",
                         rom_preload_N=(100.0, 0.0), rom_tolerance_deg=(0.5, 0.5))
    results = cal.evaluate_cases(config, "L5-S1", data, increments=4, comm=comm)
    assert [r["case"] for r in results] == ["rom:flexion+100N", "rom:extension"]
    for res in results:
        assert res["ok"] and len(res["rotation_deg"]) >= 2
        # the rotation limit max(4, 1.6 x 1.0) deg with marks every 1 deg, prescribed from
        # the neutral and measured from there: the first mark reads 1 deg (not 1 deg plus
        # the preload's rotation), the steps before it a fraction of it
        rotations = res["rotation_deg"]
        marks = [i for i, r in enumerate(rotations) if r == pytest.approx(1.0, abs=1e-3)]
        assert marks, rotations
        assert all(0.0 < r < 1.0 for r in rotations[:marks[0]])


class _LinearModel(cal.Calibration):
    """A calibration whose model of one ROM point is ``gain * x + shift`` (no FE solve)."""

    gain = 10.0
    shift = 0.0
    calls = 0

    def evaluate(self, stage, config, params, values):
        model = self.gain * float(values[0]) + self.shift
        offset = (self.offsets.get(stage) or [0.0])[0]
        target = self.data[stage].rom[0].rotation_deg
        type(self).calls += 1
        return {"objective": (model + offset - target) ** 2, "key": f"{values[0]!r}",
                "residuals": [{"model": model + offset}]}


def _mapping(tmp_path, fine_shift: float, budget: int = 8):
    from spinefem.io.experiments import RomPoint

    class Coarse(_LinearModel):
        calls = 0

    class Fine(_LinearModel):
        calls = 0
        shift = fine_shift

    data = {"ALL": cal.StageData("ALL", (RomPoint("L4-L5", "flexion", "ALL", 10.0, 10.0, "t"),))}
    config = load_config(COARSE, calibrated=False)
    fine = Fine(config, tmp_path / "fine", stages=["ALL"], data=dict(data), budget=budget)
    coarse = Coarse(config, tmp_path / "coarse", stages=["ALL"], data=data, budget=budget,
                    fine=fine, refine=3)
    params = [p for p in coarse.parameters_of("ALL") if p.name == "ligaments.scale_ALL"]
    coarse.fit_stage("ALL", config, params, fine_config=config)
    return fine.results[0], Fine.calls


def test_space_mapping_corrects_the_coarse_model_and_stops_when_it_cannot_improve(tmp_path):
    # fine = coarse - 1 deg: the coarse optimum (x = 1) is 1 deg short on the fine model; the
    # refit of the corrected coarse model moves towards x = 1.1 (the scale's bounds: 0.85-1.15)
    moved, calls = _mapping(tmp_path / "a", fine_shift=-1.0)
    assert moved.objective_best < 0.05 * moved.objective_initial
    assert moved.best[0] > 1.08 and calls >= 2
    # fine = coarse: the coarse optimum is the fine one; no second fine evaluation is made
    same, calls = _mapping(tmp_path / "b", fine_shift=0.0)
    assert calls == 1 and same.evaluations == 1
    assert "1 fine evaluations" in same.stop
