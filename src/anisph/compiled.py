"""Optional compiled (numba) kernels of the hot paths; the numpy/scipy path is the reference.

numba is an optional dependency (``pip install "anisph[fast]"``). When it is importable, and the
environment variable ``ANISPH_NUMBA`` is not ``0``, five steps run here: the symmetrisation of the
tree's pair list (:mod:`anisph.neighbours`), gradient-shaped matrices straight from the pair list
(G and the flux operator, :meth:`anisph.sph.Geometry.gradient_shaped`), the least-squares gradient
weights, the two-step product D blockdiag(T) G of Lukyanov-Vuik without laying out G, D or H, and
the AMG filter (:func:`anisph.solvers.filtered_matrix`); otherwise the numpy/scipy code next to
each caller runs. Both give the same pairs and the same matrices to
rounding (tests/test_compiled.py). Each kernel is written once for every dimension, parallel
over particles where rows are independent. They compile on first use (about 5 s for all) and are
cached on disk (``cache=True``: next to this file, or under ``NUMBA_CACHE_DIR``).

The operators' time on these shared 2-core machines is mostly memory: a fresh page costs ~3 ns
per byte on first touch, so the kernels exist as much to avoid pair- and matrix-sized
temporaries as for their arithmetic.
"""

from __future__ import annotations

import contextlib
import os

import numpy as np
from numpy.typing import NDArray

try:
    import numba
except ImportError:  # the numpy path needs no compiler
    numba = None

try:
    from threadpoolctl import threadpool_limits
except ImportError:  # installed with numba by the "fast" extra; without it only speed differs
    threadpool_limits = None

ENV = "ANISPH_NUMBA"
"""Set to 0 to use the numpy/scipy path even where numba is installed."""

CHUNKS_PER_THREAD = 8
"""Row chunks per thread of the parallel loops (load balance; each chunk owns an N-sized workspace)."""


def enabled() -> bool:
    """Whether the compiled kernels are used: numba importable and ``ANISPH_NUMBA`` not ``0``."""
    return numba is not None and os.environ.get(ENV, "1") != "0"


def exclusive_threads() -> contextlib.AbstractContextManager:
    """Context in which BLAS runs on one thread, so that the parallel kernels have the cores to themselves.

    OpenBLAS threads keep spinning for a while after each call (GMRES's dot products): interleaved
    with the matrix-free products they took a core from them (1e5 seed system, 15 GMRES
    iterations: 1.7 s instead of 1.0 s; 1e6: 16.1 s instead of 14.5 s). Uses threadpoolctl,
    installed with numba by the "fast" extra; a no-op without it.
    """
    if threadpool_limits is None:
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def _chunks(n: int) -> NDArray[np.int64]:
    count = max(1, min(n, CHUNKS_PER_THREAD * numba.get_num_threads()))
    return np.linspace(0, n, count + 1).astype(np.int64)


def two_step_product(
    indptr: NDArray[np.int64],
    j: NDArray[np.integer],
    weights: NDArray[np.float64],
    tensors: NDArray[np.float64],
    s_pairs: NDArray[np.float64],
) -> tuple[NDArray[np.int64], NDArray[np.integer], NDArray[np.float64]]:
    """CSR arrays of S + D blockdiag(T) G on the pair list, (N, N).

    (G p)_I = sum_J w_IJ (p_J - p_I) and (D q)_I = sum_K w_IK . (q_K - q_I) with the (P, d) pair
    weights ``weights``; T is ``tensors`` (N, d, d), or (1, d, d) for a constant tensor;
    (S p)_I = sum_J s_IJ (p_J - p_I) with ``s_pairs`` (P,). The pairs are grouped by row
    (``indptr``, columns ``j``); the diagonals -sum_J are implicit, so neither G, D nor H is laid
    out. Gustavson's row-by-row product with a position map per chunk of rows, in parallel;
    entry (I, J) sums (T_K^T w_IK) . w_KJ over K, with T_K^T w_IK formed once per (I, K). Column
    indices of a row come in accumulation order (not sorted), as scipy's own product leaves them.
    """
    n = len(indptr) - 1
    w_diag = -_row_sums(indptr, weights)
    s_diag = -_row_sums(indptr, s_pairs[:, None])[:, 0]
    bounds = _chunks(n)
    counts = _two_step_counts(indptr, j, bounds, n)
    out_indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=out_indptr[1:])
    out_indices = np.empty(out_indptr[-1], dtype=j.dtype)
    out_data = np.empty(out_indptr[-1])
    t = np.ascontiguousarray(tensors, dtype=np.float64)
    _two_step_fill(indptr, j, weights, w_diag, t, s_pairs, s_diag, bounds, out_indptr, out_indices, out_data)
    return out_indptr, out_indices, out_data


