"""What a distributed solution offers: the gathered solution and its errors and fluxes as in
serial, the parallel VTU, the solver's checks and options, grids and case files read in parts,
and the command line."""

from __future__ import annotations

import json
import re
import warnings
from pathlib import Path

import meshio
import numpy as np
import pytest

import anisph
from anisph.cli import main
from anisph.core.exceptions import AnisphWarning
from anisph.parallel import casefile as distributed_cases
from anisph.parallel._mpi import petsc

from .conftest import SIZES, WORLD, needs_mpi, split

pytestmark = needs_mpi

ROOT = Path(__file__).resolve().parents[2]


def shared_folder(comm, tmp_path: Path) -> Path:
    """Rank 0's temporary folder, the same on every rank of ``comm``."""
    return Path(comm.bcast(str(tmp_path) if comm.Get_rank() == 0 else None, root=0))


def seed_problem(n: int = 15) -> anisph.Problem:
    return anisph.cases.get_case("seed").problem(anisph.jitter(anisph.lattice((n, n)), 0.2))


@pytest.mark.parametrize("size", SIZES)
def test_gathered_solution_errors_and_fluxes_are_the_serial_ones(size):
    comm = split(size)
    if comm is None:
        return
    problem = seed_problem()
    serial = anisph.solve(problem, scheme="brookshaw", tol=1e-12)
    solution = anisph.parallel.solve(problem, scheme="brookshaw", tol=1e-12, comm=comm)
    gathered = solution.gather_solution()
    errors = solution.errors()
    inflow = solution.boundary_flux("dirichlet")
    reference = anisph.errors(serial)
    for key, value in reference.items():
        assert errors[key] == pytest.approx(value, rel=1e-8)
    assert inflow == pytest.approx(serial.boundary_flux("dirichlet"), rel=1e-8, abs=1e-12)
    # Indices are rows of the input (the same selection on every rank), as in serial.
    left = np.flatnonzero(problem.cloud.boundary & (problem.cloud.points[:, 0] < 1e-9))
    assert solution.boundary_flux(left) == pytest.approx(
        serial.boundary_flux(left), rel=1e-8, abs=1e-12
    )
    assert abs(serial.boundary_flux(left)) > 1e-3 * abs(inflow)
    if comm.Get_rank() == 0:
        assert np.allclose(gathered.pressure, serial.pressure, rtol=0, atol=1e-10)
        assert np.allclose(gathered.flux, serial.flux, rtol=0, atol=1e-9)
        assert np.array_equal(gathered.cloud.points, problem.cloud.points)
        assert np.array_equal(gathered.problem.dirichlet_mask, problem.dirichlet_mask)
    else:
        assert gathered is None
    comm.Free()


@pytest.mark.parametrize("size", SIZES)
def test_parallel_vtu_lists_every_piece_with_the_serial_arrays(size, tmp_path):
    comm = split(size)
    if comm is None:
        return
    problem = seed_problem()
    solution = anisph.parallel.solve(problem, scheme="full-moment", comm=comm)
    folder = shared_folder(comm, tmp_path)
    path = solution.write(folder / "out.pvtu")
    if comm.Get_rank() == 0:
        text = path.read_text()
        pieces = re.findall(r'<Piece Source="([^"]+)"', text)
        assert len(pieces) == size
        declared = re.findall(r'<PDataArray type="(\w+)" Name="(\w+)"', text)
        serial_file = folder / "serial.vtu"
        anisph.write(anisph.solve(problem, scheme="full-moment"), serial_file)
        expected = meshio.read(serial_file).point_data
        assert {name for _, name in declared} == set(expected)
        meshes = [meshio.read(folder / piece) for piece in pieces]
        assert sum(len(m.points) for m in meshes) == problem.cloud.n
        points = np.concatenate([m.points[:, :2] for m in meshes])
        order = np.lexsort(points.T)
        assert np.array_equal(
            points[order], problem.cloud.points[np.lexsort(problem.cloud.points.T)]
        )
        for kind, name in declared:
            assert meshes[0].point_data[name].dtype == np.dtype(
                kind.replace("UInt8", "uint8").lower()
            )
    comm.Free()


def test_a_solve_that_misses_tol_raises_solver_error_with_the_reason():
    comm = split(WORLD)
    with pytest.raises(anisph.SolverError, match=r"KSP DIVERGED_MAX_IT.*-ksp_max_it"):
        anisph.parallel.solve(
            seed_problem(), scheme="full-moment", solver="amg", maxiter=1, tol=1e-12, comm=comm
        )
    comm.Free()


def test_the_options_database_overrides_the_solver():
    comm = split(WORLD)
    options = petsc().Options()
    options["ksp_type"] = "bcgs"
    options["pc_type"] = "jacobi"
    try:
        solution = anisph.parallel.solve(
            seed_problem(), scheme="full-moment", solver="amg", tol=1e-10, comm=comm
        )
    finally:
        options.delValue("ksp_type")
        options.delValue("pc_type")
    assert solution.info["ksp_type"] == "bcgs" and solution.info["pc_type"] == "jacobi"
    assert solution.info["residual"] <= 1e-10
    comm.Free()


