"""Case files of a deck: [case] name = "deck" without a [cloud] (the deck relative to the case
file), [[wells]] tables of one's own and their errors, and a corner-point deck given as a
[cloud] grid."""

from __future__ import annotations

import shutil
import textwrap
from pathlib import Path

import numpy as np
import pytest

import anisph
from anisph.cases import get_case
from anisph.cases.casefile import load_case
from anisph.io.cornerpoint.grid import CornerPointGrid

FAULT = Path(__file__).resolve().parents[1] / "io" / "eclipse" / "data" / "FAULT.DATA"

pytestmark = pytest.mark.filterwarnings("ignore::anisph.core.exceptions.AnisphWarning")

DECK = """
[case]
name = "deck"
path = "FAULT.DATA"
"""

WELL = """
[[wells]]
name = "OBS"
cells = [[2, 2, 1], [2, 2, 3]]
"""


@pytest.fixture
def folder(tmp_path):
    """A folder of its own with a copy of FAULT.DATA: the case files' deck."""
    shutil.copy(FAULT, tmp_path / "FAULT.DATA")
    return tmp_path


def _write(folder, text, name="case.toml"):
    path = folder / name
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


def test_deck_case_without_a_cloud(folder):
    loaded = load_case(_write(folder, DECK))
    assert isinstance(loaded.grid, CornerPointGrid) and loaded.grid.n_active == 47
    assert loaded.cloud_source == "deck FAULT.DATA, fixed wells"
    problem = loaded.problem
    assert problem.cloud.n == 47 and problem.cloud.cells is not None
    assert problem.wells.names == ("INJ", "PROD") and problem.wells.pressure == (1.0, 0.0)
    np.testing.assert_allclose(problem.mobility_values, loaded.grid.tensors(), rtol=1e-15)
    sol = loaded.solve()
    assert sol.scheme == "voronoi"
    ref = get_case("deck", path=str(FAULT)).reference()
    np.testing.assert_allclose(sol.pressure, ref.pressure, rtol=1e-9, atol=1e-12)


def test_deck_case_options_reach_the_case(folder):
    text = DECK + 'wells = "peaceman"\ninjector = 3.0\npressures = { PROD = 0.5 }\n'
    problem = load_case(_write(folder, text)).problem
    assert problem.wells.pressure == (3.0, 0.5)
    assert all(index is not None for index in problem.wells.index)
    sol = anisph.solve(problem)
    assert 0.5 <= sol.pressure.min() and sol.pressure.max() <= 3.0


def test_the_deck_is_taken_relative_to_the_case_file(folder, monkeypatch):
    sub = folder / "cases"
    sub.mkdir()
    shutil.move(folder / "FAULT.DATA", sub / "FAULT.DATA")
    monkeypatch.chdir(folder)  # not where the deck is
    loaded = load_case(_write(sub, DECK))
    assert loaded.problem.cloud.n == 47
    # An absolute path is kept; a shipped deck's name stays a name.
    absolute = DECK.replace('"FAULT.DATA"', f'"{(sub / "FAULT.DATA").as_posix()}"')
    assert load_case(_write(folder, absolute, "abs.toml")).problem.cloud.n == 47
    shipped = load_case(_write(folder, DECK.replace('"FAULT.DATA"', '"spe9"'), "spe9.toml"))
    assert shipped.problem.cloud.n == 9000 and len(shipped.problem.wells.names) == 26


def test_a_deck_next_to_the_working_directory_only_is_not_read(folder, monkeypatch):
    sub = folder / "cases"
    sub.mkdir()
    monkeypatch.chdir(folder)  # FAULT.DATA is here, not next to the case file
    with pytest.raises(ValueError, match="FAULT.DATA"):
        load_case(_write(sub, DECK))


def test_missing_deck(folder):
    text = DECK.replace('"FAULT.DATA"', '"MISSING.DATA"')
    with pytest.raises(ValueError, match=r"case.toml: \[case\] path: MISSING.DATA: no such file"):
        load_case(_write(folder, text))


def test_wells_tables(folder):
    text = (
        DECK
        + WELL
        + """
        pressure = 0.25
        [[wells]]
        name = "INJ"
        cells = [[1, 1, 1]]
        kind = "injector"
        pressure = 2.0
        diameter = 0.5
        skin = 1.5
        direction = "X"
        """
    )
    loaded = load_case(_write(folder, text))
    wells = loaded.grid.wells
    assert list(wells) == ["INJ", "PROD", "OBS"]
    np.testing.assert_array_equal(wells["OBS"].cells, [5, 28])
    assert wells["OBS"].kind == "producer" and np.isnan(wells["OBS"].diameter).all()
    inj = wells["INJ"]  # the deck's INJ replaced
    np.testing.assert_array_equal(inj.cells, [0])
    assert inj.kind == "injector" and inj.diameter.tolist() == [0.5]
    assert inj.skin.tolist() == [1.5] and inj.direction.tolist() == ["X"]
    problem = loaded.problem
    assert problem.wells.names == ("INJ", "PROD", "OBS")
    assert problem.wells.pressure == (2.0, 0.0, 0.25)
    np.testing.assert_array_equal(problem.wells.particles[2], [5, 28])
    sol = loaded.solve()
    np.testing.assert_array_equal(sol.pressure[[5, 28]], 0.25)
    assert sum(sol.well_rates.values()) == pytest.approx(0.0, abs=1e-10)