def least_squares_normal(
    indptr: NDArray[np.int64], x: NDArray[np.float64], h: float, omega: NDArray[np.float64]
) -> NDArray[np.float64]:
    """A_I = sum_J omega_IJ phi_IJ phi_IJ^T, phi = (s, s_a s_b for a <= b), s = x_IJ / h, (N, k, k); x is (P, d), k = d (d + 3) / 2."""
    d = x.shape[1]
    return _normal(indptr, x, float(h), omega, d * (d + 3) // 2)


def least_squares_weights(
    indptr: NDArray[np.int64], x: NDArray[np.float64], h: float, scale: NDArray[np.float64], inverse: NDArray[np.float64]
) -> NDArray[np.float64]:
    """w_IJa = scale_IJ sum_m (A_I^{-1})_am phi_IJm, (P, d), for the inverses A_I^{-1} (N, k, k)."""
    return _weights(indptr, x, float(h), scale, np.ascontiguousarray(inverse))


def symmetric_pairs(
    half: NDArray[np.integer], points: NDArray[np.float64], radius: float, index_dtype: type
) -> tuple[NDArray[np.integer], NDArray[np.integer], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """Both orientations of the unordered pairs ``half`` with r < radius, grouped by row.

    Returns ``(i, j, indptr, xt, r)`` with xt = (r_J - r_I) as (d, P); within a row, the pairs
    with I first in ``half`` come first, in their order, then those with I second (the order of
    the numpy path).
    """
    pts = np.ascontiguousarray(points)
    n = len(pts)
    keep, first = _pair_counts(half, pts, float(radius), n)
    counts = first[0] + first[1]
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=indptr[1:])
    npairs = int(indptr[-1])
    j = np.empty(npairs, dtype=index_dtype)
    xt = np.empty((pts.shape[1], npairs))
    r = np.empty(npairs)
    # Side 0 (I first in the pair) fills the start of each row, side 1 the rest: two threads.
    starts = np.stack([indptr[:-1], indptr[:-1] + first[0]])
    _pair_fill(half, keep, pts, starts, j, xt, r)
    i = np.repeat(np.arange(n, dtype=index_dtype), counts)
    return i, j, indptr, xt, r


def gradient_csr(
    indptr: NDArray[np.int64], j: NDArray[np.integer], weights: NDArray[np.float64], tensors: NDArray[np.float64]
) -> tuple[NDArray[np.int64], NDArray[np.integer], NDArray[np.float64]]:
    """CSR arrays of (G p)_(I d + a) = sum_J (T_I w_IJ)_a (p_J - p_I), (N d, N), straight from the pair list.

    ``tensors`` T is (N, d, d), or (1, d, d) for one constant tensor (the identity: G itself).
    Row I d + a holds the pairs of I in their order, then the diagonal: the layout of
    :func:`anisph.assembly.gradient_difference_matrix`.
    """
    n, d = len(indptr) - 1, weights.shape[1]
    counts = np.diff(indptr) + 1
    out_indptr = np.zeros(n * d + 1, dtype=np.int64)
    np.cumsum(np.repeat(counts, d), out=out_indptr[1:])
    wide = max(int(out_indptr[-1]), n) >= np.iinfo(np.int32).max
    out_indices = np.empty(out_indptr[-1], dtype=np.int64 if wide else np.int32)
    out_data = np.empty(out_indptr[-1])
    _gradient_fill(indptr, j, weights, np.ascontiguousarray(tensors, dtype=np.float64), out_indices, out_data)
    return out_indptr, out_indices, out_data


def filtered_csr(
    indptr: NDArray[np.integer], indices: NDArray[np.integer], data: NDArray[np.float64], theta: float
) -> tuple[NDArray[np.int64], NDArray[np.integer], NDArray[np.float64]]:
    """CSR arrays of A less its off-diagonals |a_IJ| < theta max_(K != I) |a_IK|, lumped into the diagonal.

    Rows keep their order of entries; a row without a stored diagonal gets one at its end when it
    has weak entries to lump; entries that are exactly zero are not stored (the result of
    :func:`anisph.solvers.filtered_matrix`'s numpy path).
    """
    n = len(indptr) - 1
    counts = np.empty(n, dtype=np.int64)
    lumped = np.zeros(n)
    has_diag = np.zeros(n, dtype=np.bool_)
    _filter_count(indptr, indices, data, float(theta), counts, lumped, has_diag)
    out_indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=out_indptr[1:])
    out_indices = np.empty(out_indptr[-1], dtype=indices.dtype)
    out_data = np.empty(out_indptr[-1])
    _filter_fill(indptr, indices, data, float(theta), lumped, has_diag, out_indptr, out_indices, out_data)
    return out_indptr, out_indices, out_data


