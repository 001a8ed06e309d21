"""A domain given by a signed distance function (:class:`Implicit`), and the disc and ball
(:func:`disc`, :func:`ball`)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, depth_first_order

from ._sampling import (
    check_count,
    check_factors,
    check_spacing,
    spacing_at,
    stations,
    thin_dense,
)
from .base import Domain, Spacing
from .box import _corner

Function = Callable[[NDArray[np.float64]], NDArray[np.float64]]

LIPSCHITZ = 2.0
"""The bound on |phi(x) - phi(y)| / |x - y| that the lattice searches assume: a cell of
half-diagonal rho whose centre has |phi| > LIPSCHITZ rho holds no boundary point."""

NEWTON_STEPS = 30
"""The most Newton steps of the projection onto phi = 0 (:meth:`Implicit.closest`)."""

NEWTON_TOL = 1e-13
"""The projection stops where |phi| is below this fraction of the domain's scale (its extent or
its largest coordinate)."""

GRADIENT_STEP = 1e-6
"""The central-difference step of the gradient, in extents."""

MEASURE_CELLS = {2: 4096, 3: 256}
"""Cells per extent of the finest lattice of the estimated measure, in 2D and 3D."""

CANDIDATES = 3
"""Lattice steps per smallest spacing of the boundary sampling's lattice."""

RADIUS = 0.8
"""The boundary sampling in 3D keeps no two points closer than this many local spacings."""


