"""Where the discs and vertebrae sit in the segment frame (x anterior, y left, z cranial; mm).

Each disc is built in its level frame and placed by X = origin + R x, with R a rotation about +y by
the disc's mid-plane tilt (positive = anterior edge down, as the sacral slope). The chain, from the
sacrum up (vertebral body faces taken as parallel; w = wedge angle of a disc, s = sacral slope):

    tilt(S1 axis) = s,   tilt(L5 axis) = s - w(L5-S1),   tilt(L4 axis) = tilt(L5) - w(L4-L5)
    tilt(L5-S1 mid-plane) = tilt(L5) + w(L5-S1) / 2,   tilt(L4-L5 mid-plane) = tilt(L5) - w(L4-L5)/2

The L5 body centre is the origin. The bony endplates belong to the vertebral bodies: a disc's
interface surface (outer face of its endplate layer, where it is tied to the vertebra) lies
``endplate_thickness`` inside the body, whose faces are ``body_height / 2`` from its centre.
Each disc's centroid axis passes through the centres of its two vertebral bodies' faces.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .anatomy import DiscAnatomy, SegmentAnatomy

__all__ = ["BODIES", "LEVEL_BODIES", "Frame", "body_frames", "level_frames", "rotation_y"]

BODIES: tuple[str, ...] = ("L4", "L5", "S1")
#: The (cranial, caudal) vertebrae of each level.
LEVEL_BODIES: dict[str, tuple[str, str]] = {"L4-L5": ("L4", "L5"), "L5-S1": ("L5", "S1")}


def rotation_y(angle_deg: float) -> np.ndarray:
    """Rotation matrix about +y by angle_deg (positive tips +x towards -z)."""
    a = math.radians(angle_deg)
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


@dataclass(frozen=True)
class Frame:
    """A local frame: X = origin + rotation @ x (mm); tilt_deg the rotation about +y."""

    origin: np.ndarray
    rotation: np.ndarray
    tilt_deg: float

    def to_global(self, x: npt.ArrayLike) -> np.ndarray:
        """Map local points (..., 3) to the segment frame."""
        return np.asarray(x, dtype=float) @ self.rotation.T + self.origin

    def to_local(self, x: npt.ArrayLike) -> np.ndarray:
        """Map segment-frame points (..., 3) to this frame."""
        return (np.asarray(x, dtype=float) - self.origin) @ self.rotation

    def vector(self, v: npt.ArrayLike) -> np.ndarray:
        """Rotate local vectors (..., 3) to the segment frame."""
        return np.asarray(v, dtype=float) @ self.rotation.T

    def to_dict(self) -> dict:
        """JSON-ready form."""
        return {"origin": self.origin.tolist(), "rotation": self.rotation.tolist(),
                "tilt_deg": self.tilt_deg}

    @classmethod
    def from_dict(cls, d: dict) -> Frame:
        """Inverse of :meth:`to_dict`."""
        return cls(np.array(d["origin"], dtype=float), np.array(d["rotation"], dtype=float),
                   float(d["tilt_deg"]))


def _frame(origin: npt.ArrayLike, tilt: float) -> Frame:
    return Frame(np.asarray(origin, dtype=float), rotation_y(tilt), float(tilt))


def _mid_height(disc: DiscAnatomy) -> float:
    """Soft height at the centroid (x = 0), mm."""
    pts = disc.outline()
    h_a, h_p = disc.heights()
    x_min, x_max = pts[:, 0].min(), pts[:, 0].max()
    return float(h_p + (h_a - h_p) * (0.0 - x_min) / (x_max - x_min))


def _tilts(anatomy: SegmentAnatomy) -> dict[str, float]:
    w45, w51 = anatomy.l4_l5.wedge_angle_deg(), anatomy.l5_s1.wedge_angle_deg()
    s1 = anatomy.sacral_slope_deg
    l5 = s1 - w51
    return {"S1": s1, "L5": l5, "L4": l5 - w45, "L5-S1": l5 + w51 / 2, "L4-L5": l5 - w45 / 2}


def level_frames(anatomy: SegmentAnatomy) -> dict[str, Frame]:
    """The level frame of each disc in the segment frame."""
    tilt = _tilts(anatomy)
    r5 = rotation_y(tilt["L5"])
    out = {}
    d: DiscAnatomy = anatomy.l4_l5
    half = _mid_height(d) / 2 + d.endplate_thickness
    p = r5 @ np.array([0.0, 0.0, anatomy.l5_body_height / 2 - d.endplate_thickness])
    out["L4-L5"] = _frame(p - rotation_y(tilt["L4-L5"]) @ np.array([0.0, 0.0, -half]),
                          tilt["L4-L5"])
    d = anatomy.l5_s1
    half = _mid_height(d) / 2 + d.endplate_thickness
    p = r5 @ np.array([0.0, 0.0, -(anatomy.l5_body_height / 2 - d.endplate_thickness)])
    out["L5-S1"] = _frame(p - rotation_y(tilt["L5-S1"]) @ np.array([0.0, 0.0, half]),
                          tilt["L5-S1"])
    return out


def body_frames(anatomy: SegmentAnatomy) -> dict[str, Frame]:
    """Frame of each vertebral body: origin at its centre, z along its axis."""
    tilt = _tilts(anatomy)
    lv = level_frames(anatomy)
    d45, d51 = anatomy.l4_l5, anatomy.l5_s1
    top = lv["L4-L5"].to_global([0.0, 0.0, _mid_height(d45) / 2 + d45.endplate_thickness])
    bottom = lv["L5-S1"].to_global([0.0, 0.0, -(_mid_height(d51) / 2 + d51.endplate_thickness)])
    l4 = top + rotation_y(tilt["L4"]) @ np.array(
        [0.0, 0.0, anatomy.l4_body_height / 2 - d45.endplate_thickness])
    s1 = bottom + rotation_y(tilt["S1"]) @ np.array(
        [0.0, 0.0, -(anatomy.s1_body_height / 2 - d51.endplate_thickness)])
    return {"L4": _frame(l4, tilt["L4"]), "L5": _frame(np.zeros(3), tilt["L5"]),
            "S1": _frame(s1, tilt["S1"])}
