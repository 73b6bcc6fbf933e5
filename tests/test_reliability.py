"""Reliability: malformed input is one line and exit 2, non-convergence exit 3 with results kept,
a failure on one rank stops all ranks, results are never overwritten without --force."""

from __future__ import annotations

import contextlib
import io
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spinefem.cli import main

pytestmark = pytest.mark.serial  # in-process CLI runs and subprocesses of their own

ROOT = Path(__file__).resolve().parents[1]
COARSE = ROOT / "tests" / "data" / "coarse.toml"
MPIRUN = str(Path(sys.executable).with_name("mpirun"))


def _run_inprocess(argv):
    err = io.StringIO()
    out = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            code = main(argv)
        except SystemExit as exc:
            code = exc.code
    return code, out.getvalue(), err.getvalue()


KEYS = ["mesh.refine", "mesh.element", "mesh.divisions.radial", "solver.rtol",
        "solver.line_search", "materials.annulus.c1", "materials.nucleus.D1",
        "materials.annulus.sectors.lateral.a2", "anatomy.l4_l5.nucleus_fraction",
        "anatomy.sacral_slope_deg", "ligaments.scale_ALL", "ligaments.dataset",
        "facets.l4_l5.compression", "swelling.dT", "materials.endplate.nu"]
WRONG_TYPE = st.sampled_from(["x", True, [1], {"k": 1}])


def _field(key):
    import dataclasses

    from spinefem.config import ModelConfig

    obj, f = ModelConfig(), None
    for part in key.split("."):
        f = {g.name: g for g in dataclasses.fields(obj)}[part]
        obj = getattr(obj, part)
    return f, obj


def _out_of_range(key):
    """Values just outside the field's declared range (or not among its choices)."""
    f, value = _field(key)
    if "choices" in f.metadata:
        return ["no-such-choice"]
    lo, hi = f.metadata["bounds"]
    out = []
    if lo > -float("inf"):
        out.append(lo - 1 if isinstance(value, int) else lo - abs(lo) * 0.5 - 1.0)
    if hi < float("inf"):
        out.append(hi + 1 if isinstance(value, int) else hi + abs(hi) * 0.5 + 1.0)
    return out


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    return repr(v) if not isinstance(v, list) else "[" + ", ".join(map(repr, v)) + "]"


@st.composite
def malformed_file(draw):
    kind = draw(st.sampled_from(["bad_value", "unknown_key", "syntax"]))
    key = draw(st.sampled_from(KEYS))
    table, leaf = key.rsplit(".", 1)
    if kind == "bad_value":
        choices = _out_of_range(key)
        value = draw(st.one_of(WRONG_TYPE, st.sampled_from(choices)) if choices else WRONG_TYPE)
        return f"[{table}]\n{leaf} = {_toml_value(value)}\n", key
    if kind == "unknown_key":
        name = leaf + draw(st.sampled_from(["_x", "s", "2"]))
        return f"[{table}]\n{name} = 1\n", f"{table}.{name}"
    return f"[{table}\n{leaf} = 1\n", "not valid TOML"


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(malformed_file())
def test_malformed_config_files_exit_2_with_one_line(case):
    text, fragment = case
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bad.toml"
        path.write_text(text)
        code, _, err = _run_inprocess(["config", "show", "--config", str(path)])
    assert code == 2, (text, err)
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and fragment in lines[0], (text, err)
    assert "Traceback" not in err


def test_existing_results_need_force(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "rom.csv").write_text("precious\n")
    code, _, err = _run_inprocess(["rom", "--config", str(COARSE), "--segment", "L4-L5",
                                   "--directions", "flexion", "--out", str(out)])
    assert code == 2 and "--force" in err
    assert (out / "rom.csv").read_text() == "precious\n"


def test_non_convergence_exits_3_and_keeps_completed_increments(tmp_path):
    config = tmp_path / "hard.toml"
    config.write_text(COARSE.read_text() + "\n[solver]\nmax_iterations = 2\n"
                      "initial_increment = 0.2\nmin_increment = 0.1\n")
    out = tmp_path / "out"
    result = subprocess.run(
        [sys.executable, "-m", "spinefem", "rom", "--config", str(config), "--segment", "L4-L5",
         "--stage", "disc", "--directions", "flexion", "--moment-Nm", "10", "--out", str(out)],
        capture_output=True, text=True, timeout=300)
    assert result.returncode == 3, result.stderr
    lines = [line for line in result.stderr.splitlines() if "error" in line]
    assert len(lines) == 1 and "converge" in lines[0]
    assert "Traceback" not in result.stderr
    # whatever converged before the failure is on disk, marked incomplete
    partial = out / "cases" / "flexion.json"
    if partial.exists():
        data = json.loads(partial.read_text())
        assert data["complete"] is False


def test_failure_on_one_rank_stops_both_quickly(tmp_path):
    env = dict(os.environ, SPINEFEM_FAIL_ON_RANK="1")
    start = time.monotonic()
    result = subprocess.run([MPIRUN, "-n", "2", sys.executable, "-m", "spinefem", "config",
                             "show"], capture_output=True, text=True, timeout=120, env=env)
    elapsed = time.monotonic() - start
    assert result.returncode != 0
    assert "injected failure on rank 1" in result.stderr
    assert elapsed < 30, elapsed


KILLER = ROOT / "tests" / "study" / "kill_at_mark.py"


def _rom_args(out):
    return ["rom", "--config", str(COARSE), "--segment", "L4-L5", "--stage", "disc",
            "--directions", "flexion,extension,axial_rotation_left", "--moment-Nm", "5",
            "--out", str(out)]


def test_killed_study_resumes_to_the_same_numbers(tmp_path):
    """rom on 2 ranks (a direction per rank), SIGKILLed once extension saved its second mark,
    then --resume: the same rom.csv as an uninterrupted serial run, no temporaries left."""
    reference = tmp_path / "reference"
    subprocess.run([sys.executable, "-m", "spinefem", "-q", *_rom_args(reference)], check=True,
                   capture_output=True, timeout=600)

    out = tmp_path / "killed"
    killed = subprocess.run([MPIRUN, "-n", "2", sys.executable, str(KILLER), "extension:1", "--",
                             "-q", *_rom_args(out)], capture_output=True, text=True, timeout=600)
    assert killed.returncode == 9, (killed.returncode, killed.stderr[-2000:])  # SIGKILL
    assert not (out / "rom.csv").exists()
    case = json.loads((out / "cases" / "extension.json").read_text())
    assert case["complete"] is False and case["resume"]["progress"]["mark_index"] == 1
    assert (out / "cases" / case["resume"]["state_dir"]).is_dir()

    resumed = subprocess.run([MPIRUN, "-n", "2", sys.executable, "-m", "spinefem", "-q",
                              *_rom_args(out), "--resume"],
                             capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr
    strip = [line for line in (reference / "rom.csv").read_text().splitlines()
             if not line.startswith("#")]
    again = [line for line in (out / "rom.csv").read_text().splitlines()
             if not line.startswith("#")]
    assert again == strip
    left = [p.name for p in out.rglob("*") if ".tmp-" in p.name or ".state" in p.name]
    assert not left, left
