"""Fuzzing ``--config``: generated TOML files, valid and broken, given to ``spinefem config show``.

Documents set random keys of the schema (values in range, at and beyond the bounds, of the
wrong type), unknown keys, values where tables belong, and damaged copies of a whole valid
configuration (truncated, overwritten, bytes changed). Every one exits 0 or 2, a failure one
line and no traceback.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path
from typing import Any

import pytest
from fuzzing import (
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
    toml_values,
)
from hypothesis import strategies as st

pytestmark = pytest.mark.serial  # in-process command lines, one example at a time

ROOT = Path(__file__).resolve().parents[2]
COARSE = ROOT / "tests" / "data" / "coarse.toml"


@cache
def config_leaves() -> list[Any]:
    from spinefem.config import ModelConfig

    return schema_leaves(ModelConfig)


@st.composite
def assignment(draw: Any) -> tuple[str, Any]:
    """One ``key = value`` of a configuration file, right or wrong."""
    leaves = config_leaves()
    leaf = draw(st.sampled_from(leaves))
    kind = draw(st.sampled_from(["leaf", "leaf", "leaf", "unknown", "table_as_value"]))
    if kind == "leaf":
        return leaf.key, draw(leaf_values(leaf))
    parts = leaf.key.split(".")
    if kind == "unknown":
        cut = draw(st.integers(0, len(parts) - 1))
        name = draw(st.one_of(TEXT.filter(bool), st.sampled_from(["x", "refine2", "c1_"])))
        return ".".join([*parts[:cut], name]), draw(toml_values(0))
    cut = draw(st.integers(1, max(len(parts) - 1, 1)))
    return ".".join(parts[:cut]), draw(toml_values(1))


def documents() -> st.SearchStrategy:
    """Whole configuration files: generated documents, or damaged copies of valid ones."""
    from spinefem.config import load_config, to_toml

    full = to_toml(load_config())
    generated = st.lists(assignment(), max_size=6).map(lambda a: toml_document(a).encode())
    return st.one_of(generated, generated, damaged(full), damaged(COARSE.read_text()))


@PROFILES
def test_config_show_takes_any_file(profile):
    def check(data: bytes) -> None:
        with scratch() as tmp:
            path = tmp / "config.toml"
            path.write_bytes(data)
            code, out, err = run_cli(["-q", "config", "show", "--config", str(path)])
        assert_clean(code, err, data[:400], codes=(0, 2))
        if code == 0:
            assert out.strip()

    fuzz(profile, documents(), check)


def test_valid_documents_are_accepted():
    """The generator's in-range values do pass (the fuzz test is not all rejections)."""
    with scratch() as tmp:
        path = tmp / "config.toml"
        path.write_text(toml_document([("mesh.refine", 2), ("materials.annulus.c1", 0.02),
                                       ("solver.line_search", "basic")]))
        code, out, err = run_cli(["-q", "config", "show", "--config", str(path)])
    assert code == 0, err
    assert "refine = 2" in out
