"""Finite-rotation rigid coupling: reduced tangent, rigid motion, equilibrium, Newton rate."""

from __future__ import annotations

import numpy as np
import pytest
from core_helpers import three_bodies
from dolfinx import fem, mesh

from spinefem.mechanics import kinematics as kin
from spinefem.mechanics.bodies import FollowerForce
from spinefem.mechanics.coupling import RigidCoupling
from spinefem.mechanics.solver import NewtonSolver, SolverParameters


def _local_random(vec, rng, scale=1.0):
    # the same global random vector whatever the number of ranks
    n = vec.getSize()
    full = rng.normal(size=n) * scale
    lo, hi = vec.getOwnershipRange()
    vec.setArray(full[lo:hi])


def _loaded_case(comm):
    """Three bodies with loads, a prescribed dof, a follower force and a Dirichlet condition,
    at a non-equilibrium state z; returns (coupling, z, bc, rng)."""
    w, F, J, _, b = three_bodies(comm, n=(3, 3, 2))
    b["S1"].fix()
    b["L5"].free()
    b["L4"].free()
    b["L4"].load("ry", 0.3)
    b["L4"].load("rx", -0.2)
    b["L4"].load("ux", 0.1)
    b["L4"].prescribe("rz", 0.02)
    ff = FollowerForce(b["L4"], b["S1"], 0.7, point_a=(0.3, 0.1, 2.5), point_b=(0.1, 0.2, 0.0))
    # a Dirichlet condition on the x = 2 sides (its corner nodes are slaves: the bodies win)
    msh = w.function_space.mesh
    side = mesh.locate_entities_boundary(msh, 2, lambda x: np.isclose(x[0], 2.0))
    Wx = w.function_space.sub(0).sub(0)
    bc = fem.dirichletbc(fem.Constant(msh, 0.01), fem.locate_dofs_topological(Wx, 2, side), Wx)
    c = RigidCoupling(w, F, J, list(b.values()), elements=[ff], bcs=[bc])
    rng = np.random.default_rng(7)
    q = {"S1": np.zeros(6),
         "L5": np.r_[rng.normal(size=3) * 0.03, rng.normal(size=3) * 0.04],
         "L4": np.r_[rng.normal(size=3) * 0.03, rng.normal(size=3) * 0.05]}
    z = c.initial_vector(q)
    dz = c.create_vector()
    _local_random(dz, rng, 0.01)
    z.axpy(1.0, dz)  # a non-equilibrium, non-trivial state of the free dofs
    return c, z, bc, rng


def test_reduced_tangent_matches_central_difference(comm):
    c, z, bc, rng = _loaded_case(comm)
    w = c.w
    r = c.create_vector()
    c.residual(z, r)
    dofs, first_ghost = bc.dof_indices()
    pinned = np.setdiff1d(dofs[:first_ghost], np.concatenate([s.local for s in c._slaves]))
    assert comm.allreduce(pinned.size) > 0
    assert np.allclose(w.x.array[pinned], 0.01)
    K = c.jacobian(z)
    v = c.create_vector()
    _local_random(v, rng)
    Kv = c.create_vector()
    K.mult(v, Kv)
    h = 1e-6
    rp, rm = c.create_vector(), c.create_vector()
    zp = z.copy()
    zp.axpy(h, v)
    c.residual(zp, rp)
    zm = z.copy()
    zm.axpy(-h, v)
    c.residual(zm, rm)
    fd = rp - rm
    fd.scale(1.0 / (2 * h))
    err = (fd - Kv).norm() / Kv.norm()
    assert err < 1e-7, err
    # the body rows alone (where the rotation geometry lives) also agree
    body = slice(c.body_z0, c.body_z0 + c.n_body_dofs)
    lo, hi = fd.getOwnershipRange()
    loc = np.zeros(c.n_z)
    loc[lo:hi] = (fd - Kv).getArray()
    ref = np.zeros(c.n_z)
    ref[lo:hi] = Kv.getArray()
    loc, ref = comm.allreduce(loc), comm.allreduce(ref)
    assert np.linalg.norm(loc[body]) < 1e-7 * np.linalg.norm(ref[body])


def test_matrix_free_action_equals_the_assembled_tangent(comm):
    """apply_jacobian (the form's action through P, the body block, the constraint rows) is the
    product with the assembled K_r, also after residuals elsewhere have moved w."""
    c, z, _, rng = _loaded_case(comm)
    K = c.jacobian(z)
    assert c.constrained_rows  # S1 fixed, L4 rz prescribed: rows alpha_k v_k
    for _ in range(2):
        v = c.create_vector()
        _local_random(v, rng)
        Kv, Av = c.create_vector(), c.create_vector()
        K.mult(v, Kv)
        c.apply_jacobian(v, Av)
        assert (Av - Kv).norm() <= 1e-12 * Kv.norm()
        elsewhere = z.copy()
        elsewhere.axpy(0.1, v)
        c.residual(elsewhere, c.create_vector())  # w now at another state


def _rigid_path(bodies, axis, angle, t, origin):
    n = np.asarray(axis, float) / np.linalg.norm(axis)

    def apply(lam):
        theta = lam * angle * n
        R = kin.rotation_matrix(theta)
        for body in bodies.values():
            c = (R - np.eye(3)) @ (body.reference_point - origin) + lam * np.asarray(t)
            for k in range(3):
                body.prescribe(k, c[k])
                body.prescribe(3 + k, theta[k])

    return apply


