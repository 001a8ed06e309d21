"""The cells of voronoi (theory §12.1): in the frame y = S r, the Voronoi cells of the particles
clipped to the box, from the Delaunay triangulation of the particles and their mirror images
across the box's faces (the dual areas of its edges, in 2D and 3D), or, on a tensor-grid cloud,
the boxes between the grid lines' mid-points without triangulation (:func:`lattice_cells`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import Delaunay, QhullError

from ...core.hashing import GOLDEN_GAMMA, splitmix64
from ...core.progress import Reporter
from .patches import Patches, box_patches

FLAT = 1e-12
"""Simplices whose volume is below this fraction of spacing^d are dropped as flat."""


NEAR_PLANE = 1e-6
"""A particle this close to a box face (in spacings) has no image across it: the image would
nearly coincide with it."""


MIRROR_LAYERS = 2.5
"""Particles within this many (stretched) spacings of a box face are mirrored across it."""


JOGGLE = 1e-7
"""Relative random offset (units of the stretched spacing) that breaks the co-sphericity of 3D
lattices before the triangulation: Qhull's time on an exact cubic lattice grows tens of times."""


LATTICE_TOLERANCE = 1e-9
"""Coordinates equal to this fraction of the box's extent lie on one grid line (the lattice
test)."""


AREA_FLOOR = 1e-12
"""Faces smaller than this fraction of the mean face are dropped (round-off of co-spherical
points, and the joggle's slivers)."""


CHUNK = 1 << 20
"""Simplices (and pairs of the series integral) per block of the vectorised work: bounds its
memory."""


def check_box(
    boundary: NDArray[np.bool_], on_box: NDArray[np.bool_], pts: NDArray[np.float64]
) -> None:
    off = boundary & ~on_box.any(axis=1)
    if off.any():
        k = int(np.flatnonzero(off)[0])
        raise ValueError(
            f"scheme 'voronoi' clips its cells to the cloud's bounding box, but boundary particle "
            f"{k} at {pts[k].tolist()} is not on it ({int(off.sum())} such particles): give the "
            "cloud its domain (anisph.fill, ParticleCloud(domain=...)) or its boundary particles' "
            "outward normals, which clip the cells by their tangent planes"
        )


@dataclass(frozen=True)
class Cells:
    """The clipped cells of a cloud in y.

    Attributes
    ----------
    a, b : (F,) the pairs of particles that share a face
    area : (F,) the faces' areas in y (halved where both particles lie on one box face)
    volume : (N,) the cells' volumes where they are lattice boxes, else None (the pyramids on
        the faces give them)
    patches : the cells' patches on the box faces
    images : the number of mirror images triangulated
    smallest : the smallest face's area relative to the mean
    method : "lattice" or "delaunay"
    """

    a: NDArray[np.int64]
    b: NDArray[np.int64]
    area: NDArray[np.float64]
    volume: NDArray[np.float64] | None
    patches: Patches
    images: int
    smallest: float
    method: str


