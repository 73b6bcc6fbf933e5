"""Segment state on disk (spinefem.checkpoint): the arrays of a state file, and a state saved
without the follower magnitudes (coarse mesh)."""

from pathlib import Path

import numpy as np
import pytest

from spinefem.config import load_config
from spinefem.segment import Segment

COARSE = Path(__file__).parent / "data" / "coarse.toml"
#: the arrays of a state file (spinefem.checkpoint): resumed runs read exactly these
ARRAYS = {"z", "modes", "values", "bodies", "alpha", "swelling", "neutral_levels", "neutral",
          "load_factor", "dofs", "followers"}


@pytest.fixture(scope="module")
def swollen():
    from mpi4py import MPI

    seg = Segment(load_config(COARSE), segment="L4-L5", stage="disc", comm=MPI.COMM_WORLD)
    seg.swell()
    return seg


def _rank_file(directory: Path, comm) -> Path:
    return directory / f"rank{comm.rank}of{comm.size}.npz"


def test_a_state_file_holds_the_documented_arrays(swollen, comm, mpi_tmp_path):
    swollen.save_state(mpi_tmp_path / "s")
    with np.load(_rank_file(mpi_tmp_path / "s", comm)) as data:
        assert set(data.files) == ARRAYS
        assert list(data["bodies"]) == sorted(swollen.bodies)
        assert int(data["dofs"]) == swollen.dofs
        assert data["z"].size == swollen.solver.z.getLocalSize()
        assert float(data["swelling"]) == swollen.config.swelling.dT
    comm.barrier()
    assert not [p for p in (mpi_tmp_path / "s").iterdir() if p.name.startswith(".")]


def test_a_state_without_follower_magnitudes_loads_and_leaves_them(swollen, comm,
                                                                    mpi_tmp_path):
    swollen.save_state(mpi_tmp_path / "s")
    path = _rank_file(mpi_tmp_path / "s", comm)
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files if k != "followers"}
    np.savez(path, **arrays)
    comm.barrier()
    fresh = Segment(load_config(COARSE), segment="L4-L5", stage="disc", comm=comm)
    fresh.followers[0].magnitude = 12.5
    assert fresh.load_state(mpi_tmp_path / "s")
    assert fresh.followers[0].magnitude == 12.5
    np.testing.assert_array_equal(fresh.solver.z.getArray(), swollen.solver.z.getArray())
    assert fresh.neutral.keys() == swollen.neutral.keys()
    for lv, R in swollen.neutral.items():
        np.testing.assert_array_equal(fresh.neutral[lv], R)
    assert fresh.formulation.swelling.value == swollen.formulation.swelling.value
    for name, body in swollen.bodies.items():
        assert list(fresh.bodies[name].modes) == list(body.modes)
        np.testing.assert_array_equal(fresh.bodies[name].values, body.values)


def _compressed(refine: int, start=None):
    """The coarse disc stage at ``refine``, swollen, then under a 1000 N follower load.

    ``start``: (swollen, compressed) field states of another mesh: each load step is then
    solved in one increment from that state interpolated (mesh sequencing).
    """
    import dataclasses

    from mpi4py import MPI

    config = load_config(COARSE)
    if start is not None:
        config = dataclasses.replace(config, solver=dataclasses.replace(
            config.solver, initial_increment=1.0))
    seg = Segment(config, segment="L4-L5", stage="disc", comm=MPI.COMM_WORLD, refine=refine)
    if start is not None:
        seg.start_from(start[0])
    seg.swell()
    swollen = seg.field_state()
    if start is not None:
        seg.start_from(start[1])
    seg.compression(1000.0, follower=True)
    return seg, (swollen, seg.field_state())


def test_a_finer_mesh_started_from_a_coarser_equilibrium_reaches_the_ramps():
    coarse, states = _compressed(1)
    ramped, _ = _compressed(2)
    sequenced, _ = _compressed(2, start=states)
    assert sequenced.dofs == ramped.dofs > coarse.dofs
    for name, q in ramped.coupling.q_by_body.items():
        np.testing.assert_allclose(sequenced.coupling.q_by_body[name], q, rtol=0, atol=1e-9)
    for lv, p in ramped.nucleus_pressure().items():
        assert sequenced.nucleus_pressure()[lv] == pytest.approx(p, rel=1e-8)
    # one increment per load step from the interpolated state, against the ramp's
    assert len(sequenced.solver.records) == 2 < len(ramped.solver.records)
    assert sequenced.solver.total_iterations < ramped.solver.total_iterations


def test_a_field_state_of_another_segment_is_refused(swollen):
    from spinefem.checkpoint import FieldState
    from spinefem.errors import InputError

    state = swollen.field_state()
    with pytest.raises(InputError, match="bodies"):
        swollen.start_from(FieldState(state.w, {"L3": np.zeros(6), **state.q}))
