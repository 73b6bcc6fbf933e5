"""What the fault-injection tests share: the study they break, how they launch it, and a
snapshot of every file of a directory (to show that a refused --resume changed nothing)."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
COARSE = ROOT / "tests" / "data" / "coarse.toml"
HERE = Path(__file__).resolve().parent
MPIRUN = Path(sys.executable).with_name("mpirun")
KILLER = ROOT / "tests" / "study" / "kill_at_mark.py"


def rom_args(out: Path, moment: float = 5.0) -> list[str]:
    """A small range-of-motion study: the coarse L4-L5 disc, two directions (a case a rank)."""
    return ["rom", "--config", str(COARSE), "--segment", "L4-L5", "--stage", "disc",
            "--directions", "flexion,extension", "--moment-Nm", f"{moment:g}", "--out", str(out)]


def launch(argv: list[str], ranks: int = 1, timeout: float = 600) -> subprocess.CompletedProcess:
    """``python ARGV`` (under ``mpirun -n RANKS`` for more than one rank)."""
    cmd = [sys.executable, *argv]
    if ranks > 1:
        cmd = [str(MPIRUN), "-n", str(ranks), *cmd]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


def spinefem(args: list[str], ranks: int = 1) -> subprocess.CompletedProcess:
    """``spinefem -q ARGS`` as a subprocess."""
    return launch(["-m", "spinefem", "-q", *args], ranks)


def numbers(out: Path) -> list[str]:
    """The table of a rom run (rom.csv without its provenance comments)."""
    return [line for line in (out / "rom.csv").read_text().splitlines()
            if not line.startswith("#")]


def snapshot(directory: Path) -> dict[str, tuple[str, int]]:
    """Every file under ``directory``: its sha256 and modification time (ns), by relative path."""
    out = {}
    for path in sorted(directory.rglob("*")):
        if path.is_file():
            stat = path.stat()
            out[str(path.relative_to(directory))] = (
                hashlib.sha256(path.read_bytes()).hexdigest(), stat.st_mtime_ns)
    return out


def error_lines(stderr: str) -> list[str]:
    """The non-empty lines of a run's stderr."""
    return [line for line in stderr.splitlines() if line.strip()]
