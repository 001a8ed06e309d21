"""Shepard sums, compiled: sum_(J != I) W_IJ from the tree's unordered pairs, or from a cell list
without any pair list (:func:`anisph.core.cloud.shepard_volumes`)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from . import runtime
from .shapes import _offset, _shape


def shepard_sums(
    half: NDArray[np.integer], points: NDArray[np.float64], h: float, code: int, scale: float
) -> tuple[NDArray[np.float64], int]:
    """sum_(J != I) W_IJ for every particle from the unordered pairs ``half`` (P, 2), and the first
    pair at distance 0 (-1: none).

    W = ``scale`` f(r / h) with the shape ``code``
    (:data:`~anisph.core.compiled.shapes.KERNEL_CODES`); each pair adds to both ends, in per-thread
    sums, so that neither the ordered pair list nor the distances are stored.
    """
    pts = np.ascontiguousarray(points, dtype=np.float64)
    # One sum per thread (not per chunk): each is N long.
    bounds = (
        runtime.chunks(len(half), per_thread=1)
        if len(half) >= runtime.THREADED_MIN
        else np.array([0, len(half)])
    )
    sums = np.zeros((len(bounds) - 1, len(pts)))
    zero = runtime.in_threads(
        _shepard, len(half), half, pts, float(h), code, float(scale), bounds, sums, bounds=bounds
    )
    found = [z for z in zero if z >= 0]
    return sums.sum(axis=0), min(found) if found else -1


CELLS_PER_POINT = 4
"""The cell list serves clouds whose grid of cells of side 2h over their bounding box has at most
this many cells per point (else the tree's pairs: a sparse cloud in a wide box)."""


def cell_shepard_sums(
    points: NDArray[np.float64], h: float, code: int, scale: float, support: float
) -> tuple[NDArray[np.float64], int, int] | None:
    """sum_(J != I) W_IJ for every particle from a cell list of side ``support`` h (each particle
    visits the 3^d cells around its own), and the first pair at distance 0 as (a, b) (-1, -1:
    none); None where the grid would exceed :data:`CELLS_PER_POINT` cells per point.

    Nothing pair-sized is stored, and each particle's sum is its own (no per-thread copies): at
    1e6 particles in 2D at eta 2 the tree's 2.5e7 unordered pairs cost 0.4 GB and most of the time.
    """
    pts = np.ascontiguousarray(points, dtype=np.float64)
    n, dim = pts.shape
    side = float(support) * float(h)
    low = pts.min(axis=0)
    shape = np.floor((pts.max(axis=0) - low) / side).astype(np.int64) + 1
    if float(np.prod(shape.astype(np.float64))) > CELLS_PER_POINT * n:
        return None
    cell = np.minimum(np.floor((pts - low) / side).astype(np.int64), shape - 1)
    key = np.ravel_multi_index(tuple(cell.T), tuple(shape))
    order = np.argsort(key, kind="stable")
    starts = np.zeros(int(np.prod(shape)) + 1, dtype=np.int64)
    np.cumsum(np.bincount(key, minlength=len(starts) - 1), out=starts[1:])
    sums = np.zeros(n)
    zero = np.full(n, -1, dtype=np.int64)
    # The candidates read in cell order: contiguous points instead of a gather per distance.
    runtime.in_threads(
        _cell_shepard,
        n,
        pts,
        np.ascontiguousarray(pts[order]),
        cell,
        shape,
        starts,
        order,
        float(h),
        side,
        code,
        float(scale),
        sums,
        zero,
    )
    hit = np.flatnonzero(zero >= 0)
    if hit.size:
        return sums, int(hit[0]), int(zero[hit[0]])
    return sums, -1, -1


@runtime.jit_kernel
def _cell_shepard(
    lo, hi, pts, ordered, cell, shape, starts, order, h, side, code, sw, sums, zero
):  # pragma: no cover - compiled
    dim = pts.shape[1]
    x = np.empty(dim)
    lower = np.empty(dim, dtype=np.int64)
    span = np.empty(dim, dtype=np.int64)
    at = np.empty(dim, dtype=np.int64)
    for i in range(lo, hi):
        total = 0.0
        count = 1
        for a in range(dim):
            lower[a] = max(cell[i, a] - 1, 0)
            span[a] = min(cell[i, a] + 1, shape[a] - 1) - lower[a] + 1
            count *= span[a]
        for c in range(count):
            rest = c
            flat = 0
            for a in range(dim - 1, -1, -1):
                at[a] = lower[a] + rest % span[a]
                rest //= span[a]
            for a in range(dim):
                flat = flat * shape[a] + at[a]
            for e in range(starts[flat], starts[flat + 1]):
                r2 = 0.0
                for a in range(dim):
                    x[a] = ordered[e, a] - pts[i, a]
                    r2 += x[a] * x[a]
                if r2 < side * side:
                    b = order[e]
                    if b == i:
                        continue
                    if r2 == 0.0 and zero[i] < 0:
                        zero[i] = b
                    total += sw * _shape(np.sqrt(r2) / h, code, dim)[0]
        sums[i] = total


@runtime.jit_kernel
def _shepard(lo, hi, half, pts, h, code, sw, bounds, sums):  # pragma: no cover - compiled
    # The pairs lo:hi are chunk c of bounds; they add to row c of sums (one row per chunk).
    c = np.searchsorted(bounds, lo, side="right") - 1
    dim = pts.shape[1]
    x = np.empty(dim)
    first = -1
    for p in range(lo, hi):
        a = half[p, 0]
        b = half[p, 1]
        r = _offset(pts, a, b, x)
        if r == 0.0 and first < 0:
            first = p
        w = sw * _shape(r / h, code, dim)[0]
        sums[c, a] += w
        sums[c, b] += w
    return first
