"""Material energies at a point (UFL only, no mesh) against closed forms worked out here."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import ufl
from ufl.algorithms import expand_derivatives

from spinefem.errors import InputError
from spinefem.forms import Annulus, AnnulusSectors, BonyEndplate, FibreCoefficients, Nucleus
from spinefem.forms.mixed import mixed_density

E1, E2, E3 = (ufl.as_vector(v) for v in np.eye(3).tolist())


def variable(F: np.ndarray):
    return ufl.variable(ufl.as_matrix(np.asarray(F, dtype=float).tolist()))


def value(expr) -> float:
    return float(expr)


def piola(W, F) -> np.ndarray:
    """First Piola stress P = dW/dF, evaluated component by component."""
    P = expand_derivatives(ufl.diff(W, F))
    return np.array([[float(P[i, j]) for j in range(3)] for i in range(3)])


def yeoh(c, x):
    """W(x) = c1 x + c2 x^2 + c3 x^3 and W'(x)."""
    c1, c2, c3 = c
    return c1 * x + c2 * x**2 + c3 * x**3, c1 + 2 * c2 * x + 3 * c3 * x**2


@pytest.mark.parametrize("lam", [0.8, 1.0, 1.25])
def test_matrix_incompressible_uniaxial_stretch(lam):
    # F = diag(l, l^-1/2, l^-1/2), J = 1, I1b = l^2 + 2/l, x = I1b - 3.
    # dI1b/dF = J^(-2/3) (2 F - 2/3 I1 F^-T), so at J = 1
    #   P11 = W'(x) 4/3 (l - l^-2),   P22 = P33 = W'(x) (2 l^-1/2 - 2/3 (l^2 + 2/l) l^1/2).
    # With the Lagrange multiplier p making P22 + p J F^-T_22 = 0 (free lateral faces),
    #   p = -P22 l^-1/2 and the uniaxial nominal stress is P11 + p / l = 2 W'(x) (l - l^-2).
    mat = Annulus()
    F = variable(np.diag([lam, lam**-0.5, lam**-0.5]))
    x = lam**2 + 2 / lam - 3
    W, dW = yeoh((mat.c1, mat.c2, mat.c3), x)
    assert value(mat.matrix_energy(F)) == pytest.approx(W, abs=1e-14)
    # with a1 = 0 the annulus energy is its matrix energy
    assert value(mat.strain_energy(F, E1, E2, a1=0.0, a2=1.0)) == pytest.approx(W, abs=1e-14)
    P = piola(mat.matrix_energy(F), F)
    P11 = dW * 4 / 3 * (lam - lam**-2)
    P22 = dW * (2 * lam**-0.5 - 2 / 3 * (lam**2 + 2 / lam) * lam**0.5)
    np.testing.assert_allclose(P, np.diag([P11, P22, P22]), atol=1e-13)
    p = -P22 * lam**-0.5
    mat0 = dataclasses.replace(mat, sectors=AnnulusSectors.uniform(0.0, 1.0))
    P_total = piola(mixed_density(mat0, F, p, fibre_1=E2, fibre_2=E3), F)
    np.testing.assert_allclose(P_total, np.diag([2 * dW * (lam - lam**-2), 0, 0]), atol=1e-13)


def test_matrix_simple_shear():
    # F = I + g e1 (x) e2, J = 1, I1 = 3 + g^2, x = g^2: W = c1 g^2 + c2 g^4 + c3 g^6.
    # F^-T = I - g e2 (x) e1, so P = W'(x) (2F - 2/3 (3 + g^2) F^-T):
    #   P12 = 2 g W',  P21 = 2/3 g (3 + g^2) W',  P11 = P22 = -2/3 g^2 W',  P33 = P11,
    # and the Cauchy shear stress sigma12 = (P F^T)_12 = P12 = 2 g W'(g^2).
    g = 0.3
    mat = Annulus()
    F = variable(np.array([[1, g, 0], [0, 1, 0], [0, 0, 1]]))
    W, dW = yeoh((mat.c1, mat.c2, mat.c3), g**2)
    assert value(mat.matrix_energy(F)) == pytest.approx(W, abs=1e-15)
    P = piola(mat.matrix_energy(F), F)
    I1 = 3 + g**2
    expected = dW * (2 * np.array([[1, g, 0], [0, 1, 0], [0, 0, 1]])
                     - 2 / 3 * I1 * np.array([[1, 0, 0], [-g, 1, 0], [0, 0, 1]]))
    assert P[0, 1] == pytest.approx(2 * g * dW, abs=1e-14)
    assert P[1, 0] == pytest.approx(2 / 3 * g * I1 * dW, abs=1e-14)
    assert P[0, 0] == pytest.approx(-2 / 3 * g**2 * dW, abs=1e-14)
    np.testing.assert_allclose(P, expected, atol=1e-14)
    sigma = P @ np.array([[1, g, 0], [0, 1, 0], [0, 0, 1]]).T
    assert sigma[0, 1] == pytest.approx(2 * g * dW, abs=1e-14)
    assert sigma[0, 1] == pytest.approx(sigma[1, 0], abs=1e-14)


