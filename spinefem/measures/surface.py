"""The outer-annulus surface strain, as a laser scanner measures it in vitro.

Points: the midpoints of the outer-annulus facets
(:attr:`spinefem.geometry.Surface.OUTER_ANNULUS`, the annulus side faces between the endplates)
whose height fraction s within the soft disc lies in [m, 1 - m], m = 0.1 by default: the 10 % of
the disc height next to each endplate are left out, as a scanner's evaluation window leaves out
the rim next to the vertebra. s = (z - z_caudal - t) / (z_cranial - z_caudal - 2 t) in the level
frame (:class:`spinefem.measures.disc.LevelGeometry`), z_caudal and z_cranial the interface
planes (the outer faces of the bony endplates) and t the bony endplate thickness, so s runs
from 0 to 1 over the annulus wall itself.

Directions, on the reference surface with unit normal n: axial t_a = the level's disc axis e_z
projected on the tangent plane, t_a = (e_z - (e_z.n) n) / |...|, and circumferential
t_c = n x t_a (tangent to the outline in the transverse plane).

Strain: the Green-Lagrange strain E = (F^T F - I) / 2 of the displacement gradient of the cell
next to the facet, at the facet midpoint, on the unit tangents, E_tt = t.E t = (|F t|^2 - 1) / 2
(in percent). It is blind to a rigid motion of the disc. Measured from a reference state
(normally the swollen neutral state, as the specimen is scanned before loading), it is the
Green-Lagrange strain of the same material line since that state,
E_tt = (|F t|^2 / |F_0 t|^2 - 1) / 2, F_0 the gradient in the reference state.

Reported per level: ``axial_max``, ``axial_min``, ``circumferential_max``,
``circumferential_min`` (percent) over the points.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from mpi4py import MPI

import numpy as np

__all__ = ["ENDPLATE_MARGIN", "SurfaceSnapshot", "SurfaceStrain", "soft_fraction"]

#: the fraction of the disc height next to each endplate that is left out
ENDPLATE_MARGIN = 0.1


@dataclass
class SurfaceSnapshot:
    """|F_0 t|^2 of a reference state per level: (owned points, 2), axial then circumferential."""

    squared: dict[str, np.ndarray]


@dataclass
class _Points:
    """The owned surface points of one level, grouped by the local facet index of their cell."""

    groups: list[tuple[Any, np.ndarray, np.ndarray]]  # (expression, cells, point index)
    tangents: np.ndarray  # (n, 2, 3): t_a, t_c (test frame)
    s: np.ndarray  # height fraction of each point within the soft disc
    midpoints: np.ndarray  # (n, 3) reference coordinates (test frame)


def soft_fraction(geo: Any, local: np.ndarray, t: float) -> np.ndarray:
    """Height fraction within the soft disc, between the bony endplates of thickness t (mm).

    (z - z_caudal - t) / (z_cranial - z_caudal - 2 t) at level-frame points (n, 3): 0 where the
    annulus meets the caudal endplate, 1 at the cranial one.
    """
    zc = geo.plane_z(geo.cranial, local[:, 0], local[:, 1])
    zd = geo.plane_z(geo.caudal, local[:, 0], local[:, 1])
    return (local[:, 2] - zd - t) / (zc - zd - 2.0 * t)


def _normal(corners: np.ndarray) -> np.ndarray:
    """Unit normal of a (nearly planar) polygon from its corners (k, 3), any vertex order."""
    centred = corners - corners.mean(axis=0)
    return np.linalg.svd(centred)[2][-1]


class SurfaceStrain:
    """Axial and circumferential Green-Lagrange strain of the outer annulus (collective).

    Args:
        seg: the segment.
        margin: the fraction of the disc height left out next to each endplate.

    """

    def __init__(self, seg: Any, margin: float = ENDPLATE_MARGIN) -> None:
        import basix
        import dolfinx
        import ufl

        from spinefem.errors import InputError
        from spinefem.forms.mixed import jit_options
        from spinefem.geometry import Surface, tag
        from spinefem.measures.disc import level_geometries

        if not 0.0 <= margin < 0.5:
            raise InputError(f"surface strain margin {margin} is out of range [0, 0.5)")
        self.seg = seg
        self.comm: MPI.Comm = seg.comm
        self.margin = float(margin)
        mesh = seg.formulation.mesh
        tdim = mesh.topology.dim
        fdim = tdim - 1
        mesh.topology.create_connectivity(fdim, tdim)
        mesh.topology.create_connectivity(tdim, fdim)
        f2c = mesh.topology.connectivity(fdim, tdim)
        c2f = mesh.topology.connectivity(tdim, fdim)
        n_owned = mesh.topology.index_map(tdim).size_local
        x = mesh.geometry.x[:, :3]
        cell_type = mesh.basix_cell()
        ref = basix.geometry(cell_type)
        ref_facets = basix.topology(cell_type)[fdim]
        grad_u = ufl.grad(seg.formulation.u)
        jit = jit_options(kernel_flags=False)
        exprs = {k: dolfinx.fem.Expression(grad_u, ref[list(f)].mean(axis=0, keepdims=True),
                                           jit_options=jit)
                 for k, f in enumerate(ref_facets)}
        self.levels = level_geometries(seg)
        self._points: dict[str, _Points] = {}
        for lv, geo in self.levels.items():
            facets = seg.mesh_data.facet_tags.find(tag(lv, Surface.OUTER_ANNULUS))
            cells = np.array([f2c.links(f)[0] for f in facets], dtype=np.int32)
            owned = cells < n_owned  # a boundary facet has one cell: counted by its owner
            facets, cells = facets[owned], cells[owned]
            corners = x[dolfinx.mesh.entities_to_geometry(mesh, fdim, facets)] if facets.size \
                else np.zeros((0, 4, 3))
            mid = corners.mean(axis=1)
            t = float(seg.config.anatomy.disc(lv).endplate_thickness)
            s = soft_fraction(geo, geo.to_level(mid), t) if facets.size else np.zeros(0)
            keep = (s >= margin - 1e-9) & (s <= 1.0 - margin + 1e-9)
            facets, cells, corners, mid, s = (facets[keep], cells[keep], corners[keep],
                                              mid[keep], s[keep])
            ez = geo.axes[:, 2]
            tangents = np.zeros((facets.size, 2, 3))
            for i, c in enumerate(corners):
                n = _normal(c)
                ta = ez - (ez @ n) * n
                ta /= np.linalg.norm(ta)
                tangents[i, 0] = ta
                tangents[i, 1] = np.cross(n, ta)
            local = np.array([int(np.flatnonzero(c2f.links(c) == f)[0])
                              for f, c in zip(facets, cells, strict=True)], dtype=np.int64)
            groups = [(exprs[k], cells[local == k], np.flatnonzero(local == k))
                      for k in sorted(set(local.tolist()))]
            self._points[lv] = _Points(groups, tangents, s, mid)

    def count(self) -> dict[str, int]:
        """Number of surface points of each level (over all ranks)."""
        return {lv: self.comm.allreduce(int(p.s.size), op=MPI.SUM)
                for lv, p in self._points.items()}

    def squared(self) -> dict[str, np.ndarray]:
        """|F t|^2 at this rank's points, (n, 2): axial, circumferential (current state)."""
        mesh = self.seg.formulation.mesh
        out = {}
        for lv, pts in self._points.items():
            F = np.zeros((pts.s.size, 3, 3))
            for expr, cells, index in pts.groups:
                if cells.size:
                    F[index] = expr.eval(mesh, cells).reshape(cells.size, 3, 3)
            F += np.eye(3)
            Ft = np.einsum("nij,nkj->nki", F, pts.tangents)  # F t for both tangents
            out[lv] = np.einsum("nki,nki->nk", Ft, Ft)
        return out

    def snapshot(self) -> SurfaceSnapshot:
        """The current state as the reference of :meth:`strain_pct`."""
        return SurfaceSnapshot(self.squared())

    def strain_pct(self, reference: SurfaceSnapshot | None = None
                   ) -> dict[str, dict[str, float]]:
        """Per level the extreme axial and circumferential strains (percent).

        Since ``reference`` (None: since the mesh geometry).
        """
        now = self.squared()
        out: dict[str, dict[str, float]] = {}
        for lv, sq in now.items():
            base = reference.squared[lv] if reference is not None else np.ones_like(sq)
            E = 50.0 * (sq / base - 1.0)  # percent
            rec = {}
            for k, name in enumerate(("axial", "circumferential")):
                hi = self.comm.allreduce(float(E[:, k].max()) if E.size else -np.inf,
                                         op=MPI.MAX)
                lo = self.comm.allreduce(float(E[:, k].min()) if E.size else np.inf,
                                         op=MPI.MIN)
                rec[f"{name}_max"] = hi if np.isfinite(hi) else float("nan")
                rec[f"{name}_min"] = lo if np.isfinite(lo) else float("nan")
            out[lv] = rec
        return out