def two_step_apply(
    indptr: NDArray[np.int64],
    j: NDArray[np.integer],
    weights: NDArray[np.float64],
    tensors: NDArray[np.float64],
    s_pairs: NDArray[np.float64],
    p: NDArray[np.float64],
) -> NDArray[np.float64]:
    """(S + D blockdiag(T) G) p on the pair list, (N,): two passes, no matrix.

    g_I = sum_J w_IJ (p_J - p_I), q_I = T_I g_I, then y_I = sum_K w_IK . (q_K - q_I) +
    sum_J s_IJ (p_J - p_I); the arguments are those of :func:`two_step_product` (``s_pairs``
    may be empty for S = 0).
    """
    x = np.ascontiguousarray(p, dtype=np.float64)
    t = np.ascontiguousarray(tensors, dtype=np.float64)
    q = _tensor_gradient(indptr, j, weights, t, x)
    return _divergence_plus(indptr, j, weights, q, s_pairs, x)


def tensor_gradient(
    indptr: NDArray[np.int64], j: NDArray[np.integer], weights: NDArray[np.float64], tensors: NDArray[np.float64], p: NDArray[np.float64]
) -> NDArray[np.float64]:
    """T_I sum_J w_IJ (p_J - p_I), (N, d), for tensors (N, d, d) or (1, d, d): the gradient (T = I) or the flux (T = -M) of p."""
    return _tensor_gradient(indptr, j, weights, np.ascontiguousarray(tensors, dtype=np.float64), np.ascontiguousarray(p, dtype=np.float64))


def two_step_compact(
    indptr: NDArray[np.int64],
    j: NDArray[np.integer],
    weights: NDArray[np.float64],
    tensors: NDArray[np.float64],
    s_pairs: NDArray[np.float64],
) -> tuple[NDArray[np.int64], NDArray[np.integer], NDArray[np.float64]]:
    """CSR arrays of S + D blockdiag(T) G restricted to the pair pattern, the rest of each row lumped into its diagonal.

    Row I holds the columns of its pairs in their order, then I (the layout of
    :class:`anisph.assembly.StencilPattern`); entries of the product outside the pattern (the
    neighbours of neighbours, 2h < r < 4h) are added to the diagonal, so row sums are those of the
    full product. Same arithmetic as :func:`two_step_product`, but only P + N entries are stored.
    """
    n = len(indptr) - 1
    w_diag = -_row_sums(indptr, weights)
    s_diag = -_row_sums(indptr, s_pairs[:, None])[:, 0] if len(s_pairs) else np.zeros(n)
    out_indptr = indptr + np.arange(n + 1, dtype=np.int64)
    out_indices = np.empty(out_indptr[-1], dtype=j.dtype)
    out_data = np.empty(out_indptr[-1])
    t = np.ascontiguousarray(tensors, dtype=np.float64)
    _compact_fill(indptr, j, weights, w_diag, t, s_pairs, s_diag, _chunks(n), out_indptr, out_indices, out_data)
    return out_indptr, out_indices, out_data


