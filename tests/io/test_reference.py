"""The shipped step-wise, ligament and L5-S1 data: read, checked against spinefem's stages."""

from __future__ import annotations

import importlib.resources

import pytest

from spinefem.io import reference
from spinefem.names import STAGE_CONDITIONS, STAGES


def test_heuer_rom_has_every_stage_direction_and_moment():
    points = reference.heuer_rom()
    keys = {(p.stage, p.direction, p.moment_Nm) for p in points}
    directions = ("flexion", "extension", "lateral_bending_right", "axial_rotation_left")
    assert keys == {(s, d, m) for s in STAGES for d in directions
                    for m in (1.0, 2.5, 5.0, 7.5, 10.0)}
    assert all(STAGE_CONDITIONS[p.stage] == p.condition for p in points)
    intact = [p for p in points if p.stage == "intact"]
    assert all(p.intact_range_deg[0] < p.rotation_deg < p.intact_range_deg[1] for p in intact)


@pytest.mark.parametrize("direction,sign", [("flexion", -1.0), ("extension", 1.0),
                                            ("lateral_bending_right", 0.0)])
def test_own_neutral_rotation_removes_the_lordosis_change(direction, sign):
    p = next(p for p in reference.heuer_rom()
             if p.stage == "annulus_only" and p.direction == direction and p.moment_Nm == 10.0)
    assert p.lordosis_change_deg != 0.0
    assert p.from_own_neutral_deg == pytest.approx(p.rotation_deg + sign * p.lordosis_change_deg)
    assert p.rom_point().rotation_deg == p.from_own_neutral_deg


def test_heuer_pressure_is_flexion_and_extension_with_a_nucleus():
    points = reference.heuer_pressure()
    assert {p.direction for p in points} == {"flexion", "extension"}
    assert {p.stage for p in points} == set(STAGES) - {"annulus_only"}


def test_pintar_corridors_end_at_failure():
    corridors = reference.pintar_corridors()
    assert set(corridors) == {"ALL", "PLL", "LF", "CL", "ISL", "SSL"}
    for c in corridors.values():
        assert len(c.force_N) == 4
        assert max(c.elongation_mm) < c.failure_elongation_mm
        lo, hi = c.band(2.0)
        assert all(a <= f <= b for a, f, b in zip(lo, c.force_N, hi, strict=True))
    assert corridors["ALL"].failure_force_N == pytest.approx(409.4)


def test_l5s1_data_has_panjabi_in_six_directions():
    panjabi = [p for p in reference.l5s1_rom() if p.study == "Panjabi1994"]
    assert len({p.direction for p in panjabi}) == 6
    assert all(p.preload_N == 100.0 and p.moment_Nm == 10.0 for p in panjabi)
    assert reference.l5s1_rom()[0].rom_point().level == "L5-S1"


@pytest.mark.parametrize("name", [reference.HEUER_ROM, reference.HEUER_IDP,
                                  reference.PINTAR_CURVES, reference.L5S1_ROM])
def test_shipped_files_name_their_sources(name):
    text = importlib.resources.files("spinefem").joinpath("data", name).read_text()
    assert "Source" in text.split("\n", 5)[1] + text.split("\n", 5)[2]


def test_reference_rom_of_a_study_matches_its_stage_and_preload():
    intact = reference.reference_rom("intact")
    assert {p.level for p in intact} == {"L4-L5", "L5-S1"}
    assert all(p.source.startswith(("Heuer", "Guan")) for p in intact)
    loaded = reference.reference_rom("intact", preload_N=100.0)
    assert {p.source.split()[0] for p in loaded if p.level == "L5-S1"} == {"Panjabi"}
    assert {p.level for p in reference.reference_rom("disc")} == {"L4-L5"}


def test_reference_band_is_the_specimens_spread_of_the_right_study():
    lo, hi, what = reference.reference_band("intact", "L4-L5", "flexion", 10.0)
    heuer = next(p for p in reference.heuer_rom() if p.stage == "intact"
                 and p.direction == "flexion" and p.moment_Nm == 10.0)
    assert (lo, hi) == heuer.intact_range_deg and lo < heuer.rotation_deg < hi
    assert what == "min-max"
    panjabi = next(p for p in reference.l5s1_rom() if p.study == "Panjabi1994"
                   and p.direction == "extension")
    lo, hi, what = reference.reference_band("intact", "L5-S1", "extension", 10.0, 100.0)
    assert (lo, hi) == pytest.approx((panjabi.rotation_deg - panjabi.sd_deg,
                                      panjabi.rotation_deg + panjabi.sd_deg))
    assert what == "mean +- 1 SD"
    # no spread: a defect stage (medians only), Panjabi's moment without his preload, Heuer
    # with a preload, a moment not tabulated
    assert reference.reference_band("disc", "L4-L5", "flexion", 10.0) is None
    assert reference.reference_band("intact", "L5-S1", "extension", 10.0) is None
    assert reference.reference_band("intact", "L4-L5", "flexion", 10.0, 100.0) is None
    assert reference.reference_band("intact", "L4-L5", "flexion", 6.0) is None
    assert reference.reference_band("intact", "L5-S1", "flexion", 4.0)[2] == "mean +- 1 SD"