@pytest.mark.parametrize("lam", [0.9, 0.99, 1.0, 1.01, 1.1])
def test_fibre_family_switches_on_across_stretch_one(lam):
    # Matrix off (c = 0), lateral sector (a1 = 0.65 MPa, a2 = 7.8). Fibre 1 along e1, fibre 2
    # along e2, F = diag(l, l^-1/2, l^-1/2) (J = 1, so full and isochoric invariants agree):
    #   I4 = l^2 (stretched when l > 1),  I6 = 1/l (stretched when l < 1).
    #   W = a1/(2 a2) {[exp(a2 (I4-1)^2) - 1] [l > 1] + [exp(a2 (I6-1)^2) - 1] [l < 1]}.
    # Full invariants: dW/dF11 = a1 (I4-1) exp(a2 (I4-1)^2) 2 l [l > 1] (zero below l = 1),
    #                  dW/dF22 = a1 (I6-1) exp(a2 (I6-1)^2) 2 l^-1/2 [l < 1].
    a1, a2 = 0.65, 7.8
    F = variable(np.diag([lam, lam**-0.5, lam**-0.5]))
    I4, I6 = lam**2, 1 / lam
    W = a1 / (2 * a2) * ((math.exp(a2 * (I4 - 1) ** 2) - 1) * (lam > 1)
                         + (math.exp(a2 * (I6 - 1) ** 2) - 1) * (lam < 1))
    for iso in (True, False):
        mat = Annulus(c1=0.0, c2=0.0, c3=0.0, isochoric_fibres=iso)
        assert value(mat.strain_energy(F, E1, E2, sector="lateral")) == pytest.approx(
            W, rel=1e-13, abs=1e-16)
    mat = Annulus(c1=0.0, c2=0.0, c3=0.0, isochoric_fibres=False)
    P = piola(mat.strain_energy(F, E1, E2, sector="lateral"), F)
    P11 = a1 * (I4 - 1) * math.exp(a2 * (I4 - 1) ** 2) * 2 * lam * (lam > 1)
    P22 = a1 * (I6 - 1) * math.exp(a2 * (I6 - 1) ** 2) * 2 * lam**-0.5 * (lam < 1)
    np.testing.assert_allclose(P, np.diag([P11, P22, 0.0]), atol=1e-14)
    if lam < 1:  # fibre 1 compressed: it carries nothing
        assert P11 == 0.0 and abs(P[0, 0]) < 1e-15


def test_isochoric_fibre_invariant_uses_the_isochoric_stretch():
    # F = 1.1 I: J = 1.331, I4 = 1.21 but I4b = J^(-2/3) I4 = 1, so the isochoric fibre is off.
    F = variable(1.1 * np.eye(3))
    iso = Annulus(c1=0.0, c2=0.0, c3=0.0)
    full = dataclasses.replace(iso, isochoric_fibres=False)
    assert value(iso.strain_energy(F, E1, E2)) == pytest.approx(0.0, abs=1e-14)
    a1, a2 = 1.20, 14.4  # anterior (the default sector)
    expected = 2 * a1 / (2 * a2) * (math.exp(a2 * 0.21**2) - 1)
    assert value(full.strain_energy(F, E1, E2)) == pytest.approx(expected, rel=1e-13)


def neo_hooke_cauchy(F, C10, D1):
    """sigma = 2 C10 / J dev(Bb) + 2/D1 (J - 1) I,  Bb = J^(-2/3) F F^T (ABAQUS Neo-Hooke)."""
    J = np.linalg.det(F)
    Bb = J ** (-2 / 3) * F @ F.T
    return 2 * C10 / J * (Bb - np.trace(Bb) / 3 * np.eye(3)) + 2 / D1 * (J - 1) * np.eye(3)


