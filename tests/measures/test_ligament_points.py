"""Ligament operating points read from result directories: a directory that is not a ROM run
is one InputError naming the file, not a traceback."""

from __future__ import annotations

import json

import pytest

from spinefem.errors import InputError
from spinefem.measures.ligaments import operating_points


def test_a_rom_case_record_gives_its_points(tmp_path):
    cases = tmp_path / "cases"
    cases.mkdir()
    state = {"applied_moment_Nm": [0.0, 2.5, 0.0],
             "ligaments": {"L4-L5 ALL": {"elongation_mm": 0.5, "force_N": 12.0}}}
    (cases / "flexion.json").write_text(json.dumps({"direction": "flexion", "states": [state]}))
    (tmp_path / "summary.json").write_text(json.dumps({"stage": "intact"}))
    points = operating_points(tmp_path)
    assert points == [{"level": "L4-L5", "ligament": "ALL", "stage": "intact",
                       "direction": "flexion", "moment_Nm": 2.5, "elongation_mm": 0.5,
                       "force_N": 12.0}]


def test_a_compression_record_is_one_input_error(tmp_path):
    cases = tmp_path / "cases"
    cases.mkdir()
    (cases / "compression.json").write_text(json.dumps({"complete": True, "states": []}))
    with pytest.raises(InputError, match=r"compression\.json is not the case record of a rom"):
        operating_points(tmp_path)
