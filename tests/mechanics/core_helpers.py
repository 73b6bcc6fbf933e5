"""Small meshes and materials for the rigid-coupling verification tests (not library code).

- :func:`stacked_boxes`: separate hexahedral blocks stacked along z (one "disc" per block), facet
  tags 2k+1 (bottom) and 2k+2 (top) of block k.
- :func:`cylinder`: a hexahedral circular cylinder (square-to-disc map of a structured grid), facet
  tags 1 (bottom, z = 0) and 2 (top, z = length).
- :func:`neo_hookean_mixed`: Q1/P0 displacement-pressure neo-Hookean problem,
  Pi = int mu/2 (J^(-2/3) I1 - 3) + p (J - 1) - p^2 / (2 kappa) dx.
- :func:`saint_venant`: pure-displacement Saint Venant-Kirchhoff problem,
  Pi = int lambda/2 tr(E)^2 + mu tr(E^2) dx, E = (F^T F - I)/2 (linear elastic at small strain).
"""

from __future__ import annotations

import math

from mpi4py import MPI

import basix.ufl
import numpy as np
import ufl
from dolfinx import fem, mesh

_HEX = ufl.Mesh(basix.ufl.element("Lagrange", "hexahedron", 1, shape=(3,)))


def _grid(nx, ny, nz, x0, x1):
    """Nodes (lexicographic) and hex cells (dolfinx tensor-product vertex order) of a grid."""
    xs = [np.linspace(x0[d], x1[d], n + 1) for d, n in enumerate((nx, ny, nz))]
    Z, Y, X = np.meshgrid(xs[2], xs[1], xs[0], indexing="ij")
    pts = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])

    def nid(i, j, k):
        return (k * (ny + 1) + j) * (nx + 1) + i

    k, j, i = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
    i, j, k = i.ravel(), j.ravel(), k.ravel()
    cells = np.column_stack([nid(i, j, k), nid(i + 1, j, k), nid(i, j + 1, k),
                             nid(i + 1, j + 1, k), nid(i, j, k + 1), nid(i + 1, j, k + 1),
                             nid(i, j + 1, k + 1), nid(i + 1, j + 1, k + 1)])
    return pts, cells


def _tag_planes(msh, planes):
    fdim = msh.topology.dim - 1
    idx, val = [], []
    for tag, z in planes:
        f = mesh.locate_entities_boundary(msh, fdim, lambda x, z=z: np.isclose(x[2], z))
        idx.append(f)
        val.append(np.full(f.size, tag, dtype=np.int32))
    idx, val = np.concatenate(idx), np.concatenate(val)
    order = np.argsort(idx)
    return mesh.meshtags(msh, fdim, idx[order].astype(np.int32), val[order])


def stacked_boxes(comm: MPI.Comm, n=(3, 3, 2), size=(4.0, 3.0), blocks=((0.0, 1.0),)):
    """Blocks [-a/2, a/2] x [-b/2, b/2] x [z0, z1], not sharing nodes; returns (mesh, tags)."""
    pts, cells = [], []
    off = 0
    for z0, z1 in blocks:
        p, c = _grid(*n, (-size[0] / 2, -size[1] / 2, z0), (size[0] / 2, size[1] / 2, z1))
        pts.append(p)
        cells.append(c + off)
        off += p.shape[0]
    if comm.rank == 0:
        x, cl = np.vstack(pts), np.vstack(cells).astype(np.int64)
    else:
        x, cl = np.zeros((0, 3)), np.zeros((0, 8), dtype=np.int64)
    msh = mesh.create_mesh(comm, cl, _HEX, x)
    planes = []
    for k, (z0, z1) in enumerate(blocks):
        planes += [(2 * k + 1, z0), (2 * k + 2, z1)]
    return msh, _tag_planes(msh, planes)


