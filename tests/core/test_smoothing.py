"""Smoothing lengths per particle (anisph.core.smoothing, Geometry(smoothing="variable")) and the
pairs of variable supports (anisph.core.neighbours.variable_pairs)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.spatial import cKDTree

import anisph
from anisph.analysis.convergence import fit_rate
from anisph.core.domains import Box
from anisph.core.kernels import get_kernel
from anisph.core.neighbours import variable_pairs
from anisph.core.smoothing import (
    GROWTH,
    RCOND_FIT,
    SPACING_NEIGHBOURS,
    check_smoothing,
    fit_rcond,
    resolve,
)
from anisph.core.sph import Geometry


def graded(s0: float, seed: int = 0) -> anisph.ParticleCloud:
    """The unit square at spacing s0 (1 + 9 x^2): 10 times coarser at x = 1 than at x = 0."""
    return anisph.fill(Box((0, 0), (1, 1)), lambda x: s0 * (1 + 9 * x[:, 0] ** 2), 0.3, seed)


def test_variable_pairs_are_those_of_a_brute_force_search():
    # Every ordered pair with r < (R_I + R_J) / 2, checked against all N^2 distances.
    rng = np.random.default_rng(0)
    pts = rng.random((800, 2))
    radii = 0.02 + 0.08 * pts[:, 0]
    pairs = variable_pairs(pts, radii)
    dist = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    expected = (dist < 0.5 * (radii[:, None] + radii[None])) & ~np.eye(len(pts), dtype=bool)
    found = np.zeros_like(expected)
    found[pairs.i, pairs.j] = True
    assert (found == expected).all()
    assert (np.diff(pairs.i) >= 0).all()
    assert np.allclose(pairs.r, dist[pairs.i, pairs.j])


def test_variable_pairs_refuse_bad_radii():
    with pytest.raises(ValueError, match="radii must be"):
        variable_pairs(np.zeros((3, 2)) + np.arange(3)[:, None], [1.0, -1.0, 1.0])


def test_equal_volumes_give_the_uniform_geometry():
    # Every particle's local spacing is dx when all volumes are dx^d: the variable geometry's
    # pairs and weights are the uniform one's.
    base = anisph.jitter(anisph.lattice((21, 21)), 0.3, seed=1)
    cloud = base.replace(volumes=np.full(base.n, base.spacing**2))
    uniform = Geometry(cloud, 2.0)
    variable = Geometry(cloud, 2.0, smoothing="variable")
    assert np.allclose(variable.h_particles, 2.0 * base.spacing, rtol=1e-12)
    assert len(variable.pairs) == len(uniform.pairs)

    def by_pair(geo):
        # The order of the pairs within a row is the search's own.
        return np.argsort(geo.pairs.i.astype(np.int64) * cloud.n + geo.pairs.j)

    np.testing.assert_allclose(
        variable.gradient_weights[by_pair(variable)],
        uniform.gradient_weights[by_pair(uniform)],
        atol=1e-9,
    )


def test_pair_kernels_are_symmetric_and_sums_exact_for_quadratics():
    cloud = graded(0.02)
    geo = Geometry(cloud, 2.0, smoothing="variable")
    pairs = geo.pairs
    key = pairs.i.astype(np.int64) * cloud.n + pairs.j
    order = np.argsort(key)
    back = order[np.searchsorted(key[order], pairs.j.astype(np.int64) * cloud.n + pairs.i)]
    np.testing.assert_array_equal(geo.w, geo.w[back])
    # The least-squares gradient is exact for quadratic p at every particle.
    x = cloud.points
    p = 1.0 + x[:, 0] - 2.0 * x[:, 1] + 3.0 * x[:, 0] ** 2 - x[:, 0] * x[:, 1]
    exact = np.column_stack([1.0 + 6.0 * x[:, 0] - x[:, 1], -2.0 - x[:, 0]])
    np.testing.assert_allclose(geo.gradient(p), exact, atol=1e-8)


def lengths(cloud, eta):
    """The variable lengths of a geometry of ``cloud`` at ``eta`` (grown where needed)."""
    return Geometry(cloud, eta, smoothing="variable").h_particles


def test_smoothing_lengths_follow_the_grading():
    cloud = graded(0.01)
    h = lengths(cloud, 2.0)
    x = cloud.points[:, 0]
    fine = np.median(h[(x < 0.1) & ~cloud.boundary])
    coarse = np.median(h[(x > 0.9) & ~cloud.boundary])
    # s0 (1 + 9 x^2): about 1.05 s0 near x = 0.05, 9.6 s0 near x = 0.95.
    assert 6.0 < coarse / fine < 12.0


def test_every_support_reaches_the_nearest_neighbours_even_at_small_eta():
    # eta s_I alone leaves a corner's quarter cell 4 neighbours at eta 1; the floor r_I / support
    # keeps SPACING_NEIGHBOURS - 1 of them within 2 h_I at any eta.
    cloud = graded(0.01)
    h = lengths(cloud, 0.5)
    d = np.linalg.norm(cloud.points[:, None, :] - cloud.points[None, :, :], axis=2)
    inside = (d <= 2.0 * h[:, None] * (1 + 1e-12)).sum(axis=1) - 1
    assert inside.min() >= SPACING_NEIGHBOURS[2] - 1


def test_auto_keeps_one_length_on_a_jittered_lattice_and_grades_a_graded_cloud():
    assert resolve("auto", anisph.jitter(anisph.lattice((31, 31)), 0.3), 2.0) == "uniform"
    assert resolve("auto", graded(0.01), 2.0) == "variable"
    assert resolve("uniform", graded(0.01), 2.0) == "uniform"
    with pytest.raises(ValueError, match="smoothing must be one of"):
        check_smoothing("adaptive")
    jittered = anisph.jitter(anisph.lattice((31, 31)), 0.3)
    auto = Geometry(jittered, 1.3, smoothing="auto")
    assert auto.smoothing == "uniform"
    assert len(auto.pairs) == len(Geometry(jittered, 1.3).pairs)


def test_graded_cloud_converges_where_one_length_fails():
    case = anisph.cases.get_case("seed")
    spacings, errors = [], []
    for s0 in (0.01, 0.005, 0.0025):
        cloud = graded(s0)
        problem = case.problem(cloud)
        with pytest.raises(ValueError, match="degenerate|singular"):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                anisph.solve(problem, scheme="full-moment", smoothing="uniform")
        solution = anisph.solve(problem, scheme="full-moment")
        assert solution.info["smoothing"] == "variable"
        spacings.append(cloud.spacing)
        errors.append(anisph.errors(solution)["e_p"])
    assert fit_rate(spacings, errors)[1] >= 1.5


def test_a_geometry_fixes_its_smoothing():
    cloud = graded(0.02)
    geo = Geometry(cloud, 2.0, smoothing="variable")
    problem = anisph.cases.get_case("seed").problem(cloud)
    with pytest.raises(ValueError, match="smoothing='uniform' conflicts with the geometry"):
        anisph.solve(problem, scheme="full-moment", geometry=geo, smoothing="uniform")


@pytest.mark.parametrize("eta", [None, 2.0])
def test_auto_solves_a_mildly_graded_cloud_at_each_schemes_eta(eta):
    # A square filled at spacing 0.01 (1 + x^2), 2:1: its widest interior spacing is about 1.9 dx,
    # where one length at full-moment's eta 1.3 leaves particles too few neighbours; "auto" must
    # take variable lengths there and may keep one at eta 2 (where one length works).
    cloud = anisph.fill(Box((0, 0), (1, 1)), lambda x: 0.01 * (1 + x[:, 0] ** 2), 0.3, 0)
    problem = anisph.cases.get_case("seed").problem(cloud)
    if eta is None:
        with pytest.raises(ValueError, match="degenerate|singular"):
            anisph.solve(problem, scheme="full-moment", smoothing="uniform")
    solution = anisph.solve(problem, scheme="full-moment", eta=eta)
    assert anisph.errors(solution)["e_p"] < 5e-3
    # The default (high-order, eta 1.7) solves it too, far more accurately.
    default = anisph.solve(problem)
    assert default.info["scheme"] == "high-order"
    assert anisph.errors(default)["e_p"] < 1e-4


SPE9_LAYERS = (20, 15, 26, 15, 16, 14, 8, 8, 18, 12, 19, 18, 20, 50, 100)
"""SPE9's layer thicknesses, ft."""


