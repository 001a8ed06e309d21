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

from ...core.cells import CellFaces
from ...core.cloud import ParticleCloud
from ...core.tensors import TensorField
from ..base import Assembly
from .fluxes import flux_operator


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
        # voronoi's fit of the face fluxes with the grid's own face vectors (no one-sided
        # faces: every face joins two cells of the grid).
        unit = cells.area / np.where(magnitude > 0, magnitude, 1.0)[:, None]
        every = np.ones(cells.n, dtype=bool)
        pair_flux = flux_operator(a, b, t, magnitude, unit, every, every, np.eye(cloud.dim), n)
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
