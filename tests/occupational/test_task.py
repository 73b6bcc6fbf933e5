"""Task descriptions: TOML and option loading, and one-line errors for malformed tasks."""

from __future__ import annotations

import copy
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spinefem.errors import InputError
from spinefem.occupational.loadmodel import Anthropometry, LoadModelParameters, Muscles
from spinefem.occupational.task import (
    CANONICAL_TASKS,
    Load,
    Posture,
    Task,
    Worker,
    load_task,
    parse_task,
    task_from_options,
)

VALID = {
    "name": "a lift",
    "worker": {"body_mass_kg": 70.0, "stature_mm": 1750.0},
    "load": {"mass_kg": 25.0, "hold": "both_hands_front", "side": "right"},
    "posture": {"kind": "stoop", "trunk_flexion_deg": 60.0, "load_distance_mm": 400.0,
                "lateral_lean_deg": 0.0, "twist_deg": 0.0},
}


def test_defaults_are_a_reference_worker():
    task = Task()
    assert task.worker.body_mass_kg == 73.0 and task.worker.stature_mm == 1760.0
    src = {f: Worker.__dataclass_fields__[f].metadata["source"] for f in ("body_mass_kg",
                                                                           "stature_mm")}
    assert all("ICRP" in s for s in src.values())
    assert task.posture.load_distance_mm is None


def test_every_parameter_has_unit_source_and_bounds():
    import dataclasses

    for cls in (Worker, Load, Posture, *[type(getattr(LoadModelParameters(), f.name))
                                         for f in dataclasses.fields(LoadModelParameters)]):
        for f in dataclasses.fields(cls):
            assert f.metadata.get("unit") and f.metadata.get("source"), (cls, f.name)
            assert "bounds" in f.metadata or "choices" in f.metadata, (cls, f.name)


def test_parse_valid_task_and_round_trip():
    task = parse_task(copy.deepcopy(VALID))
    assert task.load.mass_kg == 25.0 and task.posture.kind == "stoop"
    assert parse_task(task.to_dict()) == task
    assert parse_task({"task": copy.deepcopy(VALID)}) == task  # inside a [task] table
    assert isinstance(parse_task({"worker": {"body_mass_kg": 80}}).worker.body_mass_kg, float)


def test_toml_file_with_a_sequence(mpi_tmp_path, comm):
    path = mpi_tmp_path / "lift.toml"
    if comm.rank == 0:
        path.write_text('name = "whole lift"\n[load]\nmass_kg = 20\n'
                        '[[posture]]\nkind = "squat"\ntrunk_flexion_deg = 45\n'
                        '[[posture]]\nkind = "upright"\n', encoding="utf-8")
    comm.barrier()
    task = load_task(path)
    assert len(task.postures) == 2
    assert task.postures[0].trunk_flexion_deg == 45.0 and task.postures[1].kind == "upright"
    assert parse_task(task.to_dict()) == task


def test_canonical_tasks_load():
    for name in CANONICAL_TASKS:
        task = Task.canonical(name)
        assert task.load.mass_kg == 50.0 and task.name
        assert all(p.kind in ("stoop", "squat", "upright") for p in task.postures)
    assert Task.carry_shoulder_50kg().load.hold == "shoulder"
    with pytest.raises(InputError, match="unknown canonical task"):
        Task.canonical("nope")


def test_task_from_options():
    task = task_from_options(mass_kg=50, posture="squat", trunk_flexion_deg=40,
                             load_distance_mm=300, hold="both_hands_front", body_mass_kg=None)
    assert task.load.mass_kg == 50.0 and task.posture.kind == "squat"
    assert task.posture.load_distance_mm == 300.0 and task.worker.body_mass_kg == 73.0
    base = Task.canonical("carry_back_50kg")
    assert task_from_options(base, mass_kg=30).load.hold == "back"
    with pytest.raises(InputError) as err:
        task_from_options(mass_kg=-5)
    assert str(err.value).startswith("task.load.mass_kg = -5: must be >= 0 kg")
    with pytest.raises(InputError, match="--colour: unknown task option"):
        task_from_options(colour="red")


