"""The static link-segment model against hand calculations and its expected trends."""

from __future__ import annotations

import math

import numpy as np
import pytest

from spinefem.names import LEVELS
from spinefem.occupational.loadmodel import (
    G,
    LoadModelParameters,
    SpineAlignment,
    loads_for_posture,
    loads_for_task,
    rotation,
)
from spinefem.occupational.task import Load, Posture, Task, Worker, parse_task

# Flat discs (no sacral slope, no wedges): the disc axes stay vertical in an upright posture.
FLAT = LoadModelParameters(alignment=SpineAlignment(sacral_slope_deg=0.0, wedge_L5S1_deg=0.0,
                                                    wedge_L4L5_deg=0.0))
WORKER = Worker(body_mass_kg=70.0, stature_mm=1800.0)

# Masses above the levels for WORKER (Winter 2009 Table 4.1 fractions of 70 kg):
#   head-neck 0.081*70 = 5.67, thorax-abdomen 0.355*70 = 24.85, two arms 2*0.050*70 = 7.0,
#   L5 slice 0.139/4*70 = 2.4325 (below L4-L5 only).
BODY_ABOVE_L45 = 5.67 + 24.85 + 7.0
BODY_ABOVE_L5S1 = BODY_ABOVE_L45 + 2.4325


def test_hand_calculation_upright_sagittal():
    # Upright (trunk vertical), 20 kg held in both hands 400 mm in front of L5-S1, flat discs.
    # Every trunk segment lies on the vertical line through L5-S1 (x = 0); the hands are at
    # x = 400 mm and each arm's centre at 0.530 * 400 = 212 mm (shoulders at x = 0).
    #   flexion moment M = g (20 * 400 + 7.0 * 212) = 9.80665 * 9484 = 93 006.3 N*mm (93.0 N*m),
    #   the same at L4-L5 (38 mm straight above L5-S1, same horizontal arms);
    #   extensor force F = M / 50 mm = 1860.13 N;
    #   L5-S1: weight above 9.80665 * (37.52 + 2.4325 + 20) = 587.93 N; C = 587.93 + F = 2448.06 N
    #   L4-L5: C = 9.80665 * (37.52 + 20) = 564.08 N + F = 2424.21 N; shear 0 at both.
    task_load = Load(mass_kg=20.0, hold="both_hands_front")
    posture = Posture(kind="upright", trunk_flexion_deg=0.0, load_distance_mm=400.0)
    res = loads_for_posture(WORKER, task_load, posture, FLAT)
    m = 9.80665 * (20.0 * 400.0 + 7.0 * 212.0)
    assert m == pytest.approx(93006.27, rel=1e-6)
    for level, above in (("L5-S1", BODY_ABOVE_L5S1 + 20.0), ("L4-L5", BODY_ABOVE_L45 + 20.0)):
        lv = res[level]
        assert lv.moment_Nmm == pytest.approx([0.0, m, 0.0], abs=1e-6)
        assert lv.muscle_force_N["extensor"] == pytest.approx(m / 50.0, rel=1e-12)
        assert lv.compression_N == pytest.approx(9.80665 * above + m / 50.0, rel=1e-12)
        assert lv.shear_N == pytest.approx(0.0, abs=1e-9)
        assert lv.mass_above_kg == pytest.approx(above, rel=1e-12)
    assert res["L5-S1"].compression_N == pytest.approx(2448.06, abs=0.01)
    assert res["L4-L5"].compression_N == pytest.approx(2424.21, abs=0.01)
    d = res.to_dict()["levels"]["L5-S1"]
    assert d["moment_Nm"] == pytest.approx(93.006, abs=1e-3)
    assert d["margins_N"]["action_limit"] == pytest.approx(3400.0 - 2448.06, abs=0.01)


