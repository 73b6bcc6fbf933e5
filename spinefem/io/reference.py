"""The step-wise, ligament and L5-S1 data the calibration fits and the reports compare with.

Shipped in ``spinefem/data`` (each file's header comments name the sources and how the numbers
were read):

- ``rom_stepwise_L4L5_heuer2007.csv``: L4-L5 ROM at every condition of the step-wise reduction
  (Heuer et al. 2007, J Biomech 40:271, Table 1; medians of 8 specimens), four directions,
  1-10 N*m, with each condition's lordosis change and the intact specimens' range;
- ``idp_stepwise_L4L5_heuer2007b.csv``: the nucleus pressure under flexion and extension moments
  at the same conditions (Heuer et al. 2007, J Biomech 40:795, Figs. 7-8);
- ``ligaments_failure_curves_pintar1992.csv``: mean force-elongation curves of whole lumbar
  ligaments to failure with their SD, L4-S1 group (Pintar et al. 1992, J Biomech 25:1351, Fig. 1);
- ``rom_intact_L5S1_panjabi1994_guan2007.csv``: intact L5-S1 ROM (Panjabi et al. 1994, 10 N*m with
  a 100 N preload; Guan et al. 2007 curves to 4 N*m), means and SD.

Heuer's rotations are measured from the intact neutral posture: for a defect condition the
condition's lordosis change (+ towards flexion) was added, so that every condition starts from
one posture. A model stage starts from its own neutral position; its value to compare with is
:attr:`StepwisePoint.from_own_neutral_deg` (flexion: rotation - change; extension: rotation +
change; lateral bending and axial rotation unchanged).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from spinefem.errors import InputError
from spinefem.io.experiments import RomPoint, _number, _read_rows
from spinefem.names import DIRECTIONS, LEVELS, STAGE_CONDITIONS, STAGES

__all__ = ["HEUER_IDP", "HEUER_ROM", "L5S1_ROM", "PINTAR_CURVES", "L5S1Point",
           "LigamentCorridor", "PressurePoint", "StepwisePoint", "heuer_pressure", "heuer_rom",
           "l5s1_rom", "pintar_corridors", "reference_band", "reference_rom"]

HEUER_ROM = "rom_stepwise_L4L5_heuer2007.csv"
HEUER_IDP = "idp_stepwise_L4L5_heuer2007b.csv"
PINTAR_CURVES = "ligaments_failure_curves_pintar1992.csv"
L5S1_ROM = "rom_intact_L5S1_panjabi1994_guan2007.csv"

_SOURCES = {
    HEUER_ROM: "Heuer et al. 2007, J Biomech 40:271 (Table 1, medians)",
    HEUER_IDP: "Heuer et al. 2007, J Biomech 40:795 (Figs. 7-8, medians)",
    PINTAR_CURVES: "Pintar et al. 1992, J Biomech 25:1351 (Fig. 1, L4-S1 group)",
    "Panjabi1994": "Panjabi et al. 1994, J Bone Joint Surg Am 76:413 (100 N preload)",
    "Guan2007": "Guan et al. 2007, J Biomech 40:1975",
}


def _path(name: str) -> Path:
    return Path(str(resources.files("spinefem") / "data" / name))


def source_of(name: str) -> str:
    """The short citation of a shipped file (or of a study named in the L5-S1 file)."""
    return _SOURCES[name]


def _range(path: Path, number: int, column: str, text: str) -> tuple[float, float] | None:
    if not text:
        return None
    lo, sep, hi = text.partition("-")
    if not sep:
        raise InputError(f"{path}:{number}: {column} = {text!r} is not a range 'lo-hi'")
    return (_number(path, number, column, lo), _number(path, number, column, hi))


def _stage(path: Path, number: int, condition: str, stage: str) -> str:
    if stage not in STAGES or STAGE_CONDITIONS[stage] != condition:
        raise InputError(f"{path}:{number}: condition {condition!r} with model_stage {stage!r} "
                         "does not match spinefem's stages (spinefem.names.STAGE_CONDITIONS)")
    return stage


def _direction(path: Path, number: int, direction: str) -> str:
    if direction not in DIRECTIONS:
        raise InputError(f"{path}:{number}: direction {direction!r} is not one of "
                         f"{', '.join(DIRECTIONS)}")
    return direction


@dataclass(frozen=True)
class StepwisePoint:
    """One point of Heuer et al. 2007: the median L4-L5 rotation of a condition at a moment."""

    condition: str
    stage: str
    direction: str
    moment_Nm: float
    #: as tabulated: from the intact neutral posture (deg)
    rotation_deg: float
    n: int
    #: the condition's lordosis change (deg, + towards flexion)
    lordosis_change_deg: float
    #: min-max of the intact specimens (intact only)
    intact_range_deg: tuple[float, float] | None

    @property
    def from_own_neutral_deg(self) -> float:
        """The rotation from the condition's own neutral position (module docstring)."""
        if self.direction == "flexion":
            return self.rotation_deg - self.lordosis_change_deg
        if self.direction == "extension":
            return self.rotation_deg + self.lordosis_change_deg
        return self.rotation_deg

    def rom_point(self) -> RomPoint:
        """As a ROM point of level L4-L5 (rotation from the stage's own neutral position)."""
        return RomPoint(LEVELS[0], self.direction, self.stage, self.moment_Nm,
                        self.from_own_neutral_deg, source_of(HEUER_ROM))


