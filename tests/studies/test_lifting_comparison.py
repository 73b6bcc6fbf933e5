"""The lifting comparison's tables: judged 95 % quantiles beside the maxima, verdicts, ligaments."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from spinefem.occupational.lifting import TissueLimits
from spinefem.validation.ligaments import failure_force_N

SCRIPT = Path(__file__).resolve().parents[2] / "studies" / "lifting_comparison.py"
SECTORS = ["anterior", "antero-lateral", "lateral", "postero-lateral", "posterior"]


@pytest.fixture(scope="module")
def lc():
    spec = importlib.util.spec_from_file_location("lifting_comparison", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _sectors(p95, peak, stress_p95, stress_peak):
    """Five sectors; the posterior one carries the given values, the others less."""
    out = {}
    for k, sec in enumerate(SECTORS):
        f = 1.0 if sec == "posterior" else 0.5 + 0.1 * k
        out[sec] = {"fibre_stretch_p95": 1 + f * (p95 - 1), "fibre_stretch": 1 + f * (peak - 1),
                    "fibre_stress_MPa_p95": f * stress_p95, "fibre_stress_MPa": f * stress_peak}
    return out


def _summary(l4l5, l5s1, ligaments):
    loads = {"compression_N": 800.0, "shear_N": 400.0, "shear_lateral_N": 0.0, "moment_Nm": 3.0,
             "residual_moment_Nm": {"axial_rotation": 0.0}, "niosh_zone": "below_action_limit"}
    posture = {"loads": {"L4-L5": loads, "L5-S1": loads}, "idp_MPa": {"L4-L5": 0.7,
                                                                      "L5-S1": 0.75},
               "sectors": {"L4-L5": _sectors(*l4l5), "L5-S1": _sectors(*l5s1)},
               "converged": True, "load_factor": 1.0, "seconds": 100.0,
               "ligaments_N": {k: v["force_N"] for k, v in ligaments.items()},
               "ligaments": ligaments,
               "applied": {"axial_moment_uncapped_Nm": {"L4-L5": 0.0, "L5-S1": 0.0},
                           "axial_moment_Nm": {"L4-L5": 0.0, "L5-S1": 0.0}},
               "level_rotation_deg": {"L4-L5": [0, 1, 0], "L5-S1": [0, 2, 0]}}
    return {"fe": True, "sectors": posture["sectors"], "postures": [posture],
            "options": {"axial_moment_cap_Nm": 10.0}}


def test_rows_judge_the_quantile_and_show_the_maximum(lc):
    limits = TissueLimits()
    # L4-L5: p95 9.6 % (max 14 %) within; L5-S1: p95 10.1 % (max 13 %) at the strain limit
    s = _summary((1.096, 1.14, 1.2, 2.5), (1.101, 1.13, 3.2, 4.0), {})
    table = lc.table_rows({"carry_back_50kg": s}, limits)
    rows = {r[1]: dict(zip(lc.HEADER, r, strict=True)) for r in table}
    a, b = rows["L4-L5"], rows["L5-S1"]
    assert a["fibre_strain_p95_pct"] == pytest.approx(9.6)
    assert a["fibre_strain_max_pct"] == pytest.approx(14.0)
    assert a["fibre_strain_p95_sector"] == a["fibre_strain_max_sector"] == "posterior"
    assert a["strain_margin_pct"] == pytest.approx(0.4)
    assert a["verdict"] == "within the limits"
    assert b["strain_margin_pct"] == pytest.approx(-0.1)
    assert b["stress_margin_MPa"] == pytest.approx(-0.2)
    assert b["verdict"] == "fibre strain and fibre stress at or above the limit"
    md = lc.markdown({"carry_back_50kg": s}, table, limits)
    assert "| carry on the back | L5-S1 | 800 | 400 | 3.0 | below action limit | 0.75 | " \
           "10.1 % (posterior) | 13.0 % (posterior) |" in md


def test_ligament_fraction_uses_the_most_stretched_fibre(lc):
    ligs = {"L4-L5 CL": {"force_N": 100.0, "force_max_fibre_N": 150.0, "elongation_mm": 1.0,
                         "elongation_max_mm": 2.0},
            "L5-S1 CL": {"force_N": 90.0, "force_max_fibre_N": 90.0, "elongation_mm": 1.0,
                         "elongation_max_mm": 1.0}}
    old = _summary((1.05, 1.1, 1.0, 1.5), (1.05, 1.1, 1.0, 1.5), ligs)
    del old["postures"][0]["ligaments"]  # a summary that recorded the forces only
    new = _summary((1.05, 1.1, 1.0, 1.5), (1.05, 1.1, 1.0, 1.5), ligs)
    rows = lc.ligament_rows({"stoop_50kg": old, "carry_shoulder_50kg": new})
    by = {(r[0], r[1]): r for r in rows}
    assert by[("stoop_50kg", "L4-L5")][8] == pytest.approx(100.0 / failure_force_N("CL", "L4-L5"))
    assert by[("stoop_50kg", "L4-L5")][5] == ""
    top = lc.largest_fractions(rows)["CL"]
    assert top[0] == "carry_shoulder_50kg" and top[4] == 150.0
    assert top[8] == pytest.approx(150.0 / failure_force_N("CL", "L4-L5"))
