"""One test body for every scheme (as PorePy's common_xpfa_tests), then scheme-specific properties.

Every scheme assembles (L p)_I ~ div(M grad p)(r_I) in difference form. The shared body checks,
per scheme variant and cloud: zero row sums, exactness for linear p, and exactness for quadratic p
with a constant full tensor, where (L p)_I = M : grad grad p = 2 tr(M A) for p = x^T A x + b . x.

Quadratic exactness with a constant full tensor, interior particles whose stencil has a complete
neighbourhood (at least REACH x 2h from the boundary: 4h for the two-step products D . G), verified
here in 2D and 3D at eta = 1.3 (2D also at eta = 2.0). theory §5 and §9, except where marked (*):

    scheme          lattice  smooth_map                    jitter  why
    brookshaw       no       no                            no      sees only tr M (+ lattice bias)
    schwaiger       no       no                            no      sees only tr M
    lukyanov-vuik   exact    no: O(1) at eta 1.3           no      kappa fixes tr Gamma_I; noise
    full-moment     exact    2nd-order consistent (*)      no      odd moments O(h) on a map; noise
    two-step        exact    1st-order consistent          no      <grad p> of a quadratic; noise
    mfdm            exact    exact                         exact   moment constraints of the LP
    high-order      exact    exact                         exact   least-squares fit of degree q

("noise": kernel-sum schemes are not consistent on randomly perturbed clouds, theory §9.) (*) theory
§5.4 calls full-moment "exact for quadratic p on smoothly mapped clouds"; on a mapped cloud the odd
moments of the stencil are O(h), so it is second-order consistent (fitted order >= 1.8 in
test_full_moment_is_consistent_on_smooth_map), not exact. Non-exact entries are strict xfails with
the reason, so a scheme that becomes exact there is noticed. With an isotropic tensor, Schwaiger is
exact on the lattice too (kappa removes Brookshaw's lattice bias), Brookshaw is not.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.spatial import cKDTree

import anisph
from anisph.core.kernels import CubicSpline
from anisph.core.sph import Geometry
from anisph.core.tensors import TensorField
from anisph.operators import SCHEMES, assemble, get_scheme
from anisph.operators.full_moment import moment_coefficients

SPECIFIED = "sph"
"""The schemes as theory §5 specifies them: the corrected SPH gradient in the correction terms
(exact for linear p with eta down to 1.3 and in 1D, where the quadratic fit lacks neighbours)."""

# ---- scheme variants and what METHOD says about them ---------------------------------------------

VARIANTS: dict[str, tuple[str, dict]] = {
    "brookshaw": ("brookshaw", {}),
    "brookshaw-arithmetic": ("brookshaw", {"mean": "arithmetic"}),
    "schwaiger": ("schwaiger", {}),
    "schwaiger-normalised": ("schwaiger", {"normalised_only": True}),
    "lukyanov-vuik": ("lukyanov-vuik", {}),
    "lukyanov-vuik-arithmetic": ("lukyanov-vuik", {"mean": "arithmetic"}),
    "lukyanov-vuik-normalised": ("lukyanov-vuik", {"normalised_only": True}),
    "full-moment": ("full-moment", {}),
    "two-step": ("two-step", {}),
    "mfdm": ("mfdm", {}),
    "high-order": ("high-order", {}),
    "high-order-2": ("high-order", {"degree": 2}),
}

REACH = {"lukyanov-vuik": 2, "two-step": 2, "mfdm": 0}
"""Distance from the boundary, in units of 2h, beyond which a row's stencil is complete (default
1)."""

EXACT = "exact"
FIRST_MOMENT = (
    "first-moment error N_I . grad p (truncated support next to the boundary; "
    "N_I != 0 when disordered)"
)
TRACE_ONLY = "sees only tr M / d of a full tensor (theory §5.1-5.2)"
NOISE = "kernel-sum schemes are not consistent on randomly perturbed clouds (theory §9)"
SPHERICAL_MAPPED = (
    "kappa fixes only tr Gamma_I; Gamma_I of a mapped stencil is anisotropic: O(1) error at eta 1.3"
)
MAPPED_SECOND_ORDER = (
    "second-order consistent, not exact: the odd moments of a mapped stencil are O(h)"
)
MAPPED_FIRST_ORDER = (
    "<grad p> of a quadratic is exact only where the odd moments vanish: first-order consistent"
)
LATTICE_BIAS = "lattice bias: tr Gamma_I / d != 1 at finite h (theory §5.1)"

CLOUDS = ("lattice", "smooth_map", "jitter")

LINEAR = {
    "brookshaw": (FIRST_MOMENT,) * 3,
    "brookshaw-arithmetic": (FIRST_MOMENT,) * 3,
    "schwaiger-normalised": (FIRST_MOMENT,) * 3,
    "lukyanov-vuik-normalised": (FIRST_MOMENT,) * 3,
}
"""Linear exactness on every interior row; variants not listed are exact on every cloud."""

QUADRATIC = {
    "brookshaw": (TRACE_ONLY,) * 3,
    "brookshaw-arithmetic": (TRACE_ONLY,) * 3,
    "schwaiger": (TRACE_ONLY,) * 3,
    "schwaiger-normalised": (TRACE_ONLY,) * 3,
    "lukyanov-vuik": (EXACT, SPHERICAL_MAPPED, NOISE),
    "lukyanov-vuik-arithmetic": (EXACT, SPHERICAL_MAPPED, NOISE),
    "lukyanov-vuik-normalised": (EXACT, SPHERICAL_MAPPED, NOISE),
    "full-moment": (EXACT, MAPPED_SECOND_ORDER, NOISE),
    "two-step": (EXACT, MAPPED_FIRST_ORDER, NOISE),
    "mfdm": (EXACT, EXACT, EXACT),
    "high-order": (EXACT, EXACT, EXACT),
    "high-order-2": (EXACT, EXACT, EXACT),
}
"""Quadratic exactness with a constant full tensor: (lattice, smooth_map, jitter), see the module
docstring."""

QUADRATIC_ISOTROPIC_LATTICE = {"brookshaw": LATTICE_BIAS, "brookshaw-arithmetic": LATTICE_BIAS}
"""Quadratic exactness with a constant isotropic tensor on a lattice; variants not listed are
exact."""

TOLERANCE = {"mfdm": 1e-6}
"""Relative residual counted as exact: round-off (1e-10) for the pair sums, LP tolerance for
mfdm."""


def tolerance(variant: str) -> float:
    return TOLERANCE.get(VARIANTS[variant][0], 1e-10)


@pytest.fixture(params=list(VARIANTS))
def variant(request) -> str:
    return request.param


def assemble_variant(variant: str, geometry: Geometry, mobility) -> sp.csr_matrix:
    name, options = VARIANTS[variant]
    return assemble(name, geometry, mobility, **options)


def check_exactness(outcome: str, error: float, variant: str) -> None:
    """Exact entries must reach the tolerance; the others must miss it (a strict xfail with the
    reason)."""
    if outcome == EXACT:
        assert error <= tolerance(variant)
        return
    assert error > tolerance(variant), f"expected failure did not happen ({outcome})"
    pytest.xfail(outcome)


def expectation(table: dict, variant: str, cloud: str) -> str:
    return table.get(variant, (EXACT,) * 3)[CLOUDS.index(cloud)]


# ---- clouds and fields -------------------------------------------------------------------------


def lattice_size(dim: int, eta: float) -> int:
    """Particles per axis so that at least 3 (3D) or 9 (1D, 2D) rows lie 4h inside the boundary."""
    core = 3 if dim == 3 else 9
    return 2 * math.ceil(2 * 2 * eta) + core


@cache
def geometry(dim: int, kind: str, eta: float) -> Geometry:
    cloud = anisph.lattice((lattice_size(dim, eta),) * dim)
    if kind == "smooth_map":
        cloud = anisph.smooth_map(cloud, 0.06)
    elif kind == "jitter":
        cloud = anisph.jitter(cloud, 0.1, seed=3)
    return Geometry(cloud, eta, gradient=SPECIFIED)


@cache
def constant_tensor_matrix(
    variant: str, dim: int, kind: str, eta: float, isotropic: bool = False
) -> sp.csr_matrix:
    """The variant's matrix for the constant full (or isotropic 1.3 I) tensor, shared by the
    tests."""
    mobility = TensorField.constant(1.3 if isotropic else full_tensor(dim))
    return assemble_variant(variant, geometry(dim, kind, eta), mobility)


def rotation_3d(a: float, b: float, c: float) -> np.ndarray:
    rz = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    rx = np.array([[1, 0, 0], [0, math.cos(c), -math.sin(c)], [0, math.sin(c), math.cos(c)]])
    return rz @ ry @ rx


def full_tensor(dim: int) -> np.ndarray:
    if dim == 1:
        return np.array([[1.7]])
    if dim == 2:
        return np.array([[1.5, 0.5], [0.5, 1.5]])
    r = rotation_3d(0.4, -0.7, 1.1)
    return r @ np.diag([2.0, 1.0, 0.5]) @ r.T


def quadratic(dim: int, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(dim)
    a = rng.normal(size=(dim, dim))
    a = 0.5 * (a + a.T)
    b = rng.normal(size=dim)
    return np.einsum("ni,ij,nj->n", pts, a, pts) + pts @ b, a


def complete_rows(geo: Geometry, variant: str) -> np.ndarray:
    pts = geo.cloud.points
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    dist = np.minimum(pts - lo, hi - pts).min(axis=1)
    reach = REACH.get(VARIANTS[variant][0], 1) * geo.kernel.support * geo.h
    return geo.cloud.interior & (dist >= reach - 1e-12 * geo.cloud.spacing)


def relative_residual(
    matrix: sp.csr_matrix, p: np.ndarray, target: np.ndarray | float, rows: np.ndarray
) -> float:
    """max over rows of |(L p)_I - target_I| / (|L| |p|)_I: the residual against the cancellation
    scale."""
    assert rows.any()
    scale = abs(matrix) @ np.abs(p)
    res = np.abs(matrix @ p - target)
    return float((res[rows] / scale[rows]).max())


# ---- the shared body -----------------------------------------------------------------------------


@pytest.mark.parametrize("dim", [1, 2, 3])
@pytest.mark.parametrize("kind", ["lattice", "jitter"])
def test_zero_row_sums_and_csr(variant, dim, kind):
    eta = 1.3
    geo = geometry(dim, kind, eta)
    matrix = constant_tensor_matrix(variant, dim, kind, eta)
    assert sp.issparse(matrix) and matrix.format == "csr" and matrix.shape == (geo.n, geo.n)
    rows = geo.cloud.interior
    sums = matrix @ np.ones(geo.n)
    scale = abs(matrix) @ np.ones(geo.n)
    assert (np.abs(sums[rows]) <= 1e-12 * scale[rows]).all()


@pytest.mark.parametrize("dim", [1, 2, 3])
@pytest.mark.parametrize("kind", CLOUDS)
def test_linear_exactness(variant, dim, kind):
    geo = geometry(dim, kind, 1.3)
    matrix = constant_tensor_matrix(variant, dim, kind, 1.3)
    pts = geo.cloud.points
    p = pts @ np.linspace(1.0, -0.6, dim) + 0.3
    outcome = expectation(LINEAR, variant, kind)
    error = relative_residual(matrix, p, 0.0, geo.cloud.interior)
    check_exactness(outcome, error, variant)


@pytest.mark.parametrize(("dim", "eta"), [(2, 1.3), (2, 2.0), (3, 1.3)])
@pytest.mark.parametrize("kind", CLOUDS)
def test_quadratic_exactness_full_tensor(variant, dim, eta, kind):
    geo = geometry(dim, kind, eta)
    tensor = full_tensor(dim)
    matrix = constant_tensor_matrix(variant, dim, kind, eta)
    p, a = quadratic(dim, geo.cloud.points)
    target = 2.0 * np.trace(tensor @ a)
    outcome = expectation(QUADRATIC, variant, kind)
    error = relative_residual(matrix, p, target, complete_rows(geo, variant))
    check_exactness(outcome, error, variant)


@pytest.mark.parametrize("dim", [2, 3])
def test_quadratic_exactness_isotropic_lattice(variant, dim):
    geo = geometry(dim, "lattice", 1.3)
    matrix = constant_tensor_matrix(variant, dim, "lattice", 1.3, isotropic=True)
    p, a = quadratic(dim, geo.cloud.points)
    outcome = QUADRATIC_ISOTROPIC_LATTICE.get(variant, EXACT)
    error = relative_residual(matrix, p, 2.0 * 1.3 * np.trace(a), complete_rows(geo, variant))
    check_exactness(outcome, error, variant)


@pytest.mark.parametrize("variant_name", [v for v in VARIANTS if VARIANTS[v][0] != "mfdm"])
def test_info_names_the_scheme_and_its_options(variant_name):
    name, options = VARIANTS[variant_name]
    info: dict = {}
    matrix = assemble(
        name, geometry(2, "lattice", 1.3), [[1.5, 0.5], [0.5, 1.5]], info=info, **options
    )
    assert info["scheme"] == name and info["nnz"] == matrix.nnz
    for key, value in options.items():
        assert info[key] == value


def test_every_registered_scheme_has_a_variant():
    # voronoi and ntpfa are not kernel schemes (their own cells, 2D/3D): their exactness and
    # properties are tested in test_voronoi.py and tests/operators/ntpfa.
    assert set(SCHEMES) - {"voronoi", "ntpfa"} <= {name for name, _ in VARIANTS.values()}


# ---- registry ------------------------------------------------------------------------------------


def test_unknown_scheme_lists_the_known_ones():
    cloud = anisph.lattice((5, 5))
    with pytest.raises(ValueError, match="unknown") as err:
        assemble("brookshow", cloud, 1.0)
    for name in SCHEMES:
        assert name in str(err.value)
    with pytest.raises(ValueError, match="known schemes"):
        get_scheme(3)


def test_public_entry_point():
    assert anisph.SCHEMES == SCHEMES
    cloud = anisph.lattice((9, 9))
    a = anisph.assemble("lukyanov-vuik", cloud, [[1.5, 0.5], [0.5, 1.5]], eta=1.3)
    # One default gradient for the entry point, the Geometry and anisph.solve.
    b = assemble(
        "lukyanov-vuik", Geometry(cloud, 1.3), TensorField.constant([[1.5, 0.5], [0.5, 1.5]])
    )
    assert abs(a - b).max() == 0.0


def test_bad_options_are_refused():
    geo = geometry(2, "lattice", 1.3)
    with pytest.raises(ValueError, match="mean"):
        assemble("brookshaw", geo, 1.0, mean="geometric")
    with pytest.raises(ValueError, match="mean"):
        assemble("lukyanov-vuik", geo, 1.0, mean="geometric")
    with pytest.raises(ValueError, match="'full-moment' has no option 'mean'"):
        assemble("full-moment", geo, 1.0, mean="harmonic")


# ---- Brookshaw and Schwaiger ---------------------------------------------------------------------


def reference_kernel_sum(cloud, eta: float) -> sp.csr_matrix:
    """sum_J V_J F_IJ (p_J - p_I) built independently of anisph's pair list and assembly."""
    h = eta * cloud.spacing
    pairs = cKDTree(cloud.points).query_pairs(2 * h, output_type="ndarray")
    i = np.concatenate([pairs[:, 0], pairs[:, 1]])
    j = np.concatenate([pairs[:, 1], pairs[:, 0]])
    r = np.linalg.norm(cloud.points[j] - cloud.points[i], axis=1)
    keep = r < 2 * h
    i, j, r = i[keep], j[keep], r[keep]
    a = cloud.volumes[j] * CubicSpline(cloud.dim).gradient_factor(r, h)
    off = sp.csr_matrix((a, (i, j)), shape=(cloud.n, cloud.n))
    return (off - sp.diags(np.asarray(off.sum(axis=1)).ravel())).tocsr()


