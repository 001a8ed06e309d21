"""The distributed solve on a grid's own cells equals the serial one: a box of cells with
fixed-pressure and Peaceman wells, and the shipped SPE9 deck."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import anisph
from anisph.system.wells import WellCondition
from tests.operators.test_voronoi_grid import box_cells

from .conftest import SIZES, WORLD, needs_mpi, split

pytestmark = needs_mpi

TOL = 1e-8


def _box(peaceman: bool) -> anisph.Problem:
    rng = np.random.default_rng(5)
    cloud, tensors = box_cells((9, 7, 3), (2.0, 1.0, 0.5), np.exp(rng.normal(0, 1.5, (189, 3))))
    wells = [
        WellCondition("I", [0, 63], 1.0, [0.4, 0.3] if peaceman else None),
        WellCondition("P", [188], 0.0, [0.5] if peaceman else None),
    ]
    return anisph.Problem(cloud, tensors, wells=wells)


def _deck(wells: str) -> anisph.Problem:
    case = anisph.cases.get_case("deck", wells=wells)
    return case.problem(case.cloud())


PROBLEMS = {
    "box-fixed": lambda: _box(False),
    "box-peaceman": lambda: _box(True),
    "spe9-fixed": lambda: _deck("fixed"),
    "spe9-peaceman": lambda: _deck("peaceman"),
}


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("name", list(PROBLEMS))
def test_cells_equal_serial(name, size):
    comm = split(size)
    if comm is None:
        return
    problem = PROBLEMS[name]()
    reference = anisph.solve(problem, tol=1e-12)
    solution = anisph.parallel.solve(problem, tol=1e-12, comm=comm)
    gathered = solution.gather()
    if comm.Get_rank() == 0:
        assert solution.info["scheme"] == "voronoi"
        dp = np.abs(gathered["pressure"] - reference.pressure).max()
        assert dp < TOL * np.abs(reference.pressure).max()
        # The wells' production is the scheme's balance at their particles, rank by rank.
        np.testing.assert_allclose(
            gathered["outflow"], reference.outflow, atol=1e-8 * np.abs(reference.outflow).max()
        )
    comm.Free()


def test_deck_case_file_equals_serial():
    """``anisph solve examples/spe9_deck.toml --backend petsc``'s problem: the deck read whole on
    every rank (Peaceman wells), solved in parts, equals the serial solve."""
    from anisph.parallel import casefile as distributed_cases

    comm = split(WORLD)
    example = Path(__file__).resolve().parents[2] / "examples" / "spe9_deck.toml"
    serial = anisph.load_case(example).solve()
    case = distributed_cases.load_case(example, comm)
    solution = anisph.parallel.solve(
        case.problem,
        comm=comm,
        discretisation=case.discretisation,
        solver_options=case.solver_options,
    )
    gathered = solution.gather()
    if comm.Get_rank() == 0:
        scale = np.abs(serial.pressure).max()
        assert np.abs(gathered["pressure"] - serial.pressure).max() < 1e-8 * scale
    comm.Free()


def test_the_command_line_reports_a_decks_well_rates_and_units(tmp_path):
    """``anisph solve examples/spe9_deck.toml --backend petsc``: the summary's units and well
    rates are the serial backend's."""
    from anisph.cli import main

    from .test_solution import shared_folder

    comm = split(WORLD)
    folder = shared_folder(comm, tmp_path)
    case = Path(__file__).resolve().parents[2] / "examples" / "spe9_deck.toml"
    if comm.Get_rank() == 0:
        assert main(["solve", str(case), "-o", str(folder / "serial"), "-q"]) == 0
    comm.Barrier()
    assert main(["solve", str(case), "-o", str(folder / "petsc"), "-q", "--backend", "petsc"]) == 0
    if comm.Get_rank() == 0:
        ours = json.loads((folder / "petsc" / "summary.json").read_text())
        theirs = json.loads((folder / "serial" / "summary.json").read_text())
        assert ours["units"] == theirs["units"]
        assert set(ours["well_rates"]) == set(theirs["well_rates"])
        for name, rate in theirs["well_rates"].items():
            assert ours["well_rates"][name] == pytest.approx(rate, rel=1e-7, abs=1e-9)
    comm.Free()
