"""Every script in studies/ runs on the coarse mesh and gives today's key number.

Each script is run as its own process (as a user runs it) with the coarse configuration and the
cheapest options that still run its command: one direction, a low moment where the figure does
not fix it, few ramp points, the load model alone for the lifting tasks (their FE ramps are
tested in tests/occupational), one evaluation of the calibration. One number of each run is checked
against the value the script gives today (relative 1e-6 for the FE results, which agree to about
1e-12 between runs; the load model is closed-form). The report and the lifting comparison read
the outputs of the other scripts. Serial only: each script is one process on one rank.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.serial

ROOT = Path(__file__).resolve().parents[2]
COARSE = str(ROOT / "tests" / "data" / "coarse.toml")
FE = 1e-6  # relative tolerance of an FE result


def _script(name: str, *args: str, cwd: Path | None = None, code: int = 0,
            config: bool = True) -> subprocess.CompletedProcess:
    """Run ``studies/<name>`` with ``args`` (and the coarse configuration); expect ``code``."""
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("PMI_", "PMIX_", "HYDRA_", "MPIR_", "OMPI_"))}
    cmd = [sys.executable, str(ROOT / "studies" / name), *(["--config", COARSE] if config else []),
           *args]
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == code, f"{name}: exit {proc.returncode}\n{proc.stderr[-3000:]}"
    return proc


def _summary(path: Path) -> dict:
    return json.loads((path / "summary.json").read_text())


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("studies")


@pytest.fixture(scope="module")
def fig06(work) -> Path:
    out = work / "fig06"
    _script("fig06_rom_intact_L4L5.py", "--directions", "flexion", "--moment-Nm", "2.5",
            "--out", str(out))
    return out


@pytest.fixture(scope="module")
def fig10(work) -> Path:
    out = work / "fig10"
    _script("fig10_stress_profile.py", "--increments", "2", "--path-points", "5",
            "--out", str(out))
    return out


@pytest.fixture(scope="module")
def fig11(work) -> Path:
    out = work / "fig11"
    _script("fig11_ligaments.py", "--points", "11", "--out", str(out))
    return out


@pytest.fixture(scope="module")
def stepwise(work) -> Path:
    out = work / "stepwise"
    _script("stepwise.py", "--stages", "disc", "--directions", "flexion", "--moment-Nm", "2.5",
            "--out", str(out))
    return out


#: the four lifting scripts: task -> (script, L5-S1 compression of the load model, N)
LIFTING = {"stoop_50kg": ("lifting_stoop_50kg.py", 6943.237819060407),
           "squat_50kg": ("lifting_squat_50kg.py", 4975.0109315991995),
           "carry_back_50kg": ("carry_back_50kg.py", 809.317772433756),
           "carry_shoulder_50kg": ("carry_shoulder_50kg.py", 2500.1828582203784)}


@pytest.fixture(scope="module")
def lifting(work) -> Path:
    """results/lifting/<task>/ of the four scripts' default --out, in a scratch directory."""
    for script, _ in LIFTING.values():
        _script(script, "--no-fe", cwd=work)
    return work / "results" / "lifting"


def test_fig05_rom_annulus_only(work):
    out = work / "fig05"
    _script("fig05_rom_annulus_only.py", "--directions", "flexion", "--moment-Nm", "2.5",
            "--out", str(out))
    s = _summary(out)
    assert (s["segment"], s["stage"]) == ("L4-L5", "annulus_only")
    assert s["rom_deg"]["L4-L5"]["flexion"] == pytest.approx(9.606996630123195, rel=FE)


def test_fig06_rom_intact_L4L5(fig06):
    s = _summary(fig06)
    assert (s["segment"], s["stage"]) == ("L4-L5", "intact")
    assert s["rom_deg"]["L4-L5"]["flexion"] == pytest.approx(2.712814921595069, rel=FE)
    assert (fig06 / "rom.png").is_file()


def test_fig07_rom_L5S1(work):
    out = work / "fig07"
    _script("fig07_rom_L5S1.py", "--directions", "flexion", "--moment-Nm", "2.5",
            "--out", str(out))
    s = _summary(out)
    assert (s["segment"], s["stage"]) == ("L5-S1", "intact")
    assert s["rom_deg"]["L5-S1"]["flexion"] == pytest.approx(3.0667168476261235, rel=FE)


