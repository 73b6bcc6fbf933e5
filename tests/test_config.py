"""The configuration schema: defaults, overrides, and one-line errors that name the key."""

from __future__ import annotations

import dataclasses
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spinefem.config import ModelConfig, describe, load_config, parse_config, to_toml
from spinefem.errors import InputError


def _leaves(cfg, prefix=""):
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        key = f"{prefix}.{f.name}" if prefix else f.name
        if dataclasses.is_dataclass(value):
            yield from _leaves(value, key)
        else:
            yield key, f, value


def _nest(key, value):
    out = value
    for part in reversed(key.split(".")):
        out = {part: out}
    return out


def test_every_leaf_has_unit_and_source():
    for key, f, _ in _leaves(ModelConfig()):
        assert f.metadata.get("unit"), key
        assert f.metadata.get("source"), key


def test_defaults_are_valid_and_round_trip_through_toml(tmp_path):
    cfg = ModelConfig()
    path = tmp_path / "c.toml"
    path.write_text(to_toml(cfg))
    assert load_config(path) == cfg
    assert len(describe(cfg)) == len(list(_leaves(cfg)))


def test_override_changes_only_that_key(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[mesh]\nrefine = 2\n")
    cfg = load_config(path)
    assert cfg.mesh.refine == 2
    assert cfg.solver == ModelConfig().solver


def test_integer_accepted_for_float():
    cfg = parse_config({"solver": {"atol": 0}})
    assert cfg.solver.atol == 0.0 and isinstance(cfg.solver.atol, float)


@pytest.mark.parametrize(
    ("data", "fragment"),
    [
        ({"mesh": {"refin": 2}}, "mesh.refin"),
        ({"meshes": {}}, "meshes"),
        ({"mesh": {"refine": 1.5}}, "mesh.refine"),
        ({"mesh": {"refine": True}}, "mesh.refine"),
        ({"mesh": {"refine": 0}}, "mesh.refine"),
        ({"solver": {"rtol": -1.0}}, "solver.rtol"),
        ({"solver": {"rtol": "small"}}, "solver.rtol"),
        ({"mesh": {"element": "Q2"}}, "mesh.element"),
        ({"mesh": 3}, "mesh"),
        ({"mesh": {"element": "P2P1"}, "solver": {"factor": "condensed"}}, "mesh.element"),
    ],
)
def test_bad_values_name_the_key(data, fragment):
    with pytest.raises(InputError) as info:
        parse_config(data)
    message = str(info.value)
    assert fragment in message
    assert "\n" not in message


def test_bad_files(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[mesh\nrefine = 2\n")
    with pytest.raises(InputError, match="not valid TOML"):
        load_config(bad)


LEAVES = [(key, f) for key, f, _ in _leaves(ModelConfig())]


def _bad_value(f, draw):
    """Draw a value that the field must reject."""
    default = f.default
    bounds = f.metadata.get("bounds")
    choices = f.metadata.get("choices")
    options = [st.just([1, 2]), st.just({"x": 1}), st.just(float("nan"))]
    if isinstance(default, bool):
        options += [st.integers(), st.text(max_size=5)]
    elif isinstance(default, int):
        options += [st.text(max_size=5), st.booleans(),
                    st.floats(allow_nan=False).filter(lambda x: x != int(x) if math.isfinite(x)
                                                      else True)]
    elif isinstance(default, float):
        options += [st.text(max_size=5), st.booleans()]
    elif isinstance(default, str):
        options += [st.integers(), st.floats(allow_nan=False)]
        if choices:
            options.append(st.text(max_size=8).filter(lambda s: s not in choices))
    if bounds is not None and isinstance(default, int | float) and not isinstance(default, bool):
        lo, hi = bounds
        if math.isfinite(lo):
            options.append(st.just(lo - 1) if isinstance(default, int) else
                           st.floats(max_value=lo, exclude_max=True, allow_nan=False,
                                     allow_infinity=False, min_value=lo - 1e6))
        if math.isfinite(hi):
            options.append(st.just(hi + 1) if isinstance(default, int) else
                           st.floats(min_value=hi, exclude_min=True, allow_nan=False,
                                     allow_infinity=False, max_value=hi + 1e6))
    return draw(st.one_of(options))


@st.composite
def malformed(draw):
    kind = draw(st.sampled_from(["unknown", "bad_value"]))
    if kind == "unknown":
        key, _ = draw(st.sampled_from(LEAVES))
        section = key.rsplit(".", 1)[0]
        name = draw(st.from_regex(r"[a-z][a-z_]{0,10}", fullmatch=True))
        known = {k.rsplit(".", 1)[1] for k, _ in LEAVES if k.startswith(section + ".")}
        if name in known:
            name = name + "_x"
        return _nest(f"{section}.{name}", 1), f"{section}.{name}"
    key, f = draw(st.sampled_from(LEAVES))
    return _nest(key, _bad_value(f, draw)), key


@settings(max_examples=300, deadline=None)
@given(malformed())
def test_malformed_configurations_give_one_line_errors(case):
    data, key = case
    with pytest.raises(InputError) as info:
        parse_config(data)
    message = str(info.value)
    assert key in message, message
    assert "\n" not in message


def test_calibrated_overlay_and_merge(tmp_path):
    from spinefem.config import calibrated_overlay, merge

    path = tmp_path / "calibrated.toml"
    path.write_text('[values.swelling]\ndT = 0.05\n[provenance]\n"swelling.dT" = "fit"\n')
    values, prov = calibrated_overlay(path)
    assert values == {"swelling": {"dT": 0.05}} and prov == {"swelling.dT": "fit"}
    assert calibrated_overlay(tmp_path / "none.toml") == ({}, {})
    merged = merge(values, {"swelling": {}, "mesh": {"refine": 2}})
    cfg = parse_config(merged)
    assert cfg.swelling.dT == 0.05 and cfg.mesh.refine == 2
    assert merge({"a": {"b": 1, "c": 2}}, {"a": {"b": 3}}) == {"a": {"b": 3, "c": 2}}


def test_outline_path_in_toml_is_relative_to_the_toml_file(tmp_path, monkeypatch):
    import numpy as np

    from spinefem.config import load_config

    folder = tmp_path / "model"
    folder.mkdir()
    t = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    pts = np.column_stack([20 * np.cos(t), 16 * np.sin(t)])
    (folder / "outline.csv").write_text("x,y\n" + "\n".join(f"{x:.6f},{y:.6f}" for x, y in pts))
    (folder / "model.toml").write_text('[anatomy.l4_l5]\noutline_csv = "outline.csv"\n')
    monkeypatch.chdir(tmp_path)  # not the TOML's folder
    cfg = load_config(folder / "model.toml")
    assert cfg.anatomy.l4_l5.outline_csv == str((folder / "outline.csv").resolve())
    assert cfg.anatomy.l4_l5.outline().shape == (24, 2)
