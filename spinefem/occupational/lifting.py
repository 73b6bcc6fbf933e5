"""From a lifting or carrying task to disc stresses: the load model's loads on the FE segment.

For each posture of a task, :func:`spinefem.occupational.loadmodel.loads_for_task` gives per level
the
compression C, the AP and lateral shears S, S_y, the net moment M and the residual moment left to
the passive segment (the axial part M_a e3; the bending moments are carried by the muscles and
are already inside C). :class:`LiftingModel` applies them to one ``L4-S1`` intact
:class:`~spinefem.segment.Segment` (built once, swollen once; every posture restarts from the
swollen state), sacrum fixed:

- the weights above L4-L5, F_4, as a dead force on L4, and the L5 slice weight F_5 on L5;
- the muscle forces as follower forces between consecutive bodies (seg.followers, direction u
  from the cranial body centre to the caudal one), f_45 at L4-L5 and f_51 at L5-S1, chosen so
  that the FE statics give the load model's compression C along each FE disc axis n:
  f_45 = (C_45 + F_4.n_45) / (-u_45.n_45) (the load model's muscle total when u = -n) and
  f_51 = (C_51 + (F_4 + F_5).n_51) / (-u_51.n_51);
- a moment on L4 and one on L5 that leave, about each disc centre d_i, only the residual moment:
  M_4 = M_r,45 - sum over L4's loads of (x - d_45) x F, and likewise for L4+L5 about d_51
  (this is the couple of the eccentric muscle force: the follower runs through the body centres).

Frames. The load model's disc frame R_D,i (columns e1 anterior, e2 left, e3 disc axis, global
upright frame) is mapped on the FE test frame (L4's frame) through L4-L5: a vector v (global)
becomes T v with T = R_FE,45 R_D,45^T, R_FE,45 = ``seg.level_rotation["L4-L5"]``. The FE disc
angle between L4-L5 and L5-S1 is the model anatomy's; the load model's differs (its lordosis
and the posture's lumbar flexion), so the L5-S1 shear applied in the FE differs from the load
model's: both are reported (``applied``). Lever arms are taken in the reference configuration.

Axial moment. With the muscles along the disc axes, the load model leaves M_a = M.e3 to the
passive segment; for asymmetric carrying this is mostly a frontal-plane moment seen in a forward
tilted disc frame (M.e3 = M_x sin(tilt)), which real lateral and oblique muscles (not along e3)
carry. A lumbar segment rotates only 1-2 deg axially in vivo (Adams & Hutton 1981, Spine 6:241;
reviewed in Eur Spine J 2010, doi:10.1007/s00586-010-1383-0) and the intact model about 2 deg at
10 N*m, so the passive axial moment is capped at ``axial_moment_cap_Nm`` (default 10 N*m, the top
of the range the model was checked at, Yamamoto et al. 1989); the rest is assumed carried by the
oblique muscles, whose compression is not added (it would raise C). Both values are reported.

Ramp: one load factor lambda 0 -> 1 (``seg.solver.solve_path``), landing on ``marks``. With
``LiftingOptions.compression_first`` c > 0 (default 0.5) the follower compression ramps over
[0, c] and the forces and moments on L4 and L5 over [c, 1] (a compressed disc is far stiffer in
shear and bending than the swollen one); c = 0 scales every load with lambda. The equilibrium at
lambda = 1 is the same either way (elastic model); a stopped ramp's lambda says how far it got.
A ramp that fails raises :class:`~spinefem.errors.ConvergenceError` inside the solver,
which restores the last converged increment; the posture is then reported at that lambda with
``converged = False`` (nothing is hidden, nothing extrapolated).

Outputs per posture (every rank holds the same numbers): nucleus pressure per level; per annulus
sector (:data:`spinefem.geometry.SECTORS`) and level the peak fibre stretch (both families), the
peak maximum principal Cauchy stress, von Mises stress and fibre-direction stress
s_ff = a.sigma a (a = F N / |F N|), each also as its 95 % volume quantile over the sector
(:mod:`spinefem.measures.sectors`); the outer-annulus surface strain since the swollen state
(:mod:`spinefem.measures.surface`); ligament and facet forces; the margins to
:class:`TissueLimits`.

Which value the limits judge. The margins of the fibre strain and the fibre stress (:func:`margins`)
use the sector's 95 % volume quantile, the value exceeded by 5 % of the sector's volume; the
largest cell value is reported beside it (``raw_max``) but not judged. The largest value is one
cell, in the annulus layer next to the bony endplate (E = 1000 MPa against a ground substance
of about 0.1 MPa); it rose at every refinement measured while the quantile moved by a few
percent (docs/validation/refinement.md), and a tissue limit measured on a specimen (a lamella
or fascicle pulled to failure) is a property of a volume of tissue, not of a point.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from mpi4py import MPI

import numpy as np

from spinefem.errors import ConvergenceError, InputError
from spinefem.measures.sectors import SectorFields
from spinefem.measures.surface import SurfaceStrain
from spinefem.names import LEVELS
from spinefem.occupational.loadmodel import LoadModelParameters, PostureLoads, loads_for_task
from spinefem.occupational.task import Task
from spinefem.parameters import param, validate

__all__ = [
    "AppliedLoads",
    "LiftingModel",
    "LiftingOptions",
    "PostureResult",
    "TissueLimits",
    "applied_loads",
    "ligament_state",
    "load_model_summary",
]

log = logging.getLogger(__name__)

#: how the error of a posture stopped by the time budget begins (--resume continues it)
TIMED_OUT = "stopped by the time budget"
#: load fractions every posture ramp lands on (results recorded, states saved for --resume)
MARKS = (0.25, 0.5, 0.75, 1.0)
_WILKE = "Wilke et al. 1999, Spine 24:755 (in vivo L4-L5, one subject)"


@dataclass(frozen=True)
class TissueLimits:
    """Published tolerances the FE results are compared with (margin = limit - value)."""

    fibre_failure_stretch: float = param(
        1.10, "-", "about 10 % strain along the fibres: collagen fascicles fail at 10-15 % "
        "(tendon, Butler et al. 1978, Exerc Sport Sci Rev 6:125); single annulus lamellae "
        "along the fibres in the same range (Skaggs et al. 1994, Spine 19:1310; "
        "Holzapfel et al. 2005, Biomech Model Mechanobiol 3:125) -- a screening value",
        bounds=(1.0, 2.0))
    lamella_strength_MPa: float = param(
        3.0, "MPa", "lowest regional tensile strength of single lamellae along the fibres, "
        "inner postero-lateral annulus, about 3 MPa of a 3-10 MPa range (Skaggs et al. 1994)",
        bounds=(0.0, math.inf))
    idp_lifting_round_back_MPa: float = param(
        2.3, "MPa", _WILKE + ": lifting 20 kg with a round back", bounds=(0.0, math.inf))
    idp_lifting_bent_knees_MPa: float = param(
        1.7, "MPa", _WILKE + ": lifting 20 kg with bent knees, close to the body",
        bounds=(0.0, math.inf))
    idp_standing_MPa: float = param(0.5, "MPa", _WILKE + ": relaxed standing",
                                    bounds=(0.0, math.inf))

    def __post_init__(self) -> None:
        validate(self, f"lifting.{type(self).__name__}")


@dataclass(frozen=True)
class LiftingOptions:
    """How the loads go on the FE model."""

    axial_moment_cap_Nm: float = param(
        10.0, "N*m", "this module's docstring: 1-2 deg axial ROM in vivo; the intact model "
        "checked up to 10 N*m (Yamamoto et al. 1989)", bounds=(0.0, math.inf))
    solver_rtol: float = param(
        1e-9, "-", "spinefem lifting: kN loads; the tighter default of the ROM studies (1e-11) "
        "sits below the round-off floor of these residuals, so small increments never converge",
        bounds=(1e-15, 1e-3))
    solver_atol: float = param(1e-6, "N", "spinefem lifting: 1e-9 of a kN load",
                               bounds=(0.0, math.inf))
    compression_first: float = param(
        0.5, "-", "spinefem lifting: a compressed disc is much stiffer in shear and bending "
        "than the swollen one, so the follower compression goes on first",
        bounds=(0.0, 0.99),
        doc="load fraction lambda at which the follower compression is complete: it ramps "
        "over [0, c], the forces and moments on L4 and L5 over [c, 1]; 0: every load "
        "proportional to lambda")
    limits: TissueLimits = field(default_factory=TissueLimits)

    def __post_init__(self) -> None:
        validate(self, f"lifting.{type(self).__name__}")


# ------------------------------------------------------------------------------------------------
# Loads on the FE model.


@dataclass(frozen=True)
class AppliedLoads:
    """What goes on the FE model for one posture (test frame; N, N*mm), and what it gives.

    ``follower_N`` per level; ``force_N``/``moment_Nmm`` per loaded body (L4, L5); ``statics``
    per level: the compression, AP and lateral shear (N) and moment (N*m, level frame) that the
    applied loads give about that disc centre in the reference configuration.
    """

    follower_N: dict[str, float]
    force_N: dict[str, np.ndarray]
    moment_Nmm: dict[str, np.ndarray]
    axial_moment_Nm: dict[str, float]
    axial_moment_uncapped_Nm: dict[str, float]
    statics: dict[str, dict[str, Any]]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (forces N, moments N*m)."""
        return {"follower_N": dict(self.follower_N),
                "force_N": {k: v.tolist() for k, v in self.force_N.items()},
                "moment_Nm": {k: (v / 1000.0).tolist() for k, v in self.moment_Nmm.items()},
                "axial_moment_Nm": dict(self.axial_moment_Nm),
                "axial_moment_uncapped_Nm": dict(self.axial_moment_uncapped_Nm),
                "statics": self.statics}


