"""The loader: a case file's tables read in turn and the problem built from them."""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ...core.progress import Reporter
from ...io.cornerpoint.grid import CornerPointGrid
from ...io.grids import CartesianGrid, side_mask
from ...system.driver import solve
from ...system.options import Discretisation, SolverOptions
from ...system.problem import Problem
from ...system.solution import Solution
from ..deck import DeckCase
from .boundary import boundary_from_table
from .clouds import cloud_from_table
from .exact import exact_solution
from .mobility import field_tensor, mobility_from_table
from .options import solve_options
from .schema import BOUNDARY, CLOUD, MOBILITY, SCHEME, SOLVER, SOURCE, TOP, Reader, read_toml
from .values import data_value, own_files, own_wells, top_case


@dataclass(frozen=True)
class CaseFile:
    """A loaded case file: the problem and the keyword arguments of :func:`anisph.solve`.

    Attributes
    ----------
    path : the case file
    name : its ``name`` (default: the file's stem)
    description : its ``description`` ("" if none)
    problem : the :class:`~anisph.system.problem.Problem`
    discretisation : the [scheme] table as a :class:`~anisph.system.options.Discretisation`
    solver_options : the [solver] table as :class:`~anisph.system.options.SolverOptions`
    cloud_source : a one-line description of where the cloud came from
    grid : the :class:`~anisph.io.grids.CartesianGrid` of a ``[cloud] grid`` (after ``select``),
        the :class:`~anisph.io.cornerpoint.CornerPointGrid` of a deck case, else None
    dirichlet_sides : the sides of [boundary] ``dirichlet_sides`` (names of
        :data:`~anisph.io.grids.SIDES`), in the file's order
    """

    path: Path
    name: str
    description: str
    problem: Problem
    discretisation: Discretisation = field(default_factory=Discretisation)
    solver_options: SolverOptions = field(default_factory=SolverOptions)
    cloud_source: str = ""
    grid: CartesianGrid | CornerPointGrid | None = None
    dirichlet_sides: tuple[str, ...] = ()

    def side_fluxes(self, solution: Solution) -> dict[str, float]:
        """The outward flux through each Dirichlet side, ``solution.boundary_flux`` of its face
        particles (negative: inflow); {} without [boundary] dirichlet_sides."""
        cloud = self.problem.cloud
        return {
            side: solution.boundary_flux(side_mask(cloud, side) & self.problem.dirichlet_mask)
            for side in self.dirichlet_sides
        }

    def solve(self, progress: Callable[[str], Any] | Reporter | None = None) -> Solution:
        """``anisph.solve(self.problem, discretisation=..., solver_options=...,
        progress=progress)``."""
        return solve(
            self.problem,
            progress=progress,
            discretisation=self.discretisation,
            solver_options=self.solver_options,
        )


def load_case(path: str | os.PathLike[str]) -> CaseFile:
    """Read and validate a TOML case file (the format: :mod:`anisph.cases.casefile`); build its
    problem.

    Parameters
    ----------
    path : the case file; the files it names are taken relative to its folder

    Returns
    -------
    CaseFile
        The problem and the discretisation and solver options of :func:`anisph.solve`.

    Raises
    ------
    FileNotFoundError
        No such case file, or a file it names is missing.
    ValueError, TypeError
        A table, key or value is wrong: the message names the file, the table and the key.
    """
    path = Path(path)
    doc = read_toml(path)
    r = Reader(path)
    r.keys(doc, TOP, "the top level")
    name = r.string(doc, "name", "") or path.stem
    description = r.string(doc, "description", "") or ""

    case = top_case(r, doc)
    scheme = r.table(doc, "scheme", SCHEME) or {}
    solver = r.table(doc, "solver", SOLVER) or {}
    discretisation, solver_options = solve_options(r, scheme, solver)
    cloud_table = r.table(doc, "cloud", CLOUD)
    if cloud_table is not None:
        cloud, cloud_source, grid = cloud_from_table(r, cloud_table, discretisation)
    elif case is not None and case.own_cloud:
        # A case with its own grid (a deck, spe10): its cloud, the grid's cells.
        case = own_wells(r, doc, own_files(r, case))
        try:
            cloud, grid = case.cloud(), case.grid()  # type: ignore[attr-defined]
        except (ValueError, TypeError) as exc:
            raise type(exc)(f"{path}: [case]: {exc}") from None
        cloud_source = case.label
    else:
        raise r.error(
            "", "the [cloud] table is required (or a [case] with its own grid: deck, spe10)"
        )
    if "wells" in doc and not isinstance(case, DeckCase):
        raise r.error("[[wells]]", 'wells of one\'s own need a deck: [case] name = "deck"')
    if "wells" in doc and (cloud_table is not None or "boundary" in doc):
        raise r.error(
            "[[wells]]",
            "the wells act through the deck case's own cloud and conditions: drop [cloud] and "
            "[boundary]",
        )
    if case is not None and case.dim != cloud.dim:
        raise r.error(
            "[case] name", f"case {case.name!r} is {case.dim}D, the cloud is {cloud.dim}D"
        )

    mobility_table = r.table(doc, "mobility", MOBILITY)
    if mobility_table is not None:
        mobility = mobility_from_table(r, mobility_table, cloud)
    elif grid is not None:
        mobility = field_tensor(r, "permeability", cloud, "[cloud] grid")
    elif case is not None:
        mobility = case.mobility
    else:
        raise r.error(
            "", "the [mobility] table is required (or a [case] that supplies the mobility)"
        )

    source_table = r.table(doc, "source", SOURCE)
    if source_table is not None:
        source = (
            data_value(r, source_table, "value", "[source]", cloud, "source")
            if "value" in source_table
            else 0.0
        )
    else:
        source = case.source if case is not None else 0.0

    boundary_table = r.table(doc, "boundary", BOUNDARY)
    sides: tuple[str, ...] = ()
    if boundary_table is not None:
        boundary = boundary_from_table(r, boundary_table, cloud)
        if "dirichlet_sides" in boundary_table:
            sides = tuple(boundary_table["dirichlet_sides"])
    elif case is not None:
        boundary = case.boundary_conditions(cloud)
    else:
        raise r.error(
            "",
            "the [boundary] table is required (dirichlet and/or neumann data, or "
            "dirichlet_sides on a grid), or a [case]",
        )

    exact_pressure, exact_flux = exact_solution(r, doc, case, cloud)
    try:
        problem = Problem(
            cloud,
            mobility=mobility,
            source=source,
            exact_pressure=exact_pressure,
            exact_flux=exact_flux,
            name=name,
            **boundary,
        )
    except (ValueError, TypeError) as exc:
        raise type(exc)(f"{path}: {exc}") from None
    return CaseFile(
        path=path,
        name=name,
        description=description,
        problem=problem,
        discretisation=discretisation,
        solver_options=solver_options,
        cloud_source=cloud_source,
        grid=grid,
        dirichlet_sides=sides,
    )
