"""The distributions file (strict reader, sources) and the sampler (Sobol, LHS, copula)."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from spinefem.errors import InputError
from spinefem.population.distributions import (
    load_distributions,
    parse_distributions,
    pintar_cv,
)

GOOD = {"inputs": {"a": {"target": "task.load.mass_kg", "distribution": "uniform", "low": -1.0,
                         "high": 1.0, "mode": "offset", "source": "test"},
                   "b": {"target": "config.swelling.dT", "distribution": "lognormal",
                         "cv": 0.2, "mode": "factor", "source": "test"},
                   "c": {"target": "task.worker.stature_mm", "distribution": "normal",
                         "mean": 1750.0, "sd": 70.0, "bounds": [1500.0, 2000.0],
                         "source": "test"}}}


def _with(**change):
    import copy

    data = copy.deepcopy(GOOD)
    for key, value in change.items():
        name, field = key.split("__")
        if value is None:
            data["inputs"][name].pop(field)
        else:
            data["inputs"][name][field] = value
    return data


def test_shipped_file_has_a_source_for_every_input():
    d = load_distributions()
    assert len(d.names) >= 15
    for inp in d.inputs:
        assert inp.source.strip(), inp.name
    assert d.correlation_sources and "body_mass-stature" in d.correlation_sources[0]
    assert d["ligament_ALL"].params["cv"] == pytest.approx(pintar_cv("ALL"))


def test_pintar_cv_is_the_mean_relative_sd_of_the_corridor():
    # ALL: SD / force at 20, 40, 60, 80 % of the failure elongation (Pintar et al. 1992)
    expected = np.mean([44.2 / 130.0, 54.8 / 200.7, 34.1 / 240.1, 24.3 / 325.8])
    assert pintar_cv("ALL") == pytest.approx(expected)
    with pytest.raises(InputError, match="ITL"):
        pintar_cv("ITL")


@pytest.mark.parametrize(("data", "fragment"), [
    (_with(a__source=""), "inputs.a.source is empty"),
    (_with(a__source=None), "missing 'source'"),
    (_with(a__distribution="beta"), "inputs.a.distribution"),
    (_with(a__high=-2.0), "low = -1.0 must be below high"),
    (_with(c__bounds=None), "needs 'bounds'"),
    (_with(c__sd=-1.0), "inputs.c.sd"),
    (_with(b__cv="x"), "inputs.b.cv"),
    (_with(a__target="nowhere.x"), "inputs.a.target"),
    (_with(a__mode="times"), "inputs.a.mode"),
    (_with(a__colour=1), "inputs.a.colour: unknown key"),
    ({"inputs": {}}, "no [inputs.NAME] table"),
    ({**GOOD, "correlations": [{"inputs": ["a", "z"], "rho": 0.5, "source": "x"}]},
     "correlations[0].inputs"),
    ({**GOOD, "correlations": [{"inputs": ["a", "b"], "rho": 1.5, "source": "x"}]},
     "correlations[0].rho"),
])
def test_malformed_file_is_one_line(data, fragment):
    with pytest.raises(InputError) as err:
        parse_distributions(data)
    message = str(err.value)
    assert "\n" not in message and message.startswith("distributions:")
    assert fragment in message


@pytest.mark.serial
def test_malformed_file_exits_2_with_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[inputs.a]\ntarget = "task.load.mass_kg"\ndistribution = "uniform"\n'
                   'low = 1.0\nhigh = 0.0\nsource = "x"\n')
    for path in (bad, tmp_path / "missing.toml"):
        result = subprocess.run(
            [sys.executable, "-m", "spinefem", "population", "--canonical", "squat_50kg",
             "--samples", "2", "--distributions", str(path), "--out", str(tmp_path / "o")],
            capture_output=True, text=True, timeout=120)
        assert result.returncode == 2, result.stderr
        lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and "distributions:" in lines[0], result.stderr
    assert not (tmp_path / "o").exists()


def test_sobol_points_extend_and_respect_bounds():
    d = parse_distributions(GOOD)
    small, large = d.sample(8, "sobol", seed=3), d.sample(32, "sobol", seed=3)
    assert np.array_equal(small, large[:8])  # a study can grow
    assert not np.array_equal(small, d.sample(8, "sobol", seed=4))
    for k, inp in enumerate(d.inputs):
        assert np.all(large[:, k] >= inp.bounds[0]) and np.all(large[:, k] <= inp.bounds[1])
    lhs = d.sample(10, "lhs", seed=0)
    # a Latin hypercube puts one point in each of the 10 strata of every input
    u = (lhs[:, 0] + 1.0) / 2.0
    assert sorted(np.floor(u * 10).astype(int)) == list(range(10))


def test_marginals_and_copula_on_many_points():
    from scipy import stats

    data = {**GOOD, "correlations": [{"inputs": ["b", "c"], "rho": 0.6, "source": "x"}]}
    d = parse_distributions(data)
    x = d.sample(4096, "sobol", seed=0)
    assert np.median(x[:, 1]) == pytest.approx(1.0, abs=0.01)  # lognormal median 1
    sigma = np.sqrt(np.log1p(0.2 ** 2))
    assert np.std(np.log(x[:, 1])) == pytest.approx(sigma, rel=0.02)
    assert np.mean(x[:, 2]) == pytest.approx(1750.0, abs=2.0)
    assert np.std(x[:, 2]) == pytest.approx(70.0, rel=0.03)
    # Gaussian copula: Pearson rho of the normal scores is the given 0.6
    zb = stats.norm.ppf(stats.lognorm(s=sigma).cdf(x[:, 1]))
    zc = (x[:, 2] - 1750.0) / 70.0
    assert np.corrcoef(zb, zc)[0, 1] == pytest.approx(0.6, abs=0.03)
    assert abs(np.corrcoef(x[:, 0], x[:, 2])[0, 1]) < 0.05


def test_values_go_to_their_targets():
    from spinefem.config import load_config
    from spinefem.occupational.task import Task
    from spinefem.population.chain import Base, apply_values

    d = load_distributions()
    base = Base(Task.squat_50kg(), load_config())
    values = {name: float(d[name].ppf(np.array([0.5]))[0]) for name in d.names}
    values.update(load_mass=2.0, disc_area=1.44, disc_height=1.1, ligament_ALL=1.5,
                  sacral_slope=45.0, trunk_inclination=-5.0)
    cfg, task, lp = apply_values(base, d.inputs, values)
    assert task.load.mass_kg == pytest.approx(52.0)
    assert task.posture.trunk_flexion_deg == pytest.approx(35.0)
    assert cfg.anatomy.l4_l5.width == pytest.approx(1.2 * base.config.anatomy.l4_l5.width)
    assert cfg.anatomy.l5_s1.anterior_height == pytest.approx(
        1.1 * base.config.anatomy.l5_s1.anterior_height)
    assert cfg.ligaments.scale_ALL == pytest.approx(1.5 * base.config.ligaments.scale_ALL)
    assert cfg.anatomy.sacral_slope_deg == lp.alignment.sacral_slope_deg == 45.0
    # the load model's wedge follows the FE disc's change of wedge
    change = cfg.anatomy.l4_l5.wedge_angle_deg() - base.config.anatomy.l4_l5.wedge_angle_deg()
    assert lp.alignment.wedge_L4L5_deg == pytest.approx(
        base.load_params.alignment.wedge_L4L5_deg + change)
    assert abs(change) > 0.1


@pytest.mark.parametrize("canonical", ["stoop_50kg", "carry_back_50kg"])
def test_load_distance_offset_of_a_task_that_leaves_it_to_the_posture(canonical):
    """The stoop and the carries derive the distance: the offset is from the derived one."""
    from spinefem.config import load_config
    from spinefem.occupational.loadmodel import loads_for_posture
    from spinefem.occupational.task import Task
    from spinefem.population.chain import Base, apply_values

    d = load_distributions()
    base = Base(Task.canonical(canonical), load_config())
    assert base.task.posture.load_distance_mm is None
    values = {name: float(d[name].ppf(np.array([0.5]))[0]) for name in d.names}
    values.update(stature=1850.0, trunk_inclination=-6.0, load_distance=0.0)
    _cfg, nominal, lp = apply_values(base, d.inputs, values)
    # the distance the load model derives for this worker in this posture, posture unset
    unset = loads_for_posture(nominal.worker, nominal.load,
                              dataclasses.replace(nominal.posture, load_distance_mm=None), lp)
    assert nominal.posture.load_distance_mm == pytest.approx(unset.load_distance_mm)
    assert nominal.posture.trunk_flexion_deg == pytest.approx(
        base.task.posture.trunk_flexion_deg - 6.0)
    values["load_distance"] = 35.0
    _cfg, moved, lp = apply_values(base, d.inputs, values)
    assert moved.posture.load_distance_mm == pytest.approx(unset.load_distance_mm + 35.0)
    assert loads_for_posture(moved.worker, moved.load, moved.posture, lp).load_distance_mm == \
        pytest.approx(unset.load_distance_mm + 35.0)


def test_a_target_the_model_does_not_have_is_an_input_error():
    from spinefem.config import load_config
    from spinefem.occupational.task import Task
    from spinefem.population.chain import Base, apply_values

    d = parse_distributions(_with(b__target="config.swelling.dt"))
    with pytest.raises(InputError, match=r"config\.swelling\.dt"):
        apply_values(Base(Task.squat_50kg(), load_config()), d.inputs,
                     {"a": 0.0, "b": 1.0, "c": 1750.0})


def test_shipped_file_path_is_in_the_package():
    from importlib import resources

    assert Path(str(resources.files("spinefem") / "data" /
                    "population_distributions.toml")).is_file()