def test_hand_calculation_tilted_l5s1_disc():
    # Same posture and load, default alignment: the L5-S1 mid-plane tilts forward by
    # beta = SS - w/2 = 40 - 15.65/2 = 32.175 deg. The weight above, W = 587.93 N (body and
    # load), splits into W cos(beta) = 497.64 N along the disc axis and W sin(beta) = 313.08 N of
    # anterior shear; the flexion moment (about y, which a tilt about y leaves unchanged) still
    # needs 1860.13 N of extensor force: C = 2357.77 N.
    task_load = Load(mass_kg=20.0, hold="both_hands_front")
    posture = Posture(trunk_flexion_deg=0.0, load_distance_mm=400.0)
    lv = loads_for_posture(WORKER, task_load, posture)["L5-S1"]
    w = G * (BODY_ABOVE_L5S1 + 20.0)
    beta = math.radians(40.0 - 15.65 / 2.0)
    assert lv.disc_tilt_deg == pytest.approx(32.175)
    assert lv.shear_N == pytest.approx(w * math.sin(beta), rel=1e-12)
    assert lv.compression_N == pytest.approx(w * math.cos(beta) + 93006.27 / 50.0, rel=1e-6)
    assert lv.compression_N == pytest.approx(2357.77, abs=0.01)
    assert lv.shear_N == pytest.approx(313.08, abs=0.01)


def test_hand_calculation_frontal_one_hand():
    # Upright, 20 kg in the right hand at the side, flat discs. The hand hangs under the right
    # shoulder, y = -0.259 * 1800 / 2 = -233.1 mm; both arms hang under their shoulders and
    # cancel. Right lateral bending moment M_x = -y W = 233.1 * 20 * 9.80665 = 45 718.6 N*mm;
    # lateral muscle force 45 718.6 / 33 (erector lateral lever) = 1385.41 N; no flexion moment.
    #   L5-S1: C = 9.80665 * (39.9525 + 20) + 1385.41 = 587.93 + 1385.41 = 1973.34 N.
    task_load = Load(mass_kg=20.0, hold="one_hand_side", side="right")
    lv = loads_for_posture(WORKER, task_load, Posture(), FLAT)["L5-S1"]
    mx = 233.1 * 20.0 * 9.80665
    assert lv.moment_Nmm == pytest.approx([mx, 0.0, 0.0], abs=1e-6)
    assert lv.muscle_force_N["lateral"] == pytest.approx(mx / 33.0)
    assert lv.compression_N == pytest.approx(1973.34, abs=0.01)
    left = loads_for_posture(WORKER, Load(mass_kg=20.0, hold="one_hand_side", side="left"),
                             Posture(), FLAT)["L5-S1"]
    assert left.moment_Nmm[0] == pytest.approx(-mx)  # left load: left lateral bending
    assert left.compression_N == pytest.approx(lv.compression_N)


def test_rotation_conventions():
    # Flexion tips the trunk line forward (+x), right lean to -y, left twist turns +x to +y.
    assert rotation(90.0) @ [0, 0, 1] == pytest.approx([1, 0, 0], abs=1e-12)
    assert rotation(0.0, 90.0) @ [0, 0, 1] == pytest.approx([0, -1, 0], abs=1e-12)
    assert rotation(0.0, 0.0, 90.0) @ [1, 0, 0] == pytest.approx([0, 1, 0], abs=1e-12)


@pytest.mark.parametrize("hold", ["both_hands_front", "shoulder", "back", "one_hand_side"])
def test_force_balance(hold):
    # The disc force (compression less muscle, shears) is the weight above, whatever the posture.
    posture = Posture(kind="stoop", trunk_flexion_deg=35.0, lateral_lean_deg=8.0, twist_deg=-15.0)
    res = loads_for_posture(Worker(), Load(mass_kg=30.0, hold=hold), posture)
    for level in LEVELS:
        lv = res[level]
        axial = lv.compression_N - sum(lv.muscle_force_N.values())
        total = math.sqrt(axial**2 + lv.shear_N**2 + lv.shear_lateral_N**2)
        assert total == pytest.approx(G * lv.mass_above_kg, rel=1e-12)
        assert lv.compression_N > 0


def test_heavier_loads_raise_compression():
    posture = Posture(kind="stoop", trunk_flexion_deg=45.0)
    for hold in ("both_hands_front", "shoulder", "one_hand_side"):
        c = [[loads_for_posture(Worker(), Load(mass_kg=m, hold=hold), posture)[lv].compression_N
              for m in (0.0, 10.0, 25.0, 50.0)] for lv in LEVELS]
        assert np.all(np.diff(c, axis=1) > 0), (hold, c)


