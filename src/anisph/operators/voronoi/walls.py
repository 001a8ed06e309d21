"""The cells of voronoi on a cloud's own domain (theory §15.2): in y = S r, the Voronoi cells of
the particles clipped by the domain's boundary, from the Delaunay triangulation of the particles
and their mirror images across the walls within reach of each.

A wall is a plane n . r = c (n the outward unit normal in r). On a faceted boundary
(:attr:`anisph.core.domains.Domain.facets`) the walls are the facets' planes, and a particle is
mirrored across every plane whose facets lie within reach of it; on a curved one, across the
tangent plane at its closest boundary point. In y the reflection is the orthogonal one across the
plane's image (normal S^-1 n), so that the bisector of a particle and its image is the wall.
Images that land inside the domain are dropped: a plane of a re-entrant corner passes through the
domain, and a reflection across it would put a particle where the domain has its own.

Particles on the boundary (|phi| below :data:`ON_WALL` spacings) are not mirrored across the walls
they lie on: the diagram is symmetric about such a wall, their cells straddle it, and a face
between two particles on one wall is halved (on a box this is the rule of
:mod:`~anisph.operators.voronoi.cells`).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from ...core.cloud import ParticleCloud
from ...core.domains import Domain, Facets, Tangents
from ...core.progress import Reporter
from ..frame import box_faces
from .cells import (
    MIRROR_LAYERS,
    NEAR_PLANE,
    Cells,
    delaunay_faces,
    particle_cells,
)
from .patches import Patches, nearest_on_walls

ON_WALL = 1e-6
"""A particle within this many spacings of the boundary lies on it."""

PATCH_TOLERANCE = 1e-6
"""A face centroid within this many spacings of a plane lies on it (the 3D joggle moves centroids
by about 1e-7 spacings)."""

DUPLICATE = 1e-9
"""Images closer than this many spacings are one point (the images of two particles across the
two walls of a re-entrant corner can coincide)."""


def clipping_domain(cloud: ParticleCloud) -> Domain | None:
    """The domain a cloud's cells are clipped by where it is not the bounding box: the cloud's
    own (:attr:`ParticleCloud.domain`) unless that is a box; else, where some boundary particle
    lies off the bounding box and the boundary particles have normals, the tangent planes of the
    boundary particles (:class:`~anisph.core.domains.tangents.Tangents`); else None (the box)."""
    domain = cloud.domain
    if domain is not None:
        return None if domain.is_box else domain
    boundary = cloud.boundary
    if cloud.normals is None or cloud.dim not in (2, 3) or not boundary.any():
        return None
    _, _, on_low, on_high = box_faces(cloud.points)
    if (on_low | on_high).any(axis=1)[boundary].all():
        return None
    return Tangents(cloud.points[boundary], cloud.normals[boundary], float(cloud.volumes.sum()))


def check_domain(
    domain: Domain,
    pts: NDArray[np.float64],
    boundary: NDArray[np.bool_],
    spacing: float,
    scheme: str = "voronoi",
) -> NDArray[np.float64]:
    """phi at the particles; ValueError (naming ``scheme``) for a boundary particle off the
    domain's boundary or a particle outside the domain."""
    phi = domain.distance(pts)
    tol = ON_WALL * spacing
    off = boundary & (np.abs(phi) > tol)
    if off.any():
        k = int(np.flatnonzero(off)[0])
        raise ValueError(
            f"scheme {scheme!r} clips its cells by the cloud's domain, but boundary particle {k} "
            f"at {pts[k].tolist()} is not on its boundary (phi = {phi[k]:.3g}; {int(off.sum())} "
            "such particles)"
        )
    out = phi > tol
    if out.any():
        k = int(np.flatnonzero(out)[0])
        raise ValueError(
            f"particle {k} at {pts[k].tolist()} lies outside the cloud's domain (phi = "
            f"{phi[k]:.3g}; {int(out.sum())} such particles)"
        )
    return phi


def simplex_distance(x: NDArray[np.float64], s: NDArray[np.float64]) -> NDArray[np.float64]:
    """|x - s(x)|, s(x) the closest point of the simplex s to x: for each row, x (K, d) and
    s (K, d, d) a segment (2D) or triangle (3D). The triangle's closest point is the projection
    onto its plane when that lies inside, else the closest point of its three edges."""
    if x.shape[1] == 2:
        return _segment_distance(x, s[:, 0], s[:, 1])
    a, b, c = s[:, 0], s[:, 1], s[:, 2]
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n, axis=1)[:, None]
    h = np.einsum("ka,ka->k", x - a, n)
    q = x - h[:, None] * n
    inside = np.ones(len(x), dtype=bool)
    for p0, p1 in ((a, b), (b, c), (c, a)):
        inside &= np.einsum("ka,ka->k", np.cross(p1 - p0, q - p0), n) >= 0.0
    edges = np.minimum(
        np.minimum(_segment_distance(x, a, b), _segment_distance(x, b, c)),
        _segment_distance(x, c, a),
    )
    return np.where(inside, np.abs(h), edges)