@pytest.mark.parametrize("mean", ["harmonic", "arithmetic"])
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_brookshaw_constant_m_reduces_to_2m_kernel_sum(mean, dim):
    geo = geometry(dim, "jitter", 1.3)
    m = 0.37
    matrix = assemble("brookshaw", geo, m, mean=mean)
    reference = 2.0 * m * reference_kernel_sum(geo.cloud, 1.3)
    assert abs(matrix - reference).max() <= 1e-13 * abs(reference).max()


def heterogeneous_m(pts: np.ndarray) -> np.ndarray:
    return np.exp(2.0 * np.sin(3.0 * pts[:, 0]) + pts[:, -1])


@pytest.mark.parametrize(
    ("name", "options"),
    [
        ("brookshaw", {"mean": "harmonic"}),
        ("brookshaw", {"mean": "arithmetic"}),
        ("schwaiger", {"normalised_only": True}),
    ],
)
@pytest.mark.parametrize("dim", [2, 3])
def test_z_pattern_with_heterogeneous_m(name, options, dim):
    geo = geometry(dim, "jitter", 1.3)
    matrix = assemble(name, geo, heterogeneous_m, **options)
    coo = (-matrix).tocoo()
    off = coo.row != coo.col
    assert (coo.data[off] <= 0).all()
    assert (coo.data[~off] > 0).all()


