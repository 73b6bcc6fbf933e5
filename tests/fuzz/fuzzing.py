"""What the fuzz tests share: the two hypothesis profiles, the in-process command line, the check
of its outcome, and strategies for TOML documents and the bytes of a damaged file.

Profiles: ``fast`` (:data:`FAST_EXAMPLES` examples per input kind, in the default suite) and
``slow`` (:data:`SLOW_EXAMPLES`, the tests marked ``slow``: ``pytest -m slow tests/fuzz``).
``SPINEFEM_FUZZ_EXAMPLES=N`` sets the count of both.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime
import io
import json
import math
import os
import tempfile
import typing
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spinefem.cli import main

FAST_EXAMPLES = 50
SLOW_EXAMPLES = 1000

_override = os.environ.get("SPINEFEM_FUZZ_EXAMPLES")
for _name, _count in (("fast", FAST_EXAMPLES), ("slow", SLOW_EXAMPLES)):
    settings.register_profile(
        f"spinefem-fuzz-{_name}", max_examples=int(_override or _count), deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                               HealthCheck.filter_too_much, HealthCheck.large_base_example])

#: parametrize a fuzz test over the two profiles (the slow one marked ``slow``)
PROFILES = pytest.mark.parametrize(
    "profile", ["fast", pytest.param("slow", marks=pytest.mark.slow)])

#: the exit codes a command may end with on any input (0 success, 2 bad input, 3 non-convergence)
CLEAN_CODES = (0, 2, 3)


def fuzz(profile: str, strategy: st.SearchStrategy, check: Callable[[Any], None]) -> None:
    """Run ``check(example)`` on the examples of ``strategy`` under ``profile``."""
    settings(settings.get_profile(f"spinefem-fuzz-{profile}"))(given(strategy)(check))()


def run_cli(argv: list[str]) -> tuple[int, str, str]:
    """``spinefem ARGV`` in this process: (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            code = main(argv)
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
    return code, out.getvalue(), err.getvalue()


def assert_clean(code: int, err: str, what: str, codes: tuple[int, ...] = CLEAN_CODES) -> None:
    """A command's outcome a user can act on: an allowed exit code, and no traceback.

    A failure (exit 2 or 3) prints exactly one line on stderr, ``spinefem: error: ...``.
    """
    assert "Traceback" not in err, (what, err)
    assert code in codes, (code, what, err)
    if code != 0:
        lines = [line for line in err.splitlines() if line.strip()]
        assert len(lines) == 1, (what, err)
        assert lines[0].startswith("spinefem: error: ") and len(lines[0]) > 30, (what, err)


@contextlib.contextmanager
def scratch() -> Any:
    """A fresh directory for one example (hypothesis runs many examples per test call)."""
    with tempfile.TemporaryDirectory(prefix="spinefem-fuzz-") as tmp:
        yield Path(tmp)


# ------------------------------------------------------------------------------------------------
# TOML values and documents.

#: text a TOML file can hold (no surrogates, which UTF-8 cannot encode)
TEXT = st.text(st.characters(blacklist_categories=("Cs",)), max_size=12)

FLOATS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, 5e-324, 1e308, -1e308, 0.5, 1.0, 2.0, 100.0, -1.0]))
INTS = st.one_of(st.integers(-10, 10), st.integers(), st.sampled_from(
    [2**63 - 1, -(2**63), 10**400, -(10**400), 2**1100]))
#: values that break careless readers: beyond the float range, not finite, empty, odd text
NASTY = st.sampled_from([
    10**400, -(10**400), 2**63, -(2**63) - 1, math.nan, math.inf, -math.inf, -0.0, 5e-324,
    1e308, "", " ", "\x00", "\u00e9", "1e999", "nan", "inf", "0x10", "1_000", [], {}, [[]],
    [1, "a"], {"": 1}, datetime.date(1, 1, 1), datetime.time(0, 0), True, False, 0, -1])
SCALARS = st.one_of(
    NASTY,
    FLOATS, INTS, st.booleans(), TEXT,
    st.dates(), st.datetimes(), st.times(),
    st.datetimes(timezones=st.just(datetime.UTC)))


