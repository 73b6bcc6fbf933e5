"""The element pressures condensed out of the reduced tangent: a preconditioner for GMRES.

With the Q1/P0 element every pressure is one cell's: the reduced tangent of
:class:`spinefem.mechanics.coupling.RigidCoupling`, its unknowns split into the pressures p and
the rest u (free displacements and body dofs), is

    K_r = [ A     K_up ]        K_pp = C diagonal: -vol / kappa per cell of a compressible
          [ K_pu  C    ]        material, 0 for the incompressible annulus.

Where C is zero the pressures cannot be eliminated cell by cell. The preconditioner is the exact
inverse of the perturbed matrix with C replaced by D = C - delta (a perturbed Lagrangian, the
bulk modulus of the annulus finite in the preconditioner only), delta_i = s_i / gamma with s_i =
sum_j K_pu,ij^2 / |A_jj| an estimate of the pressure Schur complement's diagonal:

    M^{-1} (b_u, b_p):   x_u = S^{-1} (b_u - K_up D^{-1} b_p),   x_p = D^{-1} (b_p - K_pu x_u),

    S = A - K_up D^{-1} K_pu    (displacements and body dofs only, the pattern of A).

GMRES on K_r corrects the perturbation; gamma = 1e6 left it 3 iterations on the intact L4-S1
with a fresh factorisation. S is factorised by MUMPS LDL^T with its constrained rows eliminated
exactly and its body block symmetrised
(:class:`spinefem.mechanics.ldlt.SymmetricFactorPreconditioner`): S has no zero diagonals, so
MUMPS pivots 1 x 1 and the factor holds half the entries of the LU of K_r. The converged Newton
iterates are those of any other preconditioner: only the residual decides.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from mpi4py import MPI
from petsc4py import PETSc

import numpy as np

from spinefem.errors import InputError
from spinefem.mechanics.ldlt import SymmetricFactorPreconditioner


class CondensedPreconditioner:
    """petsc4py Python PC context: the inverse of K_r with its cell pressures condensed.

    Args:
        comm: the communicator of K_r.
        pressure_rows: the global rows of K_r owned by this rank that are cell pressures.
        constrained_rows: the global rows of the constrained body dofs (every rank).
        body_rows: the global rows of all body dofs (first, count), all on one rank.
        gamma: the perturbation's inverse (relative to the pressure Schur diagonal).
        options_prefix: PETSc options prefix of the inner factorisation.
        out_of_core: MUMPS keeps its factors on disk (ICNTL(22) = 1).

    """

    def __init__(self, comm: MPI.Comm, pressure_rows: np.ndarray,
                 constrained_rows: Callable[[], Sequence[int]], body_rows: tuple[int, int],
                 gamma: float = 1e6, options_prefix: str = "",
                 out_of_core: bool = False) -> None:
        self.comm = comm
        self._p_rows = np.sort(np.asarray(pressure_rows, dtype=PETSc.IntType))
        self._constrained_rows = constrained_rows
        self._body_rows = body_rows
        self.gamma = float(gamma)
        self._prefix = options_prefix
        self._out_of_core = out_of_core
        self._isp: PETSc.IS | None = None
        self._isu: PETSc.IS | None = None
        self._blocks: dict[str, PETSc.Mat] = {}
        self.S: PETSc.Mat | None = None
        self._Y: PETSc.Mat | None = None
        self._Z: PETSc.Mat | None = None
        self._Dinv: PETSc.Vec | None = None
        self._tp: PETSc.Vec | None = None
        self._tu: PETSc.Vec | None = None
        self.factor: PETSc.PC | None = None
        self._inner: SymmetricFactorPreconditioner | None = None
        self._u_of_z: Callable[[Sequence[int]], list[int]] | None = None

    # ------------------------------------------------------------------ set-up
    def _index_sets(self, K: PETSc.Mat) -> None:
        lo, hi = K.getOwnershipRange()
        if self._p_rows.size and (self._p_rows[0] < lo or self._p_rows[-1] >= hi):
            raise RuntimeError("pressure rows must be owned by the rank that passes them")
        rows = np.arange(lo, hi, dtype=PETSc.IntType)
        u_rows = np.setdiff1d(rows, self._p_rows).astype(PETSc.IntType)
        self._isp = PETSc.IS().createGeneral(self._p_rows, comm=self.comm)
        self._isu = PETSc.IS().createGeneral(u_rows, comm=self.comm)
        # a z row of the u block -> its row in S (u rows in order, rank by rank)
        u_first = int(sum(self.comm.allgather(u_rows.size)[: self.comm.rank]))
        b0, _ = self._body_rows
        owner = self.comm.allreduce(self.comm.rank if lo <= b0 < hi else -1, op=MPI.MAX)

        def u_of_z(z_rows: Sequence[int]) -> list[int]:
            mine = None
            if self.comm.rank == owner:
                mine = [int(u_first + np.searchsorted(u_rows, r)) for r in z_rows]
            return list(self.comm.bcast(mine, root=owner))

        self._u_of_z = u_of_z

    def _extract(self, K: PETSc.Mat) -> None:
        """The blocks of K (reusing their storage after the first call)."""
        assert self._isu is not None and self._isp is not None
        for name, (r, c) in {"A": (self._isu, self._isu), "Aup": (self._isu, self._isp),
                             "Apu": (self._isp, self._isu), "App": (self._isp, self._isp)
                             }.items():
            self._blocks[name] = K.createSubMatrix(r, c, submat=self._blocks.get(name))

    def _check_diagonal(self, App: PETSc.Mat) -> None:
        lo, _ = App.getOwnershipRange()
        ia, ja, _ = App.getValuesCSR()
        own = np.repeat(np.arange(lo, lo + ia.size - 1), np.diff(ia))
        off = int(np.count_nonzero(ja != own))
        if self.comm.allreduce(off, op=MPI.SUM):
            raise InputError("solver.factor = \"condensed\" needs cell-local pressures "
                             "(mesh.element = \"Q1P0\"); use solver.factor = \"lu\" or \"ldlt\"")

    def _perturbed_inverse(self) -> PETSc.Vec:
        """D^{-1}, D = C - s / gamma (see the module docstring)."""
        A, Apu, App = self._blocks["A"], self._blocks["Apu"], self._blocks["App"]
        dA = A.getDiagonal()
        dA.abs()
        a = dA.getArray()
        a[a == 0.0] = 1.0
        dA.reciprocal()
        Y = Apu.copy(self._Y, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN) \
            if self._Y is not None else Apu.copy()
        self._Y = Y
        ia, _, pa = Apu.getValuesCSR()
        Y.diagonalScale(None, dA)
        _, _, qa = Y.getValuesCSR()
        n = ia.size - 1
        s = np.bincount(np.repeat(np.arange(n), np.diff(ia)), weights=pa * qa, minlength=n)
        # a pressure coupled to no free dof (none on these meshes) keeps a finite D
        top = self.comm.allreduce(float(s.max()) if n else 0.0, op=MPI.MAX)
        s = np.maximum(s, 1e-12 * top if top > 0 else 1.0)
        C = App.getDiagonal()
        D = C.copy()
        D.setArray(C.getArray() - s / self.gamma)
        D.reciprocal()
        return D

    def _schur(self) -> None:
        """S = A - K_up D^{-1} K_pu into the stored S (its pattern: A's and the product's)."""
        assert self._Dinv is not None and self._Y is not None
        A, Aup, Apu = self._blocks["A"], self._blocks["Aup"], self._blocks["Apu"]
        Apu.copy(self._Y, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
        self._Y.diagonalScale(self._Dinv, None)
        self._Z = Aup.matMult(self._Y, result=self._Z)
        if self.S is None:
            S = A.copy()
            S.axpy(-1.0, self._Z, structure=PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
            S.setOption(PETSc.Mat.Option.KEEP_NONZERO_PATTERN, True)
            self.S = S
        else:
            S = self.S
            S.zeroEntries()
            S.axpy(1.0, A, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
            S.axpy(-1.0, self._Z, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
        self.S.assemble()

    def _make_factor(self) -> PETSc.PC:
        assert self.S is not None and self._u_of_z is not None
        f = PETSc.PC().create(self.comm)
        f.setOptionsPrefix(self._prefix)
        u_of_z = self._u_of_z
        b0, nb = self._body_rows
        self._inner = SymmetricFactorPreconditioner(
            self.comm, lambda: u_of_z(list(self._constrained_rows())), (u_of_z([b0])[0], nb),
            options_prefix=self._prefix + "sym_", out_of_core=self._out_of_core)
        f.setType("python")
        f.setPythonContext(self._inner)
        f.setOperators(self.S, self.S)
        f.setFromOptions()
        return f

    def setUp(self, pc: PETSc.PC) -> None:
        """Condense and factorise the current preconditioning matrix."""
        _, K = pc.getOperators()
        if self._isu is None:
            self._index_sets(K)
        self._extract(K)
        if self.factor is None:
            self._check_diagonal(self._blocks["App"])
        self._Dinv = self._perturbed_inverse()
        self._schur()
        if self.factor is None:
            self.factor = self._make_factor()
            # work vectors of apply: a pressure vector and a displacement one
            self._tp = self._blocks["Apu"].createVecLeft()
            self._tu = self._blocks["Aup"].createVecLeft()
        self.factor.setUp()

    # ------------------------------------------------------------------ application
    def apply(self, pc: PETSc.PC, b: PETSc.Vec, x: PETSc.Vec) -> None:
        """Set x = M^{-1} b (see the module docstring)."""
        if self.factor is None or self._Dinv is None or self._tp is None or self._tu is None:
            raise RuntimeError("the condensed factorisation is applied before its set-up")
        isu, isp = self._isu, self._isp
        Aup, Apu = self._blocks["Aup"], self._blocks["Apu"]
        t, r = self._tp, self._tu
        bu, bp = b.getSubVector(isu), b.getSubVector(isp)
        t.pointwiseMult(self._Dinv, bp)
        Aup.mult(t, r)
        r.aypx(-1.0, bu)                     # b_u - K_up D^-1 b_p
        xu, xp = x.getSubVector(isu), x.getSubVector(isp)
        self.factor.apply(r, xu)             # x_u = S^-1 (...)
        Apu.mult(xu, t)
        t.aypx(-1.0, bp)                     # b_p - K_pu x_u
        xp.pointwiseMult(self._Dinv, t)
        x.restoreSubVector(isu, xu)
        x.restoreSubVector(isp, xp)
        b.restoreSubVector(isu, bu)
        b.restoreSubVector(isp, bp)

    def destroy(self, pc: PETSc.PC | None = None) -> None:
        """Free the factor (MUMPS deletes out-of-core factor files with it) and the blocks."""
        if self.factor is not None:
            self.factor.destroy()
        if self._inner is not None:
            self._inner.destroy()
        for obj in (self.S, self._Y, self._Z, self._Dinv, self._tp, self._tu, self._isu,
                    self._isp, *self._blocks.values()):
            if obj is not None:
                obj.destroy()
        self.factor = self.S = self._Y = self._Z = self._Dinv = self._tp = self._tu = None
        self._inner = None
        self._blocks = {}


__all__ = ["CondensedPreconditioner"]