def test_schwaiger_n_term_breaks_the_z_pattern_next_to_the_boundary():
    geo = geometry(2, "lattice", 1.3)
    coo = (-assemble("schwaiger", geo, 1.0)).tocoo()
    wrong = (coo.row != coo.col) & (coo.data > 1e-12 * np.abs(coo.data).max())
    assert wrong.any()
    assert not complete_rows(geo, "schwaiger")[coo.row[wrong]].any()


@pytest.mark.parametrize("mean", ["harmonic", "arithmetic"])
def test_brookshaw_volume_scaled_matrix_is_symmetric(mean):
    geo = geometry(2, "jitter", 1.3)
    scaled = sp.diags(geo.cloud.volumes) @ assemble("brookshaw", geo, heterogeneous_m, mean=mean)
    assert abs(scaled - scaled.T).max() <= 1e-14 * abs(scaled).max()


def test_brookshaw_sees_only_the_trace():
    geo = geometry(2, "jitter", 1.3)
    full = assemble("brookshaw", geo, [[1.5, 0.5], [0.5, 1.5]])
    iso = assemble("brookshaw", geo, 1.5)
    assert abs(full - iso).max() <= 1e-14 * abs(iso).max()


def test_schwaiger_refuses_particles_without_neighbours():
    pts = np.vstack([anisph.lattice((6, 6)).points, [[5.0, 5.0]]])
    cloud = anisph.ParticleCloud(pts, volumes=np.full(len(pts), 0.04), spacing=0.2)
    with pytest.raises(ValueError, match="particle 36"):
        assemble("schwaiger", cloud, 1.0, eta=1.3, normalised_only=True)


