"""TOML case files: a cloud, a mobility, source and boundary data, scheme and solver options.

A case file (read with :mod:`tomllib`; every key is checked, unknown keys are errors)::

    name = "seed problem, tensor N, jittered lattice"      # optional; also: description

    [case]                     # optional: a manufactured case of anisph.cases and its options
    name = "seed"              # (or case = "seed" at the top); it supplies the defaults of
    tensor = "N"               # [mobility], [source], [boundary] (its boundary data) and [exact]

    [cloud]                    # exactly one of generator / file / fvca5 / grid
    generator = "jitter"       # "lattice" | "jitter" | "smooth_map"
    shape = [41, 41]           # particles per axis, faces included; lower, upper: the box
    amplitude = 0.1            # jitter / smooth_map; seed (jitter, default 0); ghost_layers
    # file = "points.csv"      # .csv .npz .vtu .vtp .vtk .typ1, relative to the case file
    # fvca5 = "mesh1_2"        # a shipped FVCA5 mesh; boundary_volumes = "split" | "shepard"
    # volumes = "shepard"      # recompute Shepard volumes with the [scheme]'s eta and kernel
    # grid = "perm.grdecl"     # a reservoir grid (anisph.read_grid: SPE10 spe_perm.dat[.gz] or
                               # an Eclipse deck), relative to the case file; its cloud has cell
                               # and face particles (CartesianGrid.cloud), the mobility defaults
                               # to its per-cell permeability (field "permeability"). Options:
    # shape = [60, 220, 85]; cell_size = [20.0, 10.0, 2.0]   (SPE layout files of other shapes)
    # select = { k = 50 }      # i / j / k: a cell number (axis dropped) or [first, last], 1-based
    # jitter = 0.2; seed = 0   # cell particles moved by U(-a, a) h inside their cells
    # faces = "all"            # "all" | "none" | ["x-", "x+", ...]: the sides with face particles

    [mobility]                 # one of: value | tensor | angle + eigenvalues
                               #   | rotation + eigenvalues | field
                               # (optional with a [cloud] grid: its permeability by default)
    tensor = [[1.5, 0.5], [0.5, 1.5]]          # entries: numbers or expressions
    # value = 1.0 | "1 + x" | { case = "seed", tensor = "N" }
    # field = "perm"           # a per-particle field of the cloud file: (N,), (N, d, d) or (N, d*d)
    # [[mobility.layers]]      # boxes lower <= r <= upper (closed, +-1e-9 dx), own mobility
    # lower = [0.0, 0.4]       # (value / tensor / angle + eigenvalues / rotation + eigenvalues);
    # upper = [1.0, 0.6]       # later boxes override earlier ones
    # value = 1e-3

    [source]
    value = "3*pi**2*sin(pi*x)*sin(pi*y) - pi**2*cos(pi*x)*cos(pi*y)"

    [boundary]                 # on the cloud's boundary particles
    dirichlet = "sin(pi*x)*sin(pi*y)"
    # neumann = 0.0            # outward flux -(M grad p).n; expressions may use nx, ny, nz
    # dirichlet_on = "x < 1e-9"; neumann_on = "x > 1 - 1e-9"   (conditions, among the
    #                                                           boundary particles)
    # dirichlet_sides = { "x-" = 1.0, "x+" = 0.0 }   # a grid's cloud: p on the face particles of
    #                          # those sides (x-, x+, y-, y+, z-, z+), every other face particle
    #                          # Neumann (neumann = ..., default 0: no flow); not combined with
    #                          # dirichlet, dirichlet_on, neumann_on

    [exact]                    # optional: errors in the summary and error fields in the output
    pressure = "sin(pi*x)*sin(pi*y)"
    flux = ["...", "..."]      # one expression per axis (u = -M grad p)

    [scheme]                   # name, eta, kernel, gradient ("quadratic" | "sph"),
                               # flux ("quadratic" | "sph" | "pairs"), neumann_rows ("quadratic"
                               # | "sph" | "positive" | "conservative"), options = { ... }
    name = "lukyanov-vuik"

    [solver]                   # name ("auto" | "direct" | "amg"), tol, maxiter, krylov, neumann_tol
    tol = 1e-10

A data value is a number, an expression string (:mod:`anisph.io.expressions`: x, y, z, pi, e,
``+ - * / **``, sin cos tan exp log sqrt abs minimum maximum where) or a case reference
``{ case = "name", <options> }`` (source: its g; dirichlet and exact pressure: its p, or the
case's boundary data; neumann: its u.n; exact flux: its u; mobility value: its M). A table given
in the file replaces the [case]'s default for that table.
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..core.cloud import ParticleCloud, jitter, lattice, smooth_map
from ..core.kernels import KERNELS
from ..core.progress import Reporter
from ..core.sph import GRADIENTS
from ..core.tensors import TensorField
from ..io.expressions import Expression, parse, parse_condition
from ..io.fvca5 import BOUNDARY_VOLUMES, read_fvca5
from ..io.grids import SIDES, CartesianGrid, side_conditions, side_mask
from ..io.points import read_cloud
from ..io.reservoir import read_grid
from ..operators import SCHEMES
from ..system.driver import solve
from ..system.flux import FLUXES
from ..system.neumann import NEUMANN_ROWS
from ..system.options import Discretisation, SolverOptions
from ..system.problem import Problem
from ..system.solution import Solution
from ..system.solvers import KRYLOV, SOLVERS
from .base import Case
from .registry import get_case

GENERATORS = ("lattice", "jitter", "smooth_map")

BOX_TOLERANCE = 1e-9
"""Mobility boxes are closed and grown by this fraction of dx, so that a lattice particle computed
as lower + k dx lands inside a box face it should lie on despite rounding (0.6000000000000001)."""

_TOP = (
    "name",
    "description",
    "case",
    "cloud",
    "mobility",
    "source",
    "boundary",
    "exact",
    "scheme",
    "solver",
)
_CLOUD_SOURCES: dict[str, tuple[str, ...]] = {
    "generator": (
        "generator",
        "shape",
        "lower",
        "upper",
        "ghost_layers",
        "amplitude",
        "seed",
        "volumes",
    ),
    "file": ("file", "boundary_volumes", "volumes"),
    "fvca5": ("fvca5", "boundary_volumes", "volumes"),
    "grid": ("grid", "shape", "cell_size", "select", "jitter", "seed", "faces", "volumes"),
}
"""The keys of [cloud] for each source (the first key names the source)."""
_CLOUD = tuple(dict.fromkeys(key for keys in _CLOUD_SOURCES.values() for key in keys))
_TENSOR_KEYS = ("value", "tensor", "angle", "eigenvalues", "rotation")
_MOBILITY = _TENSOR_KEYS + ("field", "layers")
_LAYER = _TENSOR_KEYS + ("lower", "upper")
_SOURCE = ("value",)
_BOUNDARY = ("dirichlet", "neumann", "dirichlet_on", "neumann_on", "dirichlet_sides")
_EXACT = ("pressure", "flux")
_SCHEME = ("name", "eta", "kernel", "flux", "gradient", "neumann_rows", "options")
_SOLVER = ("name", "tol", "maxiter", "krylov", "neumann_tol")
_SOLVE_KEYWORDS = (
    "scheme",
    "eta",
    "kernel",
    "solver",
    "tol",
    "maxiter",
    "flux",
    "gradient",
    "neumann_rows",
    "krylov",
    "geometry",
    "neumann_tol",
    "progress",
)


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
        else None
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
    grid: CartesianGrid | None = None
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


class _Reader:
    """Typed access to the tables of one case file; every message starts with the file name."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def error(self, where: str, message: str, kind: type[Exception] = ValueError) -> Exception:
        return kind(f"{self.path}: {where}: {message}" if where else f"{self.path}: {message}")

    def table(
        self, doc: Mapping[str, Any], key: str, allowed: tuple[str, ...]
    ) -> dict[str, Any] | None:
        if key not in doc:
            return None
        value = doc[key]
        if not isinstance(value, dict):
            raise self.error(f"[{key}]", f"must be a table, got {_kind(value)}", TypeError)
        self.keys(value, allowed, f"[{key}]")
        return value

    def keys(self, table: Mapping[str, Any], allowed: tuple[str, ...], where: str) -> None:
        for key in table:
            if key not in allowed:
                raise self.error(
                    "", f"unknown key {key!r} in {where}; allowed keys: {', '.join(allowed)}"
                )

    def string(
        self, table: Mapping[str, Any], key: str, where: str, choices: tuple[str, ...] | None = None
    ) -> str | None:
        if key not in table:
            return None
        value = table[key]
        if not isinstance(value, str):
            raise self.error(_at(where, key), f"must be a string, got {_kind(value)}", TypeError)
        if choices is not None and value not in choices:
            raise self.error(_at(where, key), f"must be one of {', '.join(choices)}, got {value!r}")
        return value

    def number(self, table: Mapping[str, Any], key: str, where: str) -> float | None:
        if key not in table:
            return None
        value = table[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(_at(where, key), f"must be a number, got {_kind(value)}", TypeError)
        if not np.isfinite(value):
            raise self.error(_at(where, key), f"must be finite, got {value}")
        return float(value)

    def integer(
        self, table: Mapping[str, Any], key: str, where: str, minimum: int | None = None
    ) -> int | None:
        if key not in table:
            return None
        value = table[key]
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(_at(where, key), f"must be an integer, got {_kind(value)}", TypeError)
        if minimum is not None and value < minimum:
            raise self.error(_at(where, key), f"must be >= {minimum}, got {value}")
        return value

    def numbers(
        self,
        table: Mapping[str, Any],
        key: str,
        where: str,
        length: int | None = None,
        integer: bool = False,
    ) -> list[Any] | None:
        if key not in table:
            return None
        value = table[key]
        what = "integers" if integer else "numbers"
        ok = (int,) if integer else (int, float)
        if not isinstance(value, list) or any(
            isinstance(v, bool) or not isinstance(v, ok) for v in value
        ):
            raise self.error(
                _at(where, key), f"must be a list of {what}, got {_kind(value)}", TypeError
            )
        if length is not None and len(value) != length:
            raise self.error(_at(where, key), f"must have {length} entries, got {len(value)}")
        return list(value)


def _at(where: str, key: str) -> str:
    return f"{where} {key}" if where else key


def _kind(value: Any) -> str:
    names = {
        bool: "a boolean",
        int: "an integer",
        float: "a number",
        str: "a string",
        list: "a list",
        dict: "a table",
    }
    return names.get(type(value), type(value).__name__) + (
        f" ({value!r})" if not isinstance(value, (dict, list)) else ""
    )


def load_case(path: str | os.PathLike[str]) -> CaseFile:
    """Read and validate a TOML case file (format in the module docstring); build its problem."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such case file")
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: invalid TOML: {exc}") from None
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a UTF-8 text file") from None
    r = _Reader(path)
    r.keys(doc, _TOP, "the top level")
    name = r.string(doc, "name", "") or path.stem
    description = r.string(doc, "description", "") or ""

    case = _top_case(r, doc)
    scheme = r.table(doc, "scheme", _SCHEME) or {}
    solver = r.table(doc, "solver", _SOLVER) or {}
    discretisation, solver_options = _solve_options(r, scheme, solver)
    cloud_table = r.table(doc, "cloud", _CLOUD)
    if cloud_table is None:
        raise r.error("", "the [cloud] table is required")
    cloud, cloud_source, grid = _cloud(r, cloud_table, discretisation)
    if case is not None and case.dim != cloud.dim:
        raise r.error(
            "[case] name", f"case {case.name!r} is {case.dim}D, the cloud is {cloud.dim}D"
        )

    mobility_table = r.table(doc, "mobility", _MOBILITY)
    if mobility_table is not None:
        mobility = _mobility(r, mobility_table, cloud)
    elif grid is not None:
        mobility = _field_tensor(r, "permeability", cloud, "[cloud] grid")
    elif case is not None:
        mobility = case.mobility
    else:
        raise r.error(
            "", "the [mobility] table is required (or a [case] that supplies the mobility)"
        )

    source_table = r.table(doc, "source", _SOURCE)
    if source_table is not None:
        source = (
            _field(r, source_table, "value", "[source]", cloud, "source")
            if "value" in source_table
            else 0.0
        )
    else:
        source = case.source if case is not None else 0.0

    boundary_table = r.table(doc, "boundary", _BOUNDARY)
    sides: tuple[str, ...] = ()
    if boundary_table is not None:
        boundary = _boundary(r, boundary_table, cloud)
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

    exact_pressure, exact_flux = _exact(r, doc, case, cloud)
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


# ---- tables --------------------------------------------------------------------------------------


def _exact(r: Any, doc: dict[str, Any], case: Case | None, cloud: ParticleCloud) -> tuple[Any, Any]:
    """(exact pressure, exact flux) from the [exact] table (checked on ``cloud``), else the
    [case]'s when it has an exact solution, else (None, None)."""
    table = r.table(doc, "exact", _EXACT)
    if table is not None:
        pressure = (
            _field(r, table, "pressure", "[exact]", cloud, "pressure")
            if "pressure" in table
            else None
        )
        return pressure, (_exact_flux(r, table, cloud) if "flux" in table else None)
    if case is not None and case.exact:
        return case.pressure, case.flux
    return None, None


def _case_reference(r: _Reader, spec: Mapping[str, Any], where: str) -> Any:
    options = {k: (tuple(v) if isinstance(v, list) else v) for k, v in spec.items() if k != "case"}
    name = spec["case"]
    if not isinstance(name, str):
        raise r.error(
            f"{where} case", f"must be a case name (a string), got {_kind(name)}", TypeError
        )
    try:
        return get_case(name, **options)
    except (ValueError, TypeError) as exc:
        raise r.error(where, str(exc), type(exc)) from None


def _table_case(r: _Reader, value: Mapping[str, Any], where: str, cloud: ParticleCloud) -> Any:
    """The case of a table value { case = "name", <options> }, checked against the cloud's
    dimension."""
    if "case" not in value:
        raise r.error(where, 'a table value must be a case reference { case = "name", <options> }')
    case = _case_reference(r, value, where)
    if case.dim != cloud.dim:
        raise r.error(where, f"case {case.name!r} is {case.dim}D, the cloud is {cloud.dim}D")
    return case


def _top_case(r: _Reader, doc: Mapping[str, Any]) -> Any:
    if "case" not in doc:
        return None
    table = doc["case"]
    if isinstance(table, str):
        table = {"name": table}
    if not isinstance(table, dict):
        raise r.error(
            "[case]",
            f"must be a case name or a table with the case's name and options, got {_kind(table)}",
            TypeError,
        )
    if "name" not in table:
        raise r.error("[case]", "needs a name (one of the cases of anisph.cases)")
    spec = {("case" if k == "name" else k): v for k, v in table.items()}
    return _case_reference(r, spec, "[case]")


def _solve_options(
    r: _Reader, scheme: Mapping[str, Any], solver: Mapping[str, Any]
) -> tuple[Discretisation, SolverOptions]:
    name = r.string(scheme, "name", "[scheme]")
    if name is not None and name not in SCHEMES:
        raise r.error(
            "[scheme] name", f"scheme {name!r} is unknown; known schemes: {', '.join(SCHEMES)}"
        )
    eta = r.number(scheme, "eta", "[scheme]")
    if eta is not None and eta <= 0:
        raise r.error("[scheme] eta", f"must be positive, got {eta}")
    extra = scheme.get("options", {})
    if not isinstance(extra, dict):
        raise r.error(
            "[scheme] options", f"must be a table of scheme options, got {_kind(extra)}", TypeError
        )
    for key, value in extra.items():
        if key in _SOLVE_KEYWORDS:
            raise r.error(
                "[scheme.options]",
                f"{key!r} is not a scheme option; set it in [scheme] or [solver]",
            )
        if isinstance(value, (dict, list)):
            raise r.error(
                f"[scheme.options] {key}",
                f"must be a number, string or boolean, got {_kind(value)}",
                TypeError,
            )
    keywords = {
        "scheme": name,
        "eta": eta,
        "kernel": r.string(scheme, "kernel", "[scheme]", tuple(KERNELS)),
        "flux": r.string(scheme, "flux", "[scheme]", FLUXES),
        "gradient": r.string(scheme, "gradient", "[scheme]", GRADIENTS),
        "neumann_rows": r.string(scheme, "neumann_rows", "[scheme]", NEUMANN_ROWS),
    }
    try:
        disc = Discretisation(**{k: v for k, v in keywords.items() if v is not None}, options=extra)
    except ValueError as exc:
        raise r.error("[scheme.options]", str(exc)) from None
    tol = r.number(solver, "tol", "[solver]")
    if tol is not None and not (0 < tol < 1):
        raise r.error("[solver] tol", f"must lie in (0, 1), got {tol}")
    neumann_tol = r.number(solver, "neumann_tol", "[solver]")
    if neumann_tol is not None and neumann_tol <= 0:
        raise r.error("[solver] neumann_tol", f"must be positive, got {neumann_tol}")
    given = {
        "solver": r.string(solver, "name", "[solver]", SOLVERS),
        "tol": tol,
        "maxiter": r.integer(solver, "maxiter", "[solver]", minimum=1),
        "krylov": r.string(solver, "krylov", "[solver]", KRYLOV),
        "neumann_tol": neumann_tol,
    }
    return disc, SolverOptions(**{k: v for k, v in given.items() if v is not None})


def _cloud(
    r: _Reader, table: Mapping[str, Any], disc: Discretisation
) -> tuple[ParticleCloud, str, CartesianGrid | None]:
    where = "[cloud]"
    given = [k for k in _CLOUD_SOURCES if k in table]
    if len(given) != 1:
        raise r.error(
            where,
            f"needs exactly one of generator, file, fvca5, grid; got {', '.join(given) or 'none'}",
        )
    source = given[0]
    allowed = _CLOUD_SOURCES[source]
    for key in table:
        if key not in allowed:
            raise r.error(
                where,
                f"key {key!r} does not apply to a cloud from {source!r}; its keys: "
                f"{', '.join(allowed)}",
            )
    grid = None
    if source == "generator":
        cloud, text = _generate(r, table)
    elif source == "grid":
        cloud, text, grid = _grid_cloud(r, table)
    else:
        value = r.string(table, source, where)
        assert value is not None
        volumes_choice = r.string(table, "boundary_volumes", where, BOUNDARY_VOLUMES)
        try:
            if source == "fvca5":
                target = (
                    value if not (r.path.parent / value).is_file() else str(r.path.parent / value)
                )
                cloud = read_fvca5(target, boundary_volumes=volumes_choice or "shepard")
            else:
                target = str(r.path.parent / value)
                if target.lower().endswith(".typ1"):
                    cloud = read_fvca5(target, boundary_volumes=volumes_choice or "shepard")
                elif volumes_choice is not None:
                    raise r.error(f"{where} boundary_volumes", "applies to .typ1 meshes only")
                else:
                    cloud = read_cloud(target)
        except (ValueError, TypeError, FileNotFoundError) as exc:
            raise type(exc)(f"{r.path}: {where} {source}: {exc}") from None
        text = f"{source} {value}"
    volumes = r.string(table, "volumes", where, ("given", "shepard"))
    if volumes == "shepard":
        cloud = cloud.with_shepard_volumes(disc.eta, disc.kernel)
        text += f", Shepard volumes (eta={disc.eta}, {disc.kernel_name})"
    return cloud, text, grid


def _grid_cloud(
    r: _Reader,
    table: Mapping[str, Any],
    make: Callable[..., Any] = CartesianGrid.cloud,
) -> tuple[Any, str, CartesianGrid]:
    """[cloud] grid = "path": read_grid (shape, cell_size), select, then the grid's cloud (jitter,
    seed, faces) from ``make(grid, jitter=, seed=, faces=)``: :meth:`CartesianGrid.cloud`, or a
    rank's part of it (:mod:`anisph.parallel`)."""
    where = "[cloud]"
    value = r.string(table, "grid", where)
    assert value is not None
    shape = r.numbers(table, "shape", where, length=3, integer=True)
    cell_size = r.numbers(table, "cell_size", where, length=3)
    try:
        grid = read_grid(r.path.parent / value, shape=shape, cell_size=cell_size)
    except (ValueError, TypeError) as exc:
        raise type(exc)(f"{r.path}: {where} grid: {exc}") from None
    text = f"grid {value}"
    if "select" in table:
        picks = _select(r, table["select"])
        try:
            grid = grid.select(**picks)
        except (ValueError, TypeError) as exc:
            raise r.error(f"{where} select", str(exc).removeprefix("select: "), type(exc)) from None
        text += " select " + ", ".join(
            f"{key}={v if isinstance(v, int) else f'{v[0]}..{v[1]}'}" for key, v in picks.items()
        )
    jitter_amplitude = r.number(table, "jitter", where)
    seed = r.integer(table, "seed", where)
    faces = table.get("faces", "all")
    if not (
        isinstance(faces, str)
        or (isinstance(faces, list) and all(isinstance(f, str) for f in faces))
    ):
        raise r.error(
            f"{where} faces",
            f'must be "all", "none" or a list of side names ({", ".join(SIDES)}), got '
            f"{_kind(faces)}",
            TypeError,
        )
    try:
        cloud = make(
            grid,
            jitter=0.0 if jitter_amplitude is None else jitter_amplitude,
            seed=0 if seed is None else seed,
            faces=faces,
        )
    except ValueError as exc:
        message = str(exc)
        key = next((k for k in ("jitter", "faces") if message.startswith(k)), "grid")
        raise r.error(f"{where} {key}", message.removeprefix("faces: ")) from None
    text += f": {' x '.join(map(str, grid.shape))} cells"
    if jitter_amplitude:
        text += f", jitter {jitter_amplitude} (seed {0 if seed is None else seed})"
    if faces != "all":
        text += f", faces {faces if isinstance(faces, str) else ' '.join(faces)}"
    return cloud, text, grid


def _select(r: _Reader, spec: Any) -> dict[str, int | tuple[int, int]]:
    where = "[cloud] select"
    if not isinstance(spec, dict):
        raise r.error(
            where,
            f"must be a table {{ i = ..., j = ..., k = ... }} (1-based cell numbers), got "
            f"{_kind(spec)}",
            TypeError,
        )
    r.keys(spec, ("i", "j", "k"), where)
    picks: dict[str, int | tuple[int, int]] = {}
    for key, pick in spec.items():
        if isinstance(pick, int) and not isinstance(pick, bool):
            picks[key] = pick
            continue
        pair = (
            r.numbers(spec, key, where, length=2, integer=True) if isinstance(pick, list) else None
        )
        if pair is None:
            raise r.error(
                f"{where} {key}",
                f"must be a cell number or a [first, last] pair (1-based, inclusive), got "
                f"{_kind(pick)}",
                TypeError,
            )
        picks[key] = (pair[0], pair[1])
    return picks


def _generate(r: _Reader, table: Mapping[str, Any]) -> tuple[ParticleCloud, str]:
    where = "[cloud]"
    generator = r.string(table, "generator", where, GENERATORS)
    shape = r.numbers(table, "shape", where, integer=True)
    if shape is None:
        raise r.error(
            where, f"generator {generator!r} needs shape = [n_x, ...] (particles per axis)"
        )
    d = len(shape)
    lower = r.numbers(table, "lower", where, length=d)
    upper = r.numbers(table, "upper", where, length=d)
    ghost = r.integer(table, "ghost_layers", where, minimum=0) or 0
    amplitude = r.number(table, "amplitude", where)
    seed = r.integer(table, "seed", where)
    if generator == "lattice" and amplitude is not None:
        raise r.error(f"{where} amplitude", "applies to the jitter and smooth_map generators only")
    if generator != "jitter" and seed is not None:
        raise r.error(f"{where} seed", "applies to the jitter generator only")
    if generator != "lattice" and amplitude is None:
        raise r.error(where, f"generator {generator!r} needs amplitude")
    try:
        cloud = lattice(tuple(shape), lower=lower, upper=upper, ghost_layers=ghost)
        text = f"lattice({tuple(shape)}" + (f", ghost_layers={ghost}" if ghost else "") + ")"
        if generator == "jitter":
            cloud = jitter(cloud, amplitude, seed=0 if seed is None else seed)
            text = f"jitter({text}, amplitude={amplitude}, seed={0 if seed is None else seed})"
        elif generator == "smooth_map":
            cloud = smooth_map(cloud, amplitude)
            text = f"smooth_map({text}, amplitude={amplitude})"
    except (ValueError, TypeError) as exc:
        raise type(exc)(f"{r.path}: {where}: {exc}") from None
    return cloud, text


def _expression(
    r: _Reader,
    text: str,
    where: str,
    cloud: ParticleCloud,
    names: tuple[str, ...] = (),
    condition: bool = False,
) -> Expression:
    try:
        expr = (parse_condition if condition else parse)(text, names)
    except ValueError as exc:
        raise r.error(where, str(exc)) from None
    used = sorted(expr.coordinates - set("xyz"[: cloud.dim]))
    if used:
        raise r.error(
            where,
            f"expression {text!r} uses {', '.join(used)}, but the cloud is {cloud.dim}-dimensional",
        )
    return expr


def _keyed(r: _Reader, where: str, func: Callable[..., Any]) -> Callable[..., Any]:
    """``func`` with its ValueErrors prefixed by the file and key (it runs later, inside
    Problem)."""

    def call(*args: Any) -> Any:
        try:
            return func(*args)
        except ValueError as exc:
            raise r.error(where, str(exc)) from None

    return call


def _field(
    r: _Reader, table: Mapping[str, Any], key: str, table_name: str, cloud: ParticleCloud, role: str
) -> Any:
    """A scalar data value: a number, an expression callable, or the ``role`` of a referenced
    case."""
    value = table[key]
    where = f"{table_name} {key}"
    if isinstance(value, bool):
        raise r.error(
            where,
            f"must be a number, an expression or {{ case = ... }}, got {_kind(value)}",
            TypeError,
        )
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, str):
        expr = _expression(
            r, value, where, cloud, ("nx", "ny", "nz")[: cloud.dim] if role == "neumann" else ()
        )
        if role == "neumann":
            return _keyed(
                r,
                where,
                lambda pts, nrm: expr(
                    pts, **{f"n{a}": nrm[:, k] for k, a in enumerate("xyz"[: cloud.dim])}
                ),
            )
        return _keyed(r, where, expr)
    if isinstance(value, dict):
        case = _table_case(r, value, where, cloud)
        if role == "neumann":
            return lambda pts, nrm: np.einsum("nd,nd->n", case.flux(pts), nrm)
        if role == "mobility":
            return case.mobility
        return {"source": case.source, "pressure": case.pressure, "dirichlet": case.dirichlet}[role]
    raise r.error(
        where, f"must be a number, an expression or {{ case = ... }}, got {_kind(value)}", TypeError
    )


