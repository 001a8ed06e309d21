"""The Voronoi two-point scheme (theory §12): conservative, monotone, exact where it should be,
TPFA on grid clouds, second order on constant tensors, and its error paths."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import anisph
from anisph import CartesianGrid, Problem
from anisph.analysis.convergence import convergence_study, level_cloud
from anisph.cases import get_case
from anisph.core.cloud import ParticleCloud, jitter, lattice
from anisph.core.exceptions import AnisphWarning
from anisph.core.sph import Geometry
from anisph.core.tensors import TensorField
from anisph.operators import assemble, voronoi
from anisph.operators.auto import choose

K = np.array([[1.5, 0.5], [0.5, 1.5]])


def _cloud(n: int, amplitude: float, dim: int = 2) -> ParticleCloud:
    cloud = lattice((n,) * dim)
    return jitter(cloud, amplitude, seed=3) if amplitude else cloud


@pytest.mark.parametrize("amplitude", [0.0, 0.3])
def test_rows_are_exact_for_linear_pressure_with_a_constant_anisotropic_tensor(amplitude):
    cloud = _cloud(17, amplitude)
    L = assemble("voronoi", cloud, K)
    p = cloud.points @ np.array([0.7, -1.3]) + 0.2
    scale = np.abs(L).max() * np.abs(p).max()
    assert np.abs(L @ p)[cloud.interior].max() <= 1e-11 * scale


@pytest.mark.parametrize("amplitude", [0.0, 0.3])
def test_the_operator_is_conservative_and_monotone(amplitude):
    cloud = _cloud(15, amplitude)
    m = 1.0 + 1e4 * (cloud.points[:, 0] > 0.5)
    built = voronoi.SCHEME.assemble(Geometry(cloud), TensorField(m), voronoi.VoronoiOptions())
    L, vol = built.matrix.toarray(), built.volumes
    VL = vol[:, None] * L
    np.testing.assert_allclose(VL, VL.T, atol=1e-12 * np.abs(VL).max())
    off = L - np.diag(np.diag(L))
    assert off.min() >= 0.0
    np.testing.assert_allclose(L.sum(axis=1), 0.0, atol=1e-12 * np.abs(L).max())
    # The clipped cells tile the box.
    assert vol.sum() == pytest.approx(1.0, rel=1e-12)


def _grid(shape, seed=0):
    rng = np.random.default_rng(seed)
    n = int(np.prod(shape))
    kx = np.exp(rng.normal(0.0, 3.0, n))
    ky = kx * np.exp(rng.normal(0.0, 1.0, n))
    perm = np.stack([kx, ky, 0.1 * kx][: len(shape)], axis=1)
    return CartesianGrid(shape, (20.0, 10.0, 2.0)[: len(shape)], perm)


@pytest.mark.parametrize("shape", [(12, 9), (6, 5, 4)])
def test_on_a_grid_lattice_the_cell_transmissibilities_are_tpfa(shape):
    grid = _grid(shape)
    cloud = grid.cloud(faces="all")
    field = anisph.TensorField.per_particle(cloud.fields["permeability"])
    built = voronoi.SCHEME.assemble(Geometry(cloud), field, voronoi.VoronoiOptions())
    L = built.matrix
    cells = np.flatnonzero(cloud.fields["face"] == -1)
    index = grid.cell_indices()[cloud.fields["cell"][cells]]
    k = cloud.fields["permeability"][cells]
    size = np.asarray(grid.cell_size, dtype=float)
    by_cell = {tuple(c): i for c, i in zip(index.tolist(), cells.tolist(), strict=True)}
    k_of = dict(zip(cells.tolist(), k, strict=True))
    checked = 0
    for c, i in by_cell.items():
        # Cells on a side give a quarter of their width to the face particles' strip.
        if min(c) == 0 or any(ci == n - 1 for ci, n in zip(c, shape, strict=True)):
            continue
        for axis in range(len(shape)):
            nb = list(c)
            nb[axis] += 1
            j = by_cell.get(tuple(nb))
            if j is None or nb[axis] == shape[axis] - 1:
                continue
            area = np.prod(np.delete(size, axis))
            ki, kj = k_of[i][axis, axis], k_of[j][axis, axis]
            expected = area / (0.5 * size[axis] / ki + 0.5 * size[axis] / kj)
            assert built.volumes[i] * L[i, j] == pytest.approx(expected, rel=1e-5)
            checked += 1
    assert checked > 0


def test_on_a_grid_cloud_it_agrees_with_tpfa_and_balances(spe10_file):
    case = get_case("spe10", path=str(spe10_file), layer=50)
    cloud = case.cloud()
    solution = anisph.solve(case.problem(cloud), scheme="voronoi")
    reference = case.reference()
    cells = cloud.fields["face"] == -1
    p, q = solution.pressure[cells], reference.pressure
    assert np.sqrt(np.sum((p - q) ** 2) / np.sum(q**2)) <= 1e-3
    face = cloud.fields["face"]
    inflow = -solution.boundary_flux(face == 0)
    assert inflow == pytest.approx(-reference.boundary_flux("x-"), rel=1e-2)
    assert solution.boundary_flux(face == 1) == pytest.approx(inflow, rel=1e-9)


def test_series_flow_through_layers_is_exact_on_the_lattice():
    case = get_case("layered", mobilities=(1.0, 1e4, 0.01))
    cloud = level_cloud(case, 16)
    solution = anisph.solve(case.problem(cloud), scheme="voronoi", tol=1e-12)
    assert np.abs(solution.pressure - case.pressure(cloud.points)).max() <= 1e-8
    exact = case.flux(cloud.points)
    assert np.abs(solution.flux - exact)[cloud.interior].max() <= 1e-8 * np.abs(exact).max()


@pytest.mark.parametrize(
    ("distribution", "alpha_p", "alpha_u"), [("uniform", 1.9, 1.8), ("high", 1.8, 1.8)]
)
def test_second_order_pressure_for_a_constant_tensor(distribution, alpha_p, alpha_u):
    result = convergence_study(
        "seed", scheme="voronoi", distribution=distribution, levels=(16, 32, 64)
    )
    assert result.rates["p"] >= alpha_p
    assert result.rates["u"] >= alpha_u


def test_without_the_jump_fit_a_jittered_layered_medium_stays_in_bounds_and_converges():
    # The series transmissibilities alone (tests/operators/test_jump_fit.py: with the fit).
    case = get_case("layered")
    result = convergence_study(
        case, scheme="voronoi", distribution="high", levels=(16, 32, 64), jump_fit=False
    )
    assert result.rates["p"] >= 1.0
    for n in (16, 32):
        solution = anisph.solve(
            case.problem(level_cloud(case, n, "high")), scheme="voronoi", jump_fit=False
        )
        exact = case.pressure(solution.problem.cloud.points)
        assert solution.pressure.min() >= exact.min() - 1e-12
        assert solution.pressure.max() <= exact.max() + 1e-12


@pytest.mark.parametrize(
    ("amplitude", "tensor"),
    [(0.0, np.diag([2.0, 1.0, 0.5])), (0.1, np.diag([2.0, 1.0, 0.5])), (0.25, np.eye(3))],
)
def test_three_dimensional_rows_are_exact_for_linear_pressure(amplitude, tensor):
    # 1e-6: the joggle that breaks the lattice's co-sphericity (voronoi.JOGGLE).
    cloud = _cloud(7, amplitude, dim=3)
    L = assemble("voronoi", cloud, tensor)
    p = cloud.points @ np.array([1.0, -0.5, 2.0])
    assert np.abs(L @ p)[cloud.interior].max() <= 1e-6 * np.abs(L).max()


def test_a_domain_other_than_a_box_is_refused():
    cloud = lattice((11, 11))
    pts = cloud.points
    inside = np.linalg.norm(pts - 0.5, axis=1) <= 0.5
    boundary = inside & (np.linalg.norm(pts - 0.5, axis=1) >= 0.4)
    disc = ParticleCloud(pts[inside], boundary=boundary[inside])
    with pytest.raises(ValueError, match="voronoi.*bounding box"):
        assemble("voronoi", disc, 1.0)


def test_a_one_dimensional_cloud_is_refused():
    with pytest.raises(ValueError, match="2D and 3D"):
        assemble("voronoi", lattice((9,)), 1.0)


@pytest.mark.parametrize("samples", [0, 2.5, True])
def test_bad_samples_are_refused(samples):
    with pytest.raises(ValueError, match="samples"):
        assemble("voronoi", lattice((5, 5)), 1.0, samples=samples)


def test_auto_chooses_from_the_medium():
    cloud = lattice((9, 9))
    assert choose(cloud, K)[0] == "high-order"
    assert choose(lattice((5, 5, 5)), np.eye(3))[0] == "full-moment"
    assert choose(lattice((9,)), 2.0)[0] == "high-order"
    assert choose(cloud, get_case("fvca5-3").mobility)[0] == "voronoi"
    assert choose(cloud, get_case("smooth-heterogeneous").mobility)[0] == "high-order"
    assert choose(cloud, 1.0 + 1e5 * (cloud.points[:, 1] > 0.5))[0] == "voronoi"
    layered = np.where((cloud.points[:, 0] > 0.5)[:, None, None], np.diag([1e3, 1.0]), np.eye(2))
    assert choose(cloud, layered)[0] == "voronoi"
    jumping = np.where(
        (cloud.points[:, 0] > 0.5)[:, None, None],
        np.array([[2.0, 1.0], [1.0, 2.0]]),
        np.array([[1e-3, 0.0], [0.0, 1.0]]),
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        scheme, reason = choose(cloud, jumping)
    assert scheme == "ntpfa" and "varies in direction" in reason
    line = lattice((9,))
    with pytest.warns(AnisphWarning, match="no cell scheme applies"):
        assert choose(line, 1.0 + 1e3 * (line.points[:, 0] > 0.5))[0] == "brookshaw"


def test_auto_solves_the_spe10_layers_in_bounds(spe10_file):
    for layer in (50, 85):
        case = get_case("spe10", path=str(spe10_file), layer=layer)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            solution = anisph.solve(case.problem(), scheme="auto")
        assert solution.info["scheme"] == "voronoi"
        p = solution.pressure
        assert p.min() >= -1e-12 and p.max() <= 1 + 1e-12


def test_solve_with_every_default_resolves_auto_and_its_flux():
    case = get_case("layered")
    solution = anisph.solve(case.problem(level_cloud(case, 16, "high")))
    assert solution.info["scheme"] == "voronoi"
    assert solution.info["auto"]["scheme"] == "voronoi"
    assert solution.info["flux_method"] == "pairs"
    smooth = get_case("smooth-heterogeneous")
    solution = anisph.solve(smooth.problem(level_cloud(smooth, 16)))
    assert solution.info["scheme"] == "high-order"
    assert solution.info["flux_method"] == "pairs"


def test_the_symmetric_reduction_solves_with_cg_and_matches_direct(spe10_file):
    case = get_case("spe10", path=str(spe10_file), layer=(1, 2))
    problem = case.problem()
    amg = anisph.solve(problem, scheme="voronoi", solver="amg")
    assert amg.info["solver"] == "amg-cg"
    direct = anisph.solve(problem, scheme="voronoi", solver="direct")
    np.testing.assert_allclose(amg.pressure, direct.pressure, atol=1e-8)


@pytest.mark.parametrize("distribution", ["uniform", "high"])
def test_the_default_keeps_the_vertical_fault_in_bounds(distribution):
    case = get_case("fvca5-4")
    cloud = level_cloud(case, 40, distribution)
    solution = anisph.solve(case.problem(cloud))
    assert solution.info["scheme"] == "voronoi"
    p = solution.pressure
    assert p.min() >= -1e-12 and p.max() <= 1 + 1e-12
    # The fault bends the flow: p is not the boundary data's 1 - x.
    assert np.abs(p - (1 - cloud.points[:, 0])).max() > 0.05


@pytest.mark.parametrize("name", ["fvca5-3", "wells"])
@pytest.mark.parametrize("distribution", ["uniform", "high"])
def test_monotone_at_anisotropy_1e3(name, distribution):
    case = get_case(name)
    solution = anisph.solve(case.problem(level_cloud(case, 64, distribution)))
    assert solution.info["scheme"] == "voronoi"
    p = solution.pressure
    assert p.min() >= -1e-12 and p.max() <= 1 + 1e-12


@pytest.mark.parametrize(("amplitude", "alpha_p"), [(0.0, 1.9), (0.3, 1.8)])
def test_second_order_at_anisotropy_1e3(amplitude, alpha_p):
    theta = np.radians(40.0)
    rot = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    tensor = rot @ np.diag([1.0, 1e-3]) @ rot.T

    def exact(x):
        return np.sin(np.pi * x[:, 0]) * np.sin(np.pi * x[:, 1])

    def source(x):
        s0, s1 = np.sin(np.pi * x[:, 0]), np.sin(np.pi * x[:, 1])
        c0, c1 = np.cos(np.pi * x[:, 0]), np.cos(np.pi * x[:, 1])
        hxx = hyy = -(np.pi**2) * s0 * s1
        hxy = np.pi**2 * c0 * c1
        return -(tensor[0, 0] * hxx + 2 * tensor[0, 1] * hxy + tensor[1, 1] * hyy)

    errors = []
    for n in (32, 64, 128):
        cloud = _cloud(n + 1, amplitude)
        problem = Problem(cloud, tensor, source, exact, exact_pressure=exact)
        errors.append(anisph.errors(anisph.solve(problem, scheme="voronoi"))["e_p"])
    rates = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert rates.min() >= alpha_p


@pytest.mark.parametrize("amplitude", [0.0, 0.3])
def test_nonzero_neumann_data_without_an_area_field(amplitude):
    # voronoi knows each boundary cell's part of the box: conservative rows need no 'area'.
    case = get_case("layered")
    cloud = _cloud(41, amplitude)
    x = cloud.points
    sides = cloud.boundary & ((x[:, 1] > 1 - 1e-9) | (x[:, 1] < 1e-9))
    sides &= (x[:, 0] > 1e-9) & (x[:, 0] < 1 - 1e-9)

    def outward(points, normals=None):
        return -case.scalar_mobility(points) * case.c * np.where(points[:, 1] > 0.5, 1.0, -1.0)

    problem = Problem(
        cloud,
        case.mobility,
        0.0,
        dirichlet=case.pressure,
        dirichlet_on=cloud.boundary & ~sides,
        neumann=outward,
        neumann_on=sides,
        exact_pressure=case.pressure,
    )
    solution = anisph.solve(problem, scheme="voronoi")
    assert "area" not in cloud.fields
    bound = 1e-9 if amplitude == 0 else 1e-2
    assert anisph.errors(solution)["e_p"] <= bound
    area = voronoi.SCHEME.assemble(
        Geometry(cloud), TensorField.coerce(case.mobility), voronoi.VoronoiOptions()
    ).boundary_area
    on_side = np.flatnonzero(sides)
    np.testing.assert_allclose(area[on_side], 1.0 / 40, rtol=0.35)
    if amplitude == 0:
        np.testing.assert_allclose(area[on_side], 1.0 / 40, rtol=1e-12)


# Box patches with boundary points (theory §12): at diag(1, 100) the jittered cloud is stretched
# along x in the frame y, so the cells of particles one to three rows in reach the box faces
# between the (sparse) boundary particles there.
TEST2 = get_case("fvca5-2", delta=100.0)
STRETCHED = np.diag([1.0, 100.0])


def _test2_pressure(points):
    return TEST2.exact(points)[0]


def _fitted_rate(sizes, errors):
    return -np.polyfit(np.log(sizes), np.log(errors), 1)[0]


@pytest.mark.parametrize("amplitude", [0.1, 0.3])
def test_dirichlet_patches_keep_second_order_next_to_the_box(amplitude):
    sizes, errors = (16, 32, 64), []
    for n in sizes:
        cloud = jitter(lattice((n + 1, n + 1)), amplitude, seed=0)
        problem = Problem(cloud, STRETCHED, 0.0, _test2_pressure)
        solution = anisph.solve(problem, scheme="voronoi")
        assert solution.info["voronoi"]["boundary_points"] > 0
        errors.append(anisph.errors(solution, pressure=_test2_pressure(cloud.points))["e_p"])
    assert _fitted_rate(sizes, errors) >= 1.8


@pytest.mark.parametrize("delta", [100.0, 1e5])
def test_pure_neumann_patches_carry_the_prescribed_flux_and_converge(delta):
    # The patches' fluxes are the face's data (fitted linearly along the face), not a coupling to
    # the nearest Neumann particle, which left the solution O(1) wrong (e_p ~ 1 at 64^2). The
    # corner rows and the Neumann particles' half cells leave a rate between 1.5 and 2.
    case = get_case("fvca5-2", delta=delta)
    sizes, errors = (16, 32, 64), []
    for n in sizes:
        cloud = jitter(lattice((n + 1, n + 1)), 0.1, seed=0)
        solution = anisph.solve(case.problem(cloud), scheme="voronoi")
        errors.append(anisph.errors(solution, pressure=case.exact(cloud.points)[0])["e_p"])
    assert _fitted_rate(sizes, errors) >= 1.4
    assert errors[-1] <= 2e-2


@pytest.mark.parametrize("neumann", [False, True])
def test_patches_are_exact_for_linear_pressure(neumann):
    # Dirichlet data at the feet, and (on y = 0, 1) the exact flux through the patches.
    cloud = jitter(lattice((25, 25)), 0.3, seed=1)
    gradient = np.array([1.3, -0.7])
    x = cloud.points
    sides = cloud.boundary & ((x[:, 1] < 1e-9) | (x[:, 1] > 1 - 1e-9))
    sides &= (x[:, 0] > 1e-9) & (x[:, 0] < 1 - 1e-9)
    sides &= neumann

    def linear(points):
        return 0.4 + points @ gradient

    def outward(points, normals):
        return -normals @ (STRETCHED @ gradient)

    problem = Problem(
        cloud,
        STRETCHED,
        0.0,
        dirichlet=linear,
        dirichlet_on=cloud.boundary & ~sides,
        neumann=outward if neumann else None,
        neumann_on=sides if neumann else None,
    )
    solution = anisph.solve(problem, "voronoi", solver="direct")
    assert solution.info["voronoi"]["boundary_points"] > 0
    assert np.abs(solution.pressure - linear(x)).max() < 1e-10
    exact_flux = -(STRETCHED @ gradient)
    np.testing.assert_allclose(
        solution.flux, np.broadcast_to(exact_flux, x.shape), atol=1e-8 * np.abs(exact_flux).max()
    )


def test_with_boundary_points_the_system_is_still_an_m_matrix():
    cloud = jitter(lattice((25, 25)), 0.3, seed=1)
    solution = anisph.solve(Problem(cloud, STRETCHED, 1.0, _test2_pressure), "voronoi")
    assert anisph.monotonicity.certificate(solution.matrix).is_m_matrix


def _mixed_problem(n, source):
    # Dirichlet data on x = 0, 1, the exact outward flux on y = 0, 1 (both kinds of patches).
    cloud = jitter(lattice((n, n)), 0.3, seed=2)
    x = cloud.points
    sides = cloud.boundary & ((x[:, 1] < 1e-9) | (x[:, 1] > 1 - 1e-9))
    sides &= (x[:, 0] > 1e-9) & (x[:, 0] < 1 - 1e-9)

    def pressure(points):
        return points[:, 0] + points[:, 1] ** 2

    def outward(points, normals):
        gradient = np.stack([np.ones(len(points)), 2.0 * points[:, 1]], axis=1)
        return -np.einsum("pa,ab,pb->p", normals, STRETCHED, gradient)

    return Problem(
        cloud,
        STRETCHED,
        source,
        dirichlet=pressure,
        dirichlet_on=cloud.boundary & ~sides,
        neumann=outward,
        neumann_on=sides,
    )


def test_boundary_fluxes_balance_with_patches_on_both_kinds_of_face():
    problem = _mixed_problem(33, 0.0)
    solution = anisph.solve(problem, "voronoi", solver="direct")
    inflow = solution.boundary_flux("dirichlet")
    outflow = solution.boundary_flux("neumann")
    assert abs(inflow) > 0.5
    assert abs(inflow + outflow) <= 1e-9 * abs(inflow)
    # With a source the faces pass it all: the cells tile the box (volume 1).
    with_source = anisph.solve(_mixed_problem(33, 1.0), "voronoi", solver="direct")
    assert with_source.boundary_flux("boundary") == pytest.approx(1.0, rel=1e-9)


def test_without_a_boundary_the_patches_couple_to_the_nearest_boundary_particle():
    # assemble() alone (no boundary): symmetric V L, zero row sums (today's patches).
    cloud = jitter(lattice((17, 17)), 0.3, seed=1)
    built = voronoi.SCHEME.assemble(
        Geometry(cloud), TensorField(STRETCHED), voronoi.VoronoiOptions()
    )
    L, report = built.matrix.toarray(), built.diagnostics["voronoi"]
    assert report["patches"] > 0 and report["boundary_points"] == 0
    VL = built.volumes[:, None] * L
    np.testing.assert_allclose(VL, VL.T, atol=1e-12 * np.abs(VL).max())
    np.testing.assert_allclose(L.sum(axis=1), 0.0, atol=1e-12 * np.abs(L).max())


def test_a_bad_boundary_is_refused():
    cloud = jitter(lattice((9, 9)), 0.3, seed=1)
    geometry, mobility = Geometry(cloud), TensorField(STRETCHED)
    with pytest.raises(TypeError, match="BoxBoundary"):
        voronoi.SCHEME.assemble(geometry, mobility, voronoi.VoronoiOptions(), boundary="faces")


def test_a_failed_triangulation_is_a_clear_error(monkeypatch):
    # qhull gives up on nearly degenerate points (SPE9's side particles in the metric of its
    # permeability, after minutes): a ValueError saying what to do, not qhull's own report.
    from scipy.spatial import QhullError

    from anisph.operators.voronoi import cells

    def refuse(*args, **kwargs):
        raise QhullError("QH6271 qhull topology error (qh_check_dupridge): wide merge")

    monkeypatch.setattr(cells, "Delaunay", refuse)
    cloud = anisph.jitter(anisph.lattice((6, 6)), 0.3)
    problem = anisph.cases.get_case("seed").problem(cloud)
    with pytest.raises(ValueError, match="Delaunay triangulation of .* failed in qhull .*QH6271"):
        anisph.solve(problem, scheme="voronoi")
