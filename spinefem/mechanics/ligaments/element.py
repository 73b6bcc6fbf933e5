"""The ligament element: a tension-only spring of one or more fibres between two rigid bodies.

Units: mm, N, MPa; energies in N*mm. A :class:`Ligament` holds one or more fibres (insertion
point pairs); its law (:mod:`.laws`) gives the whole ligament's force, so each of ``n`` fibres
carries F(l_i)/n at its own length l_i. Its energy U(q) = sum_i (1/n) int_{l0}^{l_i} F dl; it
returns the gradient dU/dq and the exact Hessian

    K = (1/n) sum_i [dF/dl g_i g_i^T + F_i d2l_i/dq2],   g_i = dl_i/dq,

with d2l/dq2 = D^T (I - t t^T) D / l + t . d2(x_b - x_a)/dq2, D = d(x_b - x_a)/dq, t the unit
fibre direction. Ligaments and facet springs implement
:class:`spinefem.mechanics.bodies.PointElement`; :func:`assemble_elements` sums any of them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from spinefem.errors import InputError
from spinefem.mechanics import kinematics
from spinefem.mechanics.bodies import PointElement
from spinefem.mechanics.ligaments.laws import LigamentLaw, default_law

BodyQ = Mapping[str, np.ndarray]
Forces = dict[str, np.ndarray]
Tangents = dict[tuple[str, str], np.ndarray]


def body_dofs(q_by_body: BodyQ, body: str) -> np.ndarray:
    """The six dofs (rotation vector, translation) of ``body``; KeyError/ValueError if unfit."""
    try:
        q = np.asarray(q_by_body[body], dtype=float)
    except KeyError:
        raise KeyError(f"no dofs given for body {body!r}; pass every body's q") from None
    if q.shape != (6,):
        raise ValueError(f"q of body {body!r} must have shape (6,), got {q.shape}")
    return q


def as_points(x: object, name: str) -> np.ndarray:
    """``x`` as an (n, 3) array of finite points (mm); InputError naming ``name`` otherwise."""
    a = np.atleast_2d(np.asarray(x, dtype=float))
    if a.ndim != 2 or a.shape[1] != 3:
        raise InputError(f"{name} must be a point (3,) or points (n, 3), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name} holds non-finite coordinates")
    return a


@dataclass(frozen=True, eq=False)
class Ligament:
    """A ligament between bodies ``body_a`` and ``body_b`` made of n parallel fibres.

    ``insertion_a``/``insertion_b``: (3,) or (n, 3) insertion points (mm) in the segment frame
    of the reference configuration; ``reference_a``/``reference_b``: the bodies' reference points
    X_b (mm). The law gives the ligament's total force; each fibre carries F(l_i)/n.
    """

    name: str
    level: str
    body_a: str
    body_b: str
    insertion_a: np.ndarray
    insertion_b: np.ndarray
    reference_a: np.ndarray
    reference_b: np.ndarray
    law: LigamentLaw
    _lref: np.ndarray = dataclasses.field(init=False, repr=False)

    def __post_init__(self) -> None:
        xa = as_points(self.insertion_a, f"ligament {self.name} insertion_a")
        xb = as_points(self.insertion_b, f"ligament {self.name} insertion_b")
        if xa.shape != xb.shape:
            raise InputError(
                f"ligament {self.name}: insertion_a {xa.shape} and insertion_b {xb.shape} differ"
            )
        if self.body_a == self.body_b:
            raise InputError(f"ligament {self.name}: body_a and body_b are both {self.body_a!r}")
        lref = np.linalg.norm(xb - xa, axis=1)
        if np.any(lref <= 1e-9):
            raise InputError(f"ligament {self.name}: an insertion pair coincides (length 0)")
        if not isinstance(self.law, LigamentLaw):
            raise InputError(f"ligament {self.name}: law {self.law!r} is not a ligament law")
        object.__setattr__(self, "insertion_a", xa)
        object.__setattr__(self, "insertion_b", xb)
        for attr in ("reference_a", "reference_b"):
            p = as_points(getattr(self, attr), f"ligament {self.name} {attr}")
            if p.shape != (1, 3):
                raise InputError(f"ligament {self.name}: {attr} must be one point (3,)")
            object.__setattr__(self, attr, p[0])
        object.__setattr__(self, "_lref", lref)

    @classmethod
    def between(cls, name: str, level: str, body_a: Any, body_b: Any, insertion_a: ArrayLike,
                insertion_b: ArrayLike, law: LigamentLaw | None = None) -> Ligament:
        """A ligament between two bodies with ``.name`` and ``.reference_point`` (RigidBody).

        ``law`` None: the default data set's law of ``name`` at ``level``.
        """
        return cls(name=name, level=level, body_a=body_a.name, body_b=body_b.name,
                   insertion_a=np.asarray(insertion_a, dtype=float),
                   insertion_b=np.asarray(insertion_b, dtype=float),
                   reference_a=body_a.reference_point, reference_b=body_b.reference_point,
                   law=default_law(name, level) if law is None else law)

    @classmethod
    def from_fibres(cls, name: str, level: str, caudal: Any, cranial: Any, fibres: Iterable[Any],
                    law: LigamentLaw | None = None) -> Ligament:
        """A ligament from landmark fibres (objects with ``.caudal`` and ``.cranial`` points).

        ``caudal``/``cranial``: bodies with ``.name`` and ``.reference_point`` (body_a is the
        caudal one). All fibres (e.g. both sides of CL or ITL) share the one law.
        """
        fibres = list(fibres)
        if not fibres:
            raise InputError(f"ligament {name} at {level}: no fibres given")
        return cls.between(name, level, caudal, cranial, [f.caudal for f in fibres],
                           [f.cranial for f in fibres], law)

    @property
    def bodies(self) -> tuple[str, str]:
        """The two bodies joined (a, b)."""
        return (self.body_a, self.body_b)

    @property
    def n_fibres(self) -> int:
        """Number of parallel fibres."""
        return self.insertion_a.shape[0]

    @property
    def reference_length(self) -> np.ndarray:
        """Fibre lengths in the reference configuration (mm), shape (n,)."""
        return self._lref.copy()

    def with_law(self, law: LigamentLaw) -> Ligament:
        """The same ligament with another law."""
        return dataclasses.replace(self, law=law)

    def _geometry(self, q_by_body: BodyQ):
        qa, qb = body_dofs(q_by_body, self.body_a), body_dofs(q_by_body, self.body_b)
        xa = kinematics.rigid_map(qa, self.insertion_a, self.reference_a)
        xb = kinematics.rigid_map(qb, self.insertion_b, self.reference_b)
        d = xb - xa
        length = np.linalg.norm(d, axis=1)
        return qa, qb, d, length

    def lengths(self, q_by_body: BodyQ) -> np.ndarray:
        """Current fibre lengths (mm), shape (n,)."""
        return self._geometry(q_by_body)[3]

    def energy(self, q_by_body: BodyQ) -> float:
        """U = (1/n) sum_i int_{l0}^{l_i} F dl (N*mm)."""
        length = self.lengths(q_by_body)
        return float(np.sum(self.law.energy(length, self._lref)) / self.n_fibres)

    def generalized_force_and_tangent(self, q_by_body: BodyQ) -> tuple[Forces, Tangents]:
        """Gradient dU/dq per body (6,) and Hessian blocks d2U/dq_i dq_j (6, 6), all four blocks.

        Force parts are N, moment parts N*mm (conjugate to the rotation vector theta).
        """
        qa, qb, d, length = self._geometry(q_by_body)
        w = 1.0 / self.n_fibres
        f, df = self.law.force(length, self._lref)
        f, df = w * f, w * df
        t = d / length[:, None]
        ja = kinematics.rigid_jacobian(qa, self.insertion_a, self.reference_a)  # (n,3,6)
        jb = kinematics.rigid_jacobian(qb, self.insertion_b, self.reference_b)
        ga = -np.einsum("ni,nij->nj", t, ja)  # dl/dq_a
        gb = np.einsum("ni,nij->nj", t, jb)
        fa = ga.T @ f
        fb = gb.T @ f
        # projector term (f/l)(I - t t^T) acting on D = [-Ja, Jb]
        proj = (f / length)[:, None, None] * (np.eye(3)[None] - t[:, :, None] * t[:, None, :])
        pa = np.einsum("nij,njk->nik", proj, ja)
        pb = np.einsum("nij,njk->nik", proj, jb)
        kaa = np.einsum("nij,nik->jk", ja, pa) + np.einsum("n,nj,nk->jk", df, ga, ga)
        kbb = np.einsum("nij,nik->jk", jb, pb) + np.einsum("n,nj,nk->jk", df, gb, gb)
        kab = -np.einsum("nij,nik->jk", ja, pb) + np.einsum("n,nj,nk->jk", df, ga, gb)
        # second derivative of the points themselves (rotation geometric stiffness)
        lam = f[:, None] * t
        kaa -= kinematics.rigid_hessian_contracted(qa, self.insertion_a, self.reference_a, lam)
        kbb += kinematics.rigid_hessian_contracted(qb, self.insertion_b, self.reference_b, lam)
        kaa, kbb = 0.5 * (kaa + kaa.T), 0.5 * (kbb + kbb.T)
        a, b = self.body_a, self.body_b
        return {a: fa, b: fb}, {(a, a): kaa, (a, b): kab, (b, a): kab.T.copy(), (b, b): kbb}

    def state(self, q_by_body: BodyQ) -> dict[str, float]:
        """Length, elongation l - l0, strain (l - l0)/l0 and force (sum over fibres).

        With several fibres: length, elongation and strain are fibre means, force_N the total.
        Keys: length_mm, slack_length_mm, elongation_mm, strain, force_N.
        """
        length = self.lengths(q_by_body)
        l0 = self.law.slack_length(self._lref)
        f, _ = self.law.force(length, self._lref)
        return {
            "length_mm": float(np.mean(length)),
            "slack_length_mm": float(np.mean(l0)),
            "elongation_mm": float(np.mean(length - l0)),
            "strain": float(np.mean((length - l0) / l0)),
            "force_N": float(np.sum(f) / self.n_fibres),
        }


def assemble_elements(
    elements: Iterable[PointElement], q_by_body: BodyQ
) -> tuple[Forces, Tangents]:
    """Sum gradients and Hessian blocks of point elements; every body of ``q_by_body`` appears.

    Returns f[body] (6,) and K[(body_i, body_j)] (6, 6) for every pair of bodies in q_by_body.
    """
    names = list(q_by_body)
    f = {b: np.zeros(6) for b in names}
    k = {(bi, bj): np.zeros((6, 6)) for bi in names for bj in names}
    for e in elements:
        fe, ke = e.generalized_force_and_tangent(q_by_body)
        for b, v in fe.items():
            f[b] += v
        for key, v in ke.items():
            k[key] += v
    return f, k