def _boundary(r: _Reader, table: Mapping[str, Any], cloud: ParticleCloud) -> dict[str, Any]:
    if "dirichlet_sides" in table:
        return _side_boundary(r, table, cloud)
    out: dict[str, Any] = {}
    for key in ("dirichlet", "neumann"):
        if key in table:
            out[key] = _field(r, table, key, "[boundary]", cloud, key)
    for key in ("dirichlet_on", "neumann_on"):
        text = r.string(table, key, "[boundary]")
        if text is not None:
            expr = _expression(r, text, f"[boundary] {key}", cloud, condition=True)
            try:
                mask = expr(cloud.points) & cloud.boundary
            except ValueError as exc:
                raise r.error(f"[boundary] {key}", str(exc)) from None
            if not mask.any():
                raise r.error(
                    f"[boundary] {key}", f"the condition {text!r} selects no boundary particle"
                )
            out[key] = mask
    return out


def _side_boundary(r: _Reader, table: Mapping[str, Any], cloud: ParticleCloud) -> dict[str, Any]:
    """[boundary] dirichlet_sides = { "x-" = 1.0, ... } on a grid's cloud: those sides' face
    particles Dirichlet, every other face particle Neumann (``neumann``, default q_N = 0)."""
    where = "[boundary] dirichlet_sides"
    clash = [k for k in ("dirichlet", "dirichlet_on", "neumann_on") if k in table]
    if clash:
        raise r.error(
            "[boundary]",
            f"dirichlet_sides cannot be combined with {', '.join(clash)} (it sets the Dirichlet "
            "particles and their values; every other face particle is Neumann, with neumann = "
            "... or q = 0)",
        )
    spec = table["dirichlet_sides"]
    if not isinstance(spec, dict) or not spec:
        raise r.error(
            where,
            f'must be a table of sides and pressures, e.g. {{ "x-" = 1.0, "x+" = 0.0 }}, got '
            f"{_kind(spec)}",
            TypeError if not isinstance(spec, dict) else ValueError,
        )
    if "face" not in cloud.fields:
        raise r.error(
            where,
            "needs a cloud from a grid ([cloud] grid = ...): its particles carry the field 'face'",
        )
    known = SIDES[: 2 * cloud.dim]
    values: dict[str, float] = {}
    for side in spec:
        if side not in known:
            raise r.error(
                where,
                f"{side!r} is not a side of the {cloud.dim}D grid; its sides: {', '.join(known)}",
            )
        value = r.number(spec, side, where)
        assert value is not None
        values[side] = value
    try:
        out = side_conditions(cloud, values)
    except ValueError as exc:
        raise r.error(where, f"{exc}; see [cloud] faces") from None
    if "neumann" in table:
        if "neumann_on" not in out:
            raise r.error(
                "[boundary] neumann", "no face particle is left for it (every side is Dirichlet)"
            )
        out["neumann"] = _field(r, table, "neumann", "[boundary]", cloud, "neumann")
    return out


