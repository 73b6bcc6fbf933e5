"""The lumbar segment: discs, rigid vertebrae, ligaments and facets, composed from a config.

A :class:`Segment` builds, for one of the segments ``L4-L5``, ``L5-S1`` or ``L4-S1`` at one stage
of the step-wise protocol:

1. the disc meshes (:func:`spinefem.geometry.build_segment`; the nucleus left out at
   ``annulus_only``), moved rigidly into the *test frame* (below);
2. the materials per cell tag, the fibre field of every annulus (a Laplace radial coordinate per
   disc, fibres at 25-46 deg about that disc's axis) and the mixed u-p formulation;
3. rigid bodies L4, L5, S1 at their body centres, each tied to its disc-vertebra interfaces;
4. the ligaments and facet springs present at that stage, from the landmarks;
5. the finite-rotation coupling and the Newton solver.

Test frame. Loads and rotations are given about the axes of a test frame: the level frame of the
disc for a one-level segment (z along the disc axis, x anterior), and the frame of L4 for
``L4-S1`` (the seed paper loaded the cranial surface of L4). The whole model is built in that
frame, so the load axes are coordinate axes and rotation control can prescribe one rotation
component while the other five dofs stay free. A level's rotation is the rotation of its cranial
vertebra relative to its caudal one, R_rel = R_caudal^T R_cranial, as a rotation vector in that
level's own frame, measured from the neutral (swollen) position of the segment.

Load protocols (:mod:`spinefem.loading`; every ramp starts from the current equilibrium, the
caudal-most vertebra is fixed):

- :meth:`Segment.swell`: the swelling pre-step, dT ramped 0 -> dT with the ligament
  pre-tensions (negative slacks), all other bodies free; its equilibrium is the neutral
  position;
- :meth:`Segment.moment`: a pure moment about a test-frame axis on the loaded vertebra, its other
  dofs and the intermediate vertebrae free. A disc is very soft about its reference state (slack
  fibres, the neutral zone), where Newton under a prescribed moment overshoots; so the path to
  the first mark is followed in rotation control, the crossing state is released to the pure
  moment, each later mark is reached in moment control from the mark below, and a moment ramp
  that fails goes on in rotation control (:mod:`spinefem.loading.moment`);
- :meth:`Segment.rotation`: the primary rotation of the loaded vertebra prescribed, its other five
  dofs free, the reaction moment read out (rotation control);
- :meth:`Segment.compression`: an axial force on the loaded vertebra, dead (along -z of the test
  frame) or follower (along the line through the body centres, turning with them).

Every converged increment gives a :class:`State`: level rotations, the applied moment, nucleus
pressures, ligament and facet forces, body dofs. A step that does not converge raises
:class:`spinefem.errors.ConvergenceError` after restoring the last converged state. The state can
be kept in memory (:meth:`Segment.checkpoint`) or written to disk to resume a run
(:meth:`Segment.save_state`, :mod:`spinefem.checkpoint`).
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mpi4py import MPI

import numpy as np

from spinefem import checkpoint as state_io
from spinefem import loading
from spinefem.config import ModelConfig, load_config
from spinefem.errors import InputError
from spinefem.logs import PhaseTimer
from spinefem.mechanics import kinematics as kin
from spinefem.mechanics.bodies import FollowerForce, RigidBody
from spinefem.mechanics.facets import FacetJoint
from spinefem.mechanics.ligaments import Ligament
from spinefem.names import (
    facets_in_stage,
    ligaments_in_stage,
    nucleus_in_stage,
    parse_stage,
    segment_levels,
)

if TYPE_CHECKING:
    from spinefem.mechanics.solver import IncrementRecord

log = logging.getLogger(__name__)

__all__ = ["Segment", "State"]

#: The vertebrae above and below each level: (cranial, caudal).
LEVEL_BODIES = {"L4-L5": ("L4", "L5"), "L5-S1": ("L5", "S1")}


@dataclass
class State:
    """What the model reports at a converged increment (the same on every rank).

    Angles in degrees, moments in N*m, forces in N, pressures in MPa, lengths in mm.
    """

    step: str
    load_factor: float
    load: float
    iterations: int
    level_rotation_deg: dict[str, list[float]]
    applied_moment_Nm: list[float]
    applied_force_N: list[float]
    idp_MPa: dict[str, float]
    bodies: dict[str, dict[str, list[float]]]
    ligaments: dict[str, dict[str, float]] = field(default_factory=dict)
    facets: dict[str, dict[str, float]] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return dataclasses.asdict(self)


def _rotate_points(points: Any, origin: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Segment-frame points to the test frame: x' = Q^T (x - o)."""
    return (np.asarray(points, dtype=float) - origin) @ Q


