"""Figures of the validation report: the stress in the mid-height section of each disc."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["plot_stress_sections"]


def plot_stress_sections(sections: dict[str, dict[str, np.ndarray]], path: str | Path,
                         title: str = "") -> None:
    """Axial and von Mises stress of each disc's mid-height section at the cell centres.

    ``sections``: :func:`spinefem.measures.sections.stress_sections`. Seen from cranial, right
    to the right; white dots mark nucleus cells.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    levels = list(sections)
    fig, axes = plt.subplots(len(levels), 2, squeeze=False, figsize=(9.0, 3.8 * len(levels)))
    for i, level in enumerate(levels):
        s = sections[level]
        size = 9000.0 / max(len(s["x"]), 1)
        for j, (key, label, cmap) in enumerate((("axial", "axial stress -a.sigma.a (MPa)",
                                                 "viridis"),
                                                ("von_mises", "von Mises stress (MPa)",
                                                 "magma"))):
            ax = axes[i][j]
            sc = ax.scatter(-s["y"], s["x"], c=s[key], s=size, cmap=cmap, marker="s",
                            edgecolors="none")
            if s["nucleus"].any():
                ax.scatter(-s["y"][s["nucleus"]], s["x"][s["nucleus"]], s=2, c="w", marker=".")
            fig.colorbar(sc, ax=ax, shrink=0.85, label=label)
            ax.set_aspect("equal")
            ax.set_xlabel("right (mm), seen from cranial")
            ax.set_ylabel("anterior (mm)")
            ax.set_title(f"{level} mid-height section", fontsize=9)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
