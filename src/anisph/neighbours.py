"""Neighbour pairs: every ordered pair (I, J), I != J, with r_IJ < radius, in CSR order.

The list is the single source of geometry for every operator: ``i`` is sorted (rows of a CSR
matrix, with ``indptr``), ``x[p] = r_J - r_I`` and ``r[p] = |x[p]|`` for pair ``p = (i[p], j[p])``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

INDEX_DTYPE = np.int32
"""Pair indices are int32 (half the memory of int64); clouds beyond 2^31 - 1 particles use int64."""


@dataclass(frozen=True, eq=False)
class Pairs:
    """Ordered neighbour pairs sorted by ``i``.

    Attributes
    ----------
    i, j : (P,) int arrays
        Row and column particle of each pair; ``i`` is non-decreasing.
    indptr : (N + 1,) int64
        Pairs of particle I are ``indptr[I]:indptr[I + 1]``.
    x : (P, d) float64
        ``r_J - r_I``.
    r : (P,) float64
        ``|r_J - r_I| < radius``.
    radius : float
        Search radius (2h for the kernels of :mod:`anisph.kernels`).
    """

    i: NDArray[np.integer]
    j: NDArray[np.integer]
    indptr: NDArray[np.int64]
    x: NDArray[np.float64]
    r: NDArray[np.float64]
    radius: float

    @property
    def n_points(self) -> int:
        return len(self.indptr) - 1

    @property
    def counts(self) -> NDArray[np.int64]:
        """Number of neighbours of each particle (self excluded)."""
        return np.diff(self.indptr)

    def __len__(self) -> int:
        return len(self.i)


def neighbour_pairs(points: ArrayLike, radius: float) -> Pairs:
    """All ordered pairs (I, J), I != J, with |r_J - r_I| < radius, sorted by I.

    Built from one ``cKDTree.query_pairs`` call (unordered pairs I < J), symmetrised. Coinciding
    points (r_IJ = 0) are an input error.

    Parameters
    ----------
    points : (N, d) array
    radius : float
        Strict upper bound of the pair distance (2h for a kernel of smoothing length h).
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[0] == 0:
        raise ValueError(f"points must be a non-empty (N, d) array, got shape {pts.shape}")
    radius = float(radius)
    if not (radius > 0.0 and np.isfinite(radius)):
        raise ValueError(f"radius must be positive and finite, got {radius}")
    n, dim = pts.shape
    index_dtype = INDEX_DTYPE if n < np.iinfo(INDEX_DTYPE).max else np.int64

    half = cKDTree(pts).query_pairs(radius, output_type="ndarray")
    a = half[:, 0].astype(index_dtype)
    b = half[:, 1].astype(index_dtype)
    del half
    xh = pts[b] - pts[a]
    rh = np.sqrt(np.einsum("pk,pk->p", xh, xh))
    if rh.size and rh.min() == 0.0:
        k = int(np.argmin(rh))
        raise ValueError(
            f"points: particles {int(a[k])} and {int(b[k])} coincide at {pts[a[k]].tolist()}"
        )
    # query_pairs keeps r <= radius; the kernels need the strict r < 2h.
    keep = rh < radius
    if not keep.all():
        a, b, xh, rh = a[keep], b[keep], xh[keep], rh[keep]

    i = np.concatenate([a, b])
    order = np.argsort(i, kind="stable")
    i = i[order]
    j = np.concatenate([b, a])[order]
    x = np.concatenate([xh, -xh])[order]
    r = np.concatenate([rh, rh])[order]
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(i, minlength=n), out=indptr[1:])
    for arr in (i, j, indptr, x, r):
        arr.flags.writeable = False
    return Pairs(i=i, j=j, indptr=indptr, x=x, r=r, radius=radius)