def test_more_flexion_raises_compression():
    task_load = Load(mass_kg=20.0)
    for level in LEVELS:
        c = [loads_for_posture(Worker(), task_load, Posture(kind="stoop", trunk_flexion_deg=t))
             [level].compression_N for t in (0.0, 15.0, 30.0, 45.0, 60.0, 75.0, 90.0)]
        assert np.all(np.diff(c) > 0), (level, c)


def test_the_load_stays_in_front_through_a_deep_stoop_and_a_lean():
    """The facing direction is the worker's heading: past 90 deg of trunk flexion the load
    stays in front (no jump in the loads), and a small lean does not turn the distance at which
    the load is held in front into a sideways one."""
    load = Load(mass_kg=20.0)
    out = [loads_for_posture(WORKER, load, Posture(kind="stoop", trunk_flexion_deg=t))
           for t in (86.0, 88.0, 90.0, 92.0, 94.0)]
    c = [r["L5-S1"].compression_N for r in out]
    assert max(c) / min(c) < 1.05, c
    assert max(r.load_distance_mm for r in out) < 1.05 * min(r.load_distance_mm for r in out)
    straight = loads_for_posture(WORKER, load, Posture(kind="stoop", trunk_flexion_deg=85.0))
    for lean in (-5.0, 5.0):
        leaning = loads_for_posture(WORKER, load, Posture(kind="stoop", trunk_flexion_deg=85.0,
                                                          lateral_lean_deg=lean))
        assert leaning.load_distance_mm == pytest.approx(straight.load_distance_mm, rel=1e-9)


def test_squat_close_loads_l5s1_less_than_stoop_far():
    stoop, squat = (loads_for_task(Task.canonical(n))[0] for n in ("stoop_50kg", "squat_50kg"))
    assert squat.load_distance_mm < stoop.load_distance_mm
    for level in LEVELS:
        assert squat[level].compression_N < stoop[level].compression_N
        assert abs(squat[level].moment_Nmm[1]) < abs(stoop[level].moment_Nmm[1])
    # and the same for an explicit pair of postures with the same load
    task_load = Load(mass_kg=25.0)
    far = loads_for_posture(Worker(), task_load, Posture(kind="stoop", trunk_flexion_deg=70.0,
                                                         load_distance_mm=500.0))
    close = loads_for_posture(Worker(), task_load, Posture(kind="squat", trunk_flexion_deg=30.0,
                                                           load_distance_mm=250.0))
    assert close["L5-S1"].compression_N < far["L5-S1"].compression_N


def test_canonical_tasks_and_limits():
    out = {n: loads_for_task(getattr(Task, n)())[0]["L5-S1"]
           for n in ("stoop_50kg", "squat_50kg", "carry_back_50kg", "carry_shoulder_50kg")}
    assert out["stoop_50kg"].niosh_zone == "above_maximum_permissible"
    assert out["squat_50kg"].niosh_zone == "above_action_limit"
    assert out["carry_back_50kg"].niosh_zone == "below_action_limit"
    assert out["carry_shoulder_50kg"].moment_Nmm[0] > 0  # right-shoulder load bends right
    # the key number by hand (default parameters): stoop lift, 73 kg, 1760 mm, trunk at 85 deg.
    # Trunk line u = (sin 85, 0, cos 85) = (0.996195, 0, 0.087156); L_sp = 0.24 * 1760 = 422.4,
    # shoulders at s = 38 + 422.4 = 460.4 mm, x = 458.65 mm = the load's and both arms' x
    # (hands hang under the shoulders); head at s = 460.4 + 0.118 * 1760 = 668.08 (x = 665.54),
    # thorax-abdomen at s = 38 + 0.37 * 422.4 = 194.29 (x = 193.55), L5 slice at s = 19
    # (x = 18.93). Masses 5.913, 25.915, 7.3 (arms), 50, 2.537 kg: sum m x = 3935.3 + 5015.8
    # + 3348.1 + 22932.4 + 48.0 = 35279.7 kg mm, M = g * 35279.7 = 345 976 N mm, extensor
    # 345 976 / 50 = 6919.5 N. Weight above W = g * 91.665 = 898.92 N; disc tilt 32.175
    # + (1 - 0.9 * 0.375) * 85 = 88.4875 deg, W cos(88.4875 deg) = 23.73 N: C = 6943.2 N.
    assert out["stoop_50kg"].compression_N == pytest.approx(6943.2, abs=0.5)


