"""Build the tagged hexahedral mesh of the L4-L5 and L5-S1 discs as one dolfinx mesh.

Pipeline: each disc's structured O-grid hexahedra are built in its level frame
(:mod:`.grid`, numpy, on every rank so that bad input fails everywhere before any collective),
placed in the segment frame (:mod:`.placement`), written on rank 0 into a gmsh discrete model with
one physical group per (level, region) and (level, surface) -- tag numbers from :mod:`.tags` --
and distributed with ``dolfinx.io.gmsh.model_to_mesh``. The two discs are two disconnected bodies
of the same mesh.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Any

from mpi4py import MPI

import numpy as np

from spinefem.errors import InputError

from .anatomy import SegmentAnatomy
from .grid import DiscGrid, MeshDivisions, build_disc_grid
from .landmarks import Landmarks, build_landmarks
from .placement import level_frames
from .quality import DOLFINX_TO_GMSH, hex_volumes, scaled_jacobians
from .tags import ANNULUS, LEVELS, SECTORS, Region, Surface, level_number, name, tag

__all__ = ["SegmentMesh", "build_segment"]

log = logging.getLogger(__name__)

_GMSH_HEX, _GMSH_QUAD = 5, 3


@dataclass
class SegmentMesh:
    """The discs' mesh with its tags, landmarks and the parameters it was built from.

    ``grids`` (level -> DiscGrid, the level-frame cross-sections, for plots) is kept only where
    the mesh was built, not after :func:`~.io.load_segment`.
    """

    mesh: Any
    cell_tags: Any
    facet_tags: Any
    landmarks: Landmarks
    anatomy: SegmentAnatomy
    refine: int
    levels: tuple[str, ...]
    include_nucleus: bool = True
    divisions: MeshDivisions = field(default_factory=MeshDivisions)
    build_seconds: float = 0.0
    grids: dict[str, DiscGrid] = field(default_factory=dict)

    def report(self) -> dict[str, Any]:
        """The mesh report (collective: call on every rank), per level, measured on the mesh.

        Per level: cells, cell_type, volume_mm3, nucleus_area_fraction (of the cross-section:
        1 - annulus area / endplate area, areas projected on the level's transverse plane),
        annulus_radial_divisions and height_divisions (counted from the cell columns),
        circumferential_divisions, sector_cells (per annulus region) and paper_sector_cells /
        paper_sector_volumes_mm3 (the five sectors, left + right), region cell counts and volumes,
        the measured
        soft-disc heights at the anterior-most and posterior-most nodes, min_scaled_jacobian.
        """
        return mesh_report(self)


def _gmsh_model(grids: dict[str, DiscGrid], frames: dict) -> Any:
    """Create the gmsh discrete model of the placed discs (rank 0 only); return gmsh.model."""
    import gmsh

    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add("spinefem-segment")
    node_offset, elem_offset = 0, 0
    for level, g in grids.items():
        x = frames[level].to_global(g.nodes)
        node_tags = node_offset + 1 + np.arange(len(x))
        first = True
        for region in Region:
            sel = g.regions == int(region)
            if not np.any(sel):
                continue
            ent = gmsh.model.addDiscreteEntity(3)
            if first:
                gmsh.model.mesh.addNodes(3, ent, node_tags, x.ravel())
                first = False
            cells = g.hexes[sel]
            etags = elem_offset + 1 + np.arange(len(cells))
            elem_offset += len(cells)
            gmsh.model.mesh.addElementsByType(ent, _GMSH_HEX, etags,
                                              (cells + node_offset + 1).ravel())
            gmsh.model.addPhysicalGroup(3, [ent], tag=tag(level, region),
                                        name=f"{level}/{name(region)}")
        for surface, faces in g.facets.items():
            ent = gmsh.model.addDiscreteEntity(2)
            etags = elem_offset + 1 + np.arange(len(faces))
            elem_offset += len(faces)
            gmsh.model.mesh.addElementsByType(ent, _GMSH_QUAD, etags,
                                              (faces + node_offset + 1).ravel())
            gmsh.model.addPhysicalGroup(2, [ent], tag=tag(level, surface),
                                        name=f"{level}/{name(surface)}")
        node_offset += len(x)
    return gmsh.model


def build_segment(anatomy: SegmentAnatomy, refine: int = 1, comm: MPI.Comm = MPI.COMM_WORLD,
                  levels: tuple[str, ...] = LEVELS, include_nucleus: bool = True,
                  divisions: MeshDivisions | None = None,
                  msh_path: str | None = None) -> SegmentMesh:
    """Mesh the discs of ``levels`` (collective on ``comm``).

    Divisions at refine 1 are those of :class:`~.grid.MeshDivisions` (8 radial x 8 height in the
    annulus, 48 around, one layer per bony endplate), each multiplied by ``refine``. With
    ``include_nucleus=False`` the soft nucleus cells are left out (a cavity; stage annulus_only).
    Raises InputError for bad anatomy or an inverted element, on every rank alike. ``msh_path``:
    also write the gmsh model (MSH 4.1, for the gmsh GUI) there, from rank 0.
    """
    import dolfinx.io.gmsh

    t0 = time.perf_counter()
    levels = tuple(levels)
    for level in levels:
        if level not in LEVELS:
            raise InputError(f"levels: {level!r} is unknown; known levels: {', '.join(LEVELS)}")
    if len(set(levels)) != len(levels) or not levels:
        raise InputError(f"levels = {levels!r} must name each level at most once")
    div = (divisions or MeshDivisions()).scaled(refine)
    grids = {lv: build_disc_grid(anatomy.disc(lv), div, include_nucleus) for lv in levels}
    frames = level_frames(anatomy)
    landmarks = build_landmarks(anatomy, levels)

    model, owner = None, False
    if comm.rank == 0:
        import gmsh

        owner = not gmsh.isInitialized()  # leave a caller's gmsh session running
        if owner:
            gmsh.initialize(interruptible=False)
        model = _gmsh_model(grids, frames)
        if msh_path is not None:
            gmsh.write(str(msh_path))
    try:
        data = dolfinx.io.gmsh.model_to_mesh(model, comm, 0, gdim=3)
    finally:
        if comm.rank == 0:
            import gmsh

            gmsh.model.remove()
            if owner:
                gmsh.finalize()
    if data.cell_tags is None or data.facet_tags is None:
        raise RuntimeError("the gmsh model gave no cell or facet tags: every region and "
                           "surface of the segment model is a physical group")
    data.cell_tags.name = "cell_tags"
    data.facet_tags.name = "facet_tags"
    data.mesh.name = "mesh"
    elapsed = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
    segmesh = SegmentMesh(mesh=data.mesh, cell_tags=data.cell_tags, facet_tags=data.facet_tags,
                          landmarks=landmarks, anatomy=anatomy, refine=refine, levels=levels,
                          include_nucleus=include_nucleus, divisions=div,
                          build_seconds=elapsed, grids=grids)
    n = comm.allreduce(data.mesh.topology.index_map(3).size_local)
    log.info("meshed %s: %d hexahedra in %.2f s", ", ".join(levels), n, elapsed)
    return segmesh


# -- measurement -------------------------------------------------------------------------------


def owned_cell_nodes(segmesh: SegmentMesh) -> tuple[np.ndarray, np.ndarray]:
    """(coordinates (n, 8, 3) in gmsh corner order, tag values (n,)) of the owned cells."""
    mesh = segmesh.mesh
    n_owned = mesh.topology.index_map(3).size_local
    dofs = mesh.geometry.dofmaps[0][:n_owned][:, DOLFINX_TO_GMSH]
    values = np.zeros(n_owned, dtype=np.int32)
    ct = segmesh.cell_tags
    own = ct.indices < n_owned
    values[ct.indices[own]] = ct.values[own]
    return mesh.geometry.x[dofs], values


def _quad_area_xy(p: np.ndarray) -> np.ndarray:
    x, y = p[..., 0], p[..., 1]
    return 0.5 * np.abs(np.sum(x * np.roll(y, -1, axis=-1) - np.roll(x, -1, axis=-1) * y,
                               axis=-1))


def mesh_report(segmesh: SegmentMesh) -> dict[str, Any]:
    """See :meth:`SegmentMesh.report`."""
    comm = segmesh.mesh.comm
    x, values = owned_cell_nodes(segmesh)
    vol = hex_volumes(x)
    sj = scaled_jacobians(x) if len(x) else np.ones(0)
    frames = level_frames(segmesh.anatomy)
    div = segmesh.divisions
    fdim = 2
    n_owned_f = segmesh.mesh.topology.index_map(fdim).size_local
    ft = segmesh.facet_tags
    f_own = ft.values[ft.indices < n_owned_f]
    out: dict[str, Any] = {}
    for level in segmesh.levels:
        mine = level_number(values) == LEVELS.index(level)
        xl = frames[level].to_local(x[mine].reshape(-1, 3)).reshape(-1, 8, 3)
        vl = values[mine]
        region_cells, region_vol = {}, {}
        for r in Region:
            sel = vl == tag(level, r)
            region_cells[name(r)] = int(comm.allreduce(int(sel.sum())))
            region_vol[name(r)] = float(comm.allreduce(float(vol[mine][sel].sum())))
        annulus = np.isin(vl, [tag(level, r) for r in ANNULUS])
        caudal = vl == tag(level, Region.ENDPLATE_CAUDAL)
        bottom = xl[:, :4, :2]
        a_ann = comm.allreduce(float(_quad_area_xy(bottom[annulus]).sum())) / div.height
        a_all = comm.allreduce(float(_quad_area_xy(bottom[caudal]).sum())) / div.endplate
        # cell columns of the annulus: all cells of a column share the (x, y) centroid
        cent = np.round(xl[annulus][:, :, :2].mean(axis=1), 6)
        allc = comm.gather(cent, root=0)
        n_out = comm.allreduce(int(np.sum(f_own == tag(level, Surface.OUTER_ANNULUS))))
        cols = None
        if comm.rank == 0:
            c = np.vstack(allc) if allc else np.zeros((0, 2))
            _, counts = np.unique(c, axis=0, return_counts=True)
            cols = (len(counts), int(counts.min()) if len(counts) else 0,
                    int(counts.max()) if len(counts) else 0)
        n_cols, h_min, h_max = comm.bcast(cols, root=0)
        height_div = h_max if h_min == h_max else -1
        circ = n_out // height_div if height_div > 0 else -1
        radial = n_cols // circ if circ > 0 else -1
        # measured soft heights at the anterior-most / posterior-most annulus nodes
        pts = xl[annulus].reshape(-1, 3)
        xa = comm.allreduce(float(pts[:, 0].max()) if len(pts) else -np.inf, op=MPI.MAX)
        xp = comm.allreduce(float(pts[:, 0].min()) if len(pts) else np.inf, op=MPI.MIN)

        def extent(sel, pts=pts):
            zs = pts[sel, 2]
            hi = comm.allreduce(float(zs.max()) if len(zs) else -np.inf, op=MPI.MAX)
            lo = comm.allreduce(float(zs.min()) if len(zs) else np.inf, op=MPI.MIN)
            return hi - lo

        tol = 1e-6 * max(1.0, abs(xa - xp))
        cells = int(comm.allreduce(int(mine.sum())))
        out[level] = {
            "cells": cells,
            "cell_type": "hexahedron",
            "volume_mm3": float(comm.allreduce(float(vol[mine].sum()))),
            "nucleus_area_fraction": 1.0 - a_ann / a_all if a_all > 0 else float("nan"),
            "requested_nucleus_fraction": segmesh.anatomy.disc(level).nucleus_fraction,
            "annulus_radial_divisions": radial,
            "height_divisions": height_div,
            "circumferential_divisions": circ,
            "endplate_layers": div.endplate,
            "sector_cells": {name(r): region_cells[name(r)] for r in ANNULUS},
            "paper_sector_cells": {s: sum(region_cells[name(r)] for r in regs)
                                   for s, regs in SECTORS.items()},
            "paper_sector_volumes_mm3": {s: sum(region_vol[name(r)] for r in regs)
                                         for s, regs in SECTORS.items()},
            "region_cells": region_cells,
            "region_volumes_mm3": region_vol,
            "cross_section_area_mm2": a_all,
            "anterior_height_mm": extent(pts[:, 0] >= xa - tol),
            "posterior_height_mm": extent(pts[:, 0] <= xp + tol),
            "requested_heights_mm": list(segmesh.anatomy.disc(level).heights()),
            "endplate_thickness_mm": segmesh.anatomy.disc(level).endplate_thickness,
            "tilt_deg": frames[level].tilt_deg,
            "min_scaled_jacobian": float(comm.allreduce(
                float(sj[mine].min()) if mine.any() else 1.0, op=MPI.MIN)),
        }
    return {"levels": out, "refine": segmesh.refine, "include_nucleus": segmesh.include_nucleus,
            "total_cells": int(comm.allreduce(len(values))),
            "build_seconds": segmesh.build_seconds}
