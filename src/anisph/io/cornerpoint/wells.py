"""Well indices of a corner-point grid's well connections: Peaceman's model as Eclipse applies it.

A connection of a well in a cell exchanges q = WI (p_bh - p_cell) per unit viscosity with the
cell, positive into the reservoir. Where the deck gives the connection transmissibility factor
(COMPDAT item 8, CF) it is the well index; otherwise

    WI = 2 pi Kh / (ln(r_o / r_w) + S),    Kh = sqrt(k_1 k_2) h    (COMPDAT item 10 when given),

r_w half the wellbore diameter, S the skin, k_1, k_2 the permeabilities across the connection and
h the cell's extent along it, r_o Peaceman's equivalent radius of an anisotropic cell of extents
d_1, d_2 across the connection (Peaceman 1983),

    r_o = 0.28 sqrt(sqrt(k_2/k_1) d_1^2 + sqrt(k_1/k_2) d_2^2) / ((k_2/k_1)^(1/4) + (k_1/k_2)^(1/4))

0.198 d for square isotropic cells. Directions: Z: (k_1, k_2, h) from (PERMX, PERMY, dz), (d_1,
d_2) = (dx, dy); X: PERMY, PERMZ, dx and (dy, dz); Y: PERMZ, PERMX, dy and (dz, dx). The vertical
extent dz is the net thickness NTG dz wherever it enters. The extents of a corner-point cell are
Eclipse's (:func:`cell_dimensions`).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .grid import CornerPointGrid, Well

__all__ = ["cell_dimensions", "peaceman_index"]

# (across 1, across 2, along) of each penetration direction: the permutation Eclipse and OPM use.
_PERMUTATION = {"X": (1, 2, 0), "Y": (2, 0, 1), "Z": (0, 1, 2)}

# The corners of the minus and plus I and J faces in Eclipse's corner order.
_FACES = (((0, 2, 4, 6), (1, 3, 5, 7)), ((0, 1, 4, 5), (2, 3, 6, 7)))


def cell_dimensions(grid: CornerPointGrid, cells: NDArray[np.int64] | None = None) -> NDArray:
    """Eclipse's extents dx, dy, dz of corner-point cells, (m, 3).

    dx: the horizontal distance between the centres (means of the 4 corners) of the cell's minus
    and plus I faces; dy the same for the J faces; dz: the mean depth of the 4 bottom corners less
    that of the 4 top corners.

    Parameters
    ----------
    grid : CornerPointGrid
    cells : (m,) int, optional
        Active indices; default all cells.

    Raises
    ------
    TypeError
        ``grid`` is not a :class:`CornerPointGrid`.
    ValueError
        ``cells`` not integers in 0..n-1.
    """
    if not isinstance(grid, CornerPointGrid):
        raise TypeError(f"grid must be a CornerPointGrid, got {type(grid).__name__}")
    corners = grid.corners if cells is None else grid.corners[_cells(grid, cells, "cells")]
    out = np.empty((corners.shape[0], 3))
    for axis, (minus, plus) in enumerate(_FACES):
        step = corners[:, plus, :2].mean(axis=1) - corners[:, minus, :2].mean(axis=1)
        out[:, axis] = np.hypot(step[:, 0], step[:, 1])
    out[:, 2] = corners[:, 4:, 2].mean(axis=1) - corners[:, :4, 2].mean(axis=1)
    return out


def _cells(grid: CornerPointGrid, cells: object, name: str) -> NDArray[np.int64]:
    c = np.asarray(cells)
    if c.ndim != 1 or not (c.size == 0 or np.issubdtype(c.dtype, np.integer)):
        raise ValueError(f"{name} must be a 1D array of active cell indices, got {cells!r}")
    n = grid.n_active
    if c.size and (c.min() < 0 or c.max() >= n):
        raise ValueError(f"{name}: active cell indices must lie in 0..{n - 1}")
    return c.astype(np.int64)


def _column(well: Well, name: str, m: int) -> NDArray[np.float64]:
    try:
        v = np.asarray(getattr(well, name), dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"well {well.name!r}: {name} must be numbers") from None
    if v.shape != (m,):
        raise ValueError(f"well {well.name!r}: {name} has shape {v.shape}, expected ({m},)")
    return v


def peaceman_index(grid: CornerPointGrid, well: Well, darcy: bool = True) -> NDArray[np.float64]:
    """The well index WI of each open connection of ``well``, (m,), in COMPDAT order.

    WI = CF where the deck gave the connection factor (``well.cf`` not NaN; CF is in deck units,
    so divided by ``grid.darcy`` when not ``darcy``); otherwise Peaceman's

        WI = 2 pi Kh / (ln(r_o / r_w) + S),    r_w = diameter / 2,

    Kh = ``well.kh`` where given, else sqrt(k_1 k_2) h, and r_o the anisotropic equivalent radius
    of the module's formula, with the permeabilities and Eclipse's extents
    (:func:`cell_dimensions`, vertical extent times NTG) of the connection's cell permuted by its
    direction (Z: k_1, k_2 = PERMX, PERMY across dx, dy, h = NTG dz). Times ``grid.darcy`` when
    ``darcy``: rb/day/psi per cP (FIELD) or rm3/day/bar per cP (METRIC), Eclipse's CF; otherwise
    mD ft (FIELD) or mD m (METRIC).

    Raises
    ------
    TypeError
        ``grid`` or ``well`` of the wrong type, ``darcy`` not a bool.
    ValueError
        Inconsistent lengths of the well's arrays, cells outside the grid, a direction other than
        X, Y, Z, a non-positive given CF or Kh, and where the index is computed: a non-positive
        or non-finite diameter, permeability or extent, r_w >= r_o, or ln(r_o / r_w) + S <= 0.
    """
    if not isinstance(grid, CornerPointGrid):
        raise TypeError(f"grid must be a CornerPointGrid, got {type(grid).__name__}")
    if not isinstance(well, Well):
        raise TypeError(f"well must be a Well, got {type(well).__name__}")
    if not isinstance(darcy, (bool, np.bool_)):
        raise TypeError(f"darcy must be True or False, got {darcy!r}")
    name = well.name
    cells = _cells(grid, well.cells, f"well {name!r}: cells")
    m = cells.size
    cf = _column(well, "cf", m)
    kh = _column(well, "kh", m)
    diameter = _column(well, "diameter", m)
    skin = _column(well, "skin", m)
    direction = np.asarray(well.direction).astype(str)
    if direction.shape != (m,):
        raise ValueError(f"well {name!r}: direction has shape {direction.shape}, expected ({m},)")
    unknown = sorted(set(direction.tolist()) - set(_PERMUTATION))
    if unknown:
        raise ValueError(
            f"well {name!r}: direction must be 'X', 'Y' or 'Z', got {', '.join(map(repr, unknown))}"
        )
    for label, values in (("cf", cf), ("kh", kh)):
        given = ~np.isnan(values)
        if np.any(given & ~(np.isfinite(values) & (values > 0.0))):
            raise ValueError(
                f"well {name!r}: {label} must be positive where given (NaN where defaulted)"
            )
    if np.any(~np.isfinite(skin)):
        raise ValueError(f"well {name!r}: skin must be finite")

    wi = np.empty(m)
    deck = ~np.isnan(cf)
    wi[deck] = cf[deck] if darcy else cf[deck] / grid.darcy
    todo = np.flatnonzero(~deck)
    if todo.size:
        wi[todo] = _peaceman(
            grid, well, cells[todo], direction[todo], kh[todo], diameter[todo], skin[todo], todo
        )
        if darcy:
            wi[todo] *= grid.darcy
    return wi


def _peaceman(
    grid: CornerPointGrid,
    well: Well,
    cells: NDArray[np.int64],
    direction: NDArray[np.str_],
    kh: NDArray[np.float64],
    diameter: NDArray[np.float64],
    skin: NDArray[np.float64],
    rows: NDArray[np.int64],
) -> NDArray[np.float64]:
    """2 pi Kh / (ln(r_o / r_w) + S) of the connections ``rows`` of ``well``, without Darcy's
    constant."""
    name = well.name
    ijk = np.asarray(well.ijk)

    def where(bad: NDArray[np.bool_]) -> str:
        r = int(rows[np.flatnonzero(bad)[0]])
        return f"well {name!r}, connection {r} (cell {tuple(int(v) for v in ijk[r])})"

    bad = ~(np.isfinite(diameter) & (diameter > 0.0))
    if np.any(bad):
        raise ValueError(f"{where(bad)}: diameter must be positive and finite")
    extent = cell_dimensions(grid, cells)
    extent[:, 2] *= grid.ntg[cells]
    perm = grid.permeability[cells]
    k = np.empty_like(perm)
    d = np.empty_like(extent)
    for label, p in _PERMUTATION.items():
        sel = direction == label
        k[sel] = perm[sel][:, p]
        d[sel] = extent[sel][:, p]
    for what, values in (("permeability", k), ("extent", d)):
        bad = ~np.all(np.isfinite(values) & (values > 0.0), axis=1)
        if np.any(bad):
            raise ValueError(f"{where(bad)}: the cell's {what} must be positive and finite")
    k21 = k[:, 1] / k[:, 0]
    r_o = (
        0.28
        * np.sqrt(np.sqrt(k21) * d[:, 0] ** 2 + np.sqrt(1.0 / k21) * d[:, 1] ** 2)
        / (k21**0.25 + k21**-0.25)
    )
    r_w = 0.5 * diameter
    bad = r_w >= r_o
    if np.any(bad):
        r = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"{where(bad)}: the wellbore radius {r_w[r]:g} is not below Peaceman's radius "
            f"{r_o[r]:g} of the cell"
        )
    denominator = np.log(r_o / r_w) + skin
    bad = denominator <= 0.0
    if np.any(bad):
        raise ValueError(f"{where(bad)}: ln(r_o / r_w) + skin must be positive")
    kh = np.where(np.isnan(kh), np.sqrt(k[:, 0] * k[:, 1]) * d[:, 2], kh)
    return 2.0 * math.pi * kh / denominator
