"""solve(): manufactured solutions, boundary conditions, layered media, solver paths and error
paths."""

import numpy as np
import pytest

import anisph

PI = np.pi
TENSOR_N = np.array([[1.5, 0.5], [0.5, 1.5]])


def quadratic(dim, seed=0):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((dim, dim))
    A = A + A.T
    b = rng.standard_normal(dim)
    M = np.eye(dim) + 0.3 * np.ones((dim, dim))
    return (
        M,
        lambda x: np.einsum("ni,ij,nj->n", x, A, x) + x @ b,
        -2.0 * np.trace(M @ A),
        lambda x: -(2.0 * x @ A + b) @ M.T,
    )


def sine_problem(cloud, M=TENSOR_N, **kwargs):
    """p = sin(pi x) sin(pi y) + x, g = -div(M grad p), by hand."""

    def p(x):
        return np.sin(PI * x[:, 0]) * np.sin(PI * x[:, 1]) + x[:, 0]

    def grad(x):
        s0, s1, c0, c1 = (
            np.sin(PI * x[:, 0]),
            np.sin(PI * x[:, 1]),
            np.cos(PI * x[:, 0]),
            np.cos(PI * x[:, 1]),
        )
        return np.stack([PI * c0 * s1 + 1.0, PI * s0 * c1], axis=1)

    def g(x):
        s0, s1, c0, c1 = (
            np.sin(PI * x[:, 0]),
            np.sin(PI * x[:, 1]),
            np.cos(PI * x[:, 0]),
            np.cos(PI * x[:, 1]),
        )
        pxx = pyy = -(PI**2) * s0 * s1
        pxy = PI**2 * c0 * c1
        return -(M[0, 0] * pxx + 2 * M[0, 1] * pxy + M[1, 1] * pyy)

    def u(x):
        return -grad(x) @ M.T

    return p, g, u


def fitted_order(h, e):
    return np.polyfit(np.log(h), np.log(e), 1)[0]


@pytest.mark.parametrize("dim, n", [(2, 13), (3, 7)])
def test_quadratic_to_roundoff_mfdm(dim, n):
    M, p, g, u = quadratic(dim)
    cloud = anisph.lattice((n,) * dim)
    sol = anisph.solve(anisph.Problem(cloud, M, g, p, exact_pressure=p, exact_flux=u), "mfdm")
    err = anisph.errors(sol)
    assert err["e_p"] < 1e-11 and err["e_u"] < 1e-10


@pytest.mark.parametrize("scheme", ["lukyanov-vuik", "full-moment"])
@pytest.mark.parametrize("dim, n", [(2, 13), (3, 7)])
def test_quadratic_to_roundoff_with_ghost_layer(scheme, dim, n):
    """With exact values on a ghost band the kernel schemes are exact for quadratics on a
    lattice."""
    M, p, g, u = quadratic(dim, seed=1)
    cloud = anisph.lattice((n,) * dim, ghost_layers=6)  # >= 4 eta: the two-step stencil reaches 4h
    sol = anisph.solve(
        anisph.Problem(cloud, M, g, p, exact_pressure=p, exact_flux=u),
        scheme,
        eta=1.3,
        solver="direct",
    )
    err = anisph.errors(sol)
    assert err["e_p"] < 1e-11 and err["e_u"] < 1e-10


def test_quadratic_not_exact_without_ghost_layer():
    """The truncated support at the boundary breaks quadratic exactness of the kernel schemes."""
    M, p, g, u = quadratic(2, seed=1)
    sol = anisph.solve(
        anisph.Problem(anisph.lattice((13, 13)), M, g, p, exact_pressure=p),
        "lukyanov-vuik",
        eta=1.3,
    )
    assert anisph.errors(sol)["e_p"] > 1e-6


@pytest.mark.parametrize(
    "jitter, min_p, min_u",
    [
        # lattice: theory §9 2.0; flux 1.6-1.7 with the SPH gradient in the scheme (boundary layer)
        (0.0, 1.9, 1.5),
        # jitter 0.3, Shepard volumes, eta 2: theory §9 1.72 / 1.37 (SPH flux); quadratic flux 1.82
        (0.3, 1.75, 1.7),
    ],
)
def test_seed_convergence_lukyanov_vuik(jitter, min_p, min_u):
    errs = []
    hs = []
    for n in (20, 40, 80):
        cloud = anisph.lattice((n + 1, n + 1))
        if jitter:
            cloud = anisph.jitter(cloud, jitter, seed=0)
        p, g, u = sine_problem(cloud)
        sol = anisph.solve(
            anisph.Problem(cloud, TENSOR_N, g, p, exact_pressure=p, exact_flux=u),
            scheme="lukyanov-vuik",
        )
        e = anisph.errors(sol)
        errs.append((e["e_p"], e["e_u"]))
        hs.append(1.0 / n)
    errs = np.array(errs)
    assert fitted_order(hs, errs[:, 0]) >= min_p
    assert fitted_order(hs, errs[:, 1]) >= min_u


