"""An axis-aligned box (:class:`Box`), in 2D or 3D."""

from __future__ import annotations

import itertools
import math
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._sampling import check_count, check_factors, check_spacing
from .base import Domain, Facets, Spacing
from .polygon import FEATURE_TOL, Polygon


class Box(Domain):
    """The box [lower, upper] of R^2 or R^3.

    With q_k(x) = max(lower_k - x_k, x_k - upper_k) the signed distances to the slabs,
    phi(x) = |max(q, 0)| + min(max_k q_k, 0): inside, minus the distance to the nearest face;
    outside, the Euclidean distance to the box.

    Parameters
    ----------
    lower, upper : (d,) array_like, d = 2 or 3
        The corners, upper > lower on every axis.
    """

    def __init__(self, lower: ArrayLike, upper: ArrayLike) -> None:
        lo = _corner(lower, "lower")
        hi = _corner(upper, "upper")
        if lo.shape != hi.shape:
            raise ValueError(
                f"lower and upper must have the same length, got {len(lo)} and {len(hi)}"
            )
        if not (hi > lo).all():
            raise ValueError(
                f"upper must exceed lower on every axis, got lower={lo.tolist()}, "
                f"upper={hi.tolist()}"
            )
        lo.flags.writeable = False
        hi.flags.writeable = False
        self.dim = len(lo)
        self.lower = lo
        self.upper = hi

    def __repr__(self) -> str:
        return f"Box(lower={self.lower.tolist()}, upper={self.upper.tolist()})"

    @property
    def measure(self) -> float:
        """prod_k (upper_k - lower_k)."""
        return float(np.prod(self.upper - self.lower))

    def distance(self, points: ArrayLike) -> NDArray[np.float64]:
        """phi at ``points`` (Q, d), (Q,) (class docstring)."""
        x = self._points(points)
        q = np.maximum(self.lower - x, x - self.upper)
        return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)

    def closest(self, points: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Outside: x clipped to the box; inside: x moved onto its nearest face. The normal is the
        normalised sum of the outward normals of the faces the closest point lies on (to
        :data:`~anisph.core.domains.polygon.FEATURE_TOL` of the extent)."""
        x = self._points(points)
        y = np.clip(x, self.lower, self.upper)
        q = np.maximum(self.lower - x, x - self.upper)
        inside = (q <= 0).all(axis=1)
        rows = np.flatnonzero(inside)
        axis = np.argmax(q[rows], axis=1)
        high = x[rows, axis] - self.upper[axis] >= self.lower[axis] - x[rows, axis]
        y[rows, axis] = np.where(high, self.upper[axis], self.lower[axis])
        tol = FEATURE_TOL * self.extent
        normal = (y >= self.upper - tol).astype(np.float64) - (y <= self.lower + tol)
        return y, normal / np.linalg.norm(normal, axis=1, keepdims=True)

    def sample_boundary(self, spacing: Spacing) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The boundary nodes of the lattice with n_k = ceil((upper_k - lower_k) / s) equal steps
        per axis (so every edge and corner once, at most s apart); normals as
        :func:`anisph.lattice`'s: the normalised sum of the normals of the faces a node lies on.

        A callable spacing gives the graded sampling of the boundary as a polygon (2D, every edge
        at the local spacing, :meth:`Polygon.sample_boundary`) or as a triangulated surface (3D,
        :meth:`~anisph.core.domains.surface.Surface.sample_boundary`).
        """
        spacing = check_spacing(spacing)
        if callable(spacing):
            if self.dim == 2:
                lo, hi = self.lower, self.upper
                corners = [lo, [hi[0], lo[1]], hi, [lo[0], hi[1]]]
                return Polygon(corners).sample_boundary(spacing)
            from .surface import Surface

            return Surface(*self._triangulation()).sample_boundary(spacing)
        side = self.upper - self.lower
        steps = np.maximum(1, np.ceil(side / spacing - 1e-9)).astype(np.int64)
        check_count(
            2 * sum(math.prod(np.delete(steps + 1, k)) for k in range(self.dim)), "the boundary"
        )
        faces = []
        for k in range(self.dim):
            ranges = [np.arange(m + 1) for m in steps]
            for end in (0, steps[k]):
                ranges[k] = np.array([end])
                grid = np.meshgrid(*ranges, indexing="ij")
                faces.append(np.stack([g.reshape(-1) for g in grid], axis=1))
        index = np.unique(np.concatenate(faces), axis=0)
        points = self.lower + index * (side / steps)
        # Ends exactly, not by lower + n (upper - lower) / n.
        at_high = index == steps
        points = np.where(at_high, self.upper, points)
        normal = at_high.astype(np.float64) - (index == 0)
        return points, normal / np.linalg.norm(normal, axis=1, keepdims=True)

    @cached_property
    def facets(self) -> Facets:
        """2d planes +/- x_k = c: plane 2k is the face x_k = lower_k (normal -e_k), plane 2k + 1
        the face x_k = upper_k; their simplices are the face (2D, a segment) or two triangles
        (3D), ordered counter-clockwise seen from outside."""
        d = self.dim
        simplices, plane = [], []
        for k in range(d):
            for side in (0, 1):
                for simplex in self._face_simplices(k, side):
                    simplices.append(simplex)
                    plane.append(2 * k + side)
        normal = np.zeros((2 * d, d))
        for k in range(d):
            normal[2 * k, k], normal[2 * k + 1, k] = -1.0, 1.0
        offset = np.ravel([[-self.lower[k], self.upper[k]] for k in range(d)])
        return Facets(
            simplices=np.array(simplices),
            plane=np.array(plane, dtype=np.int64),
            normal=normal,
            offset=offset,
        )

    def _face_simplices(self, axis: int, side: int) -> list[NDArray[np.float64]]:
        """The face x_axis = lower/upper (side 0/1) as simplices, outward-oriented."""
        d = self.dim
        corner = np.array(self.lower, dtype=np.float64)
        others = [k for k in range(d) if k != axis]
        box = (self.lower, self.upper)
        if d == 2:
            (o,) = others
            ends = [np.empty(2), np.empty(2)]
            for e, value in zip(ends, (box[0][o], box[1][o])):
                e[axis] = box[side][axis]
                e[o] = value
            # Counter-clockwise: the outward normal is the edge direction rotated by -90 deg.
            edge = ends[1] - ends[0]
            outward = np.zeros(2)
            outward[axis] = 1.0 if side else -1.0
            if edge[1] * outward[0] - edge[0] * outward[1] < 0:
                ends.reverse()
            return [np.array(ends)]
        quad = []
        for u, v in ((0, 0), (1, 0), (1, 1), (0, 1)):
            p = corner.copy()
            p[axis] = box[side][axis]
            p[others[0]] = box[u][others[0]]
            p[others[1]] = box[v][others[1]]
            quad.append(p)
        quad = np.array(quad)
        triangles = [quad[[0, 1, 2]], quad[[0, 2, 3]]]
        outward = np.zeros(3)
        outward[axis] = 1.0 if side else -1.0
        if np.cross(quad[1] - quad[0], quad[2] - quad[0]) @ outward < 0:
            triangles = [t[::-1] for t in triangles]
        return triangles

    def _triangulation(self) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """The boundary as 8 vertices and 12 outward triangles (3D)."""
        corners = np.array(
            [
                [(self.lower, self.upper)[c][k] for k, c in enumerate(code)]
                for code in itertools.product((0, 1), repeat=3)
            ]
        )
        triangles = self.facets.simplices
        index = np.argmin(
            np.linalg.norm(triangles[:, :, None, :] - corners[None, None], axis=3), axis=2
        )
        return corners, index

    def scaled(self, factors: ArrayLike) -> Box:
        """The box [diag(``factors``) lower, diag(``factors``) upper]."""
        f = check_factors(factors, self.dim)
        return Box(self.lower * f, self.upper * f)


def _corner(value: ArrayLike, name: str) -> NDArray[np.float64]:
    try:
        corner = np.array(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be 2 or 3 numbers, got {value!r}") from None
    if corner.shape not in ((2,), (3,)) or not np.isfinite(corner).all():
        raise ValueError(f"{name} must be 2 or 3 finite numbers, got {value!r}")
    return corner.copy()
