"""Golden outputs: run the studies on the coarse mesh and capture every number they write.

    python benchmarks/golden.py capture OUT.json [--ranks N]
    python benchmarks/golden.py compare OLD.json NEW.json [--rtol 1e-10]

``capture`` runs each case below as a ``spinefem`` subprocess in a fresh directory and records
its exit code, the names of the files it wrote, and every number in its JSON and CSV files
(keyed by file and path; timing, date and version fields left out), plus the ``--help`` text of
every command. ``compare`` says what differs: a number by more than ``rtol`` relative (with an
absolute floor of ``1e-12`` for values about zero), a missing or added number or file, another
exit code or another help text. It exits 1 when anything differs.

This is how a change that should not change behaviour (a move of code) is shown to keep every
number; it is not part of the test suite because the numbers are those of one machine.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COARSE = str(ROOT / "tests" / "data" / "coarse.toml")
PY = sys.executable
MPIRUN = str(Path(PY).with_name("mpirun"))

#: keys that say when, how long or with what software a run was made, not what it computed
VOLATILE = {"case_seconds", "wall_time_s", "created", "command", "timings", "seconds",
            "setup_seconds", "versions", "host", "git", "python", "elapsed_s", "cpu",
            "config_path", "out", "path", "wall_s", "minutes", "started", "finished",
            "build_seconds"}

C = ["--config", COARSE]

#: name -> spinefem arguments (the run directory is appended as --out)
CASES: dict[str, list[str]] = {
    "rom": ["rom", *C, "--segment", "L4-L5",
            "--directions", "flexion,axial_rotation_left,axial_rotation_right"],
    "rom_rotation": ["rom", *C, "--segment", "L4-L5", "--directions", "extension",
                     "--control", "rotation", "--moment-Nm", "5"],
    "stepwise": ["stepwise", *C, "--stages", "disc", "--directions", "flexion,extension",
                 "--moment-Nm", "5"],
    "compression": ["compression", *C, "--segment", "L4-L5", "--force-N", "1000", "--follower",
                    "--increments", "4", "--path-points", "11"],
    "disc_response": ["disc-response", *C, "--segment", "L4-L5", "--stages", "intact",
                      "--directions", "flexion,lateral_bending_left", "--moment-Nm", "5"],
    "lifting": ["lifting", *C, "--canonical", "squat_50kg"],
    "lifting_no_fe": ["lifting", *C, "--canonical", "carry_back_50kg", "--no-fe"],
    "calibrate": ["calibrate", *C, "--stages", "disc", "--budget", "1",
                  "--one-side", "--increments", "4", "--from-defaults"],
    "ligaments": ["ligaments", *C, "--points", "11"],
    "mesh": ["mesh", *C],
}

#: bad inputs: name -> arguments; only the exit code is recorded
BAD: dict[str, list[str]] = {
    "rom_bad_moment": ["rom", *C, "--moment-Nm", "-1"],
    "rom_bad_direction": ["rom", *C, "--directions", "sideways"],
    "lifting_bad_task": ["lifting", *C, "--task", "/nonexistent.toml"],
    "compression_no_force": ["compression", *C],
    "config_bad": ["rom", "--config", "/nonexistent.toml"],
}

COMMANDS = ("config", "mesh", "rom", "stepwise", "compression", "disc-response", "ligaments",
            "report", "calibrate", "lifting", "bench")


def _cmd(ranks: int, args: list[str]) -> list[str]:
    cmd = [PY, "-m", "spinefem", "-q", *args]
    return [MPIRUN, "-n", str(ranks), *cmd] if ranks > 1 else cmd


def _numbers(obj, prefix: str, out: dict) -> None:
    if isinstance(obj, dict):
        for k, v in obj.items():
            if k not in VOLATILE:
                _numbers(v, f"{prefix}/{k}", out)
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            _numbers(v, f"{prefix}[{i}]", out)
    elif isinstance(obj, bool) or obj is None or isinstance(obj, str):
        out[prefix] = obj
    elif isinstance(obj, (int, float)):
        out[prefix] = float(obj)


def _csv_numbers(path: Path, prefix: str, out: dict) -> None:
    with path.open() as f:
        rows = [r for r in csv.reader(f) if r and not r[0].startswith("#")]
    if not rows:
        return
    header, body = rows[0], rows[1:]
    for i, row in enumerate(body):
        for name, cell in zip(header, row, strict=False):
            try:
                out[f"{prefix}[{i}]/{name}"] = float(cell)
            except ValueError:
                out[f"{prefix}[{i}]/{name}"] = cell


def _harvest(directory: Path) -> dict:
    files = sorted(str(p.relative_to(directory)) for p in directory.rglob("*") if p.is_file())
    numbers: dict = {}
    for name in files:
        path = directory / name
        if path.suffix == ".json":
            try:
                _numbers(json.loads(path.read_text()), name, numbers)
            except json.JSONDecodeError:
                numbers[name] = "unreadable"
        elif path.suffix == ".csv":
            _csv_numbers(path, name, numbers)
    return {"files": files, "numbers": numbers}


def _run(ranks: int, args: list[str], out: Path) -> dict:
    start = time.perf_counter()
    proc = subprocess.run(_cmd(ranks, [*args, "--out", str(out)]), capture_output=True,
                          text=True, timeout=3600)
    rec = {"exit": proc.returncode, "seconds": round(time.perf_counter() - start, 1)}
    if proc.returncode not in (0, 3):
        rec["stderr"] = proc.stderr[-2000:]
    rec.update(_harvest(out) if out.exists() else {"files": [], "numbers": {}})
    return rec


def _killed_rom(ranks: int, work: Path) -> dict:
    """A rom flexion run SIGKILLed once its record points to a saved mark, then --resume."""
    out = work / "rom_killed"
    args = ["rom", *C, "--segment", "L4-L5", "--directions", "flexion", "--out", str(out)]
    proc = subprocess.Popen(_cmd(ranks, args), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    record = out / "cases" / "flexion.json"
    killed = False
    while proc.poll() is None:
        try:
            data = json.loads(record.read_text())
        except (OSError, json.JSONDecodeError):
            data = {}
        if (data.get("resume") or {}).get("n_states", 0) and \
                data["resume"]["progress"]["mark_index"] >= 1:
            os.killpg(proc.pid, signal.SIGKILL)
            killed = True
            break
        time.sleep(0.05)
    proc.wait()
    rec = _run(ranks, [*args[:-2], "--resume"], out)
    rec["killed"] = killed
    return rec


def capture(path: Path, ranks: int, only: list[str] | None) -> None:
    """Run every case and write the record to ``path``."""
    result: dict = {"ranks": ranks, "cases": {}, "bad": {}, "help": {}}
    with tempfile.TemporaryDirectory(prefix="spinefem-golden-") as tmp:
        work = Path(tmp)
        for name, args in CASES.items():
            if only and name not in only:
                continue
            print(f"golden: {name}", flush=True)
            result["cases"][name] = _run(ranks, args, work / name)
        if not only or "rom_killed" in only:
            print("golden: rom_killed", flush=True)
            result["cases"]["rom_killed"] = _killed_rom(ranks, work)
        for name, args in BAD.items():
            proc = subprocess.run(_cmd(1, [*args, "--out", str(work / name)]),
                                  capture_output=True, text=True, timeout=600)
            result["bad"][name] = {"exit": proc.returncode,
                                   "lines": len(proc.stderr.strip().splitlines())}
        for command in COMMANDS:
            proc = subprocess.run([PY, "-m", "spinefem", command, "--help"], capture_output=True,
                                  text=True, timeout=600, env={**os.environ, "COLUMNS": "100"})
            result["help"][command] = proc.stdout
    path.write_text(json.dumps(result, indent=1, sort_keys=True))
    print(f"golden: written {path}")


def _differs(a, b, rtol: float) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        if math.isnan(a) and math.isnan(b):
            return False
        return abs(a - b) > rtol * max(abs(a), abs(b)) + 1e-12
    return a != b


def _stable(numbers: dict) -> dict:
    """``numbers`` without the keys that say when or how long (a capture of an older list)."""
    return {k: v for k, v in numbers.items()
            if not VOLATILE & set(re.split(r"[/\[\]]", k))}


def compare(old_path: Path, new_path: Path, rtol: float) -> int:
    """Print what differs between two captures; 1 if anything does."""
    old, new = json.loads(old_path.read_text()), json.loads(new_path.read_text())
    problems: list[str] = []
    worst = 0.0
    for name in sorted({*old["cases"], *new["cases"]}):
        a, b = old["cases"].get(name), new["cases"].get(name)
        if a is None or b is None:
            problems.append(f"{name}: only in {'new' if a is None else 'old'}")
            continue
        if a["exit"] != b["exit"]:
            problems.append(f"{name}: exit {a['exit']} -> {b['exit']}")
        if a["files"] != b["files"]:
            problems.append(f"{name}: files {sorted(set(a['files']) ^ set(b['files']))}")
        na, nb = _stable(a["numbers"]), _stable(b["numbers"])
        for key in sorted({*na, *nb}):
            if key not in na or key not in nb:
                problems.append(f"{name}: {key} only in {'new' if key not in na else 'old'}")
            elif _differs(na[key], nb[key], rtol):
                problems.append(f"{name}: {key}: {na[key]!r} -> {nb[key]!r}")
            elif isinstance(na[key], float) and isinstance(nb[key], float) and \
                    not math.isnan(na[key]):
                worst = max(worst, abs(na[key] - nb[key]) / max(abs(na[key]), 1e-12))
        print(f"{name}: exit {b['exit']}, {len(nb)} values, {len(b['files'])} files")
    for name in sorted({*old["bad"], *new["bad"]}):
        if old["bad"].get(name) != new["bad"].get(name):
            problems.append(f"bad input {name}: {old['bad'].get(name)} -> {new['bad'].get(name)}")
    for command in sorted({*old["help"], *new["help"]}):
        if old["help"].get(command) != new["help"].get(command):
            problems.append(f"help of {command} differs")
    for line in problems[:200]:
        print("DIFFERS", line)
    print(f"golden: {len(problems)} differences; largest relative change of a number {worst:.3g}")
    return 1 if problems else 0


def main(argv: list[str] | None = None) -> int:
    """Command line (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="verb", required=True)
    cap = sub.add_parser("capture")
    cap.add_argument("path", type=Path)
    cap.add_argument("--ranks", type=int, default=1)
    cap.add_argument("--only", default=None, help="comma-separated case names")
    cmp_ = sub.add_parser("compare")
    cmp_.add_argument("old", type=Path)
    cmp_.add_argument("new", type=Path)
    cmp_.add_argument("--rtol", type=float, default=1e-10)
    args = parser.parse_args(argv)
    if args.verb == "capture":
        capture(args.path, args.ranks, args.only.split(",") if args.only else None)
        return 0
    return compare(args.old, args.new, args.rtol)


if __name__ == "__main__":
    sys.exit(main())
