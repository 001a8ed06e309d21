"""The jump fit of the voronoi scheme (theory §12.4): exact for piecewise-linear pressures across
oblique jumps, second order with a source, still conservative and monotone, and its least-change
problem on hand-solved cases."""

from __future__ import annotations

import numpy as np
import pytest

import anisph
from anisph import Problem
from anisph.analysis.convergence import convergence_study, level_cloud
from anisph.cases import get_case
from anisph.cases.layered import LayeredCase
from anisph.core.cloud import jitter, lattice
from anisph.core.sph import Geometry
from anisph.operators import jump_fit, voronoi
from anisph.operators.jump_fit import FLOOR, FitProblem, solve_fit


@pytest.mark.parametrize("n", [16, 33])
def test_a_jittered_layered_medium_is_exact_at_a_contrast_of_a_million(n):
    # The jumps cut the jittered cells obliquely; the pressure is linear on each side.
    case = get_case("layered", mobilities=(1.0, 1e4, 0.01))
    cloud = level_cloud(case, n, "high")
    solution = anisph.solve(case.problem(cloud), scheme="voronoi", tol=1e-12)
    report = solution.info["voronoi"]["jump_fit"]
    assert report["rows"] > 0 and report["first_order"] == 0
    assert np.abs(solution.pressure - case.pressure(cloud.points)).max() <= 1e-7
    exact = case.flux(cloud.points)
    assert np.abs(solution.flux - exact).max() <= 1e-6 * np.abs(exact).max()


def test_without_the_fit_the_same_medium_is_not_exact():
    case = get_case("layered")
    cloud = level_cloud(case, 32, "high")
    fitted = anisph.solve(case.problem(cloud), scheme="voronoi")
    series = anisph.solve(case.problem(cloud), scheme="voronoi", jump_fit=False)
    exact = case.pressure(cloud.points)
    assert np.abs(fitted.pressure - exact).max() <= 1e-9
    assert np.abs(series.pressure - exact).max() >= 1e-3
    assert series.info["voronoi"]["jump_fit"] is None


def test_second_order_across_oblique_jumps_with_a_source():
    # p = p0 - q Phi(x) + c y + 2 Psi(x): curved in x, source -2.
    case = LayeredCase(a=2.0)
    fitted = convergence_study(case, scheme="voronoi", distribution="high", levels=(16, 32, 64))
    series = convergence_study(
        case, scheme="voronoi", distribution="high", levels=(16, 32, 64), jump_fit=False
    )
    assert fitted.rates["p"] >= 1.8
    assert fitted.rates["u"] >= 1.2
    assert series.rates["u"] <= 0.8
    assert fitted.errors[-1].e_p <= 0.1 * series.errors[-1].e_p


def test_a_disc_inclusion_converges_with_a_smaller_error_than_the_series_scheme():
    # A curved jump (contrast 10) with p curved along it and a source: both second order, the
    # fit with the smaller error once the cloud resolves the circle.
    case = get_case("inclusion")
    levels = (20, 40, 80)
    fitted = convergence_study(case, scheme="voronoi", distribution="high", levels=levels)
    series = convergence_study(
        case, scheme="voronoi", distribution="high", levels=levels, jump_fit=False
    )
    assert fitted.rates["p"] >= 1.9 and series.rates["p"] >= 1.9
    assert fitted.errors[-1].e_p <= 0.5 * series.errors[-1].e_p


def _inclusion(n):
    # A disc of mobility 1e3 in a unit background: a curved jump; p = x on the boundary, g = 0.
    cloud = jitter(lattice((n, n)), 0.3, seed=5)

    def mobility(points):
        inside = np.hypot(points[:, 0] - 0.45, points[:, 1] - 0.55) < 0.3
        return np.where(inside, 1e3, 1.0)[:, None, None] * np.eye(2)

    return Problem(cloud, mobility, 0.0, dirichlet=lambda p: p[:, 0])


