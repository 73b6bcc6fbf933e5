"""Finite-rotation coupling of a dolfinx continuum to rigid bodies, on PETSc.

The continuum (a disc, or any body) has a space W (pure displacement, or mixed displacement-
pressure) with residual R(w) and tangent K(w) = dR/dw, given as UFL forms. Displacement dofs on the
facets tied to a rigid body b are slaves of that body's dofs q_b = (c_b, theta_b):

    u_s = g_s(q_b) = e_i . [c_b + (R(theta_b) - I)(X_s - X_b)]      (exact, nonlinear in theta)

for the dof s of component i at the node X_s. The unknowns are z = (w_f, q) with w_f the free
(non-slave, non-Dirichlet) dofs of W, pressures included, and q the 6 dofs of every body. With
G = dg/dq and the prolongation P = [I 0; 0 G] (dw = P dz), the reduced equations and their
consistent tangent are

    r_f = R_f(w),
    r_b = G_b^T R_s + sum_e f_e,b(q) - f_ext,b(q),
    K_r = P^T K P + sum_b [ sum_s R_s d2g_s/dq_b2 - d f_ext,b/dq_b ] + sum_e K_e(q).

The translation part of G_b^T R_s is the sum of slave residuals per component; its rotation part is
T^T vee(A R^T - R A^T) with A = sum_s R_s e_i (X_s - X_b)^T (a 3 x 3 matrix), and the geometric
stiffness sum_s R_s d2g_s/dq2 depends on A only (:mod:`spinefem.mechanics.kinematics`). f_ext,b =
(F, T^T M)
holds the dead force and the spatial pure moment on the body; f_e and K_e come from point elements
(ligaments, facets, follower loads, :class:`spinefem.mechanics.bodies.PointElement`).

A fixed or prescribed body dof k is a Dirichlet condition on z: its row of the system is replaced
by alpha_k (z_k - value) = 0, alpha_k = |K_r,kk| of the first tangent (so the constraint residual
is measured in the units of a load). Its reaction is the unreplaced r_b,k: the generalised load the
constraint applies, r_b = f_int(q) - f_ext(q); the spatial reaction moment about the current
reference point is T^{-T} r_theta.

MPI: z is a PETSc vector; each rank owns its owned free dofs of W, in W's order; all body dofs live
on the last rank. P is an MPIAIJ matrix whose rows follow W's ownership (slave rows stay on the rank
that owns the dof, their body columns sit on the last rank). K_r = P^T K P is formed by PETSc
``MatPtAP``, whose symbolic product is computed once and reused. Without assembling it,
:meth:`RigidCoupling.apply_jacobian` applies K_r as P^T (K (P v)) plus the body block, with K (P v)
the vector assembly of the tangent form's action on P v. Body contributions are 12 numbers
per body per rank, summed by one allreduce.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence

from mpi4py import MPI
from petsc4py import PETSc

import numpy as np
import ufl
from dolfinx import fem
from dolfinx.common import Timer
from dolfinx.fem import petsc as fem_petsc

from spinefem.errors import InputError
from spinefem.mechanics import kinematics as kin
from spinefem.mechanics.bodies import PointElement, RigidBody

logger = logging.getLogger(__name__)


#: PETSc's PtAP algorithm on one rank (-matptap_via; a user's option wins): "rap" forms P^T
#: explicitly, 4-5 times faster than the default on a disc's K (0.017 against 0.072-0.089 s);
#: on 2 ranks the default was the fastest of those measured (scalable, allatonce, backend)
SEQUENTIAL_PTAP = "rap"


def _ptap(K: PETSc.Mat, P: PETSc.Mat) -> PETSc.Mat:
    """The first (symbolic and numeric) P^T K P; later calls reuse it with ``result=``."""
    opts = PETSc.Options()
    choose = K.getComm().getSize() == 1 and not opts.hasName("matptap_via")
    if choose:
        opts["matptap_via"] = SEQUENTIAL_PTAP
    try:
        return K.ptap(P)
    finally:
        if choose:
            opts.delValue("matptap_via")


def _assemble_owned(b: PETSc.Vec, form: fem.Form) -> None:
    """Assemble the vector ``form`` into the ghosted ``b`` anew.

    The ghost contributions are summed into their owners.
    """
    with b.localForm() as loc:
        loc.set(0.0)
    # dolfinx registers the (Vec, Form) variant by functools.singledispatch, which mypy reads
    # as the (Form, constants) signature only
    fem_petsc.assemble_vector(b, form)  # type: ignore[arg-type]
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)


def _displacement_space(W: fem.FunctionSpace, displacement: int | str | None) -> fem.FunctionSpace:
    """The displacement space in W: W itself (None), ``W.sub(displacement)``, or by "auto".

    "auto" is None for a blocked 3-vector space (block size 3), else subspace 0.
    """
    if displacement == "auto":
        displacement = None if W.dofmap.index_map_bs == 3 else 0
    if isinstance(displacement, str):
        raise InputError(f"displacement = {displacement!r} must be a subspace index, None "
                         "or 'auto'")
    return W if displacement is None else W.sub(displacement)


class _Slaves:
    """The owned slave dofs of one body: local W index, global W index, component, X - X_b."""

    def __init__(self, local, global_, comp, r):
        self.local = local
        self.global_ = global_
        self.comp = comp
        self.r = r
        self.by_comp = [np.flatnonzero(comp == i) for i in range(3)]


class RigidCoupling:
    """A dolfinx problem tied to rigid bodies through exact finite-rotation constraints.

    Args:
        w: the unknown Function on W (displacement, or mixed with displacement first).
        F: residual form (UFL or compiled), linear in a test function of W.
        J: tangent form dF/dw (UFL or compiled).
        bodies: the rigid bodies; each with ``facet_tags`` and ``tags`` naming its interface.
        displacement: index of the displacement subspace of W, or None if W is the displacement
            space itself; "auto": None for a blocked 3-vector space, else 0.
        elements: point elements (:class:`spinefem.mechanics.bodies.PointElement`) acting between
        bodies.
        bcs: Dirichlet conditions on W for dofs tied to no body (e.g. the displacement inside a
            nucleus cavity); their dofs leave z and keep the condition's value (re-read at every
            evaluation, so a Constant value may change per step). Slave dofs take precedence.
        form_compiler_options, jit_options: passed to :func:`dolfinx.fem.form`.

    The constructor is collective on the mesh communicator.

    """

    def __init__(self, w: fem.Function, F, J, bodies: Sequence[RigidBody], *,
                 displacement: int | str | None = "auto", elements: Sequence[PointElement] = (),
                 bcs: Sequence[fem.DirichletBC] = (),
                 form_compiler_options: dict | None = None,
                 jit_options: dict | None = None) -> None:
        names = [b.name for b in bodies]
        if len(set(names)) != len(names):
            raise InputError(f"rigid body names must be unique, got {names}")
        if not bodies:
            raise InputError("a rigid coupling needs at least one rigid body")
        self.w = w
        self.W = w.function_space
        self.comm: MPI.Comm = self.W.mesh.comm
        self.owner = self.comm.size - 1
        self.bodies = list(bodies)
        self.elements = list(elements)
        self._index = {b.name: i for i, b in enumerate(self.bodies)}
        nb = len(self.bodies)
        self.n_body_dofs = 6 * nb

        def _compile(form):
            if isinstance(form, ufl.Form):
                return fem.form(form, form_compiler_options=form_compiler_options,
                                jit_options=jit_options)
            return form

        with Timer("spinefem: compile forms"):
            self.F = _compile(F)
            self.J = _compile(J)
        # the action of the tangent on a W function, compiled when first needed
        # (apply_jacobian); only possible when J is given as a UFL form
        self._J_ufl = J if isinstance(J, ufl.Form) else None
        self._compile = _compile
        self._action: fem.Form | None = None

        imap = self.W.dofmap.index_map
        bs = self.W.dofmap.index_map_bs
        self.n_owned = imap.size_local * bs
        self.w_offset = imap.local_range[0] * bs
        self.n_global = imap.size_global * bs

        U = _displacement_space(self.W, displacement)
        d_index = (None if self.W.dofmap.index_map_bs == 3 else 0) if displacement == "auto" \
            else displacement
        #: the subspaces of W that are not the displacement (the pressure of a u-p space)
        self._other_fields = [] if d_index is None else \
            [i for i in range(self.W.num_sub_spaces) if i != d_index]
        gdim = self.W.mesh.geometry.dim
        if gdim != 3:
            raise InputError(f"rigid coupling needs a 3-D mesh, got gdim = {gdim}")
        fdim = self.W.mesh.topology.dim - 1
        self.W.mesh.topology.create_connectivity(fdim, self.W.mesh.topology.dim)

        # Slave dofs of every body, component by component (collapsed scalar spaces give the dof
        # coordinates and the map to W's unrolled local numbering).
        comps = []
        for i in range(3):
            Ui, sub_map = U.sub(i).collapse()
            comps.append((Ui, np.concatenate([np.asarray(m) for m in sub_map]).astype(np.int32),
                          Ui.tabulate_dof_coordinates()))
        is_slave = np.zeros(self.n_owned, dtype=bool)
        self._slaves: list[_Slaves] = []
        for body in self.bodies:
            if body.facet_tags is None:
                raise InputError(f"rigid body {body.name} has no facet tags")
            facets = body.facet_tags.indices[np.isin(body.facet_tags.values, body.tags)]
            locs, cmp, X = [], [], []
            for i, (Ui, umap, xdof) in enumerate(comps):
                d = fem.locate_dofs_topological(Ui, fdim, facets)
                parent = umap[d]
                keep = parent < self.n_owned
                locs.append(parent[keep])
                cmp.append(np.full(int(keep.sum()), i, dtype=np.int32))
                X.append(xdof[d[keep]])
            loc = np.concatenate(locs)
            if np.any(is_slave[loc]):
                raise InputError(f"interface of rigid body {body.name} shares nodes with another "
                                 "body's interface")
            is_slave[loc] = True
            n_tot = self.comm.allreduce(loc.size, op=MPI.SUM)
            if n_tot == 0:
                raise InputError(f"rigid body {body.name}: no dofs on facets with tags "
                                 f"{body.tags}")
            self._slaves.append(_Slaves(loc, (loc + self.w_offset).astype(PETSc.IntType),
                                        np.concatenate(cmp),
                                        np.concatenate(X) - body.reference_point))

        # Dofs pinned by Dirichlet conditions (slaves win where both apply).
        self.bcs = list(bcs)
        is_pinned = np.zeros(self.n_owned, dtype=bool)
        for bc in self.bcs:
            dofs, first_ghost = bc.dof_indices()
            is_pinned[dofs[:first_ghost]] = True
        is_pinned &= ~is_slave

        # Layout of z: owned free dofs of W, then (last rank) 6 dofs per body.
        self.free_local = np.flatnonzero(~is_slave & ~is_pinned).astype(np.int32)
        self.n_free = self.free_local.size
        n_local_z = self.n_free + (self.n_body_dofs if self.comm.rank == self.owner else 0)
        self.z_offset = self.comm.exscan(n_local_z, op=MPI.SUM) or 0
        self.n_z = self.comm.allreduce(n_local_z, op=MPI.SUM)
        self.n_local_z = n_local_z
        body0 = self.comm.bcast(self.z_offset + self.n_free if self.comm.rank == self.owner
                                else None, root=self.owner)
        self.body_z0 = int(body0)  # global z index of body 0, dof 0
        free_global_z = np.arange(self.z_offset, self.z_offset + self.n_free,
                                  dtype=PETSc.IntType)

        # PETSc objects
        self._R = fem_petsc.create_vector(self.W)
        self._K = fem_petsc.create_matrix(self.J)
        self._q = np.zeros((nb, 6))
        self._build_prolongation(free_global_z)
        self._Kr_ptap: PETSc.Mat | None = None
        self._Kr: PETSc.Mat | None = None
        self._z_eval = None  # copy of the z at which w and the residual were last evaluated
        self._evaluations = 0  # residual evaluations so far (apply_jacobian checks its state)
        #: tangent matrices assembled (:meth:`jacobian`) and matrix-free products applied
        self.tangent_assemblies = 0
        self.jacobian_actions = 0
        self._z_lin: PETSc.Vec | None = None  # the z of the last linearize
        self._lin_evaluation = -1
        self._Kb = np.zeros((self.n_body_dofs, self.n_body_dofs))
        self._A = np.zeros((nb, 3, 3))
        self._rb = np.zeros((nb, 6))
        self._parts = [(np.zeros(6),) * 3 for _ in range(nb)]
        self._constrained_rows = np.array(
            [self.body_z0 + 6 * i + k for i, b in enumerate(self.bodies)
             for k in range(6) if b.constrained[k]], dtype=PETSc.IntType)
        self._alpha = np.ones((nb, 6))  # scale of the constraint rows (see jacobian)
        self._alpha_set = False
        n_sl = self.comm.allreduce(int(is_slave.sum()), op=MPI.SUM)
        if self.comm.rank == 0:
            logger.info("rigid coupling: %d bodies, %d W dofs, %d slave dofs, %d unknowns",
                        nb, self.n_global, n_sl, self.n_z)

    # ----------------------------------------------------------------------------- layout
    def _build_prolongation(self, free_global_z: np.ndarray) -> None:
        """Create P (rows: W dofs, columns: z) with a fixed COO pattern; values set later."""
        rows = [self.free_local + self.w_offset]
        cols = [free_global_z]
        for ib, s in enumerate(self._slaves):
            c0 = self.body_z0 + 6 * ib
            rows.append(np.repeat(s.global_, 4))
            bc = np.empty((s.comp.size, 4), dtype=PETSc.IntType)
            bc[:, 0] = c0 + s.comp
            bc[:, 1:] = c0 + 3 + np.arange(3)
            cols.append(bc.ravel())
        self._coo_rows = np.concatenate(rows).astype(PETSc.IntType)
        self._coo_cols = np.concatenate(cols).astype(PETSc.IntType)
        P = PETSc.Mat().create(comm=self.comm)
        P.setSizes(((self.n_owned, self.n_global), (self.n_local_z, self.n_z)))
        P.setType(PETSc.Mat.Type.AIJ)
        P.setPreallocationCOO(self._coo_rows, self._coo_cols)
        self.P = P
        self._coo_vals = np.zeros(self._coo_rows.size)
        self._coo_vals[: self.n_free] = 1.0
        self._update_prolongation()

    def _update_prolongation(self) -> None:
        """Write G = [e_i, -(e_i^T [R r]x T)] into the slave rows of P for the current q."""
        pos = self.n_free
        for ib, s in enumerate(self._slaves):
            theta = self._q[ib, 3:]
            R, T = kin.rotation_matrix(theta), kin.tangent_map(theta)
            p = s.r @ R.T
            Grot = -kin.skew(p) @ T  # (n, 3, 3)
            v = np.empty((s.comp.size, 4))
            v[:, 0] = 1.0
            v[:, 1:] = Grot[np.arange(s.comp.size), s.comp, :]
            self._coo_vals[pos: pos + v.size] = v.ravel()
            pos += v.size
        self.P.setValuesCOO(self._coo_vals, addv=PETSc.InsertMode.INSERT_VALUES)

    # ----------------------------------------------------------------------------- state
    def create_vector(self) -> PETSc.Vec:
        """Return a new vector in the layout of z (and of the reduced residual)."""
        return self.P.createVecRight()

    def body_index(self, name: str) -> int:
        """Return the position of body ``name`` in :attr:`bodies`."""
        return self._index[name]

    @property
    def q_by_body(self) -> dict[str, np.ndarray]:
        """The body dofs (6,) by body name at the last evaluated state (copies, all ranks)."""
        return {b.name: self._q[i].copy() for i, b in enumerate(self.bodies)}

    def _read_q(self, z: PETSc.Vec) -> None:
        buf = np.empty(self.n_body_dofs)
        if self.comm.rank == self.owner:
            buf[:] = z.getArray(readonly=True)[self.n_free:]
        self.comm.Bcast(buf, root=self.owner)
        self._q[:] = buf.reshape(-1, 6)

    def set_function(self, z: PETSc.Vec) -> None:
        """Set w from z: w_f = z_f, slave displacements u_s = g_s(q), ghosts updated."""
        self._read_q(z)
        x = self.w.x.array
        x[self.free_local] = z.getArray(readonly=True)[: self.n_free]
        for bc in self.bcs:
            bc.set(x)
        for ib, s in enumerate(self._slaves):
            q = self._q[ib]
            u = q[:3] + s.r @ (kin.rotation_matrix(q[3:]) - np.eye(3)).T
            x[s.local] = u[np.arange(s.comp.size), s.comp]
        self.w.x.scatter_forward()  # ghosts of free, pinned and slave dofs from their owners

    def initial_vector(self, q_by_body: Mapping[str, np.ndarray] | None = None) -> PETSc.Vec:
        """Return z from the current w (free dofs) and the given body dofs (default zeros).

        The slave values of w are then overwritten to be consistent with q.
        """
        z = self.create_vector()
        arr = z.getArray()
        arr[: self.n_free] = self.w.x.array[self.free_local]
        if self.comm.rank == self.owner:
            for name, q in (q_by_body or {}).items():
                i = self._index[name]
                arr[self.n_free + 6 * i: self.n_free + 6 * i + 6] = q
        z.setArray(arr)
        self.set_function(z)
        return z

    def reset(self) -> None:
        """Return to the reference state: w = 0 and all body dofs q = 0."""
        self.w.x.array[:] = 0.0
        self._q[:] = 0.0

    def apply_constraints(self, z: PETSc.Vec) -> None:
        """Set the fixed and prescribed body dofs of z to their targets (in place)."""
        if self.comm.rank == self.owner:
            arr = z.getArray()
            for i, b in enumerate(self.bodies):
                sl = slice(self.n_free + 6 * i, self.n_free + 6 * i + 6)
                arr[sl] = np.where(b.constrained, b.targets, arr[sl])
            z.setArray(arr)

    def refresh_constraints(self) -> None:
        """Re-read the body modes (call after changing which dofs are fixed or prescribed)."""
        self._constrained_rows = np.array(
            [self.body_z0 + 6 * i + k for i, b in enumerate(self.bodies)
             for k in range(6) if b.constrained[k]], dtype=PETSc.IntType)

    @property
    def constrained_rows(self) -> tuple[int, ...]:
        """The rows of z held by a constraint (fixed or prescribed body dofs).

        The same on every rank. A change of these rows changes the reduced tangent's values
        beyond a smooth update (constraint rows replace equilibrium rows).
        """
        return tuple(int(r) for r in self._constrained_rows)

    def field_rows(self) -> np.ndarray:
        """The global rows of z owned here that are dofs of W's other fields (the pressure).

        Sorted; empty for a pure displacement space. Every such dof is free (no body or
        Dirichlet condition holds a pressure).
        """
        rows = []
        for i in self._other_fields:
            _, sub_map = self.W.sub(i).collapse()
            dofs = np.asarray(sub_map)
            dofs = dofs[dofs < self.n_owned]
            pos = np.searchsorted(self.free_local, dofs)
            keep = pos < self.n_free
            keep[keep] = self.free_local[pos[keep]] == dofs[keep]
            rows.append(pos[keep] + self.z_offset)
        return np.sort(np.concatenate(rows)).astype(PETSc.IntType) if rows else \
            np.zeros(0, dtype=PETSc.IntType)

    # ----------------------------------------------------------------------------- residual
    def _assemble_w_residual(self) -> np.ndarray:
        with Timer("spinefem: assemble residual"):
            _assemble_owned(self._R, self.F)
        return self._R.getArray(readonly=True)

    def _element_terms(self):
        q = self.q_by_body
        f = np.zeros((len(self.bodies), 6))
        K: dict[tuple[int, int], np.ndarray] = {}
        for el in self.elements:
            fe, Ke = el.generalized_force_and_tangent(q)
            for name, v in fe.items():
                f[self._index[name]] += v
            for (a, b), v in Ke.items():
                key = (self._index[a], self._index[b])
                K[key] = K.get(key, 0.0) + v
        return f, K

    def residual(self, z: PETSc.Vec, r: PETSc.Vec) -> None:
        """Evaluate the reduced residual r(z) (see the module docstring); collective."""
        self.set_function(z)
        Rw = self._assemble_w_residual()
        nb = len(self.bodies)
        loc = np.zeros((nb, 12))
        for ib, s in enumerate(self._slaves):
            Rs = Rw[s.local]
            for i in range(3):
                idx = s.by_comp[i]
                loc[ib, i] = Rs[idx].sum()
                loc[ib, 3 + 3 * i: 6 + 3 * i] = Rs[idx] @ s.r[idx]
        glob = np.empty_like(loc)
        self.comm.Allreduce(loc, glob, op=MPI.SUM)
        f_el, self._K_el = self._element_terms()
        self._f_ext_K = []
        for ib, b in enumerate(self.bodies):
            q = self._q[ib]
            A = glob[ib, 3:].reshape(3, 3)
            self._A[ib] = A
            R = kin.rotation_matrix(q[3:])
            f_int = np.concatenate([glob[ib, :3],
                                    kin.tangent_map(q[3:]).T @ kin.vee(A @ R.T - R @ A.T)])
            f_ext, K_ext = b.external_force(q)
            self._f_ext_K.append(K_ext)
            self._parts[ib] = (f_int, f_el[ib], f_ext)
            self._rb[ib] = f_int + f_el[ib] - f_ext
        out = r.getArray()
        out[: self.n_free] = Rw[self.free_local]
        if self.comm.rank == self.owner:
            rb = self._rb.copy()
            for ib, b in enumerate(self.bodies):
                con = b.constrained
                rb[ib, con] = self._alpha[ib, con] * (self._q[ib, con] - b.targets[con])
            out[self.n_free:] = rb.ravel()
        r.setArray(out)
        if self._z_eval is None:
            self._z_eval = z.duplicate()
        z.copy(self._z_eval)
        self._evaluations += 1

    # ----------------------------------------------------------------------------- tangent
    def linearize(self, z: PETSc.Vec) -> None:
        """Make w, the prolongation P and the body block those of z (the tangent's state).

        The residual is re-evaluated unless it was last evaluated at this z (the geometric
        stiffness needs the slave residuals R_s). :meth:`apply_jacobian` then applies K_r(z);
        collective.
        """
        same = False
        if self._z_eval is not None:
            diff = z.copy()
            diff.axpy(-1.0, self._z_eval)
            same = diff.norm(PETSc.NormType.NORM_INFINITY) == 0.0
            diff.destroy()
        if not same:
            tmp = self.create_vector()
            self.residual(z, tmp)
            tmp.destroy()
        self._update_prolongation()
        if self.comm.rank == self.owner:
            self._Kb = self._body_block()
        if self._z_lin is None:
            self._z_lin = z.duplicate()
        z.copy(self._z_lin)
        self._lin_evaluation = self._evaluations

    def _body_block(self) -> np.ndarray:
        """The body-dof part of K_r beyond P^T K P: geometric stiffness, loads, point elements."""
        Kb = np.zeros((self.n_body_dofs, self.n_body_dofs))
        for ib in range(len(self.bodies)):
            sl = slice(6 * ib, 6 * ib + 6)
            Kb[sl, sl] += kin.hessian_from_moment_matrix(self._q[ib, 3:], self._A[ib])
            Kb[sl, sl] -= self._f_ext_K[ib]
        for (a, b), v in self._K_el.items():
            Kb[6 * a: 6 * a + 6, 6 * b: 6 * b + 6] += v
        return Kb

    def jacobian(self, z: PETSc.Vec, Kr: PETSc.Mat | None = None) -> PETSc.Mat:
        """Assemble the reduced tangent K_r(z) into the returned matrix; collective.

        Linearizes at z first (:meth:`linearize`).
        """
        self.linearize(z)
        self.tangent_assemblies += 1
        with Timer("spinefem: assemble tangent"):
            self._K.zeroEntries()
            fem_petsc.assemble_matrix(self._K, self.J)
            self._K.assemble()
        with Timer("spinefem: PtAP"):
            if self._Kr_ptap is None:
                self._Kr_ptap = _ptap(self._K, self.P)
            else:
                self._K.ptap(self.P, result=self._Kr_ptap)
        if self._Kr is None:
            self._Kr = self._create_reduced_matrix()
        K = self._Kr
        with Timer("spinefem: reduced tangent"):
            K.zeroEntries()
            K.axpy(1.0, self._Kr_ptap, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
            if self.comm.rank == self.owner:
                idx = np.arange(self.body_z0, self.body_z0 + self.n_body_dofs,
                                dtype=PETSc.IntType)
                K.setValues(idx, idx, self._Kb, addv=PETSc.InsertMode.ADD_VALUES)
            K.assemble()
            if not self._alpha_set:
                self._set_constraint_scale_from(K)
            rows = self._constrained_rows if self.comm.rank == self.owner else \
                np.zeros(0, dtype=PETSc.IntType)
            K.zeroRows(rows, diag=1.0)
            if self.comm.rank == self.owner:
                k = rows - self.body_z0
                K.setValues(rows, rows, np.diag(self._alpha.ravel()[k]),
                            addv=PETSc.InsertMode.INSERT_VALUES)
            K.assemble()
        if Kr is not None and Kr.handle != K.handle:
            K.copy(Kr, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
            return Kr
        return K

    def apply_jacobian(self, v: PETSc.Vec, y: PETSc.Vec) -> None:
        """Set y = K_r v at the state of the last :meth:`linearize`, without assembling K_r.

        y = P^T (K (P v)) + body block, with the constrained rows alpha_k v_k, exactly the
        product with the matrix of :meth:`jacobian`; K (P v) is assembled as the action of the
        tangent form on the W function P v (a vector assembly, several times cheaper than the
        matrix). Needs the tangent as a UFL form; collective.
        """
        if self._J_ufl is None:
            raise InputError("apply_jacobian needs the tangent J as a UFL form")
        if self._z_lin is None:
            raise InputError("apply_jacobian before linearize")
        if self._evaluations != self._lin_evaluation:
            # w was moved (a residual elsewhere) since the linearization: put it back
            self.linearize(self._z_lin.copy())
        if self._action is None:
            self._xfun = fem.Function(self.W, name="jacobian_action_argument")
            with Timer("spinefem: compile forms"):
                self._action = self._compile(ufl.action(self._J_ufl, self._xfun))
            self._xw = self.P.createVecLeft()
            self._b = fem_petsc.create_vector(self.W)
        self.jacobian_actions += 1
        with Timer("spinefem: Jacobian action"):
            self.P.mult(v, self._xw)
            x = self._xfun.x.array
            x[: self.n_owned] = self._xw.getArray(readonly=True)
            self._xfun.x.scatter_forward()
            _assemble_owned(self._b, self._action)
            self.P.multTranspose(self._b, y)
            if self.comm.rank == self.owner:
                out = y.getArray()
                vb = v.getArray(readonly=True)[self.n_free:]
                out[self.n_free:] += self._Kb @ vb
                k = self._constrained_rows - self.body_z0
                out[self.n_free + k] = self._alpha.ravel()[k] * vb[k]
                y.setArray(out)

    def _set_constraint_scale_from(self, K: PETSc.Mat) -> None:
        """alpha_k = |K_r[k, k]| of the first tangent (floored), the scale of constraint rows.

        A constrained dof's row is alpha_k (z_k - value_k) = 0 with tangent alpha_k: the constraint
        residual then has the units and the size of the load that the constraint change needs,
        so line searches on |r| weigh it fairly against the force residuals.
        """
        d = K.getDiagonal()
        loc = np.zeros(self.n_body_dofs)
        if self.comm.rank == self.owner:
            loc[:] = np.abs(d.getArray(readonly=True)[self.n_free:])
        d.destroy()
        self.comm.Bcast(loc, root=self.owner)
        for ib in range(len(self.bodies)):
            for part in (slice(0, 3), slice(3, 6)):
                a = loc[6 * ib: 6 * ib + 6][part]
                floor = 1e-6 * a.max() if a.max() > 0 else 1.0
                self._alpha[ib, part] = np.maximum(a, floor)
        self._alpha_set = True

    @property
    def constraint_scale(self) -> np.ndarray:
        """Alpha (n_bodies, 6): the scale of the constraint rows (N/mm, N*mm/rad)."""
        return self._alpha.copy()

    def set_constraint_scale(self, alpha: np.ndarray) -> None:
        """Fix alpha (n_bodies, 6) instead of taking it from the first tangent."""
        self._alpha[:] = np.asarray(alpha, dtype=float).reshape(self._alpha.shape)
        self._alpha_set = True

    def _create_reduced_matrix(self) -> PETSc.Mat:
        """K_r pattern: the PtAP pattern plus a dense block over all body dofs (last rank)."""
        if self._Kr_ptap is None:
            raise RuntimeError("the reduced tangent's pattern needs the first P^T K P")
        K = self._Kr_ptap.duplicate(copy=False)
        K.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, False)
        if self.comm.rank == self.owner:
            idx = np.arange(self.body_z0, self.body_z0 + self.n_body_dofs, dtype=PETSc.IntType)
            K.setValues(idx, idx, np.zeros((idx.size, idx.size)),
                        addv=PETSc.InsertMode.ADD_VALUES)
        K.assemble()
        K.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, True)
        K.setOption(PETSc.Mat.Option.KEEP_NONZERO_PATTERN, True)
        return K

    # ----------------------------------------------------------------------------- outputs
    def body_residuals(self) -> dict[str, np.ndarray]:
        """Generalised body residuals r_b = f_int + f_el - f_ext (6,) at the last evaluation.

        For a constrained dof this is the reaction (the generalised load its support applies).
        """
        return {b.name: self._rb[i].copy() for i, b in enumerate(self.bodies)}

    def reactions(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Reaction (force N, spatial moment N*mm about the current reference point) by body.

        force = r_c, moment = T^{-T} r_theta, from the generalised body residual; for free or
        loaded dofs the entries vanish at equilibrium.
        """
        out = {}
        for i, b in enumerate(self.bodies):
            T = kin.tangent_map(self._q[i, 3:])
            out[b.name] = (self._rb[i, :3].copy(), np.linalg.solve(T.T, self._rb[i, 3:]))
        return out

    def body_force_breakdown(self) -> dict[str, dict[str, np.ndarray]]:
        """Parts of each body's generalised residual r_b = disc + elements - external (6,).

        "disc" = G^T R_s (the continuum on the interface), "elements" = sum of point-element
        forces, "external" = (F, T^T M) of the body's loads, at the last evaluation. A spatial
        moment is T^{-T} times the rotation part (see :meth:`reactions`).
        """
        return {b.name: {"disc": self._parts[i][0].copy(), "elements": self._parts[i][1].copy(),
                         "external": self._parts[i][2].copy()}
                for i, b in enumerate(self.bodies)}

    def element_forces(self) -> dict[str, np.ndarray]:
        """Sum of the point elements' generalised forces f_e (6,) on each body."""
        f, _ = self._element_terms()
        return {b.name: f[i] for i, b in enumerate(self.bodies)}

    def energy(self, form: ufl.Form | fem.Form) -> float:
        """Assemble a scalar form on the current w and sum it over ranks."""
        if isinstance(form, ufl.Form):
            from spinefem.forms.mixed import jit_options

            compiled = fem.form(form, jit_options=jit_options(kernel_flags=False))
        else:
            compiled = form
        return self.comm.allreduce(fem.assemble_scalar(compiled), op=MPI.SUM)


__all__ = ["RigidCoupling"]
