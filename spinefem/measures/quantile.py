"""Volume-weighted quantiles of cell or quadrature-point values, serial and distributed.

A field sampled at points i (cell centres or quadrature points) with values v_i and volumes
w_i > 0 (the volume each point stands for) has the volume distribution
P(v <= t) = sum_{v_i <= t} w_i / W, W = sum_i w_i. Its q-quantile is taken with the midpoint
rule: sort the samples by value, give sample i the cumulative fraction
c_i = (w_1 + ... + w_{i-1} + w_i / 2) / W and interpolate t(q) linearly in (c_i, v_i), constant
beyond the first and the last midpoint. With equal weights this is the Hazen quantile; for a
linear field on equal cells it is exact (the 95 % quantile of v = x on [0, 1] is 0.95).

Unlike the largest value, the quantile of a field that converges in L1 converges with the mesh:
a singular point (a re-entrant edge, the corner where a soft lamella meets a rigid endplate)
takes a volume that shrinks with the cells, so its spike leaves the 95 % quantile alone.

:func:`volume_quantile` gathers the samples of every rank (``allgather``) and sorts them by
(value, weight), so every rank returns the same number, whatever the partition.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["volume_quantile", "volume_quantiles", "weighted_quantile"]


def weighted_quantile(values: np.ndarray, weights: np.ndarray, q: float) -> float:
    """The q-quantile (0 <= q <= 1) of ``values`` weighted by ``weights`` (midpoint rule).

    NaN for no samples. ValueError for q outside [0, 1], mismatched shapes or a negative
    weight.
    """
    v = np.asarray(values, dtype=float).ravel()
    w = np.asarray(weights, dtype=float).ravel()
    if not 0.0 <= q <= 1.0:
        raise ValueError(f"quantile {q} is outside [0, 1]")
    if v.shape != w.shape:
        raise ValueError(f"{v.size} values but {w.size} weights")
    if np.any(w < 0.0):
        raise ValueError("a negative weight")
    keep = w > 0.0
    v, w = v[keep], w[keep]
    if not v.size:
        return float("nan")
    order = np.lexsort((w, v))
    v, w = v[order], w[order]
    total = w.sum()
    c = (np.cumsum(w) - 0.5 * w) / total
    return float(np.interp(q, c, v))


def volume_quantiles(samples: dict[Any, tuple[np.ndarray, np.ndarray]], q: float,
                     comm: Any) -> dict[Any, float]:
    """:func:`weighted_quantile` of each key's (values, weights) over all ranks of ``comm``.

    Collective: every rank passes the same keys (its own samples, possibly empty) and gets the
    same numbers.
    """
    keys = sorted(samples, key=str)
    mine = [(np.asarray(samples[k][0], float).ravel(), np.asarray(samples[k][1], float).ravel())
            for k in keys]
    parts: Sequence[list[tuple[np.ndarray, np.ndarray]]] = (
        comm.allgather(mine) if comm.size > 1 else [mine])
    out = {}
    for i, k in enumerate(keys):
        v = np.concatenate([p[i][0] for p in parts])
        w = np.concatenate([p[i][1] for p in parts])
        out[k] = weighted_quantile(v, w, q)
    return out


def volume_quantile(values: np.ndarray, weights: np.ndarray, q: float, comm: Any) -> float:
    """The q-quantile of one distributed field (this rank's samples; collective)."""
    return volume_quantiles({0: (values, weights)}, q, comm)[0]
