"""The shared sampling tools: the Poisson-disc thinning against a sequential greedy selection, the
stations along a curve by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from anisph.core.domains._sampling import check_factors, stations, thin, thin_dense


def _greedy(points, radius, priority):
    """The definition: visit the points by decreasing priority (ties by index), keep one unless a
    kept point lies closer than the smaller radius; infinite priorities are kept regardless."""
    order = sorted(range(len(points)), key=lambda k: (-priority[k], k))
    kept = []
    for k in order:
        if np.isinf(priority[k]) or all(
            np.linalg.norm(points[k] - points[m]) >= min(radius[k], radius[m]) for m in kept
        ):
            kept.append(k)
    out = np.zeros(len(points), dtype=bool)
    out[kept] = True
    return out


@pytest.mark.parametrize("dim", [2, 3])
def test_thin_is_the_greedy_selection(dim):
    rng = np.random.default_rng(dim)
    points = rng.uniform(0, 1, (400, dim))
    radius = 0.05 + 0.15 * points[:, 0]
    priority = rng.random(400)
    priority[:5] = np.inf
    np.testing.assert_array_equal(thin(points, radius, priority), _greedy(points, radius, priority))


def test_thin_dense_keeps_the_radius():
    rng = np.random.default_rng(0)
    points = rng.uniform(0, 1, (20000, 2))
    radius = np.full(len(points), 0.05)
    keep = thin_dense(points, radius, rng.random(len(points)), 0.005)
    kept = points[keep]
    gap = np.linalg.norm(kept[:, None] - kept[None], axis=2) + np.eye(len(kept))
    assert gap.min() >= 0.05
    # every candidate lies within the stages' radii (at most 2 r together) of a kept point
    near = np.linalg.norm(points[:, None] - kept[None], axis=2).min(axis=1)
    assert near.max() < 2 * 0.05


def test_stations_by_hand():
    def line(u):
        return np.column_stack([u, np.zeros_like(u)])

    np.testing.assert_allclose(stations(1.0, line, 0.3), [0, 0.25, 0.5, 0.75, 1.0])

    # s(x) = 0.1 (1 + x): tau(1) = ln 2 / 0.1 = 6.93 -> 7 steps, u_k = exp(k ln 2 / 7) - 1
    def graded(x):
        return 0.1 * (1 + x[:, 0])

    u = stations(1.0, line, graded)
    np.testing.assert_allclose(u, np.exp(np.arange(8) * math.log(2) / 7) - 1, atol=1e-4)


def test_factors():
    np.testing.assert_array_equal(check_factors(2.0, 3), [2, 2, 2])
    for bad in ([1, 0], [1, -1], [1, np.inf], "ab"):
        with pytest.raises(ValueError, match="factors"):
            check_factors(bad, 2)
