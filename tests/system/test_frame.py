"""Scaled clouds (theory §11): the kernels see r' = S^-1 r and solve() transforms the equation
exactly; outflows and the boundary fluxes they sum to; conservative Neumann rows."""

from __future__ import annotations

import numpy as np
import pytest

import anisph
from anisph.io.grids import CartesianGrid

SCALE = np.array([20.0, 10.0])


def _scaled_lattice(shape=(11, 9)):
    unit = anisph.lattice(shape)
    cloud = anisph.ParticleCloud(
        unit.points * SCALE,
        volumes=unit.volumes * SCALE.prod(),
        boundary=unit.boundary,
        normals=unit.normals,
        spacing=unit.spacing * np.sqrt(SCALE.prod()),
        scale=SCALE,
    )
    return unit, cloud


def test_reference_cloud_maps_points_volumes_and_normals():
    unit, cloud = _scaled_lattice()
    ref = cloud.reference()
    assert np.allclose(ref.points, unit.points)
    assert np.allclose(ref.volumes, unit.volumes)
    assert ref.spacing == pytest.approx(unit.spacing)
    faces = (np.abs(unit.normals) == 1.0).any(axis=1)
    assert np.allclose(ref.normals[faces], unit.normals[faces])
    assert cloud.reference() is ref
    # An oblique normal is a covector: along S n, normalised.
    n = np.array([[1.0, 1.0]]) / np.sqrt(2.0)
    tilted = anisph.ParticleCloud(
        [[0.0, 0.0]], volumes=[1.0], boundary=[True], normals=n, scale=SCALE
    )
    expected = n * SCALE / np.linalg.norm(n * SCALE)
    assert np.allclose(tilted.reference().normals, expected)


@pytest.mark.parametrize("scale", [[0.0, 1.0], [1.0], [np.inf, 1.0]])
def test_bad_scale_is_refused(scale):
    with pytest.raises(ValueError, match="scale must be"):
        anisph.ParticleCloud(np.random.default_rng(0).random((5, 2)), scale=scale)


def test_scaled_solve_equals_the_hand_transformed_problem():
    unit, cloud = _scaled_lattice()
    K = np.array([[3.0, 1.0], [1.0, 2.0]])

    def p(x):
        return np.sin(x[:, 0] / 20.0) + (x[:, 1] / 10.0) ** 2

    def g_scaled(x):
        # -div(K grad p) for p above, by hand.
        xi, eta = x[:, 0] / 20.0, x[:, 1] / 10.0
        return -(K[0, 0] * (-np.sin(xi)) / 400.0 + K[1, 1] * 2.0 / 100.0) + 0 * eta

    scaled = anisph.Problem(cloud, mobility=K, source=g_scaled, dirichlet=p)
    # By hand: r' = r / S, K' = S^-1 K S^-1, the same source and data.
    K_ref = K / np.outer(SCALE, SCALE)
    by_hand = anisph.Problem(
        unit, mobility=K_ref, source=lambda r: g_scaled(r * SCALE), dirichlet=lambda r: p(r * SCALE)
    )
    a = anisph.solve(scaled, solver="direct")
    b = anisph.solve(by_hand, solver="direct")
    # The points r / S differ from the unit lattice's by rounding, which the default scheme's
    # degree-4 fit amplifies by its condition number (about 1e5): agreement to 1e-11, not 1e-16.
    assert np.allclose(a.pressure, b.pressure, rtol=0, atol=1e-11)
    # u = S u'.
    assert np.allclose(a.flux, b.flux * SCALE, rtol=1e-11, atol=1e-14)
    assert a.info["scale"] == SCALE.tolist()
    F = a.flux_operator
    assert np.allclose((F @ a.pressure).reshape(-1, 2), a.flux, atol=1e-12)


def test_linear_pressure_and_its_flux_are_exact_on_scaled_cells():
    _, cloud = _scaled_lattice()
    K = np.array([[5.0, 0.0], [0.0, 0.5]])
    grad = np.array([0.01, -0.03])
    problem = anisph.Problem(cloud, mobility=K, dirichlet=lambda x: x @ grad)
    solution = anisph.solve(problem, scheme="lukyanov-vuik", solver="direct")
    assert np.allclose(solution.pressure, cloud.points @ grad, atol=1e-12)
    inner = ~cloud.boundary
    assert np.allclose(solution.flux[inner], -K @ grad, rtol=1e-9)


def _layer(shape=(24, 16), seed=2, sigma=2.0):
    rng = np.random.default_rng(seed)
    k = np.exp(rng.normal(0.0, sigma, int(np.prod(shape))))
    return CartesianGrid(shape, (20.0, 10.0), np.stack([k, k], axis=1))


