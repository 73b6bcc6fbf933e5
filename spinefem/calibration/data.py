"""The data each calibration stage is fitted to: L4-L5 ROM points and nucleus pressure targets.

Shipped data, as the seed paper calibrated (:mod:`spinefem.io.reference`):

- every stage: the L4-L5 ROM of its condition of the step-wise reduction experiments (Heuer et
  al. 2007), from the stage's own neutral position, in flexion, extension, right lateral bending
  and left axial rotation at :data:`FIT_MOMENTS_NM`;
- every stage with a nucleus: the nucleus pressure under flexion at :data:`PRESSURE_MOMENTS_NM`
  (Heuer et al. 2007b);
- the ``disc`` stage, besides: the nucleus pressures under a 2000 N follower load (Adams et al.
  1996) and unloaded after the swelling pre-step (Wilke et al. 1999).

The user's ROM points (``calibrate --data``) are added to the stage they name.

L5-S1 is calibrated after the L4-L5 stages, as the seed paper did, in its own stage
:data:`L5S1_STAGE`: the intact L5-S1 level with only its facet springs free, against the intact
L5-S1 ROM of Panjabi et al. 1994 (10 N*m with a 100 N follower preload) and Guan et al. 2007 (no
preload, to 4 N*m), each point within one standard deviation of the mean. Under a pure moment
(and a follower preload along each level) every level of a segment carries the same moment and
load, so the stage solves the L5-S1 segment alone (half the unknowns of L4-S1). The one
difference: the moment's axes are those of the L5-S1 test frame rather than of the L4-S1 one,
tilted from it in the sagittal plane (flexion-extension is the same; a lateral bending or axial
moment of the L4-S1 frame has a small axial or lateral part at L5-S1). The ROM study of the
intact L4-S1 segment shows the result in the whole segment.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

from spinefem.errors import InputError
from spinefem.io.experiments import PressureTarget, RomPoint
from spinefem.names import CALIBRATION_STAGES, L5S1_STAGE
from spinefem.validation.acceptance import LEVEL
from spinefem.validation.stepwise import IDP_MOMENTS_NM, ROM_MOMENTS_NM

log = logging.getLogger(__name__)

__all__ = ["CALIBRATION_STAGES", "FIT_MOMENTS_NM", "L5S1_STAGE", "PRESSURE_CASES",
           "PRESSURE_MOMENTS_NM", "MomentPressure", "StageData", "collect_data", "rom_case"]



#: The pressure targets of the ``disc`` stage, in the order of the residual table.
PRESSURE_CASES = ("compression_2000N_nucleus_pressure", "unloaded_lying_prone")
#: The moments (N*m) at which the step-wise ROM is fitted (the acceptance moments; the 1 N*m
#: points lie in the neutral zone, whose width the specimens' hysteresis sets).
FIT_MOMENTS_NM = ROM_MOMENTS_NM
#: The moments (N*m) at which the pressure under flexion is fitted.
PRESSURE_MOMENTS_NM = IDP_MOMENTS_NM


@dataclass(frozen=True)
class MomentPressure:
    """A nucleus pressure (MPa) at a moment of a pure-moment ramp (Heuer et al. 2007b)."""

    direction: str
    moment_Nm: float
    value_MPa: float
    source: str


@dataclass(frozen=True)
class StageData:
    """The targets of one stage: ROM points (L4-L5) and nucleus pressure targets."""

    stage: str
    rom: tuple[RomPoint, ...] = ()
    pressures: tuple[PressureTarget, ...] = ()
    moment_pressures: tuple[MomentPressure, ...] = ()
    #: the segment the model is built of and the level whose rotation is compared
    segment: str = "L4-L5"
    level: str = LEVEL
    #: per ROM point: the follower preload (N) held during the moment (empty: none)
    rom_preload_N: tuple[float, ...] = ()
    #: per ROM point: its tolerance (deg; empty: the step-wise acceptance's)
    rom_tolerance_deg: tuple[float, ...] = ()

    @property
    def model_stage(self) -> str:
        """The stage of the model (:data:`L5S1_STAGE` is the intact segment)."""
        return "intact" if self.stage == L5S1_STAGE else self.stage

    def preload_of(self, i: int) -> float:
        """The follower preload (N) of ROM point ``i``."""
        return self.rom_preload_N[i] if self.rom_preload_N else 0.0

    @property
    def empty(self) -> bool:
        """True when the stage has nothing to fit."""
        return not self.rom and not self.pressures and not self.moment_pressures

    @property
    def directions(self) -> list[str]:
        """The directions of the ROM and pressure points, in the order of :data:`DIRECTIONS`."""
        from spinefem.names import DIRECTIONS

        present = {p.direction for p in self.rom} | {p.direction for p in self.moment_pressures}
        return [d for d in DIRECTIONS if d in present]

    def rom_cases(self) -> list[str]:
        """The ROM case names (:func:`rom_case`) of the points, by direction, then preload."""
        from spinefem.names import DIRECTIONS

        out = [(p.direction, self.preload_of(i)) for i, p in enumerate(self.rom)]
        out += [(p.direction, 0.0) for p in self.moment_pressures]
        ordered = sorted(dict.fromkeys(out), key=lambda c: (DIRECTIONS.index(c[0]), c[1]))
        return [rom_case(d, preload) for d, preload in ordered]

    def sources(self) -> list[str]:
        """Sources of the data (for provenance)."""
        out = []
        for s in ([p.source for p in self.rom] + [p.source for p in self.pressures]
                  + [p.source for p in self.moment_pressures]):
            if s not in out:
                out.append(s)
        return out


def rom_case(direction: str, preload_N: float = 0.0) -> str:
    """The name of a ROM case: the direction, with ``+<N>N`` for a follower preload."""
    return direction if preload_N == 0.0 else f"{direction}+{preload_N:g}N"


def parse_rom_case(name: str) -> tuple[str, float]:
    """(direction, preload N) of a ROM case name (:func:`rom_case`)."""
    direction, _, preload = name.partition("+")
    return direction, float(preload[:-1]) if preload else 0.0


def l5s1_data(segment: str = "L5-S1") -> StageData:
    """The intact L5-S1 targets (module docstring): Panjabi 1994 and Guan 2007, tolerance 1 SD.

    ``segment``: the model, ``L5-S1`` or the whole ``L4-S1``.
    """
    from spinefem.io.reference import l5s1_rom

    points = l5s1_rom()
    return StageData(L5S1_STAGE, tuple(p.rom_point() for p in points), segment=segment,
                     level="L5-S1", rom_preload_N=tuple(p.preload_N for p in points),
                     rom_tolerance_deg=tuple(p.sd_deg for p in points))


def _close(m: float, moments: Sequence[float]) -> bool:
    return any(abs(m - x) < 1e-9 for x in moments)


def collect_data(stages: Sequence[str], extra: Sequence[RomPoint] = (), shipped: bool = True,
                 pressures: bool = True, min_moment_Nm: float = 0.0) -> dict[str, StageData]:
    """Targets per stage (module docstring) plus the user's ``extra`` ROM points.

    ROM points below ``min_moment_Nm`` are left out of the user's data (the shipped step-wise
    points are taken at :data:`FIT_MOMENTS_NM`).
    """
    from spinefem.io.experiments import pressure_targets
    from spinefem.io.reference import HEUER_IDP, heuer_pressure, heuer_rom, source_of

    if not 0.0 <= min_moment_Nm <= 50.0:
        raise InputError(f"--min-moment-Nm {min_moment_Nm:g} is out of range [0, 50] N*m")

    out = {}
    ignored = [p for p in extra if p.level != LEVEL]
    if ignored:
        log.warning("calibration: %d data points of level L5-S1 ignored (the L5-S1 stage "
                    "fits the shipped Panjabi 1994 and Guan 2007 data)", len(ignored))
    for stage in stages:
        if stage == L5S1_STAGE:
            out[stage] = l5s1_data() if shipped else StageData(stage, segment="L5-S1",
                                                               level="L5-S1")
            continue
        rom = [p.rom_point() for p in heuer_rom()
               if shipped and p.stage == stage and _close(p.moment_Nm, FIT_MOMENTS_NM)]
        rom += [p for p in extra if p.stage == stage and p.level == LEVEL
                and p.moment_Nm >= min_moment_Nm]
        press: tuple[PressureTarget, ...] = ()
        under_moment: tuple[MomentPressure, ...] = ()
        if pressures and stage == "disc":
            targets = pressure_targets()
            press = tuple(targets[c] for c in PRESSURE_CASES if c in targets)
        if pressures and shipped:
            under_moment = tuple(
                MomentPressure(p.direction, p.moment_Nm, p.idp_MPa, source_of(HEUER_IDP))
                for p in heuer_pressure() if p.stage == stage and p.direction == "flexion"
                and _close(p.moment_Nm, PRESSURE_MOMENTS_NM))
        out[stage] = StageData(stage, tuple(rom), press, under_moment)
    return out
