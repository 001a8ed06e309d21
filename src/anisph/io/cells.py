"""A deck's results per cell: the active cells as VTU hexahedra, a CSV row per cell, the wells'
rates as a table, and the units they are in.

:func:`write_cells` writes a :class:`~anisph.Solution` on a grid's cloud
(:meth:`~anisph.io.cornerpoint.CornerPointGrid.cloud`: a particle per active cell, field
``"cell"``) for ParaView or ResInsight: ``.vtu`` the active cells as hexahedra (their corner
points, depth as the third coordinate, as in the deck) with cell data, ``.csv`` one row per
active cell. :func:`write_well_rates` writes the rates of :attr:`anisph.Solution.well_rates`.

Units (:func:`deck_units`). The solve runs in the deck's units with unit viscosity: pressures in
psi (FIELD) or bar (METRIC), lengths in ft or m, permeability in mD. Its rates and flux densities
are then mD psi ft (mD bar m) and mD psi / ft; times the deck's Darcy constant
(:data:`~anisph.io.cornerpoint.grid.DARCY`) they are reservoir rates, rb/day (rm3/day) and
rb/day/ft2 (rm3/day/m2), per cP of viscosity: divide by the fluid's viscosity in cP.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import meshio
import numpy as np
from numpy.typing import NDArray

from ..system.solution import Solution
from .cornerpoint.grid import CornerPointGrid

__all__ = ["CELL_FORMATS", "deck_units", "write_cells", "write_well_rates"]

CELL_FORMATS = (".vtu", ".csv")
"""Suffixes :func:`write_cells` understands."""

UNITS: Mapping[str, Mapping[str, str]] = {
    "FIELD": {
        "pressure": "psi",
        "length": "ft",
        "permeability": "mD",
        "rate": "rb/day per cP",
        "flux": "rb/day/ft2 per cP",
    },
    "METRIC": {
        "pressure": "bar",
        "length": "m",
        "permeability": "mD",
        "rate": "rm3/day per cP",
        "flux": "rm3/day/m2 per cP",
    },
}
"""The units of a deck's results (module docstring)."""

# Eclipse's corner order (the top face (i-,j-), (i+,j-), (i-,j+), (i+,j+), then the bottom face)
# as a VTK hexahedron (a face counter-clockwise, then the opposite one): with depth as z the top
# face's normal by the right-hand rule points down, to the bottom face, as VTK wants.
_VTK_ORDER = np.array([0, 1, 3, 2, 4, 5, 7, 6])


def deck_units(grid: CornerPointGrid) -> dict[str, Any]:
    """The units of results on ``grid``: the unit system, pressure, length, permeability, rate
    and flux units, the Darcy constant that turns the solve's rates into reservoir rates, and
    the viscosity convention (per cP)."""
    return {
        "system": grid.units,
        **UNITS[grid.units],
        "darcy": grid.darcy,
        "viscosity": "rates per unit viscosity (1 cP): divide by the fluid's viscosity in cP",
    }


def _cells_of(solution: Solution, grid: CornerPointGrid) -> NDArray[np.int64]:
    cloud = solution.cloud
    cells = cloud.fields.get("cell")
    if cells is None or cloud.n != grid.n_active:
        raise ValueError(
            "write_cells: the solution must be on the grid's own cloud (grid.cloud(): one "
            f"particle per active cell, {grid.n_active}), got {cloud.n} particles"
        )
    cells = np.asarray(cells, dtype=np.int64)
    if not np.array_equal(np.sort(cells), np.arange(grid.n_active)):
        raise ValueError("write_cells: the cloud's 'cell' field is not one particle per cell")
    return cells


