"""The swelling pre-step: the nucleus swelling temperature ramped, every body but one free.

The nucleus is pre-stressed by an isotropic swelling stretch g = 1 + alpha dT (a thermal
analogue, dT in degC; :mod:`spinefem.forms.mixed`); the equilibrium it reaches with no external
load is the neutral position the level rotations are measured from. The ligament pre-tensions
(negative slacks, e.g. the ligamentum flavum's) ramp with the swelling: in the reference
configuration they are unbalanced, and applied at once on the soft, unswollen disc their first
Newton step can invert cells (the intact segment on the default mesh then failed to swell).
The equilibrium at the end is the same.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from spinefem.errors import InputError
from spinefem.loading.ramp import free_all, ramp

if TYPE_CHECKING:
    from spinefem.segment import Segment, State

__all__ = ["swell"]


def swell(seg: Segment, dT: float | None = None,
          callback: Callable[[State], None] | None = None) -> list[State]:
    """The swelling pre-step of ``seg``: nucleus dT ramped to ``dT`` (config default).

    Ends by taking the swollen equilibrium as the neutral position of every level.
    """
    dT = seg.config.swelling.dT if dT is None else float(dT)
    if dT < 0:
        raise InputError(f"swelling dT = {dT} must be >= 0 degC")
    free_all(seg)
    swelling = seg.formulation.swelling

    pretensioned = seg.pretensioned

    def apply(lam: float) -> None:
        # dolfinx annotates the Constant.value setter with an array; it takes a scalar
        swelling.value = lam * dT  # type: ignore[assignment]
        if pretensioned:
            seg.set_pretension(lam)

    if pretensioned:
        seg.set_pretension(0.0)
    try:
        states = ramp(seg, "swelling", apply, [1.0], dT, callback,
                      initial_increment=seg.config.swelling.increment)
    finally:
        if pretensioned:
            seg.set_pretension(1.0)
    seg.set_neutral()
    return states
