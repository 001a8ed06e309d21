"""A TOML case file's problem on ranks that each build only their part of the cloud.

:func:`load_case` reads the same files as :func:`anisph.cases.casefile.loader.load_case` (the
same keys, values and messages: the tables are read by the readers of :mod:`anisph.cases.casefile`)
and builds the [cloud] part by part (:mod:`anisph.parallel.inputs`): generators (lattice, jitter,
smooth_map), point files (CSV and NPZ by row ranges), FVCA5 meshes and VTK files (read whole: they
are small), reservoir grids (every rank reads the grid's cells, 8 to 72 bytes each, and builds the
particles of its block of cells). The data of [mobility], [source], [boundary] and [exact] are
evaluated on each rank's particles and ghosts (:class:`~anisph.parallel.problem.OnCloud`); the
checks that concern the whole cloud (a condition that selects no particle, a side without face
particles) are made over all ranks.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..cases.casefile import load_case as serial_load_case
from ..cases.casefile.boundary import side_values
from ..cases.casefile.clouds import generator_spec, grid_cloud
from ..cases.casefile.exact import exact_solution
from ..cases.casefile.mobility import field_tensor, mobility_from_table
from ..cases.casefile.options import solve_options
from ..cases.casefile.schema import (
    BOUNDARY,
    CLOUD,
    CLOUD_SOURCES,
    MOBILITY,
    SCHEME,
    SOLVER,
    SOURCE,
    TOP,
    Reader,
    read_toml,
)
from ..cases.casefile.values import data_value, expression, top_case
from ..core.cloud import ParticleCloud
from ..io.cornerpoint.grid import CornerPointGrid
from ..io.fvca5 import BOUNDARY_VOLUMES, read_fvca5
from ..io.grids import side_mask
from ..system.options import Discretisation, SolverOptions
from ..system.wells import Wells
from ._mpi import mpi
from .inputs import grid_part, jitter_part, lattice_part, read_part, smooth_map_part
from .problem import DistributedProblem, OnCloud, Part


@dataclass(frozen=True)
class DistributedCase:
    """A case file loaded on the ranks of ``problem.comm``: the fields of
    :class:`anisph.cases.casefile.loader.CaseFile`, the problem a
    :class:`~anisph.parallel.problem.DistributedProblem`."""

    path: Path
    name: str
    description: str
    problem: DistributedProblem
    discretisation: Discretisation
    solver_options: SolverOptions
    cloud_source: str = ""
    dirichlet_sides: tuple[str, ...] = ()
    wells: Wells | None = None
    """The whole problem's wells (a deck case's), for their rates in the summary."""
    grid: CornerPointGrid | None = None
    """A deck case's grid (its units and Darcy constant)."""


def load_case(path: str | os.PathLike[str], comm: Any) -> DistributedCase:
    """Read a case file on every rank of ``comm`` and build its problem in parts (collective)."""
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
    if cloud_table is None and case is not None and case.own_cloud:
        # A case with its own grid (a deck): every rank reads it whole, as the serial loader
        # does, and keeps its block of the problem.
        whole = serial_load_case(path)
        return DistributedCase(
            path=path,
            name=whole.name,
            description=whole.description,
            problem=DistributedProblem.from_problem(whole.problem, comm),
            discretisation=whole.discretisation,
            solver_options=whole.solver_options,
            cloud_source=whole.cloud_source,
            wells=whole.problem.wells,
            grid=whole.grid if isinstance(whole.grid, CornerPointGrid) else None,
        )
    if cloud_table is None:
        raise r.error("", "the [cloud] table is required")
    part, cloud_source, is_grid = _part(r, cloud_table, discretisation, comm)
    sample = part.cloud()
    if case is not None and case.dim != part.dim:
        raise r.error("[case] name", f"case {case.name!r} is {case.dim}D, the cloud is {part.dim}D")

    mobility_table = r.table(doc, "mobility", MOBILITY)
    if mobility_table is not None:
        table = mobility_table
        mobility: Any = OnCloud(lambda cloud: mobility_from_table(r, table, cloud))
    elif is_grid:
        mobility = OnCloud(lambda cloud: field_tensor(r, "permeability", cloud, "[cloud] grid"))
    elif case is not None:
        mobility = case.mobility
    else:
        raise r.error(
            "", "the [mobility] table is required (or a [case] that supplies the mobility)"
        )

    source_table = r.table(doc, "source", SOURCE)
    if source_table is not None:
        source = (
            data_value(r, source_table, "value", "[source]", sample, "source")
            if "value" in source_table
            else 0.0
        )
    else:
        source = case.source if case is not None else 0.0

    boundary_table = r.table(doc, "boundary", BOUNDARY)
    sides: tuple[str, ...] = ()
    if boundary_table is not None:
        if "dirichlet_sides" in boundary_table:
            boundary = _side_boundary(r, boundary_table, part, comm)
            sides = tuple(boundary_table["dirichlet_sides"])
        else:
            boundary = _boundary(r, boundary_table, sample)
    elif case is not None:
        boundary = _case_boundary(r, case, sample, comm)
    else:
        raise r.error(
            "",
            "the [boundary] table is required (dirichlet and/or neumann data, or "
            "dirichlet_sides on a grid), or a [case]",
        )

    exact_pressure, exact_flux = exact_solution(r, doc, case, sample)
    try:
        problem = DistributedProblem(
            part=part,
            comm=comm,
            mobility=mobility,
            source=source,
            exact_pressure=exact_pressure,
            exact_flux=exact_flux,
            name=name,
            **boundary,
        )
    except (ValueError, TypeError) as exc:
        raise type(exc)(f"{path}: {exc}") from None
    return DistributedCase(
        path=path,
        name=name,
        description=description,
        problem=problem,
        discretisation=discretisation,
        solver_options=solver_options,
        cloud_source=cloud_source,
        dirichlet_sides=sides,
    )


