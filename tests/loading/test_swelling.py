"""The swelling pre-step's first increment (swelling.increment) changes the path, not the state."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from spinefem.config import load_config
from spinefem.errors import InputError
from spinefem.segment import Segment

COARSE = Path(__file__).parents[1] / "data" / "coarse.toml"


def _swollen(comm, increment: float) -> tuple[Segment, list]:
    config = load_config(COARSE)
    config = dataclasses.replace(
        config, swelling=dataclasses.replace(config.swelling, increment=increment))
    seg = Segment(config, segment="L4-S1", stage="intact", comm=comm)
    return seg, seg.swell()


def test_one_swelling_increment_reaches_the_state_of_ten(comm):
    one, states_one = _swollen(comm, 1.0)
    ten, states_ten = _swollen(comm, 0.1)
    assert len(states_one) < len(states_ten)
    assert states_ten[0].load == pytest.approx(0.1 * one.config.swelling.dT)
    for lv, p in one.nucleus_pressure().items():
        assert p == pytest.approx(ten.nucleus_pressure()[lv], rel=1e-8)
        assert p > 0
    for name, q in one.coupling.q_by_body.items():
        np.testing.assert_allclose(q, ten.coupling.q_by_body[name], rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("value", [0.0, 1.5])
def test_swelling_increment_out_of_range_is_an_input_error(tmp_path, value):
    path = tmp_path / "bad.toml"
    path.write_text(f"[swelling]\nincrement = {value}\n")
    with pytest.raises(InputError, match=r"swelling\.increment"):
        load_config(path)


def _lf_force(state) -> float:
    return state.ligaments["L4-L5 LF"]["force_N"]


def test_the_ligament_pretension_ramps_with_the_swelling_to_the_same_equilibrium(comm):
    """The LF pre-tension (a negative slack) grows with the swelling; the end state is the one
    reached with the pre-tension applied at once, and the laws are the configured ones."""
    from spinefem.loading.ramp import free_all, ramp

    config = load_config(COARSE)
    assert config.ligaments.slack_LF < 0  # the shipped calibration pre-tensions the LF
    config = dataclasses.replace(
        config, swelling=dataclasses.replace(config.swelling, increment=0.1))
    ramped = Segment(config, segment="L4-L5", stage="intact", comm=comm)
    assert ramped.pretensioned
    states = ramped.swell()
    assert _lf_force(states[0]) < 0.3 * _lf_force(states[-1])
    assert _lf_force(states[-1]) > 0
    for lig in ramped.ligaments:
        assert lig.law == config.ligaments.law(lig.name, lig.level)

    at_once = Segment(config, segment="L4-L5", stage="intact", comm=comm)
    free_all(at_once)
    swelling, dT = at_once.formulation.swelling, config.swelling.dT

    def apply(lam: float) -> None:
        swelling.value = lam * dT

    old = ramp(at_once, "swelling", apply, [1.0], dT, None, initial_increment=0.1)
    assert _lf_force(states[-1]) == pytest.approx(_lf_force(old[-1]), rel=1e-6)
    for name, q in ramped.coupling.q_by_body.items():
        np.testing.assert_allclose(q, at_once.coupling.q_by_body[name], rtol=1e-6, atol=1e-8)
    for lv, p in ramped.nucleus_pressure().items():
        assert p == pytest.approx(at_once.nucleus_pressure()[lv], rel=1e-6)


def test_pretension_fraction_scales_only_negative_slacks():
    from spinefem.mechanics.ligaments.laws import LigamentOptions

    opts = LigamentOptions(slack_LF=-1.2, slack_ISL=0.5)
    none = LigamentOptions(slack_ISL=0.5)
    assert opts.law("LF", "L4-L5", pretension=0.0) == none.law("LF", "L4-L5")
    half = LigamentOptions(slack_LF=-0.6, slack_ISL=0.5)
    assert opts.law("LF", "L4-L5", pretension=0.5) == half.law("LF", "L4-L5")
    assert opts.law("ISL", "L4-L5", pretension=0.0) == opts.law("ISL", "L4-L5")
    with pytest.raises(ValueError, match="pretension"):
        opts.law("LF", "L4-L5", pretension=1.5)