def toml_values(depth: int = 2) -> st.SearchStrategy:
    """Any TOML value: scalars, arrays and inline tables (to ``depth`` levels)."""
    if depth <= 0:
        return SCALARS
    inner = toml_values(depth - 1)
    return st.one_of(SCALARS, st.lists(inner, max_size=3),
                     st.dictionaries(st.sampled_from(["a", "b", "x", "key"]), inner, max_size=2))


def toml_key(key: str) -> str:
    """A TOML key: bare if it can be, else a quoted basic string."""
    if key and all(c.isascii() and (c.isalnum() or c in "-_") for c in key):
        return key
    return json.dumps(key, ensure_ascii=False)


def toml_value(value: Any) -> str:
    """The TOML text of a value (inline tables for dicts)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, datetime.datetime | datetime.date | datetime.time):
        return value.isoformat()
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{toml_key(k)} = {toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(type(value))


def toml_document(assignments: list[tuple[str, Any]]) -> str:
    """A TOML document of dotted-key assignments (``a.b.c = value``), one a line.

    Assignments may clash (a key set twice, a value where a table is); such a document is not
    valid TOML, which is one more kind of bad input.
    """
    return "".join(f"{'.'.join(toml_key(p) for p in key.split('.'))} = {toml_value(v)}\n"
                   for key, v in assignments)


@st.composite
def damaged(draw: Any, text: str) -> bytes:
    """The bytes of ``text`` damaged as a file can be: truncated, overwritten, bytes changed."""
    data = text.encode("utf-8")
    how = draw(st.sampled_from(["truncate", "garbage", "flip", "insert", "empty", "binary"]))
    if how == "truncate":
        return data[: draw(st.integers(0, max(len(data) - 1, 0)))]
    if how == "garbage":
        return draw(st.binary(min_size=1, max_size=200))
    if how == "empty":
        return b""
    if how == "binary":
        return b"\x00\xff\xfe" + data
    at = draw(st.integers(0, max(len(data) - 1, 0)))
    junk = draw(st.binary(min_size=1, max_size=8))
    if how == "flip":
        return data[:at] + junk + data[at + len(junk):]
    return data[:at] + junk + data[at:]


# ------------------------------------------------------------------------------------------------
# The leaves of a parameter schema (spinefem.parameters) and values for them.


@dataclasses.dataclass(frozen=True)
class Leaf:
    """A leaf of a parameter schema: its dotted key, annotation and field metadata."""

    key: str
    tp: Any
    meta: Any


def schema_leaves(cls: type, prefix: str = "") -> list[Leaf]:
    """The leaves of the dataclass tree rooted at ``cls``."""
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        key = f"{prefix}.{f.name}" if prefix else f.name
        tp = hints[f.name]
        if isinstance(tp, type) and dataclasses.is_dataclass(tp):
            out.extend(schema_leaves(tp, key))
        else:
            out.append(Leaf(key, tp, f.metadata))
    return out


def _base(tp: Any) -> Any:
    args = [a for a in typing.get_args(tp) if a is not type(None)]
    return args[0] if args else tp


def leaf_values(leaf: Leaf) -> st.SearchStrategy:
    """Values for a leaf: in range, on and beyond its bounds, or of any TOML type."""
    tp, meta = _base(leaf.tp), leaf.meta
    options: list[st.SearchStrategy] = [toml_values(1), NASTY]
    if "choices" in meta:
        options.append(st.sampled_from(list(meta["choices"])))
    if tp is bool:
        options.append(st.booleans())
    if tp in (int, float) and "bounds" in meta:
        lo, hi = meta["bounds"]
        finite = [b for b in (lo, hi) if math.isfinite(b)]
        edges = [*finite, *(b - 1e-9 * max(1.0, abs(b)) for b in finite),
                 *(b + 1e-9 * max(1.0, abs(b)) for b in finite)]
        if tp is int:
            options.append(st.integers(int(max(lo, -1e6)) - 2, int(min(hi, 1e6)) + 2))
        else:
            options.append(st.floats(max(lo, -1e12), min(hi, 1e12)))
            if edges:
                options.append(st.sampled_from(edges))
    return st.one_of(options)
