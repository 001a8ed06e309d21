"""Least-squares polynomial fits of any degree on the kernel's pairs (theory §5.6).

Around particle I the differences p_J - p_I of its neighbours are fitted by a polynomial of
degree q without constant term in s = x_IJ / h_I, weighed by omega_IJ = V_J W_IJ:

    min_c sum_J omega_IJ (p_J - p_I - c . phi(s_IJ))^2,   phi = (s^alpha, 1 <= |alpha| <= q),
    c_I = A_I^{-1} sum_J omega_IJ phi_IJ (p_J - p_I),     A_I = sum_J omega_IJ phi_IJ phi_IJ^T,

so that c_alpha = h^|alpha| d^alpha p / alpha! for every polynomial p of degree <= q. The
monomials are ordered by degree (the d linear ones first, then the quadratic ones in the order
(a, b), a <= b), so that a lower degree's normal matrix is a leading block of A_I.
"""

from __future__ import annotations

from itertools import combinations_with_replacement
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .compiled.polynomial import operator_weights as _compiled_weights
from .sph import Geometry

BLOCK_ENTRIES = 10_000_000
"""Entries of the numpy path's per-pair products phi phi^T in one block of rows (80 MB)."""


class Fit(NamedTuple):
    """The fit's operator weights and what was decided per particle (:func:`operator_weights`).

    Attributes
    ----------
    weights : (P,) w_IJ, zero on the rows of particles with no accepted degree
    level : (N,) the index of the degree taken (0: the degree asked for, 1: one lower, ...), -1
        where none is accepted
    ratio : (N,) lambda_min / lambda_max of A_I at the degree taken (at the degree asked for where
        none is), or a certified lower bound of it (compiled path)
    gradient : (P, d) the fit's gradient weights g_IJ = omega_IJ (A_I^{-1} phi_IJ)[:d] / h_I,
        <grad p>_I = sum_J g_IJ (p_J - p_I), exact for polynomials of the degree taken; or None
    """

    weights: NDArray[np.float64]
    level: NDArray[np.int64]
    ratio: NDArray[np.float64]
    gradient: NDArray[np.float64] | None


def exponents(dim: int, degree: int) -> NDArray[np.int64]:
    """The exponents alpha of the fit's monomials, (m, dim), 1 <= |alpha| <= ``degree``, ordered
    by degree and within one degree as ``itertools.combinations_with_replacement``."""
    rows = []
    for total in range(1, degree + 1):
        for combo in combinations_with_replacement(range(dim), total):
            rows.append(np.bincount(np.array(combo, dtype=np.int64), minlength=dim))
    return np.array(rows, dtype=np.int64)


def sizes(dim: int, degree: int) -> NDArray[np.int64]:
    """The number of monomials of each degree from ``degree`` down to 2, (degree - 1,)."""
    return np.array([len(exponents(dim, q)) for q in range(degree, 1, -1)], dtype=np.int64)


def operator_weights(
    geometry: Geometry,
    degree: int,
    tensors: NDArray[np.float64],
    certify: float,
    gradient: bool = False,
) -> Fit:
    """Pair weights w_IJ (P,) with sum_J w_IJ (p_J - p_I) = M_I : grad grad p + (div M)_I . grad p
    for every polynomial p of degree <= ``degree`` (module docstring):

        w_IJ = omega_IJ (A_I^{-1} l_I) . phi_IJ,
        l_I = ((div M)_I / h_I, 2 M_I,ab / h_I^2 for a <= b, 0 above degree 2),

    (div M)_b = sum_a d_a M_ab from the fit's own gradient rows applied to M at the neighbours
    (zero for a constant field). Where A_I of ``degree`` is not certified, the particle takes
    the highest lower degree whose A_I is (down to 2).

    Parameters
    ----------
    geometry : the pairs, volumes, kernel and smoothing lengths
    degree : q >= 2
    tensors : M at the particles (N, d, d), or one tensor (1, d, d) for a constant field
    certify : the smallest accepted lambda_min / lambda_max of A_I
    gradient : also return the fit's gradient weights
    """
    dim = geometry.dim
    expo = exponents(dim, degree)
    levels = sizes(dim, degree)
    tensors = np.asarray(tensors, dtype=np.float64).reshape(-1, dim, dim)
    varying = len(tensors) > 1
    fused = geometry.fused_pairs()
    if fused is not None:
        w, level, ratio, grad = _compiled_weights(
            fused, expo, levels, certify, tensors, varying, gradient
        )
        return Fit(w, level, ratio, grad if gradient else None)
    return _numpy_weights(geometry, expo, levels, certify, tensors, varying, gradient)


