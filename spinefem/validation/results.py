"""The result directories of the studies, and the model values the acceptance table reads from them.

Each study writes a summary.json into its ``--out`` directory; :func:`find_results` recognises
the study by the keys of that summary (and, for ``disc-response``, its CSV). ROM curves are read
from the rom.csv of ``spinefem rom`` and ``spinefem stepwise``; the model rotation at a target
moment is the curve linearly interpolated there (:func:`spinefem.measures.rom.rotation_at`).
"""

from __future__ import annotations

import csv
import json
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from spinefem.measures.rom import RomCurve, rotation_at
from spinefem.validation.acceptance import LEVEL

log = logging.getLogger(__name__)

__all__ = ["Result", "curves_of", "find_results", "model_rotation", "preload_of",
           "read_rom_csv", "unloaded_pressure"]


@dataclass
class Result:
    """One study's result directory: its kind, path and summary.json."""

    kind: str
    path: Path
    summary: dict[str, Any]

    @property
    def name(self) -> str:
        """A short label (kind and directory name)."""
        return f"{self.kind} ({self.path.name})"


def _kind(path: Path, summary: dict[str, Any]) -> str | None:
    if summary.get("study") == "ligaments":
        return "ligaments"
    if "stage_order_violations" in summary and "stages" in summary:
        return "stepwise"
    if (path / "disc_response.csv").exists():
        return "disc_response"
    if all(k in summary for k in ("idp_MPa", "height_loss_mm", "bulge_mm")):
        return "compression"
    if "rom_deg" in summary and "stage" in summary:
        return "rom"
    if all(k in summary for k in ("task", "postures", "loads")):
        return "lifting"
    return None


def find_results(directories: Sequence[str | Path]) -> list[Result]:
    """The study results in ``directories`` and their immediate subdirectories."""
    from spinefem.errors import InputError

    out = []
    for d in directories:
        d = Path(d)
        if not d.is_dir():
            raise InputError(f"--from {d}: not a directory; give a study's --out directory")
        for cand in [d, *sorted(p for p in d.iterdir() if p.is_dir())]:
            s = cand / "summary.json"
            if not s.exists():
                continue
            try:
                summary = json.loads(s.read_text())
            except json.JSONDecodeError:
                log.warning("%s is not valid JSON; skipped", s)
                continue
            kind = _kind(cand, summary)
            if kind:
                out.append(Result(kind, cand, summary))
    return out


def read_rom_csv(path: str | Path) -> list[RomCurve]:
    """The curves of a rom.csv written by ``spinefem rom`` or ``spinefem stepwise``."""
    lines = [ln for ln in Path(path).read_text().splitlines() if ln and not ln.startswith("#")]
    curves: dict[tuple[str, str, str], RomCurve] = {}
    for row in csv.DictReader(lines):
        key = (row["level"], row["direction"], row["stage"])
        c = curves.setdefault(key, RomCurve(*key))
        cx, cy, cz = (float(row.get(f"coupled_{a}_deg", 0.0) or 0.0) for a in "xyz")
        idp = row.get("idp_MPa") or None  # empty without a nucleus, absent in older tables
        c.add(float(row["moment_Nm"]), float(row["rotation_deg"]), (cx, cy, cz),
              None if idp is None else float(idp))
    return list(curves.values())


def preload_of(result: Result) -> float:
    """The axial follower preload (N) a rom result held while its moments ramped (0: none)."""
    return float(result.summary.get("preload_N") or 0.0)


def curves_of(results: Sequence[Result], stage: str, level: str = LEVEL,
              preload_N: float = 0.0) -> list[tuple[RomCurve, str]]:
    """Curves of ``stage`` at ``level`` with their result's name, in order of preference.

    A one-level rom run of that level first, then the level within a two-level (L4-S1) rom
    run, then a stepwise run (which tabulates one side of each direction: its lateral bending
    is to the right only, so a rom run of all directions keeps a side-to-side comparison within
    one run); only runs with the axial preload ``preload_N`` (stepwise runs have none), so that
    data tested with a preload meet curves with the same one.
    """
    def rank(r: Result) -> int:
        return {"rom": 0 if r.summary.get("segment") == level else 1, "stepwise": 2}[r.kind]

    out = []
    for r in sorted((r for r in results if r.kind in ("rom", "stepwise")
                     and abs(preload_of(r) - preload_N) < 1e-9), key=rank):
        if (r.path / "rom.csv").exists():
            out += [(c, r.name) for c in read_rom_csv(r.path / "rom.csv")
                    if c.stage == stage and c.level == level]
    return out


def model_rotation(curves: Sequence[tuple[RomCurve, str]], direction: str,
                   moment: float) -> tuple[float | None, str]:
    """Rotation at ``moment`` from the first curve of ``direction`` that reaches it."""
    for c, name in curves:
        if c.direction == direction:
            value = rotation_at(c.moment_Nm, c.rotation_deg, moment)
            if math.isfinite(value):
                return value, name
    return None, ""


def unloaded_pressure(results: Sequence[Result], level: str) -> tuple[float | None, str]:
    """The swollen, unloaded nucleus pressure (MPa) of ``level`` and the result it came from.

    From an intact rom run's swelling step, else a stepwise run's intact stage, else a
    compression run's pre-step.
    """
    for r in results:
        if r.kind == "rom" and r.summary.get("stage") == "intact":
            value = (r.summary.get("swelling") or {}).get("idp_MPa") or {}
            if level in value:
                return float(value[level]), r.name
    for r in results:
        if r.kind == "stepwise":
            value = (r.summary.get("unloaded_idp_MPa") or {}).get("intact") or {}
            if level in value:
                return float(value[level]), r.name
    for r in results:
        if r.kind == "compression":
            for key in ("unloaded_idp_MPa", "swelling_idp_MPa"):
                value = r.summary.get(key) or {}
                if isinstance(value, dict) and level in value:
                    return float(value[level]), r.name
    return None, ""
