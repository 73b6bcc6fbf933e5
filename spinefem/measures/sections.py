"""The stress in a mid-height section of each disc.

The DG0 Cauchy stress (from :meth:`spinefem.segment.Segment.update_fields`) of the disc cells
cut by the plane through the middle of the disc's extent along its axis a, at the cell centres
in the disc's transverse plane: the axial stress -a.sigma.a and the von Mises stress
sqrt(3/2 s:s), s the deviator (MPa, compression positive for the axial one).
:func:`run_stress_sections` gives the sections of the intact segment, swollen and compressed by
a follower load, as the validation report shows them.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

log = logging.getLogger(__name__)

__all__ = ["StressSections", "run_stress_sections", "section_statistics", "stress_sections"]

#: level -> ``x``, ``y`` (mm), ``axial``, ``von_mises`` (MPa), ``nucleus`` (bool), per cell
Sections = dict[str, dict[str, np.ndarray]]


def _op(name: str) -> Any:
    from mpi4py import MPI

    return getattr(MPI, name)


def _section_cells(seg: Any, level: str, x: np.ndarray, gdofs: np.ndarray,
                   n_owned: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The owned disc cells of ``level`` cut by its mid-height plane, their nucleus flags and a."""
    from spinefem.geometry import Region, tag

    cell_tags = seg.mesh_data.cell_tags
    R = seg.level_rotation[level]
    a = R[:, 2]
    soft = [tag(level, r) for r in Region if r.name.startswith(("ANNULUS_", "NUCLEUS"))]
    cells = np.unique(np.concatenate([cell_tags.find(t) for t in soft])).astype(np.int32)
    cells = cells[cells < n_owned]
    nucleus = np.isin(cells, cell_tags.find(tag(level, Region.NUCLEUS)))
    s_vert = x[gdofs[cells]] @ a  # (cells, vertices)
    comm = seg.comm
    lo = comm.allreduce(float(s_vert.min()) if cells.size else math.inf, op=_op("MIN"))
    hi = comm.allreduce(float(s_vert.max()) if cells.size else -math.inf, op=_op("MAX"))
    mid = 0.5 * (lo + hi)
    cut = (s_vert.min(axis=1) <= mid) & (s_vert.max(axis=1) > mid)
    return cells[cut], nucleus[cut], a


def stress_sections(seg: Any) -> Sections:
    """Cell-centre stresses of the mid-height section of each disc (collective; on every rank).

    For each level: ``x`` (anterior) and ``y`` (left) of the cell centres in the disc's
    transverse plane (mm, from the section's centroid), ``axial`` = -a.sigma.a and ``von_mises``
    (MPa) of the disc cells (annulus and nucleus) the plane through the middle of the disc along
    its axis a cuts, ``nucleus`` (bool). Evaluates the fields at the segment's current state.
    """
    import dolfinx

    fields = seg.update_fields()
    stress = fields["stress"]
    mesh = seg.formulation.mesh
    comm = seg.comm
    n_owned = mesh.topology.index_map(3).size_local
    x = mesh.geometry.x
    gdofs = mesh.geometry.dofmaps[0]
    values = stress.x.array.reshape(-1, 9)
    out = {}
    for level in seg.levels:
        R = seg.level_rotation[level]
        e1, e2 = R[:, 0], R[:, 1]
        cells, nucleus, a = _section_cells(seg, level, x, gdofs, n_owned)
        centres = dolfinx.mesh.compute_midpoints(mesh, 3, cells)
        sig = values[stress.function_space.dofmap.list[cells, 0]].reshape(-1, 3, 3)
        axial = -np.einsum("i,nij,j->n", a, sig, a)
        dev = sig - np.trace(sig, axis1=1, axis2=2)[:, None, None] * np.eye(3) / 3.0
        vm = np.sqrt(1.5 * np.einsum("nij,nij->n", dev, dev))
        local = np.column_stack([centres @ e1, centres @ e2, axial, vm, nucleus])
        data = np.concatenate(comm.allgather(local)) if comm.size > 1 else local
        data = data[np.lexsort((data[:, 1], data[:, 0]))] if data.size else data.reshape(0, 5)
        cx, cy = (data[:, 0].mean(), data[:, 1].mean()) if data.size else (0.0, 0.0)
        out[level] = {"x": data[:, 0] - cx, "y": data[:, 1] - cy, "axial": data[:, 2],
                      "von_mises": data[:, 3], "nucleus": data[:, 4].astype(bool)}
    return out


def section_statistics(sections: Sections) -> dict[str, dict[str, Any]]:
    """Per level: cells, mean axial stress in the nucleus, largest axial and von Mises stress.

    Stresses in MPa; None where the section has no such cells.
    """
    return {lv: {"cells": len(s["x"]),
                 "axial_nucleus_MPa": float(np.mean(s["axial"][s["nucleus"]]))
                 if s["nucleus"].any() else None,
                 "axial_max_MPa": float(np.max(s["axial"])) if len(s["x"]) else None,
                 "von_mises_max_MPa": float(np.max(s["von_mises"])) if len(s["x"]) else None}
            for lv, s in sections.items()}


@dataclass(frozen=True)
class StressSections:
    """The sections of :func:`run_stress_sections` and how the segment was loaded.

    ``force_N``: the compression reached (``requested_force_N`` unless it stopped early, then
    ``note`` says where and why).
    """

    sections: Sections
    segment: str
    force_N: float
    requested_force_N: float
    dofs: int
    note: str = ""

    def to_json(self) -> dict[str, Any]:
        """The record the validation report stores: loads, dofs and statistics per level."""
        return {"segment": self.segment, "force_N": self.force_N,
                "requested_force_N": self.requested_force_N, "dofs": self.dofs,
                "levels": section_statistics(self.sections), "note": self.note}


def run_stress_sections(config: Any, segment: str = "L4-S1", force_N: float = 2000.0,
                        refine: int | None = None) -> StressSections:
    """Swell the intact segment, compress it by ``force_N`` (follower) and cut its discs.

    Collective on COMM_WORLD. A compression that stops early keeps its last converged state.
    """
    from mpi4py import MPI

    from spinefem.errors import ConvergenceError
    from spinefem.segment import Segment

    seg = Segment(config, segment=segment, stage="intact", comm=MPI.COMM_WORLD, refine=refine)
    seg.swell()
    reached = 0.0
    note = ""
    if force_N > 0:
        try:
            states = seg.compression(force_N, follower=True,
                                     marks=[i / 10 for i in range(1, 11)])
            reached = states[-1].load if states else 0.0
        except ConvergenceError as exc:  # the last converged state is kept: plot that one
            reached = seg.states[-1].load if seg.states[-1].step == "compression" else 0.0
            note = f"compression stopped at {reached:g} N: {str(exc).splitlines()[0]}"
            log.warning("stress sections: %s", note)
    return StressSections(stress_sections(seg), segment, reached, force_N, seg.dofs, note)
