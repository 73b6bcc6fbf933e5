"""The ligaments' physiological checks: Pintar's corridors and failure forces."""

from __future__ import annotations

import numpy as np
import pytest

from spinefem.config import load_config
from spinefem.io.reference import pintar_corridors
from spinefem.measures.ligaments import ligament_curves
from spinefem.validation.ligaments import corridor_rows, failure_force_N, failure_rows


def _curve(name: str, factor: float) -> dict:
    c = pintar_corridors()[name]
    d = np.array([0.0, *c.elongation_mm, c.failure_elongation_mm])
    f = factor * np.array([0.0, *c.force_N, c.failure_force_N])
    return {"level": "L4-L5", "ligament": name, "elongation_mm": d, "force_N": f}


def _pintar_config():
    from spinefem.calibration import config_set

    return config_set(load_config(None, calibrated=False),
                      {"ligaments.dataset": "pintar1992_curves"})


def test_the_measured_curves_lie_in_their_corridors():
    curves = ligament_curves(_pintar_config(), max_elongation_mm=25.0)
    rows = corridor_rows(curves)
    assert {r.ligament for r in rows} == {"ALL", "PLL", "LF", "CL", "ISL", "SSL"}
    assert len(rows) == 2 * 6 * 4  # two levels, six ligaments, four points
    assert all(r.inside for r in rows)


def test_a_curve_outside_its_corridor_is_flagged():
    rows = corridor_rows([_curve("PLL", 1.0), _curve("ALL", 1.3)])
    assert all(r.inside for r in rows if r.ligament == "PLL")
    outside = [r for r in rows if not r.inside]
    assert outside and {r.ligament for r in outside} == {"ALL"}
    assert outside[-1].to_json()["inside"] is False
    with pytest.raises(ValueError, match="ends at"):
        short = _curve("ALL", 1.0)
        corridor_rows([{**short, "elongation_mm": short["elongation_mm"][:3],
                        "force_N": short["force_N"][:3]}])


def test_failure_forces_and_peaks():
    assert failure_force_N("ALL", "L5-S1") == pytest.approx(409.4)
    assert failure_force_N("ITL", "L4-L5") == pytest.approx(50.0 * 0.16 * 27.62)
    points = [{"level": "L4-L5", "ligament": "ALL", "stage": "intact", "direction": d,
               "moment_Nm": m, "force_N": f}
              for d, m, f in (("extension", 5.0, 200.0), ("extension", 10.0, 417.0),
                              ("flexion", 10.0, 0.0))]
    (row,) = failure_rows(points)
    assert row.peak_N == 417.0 and not row.below
    assert row.case == "intact extension at 10 N*m"
    (ok,) = failure_rows(points[:1])
    assert ok.below and ok.to_json()["below"] is True


def test_curves_scaled_onto_the_corridor_bounds_are_inside():
    """The calibration's bounds put a curve on the corridor's edge: evaluated exactly there."""
    from spinefem.calibration import config_set
    from spinefem.measures.ligaments import _corridor_points
    from spinefem.mechanics.ligaments.laws import corridor_scale_bounds

    base = _pintar_config()
    for end in (0, 1):
        cfg = config_set(base, {f"ligaments.scale_{n}": corridor_scale_bounds(n)[end]
                                for n in ("ALL", "PLL", "LF", "CL", "ISL", "SSL")})
        rows = corridor_rows(ligament_curves(cfg, elongation_mm=_corridor_points()))
        assert rows and all(r.inside for r in rows)


def test_pre_tensioned_curves_measured_from_their_slack_length_are_inside():
    """The ALL, PLL and LF pre-tensions at their bound, factors at either end: in the corridor."""
    from spinefem.calibration import config_set, stage_parameters
    from spinefem.measures.ligaments import _corridor_points

    base = _pintar_config()
    for end in (0, 1):
        values = {}
        for stage in ("ALL", "PLL", "LF"):
            scale, slack = stage_parameters(stage)
            values[scale.name] = (scale.lo, scale.hi)[end]
            values[slack.name] = slack.lo
        cfg = config_set(base, values)
        curves = ligament_curves(cfg, elongation_mm=_corridor_points())
        for c in curves:
            if c["ligament"] in ("ALL", "PLL", "LF"):  # the slack length is before L
                assert np.all(np.asarray(c["slack_length_mm"])
                              < np.asarray(c["reference_length_mm"]))
        rows = corridor_rows(curves)
        assert rows and all(r.inside for r in rows)


def test_the_shipped_calibration_keeps_every_curve_in_its_corridor():
    """The defaults: the measured curves, each from its slack length inside its corridor."""
    from spinefem.measures.ligaments import _corridor_points

    cfg = load_config()
    assert cfg.ligaments.dataset == "pintar1992_curves"
    rows = corridor_rows(ligament_curves(cfg, elongation_mm=_corridor_points()))
    assert rows and all(r.inside for r in rows)
