"""TPFA on corner-point cells: equality with the Cartesian reference, conservation, the M-matrix,
flux through a fault's non-neighbour connection, Peaceman's classic well test, SPE9, errors."""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest
import scipy.sparse as sp

import anisph.reference
from anisph.cases.deck import DECKS
from anisph.core.exceptions import AnisphWarning, SolverError
from anisph.io.cornerpoint.grid import DARCY, Connections, CornerPointGrid
from anisph.io.cornerpoint.wells import peaceman_index
from anisph.io.grids import CartesianGrid
from anisph.reference.cells import CellTPFASolution, tpfa_cells

from ..io.cornerpoint.handmade import box_record, make_well

SPE9_CP = DECKS["spe9"]


def lognormal(n, sigma, seed):
    return np.exp(sigma * np.random.default_rng(seed).standard_normal((n, 3)))


SHAPE, SIZE = (6, 5, 4), (2.0, 1.5, 0.5)
INJECTOR = [(1, 1, 1), (1, 1, 2), (1, 1, 3)]
PRODUCER = [(6, 5, 4), (6, 4, 4)]


@pytest.fixture(scope="module")
def box():
    perm = lognormal(120, 1.5, seed=3)
    thin = {"diameter": 0.1}
    wells = [("INJ", "injector", INJECTOR, thin), ("PROD", "producer", PRODUCER, thin)]
    grid = box_record(SHAPE, SIZE, perm, wells=wells)
    cartesian = CartesianGrid(SHAPE, SIZE, perm)
    return grid, cartesian


# -- equality with the Cartesian TPFA ---------------------------------------------------------


def test_cartesian_record_equals_the_cartesian_tpfa(box):
    grid, cartesian = box
    fixed = {ijk: 1.0 for ijk in INJECTOR} | {ijk: 0.0 for ijk in PRODUCER}
    ref = anisph.reference.tpfa(cartesian, wells=fixed, solver="direct")
    sol = anisph.reference.tpfa(grid, wells="fixed", solver="direct")
    assert isinstance(sol, CellTPFASolution)
    np.testing.assert_allclose(sol.pressure, ref.pressure, rtol=0, atol=1e-10)
    # The Cartesian rates are productions without Darcy's constant, one per cell.
    for name, cells in (("INJ", INJECTOR), ("PROD", PRODUCER)):
        expected = -sum(ref.well_rates[ijk] for ijk in cells) * DARCY["FIELD"]
        assert sol.well_rates[name] == pytest.approx(expected, rel=1e-10)
    c = grid.connections
    for axis in range(3):
        flux = ref.face_flux(axis).ravel(order="F") * DARCY["FIELD"]
        np.testing.assert_allclose(sol.connection_flux[c.direction == axis], flux, rtol=1e-10)


def test_source_without_darcy_equals_the_cartesian_tpfa(box):
    grid, cartesian = box
    g = np.random.default_rng(5).standard_normal(120)
    ref = anisph.reference.tpfa(
        cartesian, wells={ijk: 0.5 for ijk in INJECTOR}, source=g, solver="direct"
    )
    sol = tpfa_cells(grid, {"INJ": "fixed"}, {"INJ": 0.5}, source=g, darcy=False)
    np.testing.assert_allclose(sol.pressure, ref.pressure, rtol=1e-10, atol=1e-10)
    # Balance: the injection plus the sources leave through no face: sum = -sum g V.
    assert sol.well_rates["INJ"] == pytest.approx(-np.sum(g) * grid.volumes[0], rel=1e-10)


# -- conservation and the matrix ----------------------------------------------------------------


@pytest.mark.parametrize("wells", ["fixed", "peaceman", {"INJ": "peaceman", "PROD": "fixed"}])
def test_well_rates_sum_to_zero_and_cells_balance(box, wells):
    grid, _ = box
    sol = tpfa_cells(grid, wells, pressures={"INJ": 250.0, "PROD": 100.0})
    inj, prod = sol.well_rates["INJ"], sol.well_rates["PROD"]
    assert inj > 0 > prod
    assert inj + prod == pytest.approx(0.0, abs=1e-12 * inj)
    # Every cell outside a fixed well balances its connection fluxes and Peaceman inflows.
    c = grid.connections
    net = np.bincount(c.a, sol.connection_flux, minlength=120) - np.bincount(
        c.b, sol.connection_flux, minlength=120
    )
    for name, mode in sol.modes.items():
        cells = grid.wells[name].cells
        if mode == "peaceman":
            net -= np.bincount(cells, sol.connection_rates[name], minlength=120)
        else:
            net[cells] = 0.0
    np.testing.assert_allclose(net, 0.0, atol=1e-12 * inj)
    assert 100.0 <= sol.pressure.min() and sol.pressure.max() <= 250.0  # maximum principle