def _geometry(seg: Any) -> dict[str, Any]:
    """Disc centres, disc axes (test frame) and body centres of a Segment."""
    lm = seg.mesh_data.landmarks
    frame = lm.body_frames["L4"]
    Q, o = np.asarray(frame.rotation, float), np.asarray(frame.origin, float)
    centres = {lv: (np.asarray(lm.level_frames[lv].origin, float) - o) @ Q for lv in seg.levels}
    return {"centre": centres,
            "R": {lv: np.asarray(seg.level_rotation[lv], float) for lv in seg.levels},
            "body": {n: b.reference_point.copy() for n, b in seg.bodies.items()}}


def ligament_state(ligament: Any, q: Any) -> dict[str, float]:
    """A ligament's state (:meth:`Ligament.state`) and that of its most stretched fibre.

    Beside the fibre means and the total force: ``elongation_max_mm``, the largest fibre
    elongation l_i - l0_i (mm), and ``force_max_fibre_N``, the law's force at that fibre's
    length, F(l_max) (N): the whole ligament's force were every fibre stretched as much. A
    failure force measured on the whole ligament is compared with the latter, so that one
    side of a ligament (a capsule in lateral bending) is not averaged with the other.
    """
    state = ligament.state(q)
    length, lref = ligament.lengths(q), ligament.reference_length
    elongation = length - ligament.law.slack_length(lref)
    i = int(np.argmax(elongation))
    force, _ = ligament.law.force(length[i:i + 1], lref[i:i + 1])
    state["elongation_max_mm"] = float(elongation[i])
    state["force_max_fibre_N"] = float(force[0])
    return state


