"""Corner-point geometry: the hexahedra of a deck's cells from its pillars and depths.

Eclipse gives a corner-point grid as (nx + 1) (ny + 1) straight pillars (COORD) and the depth of
each cell's 8 corners on its 4 pillars (ZCORN); a block-centred deck (DX, DY, DZ, TOPS) is the
special case of vertical pillars and flat cells (:func:`block_centred`). A cell is the trilinear
hexahedron through its corners, x(xi, eta, zeta) = sum_c N_c(xi, eta, zeta) x_c on the unit cube,
xi along I, eta along J, zeta along K, N_c the products of (1 - s) and s; its faces are bilinear
surfaces. Depth is the third coordinate, positive downwards, as in the decks.

Corners are in Eclipse's order (that of :class:`~anisph.io.cornerpoint.grid.CornerPointGrid`):
corner c = di + 2 dj + 4 dk of a cell is at its (i + di, j + dj) pillar, on its top (dk = 0) or
bottom (dk = 1) face.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "block_centred",
    "component_major",
    "grid_shape",
    "handedness",
    "hexahedra",
    "pillar_corners",
]

_CHUNK = 1 << 15
"""Cells handled at once: numpy's temporaries of (3, 8, chunk) stay in the allocator's cache
(fresh arrays of a million cells cost more in page faults than in arithmetic)."""

_DX_RTOL = 1e-6
"""How closely the DX of a column (DY of a row) must agree over its cells in a block-centred deck:
the decks print 6 to 8 digits."""


def grid_shape(shape: Any) -> tuple[int, int, int]:
    """``shape`` as (nx, ny, nz), three positive integers; ValueError/TypeError otherwise."""
    try:
        values = tuple(shape)
    except TypeError:
        raise TypeError(f"shape must be (nx, ny, nz), got {shape!r}") from None
    if len(values) != 3 or not all(isinstance(v, int | np.integer) for v in values):
        raise TypeError(f"shape must be three integers (nx, ny, nz), got {shape!r}")
    if min(values) < 1:
        raise ValueError(f"shape must be positive (nx, ny, nz), got {shape!r}")
    nx, ny, nz = (int(v) for v in values)
    return nx, ny, nz


def _numbers(value: ArrayLike, sizes: dict[int, str], name: str) -> NDArray[np.float64]:
    """``value`` as a flat float array of one of the ``sizes`` (size: its formula), all finite."""
    try:
        arr = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be an array of numbers, got {type(value).__name__}") from None
    if arr.size not in sizes:
        expected = " or ".join(f"{formula} = {size}" for size, formula in sizes.items())
        raise ValueError(f"{name}: expected {expected} numbers, got {arr.size}")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise ValueError(f"{name}: value {bad[0]} (0-based) is {arr[bad[0]]}; all must be finite")
    return arr


def pillar_corners(
    shape: tuple[int, int, int], coord: ArrayLike, zcorn: ArrayLike
) -> NDArray[np.float64]:
    """The corners of every cell of a corner-point grid (COORD and ZCORN).

    A pillar runs through its top point (x_t, y_t, z_t) and bottom point (x_b, y_b, z_b); the
    corner at depth z on it is at

        (x, y) = (x_t, y_t) + (z - z_t) / (z_b - z_t) (x_b - x_t, y_b - y_t).

    Parameters
    ----------
    shape : (nx, ny, nz)
    coord : 6 (nx + 1) (ny + 1) numbers
        COORD: per pillar (i fastest, then j) x_t, y_t, z_t, x_b, y_b, z_b.
    zcorn : 8 nx ny nz numbers
        ZCORN: for each layer k, the top face of the layer as a (2 ny, 2 nx) array (x fastest),
        then its bottom face: the depth of corner (di, dj, dk) of cell (i, j, k) is at position
        (2 i + di) + 2 nx (2 j + dj) + 4 nx ny (2 k + dk).

    Returns
    -------
    (nx ny nz, 8, 3) float
        Corners of every cell (i fastest, then j, then k), corner c = di + 2 dj + 4 dk: the top
        face (i-, j-), (i+, j-), (i-, j+), (i+, j+), then the bottom face in the same order.

    Raises
    ------
    ValueError
        Wrong counts of COORD or ZCORN numbers, values that are not finite, or a pillar whose top
        and bottom are at the same depth (the depth of a corner does not place it on the pillar).
    """
    nx, ny, nz = grid_shape(shape)
    coord = _numbers(coord, {6 * (nx + 1) * (ny + 1): "6 (nx+1) (ny+1)"}, "coord")
    zcorn = _numbers(zcorn, {8 * nx * ny * nz: "8 nx ny nz"}, "zcorn")
    pillars = coord.reshape(ny + 1, nx + 1, 2, 3)
    top = pillars[:, :, 0]
    length = pillars[:, :, 1, 2] - top[..., 2]
    flat = np.argwhere(length == 0)
    if flat.size:
        j, i = flat[0]
        raise ValueError(
            f"coord: pillar (i, j) = ({i + 1}, {j + 1}) (1-based) has its top and bottom at the "
            f"same depth {top[j, i, 2]}, so the depth of a corner does not place it on the "
            f"pillar ({len(flat)} such pillars)"
        )
    slope = (pillars[:, :, 1, :2] - top[..., :2]) / length[..., None]
    # Axes (k, dk, j, dj, i, di) -> (k, j, i, dk, dj, di): the corner index is di + 2 dj + 4 dk.
    z = zcorn.reshape(nz, 2, ny, 2, nx, 2).transpose(0, 2, 4, 1, 3, 5)
    rows = np.arange(ny)[:, None, None, None] + np.arange(2)[None, None, :, None]
    cols = np.arange(nx)[None, :, None, None] + np.arange(2)[None, None, None, :]
    top_at = top[rows, cols]  # (ny, nx, dj, di, 3): the corner's pillar, for each dk alike
    slope_at = slope[rows, cols]
    dz = z - top_at[None, :, :, None, :, :, 2]
    corners = np.empty((nz, ny, nx, 2, 2, 2, 3))
    corners[..., :2] = top_at[None, :, :, None, :, :, :2] + dz[..., None] * slope_at[:, :, None]
    corners[..., 2] = z
    return corners.reshape(nx * ny * nz, 8, 3)


def block_centred(
    shape: tuple[int, int, int],
    dx: ArrayLike,
    dy: ArrayLike,
    dz: ArrayLike,
    tops: ArrayLike,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """COORD and ZCORN of a block-centred deck (DX, DY, DZ, TOPS): each cell at its own TOPS.

    Each cell is a flat box, as OPM builds a block-centred grid: its 4 top corners are at its top
    depth, its 4 bottom corners DZ below. The top of cell (i, j, k) is TOPS(i, j, k) where TOPS
    gives every cell, else TOPS(i, j) plus the DZ of the cells above it in its column (each layer
    starts at the bottom of the one above). Neighbouring cells whose tops differ (a dipping TOPS)
    then meet on their pillars at different depths, as across a fault;
    :func:`anisph.io.cornerpoint.faces.connections` finds their overlaps. The pillars are
    vertical, at x = DX(1) + ... + DX(i), y = DY(1) + ... + DY(j) (origin 0), from the shallowest
    to the deepest corner (one depth unit long where all corners are at one depth).

    Parameters
    ----------
    shape : (nx, ny, nz)
    dx, dy, dz : nx ny nz numbers each, per cell (i fastest, then j, then k)
        DX and DY positive, DZ >= 0. A pillar is shared by the cells of its column, so the DX of
        all cells of one i must agree (to 1e-6 relative; the values of j = 1, k = 1 are used),
        and the DY of all cells of one j.
    tops : nx ny (the top layer) or nx ny nz numbers

    Returns
    -------
    coord : (6 (nx + 1) (ny + 1),) float
    zcorn : (8 nx ny nz,) float
        In Eclipse's layout (:func:`pillar_corners`).

    Raises
    ------
    ValueError
        Wrong counts, values that are not finite, DX or DY <= 0, DZ < 0, or a DX (DY) that varies
        along j or k (i or k).
    """
    nx, ny, nz = grid_shape(shape)
    n = nx * ny * nz
    dx, dy, dz = (
        _numbers(value, {n: "nx ny nz"}, name).reshape(nz, ny, nx)
        for name, value in (("dx", dx), ("dy", dy), ("dz", dz))
    )
    tops = _numbers(tops, {nx * ny: "nx ny", n: "nx ny nz"}, "tops")
    for name, arr in (("dx", dx), ("dy", dy)):
        if (arr <= 0).any():
            k, j, i = np.argwhere(arr <= 0)[0]
            raise ValueError(
                f"{name}: cell (i, j, k) = ({i + 1}, {j + 1}, {k + 1}) has {arr[k, j, i]}; "
                f"{name.upper()} must be positive"
            )
    if (dz < 0).any():
        k, j, i = np.argwhere(dz < 0)[0]
        raise ValueError(
            f"dz: cell (i, j, k) = ({i + 1}, {j + 1}, {k + 1}) has {dz[k, j, i]}; DZ must be >= 0"
        )
    widths = []
    # The reference row of each: DX of j = k = 1 along i, DY of i = k = 1 along j.
    for name, arr, along, axis in (
        ("dx", dx, np.s_[:1, :1, :], "i"),
        ("dy", dy, np.s_[:1, :, :1], "j"),
    ):
        first = np.broadcast_to(arr[along], arr.shape)
        differ = np.argwhere(~np.isclose(arr, first, rtol=_DX_RTOL, atol=0.0))
        if differ.size:
            k, j, i = differ[0]
            key, line = name.upper(), {"i": i, "j": j}[axis] + 1
            raise ValueError(
                f"{name}: the cells of {axis} = {line} have different {key} ({first[k, j, i]} "
                f"and {arr[k, j, i]} at (i, j, k) = ({i + 1}, {j + 1}, {k + 1})); a corner-point "
                f"pillar is shared by its whole column, so {key} may vary along {axis} only"
            )
        widths.append(np.concatenate([[0.0], np.cumsum(arr[along].reshape(-1))]))
    x, y = widths
    if tops.size == n:
        top = tops.reshape(nz, ny, nx)
    else:
        above = np.concatenate([np.zeros((1, ny, nx)), np.cumsum(dz, axis=0)[:-1]])
        top = tops.reshape(1, ny, nx) + above
    faces = np.stack([top, top + dz], axis=1)  # (k, dk, j, i)
    zcorn = np.broadcast_to(faces[:, :, :, None, :, None], (nz, 2, ny, 2, nx, 2)).reshape(-1)
    shallow, deep = float(zcorn.min()), float(zcorn.max())
    deep = deep if deep > shallow else shallow + 1.0
    coord = np.empty((ny + 1, nx + 1, 2, 3))
    coord[..., 0] = x[None, :, None]
    coord[..., 1] = y[:, None, None]
    coord[..., 0, 2] = shallow
    coord[..., 1, 2] = deep
    return coord.reshape(-1), zcorn.copy()


def _checked_corners(corners: ArrayLike) -> NDArray[np.float64]:
    arr = np.asarray(corners, dtype=np.float64)
    if arr.ndim != 3 or arr.shape[1:] != (8, 3):
        raise ValueError(f"corners must be an (n, 8, 3) array, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError("corners: all coordinates must be finite")
    return arr


def component_major(corners: NDArray[np.float64]) -> NDArray[np.float64]:
    """Corners (n, 8, 3) as a contiguous (3, 2, 2, 2, n) array: (x, y, depth), dk, dj, di, cell.

    The kernels here work on whole rows of n cells, which numpy reduces and combines at memory
    speed; along the short axes of (n, 8, 3) it would stride."""
    n = corners.shape[0]
    out = np.empty((3, 8, n))
    # By blocks of cells: numpy's strided copy of the whole array at once runs several times
    # slower (cache misses).
    for start in range(0, n, _CHUNK):
        out[:, :, start : start + _CHUNK] = corners[start : start + _CHUNK].transpose(2, 1, 0)
    return out.reshape(3, 2, 2, 2, n)


def _axis_vectors(c: NDArray[np.float64]) -> NDArray[np.float64]:
    """(I/J/K, xyz, n): the vectors from the mean corner of the minus face to that of the plus face
    of the cells c (:func:`component_major`), the Jacobian of the trilinear map at the centre."""
    return np.stack(
        [
            (c[:, :, :, 1] - c[:, :, :, 0]).mean(axis=(1, 2)),
            (c[:, :, 1] - c[:, :, 0]).mean(axis=(1, 2)),
            (c[:, 1] - c[:, 0]).mean(axis=(1, 2)),
        ]
    )


def _triple(a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64]):
    """a . (b x c) over the first axis (xyz), broadcasting the others."""
    return (
        a[0] * (b[1] * c[2] - b[2] * c[1])
        + a[1] * (b[2] * c[0] - b[0] * c[2])
        + a[2] * (b[0] * c[1] - b[1] * c[0])
    )


def handedness(corners: ArrayLike, where: ArrayLike | None = None) -> int:
    """+1 where the grid's (I, J, K) frame is positively oriented in (x, y, depth), else -1.

    The sign of sum_cells det[e_I, e_J, e_K], the rows of :func:`hexahedra`'s axes before
    normalisation (the Jacobian at each cell's centre); +1 for a grid with no volume. A deck whose
    J runs towards decreasing y (as many do) has -1: its cells' Jacobians are negative
    throughout, and the faces' area vectors must be turned to keep their orientation from minus
    to plus.

    Parameters
    ----------
    corners : (n, 8, 3) float, in the order of :func:`pillar_corners`
    where : (n,) bool, optional
        The cells to sum over (the active ones); default all.
    """
    corners = _checked_corners(corners)
    n = corners.shape[0]
    mask = np.ones(n, dtype=bool) if where is None else np.asarray(where)
    if mask.dtype != np.bool_ or mask.shape != (n,):
        raise ValueError(f"where must be a boolean array of shape ({n},), got {mask.shape}")
    total = 0.0
    for start in range(0, n, _CHUNK):
        part = slice(start, start + _CHUNK)
        v = _axis_vectors(component_major(corners[part]))
        total += _triple(v[0], v[1], v[2])[mask[part]].sum()
    return -1 if total < 0 else 1


def _at_gauss(values: NDArray[np.float64], axis: int) -> NDArray[np.float64]:
    """Linear interpolation of ``values`` (given at s = 0 and 1 along ``axis``, of length 2) to
    the 2 Gauss points s = 1/2 -+ 1/(2 sqrt 3) of [0, 1]."""
    at = (slice(None),) * axis
    a, b = values[at + (0,)], values[at + (1,)]
    mid, half = 0.5 * (a + b), (0.5 / np.sqrt(3.0)) * (b - a)
    out = np.empty_like(values)
    np.subtract(mid, half, out=out[at + (0,)])
    np.add(mid, half, out=out[at + (1,)])
    return out


def hexahedra(
    corners: ArrayLike, *, rtol: float = 1e-12
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Exact centroids and volumes of trilinear hexahedra, and the cells' I, J, K directions.

    With x(xi) the trilinear map from the unit cube through the corners and J = dx/dxi,

        V = int det J dxi,    centroid = (1 / V) int x det J dxi.

    A column of J is linear in two of xi, eta, zeta and constant in the third (dx/dxi does not
    depend on xi), so det J, a product of three columns, has degree <= 2 in each variable, and
    x det J degree <= 3. The 2 x 2 x 2 Gauss rule integrates degree 3 in each variable exactly:
    both integrals are exact up to rounding.

    The sign of det J is taken relative to the grid's :func:`handedness` (so that a grid whose J
    runs towards decreasing y has positive volumes). A cell whose volume is <= ``rtol`` L^3 (L
    the largest extent of its corners along x, y or depth) is collapsed (a pinched-out layer, a
    cell of zero thickness), and one whose volume has the opposite sign is inverted (its top below
    its bottom): both get volume 0, so that a minimum pore volume turns them inactive, and the
    mean of their corners as centre.

    Parameters
    ----------
    corners : (n, 8, 3) float, in the order of :func:`pillar_corners`
    rtol : float, optional
        The relative volume below which a cell is collapsed.

    Returns
    -------
    centres : (n, 3) float
    volumes : (n,) float, >= 0
    axes : (n, 3, 3) float
        Rows the unit I, J, K directions of each cell: from the mean of the 4 corners of its minus
        face to the mean of the 4 corners of its plus face. A row is 0 where the two means
        coincide (a cell collapsed along that direction).
    """
    corners = _checked_corners(corners)
    if not (np.isfinite(rtol) and 0.0 <= rtol < 1.0):
        raise ValueError(f"rtol must be in [0, 1), got {rtol!r}")
    n = corners.shape[0]
    signed, extent = np.empty(n), np.empty(n)
    means, centroids, vectors = np.empty((3, n)), np.empty((3, n)), np.empty((3, 3, n))
    for start in range(0, n, _CHUNK):
        part = slice(start, start + _CHUNK)
        c = component_major(corners[part])
        signed[part], means[:, part], centroids[:, part], extent[part] = _hexahedron(c)
        vectors[..., part] = _axis_vectors(c)
    volumes = (-1 if _triple(vectors[0], vectors[1], vectors[2]).sum() < 0 else 1) * signed
    valid = volumes > rtol * extent**3
    volumes = np.where(valid, volumes, 0.0)
    centres = np.where(valid, centroids, means)
    lengths = np.sqrt((vectors**2).sum(axis=1, keepdims=True))
    axes = np.divide(vectors, lengths, out=np.zeros_like(vectors), where=lengths > 0)
    return centres.T.copy(), volumes, axes.transpose(2, 0, 1).copy()


def _hexahedron(c: NDArray[np.float64]):
    """Signed volumes (m,), mean corners and centroids (3, m) (nan where the volume is 0), largest
    extents (m,) of the cells c (:func:`component_major`)."""
    mean = c.mean(axis=(1, 2, 3))
    # Corners relative to their mean: det J is a difference of products of corner differences,
    # which loses digits to the coordinates' size (map coordinates are ~1e6) otherwise.
    local = c - mean[:, None, None, None]
    # The columns of J at the Gauss points (xyz, gk, gj, gi, m): dx/dxi is the I edge vectors'
    # bilinear interpolant in (eta, zeta), constant along xi; likewise dx/deta and dx/dzeta.
    d_xi = _at_gauss(_at_gauss(local[:, :, :, 1] - local[:, :, :, 0], 1), 2)[:, :, :, None]
    d_eta = _at_gauss(_at_gauss(local[:, :, 1] - local[:, :, 0], 1), 2)[:, :, None]
    d_zeta = _at_gauss(_at_gauss(local[:, 1] - local[:, 0], 1), 2)[:, None]
    det = _triple(d_xi, d_eta, d_zeta) / 8.0  # times the Gauss weight (1/2)^3
    points = _at_gauss(_at_gauss(_at_gauss(local, 1), 2), 3)
    signed = det.sum(axis=(0, 1, 2))
    moment = (det * points).sum(axis=(1, 2, 3))
    with np.errstate(divide="ignore", invalid="ignore"):
        centroids = mean + moment / signed
    extent = (c.max(axis=(1, 2, 3)) - c.min(axis=(1, 2, 3))).max(axis=0)
    return signed, mean, centroids, extent