def test_quadratic_flux_beats_sph_flux_on_jitter():
    cloud = anisph.jitter(anisph.lattice((41, 41)), 0.3, seed=0)
    p, g, u = sine_problem(cloud)
    problem = anisph.Problem(cloud, TENSOR_N, g, p, exact_pressure=p, exact_flux=u)
    geo = anisph.Geometry(cloud)
    quad = anisph.errors(anisph.solve(problem, geometry=geo, flux="quadratic"))
    sph = anisph.errors(anisph.solve(problem, geometry=geo, flux="sph"))
    assert quad["e_p"] == pytest.approx(sph["e_p"], rel=1e-9)
    assert quad["e_u"] < 0.8 * sph["e_u"]


def _mixed_and_neumann_errors(scheme, n, pure):
    cloud = anisph.lattice((n + 1, n + 1))
    p, g, u = sine_problem(cloud)

    def q(x, normals):
        return np.einsum("ij,ij->i", u(x), normals)

    if pure:
        problem = anisph.Problem(cloud, TENSOR_N, g, neumann=q, exact_pressure=p, exact_flux=u)
    else:
        right = cloud.boundary & (cloud.points[:, 0] == 1.0)
        problem = anisph.Problem(
            cloud, TENSOR_N, g, p, q, neumann_on=right, exact_pressure=p, exact_flux=u
        )
    sol = anisph.solve(problem, scheme, neumann_tol=1.0)
    return anisph.errors(sol), sol


@pytest.mark.parametrize("scheme, min_order", [("lukyanov-vuik", 1.6), ("mfdm", 1.8)])
def test_mixed_dirichlet_neumann_converges(scheme, min_order):
    levels = (16, 32, 64)
    e = [_mixed_and_neumann_errors(scheme, n, pure=False)[0]["e_p"] for n in levels]
    assert fitted_order([1.0 / n for n in levels], e) >= min_order


def test_pure_neumann_converges_and_has_zero_mean():
    levels = (16, 32, 64)
    e = []
    for n in levels:
        err, sol = _mixed_and_neumann_errors("mfdm", n, pure=True)
        e.append(err["e_p"])
        vol = sol.cloud.volumes
        assert abs(np.dot(vol, sol.pressure)) < 1e-10 * np.abs(sol.pressure).max()
        assert sol.info["neumann_imbalance"] < 0.05
    assert fitted_order([1.0 / n for n in levels], e) >= 1.5


def test_incompatible_pure_neumann_reported():
    cloud = anisph.lattice((17, 17))
    problem = anisph.Problem(cloud, 1.0, source=0.0, neumann=lambda x, n: np.ones(len(x)))
    with pytest.raises(ValueError, match="incompatible"):
        anisph.solve(problem, "mfdm")


def layered(n, m_left, m_right):
    """1D-in-x layered medium; interface midway between particle columns; p piecewise linear,
    flux continuous."""
    cloud = anisph.lattice((n, n))
    dx = cloud.spacing
    cloud = cloud.replace(volumes=np.full(cloud.n, dx * dx))
    xi = 0.5 + 0.5 * dx
    flux = 1.0

    def p(x):
        return np.where(
            x[:, 0] < xi, -flux / m_left * (x[:, 0] - xi), -flux / m_right * (x[:, 0] - xi)
        )

    m = np.where(cloud.points[:, 0] < xi, m_left, m_right)
    return cloud, m, p, xi, flux


@pytest.mark.parametrize("mean, exact", [("harmonic", True), ("arithmetic", False)])
def test_layered_medium_harmonic_mean_exact(mean, exact):
    n = 21
    cloud, m, p, xi, flux = layered(n, 1.0, 20.0)
    # eta = 0.6: the support 1.2 dx holds the four lattice neighbours only, so every pair that
    # crosses the interface is a single two-point flux.
    sol = anisph.solve(
        anisph.Problem(cloud, m, 0.0, p),
        "brookshaw",
        eta=0.6,
        mean=mean,
        solver="direct",
        flux="sph",
    )
    perr = np.abs(sol.pressure - p(cloud.points)).max()
    x = cloud.points
    left = np.flatnonzero(np.isclose(x[:, 0], xi - 0.5 * cloud.spacing) & cloud.interior)
    right = left + n
    c = {"harmonic": 4 * 1.0 * 20.0 / 21.0, "arithmetic": 21.0}[mean] / 2.0
    two_point = -c * (sol.pressure[right] - sol.pressure[left]) / cloud.spacing
    if exact:
        assert perr < 1e-10
        np.testing.assert_allclose(two_point, flux, rtol=1e-10)
    else:
        assert perr > 1e-3
        assert np.abs(two_point - flux).max() > 1e-2