@dataclass(frozen=True)
class PressurePoint:
    """One point of Heuer et al. 2007b: the median L4-L5 nucleus pressure (MPa) at a moment."""

    condition: str
    stage: str
    direction: str
    moment_Nm: float
    idp_MPa: float
    intact_range_MPa: tuple[float, float] | None


@dataclass(frozen=True)
class LigamentCorridor:
    """Pintar et al. 1992: a whole ligament's mean force at 20-80 % of its failure elongation.

    ``elongation_mm``, ``force_N`` and ``force_sd_N`` at the four points; the failure point ends
    the curve (``failure_elongation_mm``, ``failure_force_N``).
    """

    ligament: str
    elongation_mm: tuple[float, ...]
    force_N: tuple[float, ...]
    force_sd_N: tuple[float, ...]
    failure_elongation_mm: float
    failure_force_N: float

    def band(self, sds: float = 2.0) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """Lower and upper force (N) of the corridor mean +- ``sds`` SD (lower clipped at 0)."""
        lo = tuple(max(f - sds * s, 0.0) for f, s in zip(self.force_N, self.force_sd_N,
                                                         strict=True))
        hi = tuple(f + sds * s for f, s in zip(self.force_N, self.force_sd_N, strict=True))
        return lo, hi


@dataclass(frozen=True)
class L5S1Point:
    """One intact L5-S1 point: mean rotation and SD (deg) at a moment, with the axial preload."""

    study: str
    preload_N: float
    direction: str
    moment_Nm: float
    rotation_deg: float
    sd_deg: float

    def rom_point(self) -> RomPoint:
        """As a ROM point of level L5-S1, stage intact."""
        return RomPoint(LEVELS[1], self.direction, "intact", self.moment_Nm,
                        self.rotation_deg, source_of(self.study))


def _condition(path: Path, number: int, row: dict[str, str]) -> tuple[str, str, str, float]:
    """(condition, stage, direction, moment N*m) of a row of the step-wise data."""
    return (row["heuer_condition"],
            _stage(path, number, row["heuer_condition"], row["model_stage"]),
            _direction(path, number, row["direction"]),
            _number(path, number, "moment_Nm", row["moment_Nm"], positive=True))


@functools.cache
def heuer_rom() -> tuple[StepwisePoint, ...]:
    """Every point of the step-wise ROM data (all conditions, four directions, 1-10 N*m)."""
    path = _path(HEUER_ROM)
    _, rows, _ = _read_rows(path)
    out = []
    for number, row in rows:
        out.append(StepwisePoint(
            *_condition(path, number, row),
            _number(path, number, "rotation_deg", row["rotation_deg"]),
            int(_number(path, number, "n", row["n"], positive=True)),
            _number(path, number, "lordosis_change_deg", row["lordosis_change_deg"]),
            _range(path, number, "intact_range_deg", row["intact_range_deg"])))
    return tuple(out)


