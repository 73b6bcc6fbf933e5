"""Figure of the ligament force-elongation curves of the model beside Pintar et al. 1992."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["PAPER_LABELS", "plot_ligaments"]

#: Labels of the seed paper's Fig. 11.
PAPER_LABELS = {"CL": "L-C", "LF": "L-F", "ISL": "L-I", "ITL": "L-IT", "ALL": "L-A",
                "SSL": "L-S", "PLL": "L-P"}


def plot_ligaments(curves: list[dict[str, Any]], points: list[dict[str, Any]],
                   path: str | Path, source: str = "") -> None:
    """One panel per ligament: force against elongation per level, and the experiment.

    Operating points of ROM runs as dots; the corridor of Pintar et al. 1992 (mean +- 2 SD of
    the whole-ligament curves, L4-S1 group) shaded, with its failure point (cross); for the
    intertransverse ligament, which Pintar did not test, Chazal et al. 1985's stiffness as a
    dashed line to its failure elongation.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from spinefem.io.reference import pintar_corridors
    from spinefem.mechanics.ligaments import pintar1992_measurements

    measured = pintar1992_measurements()
    corridors = pintar_corridors()

    names = list(dict.fromkeys(c["ligament"] for c in curves))
    levels = list(dict.fromkeys(c["level"] for c in curves))
    colours = {lv: f"C{i}" for i, lv in enumerate(levels)}
    ncol = 4
    nrow = -(-len(names) // ncol)
    fig, axes = plt.subplots(nrow, ncol, squeeze=False, figsize=(3.3 * ncol, 2.9 * nrow))
    dmax = max(float(c["elongation_mm"][-1]) for c in curves)
    for ax, name in zip(axes.flat, names, strict=False):
        for c in curves:
            if c["ligament"] == name:
                ax.plot(c["elongation_mm"], c["force_N"], "-", color=colours[c["level"]],
                        label=f"{c['level']} law")
        for level in levels:
            pts = [p for p in points if p["ligament"] == name and p["level"] == level
                   and 0.0 <= p["elongation_mm"] <= dmax]
            if pts:
                ax.plot([p["elongation_mm"] for p in pts], [p["force_N"] for p in pts], ".",
                        ms=3, color=colours[level], alpha=0.5, label=f"{level} ROM run")
        reached = [p["elongation_mm"] for p in points if p["ligament"] == name]
        xmax = min(dmax, max(5.0, 1.1 * max(reached or [0.0])))
        ax.set_xlim(0.0, xmax)
        shown = [f for c in curves if c["ligament"] == name
                 for f in np.asarray(c["force_N"])[np.asarray(c["elongation_mm"]) <= xmax]]
        if name in corridors:
            band = corridors[name]
            lo, hi = band.band(2.0)
            ax.fill_between(band.elongation_mm, lo, hi, color="0.6", alpha=0.35, lw=0,
                            label="Pintar 1992 mean +- 2 SD")
            ax.plot(band.elongation_mm, band.force_N, "s", ms=3, color="0.3")
            ax.plot([band.failure_elongation_mm], [band.failure_force_N], "x", color="k",
                    label=f"failure {band.failure_force_N:.0f} N")
            shown += [h for h, d in zip(hi, band.elongation_mm, strict=True) if d <= xmax]
        else:
            for level in levels:
                if (name, level) not in measured:
                    continue
                k, d_fail = measured[(name, level)]
                d_end = min(d_fail, xmax)
                ax.plot([0.0, d_end], [0.0, k * d_end], "--", lw=1, color=colours[level],
                        label=f"Chazal 1985 {level}: {k:g} N/mm")
                if d_fail <= xmax:
                    ax.plot([d_fail], [k * d_fail], "x", color=colours[level])
                shown.append(k * d_end)
        ax.set_ylim(0.0, 1.05 * max(shown or [1.0]) + 1e-9)
        ax.set_title(f"{name} ({PAPER_LABELS.get(name, name)})", fontsize=9)
        ax.set_xlabel("elongation beyond slack (mm)")
        ax.set_ylabel("force (N)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    for ax in list(axes.flat)[len(names):]:
        ax.axis("off")
    fig.suptitle("Ligament force-elongation curves of the model" + (f" ({source})" if source
                                                                     else ""), fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