@pytest.mark.parametrize("solver", ["direct", "amg", "auto"])
def test_solver_paths_agree(solver):
    cloud = anisph.jitter(anisph.lattice((25, 25)), 0.2, seed=2)
    p, g, u = sine_problem(cloud)
    problem = anisph.Problem(cloud, TENSOR_N, g, p)
    reference = anisph.solve(problem, solver="direct")
    sol = anisph.solve(problem, solver=solver, tol=1e-11)
    np.testing.assert_allclose(sol.pressure, reference.pressure, atol=1e-8)
    assert sol.info["residual"] <= 1e-11
    for key in ("pairs", "assembly", "solve", "flux", "total"):
        assert sol.info["timings"][key] >= 0.0
    assert sol.info["solver"] in ("direct", "amg-gmres", "amg-cg")
    assert sol.info["iterations"] >= 1


def test_solver_error_on_maxiter():
    cloud = anisph.lattice((41, 41))
    problem = anisph.Problem(cloud, anisph.TensorField.rotated(40.0, (1.0, 1e-3)), 1.0, 0.0)
    with pytest.raises(anisph.SolverError) as err:
        anisph.solve(problem, solver="amg", maxiter=1, tol=1e-12)
    assert err.value.residuals


def test_solution_layout():
    cloud = anisph.jitter(anisph.lattice((15, 15)), 0.2, seed=1)
    p, g, u = sine_problem(cloud)
    sol = anisph.solve(anisph.Problem(cloud, TENSOR_N, g, p))
    n = cloud.n
    assert sol.pressure.shape == (n,) and sol.flux.shape == (n, 2)
    assert sol.matrix.shape == (n, n) and sol.flux_operator.shape == (2 * n, n)
    np.testing.assert_allclose(sol.flux.ravel(), sol.flux_operator @ sol.pressure, atol=1e-12)
    b = np.flatnonzero(cloud.boundary)
    rows = sol.matrix[b]
    np.testing.assert_array_equal(rows.toarray(), np.eye(n)[b])
    np.testing.assert_allclose(sol.pressure[b], p(cloud.points[b]), atol=1e-12)
    np.testing.assert_allclose(
        sol.matrix @ sol.pressure, sol.rhs, atol=1e-8 * np.abs(sol.rhs).max()
    )


def test_geometry_reuse_and_mismatch():
    cloud = anisph.lattice((11, 11))
    geo = anisph.Geometry(cloud)
    problem = anisph.Problem(cloud, 1.0, 1.0, 0.0)
    a = anisph.solve(problem, geometry=geo)
    b = anisph.solve(problem, "full-moment", geometry=geo)
    assert a.geometry is b.geometry
    other = anisph.Geometry(anisph.lattice((11, 11)))
    with pytest.raises(ValueError, match="another cloud"):
        anisph.solve(problem, geometry=other)


def test_errors_formula():
    cloud = anisph.lattice((9, 9))
    problem = anisph.Problem(cloud, 1.0, 0.0, 1.0)
    sol = anisph.solve(problem, "brookshaw")
    np.testing.assert_allclose(sol.pressure, 1.0, atol=1e-12)
    # p_exact = 2: every interior relative error is exactly 1/2, flux exact 0 vs zero vector is
    # undefined.
    e = anisph.errors(sol, pressure=lambda x: np.full(len(x), 2.0))
    assert e["e_p"] == pytest.approx(0.5) and e["e_p_max"] == pytest.approx(0.5)
    e = anisph.errors(sol, flux=np.ones((cloud.n, 2)))
    assert e["e_u"] == pytest.approx(1.0, abs=1e-10)
    with pytest.raises(ValueError, match="no exact solution"):
        anisph.errors(sol)
    with pytest.raises(ValueError, match="shape"):
        anisph.errors(sol, pressure=np.ones(3))


def test_too_few_neighbours_reported():
    pts = np.vstack([anisph.lattice((6, 6)).points, [[5.0, 5.0]]])
    boundary = np.zeros(len(pts), bool)
    boundary[:6] = True
    cloud = anisph.ParticleCloud(
        pts, volumes=np.full(len(pts), 0.04), boundary=boundary, spacing=0.2
    )
    problem = anisph.Problem(cloud, 1.0, 1.0, 0.0)
    with pytest.raises(ValueError, match="particle 36.*smoothing='variable'"):
        anisph.solve(problem, "lukyanov-vuik", smoothing="uniform")
    # Variable lengths (what "auto" takes here) reach even a stray particle's neighbours.
    assert anisph.solve(problem, "lukyanov-vuik").info["smoothing"] == "variable"