@functools.cache
def heuer_pressure() -> tuple[PressurePoint, ...]:
    """Every point of the step-wise nucleus pressure data (flexion and extension)."""
    path = _path(HEUER_IDP)
    _, rows, _ = _read_rows(path)
    out = []
    for number, row in rows:
        out.append(PressurePoint(
            *_condition(path, number, row),
            _number(path, number, "idp_MPa", row["idp_MPa"]),
            _range(path, number, "intact_range_MPa", row["intact_range_MPa"])))
    return tuple(out)


@functools.cache
def pintar_corridors() -> dict[str, LigamentCorridor]:
    """The Pintar et al. 1992 corridor of each ligament it tested (ALL, PLL, LF, CL, ISL, SSL)."""
    path = _path(PINTAR_CURVES)
    _, rows, _ = _read_rows(path)
    points: dict[str, list[tuple[float, float, float]]] = {}
    failure: dict[str, tuple[float, float]] = {}
    for number, row in rows:
        name = row["ligament"]
        d = _number(path, number, "elongation_mm", row["elongation_mm"], positive=True)
        f = _number(path, number, "force_N", row["force_N"], positive=True)
        if row["fraction_of_failure_elongation"] == "failure":
            failure[name] = (d, f)
        else:
            sd = _number(path, number, "force_sd_N", row["force_sd_N"], positive=True)
            points.setdefault(name, []).append((d, f, sd))
    out = {}
    for name, pts in points.items():
        if name not in failure:
            raise InputError(f"{path}: ligament {name} has no failure row")
        pts.sort()
        out[name] = LigamentCorridor(name, tuple(p[0] for p in pts), tuple(p[1] for p in pts),
                                     tuple(p[2] for p in pts), *failure[name])
    return out


@functools.cache
def l5s1_rom() -> tuple[L5S1Point, ...]:
    """The intact L5-S1 points of Panjabi et al. 1994 and Guan et al. 2007."""
    path = _path(L5S1_ROM)
    _, rows, _ = _read_rows(path)
    out = []
    for number, row in rows:
        if row["study"] not in _SOURCES:
            raise InputError(f"{path}:{number}: study {row['study']!r} is not known")
        out.append(L5S1Point(
            row["study"], _number(path, number, "preload_N", row["preload_N"]),
            _direction(path, number, row["direction"]),
            _number(path, number, "moment_Nm", row["moment_Nm"], positive=True),
            _number(path, number, "rotation_deg", row["rotation_deg"], positive=True),
            _number(path, number, "sd_deg", row["sd_deg"], positive=True)))
    return tuple(out)


def reference_rom(stage: str, preload_N: float = 0.0) -> list[RomPoint]:
    """The ROM points a pure-moment study of ``stage`` compares with, from these data.

    L4-L5: the stage's step-wise condition (Heuer 2007, from its own neutral position). L5-S1,
    intact only: the points tested with the same axial preload (Guan 2007 without one, Panjabi
    1994 with 100 N).
    """
    out = [p.rom_point() for p in heuer_rom() if p.stage == stage]
    if stage == "intact":
        out += [p.rom_point() for p in l5s1_rom() if abs(p.preload_N - preload_N) < 1e-9]
    return out


def reference_band(stage: str, level: str, direction: str, moment_Nm: float,
                   preload_N: float = 0.0) -> tuple[float, float, str] | None:
    """The spread of the specimens at a point these data have, as (low, high, what) in deg.

    The intact L4-L5 specimens' range (min-max) of Heuer 2007; at L5-S1 the mean +- 1 SD of
    the study tested with ``preload_N`` (Panjabi 1994 with 100 N, Guan 2007 without). None
    where the data give no spread (a defect stage: medians only) or have no point.
    """
    if stage != "intact":
        return None
    if level == LEVELS[0] and not preload_N:
        for p in heuer_rom():
            if (p.stage == stage and p.direction == direction and p.intact_range_deg
                    and abs(p.moment_Nm - moment_Nm) < 1e-9):
                return (*p.intact_range_deg, "min-max")
        return None
    if level == LEVELS[1]:
        for q in l5s1_rom():
            if (q.direction == direction and abs(q.moment_Nm - moment_Nm) < 1e-9
                    and abs(q.preload_N - preload_N) < 1e-9):
                return (q.rotation_deg - q.sd_deg, q.rotation_deg + q.sd_deg, "mean +- 1 SD")
    return None
