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
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from mpi4py import MPI

import numpy as np

from spinefem import kinematics as kin

log = logging.getLogger(__name__)

__all__ = ["BULGE_SECTORS", "DiscMeasures", "LevelGeometry", "Snapshot", "StressPoint"]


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
    """A reference state for height loss and bulge: body dofs and per-node radial values."""

    q: dict[str, np.ndarray]
    radial: dict[str, np.ndarray]
    height_mm: dict[str, float]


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


def _test_frame(seg: Any) -> tuple[np.ndarray, np.ndarray]:
    """(origin, rotation) of the segment's test frame in the segment frame.

    The rule of :class:`~spinefem.segment.Segment` (level frame of a one-level segment, L4 body
    frame of L4-S1), checked against ``seg.level_rotation``.
    """
    lm = seg.mesh_data.landmarks
    frame = lm.level_frames[seg.levels[0]] if len(seg.levels) == 1 else lm.body_frames["L4"]
    Q = np.asarray(frame.rotation, dtype=float)
    for lv in seg.levels:
        if not np.allclose(Q.T @ np.asarray(lm.level_frames[lv].rotation), seg.level_rotation[lv],
                           atol=1e-12):
            raise RuntimeError("the segment's test frame does not follow the documented rule")
    return np.asarray(frame.origin, dtype=float), Q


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
        from spinefem.segment import LEVEL_BODIES

        if not 3 <= int(path_points) <= 1000:
            raise InputError(f"path points = {path_points} is out of range [3, 1000]")
        self.seg = seg
        self.comm: MPI.Comm = seg.comm
        self.path_points = int(path_points)
        self._bodies = LEVEL_BODIES
        mesh = seg.formulation.mesh
        origin, Q = _test_frame(seg)
        lm = seg.mesh_data.landmarks
        facet_tags = seg.mesh_data.facet_tags
        fdim = mesh.topology.dim - 1
        x = mesh.geometry.x[:, :3]

        self.levels: dict[str, LevelGeometry] = {}
        for lv in seg.levels:
            fr = lm.level_frames[lv]
            o = (np.asarray(fr.origin, dtype=float) - origin) @ Q
            axes = np.asarray(seg.level_rotation[lv], dtype=float)
            planes = []
            for surf in (Surface.INTERFACE_CRANIAL, Surface.INTERFACE_CAUDAL):
                facets = facet_tags.find(tag(lv, surf))
                nodes = np.unique(dolfinx.mesh.entities_to_geometry(mesh, fdim, facets))
                local = (x[nodes] - o) @ axes
                pts = np.concatenate(self.comm.allgather(local))
                pts = np.unique(np.round(pts, 9), axis=0)
                A = np.column_stack([np.ones(len(pts)), pts[:, 0], pts[:, 1]])
                planes.append(np.linalg.lstsq(A, pts[:, 2], rcond=None)[0])
            xp, xa = _outline_crossings(np.asarray(seg.config.anatomy.disc(lv).outline()))
            self.levels[lv] = LevelGeometry(lv, o, axes, planes[0], planes[1], xp, xa)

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
            region_of_facet = np.array([int(cell_value[f2c.links(f)[0]]) % 100
                                        for f in facets], dtype=np.int64)
            pairs = []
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
        """The current state as the reference of :meth:`height_loss_mm` and :meth:`bulge_mm`."""
        return Snapshot(q={k: v.copy() for k, v in self._q().items()}, radial=self._radial(),
                        height_mm=self.height_mm())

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
        self._path_cells: dict[str, np.ndarray] = {}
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
            self._path_cells[lv] = merged  # type: ignore[assignment]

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
                codes = [gathered[(i, g)][1] % 100 for g in cells]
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


# ------------------------------------------------------------------------------------------------
# Studies: axial compression (IDP, height loss, bulge, stress path) and disc response to moments.

#: The experimental bulge and IDP-under-moments data the paper compares with, not shipped here.
NOT_SHIPPED = {
    "bulge": ("no experimental numbers shipped: the paper compares with Heuer et al. 2008 "
              "(L3-L4 disc, laser scanning), whose values are not in spinefem/data; it reports "
              "only that the experimental bulging was 12.8-30.6 % lower than its FE predictions "
              "at 7.5 N*m"),
    "idp": ("no experimental numbers shipped: the paper compares with the median and range of "
            "Heuer et al. 2007 (L4-L5, L5-S1), whose values are not in spinefem/data"),
}

ADAMS_FORCE_N = 2000.0


def _adams() -> Any:
    from spinefem.experiments import pressure_targets

    return pressure_targets()["compression_2000N_nucleus_pressure"]


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _check_resume(path: Any, name: str, params: dict[str, Any]) -> dict[str, Any] | None:
    """The case record ``path/cases/name.json`` of the same parameters, or None (rank 0 only).

    None when there is no record, or it is incomplete and saved no state to continue from. A
    complete record is kept; an incomplete one carries ``resume`` (where the state of its last
    converged mark is). A record of other parameters (options or configuration) is an
    InputError (:func:`spinefem.study.check_resume_params`).
    """
    import json

    from spinefem.study import check_resume_params

    case = path / "cases" / f"{name}.json"
    if not case.exists():
        return None
    data = json.loads(case.read_text())
    check_resume_params(case, data.get("params"), params)
    if not data.get("complete") and not data.get("resume"):
        return None
    return data