class Segment:
    """A lumbar segment model at one stage (see the module docstring).

    Args:
        config: the model configuration (default: :func:`~spinefem.config.load_config`, the
            calibrated defaults).
        segment: ``"L4-L5"``, ``"L5-S1"`` or ``"L4-S1"``.
        stage: a stage of the step-wise protocol (``"annulus_only"`` ... ``"intact"``).
        comm: the communicator the model is distributed over.
        refine: overrides ``config.mesh.refine``.

    The constructor is collective on ``comm``. Timings of its phases are in :attr:`timer`.

    """

    # the DG0 cell fields and the expressions evaluating them, built on first use
    _fields: dict[str, Any]
    _field_exprs: list[tuple[str, Any, np.ndarray]]

    def __init__(self, config: ModelConfig | None = None, segment: str = "L4-S1",
                 stage: str = "intact", comm: MPI.Comm = MPI.COMM_WORLD,
                 refine: int | None = None) -> None:
        from spinefem.forms.fibres import compute_fibres
        from spinefem.forms.mixed import MixedFormulation
        from spinefem.geometry import Region, Surface, build_segment, decode, tag
        from spinefem.mechanics.solver import NewtonSolver

        self.config = config = config if config is not None else load_config()
        self.segment = segment
        self.stage = parse_stage(stage)
        self.levels, self.fixed_body, self.loaded_body = segment_levels(segment)
        self.comm = comm
        self.timer = PhaseTimer()
        refine = config.mesh.refine if refine is None else int(refine)
        if not 1 <= refine <= 8:
            raise InputError(f"refine = {refine} is out of range [1, 8]")
        self.refine = refine
        start = time.perf_counter()

        with self.timer("mesh"):
            self.mesh_data = build_segment(config.anatomy, refine=refine, comm=comm,
                                           levels=self.levels,
                                           include_nucleus=nucleus_in_stage(stage),
                                           divisions=config.mesh.divisions)
        lm = self.mesh_data.landmarks
        frame = (lm.level_frames[self.levels[0]] if len(self.levels) == 1
                 else lm.body_frames["L4"])
        self._origin = np.asarray(frame.origin, dtype=float)
        self._Q = np.asarray(frame.rotation, dtype=float)
        mesh = self.mesh_data.mesh
        x = mesh.geometry.x
        x[:, :3] = _rotate_points(x[:, :3], self._origin, self._Q)
        #: rotation of each level frame relative to the test frame
        self.level_rotation = {lv: self._Q.T @ np.asarray(lm.level_frames[lv].rotation)
                               for lv in self.levels}

        cell_tags, facet_tags = self.mesh_data.cell_tags, self.mesh_data.facet_tags
        mats = config.materials
        materials: dict[int, Any] = {}
        sectors: dict[int, str] = {}
        for level in self.levels:
            for region in Region:
                t = tag(level, region)
                if region is Region.NUCLEUS:
                    if nucleus_in_stage(stage):
                        materials[t] = mats.nucleus
                elif region.name.startswith("ANNULUS_"):
                    materials[t] = mats.annulus
                    sectors[t] = region.name
                else:
                    materials[t] = mats.endplate
        present = set(np.concatenate(comm.allgather(np.unique(cell_tags.values))).tolist())
        materials = {t: m for t, m in materials.items() if t in present}
        sectors = {t: s for t, s in sectors.items() if t in present}
        self.nucleus_tags = {lv: tag(lv, Region.NUCLEUS) for lv in self.levels
                             if tag(lv, Region.NUCLEUS) in materials}
        self.annulus_tags = {lv: [t for t in sectors if decode(t)[0] == lv] for lv in self.levels}

        with self.timer("fibres"):
            self.fibres = compute_fibres(
                mesh, facet_tags,
                inner_tags=[tag(lv, Surface.NUCLEUS_BOUNDARY) for lv in self.levels],
                outer_tags=[tag(lv, Surface.OUTER_ANNULUS) for lv in self.levels],
                axis=self._axis_field(mesh, cell_tags),
                alpha_outer_deg=mats.alpha_outer_deg, alpha_inner_deg=mats.alpha_inner_deg,
                cell_tags=cell_tags, annulus_tags=sorted(sectors))

        with self.timer("forms"):
            self.formulation = MixedFormulation(
                mesh, cell_tags, materials, fibres=self.fibres, sector_coefficients=sectors,
                element=config.mesh.element, quadrature_degree=config.mesh.quadrature_degree)

        # rigid bodies, each tied to the interfaces of its discs
        names = sorted({b for lv in self.levels for b in LEVEL_BODIES[lv]},
                       key=["L4", "L5", "S1"].index)
        ties: dict[str, list[int]] = {n: [] for n in names}
        for lv in self.levels:
            cranial, caudal = LEVEL_BODIES[lv]
            ties[cranial].append(tag(lv, Surface.INTERFACE_CRANIAL))
            ties[caudal].append(tag(lv, Surface.INTERFACE_CAUDAL))
        self.bodies = {n: RigidBody(n, _rotate_points(lm.bodies[n], self._origin, self._Q),
                                    facet_tags, ties[n]) for n in names}

        self.ligaments = self._make_ligaments()
        self.facet_joints = self._make_facets()
        self.followers = [FollowerForce(self.bodies[LEVEL_BODIES[lv][0]],
                                        self.bodies[LEVEL_BODIES[lv][1]], 0.0)
                          for lv in self.levels]

        from spinefem.mechanics.coupling import RigidCoupling
        from spinefem.mechanics.solver import SolverParameters

        with self.timer("compile"):
            self.coupling = RigidCoupling(
                self.formulation.w, self.formulation.residual, self.formulation.jacobian,
                list(self.bodies.values()),
                elements=[*self.ligaments, *self.facet_joints, *self.followers],
                jit_options=self.formulation.jit_options)
        loading.free_all(self)
        with self.timer("solver setup"):
            self.solver = NewtonSolver(self.coupling,
                                       SolverParameters.from_options(config.solver))
        #: the relative rotation R_caudal^T R_cranial of each level at the neutral position
        self.neutral: dict[str, np.ndarray] = {lv: np.eye(3) for lv in self.levels}
        #: after each mark of :meth:`moment` (on entry to :meth:`compression`): what the rest of
        #: the ramp needs besides the state
        self.progress: dict[str, Any] = {}
        self.states: list[State] = []
        self.setup_seconds = time.perf_counter() - start
        log.info("segment %s, stage %s: %d dofs, set up in %.1f s", segment, stage,
                 self.dofs, self.setup_seconds)

    # ------------------------------------------------------------------ construction helpers
    def _axis_field(self, mesh, cell_tags):
        """A P1 vector field holding each disc's axis (test frame) on that disc's nodes."""
        import dolfinx

        from spinefem.geometry import Region, tag

        V3 = dolfinx.fem.functionspace(mesh, ("Lagrange", 1, (3,)))
        axis = dolfinx.fem.Function(V3, name="disc_axis")
        values = axis.x.array.reshape(-1, 3)
        for lv in self.levels:
            cells = np.concatenate([cell_tags.find(tag(lv, r)) for r in Region])
            nodes = np.unique(V3.dofmap.list[cells])
            values[nodes] = self.level_rotation[lv][:, 2]
        axis.x.scatter_forward()
        return axis

    def _make_ligaments(self) -> list[Ligament]:
        from spinefem.geometry.landmarks import LigamentFibre

        lm = self.mesh_data.landmarks
        out = []
        for lv in self.levels:
            cranial, caudal = LEVEL_BODIES[lv]
            for name in ligaments_in_stage(self.stage):
                fibres = [LigamentFibre(tuple(_rotate_points(f.cranial, self._origin, self._Q)),
                                        tuple(_rotate_points(f.caudal, self._origin, self._Q)),
                                        f.side)
                          for f in lm.ligaments[lv][name]]
                out.append(Ligament.from_fibres(
                    name, lv, caudal=self.bodies[caudal], cranial=self.bodies[cranial],
                    fibres=fibres, law=self.config.ligaments.law(name, lv)))
        return out

    def _make_facets(self) -> list[FacetJoint]:
        from spinefem.geometry.landmarks import FacetSpring as SpringRecord

        if not facets_in_stage(self.stage):
            return []
        lm = self.mesh_data.landmarks
        out = []
        for lv in self.levels:
            cranial, caudal = LEVEL_BODIES[lv]
            springs = self.config.facets.level(lv)
            where = f"facets.{lv.lower().replace('-', '_')}"
            for side, records in lm.facets[lv].items():
                moved = [SpringRecord(tuple(_rotate_points(r.cranial, self._origin, self._Q)),
                                      tuple(_rotate_points(r.caudal, self._origin, self._Q)),
                                      tuple(np.asarray(r.normal, dtype=float) @ self._Q),
                                      r.gap, r.label) for r in records]
                laws = {f"{side}_{r.label}": springs.law(r.label, r.gap, where) for r in records}
                out.append(FacetJoint.from_springs(
                    lv, caudal=self.bodies[caudal], cranial=self.bodies[cranial], springs=moved,
                    laws=laws, prefix=f"{side}_", name=f"facets {lv} {side}"))
        return out

    def set_tissue_laws(self, config: Any) -> None:
        """Take the ligament and facet laws of ``config`` in place (the rest must be unchanged).

        The ligaments keep their insertions and take ``config.ligaments``' laws; the facet
        joints are rebuilt from the landmarks with ``config.facets``. Both are point elements of
        the coupling, which reads them at every assembly; the continuum, the bodies and the
        state are untouched. A configuration differing in anything else needs a new Segment.
        """
        self.config = config
        self.ligaments = [lig.with_law(config.ligaments.law(lig.name, lig.level))
                          for lig in self.ligaments]
        self.facet_joints = self._make_facets()
        self._point_elements_changed()

    def set_pretension(self, fraction: float) -> None:
        """Scale every ligament pre-tension (negative slack) by ``fraction`` in [0, 1].

        1 is the configuration's laws. The swelling pre-step ramps it with the swelling so
        that the unloaded start is in equilibrium (:func:`spinefem.loading.swelling.swell`).
        """
        self.ligaments = [lig.with_law(self.config.ligaments.law(lig.name, lig.level,
                                                                 pretension=fraction))
                          for lig in self.ligaments]
        self._point_elements_changed()

    def _point_elements_changed(self) -> None:
        """Give the coupling the current ligaments, facet joints and followers."""
        self.coupling.elements = [*self.ligaments, *self.facet_joints, *self.followers]

    @property
    def pretensioned(self) -> bool:
        """Whether a ligament of this stage starts in tension (a negative slack)."""
        return any(getattr(self.config.ligaments, f"slack_{lig.name}", 0.0) < 0.0
                   for lig in self.ligaments)

    # ------------------------------------------------------------------ measurements
    @property
    def dofs(self) -> int:
        """Global number of unknowns of the mixed space (displacements and pressures)."""
        imap = self.formulation.W.dofmap.index_map
        return imap.size_global * self.formulation.W.dofmap.index_map_bs

    @property
    def test_frame(self) -> tuple[np.ndarray, np.ndarray]:
        """(origin o, rotation Q) of the test frame in the segment frame: x' = Q^T (x - o)."""
        return self._origin.copy(), self._Q.copy()

    def relative_rotation(self, level: str) -> np.ndarray:
        """R_caudal^T R_cranial of ``level`` at the current state (test-frame coordinates)."""
        cranial, caudal = LEVEL_BODIES[level]
        q = self.coupling.q_by_body
        return kin.rotation_matrix(q[caudal][3:]).T @ kin.rotation_matrix(q[cranial][3:])

    def level_rotation_deg(self, level: str) -> np.ndarray:
        """Rotation vector (deg) of the level from its neutral position, in its level frame."""
        R = self.neutral[level].T @ self.relative_rotation(level)
        return np.degrees(self.level_rotation[level].T @ kin.rotation_vector(R))

    def set_neutral(self) -> None:
        """Take the current state as the neutral position of every level."""
        self.neutral = {lv: self.relative_rotation(lv) for lv in self.levels}

    def nucleus_pressure(self) -> dict[str, float]:
        """Volume-averaged hydrostatic pressure of each nucleus (MPa, compression positive)."""
        return {lv: self.formulation.hydrostatic_pressure([t])
                for lv, t in self.nucleus_tags.items()}

    def state(self, step: str, rec: IncrementRecord, load: float) -> State:
        """The :class:`State` of the converged increment ``rec`` of ``step``, at ``load``."""
        q = self.coupling.q_by_body
        loaded = self.loaded_body
        M = np.asarray(rec.reaction_moments[loaded]) + self.bodies[loaded].moment
        F = np.asarray(rec.reaction_forces[loaded]) + self.bodies[loaded].force
        return State(
            step=step, load_factor=float(rec.load_factor), load=float(load),
            iterations=int(rec.iterations),
            level_rotation_deg={lv: self.level_rotation_deg(lv).tolist() for lv in self.levels},
            applied_moment_Nm=(M / 1000.0).tolist(), applied_force_N=F.tolist(),
            idp_MPa=self.nucleus_pressure(),
            bodies={n: {"translation_mm": q[n][:3].tolist(),
                        "rotation_deg": np.degrees(q[n][3:]).tolist()} for n in q},
            ligaments={f"{e.level} {e.name}": e.state(q) for e in self.ligaments},
            facets={f"{j.level} {k}": v for j in self.facet_joints
                    for k, v in j.state(q).items()},
        )

    # ------------------------------------------------------------------ state and fields
    def checkpoint(self) -> Any:
        """A copy of the current converged state (reduced unknowns z), for :meth:`restore`."""
        return state_io.checkpoint(self)

    def restore(self, checkpoint: Any) -> None:
        """Return the model to a state taken by :meth:`checkpoint` (collective)."""
        state_io.restore(self, checkpoint)

    def field_state(self) -> state_io.FieldState:
        """The current state as fields (w and the body dofs), to start a model on another mesh."""
        return state_io.field_state(self)

    def start_from(self, state: state_io.FieldState) -> None:
        """Set the unknowns to ``state`` of another mesh, interpolated (collective).

        Mesh sequencing: a finer model started from a coarser one's equilibrium and solved in
        one increment to the same loads converges in a few Newton iterations
        (:func:`spinefem.checkpoint.start_from`).
        """
        state_io.start_from(self, state)

    def save_state(self, directory: str | Path) -> None:
        """Write the converged state to ``directory`` for :meth:`load_state` (collective).

        One ``rank{r}of{n}.npz`` per rank (its part of z, in this distribution) plus everything
        the next increment depends on (body dof modes and values, the constraint scale, the
        swelling, the follower magnitudes, the neutral position, the load factor), written then
        renamed (:mod:`spinefem.checkpoint`). A state can be loaded only by a model of the same
        configuration on the same number of ranks.
        """
        state_io.save_state(self, directory)

    def load_state(self, directory: str | Path) -> bool:
        """Load a state written by :meth:`save_state` (collective).

        Returns False, the model unchanged, if there is none for this number of ranks or it
        does not fit this model. The follower magnitudes are restored when the state holds them
        (a state without them leaves them as they are).
        """
        return state_io.load_state(self, directory)

    def _cell_fields(self) -> dict[str, Any]:
        """DG0 fields of the fibre stretches and the Cauchy stress, built once."""
        if getattr(self, "_fields", None) is not None:
            return self._fields
        import dolfinx
        import ufl

        from spinefem.forms.mixed import jit_options

        jit = jit_options(kernel_flags=False)
        mesh = self.formulation.mesh
        V0 = dolfinx.fem.functionspace(mesh, ("DG", 0))
        T0 = dolfinx.fem.functionspace(mesh, ("DG", 0, (3, 3)))
        F = ufl.grad(self.formulation.u) + ufl.Identity(3)
        C = F.T * F
        fields = {"fibre_stretch_1": dolfinx.fem.Function(V0, name="fibre_stretch_1"),
                  "fibre_stretch_2": dolfinx.fem.Function(V0, name="fibre_stretch_2"),
                  "stress": dolfinx.fem.Function(T0, name="cauchy_stress_MPa")}
        import basix

        midpoint = basix.geometry(mesh.basix_cell()).mean(axis=0, keepdims=True)
        exprs: list[tuple[str, Any, np.ndarray]] = []
        annulus = np.unique(np.concatenate(
            [self.mesh_data.cell_tags.find(t) for tags in self.annulus_tags.values()
             for t in tags] or [np.zeros(0, np.int32)])).astype(np.int32)
        for k, fib in (("fibre_stretch_1", self.fibres.fibre_1),
                       ("fibre_stretch_2", self.fibres.fibre_2)):
            N = fib / ufl.sqrt(ufl.dot(fib, fib) + 1e-30)
            exprs.append((k, dolfinx.fem.Expression(ufl.sqrt(ufl.dot(N, C * N)), midpoint,
                                                    jit_options=jit),
                          annulus))
        for tags in self.formulation.groups.values():
            cells = np.unique(np.concatenate(
                [self.mesh_data.cell_tags.find(t) for t in tags])).astype(np.int32)
            exprs.append(("stress", dolfinx.fem.Expression(
                self.formulation.cauchy_stress(tags[0]), midpoint, jit_options=jit), cells))
        self._fields = fields
        self._field_exprs = exprs
        return fields

    def update_fields(self) -> dict[str, Any]:
        """Evaluate the cell fields (fibre stretch, Cauchy stress) at the current state."""
        fields = self._cell_fields()
        for name, expr, cells in self._field_exprs:
            if cells.size:
                f = fields[name]
                bs = f.function_space.dofmap.bs
                values = expr.eval(self.formulation.mesh, cells).reshape(cells.size, -1)
                dofs = f.function_space.dofmap.list[cells, 0]
                f.x.array.reshape(-1, bs)[dofs] = values
        for f in fields.values():
            f.x.scatter_forward()
        return fields

    def write_fields(self, path: Any, time_value: float = 0.0) -> None:
        """Write displacement, pressure, fibre stretches and stress for ParaView (VTX, .bp).

        Collective. Each call writes one time step ``time_value`` to a new file at ``path``.
        """
        import dolfinx

        fields = self.update_fields()
        u = self.formulation.w.sub(0).collapse()
        u.name = "displacement_mm"
        V1 = dolfinx.fem.functionspace(self.formulation.mesh, ("Lagrange", 1, (3,)))
        u1 = dolfinx.fem.Function(V1, name="displacement_mm")
        u1.interpolate(u)
        p = self.formulation.w.sub(1).collapse()
        p.name = "pressure_MPa_tension_positive"
        with dolfinx.io.VTXWriter(self.comm, str(path), [u1]) as writer:
            writer.write(time_value)
        cell = [p, *fields.values()]
        stem = str(path).removesuffix(".bp")
        with dolfinx.io.VTXWriter(self.comm, f"{stem}_cells.bp", cell) as writer:
            writer.write(time_value)

    # ------------------------------------------------------------------ load protocols
    def swell(self, dT: float | None = None,
              callback: Callable[[State], None] | None = None) -> list[State]:
        """The swelling pre-step: nucleus dT ramped to ``dT`` (config default), bodies free.

        Ends by taking the swollen equilibrium as the neutral position of every level
        (:func:`spinefem.loading.swelling.swell`).
        """
        return loading.swell(self, dT, callback)

    def moment(self, direction: str, peak_Nm: float, marks: Sequence[float] = (1.0,),
               callback: Callable[[State], None] | None = None,
               tolerance: float = 0.02,
               resume: dict[str, float] | None = None) -> list[State]:
        """Pure moment (N*m) on the loaded vertebra about the direction's test-frame axis.

        The states at the moments ``marks`` (fractions of the peak) are equilibria under the pure
        moment, exactly. The algorithm (:class:`spinefem.loading.moment.MomentControl`):

        1. *Rotation control to the first mark.* A disc is very soft about its reference state
           (slack fibres: the neutral zone) and its tangent changes abruptly as fibres are
           recruited, so Newton under a prescribed moment from rest overshoots and crawls, while
           a prescribed rotation converges in a few iterations. The primary rotation is ramped
           (adaptive increments, the other dofs free, each increment shortened to aim at
           ``AIM_MARGIN`` above the mark from the secant of the last two states) until the
           reaction moment passes the mark m.
        2. *Release to the pure moment.* The spatial moment on the loaded vertebra is ramped from
           the reaction that holds the crossing state (whose off-axis components the prescribed
           rotation left) to m about the axis, every rotation dof loaded, starting from the
           interpolation between the two states that bracket m when that is closer to
           equilibrium. Coming down a stiffening moment-rotation curve, Newton approaches from
           the stiff side. Should the release fail, the rotation that gives m is first approached
           by regula falsi on the bracket to a relative ``tolerance`` and the release repeated.
        3. *Moment control from mark to mark.* Each later mark is reached from the pure-moment
           state of the mark below it, the moment about the axis ramped in adaptive increments
           (a cut-back's converged increments are kept as states).
        4. *Fallback.* Should a moment ramp fail, the path goes on from its last converged state
           in rotation control, as to the first mark (``MOMENT_CONTROL_ABOVE_MARK = False`` in
           :mod:`spinefem.loading.moment`: always).

        The first rotation increment towards a mark comes from the chord stiffness across the
        mark below (on a stiffening curve it overestimates, so the mark is usually crossed in one
        increment). Reported: the converged increments below each mark (rotation- or
        moment-controlled) and the pure-moment state at it.

        After each mark, :attr:`progress` holds what the rest of the ramp depends on besides the
        state (``direction``, ``moment_Nm``, ``mark_index``, ``step_rad``, ``theta_origin``); it is
        set just before the mark's state is passed to ``callback``. A ramp interrupted
        after a mark continues identically from the state saved there (:meth:`save_state`,
        :meth:`load_state`) with ``resume=progress``, skipping the marks up to it.
        """
        control = loading.MomentControl(self, direction, peak_Nm, marks, callback, tolerance,
                                        resume)
        return control.run()

    def rotation(self, direction: str, peak_deg: float, marks: Sequence[float] = (1.0,),
                 callback: Callable[[State], None] | None = None) -> list[State]:
        """Prescribed primary rotation (deg) of the loaded vertebra, other dofs free."""
        return loading.rotation(self, direction, peak_deg, marks, callback)

    def compression(self, force_N: float, follower: bool = True,
                    marks: Sequence[float] = (1.0,),
                    callback: Callable[[State], None] | None = None,
                    resume: dict[str, Any] | None = None) -> list[State]:
        """Axial compression (N) of the segment: follower or dead load on the loaded vertebra.

        On entry :attr:`progress` is set to what the rest of the ramp depends on besides the
        state (``step``, ``base_N``: the follower magnitudes the ramp started from). A ramp
        interrupted after a mark continues identically from the state saved there
        (:meth:`save_state`, :meth:`load_state`) with ``resume`` = that ``progress`` plus the
        ``load_factor`` of the saved state: the marks up to it are skipped.
        """
        return loading.compression(self, force_N, follower, marks, callback, resume)
