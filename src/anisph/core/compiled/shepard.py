"""Shepard sums, compiled: sum_(J != I) W_IJ from the tree's unordered pairs
(:func:`anisph.core.cloud.shepard_volumes`)."""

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