def _part(
    r: Reader, table: dict[str, Any], disc: Discretisation, comm: Any
) -> tuple[Part, str, bool]:
    """The rank's part of the [cloud], its one-line description, whether it is a grid's."""
    where = "[cloud]"
    given = [k for k in CLOUD_SOURCES if k in table]
    if len(given) != 1:
        raise r.error(
            where,
            f"needs exactly one of generator, file, fvca5, grid; got {', '.join(given) or 'none'}",
        )
    source = given[0]
    allowed = CLOUD_SOURCES[source]
    for key in table:
        if key not in allowed:
            raise r.error(
                where,
                f"key {key!r} does not apply to a cloud from {source!r}; its keys: "
                f"{', '.join(allowed)}",
            )
    try:
        if source == "generator":
            part, text = _generate(r, table, comm)
        elif source == "grid":
            part, text = _grid(r, table, comm)
        else:
            value = r.string(table, source, where)
            volumes_choice = r.string(table, "boundary_volumes", where, BOUNDARY_VOLUMES)
            target = r.path.parent / value
            if source == "fvca5" and not target.is_file():
                cloud = read_fvca5(value, boundary_volumes=volumes_choice or "shepard")
                part = Part.of_cloud(cloud, comm)
            elif str(target).lower().endswith(".typ1") or source == "fvca5":
                part = Part.of_cloud(
                    read_fvca5(target, boundary_volumes=volumes_choice or "shepard"), comm
                )
            elif volumes_choice is not None:
                raise r.error(f"{where} boundary_volumes", "applies to .typ1 meshes only")
            else:
                part = read_part(target, comm)
            text = f"{source} {value}"
    except (ValueError, TypeError, FileNotFoundError) as exc:
        if str(exc).startswith(str(r.path)):
            raise
        raise type(exc)(f"{r.path}: {where} {source}: {exc}") from None
    if r.string(table, "volumes", where, ("given", "shepard")) == "shepard":
        arrays = {k: v for k, v in part.arrays.items() if k != "volumes"}
        eta = disc.volume_eta
        part = Part(
            arrays=arrays,
            n=part.n,
            dim=part.dim,
            spacing=part.spacing,
            scale=part.scale,
            volume_method=f"shepard(eta={eta}, {disc.kernel_name})",
            shepard=(eta, disc.kernel_name),
        )
        text += f", Shepard volumes (eta={eta}, {disc.kernel_name})"
    return part, text, source == "grid"


def _generate(r: Reader, table: dict[str, Any], comm: Any) -> tuple[Part, str]:
    spec = generator_spec(r, table)
    part = lattice_part(
        comm, spec.shape, lower=spec.lower, upper=spec.upper, ghost_layers=spec.ghost_layers
    )
    if spec.generator == "jitter":
        part = jitter_part(comm, part, spec.amplitude, seed=spec.seed)
    elif spec.generator == "smooth_map":
        part = smooth_map_part(comm, part, spec.amplitude)
    return part, spec.text()


