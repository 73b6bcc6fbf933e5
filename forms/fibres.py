"""Annulus fibre field: Laplace radial coordinate, circumferential direction, two fibre families.

Fibres lie at +-alpha from the transverse plane, in the circumferential-axial plane:

    -div grad s = 0 in the annulus,  s = 1 on the nucleus boundary, s = 0 on the outer surface,
    c = normalise(axis x (-grad s))          (circumferential, tangent to the level sets of s,
                                              perpendicular to the disc axis),
    alpha(s) = alpha_outer + (alpha_inner - alpha_outer) s     (degrees, linear in s),
    fibre_1 = cos(alpha) c + sin(alpha) axis,  fibre_2 = cos(alpha) c - sin(alpha) axis.

Representation: every field is a nodal (P1 Lagrange) Function on the mesh, so s, alpha and the
fibre angle are exact on the two boundary surfaces; grad s at a node is the average, over the
annulus cells around it, of each cell's gradient evaluated at the node (normal to the surface
on the boundary surfaces, so c is tangent to them up to the surface's curvature). Fibres are unit
vectors at the nodes; the mechanics normalises them again at the quadrature points. Nodes outside
the annulus cells hold s = 0 and zero vectors.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple, cast

from mpi4py import MPI

import dolfinx
import dolfinx.fem.petsc
import numpy as np
import numpy.typing as npt
import ufl

from spinefem.errors import InputError
from spinefem.forms.mixed import jit_options

log = logging.getLogger(__name__)


class FibreField(NamedTuple):
    """Fibre data on the mesh (all P1 Functions; vectors are unit or zero outside the annulus).

    s: radial coordinate (-), 1 on the nucleus boundary, 0 on the outer annulus surface.
    alpha: fibre angle from the transverse plane (deg).
    circumferential, fibre_1, fibre_2: unit vector fields (-).
    """

    s: dolfinx.fem.Function
    alpha: dolfinx.fem.Function
    circumferential: dolfinx.fem.Function
    fibre_1: dolfinx.fem.Function
    fibre_2: dolfinx.fem.Function


def _facets(facet_tags: dolfinx.mesh.MeshTags, tags: Sequence[int]) -> np.ndarray:
    return np.unique(np.concatenate([facet_tags.find(int(t)) for t in tags]))


def _nodal(V3: dolfinx.fem.FunctionSpace, expr: ufl.core.expr.Expr) -> np.ndarray:
    """Return the values of a UFL vector expression at the nodes of V3, shape (n, 3)."""
    f = dolfinx.fem.Function(V3)
    f.interpolate(dolfinx.fem.Expression(expr, V3.element.interpolation_points,
                                         jit_options=jit_options(kernel_flags=False)))
    return f.x.array.reshape(-1, 3).copy()


def compute_fibres(
    mesh: dolfinx.mesh.Mesh,
    facet_tags: dolfinx.mesh.MeshTags,
    inner_tags: Sequence[int],
    outer_tags: Sequence[int],
    axis: npt.ArrayLike | ufl.core.expr.Expr = (0.0, 0.0, 1.0),
    alpha_outer_deg: float = 25.0,
    alpha_inner_deg: float = 46.0,
    cell_tags: dolfinx.mesh.MeshTags | None = None,
    annulus_tags: Sequence[int] | None = None,
    petsc_options: dict | None = None,
) -> FibreField:
    """Return the :class:`FibreField` of the annulus (collective over ``mesh.comm``).

    Args:
        mesh: the mesh (mm); its communicator is used.
        facet_tags: facet tags holding the nucleus boundary and the outer annulus surface.
        inner_tags: facet tags of the nucleus boundary (s = 1, alpha = alpha_inner_deg).
        outer_tags: facet tags of the outer annulus surface (s = 0, alpha = alpha_outer_deg).
        axis: disc axis, a 3-vector (default z) or a UFL vector field (e.g. a P1 Function with
            one axis per level); normalised at the nodes.
        alpha_outer_deg: fibre angle from the transverse plane on the outer surface (deg, 25).
        alpha_inner_deg: fibre angle on the nucleus boundary (deg, seed paper 46).
        cell_tags: cell tags; with ``annulus_tags``, restricts the Laplace solve to the annulus
            cells (default: the whole mesh is annulus).
        annulus_tags: the annulus cell tags in ``cell_tags``.
        petsc_options: KSP options of the Laplace solve (default MUMPS LU).

    """
    for name, val in (("alpha_outer_deg", alpha_outer_deg), ("alpha_inner_deg", alpha_inner_deg)):
        if not 0.0 <= float(val) <= 90.0:
            raise InputError(f"{name} = {val!r} is outside the allowed range [0, 90] (deg)")
    if not inner_tags or not outer_tags:
        raise InputError("compute_fibres needs inner_tags and outer_tags (facet tags)")
    if (cell_tags is None) != (annulus_tags is None):
        raise InputError("give both cell_tags and annulus_tags, or neither")
    if not isinstance(axis, ufl.core.expr.Expr):
        axis = np.asarray(axis, dtype=float)
        if axis.shape != (3,) or np.linalg.norm(axis) == 0:
            raise InputError(f"axis = {axis.tolist()} must be a nonzero 3-vector")

    comm = mesh.comm
    tdim = mesh.topology.dim
    mesh.topology.create_connectivity(tdim - 1, tdim)
    V = dolfinx.fem.functionspace(mesh, ("Lagrange", 1))
    V3 = dolfinx.fem.functionspace(mesh, ("Lagrange", 1, (3,)))
    if cell_tags is None or annulus_tags is None:  # both None or neither (checked above)
        dx = ufl.Measure("dx", domain=mesh)
        n_cells = mesh.topology.index_map(tdim)
        cells = np.arange(n_cells.size_local + n_cells.num_ghosts, dtype=np.int32)
    else:
        dx = ufl.Measure("dx", domain=mesh, subdomain_data=cell_tags)(tuple(annulus_tags))
        cells = np.unique(np.concatenate([cell_tags.find(int(t)) for t in annulus_tags]))

    # nodes of annulus cells, made consistent across ranks (a ghost node may sit in an annulus
    # cell on its owner only)
    inside = dolfinx.fem.Function(V)
    inside.x.array[np.unique(V.dofmap.list[cells])] = 1.0
    inside.x.scatter_reverse(dolfinx.la.InsertMode.add)
    inside.x.scatter_forward()
    outside_dofs = np.flatnonzero(inside.x.array == 0).astype(np.int32)

    one = dolfinx.fem.Constant(mesh, dolfinx.default_scalar_type(1.0))
    zero = dolfinx.fem.Constant(mesh, dolfinx.default_scalar_type(0.0))
    bcs = [
        dolfinx.fem.dirichletbc(one, dolfinx.fem.locate_dofs_topological(
            V, tdim - 1, _facets(facet_tags, inner_tags)), V),
        dolfinx.fem.dirichletbc(zero, dolfinx.fem.locate_dofs_topological(
            V, tdim - 1, _facets(facet_tags, outer_tags)), V),
        dolfinx.fem.dirichletbc(zero, outside_dofs, V),
    ]
    s_, t_ = ufl.TrialFunction(V), ufl.TestFunction(V)
    # the zero-valued term over every cell puts the diagonal of the non-annulus nodes in the
    # sparsity pattern, so their Dirichlet rows can be set
    a = ufl.inner(ufl.grad(s_), ufl.grad(t_)) * dx + zero * s_ * t_ * ufl.dx(domain=mesh)
    options = petsc_options or {"ksp_type": "preonly", "pc_type": "lu",
                                "pc_factor_mat_solver_type": "mumps"}
    problem = dolfinx.fem.petsc.LinearProblem(
        a, zero * t_ * dx, bcs=bcs,
        petsc_options_prefix="spinefem_fibres_", petsc_options=options,
        jit_options=jit_options(kernel_flags=False))
    s = cast(dolfinx.fem.Function, problem.solve())  # one form, so one Function
    if problem.solver.getConvergedReason() <= 0:
        raise RuntimeError(f"fibre Laplace solve failed: {problem.solver.getConvergedReason()}")
    s.name = "s"

    # nodal grad s: average over the annulus cells around a node of each cell's gradient
    # evaluated AT that node. On the Dirichlet surfaces s is constant along the cell edges, so
    # there the cell gradient at a vertex is exactly normal to the surface (a volume average
    # would mix in the tangential gradient of the next layer).
    owned = cells[cells < mesh.topology.index_map(tdim).size_local]
    vertex_grad = dolfinx.fem.Expression(ufl.grad(s), V.element.interpolation_points,
                                         jit_options=jit_options(kernel_flags=False))
    values = vertex_grad.eval(mesh, owned).reshape(len(owned), -1, 3)
    nodes = V.dofmap.list[owned]
    total = dolfinx.fem.Function(V3)
    count = dolfinx.fem.Function(V)
    np.add.at(total.x.array.reshape(-1, 3), nodes.ravel(), values.reshape(-1, 3))
    np.add.at(count.x.array, nodes.ravel(), 1.0)
    for f in (total, count):
        f.x.scatter_reverse(dolfinx.la.InsertMode.add)
        f.x.scatter_forward()
    n_adj = count.x.array[:, None]
    grad = np.divide(total.x.array.reshape(-1, 3), n_adj, out=np.zeros((len(n_adj), 3)),
                     where=n_adj > 0)
    mass = np.broadcast_to(n_adj, grad.shape)

    s_nodes = _nodal(V3, ufl.as_vector([s, s, s]))[:, 0]
    if isinstance(axis, ufl.core.expr.Expr):
        a = _nodal(V3, axis)
    else:
        a = np.broadcast_to(axis, grad.shape).copy()
    a_norm = np.linalg.norm(a, axis=1)
    a = np.divide(a, a_norm[:, None], out=np.zeros_like(a), where=a_norm[:, None] > 0)

    c = np.cross(a, -grad)
    c_norm = np.linalg.norm(c, axis=1)
    g_norm = np.linalg.norm(grad, axis=1)
    ok = c_norm > 1e-8 * np.maximum(g_norm, 1e-300)
    ok &= g_norm > 0
    c = np.divide(c, c_norm[:, None], out=np.zeros_like(c), where=ok[:, None])
    n_bad = comm.allreduce(int(np.count_nonzero(~ok & (mass[:, 0] > 0))), op=MPI.SUM)
    if n_bad:
        log.warning("%d annulus nodes have grad s parallel to the axis: no circumferential "
                    "direction, fibres set to zero there", n_bad)

    s_clip = np.clip(s_nodes, 0.0, 1.0)
    alpha_deg = alpha_outer_deg + (alpha_inner_deg - alpha_outer_deg) * s_clip
    alpha_rad = np.deg2rad(alpha_deg)[:, None]
    f1 = np.where(ok[:, None], np.cos(alpha_rad) * c + np.sin(alpha_rad) * a, 0.0)
    f2 = np.where(ok[:, None], np.cos(alpha_rad) * c - np.sin(alpha_rad) * a, 0.0)

    def vector(name: str, values: np.ndarray) -> dolfinx.fem.Function:
        f = dolfinx.fem.Function(V3, name=name)
        f.x.array[:] = values.ravel()
        f.x.scatter_forward()
        return f

    alpha = dolfinx.fem.Function(V, name="alpha_deg")
    alpha.interpolate(dolfinx.fem.Expression(
        alpha_outer_deg + (alpha_inner_deg - alpha_outer_deg)
        * ufl.max_value(ufl.min_value(s, 1.0), 0.0), V.element.interpolation_points,
        jit_options=jit_options(kernel_flags=False)))
    alpha.x.array[outside_dofs] = 0.0
    alpha.x.scatter_forward()
    return FibreField(s=s, alpha=alpha, circumferential=vector("circumferential", c),
                      fibre_1=vector("fibre_1", f1), fibre_2=vector("fibre_2", f2))


def save_fibres(field: FibreField, path: str | Path) -> Path:
    """Write the fibre field for ParaView: VTX (``.bp``) or XDMF (``.xdmf``); collective."""
    path = Path(path)
    mesh = field.s.function_space.mesh
    if path.suffix == ".xdmf":
        with dolfinx.io.XDMFFile(mesh.comm, path, "w") as xdmf:
            xdmf.write_mesh(mesh)
            for f in field:
                xdmf.write_function(f)
    elif path.suffix == ".bp":
        with dolfinx.io.VTXWriter(mesh.comm, path, list(field), engine="BP4") as vtx:
            vtx.write(0.0)
    else:
        raise InputError(f"fibre output {str(path)!r} must end in .bp (VTX) or .xdmf")
    return path


__all__ = ["FibreField", "compute_fibres", "save_fibres"]
