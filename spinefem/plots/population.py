"""Figures of the population study: histograms per level, exceedance curves, Sobol bars.

Every limit is drawn with its source beside the model's distribution: the tissue limits and the
in vivo pressure of :class:`spinefem.occupational.lifting.TissueLimits`, the NIOSH (1981) limits.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from spinefem.names import LEVELS

__all__ = ["plot_exceedance", "plot_histograms", "plot_sobol"]

_PANELS = (("idp_{v}_MPa", "nucleus pressure (MPa)", "idp_in_vivo_round_back"),
           ("fibre_strain_p95_{v}", "fibre strain, 95 % volume quantile (-)", "fibre_strain"),
           ("fibre_stress_p95_{v}_MPa", "fibre stress, 95 % volume quantile (MPa)",
            "fibre_stress"),
           ("surface_circumferential_max_{v}_pct",
            "outer-annulus surface strain, circumferential (%)", ""),
           ("compression_{v}_N", "disc compression, load model (N)", "niosh_action_{lv}"))


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _column(records: Sequence[Mapping[str, Any]], column: str) -> np.ndarray:
    v = [r["outputs"].get(column, math.nan) for r in records if r["status"] == "ok"]
    return np.array([x for x in v if x is not None and math.isfinite(x)], float)


def _short(source: str) -> str:
    return source.split(":")[0].split(";")[0][:48]


def plot_histograms(records: Sequence[Mapping[str, Any]], path: Any, limits: Sequence[Any]
                    ) -> None:
    """One row per level: pressure, fibre strain and stress, surface strain, compression."""
    plt = _plt()
    by_name = {lim.name: lim for lim in limits}
    fig, axes = plt.subplots(len(LEVELS), len(_PANELS), figsize=(18, 6.5), squeeze=False)
    n_ok = sum(1 for r in records if r["status"] == "ok")
    for row, lv in zip(axes, LEVELS, strict=True):
        v = lv.replace("-", "")
        for ax, (col, label, lim_name) in zip(row, _PANELS, strict=True):
            data = _column(records, col.format(v=v))
            if data.size:
                ax.hist(data, bins=max(5, min(20, data.size // 3)), color="tab:blue", alpha=0.7,
                        label=f"model, {data.size} workers")
            lim = by_name.get(lim_name.format(lv=lv))
            if lim is not None:
                ax.axvline(lim.value, color="tab:red", ls="--",
                           label=f"{lim.value:g} {lim.unit}: {_short(lim.source)}")
            ax.set_xlabel(f"{lv} {label}")
            ax.legend(fontsize=6)
    fig.suptitle(f"Population: {n_ok} of {len(records)} samples finished")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_exceedance(records: Sequence[Mapping[str, Any]], path: Any, limits: Sequence[Any]
                    ) -> None:
    """P(X > x) of each judged quantity (model), each limit with P and its 95 % interval."""
    from spinefem.population.statistics import exceedance

    plt = _plt()
    shown = [lim for lim in limits if not lim.name.startswith("niosh_maximum")]
    cols = sorted({lim.column for lim in shown}, key=lambda c: [x.column for x in shown].index(c))
    fig, axes = plt.subplots(1, len(cols), figsize=(5.0 * len(cols), 4.2), squeeze=False)
    for ax, col in zip(axes[0], cols, strict=True):
        data = np.sort(_column(records, col))
        if data.size:
            p = 1.0 - np.arange(1, data.size + 1) / data.size
            ax.step(data, p, where="post", label="model (empirical)")
        for lim in (x for x in limits if x.column == col):
            color = "tab:red" if "maximum" not in lim.name else "darkred"
            e = exceedance(data.tolist(), lim.value)
            ax.axvline(lim.value, ls="--", color=color,
                       label=f"{lim.name}: {lim.value:g} {lim.unit} ({_short(lim.source)})")
            if data.size:  # P at the limit with its Clopper-Pearson 95 % interval
                ax.errorbar([lim.value], [e["p"]], yerr=[[e["p"] - e["ci_low"]],
                                                         [e["ci_high"] - e["p"]]],
                            fmt="o", color=color, capsize=3,
                            label=f"P = {e['p']:.2f} [{e['ci_low']:.2f}, {e['ci_high']:.2f}]")
        ax.set_xlabel(col)
        ax.set_ylabel("P(value > x)")
        ax.set_ylim(0, 1.05)
        ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(0.0, -0.16))
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def plot_sobol(sobol: Mapping[str, Any], path: Any) -> None:
    """First-order and total Sobol indices (bars with their bootstrap intervals) per output."""
    plt = _plt()
    targets = [t for t, v in sobol.items() if isinstance(v, dict)]
    fig, axes = plt.subplots(1, len(targets), figsize=(4.0 * len(targets), 5.0), squeeze=False,
                             sharey=True)
    names = list(sobol[targets[0]]) if targets else []
    # one input order for every panel (they share the y axis): by the mean total index
    order = np.argsort([np.mean([sobol[t][k]["ST"] for t in targets]) for k in names])
    for ax, t in zip(axes[0], targets, strict=True):
        y = np.arange(len(names))
        s1 = np.array([sobol[t][names[i]]["S1"] for i in order])
        st = np.array([sobol[t][names[i]]["ST"] for i in order])
        ax.barh(y + 0.2, st, 0.4, xerr=[sobol[t][names[i]]["ST_conf"] for i in order],
                label="total", color="tab:orange")
        ax.barh(y - 0.2, s1, 0.4, xerr=[sobol[t][names[i]]["S1_conf"] for i in order],
                label="first order", color="tab:blue")
        ax.set_yticks(y, [names[i] for i in order], fontsize=7)
        ax.set_title(t, fontsize=8)
        ax.set_xlabel("Sobol index (surrogate)")
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
