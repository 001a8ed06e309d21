"""The boundary of a problem, as the positive stencils and the cell schemes see it
(:class:`anisph.operators.positive.boundary.BoxBoundary`): the cloud's bounding box, or its own
domain when it has one; which parts of the boundary carry Dirichlet data (known at any point: the
problem's ``dirichlet`` callable) and which a flux condition.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..operators.positive import DIRICHLET, FLUX, BoxBoundary
from ..operators.voronoi.walls import ON_WALL, clipping_domain
from .problem import Problem

BOX_TOLERANCE = 1e-9
"""A boundary particle lies on a face of the bounding box within this fraction of the box's
extent."""


def box_boundary(
    problem: Problem,
    box: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
) -> BoxBoundary | None:
    """The :class:`BoxBoundary` of ``problem``: the cloud's bounding box, its boundary particles on
    the faces with their conditions (DIRICHLET where the Dirichlet data are a callable, FLUX for
    Neumann particles, 0 for Dirichlet particles given by values only), the Dirichlet callable,
    the Neumann particles with normals and data; None when no boundary particle lies on the box
    (the stencils then use the particles only). ``box`` (lower, upper) replaces the cloud's own
    bounding box: a part of a cloud (:mod:`anisph.parallel`) takes the whole cloud's.

    A cloud with a domain other than a box (:attr:`~anisph.core.cloud.ParticleCloud.domain`, or
    the tangent planes of boundary particles off the box,
    :func:`~anisph.operators.voronoi.walls.clipping_domain`) has its boundary particles on the
    domain's boundary (within
    :data:`~anisph.operators.voronoi.walls.ON_WALL` spacings) listed instead, and the domain
    travels with them (its distances and rays' exits).

    Boundary particles off the box (a hole's) stay ordinary neighbours; rows for the problem's
    unknowns only.
    """
    cloud = problem.cloud
    pts = cloud.points
    domain = clipping_domain(cloud) if box is None else cloud.domain
    if domain is not None and not domain.is_box:
        lo, hi = domain.lower, domain.upper
        on_box = cloud.boundary & (np.abs(domain.distance(pts)) <= ON_WALL * cloud.spacing)
    else:
        if box is not None:
            lo, hi = box
        elif domain is not None:
            lo, hi = domain.lower, domain.upper
        else:
            lo, hi = pts.min(axis=0), pts.max(axis=0)
        domain = None
        if not (hi > lo).all():
            return None
        tol = BOX_TOLERANCE * float(np.max(hi - lo))
        on_box = cloud.boundary & (
            (np.abs(pts - lo) <= tol).any(axis=1) | (np.abs(pts - hi) <= tol).any(axis=1)
        )
    if not on_box.any():
        return None
    condition = np.zeros(cloud.n, dtype=np.int8)
    if problem.dirichlet_function is not None:
        condition[problem.dirichlet_mask] = DIRICHLET
    condition[problem.neumann_mask] = FLUX
    neumann = problem.neumann_mask
    values = np.zeros(cloud.n)
    values[neumann] = problem.neumann_values
    return BoxBoundary(
        lower=lo,
        upper=hi,
        points=pts[on_box],
        condition=condition[on_box],
        dirichlet=problem.dirichlet_function,
        neumann=neumann if neumann.any() else None,
        normals=cloud.normals if neumann.any() else None,
        neumann_values=values if neumann.any() else None,
        unknown=problem.unknown_mask,
        domain=domain,
    )
