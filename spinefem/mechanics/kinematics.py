"""Finite-rotation kinematics of a rigid body (numpy only).

A rigid body b has 6 dofs q = (c, theta): a translation c (mm) and a rotation vector theta (rad).
Its rotation is the exponential map (Rodrigues), with t = |theta|,

    R(theta) = exp([theta]x) = I + a(t) [theta]x + b(t) [theta]x^2,
    a = sin t / t,  b = (1 - cos t) / t^2,

where [v]x is the skew matrix with [v]x w = v x w. A variation of theta rotates the body about the
spatial axis T(theta) dtheta (left Jacobian of the exponential map):

    dR = [T dtheta]x R,   T(theta) = I + b(t) [theta]x + c(t) [theta]x^2,  c = (t - sin t) / t^3.

A point with reference position X on a body with reference point Xb moves to

    x(q) = Xb + c + R(theta) r,   r = X - Xb,
    dx/dq = [ I , -[R r]x T(theta) ]                      (3 x 6).

Second derivatives only appear contracted with a vector field lam_n (a residual or a force):

    phi(q) = sum_n lam_n . x_n(q) = (sum_n lam_n) . c + R : A + const,   A = sum_n lam_n r_n^T,
    d phi / d theta = T^T v,   v = sum_n (R r_n) x lam_n = vee(A R^T - R A^T),

so the contracted Hessian is the 3 x 3 derivative of T(theta)^T v(theta) for a fixed A, whatever
the number of points. It is evaluated by a complex step of that analytic gradient, which is exact
to round-off (no subtractive cancellation). The same trick gives the load stiffness of a pure
spatial moment M, whose work-conjugate generalised force is f_theta = T(theta)^T M.

For |theta| < 1e-3 the coefficients a, b, c use their Taylor series in s = theta . theta (the series
are polynomials in s, so complex steps and theta = 0 are safe).
"""

from __future__ import annotations

import numpy as np

_SMALL = 1e-6  # s = |theta|^2 below which the series are used (error ~ s^4 / 9! ~ 1e-30)
_H = 1e-30  # complex step


def skew(v: np.ndarray) -> np.ndarray:
    """Return [v]x, the skew matrix of v (shape (..., 3) -> (..., 3, 3)), [v]x w = v x w."""
    v = np.asarray(v)
    out = np.zeros((*v.shape[:-1], 3, 3), dtype=v.dtype)
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def vee(S: np.ndarray) -> np.ndarray:
    """Return the axial vector w of the skew part of S, so that vee of [w]x is w; S (..., 3, 3)."""
    S = np.asarray(S)
    return 0.5 * np.stack(
        [S[..., 2, 1] - S[..., 1, 2], S[..., 0, 2] - S[..., 2, 0], S[..., 1, 0] - S[..., 0, 1]],
        axis=-1,
    )


def _coefficients(theta: np.ndarray) -> tuple:
    """Return a = sin t / t, b = (1 - cos t)/t^2, c = (t - sin t)/t^3 with t^2 = theta . theta."""
    s = theta @ theta  # no conjugate: analytic in theta, so complex steps stay valid
    if abs(s) < _SMALL:
        a = 1.0 - s / 6.0 + s**2 / 120.0 - s**3 / 5040.0
        b = 0.5 - s / 24.0 + s**2 / 720.0 - s**3 / 40320.0
        c = 1.0 / 6.0 - s / 120.0 + s**2 / 5040.0 - s**3 / 362880.0
        return a, b, c
    t = np.sqrt(s)
    sin_t, cos_t = np.sin(t), np.cos(t)
    return sin_t / t, (1.0 - cos_t) / s, (t - sin_t) / (s * t)


def rotation_matrix(theta: np.ndarray) -> np.ndarray:
    """Return R = exp([theta]x) (Rodrigues), theta a rotation vector in rad, shape (3,)."""
    theta = np.asarray(theta)
    a, b, _ = _coefficients(theta)
    W = skew(theta)
    return np.eye(3) + a * W + b * (W @ W)


def tangent_map(theta: np.ndarray) -> np.ndarray:
    """Return T(theta), the spatial tangent of the exponential map: dR = [T dtheta]x R."""
    theta = np.asarray(theta)
    _, b, c = _coefficients(theta)
    W = skew(theta)
    return np.eye(3) + b * W + c * (W @ W)


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """Return theta with exp([theta]x) = R and |theta| <= pi (logarithm of a rotation matrix)."""
    R = np.asarray(R, dtype=float)
    cos_t = np.clip(0.5 * (np.trace(R) - 1.0), -1.0, 1.0)
    t = np.arccos(cos_t)
    w = vee(R)  # = sin t * axis
    if t < 1e-6:
        return w * (1.0 + t**2 / 6.0)
    if np.pi - t > 1e-6:
        return w * (t / np.sin(t))
    # Near pi: R + I = 2 n n^T (1 - cos t) / ... take the largest column of (R + I).
    B = 0.5 * (R + np.eye(3))
    k = int(np.argmax(np.diag(B)))
    n = B[:, k] / np.sqrt(B[k, k])
    n = n * np.sign(n @ w) if abs(n @ w) > 0 else n
    return t * n / np.linalg.norm(n)


