"""Lattice reduction of a tensor (theory §5.5): Selling's (2D) and Voronoi's first (3D)
reduction M = sum_k rho_k e_k e_k^T with rho_k >= 0 and integer offsets e_k (:func:`selling`), and
the width max |e_k| of the positive second-order lattice stencil it gives (:func:`stencil_width`).

MFDM takes its radii and its boundary-point rays from it (:mod:`anisph.operators.mfdm`), the
positive Neumann rows their radii (:mod:`anisph.system.neumann`).
"""

from __future__ import annotations

from itertools import combinations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def _superbase_pairs(dim: int) -> list[tuple[int, int]]:
    return list(combinations(range(dim + 1), 2))


def selling(tensors: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Selling's (2D) and Voronoi's first (3D) reduction: M = sum_k rho_k e_k e_k^T, rho_k >= 0,
    e_k integer vectors (Mirebeau's decomposition; theory §5.5).

    A superbase (b_0, ..., b_d) of Z^d (a basis with b_0 + ... + b_d = 0) is M-obtuse when
    b_i^T M b_j <= 0 for all i != j. From the canonical one, Selling's step replaces a pair with
    b_i^T M b_j > 0: (b_i, b_j, b_k) -> (-b_i, b_j, b_i - b_j) in 2D, (b_i, b_j, b_k, b_l) ->
    (-b_i, b_j, b_k + b_i, b_l + b_i) in 3D; it terminates. On an obtuse superbase
    rho_ij = -b_i^T M b_j and e_ij = b_k^perp (2D) or b_k x b_l (3D), {k, l} the other indices.
    The stencil sum_k rho_k (p(x + e_k h) - 2 p(x) + p(x - e_k h)) / h^2 is then a positive,
    second-order approximation of M : grad grad p on the lattice of step h, and max_k |e_k|
    (over rho_k > 0) is its width (:func:`stencil_width`).

    Parameters
    ----------
    tensors : (d, d) or (K, d, d) array of SPD matrices, d = 1, 2, 3

    Returns
    -------
    rho : (K, r) float array, r = 1, 3, 6 for d = 1, 2, 3
    e : (K, r, d) int array
    """
    m = np.asarray(tensors, dtype=np.float64)
    if m.ndim == 2:
        m = m[None]
    if m.ndim != 3 or m.shape[1] != m.shape[2] or m.shape[1] not in (1, 2, 3):
        raise ValueError(f"tensors must be (d, d) or (K, d, d) with d = 1, 2, 3, got {m.shape}")
    k, dim = m.shape[0], m.shape[1]
    if dim == 1:
        return m[:, :, 0].copy(), np.ones((k, 1, 1), dtype=np.int64)
    base = np.vstack([np.eye(dim, dtype=np.int64), -np.ones((1, dim), dtype=np.int64)])
    b = np.broadcast_to(base, (k, dim + 1, dim)).copy()
    pairs = _superbase_pairs(dim)
    tol = 1e-12 * np.trace(m, axis1=1, axis2=2)
    # Each step lowers sum_i b_i^T M b_i; at anisotropy kappa it takes O(log kappa) steps.
    for _ in range(10_000):
        changed = False
        for i, j in pairs:
            g = np.einsum("ka,kab,kb->k", b[:, i].astype(float), m, b[:, j].astype(float))
            step = np.flatnonzero(g > tol)
            if step.size == 0:
                continue
            changed = True
            bi = b[step, i].copy()
            b[step, i] = -bi
            for other in range(dim + 1):
                if other not in (i, j):
                    b[step, other] = b[step, other] + bi if dim == 3 else bi - b[step, j]
        if not changed:
            break
    else:  # pragma: no cover - the reduction terminates
        raise RuntimeError("Selling's reduction did not terminate")
    rho = np.empty((k, len(pairs)))
    e = np.empty((k, len(pairs), dim), dtype=np.int64)
    for q, (i, j) in enumerate(pairs):
        rho[:, q] = -np.einsum("ka,kab,kb->k", b[:, i].astype(float), m, b[:, j].astype(float))
        rest = [r for r in range(dim + 1) if r not in (i, j)]
        if dim == 2:
            v = b[:, rest[0]]
            e[:, q] = np.stack([-v[:, 1], v[:, 0]], axis=1)
        else:
            e[:, q] = np.cross(b[:, rest[0]], b[:, rest[1]])
    return np.maximum(rho, 0.0), e


def stencil_width(tensors: ArrayLike) -> NDArray[np.float64]:
    """max |e_k| over the offsets of :func:`selling` with rho_k > 1e-12 tr M: the width, in
    lattice steps, of the positive second-order lattice stencil of M, (K,)."""
    m = np.asarray(tensors, dtype=np.float64)
    rho, e = selling(m)
    trace = np.trace(m.reshape(-1, m.shape[-1], m.shape[-1]), axis1=1, axis2=2)
    length = np.linalg.norm(e.astype(float), axis=2)
    return np.where(rho > 1e-12 * trace[:, None], length, 0.0).max(axis=1)


DEFAULT_MAX_RADIUS = 6.0
"""Floor of the default largest radius, in units of dx (not h)."""

WIDTH_FACTOR = 2.5
"""Default largest radius of row I: max(DEFAULT_MAX_RADIUS, WIDTH_FACTOR w(M_I)) dx, w the width
of M_I's lattice stencil (rows of jittered clouds need up to ~2 w at anisotropy 1e-3)."""


def default_max_radius(tensors: NDArray[np.float64]) -> NDArray[np.float64]:
    """The default largest candidate radius in dx of rows with tensors M (K, d, d) or (d, d):
    max(DEFAULT_MAX_RADIUS, WIDTH_FACTOR w(M)), w the width of M's lattice stencil (the reach of
    a row)."""
    return np.maximum(DEFAULT_MAX_RADIUS, WIDTH_FACTOR * stencil_width(tensors))