# ---- Lukyanov-Vuik and the two-step operator
# -------------------------------------------------------


def test_lukyanov_vuik_isotropic_skips_the_deviatoric_product():
    geo = geometry(2, "jitter", 1.3)
    info: dict = {}
    lv = assemble("lukyanov-vuik", geo, heterogeneous_m, info=info)
    assert info["deviatoric"] is False
    assert abs(lv - assemble("schwaiger", geo, heterogeneous_m)).max() == 0.0
    assert lv.nnz == geo.pattern.nnz
    assemble("lukyanov-vuik", geo, [[1.5, 0.5], [0.5, 1.5]], info=info)
    assert info["deviatoric"] is True


@pytest.mark.parametrize("dim", [2, 3])
def test_two_step_has_the_checkerboard_null_mode_lukyanov_vuik_does_not(dim):
    geo = geometry(dim, "lattice", 1.3)
    n = lattice_size(dim, 1.3)
    index = np.stack(np.meshgrid(*[np.arange(n)] * dim, indexing="ij"), axis=-1).reshape(-1, dim)
    checker = (-1.0) ** index.sum(axis=1)
    mobility = TensorField.constant(full_tensor(dim))
    rows = complete_rows(geo, "two-step")
    two_step = assemble("two-step", geo, mobility)
    assert relative_residual(two_step, checker, 0.0, rows) <= 1e-12
    lv = assemble("lukyanov-vuik", geo, mobility)
    response = np.abs(lv @ checker)[rows] / (abs(lv) @ np.ones(geo.n))[rows]
    assert response.min() > 0.1