class Implicit(Domain):
    """The domain phi(x) <= 0 of a signed distance ``function``.

    phi need not be the exact distance, but the lattice searches assume it changes by at most
    ``LIPSCHITZ`` times the distance moved (a distance, or a level-set function scaled like
    one). The closest point is the Newton projection x <- x - phi(x) g / |g|^2, g = grad phi
    (at most ``NEWTON_STEPS`` steps, to ``NEWTON_TOL``), the normal g / |g| there; g is
    ``gradient`` or central differences with step ``GRADIENT_STEP`` extents.

    Parameters
    ----------
    function : callable (Q, d) -> (Q,)
        phi, negative inside.
    lower, upper : (d,) array_like, d = 2 or 3
        A box containing the domain: phi >= 0 on its faces (checked on a lattice of them).
    measure : float, optional
        |Omega| when known; otherwise estimated on first use: the midpoint rule of the indicator
        smoothed over one cell, clip(1/2 - phi / h, 0, 1), on the lattice of cells refined where
        they straddle the boundary down to h = extent / ``MEASURE_CELLS``.
    gradient : callable (Q, d) -> (Q, d), optional
        grad phi.
    """

    def __init__(
        self,
        function: Function,
        lower: ArrayLike,
        upper: ArrayLike,
        measure: float | None = None,
        gradient: Callable[[NDArray[np.float64]], NDArray[np.float64]] | None = None,
    ) -> None:
        if not callable(function):
            raise TypeError(f"function must be callable, got {type(function).__name__}")
        if gradient is not None and not callable(gradient):
            raise TypeError(f"gradient must be callable or None, got {type(gradient).__name__}")
        lo, hi = _corner(lower, "lower"), _corner(upper, "upper")
        if lo.shape != hi.shape or not (hi > lo).all():
            raise ValueError(
                f"upper must exceed lower on every axis, got lower={lo.tolist()}, "
                f"upper={hi.tolist()}"
            )
        if measure is not None:
            try:
                m = float(measure)
            except (TypeError, ValueError):
                raise ValueError(f"measure must be a positive number, got {measure!r}") from None
            if not (m > 0 and math.isfinite(m)):
                raise ValueError(f"measure must be positive and finite, got {measure!r}")
            measure = m
        self.dim = len(lo)
        self.lower, self.upper = lo, hi
        self.function = function
        self.gradient = gradient
        self._measure = measure
        self._scale = max(self.extent, float(np.abs(lo).max()), float(np.abs(hi).max()))
        faces = _box_faces(lo, hi, 16)
        phi = self.distance(faces)
        if (phi < -NEWTON_TOL * self._scale).any():
            k = int(np.argmin(phi))
            raise ValueError(
                f"function is negative ({phi[k]:.3g}) at {faces[k].tolist()} on the bounding box "
                f"lower={lo.tolist()}, upper={hi.tolist()}: the box must contain the domain"
            )

    def __repr__(self) -> str:
        return f"Implicit(lower={self.lower.tolist()}, upper={self.upper.tolist()})"

    def distance(self, points: ArrayLike) -> NDArray[np.float64]:
        """phi at ``points`` (Q, d), (Q,): the function's values (ValueError naming ``function``
        unless (Q,) finite numbers)."""
        x = self._points(points)
        phi = np.asarray(self.function(x), dtype=np.float64)
        if phi.shape != (len(x),):
            raise ValueError(
                f"function must return shape ({len(x)},) for ({len(x)}, {self.dim}) points, got "
                f"{phi.shape}"
            )
        if not np.isfinite(phi).all():
            k = int(np.argmin(np.isfinite(phi)))
            raise ValueError(f"function must be finite; it is {phi[k]} at {x[k].tolist()}")
        return phi

    def grad(self, points: ArrayLike) -> NDArray[np.float64]:
        """grad phi at ``points`` (Q, d), (Q, d): ``gradient``, or central differences (class
        docstring)."""
        x = self._points(points)
        if self.gradient is not None:
            g = np.asarray(self.gradient(x), dtype=np.float64)
            if g.shape != x.shape or not np.isfinite(g).all():
                raise ValueError(
                    f"gradient must return finite values of shape {x.shape}, got {g.shape}"
                )
            return g
        h = GRADIENT_STEP * self.extent
        shifts = np.concatenate([np.eye(self.dim) * h, -np.eye(self.dim) * h])
        phi = self.distance((x[None] + shifts[:, None]).reshape(-1, self.dim))
        phi = phi.reshape(2, self.dim, len(x))
        return ((phi[0] - phi[1]) / (2.0 * h)).T

    def closest(self, points: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The Newton projection of ``points`` onto phi = 0 and g / |g| there (class docstring);
        ValueError where g vanishes or the projection does not converge."""
        x = self._points(points).copy()
        active = np.arange(len(x))
        tol = NEWTON_TOL * self._scale
        for step in range(NEWTON_STEPS + 1):
            phi = self.distance(x[active])
            moving = np.abs(phi) > tol
            active, phi = active[moving], phi[moving]
            if not len(active):
                break
            if step == NEWTON_STEPS:
                raise ValueError(
                    f"function: the projection onto phi = 0 did not converge in {NEWTON_STEPS} "
                    f"Newton steps for {len(active)} point(s); first: {x[active[0]].tolist()}"
                )
            g = self._grad_nonzero(x[active])
            x[active] -= (phi / np.einsum("qa,qa->q", g, g))[:, None] * g
        g = self._grad_nonzero(x)
        return x, g / np.linalg.norm(g, axis=1, keepdims=True)

    def _grad_nonzero(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        g = self.grad(x)
        flat = ~(np.einsum("qa,qa->q", g, g) > 0)
        if flat.any():
            raise ValueError(
                f"points: grad phi vanishes at {x[int(np.argmax(flat))].tolist()} (no unique "
                "closest boundary point)"
            )
        return g

    def sample_boundary(self, spacing: Spacing) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Points on phi = 0 about ``spacing`` apart, and g / |g| there.

        On the lattice of step h = s_min / ``CANDIDATES`` (s_min the smallest spacing):

        - 2D: the contour phi = 0 by marching squares (each crossed cell edge's point by linear
          interpolation, a saddle split by the sign at the cell's centre), chained into closed
          polylines, sampled at the local spacing or closer
          (``stations``), projected onto phi = 0
          (:meth:`closest`);
        - 3D: the nodes with |phi| < ``LIPSCHITZ`` h sqrt(3) / 2 (every boundary point has
          one within h sqrt(3) / 2), projected, then thinned so that no two lie closer than
          ``RADIUS`` local spacings (``thin_dense``,
          random order, seed 0).

        A callable's s_min is its minimum over such points, the lattice refined until they agree
        with it.
        """
        spacing = check_spacing(spacing)
        if callable(spacing):
            coarse = self.extent / 32.0
            smin = float(spacing_at(spacing, self._band(coarse, coarse)).min())
        else:
            smin = spacing
        while True:
            h = smin / CANDIDATES
            width = LIPSCHITZ * 0.5 * math.sqrt(self.dim) * h
            centres = self._band(h, width)
            if not len(centres):
                raise ValueError(
                    "function: no lattice node lies near phi = 0 (an empty domain, or phi "
                    f"steeper than {LIPSCHITZ} times the distance)"
                )
            if self.dim == 2:
                points = np.concatenate(
                    [self._along(loop, spacing) for loop in self._contours(centres, h)]
                )
            else:
                points = centres
            points, normals = self.closest(points)
            local = spacing_at(spacing, points)
            if local.min() >= 0.99 * smin:
                break
            smin = float(local.min())
        if self.dim == 2:
            return points, normals
        priority = np.random.default_rng(0).random(len(points))
        keep = thin_dense(points, RADIUS * local, priority, h)
        return points[keep], normals[keep]

    @staticmethod
    def _along(loop: NDArray[np.float64], spacing: Spacing) -> NDArray[np.float64]:
        """Points along the closed polyline ``loop`` (its first point not repeated) at the local
        spacing or closer."""
        path = np.vstack([loop, loop[:1]])
        seg_len = np.linalg.norm(np.diff(path, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg_len)])

        def curve(u: NDArray[np.float64]) -> NDArray[np.float64]:
            seg = np.clip(np.searchsorted(cum, u, side="right") - 1, 0, len(seg_len) - 1)
            f = (u - cum[seg]) / seg_len[seg]
            return path[seg] + f[:, None] * (path[seg + 1] - path[seg])

        return curve(stations(float(cum[-1]), curve, spacing)[:-1])

    def _contours(self, centres: NDArray[np.float64], h: float) -> list[NDArray[np.float64]]:
        """The closed polylines of phi = 0 through the 2D lattice cells of side ``h`` centred at
        ``centres`` (every cell that the contour crosses); ValueError where a chain breaks off
        (phi steeper than ``LIPSCHITZ``)."""
        cell = np.rint((centres - self.lower) / h - 0.5).astype(np.int64)
        span = int(cell[:, 1].max()) + 2
        corner = cell[:, None] + np.array([[0, 0], [1, 0], [1, 1], [0, 1]])
        node, inverse = np.unique(corner.reshape(-1, 2), axis=0, return_inverse=True)
        phi = self.distance(self.lower + node * h)
        inside = (phi < 0)[inverse.reshape(-1, 4)]
        cphi = phi[inverse.reshape(-1, 4)]
        # The cell's edges bottom, right, top, left: their corners and ids (2 (i span + j) for
        # the edge from node (i, j) along x, + 1 along y).
        ends = np.array([[0, 1], [1, 2], [3, 2], [0, 3]])
        base = corner[:, ends[:, 0]]
        axis = np.array([0, 1, 0, 1])
        ids = 2 * (base[..., 0] * span + base[..., 1]) + axis
        cut = inside[:, ends[:, 0]] != inside[:, ends[:, 1]]
        centre_in = self.distance(centres) < 0
        pairs = []
        two = np.flatnonzero(cut.sum(axis=1) == 2)
        first = np.argmax(cut[two], axis=1)
        second = 3 - np.argmax(cut[two][:, ::-1], axis=1)
        pairs.append(np.column_stack([ids[two, first], ids[two, second]]))
        four = np.flatnonzero(cut.sum(axis=1) == 4)
        # c0 and c2 inside with the centre inside, or c1 and c3 with it outside: the segments
        # cut off c1 (bottom-right) and c3 (top-left); else c0 (left-bottom) and c2 (right-top).
        split = inside[four, 0] == centre_in[four]
        for rows, (p, q), (u, v) in (
            (four[split], (0, 1), (2, 3)),
            (four[~split], (3, 0), (1, 2)),
        ):
            pairs.append(np.column_stack([ids[rows, p], ids[rows, q]]))
            pairs.append(np.column_stack([ids[rows, u], ids[rows, v]]))
        links = np.concatenate(pairs)
        # Each crossed edge: its point, by linear interpolation of phi along it.
        crossed = cut.reshape(-1)
        edge_ids, where = np.unique(ids.reshape(-1)[crossed], return_index=True)
        a = (corner[:, ends[:, 0]].reshape(-1, 2))[crossed][where]
        b = (corner[:, ends[:, 1]].reshape(-1, 2))[crossed][where]
        fa = cphi[:, ends[:, 0]].reshape(-1)[crossed][where]
        fb = cphi[:, ends[:, 1]].reshape(-1)[crossed][where]
        t = fa / (fa - fb)
        point = self.lower + (a + t[:, None] * (b - a)) * h
        u, v = np.searchsorted(edge_ids, links[:, 0]), np.searchsorted(edge_ids, links[:, 1])
        degree = np.bincount(np.concatenate([u, v]), minlength=len(edge_ids))
        if (degree != 2).any():
            raise ValueError(
                "function: the contour phi = 0 breaks off between lattice cells (phi steeper "
                f"than {LIPSCHITZ} times the distance, or the box too tight)"
            )
        graph = coo_matrix((np.ones(len(u)), (u, v)), shape=(len(edge_ids),) * 2).tocsr()
        count, label = connected_components(graph, directed=False)
        loops = []
        for c in range(count):
            order = depth_first_order(graph, int(np.argmax(label == c)), directed=False)[0]
            loops.append(point[order])
        return loops

    def _band(self, h: float, width: float) -> NDArray[np.float64]:
        """The centres lower + (i + 1/2) h of the lattice cells with |phi| < ``width``, found by
        refining from cells of about an eighth of the extent those that may hold such points
        (``LIPSCHITZ``)."""
        centres, size = self._root(h)
        while True:
            phi = self.distance(centres)
            if size <= h * (1 + 1e-9):
                return centres[np.abs(phi) < width]
            reach = width + LIPSCHITZ * 0.5 * math.sqrt(self.dim) * size
            centres, size = _children(centres[np.abs(phi) < reach], size)

    def _root(self, h: float) -> tuple[NDArray[np.float64], float]:
        """Cells of size h 2^L >= extent / 8 covering the box, L >= 0."""
        levels = max(0, math.ceil(math.log2(self.extent / (8.0 * h))))
        size = h * 2.0**levels
        counts = np.ceil((self.upper - self.lower) / size - 1e-9).astype(np.int64)
        check_count(float(np.prod(counts)) * 2.0**self.dim, "the lattice search")
        grid = np.meshgrid(*(np.arange(c) for c in counts), indexing="ij")
        index = np.stack([g.reshape(-1) for g in grid], axis=1)
        return self.lower + (index + 0.5) * size, size

    @property
    def measure(self) -> float:
        """|Omega|: as given, or estimated once (class docstring)."""
        if self._measure is None:
            self._measure = self._estimate_measure()
        return self._measure

    def _estimate_measure(self) -> float:
        h = self.extent / MEASURE_CELLS[self.dim]
        centres, size = self._root(h)
        total = 0.0
        while True:
            phi = self.distance(centres)
            if size <= h * (1 + 1e-9):
                total += float(np.clip(0.5 - phi / size, 0.0, 1.0).sum()) * size**self.dim
                break
            reach = LIPSCHITZ * 0.5 * math.sqrt(self.dim) * size
            total += float((phi < -reach).sum()) * size**self.dim
            centres, size = _children(centres[np.abs(phi) <= reach], size)
        if total <= 0:
            raise ValueError("function is nowhere negative in the box: the domain is empty")
        return total

    def scaled(self, factors: ArrayLike) -> Implicit:
        """The image under x -> F x, F = diag(``factors``): phi'(x) = min(F) phi(F^-1 x), which
        keeps |grad phi'| <= |grad phi|; the measure times det F."""
        f = check_factors(factors, self.dim)
        m = float(f.min())
        function, gradient = self.function, self.gradient

        def phi(x: NDArray[np.float64]) -> NDArray[np.float64]:
            return m * np.asarray(function(x / f), dtype=np.float64)

        grad = None
        if gradient is not None:

            def grad(x: NDArray[np.float64]) -> NDArray[np.float64]:
                return m * np.asarray(gradient(x / f), dtype=np.float64) / f

        measure = None if self._measure is None else self._measure * float(np.prod(f))
        return Implicit(phi, self.lower * f, self.upper * f, measure=measure, gradient=grad)


