"""Chord steps, the LDL^T and the condensed preconditioners reach the states of GMRES on LU.

Only the residual decides convergence, so every linear-algebra choice must land on the same
equilibria (to the Newton tolerance); the counts show which path was taken.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from core_helpers import three_bodies

from spinefem.errors import InputError
from spinefem.mechanics.coupling import RigidCoupling
from spinefem.mechanics.solver import NewtonSolver, SolverParameters

TIGHT = {"rtol": 1e-12, "atol": 1e-12, "initial_increment": 0.25, "max_increment": 0.25}


def _solve(comm, moment: bool, kappa: float = 50.0, **kw):
    """L4 rotated (rotation control) or loaded by a pure moment about y; S1 fixed, L5 free."""
    w, F, J, _, b = three_bodies(comm, n=(3, 3, 2), kappa=kappa)
    b["S1"].fix()
    b["L5"].free()
    b["L4"].free()
    c = RigidCoupling(w, F, J, list(b.values()))
    solver = NewtonSolver(c, SolverParameters(**TIGHT, **kw))
    assembled = c.tangent_assemblies
    if moment:  # every rotation dof of L4 loaded: the body block is not symmetric
        solver.solve_path(lambda lam, top=b["L4"]: top.load("ry", 20.0 * lam))
    else:
        solver.solve_path(lambda lam, top=b["L4"]: top.prescribe("ry", 0.3 * lam))
    assert solver.load_factor == 1.0
    last = solver.records[-1]
    state = np.r_[last.rotations["L4"], last.rotations["L5"], last.translations["L5"],
                  last.reaction_moments["S1"]]
    return state, solver, c.tangent_assemblies - assembled


@pytest.mark.parametrize("moment", [False, True])
def test_chord_reaches_the_state_of_gmres_on_lu_with_fewer_tangents(comm, moment):
    ref, old, old_tangents = _solve(comm, moment, factorisation="when_slow")
    new, chord, tangents = _solve(comm, moment, factorisation="chord")
    assert np.allclose(new, ref, rtol=1e-8, atol=1e-10)
    assert tangents < old_tangents  # a tangent only for a Newton step
    assert chord.factorisations <= old.factorisations
    assert chord.total_iterations > tangents  # chord steps were taken


@pytest.mark.parametrize("moment", [False, True])
@pytest.mark.parametrize("factorisation", ["when_slow", "every_iteration", "chord"])
def test_ldlt_reaches_the_state_of_lu(comm, moment, factorisation):
    ref, _, _ = _solve(comm, moment, factorisation=factorisation, factor="lu")
    new, solver, _ = _solve(comm, moment, factorisation=factorisation, factor="ldlt")
    assert np.allclose(new, ref, rtol=1e-8, atol=1e-10)
    assert solver.snes.getKSP().getPC().getType() == "python"
    if not moment and factorisation != "chord":
        # rotation control: the symmetric factor with its constraint correction is exact, so
        # GMRES on a new factorisation needs one iteration, as on LU
        assert solver.krylov_failures == 0


@pytest.mark.parametrize("moment", [False, True])
@pytest.mark.parametrize("kappa", [50.0, math.inf])
def test_condensed_reaches_the_state_of_lu(comm, moment, kappa):
    # kappa = inf: the incompressible case, whose pressures only the perturbation condenses
    ref, _, _ = _solve(comm, moment, kappa, factor="lu")
    new, solver, _ = _solve(comm, moment, kappa, factor="condensed")
    assert np.allclose(new, ref, rtol=1e-8, atol=1e-10)
    assert solver.snes.getKSP().getPC().getType() == "python"
    assert solver.krylov_failures == 0
    # with a tiny gamma the preconditioner is far from K_r: GMRES needs more iterations for
    # the same states
    loose, weak, _ = _solve(comm, moment, kappa, factor="condensed", condensed_gamma=1e2)
    assert np.allclose(loose, ref, rtol=1e-8, atol=1e-10)
    assert weak.krylov_iterations > solver.krylov_iterations


def test_condensed_needs_a_pressure_field(comm):
    from core_helpers import saint_venant, stacked_boxes

    from spinefem.mechanics.bodies import RigidBody

    msh, ft = stacked_boxes(comm, n=(2, 2, 2), size=(4.0, 3.0), blocks=((0.0, 1.0),))
    u, F, J, _ = saint_venant(msh, degree=1)
    c = RigidCoupling(u, F, J, [RigidBody("S1", (0.0, 0.0, -0.5), ft, (1,))])
    with pytest.raises(InputError, match="displacement-pressure"):
        NewtonSolver(c, SolverParameters(factor="condensed"))


def test_chord_contraction_decides_when_to_renew(comm):
    """A demanding contraction renews the tangent more often (toward Newton's count)."""
    _, loose, _ = _solve(comm, False, factorisation="chord", chord_contraction=0.9)
    _, strict, _ = _solve(comm, False, factorisation="chord", chord_contraction=0.001)
    assert strict.factorisations > loose.factorisations


@pytest.mark.parametrize("kw, name", [({"factor": "cholesky"}, "factor"),
                                      ({"factorisation": "sometimes"}, "factorisation"),
                                      ({"chord_contraction": 2.0}, "chord_contraction"),
                                      ({"max_chord_steps": 0}, "max_chord_steps"),
                                      ({"factor": "ldlt", "linear_solver": "superlu_dist"},
                                       "factor"),
                                      ({"factor": "condensed", "linear_solver": "superlu_dist"},
                                       "factor"),
                                      ({"condensed_gamma": 0.0}, "condensed_gamma")])
def test_bad_options_raise_one_line_input_error(kw, name):
    with pytest.raises(InputError) as exc:
        SolverParameters(**kw)
    msg = str(exc.value)
    assert "\n" not in msg and f"solver.{name}" in msg