def cylinder(comm: MPI.Comm, radius=1.0, length=8.0, n_section=8, n_length=8):
    """Circular cylinder of radius R along z in [0, length]; returns (mesh, tags)."""
    if comm.rank == 0:
        p, c = _grid(n_section, n_section, n_length, (-1, -1, 0), (1, 1, length))
        x, y = p[:, 0].copy(), p[:, 1].copy()
        p[:, 0] = radius * x * np.sqrt(1 - y**2 / 2)
        p[:, 1] = radius * y * np.sqrt(1 - x**2 / 2)
        x, cl = p, c.astype(np.int64)
    else:
        x, cl = np.zeros((0, 3)), np.zeros((0, 8), dtype=np.int64)
    msh = mesh.create_mesh(comm, cl, _HEX, x)
    return msh, _tag_planes(msh, [(1, 0.0), (2, length)])


def neo_hookean_mixed(msh, mu=0.5, kappa=50.0):
    """Return (w, F, J, Pi) for the Q1/P0 mixed neo-Hookean problem."""
    Ue = basix.ufl.element("Lagrange", "hexahedron", 1, shape=(3,))
    Pe = basix.ufl.element("DG", "hexahedron", 0)
    W = fem.functionspace(msh, basix.ufl.mixed_element([Ue, Pe]))
    w = fem.Function(W)
    u, p = ufl.split(w)
    Fd = ufl.Identity(3) + ufl.grad(u)
    J = ufl.det(Fd)
    I1 = ufl.tr(Fd.T * Fd)
    psi = mu / 2 * (J ** (-2.0 / 3.0) * I1 - 3) + p * (J - 1)
    if not math.isinf(kappa):  # kappa = inf: incompressible, J = 1 a constraint
        psi = psi - p**2 / (2 * kappa)
    dx = ufl.dx(metadata={"quadrature_degree": 2})
    Pi = psi * dx
    F = ufl.derivative(Pi, w, ufl.TestFunction(W))
    return w, F, ufl.derivative(F, w, ufl.TrialFunction(W)), Pi


def saint_venant(msh, E=1000.0, nu=0.0, degree=2):
    """Return (u, F, J, Pi) for the Saint Venant-Kirchhoff problem with Lagrange degree p."""
    V = fem.functionspace(msh, ("Lagrange", degree, (3,)))
    u = fem.Function(V)
    lam = E * nu / ((1 + nu) * (1 - 2 * nu))
    mu = E / (2 * (1 + nu))
    Fd = ufl.Identity(3) + ufl.grad(u)
    Eg = 0.5 * (Fd.T * Fd - ufl.Identity(3))
    psi = lam / 2 * ufl.tr(Eg) ** 2 + mu * ufl.inner(Eg, Eg)
    Pi = psi * ufl.dx(metadata={"quadrature_degree": 2 * degree})
    F = ufl.derivative(Pi, u, ufl.TestFunction(V))
    return u, F, ufl.derivative(F, u, ufl.TrialFunction(V)), Pi


def three_bodies(comm: MPI.Comm, n=(4, 4, 3), mu=0.5, kappa=50.0):
    """Two neo-Hookean "discs" between rigid S1 (bottom), L5 (middle) and L4 (top).

    Disc 1 occupies z in [0, 1] and disc 2 z in [1.5, 2.5], cross-section 4 x 3 (mm). Returns
    (w, F, J, Pi, bodies) with bodies = {"S1", "L5", "L4"}, all dofs fixed.
    """
    from spinefem.mechanics.bodies import RigidBody

    msh, ft = stacked_boxes(comm, n=n, size=(4.0, 3.0), blocks=((0.0, 1.0), (1.5, 2.5)))
    w, F, J, Pi = neo_hookean_mixed(msh, mu=mu, kappa=kappa)
    bodies = {
        "S1": RigidBody("S1", (0.1, -0.2, -0.5), ft, (1,)),
        "L5": RigidBody("L5", (0.0, 0.1, 1.25), ft, (2, 3)),
        "L4": RigidBody("L4", (-0.1, 0.0, 3.0), ft, (4,)),
    }
    return w, F, J, Pi, bodies
