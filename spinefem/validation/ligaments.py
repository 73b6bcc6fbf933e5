"""The ligaments' physiological checks: curves within Pintar's corridors, forces below failure.

Two acceptance lines of the calibration:

- every ligament curve of the model inside its corridor: at each elongation where Pintar et al.
  1992 (J Biomech 25:1351, Fig. 1) give a mean and SD, the model force within mean +- 2 SD
  (:func:`corridor_rows`);
- no ligament force above its failure force in a physiological load case (:func:`failure_rows`):
  the failure point of Pintar's mean curve, and for the intertransverse ligament, which Pintar did
  not test, Chazal et al. 1985's stiffness times its failure elongation (as tabulated with the
  Pintar 1992 stiffnesses, per level).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

__all__ = ["CorridorRow", "FailureRow", "corridor_rows", "failure_force_N", "failure_rows"]


@dataclass(frozen=True)
class CorridorRow:
    """The model force of one ligament and level at one corridor point."""

    level: str
    ligament: str
    elongation_mm: float
    model_N: float
    lower_N: float
    upper_N: float

    @property
    def inside(self) -> bool:
        """Within the corridor (to 1e-6 N)."""
        return self.lower_N - 1e-6 <= self.model_N <= self.upper_N + 1e-6

    def to_json(self) -> dict[str, Any]:
        """The row as a JSON-ready dict (with ``inside``)."""
        return {**asdict(self), "inside": self.inside}


@dataclass(frozen=True)
class FailureRow:
    """The largest force a ligament reached in a set of load cases, beside its failure force."""

    level: str
    ligament: str
    peak_N: float
    failure_N: float
    case: str

    @property
    def below(self) -> bool:
        """Below the failure force."""
        return self.peak_N <= self.failure_N

    def to_json(self) -> dict[str, Any]:
        """The row as a JSON-ready dict (with ``below``)."""
        return {**asdict(self), "below": self.below}


def corridor_rows(curves: Sequence[dict[str, Any]], sds: float = 2.0) -> list[CorridorRow]:
    """The model curves (:func:`spinefem.measures.ligaments.ligament_curves`) at the corridors."""
    from spinefem.io.reference import pintar_corridors

    corridors = pintar_corridors()
    out = []
    for c in curves:
        corridor = corridors.get(c["ligament"])
        if corridor is None:
            continue
        lo, hi = corridor.band(sds)
        d = np.asarray(c["elongation_mm"], float)
        if d[-1] < corridor.elongation_mm[-1]:
            raise ValueError(f"{c['level']} {c['ligament']}: the curve ends at {d[-1]:g} mm, "
                             f"before the corridor's last point {corridor.elongation_mm[-1]:g} mm")
        f = np.interp(corridor.elongation_mm, d, np.asarray(c["force_N"], float))
        out += [CorridorRow(c["level"], c["ligament"], float(e), float(m), float(a), float(b))
                for e, m, a, b in zip(corridor.elongation_mm, f, lo, hi, strict=True)]
    return out


def failure_force_N(ligament: str, level: str) -> float:
    """The failure force (N) of ``ligament`` at ``level`` (module docstring)."""
    from spinefem.io.reference import pintar_corridors
    from spinefem.mechanics.ligaments import pintar1992_measurements

    corridors = pintar_corridors()
    if ligament in corridors:
        return corridors[ligament].failure_force_N
    stiffness, elongation = pintar1992_measurements()[(ligament, level)]
    return stiffness * elongation


def failure_rows(points: Sequence[dict[str, Any]]) -> list[FailureRow]:
    """Per level and ligament, the peak force of ``points`` against the failure force.

    ``points``: ligament operating points (:func:`spinefem.measures.ligaments.operating_points`:
    ``level, ligament, stage, direction, moment_Nm, force_N``).
    """
    peaks: dict[tuple[str, str], dict[str, Any]] = {}
    for p in points:
        key = (p["level"], p["ligament"])
        if key not in peaks or p["force_N"] > peaks[key]["force_N"]:
            peaks[key] = p
    return [FailureRow(level, name, float(p["force_N"]), failure_force_N(name, level),
                       f"{p.get('stage', '')} {p['direction']} at {p['moment_Nm']:.3g} "
                       "N*m".strip())
            for (level, name), p in sorted(peaks.items())]
