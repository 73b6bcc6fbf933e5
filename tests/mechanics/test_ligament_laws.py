"""Ligament force laws: closed forms, central differences, tension only, data sets."""

from __future__ import annotations

import dataclasses
import importlib.resources
import math
import re

import numpy as np
import pytest

from spinefem import config
from spinefem.errors import InputError
from spinefem.mechanics.ligaments import (
    DATASETS,
    LIGAMENT_NAMES,
    BilinearLaw,
    LigamentOptions,
    PintarLaw,
    TabulatedLaw,
    ToeRegionLaw,
    default_law,
    load_bilinear_laws,
    load_pintar_laws,
    load_toe_region_laws,
    scale_law,
)
from spinefem.mechanics.ligaments import laws as laws_module

L_REF = 10.0  # geometric reference length (mm) used for the 1-D checks

LAWS = {
    "toe": ToeRegionLaw(k=30.0, transition_strain=0.09, reference_strain=-0.03, springs=11),
    "toe_no_transition": ToeRegionLaw(k=30.0, transition_strain=0.0, reference_strain=0.1,
                                      springs=2),
    "bilinear": BilinearLaw(E_small=15.0, transition_strain=0.062, E_large=19.5, area=40.0),
    "bilinear_prestrain": BilinearLaw(E_small=7.8, transition_strain=0.12, E_large=20.0,
                                      area=63.7, reference_strain=-0.05),
    "tabulated": TabulatedLaw(elongation=(0.3, 1.0, 2.0, 3.5), force_values=(0.0, 5.0, 25.0, 80.0)),
    "pintar": PintarLaw(stiffness=27.2),
    "pintar_toe": PintarLaw(stiffness=27.2, toe_elongation=1.5, reference_strain=0.02),
}


def kinks(law) -> list[float]:
    """Lengths where a law changes branch (mm), for L = L_REF."""
    l0 = float(law.slack_length(L_REF))
    if isinstance(law, ToeRegionLaw | BilinearLaw):
        return [l0, l0 * (1 + law.transition_strain)]
    if isinstance(law, TabulatedLaw):
        return [L_REF + d for d in law.elongation]
    return [l0, l0 + law.toe_elongation]


def sample_lengths(law, n=40) -> np.ndarray:
    """Lengths from slack to well into the linear region, kept 1e-3 mm away from kinks."""
    l0 = float(law.slack_length(L_REF))
    lengths = np.linspace(l0 - 1.0, max(kinks(law)) + 3.0, n)
    far = np.min(np.abs(lengths[:, None] - np.array(kinks(law))[None]), axis=1) > 1e-3
    return lengths[far]


# ---------------------------------------------------------------------------------- closed forms


def test_toe_region_law_matches_remus_header_formula():
    # Header of ligaments_toe_region_remus2021.csv, per spring:
    #   e = (l - l0)/l0, l0 = l_geometric (1 + reference_strain)
    #   F = 0.25 k e^2 / (et/2) for 0 < e < et;  F = k (e - et/2) for e >= et
    law = LAWS["toe"]
    k, et, n = 30.0, 0.09, 11
    l0 = L_REF * (1 - 0.03)
    for e in (0.01, 0.045, 0.0899, 0.09, 0.2, 0.5):
        expected = n * (0.25 * k * e**2 / (et / 2) if e < et else k * (e - et / 2))
        slope = n * (k * e / et if e < et else k) / l0
        f, df = law.force(np.array([l0 * (1 + e)]), L_REF)
        assert f[0] == pytest.approx(expected, rel=1e-12)
        assert df[0] == pytest.approx(slope, rel=1e-12)
    # worked example: e = 0.045 gives 11 * 0.25 * 30 * 0.045^2 / 0.045 = 3.7125 N
    assert law.force(l0 * 1.045, L_REF)[0] == pytest.approx(3.7125, rel=1e-12)


