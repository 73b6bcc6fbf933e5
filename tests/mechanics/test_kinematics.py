"""Finite-rotation kinematics: every derivative against central finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from spinefem.mechanics import kinematics as kin

RNG = np.random.default_rng(20261214)
THETAS = [
    np.zeros(3),
    np.array([1e-9, -2e-9, 3e-9]),
    np.array([2e-4, -1e-4, 3e-4]),
    np.array([0.2, -0.3, 0.25]),  # about 25 deg
    np.array([1.1, 0.7, -1.9]),   # large
]


def _fd(fun, x, h=1e-6):
    x = np.asarray(x, dtype=float)
    cols = []
    for k in range(x.size):
        e = np.zeros_like(x)
        e[k] = h
        cols.append((np.asarray(fun(x + e)) - np.asarray(fun(x - e))) / (2 * h))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("theta", THETAS)
def test_rotation_is_orthogonal_and_proper(theta):
    R = kin.rotation_matrix(theta)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-14)
    assert np.isclose(np.linalg.det(R), 1.0, atol=1e-14)
    assert np.allclose(R @ theta, theta, atol=1e-14)  # the axis is fixed


def test_rotation_about_z_closed_form():
    t = 0.4
    R = kin.rotation_matrix([0, 0, t])
    ref = np.array([[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1]])
    assert np.allclose(R, ref, atol=1e-15)


def test_composition_about_one_axis_adds_and_log_inverts():
    n = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    assert np.allclose(kin.compose(0.3 * n, 0.5 * n), 0.8 * n, atol=1e-14)
    for theta in THETAS[1:]:
        assert np.allclose(kin.rotation_vector(kin.rotation_matrix(theta)), theta, atol=1e-12)
    # a general composition matches the matrix product
    a, b = THETAS[3], THETAS[4]
    assert np.allclose(kin.rotation_matrix(kin.compose(a, b)),
                       kin.rotation_matrix(a) @ kin.rotation_matrix(b), atol=1e-13)


def test_small_angle_limit_and_series_continuity():
    theta = np.array([1e-7, 2e-7, -1e-7])
    assert np.allclose(kin.rotation_matrix(theta), np.eye(3) + kin.skew(theta), atol=1e-13)
    assert np.allclose(kin.tangent_map(theta), np.eye(3) + 0.5 * kin.skew(theta), atol=1e-13)
    # both sides of the series switch (s = 1e-6) agree
    n = np.array([0.6, 0.0, 0.8])
    for fun in (kin.rotation_matrix, kin.tangent_map):
        lo, hi = fun(n * (1e-3 - 1e-12)), fun(n * (1e-3 + 1e-12))
        assert np.allclose(lo, hi, atol=1e-14)


@pytest.mark.parametrize("theta", THETAS)
def test_tangent_map_against_fd(theta):
    R = kin.rotation_matrix(theta)
    dR = _fd(kin.rotation_matrix, theta)  # (3, 3, 3): dR/dtheta_k
    T = kin.tangent_map(theta)
    for k in range(3):
        w = kin.vee(dR[:, :, k] @ R.T)
        assert np.allclose(w, T[:, k], atol=1e-8)
        assert np.allclose(dR[:, :, k], kin.skew(T[:, k]) @ R, atol=1e-8)


@pytest.mark.parametrize("theta", THETAS)
def test_rigid_jacobian_against_fd(theta):
    X = RNG.normal(size=(5, 3)) * 20
    Xb = np.array([1.0, -2.0, 3.0])
    q = np.concatenate([RNG.normal(size=3), theta])
    J = kin.rigid_jacobian(q, X, Xb)
    Jfd = _fd(lambda qq: kin.rigid_map(qq, X, Xb), q)
    assert J.shape == (5, 3, 6)
    assert np.allclose(J, Jfd, rtol=1e-7, atol=1e-6)
    assert np.allclose(kin.rigid_map(q, X, Xb) - X, kin.rigid_displacement(q, X, Xb))


@pytest.mark.parametrize("theta", THETAS)
def test_contracted_hessian_against_fd(theta):
    X = RNG.normal(size=(7, 3)) * 20
    Xb = np.array([0.5, 0.2, -1.0])
    lam = RNG.normal(size=(7, 3))
    q = np.concatenate([RNG.normal(size=3), theta])
    H = kin.rigid_hessian_contracted(q, X, Xb, lam)

    def grad(qq):
        return np.einsum("ni,nij->j", lam, kin.rigid_jacobian(qq, X, Xb))

    Hfd = _fd(grad, q)
    assert np.allclose(H, Hfd, rtol=1e-6, atol=1e-6 * np.abs(Hfd).max())
    assert np.allclose(H[:3], 0) and np.allclose(H[:, :3], 0)
    assert np.allclose(H, H.T, atol=1e-10 * np.abs(H).max())  # second derivative of a scalar


@pytest.mark.parametrize("theta", THETAS)
def test_moment_work_conjugate_and_derivative(theta):
    M = np.array([3000.0, -1500.0, 800.0])
    f = kin.moment_work_conjugate(theta, M)
    assert np.allclose(f, kin.tangent_map(theta).T @ M)
    D = kin.moment_work_conjugate_derivative(theta, M)
    Dfd = _fd(lambda t: kin.moment_work_conjugate(t, M), theta)
    assert np.allclose(D, Dfd, rtol=1e-6, atol=1e-6 * max(1.0, np.abs(Dfd).max()))


def test_moment_work_conjugate_is_power_conjugate():
    # power of a spatial moment M at angular velocity w = T theta_dot equals f . theta_dot
    theta, M = THETAS[4], np.array([1.0, 2.0, 3.0])
    theta_dot = np.array([0.3, -0.1, 0.2])
    w = kin.tangent_map(theta) @ theta_dot
    assert np.isclose(M @ w, kin.moment_work_conjugate(theta, M) @ theta_dot)
