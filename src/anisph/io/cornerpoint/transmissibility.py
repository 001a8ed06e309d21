"""Two-point transmissibilities of a corner-point grid's connections, by Eclipse's formula.

Each connection f between cells a and b gets one half-transmissibility per side, from the cell's
centre c to the face centre x_f the connection names for that side (``centre_a``, ``centre_b``),

    T_half = k_dir NTG |A . D| / |D|^2,    D = x_f - c,

with A the connection's area vector, k_dir the cell's PERMX, PERMY or PERMZ for an I, J or K
connection and NTG applied to the I and J directions only (the net thickness scales the lateral
flow area, not the vertical one). The connection's transmissibility is the harmonic sum of the two
halves times the face's multiplier,

    T = m T_a T_b / (T_a + T_b)    (0 where T_a + T_b = 0),

times Darcy's constant (:data:`~anisph.io.cornerpoint.grid.DARCY`) for the deck's units.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .grid import CornerPointGrid

__all__ = ["CELL_CENTRE", "cell_centres", "half_transmissibilities", "transmissibilities"]

CELL_CENTRE = "corners"
"""The point of each cell a half-transmissibility is measured from: ``"corners"``, the mean of the
cell's 8 corners (Eclipse's and OPM's cell centre), or ``"centroid"``, the exact centroid of the
trilinear hexahedron (:attr:`CornerPointGrid.centres`). The two coincide on parallelepipeds."""

_CENTRES = ("corners", "centroid")


def _check_grid(grid: object) -> CornerPointGrid:
    if not isinstance(grid, CornerPointGrid):
        raise TypeError(f"grid must be a CornerPointGrid, got {type(grid).__name__}")
    return grid


def cell_centres(grid: CornerPointGrid) -> NDArray[np.float64]:
    """The cell centres the half-transmissibilities start from, (n, 3), by :data:`CELL_CENTRE`.

    ``"corners"``: c = (1/8) sum of the cell's corners; ``"centroid"``: ``grid.centres``.

    Raises
    ------
    TypeError
        ``grid`` is not a :class:`CornerPointGrid`.
    ValueError
        :data:`CELL_CENTRE` is neither ``"corners"`` nor ``"centroid"``.
    """
    _check_grid(grid)
    if CELL_CENTRE == "corners":
        return grid.corners.mean(axis=1)
    if CELL_CENTRE == "centroid":
        return np.asarray(grid.centres, dtype=np.float64)
    raise ValueError(f"CELL_CENTRE must be one of {', '.join(_CENTRES)}, got {CELL_CENTRE!r}")


def half_transmissibilities(grid: CornerPointGrid) -> NDArray[np.float64]:
    """The half-transmissibilities of every connection of ``grid``, (F, 2): column 0 the side of
    cell ``a``, column 1 that of cell ``b``.

    T_half = k_dir NTG |A . D| / |D|^2, D = (face centre of the side) - (cell centre,
    :func:`cell_centres`), A the connection's area vector, k_dir = PERMX, PERMY, PERMZ of the
    cell for a connection in direction 0, 1, 2; NTG multiplies directions 0 and 1 only. Units:
    permeability times length (mD ft or mD m), without Darcy's constant.

    Raises
    ------
    TypeError
        ``grid`` is not a :class:`CornerPointGrid`.
    ValueError
        A connection whose face centre coincides with the centre of one of its cells (D = 0),
        or with a direction outside 0..2.
    """
    _check_grid(grid)
    conn = grid.connections
    direction = np.asarray(conn.direction, dtype=np.int64)
    if direction.size and (direction.min() < 0 or direction.max() > 2):
        bad = int(np.flatnonzero((direction < 0) | (direction > 2))[0])
        raise ValueError(
            f"grid.connections.direction: connection {bad} has direction {direction[bad]}, "
            "expected 0, 1 or 2"
        )
    centres = cell_centres(grid)
    lateral = direction < 2
    out = np.empty((conn.n, 2))
    for side, (cells, face) in enumerate(((conn.a, conn.centre_a), (conn.b, conn.centre_b))):
        d = face - centres[cells]
        dd = np.einsum("ij,ij->i", d, d)
        if np.any(dd == 0.0):
            bad = int(np.flatnonzero(dd == 0.0)[0])
            raise ValueError(
                f"grid.connections: connection {bad}: the face centre coincides with the centre "
                f"of cell {int(cells[bad])} (a zero-length half-transmissibility)"
            )
        k = grid.permeability[cells, direction]
        k = np.where(lateral, k * grid.ntg[cells], k)
        out[:, side] = k * np.abs(np.einsum("ij,ij->i", conn.area, d)) / dd
    return out


def transmissibilities(grid: CornerPointGrid, darcy: bool = True) -> NDArray[np.float64]:
    """The transmissibility of every connection of ``grid``, (F,).

    T = m T_a T_b / (T_a + T_b) with the halves of :func:`half_transmissibilities` and m the
    connection's multiplier (T = 0 where both halves vanish), times ``grid.darcy`` when
    ``darcy``: then in rb/day/psi per cP (FIELD) or rm3/day/bar per cP (METRIC), Eclipse's
    TRANX/TRANY/TRANZ; otherwise in mD ft (FIELD) or mD m (METRIC).

    Raises
    ------
    TypeError
        ``grid`` is not a :class:`CornerPointGrid`, ``darcy`` not a bool.
    ValueError
        See :func:`half_transmissibilities`.
    """
    if not isinstance(darcy, (bool, np.bool_)):
        raise TypeError(f"darcy must be True or False, got {darcy!r}")
    half = half_transmissibilities(grid)
    total = half[:, 0] + half[:, 1]
    product = half[:, 0] * half[:, 1]
    t = np.divide(product, total, out=np.zeros_like(total), where=total > 0.0)
    t *= grid.connections.multiplier
    if darcy:
        t *= grid.darcy
    return t
