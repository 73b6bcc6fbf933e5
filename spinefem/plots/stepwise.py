"""Figures of the step-wise protocol: one direction, a curve per stage."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from spinefem.io.experiments import STAGES, RomPoint
from spinefem.measures.rom import RomCurve

__all__ = ["plot_stepwise"]


def plot_stepwise(curves: Sequence[RomCurve], experiments: Sequence[RomPoint], direction: str,
                  path: str | Path, title: str = "") -> None:
    """One figure of one direction: a curve per stage, experimental points in the stage colour."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mine = [c for c in curves if c.direction == direction]
    levels = sorted({c.level for c in mine})
    stages = [s for s in STAGES if any(c.stage == s for c in mine)]
    cmap = plt.get_cmap("tab10")
    colours = {s: cmap(STAGES.index(s) % 10) for s in stages}
    fig, axes = plt.subplots(1, max(len(levels), 1), squeeze=False,
                             figsize=(5.0 * max(len(levels), 1) + 2.6, 4.2))
    for ax, level in zip(axes[0], levels, strict=False):
        for stage in stages:
            for c in mine:
                if c.level == level and c.stage == stage:
                    ax.plot(np.concatenate([[0.0], c.rotation_deg]),
                            np.concatenate([[0.0], np.abs(c.moment_Nm)]), "-", lw=1.5,
                            color=colours[stage], label=f"spinefem {stage}")
            for source in sorted({p.source for p in experiments}):
                pts = [p for p in experiments if p.level == level and p.direction == direction
                       and p.stage == stage and p.source == source]
                if pts:
                    ax.plot([p.rotation_deg for p in pts], [p.moment_Nm for p in pts], "s",
                            mfc="none", color=colours.get(stage, "k"),
                            label=f"exp. {stage}: {source[:40]}")
        ax.set_title(f"{level} {direction.replace('_', ' ')}", fontsize=10)
        ax.set_xlabel("rotation (deg)")
        ax.set_ylabel("moment (N m)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
