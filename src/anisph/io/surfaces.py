"""Domains from files (:func:`read_domain`): a closed surface (STL, OBJ, PLY, OFF, VTK, VTU, ...,
any surface meshio reads) or a 2D outline."""

from __future__ import annotations

from os import PathLike
from pathlib import Path

import meshio
import numpy as np
from numpy.typing import NDArray

from ..core.domains import Domain, Polygon, Surface

FACES = ("triangle", "quad", "polygon")
"""The cell types whose cells are faces of a surface (a quad or polygon is cut into a fan of
triangles from its first vertex)."""


def read_domain(path: str | PathLike[str]) -> Domain:
    """The domain bounded by the surface or outline in the file ``path``.

    3D points: the faces (:data:`FACES`) make a :class:`~anisph.core.domains.Surface` (closed,
    coincident points merged). 2D points (two columns, or z = 0 everywhere): the ``line`` cells,
    which must form one closed loop, else the boundary edges (those of one face) of the faces,
    make a :class:`~anisph.core.domains.Polygon` through the loop's vertices.

    Raises
    ------
    ValueError
        Naming the file: unreadable, no faces or lines, not closed, several loops (2D), or
        a surface that :class:`~anisph.core.domains.Surface` refuses.
    """
    name = str(path)
    if not Path(path).is_file():
        raise FileNotFoundError(f"{name}: no such file")
    try:
        # meshio's STL reader multiplies the header's triangle count as a numpy scalar to tell
        # binary from ASCII, which overflows (harmlessly) on ASCII files.
        with np.errstate(over="ignore"):
            mesh = meshio.read(name)
    except (meshio.ReadError, ValueError, KeyError, IndexError, UnicodeDecodeError) as exc:
        # meshio's readers fail on a malformed file with whatever their parsing meets.
        raise ValueError(f"{name}: cannot read it as a mesh ({exc})") from exc
    points = np.asarray(mesh.points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] not in (2, 3) or not len(points):
        raise ValueError(f"{name}: no 2D or 3D points")
    faces = [_fan(np.asarray(block.data)) for block in mesh.cells if block.type.startswith(FACES)]
    lines = [np.asarray(block.data) for block in mesh.cells if block.type == "line"]
    planar = points.shape[1] == 2 or bool(np.all(points[:, 2] == 0.0))
    try:
        if planar:
            if lines:
                edges = np.concatenate(lines)
            elif faces:
                edges = _boundary_edges(np.concatenate(faces))
            else:
                raise ValueError("it has no line or face cells")
            return Polygon(points[_loop(edges), :2])
        if not faces:
            raise ValueError("it has no triangle, quad or polygon cells")
        return Surface(points, np.concatenate(faces))
    except ValueError as exc:
        raise ValueError(f"{name}: {exc}") from None


def _fan(cells: NDArray[np.int64]) -> NDArray[np.int64]:
    """Cells of k >= 3 vertices as the k - 2 triangles (v_0, v_i, v_(i+1))."""
    k = cells.shape[1]
    return np.concatenate([cells[:, [0, i, i + 1]] for i in range(1, k - 1)]).astype(np.int64)


def _boundary_edges(triangles: NDArray[np.int64]) -> NDArray[np.int64]:
    """The edges of exactly one of ``triangles``."""
    edges = np.sort(triangles[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), axis=1)
    unique, counts = np.unique(edges, axis=0, return_counts=True)
    return unique[counts == 1]


def _loop(edges: NDArray[np.int64]) -> NDArray[np.int64]:
    """The vertices of the one closed loop that ``edges`` (E, 2) form, in order; ValueError
    unless every vertex has two edges and they are connected."""
    edges = edges[edges[:, 0] != edges[:, 1]]
    if not len(edges):
        raise ValueError("it has no edges")
    vertices, degree = np.unique(edges, return_counts=True)
    if (degree != 2).any():
        raise ValueError(
            f"its edges do not form a closed loop ({int((degree != 2).sum())} vertices with "
            "other than two edges)"
        )
    neighbours: dict[int, list[int]] = {int(v): [] for v in vertices}
    for a, b in edges.tolist():
        neighbours[a].append(b)
        neighbours[b].append(a)
    start = int(vertices[0])
    loop = [start]
    previous, current = start, neighbours[start][0]
    while current != start:
        loop.append(current)
        a, b = neighbours[current]
        previous, current = current, (b if a == previous else a)
    if len(loop) < len(vertices):
        raise ValueError(
            f"its edges form more than one loop (one of {len(loop)} of its {len(vertices)} "
            "vertices); a polygon has one"
        )
    return np.array(loop)
