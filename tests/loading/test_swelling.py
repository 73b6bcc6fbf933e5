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
