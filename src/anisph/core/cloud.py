"""Particle clouds and their generators (lattice, jitter, smooth map).

A :class:`ParticleCloud` is immutable: points (N, d), volumes (N,), a boundary mask, outward unit
normals of the boundary particles and the mean spacing ``dx`` (h = eta dx everywhere in anisph).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import Delaunay, QhullError, cKDTree

from .blocks import pair_blocks
from .cells import CellFaces
from .compiled.shapes import kernel_code
from .compiled.shepard import cell_shepard_sums, shepard_sums
from .domains import Domain
from .kernels import Kernel, get_kernel

DEFAULT_ETA = 2.0
"""Default h / dx; also the smoothing length of Shepard volumes (theory §6, §9)."""

VORONOI_REACH = 3.0
"""Particles within this many spacings of a box face are mirrored across it by
:func:`voronoi_volumes` (every particle, where that leaves a cell open)."""

BOX_TOLERANCE = 1e-9
"""A particle within this fraction of the box's extent of a face lies on it; Voronoi volumes must
sum to the box's volume to this fraction."""

FLAT_SIMPLEX = 1e-12
"""Delaunay simplices below this fraction of spacing^d are flat (round-off of co-spherical
points) and bound no cell."""

VORONOI_JOGGLE = 1e-7
"""Random offset (in spacings, fixed seed) of the 3D points that Qhull triangulates: the face
particles of a jittered lattice lie on a lattice, whose co-sphericity doubles Qhull's time. The
cells are computed from the exact points on that triangulation."""


def _readonly(a: NDArray[Any]) -> NDArray[Any]:
    a.flags.writeable = False
    return a


