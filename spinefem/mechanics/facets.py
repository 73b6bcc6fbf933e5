"""Facet contact: compression-only gap springs between two rigid vertebrae.

Units: mm, N; energies N*mm. A facet spring joins a point P_d of the caudal body and a point P_c
of the cranial body (reference configuration, segment frame; they may coincide) and acts along a
unit normal N fixed in the caudal body (the outward normal of the caudal, superior articular
facet, pointing towards the cranial facet); it rotates with that body, n(q) = R_caudal N.

    s(q)  = n . (x_c - x_d)            normal separation of the two spring points (mm)
    s_ref = N . (P_c - P_d)            its reference value
    gap   g = g0 + s - s_ref            g0 the initial facet gap (default 0.5 mm, Remus 2021)
    penetration d = -g = s_ref - s - g0

The spring is silent while d <= 0 and pushes the bodies apart once the gap has closed:

    F = k d^2 / (2 dt)  for 0 < d < dt,   F = k (d - dt/2)  for d >= dt   (C1; dt = 0: F = k d)

with energy U = int_0^d F dd. The element returns dU/dq and its exact Hessian

    K = dF/dd gs gs^T - F d2s/dq2,   gs = ds/dq,

where d2s/dq2 includes the rotation of the normal with the caudal body:
ds/dq_d = Jn^T (x_c - x_d) - J_d^T n, ds/dq_c = J_c^T n, with Jn = dn/dq_d (only its theta
columns are non-zero). n is evaluated as x(X_b + N) - (X_b + c) for the caudal body (reference
point X_b), so that its first and second derivatives come from :mod:`spinefem.mechanics.kinematics`
exactly.

A :class:`FacetJoint` groups the springs of one level (the seed paper used five, one per
controlled motion, each tuned separately) and evaluates them together.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from spinefem.errors import InputError
from spinefem.mechanics import kinematics
from spinefem.mechanics.ligaments.element import BodyQ, Forces, Tangents, as_points, body_dofs
from spinefem.mechanics.ligaments.laws import toe_linear
from spinefem.parameters import param, validate

log = logging.getLogger(__name__)

_CALIB = "calibration parameter (tuned per spring in the step-wise calibration)"


@dataclass(frozen=True)
class FacetLaw:
    """Compression-only gap law: F = k d^2/(2 dt) (0 < d < dt), k (d - dt/2) (d >= dt), d = -gap.

    stiffness k (N/mm) and transition dt (mm) are calibration parameters (no published values for
    these gap springs: the seed paper tuned them to ROM curves); gap g0 from Remus 2021.
    """

    stiffness: float = param(200.0, "N/mm", _CALIB + "; starting value", (0.0, math.inf))
    transition: float = param(0.2, "mm", _CALIB + "; starting value", (0.0, math.inf))
    gap: float = param(0.5, "mm", "Remus et al. 2021 (initial facet gap)", (0.0, math.inf))

    def __post_init__(self) -> None:
        validate(self)

    def force(self, penetration: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Contact force F (N) >= 0 and dF/dd (N/mm) at penetration d (mm)."""
        f, df, _ = toe_linear(penetration, self.stiffness, self.transition)
        return f, df

    def energy(self, penetration: np.ndarray) -> np.ndarray:
        """U = int_0^d F dd (N*mm)."""
        return toe_linear(penetration, self.stiffness, self.transition)[2]


def _unit(v: np.ndarray, what: str) -> np.ndarray:
    norm = np.linalg.norm(v, axis=1)
    if np.any(norm < 1e-12):
        raise InputError(f"{what}: a facet normal has zero length")
    return v / norm[:, None]