# ---- full-moment ---------------------------------------------------------------------------------


def test_full_moment_coefficients_solve_the_moment_system():
    geo = geometry(3, "jitter", 1.3)
    tensor = full_tensor(3)
    b = moment_coefficients(geo, tensor)
    np.testing.assert_array_equal(b, np.swapaxes(b, 1, 2))
    pairs = geo.pairs
    for particle in (0, geo.n // 2, geo.n - 1):
        sel = slice(pairs.indptr[particle], pairs.indptr[particle + 1])
        x = pairs.x[sel]
        weight = geo.vf[sel] / pairs.r[sel] ** 2
        t = np.einsum("p,pa,pb,pc,pd->abcd", weight, x, x, x, x)
        np.testing.assert_allclose(
            np.einsum("ab,cdab->cd", b[particle], t), tensor, rtol=1e-10, atol=1e-12
        )


def test_full_moment_reports_singular_moment_systems():
    lat = anisph.lattice((6, 6)).points
    line = np.array([[3.0, 3.0], [3.2, 3.0], [3.4, 3.0]])
    pts = np.vstack([lat, line])
    cloud = anisph.ParticleCloud(pts, volumes=np.full(len(pts), 0.04), spacing=0.2)
    with pytest.raises(ValueError, match=r"fourth-moment.*particle 36.*\[36, 37, 38\]"):
        assemble("full-moment", cloud, 1.0, eta=1.3)
    with pytest.raises(ValueError, match="tensors must have shape"):
        moment_coefficients(Geometry(anisph.lattice((5, 5)), 1.3, gradient=SPECIFIED), np.eye(3))


def test_full_moment_is_consistent_on_smooth_map():
    tensor = full_tensor(2)
    errors, steps = [], []
    for n in (21, 41, 81):
        geo = Geometry(anisph.smooth_map(anisph.lattice((n, n)), 0.06), 1.3, gradient=SPECIFIED)
        pts = geo.cloud.points
        p, a = quadratic(2, pts)
        target = 2.0 * np.trace(tensor @ a)
        # 0.25 clears 2h and the 4 dx band where the cloud's Shepard volumes (eta 2) are truncated.
        far = np.minimum(pts, 1.0 - pts).min(axis=1) >= 0.25
        residual = assemble("full-moment", geo, TensorField.constant(tensor)) @ p - target
        errors.append(np.abs(residual[far]).max() / abs(target))
        steps.append(1.0 / (n - 1))
    order = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    assert errors[0] > 1e-6
    assert order >= 1.8


# ---- heterogeneous smooth tensor: truncation error under refinement ------------------------------


def smooth_tensor(pts: np.ndarray) -> np.ndarray:
    x, y = pts.T
    out = np.empty((len(pts), 2, 2))
    out[:, 0, 0] = 2.0 + x**2
    out[:, 1, 1] = 1.0 + y**2 + x
    out[:, 0, 1] = out[:, 1, 0] = 0.5 * x * y
    return out


def manufactured(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """p = sin(pi x) cos(pi y) and div(M grad p) for smooth_tensor, by hand."""
    x, y = pts.T
    pi = math.pi
    a, c, b = 2.0 + x**2, 1.0 + y**2 + x, 0.5 * x * y
    a_x, c_y, b_x, b_y = 2.0 * x, 2.0 * y, 0.5 * y, 0.5 * x
    p = np.sin(pi * x) * np.cos(pi * y)
    p_x = pi * np.cos(pi * x) * np.cos(pi * y)
    p_y = -pi * np.sin(pi * x) * np.sin(pi * y)
    p_xx = p_yy = -(pi**2) * p
    p_xy = -(pi**2) * np.cos(pi * x) * np.sin(pi * y)
    flux_div = a_x * p_x + a * p_xx + b_x * p_y + 2.0 * b * p_xy + b_y * p_x + c_y * p_y + c * p_yy
    return p, flux_div


def truncation_order(name: str, sizes: tuple[int, ...], band) -> tuple[float, list[float]]:
    errors, steps = [], []
    for n in sizes:
        geo = Geometry(anisph.lattice((n, n)), 1.3, gradient=SPECIFIED)
        pts = geo.cloud.points
        p, exact = manufactured(pts)
        rows = geo.cloud.interior & (np.minimum(pts, 1.0 - pts).min(axis=1) >= band(geo) - 1e-12)
        residual = assemble(name, geo, smooth_tensor) @ p - exact
        errors.append(float(np.abs(residual[rows]).max()))
        steps.append(1.0 / (n - 1))
    return float(np.polyfit(np.log(steps), np.log(errors), 1)[0]), errors


@pytest.mark.parametrize("name", ["lukyanov-vuik", "full-moment"])
def test_truncation_error_heterogeneous_tensor_fixed_band(name):
    # A fixed band 0.25 >= 4h on every level: LV's deviatoric product differentiates the
    # first-order one-sided gradients of the particles within 2h of the boundary, an O(1)
    # truncation error on rows 2h..4h from it.
    order, errors = truncation_order(name, (25, 49, 97), lambda geo: 0.25)
    assert errors[-1] < errors[0]
    assert order >= 1.8, errors


def test_truncation_error_full_moment_up_to_2h_from_the_boundary():
    order, errors = truncation_order(
        "full-moment", (33, 65, 129), lambda geo: geo.kernel.support * geo.h
    )
    assert order >= 1.8, errors


def test_full_moment_needs_the_divergence_term():
    geo = Geometry(anisph.lattice((49, 49)), 1.3, gradient=SPECIFIED)
    info: dict = {}
    matrix = assemble("full-moment", geo, smooth_tensor, info=info)
    assert info["divergence_term"] is True
    pts = geo.cloud.points
    p, exact = manufactured(pts)
    far = np.minimum(pts, 1.0 - pts).min(axis=1) >= 0.25
    with_term = np.abs(matrix @ p - exact)[far].max()
    div_m = geo.tensor_divergence(smooth_tensor(pts))
    gradient = geo.gradient_matrix
    without = (
        matrix - sp.diags(div_m[:, 0]) @ gradient[0::2] - sp.diags(div_m[:, 1]) @ gradient[1::2]
    )
    assert np.abs(without @ p - exact)[far].max() > 10 * with_term


def test_two_step_matrix_constant_and_per_particle_tensors_agree():
    from anisph.operators.two_step import two_step_matrix

    geo = geometry(3, "jitter", 1.3)
    tensor = full_tensor(3)
    constant = two_step_matrix(geo, tensor)
    per_particle = two_step_matrix(geo, np.broadcast_to(tensor, (geo.n, 3, 3)))
    assert abs(constant - per_particle).max() <= 1e-13 * abs(constant).max()
    with pytest.raises(ValueError, match="tensors must have shape"):
        two_step_matrix(geo, np.eye(2))
