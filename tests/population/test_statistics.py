"""Statistics, surrogate and sweep on synthetic samples (no FE): the numbers are known."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from spinefem.errors import InputError
from spinefem.population import statistics
from spinefem.population.distributions import parse_distributions


def _records(x, outputs, status=None):
    status = status or ["ok"] * len(x)
    return [{"index": i, "inputs": {f"x{j}": float(v) for j, v in enumerate(row)},
             "status": s, "error": "" if s == "ok" else "ConvergenceError: no",
             "outputs": out} for i, (row, out, s) in enumerate(zip(x, outputs, status,
                                                                   strict=True))]


def test_exceedance_counts_and_clopper_pearson_interval():
    from scipy.stats import beta

    values = [0.1 * k for k in range(20)]  # 0.0 .. 1.9: 7 above 1.25
    e = statistics.exceedance(values, 1.25, failed=3)
    assert (e["n"], e["exceeding"], e["p"]) == (20, 7, 7 / 20)
    # the exact interval: beta quantiles of k and n - k + 1
    assert e["ci_low"] == pytest.approx(beta.ppf(0.025, 7, 14))
    assert e["ci_high"] == pytest.approx(beta.ppf(0.975, 8, 13))
    assert e["p_if_failed_below"] == pytest.approx(7 / 23)
    assert e["p_if_failed_above"] == pytest.approx(10 / 23)
    none = statistics.exceedance([0.0, 0.5], 1.0)
    assert none["p"] == 0.0 and none["ci_low"] == 0.0 and none["ci_high"] > 0.5


def test_distribution_and_summary_leave_failed_samples_out():
    x = np.arange(10.0)[:, None]
    outs = [{"idp_L4L5_MPa": float(v), "fibre_strain_p95_max": 0.2 * float(v)} for v in x[:, 0]]
    status = ["ok"] * 8 + ["not_converged", "invalid"]
    lim = statistics.Limit("strain", "fibre_strain_p95_max", 1.0, "-", "test")
    s = statistics.summarise(_records(x, outs, status), ["idp_L4L5_MPa",
                                                         "fibre_strain_p95_max"], [lim])
    assert s["status"] == {"ok": 8, "not_converged": 1, "invalid": 1}
    assert [f["index"] for f in s["failures"]] == [8, 9]
    d = s["distributions"]["idp_L4L5_MPa"]
    assert d["n"] == 8 and d["mean"] == pytest.approx(3.5) and d["p50"] == pytest.approx(3.5)
    assert d["max"] == 7.0 and d["sd"] == pytest.approx(np.std(np.arange(8.0), ddof=1))
    e = s["exceedance"]["strain"]
    assert (e["exceeding"], e["n"], e["failed"]) == (2, 8, 2)  # 1.2 and 1.4 of 0 .. 1.4


def test_summary_tables_hold_every_output_and_every_limit():
    x = np.arange(10.0)[:, None]
    outs = [{"idp_L4L5_MPa": float(v), "fibre_strain_p95_max": 0.2 * float(v)} for v in x[:, 0]]
    lim = statistics.Limit("strain", "fibre_strain_p95_max", 1.0, "-", "test source")
    s = statistics.summarise(_records(x, outs, ["ok"] * 9 + ["invalid"]),
                             ["idp_L4L5_MPa", "fibre_strain_p95_max"], [lim])
    header, rows = statistics.distribution_table(s)
    assert header[:4] == ["output", "n", "mean", "sd"] and "p95" in header
    by = {r[0]: dict(zip(header, r, strict=True)) for r in rows}
    assert set(by) == {"idp_L4L5_MPa", "fibre_strain_p95_max"}
    assert by["idp_L4L5_MPa"]["n"] == 9 and by["idp_L4L5_MPa"]["mean"] == pytest.approx(4.0)
    assert by["fibre_strain_p95_max"]["max"] == pytest.approx(1.6)
    header, rows = statistics.exceedance_table(s)
    (row,) = rows
    e = dict(zip(header, row, strict=True))
    # 1.2, 1.4, 1.6 of the nine ok samples are above 1.0
    assert (e["limit_name"], e["exceeding"], e["n"], e["failed"]) == ("strain", 3, 9, 1)
    assert e["p"] == pytest.approx(1 / 3) and e["ci_low"] < e["p"] < e["ci_high"]
    assert e["source"] == "test source" and e["limit"] == 1.0


def test_default_limits_name_their_sources():
    names = {lim.name: lim for lim in statistics.limits()}
    assert names["fibre_strain"].value == pytest.approx(0.10)
    assert names["niosh_action_L5-S1"].value == 3400.0
    assert names["niosh_maximum_permissible_L4-L5"].value == 6400.0
    assert all(lim.source for lim in names.values())


UNIFORM = {"inputs": {f"x{j}": {"target": "task.load.mass_kg", "distribution": "uniform",
                                "low": 0.0, "high": 1.0, "source": "test"} for j in range(3)}}


def _synthetic(n=48, seed=1):
    d = parse_distributions(UNIFORM)
    x = d.sample(n, "sobol", seed)
    y = 2.0 + 3.0 * x[:, 0] + 0.5 * x[:, 1] ** 2  # x2 does nothing
    outs = [{t: float(v) for t in ("idp_L4L5_MPa", "fibre_strain_p95_max")} for v in y]
    return d, x, _records(x, outs)


def test_surrogate_cross_validates_refuses_extrapolation_and_finds_the_sobol_indices():
    from spinefem.population import surrogate as sg

    d, _x, records = _synthetic()
    s = sg.fit(records, d.names, targets=("idp_L4L5_MPa",))
    cv = s.cv["idp_L4L5_MPa"]
    assert cv["folds"] == 5 and cv["rel_rmse"] < 0.01 and cv["rmse_over_sd"] < 0.05
    inside = np.array([[0.5, 0.5, 0.5]])
    assert s.predict(inside, "idp_L4L5_MPa")[0] == pytest.approx(3.625, abs=0.02)
    with pytest.raises(InputError, match=r"x1 = 1\.5 is outside its training range"):
        s.predict(np.array([[0.5, 1.5, 0.5]]), "idp_L4L5_MPa")
    sob = sg.sobol_indices(s, d, ["idp_L4L5_MPa"], n=256)["idp_L4L5_MPa"]
    # y = 3 x0 + 0.5 x1^2 on uniform inputs: V0 = 9/12 = 0.75, V1 = 0.25 (1/5 - 1/9) = 0.0222
    v0, v1 = 0.75, 0.25 * (1 / 5 - 1 / 9)
    assert sob["x0"]["S1"] == pytest.approx(v0 / (v0 + v1), abs=0.03)
    assert sob["x1"]["ST"] == pytest.approx(v1 / (v0 + v1), abs=0.02)
    assert abs(sob["x2"]["ST"]) < 0.01


@pytest.mark.serial
def test_surrogate_sweep_answers_and_refuses_out_of_range(tmp_path):
    from spinefem.io.outputs import atomic_write_json
    from spinefem.population import surrogate as sg

    d, _x, records = _synthetic(32)
    src = tmp_path / "pop"
    (src / "samples").mkdir(parents=True)
    for r in records:
        atomic_write_json(src / "samples" / f"sample_{r['index']:05d}.json", r)
    sg.fit(records, d.names, targets=("idp_L4L5_MPa", "fibre_strain_p95_max")).save(
        src / "surrogate.pkl")

    def run(*sweep, out):
        args = [a for s in sweep for a in ("--sweep", s)]
        return subprocess.run([sys.executable, "-m", "spinefem", "population", "--surrogate",
                               str(src), *args, "--out", str(tmp_path / out)],
                              capture_output=True, text=True, timeout=120)

    ok = run("x0=0.1:0.9:5", out="ok")
    assert ok.returncode == 0, ok.stderr
    result = json.loads((tmp_path / "ok" / "sweep.json").read_text())
    means = [row[result["columns"].index("idp_L4L5_MPa_mean")] for row in result["rows"]]
    # the mean over the workers rises by 3 per unit of x0
    assert np.diff(means) == pytest.approx([0.6] * 4, abs=0.05)
    bad = run("x0=0.5:1.5:3", out="bad")
    assert bad.returncode == 2
    lines = [ln for ln in bad.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "outside its training range" in lines[0]
    assert not (tmp_path / "bad" / "sweep.csv").exists()
    assert run("nope=1:2:2", out="n").returncode == 2
