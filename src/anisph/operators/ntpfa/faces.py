"""The faces ntpfa assembles on (theory §14): interior faces between two particles' cells with
their planes, and boundary faces that carry a point of known pressure, in the frame of the cells
(the Voronoi cells' metric y = S r, :mod:`anisph.operators.voronoi.tessellation`, or the grid's
own cells in r, :class:`anisph.core.cells.CellFaces`), with the fluxes that stay linear (voronoi's
patches without a boundary point and the prescribed outflows of flux patches).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ...core.cells import CellFaces
from ...core.cloud import ParticleCloud
from ...core.tensors import TensorField
from ..positive import DIRICHLET, FLUX
from ..voronoi.tessellation import Tessellation

SLIVER = 1e-8
"""Faces of the Voronoi cells below this fraction of spacing^(d-1) are left out: the
triangulation's slivers between co-spherical points (boundary particles on a face of the box,
3D lattices, split by voronoi's joggle) from 1e-13 of it, the smallest of which exist or not by
round-off of the whole point set (measured up to 1e-10: a part of the cloud resolves them
otherwise); their averaging points would join the cones, their pyramids the volumes."""


@dataclass(frozen=True, eq=False)
class FaceGeometry:
    """The cells' faces in their frame (module docstring).

    Attributes
    ----------
    y : (N, d) the collocation points (the particles) in the frame
    tensors : (N, d, d) M~ at them in the frame (S M S; M on a grid's cells)
    volumes : (N,) the cells' volumes
    a, b : (F,) the two particles of each interior face
    normal : (F, d) unit normals from a to b
    area : (F,) areas
    d_a, d_b : (F,) distances of y_a and y_b from the face's plane (d_b = 0: b lies on it)
    multiplier : (F,) factors of the face fluxes (a grid's transmissibility multipliers, else 1)
    owner : (K,) the particle of each boundary face with a known pressure
    target : (K,) the boundary particle whose row reports the face's outflow (voronoi's patch
        target)
    b_normal : (K, d) its outward unit normal
    b_area : (K,) its area
    b_point : (K, d) its point of known pressure (the owner's foot on it)
    b_value : (K,) the pressure there
    linear : (N, N) the linear part of L (voronoi's patches without a boundary point), or None
    linear_rhs : (N,) the data part of L (the outflows of flux patches), or None
    metric : (d, d) S (the identity on a grid's cells)
    """

    y: NDArray[np.float64]
    tensors: NDArray[np.float64]
    volumes: NDArray[np.float64]
    a: NDArray[np.int64]
    b: NDArray[np.int64]
    normal: NDArray[np.float64]
    area: NDArray[np.float64]
    d_a: NDArray[np.float64]
    d_b: NDArray[np.float64]
    multiplier: NDArray[np.float64]
    owner: NDArray[np.int64]
    target: NDArray[np.int64]
    b_normal: NDArray[np.float64]
    b_area: NDArray[np.float64]
    b_point: NDArray[np.float64]
    b_value: NDArray[np.float64]
    linear: sp.csr_matrix | None
    linear_rhs: NDArray[np.float64] | None
    metric: NDArray[np.float64]

    @property
    def n(self) -> int:
        """The number of particles."""
        return len(self.y)


def from_tessellation(tess: Tessellation, spacing: float) -> FaceGeometry:
    """The faces of voronoi's cells in y: the Voronoi faces (the planes bisect y_a y_b, so
    d_a = d_b = |y_b - y_a| / 2) but the triangulation's slivers (area at most :data:`SLIVER`
    times spacing^(d-1), their pyramids taken off the cells' volumes), the DIRICHLET patches as
    boundary faces with the owner's foot, and the other patches linear as in voronoi (a
    two-point flux to the nearest boundary particle of the face, or the prescribed outflow)."""
    metric = tess.metric
    n, d = tess.points.shape
    tensors = np.einsum("ij,njk,kl->nil", metric, tess.tensors, metric)
    cells, vol = tess.cells, tess.volumes
    patches, kind = cells.patches, tess.kind
    sliver = cells.area <= SLIVER * spacing ** (d - 1)
    live = np.flatnonzero(~sliver)
    if cells.volume is None and sliver.any():
        # The pyramids of the slivers (tessellate's volumes) go with them.
        pyramid = (cells.area * tess.length / (2 * d))[sliver]
        ends = np.concatenate([cells.a[sliver], cells.b[sliver]])
        vol = vol - np.bincount(ends, weights=np.concatenate([pyramid, pyramid]), minlength=n)
    # The faces in the order of their particles' numbers, a < b, and the boundary faces in that
    # of their owners: the cones' choice between candidates at equal angles (the symmetric
    # cells of boundary particles on a box face) follows this order, so that a part of the cloud
    # (its particles numbered in the same order) chooses as the whole.
    low, high = np.minimum(cells.a[live], cells.b[live]), np.maximum(cells.a[live], cells.b[live])
    order = np.lexsort((high, low))
    face = live[order]
    a, b = low[order], high[order]
    normal = np.where((cells.a[face] == a)[:, None], tess.unit[face], -tess.unit[face])
    half = tess.length[face] / 2
    rows: list[NDArray[np.int64]] = []
    cols: list[NDArray[np.int64]] = []
    vals: list[NDArray[np.float64]] = []
    linear_rhs = np.zeros(n)
    pair = kind == 0
    if pair.any():
        o, g = patches.owner[pair], patches.target[pair]
        nu = patches.normal[pair]
        k = np.einsum("pa,pab,pb->p", nu, tensors[o], nu)
        t = patches.area[pair] * k / patches.height[pair]
        rows += [o, g, o, g]
        cols += [g, o, o, g]
        vals += [t / vol[o], t / vol[g], -t / vol[o], -t / vol[g]]
    flux = kind == FLUX
    if flux.any():
        o, g, q = patches.owner[flux], patches.target[flux], tess.outflow[flux]
        linear_rhs -= np.bincount(o, weights=q / vol[o], minlength=n)
        linear_rhs += np.bincount(g, weights=q / vol[g], minlength=n)
    linear = None
    if rows:
        linear = sp.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
        )
    dirichlet = np.flatnonzero(kind == DIRICHLET)
    dirichlet = dirichlet[
        np.lexsort(
            (
                patches.area[dirichlet],
                patches.side[dirichlet],
                patches.target[dirichlet],
                patches.owner[dirichlet],
            )
        )
    ]
    return FaceGeometry(
        y=tess.y,
        tensors=tensors,
        volumes=vol,
        a=a,
        b=b,
        normal=normal,
        area=cells.area[face],
        d_a=half,
        d_b=half,
        multiplier=np.ones(len(face)),
        owner=patches.owner[dirichlet],
        target=patches.target[dirichlet],
        b_normal=patches.normal[dirichlet],
        b_area=patches.area[dirichlet],
        b_point=tess.foot[dirichlet] @ metric,
        b_value=tess.foot_value[dirichlet],
        linear=linear,
        linear_rhs=linear_rhs if flux.any() else None,
        metric=metric,
    )


def from_grid(cloud: ParticleCloud, mobility: TensorField) -> FaceGeometry:
    """The faces of a grid's own cells (``cloud.cells``) in r: the plane of each face through
    its point x_a + D_a with the normal of its area vector, d_a = n . D_a, d_b = -n . D_b (0 for a
    particle on the face). ValueError where a cell centre lies on the far side of a face's plane
    (a cell too distorted for its centre to see the face)."""
    cells = cloud.cells
    assert isinstance(cells, CellFaces)
    pts = cloud.points
    n, d = pts.shape
    magnitude = np.linalg.norm(cells.area, axis=1)
    live = magnitude > 0
    a, b = cells.a[live], cells.b[live]
    area = magnitude[live]
    normal = cells.area[live] / area[:, None]
    d_a = np.einsum("fi,fi->f", normal, cells.da[live])
    d_b = -np.einsum("fi,fi->f", normal, cells.db[live])
    bad = (d_a <= 0) | (d_b < 0)
    if bad.any():
        f = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"scheme 'ntpfa': the centre of cell {int(a[f]) if d_a[f] <= 0 else int(b[f])} lies "
            f"on the far side of the plane of its face with cell "
            f"{int(b[f]) if d_a[f] <= 0 else int(a[f])} ({int(bad.sum())} such faces); the "
            "grid's cells are too distorted for two-point fluxes"
        )
    return FaceGeometry(
        y=pts,
        tensors=mobility.evaluate(pts),
        volumes=np.asarray(cloud.volumes, dtype=np.float64),
        a=a,
        b=b,
        normal=normal,
        area=area,
        d_a=d_a,
        d_b=d_b,
        multiplier=cells.multiplier[live],
        owner=np.zeros(0, dtype=np.int64),
        target=np.zeros(0, dtype=np.int64),
        b_normal=np.zeros((0, d)),
        b_area=np.zeros(0),
        b_point=np.zeros((0, d)),
        b_value=np.zeros(0),
        linear=None,
        linear_rhs=None,
        metric=np.eye(d),
    )
