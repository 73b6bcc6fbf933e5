"""Disc measurements of a :class:`~spinefem.segment.Segment`: height loss, bulge, stress paths.

All functions are collective on the segment's communicator and return the same numbers on every
rank. Geometry is described in each disc's *level frame* (x anterior, y left, z along the disc
axis, origin at the cross-section centroid at mid-height), given in test-frame coordinates.

- Interface planes. The cranial and caudal interface surfaces (where the disc is tied to its
  vertebrae) are fitted, in the level frame, by planes z = a + b x + c y (exact for the
  parametric discs; least squares for others). The height fraction of a point is
  s = (z - z_caudal(x, y)) / (z_cranial(x, y) - z_caudal(x, y)).
- Disc frame at a state. The caudal body turns by R_d, the cranial one by R_c; at height
  fraction s the disc frame turns by R_s = R_d exp(s log(R_d^T R_c)) and its centre O moves to
  o_s = (1 - s) x_d(O) + s x_c(O), with x_b the rigid map of body b. A point X at fraction s is
  carried rigidly to x_s(X) = o_s + R_s (X - O): the motion of the disc with its vertebrae.
- Height (mm) at the centre: h = (x_c(P_c) - x_d(P_d)) . R_1/2 e_z with P_c, P_d the points of the
  cranial and caudal interface planes on the disc axis. Height loss = h(reference) - h (positive
  when the disc shortens), from the rigid-body dofs q only.
- Bulge (mm) of a node X of the outer annulus surface: b = (x - x_s(X)) . R_s e_r, with x the
  node's current position and e_r the unit radial vector from the disc axis in the level's
  transverse plane (outward positive), minus the same value in a reference state (normally the
  swollen neutral state). A rigid motion of the disc with its vertebrae gives b = 0. Per sector:
  the mean over the sector's nodes on the mid-height ring (the node row whose height fraction is
  nearest 1/2) and the maximum over all of its nodes.
- Stress path (the seed paper's Fig. 10): points on the mid-sagittal line y = 0 of the level
  frame at mid-height (z halfway between the interface planes), from the posterior to the
  anterior outline, as material points. At each point the DG0 Cauchy stress of the cell(s) that
  contain it (the average when the point lies on a shared face, cells ordered by their global
  input index, so the value does not depend on the partition) is resolved in the disc frame at
  mid-height: s_horizontal = -e_x . sigma e_x, s_vertical = -e_z . sigma e_z (MPa, compression
  positive).
- Nucleus stress: the volume averages over the current nucleus volume of -e_x . sigma e_x,
  -e_z . sigma e_z and -tr(sigma)/3 (the IDP), with the same disc-frame axes.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

from mpi4py import MPI

import numpy as np

from spinefem.mechanics import kinematics as kin

log = logging.getLogger(__name__)

__all__ = ["BULGE_SECTORS", "DiscMeasures", "LevelGeometry", "Snapshot", "StressPoint",
           "level_geometries"]


def _sector_table() -> dict[str, tuple[Any, ...]]:
    from spinefem.geometry import SECTORS, Region

    out: dict[str, tuple[Any, ...]] = {}
    for region in Region:
        if region.name.startswith("ANNULUS_"):
            out[region.name.removeprefix("ANNULUS_").lower()] = (region,)
    for name, regions in SECTORS.items():
        if len(regions) > 1:  # the paper's two-sided sectors (its Fig. 3)
            out[name] = tuple(regions)
    return out


#: Bulge sectors: the eight annulus regions (``anterior``, ``anterolateral_left``, ...,
#: ``posterior``) and the paper's two-sided sectors (``antero-lateral``, ``lateral``,
#: ``postero-lateral``), each a tuple of :class:`spinefem.geometry.Region`.
BULGE_SECTORS: dict[str, tuple[Any, ...]] = _sector_table()


@dataclass(frozen=True)
class LevelGeometry:
    """A disc's level frame in the test frame and its interface planes.

    origin: disc centre O (mm, test frame); axes: columns e_x, e_y, e_z of the level frame
    (test frame); cranial, caudal: plane coefficients (a, b, c) of z = a + b x + c y in the level
    frame (mm); x_posterior, x_anterior: level-frame x where the line y = 0 meets the outline.
    """

    level: str
    origin: np.ndarray
    axes: np.ndarray
    cranial: np.ndarray
    caudal: np.ndarray
    x_posterior: float
    x_anterior: float

    def to_level(self, X: np.ndarray) -> np.ndarray:
        """Test-frame points (n, 3) in level-frame coordinates."""
        return (np.atleast_2d(X) - self.origin) @ self.axes

    def to_test(self, x: np.ndarray) -> np.ndarray:
        """Level-frame points (n, 3) in test-frame coordinates."""
        return np.atleast_2d(x) @ self.axes.T + self.origin

    def plane_z(self, plane: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Height z of an interface plane at level-frame (x, y)."""
        return plane[0] + plane[1] * x + plane[2] * y

    def height_fraction(self, local: np.ndarray) -> np.ndarray:
        """Height fraction (z - z_caudal) / (z_cranial - z_caudal) at level-frame points (n, 3)."""
        zc = self.plane_z(self.cranial, local[:, 0], local[:, 1])
        zd = self.plane_z(self.caudal, local[:, 0], local[:, 1])
        return (local[:, 2] - zd) / (zc - zd)


