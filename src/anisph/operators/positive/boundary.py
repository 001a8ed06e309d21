"""The boundary of a domain as the positive stencils see it (theory §5.5): its conditions
(:class:`BoxBoundary`: the cloud's bounding box, or the cloud's own domain) and the candidates it
adds to rows within their radius of it.

- **Boundary points** (Shortley-Weller): where the ray from r_I opposite to a candidate offset, or
  along one of the offsets +-e_k of the lattice reduction of M_I
  (:func:`~anisph.operators.positive.reduction.selling`), leaves the box through the Dirichlet
  part of a face, the exit point y is a candidate with the Dirichlet value p_D(y). It enters the
  row as s_y (p_D(y) - p_I): the diagonal and the right-hand side, not the matrix. These are what
  make rows next to a Dirichlet boundary feasible at strong anisotropy.
- **Flux columns** (in constraint sets marked relaxed): a Neumann particle B within the radius,
  with outward normal n_B and the condition (M grad p)(r_B) . n_B = -q_B, gives by Taylor's
  theorem c . grad p(r_I) = -q_B - c^T H (r_B - r_I) + O(|r_B - r_I|^2) with c = M_I n_B and H
  the Hessian of p. A free multiplier lambda_B then lets the first moment be off by lambda_B c and
  the second by the compensating -2 lambda_B sym(c (r_B - r_I)^T):

      sum_J s_J d_J = b_I + sum_B lambda_B c_B,
      sum_J s_J d_J d_J^T - 2 sum_B lambda_B sym(c_B (r_B - r_I)^T) = 2 M_I,

  and sum_J s_J (p_J - p_I) + sum_B lambda_B q_B = M_I : H + b_I . grad p + O(R): a positive row,
  consistent to first order, with particles inside the domain only (a one-sided stencil along
  M's principal axis next to a no-flow face, which no choice of particles alone makes
  consistent). Each lambda_B is split into two non-negative columns of cost
  q |c_B| |e_B|^(q - 1) (the size of its O(lambda |r_B - r_I|^2) term next to the particles'
  |e|^q; :mod:`~anisph.operators.positive.moments`). A Neumann particle's own row gets its own
  condition's columns (r_B = r_I: no second-moment term).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from ...core.domains import Domain
from .cache import QUANTUM, _hash_rows
from .candidates import _FLUX_MINUS, _FLUX_PLUS, _PARTICLE, _POINT, _Candidates, _from_owners

DIRICHLET, FLUX = 1, 2
"""Conditions of the parts of a :class:`BoxBoundary` (0: neither, no candidates there)."""

RAY_SAMPLES = 64
"""Points along a ray (to the bounding box) at which a domain's signed distance is sampled for
its first exit, which bisection then finds."""

RAY_BISECTIONS = 50
"""Bisection steps of a ray's exit through a domain's boundary (to round-off of the ray's
length)."""


@dataclass(frozen=True, eq=False)
class BoxBoundary:
    """What the stencils know of a domain's boundary: the box with the conditions on its faces
    (for boundary points), the Neumann particles with their data (for flux columns), and the data
    (:func:`~anisph.operators.positive.stencils.positive_stencils`).

    The condition at a point of a face is that of the nearest boundary particle on the box.

    Attributes
    ----------
    lower, upper : (d,) float arrays
        The box.
    points : (B, d) float array
        Boundary particles on the faces.
    condition : (B,) int array
        :data:`DIRICHLET` where the Dirichlet data are known at any point of the face
        (``dirichlet``), :data:`FLUX` for Neumann particles, 0 otherwise (no candidates there).
    dirichlet : callable (Q, d) -> (Q,), optional
        p_D at points of the Dirichlet part.
    neumann : (N,) bool array, optional
        The Neumann particles of the cloud (flux columns).
    normals : (N, d) float array, optional
        Their outward unit normals (rows of other particles are ignored).
    neumann_values : (N,) float array, optional
        Their data q_N (outward flux; other entries are ignored).
    unknown : (N,) bool array, optional
        The particles that need a scheme row (the others are fixed by the problem); None: every
        interior particle.
    domain : Domain, optional
        The cloud's domain when it is not the box: distances and rays' exits are then the
        domain's (``lower``, ``upper`` its bounding box).
    """

    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    points: NDArray[np.float64]
    condition: NDArray[np.int8]
    dirichlet: Callable[..., Any] | None = None
    neumann: NDArray[np.bool_] | None = None
    normals: NDArray[np.float64] | None = None
    neumann_values: NDArray[np.float64] | None = None
    unknown: NDArray[np.bool_] | None = None
    domain: Domain | None = None

    def __post_init__(self) -> None:
        lo = np.asarray(self.lower, dtype=np.float64)
        hi = np.asarray(self.upper, dtype=np.float64)
        pts = np.asarray(self.points, dtype=np.float64)
        cond = np.asarray(self.condition, dtype=np.int8)
        if lo.ndim != 1 or hi.shape != lo.shape or not (hi > lo).all():
            raise ValueError(f"lower and upper must bound a box, got {lo.tolist()}, {hi.tolist()}")
        if pts.ndim != 2 or pts.shape[1] != lo.size or cond.shape != (pts.shape[0],):
            raise ValueError(
                f"points (B, {lo.size}) and condition (B,) must match, got {pts.shape} and "
                f"{cond.shape}"
            )
        if pts.shape[0] == 0:
            raise ValueError("points: a BoxBoundary needs boundary particles on its faces")
        if self.neumann is not None and (self.normals is None or self.neumann_values is None):
            raise ValueError("neumann: the Neumann particles need normals and neumann_values")
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "condition", cond)

    @cached_property
    def _tree(self) -> cKDTree:
        return cKDTree(self.points)

    def condition_at(self, y: NDArray[np.float64]) -> NDArray[np.int8]:
        """The condition (DIRICHLET, FLUX or 0) at boundary points ``y`` (Q, d)."""
        if len(y) == 0:
            return np.zeros(0, dtype=np.int8)
        return self.condition[np.asarray(self._tree.query(y)[1], dtype=np.int64)]

    def dirichlet_at(self, y: NDArray[np.float64]) -> NDArray[np.float64]:
        """p_D at boundary points ``y`` of the Dirichlet part; ValueError without the data."""
        if len(y) == 0:
            return np.zeros(0)
        if self.dirichlet is None:
            raise ValueError("BoxBoundary: boundary points need the Dirichlet data as a callable")
        values = np.asarray(self.dirichlet(y), dtype=np.float64).reshape(-1)
        if values.shape != (len(y),) or not np.isfinite(values).all():
            raise ValueError(
                f"dirichlet: expected {len(y)} finite values at boundary points, got {values.shape}"
            )
        return values

    def distance(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Distance of points ``x`` (Q, d) to the boundary (x inside)."""
        if self.domain is not None:
            return -self.domain.distance(x)
        return np.minimum(x - self.lower, self.upper - x).min(axis=1)

    def exit(
        self, x: NDArray[np.float64], v: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Where the rays x + t v (t > 0) from points inside the box leave it: (t, exit point),
        the point's coordinate on its face set to the face exactly. With a ``domain``: its first
        exit, the first sign change of phi among :data:`RAY_SAMPLES` points to the box's exit
        refined by bisection (inf where the ray reaches the box inside the domain)."""
        if self.domain is not None:
            return self._domain_exit(x, v)
        return self._box_exit(x, v)

    def _domain_exit(
        self, x: NDArray[np.float64], v: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        assert self.domain is not None
        t_box, _ = self._box_exit(x, v)
        steps = np.linspace(0.0, 1.0, RAY_SAMPLES + 1)[1:]
        q, d = x.shape
        phi = self.domain.distance(
            (x[:, None, :] + (steps[None, :] * t_box[:, None])[..., None] * v[:, None, :]).reshape(
                -1, d
            )
        ).reshape(q, RAY_SAMPLES)
        outside = phi >= 0.0
        found = outside.any(axis=1)
        first = np.argmax(outside, axis=1)
        hi = np.where(found, steps[first], 1.0) * t_box
        lo = np.where(first > 0, steps[np.maximum(first - 1, 0)], 0.0) * t_box
        for _ in range(RAY_BISECTIONS):
            mid = 0.5 * (lo + hi)
            out = self.domain.distance(x + mid[:, None] * v) >= 0.0
            hi = np.where(out, mid, hi)
            lo = np.where(out, lo, mid)
        t = np.where(found, hi, np.inf)
        y = x + np.where(found, hi, 0.0)[:, None] * v
        if found.any():
            y[found] = self.domain.closest(y[found])[0]
        return t, y

    def _box_exit(
        self, x: NDArray[np.float64], v: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        with np.errstate(divide="ignore", invalid="ignore"):
            low = np.where(v < 0, (self.lower - x) / v, np.inf)
            high = np.where(v > 0, (self.upper - x) / v, np.inf)
        both = np.minimum(low, high)
        axis = np.argmin(both, axis=1)
        rows = np.arange(len(x))
        t = both[rows, axis]
        y = x + t[:, None] * v
        y[rows, axis] = np.where(
            low[rows, axis] <= high[rows, axis], self.lower[axis], self.upper[axis]
        )
        return t, y


def _apply(
    tensors: NDArray[np.float64], rows: NDArray[np.int64], v: NDArray[np.float64]
) -> NDArray[np.float64]:
    """M_k v_k for the tensors of ``rows`` (``tensors`` (K, d, d), or (1, d, d) shared)."""
    if len(tensors) == 1:
        return v @ tensors[0].T
    return np.einsum("pab,pb->pa", tensors[rows], v)


def _with_boundary(
    cands: _Candidates,
    points: NDArray[np.float64],
    box: BoxBoundary,
    radius: NDArray[np.float64],
    rays: NDArray[np.float64] | None,
    tensors: NDArray[np.float64] | None,
    dx: float,
) -> _Candidates:
    """``cands`` with the boundary points and (with ``tensors`` M^_I, (K or 1, d, d)) the flux
    columns of rows within ``radius`` of the box's boundary: those of the Neumann candidates, and
    a Neumann row's own.

    Boundary points: the exits through the Dirichlet part of the rays r_I - d_J (d_J a particle
    offset) and r_I +- e_k (``rays``, (K, r, d), physical), within the row's radius, one per
    quantised position.
    """
    x0 = points[cands.particles]
    near = np.flatnonzero(box.distance(x0) < radius)
    if near.size == 0:
        return cands
    dim = points.shape[1]
    owner_all = cands.owner
    kind = np.zeros(len(cands.cols), dtype=np.int8) if cands.kind is None else cands.kind
    aux = np.zeros((len(cands.cols), dim)) if cands.aux is None else cands.aux
    is_near = np.zeros(len(cands.particles), dtype=bool)
    is_near[near] = True
    slots = np.flatnonzero(is_near[owner_all] & (kind == _PARTICLE))
    owners = [owner_all[slots]]
    dirs = [-cands.x[slots]]
    if rays is not None:
        r = rays[near] if len(rays) > 1 else np.broadcast_to(rays, (len(near),) + rays.shape[1:])
        both = np.concatenate([r, -r], axis=1)
        owners.append(np.repeat(near, both.shape[1]))
        dirs.append(both.reshape(-1, dim))
    owner = np.concatenate(owners)
    v = np.concatenate(dirs)
    t, y = box.exit(x0[owner], v)
    offset = y - x0[owner]
    reach = np.linalg.norm(offset, axis=1)
    keep = np.isfinite(t) & (reach < radius[owner]) & (reach > 0)
    # Rays opposite to particles count only where the mirror point lies outside.
    keep[: len(slots)] &= t[: len(slots)] < 1.0
    owner, offset = owner[keep], offset[keep]
    keep = box.condition_at(offset + x0[owner]) == DIRICHLET
    owner, offset = owner[keep], offset[keep]
    if owner.size:
        key = _hash_rows(np.column_stack([offset / dx, owner.astype(np.float64)]), QUANTUM)
        _, first = np.unique(key, return_index=True)
        owner, offset = owner[first], offset[first]
    new_owner = [owner_all, owner]
    new_x = [cands.x, offset]
    new_kind = [kind, np.full(len(owner), _POINT, dtype=np.int8)]
    new_aux = [aux, np.zeros((len(owner), dim))]
    new_cols = [np.asarray(cands.cols, dtype=np.int64), np.full(len(owner), -1, dtype=np.int64)]
    if tensors is not None and box.neumann is not None:
        flux = np.flatnonzero(is_near[owner_all] & (kind == _PARTICLE))
        flux = flux[box.neumann[cands.cols[flux]]]
        if flux.size:
            c = _apply(tensors, owner_all[flux], box.normals[cands.cols[flux]])
            for sign_kind in (_FLUX_PLUS, _FLUX_MINUS):
                new_owner.append(owner_all[flux])
                new_x.append(cands.x[flux])
                new_kind.append(np.full(len(flux), sign_kind, dtype=np.int8))
                new_aux.append(c)
                new_cols.append(np.asarray(cands.cols[flux], dtype=np.int64))
        # A Neumann particle's own row: its condition holds at r_I itself (no second-moment term).
        own = np.flatnonzero(box.neumann[cands.particles])
        if own.size:
            c = _apply(tensors, own, box.normals[cands.particles[own]])
            for sign_kind in (_FLUX_PLUS, _FLUX_MINUS):
                new_owner.append(own)
                new_x.append(np.zeros((len(own), dim)))
                new_kind.append(np.full(len(own), sign_kind, dtype=np.int8))
                new_aux.append(c)
                new_cols.append(np.asarray(cands.particles[own], dtype=np.int64))
    return _from_owners(
        cands.particles,
        np.concatenate(new_owner),
        np.concatenate(new_cols),
        np.concatenate(new_x),
        np.concatenate(new_kind),
        np.concatenate(new_aux),
    )