def _snapshot_arrays(snap: Snapshot) -> dict[str, np.ndarray]:
    """A Snapshot as named arrays (its radial values are this rank's), for a saved state."""
    out = {f"radial {lv}": np.asarray(v) for lv, v in snap.radial.items()}
    out.update({f"q {b}": np.asarray(v) for b, v in snap.q.items()})
    out.update({f"height {lv}": np.array(h) for lv, h in snap.height_mm.items()})
    return out


def _snapshot_from(arrays: dict[str, np.ndarray]) -> Snapshot:
    """The inverse of :func:`_snapshot_arrays`."""
    parts: dict[str, dict[str, Any]] = {"radial": {}, "q": {}, "height": {}}
    for key, value in arrays.items():
        kind, name = key.split(" ", 1)
        parts[kind][name] = value
    return Snapshot(q={k: np.array(v, dtype=float) for k, v in parts["q"].items()},
                    radial={k: np.array(v, dtype=float) for k, v in parts["radial"].items()},
                    height_mm={k: float(v) for k, v in parts["height"].items()})


@dataclass
class CompressionStudy:
    """Axial compression of a segment after the swelling pre-step (``spinefem compression``).

    Records every converged increment (force, IDP, height loss per level) and, at the final
    force, the IDP, height loss, bulge by sector, nucleus stresses and the mid-sagittal stress
    path of every disc. The single model runs on all ranks of COMM_WORLD.
    """

    config: Any
    force_N: float = 2000.0
    follower: bool = True
    segment: str = "L4-S1"
    stage: str = "intact"
    refine: int | None = None
    swelling_dT: float | None = None
    increments: int = 10
    path_points: int = 41
    result: dict[str, Any] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        from spinefem.errors import InputError
        from spinefem.protocols import parse_stage, parse_swelling_dT, segment_levels

        parse_stage(self.stage)
        segment_levels(self.segment)
        if not 0 < self.force_N <= 10000:
            raise InputError(f"--force-N {self.force_N:g} is out of range (0, 10000] N")
        if not 1 <= self.increments <= 200:
            raise InputError(f"--increments {self.increments} is out of range [1, 200]")
        if not 3 <= self.path_points <= 1000:
            raise InputError(f"--path-points {self.path_points} is out of range [3, 1000]")
        parse_swelling_dT(self.swelling_dT)

    @property
    def params(self) -> dict[str, Any]:
        """The options and the configuration that define the run (checked on --resume)."""
        from spinefem.study import config_sha256

        return {"force_N": self.force_N, "follower": self.follower, "segment": self.segment,
                "stage": self.stage, "refine": self.refine, "swelling_dT": self.swelling_dT,
                "increments": self.increments, "path_points": self.path_points,
                "config_sha256": config_sha256(self.config)}

    def marks(self) -> list[float]:
        """Ramp fractions to land on: every 1/increments, and 2000 N (the Adams load)."""
        marks = {k / self.increments for k in range(1, self.increments + 1)}
        if ADAMS_FORCE_N < self.force_N:
            marks.add(ADAMS_FORCE_N / self.force_N)
        return sorted(marks)

    def _run_case(self, comm: MPI.Comm, path: Any = None,
                  partial: dict[str, Any] | None = None) -> dict[str, Any]:
        """Swell, compress, measure (collective on ``comm``).

        With ``path``, the case record ``path/cases/compression.json`` is rewritten after every
        increment, and at each converged mark (after the swelling pre-step, then at every ramp
        point of :meth:`marks`) the model state and the swollen reference snapshot are saved to
        ``path/cases/compression.state<k>`` (the record says which). ``partial``: such a record
        of an interrupted run; the study continues from its last saved mark.
        """
        import time

        from spinefem.outputs import atomic_write_json
        from spinefem.segment import Segment
        from spinefem.study import load_mark_state, remove_states, save_mark_state

        start = time.perf_counter()
        seg = Segment(self.config, segment=self.segment, stage=self.stage, comm=comm,
                      refine=self.refine)
        meas = DiscMeasures(seg, path_points=self.path_points)
        cases = None if path is None else path / "cases"
        marks = self.marks()
        # where the state of the last saved mark is: {"state_dir", "mark", "n_rows", ...}
        saved: dict[str, Any] = {}
        resume = None
        arrays = None
        if partial is not None and cases is not None:
            info = partial["resume"]
            arrays = load_mark_state(seg, cases / info["state_dir"], extra=True)
            if arrays is None and comm.rank == 0:
                log.info("compression: the saved state does not fit this run (another number "
                         "of ranks?); the study starts again")
        if arrays is not None:
            ref = _snapshot_from(arrays)
            swelling = partial["swelling"]
            rows = list(partial["increments"][: info["n_rows"]])
            saved = dict(info)
            if info["mark"] > 0:
                resume = {**info["progress"], "load_factor": seg.solver.load_factor}
            if comm.rank == 0:
                log.info("compression: continuing from %s (%d increments kept)",
                         f"mark {info['mark']}, {rows[-1]['force_N']:g} N" if info["mark"]
                         else "the swollen state", len(rows) - 1)
        else:
            unswollen = meas.snapshot()
            seg.swell(self.swelling_dT)
            ref = meas.snapshot()
            swelling = {"idp_MPa": seg.nucleus_pressure(),
                        "height_gain_mm": {k: -v for k, v in
                                           meas.height_loss_mm(unswollen).items()},
                        "bulge_mm": {lv: {s: v["mean"] for s, v in d.items()}
                                     for lv, d in meas.bulge_mm(unswollen).items()},
                        "nucleus_stress": meas.nucleus_stress()}
            rows = [{"force_N": 0.0, "iterations": 0, "idp_MPa": swelling["idp_MPa"],
                     "height_loss_mm": {lv: 0.0 for lv in seg.levels}}]
        its0 = seg.solver.total_iterations - int(saved.get("newton_iterations", 0))

        def write(complete: bool = False) -> None:
            if cases is not None and comm.rank == 0:  # progress of a long run, kept on failure
                atomic_write_json(cases / "compression.json",
                                  {"complete": complete, "params": self.params,
                                   "increments": rows, "swelling": swelling,
                                   "seconds": time.perf_counter() - start,
                                   "resume": dict(saved) or None})

        def save(mark: int) -> None:
            if cases is None:
                return
            name = f"compression.state{mark}"
            save_mark_state(seg, cases / name, extra=_snapshot_arrays(ref))
            saved.update(state_dir=name, mark=mark, n_rows=len(rows),
                         newton_iterations=seg.solver.total_iterations - its0,
                         progress=dict(seg.progress))
            write()
            if comm.rank == 0:
                remove_states(cases, "compression", keep=name)
            self._after_mark(mark)

        def record(state: Any) -> None:
            rows.append({"force_N": state.load, "iterations": state.iterations,
                         "idp_MPa": state.idp_MPa, "height_loss_mm": meas.height_loss_mm(ref)})
            lam = seg.solver.load_factor
            at = [k for k, m in enumerate(marks, start=1) if abs(lam - m) <= 1e-12]
            if at and at[0] < len(marks):  # the last mark ends the ramp: no state needed
                save(at[0])
            else:
                write()

        if not saved:
            seg.progress = {}
            save(0)  # the swollen state
        seg.compression(self.force_N, follower=self.follower, marks=marks,
                        callback=record, resume=resume)
        bulge = meas.bulge_mm(ref)
        stress_path = meas.stress_path()
        return {
            "complete": True, "params": self.params, "increments": rows,
            "idp_MPa": seg.nucleus_pressure(), "height_loss_mm": meas.height_loss_mm(ref),
            "bulge_mm": {lv: {s: v["mean"] for s, v in d.items()} for lv, d in bulge.items()},
            "bulge_max_mm": {lv: {s: v["max"] for s, v in d.items()} for lv, d in bulge.items()},
            "nucleus_stress": meas.nucleus_stress(),
            "stress_path": [dataclasses_asdict(p) for p in stress_path],
            "swelling": swelling, "dofs": seg.dofs,
            "newton_iterations": seg.solver.total_iterations - its0,
            "converged_increments": len(rows) - 1,
            "seconds": time.perf_counter() - start, "timings": seg.solver.timings(),
        }

    def _after_mark(self, mark: int) -> None:
        """Called once the state of mark ``mark`` is on disk (mark 0: the swollen state).

        A hook for tests of interruption.
        """

    def run(self, out: Any = None, force: bool = False, resume: bool = False) -> dict[str, Any]:
        """Run the study (collective on COMM_WORLD) and write the results to ``out``.

        ``resume``: a completed run in ``out`` of the same options and configuration is reused;
        an interrupted one continues from the state of its last converged mark (the same
        numbers as an uninterrupted run). A completed run removes its saved states. Other
        options or another configuration: an InputError, before any file changes.
        """
        import time

        from spinefem.outputs import atomic_write_json, prepare_output_dir
        from spinefem.study import on_root, remove_states, remove_temporaries, run_cases

        comm = MPI.COMM_WORLD
        start = time.perf_counter()
        path = None
        done = None
        if out is not None:
            path = prepare_output_dir(out, force=force, resume=resume, comm=comm)

            def check() -> dict | None:
                (path / "cases").mkdir(exist_ok=True)
                if not resume:  # a fresh run (--force): no state of an earlier one may remain
                    remove_states(path / "cases", "compression")
                    return None
                stored = _check_resume(path, "compression", self.params)
                remove_temporaries(path, path / "cases")
                return stored

            done = on_root(comm, check)
        partial = None
        if done is not None and not done.get("complete"):
            partial, done = done, None
        if done is None:
            done = run_cases(["compression"],
                             lambda _, sub: self._run_case(sub, path, partial),
                             ranks_per_case=comm.size)[0]
            if path is not None and comm.rank == 0:
                atomic_write_json(path / "cases" / "compression.json", done)
                remove_states(path / "cases", "compression")
        self.result = done
        self._summarise(time.perf_counter() - start, comm.size)
        if path is not None and comm.rank == 0:
            self.write(path)
        comm.barrier()
        return self.summary

    def idp_at(self, force_N: float) -> dict[str, float]:
        """IDP per level at ``force_N`` (MPa), interpolated in the recorded increments."""
        rows = self.result["increments"]
        f = np.array([r["force_N"] for r in rows])
        return {lv: float(np.interp(force_N, f, [r["idp_MPa"][lv] for r in rows]))
                if f.min() <= force_N <= f.max() + 1e-9 else float("nan")
                for lv in rows[0]["idp_MPa"]}

    def _summarise(self, wall: float, ranks: int) -> None:
        from spinefem.outputs import provenance

        r = self.result
        adams = _adams()
        at = self.idp_at(ADAMS_FORCE_N)
        nucleus = {}
        for lv, pts in _path_by_level(r["stress_path"]).items():
            inside = [p for p in pts if p["in_nucleus"]]
            h = float(np.mean([p["s_horizontal_MPa"] for p in inside])) if inside else None
            v = float(np.mean([p["s_vertical_MPa"] for p in inside])) if inside else None
            nucleus[lv] = {"path_horizontal_MPa": h, "path_vertical_MPa": v,
                           "path_points_in_nucleus": len(inside), **r["nucleus_stress"][lv]}
            vol = r["nucleus_stress"][lv]
            nucleus[lv]["horizontal_over_vertical"] = (
                vol["horizontal_MPa"] / vol["vertical_MPa"] if vol["vertical_MPa"] else None)
        self.summary = {
            "force_N": self.force_N, "follower": self.follower, "segment": self.segment,
            "stage": self.stage,
            "idp_MPa": r["idp_MPa"], "height_loss_mm": r["height_loss_mm"],
            "bulge_mm": r["bulge_mm"], "bulge_max_mm": r["bulge_max_mm"],
            "nucleus_stress_MPa": nucleus,
            "unloaded_idp_MPa": r["swelling"]["idp_MPa"],
            "unloaded": r["swelling"],
            "experiment": {
                "source": adams.source, "level": adams.level, "load": adams.load,
                "value_MPa": adams.value_MPa, "sd_MPa": adams.sd_MPa,
                "model_idp_at_2000N_MPa": at,
                "within_1sd": {lv: bool(abs(v - adams.value_MPa) <= adams.sd_MPa)
                               if np.isfinite(v) else None for lv, v in at.items()},
            },
            "definitions": {
                "idp_MPa": "volume average of -tr(sigma)/3 over the nucleus",
                "height_loss_mm": "shortening of the disc axis between the interface planes at "
                                  "the disc centre since the swollen neutral state (rigid-body "
                                  "dofs)",
                "bulge_mm": "radial displacement of the outer annulus relative to the disc "
                            "frame carried by its vertebrae, since the swollen state; mean over "
                            "the mid-height ring of each sector (bulge_max_mm: max over the "
                            "sector)",
                "unloaded": "the swollen equilibrium before loading; its height_gain_mm and "
                            "bulge_mm are measured from the mesh geometry, so they include "
                            "any ligament pre-tension as well as the swelling",
                "stress_path": "mid-sagittal line at mid-height, DG0 Cauchy stress, "
                               "compression positive, in the disc frame at mid-height",
            },
            "dofs": r["dofs"], "newton_iterations": r["newton_iterations"],
            "converged_increments": r["converged_increments"],
            "case_seconds": round(r["seconds"], 2), "wall_time_s": round(wall, 2),
            **provenance(self.config, mesh={"dofs": r["dofs"],
                                            "refine": self.refine or self.config.mesh.refine},
                         ranks_per_model=ranks, timings=r["timings"]),
        }

    def print_table(self) -> None:
        """Print the disc measures beside Adams et al. 1996 on rank 0."""
        if MPI.COMM_WORLD.rank != 0:
            return
        from rich.console import Console
        from rich.table import Table

        s = self.summary
        exp = s["experiment"]
        table = Table(title=f"{self.segment} {self.stage}: {self.force_N:g} N "
                            f"{'follower' if self.follower else 'dead'} load")
        for col in ("level", "IDP (MPa)", "IDP at 2000 N", "S_hor / S_ver nucleus (MPa)",
                    "height loss (mm)", "lateral bulge mean / max (mm)"):
            table.add_column(col)
        for lv, idp in s["idp_MPa"].items():
            ns = s["nucleus_stress_MPa"][lv]
            table.add_row(lv, f"{idp:.3f}", f"{exp['model_idp_at_2000N_MPa'][lv]:.3f}",
                          f"{ns['horizontal_MPa']:.3f} / {ns['vertical_MPa']:.3f}",
                          f"{s['height_loss_mm'][lv]:.3f}",
                          f"{s['bulge_mm'][lv]['lateral']:.3f} / "
                          f"{s['bulge_max_mm'][lv]['lateral']:.3f}")
        console = Console()
        console.print(table)
        console.print(f"experiment: {exp['source']} ({exp['level']}, {exp['load']}): "
                      f"{exp['value_MPa']} +- {exp['sd_MPa']} MPa")

    def write(self, path: Any) -> None:
        """Write summary.json, increments.csv, stress_path.csv and the figures (rank 0)."""
        from spinefem.outputs import atomic_write_csv, atomic_write_json

        r = self.result
        note = (f"spinefem compression: {self.segment} {self.stage}, "
                f"{'follower' if self.follower else 'dead'} load {self.force_N:g} N; "
                "provenance in summary.json")
        atomic_write_json(path / "summary.json", self.summary)
        atomic_write_csv(path / "increments.csv",
                         ["level", "force_N", "idp_MPa", "height_loss_mm", "iterations"],
                         [[lv, row["force_N"], row["idp_MPa"][lv], row["height_loss_mm"][lv],
                           row["iterations"]] for row in r["increments"]
                          for lv in row["idp_MPa"]],
                         comments=[note, "every converged increment; force_N = 0 is the "
                                         "swollen unloaded state"])
        atomic_write_csv(path / "stress_path.csv",
                         ["level", "x_mm", "s_horizontal_MPa", "s_vertical_MPa", "region",
                          "in_nucleus"],
                         [[p["level"], p["x_mm"], p["s_horizontal_MPa"], p["s_vertical_MPa"],
                           p["region"], int(p["in_nucleus"])] for p in r["stress_path"]],
                         comments=[note, "mid-sagittal path at mid-height, x_mm anterior "
                                         "positive from the disc centre; stresses compression "
                                         "positive (MPa) in the disc frame"])
        self.plot(path)

    def plot(self, path: Any) -> None:
        """idp_force.png, stress_path.png and bulge.png with the experiments and sources."""
        plt = _plt()
        r = self.result
        adams = _adams()
        levels = list(r["idp_MPa"])
        title = f"{self.segment} {self.stage}, {'follower' if self.follower else 'dead'} load"

        fig, ax = plt.subplots(figsize=(5, 4))
        for lv in levels:
            ax.plot([row["force_N"] for row in r["increments"]],
                    [row["idp_MPa"][lv] for row in r["increments"]], "-o", ms=3,
                    label=f"spinefem {lv}")
        ax.errorbar([ADAMS_FORCE_N], [adams.value_MPa], yerr=[adams.sd_MPa], fmt="s", color="k",
                    capsize=4, label=f"{adams.source} ({adams.level}, mean +- SD)")
        ax.set_xlabel("compressive force (N)")
        ax.set_ylabel("intradiscal pressure (MPa)")
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(path / "idp_force.png", dpi=120)
        plt.close(fig)

        by_level = _path_by_level(r["stress_path"])
        fig, axes = plt.subplots(1, len(levels), figsize=(5 * len(levels), 4), squeeze=False)
        for ax, lv in zip(axes[0], levels, strict=True):
            pts = by_level[lv]
            x = [p["x_mm"] for p in pts]
            ax.axhspan(adams.value_MPa - adams.sd_MPa, adams.value_MPa + adams.sd_MPa,
                       color="0.85", label=f"{adams.source}: {adams.value_MPa} +- "
                                           f"{adams.sd_MPa} MPa at 2000 N")
            ax.plot(x, [p["s_horizontal_MPa"] for p in pts], "-o", ms=3, label="S_Hor")
            ax.plot(x, [p["s_vertical_MPa"] for p in pts], "-s", ms=3, label="S_Ver")
            ax.set_xlabel("antero-posterior position x (mm, anterior +)")
            ax.set_ylabel("compressive stress (MPa)")
            ax.set_title(f"{lv}: {self.force_N:g} N", fontsize=9)
            if abs(self.force_N - ADAMS_FORCE_N) > 1e-9:
                ax.text(0.02, 0.02, "the experimental band is for 2000 N", fontsize=7,
                        transform=ax.transAxes)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
        fig.suptitle(title, fontsize=10)
        fig.tight_layout()
        fig.savefig(path / "stress_path.png", dpi=120)
        plt.close(fig)

        sectors = [s for s in BULGE_SECTORS if len(BULGE_SECTORS[s]) == 1]
        fig, ax = plt.subplots(figsize=(7, 4))
        width = 0.8 / len(levels)
        for k, lv in enumerate(levels):
            pos = np.arange(len(sectors)) + k * width
            ax.bar(pos, [r["bulge_mm"][lv][s] for s in sectors], width, label=f"{lv} mean")
            ax.plot(pos, [r["bulge_max_mm"][lv][s] for s in sectors], "k_", ms=10)
        ax.plot([], [], "k_", label="max")
        ax.set_xticks(np.arange(len(sectors)) + 0.4 - width / 2,
                      [s.replace("_", "\n") for s in sectors], fontsize=7)
        ax.set_ylabel("radial bulge (mm, outward +)")
        ax.set_title(f"{title}, {self.force_N:g} N (no experimental bulge data shipped)",
                     fontsize=9)
        ax.grid(alpha=0.3, axis="y")
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(path / "bulge.png", dpi=120)
        plt.close(fig)


