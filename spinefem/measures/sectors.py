"""Fibre strain and stresses per annulus sector: the largest cell value and a volume quantile.

For each level and sector of :data:`spinefem.geometry.SECTORS` (both sides of a two-sided
sector together), at the current state of a segment, from the DG0 cell fields (values at the
cell centres, :meth:`spinefem.segment.Segment.update_fields`):

- ``fibre_stretch``: lambda = |F N| of the more stretched of the two fibre families (-);
- ``max_principal_MPa``, ``von_mises_MPa``: of the Cauchy stress sigma;
- ``fibre_stress_MPa``: s_ff = a.sigma a, a = F N / |F N|, the larger of the two families.

Each quantity is given twice: its largest cell value over the sector (the key itself) and its
volume-weighted 95 % quantile over the sector (the key with ``_p95``,
:mod:`spinefem.measures.quantile`; the weights are the reference cell volumes). The largest
value is a single cell and, where a soft lamella meets the much stiffer bony endplate at the
outer rim, it sits on a corner whose value grows as the mesh is refined; the quantile is the
value exceeded by 5 % of the sector's volume, which converges with the mesh. The height
fraction s of the cell holding the largest fibre stretch (0 at the caudal, 1 at the cranial
interface; of cells that tie within round-off, the lowest) is reported as
``fibre_stretch_peak_s``.
"""

from __future__ import annotations

from typing import Any

from mpi4py import MPI

import numpy as np

from spinefem.measures.quantile import volume_quantiles

__all__ = ["QUANTILE", "QUANTITIES", "SectorFields"]

#: the quantities per sector (each also as ``<name>_p95``)
QUANTITIES = ("fibre_stretch", "max_principal_MPa", "von_mises_MPa", "fibre_stress_MPa")
#: the volume fraction below the robust value
QUANTILE = 0.95