def compose(theta_a: np.ndarray, theta_b: np.ndarray) -> np.ndarray:
    """Return the rotation vector of R(theta_a) R(theta_b) (theta_b applied first)."""
    return rotation_vector(rotation_matrix(theta_a) @ rotation_matrix(theta_b))


def _split(q: np.ndarray, X: np.ndarray, Xb: np.ndarray):
    q = np.asarray(q, dtype=float)
    if q.shape != (6,):
        raise ValueError(f"body dofs q must have shape (6,), got {q.shape}")
    X = np.atleast_2d(np.asarray(X, dtype=float))
    r = X - np.asarray(Xb, dtype=float).reshape(1, 3)
    return q[:3], q[3:], r


def rigid_map(q: np.ndarray, X: np.ndarray, Xb: np.ndarray) -> np.ndarray:
    """Return x = Xb + c + R(theta) (X - Xb) for points X (n, 3); q = (c, theta)."""
    c, theta, r = _split(q, X, Xb)
    return np.asarray(Xb, dtype=float).reshape(1, 3) + c + r @ rotation_matrix(theta).T


def rigid_displacement(q: np.ndarray, X: np.ndarray, Xb: np.ndarray) -> np.ndarray:
    """Return u = c + (R(theta) - I)(X - Xb) for points X (n, 3)."""
    c, theta, r = _split(q, X, Xb)
    return c + r @ (rotation_matrix(theta) - np.eye(3)).T


def rigid_jacobian(q: np.ndarray, X: np.ndarray, Xb: np.ndarray) -> np.ndarray:
    """Return dx/dq = [I, -[R r]x T(theta)] for points X (n, 3), shape (n, 3, 6)."""
    _, theta, r = _split(q, X, Xb)
    p = r @ rotation_matrix(theta).T
    J = np.zeros((r.shape[0], 3, 6))
    J[:, :, :3] = np.eye(3)
    J[:, :, 3:] = -skew(p) @ tangent_map(theta)
    return J


def _theta_gradient(theta: np.ndarray, A: np.ndarray) -> np.ndarray:
    """Return d(R : A)/dtheta = T^T vee(A R^T - R A^T) (complex-step safe)."""
    R = rotation_matrix(theta)
    return tangent_map(theta).T @ vee(A @ R.T - R @ A.T)


def _complex_step_jacobian(fun, theta: np.ndarray) -> np.ndarray:
    """Return d fun / d theta (3 x 3) by complex steps; fun analytic, real on real input."""
    theta = np.asarray(theta, dtype=float)
    out = np.empty((3, 3))
    for k in range(3):
        tc = theta.astype(complex)
        tc[k] += 1j * _H
        out[:, k] = fun(tc).imag / _H
    return out


def rigid_hessian_contracted(
    q: np.ndarray, X: np.ndarray, Xb: np.ndarray, lam: np.ndarray
) -> np.ndarray:
    """Return sum_n lam_n . d2 x_n / dq dq (6 x 6); only the theta-theta block is non-zero.

    With A = sum_n lam_n (X_n - Xb)^T, this is d/dtheta [T^T vee(A R^T - R A^T)] (exact).
    """
    _, theta, r = _split(q, X, Xb)
    lam = np.atleast_2d(np.asarray(lam, dtype=float))
    A = lam.T @ r
    return hessian_from_moment_matrix(theta, A)


def hessian_from_moment_matrix(theta: np.ndarray, A: np.ndarray) -> np.ndarray:
    """Return the 6 x 6 contracted Hessian for a given A = sum_n lam_n r_n^T (see module doc)."""
    H = np.zeros((6, 6))
    A = np.asarray(A, dtype=float)
    H[3:, 3:] = _complex_step_jacobian(lambda t: _theta_gradient(t, A), theta)
    return H


def moment_work_conjugate(theta: np.ndarray, M: np.ndarray) -> np.ndarray:
    """Return f_theta = T(theta)^T M, the generalised force of a spatial pure moment M (N*mm)."""
    return tangent_map(np.asarray(theta)).T @ np.asarray(M)


def moment_work_conjugate_derivative(theta: np.ndarray, M: np.ndarray) -> np.ndarray:
    """Return d(T(theta)^T M)/dtheta (3 x 3) for a fixed spatial moment M (exact complex step)."""
    M = np.asarray(M, dtype=float)
    return _complex_step_jacobian(lambda t: tangent_map(t).T @ M, theta)
