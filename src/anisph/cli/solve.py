"""``anisph solve CASE.toml -o OUT/``: solve a case file; write OUT/solution.vtu,
OUT/solution.png, OUT/summary.json.

``--backend petsc`` solves it with :mod:`anisph.parallel` (under ``mpiexec -n P``, or on one
process): every rank builds its part of the cloud, the system is solved by PETSc, and OUT/ gets
solution.pvtu with one piece per rank (``--gather`` also writes the serial files on rank 0).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis.errors import errors
from ..cases.casefile import load_case
from ..core.exceptions import SolverError
from ..io.cells import deck_units, write_cells, write_well_rates
from ..io.cornerpoint.grid import CornerPointGrid
from ..io.plotting import plot_solution
from ..io.points import WRITE_FORMATS, write
from ..system.solution import Solution
from ._common import UsageError, progress_printer, to_json

BACKENDS = ("serial", "petsc")
"""``--backend``: anisph.solve, or the distributed solve of anisph.parallel."""

EPILOG = """\
The case file (TOML) names the cloud (generator, point file, FVCA5 mesh or reservoir grid), the
mobility, the source, the boundary data (numbers, expressions in x, y, z, anisph.cases cases, or
pressures on a grid's sides) and the scheme and solver options; see the docstring of
anisph.cases.casefile or the files in examples/.

Output: OUT/solution.vtu (open in ParaView: pressure, flux, mobility, volume, boundary flags,
errors when the exact solution is known), OUT/solution.png (pressure colour map with flux arrows;
a mid-plane slice in 3D) and OUT/summary.json (case, scheme, sizes, timings, solver, errors; the
outward flux through each Dirichlet side of a grid, "side_fluxes", negative where flow enters;
"units"; the wells' rates, positive into the reservoir, "well_rates"). A deck case ([case] name =
"deck") also writes OUT/cells.vtu (the active cells as hexahedra, for ParaView or ResInsight),
OUT/cells.csv (a row per cell) and OUT/wells.csv (the rates in the solve's units and in rb/day or
rm3/day per cP).

examples:
  anisph solve examples/seed_jitter.toml -o out/seed
  anisph solve examples/fvca5_mesh.toml -o out/fvca5 --also csv,npz
  anisph solve examples/layered.toml -o out/layered -q --json > summary.json
  anisph solve examples/eclipse_grid.toml -o out/eclipse
  anisph solve examples/spe10_layer.toml -o out/spe10      # needs SPE10's spe_perm.dat.gz
  anisph solve examples/spe9_deck.toml -o out/spe9         # the shipped SPE9 deck, Peaceman wells
  mpiexec -n 4 anisph solve examples/seed_jitter.toml -o out/seed --backend petsc
  anisph solve examples/seed_jitter.toml --backend petsc --petsc-options "-pc_type hypre"

--backend petsc needs mpi4py and petsc4py (pip install ".[mpi]"; PETSc itself from the system,
e.g. apt-get install petsc-dev, and petsc4py built against it). Under mpiexec, give each rank its
share of the cores: NUMBA_NUM_THREADS=1 with one rank per core. PETSc options (-ksp_type,
-pc_type, -ksp_monitor ...) come from --petsc-options or the PETSC_OPTIONS variable.
"""


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``solve`` and its options."""
    p = subparsers.add_parser(
        "solve",
        help="solve a TOML case file; write VTU, PNG and a JSON summary",
        description="Solve the problem of a TOML case file and write solution.vtu, solution.png "
        "and summary.json.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("case", metavar="CASE.toml", help="the case file")
    p.add_argument(
        "-o",
        "--out",
        metavar="OUT",
        default=None,
        help="output directory, created if needed (default: anisph-results/<case file stem>)",
    )
    p.add_argument(
        "--also",
        default="",
        metavar="FORMATS",
        help="extra solution files besides the VTU, comma-separated: csv, npz",
    )
    p.add_argument(
        "--json", action="store_true", help="print the summary as one JSON object on stdout"
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
    p.add_argument(
        "--backend",
        choices=BACKENDS,
        default="serial",
        help="serial (default: anisph.solve) or petsc (anisph.parallel: distributed assembly, "
        "PETSc solve; run it under mpiexec -n P)",
    )
    p.add_argument(
        "--petsc-options",
        default="",
        metavar="OPTIONS",
        help='--backend petsc: PETSc options, e.g. "-ksp_type cg -pc_type hypre"',
    )
    p.add_argument(
        "--gather",
        action="store_true",
        help="--backend petsc: also gather the solution on rank 0 and write the serial files "
        "(solution.vtu, the PNG, --also formats)",
    )
    p.set_defaults(handler=run)
    return p


def _extra_formats(text: str) -> list[str]:
    formats = [f".{part.strip().lstrip('.').lower()}" for part in text.split(",") if part.strip()]
    for fmt in formats:
        if fmt not in WRITE_FORMATS or fmt == ".vtu":
            raise UsageError(
                f"--also {text!r}: {fmt[1:]!r} is not an extra format; choose from csv, npz"
            )
    return formats


def summary(
    solution: Solution, case: Any, timings: dict[str, float], files: list[str]
) -> dict[str, Any]:
    """The JSON summary of a solved case: case, cloud, scheme (what ran and the case file's
    discretisation and solver options), sizes, solver, timings, errors, ranges, and for a case
    with [boundary] dirichlet_sides the outward flux through each of those sides
    (``side_fluxes``; None when the scheme has no rows of its own at the boundary particles)."""
    info = solution.info
    problem = solution.problem
    cloud = solution.cloud
    counts = {
        "n": cloud.n,
        "dim": cloud.dim,
        "boundary": int(cloud.boundary.sum()),
        "dirichlet": int(problem.dirichlet_mask.sum()),
        "neumann": int(problem.neumann_mask.sum()),
        "spacing": cloud.spacing,
        "volumes": cloud.volume_method,
    }
    pressure = {"min": float(solution.pressure.min()), "max": float(solution.pressure.max())}
    out = _record(case, info, counts, ("solver", "iterations", "residual"), {}, pressure)
    out.update(timings={**info.get("timings", {}), **timings}, files=files)
    if problem.exact_pressure is not None or problem.exact_flux is not None:
        out["errors"] = errors(solution)
    if case.dirichlet_sides:
        try:
            out["side_fluxes"] = case.side_fluxes(solution)
        except ValueError:
            out["side_fluxes"] = None
    out.update(_well_summary(solution, case))
    return out


def _well_summary(solution: Solution, case: Any) -> dict[str, Any]:
    """The units of the rates, and the wells' rates where the problem has wells: in the solve's
    units and, on a deck, as reservoir rates (:mod:`anisph.io.cells`)."""
    grid = case.grid
    out: dict[str, Any] = {}
    if isinstance(grid, CornerPointGrid):
        out["units"] = deck_units(grid)
    else:
        rate = {
            1: "mobility x pressure / length (per unit cross-section)",
            2: "mobility x pressure (per unit thickness)",
            3: "mobility x pressure x length",
        }
        out["units"] = {
            "rate": rate[solution.cloud.dim],
            "note": "the case's own units: no unit system is known for it",
        }
    rates = solution.well_rates
    if rates:
        out["well_rates_solve"] = rates
        if isinstance(grid, CornerPointGrid):
            out["well_rates"] = {name: rate * grid.darcy for name, rate in rates.items()}
    return out


def _cell_files(solution: Solution, case: Any, out_dir: Path) -> list[str]:
    """A deck's results per cell (VTU hexahedra, CSV) and its wells' rates (CSV)."""
    grid = case.grid
    if not isinstance(grid, CornerPointGrid):
        return []
    files = [
        str(write_cells(solution, grid, out_dir / "cells.vtu")),
        str(write_cells(solution, grid, out_dir / "cells.csv")),
    ]
    rates = solution.well_rates
    if rates:
        problem = solution.problem
        pressures = dict(zip(problem.wells.names, problem.wells.pressure, strict=True))
        kinds = {name: w.kind for name, w in grid.wells.items()}
        files.append(str(write_well_rates(rates, out_dir / "wells.csv", grid, kinds, pressures)))
    return files


def run(args: argparse.Namespace) -> int:
    """Load, solve, write; returns the exit code."""
    if args.backend == "petsc":
        return _run_petsc(args)
    if args.petsc_options or args.gather:
        option = "--petsc-options" if args.petsc_options else "--gather"
        raise UsageError(f"{option} applies to --backend petsc")
    say = progress_printer(args.quiet)
    extra = _extra_formats(args.also)
    case_path = Path(args.case)
    if not case_path.is_file():
        raise UsageError(f"{case_path}: no such case file")
    out_dir = Path(args.out) if args.out else Path("anisph-results") / case_path.stem
    if out_dir.exists() and not out_dir.is_dir():
        raise UsageError(f"-o {str(out_dir)!r} exists and is not a directory")
    timings: dict[str, float] = {}

    t0 = time.perf_counter()
    case = load_case(case_path)
    timings["load"] = time.perf_counter() - t0
    cloud = case.problem.cloud
    say(
        f"case {case.name!r}: {cloud.n} particles in {cloud.dim}D ({case.cloud_source}), loaded in "
        f"{timings['load']:.2f} s"
    )

    solution = case.solve(progress=say)

    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    files = [str(write(solution, out_dir / "solution.vtu"))]
    files += [str(write(solution, out_dir / f"solution{fmt}")) for fmt in extra]
    files += _cell_files(solution, case, out_dir)
    timings["write"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    png = out_dir / "solution.png"
    plot_solution(solution, png, title=case.name)
    files.append(str(png))
    timings["plot"] = time.perf_counter() - t0
    files.append(str(out_dir / "summary.json"))
    _report(summary(solution, case, timings, files), out_dir, args.json, say)
    return 0


def _report(report: dict[str, Any], out_dir: Path, as_json: bool, say: Any) -> None:
    """Write ``report`` to OUT/summary.json, say what was written, the side fluxes and the
    errors, and with ``--json`` print it on stdout."""
    text = to_json(report)
    (out_dir / "summary.json").write_text(text + "\n", encoding="utf-8")
    say(f"wrote {', '.join(report['files'])}")
    if report.get("side_fluxes"):
        say(
            "outward flux: "
            + ", ".join(f"{side} {value:.6g}" for side, value in report["side_fluxes"].items())
        )
    if "errors" in report:
        say("errors: " + ", ".join(f"{key} {value:.3e}" for key, value in report["errors"].items()))
    if as_json:
        sys.stdout.write(text + "\n")


def _run_petsc(args: argparse.Namespace) -> int:
    """``--backend petsc``: load the case in parts, solve on the ranks, write the parallel VTU and
    the summary (rank 0), and with ``--gather`` the serial files."""
    from ..parallel import MissingBindings
    from ..parallel._mpi import mpi, petsc

    try:
        MPI = mpi()
        PETSc = petsc()
    except MissingBindings as exc:
        raise UsageError(f"--backend petsc: {exc}") from None
    comm = MPI.COMM_WORLD
    if comm.Get_size() == 1:
        return _solve_petsc(args, comm, PETSc)
    try:
        return _solve_petsc(args, comm, PETSc)
    except (UsageError, ValueError, TypeError, FileNotFoundError, SolverError) as exc:
        # Another rank may wait in a collective call: report and stop them all.
        kind = "solver error" if isinstance(exc, SolverError) else "error"
        print(f"anisph solve: {kind} (rank {comm.Get_rank()}): {exc}", file=sys.stderr, flush=True)
        comm.Abort(2 if isinstance(exc, UsageError) else 1)
    return 1


def _solve_petsc(args: argparse.Namespace, comm: Any, PETSc: Any) -> int:
    from ..parallel import casefile as distributed_cases
    from ..parallel import solve as solve_parallel

    rank = comm.Get_rank()
    say = progress_printer(args.quiet or rank != 0)
    extra = _extra_formats(args.also)
    if extra and not args.gather:
        raise UsageError("--also with --backend petsc writes the gathered solution: add --gather")
    case_path = Path(args.case)
    if not case_path.is_file():
        raise UsageError(f"{case_path}: no such case file")
    out_dir = Path(args.out) if args.out else Path("anisph-results") / case_path.stem
    if out_dir.exists() and not out_dir.is_dir():
        raise UsageError(f"-o {str(out_dir)!r} exists and is not a directory")
    if args.petsc_options:
        PETSc.Options().insertString(args.petsc_options)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    case = distributed_cases.load_case(case_path, comm)
    timings["load"] = time.perf_counter() - t0
    part = case.problem.part
    say(
        f"case {case.name!r}: {part.n} particles in {part.dim}D ({case.cloud_source}) on "
        f"{comm.Get_size()} ranks, loaded in {timings['load']:.2f} s"
    )
    solution = solve_parallel(
        case.problem,
        comm=comm,
        progress=say,
        discretisation=case.discretisation,
        solver_options=case.solver_options,
    )
    if rank == 0:
        out_dir.mkdir(parents=True, exist_ok=True)
    comm.Barrier()
    t0 = time.perf_counter()
    files = [str(solution.write(out_dir / "solution.pvtu"))]
    gathered = solution.gather_solution() if args.gather else None
    if gathered is not None:
        files.append(str(write(gathered, out_dir / "solution.vtu")))
        files += [str(write(gathered, out_dir / f"solution{fmt}")) for fmt in extra]
        png = out_dir / "solution.png"
        plot_solution(gathered, png, title=case.name)
        files.append(str(png))
    timings["write"] = time.perf_counter() - t0
    report = _parallel_summary(solution, case, timings, files + [str(out_dir / "summary.json")])
    if rank == 0:
        _report(report, out_dir, args.json, say)
    return 0


def _parallel_summary(
    solution: Any, case: Any, timings: dict[str, float], files: list[str]
) -> dict[str, Any]:
    """:func:`summary` of a distributed solve (collective; the same on every rank), with the
    ranks, each rank's particles and ghosts and peak memory."""
    from ..io.grids import side_mask

    info = solution.info
    problem = solution.problem
    comm = solution.comm
    part = case.problem.part
    counts = [
        int(problem.dirichlet_mask.sum()),
        int(problem.neumann_mask.sum()),
        int(problem.cloud.boundary.sum()),
    ]
    dirichlet, neumann, boundary = (comm.allreduce(c) for c in counts)
    cloud = {
        "n": part.n,
        "dim": part.dim,
        "boundary": boundary,
        "dirichlet": dirichlet,
        "neumann": neumann,
        "spacing": part.spacing,
        "volumes": part.volume_method,
    }
    parallel = {
        key: info[key]
        for key in ("ranks", "owned", "ghosts", "halo_width", "peak_memory_mb")
        if key in info
    }
    pressure = {
        "min": comm.allreduce(float(solution.pressure.min(initial=np.inf)), op=_op("MIN")),
        "max": comm.allreduce(float(solution.pressure.max(initial=-np.inf)), op=_op("MAX")),
    }
    solver = ("solver", "iterations", "residual", "converged_reason")
    out = _record(case, info, cloud, solver, {"parallel": parallel}, pressure)
    out.update(timings={**info.get("timings", {}), **timings}, files=files)
    if problem.exact_pressure is not None or problem.exact_flux is not None:
        out["errors"] = solution.errors()
    if case.dirichlet_sides:
        try:
            out["side_fluxes"] = {
                side: solution.boundary_flux(
                    side_mask(problem.cloud, side) & problem.dirichlet_mask
                )
                for side in case.dirichlet_sides
            }
        except ValueError:
            out["side_fluxes"] = None
    out.update(_parallel_well_summary(solution, case))
    return out


def _parallel_well_summary(solution: Any, case: Any) -> dict[str, Any]:
    """The units and the wells' rates of a distributed solve of a deck case (collective): from
    the gathered pressure and outflow, as :attr:`anisph.Solution.well_rates` computes them."""
    grid, wells = case.grid, case.wells
    out: dict[str, Any] = {}
    if grid is not None:
        out["units"] = deck_units(grid)
    if wells is None or not wells.names:
        return out
    gathered = solution.gather()
    rates = None
    if gathered is not None:
        rates = {}
        for name, particles, p_bh, wi in zip(
            wells.names, wells.particles, wells.pressure, wells.index, strict=True
        ):
            if wi is None:
                rates[name] = -float(gathered["outflow"][particles].sum())
            else:
                rates[name] = float(np.sum(wi * (p_bh - gathered["pressure"][particles])))
    rates = solution.comm.bcast(rates, root=0)
    out["well_rates_solve"] = rates
    if grid is not None:
        out["well_rates"] = {name: rate * grid.darcy for name, rate in rates.items()}
    return out


def _record(
    case: Any,
    info: dict[str, Any],
    cloud: dict[str, Any],
    solver: tuple[str, ...],
    extra: dict[str, Any],
    pressure: dict[str, float],
) -> dict[str, Any]:
    """The summary's fields that both backends write the same way: case, cloud, scheme, the
    case file's options, sizes, the ``solver`` keys of info, ``extra``, the pressure range."""
    return {
        "case": case.name,
        "case_file": str(case.path),
        "description": case.description,
        "cloud": {"source": case.cloud_source, **cloud},
        "scheme": {
            key: info[key]
            for key in ("scheme", "auto", "eta", "kernel", "h", "gradient", "flux_method")
            if key in info
        },
        "discretisation": case.discretisation.summary(),
        "solver_options": case.solver_options.summary(),
        "sizes": {"n": info.get("n"), "pairs": info.get("pairs"), "nnz": info.get("nnz")},
        "solver": {key: info[key] for key in solver if key in info},
        **extra,
        "pressure": pressure,
    }


def _op(name: str) -> Any:
    from ..parallel._mpi import mpi

    return getattr(mpi(), name)
