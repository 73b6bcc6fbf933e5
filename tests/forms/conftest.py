"""Small meshes for the forms tests: tagged unit cubes and a gmsh hexahedral annular ring."""

from __future__ import annotations

import math

from mpi4py import MPI

import dolfinx
import gmsh
import numpy as np
import pytest


def tag_cells(mesh, rule) -> dolfinx.mesh.MeshTags:
    """Tag every local cell with rule(midpoints) -> int array."""
    imap = mesh.topology.index_map(3)
    cells = np.arange(imap.size_local + imap.num_ghosts, dtype=np.int32)
    mid = dolfinx.mesh.compute_midpoints(mesh, 3, cells)
    return dolfinx.mesh.meshtags(mesh, 3, cells, np.asarray(rule(mid), dtype=np.int32))


def hex_cube(n: int = 2) -> dolfinx.mesh.Mesh:
    return dolfinx.mesh.create_unit_cube(MPI.COMM_WORLD, n, n, n, dolfinx.mesh.CellType.hexahedron)


def _ring_curves(geo, radii, aspect):
    """The ring points (four per radius), their arcs and the radial lines between rings."""
    centre = geo.addPoint(0, 0, 0)
    angles = [0.5 * math.pi * k for k in range(4)]
    pts = [[geo.addPoint(r * math.cos(t), r / aspect * math.sin(t), 0) for t in angles]
           for r in radii]
    arcs = []
    for ring in pts:
        if aspect == 1.0:
            arcs.append([geo.addCircleArc(ring[k], centre, ring[(k + 1) % 4])
                         for k in range(4)])
        else:
            arcs.append([geo.addEllipseArc(ring[k], centre, ring[0], ring[(k + 1) % 4])
                         for k in range(4)])
    radial = [[geo.addLine(pts[j][k], pts[j + 1][k]) for k in range(4)]
              for j in range(len(radii) - 1)]
    return arcs, radial


def _ring_layers(geo, arcs, radial):
    """The four quarter surfaces of each layer between consecutive rings."""
    layers = []
    for j in range(len(radial)):
        surfs = []
        for k in range(4):
            loop = geo.addCurveLoop([arcs[j][k], radial[j][(k + 1) % 4],
                                     -arcs[j + 1][k], -radial[j][k]])
            surfs.append(geo.addPlaneSurface([loop]))
        layers.append(surfs)
    return layers


def _ring_transfinite(geo, arcs, radial, layers, n_circ, n_rad):
    """Structured quadrilaterals: n_circ divisions per quarter arc, n_rad per radial line."""
    for ring in arcs:
        for c in ring:
            geo.mesh.setTransfiniteCurve(c, n_circ + 1)
    for lines in radial:
        for c in lines:
            geo.mesh.setTransfiniteCurve(c, n_rad + 1)
    for surfs in layers:
        for s in surfs:
            geo.mesh.setTransfiniteSurface(s)
            geo.mesh.setRecombine(2, s)


def _ring_extrude(geo, layers, height, n_z):
    """Extrude every layer by ``height``: volumes per layer, lateral faces per ring surface."""
    ring_faces = {j: [] for j in range(len(layers) + 1)}
    volumes = {j: [] for j in range(len(layers))}
    for j, surfs in enumerate(layers):
        for s in surfs:
            out = geo.extrude([(2, s)], 0, 0, height, numElements=[n_z], recombine=True)
            volumes[j].append(out[1][1])
            # lateral faces follow the loop: inner arc, radial, outer arc, radial
            if j == 0:
                ring_faces[0].append(out[2][1])
            ring_faces[j + 1].append(out[4][1])
    return volumes, ring_faces


def ring_mesh(radii, height=6.0, n_circ=8, n_rad=4, n_z=2, aspect=1.0):
    """Hexahedral concentric elliptic rings between semi-axes (r, r/aspect), r in ``radii``.

    Volume tag k+1 for the layer between radii[k] and radii[k+1]; surface tag k+1 for the
    ring surface at radii[k]; x-semi-axis r, y-semi-axis r/aspect (aspect >= 1). Built on rank 0.
    """
    comm = MPI.COMM_WORLD
    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    if comm.rank == 0:
        gmsh.model.add("ring")
        geo = gmsh.model.geo
        arcs, radial = _ring_curves(geo, radii, aspect)
        layers = _ring_layers(geo, arcs, radial)
        _ring_transfinite(geo, arcs, radial, layers, n_circ, n_rad)
        volumes, ring_faces = _ring_extrude(geo, layers, height, n_z)
        geo.synchronize()
        for j, vols in volumes.items():
            gmsh.model.addPhysicalGroup(3, vols, j + 1)
        for j, faces in ring_faces.items():
            gmsh.model.addPhysicalGroup(2, faces, j + 1)
        gmsh.model.mesh.generate(3)
    data = dolfinx.io.gmsh.model_to_mesh(gmsh.model, comm, 0, gdim=3)
    gmsh.finalize()
    return data


