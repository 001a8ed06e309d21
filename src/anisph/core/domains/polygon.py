"""A simple polygon (:class:`Polygon`): exact signed distance, closest points, facets, boundary
sampling."""

from __future__ import annotations

from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from ._nearest import Nearest
from ._planes import group_planes
from ._sampling import check_count, check_factors, check_spacing, stations
from .base import Domain, Facets, Spacing

FEATURE_TOL = 1e-12
"""A closest point within this fraction of the extent of a vertex is that vertex (its normal is
the vertex's)."""


def _cross(u: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64]:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


class Polygon(Domain):
    """A simple polygon with vertices v_0, ..., v_(n-1) (either orientation; stored
    counter-clockwise) and edges e_i = [v_i, v_(i+1)].

    phi(x) = +/- min_i dist(x, e_i): the distance to the nearest edge, with the sign of
    (x - y) . m at the closest point y, m the edge's outward normal (rotated edge direction) in
    its interior and the sum of the two edges' normals at a vertex (a pseudo-normal: exact for a
    simple polygon). The outward normal at a vertex is that sum, normalised.

    Parameters
    ----------
    vertices : (n, 2) array_like, n >= 3
        Distinct vertices of a polygon with a positive area whose edges meet only at their shared
        ends (ValueError otherwise).
    """

    def __init__(self, vertices: ArrayLike) -> None:
        try:
            v = np.array(vertices, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(
                f"vertices must be an (n, 2) array of numbers, got {vertices!r}"
            ) from None
        if v.ndim != 2 or v.shape[1] != 2:
            raise ValueError(f"vertices must be an (n, 2) array, got shape {v.shape}")
        if len(v) < 3:
            raise ValueError(f"vertices: a polygon needs at least 3 vertices, got {len(v)}")
        if not np.isfinite(v).all():
            raise ValueError("vertices must be finite")
        unique, inverse, counts = np.unique(v, axis=0, return_inverse=True, return_counts=True)
        if len(unique) < len(v):
            k = np.flatnonzero(counts[inverse.reshape(-1)] > 1)[:2]
            raise ValueError(
                f"vertices: vertices {k[0]} and {k[1]} are both {v[k[0]].tolist()} (repeated)"
            )
        w = np.roll(v, -1, axis=0)
        area = 0.5 * float(np.sum(_cross(v, w)))
        extent = float(np.max(v.max(axis=0) - v.min(axis=0)))
        if abs(area) <= 1e-14 * extent**2:
            raise ValueError("vertices: the polygon has zero area (collinear vertices)")
        if area < 0:
            v = v[::-1].copy()
        _check_simple(v)
        v.flags.writeable = False
        self.vertices: NDArray[np.float64] = v
        self.dim = 2
        self.lower = v.min(axis=0)
        self.upper = v.max(axis=0)
        self._area = abs(area)
        self._a, self._b = v, np.roll(v, -1, axis=0)
        edge = self._b - self._a
        self._length = np.linalg.norm(edge, axis=1)
        self._edge_normal = _unit(np.stack([edge[:, 1], -edge[:, 0]], axis=1))
        pseudo = self._edge_normal + np.roll(self._edge_normal, 1, axis=0)
        self._vertex_pseudo = pseudo
        self._vertex_normal = _unit(pseudo)
        self._nearest = Nearest(np.stack([self._a, self._b], axis=1))

    def __repr__(self) -> str:
        return f"Polygon({len(self.vertices)} vertices, area={self._area:.6g})"

    @property
    def measure(self) -> float:
        """The area, by the shoelace formula 1/2 sum_i v_i x v_(i+1)."""
        return self._area

    def _nearest_point(
        self, x: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
        dist, edge, bary = self._nearest(x)
        closest = bary[:, :1] * self._a[edge] + bary[:, 1:] * self._b[edge]
        return dist, closest, edge, bary[:, 1]

    def distance(self, points: ArrayLike) -> NDArray[np.float64]:
        """phi at ``points`` (Q, 2), (Q,) (class docstring)."""
        x = self._points(points)
        dist, closest, edge, t = self._nearest_point(x)
        n = len(self.vertices)
        pseudo = np.where(
            (t == 0.0)[:, None],
            self._vertex_pseudo[edge],
            np.where(
                (t == 1.0)[:, None], self._vertex_pseudo[(edge + 1) % n], self._edge_normal[edge]
            ),
        )
        outside = np.einsum("qa,qa->q", x - closest, pseudo) > 0
        return np.where(outside, dist, -dist)

    def closest(self, points: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The nearest point of the nearest edge, and the edge's outward normal there (a vertex's:
        the normalised sum of its two edges' normals, within ``FEATURE_TOL`` of it)."""
        x = self._points(points)
        _, closest, edge, t = self._nearest_point(x)
        n = len(self.vertices)
        tol = FEATURE_TOL * self.extent
        along = t * self._length[edge]
        at_start = along <= tol
        at_end = self._length[edge] - along <= tol
        normal = self._edge_normal[edge]
        normal[at_start] = self._vertex_normal[edge[at_start]]
        normal[at_end] = self._vertex_normal[(edge[at_end] + 1) % n]
        closest[at_start] = self._a[edge[at_start]]
        closest[at_end] = self._b[edge[at_end]]
        return closest, normal

    def sample_boundary(self, spacing: Spacing) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Every vertex, and points along each edge at the local spacing or closer
        (``stations``); normals: the vertex normals and the
        edges' normals."""
        spacing = check_spacing(spacing)
        if not callable(spacing):
            check_count(float(np.sum(np.ceil(self._length / spacing))), "the boundary")
        points, normals = [], []
        for a, b, length, normal, corner in zip(
            self._a, self._b, self._length, self._edge_normal, self._vertex_normal
        ):
            direction = (b - a) / length

            def curve(u: NDArray[np.float64], a=a, direction=direction) -> NDArray[np.float64]:
                return a + u[:, None] * direction

            u = stations(float(length), curve, spacing)[:-1]
            along = curve(u)
            along[0] = a
            points.append(along)
            nrm = np.tile(normal, (len(u), 1))
            nrm[0] = corner
            normals.append(nrm)
        return np.concatenate(points), np.concatenate(normals)

    @cached_property
    def facets(self) -> Facets:
        """The edges as segments, on one plane per line: collinear edges with the same outward
        normal (adjacent or not) share their plane."""
        return group_planes(np.stack([self._a, self._b], axis=1), self._edge_normal, self.extent)

    def scaled(self, factors: ArrayLike) -> Polygon:
        """The polygon with vertices diag(``factors``) v_i."""
        return Polygon(self.vertices * check_factors(factors, 2))


def _check_simple(v: NDArray[np.float64]) -> None:
    """ValueError unless the closed polyline ``v`` (counter-clockwise) is simple: no two edges
    meet except adjacent ones at their shared vertex (an adjacent pair doubling back on itself
    overlaps)."""
    n = len(v)
    a, b = v, np.roll(v, -1, axis=0)
    e = b - a
    following = np.roll(e, -1, axis=0)
    back = (_cross(e, following) == 0) & (np.einsum("ia,ia->i", e, following) < 0)
    if back.any():
        k = int(np.argmax(back))
        raise ValueError(
            f"vertices: the polygon self-intersects (edges {k} and {(k + 1) % n} overlap at "
            f"vertex {(k + 1) % n})"
        )
    if n == 3:
        return
    length = np.linalg.norm(e, axis=1)
    pairs = cKDTree(0.5 * (a + b)).query_pairs(float(length.max()), output_type="ndarray")
    i, j = pairs.min(axis=1), pairs.max(axis=1)
    apart = (j - i != 1) & ~((i == 0) & (j == n - 1))
    i, j = i[apart], j[apart]
    o1 = _cross(e[i], a[j] - a[i])
    o2 = _cross(e[i], b[j] - a[i])
    o3 = _cross(e[j], a[i] - a[j])
    o4 = _cross(e[j], b[i] - a[j])

    def on(
        p: NDArray[np.float64], s: NDArray[np.int64], o: NDArray[np.float64]
    ) -> NDArray[np.bool_]:
        lo = np.minimum(a[s], b[s])
        hi = np.maximum(a[s], b[s])
        return (o == 0) & (p >= lo).all(axis=1) & (p <= hi).all(axis=1)

    meet = ((o1 * o2 < 0) & (o3 * o4 < 0)) | on(a[j], i, o1) | on(b[j], i, o2)
    meet |= on(a[i], j, o3) | on(b[i], j, o4)
    if meet.any():
        k = int(np.argmax(meet))
        raise ValueError(f"vertices: the polygon self-intersects (edges {i[k]} and {j[k]} meet)")
