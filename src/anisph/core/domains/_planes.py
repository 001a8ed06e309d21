"""Grouping simplices into planes: the :class:`~anisph.core.domains.base.Facets` of a polygon or
a triangulated surface."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from .base import Facets

COPLANAR = 1e-9
"""Simplices whose unit normals differ by less than this, and whose offsets n . x by less than
this fraction of the domain's extent, lie on one plane."""


def group_planes(
    simplices: NDArray[np.float64], normals: NDArray[np.float64], extent: float
) -> Facets:
    """The facets of ``simplices`` (T, d, d) with outward unit ``normals`` (T, d): simplices with
    the same plane (n, c = n . x_0) to :data:`COPLANAR` share it (connected components of the
    pairs within the tolerance); a plane's normal is its simplices' mean normal, normalised, and
    its offset their mean offset. Planes are numbered by their first simplex."""
    offsets = np.einsum("ta,ta->t", normals, simplices[:, 0])
    key = np.column_stack([normals, offsets / extent])
    pairs = cKDTree(key).query_pairs(COPLANAR, output_type="ndarray")
    t = len(simplices)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(t, t))
    _, label = connected_components(graph, directed=False)
    # Renumber by first occurrence, so that the planes follow the simplices' order.
    _, first, inverse = np.unique(label, return_index=True, return_inverse=True)
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(first)] = np.arange(len(first))
    plane = rank[inverse.reshape(-1)]
    count = len(first)
    normal = np.zeros((count, normals.shape[1]))
    np.add.at(normal, plane, normals)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    offset = np.bincount(plane, weights=offsets, minlength=count) / np.bincount(
        plane, minlength=count
    )
    return Facets(
        simplices=simplices.copy(), plane=plane.astype(np.int64), normal=normal, offset=offset
    )
