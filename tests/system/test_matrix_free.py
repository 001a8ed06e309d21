"""Matrix-free Lukyanov-Vuik: the applied operator, its 2h part and the system around it, against
the assembled ones."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

import anisph
from anisph.cases import get_case
from anisph.core import compiled
from anisph.core.cloud import jitter, lattice
from anisph.core.compiled.pairs import bandwidth
from anisph.core.sph import Geometry
from anisph.operators import lukyanov_vuik
from anisph.operators.two_step import TwoStepOperator
from anisph.system.boundary import SystemOperator, system
from anisph.system.flux import flux_operator, flux_values
from anisph.system.neumann import neumann_rows
from anisph.system.solvers import solve_linear

TENSOR_N = np.array([[1.5, 0.5], [0.5, 1.5]])


def variable_tensors(points: np.ndarray) -> np.ndarray:
    """A smooth SPD field with a deviatoric part everywhere, in any dimension."""
    d = points.shape[1]
    a = 0.4 * np.sin(3.0 * points[:, :1] + points[:, -1:])
    base = np.eye(d) + 0.3 * np.ones((d, d))
    return (
        base[None] * (1.0 + 0.2 * points[:, :1, None])
        + a[:, :, None] * np.diag(np.arange(d) - (d - 1) / 2.0)[None]
    )


CLOUDS = [
    jitter(lattice((15, 13)), amplitude=0.3, seed=1),
    lattice((11, 12)),
    jitter(lattice((7, 6, 6)), amplitude=0.2, seed=2),
    lattice(25),
]
IDS = [f"{c.dim}d-{c.n}" for c in CLOUDS]


def operator_of(cloud, variable: bool, gradient: str = "quadratic") -> TwoStepOperator:
    geo = Geometry(cloud, 2.0, "cubic", gradient)
    field = (
        anisph.TensorField(func=variable_tensors)
        if variable
        else anisph.TensorField.constant(np.eye(cloud.dim) + 0.3 * np.ones((cloud.dim, cloud.dim)))
    )
    if cloud.dim == 1:
        # 1D tensors are scalars: no deviatoric part; use the two-step form with the tensor itself.
        return TwoStepOperator(geo, field.evaluate(cloud.points))
    L = lukyanov_vuik.SCHEME.operator(geo, field, lukyanov_vuik.SCHEME.options()).operator
    assert isinstance(L, TwoStepOperator)
    return L


@pytest.mark.parametrize("cloud", CLOUDS, ids=IDS)
@pytest.mark.parametrize("variable", [False, True], ids=["constant", "variable"])
@pytest.mark.parametrize("gradient", ["quadratic", "sph"])
def test_product_equals_assembled_matrix(cloud, variable: bool, gradient: str, path: str) -> None:
    L = operator_of(cloud, variable, gradient)
    A = L.tocsr()
    rng = np.random.default_rng(0)
    for _ in range(3):
        p = rng.standard_normal(cloud.n)
        ref = A @ p
        np.testing.assert_allclose(L @ p, ref, rtol=0, atol=1e-12 * np.abs(ref).max())


@pytest.mark.parametrize("order", ["lattice", "shuffled"])
def test_product_in_both_sweeps(order: str, compiled_path) -> None:
    # A long strip in lattice order has neighbours within a few hundred indices: the one-sweep
    # product runs; shuffled, the bandwidth is ~N and the two-pass product runs.
    cloud = jitter(lattice((120, 9), upper=(1.0, 8.0 / 119.0)), amplitude=0.2, seed=4)
    if order == "shuffled":
        perm = np.random.default_rng(0).permutation(cloud.n)
        cloud = anisph.ParticleCloud(
            cloud.points[perm],
            volumes=cloud.volumes[perm],
            boundary=cloud.boundary[perm],
            spacing=cloud.spacing,
        )
    L = operator_of(cloud, variable=True)
    pairs = L.geometry.pairs
    reach = bandwidth(pairs.indptr, pairs.j)
    assert reach == int(np.abs(pairs.j.astype(np.int64) - pairs.i).max())
    lagged = cloud.n >= 4 * compiled.threads() * reach
    assert lagged == (order == "lattice")
    p = np.random.default_rng(2).standard_normal(cloud.n)
    ref = L.tocsr() @ p
    np.testing.assert_allclose(L @ p, ref, rtol=0, atol=1e-12 * np.abs(ref).max())


@pytest.mark.parametrize("shape", [(25, 23), (13, 13, 13)])
def test_product_on_polynomials(shape, path: str) -> None:
    cloud = lattice(shape)
    d = cloud.dim
    L = operator_of(cloud, variable=False)
    x = cloud.points
    assert np.abs(L @ np.full(cloud.n, 3.0)).max() < 1e-10
    # Constant M, quadratic gradient weights: L p = div(M grad p) = 0 for linear p, at every
    # particle.
    assert np.abs(L @ (x @ np.arange(1.0, d + 1) + 2.0)).max() < 1e-9
    # Quadratic p = x^T A x: div(M grad p) = 2 tr(M A), second order on a lattice, where the 2h
    # support is full.
    A = np.arange(1.0, d * d + 1).reshape(d, d)
    A = A + A.T
    M = np.eye(d) + 0.3 * np.ones((d, d))
    exact = 2.0 * np.trace(M @ A)
    error = np.abs(L @ np.einsum("ni,ij,nj->n", x, A, x) - exact) / exact
    full = np.all((x > 4 * cloud.spacing) & (x < 1 - 4 * cloud.spacing), axis=1)
    assert full.sum() >= 8
    assert error[full].max() < 1e-3
    assert error[~full].max() > 1e-2  # truncated supports are not second order: the check can fail


@pytest.mark.parametrize("cloud", CLOUDS, ids=IDS)
@pytest.mark.parametrize("variable", [False, True], ids=["constant", "variable"])
def test_compact_part(cloud, variable: bool, path: str) -> None:
    L = operator_of(cloud, variable)
    full = L.tocsr().toarray()
    compact = L.compact()
    assert compact.shape == full.shape
    C = compact.toarray()
    geo = L.geometry
    inside = np.zeros(full.shape, dtype=bool)
    inside[geo.pairs.i, geo.pairs.j] = True
    # On the pair pattern the entries are the operator's own; nothing is stored outside it.
    off = inside & ~np.eye(cloud.n, dtype=bool)
    np.testing.assert_allclose(C[off], full[off], atol=1e-12 * np.abs(full).max())
    assert not np.any(C[~inside & ~np.eye(cloud.n, dtype=bool)])
    # Outside entries are lumped into the diagonal: row sums are the operator's (zero).
    lumped = np.where(inside | np.eye(cloud.n, dtype=bool), 0.0, full).sum(axis=1)
    np.testing.assert_allclose(np.diag(C), np.diag(full) + lumped, atol=1e-12 * np.abs(full).max())
    np.testing.assert_allclose(C.sum(axis=1), 0.0, atol=1e-11 * np.abs(full).max())
    assert compact.nnz <= len(geo.pairs) + cloud.n


def test_compact_paths_agree(compiled_path, numpy_path) -> None:
    L = operator_of(CLOUDS[0], variable=True)
    fast = L.compact()
    with numpy_path:
        ref = L.compact()
    assert abs(fast - ref).max() <= 1e-12 * abs(ref).max()


def mixed_problem(cloud, pure: bool = False) -> anisph.Problem:
    def p(x):
        return np.sin(np.pi * x[:, 0]) * np.cos(x[:, 1]) + x[:, 0]

    g = np.cos(cloud.points[:, 0])

    def q(x, normals):
        return normals[:, 0] * x[:, 1]

    if pure:
        return anisph.Problem(cloud, TENSOR_N, g - g.mean(), neumann=q)
    right = cloud.boundary & (cloud.points[:, 0] == 1.0)
    return anisph.Problem(cloud, TENSOR_N, g, p, q, neumann_on=right)


def test_system_operator_equals_system_matrix(path: str) -> None:
    cloud = jitter(lattice((17, 16)), amplitude=0.2, seed=3)
    problem = mixed_problem(cloud)
    geo = Geometry(cloud, 2.0, "cubic", "quadratic")
    L = lukyanov_vuik.SCHEME.operator(
        geo, problem.mobility, lukyanov_vuik.SCHEME.options()
    ).operator
    R = neumann_rows(problem, geo, "quadratic").matrix
    A, _ = system(problem, L.tocsr(), R)
    op = SystemOperator(problem, L, R)
    p = np.random.default_rng(1).standard_normal(cloud.n)
    np.testing.assert_allclose(op @ p, A @ p, atol=1e-12 * np.abs(A @ p).max())
    with pytest.raises(ValueError, match="Neumann particles"):
        SystemOperator(problem, L)


def test_flux_values_equal_flux_operator(path: str) -> None:
    cloud = jitter(lattice((13, 12)), amplitude=0.3, seed=5)
    geo = Geometry(cloud, 2.0, "cubic", "quadratic")
    M = anisph.TensorField(func=variable_tensors).evaluate(cloud.points)
    p = np.sin(cloud.points[:, 0]) + cloud.points[:, 1] ** 2
    i, j = geo.pairs.i, geo.pairs.j
    for method in ("quadratic", "sph"):
        # u_I = -M_I sum_J w_IJ (p_J - p_I), summed pair by pair.
        grad = np.zeros((cloud.n, 2))
        np.add.at(grad, i, geo.gradient_weights_for(method) * (p[j] - p[i])[:, None])
        ref = -np.einsum("nab,nb->na", M, grad)
        np.testing.assert_allclose(
            flux_values(geo, M, p, method), ref, atol=1e-12 * np.abs(ref).max()
        )
        np.testing.assert_allclose(
            (flux_operator(geo, M, method) @ p).reshape(cloud.n, 2),
            ref,
            atol=1e-12 * np.abs(ref).max(),
        )


@pytest.mark.parametrize("case", ["dirichlet", "mixed", "pure"])
def test_solve_matrix_free_equals_assembled(case: str, path: str) -> None:
    cloud = jitter(lattice((41, 41)), amplitude=0.2, seed=0)
    if case == "dirichlet":
        problem = get_case("seed", tensor="N").problem(cloud)
    else:
        problem = mixed_problem(cloud, pure=case == "pure")
    kw = dict(scheme="lukyanov-vuik", solver="amg", tol=1e-10, neumann_tol=1.0)
    free = anisph.solve(problem, matrix_free=True, **kw)
    ref = anisph.solve(problem, matrix_free=False, **kw)
    assert free.info["matrix_free"] and not ref.info["matrix_free"]
    scale = np.abs(ref.pressure).max()
    np.testing.assert_allclose(free.pressure, ref.pressure, atol=1e-7 * scale)
    np.testing.assert_allclose(free.flux, ref.flux, atol=1e-6 * np.abs(ref.flux).max())
    assert abs(free.info["iterations"] - ref.info["iterations"]) <= 2
    # The stored matrix is the 2h preconditioner part; the system matrix comes on request, equal.
    assert free.info["nnz"] < ref.info["nnz"]
    assert abs(free.matrix - ref.matrix).max() <= 1e-12 * abs(ref.matrix).max()
    np.testing.assert_allclose(
        free.flux_operator @ free.pressure, free.flux.ravel(), atol=1e-12 * np.abs(free.flux).max()
    )
    residual = np.linalg.norm(free.matrix @ free.pressure - free.rhs) / np.linalg.norm(free.rhs)
    if case != "pure":
        assert residual < 1e-9


def test_matrix_free_convergence_rate() -> None:
    levels = (21, 41, 81)
    case = get_case("seed", tensor="N")
    e = []
    for n in levels:
        sol = anisph.solve(
            case.problem(jitter(lattice((n, n)), amplitude=0.1, seed=0)),
            scheme="lukyanov-vuik",
            solver="amg",
            tol=1e-10,
            matrix_free=True,
        )
        assert sol.info["matrix_free"]
        e.append(anisph.errors(sol)["e_p"])
    rate = np.polyfit(np.log([1.0 / (n - 1) for n in levels]), np.log(e), 1)[0]
    assert 1.7 <= rate <= 2.5


def test_automatic_choice() -> None:
    case = get_case("seed", tensor="N")
    lv = "lukyanov-vuik"
    small = anisph.solve(case.problem(lattice((21, 21))), scheme=lv)
    assert not small.info["matrix_free"] and small.info["solver"] == "direct"
    amg = anisph.solve(case.problem(lattice((21, 21))), scheme=lv, solver="amg")
    assert amg.info["matrix_free"] == compiled.enabled()
    isotropic = anisph.solve(
        anisph.Problem(lattice((21, 21)), 2.0, 1.0, 0.0), scheme=lv, solver="amg", matrix_free=True
    )
    # An isotropic field has no deviatoric part: L is the 2h spherical matrix, assembled.
    assert not isotropic.info["matrix_free"]
    other = anisph.solve(case.problem(lattice((21, 21))), scheme="schwaiger", solver="amg")
    assert not other.info["matrix_free"]


def test_errors() -> None:
    problem = get_case("seed", tensor="N").problem(lattice((15, 15)))
    with pytest.raises(ValueError, match="no matrix-free form"):
        anisph.solve(problem, scheme="brookshaw", matrix_free=True)
    with pytest.raises(ValueError, match="iterative solver"):
        anisph.solve(problem, solver="direct", matrix_free=True)
    with pytest.raises(TypeError, match="matrix_free"):
        anisph.solve(problem, matrix_free="yes")
    with pytest.raises(ValueError, match="flux must be one of"):
        anisph.solve(problem, flux="linear")
    geo = Geometry(problem.cloud, 2.0)
    with pytest.raises(ValueError, match="tensors must have shape"):
        TwoStepOperator(geo, np.eye(3))
    with pytest.raises(ValueError, match="plus must have shape"):
        TwoStepOperator(geo, np.eye(2), plus=np.ones(3))
    L = lukyanov_vuik.SCHEME.operator(
        geo, problem.mobility, lukyanov_vuik.SCHEME.options()
    ).operator
    A = SystemOperator(problem, L)
    b = np.ones(problem.cloud.n)
    with pytest.raises(ValueError, match="needs an assembled matrix"):
        solve_linear(A, b, solver="direct")
    with pytest.raises(ValueError, match="needs preconditioner"):
        solve_linear(A, b)
    with pytest.raises(ValueError, match="preconditioner must be a sparse matrix of shape"):
        solve_linear(A, b, preconditioner=sp.eye(3, format="csr"))
    with pytest.raises(TypeError, match="A must be a sparse matrix or a LinearOperator"):
        solve_linear(np.eye(3), np.ones(3))
