"""Gradient-shaped operators, compiled: T_I sum_J w_IJ (p_J - p_I) as CSR arrays (G, the flux
operator) and applied to p (the gradient, the flux)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from . import runtime


def gradient_csr(
    indptr: NDArray[np.int64],
    j: NDArray[np.integer],
    weights: NDArray[np.float64],
    tensors: NDArray[np.float64],
) -> tuple[NDArray[np.int64], NDArray[np.integer], NDArray[np.float64]]:
    """CSR arrays of (G p)_(I d + a) = sum_J (T_I w_IJ)_a (p_J - p_I), (N d, N), straight from the
    pair list.

    ``tensors`` T is (N, d, d), or (1, d, d) for one constant tensor (the identity: G itself).
    Row I d + a holds the pairs of I in their order, then the diagonal: the layout of
    :func:`anisph.core.assembly.gradient_difference_matrix`.
    """
    n, d = len(indptr) - 1, weights.shape[1]
    counts = np.diff(indptr) + 1
    out_indptr = np.zeros(n * d + 1, dtype=np.int64)
    np.cumsum(np.repeat(counts, d), out=out_indptr[1:])
    wide = max(int(out_indptr[-1]), n) >= np.iinfo(np.int32).max
    out_indices = np.empty(out_indptr[-1], dtype=np.int64 if wide else np.int32)
    out_data = np.empty(out_indptr[-1])
    runtime.in_threads(
        _gradient_fill,
        n,
        indptr,
        j,
        weights,
        np.ascontiguousarray(tensors, dtype=np.float64),
        out_indices,
        out_data,
    )
    return out_indptr, out_indices, out_data


def tensor_gradient(
    indptr: NDArray[np.int64],
    j: NDArray[np.integer],
    weights: NDArray[np.float64],
    tensors: NDArray[np.float64],
    p: NDArray[np.float64],
) -> NDArray[np.float64]:
    """T_I sum_J w_IJ (p_J - p_I), (N, d), for tensors (N, d, d) or (1, d, d): the gradient (T =
    I) or the flux (T = -M) of p."""
    out = np.empty((len(indptr) - 1, weights.shape[1]))
    runtime.in_threads(
        _tensor_gradient,
        len(indptr) - 1,
        indptr,
        j,
        weights,
        np.ascontiguousarray(tensors, dtype=np.float64),
        np.ascontiguousarray(p, dtype=np.float64),
        out,
    )
    return out


@runtime.jit_kernel
def _gradient_fill(lo, hi, indptr, j, w, t, out_indices, out_data):  # pragma: no cover - compiled
    d = w.shape[1]
    constant = t.shape[0] == 1
    for i in range(lo, hi):
        ti = 0 if constant else np.int64(i)
        cnt = indptr[i + 1] - indptr[i] + 1
        for a in range(d):
            off = d * (indptr[i] + i) + a * cnt
            total = 0.0
            for q in range(indptr[i], indptr[i + 1]):
                v = 0.0
                for b in range(d):
                    v += t[ti, a, b] * w[q, b]
                e = off + q - indptr[i]
                out_indices[e] = j[q]
                out_data[e] = v
                total += v
            out_indices[off + cnt - 1] = i
            out_data[off + cnt - 1] = -total


@runtime.jit_kernel
def _tensor_gradient(lo, hi, indptr, j, w, t, p, out):  # pragma: no cover - compiled
    g = np.empty(w.shape[1])
    for i in range(lo, hi):
        _row_tensor_gradient(indptr, j, w, t, p, i, g, out, i)


@runtime.jit_helper
def _row_tensor_gradient(indptr, j, w, t, p, r, g, out, row):  # pragma: no cover - compiled
    """out[row] = T_r sum_J w_rJ (p_J - p_r) for particle r; g (d,) is scratch."""
    dim = w.shape[1]
    for k in range(dim):
        g[k] = 0.0
    pr = p[r]
    for e in range(indptr[r], indptr[r + 1]):
        dp = p[j[e]] - pr
        for k in range(dim):
            g[k] += w[e, k] * dp
    tr = 0 if t.shape[0] == 1 else np.int64(r)
    for k in range(dim):
        acc = 0.0
        for m in range(dim):
            acc += t[tr, k, m] * g[m]
        out[row, k] = acc
