"""Segment.moment: pure-moment landings, and a ramp resumed from a saved state (coarse mesh)."""

import itertools
from pathlib import Path

import numpy as np
import pytest

from spinefem.config import load_config
from spinefem.segment import Segment

COARSE = Path(__file__).parents[1] / "data" / "coarse.toml"
MARKS = [0.4, 1.0]  # 1 and 2.5 N*m of a 2.5 N*m ramp


class _Stop(Exception):
    pass


def _segment(comm) -> Segment:
    return Segment(load_config(COARSE), segment="L4-L5", stage="disc", comm=comm)


@pytest.fixture(scope="module")
def uninterrupted():
    from mpi4py import MPI

    seg = _segment(MPI.COMM_WORLD)
    seg.swell()
    n = len(seg.solver.records)
    states = seg.moment("lateral_bending_left", 2.5, marks=MARKS)
    RECORDS[:] = seg.solver.records[n:]
    return states


RECORDS: list = []  # the solver's increments of the uninterrupted ramp


def test_marks_are_pure_moment_equilibria(uninterrupted):
    marks = [s for s in uninterrupted if s.load in (1.0, 2.5)]
    assert [s.load for s in marks] == [1.0, 2.5]
    for s in marks:
        # lateral bending left: negative rotation about x; the applied moment is exactly the
        # target about the axis, nothing about the other two
        np.testing.assert_allclose(s.applied_moment_Nm, [-s.load, 0.0, 0.0], atol=1e-8)
        np.testing.assert_allclose(s.applied_force_N, 0.0, atol=1e-6)
    rot = [s.level_rotation_deg["L4-L5"][0] for s in uninterrupted]
    assert all(b < a for a, b in itertools.pairwise(rot))


def test_resume_after_a_mark_gives_the_same_numbers(uninterrupted, comm, mpi_tmp_path):
    seg = _segment(comm)
    seg.swell()
    saved = {}

    def stop_after_first_mark(state):
        if state.load == 1.0 and seg.progress:
            seg.save_state(mpi_tmp_path / "state")
            saved.update(seg.progress)
            raise _Stop

    with pytest.raises(_Stop):
        seg.moment("lateral_bending_left", 2.5, marks=MARKS, callback=stop_after_first_mark)

    fresh = _segment(comm)  # a new process would build the model again
    assert fresh.load_state(mpi_tmp_path / "state")
    rest = fresh.moment("lateral_bending_left", 2.5, marks=MARKS, resume=saved)
    assert rest[0].load > 1.0 and rest[-1].load == 2.5
    tail = uninterrupted[[s.load for s in uninterrupted].index(1.0) + 1:]
    assert len(rest) == len(tail)
    for a, b in zip(rest, tail, strict=True):
        np.testing.assert_allclose(a.level_rotation_deg["L4-L5"], b.level_rotation_deg["L4-L5"],
                                   rtol=0, atol=1e-9)
        np.testing.assert_allclose(a.applied_moment_Nm, b.applied_moment_Nm, atol=1e-9)


def test_marks_above_the_first_are_reached_in_moment_control(uninterrupted):
    controls = [r.control for r in RECORDS]
    # to 1 N*m: rotation ramp, then the release to the pure moment; to 2.5 N*m: moment only
    first_moment = controls.index("moment")
    assert "rotation" in controls[:first_moment]
    assert RECORDS[first_moment].load_factor == 1.0  # the release of the first mark
    assert set(controls[first_moment:]) == {"moment"}
    assert len(controls) > first_moment + 1


def test_a_failed_moment_control_goes_on_in_rotation_control(uninterrupted, comm, monkeypatch):
    """The fallback reaches the same pure-moment equilibrium at 2.5 N*m."""
    from spinefem.errors import ConvergenceError

    seg = _segment(comm)
    seg.swell()
    solve_path = seg.solver.solve_path
    calls = []

    def fail_the_moment_ramp(apply_load, **kw):
        if kw.get("control") == "moment":
            calls.append(kw)
            if len(calls) == 2:  # the first is the release of 1 N*m, the second the ramp on
                raise ConvergenceError("test: moment control fails")
        return solve_path(apply_load, **kw)

    monkeypatch.setattr(seg.solver, "solve_path", fail_the_moment_ramp)
    n = len(seg.solver.records)
    states = seg.moment("lateral_bending_left", 2.5, marks=MARKS)
    controls = [r.control for r in seg.solver.records[n:]]
    assert len(calls) == 3  # release of 1, the failed ramp, release of 2.5
    after_first = controls[controls.index("moment") + 1:]
    assert after_first[0] == "rotation" and after_first[-1] == "moment"
    a, b = states[-1], uninterrupted[-1]
    assert a.load == b.load == 2.5
    np.testing.assert_allclose(a.applied_moment_Nm, [-2.5, 0.0, 0.0], atol=1e-8)
    np.testing.assert_allclose(a.level_rotation_deg["L4-L5"], b.level_rotation_deg["L4-L5"],
                               rtol=0, atol=1e-6)


def test_rotation_control_to_every_mark_reaches_the_same_equilibria(uninterrupted, comm,
                                                                     monkeypatch):
    """With MOMENT_CONTROL_ABOVE_MARK off, every mark is reached by a rotation ramp across it
    and a release: the same pure-moment states, and no moment ramp between the marks."""
    from spinefem.loading import moment

    monkeypatch.setattr(moment, "MOMENT_CONTROL_ABOVE_MARK", False)
    seg = _segment(comm)
    seg.swell()
    n = len(seg.solver.records)
    states = seg.moment("lateral_bending_left", 2.5, marks=MARKS)
    controls = [r.control for r in seg.solver.records[n:]]
    # after the release of 1 N*m, 2.5 N*m is approached in rotation control again
    first_moment = controls.index("moment")
    assert "rotation" in controls[first_moment:] and controls[-1] == "moment"
    marks = [s for s in states if s.load in (1.0, 2.5)]
    ref = [s for s in uninterrupted if s.load in (1.0, 2.5)]
    assert [s.load for s in marks] == [1.0, 2.5]
    for a, b in zip(marks, ref, strict=True):
        np.testing.assert_allclose(a.applied_moment_Nm, [-a.load, 0.0, 0.0], atol=1e-8)
        np.testing.assert_allclose(a.level_rotation_deg["L4-L5"], b.level_rotation_deg["L4-L5"],
                                   rtol=0, atol=1e-6)


def test_load_state_refuses_another_model(comm, mpi_tmp_path):
    seg = _segment(comm)
    seg.swell()
    seg.save_state(mpi_tmp_path / "s")
    other = Segment(load_config(COARSE), segment="L4-S1", stage="disc", comm=comm)
    assert not other.load_state(mpi_tmp_path / "s")
    assert not other.load_state(mpi_tmp_path / "missing")