def layers(nx: int, aspect: float = 10.0, cycle: tuple[float, ...] = SPE9_LAYERS):
    """Cell centres of nx columns by layers aspect times thinner (on average) than the columns
    are wide, the thicknesses cycling through ``cycle``, with particles on the boundary of the
    unit square: the nearest neighbours of a particle all lie in its column."""
    t = np.resize(np.asarray(cycle, dtype=float), int(round(aspect * nx)))
    y = np.concatenate([[0.0], np.cumsum(t / t.sum())])
    yc = np.concatenate([[0.0], 0.5 * (y[:-1] + y[1:]), [1.0]])
    xc = np.concatenate([[0.0], (np.arange(nx) + 0.5) / nx, [1.0]])

    def dual(c):
        return np.diff(np.concatenate([[c[0]], 0.5 * (c[1:] + c[:-1]), [c[-1]]]))

    x, y = (a.ravel() for a in np.meshgrid(xc, yc, indexing="ij"))
    volumes = np.outer(dual(xc), dual(yc)).ravel()
    keep = volumes > 0
    boundary = (x == 0) | (x == 1) | (y == 0) | (y == 1)
    return anisph.ParticleCloud(
        np.column_stack([x, y])[keep], volumes=volumes[keep], boundary=boundary[keep]
    )


