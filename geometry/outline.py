"""Disc cross-section outlines: the parametric kidney shape and user outlines from CSV.

Also the polygon operations the mesher needs (area, centroid, self-intersection, resampling).

Coordinates are in the disc's own transverse plane, mm: x anterior, y left. Outlines are closed
polygons given without repeating the first point, counter-clockwise seen from cranial (+z).
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np
import numpy.typing as npt

from spinefem.errors import InputError

__all__ = [
    "MAX_COORDINATE",
    "MIN_AREA",
    "MIN_POINTS",
    "Curve",
    "area",
    "centroid",
    "kidney",
    "load_outline",
    "self_intersects",
    "validate_outline",
]

#: The fewest points a user outline may have.
MIN_POINTS = 8
#: The largest coordinate (mm) and the smallest enclosed area (mm^2) of a user outline: a lumbar
#: disc is some 50 mm wide and encloses about 1500 mm^2, so anything outside these is in other
#: units or degenerate.
MAX_COORDINATE = 500.0
MIN_AREA = 1.0


def area(p: npt.ArrayLike) -> float:
    """Signed area of a closed polygon (shoelace), mm^2: A = 1/2 sum (x_i y_{i+1} - x_{i+1} y_i)."""
    p = np.asarray(p, dtype=float)
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def centroid(p: npt.ArrayLike) -> np.ndarray:
    """Area centroid of a closed polygon, mm."""
    p = np.asarray(p, dtype=float)
    x, y = p[:, 0], p[:, 1]
    cross = x * np.roll(y, -1) - np.roll(x, -1) * y
    a = 0.5 * cross.sum()
    cx = np.sum((x + np.roll(x, -1)) * cross) / (6.0 * a)
    cy = np.sum((y + np.roll(y, -1)) * cross) / (6.0 * a)
    return np.array([cx, cy])


def kidney(width: float, depth: float, concavity: float, squareness: float,
           n: int = 720) -> np.ndarray:
    """Kidney-shaped outline, centred on its area centroid, counter-clockwise.

    A superellipse |x/(depth/2)|^s + |y/(width/2)|^s = 1 (s = squareness; 2 is an ellipse) whose
    posterior wall is pushed anteriorly by concavity * (1 - (y/(0.35 width))^2)^2 where
    |y| < 0.35 width, faded in over the posterior half (the posterior concavity of the
    endplate), then rescaled in x so that the antero-posterior extent is exactly ``depth``.
    """
    t = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    c, s = np.cos(t), np.sin(t)
    e = 2.0 / squareness
    x = 0.5 * depth * np.sign(c) * np.abs(c) ** e
    y = 0.5 * width * np.sign(s) * np.abs(s) ** e
    half = 0.35 * width
    bump = np.clip(1.0 - (y / half) ** 2, 0.0, None) ** 2
    weight = np.clip(-x / (0.5 * depth), 0.0, 1.0) ** 2
    x = x + concavity * bump * weight
    x = depth * (x - x.min()) / (x.max() - x.min())  # restore the antero-posterior extent
    p = np.column_stack([x, y])
    return p - centroid(p)


def self_intersects(p: npt.ArrayLike) -> bool:
    """Whether any two non-adjacent edges of the closed polygon cross or touch."""
    p = np.asarray(p, dtype=float)
    m = len(p)
    a, b = p, np.roll(p, -1, axis=0)
    i, j = np.triu_indices(m, k=2)
    keep = ~((i == 0) & (j == m - 1))  # first and last edge share a vertex
    i, j = i[keep], j[keep]

    def orient(o, q, r):
        return np.sign((q[:, 0] - o[:, 0]) * (r[:, 1] - o[:, 1])
                       - (q[:, 1] - o[:, 1]) * (r[:, 0] - o[:, 0]))

    p1, p2, p3, p4 = a[i], b[i], a[j], b[j]
    d1, d2 = orient(p3, p4, p1), orient(p3, p4, p2)
    d3, d4 = orient(p1, p2, p3), orient(p1, p2, p4)
    proper = (d1 * d2 < 0) & (d3 * d4 < 0)
    # collinear touching: an endpoint lies on the other segment
    def on_seg(o, q, r, d):
        lo, hi = np.minimum(o, q), np.maximum(o, q)
        return (d == 0) & np.all((lo <= r) & (r <= hi), axis=1)

    touch = on_seg(p3, p4, p1, d1) | on_seg(p3, p4, p2, d2) | on_seg(p1, p2, p3, d3) | on_seg(
        p1, p2, p4, d4)
    return bool(np.any(proper | touch))


def validate_outline(p: npt.ArrayLike, name: str = "outline") -> np.ndarray:
    """Check a user outline and return it counter-clockwise and centred on its centroid.

    Raises InputError (one line naming ``name``) for fewer than MIN_POINTS points, non-finite
    values, a coordinate beyond MAX_COORDINATE mm, a self-intersecting polygon, one enclosing
    less than MIN_AREA mm^2, or one that is not star-shaped about its centroid (the O-grid joins
    the centroid region to every boundary point by straight radial lines).
    """
    pts = np.asarray(p, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise InputError(f"{name}: expected points with two coordinates (x, y) in mm, got shape "
                         f"{pts.shape}")
    if len(pts) > 1 and np.allclose(pts[0], pts[-1]):
        pts = pts[:-1]
    if len(pts) < MIN_POINTS:
        raise InputError(f"{name}: {len(pts)} points given, at least {MIN_POINTS} are needed")
    if not np.all(np.isfinite(pts)):
        raise InputError(f"{name}: contains a non-finite coordinate")
    if np.abs(pts).max() > MAX_COORDINATE:
        raise InputError(f"{name}: a coordinate is beyond +-{MAX_COORDINATE:g} mm; give the "
                         "outline in mm")
    if self_intersects(pts):
        raise InputError(f"{name}: the outline self-intersects; give a simple closed polygon")
    if abs(area(pts)) < MIN_AREA:
        raise InputError(f"{name}: the outline encloses {abs(area(pts)):.3g} mm^2, less than "
                         f"{MIN_AREA:g} mm^2; give a disc outline in mm (collinear or coincident "
                         "points enclose nothing)")
    if area(pts) < 0.0:
        pts = pts[::-1].copy()
    pts = pts - centroid(pts)
    if not is_star_shaped(pts):
        raise InputError(f"{name}: the outline is not star-shaped about its centroid; every ray "
                         "from the centroid must cross it once")
    return pts


def is_star_shaped(p: npt.ArrayLike) -> bool:
    """Whether the polar angle about the origin increases strictly around the polygon, once."""
    p = np.asarray(p, dtype=float)
    ang = np.unwrap(np.arctan2(p[:, 1], p[:, 0]))
    steps = np.diff(np.append(ang, ang[0] + 2.0 * math.pi))
    return bool(np.all(steps > 0.0) and math.isclose(ang[-1] - ang[0] + steps[-1],
                                                     2.0 * math.pi, rel_tol=1e-9))


def load_outline(path: str | Path) -> np.ndarray:
    """Read a user outline from CSV: columns x, y in mm ('#' comment lines and a header allowed).

    Returns the validated outline (counter-clockwise, centred on its area centroid).
    """
    path = Path(path)
    name = f"outline_csv '{path}'"
    if not path.is_file():
        raise InputError(f"{name}: file does not exist")
    try:  # utf-8-sig: spreadsheets save CSV with a byte-order mark
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{name}: cannot read ({exc.__class__.__name__}); give a readable UTF-8 "
                         "CSV file of x, y in mm") from None
    rows = []
    try:
        for lineno, row in enumerate(csv.reader(io.StringIO(text, newline="")), start=1):
            if not row or row[0].lstrip().startswith("#"):
                continue
            try:
                rows.append((float(row[0]), float(row[1])))
            except (ValueError, IndexError):
                if not rows and lineno <= 2 and not _is_number(row[0]):
                    continue  # header line
                raise InputError(f"{name}: line {lineno} is not two numbers x, y in mm: "
                                 f"{','.join(row)[:60]!r}") from None
    except csv.Error as exc:
        raise InputError(f"{name}: not a CSV file ({exc}); give lines of x, y in mm") from None
    return validate_outline(np.array(rows, dtype=float).reshape(-1, 2), name)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


class Curve:
    """A closed polygon (counter-clockwise, star-shaped about the origin) walked by arc length."""

    def __init__(self, points: npt.ArrayLike):
        self.p = np.asarray(points, dtype=float)
        seg = np.linalg.norm(np.roll(self.p, -1, axis=0) - self.p, axis=1)
        self.s = np.concatenate([[0.0], np.cumsum(seg)])
        self.length = float(self.s[-1])

    def point(self, s: npt.ArrayLike) -> np.ndarray:
        """Points at arc lengths s (mm, taken modulo the length)."""
        sm = np.mod(np.asarray(s, dtype=float), self.length)
        closed = np.vstack([self.p, self.p[:1]])
        return np.column_stack([np.interp(sm, self.s, closed[:, 0]),
                                np.interp(sm, self.s, closed[:, 1])])

    def arclength_at_angle(self, theta: float) -> float:
        """Arc length (from point 0) where the ray from the origin at angle theta (rad) crosses."""
        d = np.array([math.cos(theta), math.sin(theta)])
        a, b = self.p, np.roll(self.p, -1, axis=0)
        cross_a = a[:, 0] * d[1] - a[:, 1] * d[0]
        cross_b = b[:, 0] * d[1] - b[:, 1] * d[0]
        hit = (np.sign(cross_a) != np.sign(cross_b)) | (cross_a == 0.0)
        for k in np.flatnonzero(hit):
            denom = cross_a[k] - cross_b[k]
            f = 0.0 if denom == 0.0 else cross_a[k] / denom
            q = a[k] + f * (b[k] - a[k])
            if q @ d > 0.0:
                return float(self.s[k] + f * (self.s[k + 1] - self.s[k]))
        raise InputError(f"outline: no boundary point at angle {math.degrees(theta):.1f} deg")
