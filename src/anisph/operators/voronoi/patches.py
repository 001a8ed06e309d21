"""The patches of voronoi's cells (theory §12.1, §15.2): the parts of a cell on a box face (or a
wall of the cloud's domain, :mod:`~anisph.operators.voronoi.walls`) that belong to a particle off
it, the boundary particle each hands its condition to, the condition each takes from the
problem's boundary (Dirichlet data at the patch's foot, or the prescribed flux fitted along the
wall), and the boundary particles' areas on the boundary.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from ..frame import (
    BOX_TOLERANCE,
)
from ..positive import DIRICHLET, BoxBoundary

PATCH_TOLERANCE = 1e-6
"""A face centroid within this fraction of the box's extent of a box face lies on it (the 3D
joggle moves centroids by about 1e-7 spacings)."""


@dataclass(frozen=True)
class Patches:
    """The patches of the cells on the box faces, each a face between a particle (its owner) and
    a mirror image on a box face the owner is not on.

    Attributes
    ----------
    owner : (K,) the particle whose cell the patch closes
    target : (K,) the nearest boundary particle on that face (in y; off the box's edges where the
        face has such particles, any boundary particle where it has none)
    area : (K,) the patch's area in y
    height : (K,) the owner's height above the face in y
    normal : (K, d) the face's outward unit normal in y
    side : (K,) the face: its axis, + d for the high one
    centroid : (K, d) the patch's centroid in r
    """

    owner: NDArray[np.int64]
    target: NDArray[np.int64]
    area: NDArray[np.float64]
    height: NDArray[np.float64]
    normal: NDArray[np.float64]
    side: NDArray[np.int64]
    centroid: NDArray[np.float64]

    @classmethod
    def empty(cls, d: int) -> Patches:
        """No patches (the cells of a lattice are boxes)."""
        none = np.zeros(0, dtype=np.int64)
        return cls(none, none, np.zeros(0), np.zeros(0), np.zeros((0, d)), none, np.zeros((0, d)))


def boundary_areas(
    a: NDArray[np.int64],
    b: NDArray[np.int64],
    area: NDArray[np.float64],
    direction: NDArray[np.float64],
    n_faces: int,
    metric: NDArray[np.float64],
    cloud: Any,
) -> NDArray[np.float64]:
    """The area of each boundary particle's cell on the box, in r: a closed cell's face vectors
    sum to zero, so its box part is -sum_J A_IJ e_IJ (in y; patches count for their owner only),
    and an area A~ in y with normal n in r is A |S^-1 n| (det S = 1)."""
    n, d = cloud.n, cloud.dim
    vec = np.zeros((n, d))
    np.add.at(vec, a, area[:, None] * direction)
    np.add.at(vec, b[:n_faces], -area[:n_faces, None] * direction[:n_faces])
    out = np.zeros(n)
    normals = cloud.normals
    rows = np.flatnonzero(cloud.boundary)
    if len(rows) and normals is not None:
        # Along the outward normal in y, S^-1 n / |S^-1 n|: a cell next to a missing edge node
        # (a grid cloud) is not closed there, and only its part on its own face counts.
        along = normals[rows] @ np.linalg.inv(metric)
        stretch = np.linalg.norm(along, axis=1)
        out[rows] = np.maximum(-np.einsum("pa,pa->p", vec[rows], along) / stretch, 0.0) / stretch
    return out


def box_patches(
    a: NDArray[np.int64],
    b: NDArray[np.int64],
    area: NDArray[np.float64],
    moment: NDArray[np.float64],
    n: int,
    pts: NDArray[np.float64],
    y: NDArray[np.float64],
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    metric: NDArray[np.float64],
    boundary: NDArray[np.bool_],
    on_low: NDArray[np.bool_],
    on_high: NDArray[np.bool_],
) -> Patches:
    """The :class:`Patches` among the dual faces ``a``-``b`` (areas ``area``, first moments
    ``moment``) of the particles (the first ``n`` points) and their mirror images."""
    d = pts.shape[1]
    mixed = (a < n) != (b < n)
    owner = np.where(a < n, a, b)[mixed]
    p_area = area[mixed]
    centroid = moment[mixed] / np.where(p_area != 0.0, p_area, 1.0)[:, None]
    inv = np.linalg.inv(metric)
    at = centroid @ inv
    extent = float(np.max(hi - lo))
    planes = np.concatenate([at - lo, at - hi], axis=1)
    side = np.argmin(np.abs(planes), axis=1)
    on_plane = np.abs(planes[np.arange(len(at)), side]) <= PATCH_TOLERANCE * extent
    axis = side % d
    value = np.where(side < d, lo[axis], hi[axis])
    gap = pts[owner, axis] - value
    off = np.abs(gap) > BOX_TOLERANCE * extent
    live = on_plane & off & (p_area > 0)
    owner, p_area, centroid, axis, gap = (
        owner[live],
        p_area[live],
        centroid[live],
        axis[live],
        gap[live],
    )
    nu = inv[:, axis].T
    nu_norm = np.linalg.norm(nu, axis=1)
    height = np.abs(gap) / nu_norm
    # Outward: from the owner toward the face (x_axis - value = gap shrinks).
    normal = -np.sign(gap)[:, None] * nu / nu_norm[:, None]
    side = side[live]
    target = nearest_on_walls(
        y, centroid, side, box_incidence(on_low, on_high), boundary, np.flatnonzero(boundary)
    )
    keep = (target >= 0) & (target != owner)
    return Patches(
        owner=owner[keep],
        target=target[keep],
        area=p_area[keep],
        height=height[keep],
        normal=normal[keep],
        side=side[keep],
        centroid=centroid[keep] @ inv,
    )


def patch_conditions(boundary: BoxBoundary | None, at: NDArray[np.float64]) -> NDArray[np.int8]:
    """The condition (:class:`BoxBoundary`) of the boundary particles at ``at`` (the patches'
    targets): 0 where ``boundary`` is None or does not list the particle."""
    kind = np.zeros(len(at), dtype=np.int8)
    if boundary is None or not len(at):
        return kind
    dist, index = cKDTree(boundary.points).query(at)
    listed = dist <= BOX_TOLERANCE * float(np.max(boundary.upper - boundary.lower))
    kind[listed] = boundary.condition[index[listed]]
    return kind


def dirichlet_particles(
    boundary: BoxBoundary | None, pts: NDArray[np.float64], on_boundary: NDArray[np.bool_]
) -> NDArray[np.bool_]:
    """The boundary particles whose condition (``boundary``) is a prescribed value, (N,)."""
    out = np.zeros(len(pts), dtype=bool)
    out[on_boundary] = patch_conditions(boundary, pts[on_boundary]) == DIRICHLET
    return out


def dirichlet_at(boundary: BoxBoundary, points: NDArray[np.float64]) -> NDArray[np.float64]:
    """p_D at ``points`` on the Dirichlet part of the faces."""
    if boundary.dirichlet is None:
        raise ValueError("boundary: DIRICHLET points need the Dirichlet data as a callable")
    values = np.asarray(boundary.dirichlet(points), dtype=np.float64).reshape(-1)
    if values.shape != (len(points),) or not np.isfinite(values).all():
        raise ValueError(
            f"boundary: the Dirichlet callable must return {len(points)} finite values at the "
            f"patches' feet, got shape {values.shape}"
        )
    return values


def box_incidence(on_low: NDArray[np.bool_], on_high: NDArray[np.bool_]) -> sp.csr_matrix:
    """Which box faces each particle lies on, (N, 2d): column a for the low face of axis a, d + a
    for the high one (the patches' ``side``)."""
    on = np.concatenate([on_low, on_high], axis=1)
    rows, cols = np.nonzero(on)
    return sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=on.shape)


