"""The deck case: the shipped SPE9 decks and a faulted test deck solved on their own cells with
fixed and Peaceman wells, against Eclipse's two-point reference; well masks, pressures, own
wells and every error path.

Peaceman's classic (one well in a square of cells, the rate and the equivalent radius 0.198 dx)
is in tests/reference/test_cells.py on the reference; the scheme on a deck's cells is that
reference to round-off (test_solve_is_the_reference), so it is not repeated here."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import anisph
from anisph.cases import get_case
from anisph.cases.deck import DECKS, DeckCase
from anisph.io.cornerpoint.grid import DARCY
from anisph.io.cornerpoint.wells import peaceman_index
from anisph.system.wells import WellCondition

FAULT = Path(__file__).resolve().parents[1] / "io" / "eclipse" / "data" / "FAULT.DATA"
# The decks' keywords outside the grid (PROPS, SOLUTION, the schedule after its first step).
pytestmark = pytest.mark.filterwarnings("ignore::anisph.core.exceptions.AnisphWarning")

SMALL_GRID = Path(__file__).resolve().parents[2] / "examples" / "data" / "small_grid.grdecl"

DECK_OPTIONS = {
    "spe9": {"path": "spe9"},
    "spe9-cartesian": {"path": "spe9-cartesian"},
    "fault": {"path": str(FAULT)},
}


def case_of(deck: str, wells: str, **options) -> DeckCase:
    case = get_case("deck", wells=wells, **DECK_OPTIONS[deck], **options)
    assert isinstance(case, DeckCase)
    return case


@pytest.fixture(scope="module")
def solved():
    """Each deck and well model solved once: {(deck, wells): (case, cloud, solution, reference)}."""
    out = {}

    def get(deck, wells):
        if (deck, wells) not in out:
            case = case_of(deck, wells)
            cloud = case.cloud()
            solution = anisph.solve(case.problem(cloud))
            out[deck, wells] = case, cloud, solution, case.reference()
        return out[deck, wells]

    return get


CASES = [(deck, wells) for deck in DECK_OPTIONS for wells in ("fixed", "peaceman")]


@pytest.mark.parametrize("deck, wells", CASES)
def test_solve_is_the_reference(solved, deck, wells):
    case, cloud, sol, ref = solved(deck, wells)
    assert sol.scheme == "voronoi"
    assert sol.info["voronoi"]["cells"] == "grid"
    pressures = case.well_pressures()
    low, high = min(pressures.values()), max(pressures.values())
    assert case.bounds == (low, high) == (0.0, 1.0)
    assert low <= sol.pressure.min() and sol.pressure.max() <= high
    # Free cells: every cell but those held by fixed wells.
    masks = case.well_masks(cloud)
    free = np.ones(cloud.n, dtype=bool)
    if wells == "fixed":
        for mask in masks.values():
            free &= ~mask
    p_ref = ref.pressure[cloud.fields["cell"]]
    error = np.linalg.norm((sol.pressure - p_ref)[free]) / np.linalg.norm(p_ref[free])
    assert error < 1e-2  # the target
    assert error < 1e-8  # what holds: the scheme's T are Eclipse's
    # Rates: the solve's are without Darcy's constant, the reference's with it.
    rates = sol.well_rates
    grid = case.grid()
    injectors = [name for name, w in grid.wells.items() if w.kind == "injector"]
    producers = [name for name, w in grid.wells.items() if w.kind == "producer"]
    assert injectors and producers and set(rates) == set(grid.wells)
    injected = sum(rates[name] for name in injectors)
    injected_ref = sum(ref.well_rates[name] for name in injectors)
    assert injected > 0
    assert sum(rates.values()) == pytest.approx(0.0, abs=1e-10 * injected)  # no other source
    assert injected * case.darcy == pytest.approx(injected_ref, rel=1e-8)
    for name in producers:
        share, share_ref = -rates[name] / injected, -ref.well_rates[name] / injected_ref
        assert share >= 0
        assert abs(share - share_ref) < 2e-2  # the target
        assert abs(share - share_ref) < 1e-8
    if wells == "fixed":
        for name, mask in masks.items():
            np.testing.assert_array_equal(sol.pressure[mask], pressures[name])
            assert rates[name] == pytest.approx(-sol.boundary_flux(mask), rel=1e-14)


def test_spe9_well_masks(solved):
    # README: INJE1 in column (24, 25), layers 11-15; PRODU2 .. PRODU26 in layers 2-4.
    case, cloud, _, _ = solved("spe9", "fixed")
    masks = case.well_masks(cloud)
    assert list(masks) == ["INJE1"] + [f"PRODU{k}" for k in range(2, 27)]
    ijk = cloud.fields["ijk"]
    inje1 = masks["INJE1"]
    assert inje1.dtype == bool and inje1.shape == (9000,) and inje1.sum() == 5
    np.testing.assert_array_equal(ijk[inje1], [[24, 25, k] for k in range(11, 16)])
    for name in list(masks)[1:]:
        assert masks[name].sum() == 3
        assert sorted(ijk[masks[name], 2]) == [2, 3, 4]
    assert not np.any(np.sum(list(masks.values()), axis=0) > 1)
    assert case.grid().wells["INJE1"].kind == "injector"


def test_peaceman_conditions_carry_the_well_indices():
    case = case_of("fault", "peaceman")
    cloud = case.cloud()
    conditions = case.well_conditions(cloud)
    assert [c.name for c in conditions] == ["INJ", "PROD"]
    grid = case.grid()
    for c in conditions:
        well = grid.wells[c.name]
        np.testing.assert_array_equal(c.particles, well.cells)
        np.testing.assert_allclose(c.index, peaceman_index(grid, well, darcy=False), rtol=1e-15)
        # Without Darcy's constant: the deck's (darcy=True) index divided by it.
        np.testing.assert_allclose(c.index * DARCY["FIELD"], peaceman_index(grid, well), rtol=1e-13)
    assert all(c.index is None for c in case_of("fault", "fixed").well_conditions(cloud))


def test_pressures_scale_the_solution_linearly():
    # -div(K grad p) = 0 with every well at a or b: p = b + (a - b) p_unit.
    unit = case_of("fault", "peaceman")
    shifted = case_of("fault", "peaceman", injector=3000.0, producer=1000.0)
    assert shifted.bounds == (1000.0, 3000.0)
    p_unit = anisph.solve(unit.problem()).pressure
    sol = anisph.solve(shifted.problem())
    np.testing.assert_allclose(sol.pressure, 1000.0 + 2000.0 * p_unit, rtol=1e-10)
    rates = anisph.solve(unit.problem()).well_rates
    assert sol.well_rates["INJ"] == pytest.approx(2000.0 * rates["INJ"], rel=1e-10)


def test_pressures_name_wells():
    case = case_of("spe9", "fixed", pressures={"PRODU2": 0.25, "INJE1": 2.0})
    p = case.well_pressures()
    assert p["INJE1"] == 2.0 and p["PRODU2"] == 0.25 and p["PRODU3"] == 0.0
    assert list(p) == list(case.grid().wells)
    assert case.bounds == (0.0, 2.0)
    conditions = {c.name: c for c in case.well_conditions(case.cloud())}
    assert conditions["PRODU2"].pressure == 0.25 and conditions["INJE1"].pressure == 2.0


def test_own_wells_are_added_replace_or_stand_alone():
    own = {
        "OBS": {"cells": [[2, 2, 1], [2, 2, 3]], "pressure": 0.5, "diameter": 0.5},
        "INJ": {"cells": [[1, 1, 1]], "kind": "injector", "diameter": 0.5, "skin": 1.0},
    }
    case = case_of("fault", "fixed", own_wells=own)
    grid = case.grid()
    assert list(grid.wells) == ["INJ", "PROD", "OBS"]
    np.testing.assert_array_equal(grid.wells["INJ"].cells, [0])  # the deck's INJ is replaced
    np.testing.assert_array_equal(grid.wells["OBS"].cells, [5, 28])
    assert grid.wells["OBS"].kind == "producer" and grid.wells["INJ"].skin.tolist() == [1.0]
    assert case.well_pressures() == {"INJ": 1.0, "PROD": 0.0, "OBS": 0.5}
    cloud = case.cloud()
    sol = anisph.solve(case.problem(cloud))
    np.testing.assert_array_equal(sol.pressure[case.well_masks(cloud)["OBS"]], 0.5)
    # The case's own pressure yields to pressures=.
    assert (
        case_of("fault", "fixed", own_wells=own, pressures={"OBS": 0.7}).well_pressures()["OBS"]
        == 0.7
    )
    # Peaceman: the own wells' diameters give their indices.
    peaceman = anisph.solve(case_of("fault", "peaceman", own_wells=own).problem())
    assert set(peaceman.well_rates) == {"INJ", "PROD", "OBS"}
    assert sum(peaceman.well_rates.values()) == pytest.approx(0, abs=1e-10)
    alone = case_of("fault", "fixed", own_wells=own, only_own_wells=True)
    assert list(alone.grid().wells) == ["OBS", "INJ"]
    assert alone.bounds == (0.5, 1.0)


def test_case_properties():
    case = get_case("deck")
    assert case.path is None and case.wells == "fixed"
    assert case.label == "deck SPE9_CP.DATA, fixed wells"
    assert case.tensor_label == "deck K"
    assert case.dim == 3 and case.own_cloud and not case.exact
    assert case.darcy == DARCY["FIELD"]
    assert "deck" in anisph.cases.registry.grid_cases()
    assert DECKS["spe9"].is_file() and DECKS["spe9-cartesian"].is_file()
    assert case_of("fault", "peaceman").label == "deck FAULT.DATA, peaceman wells"
    np.testing.assert_array_equal(case.source(np.zeros((4, 3))), np.zeros(4))
    problem = case_of("fault", "fixed").problem()
    assert isinstance(problem, anisph.Problem) and problem.name == "deck FAULT.DATA, fixed wells"


def test_errors(tmp_path):
    with pytest.raises(ValueError, match="wells 'nope' is unknown for case 'deck'; known: fixed"):
        get_case("deck", wells="nope")
    with pytest.raises(ValueError, match="deck: injector must be a finite pressure"):
        get_case("deck", injector=float("nan"))
    with pytest.raises(ValueError, match="deck: producer must be a finite pressure"):
        get_case("deck", producer=float("inf"))
    missing = tmp_path / "nope.DATA"
    with pytest.raises(ValueError, match=r"nope.DATA is not a file \(nor a shipped deck: spe9, "):
        get_case("deck", path=str(missing)).cloud()
    with pytest.raises(ValueError, match="is a Cartesian grid without wells"):
        get_case("deck", path=str(SMALL_GRID)).cloud()
    with pytest.raises(ValueError, match="deck: pressures names unknown wells NOPE; the deck's"):
        case_of("fault", "fixed", pressures={"NOPE": 1.0}).well_pressures()
    with pytest.raises(ValueError, match="deck: the permeability lives on the grid's cloud"):
        get_case("deck").mobility_values(np.zeros((2, 3)))


@pytest.mark.parametrize(
    "own, error, message",
    [
        ({"X": [[1, 1, 1]]}, TypeError, r"deck: own_wells\['X'\] must be a mapping"),
        ({"X": {"kind": "producer"}}, ValueError, r"own_wells\['X'\] needs 'cells' and takes"),
        (
            {"X": {"cells": [[1, 1, 1]], "depth": 3.0}},
            ValueError,
            r"own_wells\['X'\] needs 'cells' and takes cells, kind, .*; got cells, depth",
        ),
        (
            {"X": {"cells": [[5, 1, 1]]}},
            ValueError,
            r"deck: own_wells\['X'\]: cell \(5, 1, 1\) lies outside the grid \(4, 3, 4\)",
        ),
        (
            {"X": {"cells": [[3, 2, 2]]}},
            ValueError,
            r"own_wells\['X'\]: cell \(3, 2, 2\) is inactive",
        ),
        ({"X": {"cells": [[1, 1, 1]], "kind": "observer"}}, ValueError, "kind must be 'injector'"),
        ({"X": {"cells": [[1, 1, 1]], "direction": "W"}}, ValueError, "direction must be 'X'"),
        ({"X": {"cells": [[1.5, 1, 1]]}}, TypeError, r"own_wells\['X'\]: ijk must be integers"),
    ],
)
def test_own_wells_errors(own, error, message):
    with pytest.raises(error, match=message):
        case_of("fault", "fixed", own_wells=own).grid()


def test_only_own_wells_without_own_wells():
    with pytest.raises(ValueError, match=r"deck: no wells \(only_own_wells without own_wells\)"):
        case_of("fault", "fixed", only_own_wells=True).grid()


def test_peaceman_own_well_needs_a_diameter():
    case = case_of("fault", "peaceman", own_wells={"X": {"cells": [[2, 2, 1]]}})
    with pytest.raises(ValueError, match="diameter must be positive and finite"):
        case.problem()


def test_clouds_that_are_not_the_grids():
    case = case_of("fault", "fixed")
    cloud = case.cloud()
    with pytest.raises(TypeError, match="cloud must be a ParticleCloud, got str"):
        case.problem("cloud")
    with pytest.raises(TypeError, match="cloud must be a ParticleCloud"):
        case.well_masks(None)
    bare = anisph.lattice((3, 3, 3))
    with pytest.raises(ValueError, match="deck: the cloud must come from the case's grid"):
        case.problem(bare)
    with pytest.raises(ValueError, match="deck: the cloud has no 'cell' field"):
        case.well_masks(bare)
    big = cloud.replace(fields=dict(cloud.fields, cell=np.arange(cloud.n) + 1))
    with pytest.raises(ValueError, match="the cloud's 'cell' field does not fit the deck's grid"):
        case.well_masks(big)
    # A cloud without a particle in a well's cell (its field -1 there).
    cell = np.arange(cloud.n)
    cell[case.grid().wells["PROD"].cells[0]] = -1
    holed = cloud.replace(fields=dict(cloud.fields, cell=cell))
    with pytest.raises(
        ValueError, match="deck: the cloud has no particle in a cell of well 'PROD'"
    ):
        case.well_conditions(holed)


def test_problem_from_the_case_equals_one_built_by_hand():
    # The deck case is Problem(cloud, K per particle, wells=...): the same solution by hand.
    case = case_of("fault", "peaceman")
    cloud = case.cloud()
    grid = case.grid()
    wells = [
        WellCondition(
            name,
            w.cells,
            1.0 if w.kind == "injector" else 0.0,
            peaceman_index(grid, w, darcy=False),
        )
        for name, w in grid.wells.items()
    ]
    tensors = anisph.TensorField.per_particle(grid.tensors())
    by_hand = anisph.solve(anisph.Problem(cloud, tensors, wells=wells))
    np.testing.assert_allclose(
        anisph.solve(case.problem(cloud)).pressure, by_hand.pressure, rtol=1e-14
    )


def test_rate_controlled_injector_equals_the_reference():
    """SPE9's injector at its deck rate (5000 rb/day per cP), producers at bottom-hole pressure
    0: the scheme and the reference find the same bottom-hole pressure and pressures, and the
    injector's rate is the prescribed one."""
    case = anisph.cases.get_case("deck", wells="peaceman", rates={"INJE1": 5000.0})
    solution = anisph.solve(case.problem())
    reference = case.reference()
    assert solution.well_rates["INJE1"] * case.darcy == pytest.approx(5000.0, rel=1e-9)
    assert reference.well_rates["INJE1"] == pytest.approx(5000.0, rel=1e-9)
    assert solution.well_pressures["INJE1"] == pytest.approx(
        reference.well_pressures["INJE1"], rel=1e-9
    )
    cells = solution.cloud.fields["cell"]
    scale = np.abs(reference.pressure).max()
    np.testing.assert_allclose(solution.pressure, reference.pressure[cells], atol=1e-9 * scale)
    with pytest.raises(ValueError, match="rates need wells='peaceman'"):
        anisph.cases.get_case("deck", rates={"INJE1": 1.0})
    with pytest.raises(ValueError, match="rates names unknown wells NOPE"):
        anisph.cases.get_case("deck", wells="peaceman", rates={"NOPE": 1.0}).well_pressures()