def cell_table(solution: Solution, grid: CornerPointGrid) -> dict[str, NDArray[Any]]:
    """Per active cell (in the grid's order): cell, i, j, k, the centre (x, y, depth), volume,
    pressure, flux density (x, y, z; times the Darcy constant: :data:`UNITS` "flux"), PERMX,
    PERMY, PERMZ, porosity."""
    cells = _cells_of(solution, grid)
    order = np.empty(grid.n_active, dtype=np.int64)
    order[cells] = np.arange(grid.n_active)
    ijk = grid.ijk()
    flux = solution.flux[order] * grid.darcy
    return {
        "cell": np.arange(grid.n_active),
        "i": ijk[:, 0],
        "j": ijk[:, 1],
        "k": ijk[:, 2],
        "x": grid.centres[:, 0],
        "y": grid.centres[:, 1],
        "depth": grid.centres[:, 2],
        "volume": grid.volumes,
        "pressure": solution.pressure[order],
        "flux_x": flux[:, 0],
        "flux_y": flux[:, 1],
        "flux_z": flux[:, 2],
        "permx": grid.permeability[:, 0],
        "permy": grid.permeability[:, 1],
        "permz": grid.permeability[:, 2],
        "porosity": grid.porosity,
    }


def write_cells(solution: Solution, grid: CornerPointGrid, path: str | os.PathLike[str]) -> Path:
    """Write ``solution`` per active cell of ``grid``: ``.vtu`` hexahedra with cell data, or
    ``.csv`` one row per cell (the columns of :func:`cell_table`). Returns the path.

    Raises
    ------
    ValueError
        An unknown suffix, or a solution that is not on the grid's own cloud.
    """
    path = Path(path)
    if path.suffix.lower() not in CELL_FORMATS:
        raise ValueError(
            f"path: {path.name} must end in one of {', '.join(CELL_FORMATS)}, got "
            f"{path.suffix or 'no suffix'!r}"
        )
    table = cell_table(solution, grid)
    if path.suffix.lower() == ".csv":
        names = list(table)
        columns = [table[name] for name in names]
        with open(path, "w", newline="", encoding="utf-8") as f:
            writer = csv.writer(f)
            writer.writerow(names)
            ints = {"cell", "i", "j", "k"}
            for row in zip(*columns, strict=True):
                writer.writerow(
                    [
                        str(int(v)) if name in ints else repr(float(v))
                        for name, v in zip(names, row, strict=True)
                    ]
                )
        return path
    n = grid.n_active
    points = grid.corners[:, _VTK_ORDER].reshape(-1, 3)
    hexahedra = np.arange(8 * n, dtype=np.int64).reshape(n, 8)
    data: dict[str, list[NDArray[Any]]] = {
        "pressure": [table["pressure"]],
        "flux": [np.stack([table["flux_x"], table["flux_y"], table["flux_z"]], axis=1)],
        "permeability": [np.stack([table["permx"], table["permy"], table["permz"]], axis=1)],
        "porosity": [table["porosity"]],
        "ijk": [np.stack([table["i"], table["j"], table["k"]], axis=1).astype(np.int32)],
        "volume": [table["volume"]],
    }
    meshio.Mesh(points, [("hexahedron", hexahedra)], cell_data=data).write(path)
    return path


def write_well_rates(
    rates: Mapping[str, float],
    path: str | os.PathLike[str],
    grid: CornerPointGrid,
    kinds: Mapping[str, str] | None = None,
    pressures: Mapping[str, float] | None = None,
) -> Path:
    """Write the wells' rates (``solution.well_rates``: positive into the reservoir) as a CSV
    table: well, kind, pressure, the rate of the solve and the reservoir rate (times the Darcy
    constant; :data:`UNITS` "rate"). Returns the path."""
    path = Path(path)
    units = UNITS[grid.units]
    with open(path, "w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f)
        writer.writerow(
            [
                "well",
                "kind",
                f"pressure_{units['pressure']}",
                "rate_solve",
                f"rate ({units['rate']})",
            ]
        )
        for name, rate in rates.items():
            writer.writerow(
                [
                    name,
                    (kinds or {}).get(name, ""),
                    repr(float((pressures or {}).get(name, np.nan))),
                    repr(float(rate)),
                    repr(float(rate) * grid.darcy),
                ]
            )
    return path