class _FacetSet:
    """Vectorised evaluation of m springs between the same caudal and cranial bodies."""

    def __init__(self, caudal: str, cranial: str, p_caudal: np.ndarray, p_cranial: np.ndarray,
                 normal: np.ndarray, ref_caudal: np.ndarray, ref_cranial: np.ndarray,
                 laws: Sequence[FacetLaw]):
        self.caudal, self.cranial = caudal, cranial
        self.pd, self.pc, self.N = p_caudal, p_cranial, normal
        self.xbd, self.xbc = ref_caudal, ref_cranial
        self.k = np.array([law.stiffness for law in laws])
        self.dt = np.array([law.transition for law in laws])
        self.g0 = np.array([law.gap for law in laws])
        self.s_ref = np.sum(normal * (p_cranial - p_caudal), axis=1)
        self.tip = ref_caudal + normal  # rigid image minus that of Xb gives n = R N

    def _geometry(self, q_by_body: BodyQ):
        qd, qc = body_dofs(q_by_body, self.caudal), body_dofs(q_by_body, self.cranial)
        xd = kinematics.rigid_map(qd, self.pd, self.xbd)
        xc = kinematics.rigid_map(qc, self.pc, self.xbc)
        n = kinematics.rigid_map(qd, self.tip, self.xbd) - (self.xbd + qd[:3])
        dvec = xc - xd
        s = np.sum(n * dvec, axis=1)
        pen = self.s_ref - s - self.g0
        return qd, qc, n, dvec, pen

    def penetration(self, q_by_body: BodyQ) -> np.ndarray:
        return self._geometry(q_by_body)[4]

    def energy(self, q_by_body: BodyQ) -> float:
        pen = self.penetration(q_by_body)
        return float(np.sum(toe_linear(pen, self.k, self.dt)[2]))

    def generalized_force_and_tangent(self, q_by_body: BodyQ) -> tuple[Forces, Tangents]:
        qd, qc, n, dvec, pen = self._geometry(q_by_body)
        f, df, _ = toe_linear(pen, self.k, self.dt)
        jd = kinematics.rigid_jacobian(qd, self.pd, self.xbd)  # (m,3,6)
        jc = kinematics.rigid_jacobian(qc, self.pc, self.xbc)
        jn = kinematics.rigid_jacobian(qd, self.tip, self.xbd)
        jn[:, :, :3] = 0.0  # n = R N does not depend on the translation
        gd = np.einsum("ni,nij->nj", dvec, jn) - np.einsum("ni,nij->nj", n, jd)  # ds/dq_d
        gc = np.einsum("ni,nij->nj", n, jc)  # ds/dq_c
        fd, fc = -(gd.T @ f), -(gc.T @ f)  # dU/dq = F dd/dq = -F ds/dq
        # F-weighted second derivatives of s
        hcc = kinematics.rigid_hessian_contracted(qc, self.pc, self.xbc, f[:, None] * n)
        njd = np.einsum("n,nij,nik->jk", f, jn, jd)
        hdd = (kinematics.rigid_hessian_contracted(qd, self.tip, self.xbd, f[:, None] * dvec)
               - kinematics.rigid_hessian_contracted(qd, self.pd, self.xbd, f[:, None] * n)
               - njd - njd.T)
        hdc = np.einsum("n,nij,nik->jk", f, jn, jc)
        kdd = np.einsum("n,nj,nk->jk", df, gd, gd) - hdd
        kcc = np.einsum("n,nj,nk->jk", df, gc, gc) - hcc
        kdc = np.einsum("n,nj,nk->jk", df, gd, gc) - hdc
        kdd, kcc = 0.5 * (kdd + kdd.T), 0.5 * (kcc + kcc.T)
        d, c = self.caudal, self.cranial
        return {d: fd, c: fc}, {(d, d): kdd, (d, c): kdc, (c, d): kdc.T.copy(), (c, c): kcc}