def _segment_distance(
    x: NDArray[np.float64], a: NDArray[np.float64], b: NDArray[np.float64]
) -> NDArray[np.float64]:
    e = b - a
    t = np.clip(np.einsum("ka,ka->k", x - a, e) / np.einsum("ka,ka->k", e, e), 0.0, 1.0)
    return np.linalg.norm(x - a - t[:, None] * e, axis=1)


def plane_incidence(
    facets: Facets, pts: NDArray[np.float64], candidates: NDArray[np.int64], radius: float
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
    """(particle, plane, distance) for every candidate particle within ``radius`` of a facet of a
    plane, the distance to the nearest of that plane's facets."""
    s = facets.simplices
    centre = s.mean(axis=1)
    rho = np.linalg.norm(s - centre[:, None], axis=2).max(axis=1)
    tree = cKDTree(pts[candidates])
    hits = tree.query_ball_point(centre, rho + radius)
    count = np.fromiter((len(h) for h in hits), dtype=np.int64, count=len(hits))
    if not count.sum():
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, np.zeros(0)
    simplex = np.repeat(np.arange(len(s)), count)
    particle = candidates[np.concatenate([np.asarray(h, dtype=np.int64) for h in hits])]
    dist = simplex_distance(pts[particle], s[simplex])
    keep = dist <= radius
    particle, plane, dist = particle[keep], facets.plane[simplex[keep]], dist[keep]
    # The nearest facet of each plane: sort by distance, keep the first of each pair.
    order = np.lexsort((dist, plane, particle))
    particle, plane, dist = particle[order], plane[order], dist[order]
    first = np.ones(len(particle), dtype=bool)
    first[1:] = (particle[1:] != particle[:-1]) | (plane[1:] != plane[:-1])
    return particle[first], plane[first], dist[first]


def domain_cells(
    pts: NDArray[np.float64],
    y: NDArray[np.float64],
    metric: NDArray[np.float64],
    domain: Domain,
    boundary: NDArray[np.bool_],
    spacing: float,
    spacing_y: float,
    anisotropy: float,
    progress: Reporter | None = None,
    scheme: str = "voronoi",
) -> tuple[Cells, sp.csr_matrix]:
    """The cells of ``y = pts @ metric`` clipped by ``domain`` (module docstring), and the
    particles' incidence on the walls, (N, P) (P = 1 for a curved boundary): the walls each
    particle lies on. ``spacing`` is the cloud's in r, ``spacing_y`` the stretched one; a cell
    reaches about ``spacing_y`` sqrt(``anisotropy``) from a wall."""
    n, d = pts.shape
    inv = np.linalg.inv(metric)
    phi = check_domain(domain, pts, boundary, spacing, scheme)
    tol = ON_WALL * spacing
    reach_y = MIRROR_LAYERS * spacing_y * np.sqrt(anisotropy)
    # |r - r'| <= |S^-1| |y - y'|: the particles within reach in y are within this in r.
    reach_r = reach_y * float(np.linalg.norm(inv, 2))
    near = np.flatnonzero(phi >= -reach_r)
    facets = domain.facets
    if facets is not None:
        particle, plane, dist = plane_incidence(facets, pts, near, reach_r)
        nu, offset = facets.normal[plane], facets.offset[plane]
        on_plane = dist <= tol
        incidence = sp.csr_matrix(
            (np.ones(int(on_plane.sum())), (particle[on_plane], plane[on_plane])),
            shape=(n, facets.count),
        )
        src, wall = particle[~on_plane], plane[~on_plane]
        nu, offset = nu[~on_plane], offset[~on_plane]
    else:
        on = np.abs(phi) <= tol
        incidence = sp.csr_matrix(on.astype(np.float64)[:, None])
        src = near[~on[near]]
        foot, nu = domain.closest(pts[src])
        offset = np.einsum("ka,ka->k", foot, nu)
        wall = np.zeros(len(src), dtype=np.int64)
    # The reflection in y across (S^-1 n) . y = c.
    nu_y = nu @ inv
    norm = np.einsum("ka,ka->k", nu_y, nu_y)
    gap = np.einsum("ka,ka->k", y[src], nu_y) - offset
    dist_y = np.abs(gap) / np.sqrt(norm)
    keep = (dist_y <= reach_y) & (dist_y > NEAR_PLANE * spacing_y)
    src, wall, nu_y, norm, gap = src[keep], wall[keep], nu_y[keep], norm[keep], gap[keep]
    images = y[src] - 2.0 * (gap / norm)[:, None] * nu_y
    # An image must lie outside, and no nearer to the rest of the boundary than to its own wall
    # (at a re-entrant corner it would take part of the domain next to the other wall).
    depth = domain.distance(images @ inv)
    if facets is not None:
        own = np.abs(np.einsum("ka,ka->k", pts[src], nu[keep]) - offset[keep])
        outside = depth >= own - tol
    else:
        outside = depth > tol
    src, wall, images = src[outside], wall[outside], images[outside]
    if len(images):
        key = np.round(images / (DUPLICATE * spacing_y))
        _, first = np.unique(key, axis=0, return_index=True)
        first = np.sort(first)
        src, wall, images = src[first], wall[first], images[first]
    a, b, area, moment = delaunay_faces(pts, y, images, src, wall, spacing_y, progress)
    patches = wall_patches(
        a, b, area, moment, pts, y, metric, domain, incidence, wall, images, spacing
    )
    keep = (a < n) & (b < n)
    a, b = a[keep], b[keep]
    shared = np.asarray(incidence[a].multiply(incidence[b]).sum(axis=1)).ravel()
    return particle_cells(a, b, area[keep] * 0.5**shared, patches, len(images)), incidence


def wall_patches(
    a: NDArray[np.int64],
    b: NDArray[np.int64],
    area: NDArray[np.float64],
    moment: NDArray[np.float64],
    pts: NDArray[np.float64],
    y: NDArray[np.float64],
    metric: NDArray[np.float64],
    domain: Domain,
    incidence: sp.csr_matrix,
    image_wall: NDArray[np.int64],
    images: NDArray[np.float64],
    spacing: float,
) -> Patches:
    """The :class:`Patches` among the dual faces ``a``-``b`` of the particles (the first N
    points) and their ``images`` (in y; ``image_wall`` the wall of each): a face between a
    particle and an image is a patch of the particle's cell on that image's wall, where the
    particle is not on it. On a plane the face must lie on the plane (a face off it is a sliver of
    the corner where two walls' images meet), and its height is the owner's above the plane. On
    a curved boundary the face is the bisector of the owner and the image (the tangent plane
    where the image is the owner's own): its normal is along y_image - y_owner and its height
    half their distance, so that the cell's faces close (sum A n = 0) and the flux through it is
    exact for linear p."""
    n, d = pts.shape
    inv = np.linalg.inv(metric)
    mixed = (a < n) != (b < n)
    owner = np.where(a < n, a, b)[mixed]
    image = np.where(a < n, b, a)[mixed] - n
    p_area = area[mixed]
    centroid = (moment[mixed] / np.where(p_area != 0.0, p_area, 1.0)[:, None]) @ inv
    wall = image_wall[image]
    facets = domain.facets
    if facets is not None:
        nu, offset = facets.normal[wall], facets.offset[wall]
        on_plane = np.abs(np.einsum("ka,ka->k", centroid, nu) - offset) <= PATCH_TOLERANCE * spacing
        owner_on = np.asarray(incidence[owner, wall]).ravel() > 0
        live = on_plane & ~owner_on & (p_area > 0)
    else:
        owner_on = np.asarray(incidence[owner, 0].todense()).ravel() > 0
        live = ~owner_on & (p_area > 0)
    owner, p_area, centroid, wall = owner[live], p_area[live], centroid[live], wall[live]
    if facets is not None:
        nu, offset = nu[live], offset[live]
        nu_y = nu @ inv
        nu_norm = np.linalg.norm(nu_y, axis=1)
        height = np.abs(np.einsum("ka,ka->k", pts[owner], nu) - offset) / nu_norm
        normal = nu_y / nu_norm[:, None]
    else:
        gap = images[image[live]] - y[owner]
        height = 0.5 * np.linalg.norm(gap, axis=1)
        normal = gap / (2.0 * height[:, None])
    target = nearest_on_walls(y, centroid @ metric, wall, incidence)
    keep = (target >= 0) & (target != owner)
    return Patches(
        owner=owner[keep],
        target=target[keep],
        area=p_area[keep],
        height=height[keep],
        normal=normal[keep],
        side=wall[keep],
        centroid=centroid[keep],
    )
