"""The AMG filter, compiled: weak off-diagonals lumped into the diagonal
(:func:`anisph.system.solvers.filtered_matrix`)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from . import runtime


def filtered_csr(
    indptr: NDArray[np.integer],
    indices: NDArray[np.integer],
    data: NDArray[np.float64],
    theta: float,
) -> tuple[NDArray[np.int64], NDArray[np.integer], NDArray[np.float64]]:
    """CSR arrays of A less its off-diagonals |a_IJ| < theta max_(K != I) |a_IK|, lumped into the
    diagonal.

    Rows keep their order of entries; a row without a stored diagonal gets one at its end when it
    has weak entries to lump; entries that are exactly zero are not stored (the result of
    :func:`anisph.system.solvers.filtered_matrix`'s numpy path).
    """
    n = len(indptr) - 1
    counts = np.empty(n, dtype=np.int64)
    lumped = np.zeros(n)
    has_diag = np.zeros(n, dtype=np.bool_)
    runtime.in_threads(
        _filter_count, n, indptr, indices, data, float(theta), counts, lumped, has_diag
    )
    out_indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=out_indptr[1:])
    out_indices = np.empty(out_indptr[-1], dtype=indices.dtype)
    out_data = np.empty(out_indptr[-1])
    runtime.in_threads(
        _filter_fill,
        n,
        indptr,
        indices,
        data,
        float(theta),
        lumped,
        has_diag,
        out_indptr,
        out_indices,
        out_data,
    )
    return out_indptr, out_indices, out_data


@runtime.jit_kernel
def _filter_count(
    lo, hi, indptr, indices, data, theta, counts, lumped, has_diag
):  # pragma: no cover - compiled
    for i in range(lo, hi):
        cut = _row_threshold(indptr, indices, data, i, theta)
        for q in range(indptr[i], indptr[i + 1]):
            if indices[q] == i:
                has_diag[i] = True
            elif 0.0 < abs(data[q]) < cut:
                lumped[i] += data[q]
        cnt = 0
        for q in range(indptr[i], indptr[i + 1]):
            if _kept(indices[q], data[q], i, cut, lumped[i]):
                cnt += 1
        counts[i] = cnt + (1 if lumped[i] != 0.0 and not has_diag[i] else 0)


@runtime.jit_kernel
def _filter_fill(
    lo, hi, indptr, indices, data, theta, lumped, has_diag, out_indptr, out_indices, out_data
):  # pragma: no cover - compiled
    for i in range(lo, hi):
        cut = _row_threshold(indptr, indices, data, i, theta)
        e = out_indptr[i]
        for q in range(indptr[i], indptr[i + 1]):
            if _kept(indices[q], data[q], i, cut, lumped[i]):
                out_indices[e] = indices[q]
                out_data[e] = data[q] + lumped[i] if indices[q] == i else data[q]
                e += 1
        if e < out_indptr[i + 1]:
            out_indices[e] = i
            out_data[e] = lumped[i]


@runtime.jit_helper
def _row_threshold(indptr, indices, data, i, theta):  # pragma: no cover - compiled
    top = 0.0
    for q in range(indptr[i], indptr[i + 1]):
        if indices[q] != i and abs(data[q]) > top:
            top = abs(data[q])
    return theta * top


@runtime.jit_helper
def _kept(col, value, i, cut, lumped):  # pragma: no cover - compiled
    # Entries that end up exactly zero are not stored (as scipy's sum in the numpy path).
    if col == i:
        return value + lumped != 0.0
    return not (abs(value) < cut) and value != 0.0
