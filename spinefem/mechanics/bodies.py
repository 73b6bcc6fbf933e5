"""Rigid bodies (vertebrae), their dof modes, and loads that act on them.

A rigid body b carries 6 dofs q_b = (c_x, c_y, c_z, theta_x, theta_y, theta_z): the translation c
(mm) of its reference point X_b and its rotation vector theta (rad), see
:mod:`spinefem.mechanics.kinematics`.
Each dof has one mode, and a value whose meaning depends on the mode:

- ``fixed``: q_k = 0;
- ``prescribed``: q_k = value (mm or rad), set per load step (rotation control);
- ``loaded``: a generalised load is applied on the dof, value in N (translations) or N*mm
  (rotations). The loaded translation components form a dead force F at the reference point,
  f_c = F; the loaded rotation components form a spatial pure moment M, work conjugate
  f_theta = T(theta)^T M (moment control);
- ``free``: no load, q_k unknown.

Point elements (ligaments, facet springs, follower loads) implement :class:`PointElement`: they
return the gradient f of their energy with respect to the body dofs and its derivative K, which the
coupling adds to the reduced rigid-body equations as r_b += f_b, K_ab += K_(a,b).
"""

from __future__ import annotations

import enum
from collections.abc import Mapping, Sequence
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from spinefem.errors import InputError
from spinefem.mechanics import kinematics as kin

DOF_NAMES = ("ux", "uy", "uz", "rx", "ry", "rz")
"""Names of the 6 body dofs: translations (mm) then rotation-vector components (rad)."""


class DofMode(enum.StrEnum):
    """How one rigid-body dof is treated in a load step."""

    FIXED = "fixed"
    PRESCRIBED = "prescribed"
    LOADED = "loaded"
    FREE = "free"


def dof_index(dof: int | str) -> int:
    """Return the index 0..5 of a dof given by name (ux..rz) or index; InputError otherwise."""
    if isinstance(dof, str):
        if dof not in DOF_NAMES:
            raise InputError(f"rigid-body dof {dof!r} is not one of {', '.join(DOF_NAMES)}")
        return DOF_NAMES.index(dof)
    if not 0 <= int(dof) < 6:
        raise InputError(f"rigid-body dof index {dof} is outside 0..5")
    return int(dof)


