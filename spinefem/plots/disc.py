"""Figures of the disc studies: compression and the disc response to moments.

Compression: pressure against force, the mid-sagittal stress path, bulge by sector. Disc
response: the values at the peak moment by direction.
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["by_level", "plot_bulge", "plot_idp_force", "plot_peak_bars", "plot_stress_path"]


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def by_level(points: Sequence[Mapping[str, Any]]) -> dict[str, list[Mapping[str, Any]]]:
    """The points of a stress path grouped by their ``level``, in their order."""
    out: dict[str, list[Mapping[str, Any]]] = {}
    for p in points:
        out.setdefault(p["level"], []).append(p)
    return out


def plot_idp_force(increments: Sequence[Mapping[str, Any]], levels: Sequence[str],
                   experiment: Any, force_N: float, path: Path, title: str) -> None:
    """``idp_force.png``: nucleus pressure against the compressive force, per level.

    The experimental mean +- SD is drawn at ``force_N``.
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 4))
    for lv in levels:
        ax.plot([row["force_N"] for row in increments],
                [row["idp_MPa"][lv] for row in increments], "-o", ms=3, label=f"spinefem {lv}")
    ax.errorbar([force_N], [experiment.value_MPa], yerr=[experiment.sd_MPa], fmt="s",
                color="k", capsize=4,
                label=f"{experiment.source} ({experiment.level}, mean +- SD)")
    ax.set_xlabel("compressive force (N)")
    ax.set_ylabel("intradiscal pressure (MPa)")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_stress_path(stress_path: Sequence[Mapping[str, Any]], levels: Sequence[str],
                     experiment: Any, experiment_force_N: float, force_N: float, path: Path,
                     title: str) -> None:
    """``stress_path.png``: horizontal and vertical stress on each disc's mid-sagittal path.

    Beside the experimental +-1 SD band (measured at ``experiment_force_N``).
    """
    plt = _plt()
    points = by_level(stress_path)
    fig, axes = plt.subplots(1, len(levels), figsize=(5 * len(levels), 4), squeeze=False)
    for ax, lv in zip(axes[0], levels, strict=True):
        pts = points[lv]
        x = [p["x_mm"] for p in pts]
        ax.axhspan(experiment.value_MPa - experiment.sd_MPa,
                   experiment.value_MPa + experiment.sd_MPa, color="0.85",
                   label=f"{experiment.source}: {experiment.value_MPa} +- "
                         f"{experiment.sd_MPa} MPa at 2000 N")
        ax.plot(x, [p["s_horizontal_MPa"] for p in pts], "-o", ms=3, label="S_Hor")
        ax.plot(x, [p["s_vertical_MPa"] for p in pts], "-s", ms=3, label="S_Ver")
        ax.set_xlabel("antero-posterior position x (mm, anterior +)")
        ax.set_ylabel("compressive stress (MPa)")
        ax.set_title(f"{lv}: {force_N:g} N", fontsize=9)
        if abs(force_N - experiment_force_N) > 1e-9:
            ax.text(0.02, 0.02, "the experimental band is for 2000 N", fontsize=7,
                    transform=ax.transAxes)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_bulge(bulge_mm: Mapping[str, Mapping[str, float]],
               bulge_max_mm: Mapping[str, Mapping[str, float]], sectors: Sequence[str],
               levels: Sequence[str], path: Path, title: str) -> None:
    """``bulge.png``: mean radial bulge by sector (bars) and its maximum (marks), per level."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    width = 0.8 / len(levels)
    for k, lv in enumerate(levels):
        pos = np.arange(len(sectors)) + k * width
        ax.bar(pos, [bulge_mm[lv][s] for s in sectors], width, label=f"{lv} mean")
        ax.plot(pos, [bulge_max_mm[lv][s] for s in sectors], "k_", ms=10)
    ax.plot([], [], "k_", label="max")
    ax.set_xticks(np.arange(len(sectors)) + 0.4 - width / 2,
                  [s.replace("_", "\n") for s in sectors], fontsize=7)
    ax.set_ylabel("radial bulge (mm, outward +)")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_peak_bars(values: Mapping[str, Mapping[str, Sequence[float]]],
                   directions: Sequence[str], ylabel: str, title: str, note: str,
                   target: Path, unloaded: Mapping[str, Mapping[str, float]] | None = None,
                   experiment: Mapping[str, Mapping[str, Sequence[float]]] | None = None,
                   experiment_label: str = "",
                   ) -> None:
    """Bars of a value at the peak moment: one panel per level, a bar per direction and series.

    ``values[level][series]``: one value per direction (a series is a stage, or a stage and a
    side); ``unloaded[series][level]``: a dashed line per series (the swollen unloaded value), if
    given; ``experiment[level][series]``: experimental values per direction (NaN where there
    is none), drawn as black markers on the series' bars with ``experiment_label``; ``note``
    is written in each panel.
    """
    plt = _plt()
    levels = list(values)
    series = list(next(iter(values.values()))) if values else []
    fig, axes = plt.subplots(1, len(levels), figsize=(6.5 * len(levels), 4.2), squeeze=False)
    width = 0.8 / len(series)
    for ax, lv in zip(axes[0], levels, strict=True):
        labelled = False
        for k, name in enumerate(series):
            x = np.arange(len(directions)) + k * width
            ax.bar(x, values[lv][name], width, label=f"spinefem {name}")
            if unloaded is not None:
                ax.axhline(unloaded[name].get(lv, np.nan), ls="--", lw=0.8, color=f"C{k}",
                           label=f"unloaded (swollen), {name}")
            exp = np.asarray((experiment or {}).get(lv, {}).get(name, []), dtype=float)
            if exp.size and np.isfinite(exp).any():
                ax.plot(x, exp, "k_", ms=12, mew=2,
                        label=None if labelled else experiment_label)
                labelled = True
        ax.set_xticks(np.arange(len(directions)) + 0.4 - width / 2,
                      [d.replace("_", "\n") for d in directions], fontsize=7)
        ax.set_ylabel(ylabel)
        ax.set_title(f"{lv}, {title}", fontsize=9)
        lo, hi = ax.get_ylim()
        ax.set_ylim(lo, hi + 0.3 * (hi - lo))  # room for the note
        ax.text(0.01, 0.98, "\n".join(textwrap.wrap(note, 90)), fontsize=6, va="top",
                transform=ax.transAxes)
        ax.grid(alpha=0.3, axis="y")
        ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(target, dpi=120)
    plt.close(fig)
