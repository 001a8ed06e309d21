"""MFDM positive stencils (theory §5.5): sign, moments, M-matrix, exactness, convergence, fallback.

Everything is checked from the assembled matrix and the cloud coordinates, not from the LP data:
the moments of row I are rebuilt as sum_J L_IJ (r_J - r_I)^k.
"""

from __future__ import annotations

import warnings
from collections import deque
from itertools import combinations_with_replacement

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spl

import anisph
from anisph.analysis.monotonicity import certificate
from anisph.cases import get_case
from anisph.core import compiled
from anisph.core.exceptions import AnisphWarning
from anisph.operators import assemble, mfdm, positive
from anisph.operators.base import Assembly
from anisph.operators.positive import reduction

TENSOR_D = np.array([[2.0, 0.0], [0.0, 1.0]])
TENSOR_N = np.array([[1.5, 0.5], [0.5, 1.5]])
ROTATION_3D = np.linalg.qr(np.array([[1.0, 0.3, 0.2], [0.1, 1.0, 0.4], [0.3, 0.2, 1.0]]))[0]
TENSOR_3D = ROTATION_3D @ np.diag([2.0, 1.0, 0.5]) @ ROTATION_3D.T
MOMENT_TOL = 1e-10


def _with_boundary(cloud, tensor, boundary, **options) -> Assembly:
    """mfdm's rows with the boundary points of ``boundary`` (their data terms in boundary_rhs)."""
    return mfdm.SCHEME.assemble(
        anisph.Geometry(cloud, 2.0),
        anisph.TensorField.coerce(tensor),
        mfdm.SCHEME.options(options),
        boundary=boundary,
    )


def _cloud(shape: tuple[int, ...], amplitude: float) -> anisph.ParticleCloud:
    cloud = anisph.lattice(shape)
    return anisph.jitter(cloud, amplitude, seed=0) if amplitude else cloud


def _offdiagonal(L: sp.csr_matrix) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    coo = L.tocoo()
    off = coo.row != coo.col
    return coo.row[off], coo.col[off], coo.data[off]