def test_a_cell_listed_twice_counts_once_when_fixed_twice_when_peaceman(box):
    # Two connections of a well in one cell: a fixed cell's reaction is counted once; two
    # Peaceman connections there add their well indices.
    grid, _ = box
    well = grid.wells["INJ"]
    twice = dataclasses.replace(
        well,
        cells=np.repeat(well.cells, 2),
        ijk=np.repeat(well.ijk, 2, axis=0),
        **{f: np.repeat(getattr(well, f), 2) for f in ("cf", "kh", "diameter", "skin")},
        direction=np.repeat(well.direction, 2),
    )
    doubled = dataclasses.replace(grid, wells={"INJ": twice, "PROD": grid.wells["PROD"]})
    once = tpfa_cells(grid, "fixed")
    assert tpfa_cells(doubled, "fixed").well_rates == pytest.approx(once.well_rates, rel=1e-12)
    lone = tpfa_cells(grid, "peaceman").matrix.diagonal()
    pair = tpfa_cells(doubled, "peaceman").matrix.diagonal()
    extra = np.zeros(120)
    extra[well.cells] = peaceman_index(grid, well)
    np.testing.assert_allclose(pair - lone, extra, rtol=1e-12, atol=1e-14)


def test_matrix_is_a_symmetric_m_matrix(box):
    grid, _ = box
    sol = tpfa_cells(grid, "peaceman")
    m = sol.matrix.toarray()
    np.testing.assert_array_equal(m, m.T)
    off = m - np.diag(np.diag(m))
    assert np.all(off <= 0.0)
    # Row sums: 0 away from the wells, the well indices of the Peaceman cells.
    wi = np.zeros(120)
    for name in ("INJ", "PROD"):
        np.add.at(wi, grid.wells[name].cells, peaceman_index(grid, grid.wells[name]))
    np.testing.assert_allclose(m.sum(axis=1), wi, atol=1e-14 * np.abs(m).max())
    assert np.linalg.eigvalsh(m).min() > 0.0
    np.testing.assert_array_equal(sol.transmissibility >= 0.0, True)


def test_dispatch_keywords(box):
    grid, cartesian = box
    sol = anisph.reference.tpfa(grid, wells="peaceman", pressures={"INJ": 2.0}, darcy=False)
    assert sol.well_pressures == {"INJ": 2.0, "PROD": 0.0}
    with pytest.raises(ValueError, match="dirichlet: a CornerPointGrid has no Dirichlet"):
        anisph.reference.tpfa(grid, dirichlet={"x-": 1.0})
    with pytest.raises(TypeError, match="pressures only for a CornerPointGrid"):
        anisph.reference.tpfa(cartesian, dirichlet={"x-": 1.0}, pressures={})


# -- a fault: a non-neighbour connection carries flow ---------------------------------------------


def faulted_record():
    """Two columns of two unit cells, the right one thrown down by 1/2 across the fault x = 1:
    L0 = [0, 1] deep, L1 = [1, 2]; R0 = [0.5, 1.5], R1 = [1.5, 2.5]. Across the fault L0-R0 and
    L1-R1 (logical neighbours) and L1-R0 (a non-neighbour connection) share 1/2 of a face each;
    each side measures to the centre of its cell's own face (Eclipse's convention)."""
    corners = np.empty((4, 8, 3))
    for cell, (x0, z0) in enumerate([(0, 0.0), (1, 0.5), (0, 1.0), (1, 1.5)]):  # L0 R0 L1 R1
        for c in range(8):
            corners[cell, c] = [x0 + (c & 1), (c >> 1) & 1, z0 + (c >> 2)]
    a = np.array([0, 2, 2, 0, 1])  # L0-R0, L1-R1, L1-R0 (NNC), L0-L1, R0-R1
    b = np.array([1, 3, 1, 2, 3])
    half_x = np.array([0.5, 0.0, 0.0])
    area = np.array([half_x, half_x, half_x, [0, 0, 1.0], [0, 0, 1.0]])
    east = corners[:, [1, 3, 5, 7]].mean(axis=1)  # the I+ face centre of each cell
    west = corners[:, [0, 2, 4, 6]].mean(axis=1)
    bottom = corners[:, 4:].mean(axis=1)
    top = corners[:, :4].mean(axis=1)
    centre_a = np.array([east[0], east[2], east[2], bottom[0], bottom[1]])
    centre_b = np.array([west[1], west[3], west[1], top[2], top[3]])
    connections = Connections(
        a, b, np.array([0, 0, 0, 2, 2], dtype=np.int8), area, centre_a, centre_b,
        np.ones(5), np.array([False, False, True, False, False]),
    )  # fmt: skip
    wells = {
        "INJ": make_well("INJ", "injector", [0], [(1, 1, 1)]),
        "PROD": make_well("PROD", "producer", [3], [(2, 1, 2)]),
    }
    return CornerPointGrid(
        shape=(2, 1, 2), active=np.ones(4, dtype=bool), corners=corners,
        centres=corners.mean(axis=1), volumes=np.ones(4), axes=np.tile(np.eye(3), (4, 1, 1)),
        permeability=np.ones((4, 3)), porosity=np.ones(4), ntg=np.ones(4),
        connections=connections, wells=wells,
    )  # fmt: skip


