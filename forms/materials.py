"""Material energies of the disc tissues (units mm, N, MPa; energies in MPa = N mm/mm^3).

Each material is a frozen dataclass whose fields are the seed paper's symbols. ``strain_energy``
returns the isochoric (and fibre) part of the stored energy per unit reference volume as a UFL
expression; the volumetric part is kept apart (``bulk_modulus`` / ``volumetric_energy``) because the
mixed u-p formulation (:mod:`spinefem.forms.mixed`) replaces it by a pressure field:

    psi(F, p) = W(F) + p (J - 1) - p^2 / (2 kappa)          (kappa = inf: last term dropped)

whose stationary point in p gives p = kappa (J - 1) and psi = W + kappa/2 (J - 1)^2.

Stresses, residuals and tangents are taken from these energies with ``ufl.diff`` and
``ufl.derivative``; nothing here is differentiated by hand.
"""

from __future__ import annotations

import dataclasses
import math

import ufl

from spinefem.forms.invariants import fibre_invariant, isochoric_I1, jacobian
from spinefem.parameters import param, validate

SEED = "Castro-Ortega et al., seed paper Table 1"
AYTURK = "Ayturk et al. 2010 (J Biomech Eng 132:071001), via seed paper Eq. (1)"
INF = math.inf


@dataclasses.dataclass(frozen=True)
class FibreCoefficients:
    """Exponential fibre law of one annulus sector.

    a1: fibre stiffness (MPa); a2: exponential nonlinearity (-).
    W_f = a1/(2 a2) * [exp(a2 (I - 1)^2) - 1] per family, in tension only.
    """

    a1: float = param(1.20, "MPa", SEED, (0.0, INF))
    a2: float = param(14.4, "-", SEED, (1e-6, INF))

    def __post_init__(self) -> None:
        validate(self)


def _sector(a1: float, a2: float) -> FibreCoefficients:
    return FibreCoefficients(a1=a1, a2=a2)


@dataclasses.dataclass(frozen=True)
class AnnulusSectors:
    """Fibre coefficients (a1 MPa, a2 -) of the five annulus sectors (seed paper Table 1, Fig. 3).

    Left and right sectors of the same name share one value.
    """

    anterior: FibreCoefficients = param(_sector(1.20, 14.4), "-", SEED)  # noqa: RUF009 (frozen)
    antero_lateral: FibreCoefficients = param(_sector(0.85, 10.2), "-", SEED)  # noqa: RUF009 (frozen)
    lateral: FibreCoefficients = param(_sector(0.65, 7.8), "-", SEED)  # noqa: RUF009 (frozen)
    postero_lateral: FibreCoefficients = param(_sector(0.82, 9.84), "-", SEED)  # noqa: RUF009 (frozen)
    posterior: FibreCoefficients = param(_sector(0.85, 10.2), "-", SEED)  # noqa: RUF009 (frozen)

    def __post_init__(self) -> None:
        validate(self)

    def __getitem__(self, sector: str) -> FibreCoefficients:
        """Return the coefficients of ``sector`` (a field name, e.g. ``"antero_lateral"``)."""
        names = [f.name for f in dataclasses.fields(self)]
        if str(sector) not in names:
            from spinefem.errors import InputError

            raise InputError(f"annulus sector {sector!r} is not one of {', '.join(names)}")
        return getattr(self, str(sector))

    @classmethod
    def uniform(cls, a1: float, a2: float) -> AnnulusSectors:
        """Return the same coefficients in every sector."""
        c = FibreCoefficients(a1=a1, a2=a2)
        return cls(**{f.name: c for f in dataclasses.fields(cls)})


def fibre_energy_density(
    I4: ufl.core.expr.Expr, a1: ufl.core.expr.Expr | float, a2: ufl.core.expr.Expr | float
) -> ufl.core.expr.Expr:
    """Return a1/(2 a2) [exp(a2 (I4 - 1)^2) - 1] if I4 > 1 else 0 (tension-only fibre)."""
    active = a1 / (2 * a2) * (ufl.exp(a2 * (I4 - 1) ** 2) - 1)
    return ufl.conditional(ufl.gt(I4, 1.0), active, 0.0)


