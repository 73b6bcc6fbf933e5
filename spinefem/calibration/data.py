"""The data each calibration stage is fitted to: L4-L5 ROM points and nucleus pressure targets.

Shipped data (:mod:`spinefem.io.experiments`): the disc alone (Han et al. 2010) and the intact
segment (Yamamoto et al. 1989), and at the ``disc`` stage the nucleus pressures under a 2000 N
follower load (Adams et al. 1996) and unloaded after the swelling pre-step (Wilke et al. 1999).
The user's ROM points (``calibrate --data``) are added to the stage they name. Only level
:data:`spinefem.validation.acceptance.LEVEL` is fitted: L5-S1 shares the disc materials and
ligament scales of L4-L5, and its data is ignored.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

from spinefem.errors import InputError
from spinefem.io.experiments import PressureTarget, RomPoint
from spinefem.validation.acceptance import LEVEL

log = logging.getLogger(__name__)

__all__ = ["PRESSURE_CASES", "StageData", "collect_data"]

#: The pressure targets of the ``disc`` stage, in the order of the residual table.
PRESSURE_CASES = ("compression_2000N_nucleus_pressure", "unloaded_lying_prone")


@dataclass(frozen=True)
class StageData:
    """The targets of one stage: ROM points (L4-L5) and nucleus pressure targets."""

    stage: str
    rom: tuple[RomPoint, ...] = ()
    pressures: tuple[PressureTarget, ...] = ()

    @property
    def empty(self) -> bool:
        """True when the stage has nothing to fit."""
        return not self.rom and not self.pressures

    @property
    def directions(self) -> list[str]:
        """The directions of the ROM points, in the order of :data:`DIRECTIONS`."""
        from spinefem.names import DIRECTIONS

        present = {p.direction for p in self.rom}
        return [d for d in DIRECTIONS if d in present]

    def sources(self) -> list[str]:
        """Sources of the data (for provenance)."""
        out = []
        for s in [p.source for p in self.rom] + [p.source for p in self.pressures]:
            if s not in out:
                out.append(s)
        return out


def collect_data(stages: Sequence[str], extra: Sequence[RomPoint] = (), shipped: bool = True,
                 pressures: bool = True, min_moment_Nm: float = 0.0) -> dict[str, StageData]:
    """Targets per stage: shipped ROM (disc, intact) plus ``extra``; pressures at ``disc``.

    ROM points below ``min_moment_Nm`` are left out (e.g. 2.5 to fit outside the neutral zone,
    where the relative errors of the small rotations would dominate the objective).
    """
    from spinefem.io.experiments import pressure_targets, shipped_rom

    if not 0.0 <= min_moment_Nm <= 50.0:
        raise InputError(f"--min-moment-Nm {min_moment_Nm:g} is out of range [0, 50] N*m")

    out = {}
    ignored = [p for p in extra if p.level != LEVEL]
    if ignored:
        log.warning("calibration: %d data points of level L5-S1 ignored (only L4-L5 is "
                    "fitted; L5-S1 takes the L4-L5 disc and ligament parameters)", len(ignored))
    for stage in stages:
        rom = [p for p in (shipped_rom(stage) if shipped else []) if p.level == LEVEL]
        rom += [p for p in extra if p.stage == stage and p.level == LEVEL]
        rom = [p for p in rom if p.moment_Nm >= min_moment_Nm]
        press: tuple[PressureTarget, ...] = ()
        if pressures and stage == "disc":
            targets = pressure_targets()
            press = tuple(targets[c] for c in PRESSURE_CASES if c in targets)
        out[stage] = StageData(stage, tuple(rom), press)
    return out