def test_rigid_motion_of_the_whole_model_is_stress_free(comm):
    mu = 0.5
    w, F, J, Pi, b = three_bodies(comm, n=(4, 4, 3), mu=mu)
    c = RigidCoupling(w, F, J, list(b.values()))
    axis, angle = np.array([0.3, -0.5, 0.8]), np.radians(25.0)
    t, origin = np.array([1.0, -2.0, 0.5]), np.array([0.5, 0.3, 1.2])
    solver = NewtonSolver(c, SolverParameters(initial_increment=0.5, max_increment=0.5,
                                              atol=1e-13, rtol=1e-14))
    recs = solver.solve_path(_rigid_path(b, axis, angle, t, origin))
    volume = 2 * 4.0 * 3.0 * 1.0
    energy = c.energy(Pi)
    # energy scale: a shear strain of the size of the rotation
    assert abs(energy) < 1e-10 * mu * volume * angle**2, energy
    force_scale, moment_scale = mu * 12.0, mu * 12.0 * 2.5
    for f, m in c.reactions().values():
        assert np.linalg.norm(f) < 1e-10 * force_scale
        assert np.linalg.norm(m) < 1e-10 * moment_scale
    # every node (free ones included) moved rigidly; the pressure vanished
    V, vmap = w.function_space.sub(0).collapse()
    vmap = np.concatenate([np.asarray(m) for m in vmap])
    X = V.tabulate_dof_coordinates()
    R = kin.rotation_matrix(angle * axis / np.linalg.norm(axis))
    u_exact = (X - origin) @ (R - np.eye(3)).T + t
    u = w.x.array[vmap].reshape(-1, 3)
    assert np.abs(u - u_exact).max() < 1e-10
    _, pmap = w.function_space.sub(1).collapse()
    pmap = np.concatenate([np.asarray(m) for m in pmap])
    assert np.abs(w.x.array[pmap]).max() < 1e-10 * mu
    assert recs[-1].load_factor == 1.0


@pytest.fixture
def moment_case(comm):
    w, F, J, _, b = three_bodies(comm, n=(4, 4, 3))
    b["S1"].fix()
    b["L5"].free()
    b["L4"].free()
    ff = FollowerForce(b["L4"], b["S1"], 0.0)
    c = RigidCoupling(w, F, J, list(b.values()), elements=[ff])

    def apply(lam):
        b["L4"].load("ry", 2.0 * lam)
        b["L4"].load("rx", 0.5 * lam)
        b["L4"].load("uz", -0.3 * lam)
        ff.magnitude = 1.0 * lam

    return c, apply


def test_moment_control_equilibrium_and_quadratic_convergence(moment_case):
    c, apply = moment_case
    solver = NewtonSolver(c, SolverParameters(initial_increment=0.5, max_increment=0.5,
                                              rtol=1e-12, atol=1e-13))
    recs = solver.solve_path(apply)
    last = recs[-1]
    # applied moment on L4 about its reference point, reaction at S1 about its own: the follower
    # force pair is collinear, so M_applied + M_S1 + (x_L4 - x_S1) x F_L4 = 0 with F_L4 = (0,0,-0.3)
    x4 = c.bodies[2].reference_point + last.translations["L4"]
    x1 = c.bodies[0].reference_point + last.translations["S1"]
    M_app = np.array([0.5, 2.0, 0.0])
    F_app = np.array([0.0, 0.0, -0.3])
    total = M_app + last.reaction_moments["S1"] + np.cross(x4 - x1, F_app)
    assert np.linalg.norm(total) < 1e-6 * np.linalg.norm(M_app)
    assert np.linalg.norm(last.reaction_forces["S1"] + F_app) < 1e-6
    # free and loaded dofs are in equilibrium
    for name in ("L5", "L4"):
        assert np.linalg.norm(last.generalized_residuals[name]) < 1e-9
    # quadratic convergence at the end of each increment, above the round-off floor
    rates = []
    for rec in recs:
        e = [x for x in rec.residual_norms if x > 1e-13 * max(rec.residual_norms)]
        if len(e) >= 3:
            rates.append(np.log(e[-1] / e[-2]) / np.log(e[-2] / e[-3]))
    assert rates, [rec.residual_norms for rec in recs]
    assert min(rates) > 1.8, rates
    assert max(rec.iterations for rec in recs) <= 6
    # a real rotation happened (about 4.7 deg of flexion on L4)
    assert np.degrees(last.rotations["L4"][1]) > 3.0


def test_sequential_ptap_algorithm_gives_petsc_default_product(comm):
    """The PtAP algorithm chosen on one rank (coupling.SEQUENTIAL_PTAP) computes the same
    P^T K P as PETSc's default, and leaves no option behind."""
    from petsc4py import PETSc

    c, z, _, _ = _loaded_case(comm)
    c.jacobian(z)
    assert not PETSc.Options().hasName("matptap_via")
    ref = c._K.ptap(c.P)  # PETSc's default algorithm
    diff = ref.copy()
    diff.axpy(-1.0, c._Kr_ptap, structure=PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
    assert diff.norm() <= 1e-13 * ref.norm()
