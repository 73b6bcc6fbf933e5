"""Sector fibre strain and stresses: largest value and 95 % volume quantile on the coarse disc.

Serially and under ``mpirun -n 2`` (the quantile gathers the cells of every rank, so both give
the same numbers).
"""

from __future__ import annotations

from pathlib import Path

from mpi4py import MPI

import numpy as np
import pytest

from spinefem.config import load_config
from spinefem.measures.quantile import weighted_quantile

COARSE = Path(__file__).parents[1] / "data" / "coarse.toml"


@pytest.fixture(scope="module")
def sectors():
    from spinefem.measures.sectors import SectorFields
    from spinefem.segment import Segment

    seg = Segment(load_config(COARSE), segment="L4-L5", stage="disc", comm=MPI.COMM_WORLD)
    return seg, SectorFields(seg)


def _deform(seg, u) -> None:
    import dolfinx

    V, dofs = seg.formulation.W.sub(0).collapse()
    f = dolfinx.fem.Function(V)
    f.interpolate(u)
    seg.formulation.w.x.array[:] = 0.0
    seg.formulation.w.x.array[np.asarray(dofs)] = f.x.array
    seg.formulation.w.x.scatter_forward()


def test_a_uniform_dilatation_stretches_every_fibre_alike(sectors):
    # x = m X: |F N| = m for every unit fibre N, so the largest value and the quantile are m
    seg, fields = sectors
    _deform(seg, lambda x: 0.04 * x)
    out = fields.measure()
    assert set(out["L4-L5"]) == {"anterior", "antero-lateral", "lateral", "postero-lateral",
                                 "posterior"}
    for name, rec in out["L4-L5"].items():
        assert rec["fibre_stretch"] == pytest.approx(1.04, abs=1e-12), name
        assert rec["fibre_stretch_p95"] == pytest.approx(1.04, abs=1e-12), name
        assert 0.0 < rec["fibre_stretch_peak_s"] < 1.0


def test_the_quantile_is_that_of_the_cells_weighted_by_their_volumes(sectors):
    # a bending-like field u_z = c x z: the stretch varies over each sector
    from spinefem.geometry import SECTORS, tag

    seg, fields = sectors
    c = 0.004
    _deform(seg, lambda x: np.vstack([0.0 * x[0], 0.0 * x[0], c * x[0] * x[2]]))
    out = fields.measure()
    values = fields.cell_values()
    comm = seg.comm
    for name in SECTORS:
        key = ("L4-L5", name)
        v = np.concatenate(comm.allgather(values[key][:, 0]))
        w = np.concatenate(comm.allgather(fields.volume[key]))
        # the weights are the reference volumes of the sector's cells
        tags = [tag("L4-L5", r) for r in SECTORS[name]]
        assert w.sum() == pytest.approx(seg.formulation.volume(tags, current=False), rel=1e-10)
        rec = out["L4-L5"][name]
        assert rec["fibre_stretch_p95"] == weighted_quantile(v, w, 0.95)
        assert rec["fibre_stretch"] == v.max()
        assert rec["fibre_stretch_p95"] <= rec["fibre_stretch"]  # few cells: may be equal
        for q in ("max_principal_MPa", "von_mises_MPa", "fibre_stress_MPa"):
            assert rec[f"{q}_p95"] <= rec[q] + 1e-12
