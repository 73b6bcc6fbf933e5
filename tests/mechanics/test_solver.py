"""Load stepping: parameter validation, cut-back, ConvergenceError with the state restored."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from core_helpers import three_bodies

from spinefem.errors import ConvergenceError, InputError
from spinefem.mechanics.coupling import RigidCoupling
from spinefem.mechanics.solver import NewtonSolver, SolverParameters


@pytest.mark.parametrize("kw", [{"rtol": -1.0}, {"line_search": "wolfe"}, {"cutback": 1.5},
                                {"min_increment": 0.5, "initial_increment": 0.1}])
def test_bad_parameters_raise_one_line_input_error(kw):
    with pytest.raises(InputError) as exc:
        SolverParameters(**kw)
    msg = str(exc.value)
    assert "\n" not in msg and next(iter(kw)) in msg


def test_from_options_maps_increments():
    class Opts:
        rtol, atol, increments, max_iterations = 1e-7, 1e-9, 20, 9

    p = SolverParameters.from_options(Opts())
    assert p.initial_increment == pytest.approx(0.05) and p.max_iterations == 9


def test_unreachable_load_raises_and_keeps_last_converged_state(comm):
    w, F, J, _, b = three_bodies(comm, n=(3, 3, 2))
    b["S1"].fix()
    b["L5"].free()
    b["L4"].free()
    c = RigidCoupling(w, F, J, list(b.values()))

    def apply(lam):
        # beyond lam = 0.5 both discs (total height 2 mm) would have to collapse by 2.2 mm
        b["L4"].prescribe("uz", -0.2 * lam if lam <= 0.5 else -2.2)

    params = SolverParameters(initial_increment=0.2, max_increment=0.2, min_increment=0.01,
                              max_iterations=8)
    solver = NewtonSolver(c, params)
    with pytest.raises(ConvergenceError) as exc:
        solver.solve_path(apply)
    msg = str(exc.value)
    assert "min_increment" in msg and "\n" not in msg
    assert 0.4 < solver.load_factor <= 0.5
    last = solver.records[-1]
    assert last.load_factor == solver.load_factor
    assert all(r.load_factor <= 0.5 for r in solver.records)
    # the coupling (w and the bodies) is back at the last converged state
    q = c.q_by_body["L4"]
    assert np.allclose(q[:3], last.translations["L4"], rtol=0, atol=1e-14)
    assert q[2] == pytest.approx(-0.2 * solver.load_factor, abs=1e-12)
    assert np.isfinite(w.x.array).all()
    assert np.linalg.norm(c.body_residuals()["L5"]) < 1e-6


def _rotation_then_moment(solver, c, top, target, fraction):
    """ry of ``top`` prescribed until its reaction reaches ``fraction * target`` (rotation
    control), then loaded with a moment ramped from the reaction to ``target`` (moment control)."""
    span = np.radians(45.0)

    def switch_now(rec):
        return rec.generalized_residuals[top.name][4] >= fraction * target

    recs = solver.solve_path(lambda lam: top.prescribe("ry", lam * span), start=0.0,
                             stop=switch_now, control="rotation",
                             initial_increment=np.radians(1.0) / span)
    assert switch_now(recs[-1])
    M0 = c.reactions()[top.name][1][1]  # the spatial moment that holds the state, N*mm
    return recs + solver.solve_path(lambda lam: top.load("ry", M0 + lam * (target - M0)),
                                    start=0.0, control="moment")


def test_rotation_control_then_a_moment_from_its_reaction_matches_direct_moment_control(comm):
    """Through the neutral zone: the rotation prescribed until the reaction reaches a fraction of
    the target, then the dof loaded with a moment ramped from that reaction (a new path from the
    same equilibrium) reaches the state of direct moment control."""
    from spinefem.mechanics.bodies import FollowerForce

    results = []
    for mode in ("direct", "hybrid"):
        w, F, J, _, b = three_bodies(comm, n=(3, 3, 2))
        b["S1"].fix()
        b["L5"].free()
        b["L4"].free()
        b["L4"].load("uz", -0.2)  # a dead axial force held during the moment ramp
        ff = FollowerForce(b["L4"], b["S1"], 0.3)
        c = RigidCoupling(w, F, J, list(b.values()), elements=[ff])
        solver = NewtonSolver(c, SolverParameters(initial_increment=0.25, max_increment=0.5,
                                                  rtol=1e-12, atol=1e-12))
        if mode == "direct":
            recs = solver.solve_path(lambda lam, top=b["L4"]: top.load("ry", 1.5 * lam))
        else:
            recs = _rotation_then_moment(solver, c, b["L4"], target=1.5, fraction=0.4)
            controls = [r.control for r in recs]
            assert controls[0] == "rotation" and controls[-1] == "moment"
            switch = recs[controls.index("moment") - 1]  # last rotation-controlled increment
            assert switch.generalized_residuals["L4"][4] >= 0.4 * 1.5
        last = recs[-1]
        assert b["L4"].modes[4] == "loaded" and b["L4"].values[4] == 1.5
        assert np.linalg.norm(last.generalized_residuals["L4"]) < 1e-10
        results.append(np.r_[last.rotations["L4"], last.translations["L4"],
                             last.rotations["L5"], last.translations["L5"]])
    assert np.allclose(results[0], results[1], rtol=1e-8, atol=1e-10)
    assert np.degrees(results[1][1]) > 2.0


def test_only_a_converged_residual_counts_as_convergence(comm):
    """PETSc reasons that are not this solver's residual tests (a step-norm 'convergence' after
    a failed line search, say) are failures, and the step-norm test is off."""
    from petsc4py import PETSc

    w, F, J, _, b = three_bodies(comm, n=(3, 3, 2))
    b["S1"].fix()
    b["L5"].free()
    b["L4"].free()
    solver = NewtonSolver(RigidCoupling(w, F, J, list(b.values())), SolverParameters())
    assert solver.snes.getTolerances()[2] == 0.0  # stol
    R = PETSc.SNES.ConvergedReason

    class FakeSNES:
        def __init__(self, reason, its, tests):
            self.reason, self.its, self.tests = reason, its, tests

        def solve(self, b, z):
            solver._norms.extend([1.0e3] * self.tests)

        def getConvergedReason(self):
            return self.reason

        def getIterationNumber(self):
            return self.its

    real = solver.snes
    try:
        solver.snes = FakeSNES(R.CONVERGED_SNORM_RELATIVE, 0, 1)
        ok, _its, name = solver.solve_increment(solver.z.copy())
        assert not ok and "not a converged residual" in name
        solver.snes = FakeSNES(R.CONVERGED_FNORM_ABS, 2, 1)  # fewer tests than iterations
        assert not solver.solve_increment(solver.z.copy())[0]
        solver.snes = FakeSNES(R.CONVERGED_FNORM_RELATIVE, 2, 3)
        assert solver.solve_increment(solver.z.copy())[0]
    finally:
        solver.snes = real
    # and a real increment still converges
    solver.solve_path(lambda lam: b["L4"].prescribe("uz", -0.05 * lam))
    assert solver.load_factor == 1.0


def test_fallback_line_search_retries_a_failed_increment_once(comm):
    w, F, J, _, b = three_bodies(comm, n=(3, 3, 2))
    b["S1"].fix()
    b["L5"].free()
    b["L4"].free()
    params = SolverParameters(initial_increment=0.5, max_increment=0.5, min_increment=0.2,
                              max_iterations=4, fallback_line_search="bt")
    solver = NewtonSolver(RigidCoupling(w, F, J, list(b.values())), params)
    calls = []
    real = solver.solve_increment

    def spy(z):
        out = real(z)
        calls.append((solver.snes.getLineSearch().getType(), out[0]))
        return out

    solver.solve_increment = spy
    with pytest.raises(ConvergenceError):  # the discs cannot collapse by 2.2 mm
        solver.solve_path(lambda lam: b["L4"].prescribe("uz", -2.2 * lam))
    # every failed basic attempt is followed by one bt attempt of the same increment
    assert calls and calls[0] == ("basic", False)
    for (ls, ok), (ls2, _) in itertools.pairwise(calls):
        if ls == "basic" and not ok:
            assert ls2 == "bt"
    failed_basic = sum(1 for c in calls if c == ("basic", False))
    assert sum(1 for ls, _ in calls if ls == "bt") == failed_basic
    assert solver.snes.getLineSearch().getType() == "basic"


@pytest.mark.parametrize("operator", ["matrix_free", "assembled"])
@pytest.mark.parametrize("krylov_max", [20, 1])
def test_reused_factorisation_reaches_the_same_state_with_fewer_factorisations(comm, krylov_max,
                                                                                operator):
    """``factorisation = "when_slow"`` (GMRES on the last LU) against a new LU per iteration.

    With ``krylov_max_iterations = 1`` the solves on an old factorisation stop unconverged, so
    the Newton steps are the one-iteration GMRES iterates: the path must still converge to the
    same state (only the residual decides convergence). GMRES applies the tangent matrix-free
    (the form's action) or assembled.
    """
    finals, counts, tangents = [], [], []
    for strategy in ("every_iteration", "when_slow"):
        w, F, J, _, b = three_bodies(comm, n=(3, 3, 2))
        b["S1"].fix()
        b["L5"].free()
        b["L4"].free()
        c = RigidCoupling(w, F, J, list(b.values()))
        params = SolverParameters(factorisation=strategy, krylov_max_iterations=krylov_max,
                                  krylov_operator=operator,
                                  refactor_iterations=max(krylov_max - 1, 1),
                                  rtol=1e-12, atol=1e-12, initial_increment=0.25,
                                  max_increment=0.25)
        solver = NewtonSolver(c, params)
        assembled = c.tangent_assemblies
        recs = solver.solve_path(lambda lam, top=b["L4"]: top.prescribe("ry", 0.3 * lam))
        assert solver.load_factor == 1.0
        last = recs[-1]
        assert np.linalg.norm(last.generalized_residuals["L5"]) < 1e-9
        finals.append(np.r_[last.rotations["L5"], last.translations["L5"],
                            last.reaction_moments["L4"]])
        counts.append((solver.factorisations, solver.total_iterations, solver.krylov_failures))
        tangents.append(c.tangent_assemblies - assembled)
    assert np.allclose(finals[0], finals[1], rtol=1e-8, atol=1e-10)
    (f_every, its_every, _), (f_lag, _, failures) = counts
    assert f_every == its_every  # one per Newton iteration
    assert f_lag < f_every
    if operator == "matrix_free":  # the tangent was assembled only to be factorised
        assert tangents[1] == f_lag < tangents[0]
    if krylov_max == 1:
        assert failures > 0  # the unconverged-GMRES path was taken


def test_factorisation_strategy_is_validated():
    with pytest.raises(InputError, match=r"solver\.factorisation"):
        SolverParameters(factorisation="sometimes")


def _rotated_pair(comm):
    w, F, J, _, b = three_bodies(comm, n=(3, 3, 2))
    b["S1"].fix()
    b["L5"].free()
    b["L4"].free()
    return RigidCoupling(w, F, J, list(b.values())), b


def test_first_predictor_is_the_first_increments_secant(comm):
    """A caller's secant (the exact change of z over the path) starts Newton at the solution:
    fewer iterations to the same state than from the tangent predictor."""
    finals, its = [], []
    for known in (False, True):
        c, b = _rotated_pair(comm)
        solver = NewtonSolver(c, SolverParameters(initial_increment=1.0, max_increment=1.0))
        z0 = solver.z.copy()
        dz = None
        if known:  # the change of z over the path, from a first solve
            solver.solve_path(lambda lam, top=b["L4"]: top.prescribe("ry", 0.05 * lam))
            dz = solver.z.copy()
            dz.axpy(-1.0, z0)
            b["L4"].prescribe("ry", 0.0)
            z0.copy(solver.z)
            solver.restore()
            solver.load_factor = 0.0
        before = solver.total_iterations
        recs = solver.solve_path(lambda lam, top=b["L4"]: top.prescribe("ry", 0.05 * lam),
                                 start=0.0, first_predictor=None if dz is None else (dz, 1.0))
        its.append(solver.total_iterations - before)
        finals.append(np.r_[recs[-1].rotations["L5"], recs[-1].translations["L5"]])
    assert np.allclose(finals[0], finals[1], rtol=1e-8, atol=1e-12)
    assert its[1] < its[0]


def test_limit_increment_shortens_increments_but_not_below_a_quarter(comm):
    c, b = _rotated_pair(comm)
    solver = NewtonSolver(c, SolverParameters(initial_increment=0.4, max_increment=0.4))
    asked = []

    def limit(lam, dlam):
        out = 0.2 if lam == 0 else 0.01  # 0.2 is taken, 0.01 is below a quarter of dlam
        asked.append((lam, dlam, out))
        return out

    recs = solver.solve_path(lambda lam, top=b["L4"]: top.prescribe("ry", 0.1 * lam),
                             limit_increment=limit)
    assert recs[-1].load_factor == 1.0 and len(asked) == len(recs)  # no failed increment
    lam = 0.0
    for (at, dlam, out), rec in zip(asked, recs, strict=True):
        assert at == lam
        expected = min(max(min(dlam, out), 0.25 * dlam), 1.0 - lam)
        assert rec.load_factor - lam == pytest.approx(expected, rel=1e-12)
        lam = rec.load_factor
    assert recs[0].load_factor == pytest.approx(0.2)
    assert recs[1].load_factor - recs[0].load_factor < 0.2  # shortened from 0.3 to 0.075


def test_out_of_core_factorisation_gives_the_same_path(comm, tmp_path, monkeypatch):
    """MUMPS with its factors on disk (ICNTL(22) = 1, in $MUMPS_OOC_TMPDIR) reaches the in-core
    state, and its files go with the solver's PETSc objects."""
    ooc_dir = tmp_path / "ooc"
    ooc_dir.mkdir()
    monkeypatch.setenv("MUMPS_OOC_TMPDIR", str(ooc_dir))
    finals = []
    for ooc in (False, True):
        c, b = _rotated_pair(comm)
        solver = NewtonSolver(c, SolverParameters(out_of_core=ooc, initial_increment=0.5))
        recs = solver.solve_path(lambda lam, top=b["L4"]: top.prescribe("ry", 0.1 * lam))
        F = solver.snes.getKSP().getPC().getFactorMatrix()
        assert F.getMumpsIcntl(22) == int(ooc)
        del F
        assert bool(list(ooc_dir.iterdir())) == ooc  # the factors are on disk
        finals.append(np.r_[recs[-1].rotations["L5"], recs[-1].translations["L5"]])
        solver.snes.destroy()
        assert not list(ooc_dir.iterdir())
    assert np.allclose(finals[0], finals[1], rtol=1e-10, atol=1e-13)


def test_out_of_core_needs_mumps():
    with pytest.raises(InputError, match="out_of_core"):
        SolverParameters(out_of_core=True, linear_solver="superlu_dist")


@pytest.mark.serial
def test_out_of_core_files_are_removed_when_the_process_ends(tmp_path):
    """PETSc does not destroy a solver's objects at exit and MUMPS only deletes its factor files
    when the factor is destroyed: a process that ends without destroying them leaves the
    files (17 GiB at refine 3); the solver destroys its SNES at exit."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    here = Path(__file__).parent
    code = (
        f"import sys; sys.path.insert(0, {str(here)!r})\n"
        "import os, spinefem\n"
        "from core_helpers import three_bodies\n"
        "from mpi4py import MPI\n"
        "from spinefem.mechanics.coupling import RigidCoupling\n"
        "from spinefem.mechanics.solver import NewtonSolver, SolverParameters\n"
        "w, F, J, _, b = three_bodies(MPI.COMM_WORLD, n=(3, 3, 2))\n"
        "b['S1'].fix(); b['L5'].free(); b['L4'].free()\n"
        "c = RigidCoupling(w, F, J, list(b.values()))\n"
        "s = NewtonSolver(c, SolverParameters(out_of_core=True, initial_increment=0.5))\n"
        "s.solve_path(lambda lam: b['L4'].prescribe('ry', 0.1 * lam))\n"
        "print(len(os.listdir(os.environ['MUMPS_OOC_TMPDIR'])))\n")
    env = {**os.environ, "MUMPS_OOC_TMPDIR": str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True)
    assert int(out.stdout.split()[-1]) > 0  # the factors were on disk
    assert not list(tmp_path.iterdir())


def test_a_dropped_solver_is_collected_with_its_snes(comm):
    """PETSc keeps the SNES callbacks in the C object, where the garbage collector cannot see a
    cycle: they must not hold the solver, or every model built in a process stays in memory."""
    import gc
    import weakref

    w, F, J, _, b = three_bodies(comm, n=(3, 3, 2))
    b["S1"].fix()
    b["L5"].free()
    b["L4"].free()
    c = RigidCoupling(w, F, J, list(b.values()))
    solver = NewtonSolver(c, SolverParameters(initial_increment=0.5, max_increment=0.5))
    solver.solve_path(lambda lam: b["L4"].prescribe("uz", -0.05 * lam))
    alive = weakref.ref(solver)
    del solver
    gc.collect()
    assert alive() is None
