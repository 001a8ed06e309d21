"""The connections of a corner-point grid: neighbour faces and the overlaps across faults.

Two cells of one column meet on the bottom face of the upper one (K faces). Two columns side by
side share two pillars, and a cell's face on them is a quadrilateral given by 4 depths, its top
and bottom on each pillar; across a fault the faces of one column do not match those of the other,
and a cell connects to every cell of the other column whose face overlaps its own (I and J faces,
non-neighbour connections where the layers differ).

On the pillar pair, a point is (t, z): t in [0, 1] from the first pillar to the second, z its
depth; it lies on the ruled surface S(t, z) = (1 - t) P_0(z) + t P_1(z), P(z) a pillar's point at
depth z. A cell's face is the trapezoid {0 <= t <= 1, top(t) <= z <= bottom(t)} there, its top and
bottom linear in t, and the overlap of two faces is the convex polygon
{max(top, top') <= z <= min(bottom, bottom')}. It is mapped to 3D vertex by vertex, and its vector
area and centroid are those of the polygon with straight edges, fanned from its mean vertex: for
two matching faces (the same 4 depths) these are the corners of the bilinear face, whose vector
area is exactly that of the polygon (a surface's vector area depends only on its boundary). An
overlap is exact, and the overlaps of a cell's face add up to its bilinear face, where the
pillar pair is parallel (S is then affine in (t, z)) or the overlap's edges are level (S is
linear in t at a fixed z); otherwise a sloping edge is the chord of a curve on S, off by the
pillars' difference in direction times the edge's change in depth.

Candidates (k, k') are found per column face by a binary search over the layers, for all column
faces at once; the matching faces (k = k', the same depths) need no search.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .geometry import component_major, grid_shape, handedness
from .grid import Connections

__all__ = ["connections"]

_CHUNK = 1 << 15
"""Faces handled at once: numpy's temporaries of (3, 14, chunk) stay in the allocator's cache."""

_FACES = {
    # direction: (corners of the minus cell's plus face, of the plus cell's minus face), each in
    # the order (t = 0, top), (t = 1, top), (t = 1, bottom), (t = 0, bottom): around the face in
    # the (t, z) plane, t along J for an I face, along I for a J face and a K face.
    0: (np.array([1, 3, 7, 5]), np.array([0, 2, 6, 4])),
    1: (np.array([2, 3, 7, 6]), np.array([0, 1, 5, 4])),
    2: (np.array([4, 5, 7, 6]), np.array([0, 1, 3, 2])),
}

_ORIENTATION = {0: 1.0, 1: -1.0, 2: 1.0}
"""The sign turning a face's vector area around its ring from the minus cell to the plus cell
in a grid of positive :func:`~anisph.io.cornerpoint.geometry.handedness`: an I face's ring runs
along +y then +depth (normal +x), a J face's along +x then +depth (normal -y), a K face's along
+x then +y (normal +depth)."""


def _cross(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """a x b over the first axis (xyz)."""
    return np.stack(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def _ring(vertices: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Vector areas and centroids (3, m) of closed polygons (3, V, m), fanned from the mean vertex
    m: A = sum_s (v_s - m) x (v_s+1 - m) / 2; the centroid weighs each triangle's centroid by its
    area along A (exact for plane polygons)."""
    mean = vertices.mean(axis=1)
    rel = vertices - mean[:, None]
    nxt = np.concatenate([rel[:, 1:], rel[:, :1]], axis=1)
    tri = 0.5 * _cross(rel, nxt)
    area = tri.sum(axis=1)
    size = np.sqrt((area**2).sum(axis=0))
    unit = np.divide(area, size, out=np.zeros_like(area), where=size > 0)
    weight = (tri * unit[:, None]).sum(axis=0)
    total = weight.sum(axis=0)
    moment = (weight * (rel + nxt)).sum(axis=1) / 3.0
    return area, mean + np.divide(moment, total, out=np.zeros_like(moment), where=total > 0)