class RigidBody:
    """A rigid vertebra: name, reference point X_b (mm), interface facets, dof modes and values.

    Args:
        name: body name, e.g. "L4".
        reference_point: X_b (mm), the point whose translation is c and about which theta turns.
        facet_tags: dolfinx MeshTags of facets; the facets whose value is in ``tags`` are rigidly
            tied to this body (their displacement dofs become slaves u = c + (R - I)(X - X_b)).
        tags: the facet tag values tied to this body.

    All dofs start ``fixed``. Modes and values may be changed between load steps.

    """

    def __init__(self, name: str, reference_point: ArrayLike, facet_tags=None,
                 tags: Sequence[int] = ()) -> None:
        self.name = str(name)
        self.reference_point = np.asarray(reference_point, dtype=float).reshape(3)
        self.facet_tags = facet_tags
        self.tags = tuple(int(t) for t in tags)
        self.modes: list[DofMode] = [DofMode.FIXED] * 6
        self.values = np.zeros(6)

    def __repr__(self) -> str:
        modes = ", ".join(f"{n}={m.value}" for n, m in zip(DOF_NAMES, self.modes, strict=True))
        return f"RigidBody({self.name!r}, X_b={self.reference_point.tolist()}, {modes})"

    def set_dof(self, dof: int | str, mode: DofMode | str, value: float = 0.0) -> None:
        """Set the mode of one dof and its value (mm, rad, N or N*mm by mode)."""
        k = dof_index(dof)
        try:
            self.modes[k] = DofMode(mode)
        except ValueError as exc:
            raise InputError(f"dof mode {mode!r} is not one of "
                             f"{', '.join(m.value for m in DofMode)}") from exc
        self.values[k] = float(value)

    def fix(self, dofs: Sequence[int | str] = DOF_NAMES) -> None:
        """Fix the given dofs at zero (all by default)."""
        for d in dofs:
            self.set_dof(d, DofMode.FIXED)

    def free(self, dofs: Sequence[int | str] = DOF_NAMES) -> None:
        """Release the given dofs (all by default): unknown, unloaded."""
        for d in dofs:
            self.set_dof(d, DofMode.FREE)

    def prescribe(self, dof: int | str, value: float) -> None:
        """Prescribe q_k = value (mm or rad)."""
        self.set_dof(dof, DofMode.PRESCRIBED, value)

    def load(self, dof: int | str, value: float) -> None:
        """Apply a generalised load on dof k: a force (N) or a spatial moment component (N*mm)."""
        self.set_dof(dof, DofMode.LOADED, value)

    @property
    def constrained(self) -> np.ndarray:
        """Boolean mask (6,) of dofs that are fixed or prescribed."""
        return np.array([m in (DofMode.FIXED, DofMode.PRESCRIBED) for m in self.modes])

    @property
    def targets(self) -> np.ndarray:
        """Values (6,) the constrained dofs must take (0 for fixed)."""
        return np.where([m == DofMode.PRESCRIBED for m in self.modes], self.values, 0.0)

    @property
    def force(self) -> np.ndarray:
        """Dead force F (N, spatial) at the reference point, from the loaded translations."""
        loaded = np.array([m == DofMode.LOADED for m in self.modes[:3]])
        return np.where(loaded, self.values[:3], 0.0)

    @property
    def moment(self) -> np.ndarray:
        """Spatial pure moment M (N*mm), from the loaded rotation components."""
        loaded = np.array([m == DofMode.LOADED for m in self.modes[3:]])
        return np.where(loaded, self.values[3:], 0.0)

    def external_force(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return f_ext(q) = (F, T^T M) (6,) and its derivative d f_ext / dq (6, 6)."""
        q = np.asarray(q, dtype=float)
        f = np.concatenate([self.force, kin.moment_work_conjugate(q[3:], self.moment)])
        K = np.zeros((6, 6))
        if np.any(self.moment != 0.0):
            K[3:, 3:] = kin.moment_work_conjugate_derivative(q[3:], self.moment)
        return f, K


@runtime_checkable
class PointElement(Protocol):
    """An element acting between rigid bodies only (ligament, facet spring, follower load).

    ``generalized_force_and_tangent(q_by_body)`` returns (f, K): f[name] (6,) = dE/dq_name, the
    gradient of the element's energy E; K[(a, b)] (6, 6) = d f[a] / d q_b. Missing keys are zero.
    """

    def generalized_force_and_tangent(
        self, q_by_body: Mapping[str, np.ndarray]
    ) -> tuple[dict[str, np.ndarray], dict[tuple[str, str], np.ndarray]]:
        """Return the element's generalised forces and their tangent at the body dofs."""
        ...


def point_pair_force_and_tangent(
    q_a: np.ndarray, X_a: np.ndarray, Xb_a: np.ndarray,
    q_b: np.ndarray, X_b: np.ndarray, Xb_b: np.ndarray,
    dE_dd: float, d2E_dd2: float,
) -> tuple[float, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """Generalised force and tangent of an energy E(d) of the distance between two body points.

    Point p_a (reference X_a) on body a, p_b on body b; Delta = x_b - x_a, d = |Delta|,
    n = Delta / d. With E' = dE/dd, E'' = d2E/dd2 and J = dx/dq (see kinematics):

        f_a = -J_a^T E' n,    f_b = J_b^T E' n,
        H   = E'' n n^T + E' (I - n n^T) / d      (d2E / dDelta2),
        K_aa = J_a^T H J_a + sum(lam = -E' n) . d2x_a/dq2,  K_bb likewise with lam = E' n,
        K_ab = -J_a^T H J_b = K_ba^T.

    Returns (d, f_a, f_b, K) with K keyed "aa", "ab", "ba", "bb".
    """
    xa = kin.rigid_map(q_a, X_a, Xb_a)[0]
    xb = kin.rigid_map(q_b, X_b, Xb_b)[0]
    delta = xb - xa
    d = float(np.linalg.norm(delta))
    if d <= 0.0:
        raise InputError("two points of a point element coincide (zero length)")
    n = delta / d
    Ja = kin.rigid_jacobian(q_a, X_a, Xb_a)[0]
    Jb = kin.rigid_jacobian(q_b, X_b, Xb_b)[0]
    f_a = -Ja.T @ (dE_dd * n)
    f_b = Jb.T @ (dE_dd * n)
    H = d2E_dd2 * np.outer(n, n) + dE_dd * (np.eye(3) - np.outer(n, n)) / d
    K = {
        "aa": Ja.T @ H @ Ja + kin.rigid_hessian_contracted(q_a, X_a, Xb_a, -dE_dd * n),
        "bb": Jb.T @ H @ Jb + kin.rigid_hessian_contracted(q_b, X_b, Xb_b, dE_dd * n),
        "ab": -Ja.T @ H @ Jb,
    }
    K["ba"] = K["ab"].T
    return d, f_a, f_b, K


class FollowerForce:
    """A compressive follower force of magnitude P (N) along the line through two body points.

    Body a is pushed towards body b (and b towards a) along the current line between the
    body-fixed points p_a and p_b (default: the reference points), so the force turns with the
    bodies. It is conservative, with potential E = P * |x_b - x_a|, so f = dE/dq and its exact
    tangent follow from :func:`point_pair_force_and_tangent` with E' = P, E'' = 0. ``magnitude``
    may be changed between load steps.
    """

    def __init__(self, body_a: RigidBody, body_b: RigidBody, magnitude: float = 0.0,
                 point_a: Sequence[float] | None = None,
                 point_b: Sequence[float] | None = None) -> None:
        self.body_a, self.body_b = body_a, body_b
        self.magnitude = float(magnitude)
        self.point_a = body_a.reference_point if point_a is None else np.asarray(point_a, float)
        self.point_b = body_b.reference_point if point_b is None else np.asarray(point_b, float)

    def generalized_force_and_tangent(self, q_by_body: Mapping[str, np.ndarray]
                                      ) -> tuple[dict[str, np.ndarray],
                                                 dict[tuple[str, str], np.ndarray]]:
        """Return f = dE/dq and K = d2E/dq2 for E = P |x_b - x_a| (see the class docstring)."""
        a, b = self.body_a.name, self.body_b.name
        _, fa, fb, K = point_pair_force_and_tangent(
            q_by_body[a], self.point_a, self.body_a.reference_point,
            q_by_body[b], self.point_b, self.body_b.reference_point,
            self.magnitude, 0.0)
        return {a: fa, b: fb}, {(a, a): K["aa"], (a, b): K["ab"], (b, a): K["ba"], (b, b): K["bb"]}
