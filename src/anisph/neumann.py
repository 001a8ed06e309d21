"""Neumann boundary rows: discrete flux balances R p = q_N at particles tagged Neumann.

Each row approximates the outward flux -(M_I grad p(r_I)) . n_I, in one of three ways:

- ``"quadratic"`` / ``"sph"``: n_I^T F_I with the flux operator of that gradient, O(h^2) / O(h)
  consistent, no sign structure;
- ``"positive"``: a positive stencil (R p)_I = sum_J s_J (p_J - p_I), s_J >= 0, with the first-moment
  constraint sum_J s_J d_J = -M_I n_I (d_J = r_J - r_I), so sum_J s_J (p_J - p_I) = -(M_I n_I) . grad p
  + O(h): first order, but -R is a Z-matrix row with zero row sum, so a problem whose other rows are
  monotone (brookshaw, mfdm) stays an M-matrix. One linear program per row (HiGHS through
  ``scipy.optimize.linprog``), minimising sum_J |d_J|^2 s_J; the candidates grow from the pairs (2h)
  to ``max_radius`` dx. Where no positive stencil meets the constraint (corners with an averaged
  normal and an anisotropic M, typically) the row is the non-negative least-squares fit of it,
  inconsistent there but still positive; such particles are listed in ``info`` and warned about.
"""

from __future__ import annotations

from typing import Any

import warnings

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog, nnls
from scipy.spatial import cKDTree

from .exceptions import AnisphWarning
from .problem import Problem
from .sph import Geometry

NEUMANN_ROWS = ("quadratic", "sph", "positive")

POSITIVE_MAX_RADIUS = 8.0
"""Largest candidate radius of a positive Neumann stencil, in units of dx."""


def flux_rows(flux_operator: sp.csr_matrix, problem: Problem) -> sp.csr_matrix:
    """R = (n_I^T F_I) over the Neumann particles I, (n_N, N): R p = -(M grad p) . n with the operator's gradient."""
    n = problem.cloud.n
    d = problem.cloud.dim
    rows = np.flatnonzero(problem.neumann_mask)
    normals = problem.cloud.normals[rows]
    cols = rows[:, None] * d + np.arange(d)[None, :]
    select = sp.csr_matrix((normals.ravel(), cols.ravel(), np.arange(0, d * len(rows) + 1, d)), shape=(len(rows), n * d))
    return sp.csr_matrix(select @ flux_operator)


def positive_rows(
    problem: Problem, geometry: Geometry, max_radius: float = POSITIVE_MAX_RADIUS
) -> tuple[sp.csr_matrix, dict[str, Any]]:
    """Positive flux stencils: (R p)_I = sum_J s_J (p_J - p_I), s_J >= 0, sum_J s_J d_J = -M_I n_I; (n_N, N).

    Returns the rows and ``info`` with the number of rows that needed each candidate radius.
    """
    cloud = problem.cloud
    dx = cloud.spacing
    rows = np.flatnonzero(problem.neumann_mask)
    radii = [geometry.kernel.support * geometry.h]
    while radii[-1] < max_radius * dx:
        radii.append(min(1.5 * radii[-1], max_radius * dx))
    tree = cKDTree(cloud.points)
    pairs = geometry.pairs
    indptr, indices, data = [0], [], []
    radius_counts: dict[str, int] = {}
    fallback: list[int] = []
    for I in rows:
        target = -problem.mobility_values[I] @ cloud.normals[I]
        scale = float(np.linalg.norm(target))
        for k, radius in enumerate(radii):
            if k == 0:
                cand = np.asarray(pairs.j[pairs.indptr[I] : pairs.indptr[I + 1]])
            else:
                cand = np.asarray(tree.query_ball_point(cloud.points[I], radius), dtype=np.int64)
                cand = cand[cand != I]
            offsets = (cloud.points[cand] - cloud.points[I]) / dx
            res = linprog(
                np.einsum("kd,kd->k", offsets, offsets), A_eq=offsets.T, b_eq=target / scale,
                bounds=(0.0, None), method="highs",
            )
            if res.status == 0 and np.allclose(offsets.T @ res.x, target / scale, atol=1e-10):
                sigma = res.x
                key = f"{radius / dx:.3g} dx"
                break
        else:
            sigma = nnls(offsets.T, target / scale)[0]
            if not sigma.any():
                raise ValueError(
                    f"neumann: no positive flux stencil for particle {int(I)} at {cloud.points[I].tolist()} "
                    f"within {max_radius:g} dx (-M n = {target.tolist()}); use neumann_rows='quadratic' or 'sph'"
                )
            fallback.append(int(I))
            key = "fallback"
        radius_counts[key] = radius_counts.get(key, 0) + 1
        weights = sigma * scale / dx
        used = weights > 0
        indices.extend(cand[used].tolist() + [int(I)])
        data.extend(weights[used].tolist() + [-float(weights[used].sum())])
        indptr.append(len(indices))
    matrix = sp.csr_matrix((np.array(data), np.array(indices, dtype=np.int64), np.array(indptr)), shape=(len(rows), cloud.n))
    if fallback:
        warnings.warn(
            f"neumann: {len(fallback)} particle(s) have no consistent positive flux stencil within {max_radius:g} dx "
            f"and use a non-negative least-squares one (first: {fallback[0]} at {cloud.points[fallback[0]].tolist()}); "
            "listed in info['neumann_fallback']",
            AnisphWarning,
            stacklevel=3,
        )
    return matrix, {"neumann_rows": "positive", "neumann_radius_counts": radius_counts, "neumann_fallback": fallback}


def neumann_rows(
    problem: Problem, geometry: Geometry, method: str, flux_operator: sp.csr_matrix | None = None
) -> tuple[sp.csr_matrix, dict[str, Any]]:
    """The Neumann rows R (n_N, N) with R p ~ q_N by ``method`` ("quadratic", "sph" or "positive")."""
    if method not in NEUMANN_ROWS:
        raise ValueError(f"neumann_rows must be one of {', '.join(NEUMANN_ROWS)}, got {method!r}")
    if method == "positive":
        return positive_rows(problem, geometry)
    if flux_operator is None:
        raise ValueError(f"neumann_rows={method!r} needs the flux operator of that gradient")
    return flux_rows(flux_operator, problem), {"neumann_rows": method}