def test_a_curved_jump_stays_conservative_and_monotone():
    solution = anisph.solve(_inclusion(41), scheme="voronoi", solver="direct")
    report = solution.info["voronoi"]["jump_fit"]
    assert report["rows"] > 0 and report["changed"] > 0
    assert anisph.monotonicity.certificate(solution.matrix).is_m_matrix
    p = solution.pressure
    assert p.min() >= -1e-12 and p.max() <= 1 + 1e-12
    # Antisymmetric pair fluxes: what enters through x = 0 leaves through the rest.
    assert abs(solution.boundary_flux("boundary")) <= 1e-10 * abs(
        solution.boundary_flux(solution.problem.cloud.points[:, 0] < 1e-9)
    )


def test_the_fitted_transmissibilities_are_symmetric_and_positive():
    problem = _inclusion(25)
    built = voronoi.SCHEME.assemble(
        Geometry(problem.cloud), problem.mobility, voronoi.VoronoiOptions()
    )
    VL = built.volumes[:, None] * built.matrix.toarray()
    np.testing.assert_allclose(VL, VL.T, atol=1e-12 * np.abs(VL).max())
    off = VL - np.diag(np.diag(VL))
    assert off.min() >= 0.0
    np.testing.assert_allclose(VL.sum(axis=1), 0.0, atol=1e-10 * np.abs(VL).max())


def _problem(t0, vals, rhs, cols, keys):
    n_eq = len(rhs)
    return FitProblem(
        keys=np.asarray(keys, dtype=np.int64),
        t0=np.asarray(t0, dtype=np.float64),
        rows=np.arange(n_eq, dtype=np.int64).repeat([len(c) for c in cols]),
        cols=np.concatenate([np.asarray(c, dtype=np.int64) for c in cols]),
        vals=np.concatenate([np.asarray(v, dtype=np.float64) for v in vals]),
        equations=np.arange(n_eq, dtype=np.int64),
        rhs=np.asarray(rhs, dtype=np.float64),
        scale=np.ones(n_eq),
        dim=1,
    )


def test_the_least_change_is_the_least_norm_solution():
    # One equation T_1 - T_2 = 0 with T0 = (1, 2): T_P = T0_P (1 + x_P), x_1 - 2 x_2 = 1, least
    # norm x = (1, -2) / 5, so T = (1.2, 1.2).
    problem = _problem([1.0, 2.0], [[1.0, -1.0]], [0.0], [[0, 1]], [[0, 1], [0, 2]])
    t, equations, residual, kept = solve_fit(problem)
    np.testing.assert_allclose(t, [1.2, 1.2], rtol=1e-10)
    assert kept.all() and residual.max() <= 1e-12
    np.testing.assert_array_equal(equations, [0])


def test_an_equation_that_needs_a_vanishing_transmissibility_is_dropped():
    # T_1 = 0 is below the floor: the row keeps T0; the other row (T_2 = 3 T0_2) is kept.
    problem = _problem([1.0, 1.0], [[1.0], [1.0]], [0.0, 3.0], [[0], [1]], [[0, 1], [2, 3]])
    t, equations, residual, kept = solve_fit(problem)
    np.testing.assert_array_equal(kept, [False, True])
    assert t[0] == 1.0
    assert t[1] == pytest.approx(3.0, rel=1e-10)
    assert FLOOR > 0


def test_jump_fit_must_be_a_bool():
    problem = _inclusion(9)
    with pytest.raises(TypeError, match="jump_fit must be True or False"):
        anisph.solve(problem, scheme="voronoi", jump_fit="yes")


def test_a_jump_the_fit_cannot_describe_keeps_the_series_transmissibilities(monkeypatch):
    # No normal trusted (a spread larger than any cloud): every row with a jump keeps T0.
    monkeypatch.setattr(jump_fit, "SPREAD", 1e9)
    problem = _inclusion(17)
    info: dict = {}
    fitted = anisph.operators.assemble("voronoi", problem.cloud, problem.mobility, info=info)
    report = info["voronoi"]["jump_fit"]
    series = anisph.operators.assemble("voronoi", problem.cloud, problem.mobility, jump_fit=False)
    assert report["rows"] == 0 and report["first_order"] > 0
    np.testing.assert_allclose(fitted.toarray(), series.toarray(), rtol=0, atol=0)
