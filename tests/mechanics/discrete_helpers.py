"""Shared helpers for the discrete-element tests: rigid motions and finite differences."""

from __future__ import annotations

import numpy as np

from spinefem.mechanics import kinematics as kin


def random_rotation_vector(rng: np.random.Generator, lo_deg=5.0, hi_deg=20.0) -> np.ndarray:
    """A rotation vector about a random axis with an angle in [lo_deg, hi_deg]."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return np.deg2rad(rng.uniform(lo_deg, hi_deg)) * axis


def random_body_q(rng: np.random.Generator, translation_mm=1.5) -> np.ndarray:
    """Body dofs (c, theta) with a 5-20 deg rotation and a translation of a few mm."""
    return np.concatenate([rng.uniform(-translation_mm, translation_mm, 3),
                           random_rotation_vector(rng)])


def q_of_global_motion(Q: np.ndarray, t: np.ndarray, Xb: np.ndarray) -> np.ndarray:
    """Dofs of a body with reference point Xb moved by x -> Q x + t (about the origin).

    x = Q X + t = Xb + (Q Xb + t - Xb) + Q (X - Xb), so c = Q Xb + t - Xb, theta = log Q.
    """
    return np.concatenate([Q @ Xb + t - Xb, kin.rotation_vector(Q)])


def compose_q(Q: np.ndarray, t: np.ndarray, q: np.ndarray, Xb: np.ndarray) -> np.ndarray:
    """Dofs after applying x -> Q x + t on top of the body motion q."""
    R = kin.rotation_matrix(q[3:])
    x_ref = Xb + q[:3]  # current position of the reference point
    return np.concatenate([Q @ x_ref + t - Xb, kin.rotation_vector(Q @ R)])


def stack(f: dict, order: list[str]) -> np.ndarray:
    """Concatenate per-body vectors in ``order``."""
    return np.concatenate([f[b] for b in order])


def block(k: dict, order: list[str]) -> np.ndarray:
    """Assemble per-pair blocks into one matrix in ``order``."""
    return np.block([[k[(bi, bj)] for bj in order] for bi in order])


def split(z: np.ndarray, order: list[str]) -> dict[str, np.ndarray]:
    """Split a stacked dof vector back into per-body dofs."""
    return {b: z[6 * i:6 * i + 6] for i, b in enumerate(order)}


def fd_gradient_and_tangent(element, z: np.ndarray, order: list[str], h=1e-6):
    """Central differences of the energy (gradient) and of the gradient (tangent) at z."""
    n = z.size
    g = np.zeros(n)
    k = np.zeros((n, n))
    for i in range(n):
        e = np.zeros(n)
        e[i] = h
        g[i] = (element.energy(split(z + e, order)) - element.energy(split(z - e, order))) / (2 * h)
        fp, _ = element.generalized_force_and_tangent(split(z + e, order))
        fm, _ = element.generalized_force_and_tangent(split(z - e, order))
        k[:, i] = (stack(fp, order) - stack(fm, order)) / (2 * h)
    return g, k
