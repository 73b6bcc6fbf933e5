"""Newton solver with adaptive load stepping for a rigid coupling.

The problem is a :class:`spinefem.mechanics.coupling.RigidCoupling`.

Each increment solves r(z; lambda) = 0 for the load factor lambda with PETSc SNES (Newton; full
steps by default, ``line_search = "basic"``: on the segment, backtracking crept with ~10 % steps
and took 20-40 % more iterations). The linear systems K_r dz = -r are solved with MUMPS LU, whose
symbolic factorisation is reused because the pattern of K_r never changes.

``factorisation = "chord"`` is ``when_slow`` (below, the default) with chord steps: after a step
that reduced |r| by at least the factor ``chord_contraction`` (|r_k| <= c |r_(k-1)|), the next
step is made on the last factorised matrix K_r(z_j) itself, dz = -K_r(z_j)^{-1} r(z_k) (a
residual and a triangular solve, no tangent assembly: about a twentieth of a Newton iteration
on the segment); after a slower one the tangent is assembled and the step is a Newton step as
in ``when_slow``. The Newton steps keep the quadratic convergence where the chord steps slow
down; ``max_iterations`` bounds the Newton steps of an increment and ``max_chord_steps`` the
chord steps.

With ``factorisation = "when_slow"`` (default) the numeric factorisation is
reused: GMRES on the current K_r, preconditioned by the LU factors of an earlier one (to
``krylov_rtol``), and a new factorisation is made at the first iteration of every increment (so
after every failed or cut-back one too), after a linear solve that took more than
``refactor_iterations`` and when the constrained dofs change. GMRES applies the assembled K_r
(``krylov_operator = "assembled"``) or, with ``"matrix_free"``, the action of the tangent form
through the coupling (:meth:`RigidCoupling.apply_jacobian`), so that K_r is only assembled when it
is factorised. A GMRES solve that stops unconverged on an old factorisation still gives the Newton
step (its iterate), and the next tangent is factorised; one that fails on a new factorisation fails
the increment.

Convergence is decided by the residual alone, so the converged states are those of a new
factorisation at every iteration (``"every_iteration"``, preonly LU) to the Newton tolerance,
whichever strategy is chosen. ``factor = "ldlt"`` replaces the LU of K_r by the MUMPS LDL^T of its
symmetric part with the constraints eliminated (:mod:`spinefem.mechanics.ldlt`), the preconditioner
of GMRES on K_r in every strategy; half the factor storage, but on the segment slower to factorise
than LU. ``factor = "condensed"`` condenses the cell pressures of the Q1/P0 element out of the
preconditioner (perturbed where the material is incompressible) and factorises the displacement
system by LDL^T (:mod:`spinefem.mechanics.condensed`): half the factor storage of LU with 1 x 1
pivots.

Convergence of Newton iteration k:

    |r_k| <= atol   or   |r_k| <= rtol * max_{1 <= j <= k} |r_j|   (Euclidean norms, N and N*mm)

The reference skips r_0, which in a rotation-controlled step is the constraint residual. An
iterate that no longer halves the residual but lies within max(100 rtol ref, 10 atol) is accepted
(round-off floor; with chord, only after a Newton step). The tolerances are tight on purpose:
the disc's reference state has very soft modes, and a residual of 1e-6 N can still move a
reaction moment by 0.1 %.

Load stepping: lambda_{n+1} = lambda_n + dlambda. A failed increment (line search failure, NaN,
too many iterations) is tried once more with ``fallback_line_search`` if one is set; then it is
discarded, the state is restored to the last converged one and dlambda is multiplied by
``cutback``; below ``min_increment`` a :class:`spinefem.errors.ConvergenceError` is
raised. An increment converged in at most ``easy_iterations`` iterations (with chord: Newton
steps) lets dlambda grow by ``growth`` (up to ``max_increment``).

Predictor: ``secant`` extrapolates the previous converged increment,
z_pred = z_n + (dlambda_{n+1} / dlambda_n) (z_n - z_{n-1}), which spreads the rigid-body increment
through the disc; ``tangent`` starts from z_n, so Newton's first iteration is the linear (tangent)
predictor: the prescribed-dof residual alpha_k (z_k - value_k) drives the whole model at the old
tangent. The first increment of a path uses the tangent predictor, unless the caller knows a
secant (``solve_path(first_predictor=...)``).

A load path is any function of lambda that sets body dof modes and values: a prescribed rotation
(rotation control), a moment on a loaded dof (moment control), or a switch from one to the other
between paths (a dof prescribed on one path and loaded with its reaction on the next starts from
the same equilibrium). How a segment combines them to pass the soft neutral zone of a disc under
a pure moment is :mod:`spinefem.loading.moment`.

Typical use::

    solver = NewtonSolver(coupling, SolverParameters())
    solver.solve_path(lambda lam: L4.prescribe("ry", radians(10) * lam))   # rotation control
    M0 = coupling.reactions()["L4"][1][1]                                  # the reaction, N*mm
    solver.solve_path(lambda lam: L4.load("ry", M0 + lam * (10e3 - M0)), start=0.0)  # moment
    solver.records[-1].reaction_moments["S1"]
"""