def test_fig08_bulging(work):
    out = work / "fig08"
    _script("fig08_bulging.py", "--directions", "lateral_bending_left", "--out", str(out))
    s = _summary(out)
    assert (s["segment"], s["stages"], s["moment_Nm"]) == ("L4-L5", ["disc", "intact"], 7.5)
    bulge = s["lateral_bulge_mm"]
    assert bulge["intact"]["L4-L5"]["lateral_bending_left"]["max"] == pytest.approx(
        3.023216975221235, rel=FE)
    assert bulge["disc"]["L4-L5"]["lateral_bending_left"]["max"] == pytest.approx(
        3.464443860389475, rel=FE)
    assert (out / "bulge.png").is_file()


def test_fig09_idp_moments(work):
    out = work / "fig09"
    _script("fig09_idp_moments.py", "--directions", "flexion", "--out", str(out))
    s = _summary(out)
    assert (s["segment"], s["stages"], s["moment_Nm"]) == ("L4-S1", ["intact"], 7.5)
    assert s["idp_MPa"]["intact"]["L4-L5"]["flexion"] == pytest.approx(0.3289386590549693,
                                                                        rel=FE)
    assert (out / "idp.png").is_file()


def test_fig10_stress_profile(fig10):
    s = _summary(fig10)
    assert (s["segment"], s["force_N"], s["follower"]) == ("L4-S1", 2000.0, True)
    assert s["idp_MPa"]["L4-L5"] == pytest.approx(1.614098620308878, rel=FE)
    assert (fig10 / "stress_path.csv").is_file()


def test_fig11_ligaments(fig11):
    s = _summary(fig11)
    assert s["levels"] == ["L4-L5", "L5-S1"]
    assert s["ligaments"]["L4-L5"]["ALL"]["force_at_max_elongation_N"] == pytest.approx(
        202.22913496246306, rel=1e-9)


def test_stepwise(stepwise):
    s = _summary(stepwise)
    assert s["segment"] == "L4-L5"
    assert s["rom_deg"]["disc"]["L4-L5"]["flexion"] == pytest.approx(5.504586516447759, rel=FE)


def test_report_reads_the_studies(work, fig06, fig10, fig11, stepwise):
    out = work / "report"
    _script("report.py", "--from", str(fig06), "--from", str(stepwise), "--from", str(fig10),
            "--from", str(fig11), "--no-stress", "--out", str(out))
    rows = {(r["quantity"], r["case"]): r
            for r in json.loads((out / "report.json").read_text())["rows"]}
    disc = rows[("ROM disc alone L4-L5", "flexion at 2.5 N m")]
    assert disc["model"] == pytest.approx(_summary(stepwise)["rom_deg"]["disc"]["L4-L5"]["flexion"],
                                          rel=1e-8)  # the table rounds to 10 digits
    idp = rows[("nucleus pressure under 2000 N", "L4-L5, 2000 N axial compression")]
    assert idp["model"] == pytest.approx(1.614098620308878, rel=FE)
    assert (out / "report.md").is_file()


@pytest.mark.parametrize("task", list(LIFTING))
def test_lifting_scripts_load_model(lifting, task):
    s = _summary(lifting / task)
    assert s["fe"] is False
    assert s["postures"][0]["loads"]["L5-S1"]["compression_N"] == pytest.approx(
        LIFTING[task][1], rel=1e-9)


def test_lifting_comparison(work, lifting):
    out = work / "comparison"
    _script("lifting_comparison.py", "--results", str(lifting), "--out", str(out), config=False)
    with open(out / "lifting.csv", newline="") as f:
        rows = {(r["task"], r["level"]): r for r in csv.DictReader(f)}
    assert len(rows) == 2 * len(LIFTING)
    for task, (_, compression) in LIFTING.items():
        assert float(rows[(task, "L5-S1")]["compression_N"]) == pytest.approx(compression,
                                                                              rel=1e-9)
    assert "| stoop lift | L5-S1 | 6943 |" in (out / "lifting.md").read_text()


def test_calibrate_one_evaluation(work):
    out = work / "calibrate"
    installed = work / "installed.toml"
    _script("calibrate.py", "--stages", "disc", "--budget", "1", "--full-evaluations", "disc=1",
            "--increments", "4", "--no-pressure", "--install-to", str(installed),
            "--out", str(out))
    (stage,) = _summary(out)["stages"]
    assert stage["stage"] == "disc" and stage["evaluations"] == 1
    # the disc stage against Heuer 2007's w/oALL condition, misses in units of their tolerance
    assert stage["objective_best"] == pytest.approx(2.8060694138978004, rel=FE)
    assert "[values.swelling]" in installed.read_text()


def test_a_fixed_option_given_again_is_exit_2(work):
    proc = _script("fig06_rom_intact_L4L5.py", "--stage", "disc", "--out", str(work / "x"),
                   code=2)
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "--stage" in lines[0], proc.stderr
    assert not (work / "x").exists()