def _pressure_drop(cloud):
    face = cloud.fields["face"]
    dirichlet = (face == 0) | (face == 1)
    return anisph.Problem(
        cloud,
        mobility=cloud.fields["permeability"],
        dirichlet=np.where(face[dirichlet] == 0, 1.0, 0.0),
        dirichlet_on=dirichlet,
        neumann=0.0,
        neumann_on=cloud.boundary & ~dirichlet,
    )


@pytest.mark.parametrize("jitter", [0.0, 0.3])
def test_brookshaw_with_conservative_rows_balances_the_boundary_fluxes(jitter):
    cloud = _layer().cloud(jitter=jitter)
    problem = _pressure_drop(cloud)
    solution = anisph.solve(
        problem, scheme="brookshaw", neumann_rows="conservative", solver="direct"
    )
    face = cloud.fields["face"]
    inflow = solution.boundary_flux(face == 0)
    outflow = solution.boundary_flux(lambda x: np.isclose(x[:, 0], 480.0) & cloud.boundary)
    assert inflow < 0 < outflow
    assert abs(inflow + outflow) <= 1e-10 * outflow
    assert abs(solution.boundary_flux("neumann")) <= 1e-10 * outflow
    assert np.abs(solution.outflow[problem.unknown_mask]).max() <= 1e-10 * outflow
    assert solution.pressure.min() >= -1e-12 and solution.pressure.max() <= 1 + 1e-12


def test_quadratic_neumann_rows_leak_through_no_flow_sides():
    """The reason for the conservative rows: flux-fit rows let the no-flow sides pass flux."""
    problem = _pressure_drop(_layer().cloud())
    solution = anisph.solve(problem, scheme="brookshaw", neumann_rows="quadratic", solver="direct")
    total = solution.boundary_flux(problem.cloud.fields["face"] == 1)
    assert abs(solution.boundary_flux("neumann")) > 1e-4 * total


def test_conservative_rows_pass_the_prescribed_flux_with_areas():
    grid = CartesianGrid((10, 8), (20.0, 10.0), np.ones(80))
    cloud = grid.cloud()
    face = cloud.fields["face"]
    dirichlet = face == 0
    problem = anisph.Problem(
        cloud,
        mobility=cloud.fields["permeability"],
        dirichlet=0.0,
        dirichlet_on=dirichlet,
        neumann=np.where(face[cloud.boundary & ~dirichlet] == 1, -0.25, 0.0),
        neumann_on=cloud.boundary & ~dirichlet,
    )
    solution = anisph.solve(
        problem, scheme="brookshaw", neumann_rows="conservative", solver="direct"
    )
    side = face == 1
    # q_N = -0.25 per unit area on the x+ side, 8 faces of 10 ft: 20 units flow in there.
    assert solution.boundary_flux(side) == pytest.approx(-0.25 * 80.0, rel=1e-10)
    assert solution.boundary_flux(dirichlet) == pytest.approx(0.25 * 80.0, rel=1e-10)


def test_conservative_rows_need_areas_for_nonzero_data():
    cloud = anisph.lattice((9, 9))
    problem = anisph.Problem(
        cloud,
        dirichlet=0.0,
        dirichlet_on=cloud.points[:, 0] == 0.0,
        neumann=1.0,
        neumann_on=cloud.boundary & (cloud.points[:, 0] > 0.0),
    )
    with pytest.raises(ValueError, match="field 'area'"):
        anisph.solve(problem, scheme="brookshaw", neumann_rows="conservative")


@pytest.mark.parametrize(
    "where, error, message",
    [
        ("wells", ValueError, "where must be"),
        (np.zeros(3, dtype=bool), ValueError, "mask must have shape"),
        (np.array([10_000]), ValueError, "indices must lie"),
        (np.array([0.5]), TypeError, "boolean mask or integer"),
    ],
)
def test_boundary_flux_refuses_bad_selections(where, error, message):
    cloud = anisph.lattice((5, 5))
    solution = anisph.solve(anisph.Problem(cloud, dirichlet=0.0, source=1.0), solver="direct")
    with pytest.raises(error, match=message):
        solution.boundary_flux(where)


def test_dirichlet_reactions_balance_the_source_for_brookshaw():
    cloud = anisph.jitter(anisph.lattice((15, 15)), 0.3)
    solution = anisph.solve(
        anisph.Problem(cloud, mobility=lambda x: 1.0 + x[:, 0], dirichlet=0.0, source=2.0),
        scheme="brookshaw",
        solver="direct",
    )
    produced = float((2.0 * cloud.volumes).sum())
    assert solution.boundary_flux("dirichlet") == pytest.approx(produced, rel=1e-10)


def test_boundary_flux_of_a_scheme_without_boundary_rows_is_refused():
    cloud = anisph.lattice((9, 9))
    solution = anisph.solve(
        anisph.Problem(cloud, dirichlet=0.0, source=1.0), scheme="mfdm", solver="direct"
    )
    assert np.isnan(solution.outflow[cloud.boundary]).all()
    with pytest.raises(ValueError, match="no row of its own"):
        solution.boundary_flux("dirichlet")