def test_bilinear_law_closed_form_and_continuous_force():
    law = LAWS["bilinear"]  # LF: 15 MPa to 6.2 %, then 19.5 MPa, 40 mm^2
    e = np.array([0.03, 0.062, 0.1])
    f, df = law.force(L_REF * (1 + e), L_REF)
    assert f[0] == pytest.approx(15.0 * 40.0 * 0.03)
    assert f[1] == pytest.approx(15.0 * 40.0 * 0.062)
    assert f[2] == pytest.approx(40.0 * (15.0 * 0.062 + 19.5 * (0.1 - 0.062)))
    assert df[0] == pytest.approx(15.0 * 40.0 / L_REF)
    assert df[2] == pytest.approx(19.5 * 40.0 / L_REF)


def test_tabulated_law_interpolates_and_extrapolates():
    law = LAWS["tabulated"]
    d = np.array([0.0, 0.2, 0.65, 1.5, 2.0, 4.5])
    f, df = law.force(L_REF + d, L_REF)
    slope_last = (80.0 - 25.0) / 1.5
    np.testing.assert_allclose(f, [0.0, 0.0, 2.5, 15.0, 25.0, 80.0 + slope_last], rtol=1e-12,
                               atol=1e-12)
    np.testing.assert_allclose(df, [0.0, 0.0, 5.0 / 0.7, 20.0, 55.0 / 1.5, slope_last])


def test_pintar_law_linear_and_with_toe():
    f, df = LAWS["pintar"].force(np.array([9.0, 10.0, 12.0]), L_REF)
    np.testing.assert_allclose(f, [0.0, 0.0, 2.0 * 27.2])
    np.testing.assert_allclose(df, [0.0, 0.0, 27.2])
    law = LAWS["pintar_toe"]  # l0 = 10.2, toe 1.5 mm
    f, df = law.force(np.array([10.2 + 0.75, 10.2 + 3.0]), L_REF)
    np.testing.assert_allclose(f, [27.2 * 0.75**2 / 3.0, 27.2 * (3.0 - 0.75)])
    np.testing.assert_allclose(df, [27.2 * 0.5, 27.2])


# ---------------------------------------------------------------------------------- derivatives


@pytest.mark.parametrize("name", sorted(LAWS))
def test_derivative_and_energy_by_central_differences(name):
    law = LAWS[name]
    lengths = sample_lengths(law)
    h = 1e-6
    f, df = law.force(lengths, L_REF)
    fp, _ = law.force(lengths + h, L_REF)
    fm, _ = law.force(lengths - h, L_REF)
    np.testing.assert_allclose(df, (fp - fm) / (2 * h), rtol=1e-6, atol=1e-6)
    up, um = law.energy(lengths + h, L_REF), law.energy(lengths - h, L_REF)
    np.testing.assert_allclose(f, (up - um) / (2 * h), rtol=1e-6, atol=1e-6)
    assert np.any(f > 0.0)


@pytest.mark.parametrize("name", sorted(LAWS))
def test_continuity_at_transitions(name):
    law = LAWS[name]
    eps = 1e-9
    # the toe laws are C1 (also at slack) when they have a toe; piecewise-linear ones only C0
    c1 = (isinstance(law, ToeRegionLaw) and law.transition_strain > 0) or (
        isinstance(law, PintarLaw) and law.toe_elongation > 0)
    for lk in kinks(law):
        f, df = law.force(np.array([lk - eps, lk + eps]), L_REF)
        assert abs(f[1] - f[0]) < 1e-6
        if c1:
            assert abs(df[1] - df[0]) < 1e-5 * max(1.0, abs(df[1]))


@pytest.mark.parametrize("name", sorted(LAWS))
def test_tension_only(name):
    law = LAWS[name]
    l0 = float(law.slack_length(L_REF))
    lengths = np.linspace(0.5 * l0, l0 * (1 - 1e-12), 11)
    f, df = law.force(lengths, L_REF)
    assert np.all(f == 0.0) and np.all(df == 0.0)
    assert np.all(law.energy(lengths, L_REF) == 0.0)
    f, df = law.force(np.array([l0 + 1e-3, l0 + 1.0]), L_REF)
    assert np.all(f > 0.0) and np.all(df > 0.0)


# ---------------------------------------------------------------------------------- parameters


