"""The step-wise acceptance on synthetic curves (no FE): each line hit and missed.

The curves are built from the shipped Heuer et al. 2007 points themselves (from each stage's own
neutral position), then scaled or shifted so that a line passes or fails by a known margin.
"""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from spinefem.io.reference import heuer_pressure, heuer_rom
from spinefem.measures.rom import RomCurve
from spinefem.names import STAGES
from spinefem.validation.stepwise import (
    HEUER_DIRECTIONS,
    ROM_MOMENTS_NM,
    evaluate_stepwise,
    stepwise_rows_markdown,
)

MOMENTS = (1.0, 2.5, 5.0, 7.5, 10.0)


def _heuer_curves(scale=lambda stage, direction, moment: 1.0, idp_scale: float = 1.0,
                  stages=STAGES) -> list[RomCurve]:
    """One curve per stage and direction through the medians (times ``scale``), with the
    Heuer 2007b pressure (times ``idp_scale``) where there is one."""
    rot = {(p.stage, p.direction, p.moment_Nm): p.from_own_neutral_deg for p in heuer_rom()}
    idp = {(p.stage, p.direction, p.moment_Nm): p.idp_MPa for p in heuer_pressure()}
    curves = []
    for stage in stages:
        for d in HEUER_DIRECTIONS:
            c = RomCurve("L4-L5", d, stage)
            for m in MOMENTS:
                p = idp.get((stage, d, m))
                c.add(m, rot[(stage, d, m)] * scale(stage, d, m), (0.0, 0.0, 0.0),
                      None if p is None else p * idp_scale)
            curves.append(c)
    return curves


def _monotone(curves: list[RomCurve]) -> list[RomCurve]:
    """The same curves made non-increasing along STAGES at every moment (the medians are not
    everywhere: w/oFL < w/oISL in lateral bending, for one)."""
    for d in HEUER_DIRECTIONS:
        mine = [c for s in STAGES for c in curves if c.stage == s and c.direction == d]
        for before, after in itertools.pairwise(mine):
            after.rotation_deg = [min(a, b) for a, b in zip(after.rotation_deg,
                                                            before.rotation_deg, strict=True)]
    return curves


def test_the_medians_themselves_pass_rom_range_and_idp():
    v = evaluate_stepwise(_heuer_curves())
    assert [ln.name for ln in v.lines] == ["rom", "range", "order", "idp"]
    rom = v.line("rom")
    assert rom.passed_rows == 9 * 4 * len(ROM_MOMENTS_NM) == 144 and rom.fraction == 1.0
    assert rom.passed is True
    assert v.line("range").passed is True and v.line("range").passed_rows == 20
    # flexion at 5, 7.5, 10 N*m for the eight stages with a nucleus
    assert v.line("idp").passed is True and v.line("idp").passed_rows == 24
    # the medians themselves rise where structures are added in places (different n)
    assert v.line("order").passed is False
    assert {(r.stage_before, r.stage, r.direction) for r in v.misses("order")} == \
        {("CL", "LF", "lateral_bending_right"), ("LF", "ISL", "flexion")}


def test_rom_line_tolerance_and_its_90_percent_target():
    # 20 % off everywhere is inside max(0.5 deg, 25 %)
    assert evaluate_stepwise(_heuer_curves(lambda s, d, m: 1.2)).line("rom").passed is True
    # 40 % off: only points below 1.25 deg stay inside (by the 0.5 deg floor)
    v = evaluate_stepwise(_heuer_curves(lambda s, d, m: 1.4))
    rom = v.line("rom")
    assert rom.passed is False and rom.fraction < 0.5
    small = [p for p in heuer_rom() if p.moment_Nm in ROM_MOMENTS_NM
             and 0.4 * abs(p.from_own_neutral_deg) <= 0.5]
    assert rom.passed_rows == len(small)
    assert all(r.model > r.high for r in v.misses("rom"))


@pytest.mark.parametrize(("misses", "passed"), [(14, True), (15, False)])
def test_rom_line_passes_at_90_percent_and_fails_below(misses, passed):
    """130/144 = 90.3 % within passes, 129/144 = 89.6 % fails; the misses are listed."""
    points = [p for p in heuer_rom() if p.moment_Nm in ROM_MOMENTS_NM]
    off = {(p.stage, p.direction, p.moment_Nm) for p in points[:misses]}
    v = evaluate_stepwise(_heuer_curves(lambda s, d, m: 2.0 if (s, d, m) in off else 1.0))
    assert v.line("rom").failed_rows == misses and v.line("rom").passed is passed
    assert {(r.stage, r.direction, r.moment_Nm) for r in v.misses("rom")} == off
    text = stepwise_rows_markdown(v)
    assert f"Misses of line rom ({misses})" in text
    r = v.misses("rom")[0]
    assert r.label in text and r.condition in r.label


def test_range_line_misses_a_point_outside_the_specimens():
    hi = {(p.direction, p.moment_Nm): p.intact_range_deg[1] for p in heuer_rom()
          if p.stage == "intact"}
    median = {(p.direction, p.moment_Nm): p.from_own_neutral_deg for p in heuer_rom()
              if p.stage == "intact"}
    # the intact point whose largest specimen is nearest its median, put just above that one
    k = min(hi, key=lambda key: hi[key] / median[key])
    factor = (hi[k] + 0.02) / median[k]
    v = evaluate_stepwise(_heuer_curves(
        lambda s, d, m: factor if (s, d, m) == ("intact", *k) else 1.0))
    assert v.line("range").passed is False
    assert [(r.direction, r.moment_Nm) for r in v.misses("range")] == [k]
    assert v.line("range").passed_rows == 19
    # within 25 % of the median it is still a hit of the rom line
    assert (factor < 1.25) == (v.line("rom").failed_rows == 0)