from __future__ import annotations

import dataclasses
import logging
import math
import weakref
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from mpi4py import MPI
from petsc4py import PETSc

import numpy as np
from dolfinx.common import Timer, timing

from spinefem.errors import ConvergenceError, InputError
from spinefem.mechanics.condensed import CondensedPreconditioner
from spinefem.mechanics.coupling import RigidCoupling
from spinefem.mechanics.ldlt import SymmetricFactorPreconditioner
from spinefem.parameters import param, validate

logger = logging.getLogger(__name__)

_LINE_SEARCHES = ("bt", "basic", "l2", "cp", "secant")
_PREDICTORS = ("secant", "tangent")
_TIMERS = ("spinefem: compile forms", "spinefem: assemble residual", "spinefem: assemble tangent",
           "spinefem: PtAP", "spinefem: reduced tangent", "spinefem: Jacobian action",
           "spinefem: Newton solve")


@dataclass(frozen=True)
class SolverParameters:
    """Newton and load-stepping parameters (the load factor lambda is dimensionless, 0 to 1)."""

    rtol: float = param(1e-11, "-", "spinefem default: the soft disc modes need it for 1e-8 "
                        "agreement of reactions", bounds=(1e-15, 1e-2),
                        doc="Newton converges when |r| <= rtol * (largest |r| after iteration 1)")
    atol: float = param(1e-8, "N", "spinefem default: above the round-off floor of a disc "
                        "(about 1e-9 N with its stiff bony endplates)", bounds=(0.0, math.inf),
                        doc="Newton converges when |r| <= atol (N and N*mm mixed)")
    max_iterations: int = param(15, "-", "spinefem default", bounds=(1, 200),
                                doc="Newton iterations before an increment is cut back")
    line_search: str = param("basic", "-", "PETSc SNESLineSearchType; spinefem default: "
                             "full steps took 20-40 % fewer iterations than bt on the segment",
                             choices=_LINE_SEARCHES,
                             doc="basic: full Newton steps; bt: backtracking on |r|^2")
    fallback_line_search: str = param("none", "-", "spinefem default: on the segment a bt "
                                      "retry of a failed basic increment failed as well",
                                      choices=("none", *_LINE_SEARCHES),
                                      doc="an increment that fails with line_search is tried "
                                      "once more with this one before it is cut back")
    predictor: str = param("secant", "-", "spinefem default", choices=_PREDICTORS,
                           doc="secant: extrapolate the last increment; tangent: start from "
                           "the last converged state (Newton's first step is the linear predictor)")
    linear_solver: str = param("mumps", "-", "spinefem default: a direct solver; MUMPS "
                               "factorises a 55k-dof disc in seconds",
                               choices=("mumps", "superlu_dist"))
    out_of_core: bool = param(False, "-", "spinefem default: in core is faster while the "
                              "factors fit (refine 3, about 0.8 million dofs, did not fit 24 GiB)",
                              choices=(False, True),
                              doc="MUMPS keeps its LU factors on disk (ICNTL(22) = 1; directory "
                              "$MUMPS_OOC_TMPDIR, default /tmp)")
    factor: str = param("lu", "-", "spinefem default: on the intact L4-S1 reduced tangent "
                        "(54648 unknowns, one rank) MUMPS LDL^T took half the flops and "
                        "half the factor storage of LU but 30 % longer to factorise "
                        "(2 x 2 pivots), its triangular solves 20 % less",
                        choices=("lu", "ldlt", "condensed"),
                        doc="lu: MUMPS LU of the reduced tangent K_r; ldlt: MUMPS LDL^T of K_r "
                        "with its constrained rows and columns eliminated and its body block "
                        "symmetrised, exact for the constraints, as the preconditioner of "
                        "GMRES on K_r (MUMPS only; with every_iteration GMRES too, on a new "
                        "factorisation each iteration); condensed: the same LDL^T of the "
                        "displacement system left when the cell pressures (Q1P0) are "
                        "condensed out, the incompressible ones perturbed by condensed_gamma")
    condensed_gamma: float = param(1e6, "-", "spinefem default: GMRES took 3 iterations on a "
                                   "new factorisation of the intact L4-S1 (10 with 1e4, 54 "
                                   "with 1e2)", bounds=(1.0, 1e12),
                                   doc="condensed: the pressure block of the preconditioner is "
                                   "C - s / gamma (s: the pressure Schur complement's diagonal "
                                   "estimate); larger is closer to K_r")
    factorisation: str = param("when_slow", "-", "spinefem default: the LU factorisation was "
                               "~70 % of the wall time with one per Newton iteration; chord "
                               "made 17 % fewer factorisations and 23 % fewer tangents on B1 "
                               "but no shorter wall time on the shared machine (load 8-10)",
                               choices=("when_slow", "every_iteration", "chord"),
                               doc="when_slow: GMRES preconditioned by the last LU "
                               "factorisation, renewed at the first iteration of every "
                               "increment, after a linear solve that took more than "
                               "refactor_iterations and when the constrained dofs change; "
                               "every_iteration: a new LU factorisation for every Newton "
                               "iteration (preonly); chord: when_slow, but a step that "
                               "reduced |r| by at least chord_contraction is followed by a "
                               "chord step (on the last factorised matrix: one triangular "
                               "solve, no tangent assembly)")
    chord_contraction: float = param(0.25, "-", "spinefem default: a chord step costs about a "
                                     "twentieth of a Newton iteration on the segment",
                                     bounds=(1e-3, 0.99),
                                     doc="chord: a step with |r_k| <= chord_contraction "
                                     "|r_(k-1)| is followed by a chord step, a slower one by "
                                     "a Newton step (the tangent assembled)")
    max_chord_steps: int = param(40, "-", "spinefem default", bounds=(1, 1000),
                                 doc="chord: chord steps of one increment before it is cut "
                                 "back (max_iterations counts its Newton steps)")
    krylov_operator: str = param("assembled", "-", "spinefem default: the form's action costs "
                                 "an eighth of the tangent's assembly on the disc, but the "
                                 "GMRES iterations on an old factorisation (about 6 per "
                                 "Newton iteration on one disc) cost as much as the "
                                 "assemblies saved",
                                 choices=("matrix_free", "assembled"),
                                 doc="when_slow: the operator of GMRES; matrix_free applies "
                                 "the current tangent as the action of its form (the tangent "
                                 "is only assembled when it is factorised); assembled "
                                 "assembles it at every Newton iteration")
    krylov_rtol: float = param(1e-8, "-", "spinefem default: inexact Newton keeps its "
                               "iteration count while the linear residual is well below the "
                               "Newton contraction (1e-3 or less near convergence)",
                               bounds=(1e-14, 1e-3),
                               doc="when_slow: relative tolerance of the preconditioned "
                               "GMRES residual")
    refactor_iterations: int = param(6, "-", "spinefem default: a factorisation costs about "
                                     "20 triangular solves on the segment",
                                     bounds=(1, 200),
                                     doc="when_slow: a linear solve that took more than this "
                                     "many GMRES iterations renews the factorisation for the "
                                     "next one")
    krylov_max_iterations: int = param(20, "-", "spinefem default: 20 GMRES iterations cost "
                                       "about one factorisation", bounds=(1, 1000),
                                       doc="when_slow: GMRES iterations (no restart); an "
                                       "unconverged solve on an old factorisation gives the "
                                       "Newton step and the next tangent is factorised, one on "
                                       "a new factorisation fails the increment")
    initial_increment: float = param(0.1, "-", "spinefem default", bounds=(1e-12, 1.0),
                                     doc="first load-factor increment")
    max_increment: float = param(0.25, "-", "spinefem default", bounds=(1e-12, 1.0),
                                 doc="largest load-factor increment")
    min_increment: float = param(1e-4, "-", "spinefem default", bounds=(1e-14, 1.0),
                                 doc="smallest increment before ConvergenceError")
    growth: float = param(1.5, "-", "spinefem default", bounds=(1.0, 10.0),
                          doc="increment growth after an easy increment")
    cutback: float = param(0.5, "-", "spinefem default", bounds=(0.01, 0.9),
                           doc="increment factor after a failed increment")
    easy_iterations: int = param(5, "-", "spinefem default", bounds=(1, 200),
                                 doc="an increment converged in at most this many iterations is "
                                 "easy")

    def __post_init__(self) -> None:
        validate(self, "solver")
        if self.out_of_core and self.linear_solver != "mumps":
            raise InputError("solver.out_of_core = true needs solver.linear_solver = \"mumps\"")
        if self.factor in ("ldlt", "condensed") and self.linear_solver != "mumps":
            raise InputError(f"solver.factor = \"{self.factor}\" needs solver.linear_solver = "
                             "\"mumps\"; set solver.factor = \"lu\" for superlu_dist")
        if self.min_increment > self.initial_increment:
            raise InputError(f"solver.min_increment = {self.min_increment} exceeds "
                             f"solver.initial_increment = {self.initial_increment}")

    @classmethod
    def from_options(cls, options, **overrides) -> SolverParameters:
        """Build from any object with some of these field names (e.g. config.SolverOptions).

        An ``increments`` attribute n sets initial_increment = 1/n.
        """
        names = {f.name for f in dataclasses.fields(cls)}
        kw = {n: getattr(options, n) for n in names if hasattr(options, n)}
        if hasattr(options, "increments"):
            kw["initial_increment"] = 1.0 / options.increments
        kw.update(overrides)
        return cls(**kw)