def _grid(r: Reader, table: dict[str, Any], comm: Any) -> tuple[Part, str]:
    """[cloud] grid = "path" as the serial reader takes it, each rank building its block of cells
    (:func:`anisph.parallel.inputs.grid_part`)."""
    part, text, _ = grid_cloud(
        r, table, make=lambda grid, **options: grid_part(comm, grid, **options)
    )
    return part, text


def _boundary(r: Reader, table: dict[str, Any], sample: ParticleCloud) -> dict[str, Any]:
    """[boundary] with dirichlet / neumann data and conditions: the conditions become masks on
    each rank's cloud, checked over all ranks for selecting some boundary particle."""
    out: dict[str, Any] = {}
    for key in ("dirichlet", "neumann"):
        if key in table:
            out[key] = data_value(r, table, key, "[boundary]", sample, key)
    for key in ("dirichlet_on", "neumann_on"):
        text = r.string(table, key, "[boundary]")
        if text is None:
            continue
        expr = expression(r, text, f"[boundary] {key}", sample, condition=True)

        def mask(cloud: ParticleCloud, expr: Any = expr, key: str = key) -> Any:
            try:
                return expr(cloud.points) & cloud.boundary
            except ValueError as exc:
                raise r.error(f"[boundary] {key}", str(exc)) from None

        out[key] = OnCloud(
            mask,
            empty=str(
                r.error(f"[boundary] {key}", f"the condition {text!r} selects no boundary particle")
            ),
        )
    return out


def _side_boundary(r: Reader, table: dict[str, Any], part: Part, comm: Any) -> dict[str, Any]:
    """[boundary] dirichlet_sides on a grid's cloud, as :func:`anisph.io.grids.side_conditions`
    sets them, each side checked over all ranks for face particles."""
    MPI = mpi()
    where = "[boundary] dirichlet_sides"
    sample = part.cloud()
    values = side_values(r, table, sample)
    for side in values:
        if not comm.allreduce(bool(side_mask(sample, side).any()), op=MPI.LOR):
            raise r.error(
                where,
                f"side {side!r} has no face particles (the cloud was built without its faces); "
                "see [cloud] faces",
            )

    def dirichlet_mask(cloud: ParticleCloud) -> Any:
        mask = np.zeros(cloud.n, dtype=bool)
        for side in values:
            mask |= side_mask(cloud, side)
        return mask

    def dirichlet_values(cloud: ParticleCloud) -> Any:
        out = np.zeros(cloud.n)
        for side, value in values.items():
            out[side_mask(cloud, side)] = value
        return out[dirichlet_mask(cloud)]

    result: dict[str, Any] = {
        "dirichlet": OnCloud(dirichlet_values),
        "dirichlet_on": OnCloud(dirichlet_mask),
    }
    rest = bool((sample.boundary & ~dirichlet_mask(sample)).any())
    if comm.allreduce(rest, op=MPI.LOR):
        result["neumann_on"] = OnCloud(lambda cloud: cloud.boundary & ~dirichlet_mask(cloud))
        result["neumann"] = (
            data_value(r, table, "neumann", "[boundary]", sample, "neumann")
            if "neumann" in table
            else 0.0
        )
    elif "neumann" in table:
        raise r.error(
            "[boundary] neumann", "no face particle is left for it (every side is Dirichlet)"
        )
    return result


def _case_boundary(r: Reader, case: Any, sample: ParticleCloud, comm: Any) -> dict[str, Any]:
    """The [case]'s boundary data: numbers and callables as they are, masks and values per
    particle evaluated on each rank's cloud (a case whose data need the whole cloud, such as
    wells that must hold a particle, fails on ranks without one: named in the message)."""
    try:
        given = case.boundary_conditions(sample)
        failure = None
    except ValueError as exc:
        given, failure = {}, str(exc)
    failed = comm.allgather(failure)
    message = next((f for f in failed if f is not None), None)
    if message is not None:
        raise r.error(
            "[case]",
            f"case {case.name!r}: its boundary data need the whole cloud on this rank ({message}); "
            "give them in [boundary] for the petsc backend",
        )
    out: dict[str, Any] = {}
    for key, value in given.items():
        if callable(value) or np.ndim(value) == 0:
            out[key] = value
        else:
            out[key] = OnCloud(lambda cloud, key=key: case.boundary_conditions(cloud)[key])
    return out