def _exact_flux(r: _Reader, table: Mapping[str, Any], cloud: ParticleCloud) -> Callable[..., Any]:
    value = table["flux"]
    where = "[exact] flux"
    if isinstance(value, dict):
        return _table_case(r, value, where, cloud).flux
    if not isinstance(value, list) or len(value) != cloud.dim:
        raise r.error(
            where,
            f"must be a list of {cloud.dim} numbers or expressions (one per axis), got "
            f"{_kind(value)}",
            TypeError,
        )
    parts = [_component(r, v, f"{where}[{k}]", cloud) for k, v in enumerate(value)]
    return _keyed(r, where, lambda pts: np.stack([p(pts) for p in parts], axis=1))


def _component(
    r: _Reader, value: Any, where: str, cloud: ParticleCloud
) -> Callable[[NDArray[np.float64]], NDArray[np.float64]]:
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise r.error(where, f"must be a number or an expression, got {_kind(value)}", TypeError)
    if isinstance(value, str):
        return _expression(r, value, where, cloud)
    number = float(value)
    return lambda pts: np.full(pts.shape[0], number)


def _mobility(r: _Reader, table: Mapping[str, Any], cloud: ParticleCloud) -> TensorField:
    layers = table.get("layers")
    base = {k: v for k, v in table.items() if k != "layers"}
    field_name = r.string(table, "field", "[mobility]")
    if field_name is not None:
        if len(base) > 1:
            raise r.error(
                "[mobility]",
                f"field cannot be combined with {', '.join(k for k in base if k != 'field')}",
            )
        background = _field_tensor(r, field_name, cloud)
    else:
        background = _tensor(r, base, "[mobility]", cloud)
    if layers is None:
        return background
    if not isinstance(layers, list) or not all(isinstance(t, dict) for t in layers):
        raise r.error(
            "[mobility] layers", "must be an array of tables ([[mobility.layers]])", TypeError
        )
    values = np.array(_evaluate(r, background, cloud, "[mobility]"))
    d = cloud.dim
    for k, layer in enumerate(layers):
        where = f"[[mobility.layers]] {k + 1}"
        r.keys(layer, _LAYER, where)
        lower = r.numbers(layer, "lower", where, length=d)
        upper = r.numbers(layer, "upper", where, length=d)
        if lower is None or upper is None:
            raise r.error(where, "needs lower and upper (the box's corners)")
        if not all(lo <= hi for lo, hi in zip(lower, upper)):
            raise r.error(where, f"lower must not exceed upper, got {lower} and {upper}")
        spec = {key: v for key, v in layer.items() if key not in ("lower", "upper")}
        slack = BOX_TOLERANCE * cloud.spacing
        inside = (
            (cloud.points >= np.array(lower) - slack) & (cloud.points <= np.array(upper) + slack)
        ).all(axis=1)
        tensor = _evaluate(r, _tensor(r, spec, where, cloud), cloud, where)
        values[inside] = tensor[inside]
    return TensorField.per_particle(values)


