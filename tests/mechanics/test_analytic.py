"""Small-load limit: a nu = 0 circular cylinder between two rigid plates, torsion and bending.

Length L = 8 = 4 diameters, radius 1, E = 1000 MPa, G = E/2. Saint Venant-Kirchhoff with a tiny
load is linear elastic. With nu = 0 and rigid plates the exact fields are warping-free torsion
(u = alpha z e_z x X, bilinear) and pure bending (u_x = -kappa z^2/2, u_z = kappa x z, quadratic),
so Q2 elements represent them exactly and the only error is the polygonal cross-section:

    torsion  T = G J theta / L,  J = pi R^4 / 2     (rotation control, reaction read out)
    bending  M = E I theta / L,  I = pi R^4 / 4     (moment control, rotation read out)

Checked against the circle within 2 % and against the discrete section's J_h = int (x^2 + y^2) dA,
I_h = int x^2 dA (exact quadrature of the mesh's top face) within 1e-4.
"""

from __future__ import annotations

from mpi4py import MPI

import numpy as np
import pytest
import ufl
from core_helpers import cylinder, saint_venant
from dolfinx import fem

from spinefem.mechanics.bodies import RigidBody
from spinefem.mechanics.coupling import RigidCoupling
from spinefem.mechanics.solver import NewtonSolver, SolverParameters

R, L, E = 1.0, 8.0, 1000.0
G = E / 2


def _setup(comm, n_section, n_length, degree):
    msh, ft = cylinder(comm, R, L, n_section, n_length)
    u, F, J, _ = saint_venant(msh, E=E, nu=0.0, degree=degree)
    bottom = RigidBody("bottom", (0, 0, 0), ft, (1,))
    top = RigidBody("top", (0, 0, L), ft, (2,))
    bottom.fix()
    top.free()
    c = RigidCoupling(u, F, J, [bottom, top])
    x = ufl.SpatialCoordinate(msh)
    ds = ufl.Measure("ds", domain=msh, subdomain_data=ft)
    Jh = comm.allreduce(fem.assemble_scalar(fem.form((x[0] ** 2 + x[1] ** 2) * ds(2))), MPI.SUM)
    Ih = comm.allreduce(fem.assemble_scalar(fem.form(x[0] ** 2 * ds(2))), MPI.SUM)
    return c, top, Jh, Ih


def _solver(c):
    return NewtonSolver(c, SolverParameters(initial_increment=1.0, max_increment=1.0,
                                            rtol=1e-10, atol=1e-12))


@pytest.fixture(scope="module")
def q2_cylinder():
    return _setup(MPI.COMM_WORLD, 12, 4, 2)


def test_torsion_rotation_control(q2_cylinder):
    c, top, Jh, _ = q2_cylinder
    theta = 1e-4
    top.free()
    c.reset()
    rec = _solver(c).solve_path(lambda lam: top.prescribe("rz", theta * lam))[-1]
    T = rec.reaction_moments["top"][2]
    assert abs(T / (G * np.pi * R**4 / 2 * theta / L) - 1) < 0.02
    assert abs(T / (G * Jh * theta / L) - 1) < 1e-4
    # the other five top dofs are free and in equilibrium; the bottom carries -T
    assert np.linalg.norm(rec.generalized_residuals["top"][[0, 1, 2, 3, 4]]) < 1e-9 * abs(T)
    assert abs(rec.reaction_moments["bottom"][2] + T) < 1e-6 * abs(T)


def test_bending_moment_control(q2_cylinder):
    c, top, _, Ih = q2_cylinder
    M = 1.0  # N*mm, a rotation of about 1e-5 rad
    top.free()
    c.reset()
    rec = _solver(c).solve_path(lambda lam: top.load("ry", M * lam))[-1]
    theta = rec.rotations["top"][1]
    assert abs(E * np.pi * R**4 / 4 * theta / L / M - 1) < 0.02
    assert abs(E * Ih * theta / L / M - 1) < 1e-4
    # equilibrium: the applied moment equals minus the reaction at the fixed plate
    assert np.allclose(rec.reaction_moments["bottom"], [0.0, -M, 0.0], atol=1e-6 * M)
    assert np.linalg.norm(rec.reaction_forces["bottom"]) < 1e-8


def test_torsion_q1(comm):
    # Q1 (the model's element) also represents torsion exactly along the axis
    c, top, Jh, _ = _setup(comm, 12, 8, 1)
    theta = 1e-4
    rec = _solver(c).solve_path(lambda lam: top.prescribe("rz", theta * lam))[-1]
    T = rec.reaction_moments["top"][2]
    assert abs(T / (G * np.pi * R**4 / 2 * theta / L) - 1) < 0.02
    assert abs(T / (G * Jh * theta / L) - 1) < 2e-3
