"""The geometry of the built-in kernels, compiled: W and F evaluated pair by pair from the points.

Moments, the least-squares normal matrices diagonalised per particle, both gradient weights and
the spherical coefficients of :mod:`anisph.operators.schwaiger`, so that neither offsets nor kernel
values are stored (:meth:`anisph.core.sph.Geometry.fused_kernel` gives the ``kernel`` tuple of
every function here).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from . import runtime
from .inverses import _certified_inverse
from .shapes import _monomials, _offset, _pair_length, _shape


class FusedPairs(NamedTuple):
    """What every function here takes first: the pairs (CSR ``indptr``, ``j``), the points, the
    volumes, h and the kernel tuple (code of :data:`~anisph.core.compiled.shapes.KERNEL_CODES`,
    sigma / h^d, -sigma / h^(d + 2), lengths), as
    :meth:`anisph.core.sph.Geometry.fused_pairs` gives them."""

    indptr: NDArray[np.int64]
    j: NDArray[np.integer]
    points: NDArray[np.float64]
    volumes: NDArray[np.float64]
    h: float
    kernel: tuple[int, float, float, NDArray[np.float64]]

    @property
    def n(self) -> int:
        return len(self.indptr) - 1

    @property
    def dim(self) -> int:
        return int(self.points.shape[1])

    def arguments(self) -> tuple[Any, ...]:
        """The leading arguments of every compiled kernel here."""
        code, sw, sf, lengths = self.kernel
        points = np.ascontiguousarray(self.points)
        return self.indptr, self.j, points, self.volumes, float(self.h), code, sw, sf, lengths


def pair_moments(
    fused: FusedPairs,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Gamma_I = sum_J V_J F_IJ x_IJ (x) x_IJ (N, d, d) and N_I = sum_J V_J F_IJ x_IJ (N, d), x and
    F evaluated per pair.

    ``kernel`` is (code of :data:`~anisph.core.compiled.shapes.KERNEL_CODES`, sigma / h^d, -sigma /
    h^(d + 2), lengths): every function here evaluates a pair at h, or, where ``lengths`` (N,)
    are given (variable smoothing lengths; empty otherwise), at h_IJ = (h_I + h_J) / 2 with its
    row's offsets over h_I (see :meth:`anisph.core.sph.Geometry.fused_kernel`).
    """
    n, d = fused.n, fused.dim
    gamma, first = np.zeros((n, d, d)), np.zeros((n, d))
    runtime.in_threads(
        _moments,
        n,
        *fused.arguments(),
        gamma,
        first,
    )
    return gamma, first


