"""Figures of the lifting study: a sagittal sketch of each posture, the sector peaks."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from spinefem.names import LEVELS
from spinefem.occupational.lifting import TissueLimits
from spinefem.occupational.loadmodel import PostureLoads
from spinefem.occupational.task import Task

__all__ = ["plot_posture", "plot_sectors"]


def plot_posture(task: Task, postures: Sequence[PostureLoads], path: Any) -> None:
    """Sagittal sketch of each posture: trunk line, load, and the L5-S1 forces (arrows)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from spinefem.occupational.loadmodel import Anthropometry, rotation

    a = Anthropometry()
    h = task.worker.stature_mm
    n = len(postures)
    fig, axes = plt.subplots(1, n, figsize=(max(4.2 * n, 5.0), 4.8), squeeze=False)
    for ax, pl in zip(axes[0], postures, strict=True):
        p = pl.posture
        rt = rotation(p.trunk_flexion_deg, p.lateral_lean_deg, p.twist_deg)
        top = rt @ np.array([0.0, 0.0, a.l5_height_mm + a.spine_length * h])
        head = rt @ np.array([0.0, 0.0, a.l5_height_mm + a.spine_length * h
                              + (a.head_com_height - a.shoulder_height) * h])
        ax.plot([0, top[0]], [0, top[2]], "k-", lw=4, label="trunk L5-S1 to C7-T1")
        ax.plot(head[0], head[2], "ko", ms=14, mfc="w")
        ax.plot([0, -60, 60, 0], [0, -500, -500, 0], color="0.7", lw=2)  # pelvis and legs
        lv = pl["L5-S1"]
        if task.load.mass_kg > 0:
            d = pl.load_distance_mm
            zl = top[2] if task.load.hold in ("shoulder", "back") else min(top[2] - 450.0, 0)
            ax.plot(d, zl, "s", color="tab:brown", ms=12, label=f"load {task.load.mass_kg:g} kg")
        e1, e3 = lv.frame[:, 0], lv.frame[:, 2]
        scale = 0.04  # mm per N
        c, s = lv.compression_N, lv.shear_N
        ax.annotate("", xy=(0, 0), xytext=(c * scale * e3[0], c * scale * e3[2]),
                    arrowprops={"arrowstyle": "->", "color": "tab:red", "lw": 2})
        ax.annotate("", xy=(0, 0), xytext=(-s * scale * e1[0], -s * scale * e1[2]),
                    arrowprops={"arrowstyle": "->", "color": "tab:blue", "lw": 2})
        ax.text(0.02, 0.02, f"L5-S1: C = {c:.0f} N\nS = {s:.0f} N\nM = "
                f"{np.linalg.norm(lv.moment_Nmm) / 1000:.0f} N*m", transform=ax.transAxes,
                fontsize=8, va="bottom")
        ax.set_title(f"{p.kind}, trunk {p.trunk_flexion_deg:g} deg", fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlim(-500, 900)
        ax.set_ylim(-550, 900)
        ax.set_xlabel("anterior (mm)")
    axes[0][0].set_ylabel("up (mm)")
    axes[0][0].legend(fontsize=7, loc="upper left")
    fig.suptitle(f"{task.name or 'task'}\ncompression (red), AP shear (blue) on L5-S1",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_sectors(summary: Mapping[str, Any], path: Any, limits: TissueLimits) -> None:
    """Bar charts by sector (first posture): fibre strain, fibre stress and von Mises per level.

    The bars are the sectors' 95 % volume quantiles (p95), the values the margins judge
    (:func:`spinefem.occupational.lifting.margins`); the marks are the largest cell values,
    shown and not judged. A summary without quantiles shows the largest values as bars.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sectors = summary["sectors"]
    names = list(next(iter(sectors.values())))
    x = np.arange(len(names))
    quantities = (("fibre_stretch", 100.0, 1.0), ("fibre_stress_MPa", 1.0, 0.0),
                  ("von_mises_MPa", 1.0, 0.0))
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.0))
    w = 0.38
    for k, lv in enumerate(LEVELS):
        vals = [sectors[lv][s] for s in names]
        for ax, (q, scale, zero) in zip(axes, quantities, strict=True):
            peak = [scale * (v[q] - zero) for v in vals]
            judged = [scale * (v.get(f"{q}_p95", v[q]) - zero) for v in vals]
            bars = ax.bar(x + (k - 0.5) * w, judged, w, label=f"{lv} p95")
            ax.plot(x + (k - 0.5) * w, peak, "v", color=bars.patches[0].get_facecolor(),
                    mec="k", ms=6, label=f"{lv} largest cell (not judged)")
    axes[0].axhline(100 * (limits.fibre_failure_stretch - 1), color="r", ls="--",
                    label="failure strain (screening)")
    axes[1].axhline(limits.lamella_strength_MPa, color="r", ls="--",
                    label="weakest lamella strength")
    for ax, t in zip(axes, ("fibre strain (%): p95 judged, max marked",
                            "fibre stress (MPa): p95 judged, max marked",
                            "von Mises (MPa): p95, max marked"), strict=True):
        ax.set_xticks(x, names, rotation=30, fontsize=8)
        ax.set_title(t, fontsize=9)
        ax.legend(fontsize=6)
    idp = summary.get("idp_MPa", {})
    m = summary.get("margins", {}).get("fibre_stretch")
    judged_txt = "" if not m else (
        f"; judged fibre strain (p95) {100 * (m['value'] - 1):.1f} % at {m['level']} "
        f"{m['sector']}, {m['fraction_of_limit']:.0%} of the limit")
    fig.suptitle(f"{summary['task'].get('name', '')}: IDP " + ", ".join(
        f"{k} {v:.2f} MPa" for k, v in idp.items()) + judged_txt
        + ("" if summary.get("converged", True) else "  (NOT CONVERGED: partial load)"),
        fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
