"""Candidate neighbourhoods of the rows of the positive-stencil linear programs, in CSR form.

The candidates of a row I are the geometry's pairs (r_IJ < 2h) at the pair radius, beyond it the
particles within the row's radius (a kd-tree query in blocks), optionally cut by the ellipse
d^T G_I d < R_I^2 of a metric G_I. Next to a box boundary
(:mod:`~anisph.operators.positive.boundary`) boundary points and flux columns join them; each
candidate carries its kind.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from ...core.assembly import row_positions
from ...core.sph import Geometry

QUERY_BLOCK = 1 << 21
"""Candidate pairs (estimated) per block of the tree queries for per-row radii."""

_PARTICLE, _POINT, _FLUX_PLUS, _FLUX_MINUS = 0, 1, 2, 3
"""Kinds of candidates: a particle, a boundary point, a flux column (+lambda, -lambda)."""


@dataclass(frozen=True, eq=False)
class _Candidates:
    """Candidates of ``particles`` in CSR form. ``x`` are the physical offsets: r_J - r_I for a
    particle J (``cols``; -1 for a boundary point), y - r_I for a boundary point y, r_B - r_I for
    a flux column of Neumann particle B (``cols``); ``kind`` None means particles only; ``aux``
    holds the flux columns' conormals c^ = M^_I n_B (scaled like the right-hand side)."""

    particles: NDArray[np.int64]
    indptr: NDArray[np.int64]
    cols: NDArray[np.integer]
    x: NDArray[np.float64]
    kind: NDArray[np.int8] | None = None
    aux: NDArray[np.float64] | None = None

    @property
    def owner(self) -> NDArray[np.int64]:
        return np.repeat(np.arange(len(self.particles)), np.diff(self.indptr))


def _ranges(start: NDArray[np.int64], stop: NDArray[np.int64]) -> NDArray[np.int64]:
    """Concatenation of arange(start[k], stop[k])."""
    counts = stop - start
    total = int(counts.sum())
    shift = np.repeat(start - np.concatenate(([0], np.cumsum(counts)[:-1])), counts)
    return shift + np.arange(total, dtype=np.int64)


def _from_owners(
    particles: NDArray[np.int64],
    owner: NDArray[np.int64],
    cols: NDArray[np.integer],
    x: NDArray[np.float64],
    kind: NDArray[np.int8] | None = None,
    aux: NDArray[np.float64] | None = None,
) -> _Candidates:
    """Candidates from (owner, ...) entries in any order: grouped by owner (stable)."""
    order = np.argsort(owner, kind="stable")
    indptr = np.zeros(len(particles) + 1, dtype=np.int64)
    np.cumsum(np.bincount(owner, minlength=len(particles)), out=indptr[1:])
    return _Candidates(
        particles,
        indptr,
        cols[order],
        x[order],
        None if kind is None else kind[order],
        None if aux is None else aux[order],
    )


def _pair_candidates(geometry: Geometry, particles: NDArray[np.int64]) -> _Candidates:
    """The geometry's pairs (r_IJ < 2h) of ``particles`` as candidates, offsets computed for
    those pairs only."""
    pairs = geometry.pairs
    owner, pos = row_positions(pairs.indptr, particles)
    counts = np.diff(pairs.indptr)[particles]
    indptr = np.zeros(len(particles) + 1, dtype=np.int64)
    np.cumsum(counts, out=indptr[1:])
    cols = np.asarray(pairs.j[pos])
    pts = geometry.cloud.points
    return _Candidates(particles, indptr, cols, pts[cols] - pts[particles[owner]])