@pytest.fixture(scope="session")
def circular_ring():
    """Annulus 10 < r < 20 mm (one layer): volume tag 1, inner face tag 1, outer face tag 2."""
    return ring_mesh([10.0, 20.0], n_circ=8, n_rad=6)


@pytest.fixture(scope="session")
def nucleus_and_ring():
    """Nucleus layer 5 < r < 10 (tag 1) inside annulus 10 < r < 20 (tag 2); faces 1, 2, 3."""
    return ring_mesh([5.0, 10.0, 20.0], n_circ=8, n_rad=4)


@pytest.fixture(scope="session")
def elliptic_ring():
    """Elliptic annulus: x-semi-axes 12 (inner) and 24 (outer), aspect 1.5; faces 1, 2."""
    return ring_mesh([12.0, 24.0], n_circ=10, n_rad=6, aspect=1.5)


def random_state(W, seed: int, amplitudes=(1.0, 1.0)) -> np.ndarray:
    """Seeded random values on the local (owned + ghost) dofs of a mixed space ``W``.

    Values are drawn per global dof, so every rank sees the same field whatever the partition;
    displacement and pressure dofs are scaled by ``amplitudes``.
    """
    imap, bs = W.dofmap.index_map, W.dofmap.index_map_bs
    n_local = imap.size_local + imap.num_ghosts
    glob = imap.local_to_global(np.arange(n_local, dtype=np.int32))
    values = np.random.default_rng(seed).uniform(-1, 1, imap.size_global * bs)
    local = values[(glob[:, None] * bs + np.arange(bs)).ravel()]
    scale = np.empty_like(local)
    for i, amp in enumerate(amplitudes):
        scale[W.sub(i).collapse()[1]] = amp
    return local * scale


def halves(mesh) -> dolfinx.mesh.MeshTags:
    """Tag 1 for x < 1/2, tag 2 for x > 1/2."""
    return tag_cells(mesh, lambda m: np.where(m[:, 0] < 0.5, 1, 2))


def solve(mf, bcs, residual=None, rtol=1e-13, atol=1e-11):
    """Newton (PETSc SNES, MUMPS LU) on the formulation's residual; asserts convergence."""
    import dolfinx.fem.petsc

    problem = dolfinx.fem.petsc.NonlinearProblem(
        mf.residual if residual is None else residual, mf.w, bcs=bcs, J=mf.jacobian,
        petsc_options_prefix=f"forms_test_{id(mf)}_",
        petsc_options={"snes_type": "newtonls", "snes_linesearch_type": "basic",
                       "snes_rtol": rtol, "snes_atol": atol, "snes_stol": 0.0,
                       "snes_max_it": 30, "ksp_type": "preonly", "pc_type": "lu",
                       "pc_factor_mat_solver_type": "mumps"})
    problem.solve()
    reason = problem.solver.getConvergedReason()
    its = problem.solver.getIterationNumber()
    assert reason > 0, f"SNES diverged ({reason}) after {its} iterations"
    return its


def displacement_bc(mf, facets, values):
    """Dirichlet condition u = values(x) on the dofs of ``facets`` (all components)."""
    V, _ = mf.W.sub(0).collapse()
    g = dolfinx.fem.Function(V)
    g.interpolate(values)
    dofs = dolfinx.fem.locate_dofs_topological((mf.W.sub(0), V), 2, facets)
    return dolfinx.fem.dirichletbc(g, dofs, mf.W.sub(0))


def component_bc(mf, facets, i):
    """Dirichlet condition u_i = 0 on ``facets``."""
    Wi = mf.W.sub(0).sub(i)
    V, _ = Wi.collapse()
    g = dolfinx.fem.Function(V)
    dofs = dolfinx.fem.locate_dofs_topological((Wi, V), 2, facets)
    return dolfinx.fem.dirichletbc(g, dofs, Wi)


def boundary_facets(mesh, marker):
    mesh.topology.create_connectivity(2, 3)
    return dolfinx.mesh.locate_entities_boundary(mesh, 2, marker)
