"""The statistics of a population: distributions per level, exceedance probabilities with CIs.

Only the samples with ``status == "ok"`` enter the distributions. An exceedance probability
p = k / n (k of the n ok samples above the limit) carries the Clopper-Pearson 95 % interval
(:meth:`scipy.stats.binomtest(...).proportion_ci`, ``method="exact"``), and beside it the
interval that the samples that did not finish could move it over: ``p_if_failed_below`` =
k / (n + f) and ``p_if_failed_above`` = (k + f) / (n + f), f failed samples. A quasi-random
design covers the input space more evenly than independent draws, so the binomial interval is
conservative for it.

The limits judged (``limits``): the tissue limits of :class:`spinefem.occupational.lifting.
TissueLimits` on the robust measures (the largest sector 95 % volume quantile of fibre strain
and fibre stress), the in vivo nucleus pressure of lifting with a round back (Wilke et al.
1999; a reference, not a failure limit) and the NIOSH (1981) action and maximum permissible
limits on the load model's disc compression at each level.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from spinefem.names import LEVELS

__all__ = ["Limit", "distribution", "distribution_table", "exceedance", "exceedance_table",
           "limits", "summarise"]

QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)


@dataclasses.dataclass(frozen=True)
class Limit:
    """A limit on one output column: exceeded when the value is above ``value``."""

    name: str
    column: str
    value: float
    unit: str
    source: str


def limits(tissue: Any = None, niosh: Any = None) -> list[Limit]:
    """The limits a population is judged on (defaults: the lifting study's)."""
    from spinefem.occupational.lifting import TissueLimits
    from spinefem.occupational.loadmodel import NioshLimits

    tissue = tissue or TissueLimits()
    niosh = niosh or NioshLimits()

    def src(obj: Any, name: str) -> str:
        return next(f.metadata.get("source", "") for f in dataclasses.fields(obj)
                    if f.name == name)

    out = [Limit("fibre_strain", "fibre_strain_p95_max", tissue.fibre_failure_stretch - 1.0, "-",
                 src(tissue, "fibre_failure_stretch")),
           Limit("fibre_stress", "fibre_stress_p95_max_MPa", tissue.lamella_strength_MPa, "MPa",
                 src(tissue, "lamella_strength_MPa")),
           Limit("idp_in_vivo_round_back", "idp_max_MPa", tissue.idp_lifting_round_back_MPa,
                 "MPa", src(tissue, "idp_lifting_round_back_MPa"))]
    for lv in LEVELS:
        col = f"compression_{lv.replace('-', '')}_N"
        out.append(Limit(f"niosh_action_{lv}", col, niosh.action_limit_N, "N",
                         src(niosh, "action_limit_N")))
        out.append(Limit(f"niosh_maximum_permissible_{lv}", col,
                         niosh.maximum_permissible_limit_N, "N",
                         src(niosh, "maximum_permissible_limit_N")))
    return out


def distribution(values: Sequence[float]) -> dict[str, Any]:
    """n, mean, SD, min, max and the 5/25/50/75/95 % quantiles of finite ``values``."""
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], float)
    if not v.size:
        return {"n": 0}
    q = np.quantile(v, QUANTILES)
    return {"n": int(v.size), "mean": float(v.mean()),
            "sd": float(v.std(ddof=1)) if v.size > 1 else 0.0,
            "min": float(v.min()), "max": float(v.max()),
            **{f"p{round(100 * p):02d}": float(x) for p, x in zip(QUANTILES, q, strict=True)}}


def exceedance(values: Sequence[float], limit: float, failed: int = 0,
               confidence: float = 0.95) -> dict[str, Any]:
    """P(value > limit) over ``values`` with its Clopper-Pearson interval (module docstring)."""
    from scipy.stats import binomtest

    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], float)
    n, k = int(v.size), int(np.sum(v > limit))
    out: dict[str, Any] = {"n": n, "exceeding": k, "failed": int(failed),
                           "confidence": confidence}
    if n == 0:
        return {**out, "p": math.nan, "ci_low": math.nan, "ci_high": math.nan}
    ci = binomtest(k, n).proportion_ci(confidence_level=confidence, method="exact")
    return {**out, "p": k / n, "ci_low": float(ci.low), "ci_high": float(ci.high),
            "p_if_failed_below": k / (n + failed), "p_if_failed_above": (k + failed) / (n + failed)}


def summarise(records: Sequence[Mapping[str, Any]], outputs: Sequence[str],
              judged: Sequence[Limit]) -> dict[str, Any]:
    """Counts by status, the distribution of every output and every limit's exceedance."""
    ok = [r for r in records if r["status"] == "ok"]
    failed = len(records) - len(ok)
    status: dict[str, int] = {}
    for r in records:
        status[r["status"]] = status.get(r["status"], 0) + 1
    columns = {c: [r["outputs"].get(c, math.nan) for r in ok] for c in outputs}
    return {
        "samples": len(records), "status": status,
        "failures": [{"index": r["index"], "status": r["status"], "error": r["error"]}
                     for r in records if r["status"] != "ok"],
        "distributions": {c: distribution(v) for c, v in columns.items()},
        "exceedance": {lim.name: {"column": lim.column, "limit": lim.value, "unit": lim.unit,
                                  "source": lim.source,
                                  **exceedance(columns[lim.column], lim.value, failed)}
                       for lim in judged},
    }


def distribution_table(summary: Mapping[str, Any]) -> tuple[list[str], list[list[Any]]]:
    """The summary table of the distributions: one row per output column (``summary.csv``)."""
    keys = ["n", "mean", "sd", "min", *(f"p{round(100 * p):02d}" for p in QUANTILES), "max"]
    rows = [[column, *(d.get(k, math.nan) for k in keys)]
            for column, d in summary["distributions"].items()]
    return ["output", *keys], rows


def exceedance_table(summary: Mapping[str, Any]) -> tuple[list[str], list[list[Any]]]:
    """The table of the exceedance probabilities: one row per limit (``exceedance.csv``)."""
    keys = ["column", "limit", "unit", "exceeding", "n", "failed", "p", "ci_low", "ci_high",
            "p_if_failed_below", "p_if_failed_above", "confidence", "source"]
    rows = [[name, *(e.get(k, math.nan) for k in keys)]
            for name, e in summary["exceedance"].items()]
    return ["limit_name", *keys], rows

