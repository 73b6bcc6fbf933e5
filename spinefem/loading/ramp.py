"""What the load protocols share: the body dof modes, a ramp landing on marks, the states.

A protocol ramps a load factor lambda (0 -> 1) along a load path ``apply(lambda)`` from the
current equilibrium, with the caudal-most vertebra fixed and every other body free unless the
protocol prescribes or loads a dof. Each converged increment is reported as a
:class:`~spinefem.segment.State`, appended to :attr:`~spinefem.segment.Segment.states` and passed
to the caller's callback.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from spinefem.mechanics.solver import IncrementRecord
    from spinefem.segment import Segment, State

__all__ = ["free_all", "free_rotations_except", "keep_state", "ramp"]


def free_all(seg: Segment) -> None:
    """Fix the caudal-most vertebra; free every dof of the other bodies."""
    for name, body in seg.bodies.items():
        if name == seg.fixed_body:
            body.fix()
        else:
            body.free()


def free_rotations_except(seg: Segment, k: int) -> None:
    """Free the loaded body's other rotation dofs; prescribe k at its current value.

    The same equilibrium when the moment on k was the reaction.
    """
    body = seg.bodies[seg.loaded_body]
    body.prescribe(k, float(seg.coupling.q_by_body[seg.loaded_body][k]))
    body.free([j for j in (3, 4, 5) if j != k])


def keep_state(seg: Segment, out: list[State], step: str, rec: IncrementRecord, load: float,
               callback: Callable[[State], None] | None) -> State:
    """Report the converged increment ``rec`` of ``step`` at ``load``.

    The state is appended to ``out`` and to ``seg.states``, then passed to ``callback``.
    """
    state = seg.state(step, rec, load)
    out.append(state)
    seg.states.append(state)
    if callback is not None:
        callback(state)
    return state


def ramp(seg: Segment, step: str, apply: Callable[[float], None], marks: Sequence[float],
         scale: float, callback: Callable[[State], None] | None, start: float = 0.0,
         initial_increment: float | None = None) -> list[State]:
    """Ramp lambda ``start`` -> 1 landing on ``marks``; one State per converged increment.

    A state's load is lambda * ``scale``; the increments are labelled ``step``.
    """
    solver = seg.solver
    solver.load_factor = float(start)
    out: list[State] = []

    def record(rec: IncrementRecord) -> None:
        keep_state(seg, out, step, rec, rec.load_factor * scale, callback)

    with seg.timer(step):
        for mark in sorted(set(float(m) for m in marks) | {1.0}):
            if mark > solver.load_factor + 1e-12:
                solver.solve_path(apply, end=mark, callback=record, control=step,
                                  initial_increment=initial_increment)
    return out
