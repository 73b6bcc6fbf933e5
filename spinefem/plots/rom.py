"""Figures of range-of-motion curves: the model beside the experimental points."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from spinefem.io.experiments import RomPoint
from spinefem.measures.rom import RomCurve

__all__ = ["plot_rom"]


def plot_rom(curves: Sequence[RomCurve], experiments: Sequence[RomPoint], path: str | Path,
             title: str = "") -> None:
    """Moment-rotation curves of the model beside the experimental points, with sources.

    A level without any experimental point says so under the panels (and what to add).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from spinefem.io.experiments import missing_rom_note

    levels = sorted({c.level for c in curves})
    directions = [d for d in ("flexion", "extension", "lateral_bending_left",
                              "lateral_bending_right", "axial_rotation_left",
                              "axial_rotation_right") if any(c.direction == d for c in curves)]
    fig, axes = plt.subplots(len(levels), max(len(directions), 1), squeeze=False,
                             figsize=(3.2 * max(len(directions), 1), 3.0 * len(levels)))
    for i, level in enumerate(levels):
        for j, direction in enumerate(directions):
            ax = axes[i][j]
            for c in curves:
                if c.level == level and c.direction == direction:
                    ax.plot(np.concatenate([[0.0], c.rotation_deg]),
                            np.concatenate([[0.0], np.abs(c.moment_Nm)]), "-o", ms=3,
                            label=f"spinefem ({c.stage})")
            for source in sorted({p.source for p in experiments}):
                pts = [p for p in experiments if p.level == level and p.direction == direction
                       and p.source == source]
                if pts:
                    ax.plot([p.rotation_deg for p in pts], [p.moment_Nm for p in pts], "s",
                            mfc="none", label=f"exp.: {source}")
            ax.set_title(f"{level} {direction.replace('_', ' ')}", fontsize=9)
            ax.set_xlabel("rotation (deg)")
            ax.set_ylabel("moment (N m)")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=6)
    notes = [missing_rom_note(level) for level in levels
             if not any(p.level == level for p in experiments)]
    if title:
        fig.suptitle(title, fontsize=10)
    if notes:
        fig.text(0.01, 0.01, "\n".join(notes), fontsize=7, va="bottom")
    fig.tight_layout(rect=(0.0, 0.05 * len(notes) / len(levels), 1.0, 1.0))
    fig.savefig(path, dpi=120)
    plt.close(fig)