class SectorFields:
    """Per-sector largest values and 95 % volume quantiles at the current state (collective).

    Built once per segment; :meth:`measure` evaluates the current state. Every rank returns
    the same numbers.
    """

    def __init__(self, seg: Any) -> None:
        import basix
        import dolfinx
        import ufl

        from spinefem.forms.mixed import jit_options
        from spinefem.geometry import SECTORS, tag
        from spinefem.measures.disc import level_geometries

        self.seg = seg
        self.quantile = QUANTILE
        mesh = seg.formulation.mesh
        ct = seg.mesh_data.cell_tags
        n_owned = mesh.topology.index_map(3).size_local
        self.cells: dict[tuple[str, str], np.ndarray] = {}
        for lv in seg.levels:
            for name, regions in SECTORS.items():
                cells = np.unique(np.concatenate([ct.find(tag(lv, r)) for r in regions]))
                self.cells[(lv, name)] = cells[cells < n_owned].astype(np.int32)
        jit = jit_options(kernel_flags=False)
        V0 = dolfinx.fem.functionspace(mesh, ("DG", 0))
        volume = dolfinx.fem.assemble_vector(dolfinx.fem.form(
            ufl.TestFunction(V0) * ufl.dx(domain=mesh), jit_options=jit))
        dof_v = V0.dofmap.list[:, 0]
        self.volume = {k: volume.array[dof_v[c]].copy() for k, c in self.cells.items()}
        # height fraction of every owned cell centre, for the location of the peak
        geos = level_geometries(seg)
        self.s = {}
        for (lv, name), c in self.cells.items():
            mid = dolfinx.mesh.compute_midpoints(mesh, 3, c) if c.size else np.zeros((0, 3))
            geo = geos[lv]
            self.s[(lv, name)] = geo.height_fraction(geo.to_level(mid)) if c.size \
                else np.zeros(0)
        # fibre-direction Cauchy stress of both families, per annulus tag
        midpoint = basix.geometry(mesh.basix_cell()).mean(axis=0, keepdims=True)
        u = seg.formulation.u
        F = ufl.grad(u) + ufl.Identity(3)
        self._exprs = []
        V2 = dolfinx.fem.functionspace(mesh, ("DG", 0, (2,)))
        self.fibre_stress = dolfinx.fem.Function(V2, name="fibre_stress_MPa")
        for lv in seg.levels:
            for t in seg.annulus_tags[lv]:
                sigma = seg.formulation.cauchy_stress(t)
                comps = []
                for fib in (seg.fibres.fibre_1, seg.fibres.fibre_2):
                    a = F * fib
                    a = a / ufl.sqrt(ufl.dot(a, a) + 1e-30)
                    comps.append(ufl.dot(a, sigma * a))
                expr = dolfinx.fem.Expression(ufl.as_vector(comps), midpoint, jit_options=jit)
                self._exprs.append((expr, ct.find(t).astype(np.int32)))

    def cell_values(self) -> dict[tuple[str, str], np.ndarray]:
        """(owned cells, 4) values of :data:`QUANTITIES` per (level, sector), current state."""
        seg = self.seg
        fields = seg.update_fields()
        fs = self.fibre_stress
        for expr, cells in self._exprs:
            if cells.size:
                vals = expr.eval(seg.formulation.mesh, cells).reshape(cells.size, 2)
                fs.x.array.reshape(-1, 2)[fs.function_space.dofmap.list[cells, 0]] = vals
        lam1 = fields["fibre_stretch_1"].x.array
        lam2 = fields["fibre_stretch_2"].x.array
        sig = fields["stress"].x.array.reshape(-1, 3, 3)
        dof0 = fields["fibre_stretch_1"].function_space.dofmap.list[:, 0]
        dofT = fields["stress"].function_space.dofmap.list[:, 0]
        dofF = fs.function_space.dofmap.list[:, 0]
        ff = fs.x.array.reshape(-1, 2)
        out = {}
        for key, cells in self.cells.items():
            s = sig[dofT[cells]]
            s = 0.5 * (s + np.transpose(s, (0, 2, 1)))
            eig = np.linalg.eigvalsh(s) if cells.size else np.zeros((0, 3))
            dev = s - np.trace(s, axis1=1, axis2=2)[:, None, None] * np.eye(3) / 3.0
            vm = np.sqrt(1.5 * np.einsum("cij,cij->c", dev, dev))
            out[key] = np.column_stack([
                np.maximum(lam1[dof0[cells]], lam2[dof0[cells]]), eig[:, -1], vm,
                ff[dofF[cells]].max(axis=1) if cells.size else np.zeros(0)])
        return out

    def measure(self, values: dict[tuple[str, str], np.ndarray] | None = None
                ) -> dict[str, dict[str, dict[str, float]]]:
        """Per level and sector: each quantity's largest value, its ``_p95`` and the peak's s.

        ``values``: :meth:`cell_values` of the current state, where the caller has them already.
        """
        comm = self.seg.comm
        if values is None:
            values = self.cell_values()
        keys = sorted(self.cells)
        local = np.full((len(keys), len(QUANTITIES)), -np.inf)
        for i, key in enumerate(keys):
            if values[key].size:
                local[i] = values[key].max(axis=0)
        peaks = np.empty_like(local)
        comm.Allreduce(local, peaks, op=MPI.MAX)
        # the height of the largest fibre stretch: the lowest s among the cells within round-off
        # of it (mirror-image cells tie, and which wins must not depend on the partition)
        where = np.full(len(keys), np.inf)
        for i, key in enumerate(keys):
            if values[key].size:
                near = values[key][:, 0] >= peaks[i, 0] - 1e-7 * abs(peaks[i, 0])
                if near.any():
                    where[i] = self.s[key][near].min()
        peak_s = np.empty_like(where)
        comm.Allreduce(where, peak_s, op=MPI.MIN)
        samples = {(key, j): (values[key][:, j], self.volume[key])
                   for key in keys for j in range(len(QUANTITIES))}
        quant = volume_quantiles(samples, self.quantile, comm)
        out: dict[str, dict[str, dict[str, float]]] = {lv: {} for lv in self.seg.levels}
        for i, (lv, name) in enumerate(keys):
            rec: dict[str, float] = {}
            for j, q in enumerate(QUANTITIES):
                rec[q] = float(peaks[i, j])
                rec[f"{q}_p95"] = float(quant[((lv, name), j)])
            rec["fibre_stretch_peak_s"] = float(peak_s[i])
            out[lv][name] = rec
        return out
