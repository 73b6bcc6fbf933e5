"""Load protocols of a segment: pure moments, rotation control, compression, swelling.

Each protocol ramps a load on a :class:`~spinefem.segment.Segment` from its current equilibrium
and reports a :class:`~spinefem.segment.State` per converged increment:

- :mod:`~spinefem.loading.moment`: a pure moment, landing on marks exactly
  (:class:`MomentControl`);
- :mod:`~spinefem.loading.rotation`: a prescribed primary rotation (:func:`rotation`);
- :mod:`~spinefem.loading.compression`: a follower or dead axial force (:func:`compression`);
- :mod:`~spinefem.loading.swelling`: the swelling pre-step (:func:`swell`);
- :mod:`~spinefem.loading.ramp`: what they share (the dof modes, the ramp over marks).
"""

from spinefem.loading.compression import compression
from spinefem.loading.moment import MomentControl
from spinefem.loading.ramp import free_all, free_rotations_except, keep_state, ramp
from spinefem.loading.rotation import rotation
from spinefem.loading.swelling import swell

__all__ = ["MomentControl", "compression", "free_all", "free_rotations_except", "keep_state",
           "ramp", "rotation", "swell"]