def applied_loads(posture: PostureLoads, geometry: dict[str, Any],
                  followers: Sequence[tuple[np.ndarray, np.ndarray]],
                  axial_moment_cap_Nm: float = 10.0) -> AppliedLoads:
    """The FE loads of one posture (see the module docstring for the equations).

    ``geometry`` from the Segment (disc centres ``centre``, level rotations ``R``, body centres
    ``body``, test frame); ``followers`` the (point on L4/L5, point on L5/S1) of the followers of
    L4-L5 and L5-S1 (reference configuration).
    """
    c, R, body = geometry["centre"], geometry["R"], geometry["body"]
    l45, l51 = posture["L4-L5"], posture["L5-S1"]
    T = R["L4-L5"] @ l45.frame.T  # global upright frame -> test frame

    def weight(lv) -> np.ndarray:  # net external force on the body above, global frame
        f_loc = np.array([lv.shear_N, lv.shear_lateral_N,
                          -(lv.compression_N - sum(lv.muscle_force_N.values()))])
        return lv.frame @ f_loc

    F4 = T @ weight(l45)
    F5 = T @ (weight(l51) - weight(l45))  # the L5 slice
    cap = 1000.0 * abs(float(axial_moment_cap_Nm))
    axial, uncapped, m_res = {}, {}, {}
    for lv, loads in (("L4-L5", l45), ("L5-S1", l51)):
        ma = float(loads.moment_Nmm[2])
        uncapped[lv] = ma / 1000.0
        ma = math.copysign(min(abs(ma), cap), ma)
        axial[lv] = ma / 1000.0
        m_res[lv] = R[lv] @ np.array([0.0, 0.0, ma])

    def unit(pair) -> np.ndarray:
        a, b = pair
        return (b - a) / np.linalg.norm(b - a)  # from the cranial body towards the caudal one

    u45, u51 = unit(followers[0]), unit(followers[1])
    # compression along the FE disc axis n: C = -(F_above + f u).n, u the follower direction
    n45, n51 = R["L4-L5"][:, 2], R["L5-S1"][:, 2]
    f45 = float((l45.compression_N + F4 @ n45) / -(u45 @ n45))
    f51 = float((l51.compression_N + (F4 + F5) @ n51) / -(u51 @ n51))
    # L4 about d_45: M_4 + (c4 - d45) x F4 + (p45 - d45) x (f45 u45) = M_r45
    p45a, p51a = followers[0][0], followers[1][0]
    M4 = m_res["L4-L5"] - np.cross(body["L4"] - c["L4-L5"], F4) \
        - np.cross(p45a - c["L4-L5"], f45 * u45)
    # L4 + L5 about d_51 (the L4-L5 follower pair is internal): M_4 + M_5 + ... = M_r51
    M5 = m_res["L5-S1"] - M4 - np.cross(body["L4"] - c["L5-S1"], F4) \
        - np.cross(body["L5"] - c["L5-S1"], F5) - np.cross(p51a - c["L5-S1"], f51 * u51)

    statics = {}
    above = {"L4-L5": [(body["L4"], F4), (p45a, f45 * u45)],
             "L5-S1": [(body["L4"], F4), (body["L5"], F5), (p51a, f51 * u51)]}
    moments = {"L4-L5": M4, "L5-S1": M4 + M5}
    for lv, loads in (("L4-L5", l45), ("L5-S1", l51)):
        F = sum((f for _, f in above[lv]), np.zeros(3))
        M = moments[lv] + sum((np.cross(x - c[lv], f) for x, f in above[lv]), np.zeros(3))
        f_loc, m_loc = R[lv].T @ F, R[lv].T @ M / 1000.0
        statics[lv] = {"compression_N": float(-f_loc[2]), "shear_N": float(f_loc[0]),
                       "shear_lateral_N": float(f_loc[1]),
                       "moment_Nm": [float(v) for v in m_loc],
                       "target": {"compression_N": loads.compression_N, "shear_N": loads.shear_N,
                                  "shear_lateral_N": loads.shear_lateral_N}}
    return AppliedLoads(follower_N={"L4-L5": f45, "L5-S1": f51},
                        force_N={"L4": F4, "L5": F5}, moment_Nmm={"L4": M4, "L5": M5},
                        axial_moment_Nm=axial, axial_moment_uncapped_Nm=uncapped,
                        statics=statics)


