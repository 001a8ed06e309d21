"""Stacks of small matrix inverses, compiled: one matrix at a time, no stack-sized temporaries."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from . import runtime


def symmetric_inverse(
    matrices: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Inverses and lambda_min / lambda_max of a stack of symmetric (k, k) matrices, (N, k, k) and
    (N,).

    Cyclic Jacobi rotations to full accuracy, A^{-1} = V diag(1 / lambda) V^T; the ratio is 0 where
    lambda_max <= 0, and the inverse is then meaningless (the caller refuses such matrices, as it
    does on the numpy path with ``eigvalsh`` and ``inv``).
    """
    mats = np.ascontiguousarray(matrices, dtype=np.float64)
    inv, ratio = np.empty_like(mats), np.empty(len(mats))
    runtime.in_threads(_symmetric_inverse, len(mats), mats, inv, ratio)
    return inv, ratio


def small_inverse(c: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Inverses and reciprocal 1-norm condition numbers of a stack of (d, d) matrices, d <= 3, (N,
    d, d) and (N,).

    The closed-form adjugate / determinant of :func:`anisph.core.sph.batched_inverse`, one matrix
    at a time (no stack-sized temporaries): singular matrices get rcond = 0 and a NaN inverse.
    """
    mats = np.ascontiguousarray(c, dtype=np.float64)
    inv, rcond = np.empty_like(mats), np.zeros(len(mats))
    runtime.in_threads(_small_inverse, len(mats), mats, inv, rcond)
    return inv, rcond


@runtime.jit_kernel
def _symmetric_inverse(lo, hi, mats, inv, ratio):  # pragma: no cover - compiled
    k = mats.shape[1]
    v = np.empty((k, k))
    for i in range(lo, hi):
        ratio[i] = _jacobi_inverse(mats[i].copy(), v, inv[i])


@runtime.jit_helper
def _jacobi_inverse(a, v, out):  # pragma: no cover - compiled
    """Overwrites a (k, k) and v; out (rows, k) gets the first rows of a^{-1}; returns lambda_min
    / lambda_max."""
    k = a.shape[0]
    for p in range(k):
        for q in range(k):
            v[p, q] = 1.0 if p == q else 0.0
    scale = 0.0
    for p in range(k):
        for q in range(k):
            scale += a[p, q] * a[p, q]
    for _ in range(100):
        off = 0.0
        for p in range(k):
            for q in range(p + 1, k):
                off += a[p, q] * a[p, q]
        if off <= 1e-34 * scale:
            break
        for p in range(k - 1):
            for q in range(p + 1, k):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                t = 1.0 / (abs(theta) + np.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
                c = 1.0 / np.sqrt(t * t + 1.0)
                s = t * c
                for r in range(k):
                    arp = a[r, p]
                    arq = a[r, q]
                    a[r, p] = c * arp - s * arq
                    a[r, q] = s * arp + c * arq
                for r in range(k):
                    apr = a[p, r]
                    aqr = a[q, r]
                    a[p, r] = c * apr - s * aqr
                    a[q, r] = s * apr + c * aqr
                for r in range(k):
                    vrp = v[r, p]
                    vrq = v[r, q]
                    v[r, p] = c * vrp - s * vrq
                    v[r, q] = s * vrp + c * vrq
    top = a[0, 0]
    low = a[0, 0]
    for p in range(1, k):
        top = max(top, a[p, p])
        low = min(low, a[p, p])
    for p in range(out.shape[0]):
        for q in range(k):
            acc = 0.0
            for r in range(k):
                acc += v[p, r] * v[q, r] / a[r, r]
            out[p, q] = acc
    return low / top if top > 0.0 else 0.0


@runtime.jit_helper
def _certified_inverse(a, c, v, out, certify):  # pragma: no cover - compiled
    """out (rows, k) gets the first rows of a^{-1} of a symmetric (k, k) ``a``; returns a lower
    bound 1 / (|a|_F |a^{-1}|_F) of lambda_min / lambda_max where that bound is >= ``certify``
    (a^{-1} from the Cholesky factor, in c), else lambda_min / lambda_max itself
    (:func:`_jacobi_inverse`, which overwrites a and v): a check ``ratio >= certify`` gives the
    Jacobi answer at a tenth of its cost where the matrix is well conditioned."""
    k = a.shape[0]
    frob = 0.0
    for p in range(k):
        for q in range(k):
            c[p, q] = a[p, q]
            frob += a[p, q] * a[p, q]
    ok = frob > 0.0
    for col in range(k):
        if not ok:
            break
        pivot = c[col, col]
        for m in range(col):
            pivot -= c[col, m] * c[col, m]
        if not pivot > 0.0:
            ok = False
            break
        c[col, col] = np.sqrt(pivot)
        for row in range(col + 1, k):
            acc = c[row, col]
            for m in range(col):
                acc -= c[row, m] * c[col, m]
            c[row, col] = acc / c[col, col]
    if ok:
        # v = L^{-1} (lower), a^{-1} = v^T v.
        for col in range(k):
            v[col, col] = 1.0 / c[col, col]
            for row in range(col + 1, k):
                acc = 0.0
                for m in range(col, row):
                    acc -= c[row, m] * v[m, col]
                v[row, col] = acc / c[row, row]
        inverse = 0.0
        for p in range(k):
            for q in range(k):
                acc = 0.0
                for r in range(max(p, q), k):
                    acc += v[r, p] * v[r, q]
                inverse += acc * acc
                if p < out.shape[0]:
                    out[p, q] = acc
        bound = 1.0 / np.sqrt(frob * inverse)
        if bound >= certify:
            return bound
    return _jacobi_inverse(a, v, out)


@runtime.jit_kernel
def _small_inverse(lo, hi, c, inv, rcond):  # pragma: no cover - compiled
    d = c.shape[1]
    for i in range(lo, hi):
        a = c[i]
        out = inv[i]
        if d == 1:
            det = a[0, 0]
            out[0, 0] = 1.0
        elif d == 2:
            det = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
            out[0, 0] = a[1, 1]
            out[1, 1] = a[0, 0]
            out[0, 1] = -a[0, 1]
            out[1, 0] = -a[1, 0]
        else:
            out[0, 0] = a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]
            out[0, 1] = a[0, 2] * a[2, 1] - a[0, 1] * a[2, 2]
            out[0, 2] = a[0, 1] * a[1, 2] - a[0, 2] * a[1, 1]
            out[1, 0] = a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2]
            out[1, 1] = a[0, 0] * a[2, 2] - a[0, 2] * a[2, 0]
            out[1, 2] = a[0, 2] * a[1, 0] - a[0, 0] * a[1, 2]
            out[2, 0] = a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]
            out[2, 1] = a[0, 1] * a[2, 0] - a[0, 0] * a[2, 1]
            out[2, 2] = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
            det = a[0, 0] * out[0, 0] + a[0, 1] * out[1, 0] + a[0, 2] * out[2, 0]
        if det == 0.0:
            for p in range(d):
                for q in range(d):
                    out[p, q] = np.nan
            continue
        for p in range(d):
            for q in range(d):
                out[p, q] /= det
        norm = 0.0
        inorm = 0.0
        for q in range(d):
            col = 0.0
            icol = 0.0
            for p in range(d):
                col += abs(a[p, q])
                icol += abs(out[p, q])
            norm = max(norm, col)
            inorm = max(inorm, icol)
        if norm > 0.0:
            rcond[i] = 1.0 / (norm * inorm)