def test_order_line_holds_for_monotone_curves_and_names_a_rise():
    curves = _monotone(_heuer_curves())
    v = evaluate_stepwise(curves)
    assert v.line("order").passed is True and v.line("order").failed_rows == 0
    # adding the facet capsules raises axial rotation: one miss, that pair
    cl = next(c for c in curves if (c.stage, c.direction) == ("CL", "axial_rotation_left"))
    cl.rotation_deg = [1.2 * r for r in cl.rotation_deg]
    v = evaluate_stepwise(curves)
    assert v.line("order").passed is False
    [miss] = v.misses("order")
    assert (miss.stage_before, miss.stage, miss.direction) == ("facets", "CL",
                                                               "axial_rotation_left")
    assert miss.model > miss.experiment
    assert "facets -> CL axial_rotation_left" in stepwise_rows_markdown(v)


def test_idp_line_tolerance():
    assert evaluate_stepwise(_heuer_curves(idp_scale=1.25)).line("idp").passed is True
    v = evaluate_stepwise(_heuer_curves(idp_scale=1.5))
    idp = v.line("idp")
    # every flexion median at 5-10 N*m is above 0.1 MPa, so 50 % is outside both tolerances
    assert idp.passed is False and idp.failed_rows == 24
    assert all(r.direction == "flexion" and r.moment_Nm >= 5.0 for r in v.misses("idp"))


def test_idp_line_takes_the_absolute_tolerance_for_small_pressures():
    # 0.045 MPa above every median: inside 0.05 MPa even where 30 % is less than that
    curves = _heuer_curves()
    for c in curves:
        c.idp_MPa = [p + 0.045 for p in c.idp_MPa]
    assert evaluate_stepwise(curves).line("idp").passed is True
    for c in curves:
        c.idp_MPa = [p + 0.05 for p in c.idp_MPa]  # 0.095 above: outside 30 % of < 0.32 MPa
    assert evaluate_stepwise(curves).line("idp").passed is False


def test_missing_stages_are_not_run_and_count_against_the_rom_fraction():
    v = evaluate_stepwise(_heuer_curves(stages=("disc", "intact")))
    rom = v.line("rom")
    assert rom.passed_rows == 32 and rom.missing_rows == 112 and rom.passed is False
    assert "112 not run (100 % of those run)" in rom.text
    assert v.line("range").passed is True
    assert v.line("order").passed_rows == 4  # disc -> intact, four directions
    assert v.line("idp").missing_rows == 18 and v.line("idp").passed is None
    empty = evaluate_stepwise([])
    assert all(ln.passed is None for ln in empty.lines) and empty.passed is None


def test_a_curve_short_of_the_moment_is_not_run():
    curves = _heuer_curves()
    for c in curves:
        keep = [i for i, m in enumerate(c.moment_Nm) if m <= 5.0]
        c.moment_Nm = [c.moment_Nm[i] for i in keep]
        c.rotation_deg = [c.rotation_deg[i] for i in keep]
        c.idp_MPa = [c.idp_MPa[i] for i in keep]
    v = evaluate_stepwise(curves)
    assert v.line("rom").missing_rows == 72 and v.line("rom").passed is False
    assert v.line("order").passed is None  # no ROM at 10 N*m anywhere


def test_json_is_strict_and_complete():
    v = evaluate_stepwise(_heuer_curves(stages=("annulus_only", "disc")))
    data = json.loads(json.dumps(v.to_json(), allow_nan=False))
    assert set(data["lines"]) == {"rom", "range", "order", "idp"}
    assert len(data["rows"]) == len(v.rows)
    assert any("Heuer" in s for s in data["sources"])
    # annulus_only has no nucleus: no pressure compared, the rows of w/oNUC ROM are there
    assert not any(r["line"] == "idp" and r["stage"] == "annulus_only" for r in data["rows"])
    assert any(r["line"] == "rom" and r["stage"] == "annulus_only" and r["passed"]
               for r in data["rows"])


@pytest.mark.serial
def test_figures_of_synthetic_curves(tmp_path):
    from spinefem.io.reference import HEUER_IDP, HEUER_ROM, source_of
    from spinefem.plots.stepwise import plot_stepwise, plot_stepwise_idp, plot_stepwise_rom
    from spinefem.study.stepwise import heuer_points

    curves = _heuer_curves(lambda s, d, m: 1.1)
    points = [p for s in STAGES for p in heuer_points(s)]
    plot_stepwise(curves, points, "flexion", tmp_path / "f.png")
    plot_stepwise_rom(curves, heuer_rom(), HEUER_DIRECTIONS, 10.0, tmp_path / "rom.png",
                      source_of(HEUER_ROM))
    plot_stepwise_idp(curves, heuer_pressure(), tmp_path / "idp.png", source_of(HEUER_IDP))
    for name in ("f.png", "rom.png", "idp.png"):
        assert (tmp_path / name).stat().st_size > 10000, name
    assert np.isfinite(curves[0].idp_at(5.0)) or curves[0].stage == "annulus_only"
