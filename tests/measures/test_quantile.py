"""Volume-weighted quantiles: closed forms, and the same number on one and two ranks."""

from __future__ import annotations

from mpi4py import MPI

import numpy as np
import pytest

from spinefem.measures.quantile import volume_quantile, volume_quantiles, weighted_quantile


def test_a_linear_field_on_equal_cells_gives_the_exact_quantile():
    # v = x sampled at the centres of n equal cells of [0, 1]: P(v <= t) = t, so t(q) = q
    n = 200
    x = (np.arange(n) + 0.5) / n
    for q in (0.5, 0.9, 0.95):
        assert abs(weighted_quantile(x, np.full(n, 1.0 / n), q) - q) < 1e-12


def test_weights_are_volumes():
    # values 0 (volume 9) and 1 (volume 1): 95 % of the volume lies at or below ... the
    # midpoints are c = 0.45 (v = 0) and 0.95 (v = 1), so t(0.95) = 1 and t(0.7) = 0.5
    v, w = np.array([1.0, 0.0]), np.array([1.0, 9.0])
    assert weighted_quantile(v, w, 0.95) == pytest.approx(1.0)
    assert weighted_quantile(v, w, 0.7) == pytest.approx(0.5)
    assert weighted_quantile(v, w, 0.2) == pytest.approx(0.0)


def test_a_spike_of_small_volume_leaves_the_quantile_alone():
    # a linear field plus one huge value in a cell of 1e-4 of the volume
    n = 1000
    x = (np.arange(n) + 0.5) / n
    w = np.full(n, 1.0)
    v = np.append(x, 1e6)
    w = np.append(w, 0.1)
    assert abs(weighted_quantile(v, w, 0.95) - 0.95) < 1e-3
    assert np.max(v) == 1e6


def test_bad_input():
    with pytest.raises(ValueError, match="outside"):
        weighted_quantile(np.ones(3), np.ones(3), 1.5)
    with pytest.raises(ValueError, match="weights"):
        weighted_quantile(np.ones(3), np.ones(2), 0.5)
    assert np.isnan(weighted_quantile(np.zeros(0), np.zeros(0), 0.5))


def test_distributed_quantile_equals_the_serial_one():
    comm = MPI.COMM_WORLD
    rng = np.random.default_rng(7)
    v, w = rng.normal(size=301), rng.uniform(0.5, 2.0, size=301)
    serial = weighted_quantile(v, w, 0.95)
    # this rank's share of the samples (uneven, one rank may hold none of key "b")
    part = np.array_split(np.arange(v.size), comm.size)[comm.rank]
    assert volume_quantile(v[part], w[part], 0.95, comm) == serial
    mine = {"a": (v[part], w[part]),
            "b": (v[:50], w[:50]) if comm.rank == 0 else (np.zeros(0), np.zeros(0))}
    got = volume_quantiles(mine, 0.95, comm)
    assert got["a"] == serial
    assert got["b"] == weighted_quantile(v[:50], w[:50], 0.95)