@dataclass
class IncrementRecord:
    """What a converged increment reports (every rank holds the same values).

    translations (mm), rotations (rotation vectors, rad), reaction forces (N) and spatial reaction
    moments (N*mm, about the current reference point) by body name; generalized_residuals are the
    body residuals r_b (6,) (the generalised reaction of constrained dofs, ~0 for the others);
    control labels the path ("rotation", "moment", or the caller's label).
    """

    load_factor: float
    iterations: int
    residual_norms: list[float]
    translations: dict[str, np.ndarray]
    rotations: dict[str, np.ndarray]
    reaction_forces: dict[str, np.ndarray]
    reaction_moments: dict[str, np.ndarray]
    generalized_residuals: dict[str, np.ndarray]
    control: str = ""

    def rotation_deg(self, body: str) -> np.ndarray:
        """Rotation vector of ``body`` in degrees."""
        return np.degrees(self.rotations[body])


class _ReducedOperator:
    """petsc4py Python matrix context: y = K_r(z) x.

    By :meth:`RigidCoupling.apply_jacobian`, or by ``matrix`` (the assembled K_r(z)) when the
    solver has set one.
    """

    def __init__(self, coupling: RigidCoupling) -> None:
        self.coupling = coupling
        self.matrix: PETSc.Mat | None = None

    def mult(self, mat, x, y) -> None:
        if self.matrix is not None:
            self.matrix.mult(x, y)
        else:
            self.coupling.apply_jacobian(x, y)


