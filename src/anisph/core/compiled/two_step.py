"""The two-step part S + D blockdiag(T) G of Lukyanov-Vuik, compiled, without laying out G, D or H:
applied (:class:`anisph.operators.two_step.TwoStepOperator`), restricted to the pair pattern (its
2h part) and assembled."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import runtime
from .gradients import _row_tensor_gradient, _tensor_gradient
from .pairs import bandwidth


def two_step_product(
    indptr: NDArray[np.int64],
    j: NDArray[np.integer],
    weights: NDArray[np.float64],
    tensors: NDArray[np.float64],
    s_pairs: NDArray[np.float64],
) -> tuple[NDArray[np.int64], NDArray[np.integer], NDArray[np.float64]]:
    """CSR arrays of S + D blockdiag(T) G on the pair list, (N, N).

    (G p)_I = sum_J w_IJ (p_J - p_I) and (D q)_I = sum_K w_IK . (q_K - q_I) with the (P, d) pair
    weights ``weights``; T is ``tensors`` (N, d, d), or (1, d, d) for a constant tensor; (S p)_I =
    sum_J s_IJ (p_J - p_I) with ``s_pairs`` (P,), or empty for S = 0. The pairs are grouped by row
    (``indptr``, columns ``j``); the diagonals -sum_J are implicit, so neither G, D nor H is laid
    out. Gustavson's row-by-row product with a position map per chunk of rows, in parallel; entry
    (I, J) sums (T_K^T w_IK) . w_KJ over K, with T_K^T w_IK formed once per (I, K). Column indices
    of a row come in accumulation order (not sorted), as scipy's own product leaves them.
    """
    n = len(indptr) - 1
    counts = np.empty(n, dtype=np.int64)
    runtime.in_threads(_two_step_counts, n, indptr, j, counts)
    out_indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=out_indptr[1:])
    return _two_step_rows(_two_step_fill, indptr, j, weights, tensors, s_pairs, out_indptr)


def two_step_apply(
    indptr: NDArray[np.int64],
    j: NDArray[np.integer],
    weights: NDArray[np.float64],
    tensors: NDArray[np.float64],
    s_pairs: NDArray[np.float64],
    p: NDArray[np.float64],
    work: NDArray[np.float64] | None = None,
    reach: int | None = None,
) -> NDArray[np.float64]:
    """(S + D blockdiag(T) G) p on the pair list, (N,), no matrix.

    g_I = sum_J w_IJ (p_J - p_I), q_I = T_I g_I, then y_I = sum_K w_IK . (q_K - q_I) +
    sum_J s_IJ (p_J - p_I); the arguments are those of :func:`two_step_product` (``s_pairs``
    may be empty for S = 0). Where neighbours are close in index (``reach``, the
    :func:`~anisph.core.compiled.pairs.bandwidth`, small against N: clouds in lattice or
    space-filling order) one sweep per thread computes q a ``reach`` of rows ahead of the
    divergence, so the pairs stream from memory once (benchmarks/README.md, "Matrix-free
    product"); otherwise two passes, with q in ``work`` (N, d) if given.
    """
    x = np.ascontiguousarray(p, dtype=np.float64)
    t = np.ascontiguousarray(tensors, dtype=np.float64)
    out = np.empty(len(x))
    n = len(x)
    reach = bandwidth(indptr, j) if reach is None else reach
    count = runtime.threads()
    if n >= 4 * count * reach:
        # One chunk per thread: each recomputes q on a band of `reach` rows on either side.
        runtime.in_threads(
            _two_step_lagged,
            n,
            indptr,
            j,
            weights,
            t,
            s_pairs,
            x,
            reach,
            out,
            bounds=runtime.chunks(n, per_thread=1),
        )
        return out
    q = np.empty((n, weights.shape[1])) if work is None else work
    runtime.in_threads(_tensor_gradient, n, indptr, j, weights, t, x, q)
    runtime.in_threads(_divergence_plus, n, indptr, j, weights, q, s_pairs, x, out)
    return out


def two_step_compact(
    indptr: NDArray[np.int64],
    j: NDArray[np.integer],
    weights: NDArray[np.float64],
    tensors: NDArray[np.float64],
    s_pairs: NDArray[np.float64],
) -> tuple[NDArray[np.int64], NDArray[np.integer], NDArray[np.float64]]:
    """CSR arrays of S + D blockdiag(T) G restricted to the pair pattern, the rest of each row
    lumped into its diagonal.

    Row I holds the columns of its pairs in their order, then I (the layout of
    :class:`anisph.core.assembly.StencilPattern`); entries of the product outside the pattern (the
    neighbours of neighbours, 2h < r < 4h) are added to the diagonal, so row sums are those of the
    full product. Same arithmetic as :func:`two_step_product`, but only P + N entries are stored.
    """
    out_indptr = indptr + np.arange(len(indptr), dtype=np.int64)
    return _two_step_rows(_compact_fill, indptr, j, weights, tensors, s_pairs, out_indptr)


def _two_step_rows(
    fill: Callable[..., Any],
    indptr: NDArray[np.int64],
    j: NDArray[np.integer],
    weights: NDArray[np.float64],
    tensors: NDArray[np.float64],
    s_pairs: NDArray[np.float64],
    out_indptr: NDArray[np.int64],
) -> tuple[NDArray[np.int64], NDArray[np.integer], NDArray[np.float64]]:
    """CSR arrays of S + D blockdiag(T) G on the row pointers ``out_indptr``, filled by ``fill``."""
    w_diag = -_row_sums_of(indptr, weights)
    s_diag = _difference_diagonal(indptr, s_pairs)
    out_indices = np.empty(out_indptr[-1], dtype=j.dtype)
    out_data = np.empty(out_indptr[-1])
    t = np.ascontiguousarray(tensors, dtype=np.float64)
    rows = (indptr, j, weights, w_diag, t, s_pairs, s_diag, out_indptr, out_indices, out_data)
    runtime.in_threads(fill, len(indptr) - 1, *rows)
    return out_indptr, out_indices, out_data


def _difference_diagonal(
    indptr: NDArray[np.int64], s_pairs: NDArray[np.float64]
) -> NDArray[np.float64]:
    """-sum_J s_IJ per row, (N,); zeros for an empty ``s_pairs`` (S = 0)."""
    if len(s_pairs) == 0:
        return np.zeros(len(indptr) - 1)
    return -_row_sums_of(indptr, s_pairs[:, None])[:, 0]


def _row_sums_of(indptr: NDArray[np.int64], values: NDArray[np.float64]) -> NDArray[np.float64]:
    """sum over each row's pairs of ``values`` (P, k), (N, k)."""
    out = np.zeros((len(indptr) - 1, values.shape[1]))
    runtime.in_threads(_row_sums, len(indptr) - 1, indptr, values, out)
    return out


@runtime.jit_kernel
def _row_sums(lo, hi, indptr, values, out):  # pragma: no cover - compiled
    for i in range(lo, hi):
        for p in range(indptr[i], indptr[i + 1]):
            for a in range(values.shape[1]):
                out[i, a] += values[p, a]


@runtime.jit_kernel
def _two_step_counts(lo, hi, indptr, j, counts):  # pragma: no cover - compiled
    n = len(indptr) - 1
    mark = np.full(n, -1, dtype=np.int64)
    for i in range(lo, hi):
        cnt = 0
        # Entry q = indptr[i + 1] of a row stands for its diagonal.
        for q in range(indptr[i], indptr[i + 1] + 1):
            k = j[q] if q < indptr[i + 1] else i
            for r in range(indptr[k], indptr[k + 1] + 1):
                col = j[r] if r < indptr[k + 1] else k
                if mark[col] != i:
                    mark[col] = i
                    cnt += 1
        counts[i] = cnt


@runtime.jit_kernel
def _two_step_fill(
    lo, hi, indptr, j, w, w_diag, t, s_pairs, s_diag, out_indptr, out_indices, out_data
):  # pragma: no cover - compiled
    n = len(indptr) - 1
    dim = w.shape[1]
    # pos[col]: where column col sits in the output; below the row's start = not in this row yet.
    pos = np.full(n, -1, dtype=np.int64)
    u = np.empty(dim)
    for i in range(lo, hi):
        start = out_indptr[i]
        end = start
        for q in range(indptr[i], indptr[i + 1] + 1):
            k = _left_factor(q, i, indptr, j, w, w_diag, t, u)
            for r in range(indptr[k], indptr[k + 1] + 1):
                col, v = _right_entry(r, k, indptr, j, w, w_diag, u)
                p = pos[col]
                if p < start:
                    pos[col] = end
                    out_indices[end] = col
                    out_data[end] = v
                    end += 1
                else:
                    out_data[p] += v
        # Every column of S (the pairs of I and I) is a column of D H: its row holds K = I.
        if len(s_pairs) > 0:
            for q in range(indptr[i], indptr[i + 1]):
                out_data[pos[j[q]]] += s_pairs[q]
        out_data[pos[i]] += s_diag[i]


@runtime.jit_kernel
def _two_step_lagged(a, b, indptr, j, w, t, s_pairs, p, reach, out):  # pragma: no cover - compiled
    # One sweep per chunk: q = T G p for row r, then the divergence for row r - reach, whose
    # neighbours' q are all known by then; its pairs were read `reach` rows earlier and are
    # still in cache, so the pair weights stream from memory once per product, not twice.
    n = len(indptr) - 1
    lo = max(a - reach, 0)
    hi = min(b + reach, n)
    q = np.empty((hi - lo, w.shape[1]))
    g = np.empty(w.shape[1])
    for r in range(lo, hi + reach):
        if r < hi:
            _row_tensor_gradient(indptr, j, w, t, p, r, g, q, r - lo)
        i = r - reach
        if a <= i < b:
            out[i] = _row_divergence(indptr, j, w, q, lo, s_pairs, p, i)


@runtime.jit_kernel
def _divergence_plus(lo, hi, indptr, j, w, v, s_pairs, p, out):  # pragma: no cover - compiled
    for i in range(lo, hi):
        out[i] = _row_divergence(indptr, j, w, v, 0, s_pairs, p, i)


@runtime.jit_kernel
def _compact_fill(
    lo, hi, indptr, j, w, w_diag, t, s_pairs, s_diag, out_indptr, out_indices, out_data
):  # pragma: no cover - compiled
    n = len(indptr) - 1
    dim = w.shape[1]
    with_s = len(s_pairs) > 0
    # pos[col]: the entry of column col in the current row; below the row's start = outside its
    # pattern.
    pos = np.full(n, -1, dtype=np.int64)
    u = np.empty(dim)
    for i in range(lo, hi):
        start = out_indptr[i]
        diag = out_indptr[i + 1] - 1
        for q in range(indptr[i], indptr[i + 1]):
            e = start + q - indptr[i]
            pos[j[q]] = e
            out_indices[e] = j[q]
            out_data[e] = s_pairs[q] if with_s else 0.0
        pos[i] = diag
        out_indices[diag] = i
        out_data[diag] = s_diag[i]
        for q in range(indptr[i], indptr[i + 1] + 1):
            k = _left_factor(q, i, indptr, j, w, w_diag, t, u)
            for r in range(indptr[k], indptr[k + 1] + 1):
                col, v = _right_entry(r, k, indptr, j, w, w_diag, u)
                e = pos[col]
                # Outside the pattern (a position of an earlier row) means the diagonal:
                # a select, not a branch (about half of the entries fall outside).
                out_data[e if e >= start else diag] += v


@runtime.jit_helper
def _row_divergence(indptr, j, w, q, lo, s_pairs, p, i):  # pragma: no cover - compiled
    """sum_K w_iK . (q_K - q_i) + sum_J s_iJ (p_J - p_i), with q of particle K in row K - lo."""
    acc = 0.0
    pi = p[i]
    for e in range(indptr[i], indptr[i + 1]):
        kk = j[e]
        for k in range(w.shape[1]):
            acc += w[e, k] * (q[kk - lo, k] - q[i - lo, k])
        if len(s_pairs) > 0:
            acc += s_pairs[e] * (p[kk] - pi)
    return acc


@runtime.jit_helper
def _left_factor(q, i, indptr, j, w, w_diag, t, u):  # pragma: no cover - compiled
    """K of entry q of row i (its pairs, then q = indptr[i + 1] for K = i), and u = T_K^T w_iK."""
    dim = w.shape[1]
    k = j[q] if q < indptr[i + 1] else i
    tk = 0 if t.shape[0] == 1 else k
    for b in range(dim):
        acc = 0.0
        for a in range(dim):
            acc += (w[q, a] if q < indptr[i + 1] else w_diag[i, a]) * t[tk, a, b]
        u[b] = acc
    return k


@runtime.jit_helper
def _right_entry(r, k, indptr, j, w, w_diag, u):  # pragma: no cover - compiled
    """Column and value u . w_KJ of entry r of row K (r = indptr[K + 1]: the diagonal, J = K)."""
    if r < indptr[k + 1]:
        return j[r], _dot(u, w, r, w.shape[1])
    return k, _dot(u, w_diag, k, w.shape[1])


@runtime.jit_helper
def _dot(v, b, r, dim):  # pragma: no cover - compiled
    if dim == 2:
        return v[0] * b[r, 0] + v[1] * b[r, 1]
    if dim == 3:
        return v[0] * b[r, 0] + v[1] * b[r, 1] + v[2] * b[r, 2]
    return v[0] * b[r, 0]