@dataclasses.dataclass(frozen=True)
class Annulus:
    """Annulus fibrosus: incompressible Yeoh-type matrix with two tension-only fibre families.

    W = c1 (I1b-3) + c2 (I1b-3)^2 + c3 (I1b-3)^3
        + a1/(2 a2) sum_{i=4,6} [exp(a2 (I_i - 1)^2) - 1] [I_i > 1]

    c1, c2, c3 in MPa; a1 (MPa), a2 (-) per sector (``sectors``). I_i are the isochoric fibre
    invariants J^(-2/3) N.C.N (the paper's choice, ``isochoric_fibres=True``) or the full ones
    N.C.N. Incompressible: ``bulk_modulus`` is inf, J = 1 is imposed by the pressure field.
    """

    c1: float = param(0.015, "MPa", AYTURK, (0.0, INF))
    c2: float = param(-0.019, "MPa", AYTURK, (-INF, INF))
    c3: float = param(0.041, "MPa", AYTURK, (0.0, INF))
    sectors: AnnulusSectors = param(AnnulusSectors(), "-", SEED)  # noqa: RUF009 (frozen)
    isochoric_fibres: bool = param(True, "-", "seed paper Eqs. (3)-(4) (deviatoric)",
                                   choices=(False, True))

    def __post_init__(self) -> None:
        validate(self)

    @classmethod
    def seed_paper(cls) -> Annulus:
        """Return the seed paper's calibrated values (Eq. (1) and Table 1): the defaults."""
        return cls()

    @classmethod
    def ayturk2010(cls) -> Annulus:
        """Return Ayturk et al. 2010's L4-L5 values (a1 = 0.03 MPa, a2 = 120 in all sectors)."""
        return cls(sectors=AnnulusSectors.uniform(0.03, 120.0))

    @property
    def bulk_modulus(self) -> float:
        """Bulk modulus kappa (MPa): inf, the annulus is incompressible."""
        return INF

    def matrix_energy(self, F: ufl.core.expr.Expr) -> ufl.core.expr.Expr:
        """Return W_m = c1 x + c2 x^2 + c3 x^3 with x = I1b - 3 (MPa)."""
        x = isochoric_I1(F) - 3
        return self.c1 * x + self.c2 * x**2 + self.c3 * x**3

    def fibre_energy(
        self,
        F: ufl.core.expr.Expr,
        fibre_1: ufl.core.expr.Expr,
        fibre_2: ufl.core.expr.Expr,
        a1: ufl.core.expr.Expr | float,
        a2: ufl.core.expr.Expr | float,
    ) -> ufl.core.expr.Expr:
        """Return W_f of both families for unit reference fibres ``fibre_1``, ``fibre_2`` (MPa)."""
        iso = self.isochoric_fibres
        I4 = fibre_invariant(F, fibre_1, iso)
        I6 = fibre_invariant(F, fibre_2, iso)
        return fibre_energy_density(I4, a1, a2) + fibre_energy_density(I6, a1, a2)

    def strain_energy(
        self,
        F: ufl.core.expr.Expr,
        fibre_1: ufl.core.expr.Expr,
        fibre_2: ufl.core.expr.Expr,
        a1: ufl.core.expr.Expr | float | None = None,
        a2: ufl.core.expr.Expr | float | None = None,
        sector: str = "anterior",
    ) -> ufl.core.expr.Expr:
        """Return W = W_m + W_f (MPa), the annulus energy without its volumetric part.

        ``a1``/``a2`` may be numbers or UFL expressions (the DG0 fields of
        :mod:`spinefem.forms.sectors` on a mesh); when omitted, the coefficients of ``sector``
        (default the anterior one) are used.
        """
        coeff = self.sectors[sector]
        a1 = coeff.a1 if a1 is None else a1
        a2 = coeff.a2 if a2 is None else a2
        return self.matrix_energy(F) + self.fibre_energy(F, fibre_1, fibre_2, a1, a2)