def _weak(method: Callable[..., Any]) -> Callable[..., Any]:
    """``method`` for a PETSc callback, holding its object weakly.

    PETSc keeps a callback in the C object, out of sight of Python's garbage collector: a bound
    method there holds the solver, and through it the SNES with its matrices and factors, in a
    cycle that is never collected: every model a process builds (population samples,
    calibration evaluations) would stay in memory.
    """
    ref = weakref.WeakMethod(method)

    def call(*args: Any) -> Any:
        bound = ref()
        if bound is None:
            raise RuntimeError("the NewtonSolver of this PETSc callback no longer exists")
        return bound(*args)

    return call


class NewtonSolver:
    """PETSc SNES Newton solver with adaptive load stepping on a rigid coupling.

    Args:
        coupling: the coupled problem.
        parameters: solver parameters.
        options_prefix: PETSc options prefix (e.g. ``-spinefem_snes_monitor`` on the command line).

    """

    def __init__(self, coupling: RigidCoupling, parameters: SolverParameters | None = None,
                 options_prefix: str = "spinefem_") -> None:
        self.coupling = coupling
        self.parameters = parameters or SolverParameters()
        self.comm: MPI.Comm = coupling.comm
        p = self.parameters
        self.z = coupling.initial_vector(coupling.q_by_body)
        self._r = coupling.create_vector()
        coupling.residual(self.z, self._r)
        Kr = coupling.jacobian(self.z)

        snes = PETSc.SNES().create(self.comm)
        snes.setOptionsPrefix(options_prefix)
        snes.setType("newtonls")
        snes.setFunction(_weak(self._function), self._r)
        snes.setJacobian(_weak(self._jacobian), Kr, Kr)
        snes.getLineSearch().setType(p.line_search)
        # stol = 0: PETSc's newtonls reports CONVERGED_SNORM_RELATIVE when a line search fails
        # with a tiny (or never computed, e.g. NaN residual) step norm; here only the residual
        # decides (see _test and solve_increment)
        snes.setTolerances(max_it=p.max_iterations, stol=0.0)
        snes.setConvergenceTest(_weak(self._test))
        ksp = snes.getKSP()
        pc = ksp.getPC()
        self._ldlt: SymmetricFactorPreconditioner | CondensedPreconditioner | None = None
        if p.factor == "ldlt":
            self._ldlt = SymmetricFactorPreconditioner(
                self.comm, lambda: coupling.constrained_rows,
                (coupling.body_z0, coupling.n_body_dofs), options_prefix=options_prefix + "ldlt_",
                out_of_core=p.out_of_core)
        elif p.factor == "condensed":
            pressures = coupling.field_rows()
            if self.comm.allreduce(pressures.size, op=MPI.SUM) == 0:
                raise InputError("solver.factor = \"condensed\" needs a displacement-pressure "
                                 "space; use solver.factor = \"lu\" or \"ldlt\"")
            self._ldlt = CondensedPreconditioner(
                self.comm, pressures, lambda: coupling.constrained_rows,
                (coupling.body_z0, coupling.n_body_dofs), gamma=p.condensed_gamma,
                options_prefix=options_prefix + "condensed_", out_of_core=p.out_of_core)
        if self._ldlt is not None:
            pc.setType("python")
            pc.setPythonContext(self._ldlt)
        else:
            pc.setType("lu")
            pc.setFactorSolverType(p.linear_solver)
        # GMRES on K_r preconditioned by the factors of a separate matrix: a lagged LU, or
        # the symmetric factorisation (renewed at every iteration with every_iteration)
        self._chord = p.factorisation == "chord"
        self._lagged = p.factorisation in ("when_slow", "chord") or self._ldlt is not None
        self._renew_always = p.factorisation == "every_iteration"
        self._matrix_free = False
        self._krylov = False
        if self._lagged:
            # the factorisation is of a separate matrix, copied from the tangent only when it is
            # renewed: PCSetUp does nothing while that matrix is unchanged
            self._Kp = Kr.duplicate(copy=True)
            self._matrix_free = p.krylov_operator == "matrix_free"
            # the operator of GMRES is a shell: the assembled K_r, the form's action, or (a
            # chord step) the factorised matrix itself
            self._shell = self._matrix_free or self._chord
            if self._chord:
                snes.setTolerances(max_it=p.max_iterations + p.max_chord_steps)
            if self._shell:
                n = (coupling.n_local_z, coupling.n_z)
                self._operator = _ReducedOperator(coupling)
                A = PETSc.Mat().createPython((n, n), self._operator, comm=self.comm)
                A.setUp()
                self._A = A
            snes.setJacobian(_weak(self._jacobian), A if self._shell else Kr, self._Kp)
            self._krylov_on(snes, ksp)
        else:
            ksp.setType("preonly")
        snes.setFromOptions()
        if p.out_of_core and self._ldlt is not None:  # the factor is the preconditioner's
            weakref.finalize(self, snes.destroy)
        elif p.out_of_core:  # on this solver's factor only
            ksp.setOperators(Kr, self._Kp if self._lagged else Kr)
            pc.setFactorSetUpSolverType()
            pc.getFactorMatrix().setMumpsIcntl(22, 1)
            # MUMPS deletes its factor files when the factor is destroyed, which PETSc does not
            # do at exit: destroy the SNES (and with it the factor) with this solver or at exit
            weakref.finalize(self, snes.destroy)
        self.snes = snes
        #: LU factorisations made (numeric; the symbolic one is made once), GMRES iterations
        #: and GMRES solves that stopped at krylov_max_iterations on an old factorisation
        self.factorisations = 0
        self.krylov_iterations = 0
        self.krylov_failures = 0
        self._renew = True
        self._factor_rows: tuple[int, ...] | None = None
        self._factor_used = False
        #: chord: Newton steps (new tangents) of the increment being solved; whether the next
        #: step renews the tangent and whether the last one was made on a new tangent
        self.newton_steps = 0
        self._refresh_next = False
        self._step_fresh = True
        self._norms: list[float] = []
        self.records: list[IncrementRecord] = []
        self.load_factor = 0.0
        self.total_iterations = 0

    def _krylov_on(self, snes: PETSc.SNES, ksp: PETSc.KSP) -> None:
        """GMRES (no restart) to krylov_rtol, preconditioned by the factors."""
        p = self.parameters
        self._krylov = True
        ksp.setType("gmres")
        ksp.setGMRESRestart(p.krylov_max_iterations)
        ksp.setTolerances(rtol=p.krylov_rtol, atol=0.0, max_it=p.krylov_max_iterations)
        # a linear solve that fails on an old factorisation still gives a step (the GMRES
        # iterate); the next tangent is then factorised. One that fails on a new
        # factorisation stops the increment (_test).
        snes.setMaxLinearSolveFailures(1 << 30)

    # ------------------------------------------------------------------ SNES callbacks
    def _function(self, snes, z, r) -> None:
        self.coupling.residual(z, r)

    def _jacobian(self, snes, z, J, P) -> None:
        if not self._lagged:
            self.coupling.jacobian(z)
            self.factorisations += 1
            return
        # the same decision on every rank: the rows and the KSP count are replicated
        rows = self.coupling.constrained_rows
        p = self.parameters
        slow = self.snes.getKSP().getIterationNumber() > p.refactor_iterations
        renew = self._renew or self._renew_always or slow or rows != self._factor_rows
        # chord: after a step that contracted |r| well, the next is made on the factorised
        # matrix itself (GMRES converges in one iteration on its own factors)
        self._step_fresh = not (self._chord and not renew and not self._refresh_next)
        if not self._step_fresh:
            self._operator.matrix = self._Kp
            self._factor_used = True
            return
        self.newton_steps += 1
        if self._matrix_free and not renew:
            self.coupling.linearize(z)  # GMRES applies K_r(z) through the form's action
            self._operator.matrix = None
        else:
            Kr = self.coupling.jacobian(z)
            if self._shell:
                self._operator.matrix = Kr  # the assembled tangent is there: use it
        if renew:
            Kr.copy(self._Kp, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
            self._renew = False
            self._factor_rows = rows
            self.factorisations += 1
            self._factor_used = False
        else:
            self._factor_used = True

    def _chord_test(self, it: int, fnorm: float):
        """The chord steps' part of the convergence test after step ``it`` (None: go on).

        A step that contracted |r| by less than chord_contraction makes the next one a Newton
        step; max_iterations bounds the Newton steps, max_chord_steps the others.
        """
        p = self.parameters
        R = PETSc.SNES.ConvergedReason
        if it == 0:
            return None
        self._refresh_next = fnorm > p.chord_contraction * self._norms[-2]
        if self._refresh_next and self.newton_steps >= p.max_iterations:
            return R.DIVERGED_MAX_IT
        if it - self.newton_steps >= p.max_chord_steps:
            return R.DIVERGED_MAX_IT
        return None

    def _test(self, snes, it, norms):
        _, _, fnorm = norms
        R = PETSc.SNES.ConvergedReason
        self._norms.append(float(fnorm))
        p = self.parameters
        if not math.isfinite(fnorm):
            return R.DIVERGED_FNORM_NAN
        if it > 0 and self._krylov:
            ksp = snes.getKSP()
            self.krylov_iterations += ksp.getIterationNumber()
            if ksp.getConvergedReason() < 0:
                if not self._factor_used:
                    return R.DIVERGED_LINEAR_SOLVE
                self.krylov_failures += 1
        if fnorm <= p.atol:
            return R.CONVERGED_FNORM_ABS
        if self._chord and (stop := self._chord_test(it, fnorm)) is not None:
            if it > 1 and fnorm <= p.rtol * max(self._norms[1:]):
                return R.CONVERGED_FNORM_RELATIVE
            return stop
        # reference: the largest residual after the first Newton step (the initial residual of a
        # rotation-controlled step is the scaled constraint residual, not a force imbalance)
        if it > 1:
            target = p.rtol * max(self._norms[1:])
            if fnorm <= target:
                return R.CONVERGED_FNORM_RELATIVE
            # at the round-off floor: no more progress, but already close to the targets
            # (after a Newton step: a slow chord step is followed by one instead)
            if fnorm > 0.5 * self._norms[-2] and fnorm <= max(100.0 * target, 10.0 * p.atol) \
                    and self._step_fresh:
                return R.CONVERGED_FNORM_RELATIVE
        if it >= p.max_iterations and not self._chord:
            return R.DIVERGED_MAX_IT
        return R.CONVERGED_ITERATING

    # ------------------------------------------------------------------ one increment
    def _info(self, msg: str, *args) -> None:
        if self.comm.rank == 0:
            logger.info(msg, *args)

    def solve_increment(self, z: PETSc.Vec) -> tuple[bool, int, str]:
        """Run Newton from z (in place); return (converged, iterations, reason name)."""
        R = PETSc.SNES.ConvergedReason
        # the predictor step of a new increment moves the tangent most: on the segment an old
        # factorisation took 8-30 GMRES iterations there or failed, within an increment 1-5
        self._renew = True
        self._norms = []
        self.newton_steps = 0
        self._refresh_next = False
        with Timer("spinefem: Newton solve"):
            self.snes.solve(None, z)
        reason = self.snes.getConvergedReason()
        its = self.snes.getIterationNumber()
        names = {v: k for k, v in vars(PETSc.SNES.ConvergedReason).items()
                 if isinstance(v, int)}
        # only the residual tests of _test count as convergence, after a test of this solve
        ok = reason in (R.CONVERGED_FNORM_ABS, R.CONVERGED_FNORM_RELATIVE) and \
            len(self._norms) == its + 1
        name = names.get(reason, str(reason))
        if reason > 0 and not ok:
            name = f"{name} (not a converged residual)"
        return ok, its, name

    def _record(self, lam: float, its: int, control: str = "") -> IncrementRecord:
        c = self.coupling
        q = c.q_by_body
        reac = c.reactions()
        return IncrementRecord(
            load_factor=lam, iterations=its, residual_norms=list(self._norms),
            translations={k: v[:3] for k, v in q.items()},
            rotations={k: v[3:] for k, v in q.items()},
            reaction_forces={k: v[0] for k, v in reac.items()},
            reaction_moments={k: v[1] for k, v in reac.items()},
            generalized_residuals=c.body_residuals(), control=control)

    def restore(self) -> None:
        """Put w and the body state back to the last converged z."""
        self.coupling.residual(self.z, self._r)

    def _attempt(self, z_try: PETSc.Vec, lam_try: float, step: float,
                 secant: tuple[PETSc.Vec, float] | None,
                 line_searches: list[str]) -> tuple[bool, int, str]:
        """Solve the increment to ``lam_try`` (load applied) into ``z_try``.

        From the predictor (``secant = (dz, dlam)`` of the previous increment, scaled to
        ``step``, with the ``secant`` predictor); each line search in turn until one converges,
        the state restored between them. Returns (converged, iterations, reason name).
        """
        p = self.parameters
        ok, its, reason = False, 0, ""
        try:
            for attempt, line_search in enumerate(line_searches):
                if attempt:
                    self._info("increment lambda=%.5g (d=%.3g) failed (%s after %d "
                               "iterations); again with line search %s", lam_try, step,
                               reason, its, line_search)
                    self.restore()
                self.z.copy(z_try)
                if p.predictor == "secant" and secant is not None:
                    z_try.axpy(step / secant[1], secant[0])
                self.snes.getLineSearch().setType(line_search)
                ok, its, reason = self.solve_increment(z_try)
                self.total_iterations += its
                if ok:
                    break
        finally:
            self.snes.getLineSearch().setType(p.line_search)
        return ok, its, reason

    # ------------------------------------------------------------------ load path
    def solve_path(self, apply_load: Callable[[float], None], *, end: float = 1.0,
                   start: float | None = None,
                   callback: Callable[[IncrementRecord], None] | None = None,
                   stop: Callable[[IncrementRecord], bool] | None = None,
                   control: str = "", initial_increment: float | None = None,
                   max_increment: float | None = None,
                   first_predictor: tuple[PETSc.Vec, float] | None = None,
                   limit_increment: Callable[[float, float], float] | None = None
                   ) -> list[IncrementRecord]:
        """Follow the load path lambda: start -> end with adaptive increments.

        ``apply_load(lam)`` must set every load-step input for load factor lam (body values, load
        Constants); it is called with trial values and, after a failure, with the last converged
        one. ``apply_load(start)`` must describe the current state (default start: the load
        factor where the previous path ended). Each converged increment is appended to
        :attr:`records`, passed to ``callback`` and logged on rank 0; the path ends early when
        ``stop(record)`` is true. Raises ConvergenceError below ``min_increment`` (state restored
        to the last converged increment). ``control`` labels the records; the increments default
        to the solver parameters. ``first_predictor = (dz, dlam)``: a secant the caller knows
        (the change dz of z over a load-factor step dlam of this path), used by the ``secant``
        predictor of the first increment (z + (step / dlam) dz) instead of the tangent one.
        ``limit_increment(lam, dlam)`` may shorten the next increment dlam from lam (to land
        near a target the caller can extrapolate); it is not shortened below dlam / 4.
        """
        p = self.parameters
        c = self.coupling
        if start is not None:
            self.load_factor = float(start)
        dlam = p.initial_increment if initial_increment is None else initial_increment
        dmax = p.max_increment if max_increment is None else max_increment
        dz_prev: PETSc.Vec | None = None
        dlam_prev = 0.0
        if first_predictor is not None:
            dz_prev, dlam_prev = first_predictor[0].copy(), float(first_predictor[1])
        z_try = self.z.duplicate()
        out = []
        line_searches = [p.line_search]
        if p.fallback_line_search not in ("none", p.line_search):
            line_searches.append(p.fallback_line_search)
        while self.load_factor < end - 1e-14:
            if limit_increment is not None:
                dlam = max(min(dlam, limit_increment(self.load_factor, dlam)), 0.25 * dlam)
            lam_try = min(self.load_factor + dlam, end)
            step = lam_try - self.load_factor
            apply_load(lam_try)
            c.refresh_constraints()
            secant = None if dz_prev is None else (dz_prev, dlam_prev)
            ok, its, reason = self._attempt(z_try, lam_try, step, secant, line_searches)
            if ok:
                c.residual(z_try, self._r)  # outputs at exactly the converged state
                if dz_prev is None:
                    dz_prev = z_try.duplicate()
                z_try.copy(dz_prev)
                dz_prev.axpy(-1.0, self.z)
                dlam_prev = step
                z_try.copy(self.z)
                self.load_factor = lam_try
                rec = self._record(lam_try, its, control)
                self.records.append(rec)
                out.append(rec)
                self._info("increment lambda=%.5g (d=%.3g) converged in %d iterations, |r| %s",
                           lam_try, step, its, " ".join(f"{n:.2e}" for n in self._norms))
                if callback is not None:
                    callback(rec)
                if stop is not None and stop(rec):
                    break
                # chord: the Newton steps are the measure of how hard the increment was
                if (self.newton_steps if self._chord else its) <= p.easy_iterations:
                    dlam = min(p.growth * step, dmax)
                else:
                    dlam = step
                continue
            self._info("increment lambda=%.5g (d=%.3g) failed (%s after %d iterations, |r| %s); "
                       "cutting back", lam_try, step, reason, its,
                       " ".join(f"{n:.2e}" for n in self._norms))
            apply_load(self.load_factor)
            c.refresh_constraints()
            self.restore()
            dlam = step * p.cutback
            if dlam < p.min_increment:
                raise ConvergenceError(
                    f"no convergence from load factor {self.load_factor:.6g}: the increment fell "
                    f"below solver.min_increment = {p.min_increment} (last failure: {reason} after "
                    f"{its} iterations); the state of load factor {self.load_factor:.6g} is kept")
        z_try.destroy()
        return out

    def timings(self) -> dict[str, float]:
        """Wall time (s, this rank, cumulative over the process) of the phases.

        dolfinx Timers of the coupling (form compilation, residual and tangent assembly, PtAP,
        reduced tangent) and of the Newton solves; and, when PETSc logging is on
        (``PETSc.Log.begin()``, or ``-log_view``), PETSc's LU symbolic and numeric factorisation
        and triangular solves, and the LDL^T (PETSc's Cholesky) factorisations of ``factor =
        "ldlt"`` and ``"condensed"``.
        """
        out = {}
        for n in _TIMERS:
            try:
                out[n] = timing(n)[1].total_seconds()
            except RuntimeError:
                out[n] = 0.0
        for ev, name in (("MatLUFactorSym", "petsc: LU symbolic"),
                         ("MatLUFactorNum", "petsc: LU numeric"),
                         ("MatCholFctrSym", "petsc: LDLT symbolic"),
                         ("MatCholFctrNum", "petsc: LDLT numeric"), ("MatSolve", "petsc: solve")):
            try:
                out[name] = PETSc.Log.Event(ev).getPerfInfo()["time"]
            except Exception:  # logging not active
                out[name] = float("nan")
        return out


__all__ = ["IncrementRecord", "NewtonSolver", "SolverParameters"]