def load_model_summary(posture: PostureLoads) -> dict[str, Any]:
    """Per level ``compression_N``, ``shear_N``, ``moment_Nm`` and the rest of the load model."""
    return {lv: posture[lv].to_dict() for lv in LEVELS}


# ------------------------------------------------------------------------------------------------
# Results.


@dataclass
class PostureResult:
    """FE results of one posture (the same on every rank).

    ``sectors[level][sector]``: ``fibre_stretch`` (max of both families), ``max_principal_MPa``,
    ``von_mises_MPa``, ``fibre_stress_MPa`` (peaks over the sector's cells), each also as its
    95 % volume quantile over the sector (``<name>_p95``, :mod:`spinefem.measures.sectors`).
    ``surface_strain_pct[level]``: the outer-annulus surface strain since the swollen state
    (:mod:`spinefem.measures.surface`). ``increments``: one row per converged increment
    (lambda, iterations, IDP per level, L4 rotation in deg).
    """

    index: int
    converged: bool
    load_factor: float
    seconds: float
    iterations: int
    idp_MPa: dict[str, float]
    sectors: dict[str, dict[str, dict[str, float]]]
    ligaments: dict[str, dict[str, float]]
    facets: dict[str, dict[str, float]]
    level_rotation_deg: dict[str, list[float]]
    applied: AppliedLoads
    increments: list[dict[str, Any]]
    error: str = ""
    surface_strain_pct: dict[str, dict[str, float]] = field(default_factory=dict)

    def peak(self, quantity: str) -> tuple[str, str, float]:
        """(level, sector, value) of the largest ``quantity`` over all sectors."""
        best = ("", "", -math.inf)
        for lv, secs in self.sectors.items():
            for s, vals in secs.items():
                if vals[quantity] > best[2]:
                    best = (lv, s, vals[quantity])
        return best

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        out = dataclasses.asdict(self)
        out["applied"] = self.applied.to_dict()
        return out


