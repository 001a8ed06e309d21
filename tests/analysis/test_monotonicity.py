"""Monotonicity analysis: M-matrix certificate, core/perturbation split, Bouchon margin, DMP
(theory §8)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

import anisph
from anisph.analysis import monotonicity as mono
from anisph.cases.fvca5 import fvca5_test3_dirichlet
from anisph.core.sph import Geometry
from anisph.operators import assemble

EPS = np.finfo(np.float64).eps
FVCA5_K = anisph.TensorField.rotated(angle=40.0, eigenvalues=(1.0, 1e-3))


def laplacian_1d(n: int) -> sp.csr_matrix:
    """[-1, 2, -1] with identity rows at both ends (Dirichlet)."""
    A = sp.diags([-np.ones(n - 1), 2.0 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1], format="lil")
    for k in (0, n - 1):
        A[k, :] = 0.0
        A[k, k] = 1.0
    return sp.csr_matrix(A)


def dense_monotone(A: sp.spmatrix) -> bool:
    """A^{-1} >= 0 from an independent dense solve (False if A is singular)."""
    a = A.toarray()
    if np.linalg.matrix_rank(a) < a.shape[0]:
        return False
    inv = np.linalg.inv(a)
    return bool(inv.min() >= -1e-10 * np.abs(inv).max())


def random_cloud(n_side: int, seed: int) -> anisph.ParticleCloud:
    """Lattice points on the faces of the unit square, uniformly random points inside (Shepard
    volumes)."""
    edge = anisph.lattice((n_side, n_side))
    rng = np.random.default_rng(seed)
    inner = rng.uniform(0.02, 0.98, size=((n_side - 2) ** 2, 2))
    pts = np.vstack([edge.points[edge.boundary], inner])
    mask = np.zeros(len(pts), dtype=bool)
    mask[: int(edge.boundary.sum())] = True
    return anisph.ParticleCloud(pts, boundary=mask, spacing=edge.spacing)


def dirichlet_system(
    scheme: str, cloud: anisph.ParticleCloud, mobility, **options
) -> sp.csr_matrix:
    return mono.identity_rows(-assemble(scheme, cloud, mobility, **options), cloud.boundary)


def heterogeneous_m(points: np.ndarray) -> np.ndarray:
    return 1.0 + 9.0 * (points[:, 0] > 0.5) + points[:, 1] ** 2


# ---- certificate on hand-made matrices -----------------------------------------------------------


def test_wcdd_laplacian_is_m_matrix():
    A = laplacian_1d(40)
    r = mono.certificate(A, dense_check=True)
    assert r.is_z_matrix and r.wrong_sign_count == 0 and r.wrong_sign_fraction == 0.0
    assert r.is_weakly_diagonally_dominant
    assert r.strictly_dominant_count == 2
    assert r.is_m_matrix and r.m_matrix_decided
    assert "chained" in r.reason
    assert r.inverse_nonnegative is True and r.inverse_min_ratio >= 0.0
    a = A.toarray()
    np.testing.assert_allclose(r.row_sums, a.sum(axis=1), atol=0)
    off = np.abs(a - np.diag(np.diag(a))).sum(axis=1)
    np.testing.assert_array_equal(r.diagonal_dominance, np.diag(a) - off)
    assert r.offdiagonal_count == np.count_nonzero(a - np.diag(np.diag(a)))
    assert dense_monotone(A)


def test_weakly_dominant_but_not_chained_is_singular():
    # a Dirichlet chain plus a disconnected 3-node block with zero row sums (a Neumann graph
    # Laplacian)
    block = sp.csr_matrix(np.array([[2.0, -1.0, -1.0], [-1.0, 2.0, -1.0], [-1.0, -1.0, 2.0]]))
    A = sp.block_diag([laplacian_1d(6), block], format="csr")
    r = mono.certificate(A, dense_check=True)
    assert r.is_z_matrix and r.is_weakly_diagonally_dominant
    assert not r.is_m_matrix and r.m_matrix_decided
    assert "not weakly chained" in r.reason and "3 row(s)" in r.reason
    kernel = np.r_[np.zeros(6), np.ones(3)]
    np.testing.assert_allclose(A @ kernel, 0.0, atol=1e-15)
    assert r.inverse_nonnegative is False
    assert math.isnan(r.inverse_min_ratio)


@pytest.mark.parametrize(
    "rows, expected",
    [
        # 0 -> 1 -> 2 with row 2 strict: every row walks to it
        ([[1.0, -1.0, 0.0], [-1.0, 1.5, -0.5], [0.0, 0.0, 1.0]], True),
        # the strict row 2 points at {0, 1}, but {0, 1} only point at each other: singular
        ([[1.0, -1.0, 0.0], [-1.0, 1.0, 0.0], [-0.5, 0.0, 1.0]], False),
    ],
)
def test_chain_follows_the_direction_of_the_walk(rows, expected):
    A = sp.csr_matrix(np.array(rows))
    r = mono.certificate(A)
    assert r.m_matrix_decided
    assert r.is_m_matrix is expected
    assert dense_monotone(A) is expected


def test_one_positive_offdiagonal_is_reported():
    A = sp.lil_matrix(laplacian_1d(12))
    A[5, 6] = 0.125
    A = sp.csr_matrix(A)
    a = A.toarray()
    off = a - np.diag(np.diag(a))
    r = mono.certificate(A)
    assert not r.is_z_matrix and not r.is_m_matrix and r.m_matrix_decided
    assert r.wrong_sign_count == 1
    assert r.wrong_sign_fraction == pytest.approx(1.0 / np.count_nonzero(off), rel=1e-15)
    assert r.wrong_sign_mass == 0.125
    assert r.wrong_sign_mass_relative == pytest.approx(0.125 / np.abs(off).sum(), rel=1e-15)
    assert r.worst_rows == ((5, 0.125),)
    assert r.reason.startswith("not a Z-matrix: 1 positive")


def test_worst_rows_are_the_largest_positive_entries_one_per_row():
    a = -np.ones((6, 6)) + 8.0 * np.eye(6)
    a[1, 2], a[1, 4], a[3, 0], a[5, 1] = 0.5, 0.25, 0.75, 0.1
    r = mono.certificate(sp.csr_matrix(a), worst=2)
    assert r.wrong_sign_count == 4
    assert r.worst_rows == ((3, 0.75), (1, 0.5))
    assert mono.certificate(sp.csr_matrix(a), worst=0).worst_rows == ()
    # empty rows between the positive ones
    b = sp.csr_matrix(
        (np.array([0.5, 1.0, 0.25, 2.0]), (np.array([1, 1, 4, 4]), np.array([3, 1, 0, 4]))),
        shape=(6, 6),
    )
    assert mono.certificate(b).worst_rows == ((1, 0.5), (4, 0.25))


def test_z_matrix_not_diagonally_dominant_is_undecided_without_dense_check():
    A = sp.csr_matrix(np.array([[1.0, -2.0], [0.0, 1.0]]))  # an M-matrix: A^{-1} = [[1, 2], [0, 1]]
    r = mono.certificate(A)
    assert not r.is_m_matrix and not r.m_matrix_decided
    assert "not weakly diagonally dominant" in r.reason and "dense_check" in r.reason
    rd = mono.certificate(A, dense_check=True)
    assert rd.is_m_matrix and rd.m_matrix_decided and rd.inverse_nonnegative


def test_nonpositive_diagonal_is_not_an_m_matrix():
    r = mono.certificate(sp.csr_matrix(np.array([[-1.0, 0.0], [0.0, 1.0]])))
    assert r.is_z_matrix and not r.is_m_matrix and r.m_matrix_decided
    assert "row 0" in r.reason


def test_rounding_of_zero_row_sums_does_not_certify_a_singular_matrix():
    # a Neumann Laplacian with random weights: zero row sums only up to rounding
    rng = np.random.default_rng(3)
    n = 30
    w = sp.random(n, n, density=0.3, random_state=rng, format="csr")
    w = sp.csr_matrix(w + w.T + sp.diags(np.ones(n - 1), 1) + sp.diags(np.ones(n - 1), -1))
    w.setdiag(0.0)
    w.eliminate_zeros()
    A = sp.csr_matrix(sp.diags(np.asarray(w.sum(axis=1)).ravel()) - w)
    r = mono.certificate(A)
    assert r.strictly_dominant_count == 0
    assert not r.is_m_matrix and "not weakly chained" in r.reason


def test_certificate_agrees_with_dense_inverse_on_random_wdd_z_matrices():
    rng = np.random.default_rng(20240601)
    verdicts = []
    for _ in range(150):
        n = int(rng.integers(2, 25))
        off = -rng.uniform(0.1, 1.0, (n, n)) * (rng.random((n, n)) < rng.uniform(0.05, 0.4))
        np.fill_diagonal(off, 0.0)
        excess = np.where(rng.random(n) < rng.uniform(0.0, 0.3), rng.uniform(0.1, 1.0, n), 0.0)
        a = off + np.diag(np.abs(off).sum(axis=1) + excess)
        A = sp.csr_matrix(a)
        r = mono.certificate(A, dense_check=True)
        assert r.is_weakly_diagonally_dominant and r.m_matrix_decided
        assert r.is_m_matrix == dense_monotone(A), (n, r.reason)
        assert r.inverse_nonnegative == r.is_m_matrix
        verdicts.append(r.is_m_matrix)
    assert 0.1 < np.mean(verdicts) < 0.9  # both outcomes exercised


def test_accepts_any_sparse_format_and_does_not_modify_it():
    A = laplacian_1d(10)
    for fmt in (sp.coo_matrix, sp.csc_matrix, sp.lil_matrix, sp.csr_array, sp.coo_array):
        m = fmt(A)
        assert mono.certificate(m).is_m_matrix
    # duplicates in COO are summed
    coo = sp.coo_matrix(([1.0, 1.0, -1.0, 2.0], ([0, 0, 1, 1], [0, 0, 0, 1])), shape=(2, 2))
    r = mono.certificate(coo)
    assert r.is_m_matrix and r.diagonal_dominance[0] == 2.0
    L = assemble("brookshaw", anisph.lattice((6, 6)), 1.0)
    before = L.copy()
    mono.certificate(L)
    assert (L != before).nnz == 0


@pytest.mark.parametrize(
    "bad, exc, word",
    [
        (np.eye(3), TypeError, "A must be a scipy.sparse"),
        (sp.csr_matrix(np.ones((2, 3))), ValueError, "A must be square"),
        (sp.csr_matrix(np.array([[1.0, np.nan], [0.0, 1.0]])), ValueError, "non-finite"),
        (sp.csr_matrix(np.array([[1.0 + 1j, 0.0], [0.0, 1.0]])), TypeError, "real dtype"),
    ],
)
def test_certificate_rejects_bad_matrices(bad, exc, word):
    with pytest.raises(exc, match=word):
        mono.certificate(bad)


def test_certificate_rejects_bad_options():
    with pytest.raises(ValueError, match="dense_check needs n <= 3000"):
        mono.certificate(sp.identity(3001, format="csr"), dense_check=True)
    with pytest.raises(ValueError, match="worst"):
        mono.certificate(laplacian_1d(4), worst=-1)
    with pytest.raises(ValueError, match="rtol"):
        mono.certificate(laplacian_1d(4), rtol=-1e-3)


def test_summary_is_json_ready():
    import json

    r = mono.certificate(laplacian_1d(5), dense_check=True)
    s = json.loads(json.dumps(r.summary()))
    assert s["is_m_matrix"] is True and s["n"] == 5


# ---- Brookshaw with Dirichlet rows: certified M-matrices -----------------------------------------


CLOUDS = {
    "lattice": lambda: anisph.lattice((15, 15)),
    "jitter-0.3": lambda: anisph.jitter(anisph.lattice((15, 15)), amplitude=0.3, seed=1),
    "random": lambda: random_cloud(15, seed=2),
}


@pytest.mark.parametrize("cloud_name", sorted(CLOUDS))
@pytest.mark.parametrize("mean", ["harmonic", "arithmetic"])
def test_brookshaw_with_dirichlet_rows_is_certified_m_matrix(cloud_name, mean):
    cloud = CLOUDS[cloud_name]()
    A = dirichlet_system(
        "brookshaw", cloud, anisph.TensorField.from_callable(heterogeneous_m), mean=mean
    )
    r = mono.certificate(A, dense_check=True)
    assert r.is_z_matrix and r.is_weakly_diagonally_dominant
    assert r.is_m_matrix and r.m_matrix_decided, r.reason
    assert r.strictly_dominant_count == int(cloud.boundary.sum())
    assert r.inverse_nonnegative is True
    assert dense_monotone(A)


def test_brookshaw_certificate_scales_to_large_clouds():
    cloud = anisph.jitter(anisph.lattice((120, 120)), amplitude=0.3, seed=0)
    r = mono.certificate(dirichlet_system("brookshaw", cloud, 1.0))
    assert r.is_m_matrix and r.n == 14400


def test_brookshaw_without_dirichlet_rows_is_singular():
    L = assemble("brookshaw", anisph.lattice((8, 8)), 1.0)
    r = mono.certificate(-L)
    assert r.is_z_matrix and not r.is_m_matrix and "not weakly chained" in r.reason


# ---- Lukyanov-Vuik: not a Z-matrix at strong anisotropy ------------------------------------------


def test_lukyanov_vuik_strong_anisotropy_is_not_a_z_matrix():
    cloud = anisph.lattice((15, 15))
    A = dirichlet_system("lukyanov-vuik", cloud, FVCA5_K)
    r = mono.certificate(A, dense_check=True)
    a = A.toarray()
    off = a - np.diag(np.diag(a))
    assert not r.is_z_matrix and not r.is_m_matrix
    assert r.wrong_sign_count == np.count_nonzero(off > 0) > 0
    assert r.wrong_sign_fraction == pytest.approx(
        np.count_nonzero(off > 0) / np.count_nonzero(off), rel=1e-12
    )
    assert r.wrong_sign_fraction > 0
    assert r.wrong_sign_mass == pytest.approx(off[off > 0].sum(), rel=1e-12)
    assert "not a Z-matrix" in r.reason
    for row, value in r.worst_rows:
        assert value == off[row].max() > 0
    assert r.inverse_nonnegative == dense_monotone(A)


# ---- core / perturbation split -------------------------------------------------------------------


def test_split_is_the_entrywise_difference():
    A = sp.csr_matrix(np.array([[4.0, -1.0, 0.5], [-1.0, 4.0, -1.0], [0.25, -1.0, 4.0]]))
    core = sp.csr_matrix(np.array([[4.0, -1.0, 0.0], [-1.0, 4.0, -1.0], [0.0, -1.0, 4.0]]))
    c, p = mono.split(A, core)
    np.testing.assert_array_equal(p.toarray(), [[0.0, 0.0, 0.5], [0.0, 0.0, 0.0], [0.25, 0.0, 0.0]])
    np.testing.assert_array_equal((c + p).toarray(), A.toarray())
    assert p.nnz == 2
    with pytest.raises(ValueError, match="A_core must have the shape"):
        mono.split(A, sp.identity(2, format="csr"))
    with pytest.raises(TypeError, match="A_core must be a scipy.sparse"):
        mono.split(A, np.eye(3))


@pytest.mark.parametrize("scheme", ["lukyanov-vuik", "schwaiger"])
@pytest.mark.parametrize("distort", [False, True])
def test_scheme_split(scheme, distort):
    cloud = anisph.lattice((13, 13))
    if distort:
        cloud = anisph.jitter(cloud, amplitude=0.3, seed=4)
    s = mono.scheme_split(scheme, cloud, FVCA5_K)
    A, core, pert = s.matrix.toarray(), s.core.toarray(), s.perturbation.toarray()
    # the split reproduces A to one rounding per entry
    assert np.all(np.abs(core + pert - A) <= 2 * EPS * (np.abs(A) + np.abs(core)))
    # A is the scheme's -L with Dirichlet rows
    L = assemble(scheme, cloud, FVCA5_K).toarray()
    inner = cloud.interior
    np.testing.assert_array_equal(A[inner], -L[inner])
    np.testing.assert_array_equal(A[~inner], np.eye(cloud.n)[~inner])
    assert not np.any(pert[~inner])
    rc = mono.certificate(s.core, dense_check=True)
    assert rc.is_m_matrix and rc.m_matrix_decided and rc.inverse_nonnegative, rc.reason


@pytest.mark.parametrize("scheme", ["lukyanov-vuik", "schwaiger"])
def test_perturbation_is_the_first_moment_term_on_linear_fields(scheme):
    # On a linear p the deviatoric part vanishes (corrected gradient exact, divergence of a constant
    # is 0), so A_pert p = 2 m_I kappa_I N_I . grad p on interior rows, from the geometry alone.
    cloud = anisph.lattice((13, 13))
    geometry = Geometry(cloud)
    M = np.array([[1.5, 0.5], [0.5, 1.5]])
    s = mono.scheme_split(scheme, geometry, M)
    grad = np.array([0.3, -0.7])
    p = cloud.points @ grad
    kappa = 2.0 / np.trace(geometry.gamma, axis1=1, axis2=2)
    m = np.trace(M) / 2.0
    expected = 2.0 * m * kappa * (geometry.first_moment @ grad)
    got = s.perturbation @ p
    inner = cloud.interior
    np.testing.assert_allclose(got[inner], expected[inner], atol=1e-10 * np.abs(expected).max())
    assert np.abs(expected[inner]).max() > 1.0  # the truncated support makes N_I nonzero
    assert not np.any(got[~inner])


def test_scheme_split_without_correction_term_has_zero_perturbation():
    s = mono.scheme_split("lukyanov-vuik", anisph.lattice((9, 9)), 2.0, normalised_only=True)
    assert s.perturbation.nnz == 0


def test_scheme_split_rejects_schemes_without_spherical_core():
    with pytest.raises(ValueError, match="brookshaw.*no spherical Brookshaw core"):
        mono.scheme_split("brookshaw", anisph.lattice((5, 5)), 1.0)


# ---- Bouchon's margin ----------------------------------------------------------------------------


def test_bouchon_margin_by_hand_and_the_theorem_holds():
    n = 5
    core = sp.csr_matrix(sp.diags([-np.ones(n - 1), 4.0 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1]))
    # m = 4, eta = 4 / 1, M = n - 1 = 4 (a path), C = 1 / (4^4 * 4 * e)
    c_hand = 1.0 / (4.0**4 * 4.0 * math.e)
    rng = np.random.default_rng(0)
    direction = rng.uniform(-1.0, 1.0, (n, n))
    direction /= np.abs(direction).sum(axis=1).max()
    pert = sp.csr_matrix(0.5 * c_hand * 4.0 * direction)  # ||pert||_inf = C m / 2
    b = mono.bouchon_margin(core, pert)
    assert b["core_min_diagonal"] == 4.0 and b["eta"] == 4.0
    assert b["diameter"] == 4.0 and b["diameter_exact"] and b["core_irreducible"]
    assert b["log10_C"] == pytest.approx(math.log10(c_hand), rel=1e-12)
    assert b["margin"] == pytest.approx(0.5, rel=1e-12) and b["satisfied"]
    assert dense_monotone(core + pert)


def test_bouchon_margin_zero_perturbation_and_errors():
    core = laplacian_1d(6)
    b = mono.bouchon_margin(core, sp.csr_matrix((6, 6)))
    assert b["margin"] == 0.0 and b["satisfied"] and not b["core_irreducible"]
    with pytest.raises(ValueError, match="no off-diagonal"):
        mono.bouchon_margin(sp.identity(3, format="csr"), sp.csr_matrix((3, 3)))
    with pytest.raises(ValueError, match="zero diagonal entry at row 1"):
        mono.bouchon_margin(
            sp.csr_matrix(np.array([[1.0, -1.0], [-1.0, 0.0]])), sp.csr_matrix((2, 2))
        )
    with pytest.raises(ValueError, match="A_pert must have the shape"):
        mono.bouchon_margin(core, sp.csr_matrix((5, 5)))


def test_bouchon_margin_on_lukyanov_vuik_is_finite_and_fails_where_a_is_not_monotone():
    cloud = anisph.lattice((13, 13))
    s = mono.scheme_split("lukyanov-vuik", cloud, FVCA5_K)
    b = mono.bouchon_margin(s.core, s.perturbation)
    assert all(
        math.isfinite(b[k]) for k in ("pert_norm_inf", "eta", "diameter", "log10_C", "log10_margin")
    )
    assert b["eta"] >= 1.0 and b["diameter"] >= 1.0
    # Bouchon's condition is sufficient for A^{-1} >= 0: where the dense check finds a negative
    # entry, the condition cannot hold.
    assert not mono.certificate(s.matrix, dense_check=True).inverse_nonnegative
    assert not b["satisfied"] and b["log10_margin"] > 0


def test_graph_diameter_exact_and_bounds():
    path = laplacian_1d(3001)
    lo, hi = mono.graph_diameter(path)
    assert lo == 3000.0 and lo <= hi <= 6000.0
    grid = dirichlet_system("brookshaw", anisph.lattice((12, 12)), 1.0)
    exact = mono.graph_diameter(grid)
    lo, hi = mono.graph_diameter(grid, exact_max=0)
    assert exact[0] == exact[1] and lo <= exact[0] <= hi
    disconnected = sp.block_diag([laplacian_1d(4), laplacian_1d(4)], format="csr")
    assert mono.graph_diameter(disconnected) == (math.inf, math.inf)


# ---- discrete maximum principle ------------------------------------------------------------------


def make_pressure():
    cloud = anisph.lattice((6, 6))
    p = cloud.points[:, 0] * 0.5 + cloud.points[:, 1] * 0.4
    p[cloud.boundary] = 7.0  # boundary values are not checked by default
    inner = np.flatnonzero(cloud.interior)
    low, high = int(inner[3]), int(inner[10])
    p[low] = -0.1
    p[high] = 1.25
    return cloud, p, low, high


def test_dmp_on_a_hand_made_pressure():
    cloud, p, low, high = make_pressure()
    r = mono.dmp((p, cloud), 0.0, 1.0)
    assert r.count == 2 and not r.ok
    np.testing.assert_array_equal(r.indices, sorted([low, high]))
    np.testing.assert_array_equal(r.positions, cloud.points[sorted([low, high])])
    assert r.umin == -0.1 and r.umax == 1.25
    assert r.undershoot == pytest.approx(0.1) and r.overshoot == pytest.approx(0.25)
    assert r.checked == int(cloud.interior.sum())
    solution = SimpleNamespace(pressure=p, cloud=cloud)
    assert mono.dmp(solution, 0.0, 1.0).count == 2
    assert mono.dmp(p, 0.0, 1.0, interior_only=False).count == cloud.boundary.sum() + 2
    assert mono.dmp(p, -1.0, 10.0, mask=np.ones(cloud.n, dtype=bool)).ok


def test_dmp_tolerance():
    cloud = anisph.lattice((4, 4))
    p = np.full(cloud.n, 0.5)
    k = int(np.flatnonzero(cloud.interior)[0])
    p[k] = 1.0 + 1e-12
    assert mono.dmp((p, cloud), 0.0, 1.0).ok
    assert mono.dmp((p, cloud), 0.0, 1.0, tol=0.0).count == 1
    q = np.full(cloud.n, 2.0)
    q[k] = 2.0 + 1e-6
    assert mono.dmp((q, cloud), 2.0, 2.0, tol=1e-5).ok  # degenerate range: tol is absolute
    assert mono.dmp((q, cloud), 2.0, 2.0, tol=1e-7).count == 1


def test_dmp_rejects_bad_input():
    cloud, p, _, _ = make_pressure()
    with pytest.raises(ValueError, match="interior_only needs a cloud"):
        mono.dmp(p, 0.0, 1.0)
    with pytest.raises(ValueError, match="pressure has 35 values"):
        mono.dmp((p[:-1], cloud), 0.0, 1.0)
    with pytest.raises(ValueError, match="lower <= upper"):
        mono.dmp((p, cloud), 1.0, 0.0)
    with pytest.raises(ValueError, match="tol"):
        mono.dmp((p, cloud), 0.0, 1.0, tol=-1.0)
    q = p.copy()
    q[2] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        mono.dmp((q, cloud), 0.0, 1.0)
    with pytest.raises(ValueError, match="mask must be a bool"):
        mono.dmp((p, cloud), 0.0, 1.0, mask=np.ones(3, dtype=bool))
    with pytest.raises(ValueError, match="no particle selected"):
        mono.dmp((p, cloud), 0.0, 1.0, mask=np.zeros(cloud.n, dtype=bool))
    with pytest.raises(TypeError, match="solution_or_pressure"):
        mono.dmp(object(), 0.0, 1.0)


def test_dmp_reports_the_extremes_of_a_non_monotone_solution():
    cloud = anisph.lattice((33, 33))
    A = dirichlet_system("lukyanov-vuik", cloud, FVCA5_K)
    b = np.zeros(cloud.n)
    b[cloud.boundary] = fvca5_test3_dirichlet(cloud.points[cloud.boundary])
    u = spla.spsolve(A.tocsc(), b)
    r = mono.dmp((u, cloud), 0.0, 1.0, tol=0.0)
    inner = cloud.interior
    assert r.umin == u[inner].min() and r.umax == u[inner].max()
    assert r.count == np.count_nonzero((u[inner] < 0.0) | (u[inner] > 1.0))


def test_identity_rows_rejects_bad_mask():
    with pytest.raises(ValueError, match="rows must be a bool mask"):
        mono.identity_rows(laplacian_1d(4), np.ones(4))


def test_analyse_case_measures_the_scheme_it_is_given():
    disc = anisph.Discretisation(scheme="brookshaw")
    report, solution, check = mono.analyse_case("fvca5-3", 8, discretisation=disc)
    assert solution.problem.cloud.n == 81 and report["particles"] == 81
    assert report["scheme"] == "brookshaw" and "auto" not in report
    # Brookshaw's pair sum is a Z-matrix with Dirichlet rows: an M-matrix, inside the data's bounds.
    assert report["is_m_matrix"] is True and report["wrong_sign_count"] == 0
    free = ~solution.problem.dirichlet_mask
    assert (check.umin, check.umax) == (
        solution.pressure[free].min(),
        solution.pressure[free].max(),
    )
    assert 0.0 <= check.umin and check.umax <= 1.0 and report["violations"] == 0
    assert report["bouchon"] is None and report["mfdm"] is None


def test_analyse_case_checks_its_arguments():
    with pytest.raises(ValueError, match="case 'seed' is unknown"):
        mono.analyse_case("seed", 8)
    with pytest.raises(ValueError, match="n must be an integer >= 4"):
        mono.analyse_case("fvca5-3", 3)
    with pytest.raises(ValueError, match="dense_check needs at most"):
        mono.analyse_case("fvca5-3", 64, dense_check=True)
