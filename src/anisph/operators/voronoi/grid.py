"""voronoi on a grid's own cells (theory §13): the faces, areas and volumes the cloud carries
(:class:`~anisph.core.cells.CellFaces`) instead of a Voronoi tessellation of the particles.

(L p)_I = sum_J T_IJ (p_J - p_I) / V_I with the two-point transmissibilities of the faces,
T = m / (1 / T_I + 1 / T_J), T_I = (e_I . M_I e_I) |A . D_I| / |D_I|^2 (:mod:`anisph.core.cells`;
e_I the direction the face's half reads its mobility along), V_I the cells' volumes (the
cloud's). With a grid's cell tensors and axes these are Eclipse's transmissibilities: the
two-point flux approximation of the grid itself. Faces to particles on the grid's boundary
(D_J = 0) carry the boundary condition of that particle.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ...core.assembly import listed_gradient_matrix
from ...core.cells import CellFaces
from ...core.cloud import ParticleCloud
from ...core.tensors import TensorField
from ..base import Assembly


def face_flux_fit(
    a: NDArray[np.int64],
    b: NDArray[np.int64],
    t: NDArray[np.float64],
    area: NDArray[np.float64],
    n: int,
) -> sp.csr_matrix:
    """F (N d, N): u_I the least-squares fit of its faces' fluxes,
    u_I = argmin sum_f (F_f - A_f . u)^2 / |A_f|, F_f = T_f (p_I - p_J) out of I:
    u_I = G_I^-1 sum_f A_f F_f / |A_f|, G_I = sum_f A_f A_f^T / |A_f| (the fit of voronoi's
    :func:`~anisph.operators.voronoi.fluxes.flux_operator` with the grid's own face vectors;
    exact for a flux constant around a closed cell). A cell whose faces do not span every
    direction (a column of cells in 1D) gets the least-norm fit."""
    d = area.shape[1]
    magnitude = np.linalg.norm(area, axis=1)
    weight = np.where(magnitude > 0, 1.0 / np.where(magnitude > 0, magnitude, 1.0), 0.0)
    gram = np.empty((n, d, d))
    for i in range(d):
        for j in range(i, d):
            g = area[:, i] * area[:, j] * weight
            gram[:, i, j] = gram[:, j, i] = np.bincount(a, g, n) + np.bincount(b, g, n)
    # Closed cells have a well-conditioned Gram matrix: the batched inverse; the others (cells
    # whose faces miss a direction) the pseudo-inverse.
    ev = np.linalg.eigvalsh(gram)
    with np.errstate(divide="ignore", invalid="ignore"):
        good = ev[:, 0] > 1e-10 * ev[:, -1]
    inverse = np.empty_like(gram)
    inverse[good] = np.linalg.inv(gram[good])
    if not good.all():
        inverse[~good] = np.linalg.pinv(gram[~good], rcond=1e-10, hermitian=True)
    # Out of a: A, out of b: -A; F = T (p_owner - p_other): the coefficient of p_other - p_owner
    # is -T A / |A| mapped by G^-1.
    ca = -np.einsum("fab,fb->fa", inverse[a], area) * (t * weight)[:, None]
    cb = np.einsum("fab,fb->fa", inverse[b], area) * (t * weight)[:, None]
    return listed_gradient_matrix(
        np.concatenate([a, b]), np.concatenate([b, a]), np.concatenate([ca, cb]), n
    )


def grid_assembly(cloud: ParticleCloud, mobility: TensorField, matrix_only: bool) -> Assembly:
    """The operator of voronoi on the cells ``cloud.cells`` (module docstring); with
    ``matrix_only`` without the particle-flux operator and the boundary areas."""
    cells = cloud.cells
    assert isinstance(cells, CellFaces)
    n = cloud.n
    tensors = mobility.evaluate(cloud.points)
    t = cells.transmissibilities(tensors)
    a, b = cells.a, cells.b
    vol = cloud.volumes
    rows = np.concatenate([a, b])
    cols = np.concatenate([b, a])
    vals = np.concatenate([t, t]) / vol[rows]
    diag = -np.bincount(rows, weights=vals, minlength=n)
    matrix = sp.csr_matrix(
        (
            np.concatenate([vals, diag]),
            (np.concatenate([rows, np.arange(n)]), np.concatenate([cols, np.arange(n)])),
        ),
        shape=(n, n),
    )
    matrix.sum_duplicates()
    matrix.sort_indices()
    magnitude = np.linalg.norm(cells.area, axis=1)
    pair_flux = area_on_box = None
    if not matrix_only:
        pair_flux = face_flux_fit(a, b, t, cells.area, n)
        on_face = np.einsum("fa,fa->f", cells.db, cells.db) == 0
        area_on_box = np.bincount(b[on_face], weights=magnitude[on_face], minlength=n)
    connected = np.zeros(n, dtype=bool)
    connected[a[t > 0]] = True
    connected[b[t > 0]] = True
    return Assembly(
        matrix,
        {
            "voronoi": {
                "cells": "grid",
                "faces": int(cells.n),
                "zero_transmissibility": int((t == 0).sum()),
                "isolated": int((~connected).sum()),
            }
        },
        volumes=np.asarray(vol, dtype=np.float64),
        boundary_rhs=None,
        pair_flux=pair_flux,
        boundary_area=area_on_box,
        smooth=None,
    )