def _numpy_weights(
    geometry: Geometry,
    expo: NDArray[np.int64],
    levels: NDArray[np.int64],
    certify: float,
    tensors: NDArray[np.float64],
    varying: bool,
    gradient: bool,
) -> Fit:
    pairs = geometry.pairs
    n, dim = geometry.n, geometry.dim
    m = len(expo)
    k = dim + dim * (dim + 1) // 2
    hp = geometry.h_particles
    out = np.zeros(len(pairs))
    grads = np.zeros((len(pairs), dim)) if gradient else None
    level = np.full(n, -1, dtype=np.int64)
    ratio = np.zeros(n)
    indptr = pairs.indptr
    # Blocks of whole rows, about BLOCK_ENTRIES / m^2 pairs each.
    step = max(1, BLOCK_ENTRIES // (m * m))
    bounds = np.searchsorted(indptr, np.arange(0, indptr[-1], step), side="right") - 1
    bounds = np.unique(np.concatenate([bounds, [n]]))
    for lo, hi in zip(bounds[:-1], bounds[1:]):
        e0, e1 = indptr[lo], indptr[hi]
        rows_i = pairs.i[e0:e1]
        local = rows_i - lo
        cols = pairs.j[e0:e1]
        omega, s, h_rows = geometry.fit_terms(pairs, slice(e0, e1))
        phi = np.prod(s[:, None, :] ** expo[None, :, :], axis=2)
        block = hi - lo
        owner = sp.csr_matrix(
            (np.ones(len(local)), (local, np.arange(len(local)))), shape=(block, len(local))
        )
        normal = owner @ ((omega[:, None] * phi)[:, :, None] * phi[:, None, :]).reshape(-1, m * m)
        normal = np.asarray(normal).reshape(block, m, m)
        chosen = np.full(block, -1, dtype=np.int64)
        got = np.zeros(block)
        for lv, mq in enumerate(levels):
            todo = chosen < 0
            if not todo.any():
                break
            ev = np.linalg.eigvalsh(normal[todo][:, :mq, :mq])
            with np.errstate(divide="ignore", invalid="ignore"):
                r = np.where(ev[:, -1] > 0, ev[:, 0] / ev[:, -1], 0.0)
            if lv == 0:
                got[todo] = r
            where = np.flatnonzero(todo)[r >= certify]
            chosen[where] = lv
            got[where] = r[r >= certify]
        level[lo:hi] = chosen
        ratio[lo:hi] = got
        rows = np.zeros((block, k, m))
        for lv, mq in enumerate(levels):
            sel = chosen == lv
            if sel.any():
                rows[sel, :, :mq] = np.linalg.inv(normal[sel][:, :mq, :mq])[:, :k, :]
        h_block = geometry.h if hp is None else hp[lo:hi]
        ell = np.zeros((block, k))
        t = tensors[lo:hi] if varying else np.broadcast_to(tensors[0], (block, dim, dim))
        if varying or gradient:
            grad = np.einsum("paq,pq->pa", rows[local, :dim, :], phi) * (omega / h_rows)[:, None]
        if gradient:
            grads[e0:e1] = grad
        if varying:
            jump = tensors[cols] - tensors[rows_i]
            ell[:, :dim] = (owner @ np.einsum("pa,pac->pc", grad, jump)) / (
                h_block if hp is None else h_block[:, None]
            )
        p = dim
        for a in range(dim):
            for c in range(a, dim):
                ell[:, p] = 2.0 * t[:, a, c] / h_block**2
                p += 1
        z = np.einsum("np,npq->nq", ell, rows)
        out[e0:e1] = omega * np.einsum("pq,pq->p", z[local], phi)
    return Fit(out, level, ratio, grads)