def test_flux_through_the_fault_nnc_is_counted():
    # Half-transmissibilities k |A . D| / |D|^2, k = 1: across the fault D = (1/2, 0, 0) to the
    # cell's own face centre, A = (1/2, 0, 0): half = 1, T = 1/2 for each of the three fault
    # connections; vertically T = 1. Free cells L1, R0 (L0 at 1, R1 at 0):
    #   L1: (1 + 1/2 + 1/2) p_L1 - 1/2 p_R0 = 1
    #   R0: -1/2 p_L1 + (1/2 + 1/2 + 1) p_R0 = 1/2
    # so p_L1 = 3/5 and p_R0 = 2/5.
    grid = faulted_record()
    sol = tpfa_cells(grid, "fixed", darcy=False)
    np.testing.assert_allclose(sol.transmissibility, [0.5, 0.5, 0.5, 1.0, 1.0], rtol=1e-14)
    p_l1, p_r0 = 0.6, 0.4
    np.testing.assert_allclose(sol.pressure, [1.0, p_r0, p_l1, 0.0], rtol=1e-14)
    nnc = sol.connection_flux[grid.connections.nnc]
    assert nnc == pytest.approx([0.5 * (p_l1 - p_r0)], rel=1e-14)
    # The injection is what enters L1 and R0 from L0, the production what leaves them to R1:
    # 1 (1 - 3/5) + 1/2 (1 - 2/5) = 7/10 = 1 (2/5) + 1/2 (3/5).
    assert sol.well_rates["INJ"] == pytest.approx(0.7, rel=1e-14)
    assert sol.well_rates["PROD"] == pytest.approx(-0.7, rel=1e-14)
    # Without the NNC the fault passes less: L1: 3/2 p_L1 = 1, R0: 3/2 p_R0 = 1/2, injection
    # 1 (1 - 2/3) + 1/2 (1 - 1/3) = 2/3.
    cut = dataclasses.replace(grid.connections, multiplier=np.where(grid.connections.nnc, 0.0, 1.0))
    less = tpfa_cells(dataclasses.replace(grid, connections=cut), darcy=False)
    assert less.well_rates["INJ"] == pytest.approx(2 / 3, rel=1e-14)


# -- Peaceman's classic: one well in a square, the ring held at the radial solution ---------------


def peaceman_problem(kx, ky, dx, dy, n=41, q=100.0, dz=10.0, r_w=0.25):
    """n x n x 1 cells, a producer at the centre, the outer ring of cells fixed at the analytic
    pressure of the rate q (rb/day per cP): in coordinates x' = x (ky/kx)^(1/4),
    y' = y (kx/ky)^(1/4), where the medium is isotropic of k = sqrt(kx ky) and the well a circle
    of radius r_w' = r_w ((ky/kx)^(1/4) + (kx/ky)^(1/4)) / 2 (Peaceman 1983),
    p = p_w + q / (2 pi k dz) ln(r' / r_w'), Darcy's constant included."""
    c = n // 2 + 1
    ring = [(i, j, 1) for j in range(1, n + 1) for i in range(1, n + 1) if {i, j} & {1, n}]
    wells = [("P", "producer", [(c, c, 1)], {"diameter": 2 * r_w})]
    wells += [(f"R{m}", "producer", [ijk]) for m, ijk in enumerate(ring)]
    grid = box_record((n, n, 1), (dx, dy, dz), [kx, ky, 1.0], wells=wells)
    s = (ky / kx) ** 0.25
    r_w_prime = r_w * (s + 1 / s) / 2
    k_bar = math.sqrt(kx * ky)
    p_w = 1000.0

    def analytic(r_prime):
        return p_w + q / (2 * math.pi * k_bar * dz * DARCY["FIELD"]) * np.log(r_prime / r_w_prime)

    centre = grid.centres[grid.wells["P"].cells[0]]
    pressures = {"P": p_w}
    modes = {"P": "peaceman"}
    for m, _ in enumerate(ring):
        d = grid.centres[grid.wells[f"R{m}"].cells[0]] - centre
        pressures[f"R{m}"] = float(analytic(math.hypot(d[0] * s, d[1] / s)))
        modes[f"R{m}"] = "fixed"
    sol = tpfa_cells(grid, modes, pressures, solver="direct")
    return sol, analytic, dx * s, r_w_prime