class ParticleCloud:
    """An immutable set of particles.

    Parameters
    ----------
    points : (N, d) array_like, d in 1..3
        Particle positions (float64, finite, pairwise distinct).
    volumes : (N,) array_like, optional
        Particle volumes V_I > 0. ``None`` gives Shepard volumes V_I = 1 / sum_J W_IJ
        (J = I included) with the cubic kernel at h = 2.0 dx (theory §6), computed when
        :attr:`volumes` is first read (a pair search of its own: never when volumes are given).
    boundary : (N,) bool array_like, optional
        True for particles on the domain boundary (Dirichlet/Neumann rows). Default: none.
    spacing : float, optional
        Mean particle spacing dx. ``None``: mean(V)^(1/d) if volumes are given, else the
        bounding-box volume per particle to the power 1/d (median nearest-neighbour distance for
        a flat cloud).
    normals : (N, d) array_like, optional
        Outward unit normals of boundary particles (rows of interior particles are ignored and
        stored as zeros).
    fields : mapping of name -> (N, ...) array, optional
        Extra per-particle data carried with the cloud (for instance read from a file).
    scale : (d,) array_like of positive floats, optional
        The length unit of each axis for the kernels. The schemes work on the reference cloud
        r' = S^-1 r, S = diag(scale) (:meth:`reference`): its pairs, its smoothing length
        h = eta dx' and its SPH sums; :func:`anisph.solve` transforms the equation exactly
        (theory §11). A grid of 20 x 10 x 2 ft cells has scale (20, 10, 2): every cell is a unit
        cube to the kernels, which an isotropic kernel needs on such cells. ``None``: the
        identity (the cloud is its own reference).
    cells : CellFaces, optional
        The faces between the cells the particles stand for, when they come from a grid
        (:mod:`anisph.core.cells`): the conservative scheme then takes them instead of Voronoi
        cells, and ``volumes`` should be the cells' volumes.
    domain : Domain, optional
        The domain the particles fill (:mod:`anisph.core.domains`, :func:`anisph.fill`): the
        cell schemes clip their cells by its boundary. ``None``: the cloud's bounding box, where
        every boundary particle lies on it.
    """

    __slots__ = (
        "_points",
        "_volumes",
        "_boundary",
        "_normals",
        "_spacing",
        "_fields",
        "_scale",
        "_cells",
        "_domain",
        "_reference",
        "volume_method",
    )

    def __init__(
        self,
        points: ArrayLike,
        volumes: ArrayLike | None = None,
        boundary: ArrayLike | None = None,
        spacing: float | None = None,
        normals: ArrayLike | None = None,
        fields: Mapping[str, ArrayLike] | None = None,
        scale: ArrayLike | None = None,
        cells: CellFaces | None = None,
        domain: Domain | None = None,
    ) -> None:
        pts = _validate_points(points)
        n, dim = pts.shape
        object.__setattr__(self, "_points", _readonly(pts))

        if boundary is None:
            bnd = np.zeros(n, dtype=bool)
        else:
            bnd = np.asarray(boundary)
            if bnd.shape != (n,):
                raise ValueError(f"boundary must have shape ({n},), got {bnd.shape}")
            if bnd.dtype != bool:
                if not np.isin(bnd, (0, 1)).all():
                    raise ValueError("boundary must be a boolean mask (or 0/1 values)")
                bnd = bnd.astype(bool)
            bnd = bnd.copy()
        object.__setattr__(self, "_boundary", _readonly(bnd))

        object.__setattr__(
            self,
            "_normals",
            None if normals is None else _readonly(_validate_normals(normals, bnd, dim)),
        )

        if volumes is not None:
            vol = np.array(volumes, dtype=np.float64)
            if vol.shape != (n,):
                raise ValueError(f"volumes must have shape ({n},), got {vol.shape}")
            if not np.isfinite(vol).all():
                raise ValueError(
                    f"volumes must be finite; particle {int(np.argmin(np.isfinite(vol)))} is not"
                )
            if (vol <= 0).any():
                k = int(np.argmax(vol <= 0))
                raise ValueError(f"volumes must be positive; particle {k} has volume {vol[k]}")
        else:
            vol = None

        if spacing is None:
            dx = float(np.mean(vol)) ** (1.0 / dim) if vol is not None else _estimate_spacing(pts)
        else:
            dx = float(spacing)
            if not (dx > 0 and math.isfinite(dx)):
                raise ValueError(f"spacing must be positive and finite, got {spacing}")
        object.__setattr__(self, "_spacing", dx)

        method = f"shepard(eta={DEFAULT_ETA}, cubic)" if vol is None else "given"
        object.__setattr__(self, "_volumes", None if vol is None else _readonly(vol))
        object.__setattr__(self, "volume_method", method)

        flds: dict[str, NDArray[Any]] = {}
        for name, value in (fields or {}).items():
            arr = np.array(value)
            if arr.ndim == 0 or arr.shape[0] != n:
                raise ValueError(f"fields[{name!r}] must have {n} rows, got shape {arr.shape}")
            flds[str(name)] = _readonly(arr)
        object.__setattr__(self, "_fields", flds)
        object.__setattr__(self, "_scale", None if scale is None else _validate_scale(scale, dim))
        if cells is not None:
            if not isinstance(cells, CellFaces):
                raise TypeError(f"cells must be a CellFaces, got {type(cells).__name__}")
            cells.check(n, dim)
            if scale is not None:
                # The two-point flux is not invariant under a stretch: the cells' faces fix the
                # frame.
                raise ValueError("a cloud with cells takes no scale (the faces fix the frame)")
        object.__setattr__(self, "_cells", cells)
        if domain is not None:
            if not isinstance(domain, Domain):
                raise TypeError(f"domain must be a Domain, got {type(domain).__name__}")
            if domain.dim != dim:
                raise ValueError(f"domain: it is {domain.dim}D, the points are {dim}D")
        object.__setattr__(self, "_domain", domain)
        object.__setattr__(self, "_reference", None)

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError("ParticleCloud is immutable; build a new one")

    def __repr__(self) -> str:
        return (
            f"ParticleCloud(n={self.n}, dim={self.dim}, boundary={int(self.boundary.sum())}, "
            f"spacing={self.spacing:.4g}, volumes={self.volume_method})"
        )

    @property
    def points(self) -> NDArray[np.float64]:
        return self._points

    @property
    def volumes(self) -> NDArray[np.float64]:
        """V_I, (N,): as given, or Shepard volumes computed on first use (see the class
        docstring)."""
        if self._volumes is None:
            if self._scale is None:
                vol = shepard_volumes(self._points, self._spacing * DEFAULT_ETA, "cubic")
            else:
                vol = self.reference().volumes * float(np.prod(self._scale))
            object.__setattr__(self, "_volumes", _readonly(vol))
        return self._volumes

    @property
    def boundary(self) -> NDArray[np.bool_]:
        return self._boundary

    @property
    def normals(self) -> NDArray[np.float64] | None:
        return self._normals

    @property
    def spacing(self) -> float:
        return self._spacing

    @property
    def fields(self) -> Mapping[str, NDArray[Any]]:
        return dict(self._fields)

    @property
    def cells(self) -> CellFaces | None:
        """The grid faces between the particles' cells (:class:`~anisph.core.cells.CellFaces`),
        or None: a cloud without cells (the conservative scheme then builds Voronoi cells)."""
        return self._cells

    @property
    def domain(self) -> Domain | None:
        """The domain the particles fill, or None (see the class docstring)."""
        return self._domain

    @property
    def scale(self) -> NDArray[np.float64] | None:
        """The axis length units S of the kernels, (d,), or None (see the class docstring)."""
        return self._scale

    def reference(self) -> ParticleCloud:
        """The cloud the kernels see: points S^-1 r, volumes V / det S, spacing dx / (det S)^(1/d),
        unit normals along S n, the same boundary and fields, the domain scaled by S^-1, no scale;
        the cloud itself when it has no scale.

        Built once and kept (a :class:`~anisph.Geometry` of a scaled cloud is built on it). A
        field ``"area"`` (boundary areas, see :func:`anisph.system.neumann.conservative_rows`)
        becomes A |S n| / det S.
        Normals are covectors: a face with normal n in physical space has normal S n / |S n| in
        the reference frame.
        """
        if self._scale is None:
            return self
        if self._reference is None:
            s = self._scale
            normals = None
            if self._normals is not None:
                normals = self._normals * s
                length = np.linalg.norm(normals, axis=1)
                normals[self._boundary] /= length[self._boundary, None]
            det = float(np.prod(s))
            volumes = None if self._volumes is None else self._volumes / det
            fields = dict(self._fields)
            if "area" in fields and normals is not None:
                # A boundary area transforms as A' = A |S n| / det S.
                stretch = np.linalg.norm(self._normals * s, axis=1)
                fields["area"] = np.where(self._boundary, fields["area"] * stretch / det, 0.0)
            ref = ParticleCloud(
                self._points / s,
                volumes=volumes,
                boundary=self._boundary,
                spacing=self._spacing / det ** (1.0 / self.dim),
                normals=normals,
                fields=fields,
                domain=None if self._domain is None else self._domain.scaled(1.0 / s),
            )
            object.__setattr__(self, "_reference", ref)
        return self._reference

    @property
    def n(self) -> int:
        return self._points.shape[0]

    @property
    def dim(self) -> int:
        return self._points.shape[1]

    @property
    def interior(self) -> NDArray[np.bool_]:
        return ~self._boundary

    def __len__(self) -> int:
        return self.n

    def replace(self, **changes: Any) -> ParticleCloud:
        """A new cloud with some attributes replaced (``points``, ``volumes``, ``boundary``,
        ...)."""
        args = {
            "points": self._points,
            "volumes": self._volumes,
            "boundary": self._boundary,
            "spacing": self._spacing,
            "normals": self._normals,
            "fields": self._fields,
            "scale": self._scale,
            "cells": self._cells,
            "domain": self._domain,
        }
        unknown = set(changes) - set(args)
        if unknown:
            raise TypeError(f"replace() got unknown attributes {sorted(unknown)}")
        args.update(changes)
        return ParticleCloud(**args)

    def spatially_sorted(self) -> tuple[ParticleCloud, NDArray[np.int64]]:
        """The same particles in raster order, and ``order``: particle k of the new cloud is
        particle ``order[k]``.

        See :func:`spatial_order`. Per-particle data of the old order map with ``values[order]``;
        results on the new cloud map back with ``result[np.argsort(order)]``.
        """
        order = spatial_order(self._points, self._spacing)
        normals = None if self._normals is None else self._normals[order]
        volumes = None if self._volumes is None else self._volumes[order]
        new = ParticleCloud(
            self._points[order],
            volumes=volumes,
            boundary=self._boundary[order],
            spacing=self._spacing,
            normals=normals,
            fields={k: v[order] for k, v in self._fields.items()},
            scale=self._scale,
            cells=None if self._cells is None else self._cells.renumbered(order),
            domain=self._domain,
        )
        object.__setattr__(new, "volume_method", self.volume_method)
        return new, order

    def with_shepard_volumes(
        self, eta: float = DEFAULT_ETA, kernel: str | Kernel = "cubic"
    ) -> ParticleCloud:
        """The same cloud with V_I = 1 / sum_J W_IJ (J = I included) at h = eta dx (of the
        reference cloud, times det S, when the cloud has a scale)."""
        ref = self.reference()
        vol = shepard_volumes(ref.points, eta * ref.spacing, kernel)
        if self._scale is not None:
            vol *= float(np.prod(self._scale))
        new = self.replace(volumes=vol)
        name = kernel if isinstance(kernel, str) else kernel.name
        object.__setattr__(new, "volume_method", f"shepard(eta={eta}, {name})")
        return new

    def with_voronoi_volumes(
        self, lower: ArrayLike | None = None, upper: ArrayLike | None = None
    ) -> ParticleCloud:
        """The same cloud with V_I = the volume of I's Voronoi cell clipped to the box [lower,
        upper] (default: the points' bounding box), :func:`voronoi_volumes`.

        A cloud with a scale gets the cells of its reference cloud (the kernels' frame) times
        det S, as :meth:`with_shepard_volumes` does.
        """
        ref = self.reference()
        s = np.ones(self.dim) if self._scale is None else self._scale
        corners = [
            None if c is None else _box_corner(c, self.dim, name) / s
            for c, name in ((lower, "lower"), (upper, "upper"))
        ]
        vol = voronoi_volumes(ref.points, *corners)
        if self._scale is not None:
            vol *= float(np.prod(self._scale))
        new = self.replace(volumes=vol)
        object.__setattr__(new, "volume_method", "voronoi")
        return new