@dataclass
class Snapshot:
    """A reference state for height loss, bulge and surface strain.

    Body dofs, per-node radial values and, per level, |F_0 t|^2 at this rank's surface points
    (:mod:`spinefem.measures.surface`; empty: strain since the mesh geometry).
    """

    q: dict[str, np.ndarray]
    radial: dict[str, np.ndarray]
    height_mm: dict[str, float]
    surface: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass(frozen=True)
class StressPoint:
    """Stress at one point of a mid-sagittal path (MPa, compression positive)."""

    level: str
    x_mm: float
    s_horizontal_MPa: float
    s_vertical_MPa: float
    region: str
    in_nucleus: bool


@dataclass
class _Surface:
    """Outer-annulus node/sector pairs owned by this rank, for one level."""

    local: np.ndarray       # owned local block index of each pair's node
    X: np.ndarray           # reference coordinates (test frame), (n, 3)
    er: np.ndarray          # radial unit vectors (test frame), (n, 3)
    s: np.ndarray           # height fraction
    sector: np.ndarray      # index into BULGE_SECTORS-by-region codes (Region value)
    mid: np.ndarray         # pair on the mid-height ring
    regions: dict[str, np.ndarray] = field(default_factory=dict)


def _outline_crossings(outline: np.ndarray) -> tuple[float, float]:
    """Smallest and largest x where the closed polygon (n, 2) crosses y = 0."""
    p, q = outline, np.roll(outline, -1, axis=0)
    xs = []
    for (x0, y0), (x1, y1) in zip(p, q, strict=True):
        if y0 == 0.0:
            xs.append(x0)
        elif (y0 < 0.0) != (y1 < 0.0) and y1 != 0.0:
            xs.append(x0 + (x1 - x0) * (0.0 - y0) / (y1 - y0))
    return float(min(xs)), float(max(xs))


def _rigid_position(q: np.ndarray, X: np.ndarray, Xb: np.ndarray) -> np.ndarray:
    return kin.rigid_map(q, X, Xb)


def level_geometries(seg: Any) -> dict[str, LevelGeometry]:
    """The :class:`LevelGeometry` of every disc of a segment (collective; the same everywhere)."""
    import dolfinx

    from spinefem.geometry import Surface, tag

    mesh = seg.formulation.mesh
    origin, Q = seg.test_frame
    lm = seg.mesh_data.landmarks
    facet_tags = seg.mesh_data.facet_tags
    fdim = mesh.topology.dim - 1
    x = mesh.geometry.x[:, :3]
    out: dict[str, LevelGeometry] = {}
    for lv in seg.levels:
        fr = lm.level_frames[lv]
        o = (np.asarray(fr.origin, dtype=float) - origin) @ Q
        axes = np.asarray(seg.level_rotation[lv], dtype=float)
        planes = []
        for side in (Surface.INTERFACE_CRANIAL, Surface.INTERFACE_CAUDAL):
            facets = facet_tags.find(tag(lv, side))
            nodes = np.unique(dolfinx.mesh.entities_to_geometry(mesh, fdim, facets))
            local = (x[nodes] - o) @ axes
            pts = np.concatenate(seg.comm.allgather(local))
            pts = np.unique(np.round(pts, 9), axis=0)
            A = np.column_stack([np.ones(len(pts)), pts[:, 0], pts[:, 1]])
            planes.append(np.linalg.lstsq(A, pts[:, 2], rcond=None)[0])
        xp, xa = _outline_crossings(np.asarray(seg.config.anatomy.disc(lv).outline()))
        out[lv] = LevelGeometry(lv, o, axes, planes[0], planes[1], xp, xa)
    return out


