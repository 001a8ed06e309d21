"""The nearest simplex (segment in 2D, triangle in 3D) of a set to each of many points, with the
barycentric coordinates of the closest point on it: what :class:`Polygon` and :class:`Surface`
measure their distances with."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

BRUTE = 32
"""Up to this many simplices every point is measured against every simplex."""

CHUNK = 1 << 16
"""Points measured together (bounds the memory of the candidate pairs)."""

NEAREST = 32
"""Samples (:class:`Nearest`) whose simplices are measured first."""

WIDEST = 128
"""Samples beyond which the points not yet settled are measured against every simplex whose
line or plane is near enough."""

SAMPLING = 6.0
"""The samples of :class:`Nearest` cover every simplex to a 1/SAMPLING of the median longest
edge."""


def _dot(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.einsum("...k,...k->...", a, b)


def segment_pairs(
    x: NDArray[np.float64], a: NDArray[np.float64], b: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Barycentric coordinates (1 - t, t), (P, 2), of the closest point a + t (b - a) of each
    segment to each point: t = clip((x - a) . e / |e|^2, 0, 1), e = b - a; t is exactly 0 or 1
    where the closest point is an end."""
    e = b - a
    t = np.clip(_dot(x - a, e) / _dot(e, e), 0.0, 1.0)
    return np.stack([1.0 - t, t], axis=-1)


