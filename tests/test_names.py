"""Directions, stages and ramps of the load protocols."""

from __future__ import annotations

import numpy as np
import pytest

from spinefem.errors import InputError
from spinefem.names import (
    direction_axis,
    facets_in_stage,
    ligaments_in_stage,
    nucleus_in_stage,
    parse_directions,
    ramp_fractions,
    segment_levels,
)


def test_direction_axes_follow_the_conventions():
    assert np.array_equal(direction_axis("flexion"), [0, 1, 0])
    assert np.array_equal(direction_axis("extension"), [0, -1, 0])
    assert np.array_equal(direction_axis("lateral_bending_right"), [1, 0, 0])
    assert np.array_equal(direction_axis("axial_rotation_left"), [0, 0, 1])
    assert len(parse_directions("all")) == 6


def test_stages_are_cumulative():
    assert not nucleus_in_stage("annulus_only") and nucleus_in_stage("disc")
    assert ligaments_in_stage("disc") == ()
    assert ligaments_in_stage("PLL") == ("ALL", "PLL")
    assert not facets_in_stage("PLL") and facets_in_stage("facets")
    assert ligaments_in_stage("facets") == ("ALL", "PLL", "ITL")  # ITL with the arches
    assert ligaments_in_stage("ISL") == ("ALL", "PLL", "ITL", "CL", "LF", "ISL")
    assert ligaments_in_stage("intact") == ("ALL", "PLL", "ITL", "CL", "LF", "ISL", "SSL")


def test_ssl_is_another_name_of_intact():
    from spinefem.names import STAGES, parse_stage

    assert "SSL" not in STAGES
    assert parse_stage("SSL") == "intact"
    assert ligaments_in_stage("SSL") == ligaments_in_stage("intact")


def test_ramp_lands_on_recorded_moments():
    assert np.allclose(ramp_fractions(10.0), [0.1, 0.25, 0.5, 0.75, 1.0])
    assert np.allclose(ramp_fractions(7.5), [1 / 7.5, 2.5 / 7.5, 5 / 7.5, 1.0])


@pytest.mark.parametrize("call", [lambda: parse_directions("twist"),
                                  lambda: segment_levels("L3-L4"),
                                  lambda: ramp_fractions(-1.0),
                                  lambda: nucleus_in_stage("bones")])
def test_bad_names_are_input_errors(call):
    with pytest.raises(InputError):
        call()


def test_swelling_dT_override_is_checked_against_the_config_range():
    from spinefem.names import parse_swelling_dT

    assert parse_swelling_dT(None) is None
    assert parse_swelling_dT(0) == 0.0 and parse_swelling_dT(1.0) == 1.0
    for bad in (-0.01, 1.5):
        with pytest.raises(InputError, match=r"--swelling-dT = .* \(allowed range \[0, 1\] degC\)"):
            parse_swelling_dT(bad)
    with pytest.raises(InputError, match=r"--swelling-dT = nan: must be a finite number"):
        parse_swelling_dT(float("nan"))