@dataclass(frozen=True, eq=False)
class FacetSpring:
    """One compression-only facet spring between ``caudal`` and ``cranial`` (see module doc).

    ``point_caudal``/``point_cranial`` (3,) mm, segment frame, reference configuration
    (``point_cranial`` None: the same point); ``normal`` (3,) in the reference configuration
    (segment frame), carried by the caudal body, normalised here; ``reference_caudal`` and
    ``reference_cranial`` the bodies' reference points X_b (mm).
    """

    name: str
    level: str
    caudal: str
    cranial: str
    point_caudal: np.ndarray
    normal: np.ndarray
    reference_caudal: np.ndarray
    reference_cranial: np.ndarray
    law: FacetLaw = dataclasses.field(default_factory=FacetLaw)
    point_cranial: np.ndarray | None = None
    _set: _FacetSet = dataclasses.field(init=False, repr=False)

    def __post_init__(self) -> None:
        what = f"facet spring {self.name}"
        if self.caudal == self.cranial:
            raise InputError(f"{what}: caudal and cranial are both {self.caudal!r}")
        if not isinstance(self.law, FacetLaw):
            raise InputError(f"{what}: law must be a FacetLaw, got {type(self.law).__name__}")
        pc = self.point_caudal if self.point_cranial is None else self.point_cranial
        points = {}
        for attr, value in (("point_caudal", self.point_caudal), ("point_cranial", pc),
                            ("reference_caudal", self.reference_caudal),
                            ("reference_cranial", self.reference_cranial)):
            p = as_points(value, f"{what} {attr}")
            if p.shape != (1, 3):
                raise InputError(f"{what}: {attr} must be one point (3,), got {p.shape}")
            points[attr] = p[0]
            object.__setattr__(self, attr, p[0])
        n = _unit(as_points(self.normal, f"{what} normal"), what)
        if n.shape != (1, 3):
            raise InputError(f"{what}: normal must be one vector (3,)")
        object.__setattr__(self, "normal", n[0])
        object.__setattr__(self, "_set", _FacetSet(
            self.caudal, self.cranial, points["point_caudal"][None],
            points["point_cranial"][None],
            self.normal[None], self.reference_caudal, self.reference_cranial, [self.law]))

    @property
    def bodies(self) -> tuple[str, str]:
        """(caudal, cranial)."""
        return (self.caudal, self.cranial)

    def with_law(self, law: FacetLaw) -> FacetSpring:
        """The same spring with another law."""
        return dataclasses.replace(self, law=law)

    def energy(self, q_by_body: BodyQ) -> float:
        """Stored energy (N*mm)."""
        return self._set.energy(q_by_body)

    def generalized_force_and_tangent(self, q_by_body: BodyQ) -> tuple[Forces, Tangents]:
        """Gradient dU/dq per body (6,) and all four Hessian blocks (6, 6)."""
        return self._set.generalized_force_and_tangent(q_by_body)

    def state(self, q_by_body: BodyQ) -> dict[str, float]:
        """gap_mm (g, negative once closed), penetration_mm (-g) and force_N (>= 0)."""
        pen = self._set.penetration(q_by_body)
        f, _ = self.law.force(pen)
        return {"gap_mm": float(-pen[0]), "penetration_mm": float(pen[0]),
                "force_N": float(f[0])}