@pytest.mark.parametrize(
    "kx, ky, dx, dy",
    # isotropic square cells; kx = 4 ky on dx = 2 dy (square in the isotropic coordinates);
    # kx = 4 ky on square cells (oblong there: only the anisotropic r_o gets the rate right).
    [(100.0, 100.0, 20.0, 20.0), (400.0, 100.0, 40.0, 20.0), (400.0, 100.0, 20.0, 20.0)],
)
def test_peaceman_well_rate_and_equivalent_radius(kx, ky, dx, dy):
    q = 100.0
    sol, analytic, dx_prime, r_w_prime = peaceman_problem(kx, ky, dx, dy, q=q)
    # The producer's rate (negative: out of the reservoir) is q to Peaceman's accuracy (his
    # 1-2 %; measured here: 4e-4).
    assert -sol.well_rates["P"] == pytest.approx(q, rel=2e-3)
    if dx_prime != pytest.approx(dy / (ky / kx) ** 0.25):
        return
    # Square cells in the isotropic coordinates: the well cell's pressure is the radial
    # solution at 0.198 dx', i.e. the radius where the analytic pressure equals it is 0.198 dx'.
    p_cell = sol.pressure[sol.grid.wells["P"].cells[0]]
    assert p_cell == pytest.approx(float(analytic(0.198 * dx_prime)), rel=1e-4)
    slope = q / (2 * math.pi * math.sqrt(kx * ky) * 10.0 * DARCY["FIELD"])
    r_eq = r_w_prime * math.exp((p_cell - 1000.0) / slope)
    assert r_eq / dx_prime == pytest.approx(0.198, rel=5e-3)


# -- SPE9 ----------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def spe9():
    import anisph

    if not SPE9_CP.exists():
        pytest.skip(f"{SPE9_CP} is not here")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", AnisphWarning)  # the deck's keywords outside the grid
        return anisph.read_grid(SPE9_CP)


@pytest.mark.parametrize("wells", ["fixed", "peaceman"])
def test_spe9_conserves_and_is_bounded(spe9, wells):
    sol = anisph.reference.tpfa(spe9, wells=wells)
    rates = np.array(list(sol.well_rates.values()))
    assert sol.well_rates["INJE1"] > 0.0
    assert np.all(rates[1:] < 0.0)
    assert rates.sum() == pytest.approx(0.0, abs=1e-10 * rates[0])
    assert 0.0 <= sol.pressure.min() and sol.pressure.max() <= 1.0
    assert sol.info["residual"] < 1e-8


# -- errors --------------------------------------------------------------------------------------