def clipped_cells(
    pts: NDArray[np.float64],
    y: NDArray[np.float64],
    metric: NDArray[np.float64],
    box: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_]],
    boundary: NDArray[np.bool_],
    spacing: float,
    anisotropy: float,
    lattice: bool,
    progress: Reporter | None = None,
) -> Cells:
    """The Voronoi cells of the points ``y = pts @ metric`` clipped to the box (lo, hi, on_low,
    on_high of :func:`anisph.operators.frame.box_faces`): boxes without triangulation where the
    points are a lattice's (and ``lattice`` allows it: a part of a cloud takes the whole's
    answer), else the dual of the Delaunay triangulation of the points and their mirror images
    across the box's faces, as far from each face as a cell reaches (``spacing`` the stretched
    spacing times sqrt(``anisotropy``)).
    """
    lo, hi, on_low, on_high = box
    n, d = pts.shape
    boxes = rectilinear_faces(pts, metric, lo, hi) if lattice else None
    if boxes is not None:
        # A lattice (a subset of a tensor grid missing at most edge and corner nodes) has boxes
        # for cells: no triangulation.
        a, b, area, volume = boxes
        return Cells(a, b, area, volume, Patches.empty(d), 0, 1.0, "lattice")
    # A cell next to a face reaches about one stretched spacing times the metric's anisotropy
    # ratio from it: mirror that far (every particle, for a strong anisotropy).
    reach = spacing * np.sqrt(anisotropy)
    images, sources, faces = mirror_images(y, on_low, on_high, lo, hi, metric, reach)
    a, b, area, moment = delaunay_faces(pts, y, images, sources, faces, spacing, progress)
    patches = box_patches(a, b, area, moment, n, pts, y, lo, hi, metric, boundary, on_low, on_high)
    keep = (a < n) & (b < n)
    a, b = a[keep], b[keep]
    # A face between two particles on the same box face is cut in half by it (in quarters on an
    # edge): the diagram is symmetric about the face.
    shared = ((on_low[a] & on_low[b]) | (on_high[a] & on_high[b])).sum(axis=1)
    return particle_cells(a, b, area[keep] * 0.5**shared, patches, len(images))