if numba is not None:
    _jit = numba.njit(parallel=True, cache=True, nogil=True)

    @numba.njit(cache=True, nogil=True)
    def _pair_counts(half, pts, radius, n):  # pragma: no cover - compiled
        keep = np.empty(len(half), dtype=np.bool_)
        counts = np.zeros((2, n), dtype=np.int64)
        dim = pts.shape[1]
        for p in range(len(half)):
            a = half[p, 0]
            b = half[p, 1]
            r2 = 0.0
            for k in range(dim):
                dx = pts[b, k] - pts[a, k]
                r2 += dx * dx
            # query_pairs keeps r <= radius; the kernels need the strict r < 2h.
            keep[p] = np.sqrt(r2) < radius
            if keep[p]:
                counts[0, a] += 1
                counts[1, b] += 1
        return keep, counts

    @_jit
    def _pair_fill(half, keep, pts, starts, j, xt, r):  # pragma: no cover - compiled
        dim = pts.shape[1]
        for side in numba.prange(2):
            fill = starts[side].copy()
            for p in range(len(half)):
                if not keep[p]:
                    continue
                a = half[p, side]
                b = half[p, 1 - side]
                e = fill[a]
                fill[a] += 1
                j[e] = b
                r2 = 0.0
                for k in range(dim):
                    dx = pts[b, k] - pts[a, k]
                    xt[k, e] = dx
                    r2 += dx * dx
                r[e] = np.sqrt(r2)

    @_jit
    def _gradient_fill(indptr, j, w, t, out_indices, out_data):  # pragma: no cover - compiled
        n = len(indptr) - 1
        d = w.shape[1]
        constant = t.shape[0] == 1
        for i in numba.prange(n):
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

    @numba.njit(cache=True, inline="always")
    def _row_threshold(indptr, indices, data, i, theta):  # pragma: no cover - compiled
        top = 0.0
        for q in range(indptr[i], indptr[i + 1]):
            if indices[q] != i and abs(data[q]) > top:
                top = abs(data[q])
        return theta * top

    @_jit
    def _filter_count(indptr, indices, data, theta, counts, lumped, has_diag):  # pragma: no cover - compiled
        for i in numba.prange(len(indptr) - 1):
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

    @_jit
    def _filter_fill(indptr, indices, data, theta, lumped, has_diag, out_indptr, out_indices, out_data):  # pragma: no cover - compiled
        for i in numba.prange(len(indptr) - 1):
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

    @numba.njit(cache=True, inline="always")
    def _kept(col, value, i, cut, lumped):  # pragma: no cover - compiled
        # Entries that end up exactly zero are not stored (as scipy's sum in the numpy path).
        if col == i:
            return value + lumped != 0.0
        return not (abs(value) < cut) and value != 0.0

    @_jit
    def _row_sums(indptr, values):  # pragma: no cover - compiled
        n = len(indptr) - 1
        out = np.zeros((n, values.shape[1]))
        for i in numba.prange(n):
            for p in range(indptr[i], indptr[i + 1]):
                for a in range(values.shape[1]):
                    out[i, a] += values[p, a]
        return out

    @_jit
    def _two_step_counts(indptr, j, bounds, n):  # pragma: no cover - compiled
        counts = np.zeros(n, dtype=np.int64)
        for c in numba.prange(len(bounds) - 1):
            mark = np.full(n, -1, dtype=np.int64)
            for i in range(bounds[c], bounds[c + 1]):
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
        return counts

    @_jit
    def _two_step_fill(indptr, j, w, w_diag, t, s_pairs, s_diag, bounds, out_indptr, out_indices, out_data):  # pragma: no cover - compiled
        n = len(indptr) - 1
        dim = w.shape[1]
        constant = t.shape[0] == 1
        for c in numba.prange(len(bounds) - 1):
            # pos[col]: where column col sits in the output; below the row's start = not in this row yet.
            pos = np.full(n, -1, dtype=np.int64)
            dv = np.empty(dim)
            u = np.empty(dim)
            for i in range(bounds[c], bounds[c + 1]):
                start = out_indptr[i]
                end = start
                for q in range(indptr[i], indptr[i + 1] + 1):
                    if q < indptr[i + 1]:
                        k = j[q]
                        for a in range(dim):
                            dv[a] = w[q, a]
                    else:
                        k = i
                        for a in range(dim):
                            dv[a] = w_diag[i, a]
                    tk = 0 if constant else k
                    for b in range(dim):
                        acc = 0.0
                        for a in range(dim):
                            acc += dv[a] * t[tk, a, b]
                        u[b] = acc
                    for r in range(indptr[k], indptr[k + 1] + 1):
                        if r < indptr[k + 1]:
                            col = j[r]
                            v = _dot(u, w, r, dim)
                        else:
                            col = k
                            v = _dot(u, w_diag, k, dim)
                        p = pos[col]
                        if p < start:
                            pos[col] = end
                            out_indices[end] = col
                            out_data[end] = v
                            end += 1
                        else:
                            out_data[p] += v
                # Every column of S (the pairs of I and I) is a column of D H: its row holds K = I.
                for q in range(indptr[i], indptr[i + 1]):
                    out_data[pos[j[q]]] += s_pairs[q]
                out_data[pos[i]] += s_diag[i]


    @_jit
    def _tensor_gradient(indptr, j, w, t, p):  # pragma: no cover - compiled
        n = len(indptr) - 1
        dim = w.shape[1]
        constant = t.shape[0] == 1
        out = np.empty((n, dim))
        for i in numba.prange(n):
            g = np.zeros(dim)
            pi = p[i]
            for q in range(indptr[i], indptr[i + 1]):
                dp = p[j[q]] - pi
                for a in range(dim):
                    g[a] += w[q, a] * dp
            ti = 0 if constant else np.int64(i)
            for a in range(dim):
                acc = 0.0
                for b in range(dim):
                    acc += t[ti, a, b] * g[b]
                out[i, a] = acc
        return out

    @_jit
    def _divergence_plus(indptr, j, w, v, s_pairs, p):  # pragma: no cover - compiled
        n = len(indptr) - 1
        dim = w.shape[1]
        with_s = len(s_pairs) > 0
        out = np.empty(n)
        for i in numba.prange(n):
            acc = 0.0
            pi = p[i]
            for q in range(indptr[i], indptr[i + 1]):
                k = j[q]
                for a in range(dim):
                    acc += w[q, a] * (v[k, a] - v[i, a])
                if with_s:
                    acc += s_pairs[q] * (p[k] - pi)
            out[i] = acc
        return out

    @_jit
    def _compact_fill(indptr, j, w, w_diag, t, s_pairs, s_diag, bounds, out_indptr, out_indices, out_data):  # pragma: no cover - compiled
        n = len(indptr) - 1
        dim = w.shape[1]
        constant = t.shape[0] == 1
        with_s = len(s_pairs) > 0
        for c in numba.prange(len(bounds) - 1):
            # pos[col]: the entry of column col in the current row; below the row's start = outside its pattern.
            pos = np.full(n, -1, dtype=np.int64)
            dv = np.empty(dim)
            u = np.empty(dim)
            for i in range(bounds[c], bounds[c + 1]):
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
                lumped = 0.0
                for q in range(indptr[i], indptr[i + 1] + 1):
                    if q < indptr[i + 1]:
                        k = j[q]
                        for a in range(dim):
                            dv[a] = w[q, a]
                    else:
                        k = i
                        for a in range(dim):
                            dv[a] = w_diag[i, a]
                    tk = 0 if constant else k
                    for b in range(dim):
                        acc = 0.0
                        for a in range(dim):
                            acc += dv[a] * t[tk, a, b]
                        u[b] = acc
                    for r in range(indptr[k], indptr[k + 1] + 1):
                        if r < indptr[k + 1]:
                            col = j[r]
                            v = _dot(u, w, r, dim)
                        else:
                            col = k
                            v = _dot(u, w_diag, k, dim)
                        e = pos[col]
                        if e >= start:
                            out_data[e] += v
                        else:
                            lumped += v
                out_data[diag] += lumped

    @numba.njit(cache=True, inline="always")
    def _dot(v, b, r, dim):  # pragma: no cover - compiled
        if dim == 2:
            return v[0] * b[r, 0] + v[1] * b[r, 1]
        if dim == 3:
            return v[0] * b[r, 0] + v[1] * b[r, 1] + v[2] * b[r, 2]
        return v[0] * b[r, 0]

    @_jit
    def _normal(indptr, x, h, omega, k):  # pragma: no cover - compiled
        n = len(indptr) - 1
        dim = x.shape[1]
        out = np.zeros((n, k, k))
        for i in numba.prange(n):
            phi = np.empty(k)
            for p in range(indptr[i], indptr[i + 1]):
                _monomials(x, p, h, phi, dim)
                w = omega[p]
                for m in range(k):
                    wm = w * phi[m]
                    for q in range(m, k):
                        out[i, m, q] += wm * phi[q]
            for m in range(k):
                for q in range(m):
                    out[i, m, q] = out[i, q, m]
        return out

    @_jit
    def _weights(indptr, x, h, scale, inverse):  # pragma: no cover - compiled
        n = len(indptr) - 1
        dim = x.shape[1]
        k = inverse.shape[1]
        out = np.empty((len(x), dim))
        for i in numba.prange(n):
            phi = np.empty(k)
            for p in range(indptr[i], indptr[i + 1]):
                _monomials(x, p, h, phi, dim)
                for a in range(dim):
                    v = 0.0
                    for m in range(k):
                        v += inverse[i, a, m] * phi[m]
                    out[p, a] = scale[p] * v
        return out

    @numba.njit(cache=True, inline="always")
    def _monomials(x, p, h, phi, dim):  # pragma: no cover - compiled
        for a in range(dim):
            phi[a] = x[p, a] / h
        m = dim
        for a in range(dim):
            for b in range(a, dim):
                phi[m] = phi[a] * phi[b]
                m += 1
