"""Neumann boundary rows: discrete flux balances R p = q_N at particles tagged Neumann.

Each row approximates the outward flux -(M_I grad p(r_I)) . n_I, in one of three ways:

- ``"quadratic"`` / ``"sph"``: n_I^T F_I with the flux operator of that gradient, O(h^2) / O(h)
  consistent, no sign structure;
- ``"positive"``: a positive stencil (R p)_I = sum_J s_J (p_J - p_I), s_J >= 0 (-R is a Z-matrix
  row with zero row sum, so a problem whose other rows are monotone, brookshaw or mfdm, stays an
  M-matrix), from linear programs of the positive-stencil machinery MFDM uses
  (:func:`anisph.operators.positive.stencils.positive_stencils`), in two forms
  (:func:`positive_rows`):
  where feasible a *balance* row, the PDE at r_I with the boundary condition folded in by flux
  columns (sum_J s_J (p_J - p_I) + sum_B lambda_B q_B = -g_I, consistent to first order as a PDE
  row, which makes the condition second-order accurate: a one-sided row's multipliers are of size
  1/R), else a *flux* row with sum_J s_J d_J = -M_I n_I (d_J = r_J - r_I), so sum_J s_J (p_J -
  p_I) = -(M_I n_I) . grad p + O(h), first order. At a corner of a box the flux row imposes a
  combination of the faces' conditions whose conormal points into the corner. Where neither
  exists the row is the non-negative least-squares fit of the flux row, inconsistent there but
  still positive; such particles are listed in ``info`` and warned about. The rows' data (which
  replace q_N) are :attr:`NeumannRows.rhs`;
- ``"conservative"``: the scheme's own row at the particle read as the balance of its volume,
  V_N (L_h p)_N = A_N q_N (:func:`conservative_rows`): with a conservative scheme the boundary
  fluxes then balance exactly (no-flow sides pass nothing), and a monotone scheme stays monotone.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.optimize import nnls

from ..core.assembly import row_positions
from ..core.exceptions import AnisphWarning
from ..core.progress import Reporter
from ..core.sph import Geometry
from ..operators.base import NEUMANN_ROWS
from ..operators.mfdm import moment_rhs
from ..operators.positive import (
    default_max_radius,
    moment_indices,
    positive_stencils,
    selling,
    stencil_width,
)
from .box import box_boundary
from .problem import Problem

POSITIVE_MAX_RADIUS = 8.0
"""Floor of the largest candidate radius of a positive Neumann stencil, in units of dx (at strong
anisotropy the rows take mfdm's wider default radii,
:func:`anisph.operators.positive.default_max_radius`)."""

POSITIVE_COST_POWER = 3.0
"""q of the LP cost sum_J |e_J|^q s_J of the positive Neumann rows (mfdm's: the size of the
third-order truncation term)."""

CORNER_TOLERANCE = 1e-9
"""A Neumann particle is on a face of the cloud's bounding box within this fraction of the box's
extent (two faces or more: a corner, see :func:`positive_rows`)."""


@dataclass
class NeumannRows:
    """The Neumann rows of a problem.

    Attributes
    ----------
    matrix : (n_N, N) R, the rows of the Neumann particles in the order of the cloud
    diagnostics : JSON-ready numbers (``neumann_rows`` and the method's own)
    rhs : (n_N,) the rows' own data, replacing q_N in the right-hand side (positive rows: the
        source and the fluxes folded in), or None: q_N
    """

    matrix: sp.csr_matrix
    diagnostics: dict[str, Any]
    rhs: NDArray[np.float64] | None = None


def flux_rows(problem: Problem, geometry: Geometry, method: str) -> sp.csr_matrix:
    """R = (n_I^T F_I) over the Neumann particles I, (n_N, N): (R p)_I = sum_J (-M_I n_I) . w_IJ
    (p_J - p_I) = -(M <grad p>)_I . n_I.

    Built from the pairs of the Neumann particles only, with the gradient weights w of ``method``
    ("quadratic" or "sph"): the flux operator F of the whole cloud is not needed.
    """
    n = problem.cloud.n
    rows = np.flatnonzero(problem.neumann_mask)
    pairs = geometry.pairs
    weights = geometry.gradient_weights_for(method)
    # a_I = -M_I n_I (M symmetric); the pair coefficient is a_I . w_IJ.
    a = -np.einsum("kab,kb->ka", problem.mobility_values[rows], problem.cloud.normals[rows])
    owner, pos = row_positions(pairs.indptr, rows)
    coeff = np.einsum("pa,pa->p", weights[pos], a[owner])
    diag = -np.bincount(owner, weights=coeff, minlength=len(rows))
    return sp.csr_matrix(
        (
            np.append(coeff, diag),
            (np.append(owner, np.arange(len(rows))), np.append(pairs.j[pos], rows)),
        ),
        shape=(len(rows), n),
    )


def _corner_weights(
    mobility: NDArray[np.float64], normals: NDArray[np.float64]
) -> NDArray[np.float64] | None:
    """alpha >= 0 with (N alpha)^T M n_k > 0 for every face normal n_k (columns of N, d x f): the
    combination w = N alpha of the faces' conditions whose conormal -M w points into the corner;
    None when NNLS finds none."""
    gram = normals.T @ mobility @ normals
    alpha, _ = nnls(gram, np.ones(normals.shape[1]))
    if not (gram @ alpha > 1e-12 * np.abs(gram).max()).all():
        return None
    return alpha


def _box_corners(cloud: Any, rows: NDArray[np.int64]) -> tuple[NDArray[np.int64], list[Any]]:
    """The rows on two or more faces of the cloud's bounding box, and the outward normals (d, f)
    of those faces for each."""
    pts = cloud.points
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    tol = CORNER_TOLERANCE * float(np.max(hi - lo))
    low = np.abs(pts[rows] - lo) <= tol
    high = np.abs(pts[rows] - hi) <= tol
    corner = np.flatnonzero(low.sum(axis=1) + high.sum(axis=1) >= 2)
    faces = []
    for k in corner:
        eye = np.eye(cloud.dim)
        faces.append(np.column_stack([-eye[:, low[k]], eye[:, high[k]]]))
    return corner, faces


def positive_rows(
    problem: Problem,
    geometry: Geometry,
    max_radius: float | None = None,
    progress: Reporter | None = None,
) -> NeumannRows:
    """Positive Neumann rows (R p)_I = sum_J s_J (p_J - p_I) + sum_y s_y (p_D(y) - p_I) = data_I,
    s >= 0; (n_N, N) and ``info``.

    Two constraint sets, the first feasible at the smallest radius of the row (positive
    stencils of :func:`anisph.operators.positive.stencils.positive_stencils`, with the problem's
    :func:`anisph.system.box.box_boundary`: flux columns of the Neumann particles, the row's own
    included, and boundary points on the Dirichlet faces):

    1. *balance*: sum_J s_J d_J = b_I + sum_B lambda_B M_I n_B and sum_J s_J d_J d_J^T - 2 sum_B
       lambda_B sym(M_I n_B (r_B - r_I)^T) = 2 M_I (b = div M), i.e. the PDE at r_I with the
       conditions folded in; data_I = -g_I - sum_B lambda_B q_B;
    2. *flux*: sum_J s_J d_J = -M_I w_I / dx, data_I = q_w / dx, with w_I = n_I, except at a corner
       of the box (a particle on two or more of its faces, of outward normals n_k) where the data
       are a callable or zero: there w_I = sum_k alpha_k n_k with alpha >= 0 such that -M_I w_I
       points into the corner (:func:`_corner_weights`), and q_w = sum_k alpha_k q_N(r_I, n_k)
       (both conditions hold at the corner); an averaged normal there may leave -M n_I outside it.

    Data terms of boundary points are subtracted from data_I. The system takes the rows as
    -R p = -data (:attr:`NeumannRows.rhs` = data replaces q_N).

    Returns the rows, their data and diagnostics: the number of rows that needed each candidate
    radius, the fallback (NNLS) rows, and how many rows are balance rows.
    """
    cloud = problem.cloud
    dx = cloud.spacing
    dim = cloud.dim
    rows = np.flatnonzero(problem.neumann_mask)
    mobility = problem.mobility_values[rows]
    mu = np.trace(mobility, axis1=1, axis2=2) / dim
    mhat = mobility / mu[:, None, None]
    if problem.mobility.is_constant:
        bhat = np.zeros((len(rows), dim))
    else:
        divergence = geometry.tensor_divergence(np.ascontiguousarray(problem.mobility_values))
        bhat = divergence[rows] * (dx / mu[:, None])
    w = cloud.normals[rows].copy()
    flux_data = np.array(problem.neumann_values, dtype=np.float64)
    corner, faces = _box_corners(cloud, rows)
    for k, normals in zip(corner, faces):
        callable_data = problem.neumann_function is not None
        if not (callable_data or flux_data[k] == 0.0):
            continue
        alpha = _corner_weights(mobility[k], normals)
        if alpha is None:
            continue
        # Scaled like n_I: the row keeps its size.
        alpha = alpha / float(cloud.normals[rows[k]] @ normals @ alpha)
        w[k] = normals @ alpha
        if callable_data:
            point = np.repeat(cloud.points[rows[k]][None], normals.shape[1], axis=0)
            q = np.asarray(problem.neumann_function(point, normals.T), dtype=np.float64)
            flux_data[k] = float(np.broadcast_to(q, (normals.shape[1],)) @ alpha)

    box = box_boundary(problem)
    first = geometry.pairs.radius / dx
    width = stencil_width(mhat)
    start = np.maximum(first, width * (1 + 1e-6))
    floor = POSITIVE_MAX_RADIUS if max_radius is None else float(max_radius)
    cap = np.maximum(np.maximum(default_max_radius(mhat), floor), start)
    if max_radius is not None:
        cap = np.full(len(rows), max(float(max_radius), first))
        start = np.minimum(start, cap)
    balance = (
        moment_indices(dim, (1, 2)),
        moment_rhs(mhat, bhat, moment_indices(dim, (1, 2))),
        True,
    )
    flux = (moment_indices(dim, (1,)), -np.einsum("kab,kb->ka", mhat, w))
    found = positive_stencils(
        geometry,
        rows,
        [balance, flux] if box is not None else [flux],
        cap,
        cost_power=POSITIVE_COST_POWER,
        progress=progress,
        label="positive Neumann rows",
        first_radius=start,
        boundary=box,
        rays=selling(mhat)[1].astype(np.float64),
        tensors=mhat,
    )
    place = np.full(cloud.n, -1, dtype=np.int64)
    place[rows] = np.arange(len(rows))
    scale = mu / dx**2
    local = place[found.rows]
    weights = found.weights * scale[local]
    keep = weights > 0
    local, cols, weights = local[keep], found.cols[keep], weights[keep]
    point_rows = place[found.boundary_rows]
    empty = (np.bincount(local, minlength=len(rows)) == 0) & (
        np.bincount(point_rows, minlength=len(rows)) == 0
    )
    if empty.any():
        k = int(rows[np.argmax(empty)])
        raise ValueError(
            f"neumann: no positive flux stencil for particle {k} at {cloud.points[k].tolist()} "
            f"within {float(cap[np.argmax(empty)]):g} dx; use neumann_rows='quadratic' or 'sph'"
        )
    point_weights = found.boundary_weights * scale[point_rows]
    diag = -np.bincount(local, weights=weights, minlength=len(rows)) - np.bincount(
        point_rows, weights=point_weights, minlength=len(rows)
    )
    matrix = sp.csr_matrix(
        (np.append(weights, diag), (np.append(local, np.arange(len(rows))), np.append(cols, rows))),
        shape=(len(rows), cloud.n),
    )
    is_balance = found.constraint_set == 0 if box is not None else np.zeros(len(rows), dtype=bool)
    data = np.where(is_balance, -problem.source_values[rows], flux_data / dx)
    if found.flux_rows.size:
        q = np.zeros(cloud.n)
        q[problem.neumann_mask] = problem.neumann_values
        # lambda = lambda^ / dx (moments scaled by mu / dx, as in mfdm).
        data -= np.bincount(
            place[found.flux_rows],
            weights=found.flux_weights / dx * q[found.flux_cols],
            minlength=len(rows),
        )
    if point_rows.size:
        data -= np.bincount(
            point_rows,
            weights=point_weights * box.dirichlet_at(found.boundary_points),
            minlength=len(rows),
        )
    fallback = [int(i) for i in found.fallback]
    if fallback:
        warnings.warn(
            f"neumann: {len(fallback)} particle(s) have no consistent positive flux stencil within "
            f"{float(cap.max()):g} dx "
            f"and use a non-negative least-squares one (first: {fallback[0]} at "
            f"{cloud.points[fallback[0]].tolist()}); "
            "listed in solution.info['neumann_fallback']",
            AnisphWarning,
            stacklevel=3,
        )
    counts = {f"{radius:.3g} dx": count for radius, count in found.radius_counts.items()}
    if fallback:
        counts["fallback"] = len(fallback)
    return NeumannRows(
        matrix,
        {
            "neumann_rows": "positive",
            "neumann_radius_counts": counts,
            "neumann_fallback": fallback,
            "neumann_balance_rows": int(is_balance.sum()),
        },
        rhs=data,
    )


def conservative_rows(
    problem: Problem,
    L: sp.csr_matrix,
    volumes: NDArray[np.float64] | None = None,
    areas: NDArray[np.float64] | None = None,
) -> sp.csr_matrix:
    """The scheme's own rows at the Neumann particles, as flux balances: R = diag(V_N / A_N) L_N.

    The row says that the flux leaving the particle's volume through the boundary is the
    prescribed one, Q_N = V_N (L_h p)_N = A_N q_N (theory §11; the source of a Neumann particle is
    not used, as in every Neumann row). With a conservative scheme (brookshaw) the Neumann
    particles then pass exactly A_N q_N, and a no-flow side passes nothing. A_N is the cloud
    field ``"area"`` (grid and FVCA5 mesh clouds carry it); it is needed only where q_N != 0
    (without it, rows of q_N = 0 stay L_N: the same balance, unscaled).
    ``volumes``: the V the scheme divided its rows by, when not the cloud's (voronoi: its cells);
    ``areas``: the boundary areas the scheme knows (voronoi: its cells' parts of the box), used
    when the cloud has no field ``"area"``.
    """
    rows = np.flatnonzero(problem.neumann_mask)
    q = problem.neumann_values
    weight = np.ones(len(rows))
    area = problem.cloud.fields.get("area", areas)
    known = area is not None and bool((np.asarray(area, dtype=np.float64)[rows] > 0).all())
    if np.any(q != 0) or known:
        # Where the areas are known the rows are balances in flux units even for q_N = 0: a
        # face particle of almost no volume (a grid's cells) would otherwise give rows 1 / V_N
        # times the others, and the solver's residual would measure them alone.
        if area is None:
            raise ValueError(
                "neumann_rows='conservative' with nonzero Neumann data needs the boundary area of "
                "each Neumann particle: the cloud field 'area' (grid and FVCA5 mesh clouds carry "
                "it; scheme='voronoi' computes it)"
            )
        a = np.asarray(area, dtype=np.float64)[rows]
        if not (a > 0).all():
            k = int(rows[np.argmax(~(a > 0))])
            raise ValueError(f"cloud field 'area': Neumann particle {k} has area {area[k]}")
        vol = problem.cloud.volumes if volumes is None else volumes
        weight = vol[rows] / a
    return sp.csr_matrix(sp.diags(weight) @ L[rows])


def neumann_rows(
    problem: Problem,
    geometry: Geometry,
    method: str,
    progress: Reporter | None = None,
    operator: sp.csr_matrix | None = None,
    volumes: NDArray[np.float64] | None = None,
    areas: NDArray[np.float64] | None = None,
) -> NeumannRows:
    """The Neumann rows R (n_N, N) with R p ~ q_N by ``method`` ("quadratic", "sph", "positive",
    or "conservative": the rows of the assembled scheme ``operator``, :func:`conservative_rows`)."""
    if method not in NEUMANN_ROWS:
        raise ValueError(f"neumann_rows must be one of {', '.join(NEUMANN_ROWS)}, got {method!r}")
    if method == "positive":
        return positive_rows(problem, geometry, progress=progress)
    if method == "conservative":
        if not sp.issparse(operator):
            raise ValueError(
                "neumann_rows='conservative' needs the assembled operator (matrix_free=False)"
            )
        return NeumannRows(
            conservative_rows(problem, operator, volumes, areas), {"neumann_rows": method}
        )
    return NeumannRows(flux_rows(problem, geometry, method), {"neumann_rows": method})
