"""The domain that a cloud's boundary particles and their normals describe (:class:`Tangents`):
the cells of a cloud read from a file, with boundary particles off its bounding box and no
domain of its own, are clipped by it."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from ._sampling import check_factors
from .base import Domain, Spacing


class Tangents(Domain):
    """The domain of boundary points x_k with outward unit normals n_k: phi(x) = n_k . (x - x_k)
    for the x_k nearest to x, the tangent plane of the nearest boundary point.

    phi vanishes at every x_k and is the distance to that plane, so near a smooth boundary
    sampled at spacing s it is the signed distance up to O(s^2 / R) (R the radius of curvature);
    the closest point of x is x - phi(x) n_k, its normal n_k. It knows no more of the boundary
    than its points: :meth:`sample_boundary` returns them, and :attr:`measure` is the one it is
    given (the cloud's volumes' sum).

    Parameters
    ----------
    points : (B, d) the boundary points, d = 2 or 3
    normals : (B, d) their outward unit normals
    measure : |Omega|, positive
    """

    def __init__(self, points: ArrayLike, normals: ArrayLike, measure: float) -> None:
        pts = np.array(points, dtype=np.float64)
        nrm = np.array(normals, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] not in (2, 3) or not len(pts):
            raise ValueError(f"points must be a non-empty (B, 2 or 3) array, got {pts.shape}")
        if nrm.shape != pts.shape:
            raise ValueError(f"normals must have the shape of points {pts.shape}, got {nrm.shape}")
        if not (np.isfinite(pts).all() and np.isfinite(nrm).all()):
            raise ValueError("points and normals must be finite")
        length = np.linalg.norm(nrm, axis=1)
        if np.abs(length - 1.0).max() > 1e-8:
            raise ValueError("normals must be unit vectors")
        if not (measure > 0 and np.isfinite(measure)):
            raise ValueError(f"measure must be positive and finite, got {measure}")
        self.dim = pts.shape[1]
        self.points, self.normals = pts, nrm
        self.lower, self.upper = pts.min(axis=0), pts.max(axis=0)
        self._measure = float(measure)
        self._tree = cKDTree(pts)

    def _nearest(self, points: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        x = self._points(points)
        _, k = self._tree.query(x)
        k = np.asarray(k, dtype=np.int64)
        return x, k

    def distance(self, points: ArrayLike) -> NDArray[np.float64]:
        x, k = self._nearest(points)
        return np.einsum("qa,qa->q", x - self.points[k], self.normals[k])

    def closest(self, points: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        x, k = self._nearest(points)
        n = self.normals[k]
        phi = np.einsum("qa,qa->q", x - self.points[k], n)
        return x - phi[:, None] * n, n.copy()

    def sample_boundary(self, spacing: Spacing) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The boundary points and their normals, whatever ``spacing``."""
        return self.points.copy(), self.normals.copy()

    @property
    def measure(self) -> float:
        return self._measure

    def scaled(self, factors: ArrayLike) -> Tangents:
        f = check_factors(factors, self.dim)
        # Normals are covectors: n -> F^-1 n, normalised.
        n = self.normals / f
        n /= np.linalg.norm(n, axis=1)[:, None]
        return Tangents(self.points * f, n, self._measure * float(np.prod(f)))