class _Disc(Implicit):
    """A disc: :class:`Implicit` with the boundary sampled along the circle."""

    def __init__(self, centre: NDArray[np.float64], radius: float) -> None:
        self.centre, self.radius = centre, radius
        super().__init__(
            _sphere_phi(centre, radius),
            centre - radius,
            centre + radius,
            measure=math.pi * radius**2,
            gradient=_sphere_grad(centre),
        )

    def __repr__(self) -> str:
        return f"disc(centre={self.centre.tolist()}, radius={self.radius})"

    def sample_boundary(self, spacing: Spacing) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Points c + R (cos(u / R), sin(u / R)) at the arclengths u of
        ``stations`` around the circle (n equal angles for a
        constant spacing); normals (cos, sin)."""
        spacing = check_spacing(spacing)
        c, r = self.centre, self.radius

        def curve(u: NDArray[np.float64]) -> NDArray[np.float64]:
            return c + r * np.column_stack([np.cos(u / r), np.sin(u / r)])

        u = stations(2.0 * math.pi * r, curve, spacing)[:-1]
        normal = np.column_stack([np.cos(u / r), np.sin(u / r)])
        return c + r * normal, normal

    def scaled(self, factors: ArrayLike) -> Implicit:
        """A disc where every factor is the same, else :meth:`Implicit.scaled` (an ellipse)."""
        f = check_factors(factors, 2)
        if f[0] == f[1]:
            return _Disc(self.centre * f, self.radius * float(f[0]))
        return super().scaled(f)


def _sphere_phi(centre: NDArray[np.float64], radius: float) -> Function:
    def phi(x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.linalg.norm(x - centre, axis=1) - radius

    return phi


def _sphere_grad(centre: NDArray[np.float64]) -> Function:
    def grad(x: NDArray[np.float64]) -> NDArray[np.float64]:
        r = x - centre
        length = np.linalg.norm(r, axis=1, keepdims=True)
        return np.divide(r, length, out=np.zeros_like(r), where=length > 0)

    return grad


def _sphere_args(centre: ArrayLike, radius: float, dim: int) -> tuple[NDArray[np.float64], float]:
    c = _corner(centre, "centre")
    if c.shape != (dim,):
        raise ValueError(f"centre must be {dim} numbers, got {np.asarray(centre).tolist()}")
    try:
        r = float(radius)
    except (TypeError, ValueError):
        raise ValueError(f"radius must be a positive number, got {radius!r}") from None
    if not (r > 0 and math.isfinite(r)):
        raise ValueError(f"radius must be positive and finite, got {radius!r}")
    return c, r


def disc(centre: ArrayLike, radius: float) -> Implicit:
    """The disc |x - c| <= R: phi = |x - c| - R (exact), |Omega| = pi R^2, the boundary sampled
    along the circle."""
    c, r = _sphere_args(centre, radius, 2)
    return _Disc(c, r)


def ball(centre: ArrayLike, radius: float) -> Implicit:
    """The ball |x - c| <= R in 3D: phi = |x - c| - R (exact), |Omega| = 4/3 pi R^3."""
    c, r = _sphere_args(centre, radius, 3)
    return Implicit(
        _sphere_phi(c, r),
        c - r,
        c + r,
        measure=4.0 / 3.0 * math.pi * r**3,
        gradient=_sphere_grad(c),
    )


def _children(centres: NDArray[np.float64], size: float) -> tuple[NDArray[np.float64], float]:
    """The 2^d halves of cells of side ``size`` at ``centres``."""
    d = centres.shape[1]
    corners = np.stack(np.meshgrid(*([[-0.25, 0.25]] * d), indexing="ij"), axis=-1).reshape(-1, d)
    check_count(float(len(centres)) * len(corners), "the lattice search")
    return (centres[:, None] + corners[None] * size).reshape(-1, d), 0.5 * size


def _box_faces(
    lower: NDArray[np.float64], upper: NDArray[np.float64], n: int
) -> NDArray[np.float64]:
    """A lattice of (n + 1)^(d - 1) points on each face of the box."""
    d = len(lower)
    out = []
    for k in range(d):
        for end in (lower[k], upper[k]):
            axes = [np.linspace(lower[a], upper[a], n + 1) for a in range(d)]
            axes[k] = np.array([end])
            grid = np.meshgrid(*axes, indexing="ij")
            out.append(np.stack([g.reshape(-1) for g in grid], axis=1))
    return np.concatenate(out)