def delaunay_faces(
    pts: NDArray[np.float64],
    y: NDArray[np.float64],
    images: NDArray[np.float64],
    sources: NDArray[np.int64],
    walls: NDArray[np.int64],
    spacing: float,
    progress: Reporter | None = None,
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """The dual faces (a, b, area, moment) of the Delaunay triangulation of the points ``y`` and
    their mirror ``images`` (image k of particle ``sources[k]`` across wall ``walls[k]``): in 3D
    triangulated jogged (:func:`joggle`), the faces those of the exact points."""
    allpts = np.vstack([y, images]) if len(images) else y
    if y.shape[1] == 3:
        allpts = allpts + JOGGLE * spacing * joggle(pts, sources, walls)
    if progress is not None:
        progress(f"voronoi: Delaunay of {len(allpts)} points ({len(images)} mirror images)")
    d = y.shape[1]
    try:
        tri = Delaunay(allpts, qhull_options="Qbb Qc Qz Q12" if d == 3 else "Qbb Qc Qz")
    except QhullError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ValueError(
            f"voronoi: the Delaunay triangulation of {len(allpts)} points ({len(images)} mirror "
            f"images) failed in qhull ({first}); the points are too nearly degenerate in the "
            "metric frame (cells far thinner than wide under a strongly anisotropic M): a grid's "
            "cloud with its cells (faces=False) takes the grid's faces instead"
        ) from None
    simplices = proper(allpts, tri.simplices, spacing)
    return (dual_areas_2d if d == 2 else dual_areas_3d)(allpts, simplices)


def particle_cells(
    a: NDArray[np.int64],
    b: NDArray[np.int64],
    area: NDArray[np.float64],
    patches: Patches,
    images: int,
) -> Cells:
    """The :class:`Cells` of the faces a-b between particles with their areas: faces below
    AREA_FLOOR of the mean area (round-off of the triangulation) dropped."""
    mean_area = float(np.mean(np.abs(area))) if len(area) else 1.0
    smallest = float(area.min() / mean_area) if len(area) else 0.0
    live = area > AREA_FLOOR * mean_area
    return Cells(a[live], b[live], area[live], None, patches, images, smallest, "delaunay")


def lattice_cells(
    pts: NDArray[np.float64],
    metric: NDArray[np.float64],
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
) -> bool:
    """Whether :meth:`Voronoi.assemble` takes box cells for these points (the nodes of a tensor
    grid, missing at most edge and corner nodes, and S diagonal) instead of triangulating them."""
    return rectilinear_faces(pts, metric, lower, upper) is not None


def rectilinear_faces(
    pts: NDArray[np.float64],
    metric: NDArray[np.float64],
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]] | None:
    """(a, b, area, volumes) of the box cells when the particles are the nodes of a tensor grid
    (every node present but edge and corner ones, as on a reservoir grid's cloud) and S is
    diagonal; None otherwise. Cells are the boxes between the mid-points of the grid lines in y;
    faces join nodes that are neighbours along an axis."""
    n, d = pts.shape
    scale = float(np.abs(metric).max())
    if np.abs(metric - np.diag(np.diag(metric))).max() > 1e-12 * scale:
        return None
    extent = float(np.max(hi - lo))
    index = np.empty((n, d), dtype=np.int64)
    lines = []
    for axis in range(d):
        key = np.round((pts[:, axis] - lo[axis]) / extent / LATTICE_TOLERANCE)
        values, inverse = np.unique(key, return_inverse=True)
        if len(values) < 2:
            return None
        index[:, axis] = inverse.ravel()
        centre = np.bincount(index[:, axis], weights=pts[:, axis]) / np.bincount(index[:, axis])
        lines.append(centre * metric[axis, axis])
    sizes = tuple(len(c) for c in lines)
    total = int(np.prod(sizes))
    if total > 2 * n + 8 * sum(sizes) ** (d - 1):
        return None
    flat = np.ravel_multi_index(tuple(index.T), sizes)
    lookup = np.full(total, -1, dtype=np.int64)
    lookup[flat] = np.arange(n)
    if (lookup >= 0).sum() != n:
        return None
    missing = np.flatnonzero(lookup < 0)
    if len(missing):
        at = np.stack(np.unravel_index(missing, sizes), axis=1)
        extremes = ((at == 0) | (at == np.array(sizes) - 1)).sum(axis=1)
        if (extremes < 2).any():
            return None
    widths = []
    for c in lines:
        mid = 0.5 * (c[1:] + c[:-1])
        w = np.empty(len(c))
        w[0], w[-1] = mid[0] - c[0], c[-1] - mid[-1]
        w[1:-1] = np.diff(mid)
        widths.append(w)
    parts_a, parts_b, parts_area = [], [], []
    for axis in range(d):
        src = np.flatnonzero(index[:, axis] < sizes[axis] - 1)
        step = index[src].copy()
        step[:, axis] += 1
        dst = lookup[np.ravel_multi_index(tuple(step.T), sizes)]
        src, dst = src[dst >= 0], dst[dst >= 0]
        area = np.ones(len(src))
        for other in range(d):
            if other != axis:
                area *= widths[other][index[src, other]]
        parts_a.append(src)
        parts_b.append(dst)
        parts_area.append(area)
    volume = np.ones(n)
    for axis in range(d):
        volume *= widths[axis][index[:, axis]]
    return np.concatenate(parts_a), np.concatenate(parts_b), np.concatenate(parts_area), volume


def mirror_images(
    y: NDArray[np.float64],
    on_low: NDArray[np.bool_],
    on_high: NDArray[np.bool_],
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    metric: NDArray[np.float64],
    reach: float,
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]]:
    """Reflections in y, across each box face, of the particles within MIRROR_LAYERS ``reach`` of
    it, excluding the particles on the face itself; with the particle and the face (2 axis + 1
    for the high one) of each image.

    Single reflections only: an image across one face never beats its own particle inside the box
    (reflection moves it to the far side), so with every particle that a face's cells reach
    mirrored across it, the cells inside are exactly the unclipped ones cut by the box. A
    composition of two reflections is a rotation in y (faces at an oblique angle) and can land
    inside the box.
    """
    inv = np.linalg.inv(metric)
    out, sources, faces = [], [], []
    for axis in range(y.shape[1]):
        # The face r_a = c is the plane nu . y = c, nu = S^-1 e_a; the reflection in y is the
        # orthogonal one, so that the bisector of a particle and its image is the face.
        nu = inv[:, axis]
        norm = float(nu @ nu)
        for high, value, on in ((0, lo[axis], on_low[:, axis]), (1, hi[axis], on_high[:, axis])):
            offset = y @ nu - value
            dist = np.abs(offset) / np.sqrt(norm)
            near = (dist <= MIRROR_LAYERS * reach) & (dist > NEAR_PLANE * reach) & ~on
            if near.any():
                out.append(y[near] - 2.0 * (offset[near] / norm)[:, None] * nu[None, :])
                sources.append(np.flatnonzero(near))
                faces.append(np.full(int(near.sum()), 2 * axis + high))
    if not out:
        empty = np.zeros(0, dtype=np.int64)
        return np.empty((0, y.shape[1])), empty, empty
    return np.vstack(out), np.concatenate(sources), np.concatenate(faces)