@pytest.mark.parametrize(
    "scheme",
    ["full-moment", "lukyanov-vuik", "schwaiger", pytest.param("mfdm", marks=pytest.mark.slow)],
)
def test_kernel_schemes_find_neighbours_on_spe9s_cells(scheme):
    # Issue 26: SPE9's 300 ft columns over layers of 8 to 100 ft left 1410 particles with
    # degenerate neighbours at one smoothing length. Now the lengths grow where they are; what
    # remains is the schemes' own stability at SPE9's contrasts (PERMX 0.003 to 1e4 mD): a
    # monotone scheme keeps the wells' bounds, the others are found unstable by the solver
    # (SolverError, never a degenerate-neighbours refusal nor a wrong answer).
    case = case_of("spe9", "fixed")
    try:
        solution = anisph.solve(case.problem(), scheme=scheme)
    except anisph.SolverError as exc:
        assert "stalled" in str(exc) or "did not reach" in str(exc)
        return
    assert solution.info["smoothing"] == "variable"
    if scheme == "mfdm":
        p = solution.pressure
        assert p.min() >= -1e-12 and p.max() <= 1 + 1e-12


def test_brookshaw_on_spe9s_cells_keeps_the_wells_bounds():
    solution = anisph.solve(case_of("spe9", "fixed").problem(), scheme="brookshaw")
    assert solution.info["smoothing"] == "variable"
    assert solution.pressure.min() >= -1e-12 and solution.pressure.max() <= 1 + 1e-12


