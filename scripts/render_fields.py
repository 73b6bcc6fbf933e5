"""Render one step of a ``--fields`` series without ParaView: the deformed disc surface.

    python scripts/render_fields.py DIR/fields/flexion.bp OUT.png [--step -1] [--scale 1]

Reads the VTX series with the ``adios2`` Python module (run it in a process without dolfinx:
the two builds of ADIOS2 share symbol names), moves the mesh by ``displacement_mm`` (times
``--scale``), keeps the faces of the hexahedra that lie on the boundary and draws them with
matplotlib, each coloured by the larger of its cell's two fibre stretches (grey: no fibres, the
endplates and the nucleus). The time of the step comes from the series (the moment in N*m for
``spinefem rom``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import adios2
import matplotlib.pyplot as plt
import numpy as np
from matplotlib import colors
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

#: the quadrilateral faces of a hexahedron in VTK's node order
HEX_FACES = ((0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7))


def read_step(path: Path, step: int) -> dict:
    """Points (moved), hexahedra, the fibre stretches per cell and the time of ``step``."""
    with adios2.FileReader(str(path)) as f:
        n = f.num_steps()
        step = step % n
        time = float(f.read("step", step_selection=[step, 1])[0])
        points, cells, stretch = [], [], []
        offset = 0
        for b in range(len(f.all_blocks_info("geometry")[0])):
            x = f.read("geometry", step_selection=[0, 1], block_id=b)
            u = f.read("displacement_mm", step_selection=[step, 1], block_id=b)
            conn = f.read("connectivity", step_selection=[0, 1], block_id=b).reshape(-1, 9)
            lam = np.fmax(*(f.read(k, step_selection=[step, 1], block_id=b).reshape(-1)
                            for k in ("fibre_stretch_1", "fibre_stretch_2")))
            ghost = f.read("vtkGhostType", step_selection=[step, 1], block_id=b)
            points.append(np.column_stack([x, u]))
            keep = ~np.any(ghost[conn[:, 1:]] > 0, axis=1) if ghost.size else slice(None)
            cells.append(conn[keep, 1:] + offset)
            stretch.append(lam[keep])
            offset += x.shape[0]
    xu = np.concatenate(points)
    return {"x": xu[:, :3], "u": xu[:, 3:], "cells": np.concatenate(cells),
            "stretch": np.concatenate(stretch), "time": time, "step": step, "steps": n}


def boundary_faces(x: np.ndarray, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The faces of ``cells`` that belong to one cell only, and that cell's index."""
    _, node = np.unique(np.round(x, 6), axis=0, return_inverse=True)  # blocks share nodes
    node = node.reshape(-1)
    count: dict[tuple[int, ...], int] = {}
    for hexa in cells:
        for face in HEX_FACES:
            key = tuple(sorted(node[hexa[list(face)]]))
            count[key] = count.get(key, 0) + 1
    faces, owner = [], []
    for c, hexa in enumerate(cells):
        for face in HEX_FACES:
            local = hexa[list(face)]
            if count[tuple(sorted(node[local]))] == 1:
                faces.append(local)
                owner.append(c)
    return np.asarray(faces), np.asarray(owner)


def render(series: Path, out: Path, step: int = -1, scale: float = 1.0,
           title: str | None = None, view: tuple[float, float] = (20.0, -135.0)) -> None:
    """Draw the deformed boundary of the series' mesh at ``step`` into ``out`` (PNG)."""
    data = read_step(series, step)
    x = data["x"] + scale * data["u"]
    faces, owner = boundary_faces(data["x"], data["cells"])
    lam = data["stretch"][owner]
    finite = np.isfinite(lam)
    norm = colors.Normalize(vmin=1.0, vmax=max(1.0 + 1e-6, float(np.nanmax(lam))))
    cmap = plt.get_cmap("viridis")
    face_colors = np.where(finite[:, None], cmap(norm(np.nan_to_num(lam, nan=1.0))),
                           colors.to_rgba("0.8"))
    fig = plt.figure(figsize=(6.4, 4.4), dpi=100)
    ax = fig.add_subplot(projection="3d")
    ax.add_collection3d(Poly3DCollection(x[faces], facecolors=face_colors,
                                         edgecolors=(0, 0, 0, 0.25), linewidths=0.2))
    lo, hi = x.min(axis=0), x.max(axis=0)
    for axis, a, b in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), lo, hi, strict=True):
        axis(a, b)
    ax.set_box_aspect(hi - lo)  # true proportions
    ax.view_init(elev=view[0], azim=view[1])
    ax.set_xlabel("x (mm, anterior)")
    ax.set_ylabel("y (mm, left)")
    ax.set_zlabel("z (mm)")
    mappable = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(mappable, ax=ax, shrink=0.7, pad=0.1,
                 label="fibre stretch, larger of the two families")
    meta = series.with_suffix(".json")
    what = json.loads(meta.read_text())["time"] if meta.exists() else "time"
    ax.set_title(title or f"{series.stem}: step {data['step'] + 1} of {data['steps']}, "
                 f"{what} = {data['time']:g}", fontsize=10)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)


def main() -> None:
    """Command line: series, output PNG, step, displacement scale, title."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("series", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--step", type=int, default=-1, help="step (default -1: the last)")
    parser.add_argument("--scale", type=float, default=1.0, help="displacement scale")
    parser.add_argument("--title", default=None)
    parser.add_argument("--elev", type=float, default=20.0, help="view elevation (deg)")
    parser.add_argument("--azim", type=float, default=-135.0,
                        help="view azimuth (deg; the default looks from posterior right)")
    args = parser.parse_args()
    render(args.series, args.out, args.step, args.scale, args.title, (args.elev, args.azim))


if __name__ == "__main__":
    main()