def joggle(
    pts: NDArray[np.float64], sources: NDArray[np.int64], faces: NDArray[np.int64]
) -> NDArray[np.float64]:
    """Offsets of unit variance, uniform per axis, for the particles and then their mirror
    images, each a hash of the particle's coordinates (and of the face of an image): a function of
    the point, not of its place in the array, so that a part of the cloud gets the offsets the
    whole does (:class:`Frame`)."""
    n, d = pts.shape
    bits = np.ascontiguousarray(pts).view(np.uint64)
    key = np.zeros(n, dtype=np.uint64)
    for a in range(d):
        key = splitmix64(key ^ bits[:, a])
    keys = np.concatenate([key, splitmix64(key[sources] ^ faces.astype(np.uint64))])
    out = np.empty((len(keys), d))
    with np.errstate(over="ignore"):
        for a in range(d):
            word = splitmix64(keys + np.uint64(a + 1) * GOLDEN_GAMMA) >> np.uint64(11)
            out[:, a] = word * 2.0**-53
    return (2.0 * out - 1.0) * np.sqrt(3.0)


def _accumulate(
    parts_a: list[NDArray[np.int64]],
    parts_b: list[NDArray[np.int64]],
    parts_s: list[NDArray[np.float64]],
    parts_m: list[NDArray[np.float64]],
    n: int,
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """Sum the signed pieces (and their first moments) of each face over the simplices."""
    a, b = np.concatenate(parts_a), np.concatenate(parts_b)
    s, moment = np.concatenate(parts_s), np.concatenate(parts_m)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    key = lo.astype(np.int64) * n + hi
    uniq, inverse = np.unique(key, return_inverse=True)
    total = np.bincount(inverse, weights=s, minlength=len(uniq))
    moments = np.stack(
        [
            np.bincount(inverse, weights=moment[:, k], minlength=len(uniq))
            for k in range(moment.shape[1])
        ],
        axis=1,
    )
    return uniq // n, uniq % n, total, moments


def dual_areas_2d(
    y: NDArray[np.float64], simplices: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """Lengths of the Voronoi edges dual to the Delaunay edges (sum over the one or two triangles
    of the signed distance from the edge's midpoint to the circumcentre) and their first
    moments."""
    p = y[simplices]
    centre = _circumcentre(p)
    parts_a, parts_b, parts_s, parts_m = [], [], [], []
    for i, j, o in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        mid = 0.5 * (p[:, i] + p[:, j])
        edge = p[:, j] - p[:, i]
        normal = np.stack([-edge[:, 1], edge[:, 0]], axis=1)
        normal /= np.linalg.norm(normal, axis=1)[:, None]
        toward = np.sign(np.einsum("ta,ta->t", p[:, o] - mid, normal))
        length = np.einsum("ta,ta->t", centre - mid, normal) * toward
        parts_s.append(length)
        parts_m.append(length[:, None] * 0.5 * (mid + centre))
        parts_a.append(simplices[:, i])
        parts_b.append(simplices[:, j])
    return _accumulate(parts_a, parts_b, parts_s, parts_m, len(y))


def proper(
    y: NDArray[np.float64], simplices: NDArray[np.int64], spacing: float
) -> NDArray[np.int64]:
    """The simplices of nonzero volume (Qhull may return flat ones for co-linear or co-planar
    points; they bound no cell)."""
    p = y[simplices]
    e = p[:, 1:] - p[:, :1]
    volume = np.abs(np.linalg.det(e))
    return simplices[volume > FLAT * spacing ** y.shape[1]]


def _circumcentre(p: NDArray[np.float64]) -> NDArray[np.float64]:
    """Circumcentres of simplices p (T, d+1, d): 2 (p_k - p_0) . c' = |p_k - p_0|^2."""
    e = p[:, 1:] - p[:, :1]
    rhs = 0.5 * np.einsum("tka,tka->tk", e, e)
    return p[:, 0] + np.linalg.solve(e, rhs[..., None])[..., 0]


def _cross(u: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    out = np.empty_like(u)
    out[:, 0] = u[:, 1] * v[:, 2] - u[:, 2] * v[:, 1]
    out[:, 1] = u[:, 2] * v[:, 0] - u[:, 0] * v[:, 2]
    out[:, 2] = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
    return out


def _dot(u: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    return u[:, 0] * v[:, 0] + u[:, 1] * v[:, 1] + u[:, 2] * v[:, 2]


def _triangle_centre(
    p: NDArray[np.float64], q: NDArray[np.float64], r: NDArray[np.float64]
) -> NDArray[np.float64]:
    a, b = q - p, r - p
    axb = _cross(a, b)
    num = _dot(a, a)[:, None] * _cross(b, axb) + _dot(b, b)[:, None] * _cross(axb, a)
    return p + num / (2.0 * _dot(axb, axb))[:, None]


# Edge (i, j) of a tetrahedron, its other vertices (k, m): the faces ijk and ijm are those
# opposite m and k.
_EDGES_3D = ((0, 1, 2, 3), (0, 2, 1, 3), (0, 3, 1, 2), (1, 2, 0, 3), (1, 3, 0, 2), (2, 3, 0, 1))


_FACES_3D = ((1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2))


def dual_areas_3d(
    y: NDArray[np.float64], simplices: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """Areas of the Voronoi faces dual to the Delaunay edges and their first moments: per
    tetrahedron and edge (a, b) the two signed triangles (midpoint, circumcentre of the face abc
    or abd, circumcentre of the tetrahedron), projected on the edge and oriented by the
    tetrahedron."""
    parts_a, parts_b, parts_s, parts_m = [], [], [], []
    for start in range(0, len(simplices), CHUNK):
        s = simplices[start : start + CHUNK]
        p = y[s]
        centre = _circumcentre(p)
        # The circumcentre of the face opposite each vertex, once per tetrahedron.
        faces = [_triangle_centre(p[:, u], p[:, v], p[:, w]) for u, v, w in _FACES_3D]
        for i, j, k, m in _EDGES_3D:
            pa, pb = p[:, i], p[:, j]
            mid = 0.5 * (pa + pb)
            e = pb - pa
            e /= np.sqrt(_dot(e, e))[:, None]
            orient = np.sign(_dot(_cross(p[:, k] - mid, p[:, m] - mid), e))
            f1, f2 = faces[m], faces[k]
            ct = centre - mid
            a1 = 0.5 * _dot(_cross(f1 - mid, ct), e) * orient
            a2 = 0.5 * _dot(_cross(ct, f2 - mid), e) * orient
            parts_s.append(a1 + a2)
            parts_m.append(
                a1[:, None] * (mid + f1 + centre) / 3.0 + a2[:, None] * (mid + centre + f2) / 3.0
            )
            parts_a.append(s[:, i])
            parts_b.append(s[:, j])
    return _accumulate(parts_a, parts_b, parts_s, parts_m, len(y))
