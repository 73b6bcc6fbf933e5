"""Rotation control: the primary rotation of the loaded vertebra prescribed, the moment read.

The rotation theta_k about the direction's test-frame axis is ramped from its current value
by ``peak_deg``; the loaded vertebra's other five dofs and the intermediate vertebrae are free,
and the reaction moment that holds the rotation is reported in each state.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from spinefem.errors import InputError
from spinefem.loading.ramp import free_all, ramp
from spinefem.names import primary_index

if TYPE_CHECKING:
    from spinefem.segment import Segment, State

__all__ = ["rotation"]


def rotation(seg: Segment, direction: str, peak_deg: float, marks: Sequence[float] = (1.0,),
             callback: Callable[[State], None] | None = None) -> list[State]:
    """Prescribed primary rotation (deg) of the loaded vertebra, other dofs free."""
    index, sign = primary_index(direction)
    if peak_deg <= 0:
        raise InputError(f"rotation {peak_deg:g} deg must be > 0")
    free_all(seg)
    body = seg.bodies[seg.loaded_body]
    start = float(seg.coupling.q_by_body[seg.loaded_body][3 + index])
    peak = sign * np.radians(float(peak_deg))

    def apply(lam: float) -> None:
        body.prescribe(3 + index, start + lam * peak)

    return ramp(seg, direction, apply, marks, float(peak_deg), callback)
