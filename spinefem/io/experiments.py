"""Experimental data: shipped reference curves and a validated reader for users' own CSV files.

A range-of-motion file has the columns ``level,direction,moment_Nm,rotation_deg`` and optionally
``stage`` and ``neutral_zone_deg`` (the format of ``spinefem/data/rom_*.csv``), preceded by any
number of ``#`` comment lines that name the source. ``direction`` is one of the six names of
:data:`DIRECTIONS` or a side-less ``lateral_bending`` / ``axial_rotation`` that applies to both
sides (the usual way symmetric data is published).

Shipped data (copied with its provenance from the project's reference folder):

- ``rom_intact_L4L5_yamamoto1989.csv``: intact L4-L5 ROM at 10 N*m (Yamamoto et al., Spine 1989).
- ``rom_disc_only_L4L5_han2010.csv``: L4-L5 disc alone, moment-rotation curves (Han et al. 2010
  polynomials via the AnyBody repository; loose target, about +-30 %).
- ``disc_pressure_and_stress.csv``: nucleus pressure under 2000 N (Adams et al. 1996) and the
  unloaded in vivo pressure (Wilke et al. 1999).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from spinefem.errors import InputError
from spinefem.names import DIRECTIONS, LEVELS, STAGES

__all__ = ["DIRECTIONS", "LEVELS", "NOT_SHIPPED_ROM", "STAGES", "PressureTarget", "RomPoint",
           "load_rom_csv", "missing_rom_note", "pressure_targets", "shipped_rom"]
# DIRECTIONS, LEVELS and STAGES are defined in spinefem.names (re-exported here).

SIDELESS = {"lateral_bending": ("lateral_bending_left", "lateral_bending_right"),
            "axial_rotation": ("axial_rotation_left", "axial_rotation_right")}

SHIPPED_ROM = {
    "intact": ("rom_intact_L4L5_yamamoto1989.csv", "Yamamoto et al. 1989, Spine 14:1256"),
    "disc": ("rom_disc_only_L4L5_han2010.csv",
             "Han et al. 2010 (polynomials in the AnyBody repository), checked against Heuer "
             "et al. 2007"),
}

#: Experimental ROM data the seed paper compares with that is not shipped (kept apart for
#: validation or not published in a usable form), by level: what to pass with --experiments.
NOT_SHIPPED_ROM = {
    "L5-S1": "intact data only: Guan et al. 2007 (no preload) and Panjabi et al. 1994 (100 N "
             "preload), the seed paper's Fig. 7",
}


def missing_rom_note(level: str) -> str:
    """One line for a plot or report: no experimental ROM data of ``level``, and what to do."""
    known = NOT_SHIPPED_ROM.get(level)
    told = f" (shipped: {known})" if known else ""
    return (f"no experimental {level} ROM data for this stage and preload{told}: add a CSV "
            "with --experiments (format of spinefem/data/rom_*.csv)")


@dataclass(frozen=True)
class RomPoint:
    """One experimental moment-rotation point (rotation in deg at moment in N*m)."""

    level: str
    direction: str
    stage: str
    moment_Nm: float
    rotation_deg: float
    source: str
    neutral_zone_deg: float | None = None


@dataclass(frozen=True)
class PressureTarget:
    """A nucleus pressure target (MPa) with its standard deviation where published."""

    case: str
    level: str
    load: str
    value_MPa: float
    sd_MPa: float | None
    source: str


def _data_path(name: str) -> Path:
    return Path(str(resources.files("spinefem") / "data" / name))


def _read_rows(path: Path) -> tuple[list[str], list[tuple[int, dict[str, str]]], list[str]]:
    try:
        text = path.read_text(encoding="utf-8-sig")  # spreadsheets write a byte-order mark
    except FileNotFoundError:
        raise InputError(f"{path}: file does not exist; give an existing CSV file") from None
    except (IsADirectoryError, PermissionError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read ({exc.__class__.__name__}); give a readable "
                         "UTF-8 CSV file") from None
    comments, body = [], []
    for number, line in enumerate(text.splitlines(), start=1):
        if line.startswith("#"):
            comments.append(line[1:].strip())
        elif line.strip():
            body.append((number, line))
    if not body:
        raise InputError(f"{path}: no header line; the first non-comment line must name the "
                         "columns")
    header = next(csv.reader([body[0][1]]))
    header = [h.strip() for h in header]
    rows = []
    for number, line in body[1:]:
        cells = next(csv.reader([line]))
        if len(cells) != len(header):
            raise InputError(f"{path}:{number}: {len(cells)} values for {len(header)} columns "
                             f"({','.join(header)})")
        rows.append((number, dict(zip(header, (c.strip() for c in cells), strict=True))))
    return header, rows, comments


def _number(path: Path, number: int, column: str, text: str, positive: bool = False) -> float:
    try:
        value = float(text)
    except ValueError:
        raise InputError(f"{path}:{number}: {column} = {text!r} is not a number") from None
    if not math.isfinite(value):
        raise InputError(f"{path}:{number}: {column} = {text!r} must be finite")
    if positive and value <= 0:
        raise InputError(f"{path}:{number}: {column} = {text!r} must be > 0")
    return value


def load_rom_csv(path: str | Path, stage: str | None = None, source: str | None = None,
                 ) -> list[RomPoint]:
    """Read and validate a range-of-motion CSV (see the module docstring for its format).

    ``stage`` applies to rows without a ``stage`` column; ``source`` defaults to the file's
    comment lines. Side-less directions expand to both sides. Errors name the file and line.
    """
    path = Path(path)
    header, rows, comments = _read_rows(path)
    required = ("level", "direction", "moment_Nm", "rotation_deg")
    missing = [c for c in required if c not in header]
    if missing:
        raise InputError(f"{path}: missing column(s) {', '.join(missing)}; the header must "
                         f"contain {','.join(required)}")
    if "stage" not in header and stage is None:
        raise InputError(f"{path}: no 'stage' column; add one or say which stage the data is "
                         f"for (one of {', '.join(STAGES)})")
    source = source or (comments[1] if len(comments) > 1 else comments[0] if comments
                        else path.name)
    points = []
    for number, row in rows:
        level = row["level"]
        if level not in LEVELS:
            raise InputError(f"{path}:{number}: level {level!r} is not one of "
                             f"{', '.join(LEVELS)}")
        direction = row["direction"]
        if direction not in DIRECTIONS and direction not in SIDELESS:
            raise InputError(f"{path}:{number}: direction {direction!r} is not one of "
                             f"{', '.join(DIRECTIONS + tuple(SIDELESS))}")
        row_stage = row.get("stage", stage)
        if row_stage not in STAGES:
            raise InputError(f"{path}:{number}: stage {row_stage!r} is not one of "
                             f"{', '.join(STAGES)}")
        moment = _number(path, number, "moment_Nm", row["moment_Nm"], positive=True)
        rotation = _number(path, number, "rotation_deg", row["rotation_deg"])
        nz = row.get("neutral_zone_deg")
        nz_value = _number(path, number, "neutral_zone_deg", nz) if nz else None
        for name in SIDELESS.get(direction, (direction,)):
            points.append(RomPoint(level, name, row_stage, moment, rotation, source, nz_value))
    return points


def shipped_rom(stage: str) -> list[RomPoint]:
    """The shipped experimental ROM data for a stage ("intact" or "disc"), empty otherwise."""
    if stage not in STAGES:
        raise InputError(f"stage {stage!r} is not one of {', '.join(STAGES)}")
    if stage not in SHIPPED_ROM:
        return []
    name, source = SHIPPED_ROM[stage]
    return load_rom_csv(_data_path(name), stage=stage, source=source)


def pressure_targets() -> dict[str, PressureTarget]:
    """Nucleus pressure targets keyed by case (``compression_2000N_nucleus_pressure``, ...)."""
    path = _data_path("disc_pressure_and_stress.csv")
    _, rows, _ = _read_rows(path)
    out = {}
    for number, row in rows:
        sd = row.get("sd_MPa") or None
        out[row["case"]] = PressureTarget(
            row["case"], row["level"], row["load"],
            _number(path, number, "value_MPa", row["value_MPa"]),
            _number(path, number, "sd_MPa", sd) if sd else None, row["source"])
    return out
