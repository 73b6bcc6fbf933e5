"""Static link-segment model: from a lifting/carrying task to the loads at L4-L5 and L5-S1.

Frame and units: origin at the centre of the L5-S1 disc, x anterior, y left, z cranial (vertical);
lengths mm, forces N, moments N*mm inside (N*m in :meth:`PostureLoads.to_dict`). Static: no
inertia, no abdominal pressure (ignored, as in the simple sagittal models of Chaffin et al.).

Body geometry (worker of mass M and stature H, trunk a rigid link from L5-S1 to C7-T1)::

    R_T = Rz(twist) Rx(lean) Ry(flexion)              trunk orientation
    p(s) = R_T (0, 0, s)                              a point s mm up the trunk line from L5-S1
    s_45 = h_L5                                       L4-L5 (h_L5: L5 body plus one disc)
    s_sh = h_L5 + L_sp,   L_sp = f_sp H               C7-T1 taken at shoulder level (f_sp 0.24,
                                                      Gray 1918 column lengths)
    shoulders p_sh +- R_T (0, w/2, 0),  w = 0.259 H   (Winter Fig. 4.1)

Masses above each level (Winter 2009 Table 4.1, after Dempster 1955)::

    above L4-L5:  head+neck 0.081 M at s_sh + (0.936 - 0.818) H   (ear canal ~ eye height)
                  thorax+abdomen (C7-T1 to L4-L5) 0.355 M at s_45 + (1 - 0.63) L_sp
                  two arms 0.050 M each, centre 0.530 of the way from shoulder to hand
                  the load m_L at the hold point
    above L5-S1:  all of the above plus the L5 slice 0.139/4 M at s_45 / 2
                  (modelling choice: Dempster's abdomen, T12-L1 to L4-L5, spans four lumbar
                  motion segments; one more segment of the same mass is taken for L5)

Hold points: both_hands_front: hands at a horizontal distance d in front of L5-S1 along the
worker's facing direction (the heading turned by the twist), d = max(x_sh, H_min) unless given
(arms hang vertically in a bent posture; H_min = 250 mm, the closest a load can be held, Waters
et al. 1993); shoulder: over the shoulder;
back: R_T (-b, 0, s_45 + f_b L_sp) with b = 200 mm and f_b = 0.75 (modelling choices: a bag high
against the back); one_hand_side: under the shoulder of that side. Every parameter, its value and
its source: docs/loadmodel.md.

Net external load on the body above level i (point p_i), every weight W_k = (0, 0, -m_k g)::

    F = sum_k W_k                    M = sum_k (p_k - p_i) x W_k

Disc frame of level i: R_D,i = Rz(a_i twist) Rx(a_i lean) Ry(beta_i + a_i flexion) with the
standing mid-plane tilt beta_L5S1 = SS - w_L5S1 / 2, beta_L4L5 = SS - w_L5S1 - w_L4L5 / 2 (SS the
sacral slope, w the disc wedge angles; the L5 body wedge is neglected) and a_i the share of the
trunk rotation reaching that disc (lumbopelvic rhythm: the pelvis turns by (1 - s) theta and each
of the five lumbar levels by s theta / 5, so a_L5S1 = 1 - 0.9 s, a_L4L5 = 1 - 0.7 s; s = 0.375 after
Esola et al. 1996, the equal split between the levels a modelling choice). Columns
e1 (anterior), e2 (left), e3 (disc axis, cranial). Local components F_j = F.e_j, M_j = M.e_j:

    flexion moment  M_f = M.e2      right lateral bending moment  M_l = M.e1
    left axial rotation moment  M_a = M.e3

Single equivalent muscles along -e3 (acting on the upper body, no shear), one per plane::

    F_ext = max(M_f, 0) / d_ext      F_flx = max(-M_f, 0) / d_flx      F_lat = |M_l| / d_lat

    compression  C = -F_3 + F_ext + F_flx + F_lat
    AP shear     S = F_1   (positive: the cranial vertebra pushed anteriorly)
    lateral shear S_y = F_2 (positive: to the left)

Summing the planes' muscle forces is conservative (no co-contraction optimisation); the axial
moment is left to the disc and facets (no muscle model for twist), so the passive segment carries
C, S, S_y and the residual moment M_a e3; the bending moments M_f, M_l are carried by the muscles
and enter C. NIOSH (1981) limits on C: action limit 3400 N, maximum permissible limit 6400 N;
margins are limit - C.

Known simplifications: the muscle line of action is taken along the disc axis, so in deep flexion
all of the weight's component across the tilted disc appears as anterior shear (real lumbar
erector fascicles pull partly posteriorly and reduce it); no intra-abdominal pressure; the trunk
above L5-S1 is one rigid link (L4-L5 on it), the neck and arms follow the simple rules above.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from spinefem.errors import InputError
from spinefem.names import LEVELS
from spinefem.occupational.task import Load, Posture, Task, Worker
from spinefem.parameters import param, validate

__all__ = [
    "Anthropometry",
    "LevelLoads",
    "LoadModelParameters",
    "Muscles",
    "NioshLimits",
    "PostureLoads",
    "SpineAlignment",
    "loads_for_posture",
    "loads_for_task",
    "rotation",
]

log = logging.getLogger(__name__)

# Standard acceleration of gravity (3rd CGPM, 1901), in m/s^2: weights in N from masses in kg.
G = 9.80665

_WINTER = "Winter 2009, Biomechanics and Motor Control of Human Movement, 4th ed., Table 4.1"
_DRILLIS = ("Winter 2009 Fig. 4.1 (segment lengths after Drillis & Contini 1966)")


@dataclass(frozen=True)
class Anthropometry:
    """Segment mass fractions, centre-of-mass locations and lengths (fractions of M and H)."""

    head_neck_mass: float = param(0.081, "-", _WINTER + " (Dempster 1955): head and neck",
                                  bounds=(0.0, 0.2))
    head_com_height: float = param(0.936, "-", _DRILLIS + ": eye height 0.936 H; Dempster puts "
                                   "the head-neck centre at the ear canal, taken at eye height",
                                   bounds=(0.5, 1.0))
    arm_mass: float = param(0.050, "-", _WINTER + ": total arm (upper arm, forearm, hand), each",
                            bounds=(0.0, 0.1))
    arm_com: float = param(0.530, "-", _WINTER + ": total-arm centre, fraction of the "
                           "shoulder-to-hand distance from the shoulder", bounds=(0.0, 1.0))
    thorax_abdomen_mass: float = param(0.355, "-", _WINTER + ": thorax and abdomen, C7-T1 to "
                                       "L4-L5", bounds=(0.0, 0.6))
    thorax_abdomen_com: float = param(0.63, "-", _WINTER + ": thorax-abdomen centre, fraction "
                                      "of C7-T1 to L4-L5 from C7-T1", bounds=(0.0, 1.0))
    l5_slice_mass: float = param(0.139 / 4.0, "-", "modelling choice on " + _WINTER + ": "
                                 "Dempster's abdomen (T12-L1 to L4-L5) 0.139 spans the four "
                                 "motion segments L1 to L4; L5 gets one more segment of that "
                                 "mass (Dempster's pelvis, L4-L5 to the trochanters, holds L5 but "
                                 "no source splits it). 0 to 0.139/2 moves the stoop lift's L5-S1 "
                                 "compression by -/+10 N (0.14 %), its shear by -/+25 N "
                                 "(docs/loadmodel.md)", bounds=(0.0, 0.1))
    shoulder_height: float = param(0.818, "-", _DRILLIS + ": shoulder (glenohumeral) height",
                                   bounds=(0.5, 1.0))
    shoulder_width: float = param(0.259, "-", _DRILLIS + ": shoulder width", bounds=(0.0, 0.5))
    spine_length: float = param(0.24, "-", "Gray's Anatomy (1918, 20th ed., The vertebral "
                                "column as a whole): in the male the thoracic part about 28 cm, "
                                "the lumbar 18 cm; C7-T1 to L4-L5 = 280 + 180 - 38 (l5_height_mm) "
                                "= 422 mm = 0.24 of the 1760 mm reference stature (ICRP 89). "
                                "Lengths along the curved column: the straight link is a little "
                                "shorter", bounds=(0.1, 0.4))
    l5_height_mm: float = param(38.0, "mm", "L5 body height about 27 mm (Panjabi et al. 1992, "
                                "Spine 17:299) plus one disc, 10.8-11.3 mm mid-height "
                                "(reference/geometry_lumbosacral.csv, NEI)", bounds=(10.0, 80.0))
    min_hold_distance_mm: float = param(250.0, "mm", "Waters et al. 1993 (revised NIOSH lifting "
                                        "equation): 25 cm, the closest a load is held in front",
                                        bounds=(0.0, 1000.0))
    back_load_offset_mm: float = param(200.0, "mm", "modelling choice (a property of the bag): "
                                       "the bag against the back, as close to the body's centre "
                                       "of mass as it goes (Knapik, Harman & Reynolds 1996, Appl "
                                       "Ergon 27:207: the lowest energy cost); its centre taken "
                                       "about 90 mm (back surface at the shoulder blades) plus "
                                       "100 mm (half a filled 50 kg sack) behind the vertebral "
                                       "line. 100 to 300 mm: back-carry L5-S1 compression 800 "
                                       "to 1730 N, all below the NIOSH action limit "
                                       "(docs/loadmodel.md)", bounds=(0.0, 600.0))
    back_load_height: float = param(0.75, "-", "modelling choice: a bag carried high, centred "
                                    "between the shoulder blades at about T5, 0.75 of C7-T1 to "
                                    "L4-L5 above L4-L5 (T5 is 4.5 of the 12 thoracic vertebrae "
                                    "below C7-T1: (422 - 4.5/12 * 280) / 422 = 0.75 with the "
                                    "lengths of spine_length). 0.5 to 1.0: back-carry L5-S1 "
                                    "compression 730 to 1160 N (docs/loadmodel.md)",
                                    bounds=(0.0, 1.5))

    def __post_init__(self) -> None:
        validate(self, f"loadmodel.{type(self).__name__}")


@dataclass(frozen=True)
class SpineAlignment:
    """Standing orientation of the lumbosacral discs and how trunk flexion reaches them."""

    sacral_slope_deg: float = param(40.0, "deg", "Legaye et al. 1998 (Eur Spine J 7:99) and "
                                    "Vialle et al. 2005 (JBJS-A 87:260): about 40 deg in "
                                    "asymptomatic adults", bounds=(0.0, 70.0))
    wedge_L5S1_deg: float = param(15.65, "deg", "reference/geometry_lumbosacral.csv (NEI males)",
                                  bounds=(0.0, 30.0))
    wedge_L4L5_deg: float = param(12.06, "deg", "reference/geometry_lumbosacral.csv (NEI males)",
                                  bounds=(0.0, 30.0))
    lumbar_share: float = param(0.375, "-", "Esola et al. 1996 (Spine 21:71), 41 adults with "
                                "and without a history of low back pain: full forward bend 111 "
                                "deg, 41.6 deg lumbar and 69.4 deg at the hips; 41.6 / 111 = "
                                "0.375. Esola et al. also give the lumbar-to-hip ratio for 0-30, "
                                "30-60 and 60-90 deg of the bend: one constant share, split "
                                "equally between the five lumbar levels, is this model's "
                                "simplification",
                                bounds=(0.0, 1.0))

    def __post_init__(self) -> None:
        validate(self, f"loadmodel.{type(self).__name__}")

    def tilt_deg(self, level: str) -> float:
        """Standing forward tilt of the disc mid-plane (and axis) from the horizontal [deg]."""
        if level == "L5-S1":
            return self.sacral_slope_deg - 0.5 * self.wedge_L5S1_deg
        return self.sacral_slope_deg - self.wedge_L5S1_deg - 0.5 * self.wedge_L4L5_deg

    def share(self, level: str) -> float:
        """Fraction of the trunk rotation that turns this disc (lumbopelvic rhythm)."""
        below = {"L5-S1": 0.5, "L4-L5": 1.5}[level]  # lumbar levels below the mid-plane
        return 1.0 - self.lumbar_share + self.lumbar_share * below / 5.0


@dataclass(frozen=True)
class Muscles:
    """Moment arms of the single equivalent muscles that balance the net moment."""

    extensor_moment_arm_mm: float = param(50.0, "mm", "Chaffin, Andersson & Martin, "
                                          "Occupational Biomechanics (simple sagittal L5-S1 "
                                          "model), and NIOSH 1981 WPG: 5 cm; McGill & Norman "
                                          "1987 argue about 6 cm", bounds=(20.0, 120.0))
    flexor_moment_arm_mm: float = param(85.0, "mm", "Jorgensen et al. 2005 (Clin Biomech "
                                        "20:242), MRI standing upright (5 women): rectus "
                                        "abdominis sagittal moment arm 8.5 cm at L4/L5, 9.8 cm at "
                                        "L5/S1; the L4/L5 value for both levels (at L5-S1 the "
                                        "flexor force comes out 15 % high, conservative)",
                                        bounds=(20.0, 200.0))
    lateral_moment_arm_mm: float = param(33.0, "mm", "McGill, Patt & Norman 1988 (J Biomech "
                                         "21:329), CT at L4/L5 of 13 active men: lateral "
                                         "moment arm of the erector mass (sacrospinalis and "
                                         "multifidus) 3.26 cm from the disc centroid. One "
                                         "equivalent lateral muscle with the erector's lever: "
                                         "quadratus lumborum and the obliques, with longer "
                                         "levers, are left out, so the muscle force and the "
                                         "compression of an asymmetric task come out high "
                                         "(conservative; docs/loadmodel.md)",
                                         bounds=(20.0, 150.0))

    def __post_init__(self) -> None:
        validate(self, f"loadmodel.{type(self).__name__}")


@dataclass(frozen=True)
class NioshLimits:
    """Disc compression limits of the NIOSH Work Practices Guide for Manual Lifting (1981)."""

    action_limit_N: float = param(3400.0, "N", "NIOSH 1981, Work Practices Guide for Manual "
                                  "Lifting, DHHS (NIOSH) Pub. 81-122: action limit",
                                  bounds=(0.0, math.inf))
    maximum_permissible_limit_N: float = param(6400.0, "N", "NIOSH 1981, Work Practices Guide "
                                               "for Manual Lifting: maximum permissible limit",
                                               bounds=(0.0, math.inf))

    def __post_init__(self) -> None:
        validate(self, f"loadmodel.{type(self).__name__}")


@dataclass(frozen=True)
class LoadModelParameters:
    """Everything the link-segment model uses besides the task itself."""

    anthropometry: Anthropometry = field(default_factory=Anthropometry)
    alignment: SpineAlignment = field(default_factory=SpineAlignment)
    muscles: Muscles = field(default_factory=Muscles)
    limits: NioshLimits = field(default_factory=NioshLimits)

    def __post_init__(self) -> None:
        validate(self, "loadmodel")


# ------------------------------------------------------------------------------------------------
# Results.


@dataclass(frozen=True)
class LevelLoads:
    """Loads on one disc: forces in N, moments in N*mm, in the disc frame (e1, e2, e3)."""

    level: str
    compression_N: float
    shear_N: float
    shear_lateral_N: float
    moment_Nmm: np.ndarray  # net external (right lateral bending, flexion, left axial rotation)
    muscle_force_N: dict[str, float]
    disc_tilt_deg: float
    mass_above_kg: float
    limits: NioshLimits
    frame: np.ndarray  # columns e1 (anterior), e2 (left), e3 (disc axis) in the global frame

    @property
    def margin_to_action_limit_N(self) -> float:
        """NIOSH action limit minus compression [N] (negative: above the limit)."""
        return self.limits.action_limit_N - self.compression_N

    @property
    def margin_to_maximum_permissible_limit_N(self) -> float:
        """NIOSH maximum permissible limit minus compression [N]."""
        return self.limits.maximum_permissible_limit_N - self.compression_N

    @property
    def niosh_zone(self) -> str:
        """``below_action_limit``, ``above_action_limit`` or ``above_maximum_permissible``."""
        if self.compression_N > self.limits.maximum_permissible_limit_N:
            return "above_maximum_permissible"
        if self.compression_N > self.limits.action_limit_N:
            return "above_action_limit"
        return "below_action_limit"

    @property
    def residual_moment_Nmm(self) -> np.ndarray:
        """Moment left to the passive segment after the muscles [N*mm]: the axial part only."""
        return np.array([0.0, 0.0, self.moment_Nmm[2]])

    def to_dict(self) -> dict[str, Any]:
        """Plain dict with N and N*m values.

        ``moment_Nm`` is the magnitude of the net external moment, ``moment_components_Nm`` its
        signed components in the disc frame (the signs of :mod:`spinefem.names`),
        ``residual_moment_Nm`` what the muscles leave to the passive segment, ``disc_frame`` the
        rows e1, e2, e3 (global).
        """
        m = self.moment_Nmm / 1000.0
        return {
            "compression_N": self.compression_N,
            "shear_N": self.shear_N,
            "shear_lateral_N": self.shear_lateral_N,
            "moment_Nm": float(np.linalg.norm(m)),
            "moment_components_Nm": {"flexion": float(m[1]), "lateral_bending": float(m[0]),
                                     "axial_rotation": float(m[2])},
            "residual_moment_Nm": {"axial_rotation": float(m[2])},
            "muscle_force_N": dict(self.muscle_force_N),
            "disc_tilt_deg": self.disc_tilt_deg,
            "disc_frame": self.frame.T.tolist(),
            "mass_above_kg": self.mass_above_kg,
            "limits_N": {"action_limit": self.limits.action_limit_N,
                         "maximum_permissible_limit": self.limits.maximum_permissible_limit_N},
            "margins_N": {"action_limit": self.margin_to_action_limit_N,
                          "maximum_permissible_limit":
                              self.margin_to_maximum_permissible_limit_N},
            "niosh_zone": self.niosh_zone,
        }


@dataclass(frozen=True)
class PostureLoads:
    """Loads at every level for one posture of a task."""

    index: int
    posture: Posture
    load_distance_mm: float
    levels: dict[str, LevelLoads]

    def __getitem__(self, level: str) -> LevelLoads:
        return self.levels[level]

    def to_dict(self) -> dict[str, Any]:
        """Plain dict: posture, the load distance used, and per level the loads and margins."""
        return {
            "index": self.index,
            "posture": {k: v for k, v in dataclasses.asdict(self.posture).items()
                        if v is not None},
            "trunk_flexion_deg": self.posture.trunk_flexion_deg,
            "load_distance_mm": self.load_distance_mm,
            "levels": {name: lv.to_dict() for name, lv in self.levels.items()},
        }


# ------------------------------------------------------------------------------------------------
# The model.


def rotation(flexion_deg: float, lean_deg: float = 0.0, twist_deg: float = 0.0) -> np.ndarray:
    """R = Rz(twist) Rx(lean) Ry(flexion); flexion about +y, right lean about +x, left twist +z."""
    t, p, s = np.radians([flexion_deg, lean_deg, twist_deg])
    ry = np.array([[np.cos(t), 0.0, np.sin(t)], [0.0, 1.0, 0.0], [-np.sin(t), 0.0, np.cos(t)]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(p), -np.sin(p)], [0.0, np.sin(p), np.cos(p)]])
    rz = np.array([[np.cos(s), -np.sin(s), 0.0], [np.sin(s), np.cos(s), 0.0], [0.0, 0.0, 1.0]])
    return rz @ rx @ ry


def _masses(worker: Worker, load: Load, posture: Posture,
            a: Anthropometry) -> tuple[list[tuple[str, float, np.ndarray, bool]], float]:
    """Point masses (name, kg, position mm from L5-S1, above L4-L5?) and the load distance."""
    big_m, h = worker.body_mass_kg, worker.stature_mm
    rt = rotation(posture.trunk_flexion_deg, posture.lateral_lean_deg, posture.twist_deg)
    l_sp = a.spine_length * h
    s45, s_sh = a.l5_height_mm, a.l5_height_mm + l_sp

    def up(s: float, x: float = 0.0, y: float = 0.0) -> np.ndarray:
        return rt @ np.array([x, y, s])

    half_w = 0.5 * a.shoulder_width * h
    sh_c = up(s_sh)
    sh_left, sh_right = up(s_sh, y=half_w), up(s_sh, y=-half_w)
    # the horizontal direction the worker faces: the heading turned by the twist alone (the
    # trunk's own forward axis tips below the horizontal past 90 deg of flexion, and with a
    # lean its horizontal part swings sideways as the flexion nears 90 deg)
    facing = rotation(0.0, 0.0, posture.twist_deg) @ np.array([1.0, 0.0, 0.0])
    side_sh = sh_right if load.side == "right" else sh_left

    if load.hold == "both_hands_front":
        d = posture.load_distance_mm
        if d is None:
            d = max(float(sh_c @ facing), a.min_hold_distance_mm)
        lateral = sh_c - (sh_c @ facing) * facing
        lateral[2] = 0.0
        p_load = d * facing + lateral
        hands = [p_load + (s - sh_c) for s in (sh_left, sh_right)]
    else:
        if load.hold == "shoulder" or load.hold == "one_hand_side":
            p_load = side_sh.copy()
        else:  # back
            p_load = up(s45 + a.back_load_height * l_sp, x=-a.back_load_offset_mm)
        if posture.load_distance_mm is not None:  # override the anterior component
            p_load = p_load + (posture.load_distance_mm - p_load @ facing) * facing
        d = float(p_load @ facing)
        hands = [sh_left, sh_right]  # arms hang under the shoulders
    arms = [s + a.arm_com * (hnd - s) for s, hnd in zip((sh_left, sh_right), hands, strict=True)]

    head_s = s_sh + (a.head_com_height - a.shoulder_height) * h
    masses = [
        ("head_neck", a.head_neck_mass * big_m, up(head_s), True),
        ("thorax_abdomen", a.thorax_abdomen_mass * big_m,
         up(s45 + (1.0 - a.thorax_abdomen_com) * l_sp), True),
        ("arm_left", a.arm_mass * big_m, arms[0], True),
        ("arm_right", a.arm_mass * big_m, arms[1], True),
        ("load", load.mass_kg, p_load, True),
        ("l5_slice", a.l5_slice_mass * big_m, up(0.5 * s45), False),
    ]
    return masses, float(d)


def loads_for_posture(worker: Worker, load: Load, posture: Posture,
                      params: LoadModelParameters | None = None, index: int = 0) -> PostureLoads:
    """Net moments, compression and shear at L4-L5 and L5-S1 for one static posture."""
    params = params or LoadModelParameters()
    a, al, mu = params.anthropometry, params.alignment, params.muscles
    masses, d = _masses(worker, load, posture, a)
    rt = rotation(posture.trunk_flexion_deg, posture.lateral_lean_deg, posture.twist_deg)
    origin = {"L5-S1": np.zeros(3), "L4-L5": rt @ np.array([0.0, 0.0, a.l5_height_mm])}
    levels = {}
    for level in LEVELS:
        above = [(m, p) for name, m, p, hi in masses if hi or level == "L5-S1"]
        force = np.array([0.0, 0.0, -G * sum(m for m, _ in above)])
        moment = sum((np.cross(p - origin[level], [0.0, 0.0, -G * m]) for m, p in above),
                     np.zeros(3))
        share = al.share(level)
        tilt = al.tilt_deg(level) + share * posture.trunk_flexion_deg
        rd = rotation(tilt, share * posture.lateral_lean_deg, share * posture.twist_deg)
        f_loc, m_loc = rd.T @ force, rd.T @ moment
        m_l, m_f = float(m_loc[0]), float(m_loc[1])
        muscle = {"extensor": max(m_f, 0.0) / mu.extensor_moment_arm_mm,
                  "flexor": max(-m_f, 0.0) / mu.flexor_moment_arm_mm,
                  "lateral": abs(m_l) / mu.lateral_moment_arm_mm}
        levels[level] = LevelLoads(
            level=level,
            compression_N=float(-f_loc[2] + sum(muscle.values())),
            shear_N=float(f_loc[0]),
            shear_lateral_N=float(f_loc[1]),
            moment_Nmm=np.asarray(m_loc, dtype=float),
            muscle_force_N=muscle,
            disc_tilt_deg=float(tilt),
            mass_above_kg=float(sum(m for m, _ in above)),
            limits=params.limits,
            frame=rd,
        )
    out = PostureLoads(index=index, posture=posture, load_distance_mm=d, levels=levels)
    log.debug("posture %d: L5-S1 compression %.0f N", index, levels["L5-S1"].compression_N)
    return out


def loads_for_task(task: Task, params: LoadModelParameters | None = None) -> list[PostureLoads]:
    """Loads at L4-L5 and L5-S1 for every posture of a task (one entry per posture)."""
    if not isinstance(task, Task):
        raise InputError(f"loads_for_task: expected a Task, got {type(task).__name__}")
    return [loads_for_posture(task.worker, task.load, p, params, index=i)
            for i, p in enumerate(task.postures)]