def test_errors(box):
    grid, _ = box
    bare = dataclasses.replace(grid, wells={})
    with pytest.raises(ValueError, match="no well to solve for"):
        tpfa_cells(bare)
    with pytest.raises(ValueError, match="no well to solve for"):
        tpfa_cells(grid, {})
    with pytest.raises(TypeError, match="grid must be a CornerPointGrid"):
        tpfa_cells("grid")
    with pytest.raises(ValueError, match="wells must be None"):
        tpfa_cells(grid, "bhp")
    with pytest.raises(TypeError, match="wells must be None"):
        tpfa_cells(grid, ["INJ"])
    with pytest.raises(ValueError, match="'X' is not a well of the grid"):
        tpfa_cells(grid, {"X": "fixed"})
    with pytest.raises(ValueError, match=r"wells\['INJ'\] must be one of"):
        tpfa_cells(grid, {"INJ": "open"})
    with pytest.raises(ValueError, match="pressures: 'PROD' is not one of the wells"):
        tpfa_cells(grid, {"INJ": "fixed"}, {"PROD": 0.0})
    with pytest.raises(TypeError, match="pressures must be a mapping"):
        tpfa_cells(grid, "fixed", [1.0])
    with pytest.raises(TypeError, match=r"pressures\['INJ'\] must be a number"):
        tpfa_cells(grid, "fixed", {"INJ": "high"})
    with pytest.raises(TypeError, match=r"pressures\['INJ'\] must be a number"):
        tpfa_cells(grid, "fixed", {"INJ": True})
    with pytest.raises(ValueError, match=r"pressures\['INJ'\] must be finite"):
        tpfa_cells(grid, "fixed", {"INJ": np.nan})
    odd = dict(grid.wells) | {"OBS": dataclasses.replace(grid.wells["PROD"], name="OBS")}
    odd["OBS"] = dataclasses.replace(odd["OBS"], kind="observer", cells=np.array([50]))
    with pytest.raises(ValueError, match="of kind 'observer'"):
        tpfa_cells(dataclasses.replace(grid, wells=odd))
    shared = dict(grid.wells) | {"TWIN": dataclasses.replace(grid.wells["INJ"], name="TWIN")}
    with pytest.raises(ValueError, match="belongs to wells 'INJ' and 'TWIN'"):
        tpfa_cells(dataclasses.replace(grid, wells=shared))
    empty = dataclasses.replace(grid.wells["INJ"], cells=np.zeros(0, dtype=np.int64))
    with pytest.raises(ValueError, match="has no open connection"):
        tpfa_cells(dataclasses.replace(grid, wells={"INJ": empty}))
    outside = dataclasses.replace(grid.wells["INJ"], cells=np.array([120]))
    with pytest.raises(ValueError, match=r"cells: active cell indices must lie in 0..119"):
        tpfa_cells(dataclasses.replace(grid, wells={"INJ": outside}))
    with pytest.raises(ValueError, match=r"source must have shape \(120,\)"):
        tpfa_cells(grid, source=np.ones(3))
    with pytest.raises(ValueError, match="source must be finite"):
        tpfa_cells(grid, source=np.full(120, np.inf))
    with pytest.raises(ValueError, match="solver must be one of"):
        tpfa_cells(grid, solver="cg")
    with pytest.raises(ValueError, match="tol must lie in"):
        tpfa_cells(grid, tol=2.0)
    with pytest.raises(TypeError, match="darcy"):
        tpfa_cells(grid, darcy=None)
    loop = dataclasses.replace(grid.connections, b=grid.connections.a.copy())
    with pytest.raises(ValueError, match="joins cell 0 to itself"):
        tpfa_cells(dataclasses.replace(grid, connections=loop))


def test_amg_not_converging_raises_solver_error():
    perm = lognormal(40 * 40, 3.0, seed=2)
    grid = box_record((40, 40, 1), (1.0, 1.0, 1.0), perm, wells=[("I", "injector", [(1, 1, 1)])])
    with pytest.raises(SolverError, match="try solver='direct'"):
        tpfa_cells(grid, solver="amg", tol=1e-30)


def test_amg_agrees_with_direct(box):
    grid, _ = box
    direct = tpfa_cells(grid, "peaceman", solver="direct")
    amg = tpfa_cells(grid, "peaceman", solver="amg", tol=1e-12)
    assert amg.info["solver"] == "amg" and amg.info["iterations"] > 0
    np.testing.assert_allclose(amg.pressure, direct.pressure, atol=1e-9)
    assert isinstance(direct.matrix, sp.csr_matrix)


def test_rate_control_finds_the_bottom_hole_pressure_of_its_rate():
    """The reference at bottom-hole pressures, then with the injector's rate prescribed: the
    same pressure field, and the injector's bottom-hole pressure the one given before."""
    grid = anisph.read_grid(SPE9_CP) if SPE9_CP.is_file() else None
    if grid is None:
        pytest.skip(f"{SPE9_CP} is not here")
    first = tpfa_cells(grid, wells="peaceman", pressures={"INJE1": 3.0})
    q = first.well_rates["INJE1"]
    second = tpfa_cells(grid, wells="peaceman", rates={"INJE1": q})
    assert second.well_pressures["INJE1"] == pytest.approx(3.0, rel=1e-9)
    assert second.well_rates["INJE1"] == pytest.approx(q, rel=1e-9)
    np.testing.assert_allclose(second.pressure, first.pressure, rtol=1e-9, atol=1e-12)
    with pytest.raises(ValueError, match="is not a Peaceman well in use"):
        tpfa_cells(grid, wells="fixed", rates={"INJE1": q})
