"""The same nonlinear answers distributed over ranks as in a serial run.

The model below is solved in the test's own run and in a second process on another number of
ranks: under ``mpirun -n N`` (N > 1) the test's run is distributed and the second process is
serial (one plain ``python``); in a serial run the test's run is serial and the second process
is ``mpirun -n 2``. Either way a distributed solve is compared with a serial one: rotations,
translations and reactions of every converged increment agree to 1e-8 relative, with the same
Newton iterations.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from mpi4py import MPI

import numpy as np
from core_helpers import three_bodies

from spinefem.mechanics.bodies import FollowerForce
from spinefem.mechanics.coupling import RigidCoupling
from spinefem.mechanics.solver import NewtonSolver, SolverParameters

HERE = Path(__file__).resolve().parent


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


def write_run(path: str) -> None:
    """Solve on COMM_WORLD and write the answers to ``path`` (.npz) on rank 0."""
    values, iterations = _run(MPI.COMM_WORLD)
    if MPI.COMM_WORLD.rank == 0:
        np.savez(path, values=values, iterations=np.asarray(iterations),
                 ranks=MPI.COMM_WORLD.size)


def _other_run(tmp: Path) -> tuple[np.ndarray, list[int], int]:
    """The answers of a process on 1 rank (if this run is distributed) or on 2 (if serial)."""
    comm = MPI.COMM_WORLD
    result = None
    if comm.rank == 0:
        out = tmp / "other.npz"
        code = ("import sys; import spinefem; sys.path.insert(0, sys.argv[2]); "
                "import test_mpi; test_mpi.write_run(sys.argv[1])")
        cmd = [sys.executable, "-c", code, str(out), str(HERE)]
        if comm.size == 1:
            mpirun = Path(sys.executable).with_name("mpirun")
            cmd = [str(mpirun) if mpirun.exists() else "mpirun", "-n", "2", *cmd]
        # the launcher's variables of this job would make the child join it
        env = {k: v for k, v in os.environ.items()
               if not k.startswith(("PMI_", "PMIX_", "HYDRA_", "MPIR_", "OMPI_",
                                    "MPI_LOCALNRANKS", "MPI_LOCALRANKID"))}
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=900)
        if proc.returncode == 0:
            data = np.load(out)
            result = (data["values"], data["iterations"].tolist(), int(data["ranks"]))
        else:
            result = f"exit {proc.returncode}: {proc.stderr[-2000:]}"
    result = comm.bcast(result, root=0)
    assert not isinstance(result, str), result
    return result


def test_distributed_equals_serial(mpi_tmp_path):
    here, its_here = _run(MPI.COMM_WORLD)
    other, its_other, ranks = _other_run(mpi_tmp_path)
    assert ranks == (2 if MPI.COMM_WORLD.size == 1 else 1)
    world, alone = (here, other) if MPI.COMM_WORLD.size > 1 else (other, here)
    assert world.shape == alone.shape
    scale = np.abs(alone).max(axis=0) + 1e-300
    # entries that vanish by symmetry compare against the largest entry of their kind
    err = np.abs(world - alone).max() / np.abs(alone).max()
    assert err < 1e-8, err
    big = np.abs(alone) > 1e-6 * np.abs(alone).max()
    assert np.all(np.abs(world - alone)[big] <= 1e-8 * np.abs(alone)[big] + 1e-12 * scale.max())
    assert its_here == its_other