@pytest.mark.parametrize(
    ("cls", "kwargs", "param"),
    [
        (ToeRegionLaw, {"k": -1.0}, "k"),
        (ToeRegionLaw, {"springs": 0}, "springs"),
        (ToeRegionLaw, {"springs": 2.5}, "springs"),
        (ToeRegionLaw, {"transition_strain": float("nan")}, "transition_strain"),
        (ToeRegionLaw, {"reference_strain": -1.0}, "reference_strain"),
        (BilinearLaw, {"E_small": -7.8}, "E_small"),
        (BilinearLaw, {"area": -1.0}, "area"),
        (PintarLaw, {"stiffness": -40.0}, "stiffness"),
        (PintarLaw, {"toe_elongation": -1.0}, "toe_elongation"),
        (TabulatedLaw, {"force_values": (0.0, -1.0, 2.0)}, "force_values"),
    ],
)
def test_bad_parameters_raise_one_line_input_error(cls, kwargs, param):
    with pytest.raises(InputError) as err:
        cls(**kwargs)
    msg = str(err.value)
    assert f"{cls.__name__}.{param}" in msg and "\n" not in msg


@pytest.mark.parametrize(
    ("elongation", "force", "word"),
    [
        ((0.0, 1.0, 1.0), (0.0, 1.0, 2.0), "increase"),
        ((0.0, 1.0, 2.0), (0.0, 3.0, 2.0), "decrease"),
        ((0.0, 1.0), (1.0, 2.0), "slack"),
        ((0.0,), (0.0,), "length"),
        ((0.0, 1.0, 2.0), (0.0, 1.0), "length"),
    ],
)
def test_tabulated_law_validates_table(elongation, force, word):
    with pytest.raises(InputError, match=word) as err:
        TabulatedLaw(elongation=elongation, force_values=force)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("cls", [ToeRegionLaw, BilinearLaw, PintarLaw, TabulatedLaw])
def test_parameter_metadata_and_config_schema(cls):
    for f in dataclasses.fields(cls):
        assert {"unit", "source", "bounds"} <= set(f.metadata), f.name
        lo, hi = f.metadata["bounds"]
        assert lo <= hi
    if cls is not TabulatedLaw:  # tuple-valued tables are not flat TOML leaves
        law = config.build(cls, {})
        assert law == cls()
        with pytest.raises(InputError, match=r"must be >= .*\(allowed range \["):
            config.build(cls, {dataclasses.fields(cls)[0].name: -1})


# ---------------------------------------------------------------------------------- data sets


def test_remus_dataset_is_complete():
    laws = load_toe_region_laws()
    assert set(laws) == {(lig, lev) for lig in LIGAMENT_NAMES for lev in ("L4-L5", "L5-S1")}
    assert laws[("ALL", "L4-L5")] == ToeRegionLaw(k=485.0, transition_strain=0.08,
                                                   reference_strain=-0.03, springs=9)
    assert laws[("CL", "L5-S1")].k == 24.8 and laws[("CL", "L5-S1")].springs == 10
    assert default_law("PLL", "L5-S1", "remus2021") == laws[("PLL", "L5-S1")]
    assert ToeRegionLaw.remus2021("ISL", "L4-L5").k == 2.5
    # the dataclass defaults are ALL at L4-L5 of Remus 2021
    assert ToeRegionLaw() == laws[("ALL", "L4-L5")]


def test_other_datasets_selectable():
    assert default_law("LF", "L5-S1", "bilinear") == load_bilinear_laws()["LF"]
    assert default_law("LF", "L4-L5", "bilinear").E_large == 19.5
    assert default_law("SSL", "L5-S1", "pintar1992").stiffness == 17.8
    assert len(load_pintar_laws()) == 12
    assert PintarLaw.pintar1992("ALL", "L4-L5", toe_elongation=1.0).toe_elongation == 1.0
    for ds in DATASETS:
        assert default_law("ALL", "L4-L5", ds).force(12.0, 10.0)[0] > 0.0
    with pytest.raises(InputError, match="pintar1992"):
        default_law("CL", "L4-L5", "pintar1992")  # Pintar 1992 has no capsular ligament
    with pytest.raises(InputError, match="dataset"):
        default_law("ALL", "L4-L5", "nachemson")
    with pytest.raises(InputError, match="level"):
        default_law("ALL", "L3-L4", "bilinear")
    with pytest.raises(InputError):
        default_law("XYZ", "L4-L5")


