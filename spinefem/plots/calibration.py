"""Figures of a calibration: the moment-rotation curves of a stage before and after its fit."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["FitCurve", "FitPanel", "plot_stage_fit"]


@dataclass(frozen=True)
class FitCurve:
    """One model curve of a panel: moments (N*m) and rotations (deg), from the neutral state."""

    label: str
    style: str
    moment_Nm: Sequence[float]
    rotation_deg: Sequence[float]


@dataclass(frozen=True)
class FitPanel:
    """One direction: its model curves and the experimental points (RomPoints) of the fit."""

    direction: str
    curves: Sequence[FitCurve]
    points: Sequence[Any]


def plot_stage_fit(title: str, panels: Sequence[FitPanel], path: str | Path) -> None:
    """One panel per direction: moment against rotation of each curve, with the data."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = max(len(panels), 1)
    fig, axes = plt.subplots(1, n, squeeze=False, figsize=(3.2 * n, 3.0))
    for ax, panel in zip(axes[0], panels, strict=False):
        for c in panel.curves:
            ax.plot([0.0, *c.rotation_deg], [0.0, *c.moment_Nm], c.style, marker="o", ms=2,
                    label=c.label)
        pts = panel.points
        ax.plot([p.rotation_deg for p in pts], [p.moment_Nm for p in pts], "ks", mfc="none",
                label="experiment")
        ax.set_title(f"{title}: {panel.direction.replace('_', ' ')}", fontsize=8)
        ax.set_xlabel("rotation (deg)")
        ax.set_ylabel("moment (N m)")
        ax.set_ylim(0, 1.2 * max(p.moment_Nm for p in pts))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
