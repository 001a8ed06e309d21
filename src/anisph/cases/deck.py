"""A reservoir deck as a case: the grid's cells, its wells at fixed pressures or as Peaceman wells.

``get_case("deck", path="SPE9_CP.DATA", wells="fixed")`` reads an Eclipse deck
(:func:`anisph.read_grid`: a corner-point or Cartesian deck) and solves single-phase
incompressible flow per unit viscosity on the grid's own cells (:meth:`CornerPointGrid.cloud`):
-div(K grad p) = 0, no flow through the grid's outer faces, and the deck's wells driving it

- ``wells="fixed"``: each well's completed cells held at its pressure (interior Dirichlet
  particles);
- ``wells="peaceman"``: each open connection c of a well adds WI_c (p_bh - p_c) to its cell's
  balance, WI Peaceman's well index (:func:`anisph.io.cornerpoint.wells.peaceman_index`; the
  deck's CF where it gives one), p_bh the well's bottom-hole pressure.

Injectors are at ``injector`` (default 1) and producers at ``producer`` (default 0), unless
``pressures`` names a well's own. Pressures are in the deck's units (psi in FIELD, bar in
METRIC), positions in ft or m, permeability in mD; the solve's rates are mD ft psi (mD m bar):
times the grid's Darcy constant they are rb/day (rm3/day) per cP of viscosity
(:attr:`DeckCase.darcy`). :meth:`DeckCase.reference` solves the same problem with Eclipse's
two-point transmissibilities (:func:`anisph.reference.tpfa`).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from ..core.cloud import ParticleCloud
from ..core.tensors import TensorField
from ..io.cornerpoint.grid import CornerPointGrid
from ..io.reservoir import read_grid
from ..system.problem import Problem
from ..system.wells import WellCondition
from .base import Array, Case, check_choice

WELL_MODELS = ("fixed", "peaceman")

_OWN_WELL_KEYS = ("cells", "kind", "pressure", "diameter", "skin", "direction")

DATA = Path(__file__).resolve().parents[1] / "data" / "spe9"
"""The shipped SPE9 decks (the OPM project's, ODbL: ``anisph/data/spe9/README.md``)."""

DECKS: dict[str, Path] = {"spe9": DATA / "SPE9_CP.DATA", "spe9-cartesian": DATA / "SPE9.DATA"}
"""Shipped decks by name: SPE9 on its corner-point grid and on DX/DY/DZ/TOPS."""


@functools.lru_cache(maxsize=4)
def _read(path: str, mtime: float) -> CornerPointGrid:
    grid = read_grid(path)
    if not isinstance(grid, CornerPointGrid):
        raise ValueError(
            f"deck: {path} is a Cartesian grid without wells; the deck case needs a corner-point "
            "or block-centred deck with WELSPECS/COMPDAT (use the spe10 case or "
            "anisph.reference.tpfa for Cartesian grids)"
        )
    return grid


@dataclass(frozen=True)
class DeckCase(Case):
    """An Eclipse deck's grid and wells (module docstring).

    Parameters
    ----------
    path : the deck (``.DATA``, ``.GRDECL``; INCLUDEs relative to it), or the name of a shipped
        one (:data:`DECKS`); default the shipped SPE9 corner-point deck
    wells : "fixed" or "peaceman"
    injector, producer : the default pressures of injectors and producers
    pressures : {well name: pressure}, the pressures of named wells (others take the defaults)
    own_wells : {name: {"cells": [[i, j, k], ...], "kind": "injector" | "producer", "pressure":
        p, "diameter": d, "skin": s, "direction": "X" | "Y" | "Z"}}: wells of one's own
        (:meth:`CornerPointGrid.well`; "cells" required, "kind" default producer, "diameter"
        needed by Peaceman wells), added to the deck's (a deck's well of the same name is
        replaced)
    only_own_wells : drop the deck's wells, keep ``own_wells`` only
    rates : {well name: rate}, Peaceman wells under rate control (``wells="peaceman"``): the
        rate into the reservoir in rb/day (rm3/day) per cP, positive for injection; the
        bottom-hole pressure is solved for (``solution.well_pressures``)
    faces : the cloud's closed sides carry particles with no-flow Neumann rows, for the kernel
        schemes (:meth:`CornerPointGrid.cloud` ``faces=True``; no cells: voronoi then
        tessellates the particles instead of taking the grid's faces); default False, the
        grid's cells
    """

    path: str | None = None
    wells: str = "fixed"
    injector: float = 1.0
    producer: float = 0.0
    pressures: Mapping[str, float] = field(default_factory=dict)
    own_wells: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    only_own_wells: bool = False
    rates: Mapping[str, float] = field(default_factory=dict)
    faces: bool = False

    name: ClassVar[str] = "deck"
    shipped: ClassVar[tuple[str, ...]] = tuple(DECKS)
    """Names ``path`` may give instead of a file (:data:`DECKS`)."""
    dim: ClassVar[int] = 3
    exact: ClassVar[bool] = False
    own_cloud: ClassVar[bool] = True

    def __post_init__(self) -> None:
        check_choice(self.wells, WELL_MODELS, "wells", self.name)
        if self.rates and self.wells != "peaceman":
            raise ValueError("deck: rates need wells='peaceman' (rate control needs well indices)")
        for key in ("injector", "producer"):
            if not np.isfinite(float(getattr(self, key))):
                raise ValueError(f"deck: {key} must be a finite pressure")

    @property
    def tensor_label(self) -> str:
        return "deck K"

    @property
    def label(self) -> str:
        return f"deck {Path(self._path()).name}, {self.wells} wells"

    @property
    def bounds(self) -> tuple[float, float]:
        values = list(self.well_pressures().values())
        return (min(values), max(values))

    def _path(self) -> str:
        if self.path is None or (self.path in DECKS and not Path(self.path).is_file()):
            return str(DECKS["spe9" if self.path is None else self.path])
        p = Path(self.path)
        if not p.is_file():
            raise ValueError(f"deck: {p} is not a file (nor a shipped deck: {', '.join(DECKS)})")
        return str(p.resolve())

    def grid(self) -> CornerPointGrid:
        """The deck's grid (read once per file and kept), with ``own_wells``."""
        path = self._path()
        grid = _read(path, Path(path).stat().st_mtime)
        if not self.own_wells and not self.only_own_wells:
            return grid
        own = {}
        for name, spec in self.own_wells.items():
            if not isinstance(spec, Mapping):
                raise TypeError(f"deck: own_wells[{name!r}] must be a mapping, got {spec!r}")
            unknown = sorted(set(spec) - set(_OWN_WELL_KEYS))
            if unknown or "cells" not in spec:
                raise ValueError(
                    f"deck: own_wells[{name!r}] needs 'cells' and takes "
                    f"{', '.join(_OWN_WELL_KEYS)}; got {', '.join(map(str, spec))}"
                )
            try:
                own[name] = grid.well(
                    name,
                    spec["cells"],
                    kind=spec.get("kind", "producer"),
                    diameter=float(spec.get("diameter", float("nan"))),
                    skin=float(spec.get("skin", 0.0)),
                    direction=spec.get("direction", "Z"),
                )
            except (ValueError, TypeError) as exc:
                raise type(exc)(f"deck: own_wells[{name!r}]: {exc}") from None
        grid = grid.with_wells(own, replace_all=self.only_own_wells)
        if not grid.wells:
            raise ValueError("deck: no wells (only_own_wells without own_wells)")
        return grid

    @property
    def darcy(self) -> float:
        """The deck's Darcy constant: rates of the solve times this are rb/day (FIELD) or rm3/day
        (METRIC) per cP."""
        return self.grid().darcy

    def well_pressures(self) -> dict[str, float]:
        """{well name: pressure}: injectors at ``injector``, producers at ``producer``, unless
        ``pressures`` names them."""
        wells = self.grid().wells
        unknown = sorted(set(self.rates) - set(wells))
        if unknown:
            raise ValueError(
                f"deck: rates names unknown wells {', '.join(unknown)}; the deck's wells: "
                f"{', '.join(wells)}"
            )
        given = {
            name: float(spec["pressure"])
            for name, spec in self.own_wells.items()
            if isinstance(spec, Mapping) and "pressure" in spec
        }
        unknown = sorted(set(self.pressures) - set(wells))
        if unknown:
            raise ValueError(
                f"deck: pressures names unknown wells {', '.join(unknown)}; the deck's wells: "
                f"{', '.join(wells)}"
            )
        return {
            name: float(
                self.pressures.get(
                    name,
                    given.get(name, self.injector if w.kind == "injector" else self.producer),
                )
            )
            for name, w in wells.items()
        }

    def cloud(self) -> ParticleCloud:
        """The grid's cloud: a particle per active cell, carrying the grid's cells (with
        ``faces``: and one per closed side, without the cells)."""
        return self.grid().cloud(faces=self.faces)

    def well_masks(self, cloud: ParticleCloud) -> dict[str, NDArray[np.bool_]]:
        """{well name: mask of the particles of the well's open connections' cells}."""
        cells = _cells_of(cloud, self.grid())
        return {name: np.isin(cells, w.cells) for name, w in self.grid().wells.items()}

    def well_conditions(self, cloud: ParticleCloud) -> list[WellCondition]:
        """The wells of the problem on ``cloud`` (:class:`~anisph.system.wells.WellCondition`)."""
        grid = self.grid()
        cells = _cells_of(cloud, grid)
        particle = np.full(grid.n_active, -1, dtype=np.int64)
        on_cell = cells >= 0
        particle[cells[on_cell]] = np.flatnonzero(on_cell)
        out = []
        for name, pressure in self.well_pressures().items():
            well = grid.wells[name]
            where = particle[well.cells]
            if (where < 0).any():
                raise ValueError(f"deck: the cloud has no particle in a cell of well {name!r}")
            index = None
            if self.wells == "peaceman":
                from ..io.cornerpoint.wells import peaceman_index

                index = peaceman_index(grid, well, darcy=False)
            if name in self.rates:
                # The solve's rates are the reservoir's divided by the Darcy constant.
                rate = float(self.rates[name]) / grid.darcy
                out.append(WellCondition(name, where, None, index, rate=rate))
            else:
                out.append(WellCondition(name, where, pressure, index))
        return out

    def mobility_values(self, points: Array) -> Array:
        raise ValueError("deck: the permeability lives on the grid's cloud (case.cloud())")

    def source(self, points: Array) -> Array:
        return np.zeros(np.asarray(points).shape[0])

    def boundary_conditions(self, cloud: ParticleCloud) -> dict[str, Any]:
        """The wells; no flow elsewhere (through the closed sides' particles where the cloud
        has them)."""
        conditions: dict[str, Any] = {"wells": self.well_conditions(cloud)}
        if cloud.boundary.any():
            conditions["neumann"] = 0.0
        return conditions

    def problem(self, cloud: ParticleCloud | None = None) -> Problem:
        """The problem on the grid's ``cloud`` (default :meth:`cloud`)."""
        cloud = self.cloud() if cloud is None else cloud
        if not isinstance(cloud, ParticleCloud):
            raise TypeError(f"cloud must be a ParticleCloud, got {type(cloud).__name__}")
        if "permeability" not in cloud.fields:
            raise ValueError("deck: the cloud must come from the case's grid (case.cloud())")
        return Problem(
            cloud,
            mobility=TensorField.per_particle(cloud.fields["permeability"]),
            source=0.0,
            name=self.label,
            **self.boundary_conditions(cloud),
        )

    def reference(self, solver: str = "auto", tol: float = 1e-10) -> Any:
        """Two-point fluxes with Eclipse's transmissibilities on the deck's cells, the same wells
        (:func:`anisph.reference.tpfa`): ``.pressure`` per active cell, ``.well_rates``."""
        from ..reference import tpfa

        return tpfa(
            self.grid(),
            wells=self.wells,
            pressures=self.well_pressures(),
            solver=solver,
            tol=tol,
            rates=dict(self.rates) or None,
        )


def _cells_of(cloud: ParticleCloud, grid: CornerPointGrid) -> NDArray[np.int64]:
    if not isinstance(cloud, ParticleCloud):
        raise TypeError(f"cloud must be a ParticleCloud, got {type(cloud).__name__}")
    cells = cloud.fields.get("cell")
    if cells is None:
        raise ValueError("deck: the cloud has no 'cell' field (use case.cloud())")
    cells = np.asarray(cells, dtype=np.int64)
    if cells.max(initial=-1) >= grid.n_active:
        raise ValueError("deck: the cloud's 'cell' field does not fit the deck's grid")
    return cells