def test_lengths_grow_until_no_fit_is_degenerate():
    # 10:1 layers: the spacing and the floor reach only the particle's own column, where the
    # quadratic fit has no x^2 or xy term; those lengths grow by GROWTH until every fit is
    # well posed.
    cloud = layers(8)
    kernel = get_kernel("cubic", 2)
    distance, nearest = cKDTree(cloud.points).query(cloud.points, k=SPACING_NEIGHBOURS[2])
    spacing = np.sqrt(cloud.volumes[nearest].mean(axis=1))
    start = np.maximum(1.3 * spacing, distance[:, -1] / kernel.support)
    degenerate = fit_rcond(cloud, start, kernel, np.arange(cloud.n)) < RCOND_FIT
    assert degenerate.mean() > 0.5
    h = lengths(cloud, 1.3)
    assert (fit_rcond(cloud, h, kernel, np.arange(cloud.n)) >= RCOND_FIT).all()
    steps = np.log(h / start) / np.log(GROWTH)
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)
    # Only a degenerate fit grows its length (a neighbour's growth may also mend one).
    assert (steps[~degenerate] == 0).all()
    assert (steps[degenerate] >= 1).mean() > 0.9


def test_auto_takes_variable_lengths_where_one_length_leaves_fits_degenerate():
    cloud = layers(8, cycle=(1.0,))
    with pytest.raises(ValueError, match="degenerate neighbours.*smoothing='variable'"):
        Geometry(cloud, 1.3).gradient_weights  # noqa: B018
    geo = Geometry(cloud, 1.3, smoothing="auto")
    # The cheap rule (the widest spacing) keeps one length; the pairs say otherwise.
    assert resolve("auto", cloud, 1.3) == "uniform"
    assert geo.smoothing == "variable"
    assert geo.h_particles is not None and geo.h == geo.h_particles.max()
    x = cloud.points
    p = 1.0 + x[:, 0] - 2.0 * x[:, 1] + 3.0 * x[:, 0] ** 2 - x[:, 0] * x[:, 1]
    exact = np.column_stack([1.0 + 6.0 * x[:, 0] - x[:, 1], -2.0 - x[:, 0]])
    np.testing.assert_allclose(geo.gradient(p), exact, atol=1e-7)


@pytest.mark.parametrize(
    "scheme, columns",
    [
        ("full-moment", (8, 16, 32)),
        pytest.param("lukyanov-vuik", (16, 32, 64), marks=pytest.mark.slow),
        pytest.param("mfdm", (16, 32, 64), marks=pytest.mark.slow),
    ],
)
def test_layered_anisotropic_cloud_converges_at_second_order(scheme, columns):
    # Issue 26: cells 10:1 in plan against thickness, layer thicknesses varying 1:12 as in
    # SPE9, the seed problem, each consistent scheme on its default lengths. lukyanov-vuik's and
    # mfdm's errors settle into their rate from 16 columns on (benchmarks/README.md).
    case = anisph.cases.get_case("seed")
    spacings, errors = [], []
    for nx in columns:
        solution = anisph.solve(case.problem(layers(nx)), scheme=scheme, solver="direct")
        assert solution.info["smoothing"] == "variable"
        spacings.append(1.0 / nx)
        errors.append(anisph.errors(solution)["e_p"])
    assert fit_rate(spacings, errors)[1] >= 1.8


def test_variable_pairs_of_alike_radii_are_those_of_a_brute_force_search():
    # Radii within 10 %: the pairs come from one search at the largest radius, filtered.
    rng = np.random.default_rng(1)
    pts = rng.random((700, 3))
    radii = 0.15 * (1 + 0.1 * rng.random(len(pts)))
    pairs = variable_pairs(pts, radii)
    dist = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    expected = (dist < 0.5 * (radii[:, None] + radii[None])) & ~np.eye(len(pts), dtype=bool)
    found = np.zeros_like(expected)
    found[pairs.i, pairs.j] = True
    assert (found == expected).all() and len(pairs) == expected.sum()
    assert (np.diff(pairs.i) >= 0).all()


@pytest.mark.parametrize("scheme", ["full-moment", "lukyanov-vuik", "mfdm"])
def test_a_four_to_one_graded_cloud_converges_at_second_order(scheme):
    # Issue 26: the spacing grows smoothly from s0 to 4 s0 across the unit square, the seed
    # problem, variable lengths named (auto's choice may differ between the levels of a study
    # near its threshold: benchmarks/README.md).
    case = anisph.cases.get_case("seed")
    spacings, errors = [], []
    for s0 in (0.02, 0.01, 0.005):
        cloud = anisph.fill(Box((0, 0), (1, 1)), lambda x, s0=s0: s0 * (1 + 3 * x[:, 0]), 0.3, 0)
        solution = anisph.solve(case.problem(cloud), scheme=scheme, smoothing="variable")
        spacings.append(s0)
        errors.append(anisph.errors(solution)["e_p"])
    assert fit_rate(spacings, errors)[1] >= 1.8


@pytest.mark.parametrize("spread", [0.1, 5.0])
def test_variable_pairs_refuse_coinciding_points(spread):
    # Both searches (radii alike, and one ball per particle) name the pair.
    pts = np.vstack([np.random.default_rng(2).random((50, 2)), [[0.5, 0.5], [0.5, 0.5]]])
    radii = 0.3 * (1 + spread * pts[:, 0])
    with pytest.raises(ValueError, match="particles 50 and 51 coincide"):
        variable_pairs(pts, radii)