def test_sequence_gives_one_result_per_posture():
    task = parse_task({"load": {"mass_kg": 15.0},
                       "posture": [{"kind": "stoop", "trunk_flexion_deg": t}
                                   for t in (80.0, 50.0, 20.0, 0.0)]})
    res = loads_for_task(task)
    assert [r.index for r in res] == [0, 1, 2, 3]
    assert [r.posture.trunk_flexion_deg for r in res] == [80.0, 50.0, 20.0, 0.0]
    c = [r["L5-S1"].compression_N for r in res]
    assert c == sorted(c, reverse=True)
    d = res[1].to_dict()
    assert set(d["levels"]) == set(LEVELS)
    for key in ("compression_N", "shear_N", "moment_Nm", "moment_components_Nm", "limits_N",
                "margins_N"):
        assert key in d["levels"]["L4-L5"]


def test_disc_frame_and_mirror_symmetry():
    # Twisting or leaning to the left mirrors twisting or leaning to the right for a symmetric
    # hold: equal compression and AP shear, opposite lateral and axial components.
    left = loads_for_posture(Worker(), Load(mass_kg=20.0), Posture(kind="stoop",
                             trunk_flexion_deg=40.0, lateral_lean_deg=10.0, twist_deg=20.0))
    right = loads_for_posture(Worker(), Load(mass_kg=20.0), Posture(kind="stoop",
                              trunk_flexion_deg=40.0, lateral_lean_deg=-10.0, twist_deg=-20.0))
    for level in LEVELS:
        a, b = left[level], right[level]
        assert a.compression_N == pytest.approx(b.compression_N, rel=1e-12)
        assert a.shear_N == pytest.approx(b.shear_N, rel=1e-12)
        assert a.shear_lateral_N == pytest.approx(-b.shear_lateral_N, abs=1e-9)
        assert a.moment_Nmm * [-1, 1, -1] == pytest.approx(b.moment_Nmm, abs=1e-6)
        assert abs(a.moment_Nmm[0]) > 1e3 and abs(a.moment_Nmm[2]) > 1e2  # asymmetry is seen
        assert a.frame.T @ a.frame == pytest.approx(np.eye(3), abs=1e-12)
        assert a.residual_moment_Nmm == pytest.approx([0, 0, a.moment_Nmm[2]])
    # pure flexion: the disc axis is tilted forward by the reported angle
    lv = loads_for_posture(Worker(), Load(), Posture(trunk_flexion_deg=30.0))["L4-L5"]
    tilt = math.radians(lv.disc_tilt_deg)
    assert lv.frame[:, 2] == pytest.approx([math.sin(tilt), 0.0, math.cos(tilt)], abs=1e-12)
    # L4-L5 turns with 1 - 0.7 s of the trunk flexion (s = 0.375, Esola et al. 1996), from
    # 40 - 15.65 - 6.03 = 18.32 deg: 18.32 + (1 - 0.2625) * 30 = 18.32 + 22.125 = 40.445 deg
    assert lv.disc_tilt_deg == pytest.approx(40.0 - 15.65 - 6.03 + 0.7375 * 30.0)
    assert lv.disc_tilt_deg == pytest.approx(40.445)


def test_canonical_whole_lift_sequence():
    res = loads_for_task(Task.canonical("stoop_lift_sequence_50kg"))
    assert len(res) == 4
    c = [r["L5-S1"].compression_N for r in res]
    assert c == sorted(c, reverse=True)
    assert res[0]["L5-S1"].compression_N == pytest.approx(
        loads_for_task(Task.stoop_50kg())[0]["L5-S1"].compression_N)
    assert res[-1].load_distance_mm == pytest.approx(250.0)
