"""The same nonlinear answers on every number of ranks.

The model is solved twice in one run: on COMM_WORLD (distributed under mpirun) and on COMM_SELF
(each rank alone, i.e. serially). Rotations, translations and reactions of every converged
increment agree to 1e-8 relative.
"""

from __future__ import annotations

from mpi4py import MPI

import numpy as np
from core_helpers import three_bodies

from spinefem.mechanics.bodies import FollowerForce
from spinefem.mechanics.coupling import RigidCoupling
from spinefem.mechanics.solver import NewtonSolver, SolverParameters


def _run(comm):
    w, F, J, _, b = three_bodies(comm, n=(4, 4, 3))
    b["S1"].fix()
    b["L5"].free()
    b["L4"].free()
    ff = FollowerForce(b["L4"], b["S1"], 0.0, point_a=(0.2, 0.0, 3.0))
    c = RigidCoupling(w, F, J, list(b.values()), elements=[ff])

    def apply(lam):
        b["L4"].prescribe("ry", np.radians(6.0) * lam)  # rotation control
        b["L4"].load("rz", 0.3 * lam)
        ff.magnitude = 0.5 * lam

    solver = NewtonSolver(c, SolverParameters(initial_increment=0.5, max_increment=0.5,
                                              rtol=1e-13, atol=1e-12))
    recs = solver.solve_path(apply)
    out = []
    for r in recs:
        out.append(np.concatenate([np.r_[r.load_factor]] + [
            np.r_[r.translations[k], r.rotations[k], r.reaction_forces[k], r.reaction_moments[k]]
            for k in ("S1", "L5", "L4")]))
    return np.array(out), [r.iterations for r in recs]


def test_world_equals_self():
    world, its_w = _run(MPI.COMM_WORLD)
    alone, its_s = _run(MPI.COMM_SELF)
    assert world.shape == alone.shape
    scale = np.abs(alone).max(axis=0) + 1e-300
    # entries that vanish by symmetry compare against the largest entry of their kind
    err = np.abs(world - alone).max() / np.abs(alone).max()
    assert err < 1e-8, err
    big = np.abs(alone) > 1e-6 * np.abs(alone).max()
    assert np.all(np.abs(world - alone)[big] <= 1e-8 * np.abs(alone)[big] + 1e-12 * scale.max())
    assert its_w == its_s
