"""The objective of a calibration stage, from the model's misses in units of their tolerance.

Each residual is the model's miss divided by the tolerance of the acceptance line it is judged
by (:mod:`spinefem.validation.acceptance`), so that |r| <= 1 is a met target and ROM points and
pressures weigh alike::

    r_rom = (phi_model(M) - phi) / max(0.5 deg, 0.25 phi)
    r_p   = (p_model - p) / max(0.05 MPa, 0.30 p)

    f = (1/N_rom) sum r_rom^2 + w_p (1/N_p) sum r_p^2

(``norm="max"``, ``--objective max``: the largest squared residual of each sum instead of the
mean, so that the worst point is what the fit lowers; ``norm="excess"``, ``--objective
excess``: the mean of max(r^2, 1) - 1, what the points outside their tolerance exceed it by,
plus ``EXCESS_TIE`` times the mean r^2, so that the fit counts the misses as the acceptance
does and, among fits that meet the same points, prefers the one nearer the medians) over every
ROM point of the stage and the nucleus pressure targets: under flexion moments (read along the
flexion ramp), under a 2000 N follower load (``compression_2000N_nucleus_pressure``) and
unloaded after the swelling pre-step (``unloaded_lying_prone``). A model value that is not
finite counts as a residual of 10; each squared residual is capped at 100. The residual table
also gives the relative error.

A ROM point with its own tolerance (the L5-S1 data: one standard deviation) is judged by that.
The model rotation at a target moment is read from the rotation-control curve of its direction
by :func:`extrapolated_rotation_at`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from spinefem.errors import InputError
from spinefem.validation.stepwise import IDP_ABS_MPA, IDP_REL, ROM_ABS_DEG, ROM_REL

from .data import PRESSURE_CASES, StageData, rom_case
from .forward import computed_case

__all__ = ["NORMS", "PRESSURE_TOLERANCE", "ROM_TOLERANCE", "extrapolated_rotation_at",
           "objective", "tolerance_of"]

#: Tolerance of a ROM point: (absolute deg, relative) -> max of the two (the step-wise
#: acceptance's, :mod:`spinefem.validation.stepwise`).
ROM_TOLERANCE = (ROM_ABS_DEG, ROM_REL)
#: Tolerance of a pressure: (absolute MPa, relative) -> max of the two.
PRESSURE_TOLERANCE = (IDP_ABS_MPA, IDP_REL)


def tolerance_of(value: float, tolerance: tuple[float, float]) -> float:
    """max(absolute, relative |value|) of a ``tolerance`` pair."""
    return max(tolerance[0], tolerance[1] * abs(value))


def _residual(model: float, experiment: float, tolerance: tuple[float, float]
              ) -> tuple[float, float]:
    """(residual in tolerances, relative error) of a model value; 10 where not finite."""
    if not math.isfinite(model):
        return 10.0, float("nan")
    rel = (model - experiment) / experiment if experiment else float("nan")
    return (model - experiment) / tolerance_of(experiment, tolerance), rel

#: How the squared relative errors of a stage are combined: their mean (least squares), or their
#: maximum (minimax: the worst point, as acceptance tests such as "every direction within 20 %"
#: judge a fit), or their excess over the tolerances (the misses, as a count of points within
#: tolerance judges a fit).
NORMS = ("mean", "max", "excess")
#: weight of the least-squares term in ``norm="excess"``: it only orders fits whose misses
#: beyond the tolerances are alike (a point at 1.1 tolerances outweighs ten at the median's 0.3)
EXCESS_TIE = 0.01


def _excess(squares: Sequence[float]) -> float:
    """The ``excess`` combination of squared residuals (module docstring)."""
    sq = np.asarray(squares, dtype=float)
    return float(np.mean(np.maximum(sq, 1.0) - 1.0) + EXCESS_TIE * np.mean(sq))


def extrapolated_rotation_at(moments: Sequence[float], rotations: Sequence[float],
                             m: float, start: float = 0.0) -> float:
    """Rotation at moment ``m``: interpolated, linearly extrapolated beyond the last point.

    The curve starts at (0, ``start``) and keeps only the points where the moment rises above every
    earlier one. Beyond the last point the rotation is extrapolated along the last two points:
    a rotation-control run stops at the first increment past the largest target moment and may
    end short of it, where the objective still needs a value. This is what sets it apart from
    :func:`spinefem.measures.rom.rotation_at`, which reads the curves of the ROM studies (moments
    by magnitude, sorted, all points kept, NaN outside the curve).
    """
    mm = np.concatenate([[0.0], np.asarray(moments, float)])
    rr = np.concatenate([[start], np.asarray(rotations, float)])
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
    combines: dict[str, Callable[[list[float]], Any]] = {"mean": np.mean, "max": np.max,
                                                         "excess": _excess}
    combine = combines[norm]
    by_case = {r["case"]: r for r in results}
    rows: list[dict[str, Any]] = []
    rom_sq, p_sq = [], []

    def add(kind: str, direction: str, moment: float | None, exp: float, model: float,
            tol: tuple[float, float], source: str, **extra: Any) -> float:
        model += offsets[len(rows)] if offsets is not None else 0.0
        r, rel = _residual(model, exp, tol)
        rows.append({"kind": kind, "direction": direction, "moment_Nm": moment,
                     "experiment": exp, **extra, "model": model, "residual": r,
                     "relative_error": rel, "source": source})
        return min(r * r, 100.0)

    for i, p in enumerate(data.rom):
        case = rom_case(p.direction, data.preload_of(i))
        res = by_case[f"rom:{computed_case(case, one_side)}"]
        model = extrapolated_rotation_at(res.get("moment_Nm", []), res.get("rotation_deg", []),
                                         p.moment_Nm)
        tol = (data.rom_tolerance_deg[i], 0.0) if data.rom_tolerance_deg else ROM_TOLERANCE
        extra: dict[str, float] = {"preload_N": data.preload_of(i)} if data.preload_of(i) else {}
        if data.rom_tolerance_deg:
            extra["sd_deg"] = data.rom_tolerance_deg[i]
        rom_sq.append(add("rom", p.direction, p.moment_Nm, p.rotation_deg, model, tol,
                          p.source, **extra))
    for q in data.moment_pressures:
        res = by_case[f"rom:{computed_case(q.direction, one_side)}"]
        curve = [(m, v) for m, v in zip(res.get("moment_Nm", []), res.get("idp_MPa", []),
                                        strict=True) if v is not None]
        unloaded = res.get("unloaded_idp_MPa")
        model = (extrapolated_rotation_at([c[0] for c in curve], [c[1] for c in curve],
                                          q.moment_Nm, start=unloaded or curve[0][1])
                 if curve else float("nan"))
        p_sq.append(add("pressure", q.direction, q.moment_Nm, q.value_MPa, model,
                        PRESSURE_TOLERANCE, q.source))
    for t in data.pressures:
        res = by_case["pressure"]
        key = "compression_idp_MPa" if t.case == PRESSURE_CASES[0] else "unloaded_idp_MPa"
        value = res.get(key)
        model = float("nan") if value is None else float(value)
        p_sq.append(add("pressure", t.case, None, t.value_MPa, model, PRESSURE_TOLERANCE,
                        t.source, sd=t.sd_MPa))
    f = (float(combine(rom_sq)) if rom_sq else 0.0) + \
        (pressure_weight * float(combine(p_sq)) if p_sq else 0.0)
    return f, rows