def triangle_pairs(
    x: NDArray[np.float64], a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Barycentric coordinates (P, 3) of the closest point of each triangle (a, b, c) to each point.

    The Voronoi regions of the triangle's vertices, edges and face (Ericson, Real-Time Collision
    Detection, 5.1.5), tested in that order: in a vertex's region the coordinates are exactly
    (1, 0, 0) (and permutations), in an edge's the opposite one is exactly 0.
    """
    ab, ac = b - a, c - a
    ap, bp, cp = x - a, x - b, x - c
    d1, d2 = _dot(ab, ap), _dot(ac, ap)
    d3, d4 = _dot(ab, bp), _dot(ac, bp)
    d5, d6 = _dot(ab, cp), _dot(ac, cp)
    vc = d1 * d4 - d3 * d2
    vb = d5 * d2 - d1 * d6
    va = d3 * d6 - d5 * d4
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        total = va + vb + vc
        v, w = vb / total, vc / total
    zero, one = np.zeros_like(d1), np.ones_like(d1)
    regions = [
        (d1 <= 0) & (d2 <= 0),
        (d3 >= 0) & (d4 <= d3),
        (vc <= 0) & (d1 >= 0) & (d3 <= 0),
        (d6 >= 0) & (d5 <= d6),
        (vb <= 0) & (d2 >= 0) & (d6 <= 0),
        (va <= 0) & (d4 >= d3) & (d5 >= d6),
    ]
    coords = [
        [one, zero, zero],
        [zero, one, zero],
        [1.0 - t_ab, t_ab, zero],
        [zero, zero, one],
        [1.0 - t_ac, zero, t_ac],
        [zero, 1.0 - t_bc, t_bc],
    ]
    face = [1.0 - v - w, v, w]
    return np.stack(
        [np.select(regions, [row[k] for row in coords], face[k]) for k in range(3)], axis=-1
    )


class Nearest:
    """The nearest of T simplices (T, d, d) to points: distance, index and barycentric coordinates.

    Up to :data:`BRUTE` simplices every point is measured against each. Beyond, each simplex is
    covered by sample points so that every point of it lies within delta of one (delta the
    median longest edge over :data:`SAMPLING`). The samples come from a KD-tree, the
    :data:`NEAREST` nearest first, then four times as many for the points not yet settled, up to
    :data:`WIDEST`. A simplex closer than the best distance so far has a sample within
    best + delta, so a point is settled once its farthest sample lies that far (or all were
    candidates); the points still open after :data:`WIDEST` are measured against every simplex
    whose line or plane passes closer than their best. A candidate is measured only where the
    distance to its line or plane, |n . (x - v_0)|, a lower bound, is below the best so far.
    """

    def __init__(self, simplices: NDArray[np.float64]) -> None:
        self.simplices = simplices
        self.count, self.dim = simplices.shape[0], simplices.shape[2]
        self._pairs = segment_pairs if self.dim == 2 else triangle_pairs
        if self.dim == 2:
            edge = simplices[:, 1] - simplices[:, 0]
            normal = np.stack([edge[:, 1], -edge[:, 0]], axis=1)
        else:
            normal = np.cross(simplices[:, 1] - simplices[:, 0], simplices[:, 2] - simplices[:, 0])
        self._normal = normal / np.linalg.norm(normal, axis=1, keepdims=True)
        self._offset = _dot(self._normal, simplices[:, 0])
        self._tree = None
        if self.count > BRUTE:
            self._samples()

    def _samples(self) -> None:
        """The covering samples (class docstring): a simplex with longest edge L is cut into m
        (2D) or m^2 (3D) similar pieces, m = ceil(L / (2 delta)) or ceil(2 L / (3 delta)), whose
        centroids are its samples: a point of a piece lies within half its length (a segment)
        or two thirds of its longest edge (a triangle) of its centroid. The pieces' samples are
        distinct points, so that k nearest samples reach as far as k points do."""
        v = self.simplices
        longest = np.linalg.norm(v - np.roll(v, 1, axis=1), axis=2).max(axis=1)
        factor = 2.0 if self.dim == 2 else 1.5
        delta = float(np.median(longest)) / SAMPLING
        m = np.maximum(1, np.ceil(longest / (factor * delta))).astype(np.int64)
        points, owner = [], []
        for size in np.unique(m):
            tris = np.flatnonzero(m == size)
            if self.dim == 2:
                w = (np.arange(size) + 0.5) / size
                bary = np.stack([1.0 - w, w], axis=1)
            else:
                i, j = np.triu_indices(size)
                up = np.stack([i + 1.0 / 3.0, j - i + 1.0 / 3.0], axis=1)
                i, j = np.triu_indices(size - 1)
                down = np.stack([i + 2.0 / 3.0, j - i + 2.0 / 3.0], axis=1)
                xi = np.concatenate([up, down]) / size
                bary = np.column_stack([1.0 - xi.sum(axis=1), xi])
            points.append(np.einsum("sk,tka->tsa", bary, v[tris]).reshape(-1, self.dim))
            owner.append(np.repeat(tris, len(bary)))
        self._owner = np.concatenate(owner)
        self._delta = float(np.max(longest / (factor * m)))
        self._tree = cKDTree(np.concatenate(points))

    def _measure(
        self, x: NDArray[np.float64], index: NDArray[np.int64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Squared distances and coordinates of pairs (x[p], simplex index[p])."""
        v = self.simplices[index]
        bary = self._pairs(x, *(v[:, k] for k in range(self.dim)))
        closest = np.einsum("pk,pka->pa", bary, v)
        diff = x - closest
        return _dot(diff, diff), bary

    def __call__(
        self, points: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
        """(distance (Q,), simplex (Q,), barycentric coordinates (Q, d)) of the nearest simplex."""
        q = len(points)
        dist2 = np.full(q, np.inf)
        index = np.zeros(q, dtype=np.int64)
        bary = np.zeros((q, self.dim))
        if self._tree is None:
            for start in range(0, q, CHUNK):
                part = slice(start, min(q, start + CHUNK))
                x = points[part]
                for t in range(self.count):
                    d2, b = self._measure(x, np.full(len(x), t))
                    closer = d2 < dist2[part]
                    dist2[part][closer] = d2[closer]
                    index[part][closer] = t
                    bary[part][closer] = b[closer]
            return np.sqrt(dist2), index, bary
        rows = np.arange(q)
        done = 0
        total = len(self._owner)
        k = min(NEAREST, total)
        while len(rows) and done < min(total, WIDEST):
            step = max(1, CHUNK * NEAREST // k)
            settled = [
                self._candidates(points, rows[start : start + step], done, k, dist2, index, bary)
                for start in range(0, len(rows), step)
            ]
            rows = rows[~np.concatenate(settled)]
            done, k = k, min(total, 4 * k)
        step = max(1, CHUNK * NEAREST // self.count)
        for start in range(0, len(rows), step):
            self._every(points, rows[start : start + step], dist2, index, bary)
        return np.sqrt(dist2), index, bary

    def _every(
        self,
        points: NDArray[np.float64],
        rows: NDArray[np.int64],
        dist2: NDArray[np.float64],
        index: NDArray[np.int64],
        bary: NDArray[np.float64],
    ) -> None:
        """Measure every simplex whose line or plane passes closer to ``points[rows]`` than the
        best distance so far (updating ``dist2``, ``index``, ``bary`` in place)."""
        x = points[rows]
        plane = np.abs(x @ self._normal.T - self._offset)
        row, new = np.nonzero(plane**2 < dist2[rows][:, None])
        if not len(row):
            return
        d2, b = self._measure(x[row], new)
        order = np.lexsort((d2, row))
        first = order[np.r_[True, row[order][1:] != row[order][:-1]]]
        better = d2[first] < dist2[rows[row[first]]]
        at = rows[row[first][better]]
        dist2[at] = d2[first][better]
        index[at] = new[first][better]
        bary[at] = b[first][better]

    def _candidates(
        self,
        points: NDArray[np.float64],
        rows: NDArray[np.int64],
        done: int,
        k: int,
        dist2: NDArray[np.float64],
        index: NDArray[np.int64],
        bary: NDArray[np.float64],
    ) -> NDArray[np.bool_]:
        """Measure the simplices of the sample neighbours ``done:k`` of ``points[rows]`` (updating
        ``dist2``, ``index``, ``bary`` in place); whether each row is settled."""
        x = points[rows]
        cdist, near = self._tree.query(x, k=k, workers=-1)
        cdist, near = cdist.reshape(len(rows), k), near.reshape(len(rows), k)
        new = np.sort(self._owner[near[:, done:]], axis=1)
        repeat = np.zeros(new.shape, dtype=bool)
        repeat[:, 1:] = new[:, 1:] == new[:, :-1]
        plane = np.abs(np.einsum("qa,qka->qk", x, self._normal[new]) - self._offset[new])
        take = ~repeat & (plane**2 < dist2[rows][:, None])
        owner = np.broadcast_to(np.arange(len(rows))[:, None], new.shape)[take]
        d2 = np.full(new.shape, np.inf)
        d2[take], b = self._measure(x[owner], new[take])
        pick = np.argmin(d2, axis=1)
        best = d2[np.arange(len(rows)), pick]
        better = best < dist2[rows]
        at = rows[better]
        dist2[at] = best[better]
        index[at] = new[better, pick[better]]
        slot = np.full(new.shape, -1)
        slot[take] = np.arange(int(take.sum()))
        bary[at] = b[slot[better, pick[better]]]
        return (cdist[:, -1] >= np.sqrt(dist2[rows]) + self._delta) | (k >= len(self._owner))