def spatial_order(points: ArrayLike, spacing: float) -> NDArray[np.int64]:
    """Raster order: sort by rows of width ``spacing`` along the first axis, then the next, then by
    the last coordinate.

    The order of :func:`lattice`: neighbours within 2h are then a few rows apart in index, which
    the sparse kernels and the matrix-free product rely on for cache reuse (a shuffled cloud of a
    million particles solves several times slower: benchmarks/README.md, "Spatial order").
    """
    pts = np.asarray(points, dtype=np.float64)
    spacing = float(spacing)
    if not (spacing > 0 and np.isfinite(spacing)):
        raise ValueError(f"spacing must be positive and finite, got {spacing}")
    low = pts.min(axis=0)
    # np.lexsort sorts by its last key first: the first axis is the slowest.
    rows = [np.floor((pts[:, a] - low[a]) / spacing + 0.5) for a in range(pts.shape[1] - 2, -1, -1)]
    return np.lexsort([pts[:, -1]] + rows).astype(np.int64)


def _validate_points(points: ArrayLike) -> NDArray[np.float64]:
    try:
        pts = np.array(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"points must be a numeric (N, d) array: {exc}") from None
    if pts.ndim == 1 and pts.size:
        pts = pts[:, None]
    if pts.ndim != 2:
        raise ValueError(f"points must be an (N, d) array, got shape {pts.shape}")
    if pts.shape[0] == 0:
        raise ValueError("points: the cloud is empty")
    if pts.shape[1] not in (1, 2, 3):
        raise ValueError(f"points must have d = 1, 2 or 3 columns, got {pts.shape[1]}")
    bad = ~np.isfinite(pts).all(axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        raise ValueError(f"points must be finite; particle {k} is {pts[k].tolist()}")
    if pts.shape[0] > 1:
        order = np.lexsort(pts.T[::-1])
        srt = pts[order]
        same = (srt[1:] == srt[:-1]).all(axis=1)
        if same.any():
            k = int(np.argmax(same))
            a, b = sorted((int(order[k]), int(order[k + 1])))
            raise ValueError(f"points: particles {a} and {b} are duplicates at {pts[a].tolist()}")
    return pts


def _validate_normals(
    normals: ArrayLike, boundary: NDArray[np.bool_], dim: int
) -> NDArray[np.float64]:
    nrm = np.array(normals, dtype=np.float64)
    n = boundary.shape[0]
    if nrm.shape != (n, dim):
        raise ValueError(f"normals must have shape ({n}, {dim}), got {nrm.shape}")
    nrm[~boundary] = 0.0
    nb = nrm[boundary]
    if not np.isfinite(nb).all():
        raise ValueError("normals of boundary particles must be finite")
    length = np.linalg.norm(nb, axis=1)
    if nb.size and np.abs(length - 1.0).max() > 1e-8:
        k = int(np.flatnonzero(boundary)[np.argmax(np.abs(length - 1.0))])
        raise ValueError(
            f"normals must be unit vectors; boundary particle {k} has |n| = "
            f"{np.linalg.norm(nrm[k]):.6g}"
        )
    return nrm


def _validate_scale(scale: ArrayLike, dim: int) -> NDArray[np.float64]:
    try:
        s = np.array(scale, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise TypeError(f"scale must be {dim} positive numbers, got {scale!r}") from None
    if s.shape != (dim,) or not (np.isfinite(s).all() and (s > 0).all()):
        raise ValueError(f"scale must be {dim} positive finite numbers, got {np.asarray(scale)}")
    return _readonly(s)


def _estimate_spacing(pts: NDArray[np.float64]) -> float:
    n, dim = pts.shape
    if n == 1:
        raise ValueError("spacing cannot be estimated for a single particle; pass spacing=")
    extent = pts.max(axis=0) - pts.min(axis=0)
    if (extent > 0).all():
        return float(np.prod(extent) / n) ** (1.0 / dim)
    dist, _ = cKDTree(pts).query(pts, k=2)
    return float(np.median(dist[:, 1]))


def shepard_volumes(
    points: ArrayLike, h: float, kernel: str | Kernel = "cubic"
) -> NDArray[np.float64]:
    """Shepard volumes: V_I = 1 / sum_J W(r_IJ, h), the sum including J = I.

    With the compiled kernels and a built-in kernel, a cell list of side 2h
    (:func:`anisph.core.compiled.shepard.cell_shepard_sums`: no pair list at all) where its grid
    is not much larger than the cloud; else one tree query of the unordered pairs within 2h, W
    summed over them onto both ends (compiled, :func:`anisph.core.compiled.shepard.shepard_sums`,
    or numpy), without an ordered pair list.

    Parameters
    ----------
    points : (N, d) array
    h : float
        Smoothing length (support 2h).
    kernel : kernel name or instance
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[0] == 0:
        raise ValueError(f"points must be a non-empty (N, d) array, got shape {pts.shape}")
    ker = get_kernel(kernel, pts.shape[1])
    h = float(h)
    if not (h > 0 and math.isfinite(h)):
        raise ValueError(f"h (smoothing length) must be positive and finite, got {h}")
    n = pts.shape[0]
    code = kernel_code(ker)
    if code is not None:
        cells = cell_shepard_sums(pts, h, code, ker.sigma / h ** pts.shape[1], ker.support)
        if cells is not None:
            total, a, b = cells
            if a >= 0:
                a, b = sorted((a, b))
                raise ValueError(f"points: particles {a} and {b} coincide at {pts[a].tolist()}")
            return 1.0 / (total + float(ker.value(0.0, h)))
    half = cKDTree(pts).query_pairs(ker.support * h, output_type="ndarray")
    if code is not None:
        total, zero = shepard_sums(half, pts, h, code, ker.sigma / h ** pts.shape[1])
    else:
        w = np.empty(len(half))
        zero = -1
        for blk in pair_blocks(len(half)):
            r = np.linalg.norm(pts[half[blk, 1]] - pts[half[blk, 0]], axis=1)
            if zero < 0 and (r == 0.0).any():
                zero = blk.start + int(np.argmax(r == 0.0))
            w[blk] = ker.value(r, h)
        # Not in place: bincount of an empty pair list returns int64.
        total = np.bincount(half[:, 0], weights=w, minlength=n) + np.bincount(
            half[:, 1], weights=w, minlength=n
        )
    if zero >= 0:
        a, b = sorted(int(k) for k in half[zero])
        raise ValueError(f"points: particles {a} and {b} coincide at {pts[a].tolist()}")
    return 1.0 / (total + float(ker.value(0.0, h)))


def voronoi_volumes(
    points: ArrayLike, lower: ArrayLike | None = None, upper: ArrayLike | None = None
) -> NDArray[np.float64]:
    """Volumes of the Voronoi cells clipped to the box [lower, upper]: V_I = |{x in box : |x - r_I|
    <= |x - r_J| for every J}|, which sum to the box's volume.

    Unlike Shepard volumes, they follow each particle's own share of the domain: on a jittered
    cloud Shepard volumes differ from these by an amount that does not shrink under refinement,
    and the kernel sums of the schemes carry that error (theory §6).

    The cells come from the Delaunay triangulation of the points and their mirror images: the
    particles within :data:`VORONOI_REACH` spacings of a face are reflected across it, and across
    every edge and corner they are that near to (the compositions), so that the diagram is
    symmetric about each face near it (in 3D Qhull triangulates them moved by
    :data:`VORONOI_JOGGLE`; the cells are those of the exact points). A cell is the union of the
    pyramids on its faces (apex the particle, height |r_IJ| / 2), each face's area summed over the
    simplices around the edge IJ. A particle off the faces has its whole cell in the box (its own
    images cut it off); one on k faces keeps 2^-k of its cell (the symmetry). Where a cell stays
    open or the volumes miss the box's, every particle is mirrored. In 1D the cells are the
    intervals between midpoints.

    Parameters
    ----------
    points : (N, d) array, d in 1..3, pairwise distinct
    lower, upper : the box's corners, d values each (default: the points' bounding box)

    Raises
    ------
    ValueError
        For a point outside the box, a degenerate set (all points on one face, fewer than d + 1
        in general position with their images) or duplicates.
    """
    pts = _validate_points(points)
    n, d = pts.shape
    lo = pts.min(axis=0) if lower is None else _box_corner(lower, d, "lower")
    hi = pts.max(axis=0) if upper is None else _box_corner(upper, d, "upper")
    extent = hi - lo
    if not (extent > 0).all():
        raise ValueError(
            f"upper must exceed lower on every axis (a box with volume), got lower={lo.tolist()}, "
            f"upper={hi.tolist()}"
        )
    tol = BOX_TOLERANCE * float(extent.max())
    outside = ((pts < lo - tol) | (pts > hi + tol)).any(axis=1)
    if outside.any():
        k = int(np.argmax(outside))
        raise ValueError(
            f"points: {int(outside.sum())} particle(s) lie outside the box lower={lo.tolist()}, "
            f"upper={hi.tolist()}; first: particle {k} at {pts[k].tolist()}"
        )
    if d == 1:
        order = np.argsort(pts[:, 0])
        x = pts[order, 0]
        ends = np.concatenate([lo, 0.5 * (x[1:] + x[:-1]), hi])
        vol = np.empty(n)
        vol[order] = np.diff(ends)
        return vol
    box = float(np.prod(extent))
    spacing = (box / n) ** (1.0 / d)
    for reach in (VORONOI_REACH * spacing, math.inf):
        vol = _clipped_cells(pts, lo, hi, tol, reach, spacing)
        if vol is not None and (vol > 0).all() and abs(vol.sum() - box) <= BOX_TOLERANCE * box:
            return vol
    raise ValueError(
        f"points: the Voronoi cells of these {n} particles do not tile the box lower="
        f"{lo.tolist()}, upper={hi.tolist()} (a degenerate set: every particle on one face, or too "
        "few of them)"
    )


def _box_corner(value: ArrayLike, dim: int, name: str) -> NDArray[np.float64]:
    try:
        corner = np.array(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be {dim} numbers, got {value!r}") from None
    if corner.shape != (dim,) or not np.isfinite(corner).all():
        raise ValueError(f"{name} must be {dim} finite numbers, got {np.asarray(value).tolist()}")
    return corner


def _clipped_cells(
    pts: NDArray[np.float64],
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    tol: float,
    reach: float,
    spacing: float,
) -> NDArray[np.float64] | None:
    """The box-clipped cell volumes with the particles within ``reach`` of the faces mirrored (see
    :func:`voronoi_volumes`), or None where a particle's cell stays open (it lies on the hull)."""
    n, d = pts.shape
    on = (np.abs(pts - lo) <= tol, np.abs(pts - hi) <= tol)
    gap = (pts - lo, hi - pts)
    images = [pts]
    for combo in itertools.product((-1, 0, 1), repeat=d):
        if not any(combo):
            continue
        take = np.ones(n, dtype=bool)
        image = pts.copy()
        for axis, side in enumerate(combo):
            if side:
                k = 0 if side < 0 else 1
                # A particle on the face is its own image: the halving below accounts for it.
                take &= (gap[k][:, axis] <= reach) & ~on[k][:, axis]
                image[:, axis] = 2.0 * (lo[axis] if side < 0 else hi[axis]) - image[:, axis]
        images.append(image[take])
    y = np.vstack(images)
    shaken = y
    if d == 3:
        shaken = y + VORONOI_JOGGLE * spacing * np.random.default_rng(0).standard_normal(y.shape)
    try:
        tri = Delaunay(shaken, qhull_options="Qbb Qc Qz Q12" if d == 3 else "Qbb Qc Qz")
    except QhullError:
        return None
    if (tri.convex_hull < n).any():
        return None
    total = np.zeros(len(y))
    for blk in pair_blocks(len(tri.simplices)):
        simplices = tri.simplices[blk]
        edges = y[simplices[:, 1:]] - y[simplices[:, :1]]
        simplices = simplices[np.abs(np.linalg.det(edges)) > FLAT_SIMPLEX * spacing**d]
        a, b, area = _dual_faces(y, simplices)
        pyramid = area * np.linalg.norm(y[b] - y[a], axis=1) / (2 * d)
        total += np.bincount(a, weights=pyramid, minlength=len(y))
        total += np.bincount(b, weights=pyramid, minlength=len(y))
    return total[:n] * 0.5 ** (on[0] | on[1]).sum(axis=1)


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64]:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _along(u: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.einsum("ta,ta->t", u, v)


def _dual_faces(
    y: NDArray[np.float64], simplices: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
    """Each simplex's signed share of the Voronoi face dual to each of its edges: (a, b, area).

    With c the simplex's circumcentre and m the edge's midpoint, in 2D the share is (c - m) . nu,
    nu the unit normal of the edge toward the third vertex; in 3D it is the sum over the two
    triangles (a, b, k) on the edge of 1/2 ((f - m) . tau) ((c - f) . nu), f the triangle's
    circumcentre, tau its in-plane unit normal of the edge toward k, nu its unit normal toward the
    fourth vertex (two right triangles in the bisector plane). Signs make the shares of obtuse
    simplices cancel the overlap; summed around an edge they give the face.
    """
    p = y[simplices]
    d = y.shape[1]
    offsets = p[:, 1:] - p[:, :1]
    half = 0.5 * np.einsum("tka,tka->tk", offsets, offsets)
    centre = p[:, 0] + np.linalg.solve(offsets, half[..., None])[..., 0]
    parts_a, parts_b, parts_s = [], [], []
    for i, j in itertools.combinations(range(d + 1), 2):
        others = [k for k in range(d + 1) if k not in (i, j)]
        mid = 0.5 * (p[:, i] + p[:, j])
        edge = p[:, j] - p[:, i]
        if d == 2:
            (o,) = others
            nu = _unit(np.stack([-edge[:, 1], edge[:, 0]], axis=1))
            nu *= np.sign(_along(p[:, o] - mid, nu))[:, None]
            share = _along(centre - mid, nu)
        else:
            share = np.zeros(len(p))
            for k, q in (others, others[::-1]):
                u, v = edge, p[:, k] - p[:, i]
                w = np.cross(u, v)
                # Circumcentre of (i, j, k): r_i + (|v|^2 w x u + |u|^2 v x w) / (2 |w|^2).
                lift = (
                    np.cross(w, u) * _along(v, v)[:, None] + np.cross(v, w) * _along(u, u)[:, None]
                )
                f = p[:, i] + lift / (2.0 * _along(w, w))[:, None]
                tau = _unit(np.cross(w, edge))
                tau *= np.sign(_along(p[:, k] - mid, tau))[:, None]
                nu = _unit(w)
                nu *= np.sign(_along(p[:, q] - p[:, i], nu))[:, None]
                share += 0.5 * _along(f - mid, tau) * _along(centre - f, nu)
        parts_a.append(simplices[:, i])
        parts_b.append(simplices[:, j])
        parts_s.append(share)
    return np.concatenate(parts_a), np.concatenate(parts_b), np.concatenate(parts_s)


def lattice(
    shape: Sequence[int],
    lower: Sequence[float] | None = None,
    upper: Sequence[float] | None = None,
    ghost_layers: int = 0,
) -> ParticleCloud:
    """A Cartesian lattice of prod(shape) particles on the box [lower, upper], faces included.

    Boundary particles lie on the faces with outward normals (edges and corners: the normalised
    sum of the face normals). Volumes are the exact cell volumes prod_k dx_k, halved per face the
    particle lies on. ``spacing`` is the geometric mean (prod_k dx_k)^(1/d).

    With ``ghost_layers = k > 0`` the lattice is extended by k layers outside the box; those ghost
    particles form the cloud's boundary (Dirichlet values from a function known outside the box,
    theory §6), the box's faces become interior particles, every volume is the full cell volume,
    and no normals are set. Choose k >= 2 eta so that the band covers the support 2h (k >= 4 eta for
    the schemes with a two-step part, whose stencil reaches 4h).

    Parameters
    ----------
    shape : sequence of int (>= 2 each), length d in 1..3
    lower, upper : sequence of float, optional
        Box corners; default the unit box.
    ghost_layers : int, optional
    """
    rows = lattice_rows(shape, lower, upper, ghost_layers)
    return ParticleCloud(
        rows["points"],
        volumes=rows["volumes"],
        boundary=rows["boundary"],
        spacing=rows["spacing"],
        normals=rows.get("normals"),
    )


def lattice_rows(
    shape: Sequence[int],
    lower: Sequence[float] | None = None,
    upper: Sequence[float] | None = None,
    ghost_layers: int = 0,
    start: int = 0,
    stop: int | None = None,
) -> dict[str, Any]:
    """The rows ``start:stop`` of :func:`lattice` (C order of the lattice indices), without the
    rest: "points", "boundary", "volumes", "normals" (no ghost layers only), the whole lattice's
    "spacing" and particle count "n". A distributed cloud builds its blocks with it.

    Parameters
    ----------
    shape, lower, upper, ghost_layers : as :func:`lattice`
    start, stop : int
        The row range, 0 <= start <= stop <= n (stop None: n).
    """
    shape = tuple(shape) if isinstance(shape, (tuple, list)) else (shape,)
    dim = len(shape)
    if dim not in (1, 2, 3):
        raise ValueError(f"shape must have 1, 2 or 3 entries, got {shape}")
    for s in shape:
        if not isinstance(s, (int, np.integer)) or isinstance(s, bool) or s < 2:
            raise ValueError(f"shape entries must be integers >= 2, got {shape}")
    lo = np.zeros(dim) if lower is None else np.asarray(lower, dtype=np.float64)
    hi = np.ones(dim) if upper is None else np.asarray(upper, dtype=np.float64)
    if lo.shape != (dim,) or hi.shape != (dim,):
        raise ValueError(f"lower and upper must have {dim} entries each")
    if not (np.isfinite(lo).all() and np.isfinite(hi).all() and (hi > lo).all()):
        raise ValueError(
            f"upper must exceed lower on every axis, got lower={lo.tolist()}, upper={hi.tolist()}"
        )
    if (
        not isinstance(ghost_layers, (int, np.integer))
        or isinstance(ghost_layers, bool)
        or ghost_layers < 0
    ):
        raise ValueError(f"ghost_layers must be a non-negative integer, got {ghost_layers!r}")
    g = int(ghost_layers)
    steps = (hi - lo) / (np.asarray(shape) - 1)
    spacing = float(np.prod(steps)) ** (1.0 / dim)
    out = np.arange(1, g + 1)
    axes = [
        np.concatenate(
            [
                lo[k] - steps[k] * out[::-1],
                np.linspace(lo[k], hi[k], shape[k]),
                hi[k] + steps[k] * out,
            ]
        )
        for k in range(dim)
    ]
    sizes = tuple(int(s) + 2 * g for s in shape)
    n = math.prod(sizes)
    stop = n if stop is None else int(stop)
    if not 0 <= int(start) <= stop <= n:
        raise ValueError(
            f"start and stop must satisfy 0 <= start <= stop <= {n}, got {start}, {stop}"
        )
    flat = np.unravel_index(np.arange(int(start), stop, dtype=np.int64), sizes)
    pts = np.stack([axes[k][flat[k]] for k in range(dim)], axis=1)
    idx = np.stack(flat, axis=1) - g
    rows: dict[str, Any] = {"points": pts, "spacing": spacing, "n": n}
    if g:
        rows["boundary"] = ((idx < 0) | (idx > np.asarray(shape) - 1)).any(axis=1)
        rows["volumes"] = np.full(len(pts), float(np.prod(steps)))
        return rows
    at_low = idx == 0
    at_high = idx == np.asarray(shape) - 1
    normals = at_high.astype(np.float64) - at_low.astype(np.float64)
    boundary = (at_low | at_high).any(axis=1)
    length = np.linalg.norm(normals, axis=1)
    normals[boundary] /= length[boundary, None]
    rows["boundary"] = boundary
    rows["normals"] = normals
    rows["volumes"] = np.prod(steps) * 0.5 ** (at_low | at_high).sum(axis=1)
    return rows


def jitter(cloud: ParticleCloud, amplitude: float, seed: int | None = 0) -> ParticleCloud:
    """Move interior particles by U(-a, a) dx per axis; boundary particles stay.

    The result carries Shepard volumes (eta = 2.0, cubic kernel), the same boundary, normals and
    spacing. The same ``seed`` gives the same cloud.

    Parameters
    ----------
    cloud : ParticleCloud
    amplitude : float in [0, 0.5)
        a, in units of dx; below 0.5 lattice neighbours cannot swap or coincide.
    seed : int or None
    """
    a = float(amplitude)
    if not (0.0 <= a < 0.5):
        raise ValueError(f"amplitude must lie in [0, 0.5), got {amplitude}")
    rng = np.random.default_rng(seed)
    pts = cloud.points.copy()
    inner = cloud.interior
    # A scaled cloud moves by the reference spacing in each axis' own unit.
    step = cloud.spacing if cloud.scale is None else cloud.reference().spacing * cloud.scale
    pts[inner] += rng.uniform(-a, a, size=(int(inner.sum()), cloud.dim)) * step
    moved = ParticleCloud(
        pts,
        boundary=cloud.boundary,
        spacing=cloud.spacing,
        normals=cloud.normals,
        fields=cloud._fields,
        scale=cloud.scale,
    )
    return moved


def smooth_map_bound(dim: int) -> float:
    """Largest |a| for which :func:`smooth_map` is a bijection: 1/(2 pi) in 1D/2D, sqrt(3)/(4 pi) in
    3D.

    The Jacobian is I + 2 pi a 1 v^T with v_k = cos(2 pi x_k) prod_(l != k) sin(2 pi x_l), so
    det = 1 + 2 pi a sum_k v_k, and max |sum_k v_k| is 1 (d <= 2) or 2/sqrt(3) (d = 3).
    """
    return 1.0 / (2.0 * math.pi) if dim <= 2 else math.sqrt(3.0) / (4.0 * math.pi)


def smooth_map(cloud: ParticleCloud, amplitude: float) -> ParticleCloud:
    """Smooth distortion x_k -> x_k + a L_k prod_l sin(2 pi s_l), s = (x - lower) / L in the
    bounding box.

    Every axis is displaced by the same product, which vanishes on the faces, so the box maps
    onto itself; it is a bijection for |a| < :func:`smooth_map_bound` (refused otherwise). The
    result carries Shepard volumes (eta = 2.0, cubic kernel).
    """
    a = float(amplitude)
    bound = smooth_map_bound(cloud.dim)
    if not (abs(a) < bound):
        raise ValueError(
            f"amplitude must satisfy |a| < {bound:.6f} in {cloud.dim}D (bijection bound), got "
            f"{amplitude}"
        )
    lo = cloud.points.min(axis=0)
    ext = cloud.points.max(axis=0) - lo
    if (ext <= 0).any():
        raise ValueError("smooth_map needs a cloud with a positive extent on every axis")
    s = (cloud.points - lo) / ext
    bump = np.prod(np.sin(2.0 * math.pi * s), axis=1)
    # sin(2 pi) is -2.4e-16, not 0: pin particles on the faces exactly.
    bump[((s <= 1e-14) | (s >= 1.0 - 1e-14)).any(axis=1)] = 0.0
    pts = cloud.points + a * ext[None, :] * bump[:, None]
    return ParticleCloud(
        pts,
        boundary=cloud.boundary,
        spacing=cloud.spacing,
        normals=cloud.normals,
        fields=cloud._fields,
    )
