"""Neighbour pairs: every ordered pair (I, J), I != J, with r_IJ < radius, in CSR order.

The list is the single source of geometry for every operator: ``i`` is sorted (rows of a CSR
matrix, with ``indptr``), ``x[p] = r_J - r_I`` and ``r[p] = |x[p]|`` for pair ``p = (i[p], j[p])``.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from . import compiled
from .blocks import pair_blocks
from .compiled.pairs import bandwidth, pair_offsets, symmetric_pairs

try:  # scipy's own O(P) COO -> CSR counting sort; private, so guarded
    from scipy.sparse._sparsetools import coo_tocsr as _coo_tocsr
except ImportError:  # pragma: no cover - depends on the scipy build
    _coo_tocsr = None

INDEX_DTYPE = np.int32
"""Pair indices are int32 (half the memory of int64); clouds beyond 2^31 - 1 particles use int64."""


class Pairs:
    """Ordered neighbour pairs sorted by ``i``.

    Attributes
    ----------
    i, j : (P,) int arrays
        Row and column particle of each pair; ``i`` is non-decreasing.
    indptr : (N + 1,) int64
        Pairs of particle I are ``indptr[I]:indptr[I + 1]``.
    x : (P, d) float64
        ``r_J - r_I``, stored column by column (``x[:, k]`` is contiguous).
    r : (P,) float64
        ``|r_J - r_I| < radius``.
    radius : float
        Search radius (2h for the kernels of :mod:`anisph.core.kernels`).
    points : (N, d) float64
        The particles.

    ``i``, ``x`` and ``r`` are computed on first use from ``points`` (unless given): the compiled
    Lukyanov-Vuik path recomputes offsets pair by pair and never needs them, which saves 28 bytes
    per pair (1.4 KB per particle in 2D at eta = 2). Every array is read-only.
    """

    def __init__(
        self,
        j: NDArray[np.integer],
        indptr: NDArray[np.int64],
        points: NDArray[np.float64],
        radius: float,
        i: NDArray[np.integer] | None = None,
        x: NDArray[np.float64] | None = None,
        r: NDArray[np.float64] | None = None,
    ) -> None:
        self.j = j
        self.indptr = indptr
        self.points = points
        self.radius = radius
        for name, value in (("i", i), ("x", x), ("r", r)):
            if value is not None:
                self.__dict__[name] = value
        for arr in (j, indptr, i, x, r):
            if arr is not None:
                arr.flags.writeable = False

    def __repr__(self) -> str:
        return f"Pairs(n_points={self.n_points}, pairs={len(self)}, radius={self.radius:g})"

    @property
    def n_points(self) -> int:
        return len(self.indptr) - 1

    @property
    def counts(self) -> NDArray[np.int64]:
        """Number of neighbours of each particle (self excluded)."""
        return np.diff(self.indptr)

    def __len__(self) -> int:
        return len(self.j)

    @cached_property
    def i(self) -> NDArray[np.integer]:
        out = np.repeat(np.arange(self.n_points, dtype=self.j.dtype), self.counts)
        out.flags.writeable = False
        return out

    @cached_property
    def bandwidth(self) -> int:
        """max |J - I| over the pairs (0 without pairs): how far apart in index neighbours are."""
        if compiled.enabled():
            return bandwidth(self.indptr, self.j)
        top = 0
        for blk in pair_blocks(len(self)):
            if blk.stop > blk.start:
                top = max(top, int(np.abs(self.j[blk].astype(np.int64) - self.i[blk]).max()))
        return top

    @cached_property
    def x(self) -> NDArray[np.float64]:
        self._fill_offsets()
        return self.__dict__["x"]

    @cached_property
    def r(self) -> NDArray[np.float64]:
        self._fill_offsets()
        return self.__dict__["r"]

    def _fill_offsets(self) -> None:
        xt, r = (
            pair_offsets(self.indptr, self.j, self.points)
            if compiled.enabled()
            else _offsets(self.i, self.j, self.points)
        )
        xt.flags.writeable = False
        r.flags.writeable = False
        self.__dict__["x"], self.__dict__["r"] = xt.T, r


def _offsets(
    i: NDArray[np.integer], j: NDArray[np.integer], pts: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """xt = (r_J - r_I) as (d, P) and r = |r_J - r_I| (P,)."""
    dim = pts.shape[1]
    xt = np.empty((dim, len(j)))
    r = np.empty(len(j))
    # x column by column (every consumer reads x[:, k]), block by block: block-sized temporaries
    # are recycled by the allocator, P-sized ones cost fresh pages (more than the arithmetic).
    coords = [np.ascontiguousarray(pts[:, k]) for k in range(dim)]
    for blk in pair_blocks(len(j)):
        jb, ib = j[blk], i[blk]
        for k, coord in enumerate(coords):
            np.subtract(coord[jb], coord[ib], out=xt[k, blk])
        np.einsum("kp,kp->p", xt[:, blk], xt[:, blk], out=r[blk])
    np.sqrt(r, out=r)
    return xt, r


def _group_by_row(
    rows: NDArray[np.integer], cols: NDArray[np.integer], n: int
) -> tuple[NDArray[np.integer], NDArray[np.integer]]:
    """CSR row pointers and the columns grouped by row (order within a row: the input order)."""
    indptr = np.empty(n + 1, dtype=rows.dtype)
    if _coo_tocsr is not None:
        j = np.empty(len(rows), dtype=rows.dtype)
        _coo_tocsr(
            n,
            n,
            len(rows),
            rows,
            cols,
            np.zeros(len(rows), dtype=np.int8),
            indptr,
            j,
            np.empty(len(rows), dtype=np.int8),
        )
        return indptr, j
    indptr[0] = 0
    np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
    return indptr, cols[np.argsort(rows, kind="stable")]


def _symmetric_pairs(
    half: NDArray[np.integer], pts: NDArray[np.float64], radius: float, work: type
) -> tuple[
    NDArray[np.integer],
    NDArray[np.integer],
    NDArray[np.int64],
    NDArray[np.float64],
    NDArray[np.float64],
]:
    """numpy path of :func:`anisph.core.compiled.pairs.symmetric_pairs`: (i, j, indptr, xt (d, P),
    r), r < radius."""
    n, dim = pts.shape
    npairs = 2 * len(half)
    # Both orientations grouped by row with one O(P) counting sort: scipy's own COO -> CSR kernel
    # (private module; the public coo -> csr path also sorts every row, 3-5x slower). An argsort
    # of i plus gathering x in that order costs several times the tree query itself.
    rows = np.empty(npairs, dtype=work)
    cols = np.empty(npairs, dtype=work)
    rows[: len(half)] = cols[len(half) :] = half[:, 0]
    rows[len(half) :] = cols[: len(half)] = half[:, 1]
    indptr, j = _group_by_row(rows, cols, n)
    del rows, cols
    counts = np.diff(indptr)
    i = np.repeat(np.arange(n, dtype=work), counts)
    xt, r = _offsets(i, j, pts)
    # query_pairs keeps r <= radius; the kernels need the strict r < 2h.
    keep = r < radius
    if not keep.all():
        # Ties are common (lattice and boundary particles sit exactly 2h apart): compact in place,
        # block by block, instead of copying every array (twice the peak memory).
        m = 0
        for blk in pair_blocks(npairs):
            kb = keep[blk]
            c = int(np.count_nonzero(kb))
            for arr in (i, j, r, *xt):
                arr[m : m + c] = arr[blk][kb]
            m += c
        i, j, r, xt = i[:m], j[:m], r[:m], xt[:, :m]
        counts = np.bincount(i, minlength=n)
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=indptr[1:])
    return i, j, indptr, xt, r


def neighbour_pairs(points: ArrayLike, radius: float) -> Pairs:
    """All ordered pairs (I, J), I != J, with |r_J - r_I| < radius, sorted by I.

    Built from one ``cKDTree.query_pairs`` call (unordered pairs I < J), symmetrised and grouped by
    row with a counting sort; the order of the pairs within a row is unspecified (deterministic).
    Coinciding points (r_IJ = 0) are an input error.

    Parameters
    ----------
    points : (N, d) array
    radius : float
        Strict upper bound of the pair distance (2h for a kernel of smoothing length h).
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[0] == 0:
        raise ValueError(f"points must be a non-empty (N, d) array, got shape {pts.shape}")
    radius = float(radius)
    if not (radius > 0.0 and np.isfinite(radius)):
        raise ValueError(f"radius must be positive and finite, got {radius}")
    n = len(pts)

    half = cKDTree(pts).query_pairs(radius, output_type="ndarray")
    wide = max(n, 2 * len(half)) >= np.iinfo(INDEX_DTYPE).max
    work = np.int64 if wide else INDEX_DTYPE
    index_dtype = np.int64 if n >= np.iinfo(INDEX_DTYPE).max else INDEX_DTYPE
    if compiled.enabled():
        j, indptr, coincident = symmetric_pairs(half, pts, radius, work)
        del half
        pairs = Pairs(j.astype(index_dtype, copy=False), indptr, pts, radius)
    else:
        i, j, indptr, xt, r = _symmetric_pairs(half, pts, radius, work)
        del half
        coincident = None
        if r.size and r.min() == 0.0:
            k = int(np.argmin(r))
            coincident = (int(i[k]), int(j[k]))
        pairs = Pairs(
            j.astype(index_dtype, copy=False),
            indptr,
            pts,
            radius,
            i=i.astype(index_dtype, copy=False),
            x=xt.T,
            r=r,
        )
    if coincident is not None:
        a, b = sorted(coincident)
        raise ValueError(f"points: particles {a} and {b} coincide at {pts[a].tolist()}")
    return pairs