@pytest.mark.parametrize("size", SIZES)
def test_pure_neumann_problems_get_the_serial_zero_mean_solution(size):
    comm = split(size)
    if comm is None:
        return
    case = anisph.cases.get_case("seed")
    problem = anisph.Problem(
        anisph.jitter(anisph.lattice((13, 13)), 0.2),
        mobility=case.mobility,
        source=case.source,
        neumann=lambda p, n: np.einsum("nd,nd->n", case.flux(p), n),
    )
    serial = anisph.solve(problem, scheme="full-moment", tol=1e-12)
    solution = anisph.parallel.solve(problem, scheme="full-moment", tol=1e-12, comm=comm)
    gathered = solution.gather()
    assert solution.info["neumann_multiplier"] == pytest.approx(
        serial.info["neumann_multiplier"], rel=1e-6, abs=1e-10
    )
    if comm.Get_rank() == 0:
        assert np.abs(gathered["pressure"] - serial.pressure).max() < 1e-8
    comm.Free()


@pytest.mark.parametrize("size", SIZES)
def test_a_grid_case_file_solved_in_parts_matches_the_serial_case(size, tmp_path):
    comm = split(size)
    if comm is None:
        return
    folder = shared_folder(comm, tmp_path)
    if comm.Get_rank() == 0:
        rng = np.random.default_rng(2)
        perm = np.round(10.0 ** rng.uniform(-1, 2, size=(6 * 5 * 2, 3)), 6)
        lines = ["DIMENS", "6 5 2 /", "GRID", "DX", "60*2.0 /", "DY", "60*1.0 /", "DZ", "60*0.5 /"]
        for k, name in enumerate(("PERMX", "PERMY", "PERMZ")):
            lines += [name, " ".join(f"{v:.6g}" for v in perm[:, k]) + " /"]
        (folder / "deck.grdecl").write_text("\n".join(lines) + "\n")
        (folder / "case.toml").write_text(
            '[cloud]\ngrid = "deck.grdecl"\njitter = 0.1\n\n'
            '[boundary]\ndirichlet_sides = { "x-" = 1.0, "x+" = 0.0 }\n\n'
            '[scheme]\nname = "voronoi"\n\n[solver]\ntol = 1e-12\n'
        )
    comm.Barrier()
    serial_case = anisph.load_case(folder / "case.toml")
    serial = serial_case.solve()
    case = distributed_cases.load_case(folder / "case.toml", comm)
    assert case.problem.part.n == serial_case.problem.cloud.n
    solution = anisph.parallel.solve(
        case.problem,
        comm=comm,
        discretisation=case.discretisation,
        solver_options=case.solver_options,
    )
    gathered = solution.gather()
    if comm.Get_rank() == 0:
        assert np.abs(gathered["pressure"] - serial.pressure).max() < 1e-8
        assert np.allclose(gathered["flux"], serial.flux, rtol=1e-8, atol=1e-10)
    comm.Free()


def test_case_file_conditions_that_select_nothing_are_refused_on_every_rank(tmp_path):
    comm = split(WORLD)
    folder = shared_folder(comm, tmp_path)
    if comm.Get_rank() == 0:
        (folder / "case.toml").write_text(
            '[cloud]\ngenerator = "lattice"\nshape = [8, 8]\n\n[mobility]\nvalue = 1.0\n\n'
            '[boundary]\ndirichlet = 0.0\ndirichlet_on = "x > 5"\n'
        )
    comm.Barrier()
    case = distributed_cases.load_case(folder / "case.toml", comm)
    with pytest.raises(ValueError, match="selects no boundary particle"):
        anisph.parallel.solve(case.problem, comm=comm)
    comm.Free()


def test_the_command_line_solves_in_parts_like_the_serial_backend(tmp_path):
    comm = split(WORLD)
    folder = shared_folder(comm, tmp_path)
    case = ROOT / "examples" / "seed_jitter.toml"
    serial_dir = folder / "serial"
    if comm.Get_rank() == 0:
        assert main(["solve", str(case), "-o", str(serial_dir), "-q"]) == 0
    comm.Barrier()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", AnisphWarning)
        code = main(
            [
                "solve",
                str(case),
                "-o",
                str(folder / "petsc"),
                "-q",
                "--backend",
                "petsc",
                "--gather",
            ]
        )
    assert code == 0
    if comm.Get_rank() == 0:
        ours = json.loads((folder / "petsc" / "summary.json").read_text())
        theirs = json.loads((serial_dir / "summary.json").read_text())
        for key, value in theirs["errors"].items():
            assert ours["errors"][key] == pytest.approx(value, rel=1e-6)
        assert ours["parallel"]["ranks"] == WORLD
        assert ours["cloud"]["n"] == theirs["cloud"]["n"]
        for name in ("solution.pvtu", "solution.vtu", "solution.png", "summary.json"):
            assert (folder / "petsc" / name).is_file()
    comm.Free()
