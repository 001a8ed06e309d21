"""Least-squares polynomial fits of any degree on the kernel's pairs, compiled: each particle's
normal matrix formed, inverted and dropped in one pass (:mod:`anisph.core.fits` states the fit and
holds the numpy reference)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from . import runtime
from .geometry import FusedPairs
from .inverses import _certified_inverse
from .shapes import _offset, _pair_length, _shape


def operator_weights(
    fused: FusedPairs,
    exponents: NDArray[np.int64],
    sizes: NDArray[np.int64],
    certify: float,
    tensors: NDArray[np.float64],
    varying: bool,
    gradient: bool,
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """The pair weights of M_I : grad grad p + (div M)_I . grad p from the fit, its level and
    ratio per particle and the gradient weights ((0, d) unless ``gradient``), as
    :func:`anisph.core.fits.operator_weights` states them."""
    expo = np.ascontiguousarray(exponents, dtype=np.int64)
    m, d = expo.shape
    # Each monomial is its parent (one degree lower) times one coordinate: one product apiece.
    parent = np.full(m, -1, dtype=np.int64)
    axis = np.empty(m, dtype=np.int64)
    index = {tuple(row): q for q, row in enumerate(expo.tolist())}
    for q, row in enumerate(expo.tolist()):
        a = max(c for c in range(d) if row[c] > 0)
        axis[q] = a
        lower = list(row)
        lower[a] -= 1
        if sum(lower):
            parent[q] = index[tuple(lower)]
    # A_I[p, q] is the moment of s^(alpha_p + alpha_q): a pair adds to the distinct sums only (44
    # instead of 105 entries at degree 4 in 2D, 164 instead of 595 in 3D), each the product of
    # one representative (p, q).
    flat = (expo[:, None, :] + expo[None, :, :]).reshape(-1, d)
    _, first, table = np.unique(flat, axis=0, return_index=True, return_inverse=True)
    counts = np.diff(fused.indptr)
    out = np.empty(len(fused.j))
    grad = np.zeros((len(fused.j) if gradient else 0, d))
    level = np.empty(fused.n, dtype=np.int64)
    ratio = np.empty(fused.n)
    runtime.in_threads(
        _operator_weights,
        fused.n,
        *fused.arguments(),
        parent,
        axis,
        np.ascontiguousarray(first // m, dtype=np.int64),
        np.ascontiguousarray(first % m, dtype=np.int64),
        np.ascontiguousarray(table.reshape(m, m), dtype=np.int64),
        np.ascontiguousarray(sizes, dtype=np.int64),
        int(counts.max()) if len(counts) else 0,
        float(certify),
        np.ascontiguousarray(tensors, dtype=np.float64),
        bool(varying),
        out,
        grad,
        level,
        ratio,
    )
    return out, level, ratio, grad


@runtime.jit_kernel
def _operator_weights(
    lo,
    hi,
    indptr,
    j,
    pts,
    vol,
    h,
    code,
    sw,
    sf,
    lengths,
    parent,
    axis,
    left,
    right,
    table,
    sizes,
    widest,
    certify,
    tensors,
    varying,
    out,
    grad,
    level,
    ratio,
):  # pragma: no cover - compiled
    dim = pts.shape[1]
    m = parent.shape[0]
    n_sums = left.shape[0]
    k = dim + dim * (dim + 1) // 2
    x = np.empty(dim)
    s = np.empty(dim)
    # The row's pairs: omega_IJ = V_J W_IJ and the monomials phi_IJ of s = x_IJ / h_I.
    omega = np.empty(widest)
    phi = np.empty((widest, m))
    moments = np.empty(n_sums)
    g = np.empty((m, m))
    a_ = np.empty((m, m))
    c_ = np.empty((m, m))
    v_ = np.empty((m, m))
    rows = np.zeros((k, m))
    ell = np.empty(k)
    z = np.empty(m)
    div = np.empty(dim)
    for i in range(lo, hi):
        hr = h if lengths.shape[0] == 0 else lengths[i]
        start = indptr[i]
        count = indptr[i + 1] - start
        for q in range(n_sums):
            moments[q] = 0.0
        for t in range(count):
            b = j[start + t]
            r = _offset(pts, i, b, x)
            hp, swp, _ = _pair_length(lengths, i, b, h, sw, 0.0, dim)
            w = vol[b] * (swp * _shape(r / hp, code, dim)[0])
            omega[t] = w
            for a in range(dim):
                s[a] = x[a] / hr
            for q in range(m):
                up = parent[q]
                phi[t, q] = s[axis[q]] * (1.0 if up < 0 else phi[t, up])
            for q in range(n_sums):
                moments[q] += w * phi[t, left[q]] * phi[t, right[q]]
        for p in range(m):
            for q in range(m):
                g[p, q] = moments[table[p, q]]
        # The degrees in turn, highest first: a lower degree's normal matrix is a leading block.
        first = 0.0
        got = 0.0
        chosen = -1
        for lv in range(sizes.shape[0]):
            mq = sizes[lv]
            for p in range(mq):
                for q in range(mq):
                    a_[p, q] = g[p, q]
            for p in range(k):
                for q in range(m):
                    rows[p, q] = 0.0
            got = _certified_inverse(
                a_[:mq, :mq], c_[:mq, :mq], v_[:mq, :mq], rows[:, :mq], certify
            )
            if lv == 0:
                first = got
            if got >= certify:
                chosen = lv
                break
        level[i] = chosen
        ratio[i] = got if chosen >= 0 else first
        if chosen < 0:
            for t in range(count):
                out[start + t] = 0.0
            continue
        mq = sizes[chosen]
        tt = i if varying else 0
        for a in range(dim):
            div[a] = 0.0
        if varying:
            # (div M)_c = sum_a d_a M_ac with the fit's own gradient rows.
            for t in range(count):
                b = j[start + t]
                for a in range(dim):
                    ga = 0.0
                    for q in range(mq):
                        ga += rows[a, q] * phi[t, q]
                    ga *= omega[t] / hr
                    for c in range(dim):
                        div[c] += ga * (tensors[b, a, c] - tensors[i, a, c])
        for a in range(dim):
            ell[a] = div[a] / hr
        p = dim
        for a in range(dim):
            for c in range(a, dim):
                ell[p] = 2.0 * tensors[tt, a, c] / (hr * hr)
                p += 1
        for q in range(mq):
            acc = 0.0
            for p in range(k):
                acc += ell[p] * rows[p, q]
            z[q] = acc
        for t in range(count):
            acc = 0.0
            for q in range(mq):
                acc += z[q] * phi[t, q]
            out[start + t] = omega[t] * acc
            if grad.shape[0] > 0:
                for a in range(dim):
                    ga = 0.0
                    for q in range(mq):
                        ga += rows[a, q] * phi[t, q]
                    grad[start + t, a] = ga * omega[t] / hr