@pytest.mark.parametrize("name", ["ligaments_toe_region_remus2021.csv",
                                  "ligaments_bilinear_moduli.csv", "ligaments_pintar1992.csv"])
def test_package_data_keeps_source_headers(name):
    shipped = importlib.resources.files("spinefem").joinpath("data", name).read_text()
    assert shipped.startswith("# ")
    header = [line for line in shipped.splitlines() if line.startswith("#")]
    assert any(re.search(r"(19|20)\d\d", line) for line in header)  # a dated citation


def test_names_constant():
    assert LIGAMENT_NAMES == ("ALL", "PLL", "LF", "CL", "ISL", "SSL", "ITL")
    assert math.isinf(dataclasses.fields(ToeRegionLaw)[0].metadata["bounds"][1])


@pytest.mark.parametrize("name", sorted(LAWS))
def test_scale_law_scales_the_force(name):
    law = LAWS[name]
    lengths = sample_lengths(law)
    f, df = law.force(lengths, L_REF)
    f2, df2 = scale_law(law, 2.5).force(lengths, L_REF)
    np.testing.assert_allclose(f2, 2.5 * f, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(df2, 2.5 * df, rtol=1e-12, atol=1e-12)
    with pytest.raises(InputError, match="scale"):
        scale_law(law, -1.0)


def test_slack_shifts_the_tabulated_curve_and_keeps_its_shape():
    taut = LigamentOptions(dataset="pintar1992_curves").law("ISL", "L4-L5")
    lax = LigamentOptions(dataset="pintar1992_curves", slack_ISL=1.5).law("ISL", "L4-L5")
    d = np.linspace(0.0, 12.0, 49)
    np.testing.assert_allclose(lax.force(L_REF + 1.5 + d, L_REF)[0],
                               taut.force(L_REF + d, L_REF)[0], rtol=1e-12, atol=1e-12)
    assert np.all(lax.force(L_REF + np.linspace(0.0, 1.5, 7), L_REF)[0] == 0.0)
    np.testing.assert_allclose(lax.slack_length(L_REF), L_REF + 1.5)
    # the other ligaments are untouched, and the laws without a table refuse a slack
    assert (LigamentOptions(dataset="pintar1992_curves", slack_ISL=1.5).law("SSL", "L4-L5")
            == LigamentOptions(dataset="pintar1992_curves").law("SSL", "L4-L5"))
    with pytest.raises(InputError, match="slack_SSL"):
        LigamentOptions(dataset="remus2021", slack_SSL=1.0).law("SSL", "L4-L5")
    with pytest.raises(InputError, match="slack_ISL"):
        LigamentOptions(slack_ISL=-1.0)
    # a negative slack is a pre-tension: force at the geometric length
    tense = LigamentOptions(dataset="pintar1992_curves", slack_LF=-1.0).law("LF", "L4-L5")
    assert tense.force(np.array([L_REF]), L_REF)[0][0] > 0.0


@pytest.mark.parametrize("name", ["ALL", "PLL"])
def test_longitudinal_ligament_pre_tension_shifts_the_curve(name):
    """slack_ALL, slack_PLL < 0: the measured curve starts before the geometric length."""
    base = LigamentOptions(dataset="pintar1992_curves")
    taut = base.law(name, "L4-L5")
    tense = LigamentOptions(dataset="pintar1992_curves", **{f"slack_{name}": -0.6}).law(
        name, "L4-L5")
    d = np.linspace(0.0, 12.0, 49)
    np.testing.assert_allclose(tense.force(L_REF - 0.6 + d, L_REF)[0],
                               taut.force(L_REF + d, L_REF)[0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(tense.slack_length(L_REF), L_REF - 0.6)
    assert tense.force(np.array([L_REF]), L_REF)[0][0] > 0.0  # in tension at L
    # the default 0 leaves the law exactly as it was, and the other ligaments untouched
    assert LigamentOptions(dataset="pintar1992_curves", **{f"slack_{name}": 0.0}).law(
        name, "L4-L5") == laws_module.load_pintar_curves()[name]
    other = "PLL" if name == "ALL" else "ALL"
    assert (LigamentOptions(dataset="pintar1992_curves", **{f"slack_{name}": -0.6}).law(
        other, "L4-L5") == base.law(other, "L4-L5"))
    # only the tabulated curves take a slack: the other data sets refuse it, by name
    for dataset in ("remus2021", "bilinear", "pintar1992"):
        with pytest.raises(InputError, match=f"slack_{name}"):
            LigamentOptions(dataset=dataset, **{f"slack_{name}": -0.6}).law(name, "L4-L5")
    with pytest.raises(InputError, match=f"slack_{name}"):
        config.build(LigamentOptions, {f"slack_{name}": "taut"})


def test_intertransverse_pre_tension_shifts_the_linear_law():
    """slack_ITL < 0: Chazal's linear law starts before the geometric length."""
    for level in ("L4-L5", "L5-S1"):
        # the default 0 is the law as it was, bit for bit: F = k (l - L) from L on
        taut = LigamentOptions(dataset="pintar1992_curves").law("ITL", level)
        assert taut == PintarLaw.pintar1992("ITL", level) and taut.slack == 0.0
        lengths = L_REF + np.linspace(-2.0, 6.0, 33)
        f, df = taut.force(lengths, L_REF)
        assert np.array_equal(f, np.maximum(lengths - L_REF, 0.0) * taut.stiffness)
        assert np.array_equal(df, np.where(lengths > L_REF, taut.stiffness, 0.0))
        tense = LigamentOptions(dataset="pintar1992_curves", slack_ITL=-0.6).law("ITL", level)
        np.testing.assert_allclose(tense.slack_length(L_REF), L_REF - 0.6)
        np.testing.assert_allclose(tense.force(lengths - 0.6, L_REF)[0], f, rtol=1e-12,
                                   atol=1e-12)
        np.testing.assert_allclose(tense.energy(lengths - 0.6, L_REF),
                                   taut.energy(lengths, L_REF), rtol=1e-12, atol=1e-12)
        assert tense.force(np.array([L_REF]), L_REF)[0][0] == pytest.approx(
            0.6 * taut.stiffness)  # in tension at L
    # the other ligaments are untouched; the other data sets refuse it, by name
    assert (LigamentOptions(dataset="pintar1992_curves", slack_ITL=-0.6).law("LF", "L4-L5")
            == LigamentOptions(dataset="pintar1992_curves").law("LF", "L4-L5"))
    for dataset in ("remus2021", "bilinear", "pintar1992"):
        with pytest.raises(InputError, match="slack_ITL"):
            LigamentOptions(dataset=dataset, slack_ITL=-0.6).law("ITL", "L4-L5")


def test_ligament_options_select_dataset_and_scale():
    opts = LigamentOptions()
    assert opts.dataset == "pintar1992_curves"
    assert opts.law("CL", "L4-L5") == laws_module.load_pintar_curves()["CL"]
    assert LigamentOptions(dataset="remus2021").law("CL", "L4-L5") == load_toe_region_laws()[
        ("CL", "L4-L5")]
    tuned = config.build(LigamentOptions, {"dataset": "bilinear", "scale_LF": 0.5})
    assert tuned.law("LF", "L5-S1").area == pytest.approx(0.5 * 40.0)
    assert tuned.law("ALL", "L5-S1") == load_bilinear_laws()["ALL"]
    with pytest.raises(InputError, match="dataset"):
        LigamentOptions(dataset="nachemson")
    with pytest.raises(InputError, match="must be one of"):
        config.build(LigamentOptions, {"dataset": "nachemson"})
    with pytest.raises(InputError, match="scale_SSL"):
        LigamentOptions(scale_SSL=-1.0)
    with pytest.raises(InputError, match="unknown"):
        opts.law("XYZ", "L4-L5")
