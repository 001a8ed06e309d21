"""The spe10 case on the real SPE10 model 2 data: boundary conditions, conservation of the boundary
and well fluxes, the maximum principle with a monotone conservative scheme, the TPFA reference."""

from __future__ import annotations

import numpy as np
import pytest

import anisph
from anisph.cases import bounded_cases, exact_cases, get_case, grid_cases
from anisph.io.grids import SIDES


def test_spe10_is_a_grid_case_only():
    assert "spe10" in grid_cases()
    assert "spe10" not in exact_cases() and "spe10" not in bounded_cases()


def test_spe10_options_are_checked():
    with pytest.raises(ValueError, match="flow 'w' is unknown"):
        get_case("spe10", flow="w")
    with pytest.raises(ValueError, match="needs a 3D model"):
        get_case("spe10", layer=3, flow="z")
    with pytest.raises(ValueError, match="is not a file"):
        get_case("spe10", path="/nonexistent/spe_perm.dat").grid()


def test_layer_boundary_conditions(spe10_file):
    case = get_case("spe10", path=str(spe10_file), layer=50)
    cloud = case.cloud(cells=False)
    problem = case.problem(cloud)
    face = cloud.fields["face"]
    assert np.array_equal(problem.dirichlet_mask, (face == 0) | (face == 1))
    assert np.array_equal(problem.neumann_mask, cloud.boundary & ~problem.dirichlet_mask)
    low = face[problem.dirichlet_mask] == SIDES.index("x-")
    assert np.array_equal(problem.dirichlet_values, np.where(low, 1.0, 0.0))
    assert cloud.n == 60 * 220 + 2 * (60 + 220)
    # The default cloud carries the grid's cells and face particles on the Dirichlet sides only.
    default = case.cloud()
    assert default.cells is not None and default.n == 60 * 220 + 2 * 220
    assert not case.problem(default).neumann_mask.any()


@pytest.mark.parametrize("flow", ["x", "five-spot"])
def test_the_default_is_the_two_point_reference(flow, spe10_file):
    # auto takes voronoi on the grid's cells: the reference's matrix itself.
    case = get_case("spe10", path=str(spe10_file), layer=50, flow=flow)
    solution = anisph.solve(case.problem(), tol=1e-12)
    assert solution.info["scheme"] == "voronoi"
    cells = solution.cloud.fields["face"] == -1
    reference = case.reference(tol=1e-12).pressure.ravel()
    assert np.abs(solution.pressure[cells] - reference).max() < 1e-8


def _keff(case, solution):
    grid = case.grid()
    inflow = -solution.boundary_flux(solution.cloud.fields["face"] == 0)
    length, width = grid.extent
    return inflow * length / width


@pytest.mark.parametrize("layer", [1, 85])
def test_brookshaw_layer_is_conservative_and_monotone(layer, spe10_file):
    case = get_case("spe10", path=str(spe10_file), layer=layer)
    problem = case.problem(case.cloud(cells=False))
    solution = anisph.solve(
        problem, scheme="brookshaw", neumann_rows="conservative", solver="direct"
    )
    face = problem.cloud.fields["face"]
    inflow = solution.boundary_flux(face == 0)
    outflow = solution.boundary_flux(face == 1)
    assert inflow < 0 < outflow
    assert abs(inflow + outflow) <= 1e-10 * outflow
    assert solution.pressure.min() >= -1e-12 and solution.pressure.max() <= 1 + 1e-12
    reference = case.reference()
    assert reference.pressure.min() >= -1e-12
    # Wiener's bounds, from the data alone: the harmonic mean of kx (cells in series) <= k_eff <=
    # the arithmetic mean (in parallel), for the continuum and for every conservative scheme.
    kx = case.grid().permeability[:, 0]
    length, width = case.grid().extent
    for keff in (_keff(case, solution), -reference.boundary_flux("x-") * length / width):
        assert 1.0 / np.mean(1.0 / kx) < keff < np.mean(kx)


def test_five_spot_well_rates_sum_to_zero(spe10_file):
    case = get_case("spe10", path=str(spe10_file), layer=36, flow="five-spot")
    problem = case.problem(case.cloud(cells=False))
    solution = anisph.solve(
        problem, scheme="brookshaw", neumann_rows="conservative", solver="direct"
    )
    inj, prod = case.well_masks(problem.cloud)
    q_inj = solution.boundary_flux(inj)
    q_prod = solution.boundary_flux(prod)
    assert q_inj < 0 < q_prod
    # The sum is the solve's residual (contrast 1e7: the direct solve leaves ~3e-10 relative).
    assert abs(q_inj + q_prod) <= 1e-9 * q_prod
    assert solution.pressure.min() >= -1e-12 and solution.pressure.max() <= 1 + 1e-12
    rates = case.reference().well_rates
    total = sum(rates.values())
    assert abs(total) <= 1e-10 * max(abs(v) for v in rates.values())
