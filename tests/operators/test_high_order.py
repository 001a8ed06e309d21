"""The high-order scheme (theory §5.6): exact for polynomials of its degree, fourth order on smooth
media (box, disc, graded cloud, 3D), its own flux, the lowered rows and its errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

import anisph
from anisph.cases import get_case
from anisph.core.domains import Box, disc
from anisph.core.sph import Geometry
from anisph.operators import assemble
from anisph.operators.high_order import ETA, FitFlux, HighOrderOptions


def fit_rate(spacings, errors) -> float:
    return float(np.polyfit(np.log(spacings), np.log(errors), 1)[0])


def full_tensor(dim: int) -> np.ndarray:
    if dim == 2:
        return np.array([[1.5, 0.5], [0.5, 1.5]])
    a = np.array([[2.0, 0.4, -0.3], [0.4, 1.2, 0.2], [-0.3, 0.2, 0.8]])
    return a


def polynomial(dim: int, degree: int, seed: int):
    """A random polynomial of ``degree`` and its Hessian, as callables of the points."""
    rng = np.random.default_rng(seed)
    powers = [e for e in np.ndindex(*(degree + 1,) * dim) if sum(e) <= degree]
    coeff = rng.normal(size=len(powers))

    def value(x):
        return sum(c * np.prod(x ** np.array(e), axis=1) for c, e in zip(coeff, powers))

    def derivative(x, e, a):
        if e[a] == 0:
            return np.zeros(len(x)), e
        lower = list(e)
        lower[a] -= 1
        return e[a] * np.prod(x ** np.array(lower), axis=1), tuple(lower)

    def grad_hess(x):
        g = np.zeros((len(x), dim))
        hh = np.zeros((len(x), dim, dim))
        for c, e in zip(coeff, powers):
            for a in range(dim):
                da, ea = derivative(x, e, a)
                g[:, a] += c * da
                if e[a] == 0:
                    continue
                for b in range(dim):
                    if ea[b] == 0:
                        continue
                    lower = list(ea)
                    lower[b] -= 1
                    hh[:, a, b] += c * e[a] * ea[b] * np.prod(x ** np.array(lower), axis=1)
        return g, hh

    return value, grad_hess


def inner_rows(geometry: Geometry) -> np.ndarray:
    """Interior particles whose whole support lies inside the unit box."""
    pts = geometry.cloud.points
    dist = np.minimum(pts, 1.0 - pts).min(axis=1)
    return geometry.cloud.interior & (dist >= geometry.kernel.support * geometry.h)


def residual(matrix, p, target, rows) -> float:
    scale = abs(matrix) @ np.abs(p)
    return float((np.abs(matrix @ p - target)[rows] / scale[rows]).max())


@pytest.mark.parametrize(("dim", "n"), [(2, 21), (3, 11)])
def test_exact_for_quartics_with_a_constant_full_tensor(dim, n):
    cloud = anisph.jitter(anisph.lattice((n,) * dim), 0.3, seed=1)
    geometry = Geometry(cloud, ETA)
    tensor = full_tensor(dim)
    value, grad_hess = polynomial(dim, 4, seed=dim)
    p = value(cloud.points)
    _, hess = grad_hess(cloud.points)
    target = np.einsum("ab,nab->n", tensor, hess)
    rows = inner_rows(geometry)
    assert rows.sum() >= 8
    quartic = assemble("high-order", geometry, tensor)
    assert residual(quartic, p, target, rows) < 1e-9
    # One degree lower is consistent but not exact for a quartic: the check can fail.
    cubic = assemble("high-order", geometry, tensor, degree=3)
    assert residual(cubic, p, target, rows) > 1e-6


def test_exact_for_cubics_with_a_linear_tensor_field():
    # div(M grad p) = M : grad grad p + (div M) . grad p; the fit's gradient of a linear M is exact.
    cloud = anisph.jitter(anisph.lattice((21, 21)), 0.3, seed=5)
    geometry = Geometry(cloud, ETA)

    def field(x):
        m = np.empty((len(x), 2, 2))
        m[:, 0, 0] = 2.0 + x[:, 0]
        m[:, 1, 1] = 1.5 + 0.5 * x[:, 0] - 0.3 * x[:, 1]
        m[:, 0, 1] = m[:, 1, 0] = 0.3 * x[:, 1]
        return m

    value, grad_hess = polynomial(2, 3, seed=11)
    pts = cloud.points
    grad, hess = grad_hess(pts)
    # (div M)_b = d_x M_xb + d_y M_yb: (1 + 0.3, 0 - 0.3).
    div_m = np.broadcast_to([1.3, -0.3], (len(pts), 2))
    target = np.einsum("nab,nab->n", field(pts), hess) + np.einsum("na,na->n", div_m, grad)
    info: dict = {}
    matrix = assemble("high-order", geometry, anisph.TensorField.from_callable(field), info=info)
    assert info["divergence_term"] is True
    assert residual(matrix, value(pts), target, inner_rows(geometry)) < 1e-9


def test_fourth_order_on_the_seed_problem_with_its_own_flux():
    case = get_case("seed", tensor="N")
    spacings, e_p, e_u = [], [], []
    for n in (16, 32, 64):
        cloud = anisph.jitter(anisph.lattice((n + 1, n + 1)), 0.3, seed=2)
        solution = anisph.solve(case.problem(cloud))
        assert solution.info["scheme"] == "high-order"
        assert solution.info["flux_method"] == "pairs"
        errors = anisph.errors(solution)
        spacings.append(cloud.spacing)
        e_p.append(errors["e_p"])
        e_u.append(errors["e_u"])
    assert fit_rate(spacings, e_p) >= 3.5
    assert fit_rate(spacings, e_u) >= 3.5


def test_fourth_order_on_a_filled_disc():
    # Not a box: boundary particles on the circle, the supports cut by it.
    case = get_case("seed", tensor="N")
    spacings, e_p, e_u = [], [], []
    for dx in (1 / 16, 1 / 32, 1 / 64):
        solution = anisph.solve(case.problem(anisph.fill(disc((0.5, 0.5), 0.5), dx, 0.3, 1)))
        assert solution.info["scheme"] == "high-order"
        errors = anisph.errors(solution)
        spacings.append(dx)
        e_p.append(errors["e_p"])
        e_u.append(errors["e_u"])
    assert fit_rate(spacings, e_p) >= 3.2
    assert fit_rate(spacings, e_u) >= 3.5


def test_converges_on_a_graded_cloud_with_variable_lengths():
    # Spacing from s0 to 4 s0 across the square: "auto" takes a length per particle.
    case = get_case("seed", tensor="N")
    spacings, e_p = [], []
    for s0 in (0.04, 0.02, 0.01):
        cloud = anisph.fill(
            Box((0, 0), (1, 1)), lambda x, s0=s0: s0 * (1 + 3 * x[:, 0] ** 2), 0.3, 0
        )
        solution = anisph.solve(case.problem(cloud))
        assert solution.info["smoothing"] == "variable"
        spacings.append(s0)
        e_p.append(anisph.errors(solution)["e_p"])
    assert fit_rate(spacings, e_p) >= 2.4
    assert e_p[-1] < 5e-5


def test_fourth_order_in_3d_by_name():
    case = get_case("seed-3d", tensor="N")
    spacings, e_p = [], []
    for n in (8, 12, 16):
        cloud = anisph.jitter(anisph.lattice((n + 1,) * 3), 0.3, seed=2)
        solution = anisph.solve(case.problem(cloud), scheme="high-order")
        spacings.append(cloud.spacing)
        e_p.append(anisph.errors(solution)["e_p"])
    assert fit_rate(spacings, e_p) >= 3.5


def test_corners_take_a_lower_degree_and_are_counted():
    cloud = anisph.lattice((21, 21))
    info: dict = {}
    assemble("high-order", cloud, 1.0, info=info)
    # The four corners see a quarter of a support: too few neighbours for 14 unknowns.
    assert info["degree"] == 4 and info["lowered"] >= 4 and info["lowered_interior"] == 0
    assert info["unfitted"] == 0


def test_flux_operator_applies_its_matrix():
    cloud = anisph.jitter(anisph.lattice((15, 15)), 0.3, seed=3)
    solution = anisph.solve(get_case("seed", tensor="N").problem(cloud))
    F = solution.flux_operator
    np.testing.assert_allclose((F @ solution.pressure).reshape(-1, 2), solution.flux, atol=1e-12)
    built = anisph.operators.get_scheme("high-order").assemble(
        Geometry(cloud, ETA), anisph.TensorField.coerce(full_tensor(2)), HighOrderOptions()
    )
    assert isinstance(built.pair_flux, FitFlux)
    p = np.random.default_rng(0).random(cloud.n)
    np.testing.assert_allclose(built.pair_flux @ p, built.pair_flux.tocsr() @ p, atol=1e-12)


def test_an_interior_particle_without_a_fit_is_refused():
    # Interior particles on one line: no quadratic in two variables fits their neighbours.
    x = np.linspace(0.0, 1.0, 21)
    pts = np.stack([x, np.full_like(x, 0.5)], axis=1)
    boundary = np.zeros(len(x), dtype=bool)
    boundary[[0, -1]] = True
    cloud = anisph.ParticleCloud(pts, volumes=np.full(len(x), 0.05), boundary=boundary)
    with pytest.raises(ValueError, match="even at degree 2"):
        anisph.operators.get_scheme("high-order").assemble(
            Geometry(cloud, ETA, smoothing="uniform", gradient="sph"),
            anisph.TensorField.coerce(np.eye(2)),
            HighOrderOptions(),
        )


@pytest.mark.parametrize(
    ("degree", "error"), [(7, ValueError), (1, ValueError), (4.0, TypeError), (True, TypeError)]
)
def test_bad_degree_is_refused(degree, error):
    with pytest.raises(error, match="degree"):
        HighOrderOptions(degree=degree)


def test_strong_smooth_anisotropy_converges():
    # Within auto's range for smooth media (cond up to 10; here 8) the scheme stays stable and
    # fourth order.
    rotation = np.array([[math.cos(0.5), -math.sin(0.5)], [math.sin(0.5), math.cos(0.5)]])
    tensor = rotation @ np.diag([8.0, 1.0]) @ rotation.T
    value, grad_hess = polynomial(2, 6, seed=4)

    def source(x):
        return -np.einsum("ab,nab->n", tensor, grad_hess(x)[1])

    spacings, e_p = [], []
    for n in (16, 32, 64):
        cloud = anisph.jitter(anisph.lattice((n + 1, n + 1)), 0.3, seed=1)
        problem = anisph.Problem(
            cloud, tensor, source=source, dirichlet=value, exact_pressure=value
        )
        solution = anisph.solve(problem)
        assert solution.info["scheme"] == "high-order"
        spacings.append(cloud.spacing)
        e_p.append(anisph.errors(solution)["e_p"])
    assert fit_rate(spacings, e_p) >= 3.5
