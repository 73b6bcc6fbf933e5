"""--resume of compression, lifting and disc-response: a run SIGKILLed after a saved mark and
resumed ends with the same result files as an uninterrupted run (serially and on 2 ranks);
--resume with other options or another configuration is one line and exit 2, and leaves the
run's files as they were (also for rom and stepwise, whose kill-and-resume tests are in
tests/study/test_rom.py and tests/test_reliability.py).

Each run is a ``spinefem`` subprocess on the coarse mesh (``kill_at_mark.py`` kills the rank
that writes a case's record right after the record of a given mark is written); the reference is
an uninterrupted run on the same number of ranks.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from spinefem.cli import main

pytestmark = pytest.mark.serial  # subprocesses of their own (and mpirun -n 2)

ROOT = Path(__file__).resolve().parents[2]
COARSE = ROOT / "tests" / "data" / "coarse.toml"
KILLER = Path(__file__).with_name("kill_at_mark.py")
MPIRUN = str(Path(sys.executable).with_name("mpirun"))

#: summary keys that say how long or when a run was made, not what it computed
TIMING_KEYS = {"case_seconds", "wall_time_s", "created", "command", "timings", "seconds",
               "setup_seconds", "ranks_per_model"}


def _launch(ranks: int, argv: list[str]) -> subprocess.CompletedProcess:
    cmd = [sys.executable, *argv]
    if ranks > 1:
        cmd = [MPIRUN, "-n", str(ranks), *cmd]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=900)


def _spinefem(ranks: int, args: list[str]) -> subprocess.CompletedProcess:
    return _launch(ranks, ["-m", "spinefem", "-q", *args])


def _killed(ranks: int, where: str, args: list[str]) -> subprocess.CompletedProcess:
    """``args`` run by ``kill_at_mark.py``, killed once case:mark ``where`` is saved."""
    return _launch(ranks, [str(KILLER), where, "--", "-q", *args])


def assert_killed(proc: subprocess.CompletedProcess, ranks: int) -> None:
    """The run was SIGKILLed (not ended, nor failed otherwise): -9, or 9 from mpirun."""
    expected = -signal.SIGKILL if ranks == 1 else signal.SIGKILL
    assert proc.returncode == expected, (proc.returncode, proc.stderr[-2000:])


def _inprocess(argv: list[str]) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(argv)
        except SystemExit as exc:
            code = exc.code
    return code, err.getvalue()


def _without_timings(obj):
    if isinstance(obj, dict):
        return {k: _without_timings(v) for k, v in obj.items() if k not in TIMING_KEYS}
    if isinstance(obj, list):
        return [_without_timings(v) for v in obj]
    return obj


def _close(a, b, rtol: float, where: str) -> None:
    """a == b; floats within ``rtol`` of max(|a|, 1e-3) (round-off about zero), NaN == NaN."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for k in a:
            _close(a[k], b[k], rtol, f"{where}/{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _close(x, y, rtol, f"{where}[{i}]")
    elif isinstance(a, float) and isinstance(b, float) and rtol > 0:
        assert (math.isnan(a) and math.isnan(b)) or abs(a - b) <= rtol * max(abs(a), 1e-3), \
            (where, a, b)
    else:
        assert a == b or (a != a and b != b), (where, a, b)


def _cells(path: Path) -> list[list]:
    out = []
    for row in csv.reader(line for line in path.read_text().splitlines()
                          if not line.startswith("#")):
        cells = []
        for cell in row:
            try:
                cells.append(float(cell))
            except ValueError:
                cells.append(cell)
        out.append(cells)
    return out


def _same_files(a: Path, b: Path, names: list[str], ranks: int = 1) -> None:
    """The files of ``a`` and ``b`` agree: exactly serially (JSON: but for the timings).

    On 2 ranks to 1e-10 relative (1e-9 in the CSV tables, printed to 10 digits): two
    uninterrupted runs there already differ in the last bits.
    """
    for name in names:
        if name.endswith(".json"):
            _close(_without_timings(json.loads((a / name).read_text())),
                   _without_timings(json.loads((b / name).read_text())),
                   0.0 if ranks == 1 else 1e-10, name)
        elif ranks == 1:
            assert (a / name).read_text() == (b / name).read_text(), name
        else:
            _close(_cells(a / name), _cells(b / name), 1e-9, name)


def _no_leftovers(out: Path) -> None:
    left = [p.name for p in out.rglob("*") if ".tmp" in p.name or ".state" in p.name]
    assert not left, left


def _reference_and_killed(tmp_path: Path, ranks: int, args: list[str], where: str,
                          record: str) -> tuple[Path, Path, dict]:
    """An uninterrupted run in tmp_path/reference and one SIGKILLed at case:mark ``where`` in
    tmp_path/killed; returns both directories and the killed run's record ``cases/record``,
    which must be incomplete and point to a saved state."""
    reference = tmp_path / "reference"
    res = _spinefem(ranks, [*args, "--out", str(reference)])
    assert res.returncode == 0, res.stderr[-2000:]
    out = tmp_path / "killed"
    assert_killed(_killed(ranks, where, [*args, "--out", str(out)]), ranks)
    case = json.loads((out / "cases" / record).read_text())
    assert case["complete"] is False, case
    assert (out / "cases" / case["resume"]["state_dir"]).is_dir(), case["resume"]
    return reference, out, case


def _resumed(ranks: int, args: list[str], out: Path) -> None:
    """Run ``args`` again in ``out`` with --resume; it must succeed."""
    resumed = _spinefem(ranks, [*args, "--out", str(out), "--resume"])
    assert resumed.returncode == 0, resumed.stderr[-2000:]


# ------------------------------------------------------------------------------------------------
# compression

COMPRESSION = ["compression", "--config", str(COARSE), "--segment", "L4-L5", "--stage", "disc",
               "--follower", "--force-N", "300", "--increments", "3", "--path-points", "11"]


@pytest.mark.parametrize("ranks", [1, 2])
def test_killed_compression_resumes_to_the_same_numbers(tmp_path, ranks):
    reference, out, case = _reference_and_killed(tmp_path, ranks, COMPRESSION, "compression:2",
                                                 "compression.json")
    assert case["complete"] is False and case["resume"]["mark"] == 2
    assert (out / "cases" / case["resume"]["state_dir"]).is_dir()
    assert not (out / "summary.json").exists()

    _resumed(ranks, COMPRESSION, out)
    _same_files(reference, out, ["increments.csv", "stress_path.csv", "summary.json",
                                 "cases/compression.json"], ranks)
    _no_leftovers(out)


def test_killed_after_the_swelling_resumes_from_the_swollen_state(tmp_path):
    reference, out, case = _reference_and_killed(tmp_path, 1, COMPRESSION, "compression:0",
                                                 "compression.json")
    assert case["resume"]["mark"] == 0 and len(case["increments"]) == 1
    _resumed(1, COMPRESSION, out)
    _same_files(reference, out, ["increments.csv", "stress_path.csv", "summary.json"])


def _record(out: Path, name: str, record: dict) -> None:
    (out / "cases").mkdir(parents=True)
    (out / "cases" / name).write_text(json.dumps(record))


@pytest.mark.parametrize("complete", [True, False])
def test_compression_resume_with_other_options_is_one_line_exit_2(tmp_path, complete):
    from spinefem.config import load_config
    from spinefem.study.compression import CompressionStudy

    study = CompressionStudy(load_config(COARSE), force_N=300.0, follower=True,
                             segment="L4-L5", stage="disc", increments=3, path_points=11)
    out = tmp_path / "out"
    _record(out, "compression.json", {"complete": complete, "params": study.params,
                                      "resume": {"state_dir": "compression.state1", "mark": 1}})
    code, err = _inprocess([*COMPRESSION[:-6], "--force-N", "400", "--increments", "3",
                            "--out", str(out), "--resume"])
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1, err
    assert "force_N = 300.0" in lines[0] and "--force" in lines[0]
    assert "Traceback" not in err


# ------------------------------------------------------------------------------------------------
# lifting

LIFTING = ["lifting", "--config", str(COARSE), "--mass-kg", "10", "--trunk-flexion-deg", "30",
           "--load-distance-mm", "300", "--posture", "squat"]


@pytest.mark.parametrize("ranks", [1, 2])
def test_killed_lifting_resumes_to_the_same_numbers(tmp_path, ranks):
    reference, out, case = _reference_and_killed(tmp_path, ranks, LIFTING, "posture_0:2",
                                                 "posture_0.json")
    assert case["complete"] is False and abs(case["resume"]["load_factor"] - 0.5) < 1e-12
    assert (out / "cases" / case["resume"]["state_dir"]).is_dir()
    assert (out / "cases" / "swelling.state").is_dir()
    assert not (out / "summary.json").exists()

    # other options: one line, exit 2, and the saved run untouched
    code, err = _inprocess([*LIFTING[:3], "--mass-kg", "12", *LIFTING[5:], "--out", str(out),
                            "--resume"])
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1 and "task" in lines[0] and "--force" in lines[0], err
    assert (out / "cases" / case["resume"]["state_dir"]).is_dir()

    _resumed(ranks, LIFTING, out)
    _same_files(reference, out, ["summary.json", "postures.csv", "posture_0.csv",
                                 "cases/posture_0.json"], ranks)
    _no_leftovers(out)
    # resuming a completed run keeps it (nothing solved again) and rewrites the same files
    again = _spinefem(1 if ranks == 1 else ranks, [*LIFTING, "--out", str(out), "--resume"])
    assert again.returncode == 0, again.stderr[-2000:]
    _same_files(reference, out, ["summary.json", "postures.csv", "posture_0.csv"], ranks)


def test_lifting_stopped_by_the_time_budget_resumes_to_the_same_numbers(tmp_path, monkeypatch):
    """--max-minutes, then --resume: a posture stopped by the time budget after a saved mark
    stays open (exit 3, the record points to the mark's state) and the resumed run ends with
    the numbers of an uninterrupted one. The clock jumps past the budget once the second mark
    is saved, so the stop comes at a known point of the ramp whatever the machine's speed."""
    import time

    from spinefem.occupational.lifting import TIMED_OUT
    from spinefem.study.store import CaseStore

    reference = tmp_path / "reference"
    code, err = _inprocess([*LIFTING, "--out", str(reference)])
    assert code == 0, err

    save_mark, clock = CaseStore.save_mark, time.time
    late: list[bool] = []

    def save_then_late(self, seg, name, k, record, extra=None):
        save_mark(self, seg, name, k, record, extra)
        if (name, k) == ("posture_0", 2):
            late.append(True)

    monkeypatch.setattr(CaseStore, "save_mark", save_then_late)
    monkeypatch.setattr(time, "time", lambda: clock() + (1e9 if late else 0.0))
    out = tmp_path / "budget"
    code, err = _inprocess([*LIFTING, "--out", str(out), "--max-minutes", "60"])
    monkeypatch.undo()
    assert code == 3 and late, err
    summary = json.loads((out / "summary.json").read_text())
    (posture,) = summary["postures"]
    assert not summary["converged"] and posture["error"].startswith(TIMED_OUT), posture["error"]
    assert 0.5 <= posture["load_factor"] < 1.0
    case = json.loads((out / "cases" / "posture_0.json").read_text())
    assert case["complete"] is False and case["resume"]["mark"] >= 2
    assert (out / "cases" / case["resume"]["state_dir"]).is_dir()
    assert (out / "cases" / "swelling.state").is_dir()
    assert json.loads((out / "cases" / "lifting.json").read_text())["complete"] is False

    code, err = _inprocess([*LIFTING, "--out", str(out), "--resume"])
    assert code == 0, err
    _same_files(reference, out, ["summary.json", "postures.csv", "posture_0.csv",
                                 "cases/posture_0.json", "cases/lifting.json"])
    _no_leftovers(out)


# ------------------------------------------------------------------------------------------------
# disc-response

DISC_RESPONSE = ["disc-response", "--config", str(COARSE), "--segment", "L4-L5", "--stages",
                 "disc", "--directions", "flexion,lateral_bending_left", "--moment-Nm", "5"]


@pytest.mark.parametrize("ranks", [1, 2])
def test_killed_disc_response_resumes_to_the_same_numbers(tmp_path, ranks):
    """Serially the kill comes after flexion completed; on 2 ranks the two cases run at once,
    one per rank, and flexion may or may not have completed when lateral bending is killed."""
    reference, out, case = _reference_and_killed(tmp_path, ranks, DISC_RESPONSE,
                                                 "disc_lateral_bending_left:1",
                                                 "disc_lateral_bending_left.json")
    if ranks == 1:
        assert json.loads((out / "cases" / "disc_flexion.json").read_text())["complete"]
    assert case["complete"] is False and case["resume"]["progress"]["moment_Nm"] == 2.5

    code, err = _inprocess([*DISC_RESPONSE[:-1], "4", "--out", str(out), "--resume"])
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1 and "moment_Nm = 5.0" in lines[0], err

    _resumed(ranks, DISC_RESPONSE, out)
    _same_files(reference, out, ["disc_response.csv", "summary.json",
                                 "cases/disc_lateral_bending_left.json"], ranks)
    _no_leftovers(out)


# ------------------------------------------------------------------------------------------------
# another configuration: the resolved --config is part of what defines a run


def _changed_config(tmp_path: Path) -> Path:
    """The coarse configuration with one material value changed (the same mesh)."""
    path = tmp_path / "changed.toml"
    path.write_text(COARSE.read_text() + "\n[materials.nucleus]\nC10 = 0.07\n")
    return path


def _file_bytes(out: Path) -> dict[str, bytes]:
    return {p.relative_to(out).as_posix(): p.read_bytes()
            for p in sorted(out.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("args", [COMPRESSION,
                                  [*DISC_RESPONSE[:-3], "flexion", *DISC_RESPONSE[-2:]]],
                         ids=["compression", "disc-response"])
def test_resume_with_another_configuration_is_one_line_exit_2(tmp_path, args):
    """A completed run, resumed with a changed TOML: refused in one line naming the problem and
    the fix, and not a byte of the run's files changes."""
    out = tmp_path / "out"
    code, err = _inprocess([*args, "--out", str(out)])
    assert code == 0, err
    before = _file_bytes(out)
    assert "summary.json" in before

    changed = [*args[:2], str(_changed_config(tmp_path)), *args[3:]]
    code, err = _inprocess([*changed, "--out", str(out), "--resume"])
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1, err
    assert "another configuration" in lines[0] and "same configuration" in lines[0], err
    assert "--force" in lines[0] and "Traceback" not in err
    assert _file_bytes(out) == before


def test_check_resume_params_names_what_differs_and_the_fix():
    from spinefem.errors import InputError
    from spinefem.study.store import check_resume_params

    run = {"force_N": 300.0, "segment": "L4-L5", "config_sha256": "a" * 64}
    check_resume_params("r.json", dict(run), run)  # the same run: no error
    for stored, says, not_says in [
            ({**run, "force_N": 400.0}, ["other options (force_N = 400.0)", "another --out"],
             ["configuration"]),
            ({**run, "config_sha256": "b" * 64}, ["another configuration", "same configuration"],
             ["options", "a" * 64]),
            ({**run, "force_N": 400.0, "config_sha256": "b" * 64},
             ["force_N = 400.0", "and another configuration"], []),
            ({"force_N": 300.0, "segment": "L4-L5"}, ["did not record"], ["options"])]:
        with pytest.raises(InputError) as info:
            check_resume_params("r.json", stored, run)
        message = str(info.value)
        assert "\n" not in message and message.startswith("--resume: r.json was run with ")
        assert "--force" in message
        for text in says:
            assert text in message, message
        for text in not_says:
            assert text not in message, message
    for stored in (None, {}):  # a record of a version that recorded no params at all
        with pytest.raises(InputError) as info:
            check_resume_params("r.json", stored, run)
        message = str(info.value)
        assert "\n" not in message and message.startswith("--resume: r.json records neither")
        assert "--force" in message and "None" not in message, message


# ------------------------------------------------------------------------------------------------
# rom, and stepwise (each stage a rom run)

ROM = ["rom", "--config", str(COARSE), "--segment", "L4-L5", "--stage", "disc", "--directions",
       "flexion", "--moment-Nm", "2.5"]
STEPWISE = ["stepwise", "--config", str(COARSE), "--stages", "disc", "--directions", "flexion",
            "--moment-Nm", "2.5"]


@pytest.mark.parametrize("args", [ROM, STEPWISE], ids=["rom", "stepwise"])
def test_rom_resume_refuses_other_options_or_configuration(tmp_path, monkeypatch, args):
    """A completed run holding a killed run's temporary files, resumed with a changed TOML, with
    another moment, or from a record without params: one line, exit 2, not a byte changed.
    Resumed as it was run: the case is kept (nothing solved), the temporaries are removed."""
    from spinefem.study.rom import RomStudy

    out = tmp_path / "out"
    code, err = _inprocess([*args, "--out", str(out)])
    assert code == 0, err
    cases = out / "cases" if args[0] == "rom" else out / "stages" / "disc" / "cases"
    temporaries = [out / ".rom.csv.tmp-1", cases / ".flexion.json.tmp-1"]
    for tmp in temporaries:
        tmp.write_text("left by a killed run")
    before = _file_bytes(out)

    def refused(argv: list[str], says: list[str]) -> None:
        code, err = _inprocess([*argv, "--out", str(out), "--resume"])
        lines = [line for line in err.splitlines() if line.strip()]
        assert code == 2 and len(lines) == 1, err
        for text in [*says, "flexion.json", "--force"]:
            assert text in lines[0], err
        assert "Traceback" not in err
        assert _file_bytes(out) == before

    refused([*args[:2], str(_changed_config(tmp_path)), *args[3:]],
            ["another configuration", "same configuration"])
    refused([*args[:-1], "2.0"], ["other options (moment_Nm = 2.5)"])
    if args[0] == "stepwise":  # a stage not run yet is not run before the refusal either
        refused([*args[:4], "annulus_only,disc", *args[5:-1], "2.0"], ["moment_Nm = 2.5"])
    record = (cases / "flexion.json").read_bytes()
    old = json.loads(record)
    del old["params"]  # as rom wrote it before it recorded them
    (cases / "flexion.json").write_text(json.dumps(old))
    before = _file_bytes(out)
    refused(args, ["records neither"])
    (cases / "flexion.json").write_bytes(record)

    def no_solve(*_args, **_kwargs):
        raise AssertionError("a completed direction was solved again")

    monkeypatch.setattr(RomStudy, "run_case", no_solve)
    rom_csv = (out / "rom.csv").read_bytes()
    code, err = _inprocess([*args, "--out", str(out), "--resume"])
    assert code == 0, err
    assert not any(tmp.exists() for tmp in temporaries)
    assert (out / "rom.csv").read_bytes() == rom_csv
    assert (cases / "flexion.json").read_bytes() == record
