"""A case's fields as a ParaView time series: VTX (ADIOS2) beside the rigid bodies' motion.

:class:`FieldSeries` writes, for one case solved on one :class:`~spinefem.segment.Segment`, one
time step per call of :meth:`FieldSeries.write` (a converged increment) to three files:

- ``NAME.bp``: a VTX series (:class:`dolfinx.io.VTXWriter`, ADIOS2 BP, written in parallel on
  the segment's communicator), in the test frame (mm). Point data: ``displacement_mm`` (the
  displacement, in the Lagrange space of its own degree; warp by it to see the deformed discs).
  Cell data (DG0, the value at each cell's centre): ``pressure_MPa`` (the pressure unknown of
  the mixed formulation, compression positive, as ``idp_MPa``), ``fibre_stretch_1`` and
  ``fibre_stretch_2`` (sqrt(N.C N) of the two fibre families, NaN outside the annulus) and
  ``cauchy_stress_MPa`` (the 3x3 Cauchy stress, tension positive). The mesh is written once
  (it does not move; the displacement does). The time of a step is the case's load at it.
- ``NAME.bodies.csv``: per step and rigid body, the position of its reference point (the body
  centre moved by its translation), its translation (mm) and its rotation vector (deg), test
  frame; the caudal-most body is fixed.
- ``NAME.json``: what the time is, the fields and their units, the step times, provenance.

All three are rewritten by a redone case (the old ones are removed when the series opens).

Reading the series outside ParaView: dolfinx 0.11 writes the cell count of a function-space
mesh as ``NumberOfEntities`` while its ``vtk.xml`` schema names ``NumberOfCells`` (ParaView's
VTX reader takes the cells from ``connectivity`` and ``types``, so it is not affected); scalar
cell fields are stored with one component, shape (cells, 1).
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from spinefem.segment import Segment

__all__ = ["FIELD_UNITS", "FieldSeries", "add_argument"]

#: the variables of the VTX series and what they hold
FIELD_UNITS = {
    "displacement_mm": "displacement (mm), point data",
    "pressure_MPa": "pressure of the mixed formulation (MPa, compression positive), cell data",
    "fibre_stretch_1": "stretch sqrt(N.C N) of fibre family 1 (-, NaN outside the annulus), "
                       "cell data",
    "fibre_stretch_2": "stretch sqrt(N.C N) of fibre family 2 (-, NaN outside the annulus), "
                       "cell data",
    "cauchy_stress_MPa": "Cauchy stress, 3x3 (MPa, tension positive), cell data",
}

BODY_COLUMNS = ["step", "time", "body", "x_mm", "y_mm", "z_mm", "ux_mm", "uy_mm", "uz_mm",
                "rx_deg", "ry_deg", "rz_deg"]


class FieldSeries:
    """The field time series of one case (see the module docstring).

    ``seg``: the case's model (its communicator is the writer's); ``path``: ``DIR/NAME.bp``
    (the CSV and JSON go beside it); ``time_name``: what the time is, with its unit (e.g.
    ``"moment_Nm"``). Collective on ``seg.comm``: the constructor, :meth:`write` and
    :meth:`close`.
    """

    def __init__(self, seg: Segment, path: str | Path, time_name: str) -> None:
        import dolfinx

        self.seg = seg
        self.path = Path(path)
        self.time_name = time_name
        self.comm = seg.comm
        stem = self.path.with_suffix("")
        self.csv_path = stem.with_name(stem.name + ".bodies.csv")
        self.json_path = stem.with_suffix(".json")
        if self.comm.rank == 0:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            shutil.rmtree(self.path, ignore_errors=True)
            self.csv_path.unlink(missing_ok=True)
            self.json_path.unlink(missing_ok=True)
        self.comm.barrier()

        form = seg.formulation
        mesh = form.mesh
        V_u, self._u_map = form.W.sub(0).collapse()
        self.u = dolfinx.fem.Function(V_u, name="displacement_mm")
        V_p, self._p_map = form.W.sub(1).collapse()
        self._p = dolfinx.fem.Function(V_p)
        if V_p.element.basix_element.degree == 0:  # P0: cell data as it is
            self.p = self._p
        else:  # continuous pressure: point data in the displacement's scalar space
            degree = V_u.element.basix_element.degree
            self.p = dolfinx.fem.Function(dolfinx.fem.functionspace(mesh, ("Lagrange", degree)))
        self.p.name = "pressure_MPa"
        cell = seg.update_fields()
        self._cells = cell
        V0 = cell["fibre_stretch_1"].function_space
        self.stretch = {k: dolfinx.fem.Function(V0, name=k)
                        for k in ("fibre_stretch_1", "fibre_stretch_2")}
        # the DG0 dofs of the annulus cells: the fibre stretch is defined there only
        tags = [t for group in seg.annulus_tags.values() for t in group]
        cells = np.unique(np.concatenate(
            [seg.mesh_data.cell_tags.find(t) for t in tags] or [np.zeros(0, np.int32)]))
        self._annulus = V0.dofmap.list[cells.astype(np.int32), 0]
        functions = [self.u, self.p, *self.stretch.values(), cell["stress"]]
        self._writer = dolfinx.io.VTXWriter(self.comm, str(self.path), functions,
                                            mesh_policy=dolfinx.io.VTXMeshPolicy.reuse)
        self.times: list[float] = []
        self._rows: list[list[Any]] = []
        self._closed = False

    def _update(self) -> None:
        """Copy the current state into the written functions."""
        w = self.seg.formulation.w.x.array
        self.u.x.array[:] = w[self._u_map]
        self._p.x.array[:] = -w[self._p_map]
        if self.p is not self._p:
            self.p.interpolate(self._p)
        cell = self.seg.update_fields()
        for name, out in self.stretch.items():
            out.x.array[:] = np.nan
            out.x.array[self._annulus] = cell[name].x.array[self._annulus]
        for f in (self.u, self.p, *self.stretch.values()):
            f.x.scatter_forward()

    def _body_rows(self, step: int, time: float) -> list[list[Any]]:
        """The bodies' rows of step ``step``."""
        q = self.seg.coupling.q_by_body
        rows = []
        for name, body in self.seg.bodies.items():
            t = np.asarray(q[name][:3], dtype=float)
            x = body.reference_point + t
            r = np.degrees(np.asarray(q[name][3:], dtype=float))
            rows.append([step, float(time), name, *map(float, x), *map(float, t),
                         *map(float, r)])
        return rows

    def write(self, time: float) -> None:
        """Write the current (converged) state as the step at ``time`` (collective)."""
        from spinefem.io.outputs import atomic_write_csv

        self._update()
        self._writer.write(float(time))
        self._rows.extend(self._body_rows(len(self.times), time))
        self.times.append(float(time))
        if self.comm.rank == 0:
            atomic_write_csv(self.csv_path, BODY_COLUMNS, self._rows,
                             comments=[f"rigid bodies of {self.path.name}: time = "
                                       f"{self.time_name}; position of the reference point, "
                                       "translation (mm), rotation vector (deg), test frame"])
            self._write_json(complete=False)

    def _write_json(self, complete: bool) -> None:
        from spinefem.io.outputs import atomic_write_json, provenance

        seg = self.seg
        atomic_write_json(self.json_path, {
            "series": self.path.name, "bodies": self.csv_path.name, "complete": complete,
            "time": self.time_name, "fields": FIELD_UNITS, "frame": "test frame (mm)",
            "steps": len(self.times), "times": self.times,
            **provenance(seg.config, mesh={"dofs": seg.dofs, "refine": seg.refine},
                         comm=self.comm, segment=seg.segment, stage=seg.stage),
        })

    def close(self, complete: bool = True) -> None:
        """Close the VTX file (collective; once); ``complete``: the case ended normally."""
        if self._closed:
            return
        self._closed = True
        self._writer.close()
        if self.comm.rank == 0:
            self._write_json(complete=complete)
        self.comm.barrier()

    def __enter__(self) -> FieldSeries:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def add_argument(parser: argparse.ArgumentParser, time: str) -> None:
    """The ``--fields`` option of a study command; ``time``: what a step's time is there."""
    parser.add_argument("--fields", action="store_true",
                        help="also write each solved case's fields for ParaView: "
                             "DIR/fields/CASE.bp (VTX: displacement, pressure, fibre stretches, "
                             f"Cauchy stress; one step per converged increment, time = {time}), "
                             "CASE.bodies.csv (the vertebrae's motion) and CASE.json")