def dataclasses_asdict(obj: Any) -> dict[str, Any]:
    """A dataclass as a dict (JSON-ready)."""
    import dataclasses

    return dataclasses.asdict(obj)


def _path_by_level(points: list[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    out: dict[str, list[dict[str, Any]]] = {}
    for p in points:
        out.setdefault(p["level"], []).append(p)
    return out


#: The one-sided bulge sectors written to disc_response.csv, in order.
_CSV_SECTORS = tuple(s for s, regs in BULGE_SECTORS.items() if len(regs) == 1)


@dataclass
class DiscResponseStudy:
    """IDP and bulge of the discs under pure moments (``spinefem disc-response``).

    The seed paper's Fig. 8 (L4-L5 lateral bulging at 7.5 N*m, ``disc`` and ``intact`` stages)
    and Fig. 9 (IDP of each disc at 7.5 N*m). One case per (stage, direction), run at the same
    time on the available ranks (:func:`spinefem.study.run_cases`, one rank per case); each
    group swells its model once per stage and returns to the swollen neutral state before each
    direction. Bulge and height are measured from that neutral state.
    """

    config: Any
    segment: str = "L4-L5"
    stages: Sequence[str] = ("disc", "intact")
    directions: Sequence[str] = ("flexion", "extension", "lateral_bending_left",
                                 "lateral_bending_right", "axial_rotation_left",
                                 "axial_rotation_right")
    moment_Nm: float = 7.5
    refine: int | None = None
    swelling_dT: float | None = None
    quantity: str = "both"
    results: list[dict[str, Any]] = field(default_factory=list)
    summary: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        from spinefem.errors import InputError
        from spinefem.protocols import (
            parse_directions,
            parse_stage,
            parse_swelling_dT,
            segment_levels,
        )

        segment_levels(self.segment)
        self.stages = [parse_stage(s) for s in self.stages]
        if not self.stages:
            raise InputError("--stages is empty; name at least one stage")
        self.directions = parse_directions(list(self.directions))
        if not 0 < self.moment_Nm <= 50:
            raise InputError(f"--moment-Nm {self.moment_Nm:g} is out of range (0, 50] N*m")
        if self.quantity not in ("bulge", "idp", "both"):
            raise InputError(f"--quantity {self.quantity!r} must be bulge, idp or both")
        parse_swelling_dT(self.swelling_dT)

    @property
    def params(self) -> dict[str, Any]:
        """The options and the configuration that define a case (checked on --resume)."""
        from spinefem.study import config_sha256

        return {"segment": self.segment, "moment_Nm": self.moment_Nm, "refine": self.refine,
                "swelling_dT": self.swelling_dT, "config_sha256": config_sha256(self.config)}

    @property
    def cases(self) -> list[tuple[str, str]]:
        """(stage, direction) of every case, stages outermost."""
        return [(s, d) for s in self.stages for d in self.directions]

    def _run_case(self, case: tuple[str, str], comm: MPI.Comm, cache: dict, path: Any = None,
                  partial: dict[str, Any] | None = None) -> dict[str, Any]:
        """One (stage, direction) case on ``comm`` (collective on it).

        With ``path``, at each pure-moment mark below the peak the model state is saved to
        ``path/cases/<stage>_<direction>.state<k>`` and the case record
        ``<stage>_<direction>.json`` (incomplete) points to it. ``partial``: such a record of an
        interrupted run; the case continues from that mark (the swelling is solved again, the
        same on the same number of ranks, so the neutral state and the reference are the same).
        """
        import time

        from spinefem.outputs import atomic_write_json
        from spinefem.protocols import RECORD_MOMENTS_NM, primary_index, ramp_fractions
        from spinefem.segment import Segment
        from spinefem.study import continue_from_mark, remove_states, save_mark_state

        stage, direction = case
        start = time.perf_counter()
        if cache.get("stage") != stage:
            cache.clear()
            seg = Segment(self.config, segment=self.segment, stage=stage, comm=comm,
                          refine=self.refine)
            meas = DiscMeasures(seg)
            seg.swell(self.swelling_dT)
            cache.update(stage=stage, segment=seg, measures=meas, neutral=seg.checkpoint(),
                         reference=meas.snapshot(), idp0=seg.nucleus_pressure())
        seg, meas, ref = cache["segment"], cache["measures"], cache["reference"]
        seg.restore(cache["neutral"])
        its0 = seg.solver.total_iterations
        index, sign = primary_index(direction)
        states: list[dict[str, Any]] = []
        name = "_".join(case)
        cases = None if path is None else path / "cases"
        marks = ramp_fractions(self.moment_Nm, RECORD_MOMENTS_NM)
        # where the state of the last saved mark is: {"state_dir", "n_states", "progress", ...}
        saved: dict[str, Any] = {}
        resume = None
        if partial is not None and cases is not None:
            states, saved, resume = continue_from_mark(seg, partial, cases, name)
            if resume is not None:
                its0 -= int(saved["newton_iterations"])

        def record(state: Any) -> None:
            states.append({
                "moment_Nm": sign * state.applied_moment_Nm[index],
                "rotation_deg": {lv: sign * r[index] for lv, r in
                                 state.level_rotation_deg.items()},
                "idp_MPa": state.idp_MPa, "height_loss_mm": meas.height_loss_mm(ref),
                "bulge_mm": meas.bulge_mm(ref)})
            k = seg.progress.get("mark_index") if seg.progress else None
            if cases is None or k is None or k == (saved.get("progress") or {}).get(
                    "mark_index") or k >= len(marks) - 1:
                return  # not a new mark, or the peak (which ends the case)
            state_dir = f"{name}.state{k}"
            save_mark_state(seg, cases / state_dir)
            saved.update(state_dir=state_dir, n_states=len(states), progress=dict(seg.progress),
                         newton_iterations=seg.solver.total_iterations - its0)
            if comm.rank == 0:
                atomic_write_json(cases / f"{name}.json",
                                  {"stage": stage, "direction": direction, "complete": False,
                                   "params": self.params, "states": states,
                                   "resume": dict(saved)})
                remove_states(cases, name, keep=state_dir)
            self._after_mark(case, k)

        seg.moment(direction, self.moment_Nm, marks=marks, callback=record, resume=resume)
        return {"stage": stage, "direction": direction, "complete": True, "params": self.params,
                "states": states, "unloaded_idp_MPa": cache["idp0"], "dofs": seg.dofs,
                "newton_iterations": seg.solver.total_iterations - its0,
                "seconds": time.perf_counter() - start}

    def _after_mark(self, case: tuple[str, str], mark_index: int) -> None:
        """Called once the state of a case's mark is on disk (a hook for tests of interruption)."""

    def run(self, out: Any = None, force: bool = False, resume: bool = False) -> dict[str, Any]:
        """Run every case (collective on COMM_WORLD) and write the results to ``out``.

        ``resume``: completed cases in ``out`` of the same options and configuration are kept,
        an interrupted one continues from the state of its last pure-moment mark (the same
        numbers as an uninterrupted run). A completed case removes its saved state. Other
        options or another configuration: an InputError, before any file changes.
        """
        import time

        from spinefem.outputs import atomic_write_json, prepare_output_dir
        from spinefem.study import on_root, remove_states, remove_temporaries, run_cases

        comm = MPI.COMM_WORLD
        start = time.perf_counter()
        path = None
        done: dict[tuple[str, str], dict] = {}
        partial: dict[tuple[str, str], dict] = {}
        if out is not None:
            path = prepare_output_dir(out, force=force, resume=resume, comm=comm)

            def check() -> tuple[dict, dict]:
                (path / "cases").mkdir(exist_ok=True)
                for case in self.cases:
                    if not resume:  # a fresh run (--force): no earlier state may remain
                        remove_states(path / "cases", "_".join(case))
                        continue
                    data = _check_resume(path, "_".join(case), self.params)
                    if data is not None:
                        (done if data.get("complete") else partial)[case] = data
                if resume:  # every case checked: nothing changed on disk before
                    remove_temporaries(path, path / "cases")
                return done, partial

            done, partial = on_root(comm, check)
        todo = [c for c in self.cases if c not in done]
        cache: dict = {}

        def work(case: tuple[str, str], sub: MPI.Comm) -> dict[str, Any]:
            result = self._run_case(case, sub, cache, path, partial.get(case))
            if path is not None and sub.rank == 0:
                atomic_write_json(path / "cases" / f"{'_'.join(case)}.json", result)
                remove_states(path / "cases", "_".join(case))
            return result

        results = run_cases(todo, work)
        by_case = {**done, **dict(zip(todo, results, strict=True))}
        self.results = [by_case[c] for c in self.cases]
        self._summarise(time.perf_counter() - start)
        if path is not None and comm.rank == 0:
            self.write(path)
        comm.barrier()
        return self.summary

    def _summarise(self, wall: float) -> None:
        from spinefem.outputs import provenance

        idp: dict[str, dict[str, dict[str, float]]] = {}
        idp0: dict[str, dict[str, float]] = {}
        lateral: dict[str, dict[str, dict[str, dict[str, float]]]] = {}
        bulge: dict[str, dict[str, dict[str, dict[str, float]]]] = {}
        rotation: dict[str, dict[str, dict[str, float]]] = {}
        for res in self.results:
            st, d = res["stage"], res["direction"]
            peak = res["states"][-1]
            idp0[st] = res["unloaded_idp_MPa"]
            for lv, value in peak["idp_MPa"].items():
                idp.setdefault(st, {}).setdefault(lv, {})[d] = value
            for lv, value in peak["rotation_deg"].items():
                rotation.setdefault(st, {}).setdefault(lv, {})[d] = value
            for lv, sectors in peak["bulge_mm"].items():
                lateral.setdefault(st, {}).setdefault(lv, {})[d] = {
                    "left_mean": sectors["lateral_left"]["mean"],
                    "right_mean": sectors["lateral_right"]["mean"],
                    "max": sectors["lateral"]["max"]}
                bulge.setdefault(st, {}).setdefault(lv, {})[d] = {
                    s: v["mean"] for s, v in sectors.items()}
        first = self.results[0] if self.results else {}
        self.summary = {
            "segment": self.segment, "stages": list(self.stages),
            "directions": list(self.directions), "moment_Nm": self.moment_Nm,
            "rotation_deg": rotation,
            **({"idp_MPa": idp, "unloaded_idp_MPa": idp0} if self.quantity != "bulge" else {}),
            **({"lateral_bulge_mm": lateral, "bulge_mm": bulge}
               if self.quantity != "idp" else {}),
            "experiment": {k: v for k, v in NOT_SHIPPED.items()
                           if self.quantity in (k, "both")},
            "definitions": {
                "idp_MPa": "volume average of -tr(sigma)/3 over the nucleus at the peak moment",
                "lateral_bulge_mm": "radial displacement of the lateral outer annulus relative "
                                    "to the disc frame carried by its vertebrae, since the "
                                    "swollen neutral state: mean over the mid-height ring of "
                                    "each side, max over both lateral sectors",
            },
            "dofs": first.get("dofs"),
            "newton_iterations": {"_".join((r["stage"], r["direction"])): r["newton_iterations"]
                                  for r in self.results},
            "case_seconds": {"_".join((r["stage"], r["direction"])): round(r["seconds"], 2)
                             for r in self.results},
            "wall_time_s": round(wall, 2),
            **provenance(self.config, mesh={"dofs": first.get("dofs"),
                                            "refine": self.refine or self.config.mesh.refine}),
        }

    def rows(self) -> tuple[list[str], list[list[Any]]]:
        """The rows of ``disc_response.csv``: one per converged increment and level."""
        header = ["level", "stage", "direction", "moment_Nm", "rotation_deg", "idp_MPa",
                  "height_loss_mm", *[f"bulge_{s}_mm" for s in _CSV_SECTORS],
                  "bulge_lateral_max_mm"]
        rows = []
        for res in self.results:
            for st in res["states"]:
                for lv, b in st["bulge_mm"].items():
                    rows.append([lv, res["stage"], res["direction"], st["moment_Nm"],
                                 st["rotation_deg"][lv], st["idp_MPa"].get(lv, float("nan")),
                                 st["height_loss_mm"][lv],
                                 *[b[s]["mean"] for s in _CSV_SECTORS], b["lateral"]["max"]])
        return header, rows

    def write(self, path: Any) -> None:
        """Write disc_response.csv, summary.json, bulge.png and/or idp.png (rank 0)."""
        from spinefem.outputs import atomic_write_csv, atomic_write_json

        header, rows = self.rows()
        atomic_write_csv(path / "disc_response.csv", header, rows, comments=[
            f"spinefem disc-response: segment {self.segment}, pure moments to "
            f"{self.moment_Nm:g} N*m; provenance in summary.json",
            "bulge_*_mm: mean radial bulge of the mid-height ring of each sector since the "
            "swollen neutral state (outward +); idp_MPa: nucleus pressure"])
        atomic_write_json(path / "summary.json", self.summary)
        if self.quantity in ("bulge", "both"):
            self._bars(path / "bulge.png", "bulge")
        if self.quantity in ("idp", "both"):
            self._bars(path / "idp.png", "idp")

    def _bars(self, target: Any, what: str) -> None:
        plt = _plt()
        levels = list(self.results[0]["states"][-1]["idp_MPa"] if what == "idp"
                      else self.results[0]["states"][-1]["bulge_mm"])
        if what == "bulge" and "L4-L5" in levels:
            levels = ["L4-L5"]  # the paper's Fig. 8
        fig, axes = plt.subplots(1, len(levels), figsize=(6.5 * len(levels), 4.2), squeeze=False)
        width = 0.8 / len(self.stages)
        for ax, lv in zip(axes[0], levels, strict=True):
            for k, stage in enumerate(self.stages):
                values = []
                for d in self.directions:
                    res = next(r for r in self.results
                               if r["stage"] == stage and r["direction"] == d)
                    peak = res["states"][-1]
                    values.append(peak["idp_MPa"].get(lv, float("nan")) if what == "idp"
                                  else peak["bulge_mm"][lv]["lateral"]["max"])
                ax.bar(np.arange(len(self.directions)) + k * width, values, width,
                       label=f"spinefem {stage}")
                if what == "idp":
                    ax.axhline(self.summary["unloaded_idp_MPa"][stage].get(lv, np.nan),
                               ls="--", lw=0.8, color=f"C{k}",
                               label=f"unloaded (swollen), {stage}")
            ax.set_xticks(np.arange(len(self.directions)) + 0.4 - width / 2,
                          [d.replace("_", "\n") for d in self.directions], fontsize=7)
            ax.set_ylabel("intradiscal pressure (MPa)" if what == "idp"
                          else "max lateral bulge (mm, outward +)")
            ax.set_title(f"{lv}, {self.segment} segment, {self.moment_Nm:g} N*m", fontsize=9)
            lo, hi = ax.get_ylim()
            ax.set_ylim(lo, hi + 0.3 * (hi - lo))  # room for the note
            ax.text(0.01, 0.98, "\n".join(_wrap(NOT_SHIPPED[what], 90)), fontsize=6,
                    va="top", transform=ax.transAxes)
            ax.grid(alpha=0.3, axis="y")
            ax.legend(fontsize=7, loc="lower right")
        fig.tight_layout()
        fig.savefig(target, dpi=120)
        plt.close(fig)


def _wrap(text: str, width: int) -> list[str]:
    import textwrap

    return textwrap.wrap(text, width)