class DiscMeasures:
    """Measurements of the discs of a segment (see the module docstring). Collective.

    Args:
        seg: the segment (its mesh in the test frame).
        path_points: number of points of each mid-sagittal stress path.

    """

    def __init__(self, seg: Any, path_points: int = 41) -> None:
        import dolfinx

        from spinefem.errors import InputError
        from spinefem.geometry import Region, Surface, tag
        from spinefem.geometry.tags import member_code
        from spinefem.segment import LEVEL_BODIES

        if not 3 <= int(path_points) <= 1000:
            raise InputError(f"path points = {path_points} is out of range [3, 1000]")
        self.seg = seg
        self.comm: MPI.Comm = seg.comm
        self.path_points = int(path_points)
        self._bodies = LEVEL_BODIES
        mesh = seg.formulation.mesh
        facet_tags = seg.mesh_data.facet_tags
        fdim = mesh.topology.dim - 1

        self.levels: dict[str, LevelGeometry] = level_geometries(seg)

        # outer annulus: (global node, region) pairs, evaluated on the rank owning the node
        V = seg.formulation.W.sub(0).collapse()[0]
        self._V = V
        imap = V.dofmap.index_map
        coords = V.tabulate_dof_coordinates()
        mesh.topology.create_connectivity(fdim, mesh.topology.dim)
        f2c = mesh.topology.connectivity(fdim, mesh.topology.dim)
        cell_tags = seg.mesh_data.cell_tags
        n_cells = mesh.topology.index_map(3).size_local + mesh.topology.index_map(3).num_ghosts
        cell_value = np.zeros(n_cells, dtype=np.int64)
        cell_value[cell_tags.indices] = cell_tags.values
        self._cell_value = cell_value
        self._surfaces: dict[str, _Surface] = {}
        for lv, geo in self.levels.items():
            facets = facet_tags.find(tag(lv, Surface.OUTER_ANNULUS))
            region_of_facet = np.array([member_code(int(cell_value[f2c.links(f)[0]]))
                                        for f in facets], dtype=np.int64)
            pairs: list[tuple[int, int]] = []
            for region in np.unique(region_of_facet):
                # remote=False: only this rank's facets (no exchange; the union is taken below)
                dofs = dolfinx.fem.locate_dofs_topological(
                    V, fdim, facets[region_of_facet == region].astype(np.int32), remote=False)
                g = imap.local_to_global(dofs.astype(np.int32))
                pairs.extend((int(d), int(region)) for d in g)
            allpairs = sorted(set().union(*self.comm.allgather(set(pairs))))
            lo, hi = imap.local_range
            mine = [(g - lo, r) for g, r in allpairs if lo <= g < hi]
            local = np.array([m[0] for m in mine], dtype=np.int64)
            X = coords[local] if local.size else np.zeros((0, 3))
            loc = geo.to_level(X) if local.size else np.zeros((0, 3))
            radial = loc.copy()
            radial[:, 2] = 0.0
            radial /= np.maximum(np.linalg.norm(radial, axis=1, keepdims=True), 1e-300)
            er = radial @ geo.axes.T
            s = geo.height_fraction(loc) if local.size else np.zeros(0)
            dist = np.abs(s - 0.5)
            dmin = self.comm.allreduce(float(dist.min()) if dist.size else np.inf, op=MPI.MIN)
            mid = dist <= dmin + 1e-6
            region_of = np.array([m[1] for m in mine], dtype=np.int64)
            surf = _Surface(local, X, er, s, region_of, mid)
            for name, regs in BULGE_SECTORS.items():
                surf.regions[name] = np.isin(region_of, [int(r) for r in regs])
            self._surfaces[lv] = surf
        self._region_names = {int(r): r.name.lower() for r in Region}
        self._locate_path(mesh)
        self._nucleus_forms: dict[str, Any] = {}
        from spinefem.measures.surface import SurfaceStrain

        #: the outer-annulus surface strain (its own points, 10 % left out at each endplate)
        self.surface = SurfaceStrain(seg)

    # ------------------------------------------------------------------ kinematics of a state
    def _q(self) -> dict[str, np.ndarray]:
        return self.seg.coupling.q_by_body

    def _frame_at(self, lv: str, s: np.ndarray, q: dict[str, np.ndarray]
                  ) -> tuple[np.ndarray, np.ndarray]:
        """(o_s (n, 3), R_s (n, 3, 3)) of the disc frame at height fractions s."""
        geo = self.levels[lv]
        cranial, caudal = self._bodies[lv]
        Xc = self.seg.bodies[cranial].reference_point
        Xd = self.seg.bodies[caudal].reference_point
        Rd = kin.rotation_matrix(q[caudal][3:])
        rel = kin.rotation_vector(Rd.T @ kin.rotation_matrix(q[cranial][3:]))
        oc = _rigid_position(q[cranial], geo.origin, Xc)[0]
        od = _rigid_position(q[caudal], geo.origin, Xd)[0]
        s = np.atleast_1d(np.asarray(s, dtype=float))
        o = (1.0 - s)[:, None] * od + s[:, None] * oc
        R = np.array([Rd @ kin.rotation_matrix(si * rel) for si in s])
        return o, R

    def height_mm(self, q: dict[str, np.ndarray] | None = None) -> dict[str, float]:
        """Disc height at the centre between the interface planes (mm), from the body dofs."""
        q = self._q() if q is None else q
        out = {}
        for lv, geo in self.levels.items():
            cranial, caudal = self._bodies[lv]
            Pc = geo.to_test(np.array([[0.0, 0.0, geo.cranial[0]]]))
            Pd = geo.to_test(np.array([[0.0, 0.0, geo.caudal[0]]]))
            xc = _rigid_position(q[cranial], Pc, self.seg.bodies[cranial].reference_point)[0]
            xd = _rigid_position(q[caudal], Pd, self.seg.bodies[caudal].reference_point)[0]
            _, R = self._frame_at(lv, np.array([0.5]), q)
            out[lv] = float((xc - xd) @ (R[0] @ geo.axes[:, 2]))
        return out

    def _radial(self) -> dict[str, np.ndarray]:
        """Radial values b = (x - x_s(X)) . R_s e_r at the owned surface pairs (mm)."""
        u = self.seg.formulation.w.sub(0).collapse()
        values = u.x.array.reshape(-1, 3)
        q = self._q()
        out = {}
        for lv, surf in self._surfaces.items():
            if not surf.local.size:
                out[lv] = np.zeros(0)
                continue
            o, R = self._frame_at(lv, surf.s, q)
            carried = o + np.einsum("nij,nj->ni", R, surf.X - self.levels[lv].origin)
            x = surf.X + values[surf.local]
            out[lv] = np.einsum("ni,nij,nj->n", x - carried, R, surf.er)
        return out

    def snapshot(self) -> Snapshot:
        """The current state as the reference of the height loss, bulge and surface strain."""
        return Snapshot(q={k: v.copy() for k, v in self._q().items()}, radial=self._radial(),
                        height_mm=self.height_mm(), surface=self.surface.squared())

    def surface_strain_pct(self, reference: Snapshot) -> dict[str, dict[str, float]]:
        """Outer-annulus surface strain since ``reference`` by level (percent).

        ``axial_max``, ``axial_min``, ``circumferential_max``, ``circumferential_min``
        (:mod:`spinefem.measures.surface`).
        """
        from spinefem.measures.surface import SurfaceSnapshot

        ref = SurfaceSnapshot(reference.surface) if reference.surface else None
        return self.surface.strain_pct(ref)

    def height_loss_mm(self, reference: Snapshot) -> dict[str, float]:
        """Height loss at the disc centre since ``reference`` (mm, shortening positive)."""
        now = self.height_mm()
        return {lv: reference.height_mm[lv] - now[lv] for lv in now}

    def bulge_mm(self, reference: Snapshot) -> dict[str, dict[str, dict[str, float]]]:
        """Radial bulge since ``reference`` by level and sector: {"mean": ..., "max": ...} (mm).

        The mean is over the sector's mid-height ring, the max over all of its nodes
        (outward positive).
        """
        radial = self._radial()
        out: dict[str, dict[str, dict[str, float]]] = {}
        for lv, surf in self._surfaces.items():
            b = radial[lv] - reference.radial[lv]
            out[lv] = {}
            for name, sel in surf.regions.items():
                ring = sel & surf.mid
                total = self.comm.allreduce(float(b[ring].sum()), op=MPI.SUM)
                count = self.comm.allreduce(int(ring.sum()), op=MPI.SUM)
                peak = self.comm.allreduce(float(b[sel].max()) if sel.any() else -np.inf,
                                           op=MPI.MAX)
                out[lv][name] = {"mean": total / count if count else float("nan"),
                                 "max": peak if np.isfinite(peak) else float("nan")}
        return out

    # ------------------------------------------------------------------ stress path
    def path_x_mm(self, level: str) -> np.ndarray:
        """Level-frame x of the path points (mm): cell-centred between the outline crossings."""
        geo = self.levels[level]
        n = self.path_points
        return geo.x_posterior + (np.arange(n) + 0.5) / n * (geo.x_anterior - geo.x_posterior)

    def _locate_path(self, mesh: Any) -> None:
        """Owned cells containing each path point, gathered with their global input index."""
        import dolfinx

        n_owned = mesh.topology.index_map(3).size_local
        tree = dolfinx.geometry.bb_tree(mesh, 3, entities=np.arange(n_owned, dtype=np.int32))
        original = mesh.topology.original_cell_index
        self._path: dict[str, list[list[tuple[int, int]]]] = {}
        self._path_cells: dict[str, list[list[int]]] = {}
        for lv, geo in self.levels.items():
            xs = self.path_x_mm(lv)
            zc = geo.plane_z(geo.cranial, xs, 0.0 * xs)
            zd = geo.plane_z(geo.caudal, xs, 0.0 * xs)
            local = np.column_stack([xs, 0.0 * xs, 0.5 * (zc + zd)])
            pts = np.ascontiguousarray(geo.to_test(local), dtype=mesh.geometry.x.dtype)
            candidates = dolfinx.geometry.compute_collisions_points(tree, pts)
            colliding = dolfinx.geometry.compute_colliding_cells(mesh, candidates, pts)
            found = [[(int(original[c]), int(c)) for c in colliding.links(i)]
                     for i in range(len(pts))]
            self._path[lv] = found
            # per point, the global input indices found anywhere (sorted, unique)
            everywhere = self.comm.allgather([[g for g, _ in f] for f in found])
            merged = [sorted({g for part in everywhere for g in part[i]}) for i in range(len(pts))]
            missing = [i for i, m in enumerate(merged) if not m]
            if missing:
                raise RuntimeError(f"{lv}: {len(missing)} stress path point(s) outside the mesh")
            self._path_cells[lv] = merged

    def _axes_now(self, lv: str) -> np.ndarray:
        """Level axes (columns, test frame) turned with the disc frame at mid-height."""
        _, R = self._frame_at(lv, np.array([0.5]), self._q())
        return R[0] @ self.levels[lv].axes

    def stress_path(self) -> list[StressPoint]:
        """Horizontal and vertical stress along each disc's mid-sagittal path (MPa)."""
        fields = self.seg.update_fields()
        stress = fields["stress"]
        arr = stress.x.array.reshape(-1, 9)
        dofmap = stress.function_space.dofmap.list
        from spinefem.geometry import Region
        from spinefem.geometry.tags import member_code

        out: list[StressPoint] = []
        for lv in self.levels:
            mine = {}
            for i, found in enumerate(self._path[lv]):
                for g, c in found:
                    mine[(i, g)] = (arr[dofmap[c, 0]].copy(), int(self._cell_value[c]))
            gathered: dict[tuple[int, int], tuple[np.ndarray, int]] = {}
            for part in self.comm.allgather(mine):
                for key, value in part.items():
                    gathered.setdefault(key, value)
            e = self._axes_now(lv)
            for i, x in enumerate(self.path_x_mm(lv)):
                cells = self._path_cells[lv][i]
                sig = np.mean([gathered[(i, g)][0] for g in cells], axis=0).reshape(3, 3)
                codes = [member_code(gathered[(i, g)][1]) for g in cells]
                out.append(StressPoint(
                    lv, float(x), float(-e[:, 0] @ sig @ e[:, 0]),
                    float(-e[:, 2] @ sig @ e[:, 2]), self._region_names[codes[0]],
                    all(c == int(Region.NUCLEUS) for c in codes)))
        return out

    # ------------------------------------------------------------------ nucleus
    def nucleus_stress(self) -> dict[str, dict[str, float]]:
        """Volume averages of the horizontal, vertical and hydrostatic nucleus stress (MPa)."""
        import dolfinx
        import ufl

        form = self.seg.formulation
        out = {}
        for lv, t in self.seg.nucleus_tags.items():
            if lv not in self._nucleus_forms:
                a = dolfinx.fem.Constant(form.mesh, np.zeros(3, dtype=dolfinx.default_scalar_type))
                Jsig = form.cauchy_stress(t) * ufl.det(form.F)
                compiled = dolfinx.fem.form(-ufl.dot(a, ufl.dot(Jsig, a)) * form.dx(t),
                                            jit_options=form.jit_options)
                self._nucleus_forms[lv] = (a, compiled)
            a, compiled = self._nucleus_forms[lv]
            volume = form.volume([t])
            e = self._axes_now(lv)
            values = []
            for k in (0, 2):
                a.value[:] = e[:, k]
                values.append(self.comm.allreduce(dolfinx.fem.assemble_scalar(compiled),
                                                  op=MPI.SUM) / volume)
            out[lv] = {"horizontal_MPa": float(values[0]), "vertical_MPa": float(values[1]),
                       "pressure_MPa": float(form.hydrostatic_pressure([t]))}
        return out