def _evaluate(
    r: _Reader, field: TensorField, cloud: ParticleCloud, where: str
) -> NDArray[np.float64]:
    try:
        return field.evaluate(cloud.points)
    except ValueError as exc:
        raise r.error(where, str(exc)) from None


def _field_tensor(
    r: _Reader, name: str, cloud: ParticleCloud, where: str = "[mobility] field"
) -> TensorField:
    fields = cloud.fields
    if name not in fields:
        raise r.error(
            where, f"the cloud has no field {name!r}; its fields: {', '.join(fields) or 'none'}"
        )
    values = np.asarray(fields[name], dtype=np.float64)
    n, d = cloud.n, cloud.dim
    if values.shape == (n, d * d) and d > 1:
        values = values.reshape(n, d, d)
    if values.shape not in ((n,), (n, d, d)):
        raise r.error(
            where,
            f"field {name!r} must have shape ({n},), ({n}, {d}, {d}) or ({n}, {d * d}), got "
            f"{values.shape}",
        )
    try:
        return TensorField.per_particle(values)
    except ValueError as exc:
        raise r.error(where, str(exc)) from None


def _tensor(r: _Reader, spec: Mapping[str, Any], where: str, cloud: ParticleCloud) -> TensorField:
    """One of value | tensor | angle + eigenvalues | rotation + eigenvalues."""
    d = cloud.dim
    kinds = [k for k in ("value", "tensor") if k in spec]
    rotated = [k for k in ("angle", "eigenvalues", "rotation") if k in spec]
    if len(kinds) + (1 if rotated else 0) != 1:
        given = ", ".join(kinds + rotated) or "none"
        raise r.error(
            where,
            "needs exactly one of value, tensor, or eigenvalues (with angle in 2D, rotation in "
            f"3D); got {given}",
        )
    try:
        if "value" in spec:
            value = _field(r, spec, "value", where, cloud, "mobility")
            if isinstance(value, TensorField):
                return value
            if callable(value):
                return TensorField.per_particle(value(cloud.points))
            if value <= 0:
                raise r.error(f"{where} value", f"must be positive, got {value}")
            return TensorField.constant(value)
        if "tensor" in spec:
            rows = spec["tensor"]
            if (
                not isinstance(rows, list)
                or len(rows) != d
                or any(not isinstance(row, list) or len(row) != d for row in rows)
            ):
                raise r.error(
                    f"{where} tensor",
                    f"must be a {d} x {d} list of lists (numbers or expressions), got "
                    f"{_kind(rows)}",
                    TypeError,
                )
            if all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for row in rows for v in row
            ):
                return TensorField.constant(np.array(rows, dtype=np.float64))
            parts = [
                [
                    _component(r, v, f"{where} tensor[{a}][{b}]", cloud)(cloud.points)
                    for b, v in enumerate(row)
                ]
                for a, row in enumerate(rows)
            ]
            return TensorField.per_particle(np.array(parts).transpose(2, 0, 1))
        eigenvalues = r.numbers(spec, "eigenvalues", where, length=d)
        if eigenvalues is None:
            raise r.error(where, "angle / rotation needs eigenvalues")
        if "rotation" in spec:
            if "angle" in spec:
                raise r.error(where, "give angle (2D) or rotation (a d x d matrix), not both")
            rotation = spec["rotation"]
            if (
                not isinstance(rotation, list)
                or len(rotation) != d
                or any(not isinstance(row, list) or len(row) != d for row in rotation)
            ):
                raise r.error(
                    f"{where} rotation", f"must be a {d} x {d} list of lists of numbers", TypeError
                )
            return TensorField.rotated(
                eigenvalues=eigenvalues, rotation=np.array(rotation, dtype=np.float64)
            )
        angle = r.number(spec, "angle", where)
        if angle is not None and d != 2:
            raise r.error(
                f"{where} angle",
                f"describes a 2D rotation; the cloud is {d}D (use rotation = [[...]])",
            )
        return TensorField.rotated(angle=angle, eigenvalues=eigenvalues)
    except (ValueError, TypeError) as exc:
        if str(exc).startswith(str(r.path)):
            raise
        raise type(exc)(f"{r.path}: {where}: {exc}") from None