def test_neo_hookean_with_bulk_term():
    # W + U = C10 (I1b - 3) + (J - 1)^2 / D1, P = J sigma F^-T with sigma above. The mixed
    # density at its stationary pressure p = kappa (J - 1), kappa = 2/D1, gives the same P.
    Fn = np.array([[1.1, 0.1, 0.0], [0.0, 0.95, 0.05], [0.02, 0.0, 1.05]])
    mat = Nucleus()
    F = variable(Fn)
    J = np.linalg.det(Fn)
    I1b = J ** (-2 / 3) * np.trace(Fn.T @ Fn)
    total = mat.strain_energy(F) + mat.volumetric_energy(ufl.det(F))
    assert value(total) == pytest.approx(mat.C10 * (I1b - 3) + (J - 1) ** 2 / mat.D1, rel=1e-13)
    P_closed = J * neo_hooke_cauchy(Fn, mat.C10, mat.D1) @ np.linalg.inv(Fn).T
    np.testing.assert_allclose(piola(total, F), P_closed, rtol=1e-12, atol=1e-14)
    assert mat.bulk_modulus == pytest.approx(2 / 0.16667)
    p = mat.bulk_modulus * (J - 1)
    np.testing.assert_allclose(piola(mixed_density(mat, F, p), F), P_closed, atol=1e-13)
    # stationarity in p: d psi/dp = J - 1 - p/kappa = 0 there
    pv = ufl.variable(ufl.as_ufl(p))
    dpsi_dp = expand_derivatives(ufl.diff(mixed_density(mat, F, pv), pv))
    assert value(dpsi_dp) == pytest.approx(0.0, abs=1e-14)


def test_free_swelling_is_stress_free_at_a_point():
    # F = g I with g = 1 + alpha dT: F_e = I, J_e = 1, so psi = 0, P = 0 at p = 0 and
    # d psi/dp = J - g^3 = 0.
    mat = Nucleus()
    dT = 0.1
    g = 1 + mat.alpha * dT
    F = variable(g * np.eye(3))
    pv = ufl.variable(ufl.as_ufl(0.0))
    psi = mixed_density(mat, F, pv, dT=dT)
    assert value(psi) == pytest.approx(0.0, abs=1e-14)
    np.testing.assert_allclose(piola(psi, F), 0.0, atol=1e-14)
    assert value(expand_derivatives(ufl.diff(psi, pv))) == pytest.approx(0.0, abs=1e-14)


def test_endplate_is_linear_elastic_at_small_strain():
    # P(I + e H) = lambda tr(eps) I + 2 mu eps + O(e^2), eps = sym(e H),
    # lambda = E nu / ((1 + nu)(1 - 2 nu)), mu = E / (2 (1 + nu)).
    mat = BonyEndplate()
    E, nu = mat.E, mat.nu
    lam, mu = E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))
    H = np.random.default_rng(4).uniform(-1, 1, (3, 3))
    e = 1e-6
    F = variable(np.eye(3) + e * H)
    P = piola(mat.strain_energy(F) + mat.volumetric_energy(ufl.det(F)), F)
    eps = e * (H + H.T) / 2
    linear = lam * np.trace(eps) * np.eye(3) + 2 * mu * eps
    assert np.abs(P - linear).max() < 1e-5 * np.abs(linear).max()
    assert mat.bulk_modulus == pytest.approx(E / (3 * (1 - 2 * nu)))


def test_defaults_are_the_seed_paper_table_1():
    a = Annulus()
    assert (a.c1, a.c2, a.c3) == (0.015, -0.019, 0.041)
    table = {"anterior": (1.20, 14.4), "antero_lateral": (0.85, 10.2), "lateral": (0.65, 7.8),
             "postero_lateral": (0.82, 9.84), "posterior": (0.85, 10.2)}
    for name, (a1, a2) in table.items():
        assert (a.sectors[name].a1, a.sectors[name].a2) == (a1, a2)
    assert a.isochoric_fibres is True
    n = Nucleus()
    assert (n.C10, n.D1, n.alpha) == (0.06, 0.16667, 0.5)
    b = BonyEndplate()
    assert (b.E, b.nu) == (1000.0, 0.3)
    for cls in (Annulus, Nucleus, BonyEndplate, FibreCoefficients, AnnulusSectors):
        for f in dataclasses.fields(cls):
            assert {"unit", "source"} <= set(f.metadata), (cls, f.name)
            if not dataclasses.is_dataclass(f.default):  # a nested set checks its own fields
                assert "bounds" in f.metadata or "choices" in f.metadata, (cls, f.name)


@pytest.mark.parametrize(("make", "name"), [
    (lambda: Nucleus(C10=-0.1), "C10"),
    (lambda: Nucleus(D1=float("nan")), "D1"),
    (lambda: BonyEndplate(nu=0.5), "nu"),
    (lambda: BonyEndplate(E=0.0), "E"),
    (lambda: FibreCoefficients(a2=0.0), "a2"),
    (lambda: Annulus(c1=-1.0), "c1"),
    (lambda: Annulus(isochoric_fibres=1), "isochoric_fibres"),
    (lambda: Annulus(sectors=3), "sectors"),
])
def test_bad_parameters_raise_one_line_input_errors(make, name):
    with pytest.raises(InputError) as err:
        make()
    msg = str(err.value)
    assert name in msg and "\n" not in msg
