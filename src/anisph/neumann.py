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

from .assembly import row_positions
from .exceptions import AnisphWarning
from .problem import Problem
from .sph import Geometry

NEUMANN_ROWS = ("quadratic", "sph", "positive")

POSITIVE_MAX_RADIUS = 8.0
"""Largest candidate radius of a positive Neumann stencil, in units of dx."""


def flux_rows(problem: Problem, geometry: Geometry, method: str) -> sp.csr_matrix:
    """R = (n_I^T F_I) over the Neumann particles I, (n_N, N): (R p)_I = sum_J (-M_I n_I) . w_IJ (p_J - p_I) = -(M <grad p>)_I . n_I.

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
    return sp.csr_matrix((np.append(coeff, diag), (np.append(owner, np.arange(len(rows))), np.append(pairs.j[pos], rows))),
                         shape=(len(rows), n))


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


def neumann_rows(problem: Problem, geometry: Geometry, method: str) -> tuple[sp.csr_matrix, dict[str, Any]]:
    """The Neumann rows R (n_N, N) with R p ~ q_N by ``method`` ("quadratic", "sph" or "positive")."""
    if method not in NEUMANN_ROWS:
        raise ValueError(f"neumann_rows must be one of {', '.join(NEUMANN_ROWS)}, got {method!r}")
    if method == "positive":
        return positive_rows(problem, geometry)
    return flux_rows(problem, geometry, method), {"neumann_rows": method}