@pytest.mark.parametrize(
    "table, error, message",
    [
        ("cells = [[1, 1, 1]]", ValueError, r"\[\[wells\]\] 1: needs a name"),
        ("name = 3\ncells = [[1, 1, 1]]", TypeError, r"\[\[wells\]\] 1 name: must be a string"),
        ('name = "X"', ValueError, r"\[\[wells\]\] 1 cells: must be a list of \[i, j, k\]"),
        ('name = "X"\ncells = []', ValueError, r"1 cells: must be a list of \[i, j, k\] .*a list"),
        ('name = "X"\ncells = [1, 1, 1]', ValueError, r"cells: must be a list of \[i, j, k\]"),
        ('name = "X"\ncells = [[1, 1]]', ValueError, r"cells: must be a list of \[i, j, k\]"),
        ('name = "X"\ncells = [[1, 1, 1.0]]', ValueError, r"cells: must be a list of \[i, j, k\]"),
        ('name = "X"\ncells = [[1, true, 1]]', ValueError, r"cells: must be a list of \[i, j, k\]"),
        ('name = "X"\ncells = "1 1 1"', ValueError, r"got a string \('1 1 1'\)"),
        (
            'name = "X"\ncells = [[1, 1, 1]]\ndepth = 3.0',
            ValueError,
            r"unknown key 'depth' in \[\[wells\]\] 1; allowed keys: name, cells, kind",
        ),
        (
            'name = "X"\ncells = [[1, 1, 1]]\nkind = "observer"',
            ValueError,
            r"\[\[wells\]\] 1 kind: must be one of injector, producer, got 'observer'",
        ),
        (
            'name = "X"\ncells = [[1, 1, 1]]\ndirection = "z"',
            ValueError,
            r"\[\[wells\]\] 1 direction: must be one of X, Y, Z",
        ),
        (
            'name = "X"\ncells = [[1, 1, 1]]\npressure = "high"',
            TypeError,
            r"\[\[wells\]\] 1 pressure: must be a number",
        ),
        ('name = "X"\ncells = [[1, 1, 1]]\nskin = nan', ValueError, r"1 skin: must be finite"),
        (
            'name = "X"\ncells = [[9, 1, 1]]',
            ValueError,
            r"\[case\]: deck: own_wells\['X'\]: cell \(9, 1, 1\) lies outside the grid",
        ),
        (
            'name = "X"\ncells = [[3, 2, 2]]',
            ValueError,
            r"own_wells\['X'\]: cell \(3, 2, 2\) is inactive",
        ),
    ],
)
def test_wells_table_errors(folder, table, error, message):
    path = _write(folder, DECK + "\n[[wells]]\n" + table + "\n")
    with pytest.raises(error, match=message) as info:
        load_case(path)
    assert str(path) in str(info.value)


def test_duplicate_and_malformed_wells(folder):
    twice = DECK + WELL + WELL
    with pytest.raises(ValueError, match=r"\[\[wells\]\] 2: two wells are named 'OBS'"):
        load_case(_write(folder, twice))
    with pytest.raises(
        TypeError, match=r"\[\[wells\]\]: must be an array of tables, got an integer"
    ):
        load_case(_write(folder, "wells = 3\n" + DECK))


def test_wells_need_a_deck_case(folder):
    lattice = """
    [cloud]
    generator = "lattice"
    shape = [5, 5]
    [mobility]
    value = 1.0
    [boundary]
    dirichlet = 0.0
    """
    message = r"\[\[wells\]\]: wells of one's own need a deck: \[case\] name = \"deck\""
    with pytest.raises(ValueError, match=message):
        load_case(_write(folder, lattice + WELL))
    seeded = '[case]\nname = "seed"\n' + textwrap.dedent(lattice) + textwrap.dedent(WELL)
    with pytest.raises(ValueError, match=message):
        load_case(_write(folder, seeded, "seed.toml"))


def test_wells_of_a_deck_case_with_a_cloud_are_not_dropped(folder):
    text = (
        DECK
        + textwrap.dedent(
            """
        [cloud]
        generator = "lattice"
        shape = [5, 5, 5]
        [mobility]
        value = 1.0
        [boundary]
        dirichlet = 0.0
        """
        )
        + textwrap.dedent(WELL)
    )
    try:
        loaded = load_case(_write(folder, text))
    except ValueError:
        return
    assert "OBS" in loaded.problem.wells.names


def test_case_own_wells_and_wells_tables_together(folder):
    text = DECK + "own_wells = { A = { cells = [[1, 2, 1]] } }\n" + WELL
    try:
        loaded = load_case(_write(folder, text))
    except ValueError:
        return
    assert {"A", "OBS"} <= set(loaded.problem.wells.names)


def test_corner_point_deck_as_a_cloud_grid_names_the_deck_case(folder):
    text = """
    [cloud]
    grid = "FAULT.DATA"
    [boundary]
    dirichlet_sides = { "x-" = 1.0, "x+" = 0.0 }
    """
    with pytest.raises(ValueError) as info:
        load_case(_write(folder, text))
    message = str(info.value)
    assert "case.toml: [cloud] grid: FAULT.DATA is a corner-point" in message
    assert 'solve it as [case] name = "deck", path = "FAULT.DATA"' in message


def test_a_case_file_needs_a_cloud_or_a_case_with_its_own(folder):
    text = "[mobility]\nvalue = 1.0\n[boundary]\ndirichlet = 0.0\n"
    with pytest.raises(
        ValueError, match=r"the \[cloud\] table is required \(or a \[case\] with its"
    ):
        load_case(_write(folder, text))