@dataclass(frozen=True, eq=False)
class FacetJoint:
    """The facet springs of one level between the same two bodies, evaluated together.

    Springs are addressed by their labels (unique names), so calibration can tune each.
    """

    name: str
    level: str
    springs: tuple[FacetSpring, ...]
    _set: _FacetSet = dataclasses.field(init=False, repr=False)

    def __post_init__(self) -> None:
        springs = tuple(self.springs)
        if not springs:
            raise InputError(f"facet joint {self.name}: no springs")
        bodies = {s.bodies for s in springs}
        if len(bodies) != 1:
            raise InputError(f"facet joint {self.name}: springs join different bodies {bodies}")
        names = [s.name for s in springs]
        if len(set(names)) != len(names):
            raise InputError(f"facet joint {self.name}: spring labels repeat: {names}")
        ref = {tuple(s.reference_caudal) + tuple(s.reference_cranial) for s in springs}
        if len(ref) != 1:
            raise InputError(f"facet joint {self.name}: springs disagree on reference points")
        object.__setattr__(self, "springs", springs)
        s0 = springs[0]
        object.__setattr__(self, "_set", _FacetSet(
            s0.caudal, s0.cranial, np.array([s.point_caudal for s in springs]),
            np.array([s.point_cranial for s in springs]), np.array([s.normal for s in springs]),
            s0.reference_caudal, s0.reference_cranial, [s.law for s in springs]))

    @classmethod
    def from_landmarks(
        cls, level: str, caudal: str, cranial: str, points: ArrayLike, normals: ArrayLike,
        labels: Sequence[str], reference_caudal: np.ndarray, reference_cranial: np.ndarray,
        law: FacetLaw | None = None, laws: Mapping[str, FacetLaw] | None = None,
        points_cranial: ArrayLike | None = None, name: str | None = None,
    ) -> FacetJoint:
        """Springs at ``points`` (m, 3) along ``normals`` (m, 3, caudal frame), one per label.

        ``law`` is the law of every spring (default FacetLaw()); ``laws`` overrides it per label.
        ``points_cranial`` (m, 3): separate cranial points (default the same points).
        """
        pts = as_points(points, f"facets {level} points")
        nrm = as_points(normals, f"facets {level} normals")
        labels = list(labels)
        if not (len(pts) == len(nrm) == len(labels)):
            raise InputError(f"facets {level}: {len(pts)} points, {len(nrm)} normals and "
                             f"{len(labels)} labels must match")
        pcr = None if points_cranial is None else as_points(points_cranial, f"facets {level}")
        if pcr is not None and pcr.shape != pts.shape:
            raise InputError(f"facets {level}: points_cranial shape {pcr.shape} != {pts.shape}")
        laws = dict(laws or {})
        unknown = sorted(set(laws) - set(labels))
        if unknown:
            raise InputError(f"facets {level}: laws given for unknown labels {unknown}; "
                             f"labels are {labels}")
        base = law if law is not None else FacetLaw()
        springs = tuple(
            FacetSpring(name=lab, level=level, caudal=caudal, cranial=cranial,
                        point_caudal=pts[i], normal=nrm[i], reference_caudal=reference_caudal,
                        reference_cranial=reference_cranial, law=laws.get(lab, base),
                        point_cranial=None if pcr is None else pcr[i])
            for i, lab in enumerate(labels))
        return cls(name=name or f"facets {level}", level=level, springs=springs)

    @classmethod
    def from_springs(cls, level: str, caudal: Any, cranial: Any, springs: Iterable[Any],
                     law: FacetLaw | None = None,
                     laws: Mapping[str, FacetLaw] | None = None, prefix: str = "",
                     name: str | None = None) -> FacetJoint:
        """Springs from landmark records (e.g. ``spinefem.geometry.landmarks.FacetSpring``).

        A record has ``.caudal``, ``.cranial`` (points), ``.normal``, ``.gap`` and ``.label``.
        ``caudal``/``cranial``: bodies with ``.name`` and ``.reference_point``. Each spring's law
        is ``laws[label]`` as given (its own gap: a calibrated spring may have a gap other than
        the record's) or else ``law`` (default FacetLaw()) with its gap set to the record's gap.
        Labels are ``prefix + record.label`` (e.g. prefix "left_").
        """
        records = list(springs)
        labels = [prefix + r.label for r in records]
        base = law if law is not None else FacetLaw()
        laws = dict(laws or {})
        per_label = {lab: laws[lab] if lab in laws else dataclasses.replace(base, gap=float(r.gap))
                     for lab, r in zip(labels, records, strict=True)}
        unknown = sorted(set(laws) - set(labels))
        if unknown:
            raise InputError(f"facets {level}: laws given for unknown labels {unknown}; "
                             f"labels are {labels}")
        return cls.from_landmarks(
            level, caudal.name, cranial.name, [r.caudal for r in records],
            [r.normal for r in records], labels, caudal.reference_point,
            cranial.reference_point, laws=per_label, points_cranial=[r.cranial for r in records],
            name=name)

    @property
    def bodies(self) -> tuple[str, str]:
        """(caudal, cranial)."""
        return self.springs[0].bodies

    @property
    def labels(self) -> tuple[str, ...]:
        """Spring labels in order."""
        return tuple(s.name for s in self.springs)

    def spring(self, label: str) -> FacetSpring:
        """The spring called ``label``."""
        for s in self.springs:
            if s.name == label:
                return s
        raise InputError(f"facet joint {self.name}: no spring {label!r}; have {self.labels}")

    def with_laws(self, laws: Mapping[str, FacetLaw]) -> FacetJoint:
        """A copy with the laws of the labelled springs replaced (calibration)."""
        for label in laws:
            self.spring(label)
        springs = tuple(s.with_law(laws[s.name]) if s.name in laws else s for s in self.springs)
        return dataclasses.replace(self, springs=springs)

    def with_law(self, label: str, law: FacetLaw) -> FacetJoint:
        """A copy with the law of spring ``label`` replaced."""
        return self.with_laws({label: law})

    def energy(self, q_by_body: BodyQ) -> float:
        """Stored energy of all springs (N*mm)."""
        return self._set.energy(q_by_body)

    def generalized_force_and_tangent(self, q_by_body: BodyQ) -> tuple[Forces, Tangents]:
        """Gradient per body (6,) and the four Hessian blocks (6, 6), all springs summed."""
        return self._set.generalized_force_and_tangent(q_by_body)

    def state(self, q_by_body: BodyQ) -> dict[str, dict[str, float]]:
        """Per spring label: gap_mm, penetration_mm, force_N."""
        pen = self._set.penetration(q_by_body)
        f = toe_linear(pen, self._set.k, self._set.dt)[0]
        return {s.name: {"gap_mm": float(-pen[i]), "penetration_mm": float(pen[i]),
                         "force_N": float(f[i])} for i, s in enumerate(self.springs)}
