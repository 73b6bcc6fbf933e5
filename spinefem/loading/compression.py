"""Axial compression of the segment: a follower or a dead load on the loaded vertebra.

A follower load (:class:`~spinefem.mechanics.bodies.FollowerForce`, one per level) acts along
the line through the body centres of the level's vertebrae and turns with them; a dead load acts
along -z of the test frame. The magnitude is ramped from the current one by ``force_N``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from spinefem.errors import InputError
from spinefem.loading.ramp import free_all, ramp

if TYPE_CHECKING:
    from spinefem.segment import Segment, State

__all__ = ["compression"]


def compression(seg: Segment, force_N: float, follower: bool = True,
                marks: Sequence[float] = (1.0,),
                callback: Callable[[State], None] | None = None,
                resume: dict[str, Any] | None = None) -> list[State]:
    """Axial compression (N) of ``seg``: follower or dead load on the loaded vertebra.

    On entry ``seg.progress`` is set to what the rest of the ramp depends on besides the state
    (``step``, ``base_N``: the follower magnitudes the ramp started from). A ramp interrupted
    after a mark continues identically from the state saved there with ``resume`` = that
    ``progress`` plus the ``load_factor`` of the saved state: the marks up to it are skipped.
    """
    if force_N < 0:
        raise InputError(f"--force-N {force_N:g} must be >= 0")
    free_all(seg)
    body = seg.bodies[seg.loaded_body]
    base = [f.magnitude for f in seg.followers]
    start = 0.0
    if resume is not None:
        if resume.get("step") != "compression":
            raise InputError(f"cannot resume a compression from a state of "
                             f"{resume.get('step')!r}")
        base = [float(b) for b in resume["base_N"]]
        start = float(resume["load_factor"])
    dead = body.force.copy()
    seg.progress = {"step": "compression", "base_N": list(base)}

    def apply(lam: float) -> None:
        if follower:
            for f, b in zip(seg.followers, base, strict=True):
                f.magnitude = b + lam * force_N
        else:
            body.load("uz", dead[2] - lam * force_N)

    return ramp(seg, "compression", apply, marks, float(force_N), callback, start=start)
