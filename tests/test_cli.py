"""The command line: help, config show, and bad input as one line with exit code 2."""

from __future__ import annotations

import subprocess
import sys

import pytest

pytestmark = pytest.mark.serial  # each test launches its own processes (some under mpirun)


def _spinefem(*args, mpi=0, cwd=None):
    cmd = [sys.executable, "-m", "spinefem", *args]
    if mpi:
        mpirun = __import__("pathlib").Path(sys.executable).with_name("mpirun")
        cmd = [str(mpirun), "-n", str(mpi), *cmd]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=cwd)


def test_help_lists_subcommands():
    result = _spinefem("--help")
    assert result.returncode == 0
    assert "config" in result.stdout


def test_config_show_prints_units_and_sources():
    result = _spinefem("config", "show")
    assert result.returncode == 0, result.stderr
    assert "[mesh]" in result.stdout and "refine = 1" in result.stdout
    assert "refine = 1  # [-] spinefem: 8 radial x 8 height" in result.stdout  # unit and source


@pytest.mark.parametrize(
    ("toml", "fragment"),
    [("[mesh]\nrefin = 2\n", "mesh.refin"), ("[solver]\nrtol = -1e-3\n", "solver.rtol"),
     ("[mesh\n", "not valid TOML")],
)
@pytest.mark.parametrize("ranks", [0, 2])
def test_bad_config_is_one_line_exit_2(tmp_path, toml, fragment, ranks):
    path = tmp_path / "bad.toml"
    path.write_text(toml)
    result = _spinefem("config", "show", "--config", str(path), mpi=ranks)
    assert result.returncode == 2, (result.stdout, result.stderr)
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    assert fragment in lines[0]
    assert "Traceback" not in result.stderr


def test_script_passes_the_users_options_through(capsys):
    """A studies/ script is the command with its fixed options and the user's (in-process)."""
    import json

    from spinefem.cli import script_main

    assert script_main(["config", "show"], ["--json"]) == 0
    assert json.loads(capsys.readouterr().out)["mesh"]["refine"]


def test_script_defaults_give_way_to_the_users(monkeypatch):
    from spinefem import cli

    seen = []
    monkeypatch.setattr(cli, "main", lambda argv: seen.append(argv) or 0)
    fixed = ["lifting", "--canonical", "stoop_50kg"]
    cli.script_main(fixed, ["--out", "mine"], defaults=["--out", "default"])
    cli.script_main(fixed, [], defaults=["--out", "default"])
    outs = [cli.build_parser().parse_args(argv).out for argv in seen]
    assert outs == ["mine", "default"]
    assert all(cli.build_parser().parse_args(argv).canonical == "stoop_50kg" for argv in seen)


@pytest.mark.parametrize("given", [["--segment", "L5-S1"], ["--segment=L5-S1"]])
def test_script_fixed_option_given_again_is_exit_2(capsys, given):
    from spinefem.cli import script_main

    with pytest.raises(SystemExit) as exc:
        script_main(["rom", "--segment", "L4-L5", "--stage", "intact"], [*given, "--out", "x"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--segment" in err
