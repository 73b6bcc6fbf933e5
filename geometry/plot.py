"""Picture of a disc cross-section: the O-grid quadrilaterals coloured by region (PNG)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .grid import DiscGrid
from .tags import ANNULUS, SECTORS, Region

__all__ = ["plot_cross_section"]

_COLOURS = {
    Region.NUCLEUS: "#f4d35e",
    Region.ANNULUS_ANTERIOR: "#0d3b66",
    Region.ANNULUS_ANTEROLATERAL_LEFT: "#3e7cb1",
    Region.ANNULUS_ANTEROLATERAL_RIGHT: "#3e7cb1",
    Region.ANNULUS_LATERAL_LEFT: "#81a4cd",
    Region.ANNULUS_LATERAL_RIGHT: "#81a4cd",
    Region.ANNULUS_POSTEROLATERAL_LEFT: "#ee964b",
    Region.ANNULUS_POSTEROLATERAL_RIGHT: "#ee964b",
    Region.ANNULUS_POSTERIOR: "#b5446e",
}


def plot_cross_section(grid: DiscGrid, path: str | Path, title: str = "") -> Path:
    """Write a disc's cross-section with the nucleus and sectors coloured; return the path.

    Level frame: x (anterior) to the right, y (left) up the page.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection
    from matplotlib.patches import Patch

    polys = grid.section_nodes[grid.section_quads]
    colours = [_COLOURS[Region(r)] for r in grid.section_regions]
    fig, ax = plt.subplots(figsize=(6.4, 5.2), dpi=120)
    ax.add_collection(PolyCollection(polys, facecolors=colours, edgecolors="k", linewidths=0.2))
    ax.plot(*np.vstack([grid.outline, grid.outline[:1]]).T, color="k", lw=0.8)
    ax.autoscale_view()
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm, anterior)")
    ax.set_ylabel("y (mm, left)")
    ax.set_title(title or "disc cross-section")
    # the nucleus and each sector once, coloured as its first region
    names = {Region.NUCLEUS: "nucleus", **{regions[0]: s for s, regions in SECTORS.items()}}
    handles = [Patch(facecolor=_COLOURS[r], edgecolor="k", label=n) for r, n in names.items()
               if r == Region.NUCLEUS or r in ANNULUS]
    ax.legend(handles=handles, loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path
