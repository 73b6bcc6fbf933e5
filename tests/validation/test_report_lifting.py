"""The report's lifting table and figures: the judged 95 % quantile beside the largest value."""

from __future__ import annotations

import dataclasses

from spinefem.occupational.lifting import TissueLimits
from spinefem.validation.report import _lifting_figures, lifting_table
from spinefem.validation.results import Result

SECTORS = ["anterior", "antero-lateral", "lateral", "postero-lateral", "posterior"]


def _sectors(scale):
    return {s: {"fibre_stretch": 1 + scale * (0.10 + 0.01 * k),
                "fibre_stretch_p95": 1 + scale * (0.06 + 0.01 * k),
                "fibre_stress_MPa": scale * (2.0 + 0.1 * k),
                "fibre_stress_MPa_p95": scale * (1.0 + 0.1 * k),
                "von_mises_MPa": scale * 1.5, "von_mises_MPa_p95": scale * 1.0}
            for k, s in enumerate(SECTORS)}


def _summary():
    loads = {"compression_N": 800.0, "shear_N": 600.0, "moment_Nm": 8.9}
    margin = {"level": "L5-S1", "sector": "posterior", "value": 1.101, "measure": "p95",
              "limit": 1.1, "margin": -0.001, "fraction_of_limit": 1.01,
              "raw_max": {"level": "L5-S1", "sector": "posterior", "value": 1.115}}
    return {"task": {"name": "carry"}, "fe": True, "converged": True,
            "loads": {"L4-L5": loads, "L5-S1": loads},
            "idp_MPa": {"L4-L5": 0.68, "L5-S1": 0.75},
            "sectors": {"L4-L5": _sectors(0.9), "L5-S1": _sectors(1.0)},
            "margins": {"fibre_stretch": margin,
                        "fibre_stress_MPa": {**margin, "value": 1.5, "limit": 3.0,
                                             "fraction_of_limit": 0.5}},
            "limits": {"tissue": dataclasses.asdict(TissueLimits())}}


def test_table_shows_the_judged_quantile_beside_the_maximum(tmp_path):
    md = lifting_table([Result("lifting", tmp_path, _summary())])
    header = md.splitlines()[0]
    assert "fibre strain p95 % (sector)" in header and "fibre strain max %" in header
    assert "judged (p95" in header
    row = next(line for line in md.splitlines() if "| L5-S1 |" in line)
    # posterior is the largest sector: p95 6 + 4 = 10 %, max 10 + 4 = 14 %
    assert "| 10 (posterior) | 14 (posterior) |" in row
    assert "| 1.4 (posterior) | 2.4 (posterior) |" in row
    assert "strain 101% (at or above), stress 50%" in row


def test_sector_figure_is_redrawn_from_the_summary(tmp_path):
    run = tmp_path / "carry"
    run.mkdir()
    figures = tmp_path / "figures"
    figures.mkdir()
    paths = _lifting_figures(Result("lifting", run, _summary()), figures)
    assert [p.name for p in paths] == ["lifting_carry_sectors.png"]
    assert paths[0].stat().st_size > 1000
