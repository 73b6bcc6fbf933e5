"""Fuzzing ``--task``: generated task TOML files, valid and broken, given to ``spinefem lifting
--task FILE --no-fe`` (the task is read and checked, the load model run and its results written;
no FE model is built).

Documents set random keys of the task schema (in range, at and beyond the bounds, of the wrong
type), unknown keys, one posture or a sequence of them (possibly empty), a ``[task]`` wrapper,
and damaged copies of the shipped tasks. Every one exits 0 or 2, a failure one line and no
traceback.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path
from typing import Any

import pytest
from fuzzing import (
    NASTY,
    PROFILES,
    TEXT,
    assert_clean,
    damaged,
    fuzz,
    leaf_values,
    run_cli,
    schema_leaves,
    scratch,
    toml_document,
    toml_value,
    toml_values,
)
from hypothesis import strategies as st

pytestmark = pytest.mark.serial  # in-process command lines, one example at a time

DATA = Path(__file__).resolve().parents[2] / "spinefem" / "data"


@cache
def _leaves() -> dict[str, list[Any]]:
    from spinefem.occupational.task import Load, Posture, Worker

    return {"worker": schema_leaves(Worker), "load": schema_leaves(Load),
            "posture": schema_leaves(Posture)}


@st.composite
def table(draw: Any, name: str) -> dict[str, Any]:
    """A table of the task (``worker``, ``load`` or one posture), right or wrong."""
    out: dict[str, Any] = {}
    for leaf in draw(st.lists(st.sampled_from(_leaves()[name]), max_size=5, unique_by=id)):
        out[leaf.key] = draw(leaf_values(leaf))
    if draw(st.integers(0, 6)) == 0:
        out[draw(TEXT.filter(bool))] = draw(toml_values(0))
    return out


def _tables(prefix: str, data: dict[str, Any]) -> str:
    """TOML text of a table (``[prefix]`` header then its keys)."""
    body = "".join(f"{k if k.isidentifier() else toml_value(k)} = {toml_value(v)}\n"
                   for k, v in data.items())
    return f"[{prefix}]\n{body}"


@st.composite
def task_file(draw: Any) -> bytes:
    """The bytes of a task file."""
    kind = draw(st.sampled_from(["generated", "generated", "generated", "damaged", "odd"]))
    if kind == "damaged":
        name = draw(st.sampled_from(sorted(p.name for p in DATA.glob("task_*.toml"))))
        return draw(damaged((DATA / name).read_text()))
    if kind == "odd":  # values where tables belong, a stray top-level key
        key = draw(st.sampled_from(["worker", "load", "posture", "name", "task", "postures"]))
        value = draw(st.one_of(NASTY, toml_values(1)))
        return toml_document([(key, value)]).encode()
    wrap = "task." if draw(st.integers(0, 5)) == 0 else ""
    parts = []
    if draw(st.booleans()):
        parts.append(f"{wrap}name = {toml_value(draw(st.one_of(TEXT, NASTY)))}\n")
    for name in ("worker", "load"):
        if draw(st.booleans()):
            parts.append(_tables(wrap + name, draw(table(name))))
    shape = draw(st.sampled_from(["one", "sequence", "none", "empty"]))
    if shape == "one":
        parts.append(_tables(wrap + "posture", draw(table("posture"))))
    elif shape == "sequence":
        for posture in draw(st.lists(table("posture"), min_size=1, max_size=4)):
            parts.append("[" + _tables(wrap + "posture", posture).replace("]\n", "]]\n", 1))
    elif shape == "empty":
        parts.append(f"{wrap}posture = []\n")
    return "".join(parts).encode()


@PROFILES
def test_lifting_takes_any_task_file(profile):
    def check(data: bytes) -> None:
        with scratch() as tmp:
            path = tmp / "task.toml"
            path.write_bytes(data)
            out = tmp / "out"
            code, _, err = run_cli(["-q", "lifting", "--task", str(path), "--no-fe", "--out",
                                    str(out)])
            assert_clean(code, err, data[:600], codes=(0, 2))
            if code == 0:
                assert (out / "summary.json").is_file()

    fuzz(profile, task_file(), check)


def test_a_generated_sequence_is_read():
    """The generator's layout of a sequence is what the task reader takes."""
    text = (_tables("load", {"mass_kg": 20.0}) + "[" + _tables("posture", {
        "kind": "stoop", "trunk_flexion_deg": 60.0}).replace("]\n", "]]\n", 1) + "[" + _tables(
        "posture", {"kind": "upright"}).replace("]\n", "]]\n", 1))
    with scratch() as tmp:
        path = tmp / "task.toml"
        path.write_text(text)
        code, _, err = run_cli(["-q", "lifting", "--task", str(path), "--no-fe", "--out",
                                str(tmp / "out")])
        assert code == 0, err
        assert (tmp / "out" / "postures.csv").read_text().count("stoop") == 2  # a row a level


def test_a_name_with_a_control_character_is_one_line():
    """Found by the fuzz test: such a name reached the figure titles (font warnings)."""
    with scratch() as tmp:
        path = tmp / "task.toml"
        path.write_text('name = "bag\\u0092"\n')
        code, _, err = run_cli(["-q", "lifting", "--task", str(path), "--no-fe", "--out",
                                str(tmp / "out")])
    assert code == 2 and "task.name" in err and "U+0092" in err, err
