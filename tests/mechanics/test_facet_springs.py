"""Facet contact springs: gap switch, direction, closed form, exact tangent, rotating normal."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest
from discrete_helpers import block, compose_q, fd_gradient_and_tangent, random_body_q, split, stack

from spinefem import config
from spinefem.errors import InputError
from spinefem.mechanics import kinematics as kin
from spinefem.mechanics.bodies import PointElement, RigidBody
from spinefem.mechanics.facets import FacetJoint, FacetLaw, FacetSpring

ORDER = ["L5", "L4"]
XB_L5 = np.array([0.0, 0.0, 0.0])
XB_L4 = np.array([1.0, -0.5, 38.0])
LABELS = ["left_superior", "left_inferior", "right_superior", "right_inferior", "lateral"]


def facet_normals() -> np.ndarray:
    """Posterior facets about 52 deg from the mid-sagittal plane, tilted, plus a lateral one."""
    a = np.deg2rad(52.0)
    left = np.array([-np.sin(a), np.cos(a), 0.3])
    right = np.array([-np.sin(a), -np.cos(a), 0.3])
    down = np.array([0.0, 0.0, -0.5])
    return np.array([left, left + down, right, right + down, [0.0, 1.0, 0.1]])


def make_joint(gap=0.2, seed=0, **law) -> FacetJoint:
    rng = np.random.default_rng(seed)
    points = np.array([[-35.0, 14.0, 22.0], [-36.0, 15.0, 18.0], [-35.0, -14.0, 22.0],
                       [-36.0, -15.0, 18.0], [-38.0, 12.0, 20.0]]) + rng.uniform(-1, 1, (5, 3))
    return FacetJoint.from_landmarks("L4-L5", "L5", "L4", points, facet_normals(), LABELS,
                                     XB_L5, XB_L4, law=FacetLaw(gap=gap, **law))


def single_spring(gap=0.5, **law) -> FacetSpring:
    return FacetSpring("s", "L4-L5", "L5", "L4", point_caudal=[-35.0, 14.0, 22.0],
                       normal=[0.0, 0.0, 2.0], reference_caudal=XB_L5, reference_cranial=XB_L4,
                       law=FacetLaw(gap=gap, **law))


def test_law_closed_form_and_c1_transition():
    law = FacetLaw(stiffness=300.0, transition=0.4, gap=0.5)
    d = np.array([-1.0, 0.0, 0.1, 0.4, 1.0])
    f, df = law.force(d)
    np.testing.assert_allclose(f, [0.0, 0.0, 300 * 0.01 / 0.8, 300 * 0.2, 300 * 0.8])
    np.testing.assert_allclose(df, [0.0, 0.0, 300 * 0.1 / 0.4, 300.0, 300.0])
    eps = 1e-9
    for dk in (0.0, 0.4):
        fa, dfa = law.force(np.array([dk - eps, dk + eps]))
        assert abs(fa[1] - fa[0]) < 1e-6 and abs(dfa[1] - dfa[0]) < 1e-4
    h = 1e-6
    dd = np.linspace(-0.3, 1.5, 37)
    np.testing.assert_allclose(law.force(dd)[0],
                               (law.energy(dd + h) - law.energy(dd - h)) / (2 * h), atol=1e-6)


def test_spring_is_silent_until_the_gap_closes_then_pushes_apart():
    spring = single_spring(gap=0.5, stiffness=200.0, transition=0.2)
    n = np.array([0.0, 0.0, 1.0])
    for closure, active in ((0.0, False), (0.3, False), (0.5, False), (0.6, True), (1.5, True)):
        q = {"L5": np.zeros(6), "L4": np.concatenate([-closure * n, np.zeros(3)])}
        f, k = spring.generalized_force_and_tangent(q)
        st = spring.state(q)
        assert st["gap_mm"] == pytest.approx(0.5 - closure)
        if not active:
            assert st["force_N"] == 0.0 and spring.energy(q) == 0.0
            assert np.all(stack(f, ORDER) == 0.0) and np.all(block(k, ORDER) == 0.0)
        else:
            expected = spring.law.force(np.array([closure - 0.5]))[0][0]
            assert st["force_N"] == pytest.approx(expected) and expected > 0.0
            # the force on a body is -dU/dq: cranial pushed along +n, caudal along -n
            np.testing.assert_allclose(-f["L4"][:3], expected * n, atol=1e-12)
            np.testing.assert_allclose(-f["L5"][:3], -expected * n, atol=1e-12)
    # opening the joint keeps it silent
    q = {"L5": np.zeros(6), "L4": np.array([0.0, 0.0, 2.0, 0.0, 0.0, 0.0])}
    assert spring.state(q)["force_N"] == 0.0


def test_gap_measured_from_separate_surface_points():
    spring = FacetSpring("s", "L4-L5", "L5", "L4", point_caudal=[-35.0, 14.0, 22.0],
                         point_cranial=[-35.0, 14.0, 22.7], normal=[0.0, 0.0, 1.0],
                         reference_caudal=XB_L5, reference_cranial=XB_L4,
                         law=FacetLaw(gap=0.5))
    zero = {"L5": np.zeros(6), "L4": np.zeros(6)}
    assert spring.state(zero)["gap_mm"] == pytest.approx(0.5)
    q = {"L5": np.zeros(6), "L4": np.array([0.0, 0.0, -0.8, 0.0, 0.0, 0.0])}
    assert spring.state(q)["penetration_mm"] == pytest.approx(0.3)


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_gradient_and_tangent_against_central_differences(seed):
    joint = make_joint(gap=0.2, seed=seed)
    rng = np.random.default_rng(200 + seed)
    for _ in range(20):  # draw motions until at least two springs are in contact
        z = np.concatenate([random_body_q(rng), random_body_q(rng)])
        if sum(s["force_N"] > 0 for s in joint.state(split(z, ORDER)).values()) >= 2:
            break
    else:
        pytest.fail("no motion closed the facet gaps")
    f, k = joint.generalized_force_and_tangent(split(z, ORDER))
    g, K = stack(f, ORDER), block(k, ORDER)
    g_fd, K_fd = fd_gradient_and_tangent(joint, z, ORDER)
    np.testing.assert_allclose(g, g_fd, rtol=0, atol=1e-7 * np.abs(g).max())
    np.testing.assert_allclose(K, K_fd, rtol=0, atol=1e-6 * np.abs(K).max())
    np.testing.assert_allclose(K, K.T, rtol=0, atol=1e-12 * np.abs(K).max())


def test_rotating_normal_of_the_caudal_body_is_in_the_tangent():
    """Only the caudal body rotates (the normal turns with it): K matches finite differences."""
    spring = single_spring(gap=0.0, stiffness=500.0, transition=0.1)
    z = np.zeros(12)
    z[3:6] = np.deg2rad([8.0, -12.0, 6.0])  # caudal rotation
    p = spring.point_caudal
    x_caudal = kin.rigid_map(z[:6], p, XB_L5)[0]
    n = kin.rotation_matrix(z[3:6]) @ spring.normal
    z[6:9] = x_caudal - 1.0 * n - p  # cranial point pressed 1 mm into the (rotated) facet
    assert spring.state(split(z, ORDER))["penetration_mm"] == pytest.approx(1.0)
    f, k = spring.generalized_force_and_tangent(split(z, ORDER))
    g_fd, K_fd = fd_gradient_and_tangent(spring, z, ORDER)
    K = block(k, ORDER)
    np.testing.assert_allclose(stack(f, ORDER), g_fd, atol=1e-7 * np.abs(g_fd).max())
    np.testing.assert_allclose(K, K_fd, atol=1e-6 * np.abs(K).max())
    # the caudal rotation block is not just the material part dF gs gs^T
    assert np.abs(K[3:6, 3:6] - K[3:6, 3:6].T).max() < 1e-9
    assert np.abs(K[3:6, 9:12]).max() > 1.0


def test_joint_equals_the_sum_of_its_springs_and_rigid_motion_invariance():
    joint = make_joint(gap=0.1, seed=9)
    rng = np.random.default_rng(9)
    z = np.concatenate([random_body_q(rng), random_body_q(rng)])
    q = split(z, ORDER)
    f, k = joint.generalized_force_and_tangent(q)
    f_sum = sum(stack(s.generalized_force_and_tangent(q)[0], ORDER) for s in joint.springs)
    k_sum = sum(block(s.generalized_force_and_tangent(q)[1], ORDER) for s in joint.springs)
    np.testing.assert_allclose(stack(f, ORDER), f_sum, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(block(k, ORDER), k_sum, rtol=1e-12, atol=1e-8)
    assert joint.energy(q) == pytest.approx(sum(s.energy(q) for s in joint.springs))
    axis = np.array([0.3, -1.0, 0.6])
    Q = kin.rotation_matrix(np.deg2rad(25.0) * axis / np.linalg.norm(axis))
    t = np.array([-4.0, 2.0, 9.0])
    moved = {"L5": compose_q(Q, t, q["L5"], XB_L5), "L4": compose_q(Q, t, q["L4"], XB_L4)}
    before, after = joint.state(q), joint.state(moved)
    for label in LABELS:
        for key in ("gap_mm", "force_N"):
            assert after[label][key] == pytest.approx(before[label][key], rel=1e-10, abs=1e-10)


def test_each_spring_is_separately_tunable():
    joint = make_joint(gap=0.0, seed=3)
    stiff = FacetLaw(stiffness=5000.0, transition=0.2, gap=0.0)
    tuned = joint.with_law("lateral", stiff)
    assert tuned.spring("lateral").law == stiff
    assert all(tuned.spring(lab).law == joint.spring(lab).law for lab in LABELS[:4])
    q = {"L5": np.zeros(6), "L4": np.array([0.0, -1.0, -0.5, 0.0, 0.0, 0.0])}
    s0, s1 = joint.state(q), tuned.state(q)
    assert s1["lateral"]["force_N"] > s0["lateral"]["force_N"] > 0.0
    for lab in LABELS[:4]:
        assert s1[lab] == s0[lab]
    with pytest.raises(InputError, match="medial"):
        joint.with_law("medial", stiff)
    per_label = FacetJoint.from_landmarks(
        "L4-L5", "L5", "L4", [s.point_caudal for s in joint.springs], facet_normals(), LABELS,
        XB_L5, XB_L4, law=joint.springs[0].law, laws={"lateral": stiff})
    assert per_label.state(q) == s1


@pytest.mark.parametrize("param", ["stiffness", "transition", "gap"])
def test_bad_law_parameters_raise_one_line_input_error(param):
    with pytest.raises(InputError) as err:
        FacetLaw(**{param: -0.1})
    assert f"FacetLaw.{param}" in str(err.value) and "\n" not in str(err.value)


def test_law_metadata_and_config():
    for f in dataclasses.fields(FacetLaw):
        assert {"unit", "source", "bounds"} <= set(f.metadata)
    assert config.build(FacetLaw, {"gap": 0.3}) == FacetLaw(gap=0.3)
    assert isinstance(make_joint(), PointElement) and isinstance(single_spring(), PointElement)


def test_bad_landmarks_raise():
    with pytest.raises(InputError, match="zero length"):
        FacetJoint.from_landmarks("L4-L5", "L5", "L4", np.zeros((1, 3)), np.zeros((1, 3)),
                                  ["a"], XB_L5, XB_L4)
    with pytest.raises(InputError, match="must match"):
        FacetJoint.from_landmarks("L4-L5", "L5", "L4", np.zeros((2, 3)), np.ones((2, 3)),
                                  ["a"], XB_L5, XB_L4)
    with pytest.raises(InputError, match="repeat"):
        FacetJoint.from_landmarks("L4-L5", "L5", "L4", np.zeros((2, 3)), np.ones((2, 3)),
                                  ["a", "a"], XB_L5, XB_L4)
    with pytest.raises(InputError, match="unknown labels"):
        FacetJoint.from_landmarks("L4-L5", "L5", "L4", np.zeros((1, 3)), np.ones((1, 3)),
                                  ["a"], XB_L5, XB_L4, laws={"b": FacetLaw()})
    with pytest.raises(InputError, match="both"):
        FacetSpring("s", "L4-L5", "L5", "L5", [0, 0, 0], [0, 0, 1], XB_L5, XB_L5)


def test_joint_from_landmark_records_uses_their_gap_and_labels():
    """Records as geometry's landmarks give them: points across the gap, normal, gap, label."""
    l5, l4 = RigidBody("L5", XB_L5), RigidBody("L4", XB_L4)
    n = facet_normals()[0] / np.linalg.norm(facet_normals()[0])
    centre = np.array([-35.0, 14.0, 22.0])
    records = [SimpleNamespace(caudal=tuple(centre + dz - 0.25 * n),
                               cranial=tuple(centre + dz + 0.25 * n), normal=tuple(n), gap=0.5,
                               label=lab)
               for lab, dz in (("compression", 0.0), ("lateral", np.array([0.0, 0.0, 3.0])))]
    stiff = FacetLaw(stiffness=900.0)
    joint = FacetJoint.from_springs("L4-L5", l5, l4, records, laws={"left_lateral": stiff},
                                    prefix="left_")
    assert joint.labels == ("left_compression", "left_lateral")
    assert joint.spring("left_lateral").law == stiff  # gap 0.5 kept
    zero = {"L5": np.zeros(6), "L4": np.zeros(6)}
    for st in joint.state(zero).values():
        assert st["gap_mm"] == pytest.approx(0.5) and st["force_N"] == 0.0
    closed = {"L5": np.zeros(6), "L4": np.concatenate([-0.8 * n, np.zeros(3)])}
    st = joint.state(closed)
    assert st["left_compression"]["penetration_mm"] == pytest.approx(0.3)
    assert st["left_lateral"]["force_N"] > st["left_compression"]["force_N"] > 0.0
    with pytest.raises(InputError, match="unknown labels"):
        FacetJoint.from_springs("L4-L5", l5, l4, records, laws={"left_lateral": stiff})
    # a law given for a label keeps its own gap (a calibrated gap offset), the others the record's
    narrow = FacetLaw(stiffness=900.0, gap=0.2)
    joint = FacetJoint.from_springs("L4-L5", l5, l4, records, laws={"left_lateral": narrow},
                                    prefix="left_")
    assert joint.spring("left_lateral").law.gap == 0.2
    assert joint.spring("left_compression").law.gap == 0.5
    st = joint.state(closed)
    assert st["left_lateral"]["penetration_mm"] == pytest.approx(0.6)
    assert st["left_compression"]["penetration_mm"] == pytest.approx(0.3)