CANDIDATES_MAX = 4.0
"""How many times the pairs it keeps :func:`variable_pairs` may search within the largest radius
(about (max R / median R)^d); beyond, one ball per particle at its own radius."""


def variable_pairs(points: ArrayLike, radii: ArrayLike) -> Pairs:
    """All ordered pairs (I, J), I != J, with |r_J - r_I| < (R_I + R_J) / 2, sorted by I: the
    pairs of a cloud whose particles have supports of their own (R_I = 2 h_I), symmetric.

    Such a pair lies within max(R_I, R_J) of both ends, so the ball query of its end with the
    larger radius finds it (``cKDTree.query_ball_point`` with one radius per particle), and it is
    kept from that end alone. Where the radii are alike ((max R / median R)^d <=
    CANDIDATES_MAX) the unordered pairs within the largest radius (``query_pairs``, no Python
    lists) are filtered instead.
    ``Pairs.radius`` is the largest R_I.

    Parameters
    ----------
    points : (N, d) array
    radii : (N,) positive finite radii R_I
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[0] == 0:
        raise ValueError(f"points must be a non-empty (N, d) array, got shape {pts.shape}")
    n = len(pts)
    rad = np.asarray(radii, dtype=np.float64)
    if rad.shape != (n,) or not (np.isfinite(rad).all() and (rad > 0).all()):
        raise ValueError(f"radii must be ({n},) positive finite radii, got shape {rad.shape}")
    tree = cKDTree(pts)
    index_dtype = np.int64 if n >= np.iinfo(INDEX_DTYPE).max else INDEX_DTYPE
    alike = (rad.max() / np.median(rad)) ** pts.shape[1] <= CANDIDATES_MAX
    if alike:
        # Radii alike: the unordered pairs within the largest radius, filtered below.
        half = tree.query_pairs(float(rad.max()), output_type="ndarray")
        work = np.int64 if 2 * len(half) >= np.iinfo(INDEX_DTYPE).max else INDEX_DTYPE
        if compiled.enabled():
            # Filtered and grouped by row in one compiled pass, offsets on demand.
            j, indptr, coincident = symmetric_pairs(half, pts, np.inf, work, radii=rad)
            if coincident is not None:
                a0, b0 = coincident
                raise ValueError(f"points: particles {a0} and {b0} coincide at {pts[a0].tolist()}")
            return Pairs(j.astype(index_dtype, copy=False), indptr, pts, float(rad.max()))
        a, b = half[:, 0].astype(work), half[:, 1].astype(work)
        del half
    else:
        balls = tree.query_ball_point(pts, rad, return_sorted=False)
        counts = np.fromiter((len(b) for b in balls), dtype=np.int64, count=n)
        work = np.int64 if 2 * int(counts.sum()) >= np.iinfo(INDEX_DTYPE).max else INDEX_DTYPE
        first = np.repeat(np.arange(n, dtype=work), counts)
        other = np.concatenate([np.asarray(b, dtype=work) for b in balls]) if n else first
        del balls
        # Each pair once, from the end with the larger radius (the smaller index on a tie),
        # whose ball holds it: no sort to drop the copies found from both ends.
        ra, rb = rad[first], rad[other]
        owner = (ra > rb) | ((ra == rb) & (first < other))
        a, b = first[owner], other[owner]
    gap = pts[b] - pts[a]
    r = np.sqrt(np.einsum("pk,pk->p", gap, gap))
    keep = r < 0.5 * (rad[a] + rad[b])
    half = np.column_stack([a[keep], b[keep]])
    if len(half) and r[keep].min() == 0.0:
        k = int(np.argmin(r[keep]))
        raise ValueError(
            f"points: particles {int(half[k, 0])} and {int(half[k, 1])} coincide at "
            f"{pts[half[k, 0]].tolist()}"
        )
    if compiled.enabled():
        # The offsets and distances on demand, as neighbour_pairs'.
        j, indptr, _ = symmetric_pairs(half, pts, np.inf, work)
        return Pairs(j.astype(index_dtype, copy=False), indptr, pts, float(rad.max()))
    i, j, indptr, xt, r = _symmetric_pairs(half, pts, np.inf, work)
    return Pairs(
        j.astype(index_dtype, copy=False),
        indptr,
        pts,
        float(rad.max()),
        i=i.astype(index_dtype, copy=False),
        x=xt.T,
        r=r,
    )
