"""The cloud's cells in the frame of its metric, as the cell schemes assemble on them (theory
§12.1-12.2): the clipped Voronoi cells (:mod:`~anisph.operators.voronoi.cells`), the box patches
and the condition each takes, the feet of the Dirichlet patches with their data, the outflows of
the flux patches, and the cells' volumes. voronoi and ntpfa (:mod:`anisph.operators.ntpfa`) read
the same :class:`Tessellation`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ...core.progress import Reporter
from ...core.sph import Geometry
from ...core.tensors import TensorField
from ..frame import Frame, box_faces, metric_anisotropy, metric_transform
from ..positive import DIRICHLET, FLUX, BoxBoundary
from .cells import Cells, check_box, clipped_cells
from .patches import box_incidence, dirichlet_at, neumann_on_walls, patch_conditions
from .walls import clipping_domain, domain_cells


@dataclass(frozen=True, eq=False)
class Tessellation:
    """The cells of a cloud in y = S r (module docstring).

    Attributes
    ----------
    points : (N, d) the particles in r
    y : (N, d) the particles in y
    metric : (d, d) S
    tensors : (N, d, d) M at the particles (in r)
    cells : the clipped cells (faces a-b, areas in y, patches)
    length, unit : (F,) |y_b - y_a| and (F, d) the unit vector from y_a to y_b
    kind : (K,) each patch's condition (0, DIRICHLET or FLUX; :mod:`~anisph.operators.positive`)
    foot : (K, d) the foot of each patch's owner on its face, in r (DIRICHLET patches; the other
        rows unused)
    foot_value : (K,) p_D at the feet (DIRICHLET patches, else 0)
    outflow : (K,) the prescribed outflow q A through each FLUX patch (else 0)
    volumes : (N,) the cells' volumes (det S = 1: the same in y and r)
    """

    points: NDArray[np.float64]
    y: NDArray[np.float64]
    metric: NDArray[np.float64]
    tensors: NDArray[np.float64]
    cells: Cells
    length: NDArray[np.float64]
    unit: NDArray[np.float64]
    kind: NDArray[np.int8]
    foot: NDArray[np.float64]
    foot_value: NDArray[np.float64]
    outflow: NDArray[np.float64]
    volumes: NDArray[np.float64]


def tessellate(
    geometry: Geometry,
    mobility: TensorField,
    frame: Frame | None,
    boundary: BoxBoundary | None,
    scheme: str,
    progress: Reporter | None = None,
    in_metric: bool = True,
) -> Tessellation:
    """The :class:`Tessellation` of ``geometry``'s cloud in the metric of ``mobility`` (the
    whole cloud's ``frame`` on a part of it; ``in_metric`` False: in r, S = I), the patches'
    conditions from ``boundary``. The cells are clipped by the cloud's domain where it has one
    other than a box (:mod:`~anisph.operators.voronoi.walls`), else by its bounding box
    (:mod:`~anisph.operators.voronoi.cells`).

    A DIRICHLET patch's foot is y_I + delta n (delta the height of I above the face in y, n its
    outward unit normal in y) taken back to r; where a non-diagonal S puts it off the face next
    to an edge, the nearest point of the boundary (a curved wall's foot stays on its tangent
    plane). A FLUX patch's outflow
    is q A, q the face's Neumann data fitted linearly along it at the patch's centroid and
    A = |S n| A~ its area in r. ValueError (naming ``scheme``) for a 1D cloud, a boundary
    particle off the box (or the domain's boundary) or an empty cell.
    """
    cloud = geometry.cloud
    pts = cloud.points
    n, d = pts.shape
    if boundary is not None:
        if not isinstance(boundary, BoxBoundary):
            raise TypeError(f"boundary must be a BoxBoundary, got {type(boundary).__name__}")
        if boundary.points.shape[1] != d:
            raise ValueError(
                f"boundary: its points are {boundary.points.shape[1]}D, the cloud {d}D"
            )
    if d not in (2, 3):
        raise ValueError(
            f"scheme {scheme!r} works on 2D and 3D clouds, got a {d}D one (in 1D, brookshaw with "
            "the harmonic mean is the two-point scheme)"
        )
    tensors = mobility.evaluate(pts)
    if frame is None:
        metric = metric_transform(tensors) if in_metric else np.eye(d)
        anisotropy = metric_anisotropy(tensors) if in_metric else 1.0
    else:
        metric, anisotropy = frame.metric, frame.anisotropy
    y = pts @ metric
    spacing = cloud.spacing * float(np.linalg.norm(metric, 2))
    # A part of a cloud (a frame) takes the whole cloud's domain, which it carries.
    domain = clipping_domain(cloud) if frame is None else cloud.domain
    incidence = None
    if domain is not None and not domain.is_box:
        cells, incidence = domain_cells(
            pts,
            y,
            metric,
            domain,
            cloud.boundary,
            cloud.spacing,
            spacing,
            anisotropy,
            progress,
            scheme,
        )
    else:
        if frame is not None:
            lo, hi, on_low, on_high = box_faces(pts, frame.lower, frame.upper)
        elif cloud.domain is not None:
            lo, hi, on_low, on_high = box_faces(pts, cloud.domain.lower, cloud.domain.upper)
        else:
            lo, hi, on_low, on_high = box_faces(pts)
        check_box(cloud.boundary, on_low | on_high, pts)
        cells = clipped_cells(
            pts,
            y,
            metric,
            (lo, hi, on_low, on_high),
            cloud.boundary,
            spacing,
            anisotropy,
            frame is None or frame.lattice,
            progress,
        )
    a, b, patches = cells.a, cells.b, cells.patches
    gap = y[b] - y[a]
    length = np.linalg.norm(gap, axis=1)
    unit = gap / length[:, None]
    owner, height, normal, side = patches.owner, patches.height, patches.normal, patches.side
    kind = patch_conditions(boundary, pts[patches.target])
    foot = np.zeros((len(owner), d))
    foot_value = np.zeros(len(owner))
    outflow = np.zeros(len(owner))
    dirichlet = kind == DIRICHLET
    inv = np.linalg.inv(metric)
    if dirichlet.any():
        assert boundary is not None
        o = owner[dirichlet]
        at = (y[o] + height[dirichlet, None] * normal[dirichlet]) @ inv
        if incidence is not None:
            assert domain is not None
            # On a plane, the nearest point of its facets; on a curved wall the foot stays on
            # the tangent plane, where the two-point flux is exact for linear p.
            if domain.facets is not None:
                at = domain.closest(at)[0]
        else:
            at = np.clip(at, lo, hi)
            face = side[dirichlet]
            at[np.arange(len(o)), face % d] = np.where(face < d, lo[face % d], hi[face % d])
        foot[dirichlet] = at
        foot_value[dirichlet] = dirichlet_at(boundary, at)
    flux = kind == FLUX
    if flux.any():
        assert boundary is not None
        if boundary.neumann is None or boundary.neumann_values is None:
            raise ValueError("boundary: FLUX points need the Neumann particles and neumann_values")
        nu = normal[flux] @ metric
        nu /= np.linalg.norm(nu, axis=1)[:, None]
        q = neumann_on_walls(
            boundary.neumann,
            np.asarray(boundary.neumann_values, dtype=np.float64),
            pts,
            patches.centroid[flux],
            nu,
            side[flux],
            box_incidence(on_low, on_high) if incidence is None else incidence,
        )
        outflow[flux] = q * patches.area[flux] * np.linalg.norm(normal[flux] @ metric, axis=1)
    # Each cell is the union of the pyramids on its faces with apex at the particle, height
    # |y_IJ| / 2 (delta for a patch, whose pyramid is the owner's alone).
    if cells.volume is not None:
        vol = cells.volume
    else:
        pyramid = cells.area * length / (2 * d)
        vol = np.bincount(
            np.concatenate([a, b, owner]),
            weights=np.concatenate([pyramid, pyramid, patches.area * height / d]),
            minlength=n,
        )
    if not (vol > 0).all():
        k0 = int(np.argmin(vol))
        raise ValueError(
            f"scheme {scheme!r}: particle {k0} at {pts[k0].tolist()} has an empty Voronoi cell "
            "(a duplicate point?)"
        )
    return Tessellation(
        points=pts,
        y=y,
        metric=metric,
        tensors=tensors,
        cells=cells,
        length=length,
        unit=unit,
        kind=kind,
        foot=foot,
        foot_value=foot_value,
        outflow=outflow,
        volumes=vol,
    )
