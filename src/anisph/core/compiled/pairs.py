"""The pair list, compiled: the symmetrisation of the tree's pairs (:mod:`anisph.core.neighbours`),
offsets and distances only on request, the index bandwidth of the pairs."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from . import runtime


def symmetric_pairs(
    half: NDArray[np.integer],
    points: NDArray[np.float64],
    radius: float,
    index_dtype: type,
    radii: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.integer], NDArray[np.int64], tuple[int, int] | None]:
    """Both orientations of the unordered pairs ``half`` with r < radius (with ``radii`` R_I: r <
    (R_I + R_J) / 2), grouped by row.

    Returns ``(j, indptr, coincident)``: within a row, the pairs with I first in ``half`` come
    first, in their order, then those with I second (the order of the numpy path); ``coincident``
    is the first pair of ``half`` at distance 0, or None. Offsets and distances are not stored
    (:func:`pair_offsets` computes them on demand).
    """
    pts = np.ascontiguousarray(points)
    n = len(pts)
    per = np.zeros(0) if radii is None else np.ascontiguousarray(radii, dtype=np.float64)
    keep, first, zero = runtime.call(_pair_counts, half, pts, float(radius), per, n)
    counts = first[0] + first[1]
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=indptr[1:])
    j = np.empty(int(indptr[-1]), dtype=index_dtype)
    # Side 0 (I first in the pair) fills the start of each row, side 1 the rest: two threads.
    starts = np.stack([indptr[:-1], indptr[:-1] + first[0]])
    if len(half) >= runtime.THREADED_MIN:
        runtime.in_threads(_pair_fill_side, 2, half, keep, starts, j, bounds=[0, 1, 2])
    else:
        runtime.call(_pair_fill_side, 0, 2, half, keep, starts, j)
    coincident = None if zero < 0 else (int(half[zero, 0]), int(half[zero, 1]))
    return j, indptr, coincident


def pair_offsets(
    indptr: NDArray[np.int64], j: NDArray[np.integer], points: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """xt = (r_J - r_I) as (d, P) and r = |r_J - r_I| (P,) for the pairs grouped by row."""
    pts = np.ascontiguousarray(points, dtype=np.float64)
    xt = np.empty((pts.shape[1], len(j)))
    r = np.empty(len(j))
    runtime.in_threads(_offsets_fill, len(indptr) - 1, indptr, j, pts, xt, r)
    return xt, r


def bandwidth(indptr: NDArray[np.int64], j: NDArray[np.integer]) -> int:
    """max |J - I| over the pairs (I, J): how far apart in index neighbours are (0 without
    pairs)."""
    return max(int(top) for top in runtime.in_threads(_bandwidth, len(indptr) - 1, indptr, j))


@runtime.jit_kernel
def _pair_counts(half, pts, radius, radii, n):  # pragma: no cover - compiled
    keep = np.empty(len(half), dtype=np.bool_)
    counts = np.zeros((2, n), dtype=np.int64)
    dim = pts.shape[1]
    zero = -1
    for p in range(len(half)):
        a = half[p, 0]
        b = half[p, 1]
        r2 = 0.0
        for k in range(dim):
            dx = pts[b, k] - pts[a, k]
            r2 += dx * dx
        if r2 == 0.0 and zero < 0:
            zero = p
        # query_pairs keeps r <= radius; the kernels need the strict r < 2h.
        bound = radius if len(radii) == 0 else 0.5 * (radii[a] + radii[b])
        keep[p] = np.sqrt(r2) < bound
        if keep[p]:
            counts[0, a] += 1
            counts[1, b] += 1
    return keep, counts, zero


@runtime.jit_kernel
def _pair_fill_side(lo, hi, half, keep, starts, j):  # pragma: no cover - compiled
    # Sides lo:hi (of 0, 1): side 0 writes the start of each row, side 1 the rest.
    for side in range(lo, hi):
        fill = starts[side].copy()
        for p in range(len(half)):
            if keep[p]:
                a = half[p, side]
                j[fill[a]] = half[p, 1 - side]
                fill[a] += 1


@runtime.jit_kernel
def _offsets_fill(lo, hi, indptr, j, pts, xt, r):  # pragma: no cover - compiled
    dim = pts.shape[1]
    for i in range(lo, hi):
        for e in range(indptr[i], indptr[i + 1]):
            b = j[e]
            r2 = 0.0
            for k in range(dim):
                dx = pts[b, k] - pts[i, k]
                xt[k, e] = dx
                r2 += dx * dx
            r[e] = np.sqrt(r2)


@runtime.jit_kernel
def _bandwidth(lo, hi, indptr, j):  # pragma: no cover - compiled
    top = 0
    for i in range(lo, hi):
        for e in range(indptr[i], indptr[i + 1]):
            top = max(top, abs(np.int64(j[e]) - i))
    return top