def least_squares_inverse_rows(
    fused: FusedPairs,
    certify: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The first d rows of A_I^{-1} (N, d, k) and lambda_min / lambda_max of A_I (N,), A_I = sum_J
    V_J W_IJ phi_IJ phi_IJ^T, or a lower bound of that ratio where the bound is >= ``certify``.

    phi = (s, s_a s_b for a <= b), s = x_IJ / h, k = d (d + 3) / 2: the least-squares normal
    matrices, each formed, inverted (Cholesky, certified by 1 / (|A|_F |A^{-1}|_F) >= ``certify``;
    else diagonalised by Jacobi, as :func:`~anisph.core.compiled.inverses.symmetric_inverse`) and
    dropped in one pass, so that neither (N, k, k) stack is stored (1.3 GB at 1e6 particles in
    3D); only the gradient rows of the inverse enter the weights. A check ``ratio >= certify``
    therefore decides as the exact ratio would.
    """
    n, d = fused.n, fused.dim
    k = d * (d + 3) // 2
    inv, ratio = np.empty((n, d, k)), np.empty(n)
    runtime.in_threads(
        _normal_inverse,
        n,
        *fused.arguments(),
        k,
        float(certify),
        inv,
        ratio,
    )
    return inv, ratio


def gradient_weights(
    fused: FusedPairs,
    method: str,
    inverse: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Gradient weights w_IJ (P, d): "sph" V_J F_IJ C_I^{-T} x_IJ (``inverse`` C_I^{-1}, (N, d, d));
    "quadratic" V_J W_IJ / h (A_I^{-1} phi_IJ)[:d] (``inverse``: the first d rows of A_I^{-1}, (N,
    d, k), :func:`least_squares_inverse_rows`)."""
    if method == "sph":
        rows = np.ascontiguousarray(np.swapaxes(inverse, 1, 2))
    else:
        rows = np.ascontiguousarray(inverse)
    out = np.empty((len(fused.j), fused.dim))
    runtime.in_threads(
        _gradient_weights,
        fused.n,
        *fused.arguments(),
        method == "quadratic",
        rows,
        out,
    )
    return out


def spherical_pairs(
    fused: FusedPairs,
    m: NDArray[np.float64],
    harmonic: bool,
    kappa: NDArray[np.float64],
    moment: NDArray[np.float64],
    weights: NDArray[np.float64],
) -> NDArray[np.float64]:
    """a_IJ = kappa_I (V_J c_IJ F_IJ - moment_I . w_IJ), (P,): c_IJ = 4 m_I m_J / (m_I + m_J)
    (harmonic) or m_I + m_J.

    Empty ``moment`` and ``weights`` (shape (0, d)) drop the moment term.
    """
    out = np.empty(len(fused.j))
    runtime.in_threads(
        _spherical,
        fused.n,
        *fused.arguments(),
        m,
        harmonic,
        kappa,
        np.ascontiguousarray(moment),
        weights,
        out,
    )
    return out


def fourth_moment_systems(
    fused: FusedPairs,
    index: NDArray[np.int64],
) -> NDArray[np.float64]:
    """S_I[p, q] = mu_p mu_q sum_J V_J F_IJ x^a x^b x^c x^e / r_IJ^2, (N, k, k), (a, b) = index[p],
    (c, e) = index[q], mu = 1 on and 2 off the diagonal: the full-moment scheme's systems
    (:func:`anisph.operators.full_moment.moment_coefficients`), with x and F per pair."""
    n = fused.n
    k = len(index)
    out = np.zeros((n, k, k))
    runtime.in_threads(
        _fourth_moments,
        n,
        *fused.arguments(),
        np.ascontiguousarray(index, dtype=np.int64),
        out,
    )
    return out


def full_moment_weights(
    fused: FusedPairs,
    index: NDArray[np.int64],
    coefficients: NDArray[np.float64],
    extra: NDArray[np.float64],
    gradient: NDArray[np.float64],
) -> NDArray[np.float64]:
    """w_IJ + c_I . g_IJ (P,): w_IJ = 2 V_J F_IJ / r_IJ^2 sum_p coefficients[I, p] x^a x^b,
    (a, b) = index[p], c_I = extra_I - sum_J w_IJ x_IJ, g the gradient weights (P, d); one pass
    per row, no per-pair temporaries."""
    out = np.empty(len(fused.j))
    runtime.in_threads(
        _full_moment,
        fused.n,
        *fused.arguments(),
        np.ascontiguousarray(index, dtype=np.int64),
        np.ascontiguousarray(coefficients),
        np.ascontiguousarray(extra),
        gradient,
        out,
    )
    return out


@runtime.jit_kernel
def _fourth_moments(
    lo, hi, indptr, j, pts, vol, h, code, sw, sf, lengths, index, out
):  # pragma: no cover - compiled
    dim = pts.shape[1]
    k = index.shape[0]
    x = np.empty(dim)
    mono = np.empty(k)
    for i in range(lo, hi):
        for e in range(indptr[i], indptr[i + 1]):
            b = j[e]
            r = _offset(pts, i, b, x)
            hp, _, sfp = _pair_length(lengths, i, b, h, 0.0, sf, dim)
            base = vol[b] * (sfp * _shape(r / hp, code, dim)[1]) / (r * r)
            for p in range(k):
                mu = 1.0 if index[p, 0] == index[p, 1] else 2.0
                mono[p] = mu * x[index[p, 0]] * x[index[p, 1]]
            for p in range(k):
                bp = base * mono[p]
                for q in range(p, k):
                    out[i, p, q] += bp * mono[q]
        for p in range(k):
            for q in range(p):
                out[i, p, q] = out[i, q, p]


@runtime.jit_kernel
def _full_moment(
    lo, hi, indptr, j, pts, vol, h, code, sw, sf, lengths, index, coef, extra, grad, out
):  # pragma: no cover - compiled
    dim = pts.shape[1]
    k = index.shape[0]
    x = np.empty(dim)
    corr = np.empty(dim)
    for i in range(lo, hi):
        for a in range(dim):
            corr[a] = extra[i, a]
        for e in range(indptr[i], indptr[i + 1]):
            b = j[e]
            r = _offset(pts, i, b, x)
            quad = 0.0
            for p in range(k):
                quad += coef[i, p] * x[index[p, 0]] * x[index[p, 1]]
            hp, _, sfp = _pair_length(lengths, i, b, h, 0.0, sf, dim)
            w = 2.0 * vol[b] * (sfp * _shape(r / hp, code, dim)[1]) / (r * r) * quad
            out[e] = w
            for a in range(dim):
                corr[a] -= w * x[a]
        for e in range(indptr[i], indptr[i + 1]):
            for a in range(dim):
                out[e] += corr[a] * grad[e, a]


@runtime.jit_kernel
def _moments(
    lo, hi, indptr, j, pts, vol, h, code, sw, sf, lengths, gamma, first
):  # pragma: no cover - compiled
    dim = pts.shape[1]
    x = np.empty(dim)
    for i in range(lo, hi):
        for e in range(indptr[i], indptr[i + 1]):
            b = j[e]
            r = _offset(pts, i, b, x)
            hp, _, sfp = _pair_length(lengths, i, b, h, 0.0, sf, dim)
            vf = vol[b] * (sfp * _shape(r / hp, code, dim)[1])
            for a in range(dim):
                first[i, a] += vf * x[a]
                for c in range(a, dim):
                    gamma[i, a, c] += vf * x[a] * x[c]
        for a in range(dim):
            for c in range(a):
                gamma[i, a, c] = gamma[i, c, a]


@runtime.jit_kernel
def _normal_inverse(
    lo, hi, indptr, j, pts, vol, h, code, sw, sf, lengths, k, certify, inv, ratio
):  # pragma: no cover - compiled
    dim = pts.shape[1]
    x = np.empty(dim)
    phi = np.empty(k)
    a = np.empty((k, k))
    c = np.empty((k, k))
    v = np.empty((k, k))
    for i in range(lo, hi):
        for m in range(k):
            for q in range(k):
                a[m, q] = 0.0
        for e in range(indptr[i], indptr[i + 1]):
            b = j[e]
            r = _offset(pts, i, b, x)
            hp, swp, _ = _pair_length(lengths, i, b, h, sw, 0.0, dim)
            omega = vol[b] * (swp * _shape(r / hp, code, dim)[0])
            _monomials(x, h if lengths.shape[0] == 0 else lengths[i], phi, dim)
            for m in range(k):
                wm = omega * phi[m]
                for q in range(m, k):
                    a[m, q] += wm * phi[q]
        for m in range(k):
            for q in range(m):
                a[m, q] = a[q, m]
        ratio[i] = _certified_inverse(a, c, v, inv[i], certify)


@runtime.jit_kernel
def _gradient_weights(
    lo, hi, indptr, j, pts, vol, h, code, sw, sf, lengths, quadratic, rows, out
):  # pragma: no cover - compiled
    # w_IJ = V_J K(r_IJ) rows_I phi_IJ: K = W / h_I and phi the monomials (quadratic), or
    # K = F and phi = x_IJ (sph, rows = C_I^{-T}).
    dim = pts.shape[1]
    k = rows.shape[2]
    x = np.empty(dim)
    phi = np.empty(k)
    for i in range(lo, hi):
        for e in range(indptr[i], indptr[i + 1]):
            b = j[e]
            r = _offset(pts, i, b, x)
            hp, swp, sfp = _pair_length(lengths, i, b, h, sw, sf, dim)
            value, dfz = _shape(r / hp, code, dim)
            if quadratic:
                hr = h if lengths.shape[0] == 0 else lengths[i]
                scale = vol[b] * swp / hr * value
                _monomials(x, hr, phi, dim)
            else:
                scale = vol[b] * sfp * dfz
                for a in range(dim):
                    phi[a] = x[a]
            for a in range(dim):
                v = 0.0
                for m in range(k):
                    v += rows[i, a, m] * phi[m]
                out[e, a] = scale * v


@runtime.jit_kernel
def _spherical(
    lo, hi, indptr, j, pts, vol, h, code, sw, sf, lengths, m, harmonic, kappa, moment, w, out
):  # pragma: no cover - compiled
    dim = pts.shape[1]
    with_moment = len(moment) > 0
    x = np.empty(dim)
    for i in range(lo, hi):
        mi = m[i]
        for e in range(indptr[i], indptr[i + 1]):
            b = j[e]
            r = _offset(pts, i, b, x)
            mj = m[b]
            c = 4.0 * mi * mj / (mi + mj) if harmonic else mi + mj
            hp, _, sfp = _pair_length(lengths, i, b, h, 0.0, sf, dim)
            v = c * (vol[b] * (sfp * _shape(r / hp, code, dim)[1]))
            if with_moment:
                for a in range(dim):
                    v -= moment[i, a] * w[e, a]
            out[e] = v * kappa[i]