def _quad(ring: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Vector areas (3, m) and their sizes (m,) of bilinear faces (3, 4, m) given around their
    ring: A = (p2 - p0) x (p3 - p1) / 2, its diagonals' cross product."""
    area = 0.5 * _cross(ring[:, 2] - ring[:, 0], ring[:, 3] - ring[:, 1])
    return area, np.sqrt((area**2).sum(axis=0))


def _column_searchsorted(
    a: NDArray[np.float64], v: NDArray[np.float64], side: Literal["left", "right"]
) -> NDArray[np.int64]:
    """np.searchsorted(a[:, f], v[:, f], side) for every column f at once: a binary search over
    all columns (a's columns ascending)."""
    n, columns = a.shape
    flat = a.reshape(-1)
    column = np.arange(columns)
    lo = np.zeros(v.shape, dtype=np.int64)
    hi = np.full(v.shape, n, dtype=np.int64)
    for _ in range(n.bit_length()):
        mid = (lo + hi) // 2
        value = flat[np.minimum(mid, n - 1) * columns + column]
        right = (value < v) if side == "left" else (value <= v)
        right &= lo < hi
        lo = np.where(right, mid + 1, lo)
        hi = np.where(right, hi, mid)
    return lo


def _pillar_lines(c: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Each pillar's shallowest corner (3, ny + 1, nx + 1) and its (dx/dz, dy/dz) (2, ny + 1,
    nx + 1) towards the deepest one (0 where all its corners are at one depth), from the cells
    c (xyz, dk, dj, di, nz, ny, nx): the corners on a pillar are points of it."""
    ny, nx = c.shape[-2:]
    shallow = np.full((3, ny + 1, nx + 1), np.inf)
    deep = np.full((3, ny + 1, nx + 1), -np.inf)
    for dj in (0, 1):
        for di in (0, 1):
            on = c[:, :, dj, di].reshape(3, -1, ny, nx)  # the column's corners on the pillar
            at = (slice(None), slice(dj, dj + ny), slice(di, di + nx))
            first = np.take_along_axis(on, on[2].argmin(axis=0)[None, None], 1)[:, 0]
            last = np.take_along_axis(on, on[2].argmax(axis=0)[None, None], 1)[:, 0]
            shallow[at] = np.where(first[2] < shallow[at][2], first, shallow[at])
            deep[at] = np.where(last[2] > deep[at][2], last, deep[at])
    length = deep[2] - shallow[2]
    slope = np.divide(
        deep[:2] - shallow[:2], length, out=np.zeros((2, ny + 1, nx + 1)), where=length > 0
    )
    return shallow, slope


def _overlap(zl: NDArray[np.float64], zr: NDArray[np.float64]):
    """The overlap of the trapezoids of faces (4, m) of depths (top at t = 0, top at t = 1,
    bottom at t = 1, bottom at t = 0): its upper and lower boundary at 7 ascending t (repeated
    where the polygon has fewer vertices) and its area in the (t, z) plane.

    The height h(t) = min(bottom, bottom') - max(top, top') is concave and linear between the
    crossings of the tops and of the bottoms (the kinks); the overlap spans the t where h >= 0,
    which ends at 0, 1, a kink, or a root of h between two kinks."""

    def crossing(d0, d1):
        # The t where d0 + (d1 - d0) t changes sign inside (0, 1); 0 (a kink anyway) else.
        return np.divide(d0, d0 - d1, out=np.zeros_like(d0), where=d0 * d1 < 0)

    def bounds(t):
        upper = np.maximum(zl[0] + (zl[1] - zl[0]) * t, zr[0] + (zr[1] - zr[0]) * t)
        lower = np.minimum(zl[3] + (zl[2] - zl[3]) * t, zr[3] + (zr[2] - zr[3]) * t)
        return upper, lower

    tops = crossing(zl[0] - zr[0], zl[1] - zr[1])
    bottoms = crossing(zl[3] - zr[3], zl[2] - zr[2])
    kinks = np.stack(
        [
            np.zeros_like(tops),
            np.minimum(tops, bottoms),
            np.maximum(tops, bottoms),
            np.ones_like(tops),
        ]
    )
    upper, lower = bounds(kinks)
    h = lower - upper
    change = h[:-1] * h[1:] < 0
    step = np.divide(h[:-1], h[:-1] - h[1:], out=np.zeros_like(h[:-1]), where=change)
    roots = kinks[:-1] + (kinks[1:] - kinks[:-1]) * step
    # Kinks and roots interleaved: ascending, a root lies between its two kinks.
    t = np.empty((7,) + tops.shape)
    t[0::2], t[1::2] = kinks, roots
    inside = np.empty(t.shape, dtype=bool)
    inside[0::2], inside[1::2] = h >= 0, change
    start = np.where(inside, t, np.inf).min(axis=0)
    end = np.where(inside, t, -np.inf).max(axis=0)
    empty = ~(start <= end)
    start[empty] = end[empty] = 0.0
    t = np.clip(t, start, end)
    upper, lower = bounds(t)
    lower = np.maximum(lower, upper)  # h >= 0 on [start, end] but for rounding
    height = lower - upper
    area = 0.5 * ((t[1:] - t[:-1]) * (height[1:] + height[:-1])).sum(axis=0)
    return t, upper, lower, area


def _vertical(c, gid, active, tol, overlap_centres, sign):
    """K faces: (i, j, k) - (i, j, k + 1), both active; the upper cell's bottom face."""
    ny, nx = gid.shape[1:]
    a = gid[:-1].reshape(-1)
    b = a + nx * ny
    both = active[a] & active[b]
    a, b = a[both], b[both]
    cells = c.reshape(3, 8, -1)
    out = []
    for begin in range(0, a.size, _CHUNK):
        ca, cb = a[begin : begin + _CHUNK], b[begin : begin + _CHUNK]
        lower = cells[:, _FACES[2][0][:, None], ca]  # the upper cell's bottom face
        upper = cells[:, _FACES[2][1][:, None], cb]
        area, size = _quad(lower)
        area *= sign * _ORIENTATION[2]
        keep = size > tol * np.maximum(size, _quad(upper)[1])
        if overlap_centres:
            centre_a = centre_b = _ring(lower[:, :, keep])[1]
        else:
            centre_a, centre_b = _mean4(lower[:, :, keep]), _mean4(upper[:, :, keep])
        nnc = np.zeros(int(keep.sum()), dtype=bool)
        out.append((ca[keep], cb[keep], area[:, keep], centre_a, centre_b, nnc))
    return out


def _candidates(zl, zr, al, ar):
    """The pairs (k, k', f) of cells whose faces' depth ranges overlap, from the faces' depths
    (4, nz, F) and activity (nz, F) of the minus and the plus column of each column face f.

    With hi's running maximum down the plus column and lo's running minimum up it (both
    ascending), the k' of a k form one range, whatever the order of the layers."""
    nz, nf = al.shape
    lo_l = np.where(al, np.minimum(zl[0], zl[1]), np.inf)
    hi_l = np.where(al, np.maximum(zl[2], zl[3]), -np.inf)
    lo_r = np.where(ar, np.minimum(zr[0], zr[1]), np.inf)
    hi_r = np.where(ar, np.maximum(zr[2], zr[3]), -np.inf)
    reach = np.maximum.accumulate(hi_r, axis=0)
    rise = np.minimum.accumulate(lo_r[::-1], axis=0)[::-1]
    first = _column_searchsorted(reach, lo_l, "right").reshape(-1)
    stop = _column_searchsorted(rise, hi_l, "left").reshape(-1)
    count = np.maximum(stop - first, 0)
    left = np.repeat(np.arange(nz * nf), count)
    kr = first[left] + np.arange(left.size) - np.repeat(np.cumsum(count) - count, count)
    k, f = np.divmod(left, nf)
    both = ar[kr, f]
    return k[both], kr[both], f[both]


def _mean4(faces: NDArray[np.float64]) -> NDArray[np.float64]:
    """The mean of the 4 corners of faces (3, 4, m)."""
    return 0.25 * (faces[:, 0] + faces[:, 1] + faces[:, 2] + faces[:, 3])


def _lateral(direction, c, gid, active, lines, tol, overlap_centres, sign):
    """I (direction 0) or J (1) faces between the columns on either side of each pillar pair."""
    nz, ny, nx = gid.shape
    if direction == 0:
        minus, plus = np.s_[:, :, : nx - 1], np.s_[:, :, 1:]
        # The pillars (t = 0, t = 1) of the face between columns (i, j) and (i + 1, j).
        p0, p1 = np.s_[:, :ny, 1:nx], np.s_[:, 1:, 1:nx]
    else:
        minus, plus = np.s_[:, : ny - 1, :], np.s_[:, 1:, :]
        p0, p1 = np.s_[:, 1:ny, :nx], np.s_[:, 1:ny, 1:]
    face_l, face_r = _FACES[direction]
    gl, gr = gid[minus].reshape(nz, -1), gid[plus].reshape(nz, -1)
    nf = gl.shape[1]
    # Each column face's cells' faces (xyz, 4, nz, F), on both sides.
    cells = c.reshape(3, 8, nz, ny, nx)
    faces_l = cells[:, face_l][(slice(None), slice(None)) + minus].reshape(3, 4, nz * nf)
    faces_r = cells[:, face_r][(slice(None), slice(None)) + plus].reshape(3, 4, nz * nf)
    zl, zr = faces_l[2].reshape(4, nz, nf), faces_r[2].reshape(4, nz, nf)
    al, ar = active[gl], active[gr]
    # Matching faces (the same 4 depths, so the same corners) first, without searching.
    same = (zl == zr).all(axis=0) & al & ar
    match = np.flatnonzero(same)
    face = faces_l[:, :, match]
    area, size = _quad(face)
    keep = size > tol * size
    centre = _ring(face[:, :, keep])[1] if overlap_centres else _mean4(face[:, :, keep])
    out = [
        (
            gl.reshape(-1)[match[keep]],
            gr.reshape(-1)[match[keep]],
            sign * _ORIENTATION[direction] * area[:, keep],
            centre,
            centre,
            np.zeros(int(keep.sum()), dtype=bool),
        )
    ]
    k, kr, f = _candidates(zl, zr, al, ar)
    general = (k != kr) | ~same[k, f]
    k, kr, f = k[general], kr[general], f[general]
    shallow, slope = lines
    x0, s0 = shallow[p0].reshape(3, -1), slope[p0].reshape(2, -1)
    x1, s1 = shallow[p1].reshape(3, -1), slope[p1].reshape(2, -1)

    def surface(ts, zs, on):
        # The points (xyz, V, m) at (t, z) (V, m) on the ruled surfaces (1 - t) P0(z) + t P1(z)
        # of the column faces ``on``.
        points = np.empty((3,) + ts.shape)
        for axis in range(2):
            at0 = x0[axis, on] + (zs - x0[2, on]) * s0[axis, on]
            at1 = x1[axis, on] + (zs - x1[2, on]) * s1[axis, on]
            points[axis] = (1.0 - ts) * at0 + ts * at1
        points[2] = zs
        return points

    for begin in range(0, f.size, _CHUNK):
        part = slice(begin, begin + _CHUNK)
        t, upper, lower, plane = _overlap(zl[:, k[part], f[part]], zr[:, kr[part], f[part]])
        hit = np.flatnonzero(plane > 0)
        ck, ckr, cf = k[part][hit], kr[part][hit], f[part][hit]
        t, upper, lower = t[:, hit], upper[:, hit], lower[:, hit]
        area, centre = np.empty((3, hit.size)), np.empty((3, hit.size))
        # Where neither the tops nor the bottoms cross and the overlap spans the whole face (a
        # constant throw, flat layers), the overlap is the quadrilateral at t = 0 and t = 1.
        quad = (t[5] == 0) & (t[6] == 1)
        ring = np.stack([t[0, quad], t[6, quad], t[6, quad], t[0, quad]])
        depths = np.stack([upper[0, quad], upper[6, quad], lower[6, quad], lower[0, quad]])
        corners = surface(ring, depths, cf[quad])
        area[:, quad] = _quad(corners)[0]
        if overlap_centres:
            centre[:, quad] = _ring(corners)[1]
        polygon = ~quad
        # The others: their vertices along the top, then back along the bottom.
        ts = np.concatenate([t[:, polygon], t[::-1, polygon]])
        zs = np.concatenate([upper[:, polygon], lower[::-1, polygon]])
        area[:, polygon], centre[:, polygon] = _ring(surface(ts, zs, cf[polygon]))
        area *= sign * _ORIENTATION[direction]
        size = np.sqrt((area**2).sum(axis=0))
        face_a = faces_l[:, :, ck * nf + cf]
        face_b = faces_r[:, :, ckr * nf + cf]
        keep = size > tol * np.maximum(_quad(face_a)[1], _quad(face_b)[1])
        if overlap_centres:
            centre_a = centre_b = centre[:, keep]
        else:
            centre_a, centre_b = _mean4(face_a[:, :, keep]), _mean4(face_b[:, :, keep])
        ga, gb = gl[ck[keep], cf[keep]], gr[ckr[keep], cf[keep]]
        out.append((ga, gb, area[:, keep], centre_a, centre_b, ck[keep] != ckr[keep]))
    return out


def connections(
    shape: tuple[int, int, int],
    corners: ArrayLike,
    active: ArrayLike,
    multipliers: ArrayLike | None = None,
    *,
    tol: float = 1e-9,
    face_centres: Literal["cell", "overlap"] = "cell",
) -> Connections:
    """The faces between the active cells of a corner-point grid.

    - K faces: cells (i, j, k) and (i, j, k + 1), both active (no connection through an inactive
      cell); area vector the vector area of the upper cell's bottom face, for a bilinear face
      with corners p0, p1, p2, p3 in the record's order A = (p3 - p0) x (p2 - p1) / 2.
    - I and J faces: a cell of one column and every cell of the next column along I (J) whose
      face on their two shared pillars overlaps its own (see the module's notes); area vector that
      of the overlap, the full face where the faces match. Non-neighbour connections where the
      layers k differ.

    Area vectors point from ``a`` (the minus side: smaller i, j or k) to ``b``, whatever the
    grid's :func:`~anisph.io.cornerpoint.geometry.handedness`. A face whose area is <= ``tol``
    times the larger of the two cells' faces is dropped (faces that only touch along an edge).

    Parameters
    ----------
    shape : (nx, ny, nz)
    corners : (nx ny nz, 8, 3) float
        The corners of every global cell (:func:`~anisph.io.cornerpoint.geometry.pillar_corners`).
    active : (nx ny nz,) bool
    multipliers : (nx ny nz, 6) float, optional
        Per global cell, the multipliers of its X+, X-, Y+, Y-, Z+, Z- faces (MULTX, MULTX-, MULTY,
        MULTY-, MULTZ, MULTZ-); a connection's multiplier is M[a, plus face of its direction]
        M[b, minus face]. Default 1.
    tol : float, optional
        Relative area below which a face is dropped, in [0, 1).
    face_centres : "cell" or "overlap", optional
        The centres of the record's ``centre_a`` and ``centre_b``: each cell's own face, the mean
        of its 4 corners (Eclipse's convention, the default), or both the centroid of the shared
        face (the overlap across a fault).

    Returns
    -------
    Connections
        ``a``, ``b`` active indices (position among the active cells in global order), sorted
        by (a, b, direction).
    """
    nx, ny, nz = grid_shape(shape)
    n = nx * ny * nz
    cells = np.asarray(corners, dtype=np.float64)
    if cells.shape != (n, 8, 3):
        raise ValueError(f"corners must be (nx ny nz, 8, 3) = ({n}, 8, 3), got {cells.shape}")
    if not np.isfinite(cells).all():
        raise ValueError("corners: all coordinates must be finite")
    active = np.asarray(active)
    if active.dtype != np.bool_:
        raise TypeError(f"active must be a boolean array, got dtype {active.dtype}")
    if active.shape != (n,):
        raise ValueError(f"active must be (nx ny nz,) = ({n},), got {active.shape}")
    if multipliers is None:
        mult = np.ones((n, 6))
    else:
        mult = np.asarray(multipliers, dtype=np.float64)
        if mult.shape != (n, 6):
            raise ValueError(f"multipliers must be (nx ny nz, 6) = ({n}, 6), got {mult.shape}")
        if not (np.isfinite(mult).all() and (mult >= 0).all()):
            raise ValueError("multipliers must be finite and >= 0")
    if not (isinstance(tol, float | int) and np.isfinite(tol) and 0.0 <= tol < 1.0):
        raise ValueError(f"tol must be in [0, 1), got {tol!r}")
    if face_centres not in ("cell", "overlap"):
        raise ValueError(f"face_centres must be 'cell' or 'overlap', got {face_centres!r}")
    overlap_centres = face_centres == "overlap"
    sign = handedness(cells, active)
    c = component_major(cells).reshape(3, 2, 2, 2, nz, ny, nx)
    gid = np.arange(n).reshape(nz, ny, nx)
    lines = _pillar_lines(c)
    parts = []
    for direction in (0, 1, 2):
        if direction == 2:
            found = _vertical(c, gid, active, tol, overlap_centres, sign)
        else:
            found = _lateral(direction, c, gid, active, lines, tol, overlap_centres, sign)
        parts += [p + (np.full(p[0].size, direction, dtype=np.int8),) for p in found]
    # The matching I faces always give a part (empty where nx = 1): parts is never empty.
    ga, gb, area, ca, cb, nnc, direction = (np.concatenate(p, axis=-1) for p in zip(*parts))
    index = np.cumsum(active) - 1
    a, b = index[ga], index[gb]
    multiplier = mult[ga, 2 * direction] * mult[gb, 2 * direction + 1]
    # One key for (a, b, direction): an argsort of int64 is several times faster than lexsort.
    m = int(active.sum())
    order = np.argsort((a * m + b) * 3 + direction, kind="stable")
    return Connections(
        a=a[order].astype(np.int64),
        b=b[order].astype(np.int64),
        direction=direction[order],
        area=area.T[order],
        centre_a=ca.T[order],
        centre_b=cb.T[order],
        multiplier=multiplier[order],
        nnc=nnc[order],
    )