def _moment_residuals(cloud, L, tensors, divergence):
    """Per row: relative residual of the first, second and third moments, rebuilt from the
    matrix."""
    rows, cols, s = _offdiagonal(L)
    d = cloud.points[cols] - cloud.points[rows]
    e = d / cloud.spacing
    n, dim = cloud.n, cloud.dim
    # Every moment in units of M: sum s d^k / dx^(k-2).
    scale = np.zeros(n)
    for k in (1, 2, 3):
        scale = np.maximum(
            scale, np.bincount(rows, weights=s * np.linalg.norm(e, axis=1) ** k, minlength=n)
        )
    scale *= cloud.spacing**2

    def moment(*axes):
        return np.bincount(rows, weights=s * np.prod(d[:, list(axes)], axis=1), minlength=n)

    first = np.max(
        [np.abs(moment(a) - divergence[:, a]) * cloud.spacing for a in range(dim)], axis=0
    )
    second = np.max(
        [np.abs(moment(a, b) - 2 * tensors[:, a, b]) for a in range(dim) for b in range(dim)],
        axis=0,
    )
    third = np.max(
        [
            np.abs(moment(a, b, c)) / cloud.spacing
            for a in range(dim)
            for b in range(dim)
            for c in range(dim)
        ],
        axis=0,
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        return first / scale, second / scale, third / scale


def _dirichlet_system(cloud, L):
    """A = -L on interior rows, identity on boundary rows."""
    b = cloud.boundary.astype(float)
    return (sp.diags(1.0 - b) @ (-L) + sp.diags(b)).tocsr()


def _wcdd(A: sp.csr_matrix, rtol: float = 1e-12) -> bool:
    """Weakly chained diagonally dominant Z-matrix, by a breadth-first search (Azimzadeh 2019)."""
    A = A.tocsr()
    diag = A.diagonal()
    off = A - sp.diags(diag)
    if (off.data > 0).any() or (diag <= 0).any():
        return False
    absum = np.asarray(abs(off).sum(axis=1)).ravel()
    margin = diag - absum
    if (margin < -rtol * (diag + absum)).any():
        return False
    strict = margin > rtol * (diag + absum)
    reached = strict.copy()
    # Row i reaches a strict row when some j with a_ij != 0 does: search backwards from the strict
    # rows.
    incoming = off.T.tocsr()
    queue = deque(np.flatnonzero(strict))
    while queue:
        j = queue.popleft()
        for i in incoming.indices[incoming.indptr[j] : incoming.indptr[j + 1]]:
            if not reached[i]:
                reached[i] = True
                queue.append(i)
    return bool(reached.all())


def _seed_error(cloud, tensor, **options):
    """Relative V-weighted L2 error of the seed problem p = sin(pi x) sin(pi y), Dirichlet data
    from p."""
    L = assemble("mfdm", cloud, tensor, eta=2.0, **options)
    x, y = cloud.points.T
    p = np.sin(np.pi * x) * np.sin(np.pi * y)
    m = np.asarray(tensor)
    g = np.pi**2 * (m[0, 0] + m[1, 1]) * p - 2 * m[0, 1] * np.pi**2 * np.cos(np.pi * x) * np.cos(
        np.pi * y
    )
    ph = spl.spsolve(_dirichlet_system(cloud, L).tocsc(), np.where(cloud.boundary, p, g))
    inner = cloud.interior
    v = cloud.volumes[inner]
    return float(np.sqrt(np.sum(v * (ph - p)[inner] ** 2) / np.sum(v * p[inner] ** 2)))


def _rate(levels, errors):
    return float(np.polyfit(np.log(1.0 / np.asarray(levels, dtype=float)), np.log(errors), 1)[0])


# ---- stencils ------------------------------------------------------------------------------------


CASES = [
    ("lattice-2d-N", (21, 21), 0.0, TENSOR_N),
    ("jitter-2d-N", (21, 21), 0.3, TENSOR_N),
    ("jitter-2d-D", (21, 21), 0.1, TENSOR_D),
    ("lattice-3d", (8, 8, 8), 0.0, TENSOR_3D),
    ("jitter-3d", (7, 7, 7), 0.2, TENSOR_3D),
    ("lattice-1d", (31,), 0.0, np.array([[1.7]])),
]


@pytest.mark.parametrize(("name", "shape", "amplitude", "tensor"), CASES, ids=[c[0] for c in CASES])
def test_rows_are_positive_and_meet_the_moments(name, shape, amplitude, tensor):
    cloud = _cloud(shape, amplitude)
    info: dict = {}
    L = assemble("mfdm", cloud, tensor, eta=2.0, info=info)
    report = info["mfdm"]
    assert report["fallback"] == []
    rows, _, s = _offdiagonal(L)
    assert (s > 0).all()
    assert not np.isin(rows, np.flatnonzero(cloud.boundary)).any(), (
        "boundary rows must be zero rows"
    )
    assert L[cloud.boundary].nnz == 0
    diag = L.diagonal()
    np.testing.assert_allclose(
        np.asarray(L.sum(axis=1)).ravel(), 0.0, atol=1e-12 * np.abs(diag).max()
    )

    tensors = np.broadcast_to(tensor, (cloud.n,) + tensor.shape)
    first, second, third = _moment_residuals(cloud, L, tensors, np.zeros((cloud.n, cloud.dim)))
    inner = cloud.interior
    assert first[inner].max() <= MOMENT_TOL
    assert second[inner].max() <= MOMENT_TOL
    with_third = inner.copy()
    with_third[report["third_moment_dropped"]] = False
    assert third[with_third].max() <= MOMENT_TOL
    assert with_third.sum() > 0.5 * inner.sum()
    # Each positive stencil is a vertex of the LP: at most as many weights as constraints.
    constraints = sum(
        len(list(combinations_with_replacement(range(cloud.dim), k))) for k in (1, 2, 3)
    )
    assert np.bincount(rows, minlength=cloud.n).max() <= constraints


@pytest.mark.parametrize(("name", "shape", "amplitude", "tensor"), CASES, ids=[c[0] for c in CASES])
def test_exact_for_quadratics_with_constant_tensor(name, shape, amplitude, tensor):
    cloud = _cloud(shape, amplitude)
    dim = cloud.dim
    rng = np.random.default_rng(1)
    q = rng.normal(size=(dim, dim))
    q = q + q.T
    c = rng.normal(size=dim)
    x = cloud.points
    p = 0.5 * np.einsum("na,ab,nb->n", x, q, x) + x @ c + 0.7
    L = assemble("mfdm", cloud, tensor, eta=2.0)
    expected = np.trace(tensor @ q)
    got = (L @ p)[cloud.interior]
    np.testing.assert_allclose(
        got, expected, rtol=0, atol=1e-8 * np.abs(q).max() * np.abs(tensor).max()
    )


@pytest.mark.parametrize(
    ("shape", "amplitude", "tensor"), [((15, 15), 0.3, TENSOR_N), ((6, 6, 6), 0.2, TENSOR_3D)]
)
def test_dirichlet_system_is_an_m_matrix(shape, amplitude, tensor):
    cloud = _cloud(shape, amplitude)
    L = assemble("mfdm", cloud, tensor, eta=2.0)
    A = _dirichlet_system(cloud, L)
    assert _wcdd(A)
    inverse = np.linalg.inv(A.toarray())
    assert inverse.min() >= -1e-12 * inverse.max()
    assert certificate(A).is_m_matrix


def test_wcdd_search_rejects_a_floating_block():
    # A Z-matrix, weakly dominant, with a block that reaches no strict row: singular, not WCDD.
    A = sp.csr_matrix(np.array([[1.0, -1.0, 0.0], [-1.0, 1.0, 0.0], [0.0, -0.5, 1.0]]))
    assert not _wcdd(A)
    assert _wcdd(sp.csr_matrix(np.array([[1.0, -1.0, 0.0], [-0.5, 1.0, 0.0], [0.0, -0.5, 1.0]])))


# ---- heterogeneous tensors -----------------------------------------------------------------------


def _smooth_tensor(points):
    x, y = points.T
    out = np.empty((len(x), 2, 2))
    out[:, 0, 0] = 2.0 + x
    out[:, 1, 1] = 1.5 + y**2
    out[:, 0, 1] = out[:, 1, 0] = 0.5 + 0.5 * x * y
    return out


def _smooth_source(points):
    """g = -div(M grad p) for p = sin(pi x) sin(pi y) and M above; div M = (1 + x/2, 5 y/2)."""
    x, y = points.T
    pi = np.pi
    px, py = pi * np.cos(pi * x) * np.sin(pi * y), pi * np.sin(pi * x) * np.cos(pi * y)
    pxx = -(pi**2) * np.sin(pi * x) * np.sin(pi * y)
    pxy = pi**2 * np.cos(pi * x) * np.cos(pi * y)
    m = _smooth_tensor(points)
    return -(
        (1 + 0.5 * x) * px
        + 2.5 * y * py
        + m[:, 0, 0] * pxx
        + 2 * m[:, 0, 1] * pxy
        + m[:, 1, 1] * pxx
    )


def test_heterogeneous_rows_carry_the_tensor_divergence():
    cloud = _cloud((17, 17), 0.2)
    field = anisph.TensorField.from_callable(_smooth_tensor)
    L = assemble("mfdm", cloud, field, eta=2.0)
    divergence = anisph.Geometry(cloud, 2.0).tensor_divergence(_smooth_tensor(cloud.points))
    first, second, _ = _moment_residuals(cloud, L, _smooth_tensor(cloud.points), divergence)
    assert first[cloud.interior].max() <= MOMENT_TOL
    assert second[cloud.interior].max() <= MOMENT_TOL
    assert np.abs(divergence[cloud.interior]).min() > 0.1, "the case must exercise b != 0"


@pytest.mark.parametrize("amplitude", [0.0, 0.3])
def test_heterogeneous_convergence(amplitude):
    levels = [20, 40, 80]
    errors = []
    for n in levels:
        cloud = _cloud((n + 1, n + 1), amplitude)
        L = assemble("mfdm", cloud, anisph.TensorField.from_callable(_smooth_tensor), eta=2.0)
        x, y = cloud.points.T
        p = np.sin(np.pi * x) * np.sin(np.pi * y)
        rhs = np.where(cloud.boundary, p, _smooth_source(cloud.points))
        ph = spl.spsolve(_dirichlet_system(cloud, L).tocsc(), rhs)
        inner = cloud.interior
        v = cloud.volumes[inner]
        errors.append(np.sqrt(np.sum(v * (ph - p)[inner] ** 2) / np.sum(v * p[inner] ** 2)))
    assert _rate(levels, errors) >= 1.8


# ---- convergence on the seed problem -------------------------------------------------------------


SEED = [(t, a) for t in ("D", "N") for a in (0.0, 0.1, 0.3)]


@pytest.mark.parametrize(("tensor", "amplitude"), SEED, ids=[f"{t}-jitter{a}" for t, a in SEED])
def test_seed_convergence(tensor, amplitude):
    levels = [20, 40, 80]
    m = TENSOR_D if tensor == "D" else TENSOR_N
    errors = [_seed_error(_cloud((n + 1, n + 1), amplitude), m) for n in levels]
    assert _rate(levels, errors) >= 1.85


@pytest.mark.slow
@pytest.mark.parametrize(("tensor", "amplitude"), SEED, ids=[f"{t}-jitter{a}" for t, a in SEED])
def test_seed_convergence_to_160(tensor, amplitude):
    levels = [20, 40, 80, 160]
    m = TENSOR_D if tensor == "D" else TENSOR_N
    errors = [_seed_error(_cloud((n + 1, n + 1), amplitude), m) for n in levels]
    assert _rate(levels, errors) >= 1.85


def test_without_third_moments_the_rotated_tensor_loses_an_order():
    levels = [20, 40, 80]
    lattice = [_cloud((n + 1, n + 1), 0.0) for n in levels]
    without = [_seed_error(c, TENSOR_N, third_moments=False) for c in lattice]
    with_third = [_seed_error(c, TENSOR_N) for c in lattice]
    assert _rate(levels, without) < 1.6
    assert _rate(levels, with_third) >= 1.9
    assert with_third[-1] < 0.5 * without[-1]


# ---- radius growth, fallback, options ------------------------------------------------------------


STRONG = anisph.TensorField.rotated(angle=40.0, eigenvalues=(1.0, 1e-3))


def test_infeasible_rows_fall_back_flagged_and_warned():
    cloud = _cloud((21, 21), 0.0)
    info: dict = {}
    with pytest.warns(AnisphWarning, match="non-negative least-squares"):
        L = assemble("mfdm", cloud, STRONG, eta=2.0, info=info, max_radius=4.0)
    report = info["mfdm"]
    fallback = np.array(report["fallback"])
    assert fallback.size > 0
    assert cloud.interior[fallback].all()
    assert report["radii"] == pytest.approx([4.0])
    assert sum(report["radius_counts"].values()) + fallback.size == cloud.interior.sum()
    assert report["fallback_residual"] > MOMENT_TOL
    rows, _, s = _offdiagonal(L)
    assert (s > 0).all()
    assert np.isin(fallback, rows).all(), "a fallback row still carries a stencil"
    # Non-negative weights keep the M-matrix property even where consistency is relaxed.
    assert certificate(_dirichlet_system(cloud, L)).is_m_matrix


def test_radius_grows_where_the_first_radius_is_infeasible():
    cloud = _cloud((21, 21), 0.3)
    tensor = anisph.TensorField.rotated(angle=22.5, eigenvalues=(1.0, 0.1))
    info: dict = {}
    L = assemble("mfdm", cloud, tensor, eta=2.0, info=info)
    report = info["mfdm"]
    assert report["radii"] == pytest.approx([4.0, 5.0, 6.0])
    assert report["fallback"] == []
    counts = report["radius_counts"]
    assert counts.get(5.0, 0) + counts.get(6.0, 0) > 0
    first, second, _ = _moment_residuals(
        cloud, L, tensor.evaluate(cloud.points), np.zeros((cloud.n, 2))
    )
    assert first[cloud.interior].max() <= MOMENT_TOL
    assert second[cloud.interior].max() <= MOMENT_TOL
    rows, cols, _ = _offdiagonal(L)
    reach = np.linalg.norm(cloud.points[cols] - cloud.points[rows], axis=1) / cloud.spacing
    assert reach.max() > 4.0
    assert reach.max() < 6.0 + 1e-9


def test_processes_do_not_change_the_matrix():
    cloud = _cloud((45, 45), 0.3)
    assert cloud.interior.sum() >= positive.PARALLEL_MIN_LPS
    one = assemble("mfdm", cloud, TENSOR_N, eta=2.0, processes=1)
    two = assemble("mfdm", cloud, TENSOR_N, eta=2.0, processes=2)
    assert (one != two).nnz == 0


def _objective(cloud, L):
    rows, cols, s = _offdiagonal(L)
    r = np.linalg.norm(cloud.points[cols] - cloud.points[rows], axis=1)
    return np.bincount(rows, weights=s * r**3, minlength=cloud.n)


@pytest.mark.parametrize("option", [{"cache": False}, {"backend": "linprog"}])
def test_cache_and_backend_reach_the_same_optimum(option):
    cloud = _cloud((13, 13), 0.0) if "cache" in option else _cloud((9, 9), 0.3)
    info: dict = {}
    reference = assemble("mfdm", cloud, TENSOR_N, eta=2.0, info=info)
    other = assemble("mfdm", cloud, TENSOR_N, eta=2.0, **option)
    # Lattice LPs have ties: the vertex may differ, the optimal value may not.
    np.testing.assert_allclose(_objective(cloud, other), _objective(cloud, reference), rtol=1e-9)
    if "cache" in option:
        assert info["mfdm"]["cache_hit_rate"] > 0.5


def test_info_reports_counts_and_speed():
    cloud = _cloud((31, 31), 0.0)
    info: dict = {}
    assemble("mfdm", cloud, TENSOR_N, eta=2.0, info=info)
    report = info["mfdm"]
    assert sum(report["radius_counts"].values()) == report["stencils"] == cloud.interior.sum()
    assert report["lps"] + report["cache_hits"] == report["stencils"]
    assert report["lps"] < 0.2 * report["stencils"], "a lattice has few distinct neighbourhoods"
    assert report["stencils_per_second"] > 0
    assert report["max_residual"] <= MOMENT_TOL
    assert report["radius_unit"] == "dx"


@pytest.mark.parametrize(
    ("options", "error", "match"),
    [
        ({"max_radius": 3.0}, ValueError, "max_radius"),
        ({"max_radius": float("nan")}, ValueError, "max_radius"),
        ({"processes": 0}, ValueError, "processes"),
        ({"processes": 1.5}, ValueError, "processes"),
        ({"backend": "glpk"}, ValueError, "backend"),
        ({"third_moments": "yes"}, TypeError, "third_moments"),
        ({"cache": 1}, TypeError, "cache"),
    ],
)
def test_bad_options_are_refused(options, error, match):
    with pytest.raises(error, match=match):
        assemble("mfdm", _cloud((9, 9), 0.0), TENSOR_N, eta=2.0, **options)


def test_module_refuses_wrong_argument_types():
    geometry = anisph.Geometry(_cloud((9, 9), 0.0), 2.0)
    scheme, options = mfdm.SCHEME, mfdm.MfdmOptions()
    with pytest.raises(TypeError, match="geometry"):
        scheme.assemble(_cloud((9, 9), 0.0), anisph.TensorField.constant(TENSOR_N), options)
    with pytest.raises(TypeError, match="mobility"):
        scheme.assemble(geometry, TENSOR_N, options)


def _oblique_flow_data(points):
    """FVCA5 test 3 Dirichlet data: 1 near the corner (0, 0), 0 near (1, 1), 1/2 elsewhere,
    linear ramps."""
    x, y = points.T
    low = np.interp(np.where(y == 0.0, x, y), [0.0, 0.2, 0.3, 1.0], [1.0, 1.0, 0.5, 0.5])
    high = np.interp(np.where(y == 1.0, x, y), [0.0, 0.7, 0.8, 1.0], [0.5, 0.5, 0.0, 0.0])
    return np.where((x == 0.0) | (y == 0.0), low, high)


@pytest.mark.parametrize("n", [32, 64])
def test_oblique_flow_keeps_the_maximum_principle(n):
    cloud = _cloud((n + 1, n + 1), 0.0)
    info: dict = {}
    with pytest.warns(AnisphWarning):
        L = assemble("mfdm", cloud, STRONG, eta=2.0, info=info, max_radius=8.0)
    report = info["mfdm"]
    # On a lattice the first positive consistent stencils for R(40) diag(1, 1e-3) R^T appear at
    # 7.8 dx (lattice vectors within ~2 degrees of 40 on both sides); particles closer to the
    # boundary have none: they are listed, and their non-negative stencils keep the M-matrix.
    assert min(report["radius_counts"]) > 6.0
    assert 0 < len(report["fallback"]) < 0.6 * cloud.interior.sum()
    data = _oblique_flow_data(cloud.points)
    u = spl.spsolve(_dirichlet_system(cloud, L).tocsc(), np.where(cloud.boundary, data, 0.0))
    assert u.min() >= -1e-12
    assert u.max() <= 1.0 + 1e-12
    assert u[cloud.interior].max() > 0.5 > u[cloud.interior].min(), (
        "the solution must not be trivial"
    )


# ---- anisotropy 1e-3: the default radii, boundary points, flux columns ---------------------------


def _rotated(angle, ratio):
    t = np.radians(angle)
    r = np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
    return r @ np.diag([1.0, ratio]) @ r.T


def _quadratic(cloud):
    rng = np.random.default_rng(7)
    q = rng.normal(size=(2, 2))
    q = q + q.T
    c = rng.normal(size=2)

    def p(x):
        return 0.5 * np.einsum("na,ab,nb->n", x, q, x) + x @ c + 0.3

    def grad(x):
        return x @ q + c

    return q, p, grad


def _zero(points):
    return np.zeros(len(points))


def _box_boundary(cloud, dirichlet=None, neumann=None, values=None):
    """The unit square's boundary: Dirichlet (callable) where ``neumann`` is False."""
    on = cloud.boundary
    neumann = np.zeros(cloud.n, dtype=bool) if neumann is None else neumann
    condition = np.where(neumann[on], positive.FLUX, positive.DIRICHLET)
    return positive.BoxBoundary(
        lower=np.zeros(2),
        upper=np.ones(2),
        points=cloud.points[on],
        condition=condition,
        dirichlet=dirichlet,
        neumann=neumann if neumann.any() else None,
        normals=cloud.normals if neumann.any() else None,
        neumann_values=values if neumann.any() else None,
        unknown=cloud.interior,
    )


@pytest.mark.parametrize("amplitude", [0.0, 0.3])
@pytest.mark.parametrize("sides", ["dirichlet", "mixed"])
def test_rows_with_boundary_data_are_exact_for_quadratics(amplitude, sides):
    # Boundary points (Dirichlet data at the rays' exits) and flux columns (no-flow or flux data
    # of the Neumann particles) keep every row exact for quadratic p: (L p)_I + rhs_I = M : Q.
    cloud = _cloud((25, 25), amplitude)
    tensor = _rotated(40.0, 1e-3)
    q, p, grad = _quadratic(cloud)
    x = cloud.points
    neumann = cloud.boundary & ((x[:, 0] == 1.0) | (x[:, 1] == 1.0)) if sides == "mixed" else None
    values = None
    if neumann is not None:
        values = -np.einsum("na,ab,nb->n", cloud.normals, tensor, grad(x))
    boundary = _box_boundary(cloud, dirichlet=p, neumann=neumann, values=values)
    built = _with_boundary(cloud, tensor, boundary)
    L, report = built.matrix, built.diagnostics["mfdm"]
    assert report["fallback"] == []
    assert report["boundary_point_rows"] > 0
    assert (report["flux_rows"] > 0) == (sides == "mixed")
    rows, _, s = _offdiagonal(L)
    assert (s > 0).all() and (L.diagonal()[cloud.interior] < 0).all()
    got = (L @ p(x) + built.boundary_rhs)[cloud.interior]
    np.testing.assert_allclose(got, np.trace(tensor @ q), rtol=0, atol=1e-8 * np.abs(q).max())


def test_default_radii_start_at_the_lattice_stencil_width():
    cloud = _cloud((41, 41), 0.0)
    tensor = _rotated(40.0, 1e-3)
    report = _with_boundary(cloud, tensor, _box_boundary(cloud, _zero)).diagnostics["mfdm"]
    width = 61**0.5  # Selling: (1, 1), (5, 4), (6, 5)
    assert report["width"] == pytest.approx(width)
    assert min(report["radius_counts"]) == pytest.approx(width, rel=1e-5)
    assert report["radii"][-1] <= positive.default_max_radius(tensor)[0] + 1e-9
    assert positive.default_max_radius(tensor)[0] == pytest.approx(reduction.WIDTH_FACTOR * width)
    assert positive.default_max_radius(TENSOR_N)[0] == positive.DEFAULT_MAX_RADIUS


def _bounded(case, n, amplitude):
    cloud = _cloud((n + 1, n + 1), amplitude)
    problem = get_case(case).problem(cloud)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", AnisphWarning)
        solution = anisph.solve(problem, "mfdm", solver="direct")
    return problem, solution, caught


def _check_bounded(problem, solution, fallback_share):
    info = solution.info
    fallback = len(info["mfdm"]["fallback"]) + len(info.get("neumann_fallback") or [])
    assert fallback <= fallback_share * problem.cloud.n
    u = solution.pressure[~problem.dirichlet_mask]
    assert u.min() >= -1e-12 and u.max() <= 1.0 + 1e-12
    assert u.max() - u.min() > 0.5, "the solution must not be trivial"
    assert certificate(solution.matrix).is_m_matrix


FVCA5_TEST3 = [(32, 0.0), (32, 0.3)]
FVCA5_TEST3_SLOW = [(64, 0.0), (64, 0.3), (128, 0.0), (128, 0.3)]


def _test3(n, amplitude):
    problem, solution, caught = _bounded("fvca5-3", n, amplitude)
    # Every row a consistent positive stencil: none falls back, none warns.
    assert solution.info["mfdm"]["fallback"] == [] and not caught
    _check_bounded(problem, solution, 0.0)


@pytest.mark.parametrize(("n", "amplitude"), FVCA5_TEST3)
def test_fvca5_test3_every_row_consistent_and_monotone(n, amplitude):
    _test3(n, amplitude)


@pytest.mark.slow
@pytest.mark.parametrize(("n", "amplitude"), FVCA5_TEST3_SLOW)
def test_fvca5_test3_every_row_consistent_and_monotone_refined(n, amplitude):
    _test3(n, amplitude)


@pytest.mark.parametrize("case", ["wells", "fvca5-9"])
@pytest.mark.parametrize("amplitude", [0.0, 0.3])
def test_no_flow_cases_are_monotone_with_few_fallback_rows(case, amplitude):
    problem, solution, _ = _bounded(case, 32, amplitude)
    assert solution.info["neumann_rows"] == "positive"
    assert solution.info["mfdm"]["flux_rows"] > 0
    _check_bounded(problem, solution, 0.01)


@pytest.mark.slow
@pytest.mark.parametrize("case", ["wells", "fvca5-9"])
@pytest.mark.parametrize(("n", "amplitude"), FVCA5_TEST3_SLOW)
def test_no_flow_cases_are_monotone_with_few_fallback_rows_refined(case, n, amplitude):
    problem, solution, _ = _bounded(case, n, amplitude)
    _check_bounded(problem, solution, 0.01)


def _anisotropic_errors(amplitude, levels):
    tensor = _rotated(40.0, 1e-3)

    def exact(x):
        return np.sin(np.pi * x[:, 0]) * np.sin(np.pi * x[:, 1])

    def source(x):
        s0, s1 = np.sin(np.pi * x[:, 0]), np.sin(np.pi * x[:, 1])
        c0, c1 = np.cos(np.pi * x[:, 0]), np.cos(np.pi * x[:, 1])
        hess = np.pi**2 * np.array([[-s0 * s1, c0 * c1], [c0 * c1, -s0 * s1]])
        return -np.einsum("ab,abn->n", tensor, hess)

    errors = []
    for n in levels:
        problem = anisph.Problem(
            _cloud((n + 1, n + 1), amplitude), tensor, source, exact, exact_pressure=exact
        )
        solution = anisph.solve(problem, "mfdm")
        assert solution.info["mfdm"]["fallback"] == []
        errors.append(anisph.errors(solution)["e_p"])
    return errors


def test_second_order_at_anisotropy_1e3_on_a_lattice():
    levels = [32, 64, 128]
    assert _rate(levels, _anisotropic_errors(0.0, levels)) >= 1.8


@pytest.mark.slow
def test_second_order_at_anisotropy_1e3_on_a_jittered_cloud():
    levels = [32, 64, 128]
    assert _rate(levels, _anisotropic_errors(0.3, levels)) >= 1.8


def test_mixed_boundary_conditions_are_exact_for_linear_pressure():
    # Positive Neumann rows (first moments) and flux columns with nonzero data: exact for linear p.
    cloud = _cloud((21, 21), 0.3)
    tensor = _rotated(67.5, 1e-3)
    c = np.array([0.7, -1.3])

    def p(x):
        return x @ c + 2.0

    def flux(x, normals):
        return -normals @ (tensor @ c)

    x = cloud.points
    neumann = cloud.boundary & ((x[:, 0] == 1.0) | (x[:, 1] == 0.0))
    problem = anisph.Problem(
        cloud, tensor, 0.0, p, flux, dirichlet_on=cloud.boundary & ~neumann, neumann_on=neumann
    )
    solution = anisph.solve(problem, "mfdm", solver="direct")
    assert solution.info["mfdm"]["flux_rows"] > 0 and solution.info["neumann_fallback"] == []
    np.testing.assert_allclose(solution.pressure, p(x), atol=1e-9)


def test_boundary_arguments_are_checked():
    cloud = _cloud((9, 9), 0.0)
    boundary = _box_boundary(cloud, _zero)
    with pytest.raises(ValueError, match="no option 'boundary'"):
        assemble("mfdm", cloud, TENSOR_N, eta=2.0, boundary=boundary)
    with pytest.raises(TypeError, match="BoxBoundary"):
        _with_boundary(cloud, TENSOR_N, "box")
    with pytest.raises(TypeError, match="metric"):
        assemble("mfdm", cloud, TENSOR_N, eta=2.0, metric=1)
    flat = positive.BoxBoundary(np.zeros(3), np.ones(3), np.zeros((1, 3)), np.array([1]))
    with pytest.raises(ValueError, match="3D"):
        _with_boundary(cloud, TENSOR_N, flat)


def test_simplex_and_highs_reach_the_same_optimum():
    cloud = _cloud((13, 13), 0.3)
    tensor = _rotated(40.0, 1e-3)
    boundary = _box_boundary(cloud, _zero)
    built_s = _with_boundary(cloud, tensor, boundary)
    built_h = _with_boundary(cloud, tensor, boundary, backend="highs")
    fast, exact = built_s.matrix, built_h.matrix
    info_s, info_h = built_s.diagnostics, built_h.diagnostics
    assert info_s["mfdm"]["backend"] == ("simplex" if compiled.enabled() else "highs")
    assert info_h["mfdm"]["backend"] == "highs"
    assert info_s["mfdm"]["fallback"] == info_h["mfdm"]["fallback"] == []
    # Ties aside (lattice-like LPs), the optimal cost is the same; the solutions solve alike.
    np.testing.assert_allclose(built_s.boundary_rhs.sum(), built_h.boundary_rhs.sum(), rtol=1e-6)
    np.testing.assert_allclose(
        _objective(cloud, fast)[cloud.interior].sum(),
        _objective(cloud, exact)[cloud.interior].sum(),
        rtol=1e-3,
    )