def _tree_candidates(
    tree: cKDTree,
    points: NDArray[np.float64],
    particles: NDArray[np.int64],
    radius: NDArray[np.float64],
    metric: NDArray[np.float64] | None,
    near: float,
    dx: float,
    stretched: tuple[cKDTree, NDArray[np.float64]] | None = None,
) -> _Candidates:
    """Candidates J != I with |r_J - r_I| < radius_I of each of ``particles`` (and, with a
    ``metric`` G_I, (K, d, d) or (1, d, d), d^T G_I d < radius_I^2 or |d| < near), sorted by J.

    ``stretched``: the tree of the points S r and S r themselves, S = G^1/2 for a shared metric:
    the ellipse is a disc there, queried directly. Rows are queried in blocks of about
    QUERY_BLOCK candidates.
    """
    dim = points.shape[1]
    k = len(particles)
    volume = {1: 2.0, 2: np.pi, 3: 4.0 * np.pi / 3.0}[dim]
    expected = volume * (radius / dx) ** dim
    if stretched is not None:
        expected = expected / np.sqrt(np.linalg.det(metric[0]))
    order = np.argsort(radius, kind="stable")
    edges = np.searchsorted(
        np.cumsum(expected[order]), np.arange(QUERY_BLOCK, expected.sum(), QUERY_BLOCK)
    )
    owners, cols = [], []
    for block in np.split(order, edges):
        if block.size == 0:
            continue
        rmax = float(radius[block].max())
        if stretched is not None:
            found = cKDTree(stretched[1][particles[block]]).sparse_distance_matrix(
                stretched[0], rmax, output_type="ndarray"
            )
            close = cKDTree(points[particles[block]]).sparse_distance_matrix(
                tree, near, output_type="ndarray"
            )
            b = np.concatenate([found["i"], close["i"]]).astype(np.int64)
            j = np.concatenate([found["j"], close["j"]]).astype(np.int64)
            own = block[b]
            keep = j != particles[own]
            inside = own[: len(found)]
            d = points[j[: len(found)]] - points[particles[inside]]
            keep[: len(found)] &= (found["v"] < radius[inside]) & (
                np.einsum("pa,pa->p", d, d) < radius[inside] ** 2
            )
            keep[len(found) :] &= close["v"] < near
            owners.append(own[keep])
            cols.append(j[keep])
            continue
        found = cKDTree(points[particles[block]]).sparse_distance_matrix(
            tree, rmax, output_type="ndarray"
        )
        b, j, r = found["i"].astype(np.int64), found["j"].astype(np.int64), found["v"]
        own = block[b]
        keep = (r < radius[own]) & (j != particles[own])
        if metric is not None:
            d = points[j] - points[particles[own]]
            if len(metric) == 1:
                q = np.einsum("pa,ab,pb->p", d, metric[0], d)
            else:
                q = np.einsum("pa,pab,pb->p", d, metric[own], d)
            keep &= (q < radius[own] ** 2) | (r < near)
        owners.append(own[keep])
        cols.append(j[keep])
    owner = np.concatenate(owners) if owners else np.zeros(0, dtype=np.int64)
    col = np.concatenate(cols) if cols else np.zeros(0, dtype=np.int64)
    order = np.lexsort((col, owner))
    owner, col = owner[order], col[order]
    if stretched is not None and owner.size:
        # A near particle inside the ellipse came twice.
        first = np.ones(len(owner), dtype=bool)
        first[1:] = (owner[1:] != owner[:-1]) | (col[1:] != col[:-1])
        owner, col = owner[first], col[first]
    indptr = np.zeros(k + 1, dtype=np.int64)
    np.cumsum(np.bincount(owner, minlength=k), out=indptr[1:])
    return _Candidates(particles, indptr, col, points[col] - points[particles[owner]])


def _in_metric(
    cands: _Candidates, metric: NDArray[np.float64], radius: float, near: float
) -> _Candidates:
    """The candidates d with d^T G_I d < radius^2 or |d| < near (``metric`` G, (K or 1, d, d))."""
    owner = cands.owner
    d = cands.x
    if len(metric) == 1:
        q = np.einsum("pa,ab,pb->p", d, metric[0], d)
    else:
        q = np.einsum("pa,pab,pb->p", d, metric[owner], d)
    keep = (q < radius**2) | (np.einsum("pa,pa->p", d, d) < near**2)
    if keep.all():
        return cands
    indptr = np.zeros(len(cands.particles) + 1, dtype=np.int64)
    np.cumsum(np.bincount(owner[keep], minlength=len(cands.particles)), out=indptr[1:])
    return _Candidates(cands.particles, indptr, cands.cols[keep], d[keep])