class LiftingModel:
    """The FE half of the lifting study: one swollen ``L4-S1`` intact segment, many postures.

    Args:
        config: model configuration (default ``load_config()``); the solver tolerances are
            loosened to ``options.solver_rtol``/``solver_atol`` if tighter.
        comm: communicator of the Segment.
        options: :class:`LiftingOptions`.
        marks: load fractions every ramp lands on (results recorded at each; the states
            there are the points a ramp can be continued from, :meth:`run_posture`).
        swollen: a directory for the swollen state: loaded from it when it holds one that fits
            this model (no swelling solve), otherwise written there after the swelling.

    Collective on ``comm``; every method returns the same values on every rank.

    """

    def __init__(self, config: Any = None, comm: MPI.Comm = MPI.COMM_WORLD,
                 options: LiftingOptions | None = None,
                 marks: Sequence[float] = MARKS,
                 swollen: Any = None) -> None:
        from spinefem.checkpoint import load_mark_state, save_mark_state
        from spinefem.segment import Segment

        self.options = options or LiftingOptions()
        self.marks = sorted({float(m) for m in marks} | {1.0})
        if self.marks[0] <= 0.0 or self.marks[-1] > 1.0:
            raise InputError(f"marks {marks}: must lie in (0, 1]")
        start = time.perf_counter()
        if config is None:
            from spinefem.config import load_config

            config = load_config()
        # the looser of the configuration's and the lifting tolerances (see LiftingOptions)
        o = self.options
        config = dataclasses.replace(config, solver=dataclasses.replace(
            config.solver, rtol=max(config.solver.rtol, o.solver_rtol),
            atol=max(config.solver.atol, o.solver_atol)))
        self.config = config
        self.seg = seg = Segment(config, segment="L4-S1", stage="intact", comm=comm)
        self.geometry = _geometry(seg)
        if swollen is not None and load_mark_state(seg, swollen) is not None:
            log.info("lifting model: the swollen state loaded from %s", swollen)
        else:
            seg.swell()
            if swollen is not None:
                save_mark_state(seg, swollen)
        self._swollen = seg.checkpoint()
        self.idp_swollen = seg.nucleus_pressure()
        self._probe = SectorFields(seg)
        self._surface = SurfaceStrain(seg)
        self._surface_ref = self._surface.snapshot()  # the swollen state
        self.setup_seconds = time.perf_counter() - start
        log.info("lifting model ready in %.1f s (%d dofs)", self.setup_seconds, seg.dofs)

    @property
    def dofs(self) -> int:
        """Number of unknowns of the FE model."""
        return self.seg.dofs

    def loads(self, posture: PostureLoads) -> AppliedLoads:
        """The FE loads of one posture."""
        pairs = [(f.point_a.copy(), f.point_b.copy()) for f in self.seg.followers]
        return applied_loads(posture, self.geometry, pairs, self.options.axial_moment_cap_Nm)

    def _measure(self) -> dict[str, Any]:
        seg = self.seg
        q = seg.coupling.q_by_body
        return {"idp_MPa": seg.nucleus_pressure(),
                "sectors": self._probe.measure(),
                "surface_strain_pct": self._surface.strain_pct(self._surface_ref),
                "ligaments": {f"{e.level} {e.name}": ligament_state(e, q)
                              for e in seg.ligaments},
                "facets": {f"{j.level} {k}": v for j in seg.facet_joints
                           for k, v in j.state(q).items()},
                "level_rotation_deg": {lv: seg.level_rotation_deg(lv).tolist()
                                       for lv in seg.levels}}

    def _start(self, posture: PostureLoads, resume: dict[str, Any] | None
               ) -> tuple[list[dict[str, Any]], float, int]:
        """Where a posture's ramp starts: (increments so far, load factor, iterations so far).

        From the mark state of ``resume`` if it fits the model, else from the swollen state.
        """
        from spinefem.checkpoint import load_mark_state

        seg = self.seg
        if resume is not None and load_mark_state(seg, resume["state_dir"]) is not None:
            # the bodies' modes and loads, the followers and lambda are those of the mark
            increments = [dict(r) for r in resume["increments"]]
            lam0, its_before = float(resume["load_factor"]), int(resume["iterations"])
            log.info("posture %d: continuing from lambda = %.4g", posture.index, lam0)
            return increments, lam0, its_before
        if resume is not None:
            log.info("posture %d: the saved state does not fit this model (another number "
                     "of ranks?); the posture starts again", posture.index)
        seg.restore(self._swollen)
        for n in ("L4", "L5"):
            seg.bodies[n].free()
        return [], 0.0, 0

    def _load_path(self, applied: AppliedLoads) -> Callable[[float], None]:
        """The loads at load factor lambda: followers over [0, c], the rest over [c, 1]."""
        seg = self.seg
        bodies = {n: seg.bodies[n] for n in ("L4", "L5")}
        c = self.options.compression_first

        def apply(lam: float) -> None:
            lam_c = min(1.0, lam / c) if c > 0 else lam
            lam_o = max(0.0, (lam - c) / (1.0 - c))
            for i, lv in enumerate(seg.levels):
                seg.followers[i].magnitude = lam_c * applied.follower_N[lv]
            for n, b in bodies.items():
                for k in range(3):
                    b.load(k, lam_o * applied.force_N[n][k])
                    b.load(3 + k, lam_o * applied.moment_Nmm[n][k])

        return apply

    def _recorder(self, increments: list[dict[str, Any]],
                  callback: Callable[[dict[str, Any]], None] | None) -> Callable[[Any], None]:
        """A solver callback that appends one row per converged increment (and passes it on)."""
        seg = self.seg

        def record(rec: Any) -> None:
            row = {"load_factor": float(rec.load_factor), "iterations": int(rec.iterations)}
            row.update({f"idp_{lv}_MPa": v for lv, v in seg.nucleus_pressure().items()})
            for lv in seg.levels:
                rot = seg.level_rotation_deg(lv)
                row.update({f"rotation_{lv}_{a}_deg": float(r)
                            for a, r in zip("xyz", rot, strict=True)})
            increments.append(row)
            if callback is not None:
                callback(row)

        return record

    def run_posture(self, posture: PostureLoads,
                    callback: Callable[[dict[str, Any]], None] | None = None,
                    deadline: float | None = None,
                    on_mark: Callable[[int, dict[str, Any]], None] | None = None,
                    resume: dict[str, Any] | None = None) -> PostureResult:
        """Ramp the loads of one posture from the swollen state; measure at the end (or stop).

        ``deadline`` (time.time() seconds, rank 0's clock): the ramp stops after the first
        increment converged past it and the posture is reported at that load fraction.

        ``on_mark(k, progress)`` is called (collectively) at each converged mark
        ``self.marks[k - 1]`` below 1, with what a continuation needs besides the model state
        (``load_factor``, ``increments`` so far, ``iterations`` so far). ``resume``: such a
        ``progress`` plus ``state_dir``, a model state saved at that mark
        (:func:`spinefem.checkpoint.save_mark_state`); the ramp continues from there, with the
        same numbers as an uninterrupted one (if the state does not fit, the posture starts
        again).
        """
        seg = self.seg
        applied = self.loads(posture)
        increments, lam0, its_before = self._start(posture, resume)
        apply = self._load_path(applied)
        record = self._recorder(increments, callback)

        solver = seg.solver
        solver.load_factor = lam0
        its0 = solver.total_iterations - its_before
        start = time.perf_counter()
        error = ""
        timed_out = [False]

        def stop(rec) -> bool:
            late = deadline is not None and time.time() > deadline
            timed_out[0] = bool(seg.comm.bcast(late, root=0))
            return timed_out[0]

        try:
            for k, mark in enumerate(self.marks, start=1):
                if mark > solver.load_factor + 1e-12 and not timed_out[0]:
                    solver.solve_path(apply, end=mark, callback=record, stop=stop,
                                      control="lifting")
                    if (on_mark is not None and mark < 1.0
                            and abs(solver.load_factor - mark) <= 1e-12):
                        on_mark(k, {"load_factor": float(solver.load_factor),
                                    "increments": [dict(r) for r in increments],
                                    "iterations": int(solver.total_iterations - its0)})
            if timed_out[0] and solver.load_factor < 1.0 - 1e-12:
                error = f"{TIMED_OUT} at lambda = {solver.load_factor:.4g}"
                log.warning("posture %d: %s", posture.index, error)
        except ConvergenceError as exc:
            error = str(exc).splitlines()[0] if str(exc) else "ConvergenceError"
            apply(solver.load_factor)  # the loads of the restored, last converged state
            log.warning("posture %d: stopped at lambda = %.4g: %s", posture.index,
                        solver.load_factor, error)
        seconds = time.perf_counter() - start
        lam = float(solver.load_factor)
        m = self._measure()
        return PostureResult(index=posture.index, converged=not error and lam >= 1.0 - 1e-12,
                             load_factor=lam, seconds=seconds,
                             iterations=int(solver.total_iterations - its0),
                             applied=applied, increments=increments, error=error, **m)

    def run(self, task: Task, params: LoadModelParameters | None = None,
            callback: Callable[[PostureResult], None] | None = None) -> list[PostureResult]:
        """Every posture of a task, each from the swollen state."""
        out = []
        for posture in loads_for_task(task, params):
            res = self.run_posture(posture)
            out.append(res)
            if callback is not None:
                callback(res)
        return out


