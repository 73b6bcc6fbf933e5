"""A lifting posture's ligament record: fibre means, total force, the most stretched fibre."""

from __future__ import annotations

import numpy as np
import pytest

from spinefem.mechanics.ligaments import Ligament, TabulatedLaw
from spinefem.occupational.lifting import ligament_state

# force (N) of the whole ligament against elongation (mm), stiffening
LAW = TabulatedLaw(elongation=(0.0, 2.0, 4.0, 8.0), force_values=(0.0, 20.0, 80.0, 400.0))


def _capsule():
    """Two fibres 30 mm long, left (y = +10) and right (y = -10), from L5 up to L4."""
    return Ligament("CL", "L4-L5", "L5", "L4", insertion_a=[[-20.0, 10.0, 5.0],
                                                            [-20.0, -10.0, 5.0]],
                    insertion_b=[[-20.0, 10.0, 35.0], [-20.0, -10.0, 35.0]],
                    reference_a=np.zeros(3), reference_b=np.array([0.0, 0.0, 38.0]), law=LAW)


def test_lateral_bending_loads_one_side_more_than_the_mean():
    lig = _capsule()
    # L4 turned by -10 deg about x (anterior) about its centre: the right fibre (y < 0) rises
    q = {"L5": np.zeros(6), "L4": np.array([0.0, 0.0, 0.0, np.deg2rad(-10.0), 0.0, 0.0])}
    st = ligament_state(lig, q)
    elong = lig.lengths(q) - lig.reference_length
    assert elong[1] > 0.5 and elong[0] < elong[1]
    assert st["elongation_max_mm"] == pytest.approx(elong.max())
    assert st["elongation_mm"] == pytest.approx(elong.mean())
    f_max = float(np.interp(elong.max(), LAW.elongation, LAW.force_values))
    assert st["force_max_fibre_N"] == pytest.approx(f_max, rel=1e-9)
    f_left = float(np.interp(max(elong[0], 0.0), LAW.elongation, LAW.force_values))
    assert st["force_N"] == pytest.approx((f_max + f_left) / 2, rel=1e-9)
    assert st["force_max_fibre_N"] > st["force_N"]


def test_a_uniform_stretch_gives_the_mean():
    lig = _capsule()
    q = {"L5": np.zeros(6), "L4": np.array([0.0, 0.0, 3.0, 0.0, 0.0, 0.0])}  # 3 mm up
    st = ligament_state(lig, q)
    assert st["elongation_max_mm"] == pytest.approx(3.0) == pytest.approx(st["elongation_mm"])
    assert st["force_max_fibre_N"] == pytest.approx(st["force_N"]) == pytest.approx(50.0)