@dataclasses.dataclass(frozen=True)
class Nucleus:
    """Nucleus pulposus: nearly incompressible Neo-Hookean solid that swells.

    W = C10 (I1b - 3),  U(J) = (J - 1)^2 / D1  (bulk modulus kappa = 2/D1; D1 = 0: incompressible).
    C10 in MPa (Table 1 prints it as c_01), D1 in 1/MPa (Table 1 prints the unit as MPa).
    Swelling: isotropic growth stretch g = 1 + alpha dT (alpha in 1/degC, dT in degC), so the
    elastic volume ratio is J_e = J / g^3 (see :mod:`spinefem.forms.mixed`).
    """

    C10: float = param(0.06, "MPa", SEED, (0.0, INF))
    D1: float = param(0.16667, "1/MPa", SEED, (0.0, INF))
    alpha: float = param(0.5, "1/degC", SEED, (0.0, INF))

    def __post_init__(self) -> None:
        validate(self)

    @classmethod
    def seed_paper(cls) -> Nucleus:
        """Return the seed paper's Table 1 values: the defaults."""
        return cls()

    @property
    def bulk_modulus(self) -> float:
        """Bulk modulus kappa = 2/D1 (MPa); inf when D1 = 0."""
        return INF if self.D1 == 0 else 2.0 / self.D1

    def strain_energy(self, F: ufl.core.expr.Expr) -> ufl.core.expr.Expr:
        """Return the isochoric energy W = C10 (I1b - 3) (MPa); unchanged by isotropic growth."""
        return self.C10 * (isochoric_I1(F) - 3)

    def volumetric_energy(self, J: ufl.core.expr.Expr) -> ufl.core.expr.Expr:
        """Return U(J) = (J - 1)^2 / D1 (MPa), the ABAQUS Neo-Hookean volumetric term."""
        return (J - 1) ** 2 / self.D1

    def growth_stretch(self, dT: ufl.core.expr.Expr | float) -> ufl.core.expr.Expr | float:
        """Return g = 1 + alpha dT, the isotropic swelling stretch (-)."""
        return 1 + self.alpha * dT


@dataclasses.dataclass(frozen=True)
class BonyEndplate:
    """Bony endplate: compressible Neo-Hookean solid, linear elastic (E, nu) at small strain.

    W = mu/2 (I1b - 3),  U(J) = kappa/2 (J - 1)^2,
    mu = E / (2 (1 + nu)),  kappa = E / (3 (1 - 2 nu)).   E in MPa, nu (-).
    """

    E: float = param(1000.0, "MPa", SEED, (1e-9, INF))
    nu: float = param(0.3, "-", SEED, (-0.999, 0.499))

    def __post_init__(self) -> None:
        validate(self)

    @classmethod
    def seed_paper(cls) -> BonyEndplate:
        """Return the seed paper's Table 1 values: the defaults."""
        return cls()

    @property
    def shear_modulus(self) -> float:
        """Shear modulus mu = E / (2 (1 + nu)) (MPa)."""
        return self.E / (2 * (1 + self.nu))

    @property
    def bulk_modulus(self) -> float:
        """Bulk modulus kappa = E / (3 (1 - 2 nu)) (MPa)."""
        return self.E / (3 * (1 - 2 * self.nu))

    def strain_energy(self, F: ufl.core.expr.Expr) -> ufl.core.expr.Expr:
        """Return the isochoric energy W = mu/2 (I1b - 3) (MPa)."""
        return self.shear_modulus / 2 * (isochoric_I1(F) - 3)

    def volumetric_energy(self, J: ufl.core.expr.Expr) -> ufl.core.expr.Expr:
        """Return U(J) = kappa/2 (J - 1)^2 (MPa)."""
        return self.bulk_modulus / 2 * (J - 1) ** 2


Material = Annulus | Nucleus | BonyEndplate
"""Any disc material understood by :class:`spinefem.forms.mixed.MixedFormulation`."""

__all__ = [
    "Annulus",
    "AnnulusSectors",
    "BonyEndplate",
    "FibreCoefficients",
    "Material",
    "Nucleus",
    "fibre_energy_density",
    "jacobian",
]
