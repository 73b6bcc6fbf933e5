"""The structured hexahedral disc in its level frame, built with numpy.

Cross-section (an O-grid, counter-clockwise seen from cranial):

- the outer boundary carries ``circumferential`` nodes, with a node exactly on every sector
  boundary ray (angles from the area centroid) and nodes spaced evenly by arc length within each
  sector, the counts proportional to the sector arc lengths (mirror-symmetric);
- the nucleus boundary is the outer polygon scaled by sqrt(f) about the centroid (and shifted by
  ``nucleus_shift``), so its area is exactly f times the disc polygon's;
- the annulus: ``radial`` straight layers between the two boundaries;
- the nucleus: a core of m x m cells (4 m = circumferential) inside ``nucleus_ring`` layers,
  placed harmonically (graph Laplacian), in the plane or, if that is worse, in a reference disc
  mapped radially onto the nucleus.

The cross-section is then extruded through the height: ``endplate`` layers of the caudal bony
endplate, ``height`` layers of soft disc with the linear wedge h(x), and ``endplate`` cranial
layers. Everything (counts per direction) multiplies by ``refine``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

from spinefem.errors import InputError
from spinefem.parameters import param, validate

from .anatomy import DiscAnatomy
from .outline import Curve, area
from .quality import scaled_jacobians
from .tags import Region, Surface

__all__ = ["DiscGrid", "MeshDivisions", "build_disc_grid", "check_not_inverted"]

# Annulus regions along the outer boundary, counter-clockwise from the anterior|antero-lateral
# boundary on the left.
_ARC_REGIONS = (Region.ANNULUS_ANTEROLATERAL_LEFT, Region.ANNULUS_LATERAL_LEFT,
                Region.ANNULUS_POSTEROLATERAL_LEFT, Region.ANNULUS_POSTERIOR,
                Region.ANNULUS_POSTEROLATERAL_RIGHT, Region.ANNULUS_LATERAL_RIGHT,
                Region.ANNULUS_ANTEROLATERAL_RIGHT, Region.ANNULUS_ANTERIOR)


#: Allowed range of every division count (at refine 1).
_DIVISIONS = (1, 1024)


@dataclass(frozen=True)
class MeshDivisions:
    """Element divisions of one disc at refine 1 (each is multiplied by ``refine``)."""

    radial: int = param(8, "-", "seed paper: 8 radial divisions of the annulus", _DIVISIONS,
                        doc="annulus, radial")
    height: int = param(8, "-", "seed paper: 8 divisions along the height", _DIVISIONS,
                        doc="soft disc, height")
    circumferential: int = param(
        48, "-", "spinefem: ~2.7 mm cells around a 130 mm outline, 7200 hexahedra per disc",
        _DIVISIONS,
        doc="around the outline (a multiple of 4)")
    nucleus_ring: int = param(4, "-", "spinefem: O-grid ring of the nucleus", _DIVISIONS,
                              doc="nucleus ring layers")
    endplate: int = param(1, "-", "spinefem: one element layer per bony endplate", _DIVISIONS,
                          doc="each bony endplate")

    def __post_init__(self) -> None:
        validate(self)
        if self.circumferential % 4 or self.circumferential < 16:
            raise InputError(f"circumferential = {self.circumferential!r} must be a multiple of "
                             "4 and at least 16")

    def scaled(self, refine: int) -> MeshDivisions:
        """The divisions multiplied by refine."""
        if isinstance(refine, bool) or not isinstance(refine, int) or refine < 1:
            raise InputError(f"refine = {refine!r} must be an integer >= 1")
        return MeshDivisions(self.radial * refine, self.height * refine,
                             self.circumferential * refine, self.nucleus_ring * refine,
                             self.endplate * refine)


@dataclass
class DiscGrid:
    """One disc's hexahedral mesh in its level frame (mm).

    nodes (n, 3); hexes (c, 8) gmsh corner order; regions (c,) Region values; facets: Surface to
    (f, 4) node indices; divisions used; 2-D figures of the cross-section.
    """

    nodes: np.ndarray
    hexes: np.ndarray
    regions: np.ndarray
    facets: dict[Surface, np.ndarray]
    divisions: MeshDivisions
    section_nodes: np.ndarray
    section_quads: np.ndarray
    section_regions: np.ndarray
    outline: np.ndarray
    x_range: tuple[float, float]
    heights: tuple[float, float]
    min_scaled_jacobian: float

    @property
    def nucleus_area_fraction(self) -> float:
        """Nucleus area / disc area of the cross-section (polygon areas)."""
        a = _quad_areas(self.section_nodes, self.section_quads)
        nuc = self.section_regions == Region.NUCLEUS
        return float(a[nuc].sum() / a.sum())


def _quad_areas(xy: np.ndarray, quads: np.ndarray) -> np.ndarray:
    p = xy[quads]
    x, y = p[..., 0], p[..., 1]
    return 0.5 * np.sum(x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y, axis=1)


def _quad_quality(xy: np.ndarray, quads: np.ndarray) -> float:
    """Minimum corner scaled Jacobian of quadrilaterals: min cross(e1, e2) / (|e1| |e2|)."""
    p = xy[quads]
    e1 = np.roll(p, -1, axis=1) - p
    e2 = np.roll(p, 1, axis=1) - p
    cross = e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0]
    norm = np.linalg.norm(e1, axis=-1) * np.linalg.norm(e2, axis=-1)
    return float(np.min(cross / norm))


def _sector_counts(lengths: np.ndarray, total: int) -> np.ndarray:
    """Nodes per arc (order of _ARC_REGIONS), proportional to arc length, summing to total.

    Mirror-symmetric; anterior and posterior counts even so that a node sits on the midline.
    """
    # groups: (arc indices, multiplicity); A = 7, P = 3 carry 2 "half" units each
    groups = [((7,), 2), ((3,), 2), ((0, 6), 1), ((1, 5), 1), ((2, 4), 1)]
    per = total * np.array([lengths[list(idx)].mean() for idx, _ in groups]) / lengths.sum()
    counts = np.array([max(2, 2 * round(p / 2)) if mult == 2 else max(1, round(p))
                       for p, (_, mult) in zip(per, groups, strict=True)], dtype=int)
    weight = np.array([1 if m == 2 else 2 for _, m in groups])  # nodes added per unit step

    def used(c):
        return int(sum(c[g] * (1 if m == 2 else 2) for g, (_, m) in enumerate(groups)))

    while used(counts) != total:
        diff = total - used(counts)
        step = np.array([2 if m == 2 else 1 for _, m in groups])
        # try each group; pick the one with the smallest relative error after the change
        best, best_err = None, math.inf
        for g in range(len(groups)):
            trial = counts[g] + np.sign(diff) * step[g]
            if trial < step[g] or abs(np.sign(diff) * step[g] * weight[g]) > abs(diff):
                continue
            err = abs(trial - per[g]) / per[g] - abs(counts[g] - per[g]) / per[g]
            if err < best_err:
                best, best_err = g, err
        if best is None:
            raise InputError(f"circumferential = {total} cannot place the sector boundaries; "
                             "increase it")
        counts[best] += int(np.sign(diff)) * step[best]
    out = np.zeros(8, dtype=int)
    for g, (idx, _) in enumerate(groups):
        for i in idx:
            out[i] = counts[g]
    return out


def build_disc_grid(disc: DiscAnatomy, divisions: MeshDivisions,
                    include_nucleus: bool = True) -> DiscGrid:
    """Build the hexahedral mesh of one disc in its level frame; raise InputError if inverted."""
    div = divisions
    pts = disc.outline()
    curve = Curve(pts)
    nc, nr, nq = div.circumferential, div.radial, div.nucleus_ring
    m = nc // 4

    # -- outer boundary nodes with sector boundaries on nodes --------------------------------
    a = disc.sector_angles_deg()
    bounds_deg = [a[0], a[1], a[2], a[3], 360 - a[3], 360 - a[2], 360 - a[1], 360 - a[0]]
    s_b = np.array([curve.arclength_at_angle(math.radians(t)) for t in bounds_deg])
    s_b = s_b[0] + np.mod(s_b - s_b[0], curve.length)
    if np.any(np.diff(s_b) <= 0.0):
        raise InputError("sector angles: the sector boundaries do not follow each other around "
                         "the outline")
    s_ends = np.append(s_b, s_b[0] + curve.length)
    lengths = np.diff(s_ends)
    counts = _sector_counts(lengths, nc)
    s_nodes = np.concatenate([np.linspace(s_ends[j], s_ends[j + 1], counts[j], endpoint=False)
                              for j in range(8)])
    outer = curve.point(s_nodes)
    seg_region = np.repeat(np.array([int(r) for r in _ARC_REGIONS]), counts)

    # -- nucleus boundary and annulus layers ----------------------------------------------------
    shift = np.array([disc.nucleus_shift, 0.0])
    inner = math.sqrt(disc.nucleus_fraction) * outer + shift
    centre = shift

    # node numbering: core (m+1)^2, then ring layers 1..nq, then annulus layers 1..nr
    n_core = (m + 1) ** 2
    n_nodes = n_core + (nq + nr) * nc
    xy = np.zeros((n_nodes, 2))

    def core_index(i, j):
        return np.asarray(i) * (m + 1) + np.asarray(j)

    # core boundary walk: position p -> core (i, j), starting at the anterior-right corner
    p = np.arange(nc)
    side, off = divmod(p, m)
    ci = np.select([side == 0, side == 1, side == 2, side == 3], [m, m - off, 0, off])
    cj = np.select([side == 0, side == 1, side == 2, side == 3], [off, m, m - off, 0])
    # align the corner with the outer node nearest to the nucleus bounding-box diagonal
    ext = inner - centre
    corner_angle = -math.atan2(np.abs(ext[:, 1]).max(), np.abs(ext[:, 0]).max())
    node_angle = np.arctan2(outer[:, 1], outer[:, 0])
    k0 = int(np.argmin(np.abs(np.angle(np.exp(1j * (node_angle - corner_angle))))))
    walk = core_index(ci, cj)[np.mod(np.arange(nc) - k0, nc)]  # ring layer 0, index k

    def ring(layer: int) -> np.ndarray:
        """Node indices of ring layer 0 (core boundary) .. nq (nucleus boundary) .. nq + nr."""
        if layer == 0:
            return walk
        return n_core + (layer - 1) * nc + np.arange(nc)

    # initial core: a rectangle half the nucleus extent, then rings by linear interpolation
    xi = np.linspace(-1.0, 1.0, m + 1)
    half = 0.5 * np.abs(ext).max(axis=0)
    core_xy = centre + np.stack(np.meshgrid(xi * half[0], xi * half[1], indexing="ij"), axis=-1)
    xy[:n_core] = core_xy.reshape(-1, 2)
    for layer in range(1, nq + 1):
        f = layer / nq
        xy[ring(layer)] = (1 - f) * xy[walk] + f * inner
    for layer in range(1, nr + 1):
        f = layer / nr
        xy[ring(nq + layer)] = (1 - f) * inner + f * outer

    # quads
    gi, gj = np.meshgrid(np.arange(m), np.arange(m), indexing="ij")
    ii, jj = gi.ravel(), gj.ravel()
    core_q = np.column_stack([core_index(ii, jj), core_index(ii + 1, jj),
                              core_index(ii + 1, jj + 1), core_index(ii, jj + 1)])
    k, k1 = np.arange(nc), np.roll(np.arange(nc), -1)
    band = [np.column_stack([ring(lay)[k], ring(lay + 1)[k], ring(lay + 1)[k1], ring(lay)[k1]])
            for lay in range(nq + nr)]
    quads = np.vstack([core_q, *band])
    qregion = np.concatenate([np.full(len(core_q) + nq * nc, int(Region.NUCLEUS)),
                              np.tile(seg_region, nr)])

    # Nucleus interior, two harmonic placements of the O-grid graph (boundary ring nq fixed),
    # keeping the better: (a) the graph Laplacian solved in the physical plane (smooth, but it
    # may fold in a strongly concave nucleus); (b) solved in a convex reference disc whose
    # boundary nodes sit at the nucleus boundary's polar angles (a valid embedding by Tutte's
    # theorem), mapped radially onto the star-shaped nucleus: x = c + rho R(phi) (cos, sin)(phi).
    nuc_q = quads[: len(core_q) + nq * nc]
    edges = np.vstack([nuc_q[:, [0, 1]], nuc_q[:, [1, 2]], nuc_q[:, [2, 3]], nuc_q[:, [3, 0]]])
    adj = sp.coo_matrix((np.ones(2 * len(edges)), (np.r_[edges[:, 0], edges[:, 1]],
                                                   np.r_[edges[:, 1], edges[:, 0]])),
                        shape=(n_nodes, n_nodes)).tocsr()
    adj.data[:] = 1.0  # duplicate edges (shared by two quads) count once
    deg = np.asarray(adj.sum(axis=1)).ravel()
    free = np.zeros(n_nodes, dtype=bool)
    free[:n_core] = True
    for layer in range(1, nq):
        free[ring(layer)] = True
    fixed = ring(nq)
    fi = np.flatnonzero(free)
    lap = (sp.diags(deg) - adj).tocsr()
    lap_ff = lap[fi][:, fi].tocsc()
    lap_fb = lap[fi][:, fixed]

    def harmonic(boundary: np.ndarray) -> np.ndarray:
        rhs = -(lap_fb @ boundary)
        return np.column_stack([spsolve(lap_ff, rhs[:, c]) for c in range(2)])

    physical = xy.copy()
    physical[fi] = harmonic(inner)
    rel = inner - centre
    phi_b = np.arctan2(rel[:, 1], rel[:, 0])
    r_b = np.hypot(rel[:, 0], rel[:, 1])
    ref = harmonic(np.column_stack([np.cos(phi_b), np.sin(phi_b)]))
    rho, phi = np.hypot(ref[:, 0], ref[:, 1]), np.arctan2(ref[:, 1], ref[:, 0])
    order = np.argsort(phi_b)
    radius = np.interp(phi, phi_b[order], r_b[order], period=2.0 * math.pi)
    mapped = xy.copy()
    mapped[fi] = centre + (rho * radius)[:, None] * np.column_stack([np.cos(phi), np.sin(phi)])
    q_phys, q_map = _quad_quality(physical, nuc_q), _quad_quality(mapped, nuc_q)
    xy = physical if q_phys >= q_map else mapped

    q_area = _quad_areas(xy, quads)
    if np.any(q_area <= 0.0):
        raise InputError("outline: the cross-section mesh folds (an inverted quadrilateral); "
                         "the outline is too concave for the O-grid")

    # -- extrusion through the height ---------------------------------------------------------
    h_a, h_p = disc.heights()
    x_min, x_max = float(pts[:, 0].min()), float(pts[:, 0].max())
    t = disc.endplate_thickness
    h = h_p + (h_a - h_p) * (xy[:, 0] - x_min) / (x_max - x_min)
    ne, nh = div.endplate, div.height
    n_lev = 2 * ne + nh + 1
    z = np.empty((n_lev, n_nodes))
    for lev in range(n_lev):
        if lev <= ne:
            z[lev] = -h / 2 - t + t * lev / ne
        elif lev <= ne + nh:
            z[lev] = -h / 2 + h * (lev - ne) / nh
        else:
            z[lev] = h / 2 + t * (lev - ne - nh) / ne
    nodes = np.column_stack([np.tile(xy, (n_lev, 1)), z.ravel()])

    n2 = n_nodes
    layers = np.arange(n_lev - 1)
    hexes = np.concatenate([np.hstack([quads + lay * n2, quads + (lay + 1) * n2])
                            for lay in layers])
    lay_of = np.repeat(layers, len(quads))
    regions = np.tile(qregion, len(layers))
    regions[lay_of < ne] = int(Region.ENDPLATE_CAUDAL)
    regions[lay_of >= ne + nh] = int(Region.ENDPLATE_CRANIAL)

    soft = np.arange(ne, ne + nh)
    outer_edges = np.column_stack([ring(nq + nr)[k], ring(nq + nr)[k1]])
    inner_edges = np.column_stack([ring(nq)[k], ring(nq)[k1]])

    def side_faces(e):
        return np.concatenate([np.column_stack([e[:, 0] + lay * n2, e[:, 1] + lay * n2,
                                                e[:, 1] + (lay + 1) * n2,
                                                e[:, 0] + (lay + 1) * n2]) for lay in soft])

    facets = {
        Surface.INTERFACE_CAUDAL: quads.copy(),
        Surface.INTERFACE_CRANIAL: quads + (n_lev - 1) * n2,
        Surface.OUTER_ANNULUS: side_faces(outer_edges),
        Surface.NUCLEUS_BOUNDARY: side_faces(inner_edges),
    }

    if not include_nucleus:
        keep = ~((regions == int(Region.NUCLEUS)) & (lay_of >= ne) & (lay_of < ne + nh))
        hexes, regions = hexes[keep], regions[keep]

    # drop unused nodes
    used = np.zeros(len(nodes), dtype=bool)
    used[hexes.ravel()] = True
    renum = np.cumsum(used) - 1
    nodes = nodes[used]
    hexes = renum[hexes]
    facets = {s: renum[f] for s, f in facets.items()}

    min_sj = check_not_inverted(nodes, hexes)
    return DiscGrid(nodes=nodes, hexes=hexes, regions=regions, facets=facets, divisions=div,
                    section_nodes=xy, section_quads=quads, section_regions=qregion,
                    outline=pts, x_range=(x_min, x_max), heights=(h_a, h_p),
                    min_scaled_jacobian=min_sj)


def check_not_inverted(nodes: np.ndarray, hexes: np.ndarray) -> float:
    """Return the minimum scaled Jacobian of the hexahedra; raise InputError if any is <= 0."""
    sj = scaled_jacobians(nodes[hexes])
    min_sj = float(sj.min())
    if min_sj <= 0.0:
        raise InputError(f"mesh: {int(np.sum(sj <= 0))} inverted hexahedra (min scaled Jacobian "
                         f"{min_sj:.3f}); check the outline and heights")
    return min_sj


def polygon_area(xy: np.ndarray) -> float:
    """Area of the outline polygon, mm^2 (re-exported for reports)."""
    return area(xy)
