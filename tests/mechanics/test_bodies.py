"""Rigid bodies: dof modes, external loads and the follower force element (numpy only)."""

from __future__ import annotations

import numpy as np
import pytest

from spinefem.errors import InputError
from spinefem.mechanics import kinematics as kin
from spinefem.mechanics.bodies import DofMode, FollowerForce, PointElement, RigidBody


def test_modes_targets_and_loads():
    b = RigidBody("L4", (0, 0, 40))
    assert all(m is DofMode.FIXED for m in b.modes)
    b.free()
    b.prescribe("ry", 0.1)
    b.load("rx", 5000.0)
    b.load("uz", -500.0)
    assert b.constrained.tolist() == [False, False, False, False, True, False]
    assert np.allclose(b.targets, [0, 0, 0, 0, 0.1, 0])
    assert np.allclose(b.force, [0, 0, -500.0]) and np.allclose(b.moment, [5000.0, 0, 0])
    q = np.array([0.1, 0.2, 0.3, 0.2, -0.1, 0.3])
    f, K = b.external_force(q)
    assert np.allclose(f[3:], kin.tangent_map(q[3:]).T @ [5000.0, 0, 0])
    assert np.allclose(K[3:, 3:], kin.moment_work_conjugate_derivative(q[3:], [5000.0, 0, 0]))
    with pytest.raises(InputError):
        b.set_dof("rq", "free")
    with pytest.raises(InputError):
        b.set_dof(2, "clamped")


def test_follower_force_gradient_and_tangent_against_fd():
    a = RigidBody("L4", (0.0, 0.0, 40.0))
    b = RigidBody("S1", (5.0, 0.0, 0.0))
    ff = FollowerForce(a, b, 300.0, point_a=(1.0, 2.0, 38.0), point_b=(4.0, -1.0, 3.0))
    assert isinstance(ff, PointElement)
    rng = np.random.default_rng(3)
    q = {"L4": rng.normal(size=6) * 0.2, "S1": rng.normal(size=6) * 0.2}

    def energy(qa, qb):
        xa = kin.rigid_map(qa, ff.point_a, a.reference_point)[0]
        xb = kin.rigid_map(qb, ff.point_b, b.reference_point)[0]
        return ff.magnitude * np.linalg.norm(xb - xa)

    f, K = ff.generalized_force_and_tangent(q)
    h = 1e-6
    for name in ("L4", "S1"):
        g = np.zeros(6)
        for k in range(6):
            e = np.zeros(6)
            e[k] = h
            qp = {**q, name: q[name] + e}
            qm = {**q, name: q[name] - e}
            g[k] = (energy(qp["L4"], qp["S1"]) - energy(qm["L4"], qm["S1"])) / (2 * h)
            fp, _ = ff.generalized_force_and_tangent(qp)
            fm, _ = ff.generalized_force_and_tangent(qm)
            for other in ("L4", "S1"):
                col = (fp[other] - fm[other]) / (2 * h)
                assert np.allclose(K[(other, name)][:, k], col, rtol=1e-6, atol=1e-5)
        assert np.allclose(f[name], g, rtol=1e-7, atol=1e-6)
    # the force on L4 points towards S1 (compression) with magnitude P
    xa = kin.rigid_map(q["L4"], ff.point_a, a.reference_point)[0]
    xb = kin.rigid_map(q["S1"], ff.point_b, b.reference_point)[0]
    n = (xb - xa) / np.linalg.norm(xb - xa)
    assert np.allclose(-f["L4"][:3], 300.0 * n)
