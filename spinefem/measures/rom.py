"""Moment-rotation curves: the ROM at a moment, the neutral zone, the rom.csv table.

A curve also carries the level's nucleus pressure (MPa, volume average, compression positive) at
each converged increment, NaN where the stage has no nucleus, so that pressure-moment curves
(Heuer et al. 2007b) come from the same ramp.

Neutral zone of an elastic model (no hysteresis): the rotation at which the elastic zone of the
curve, extended linearly, reaches zero moment (the bilinear definition of Smit et al. 1997,
Clin Biomech 12:39). The elastic zone is taken as the converged points with moment >= 50 % of
the peak (to a relative 1e-9, so that a mark at half the peak always counts); a linear
least-squares fit M = k (phi - nz) gives nz >= 0. The flexion-extension neutral zone is the sum
of the flexion and extension values (as experiments report it), and
similarly for both sides of lateral bending and of axial rotation.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["NZ_PAIRS", "ROM_COLUMNS", "RomCurve", "neutral_zone", "rom_table", "rotation_at",
           "summary_rom"]

#: Pairs of directions that form one neutral zone as experiments report it.
NZ_PAIRS = {"flexion_extension": ("flexion", "extension"),
            "lateral_bending": ("lateral_bending_left", "lateral_bending_right"),
            "axial_rotation": ("axial_rotation_left", "axial_rotation_right")}

#: The columns of ``rom.csv`` (``idp_MPa`` empty where the stage has no nucleus).
ROM_COLUMNS = ("level", "direction", "stage", "moment_Nm", "rotation_deg", "coupled_x_deg",
               "coupled_y_deg", "coupled_z_deg", "idp_MPa")


@dataclass
class RomCurve:
    """A moment-rotation curve of one level in one direction (converged increments only)."""

    level: str
    direction: str
    stage: str
    moment_Nm: list[float] = field(default_factory=list)
    rotation_deg: list[float] = field(default_factory=list)
    coupled_deg: list[tuple[float, ...]] = field(default_factory=list)
    #: the level's nucleus pressure (MPa) at each increment, NaN without a nucleus
    idp_MPa: list[float] = field(default_factory=list)

    def add(self, moment_Nm: float, rotation_deg: float,
            coupled_deg: Sequence[float] = (0.0, 0.0, 0.0),
            idp_MPa: float | None = None) -> None:
        """Append a converged increment (``idp_MPa`` None: not known, NaN)."""
        self.moment_Nm.append(float(moment_Nm))
        self.rotation_deg.append(float(rotation_deg))
        self.coupled_deg.append(tuple(float(c) for c in coupled_deg))
        self.idp_MPa.append(float("nan") if idp_MPa is None else float(idp_MPa))

    def idp_at(self, moment_Nm: float) -> float:
        """The nucleus pressure (MPa) at ``moment_Nm``, linear in the recorded increments.

        NaN outside the recorded moments or where the pressure is not known (no nucleus).
        """
        m = np.abs(np.asarray(self.moment_Nm, float))
        p = np.asarray(self.idp_MPa, float)
        keep = np.isfinite(p)
        m, p = m[keep], p[keep]
        if m.size == 0 or moment_Nm < m.min() - 1e-9 or moment_Nm > m.max() + 1e-9:
            return float("nan")
        order = np.argsort(m)
        return float(np.interp(moment_Nm, m[order], p[order]))

    @property
    def rom_deg(self) -> float:
        """Rotation at the peak moment."""
        return self.rotation_deg[int(np.argmax(np.abs(self.moment_Nm)))]


def rotation_at(moments: Sequence[float], rotations: Sequence[float], moment: float) -> float:
    """Rotation at ``moment`` by linear interpolation of a monotone curve (NaN outside)."""
    m = np.concatenate([[0.0], np.abs(np.asarray(moments, float))])
    r = np.concatenate([[0.0], np.asarray(rotations, float)])
    order = np.argsort(m)
    m, r = m[order], r[order]
    if moment < m[0] or moment > m[-1] + 1e-9:
        return float("nan")
    return float(np.interp(moment, m, r))


def neutral_zone(moments: Sequence[float], rotations: Sequence[float]) -> float:
    """Neutral zone (deg) of one branch of a curve, by the bilinear definition above."""
    m = np.abs(np.asarray(moments, float))
    r = np.asarray(rotations, float)
    if m.size < 2:
        return float("nan")
    # a point at exactly half the peak (a ramp's mark) counts whatever its round-off
    mask = m >= 0.5 * m.max() * (1.0 - 1e-9)
    if mask.sum() < 2:
        mask = np.argsort(m)[-2:]
    k, c = np.polyfit(r[mask], m[mask], 1)
    if k <= 0:
        return float("nan")
    return float(max(-c / k, 0.0))


def rom_table(curves: Sequence[RomCurve]) -> tuple[list[str], list[list[object]]]:
    """The rows of ``rom.csv`` (:data:`ROM_COLUMNS`): one per converged increment and level."""
    rows: list[list[object]] = []
    for c in curves:
        idp = c.idp_MPa if len(c.idp_MPa) == len(c.moment_Nm) else \
            [float("nan")] * len(c.moment_Nm)
        for m, r, cp, p in zip(c.moment_Nm, c.rotation_deg, c.coupled_deg, idp, strict=True):
            rows.append([c.level, c.direction, c.stage, m, r, *cp,
                         p if np.isfinite(p) else ""])
    return list(ROM_COLUMNS), rows


def summary_rom(curves: Sequence[RomCurve]) -> tuple[dict[str, dict[str, float]],
                                                     dict[str, dict[str, Any]]]:
    """ROM at the peak and neutral zones, keyed by level then direction (or NZ pair)."""
    rom: dict[str, dict[str, float]] = {}
    nz_branch: dict[str, dict[str, float]] = {}
    for c in curves:
        rom.setdefault(c.level, {})[c.direction] = c.rom_deg
        nz_branch.setdefault(c.level, {})[c.direction] = neutral_zone(c.moment_Nm,
                                                                      c.rotation_deg)
    nz: dict[str, dict[str, Any]] = {}
    for level, branches in nz_branch.items():
        for name, pair in NZ_PAIRS.items():
            present = [abs(branches[d]) for d in pair if d in branches]
            if present:
                nz.setdefault(level, {})[name] = float(sum(present))
        nz[level]["by_direction"] = branches
    return rom, nz