def test_faces_put_no_flow_particles_on_the_closed_sides():
    case = case_of("spe9", "fixed", faces=True)
    cloud = case.cloud()
    problem = case.problem(cloud)
    assert cloud.cells is None and cloud.boundary.sum() == 2670
    np.testing.assert_array_equal(problem.neumann_mask, cloud.boundary)
    assert (problem.neumann_values == 0).all()
    # The wells sit on cell particles, the same cells as on the grid's own cloud.
    plain = case_of("spe9", "fixed")
    masks, plain_masks = case.well_masks(cloud), plain.well_masks(plain.cloud())
    for name, mask in masks.items():
        np.testing.assert_array_equal(mask[: plain.grid().n_active], plain_masks[name])
        assert not mask[plain.grid().n_active :].any()


def test_voronoi_on_the_faces_cloud_is_clipped_by_the_hull():
    # The faces cloud carries the grid's hull: voronoi's cells are clipped by it (the side
    # particles' tangent planes left a cell of SPE9's corner column empty) and, an M-matrix,
    # keep the wells' bounds (an isotropic medium: at SPE9's own the tessellation in the metric
    # of its permeability fails, benchmarks/README.md).
    case = case_of("spe9", "fixed", faces=True)
    cloud = case.cloud()
    problem = anisph.Problem(cloud, wells=case.well_conditions(cloud), neumann=0.0)
    solution = anisph.solve(problem, scheme="voronoi")
    assert solution.pressure.min() >= -1e-12 and solution.pressure.max() <= 1 + 1e-12
