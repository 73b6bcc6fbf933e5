"""The objective of a calibration stage, from the relative errors of the model values.

From the residuals r_i (relative errors)::

    f = (1/N_rom) sum_i ((phi_model(M_i) - phi_i) / phi_i)^2
        + w_p (1/N_p) sum_j ((p_model,j - p_j) / p_j)^2

(``norm="max"``, ``--objective max``: the largest squared error of each sum instead of the
mean, so that the worst point is what the fit lowers) over every ROM point of the stage and,
where given, the nucleus pressure targets (``compression_2000N_nucleus_pressure``: follower load
of 2000 N; ``unloaded_lying_prone``: after the swelling pre-step). A model value that is not
finite counts as a relative error of 10; each squared error is capped at 100.

The model rotation at a target moment is read from the rotation-control curve of its direction
by :func:`extrapolated_rotation_at`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from spinefem.errors import InputError

from .data import PRESSURE_CASES, StageData
from .forward import computed_direction

__all__ = ["NORMS", "extrapolated_rotation_at", "objective"]

#: How the squared relative errors of a stage are combined: their mean (least squares), or their
#: maximum (minimax: the worst point, as acceptance tests such as "every direction within 20 %"
#: judge a fit).
NORMS = ("mean", "max")


def extrapolated_rotation_at(moments: Sequence[float], rotations: Sequence[float],
                             m: float) -> float:
    """Rotation at moment ``m``: interpolated, linearly extrapolated beyond the last point.

    The curve starts at (0, 0) and keeps only the points where the moment rises above every
    earlier one. Beyond the last point the rotation is extrapolated along the last two points:
    a rotation-control run stops at the first increment past the largest target moment and may
    end short of it, where the objective still needs a value. This is what sets it apart from
    :func:`spinefem.measures.rom.rotation_at`, which reads the curves of the ROM studies (moments
    by magnitude, sorted, all points kept, NaN outside the curve).
    """
    mm = np.concatenate([[0.0], np.asarray(moments, float)])
    rr = np.concatenate([[0.0], np.asarray(rotations, float)])
    # keep the monotone part of the curve
    keep = np.concatenate([[True], np.diff(np.maximum.accumulate(mm)) > 0])
    mm, rr = mm[keep], rr[keep]
    if m <= mm[-1]:
        return float(np.interp(m, mm, rr))
    if mm.size < 2:
        return float("nan")
    slope = (rr[-1] - rr[-2]) / max(mm[-1] - mm[-2], 1e-12)
    return float(rr[-1] + slope * (m - mm[-1]))


def objective(results: Sequence[dict[str, Any]], data: StageData, pressure_weight: float = 1.0,
              one_side: bool = False, offsets: Sequence[float] | None = None,
              norm: str = "mean") -> tuple[float, list[dict[str, Any]]]:
    """The stage objective (module docstring) and the table of residuals.

    ``offsets``: additive corrections of the model values, one per row (ROM points, then
    pressures), as in output space mapping: coarse model + (fine - coarse) at the last fine point.
    ``norm``: one of :data:`NORMS`, applied to the ROM and the pressure terms separately.
    """
    if norm not in NORMS:
        raise InputError(f"--objective {norm!r} is not one of {', '.join(NORMS)}")
    combine: Callable[[list[float]], Any] = np.mean
    if norm != "mean":
        combine = np.max
    by_case = {r["case"]: r for r in results}
    rows: list[dict[str, Any]] = []
    rom_sq, p_sq = [], []
    for p in data.rom:
        res = by_case[f"rom:{computed_direction(p.direction, one_side)}"]
        model = extrapolated_rotation_at(res.get("moment_Nm", []), res.get("rotation_deg", []),
                                         p.moment_Nm)
        model += offsets[len(rows)] if offsets is not None else 0.0
        r = (model - p.rotation_deg) / p.rotation_deg if math.isfinite(model) else 10.0
        rom_sq.append(min(r * r, 100.0))
        rows.append({"kind": "rom", "direction": p.direction, "moment_Nm": p.moment_Nm,
                     "experiment": p.rotation_deg, "model": model, "relative_error": r,
                     "source": p.source})
    for t in data.pressures:
        res = by_case["pressure"]
        key = "compression_idp_MPa" if t.case == PRESSURE_CASES[0] else "unloaded_idp_MPa"
        value = res.get(key)
        model = float("nan") if value is None else float(value)
        model += offsets[len(rows)] if offsets is not None else 0.0
        r = (model - t.value_MPa) / t.value_MPa if math.isfinite(model) else 10.0
        p_sq.append(min(r * r, 100.0))
        rows.append({"kind": "pressure", "direction": t.case, "moment_Nm": None,
                     "experiment": t.value_MPa, "sd": t.sd_MPa, "model": model,
                     "relative_error": r, "source": t.source})
    f = (float(combine(rom_sq)) if rom_sq else 0.0) + \
        (pressure_weight * float(combine(p_sq)) if p_sq else 0.0)
    return f, rows
