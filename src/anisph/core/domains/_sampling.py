"""What the domains and :func:`anisph.fill` share: checking a spacing, placing points along a curve
at a (graded) spacing, and thinning a candidate set to a variable-radius Poisson-disc set."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from .base import Spacing

MAX_POINTS = 50_000_000
"""The most points a sampling (or a filled cloud) may have; a finer spacing is refused."""

CURVE_SAMPLES = 8
"""Samples of a graded spacing per local spacing along a curve, for the integral of 1/s."""

CONFLICT_ROWS = 1 << 15
"""Points whose conflicts are searched together (bounds the memory of the neighbour lists)."""

Curve = Callable[[NDArray[np.float64]], NDArray[np.float64]]
"""A curve by arclength: (U,) arclengths -> (U, d) points."""


def check_spacing(spacing: Spacing) -> float | Callable[..., NDArray[np.float64]]:
    """``spacing`` as a float (positive and finite) or the callable itself; ValueError naming
    ``spacing`` otherwise (a callable's values are checked where it is called,
    :func:`spacing_at`)."""
    if callable(spacing):
        return spacing
    if isinstance(spacing, bool):
        raise ValueError(f"spacing must be a positive number or a callable, got {spacing!r}")
    try:
        s = float(spacing)
    except (TypeError, ValueError):
        raise ValueError(
            f"spacing must be a positive number or a callable, got {spacing!r}"
        ) from None
    if not (s > 0 and math.isfinite(s)):
        raise ValueError(f"spacing must be positive and finite, got {spacing!r}")
    return s


def spacing_at(spacing: Spacing, points: NDArray[np.float64]) -> NDArray[np.float64]:
    """The spacing at ``points`` (Q, d), (Q,): a constant broadcast, or the callable's values,
    which must be (Q,) positive and finite (ValueError naming ``spacing``)."""
    if not callable(spacing):
        return np.full(len(points), float(spacing))
    values = np.asarray(spacing(points), dtype=np.float64)
    if values.shape != (len(points),):
        raise ValueError(
            f"spacing must return an array of shape ({len(points)},) for ({len(points)}, "
            f"{points.shape[1]}) points, got shape {values.shape}"
        )
    bad = ~(np.isfinite(values) & (values > 0))
    if bad.any():
        k = int(np.argmax(bad))
        raise ValueError(
            f"spacing must return positive finite values; it gives {values[k]} at "
            f"{points[k].tolist()}"
        )
    return values


def check_count(count: float, what: str) -> None:
    """ValueError naming ``spacing`` when ``count`` points exceed :data:`MAX_POINTS`."""
    if count > MAX_POINTS:
        raise ValueError(
            f"spacing: {what} would have about {count:.3g} points, more than {MAX_POINTS:.0e}"
        )


def check_factors(factors: ArrayLike, dim: int) -> NDArray[np.float64]:
    """``factors`` as (dim,) positive finite floats; ValueError naming ``factors`` otherwise."""
    try:
        f = np.asarray(factors, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"factors must be {dim} positive numbers, got {factors!r}") from None
    if f.size == 1:
        f = np.full(dim, f[0])
    if f.shape != (dim,) or not (np.isfinite(f).all() and (f > 0).all()):
        raise ValueError(f"factors must be {dim} positive finite numbers, got {factors!r}")
    return f


def stations(length: float, curve: Curve, spacing: Spacing) -> NDArray[np.float64]:
    """Arclengths 0 = u_0 < ... < u_n = ``length`` of points along ``curve``, at most the local
    spacing apart.

    A constant spacing s gives n = ceil(L / s) equal steps. A callable s gives equal steps of
    tau(u) = int_0^u du' / s(curve(u')) (trapezoidal rule on :data:`CURVE_SAMPLES` samples per
    local spacing): n = ceil(tau(L)), u_k = tau^-1(k tau(L) / n), so each step is about
    s tau(L) / n <= s.
    """
    if not callable(spacing):
        n = max(1, math.ceil(length / float(spacing) - 1e-9))
        check_count(n, "the boundary")
        return np.linspace(0.0, length, n + 1)
    m = 64
    while True:
        u = np.linspace(0.0, length, m + 1)
        s = spacing_at(spacing, curve(u))
        need = math.ceil(CURVE_SAMPLES * length / float(s.min()))
        check_count(need / CURVE_SAMPLES, "the boundary")
        if need <= m:
            break
        m = need
    inverse = 1.0 / s
    tau = np.concatenate([[0.0], np.cumsum(0.5 * (inverse[1:] + inverse[:-1]) * np.diff(u))])
    n = max(1, math.ceil(tau[-1] - 1e-9))
    out = np.interp(np.linspace(0.0, tau[-1], n + 1), tau, u)
    out[0], out[-1] = 0.0, length
    return out


def thin(
    points: NDArray[np.float64], radius: NDArray[np.float64], priority: NDArray[np.float64]
) -> NDArray[np.bool_]:
    """A variable-radius Poisson-disc subset of ``points``: the greedy selection in decreasing
    ``priority`` (ties: the lower index first), where a point is dropped when a kept point lies
    closer than min(r_i, r_j); points of infinite priority are all kept.

    Computed in Luby rounds, which give the greedy result: a point whose priority beats every
    undecided conflicting point's is kept and its conflicting points dropped, until none is
    undecided. The conflicts come from k-nearest-neighbour queries within r_i (k doubled where the
    k-th neighbour is still within r_i).

    Returns
    -------
    (N,) bool, the kept points
    """
    n = len(points)
    if n == 0:
        return np.zeros(0, dtype=bool)
    order = np.lexsort((np.arange(n), -priority))
    rank = np.empty(n, dtype=np.int64)
    rank[order] = np.arange(n)
    fixed = np.isinf(priority) & (priority > 0)
    i, j = _conflicts(points, radius)
    state = np.zeros(n, dtype=np.int8)  # 0 undecided, 1 kept, 2 dropped
    state[fixed] = 1
    state[j[fixed[i] & ~fixed[j]]] = 2
    while True:
        live = (state[i] == 0) & (state[j] == 0)
        i, j = i[live], j[live]
        undecided = state == 0
        if not undecided.any():
            break
        best = np.full(n, n, dtype=np.int64)
        if len(i):
            starts = np.flatnonzero(np.r_[True, i[1:] != i[:-1]])
            best[i[starts]] = np.minimum.reduceat(rank[j], starts)
        winners = undecided & (rank < best)
        state[winners] = 1
        state[j[winners[i]]] = 2
    return state == 1


def thin_dense(
    points: NDArray[np.float64],
    radius: NDArray[np.float64],
    priority: NDArray[np.float64],
    step: float,
) -> NDArray[np.bool_]:
    """:func:`thin` of candidates about ``step`` apart, in stages: radii min(r_i, 2^k step),
    k = 0, 1, ..., each stage thinning the survivors of the last, so that no stage meets more
    than a few conflicts per point however small ``step`` is against r. No two kept points lie
    closer than min(r_i, r_j); a dropped one lies within the stages' radii (less than 2 r) of a
    kept one."""
    keep = np.arange(len(points))
    reach = step
    while True:
        stage = np.minimum(radius[keep], reach)
        keep = keep[thin(points[keep], stage, priority[keep])]
        if reach >= radius.max():
            break
        reach *= 2.0
    out = np.zeros(len(points), dtype=bool)
    out[keep] = True
    return out


def _conflicts(
    points: NDArray[np.float64], radius: NDArray[np.float64]
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Every ordered pair (i, j), i != j, with |x_i - x_j| < min(r_i, r_j), sorted by i."""
    n, d = points.shape
    tree = cKDTree(points)
    parts_i, parts_j = [], []
    for start in range(0, n, CONFLICT_ROWS):
        rows = np.arange(start, min(n, start + CONFLICT_ROWS))
        k = min(n, 4 * 2**d + 1)
        while len(rows):
            dist, nbr = tree.query(
                points[rows], k=k, distance_upper_bound=float(radius[rows].max())
            )
            dist, nbr = dist.reshape(len(rows), -1), nbr.reshape(len(rows), -1)
            full = (dist[:, -1] < radius[rows]) & (k < n)
            done = ~full
            r, dd, jj = rows[done], dist[done], nbr[done]
            valid = jj < n
            jj = np.where(valid, jj, 0)
            hit = valid & (jj != r[:, None]) & (dd < np.minimum(radius[r, None], radius[jj]))
            parts_i.append(np.broadcast_to(r[:, None], hit.shape)[hit])
            parts_j.append(jj[hit])
            rows = rows[full]
            k = min(n, 2 * k)
    i = np.concatenate(parts_i)
    j = np.concatenate(parts_j)
    order = np.argsort(i, kind="stable")
    return i[order], j[order]