def nearest_on_walls(
    y: NDArray[np.float64],
    at: NDArray[np.float64],
    side: NDArray[np.int64],
    incidence: sp.csr_matrix,
    boundary: NDArray[np.bool_] | None = None,
    fallback: NDArray[np.int64] | None = None,
) -> NDArray[np.int64]:
    """The nearest particle (in y) to each point ``at`` (in y) among the particles on its wall
    ``side`` (``incidence`` (N, W), boundary particles only where ``boundary`` is given): those
    on that wall alone first (a particle on an edge or corner has its condition from another
    wall too), then any on it, then the ``fallback`` particles; -1 where none is left."""
    target = np.full(len(at), -1, dtype=np.int64)
    walls_of = np.diff(incidence.indptr)
    for w in np.unique(side):
        here = side == w
        on = np.asarray(incidence[:, w].todense()).ravel() > 0
        if boundary is not None:
            on &= boundary
        inner = on & (walls_of == 1)
        if on.any():
            candidates = np.flatnonzero(inner if inner.any() else on)
        elif fallback is not None:
            candidates = fallback
        else:
            continue
        if len(candidates):
            _, nearest = cKDTree(y[candidates]).query(at[here])
            target[here] = candidates[nearest]
    return target


def neumann_on_walls(
    neumann: NDArray[np.bool_],
    values: NDArray[np.float64],
    pts: NDArray[np.float64],
    at: NDArray[np.float64],
    normal: NDArray[np.float64],
    side: NDArray[np.int64],
    incidence: sp.csr_matrix,
) -> NDArray[np.float64]:
    """q_N at points ``at`` of the walls ``side`` (outward unit normals ``normal`` in r): the
    least-squares linear fit, in the wall's tangent coordinates at each point, of the data of the
    d + 1 nearest Neumann particles on the wall off its edges (exact for linear data on a plane;
    the nearest one's datum where the wall has fewer than d such particles)."""
    d = pts.shape[1]
    walls_of = np.diff(incidence.indptr)
    out = np.empty(len(at))
    for w in np.unique(side):
        here = np.flatnonzero(side == w)
        on = (np.asarray(incidence[:, w].todense()).ravel() > 0) & neumann
        inner = on & (walls_of == 1)
        candidates = np.flatnonzero(inner if inner.sum() >= d else on)
        if not len(candidates):
            raise ValueError(
                f"boundary: a FLUX patch lies on wall {w} of the domain, which has no Neumann "
                "particle"
            )
        k = min(d + 1, len(candidates))
        if k < d:
            _, nearest = cKDTree(pts[candidates]).query(at[here])
            out[here] = values[candidates[nearest]]
            continue
        _, near = cKDTree(pts[candidates]).query(at[here], k=k)
        offsets = pts[candidates[near]] - at[here][:, None, :]
        nu = normal[here]
        tangent = offsets - np.einsum("pka,pa->pk", offsets, nu)[:, :, None] * nu[:, None, :]
        basis = _tangent_basis(nu)
        coords = np.einsum("pka,pma->pkm", tangent, basis)
        design = np.concatenate([np.ones((len(here), k, 1)), coords], axis=2)
        coeff = np.einsum("pmk,pk->pm", np.linalg.pinv(design), values[candidates[near]])
        out[here] = coeff[:, 0]
    return out


def _tangent_basis(nu: NDArray[np.float64]) -> NDArray[np.float64]:
    """(K, d - 1, d) orthonormal bases of the planes normal to the unit vectors ``nu``."""
    d = nu.shape[1]
    if d == 2:
        return np.stack([-nu[:, 1], nu[:, 0]], axis=1)[:, None, :]
    # The axis least aligned with nu, crossed with it, spans the plane with a second cross.
    axis = np.eye(3)[np.argmin(np.abs(nu), axis=1)]
    t1 = np.cross(nu, axis)
    t1 /= np.linalg.norm(t1, axis=1)[:, None]
    t2 = np.cross(nu, t1)
    return np.stack([t1, t2], axis=1)