# ------------------------------------------------------------------------------------------------
# Margins.


def margins(result: PostureResult, limits: TissueLimits) -> dict[str, Any]:
    """The most loaded sector per quantity and its margin to the limit; IDP vs in vivo.

    The fibre strain and stress are judged on the sectors' 95 % volume quantiles
    (``fibre_stretch_p95``, ``fibre_stress_MPa_p95``; this module's docstring says why); the
    largest cell values are reported beside them (``raw_max``), not judged.
    """
    def judged(quantity: str, limit: float, zero: float) -> dict[str, Any]:
        # fraction of the way from the unloaded value (stretch 1, stress 0) to the limit
        lv, sec, value = result.peak(f"{quantity}_p95")
        rlv, rsec, raw = result.peak(quantity)
        return {"level": lv, "sector": sec, "value": value, "measure": "p95", "limit": limit,
                "margin": limit - value, "fraction_of_limit": (value - zero) / (limit - zero),
                "raw_max": {"level": rlv, "sector": rsec, "value": raw,
                            "fraction_of_limit": (raw - zero) / (limit - zero)}}

    idp = max(result.idp_MPa.values()) if result.idp_MPa else float("nan")
    return {
        "fibre_stretch": judged("fibre_stretch", limits.fibre_failure_stretch, 1.0),
        "fibre_stress_MPa": judged("fibre_stress_MPa", limits.lamella_strength_MPa, 0.0),
        "idp_MPa": {"value": idp,
                    "in_vivo_lifting_round_back": limits.idp_lifting_round_back_MPa,
                    "in_vivo_lifting_bent_knees": limits.idp_lifting_bent_knees_MPa,
                    "in_vivo_standing": limits.idp_standing_MPa,
                    "ratio_to_round_back": idp / limits.idp_lifting_round_back_MPa},
    }


# ------------------------------------------------------------------------------------------------
# A whole task: loads, FE, files and figures.
