"""Figures of the step-wise protocol: the model beside Heuer et al. 2007 (Figs. 5, 6 and 9).

Moment-rotation curves per direction, the ROM at the peak per stage, and the nucleus pressure
under flexion and extension per stage. Model lines and experimental markers share the stage's
colour.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from spinefem.io.experiments import STAGES, RomPoint
from spinefem.measures.rom import RomCurve, rotation_at
from spinefem.names import STAGE_CONDITIONS

__all__ = ["plot_stepwise", "plot_stepwise_idp", "plot_stepwise_rom"]

#: marker of the n-th experimental source of a figure
_MARKERS = ("o", "s", "^", "D", "v")


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _colours(plt: Any) -> dict[str, Any]:
    cmap = plt.get_cmap("tab10")
    return {s: cmap(i % 10) for i, s in enumerate(STAGES)}


def _stage_label(stage: str, sep: str = " ") -> str:
    """The stage with its experimental condition, e.g. ``facets (w/oFC)``."""
    cond = STAGE_CONDITIONS.get(stage, stage)
    return stage if cond == stage else f"{stage}{sep}({cond})"


def _source_legend(ax: Any, sources: Sequence[str], note: str) -> None:
    """Proxy entries: one per experimental source (marker shape), colour = stage."""
    for k, source in enumerate(sources):
        ax.plot([], [], _MARKERS[k % len(_MARKERS)], color="0.3", mfc="none",
                label=f"{source} ({note})")


def _save(fig: Any, plt: Any, path: str | Path, title: str) -> None:
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_stepwise(curves: Sequence[RomCurve], experiments: Sequence[RomPoint], direction: str,
                  path: str | Path, title: str = "") -> None:
    """One direction: a moment-rotation curve per stage, experimental points as markers.

    The markers have the stage's colour, one marker shape per source.
    """
    plt = _pyplot()
    mine = [c for c in curves if c.direction == direction]
    levels = sorted({c.level for c in mine})
    stages = [s for s in STAGES if any(c.stage == s for c in mine)]
    colours = _colours(plt)
    fig, axes = plt.subplots(1, max(len(levels), 1), squeeze=False,
                             figsize=(5.0 * max(len(levels), 1) + 3.2, 4.4))
    for ax, level in zip(axes[0], levels, strict=False):
        pts = [p for p in experiments if p.level == level and p.direction == direction
               and p.stage in stages]
        sources = sorted({p.source for p in pts})
        for stage in stages:
            for c in mine:
                if c.level == level and c.stage == stage:
                    ax.plot(np.concatenate([[0.0], c.rotation_deg]),
                            np.concatenate([[0.0], np.abs(c.moment_Nm)]), "-", lw=1.5,
                            color=colours[stage], label=f"spinefem {_stage_label(stage)}")
            for k, source in enumerate(sources):
                sel = [p for p in pts if p.stage == stage and p.source == source]
                if sel:
                    ax.plot([p.rotation_deg for p in sel], [p.moment_Nm for p in sel],
                            _MARKERS[k % len(_MARKERS)], mfc="none", ms=5,
                            color=colours[stage])
        _source_legend(ax, sources, "markers, stage colour")
        ax.set_title(f"{level} {direction.replace('_', ' ')}", fontsize=10)
        ax.set_xlabel("rotation from the stage's neutral position (deg)")
        ax.set_ylabel("moment (N m)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    _save(fig, plt, path, title)


def plot_stepwise_rom(curves: Sequence[RomCurve], points: Sequence[Any],
                      directions: Sequence[str], moment_Nm: float, path: str | Path,
                      source: str, title: str = "") -> None:
    """ROM at ``moment_Nm`` per stage, in the resection order, model beside experiment.

    Model bars, experimental medians as markers and the intact specimens' range as a bar.

    ``points``: :class:`spinefem.io.reference.StepwisePoint` (from the stage's own neutral
    position); ``source``: their citation, in the legend.
    """
    plt = _pyplot()
    colours = _colours(plt)
    order = [s for s in reversed(STAGES) if any(c.stage == s for c in curves)]
    dirs = [d for d in directions if any(c.direction == d for c in curves)]
    fig, axes = plt.subplots(1, max(len(dirs), 1), squeeze=False,
                             figsize=(3.4 * max(len(dirs), 1), 4.2))
    x = np.arange(len(order))
    for ax, direction in zip(axes[0], dirs, strict=False):
        model = []
        for stage in order:
            c = next((c for c in curves if c.stage == stage and c.direction == direction
                      and c.level == "L4-L5"), None)
            model.append(np.nan if c is None else rotation_at(c.moment_Nm, c.rotation_deg,
                                                              moment_Nm))
        ax.bar(x, model, color=[colours[s] for s in order], alpha=0.75,
               label="spinefem (bar colour: stage)")
        pts = {p.stage: p for p in points if p.direction == direction
               and abs(p.moment_Nm - moment_Nm) < 1e-9}
        xs = [i for i, s in enumerate(order) if s in pts]
        ax.plot(xs, [pts[order[i]].from_own_neutral_deg for i in xs], "D", color="k", ms=5,
                label=f"median: {source}")
        for i, s in enumerate(order):
            rng = pts[s].intact_range_deg if s in pts else None
            if rng is not None:
                ax.plot([i, i], rng, "-", color="k", lw=3, alpha=0.4,
                        label="intact specimens' range")
        ax.set_xticks(x, [_stage_label(s, "\n") for s in order], rotation=90, fontsize=7)
        ax.set_title(direction.replace("_", " "), fontsize=9)
        ax.set_ylabel(f"L4-L5 ROM at {moment_Nm:g} N m (deg)")
        ax.grid(alpha=0.3, axis="y")
    handles, labels = axes[0][0].get_legend_handles_labels()
    unique = dict(zip(labels, handles, strict=True))
    fig.legend(list(unique.values()), list(unique), fontsize=7, loc="lower center",
               ncol=len(unique), frameon=False)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0.0, 0.06, 1.0, 1.0))
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_stepwise_idp(curves: Sequence[RomCurve], points: Sequence[Any], path: str | Path,
                      source: str, title: str = "") -> None:
    """Nucleus pressure against moment under flexion and extension, model beside experiment.

    A line per stage with a nucleus, the experimental medians as markers of the stage's colour.

    ``points``: :class:`spinefem.io.reference.PressurePoint`; ``source``: their citation.
    """
    plt = _pyplot()
    colours = _colours(plt)
    fig, axes = plt.subplots(1, 2, squeeze=False, figsize=(10.0, 4.4), sharey=True)
    for ax, direction in zip(axes[0], ("flexion", "extension"), strict=True):
        for stage in STAGES:
            c = next((c for c in curves if c.stage == stage and c.direction == direction
                      and c.level == "L4-L5"), None)
            p = np.asarray(c.idp_MPa if c is not None else [], float)
            if c is not None and np.isfinite(p).any():
                ax.plot(np.abs(np.asarray(c.moment_Nm))[np.isfinite(p)], p[np.isfinite(p)],
                        "-", color=colours[stage], lw=1.5,
                        label=f"spinefem {_stage_label(stage)}")
            sel = [q for q in points if q.stage == stage and q.direction == direction]
            if sel:
                ax.plot([q.moment_Nm for q in sel], [q.idp_MPa for q in sel], "o", mfc="none",
                        ms=5, color=colours[stage])
        ax.plot([], [], "o", mfc="none", color="0.3", label=f"{source} (stage colour)")
        ax.set_title(f"L4-L5 nucleus pressure, {direction}", fontsize=10)
        ax.set_xlabel("moment (N m)")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("nucleus pressure (MPa)")
    axes[0][1].legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    _save(fig, plt, path, title)