def test_bad_scheme_and_problem():
    problem = anisph.Problem(anisph.lattice((5, 5)), 1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="known schemes"):
        anisph.solve(problem, "fem")
    with pytest.raises(TypeError, match="Problem"):
        anisph.solve("problem")


def test_unordered_cloud_warned_and_order_does_not_change_the_answer(monkeypatch):
    import warnings

    from anisph.cases import get_case
    from anisph.system import driver

    monkeypatch.setattr(driver, "ORDER_CHECK_MIN", 100)
    base = anisph.jitter(anisph.lattice((25, 25)), 0.2, seed=3)
    perm = np.random.default_rng(1).permutation(base.n)
    shuffled = anisph.ParticleCloud(
        base.points[perm],
        volumes=base.volumes[perm],
        boundary=base.boundary[perm],
        spacing=base.spacing,
    )
    case = get_case("seed", tensor="N")
    with pytest.warns(anisph.AnisphWarning, match="not in spatial order"):
        messy = anisph.solve(case.problem(shuffled), scheme="lukyanov-vuik")
    assert messy.info["bandwidth"] > base.n // 2
    cloud, order = shuffled.spatially_sorted()
    with warnings.catch_warnings():
        warnings.simplefilter("error", anisph.AnisphWarning)
        tidy = anisph.solve(case.problem(cloud), scheme="lukyanov-vuik")
    assert tidy.info["bandwidth"] < base.n // 4
    np.testing.assert_allclose(
        tidy.pressure, messy.pressure[order], atol=1e-10 * np.abs(messy.pressure).max()
    )
    np.testing.assert_allclose(tidy.flux, messy.flux[order], atol=1e-9 * np.abs(messy.flux).max())


def test_kernel_scheme_on_a_cloud_without_boundary_particles_warns():
    # Cell centres of a box with two wells and no boundary particles: a kernel scheme's rows at
    # the edge carry no boundary condition (theory §13); voronoi closes the edge by itself.
    import warnings

    from anisph.io.grids import CartesianGrid
    from anisph.system.wells import WellCondition

    grid = CartesianGrid((8, 8, 4), (0.125, 0.125, 0.25), np.ones(256))
    bare, faced = grid.cloud(faces="none"), grid.cloud(faces="all")

    def problem(cloud, **kw):
        cell = cloud.fields["face"] == -1
        x = cloud.points
        column = [
            cell & (np.abs(x[:, 0] - c) < 1e-9) & (np.abs(x[:, 1] - c) < 1e-9)
            for c in (0.0625, 0.9375)
        ]
        wells = [
            WellCondition("I", np.flatnonzero(column[0]), 1.0, None),
            WellCondition("P", np.flatnonzero(column[1]), 0.0, None),
        ]
        return anisph.Problem(cloud, wells=wells, **kw)

    with pytest.warns(anisph.AnisphWarning, match="no boundary particles"):
        cut = anisph.solve(problem(bare), scheme="lukyanov-vuik", solver="direct").pressure
    with warnings.catch_warnings():
        warnings.filterwarnings("error", "scheme .*no boundary particles", anisph.AnisphWarning)
        reference = anisph.solve(problem(bare), scheme="voronoi").pressure
        kernel = anisph.solve(problem(faced, neumann=0.0), scheme="lukyanov-vuik").pressure
    # With no-flow particles on the sides the kernel scheme is some per cent from the two-point
    # fluxes on the same cells (the wells' singular fields resolved differently); without them
    # far off.
    cells = faced.fields["face"] == -1

    def off(p):
        return np.linalg.norm(p - reference) / np.linalg.norm(reference)

    assert off(kernel[cells]) < 0.1
    assert off(cut) > 3 * off(kernel[cells])


def test_a_cell_scheme_never_builds_the_kernel_pairs(monkeypatch):
    # smoothing="auto" decides on the kernel pairs when they are built; voronoi never needs them,
    # and reporting h and the smoothing in the solve's info must not build them either (on
    # SPE10's 1.2e6 cells that cost 30 s).
    from anisph.core import sph

    def refuse(*args, **kwargs):
        raise AssertionError("the kernel pairs were built")

    monkeypatch.setattr(sph, "neighbour_pairs", refuse)
    monkeypatch.setattr(sph, "variable_pairs", refuse)
    cloud = anisph.jitter(anisph.lattice((12, 12)), 0.3)
    solution = anisph.solve(anisph.cases.get_case("layered").problem(cloud), scheme="voronoi")
    assert solution.info["pairs"] == 0
    assert solution.info["smoothing"] == "uniform" and solution.info["h"] > 0
