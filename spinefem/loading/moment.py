"""A pure moment about a test-frame axis on the loaded vertebra, landing on marks exactly.

The moment-rotation curve of a disc has a neutral zone: about the reference state the annulus
fibres are slack and the tangent stiffness is near zero, then it rises steeply as fibres are
recruited. Newton under a prescribed moment from rest overshoots there (the full step predicts
large shear translations) and crawls, while a prescribed rotation converges in a few iterations.
:class:`MomentControl` therefore follows the path in four parts:

1. *Rotation ramp to the first mark* (:meth:`MomentControl.rotation_control`): the primary
   rotation theta_k of the loaded vertebra is prescribed, its other five dofs free, and ramped in
   adaptive increments until the reaction moment about the axis passes the mark m. Each increment
   is shortened to aim at ``AIM_MARGIN`` above m, from the secant of the last two states below
   it; the first increment comes from the chord stiffness across the mark below (on a
   stiffening curve it overestimates the rotation still needed, so a mark is usually crossed in
   one increment).
2. *Release to the pure moment* (:meth:`MomentControl.release`): the spatial moment on the
   loaded vertebra is ramped from the reaction that holds the crossing state (with the off-axis
   components the prescribed rotation left) to m about the axis, every rotation dof loaded. The
   first increment starts from the interpolation between the two states that bracket m when
   that is closer to equilibrium. Coming down a stiffening curve, Newton approaches from the
   stiff side and converges in a few iterations. Should it fail, the rotation that gives m is
   approached by regula falsi on the bracket (to a relative ``tolerance``) and the release is
   repeated from there.
3. *Moment ramp from mark to mark* (:meth:`MomentControl.moment_ramp`): past the neutral zone
   each later mark is reached under moment control from the pure-moment state of the mark below,
   every rotation dof loaded, the moment about the axis ramped in adaptive increments.
4. *Fallback* (:meth:`MomentControl.moment_control`): should the moment ramp fail, the path goes
   on from its last converged state in rotation control, as to the first mark.

Setting ``MOMENT_CONTROL_ABOVE_MARK = False`` reaches every mark by parts 1 and 2.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, overload

import numpy as np

from spinefem.errors import ConvergenceError, InputError
from spinefem.loading.ramp import free_all, free_rotations_except, keep_state
from spinefem.names import primary_index

if TYPE_CHECKING:
    from spinefem.mechanics.solver import IncrementRecord
    from spinefem.segment import Segment, State

log = logging.getLogger(__name__)

__all__ = ["AIM_MARGIN", "MOMENT_CONTROL_ABOVE_MARK", "MomentControl"]

#: a rotation ramp towards a mark aims at this much above the mark's moment (relative)
AIM_MARGIN = 0.02
#: each mark above the first is reached by moment control from the mark below
MOMENT_CONTROL_ABOVE_MARK = True
#: the primary rotation (rad) from the start of the ramp beyond which a mark counts as unreached
MAX_ROTATION = np.radians(45.0)
#: bounds (rad) of the first rotation increment towards a mark
MIN_STEP, MAX_STEP = np.radians(0.5), np.radians(10.0)


class _Crossing:
    """A rotation ramp towards one mark: the states below its moment and the first one past it.

    ``below``: (theta_k, moment) of the ramp's base and of every converged increment below the
    mark; ``crossed``: that of the first increment at or past it; ``below_z``: the reduced
    unknowns of ``below[-1]``.
    """

    def __init__(self, control: MomentControl, target: float, base: float,
                 base_moment: float) -> None:
        self.control = control
        self.target = target
        self.below: list[tuple[float, float]] = [(base, base_moment)]
        self.crossed: list[tuple[float, float]] = []
        self.below_z = control.solver.z.copy()
        self.remaining = 0.0

    def record(self, rec: IncrementRecord) -> None:
        """Keep an increment below the mark as a state; note the first one past it."""
        c = self.control
        m = c.measured(rec)
        if m < self.target:
            self.below.append((c.theta(), m))
            c.solver.z.copy(self.below_z)
            c.keep(rec, m)
        else:
            self.crossed.append((c.theta(), m))

    def stop(self, rec: IncrementRecord) -> bool:
        """The ramp ends at the first increment past the mark."""
        return bool(self.crossed)

    def aim(self, lam: float, dlam: float) -> float:
        """The increment that should just cross the mark.

        From the secant of the last two states below it: on a stiffening curve the secant
        underestimates the stiffness ahead, so the mark is crossed, by little (a short release).
        """
        if len(self.below) < 2:
            return dlam
        (t1, m1), (t2, m2) = self.below[-2], self.below[-1]
        if m2 <= m1 or t1 == t2:
            return dlam
        need = (self.target * (1 + AIM_MARGIN) - m2) * abs(t2 - t1) / (m2 - m1)
        return need / abs(self.remaining)

    def interpolation(self) -> Any:
        """The change of z from the crossing state to the interpolated state at the mark.

        Linear in the moment between ``below[-1]`` and ``crossed[0]``; frees ``below_z``.
        """
        (_, ma), (_, mb) = self.below[-1], self.crossed[0]
        dz = self.below_z.copy()
        dz.axpy(-1.0, self.control.solver.z)
        dz.scale((mb - self.target) / (mb - ma) if mb > ma else 0.0)
        self.below_z.destroy()
        return dz


class MomentControl:
    """A pure moment (N*m) about the direction's test-frame axis on ``seg``'s loaded vertebra.

    See the module docstring for the algorithm. :meth:`run` ramps to ``peak_Nm`` and returns the
    states: the converged increments below each mark (rotation- or moment-controlled) and the
    pure-moment state at it. ``marks``: fractions of the peak (1 is always one); ``tolerance``:
    the relative moment error of the regula falsi fallback of a release; ``resume``: the
    :attr:`~spinefem.segment.Segment.progress` saved at a mark, to go on from that mark's state.
    """

    def __init__(self, seg: Segment, direction: str, peak_Nm: float,
                 marks: Sequence[float] = (1.0,),
                 callback: Callable[[State], None] | None = None,
                 tolerance: float = 0.02, resume: dict[str, Any] | None = None) -> None:
        self.index, self.sign = primary_index(direction)
        if peak_Nm <= 0:
            raise InputError(f"--moment-Nm {peak_Nm:g} must be > 0")
        #: the moments (N*m) of the marks, ascending
        self.targets = [m * float(peak_Nm)
                        for m in sorted({float(m) for m in marks if 0 < m <= 1} | {1.0})]
        self.seg = seg
        self.direction = direction
        self.callback = callback
        self.tolerance = tolerance
        self.resume = resume
        self.body = seg.bodies[seg.loaded_body]
        self.solver = seg.solver
        self.k = 3 + self.index
        #: the states of this ramp
        self.states: list[State] = []
        #: theta_k at the start of the whole ramp (rad), the first rotation increment (rad) and
        #: the moment (N*m) of the mark the ramp goes on from
        self.theta_origin = 0.0
        self.step = MIN_STEP
        self.done = -np.inf

    # ------------------------------------------------------------------ measurements
    def theta(self) -> float:
        """The primary rotation theta_k of the loaded vertebra (rad)."""
        return float(self.seg.coupling.q_by_body[self.seg.loaded_body][self.k])

    def measured(self, rec: IncrementRecord) -> float:
        """The reaction moment about the axis at ``rec`` (N*m, positive in the direction)."""
        return self.sign * float(rec.reaction_moments[self.seg.loaded_body][self.index]) / 1000.0

    def keep(self, rec: IncrementRecord, moment: float) -> None:
        """Report the converged increment ``rec`` as a state at ``moment`` (N*m)."""
        keep_state(self.seg, self.states, self.direction, rec, moment, self.callback)

    @overload
    def last_moment(self, default: float) -> float: ...
    @overload
    def last_moment(self, default: None) -> float | None: ...

    def last_moment(self, default: float | None) -> float | None:
        """The moment of the last state kept, else of the mark resumed from, else ``default``."""
        if self.states:
            return self.states[-1].load
        return self.done if np.isfinite(self.done) else default

    # ------------------------------------------------------------------ load paths
    def about_axis(self, moment_Nm: float) -> np.ndarray:
        """The spatial moment (N*mm) of ``moment_Nm`` about the direction's axis."""
        M = np.zeros(3)
        M[self.index] = self.sign * 1000.0 * moment_Nm
        return M

    def moment_load(self, M0: np.ndarray, M1: np.ndarray) -> Callable[[float], None]:
        """The load path lam -> spatial moment M0 + lam (M1 - M0), every rotation dof loaded."""
        body = self.body

        def apply(lam: float) -> None:
            M = M0 + lam * (M1 - M0)
            for i in range(3):
                body.load(3 + i, float(M[i]))
        return apply

    def solve_to(self, value: float) -> IncrementRecord:
        """Prescribe theta_k = value from the current state (one adaptive ramp)."""
        body, k = self.body, self.k
        start = self.theta()
        body.prescribe(k, start)
        recs = self.solver.solve_path(
            lambda lam: body.prescribe(k, start + lam * (value - start)),
            start=0.0, end=1.0, control="rotation", initial_increment=1.0, max_increment=1.0)
        return recs[-1]

    def closer_to_equilibrium(self, dz: Any, load: Callable[[], None]) -> bool:
        """Return whether z + dz is closer to equilibrium under ``load`` than z.

        By the residual norms: an interpolation across a wide bracket can be farther from it
        than the crossing state.
        """
        c = self.seg.coupling
        solver = self.solver
        load()
        c.refresh_constraints()
        r = c.create_vector()
        c.residual(solver.z, r)
        here = r.norm()
        z = solver.z.copy()
        z.axpy(1.0, dz)
        c.residual(z, r)
        there = r.norm()
        solver.restore()  # w back at the current state
        return there < here

    def release(self, target: float, predictor: Any = None) -> IncrementRecord:
        """Ramp the spatial moment from the current reaction to ``target`` (N*m).

        From the reaction that holds the current (rotation-controlled) state to the pure moment
        about the axis, every rotation dof loaded; adaptive, so it can cut back. ``predictor``:
        the change of z expected over the whole release (the first increment's secant
        predictor), used when it is closer to equilibrium than the current state.
        """
        apply = self.moment_load(self.seg.coupling.reactions()[self.seg.loaded_body][1].copy(),
                                 self.about_axis(target))
        if predictor is not None and not self.closer_to_equilibrium(predictor,
                                                                    lambda: apply(1.0)):
            predictor = None
        apply(0.0)
        recs = self.solver.solve_path(apply, start=0.0, end=1.0, control="moment",
                                      initial_increment=1.0, max_increment=1.0,
                                      first_predictor=None if predictor is None
                                      else (predictor, 1.0))
        return recs[-1]

    def moment_ramp(self, source: float, target: float) -> IncrementRecord:
        """Pure moment about the axis ramped from the mark ``source`` to ``target`` (N*m).

        From the pure-moment equilibrium at ``source``, every rotation dof loaded; adaptive (a
        cut-back's converged increments are kept as states). Raises ConvergenceError with the
        state of the last converged increment kept.
        """
        apply = self.moment_load(self.about_axis(source), self.about_axis(target))

        def between(rec: IncrementRecord) -> None:
            if rec.load_factor < 1.0 - 1e-12:
                self.keep(rec, source + rec.load_factor * (target - source))

        apply(0.0)
        recs = self.solver.solve_path(apply, start=0.0, end=1.0, control="moment",
                                      initial_increment=1.0, max_increment=1.0, callback=between)
        return recs[-1]

    # ------------------------------------------------------------------ one mark
    def moment_control(self, source: float, target: float) -> bool:
        """Reach the mark ``target`` by :meth:`moment_ramp` from ``source``; False if it failed.

        After a failure the model is back at the last converged state, theta_k prescribed there
        and the other rotation dofs free (the fallback to rotation control).
        """
        try:
            rec = self.moment_ramp(source, target)
        except ConvergenceError as exc:
            if self.seg.comm.rank == 0:
                log.info("%s: moment control from %g to %g N*m failed (%s); "
                         "rotation control from %g N*m", self.direction, source, target,
                         exc, self.states[-1].load if self.states else source)
            free_rotations_except(self.seg, self.k)
            self.solver.restore()
            return False
        self.reached(rec, target)
        return True

    def rotation_ramp(self, target: float) -> _Crossing:
        """Ramp theta_k from the current state until the reaction moment passes ``target``.

        Raises ConvergenceError if the rotation reaches :data:`MAX_ROTATION` from the start of
        the whole ramp first.
        """
        body, k = self.body, self.k
        base = self.theta()
        body.prescribe(k, base)
        crossing = _Crossing(self, target, base, self.last_moment(0.0))
        remaining = self.sign * MAX_ROTATION - (base - self.theta_origin)
        if self.sign * remaining <= 0:
            raise ConvergenceError(f"{self.direction}: the rotation reached 45 deg before "
                                   f"{target:g} N*m")
        crossing.remaining = remaining
        self.solver.solve_path(lambda lam: body.prescribe(k, base + lam * remaining),
                               start=0.0, end=1.0, control="rotation",
                               initial_increment=min(1.0, self.step / abs(remaining)),
                               callback=crossing.record, stop=crossing.stop,
                               limit_increment=crossing.aim)
        if not crossing.crossed:
            raise ConvergenceError(f"{self.direction}: the rotation reached 45 deg before "
                                   f"{target:g} N*m")
        return crossing

    def next_step(self, target: float, crossing: _Crossing) -> None:
        """The first rotation increment towards the mark after ``target``.

        The chord stiffness across this mark, which on a stiffening curve overestimates the
        rotation still needed, so the next mark is usually crossed in one increment.
        """
        (ta, ma), (tb, mb) = crossing.below[-1], crossing.crossed[0]
        following = [t for t in self.targets if t > target]
        if following and mb > ma:
            chord = (mb - ma) / abs(tb - ta)
            self.step = float(np.clip((following[0] - target) / chord, MIN_STEP, MAX_STEP))
        else:
            self.step = max(MIN_STEP, abs(tb - ta))

    def regula_falsi(self, target: float, crossing: _Crossing) -> None:
        """Approach the rotation that gives ``target`` by regula falsi on the bracket.

        From the crossing state under rotation control, to a relative ``tolerance`` of the
        moment (at most 12 rotation solves).
        """
        (ta, ma), (tb, mb) = crossing.below[-1], crossing.crossed[0]
        self.body.prescribe(self.k, tb)
        free_rotations_except(self.seg, self.k)
        self.solver.restore()
        tolerance = self.tolerance
        for _ in range(12):
            if abs(mb - target) <= tolerance * target or abs(tb - ta) < 1e-12:
                break
            t_new = ta + (target - ma) * (tb - ta) / (mb - ma)
            m_new = self.measured(self.solve_to(t_new))
            if m_new < target:
                ta, ma = t_new, m_new
            else:
                tb, mb = t_new, m_new
            if abs(m_new - target) <= tolerance * target:
                break

    def rotation_control(self, target: float) -> IncrementRecord:
        """Reach the mark ``target`` by a rotation ramp across it and a release to it.

        Returns the increment of the pure-moment state at the mark.
        """
        crossing = self.rotation_ramp(target)
        self.next_step(target, crossing)
        dz = crossing.interpolation()
        try:
            # down from the crossing: on a stiffening curve Newton approaches the target from
            # the stiff side
            return self.release(target, dz)
        except ConvergenceError as exc:
            if self.seg.comm.rank == 0:
                log.info("%s: release to %g N*m from %g N*m failed (%s); regula falsi",
                         self.direction, target, crossing.crossed[0][1], exc)
            self.regula_falsi(target, crossing)
            return self.release(target)

    def reached(self, rec: IncrementRecord, target: float) -> None:
        """The mark ``target`` is reached at ``rec``: what a resume needs, then the state."""
        self.seg.progress = {"direction": self.direction, "moment_Nm": target,
                             "mark_index": self.targets.index(target),
                             "step_rad": float(self.step), "theta_origin": self.theta_origin}
        self.keep(rec, target)

    # ------------------------------------------------------------------ the ramp
    def start(self) -> None:
        """Free the bodies and set where the ramp starts: from rest or from a resumed mark."""
        free_all(self.seg)
        self.theta_origin = self.theta()
        self.step = MIN_STEP
        self.done = -np.inf
        resume = self.resume
        if resume is not None:
            if resume.get("direction") != self.direction:
                raise InputError(f"cannot resume {self.direction} from a state of "
                                 f"{resume.get('direction')!r}")
            self.theta_origin = float(resume["theta_origin"])
            self.step = float(resume["step_rad"])
            self.done = float(resume["moment_Nm"])

    def run(self) -> list[State]:
        """Ramp to the peak through every mark; the states of the ramp."""
        seg = self.seg
        self.start()
        seg.progress = {}
        with seg.timer(self.direction):
            for target in self.targets:
                if target <= self.done * (1 + 1e-12):
                    continue
                # the moment of the mark below this one (kept, or resumed from), if any
                source = self.last_moment(None)
                if source is not None and MOMENT_CONTROL_ABOVE_MARK:
                    if self.moment_control(source, target):
                        continue
                else:
                    free_rotations_except(seg, self.k)
                self.reached(self.rotation_control(target), target)
        return self.states