@pytest.mark.parametrize("change, message", [
    ({"load": {"mass_kg": -5}}, "task.load.mass_kg = -5: must be >= 0 kg"),
    ({"load": {"mass_kg": 1e4}}, "task.load.mass_kg = 10000.0: must be <= 200 kg"),
    ({"load": {"mass_kg": "heavy"}}, "task.load.mass_kg = 'heavy': must be a number"),
    ({"load": {"hold": "teeth"}}, "task.load.hold = 'teeth': must be one of"),
    ({"load": {"weight": 3}}, "task.load.weight: unknown key"),
    ({"worker": {"stature_mm": True}}, "task.worker.stature_mm = true: must be a number"),
    ({"worker": 3}, "task.worker = 3: must be a table"),
    ({"posture": {"kind": "kneel"}}, "task.posture.kind = 'kneel': must be one of"),
    ({"posture": [{"trunk_flexion_deg": 10}, {"trunk_flexion_deg": 200}]},
     "task.posture[1].trunk_flexion_deg = 200: must be <= 120 deg"),
    ({"posture": []}, "task.posture = []: must hold at least one posture"),
    ({"posture": "stoop"}, "task.posture = 'stoop': must be a table or an array of tables"),
    ({"posture": {"load_distance_mm": math.nan}}, "task.posture.load_distance_mm = nan"),
    ({"speed": 2}, "task.speed: unknown key"),
])
def test_malformed_tasks_give_one_line(change, message):
    data = {**copy.deepcopy(VALID), **change}
    with pytest.raises(InputError) as err:
        parse_task(data)
    text = str(err.value)
    assert text.startswith(message), text
    assert "\n" not in text


def test_file_errors_are_one_line(mpi_tmp_path, comm):
    bad = mpi_tmp_path / "bad.toml"
    if comm.rank == 0:
        bad.write_text("[load\nmass_kg = 3\n", encoding="utf-8")
    comm.barrier()
    for path, msg in ((mpi_tmp_path / "missing.toml", "does not exist"),
                      (bad, "is not valid TOML")):
        with pytest.raises(InputError, match=msg) as err:
            load_task(path)
        assert "\n" not in str(err.value)


def test_direct_construction_is_validated():
    with pytest.raises(InputError, match=r"body_mass_kg = -1: must be >= 30 kg"):
        Worker(body_mass_kg=-1)
    with pytest.raises(InputError, match="hold = 'head'"):
        Load(hold="head")
    assert Posture(trunk_flexion_deg=30).trunk_flexion_deg == 30.0
    assert isinstance(Posture(trunk_flexion_deg=30).trunk_flexion_deg, float)
    with pytest.raises(InputError, match=r"loadmodel.Muscles.extensor_moment_arm_mm = 0"):
        Muscles(extensor_moment_arm_mm=0.0)
    with pytest.raises(InputError, match=r"loadmodel\.Anthropometry\.arm_com"):
        Anthropometry(arm_com=2.0)


# ------------------------------------------------------------------------------------------------
# A few dozen malformed tasks: take a valid task, break one leaf (or add a stray key).

LEAVES = [(t, k) for t in ("worker", "load", "posture") for k in VALID[t]]
BAD_VALUES = st.one_of(
    st.text(max_size=8), st.booleans(), st.lists(st.integers(), max_size=2),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-10**6, max_value=10**6),
)


def _is_valid_leaf(table: str, key: str, value) -> bool:
    cls = {"worker": Worker, "load": Load, "posture": Posture}[table]
    try:
        cls(**{key: value})
    except (InputError, TypeError):
        return False
    return True


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(leaf=st.sampled_from(LEAVES), value=BAD_VALUES, stray=st.booleans(),
       as_sequence=st.booleans())
def test_malformed_tasks_hypothesis(leaf, value, stray, as_sequence):
    table, key = leaf
    data = copy.deepcopy(VALID)
    if stray:
        key = "x_" + key
    elif _is_valid_leaf(table, key, value):
        return  # the generated value happens to be valid: nothing to reject
    data[table][key] = value
    where = f"task.{table}"
    if as_sequence and table == "posture":
        data["posture"] = [copy.deepcopy(VALID["posture"]), data["posture"]]
        where = "task.posture[1]"
    with pytest.raises(InputError) as err:
        parse_task(data)
    text = str(err.value)
    assert "\n" not in text
    assert text.startswith(f"{where}.{key}"), text
