"""The compiled (numba) kernels against the numpy/scipy path: same pairs, weights and operators."""

from __future__ import annotations

import numba
import numpy as np
import pytest
import scipy.sparse as sp

import anisph
from anisph.core import compiled
from anisph.core.cloud import jitter, lattice
from anisph.core.compiled import runtime
from anisph.core.compiled.inverses import symmetric_inverse
from anisph.core.neighbours import neighbour_pairs
from anisph.core.sph import Geometry
from anisph.core.tensors import TensorField
from anisph.operators import lukyanov_vuik
from anisph.operators.schwaiger import spherical_coefficients


@pytest.fixture(autouse=True)
def _compare_with_the_compiled_path(compiled_path) -> None:
    """Every test here compares the compiled kernels with the numpy path, whatever ANISPH_NUMBA
    the suite runs with."""


def clouds():
    yield jitter(lattice((23, 19)), amplitude=0.3, seed=1)
    yield lattice((17, 15))  # ties at exactly 2h
    yield jitter(lattice((9, 8, 7)), amplitude=0.25, seed=2)
    yield jitter(lattice(31), amplitude=0.2, seed=3)


CLOUDS = list(clouds())
IDS = [f"{c.dim}d-{c.n}" for c in CLOUDS]


def test_switch(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(compiled.ENV, raising=False)
    assert compiled.enabled()
    monkeypatch.setenv(compiled.ENV, "0")
    assert not compiled.enabled()


@pytest.mark.parametrize("cloud", CLOUDS, ids=IDS)
@pytest.mark.parametrize("eta", [1.3, 2.0])
def test_pairs_identical(cloud, eta: float, numpy_path) -> None:
    radius = 2.0 * eta * cloud.spacing
    fast = neighbour_pairs(cloud.points, radius)
    with numpy_path:
        ref = neighbour_pairs(cloud.points, radius)
    for name in ("i", "j", "indptr", "x", "r"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(ref, name), err_msg=name)
        assert getattr(fast, name).dtype == getattr(ref, name).dtype
    with numpy_path:
        assert ref.bandwidth == int(np.abs(ref.j.astype(np.int64) - ref.i).max())
    assert fast.bandwidth == ref.bandwidth


def test_coinciding_points_still_refused() -> None:
    points = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    with pytest.raises(ValueError, match="particles 1 and 2 coincide"):
        neighbour_pairs(points, 2.0)


@pytest.mark.parametrize("cloud", CLOUDS, ids=IDS)
def test_least_squares_weights_match(cloud, numpy_path) -> None:
    fast = Geometry(cloud, eta=2.0).least_squares_gradient_weights
    with numpy_path:
        ref = Geometry(cloud, eta=2.0).least_squares_gradient_weights
    scale = np.abs(ref).max()
    np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-12 * scale)


@pytest.mark.parametrize("k", [2, 5, 9])
def test_symmetric_inverse_matches_lapack(k: int) -> None:
    rng = np.random.default_rng(k)
    b = rng.standard_normal((200, k, k))
    # Condition numbers from 1 to ~1e8.
    a = b @ b.transpose(0, 2, 1) + np.logspace(-6, 1, 200)[:, None, None] * np.eye(k)
    inv, ratio = symmetric_inverse(a)
    lam = np.linalg.eigvalsh(a)
    np.testing.assert_allclose(ratio, lam[:, 0] / lam[:, -1], rtol=1e-8, atol=0)
    want = np.linalg.inv(a)
    scale = np.abs(want).max(axis=(1, 2))[:, None, None]
    assert np.all(np.abs(inv - want) <= 1e-7 * scale)
    np.testing.assert_allclose(inv @ a, np.broadcast_to(np.eye(k), a.shape), atol=1e-6)
    singular = np.zeros((2, k, k))
    singular[0, 0, 0] = 1.0  # rank one
    _, ratio = symmetric_inverse(singular)
    np.testing.assert_array_equal(ratio, [0.0, 0.0])


@pytest.mark.parametrize("d", [1, 2, 3])
def test_small_inverse_matches_batched_inverse(d: int, numpy_path) -> None:
    from anisph.core.sph import batched_inverse

    rng = np.random.default_rng(d)
    c = rng.standard_normal((300, d, d))
    c[:5] = 0.0  # singular: NaN inverse, rcond 0
    if d > 1:
        c[5] = np.outer(np.arange(1.0, d + 1), np.ones(d))  # rank one
    inv, rcond = batched_inverse(c)
    with numpy_path:
        want, want_rcond = batched_inverse(c)
    good = want_rcond > 0
    np.testing.assert_allclose(rcond, want_rcond, rtol=1e-12, atol=0)
    np.testing.assert_allclose(inv[good], want[good], rtol=1e-10, atol=1e-12)
    assert np.isnan(inv[~good]).all() and not good[:5].any()
    np.testing.assert_allclose(
        inv[good] @ c[good], np.broadcast_to(np.eye(d), (good.sum(), d, d)), atol=1e-8
    )


def test_least_squares_degenerate_still_refused() -> None:
    # A single line of particles in 2D: no quadratic fit in the normal direction.
    cloud = anisph.ParticleCloud(
        np.column_stack([np.linspace(0, 1, 20), np.zeros(20)]), spacing=1 / 19
    )
    with pytest.raises(ValueError, match="too few or degenerate neighbours"):
        _ = Geometry(cloud, eta=2.0).least_squares_gradient_weights


@pytest.mark.parametrize("cloud", CLOUDS, ids=IDS)
@pytest.mark.parametrize("kernel", ["cubic", "wendland"])
def test_fused_pair_kernels_match(cloud, kernel: str, numpy_path) -> None:
    # Moments, both gradient weights and the spherical coefficients evaluate W and F pair by pair.
    m = 1.0 + 0.5 * np.sin(4.0 * cloud.points[:, 0])
    names = ("gamma", "first_moment", "sph_gradient_weights", "least_squares_gradient_weights")

    def values():
        geo = Geometry(cloud, eta=2.0, kernel=kernel, gradient="quadratic")
        out = {name: getattr(geo, name) for name in names}
        for mean in ("harmonic", "arithmetic"):
            for only in (False, True):
                out[f"s-{mean}-{only}"] = spherical_coefficients(
                    geo, m, mean=mean, normalised_only=only
                )
        return geo, out

    geo, fast = values()
    assert geo.fused_kernel() is not None
    with numpy_path:
        ref_geo, ref = values()
        assert ref_geo.fused_kernel() is None
    for name, want in ref.items():
        np.testing.assert_allclose(
            fast[name], want, rtol=0, atol=1e-12 * np.abs(want).max(), err_msg=name
        )


def test_fused_path_never_lays_out_offsets() -> None:
    cloud = CLOUDS[0]
    geo = Geometry(cloud, eta=2.0, gradient="quadratic")
    L = lukyanov_vuik.SCHEME.operator(
        geo, TensorField.constant([[1.5, 0.5], [0.5, 1.5]]), lukyanov_vuik.SCHEME.options()
    ).operator
    L.compact()
    L @ np.ones(cloud.n)
    # Offsets, distances and row indices are 28 bytes per pair: the compiled LV path recomputes
    # them.
    assert not {"x", "r", "i"} & set(vars(geo.pairs))
    assert geo.pairs.x.shape == (len(geo.pairs), 2)  # still there on request


def test_other_kernels_take_the_numpy_path(numpy_path) -> None:
    class Bump(anisph.kernels.CubicSpline):
        name = "cubic"  # same name, other class: must not be mistaken for the built-in one

        def _shape(self, z):
            return super()._shape(z) * (1.0 + 0.1 * z)

    cloud = CLOUDS[0]
    geo = Geometry(cloud, eta=2.0, kernel=Bump(2))
    assert geo.fused_kernel() is None
    fast = geo.least_squares_gradient_weights
    with numpy_path:
        ref = Geometry(cloud, eta=2.0, kernel=Bump(2)).least_squares_gradient_weights
    np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    plain = Geometry(cloud, eta=2.0).least_squares_gradient_weights
    assert np.abs(fast - plain).max() > 1e-6 * np.abs(plain).max()


def tensor_fields(dim: int):
    rng = np.random.default_rng(dim)
    a = rng.normal(size=(dim, dim))
    yield TensorField.constant(a @ a.T + dim * np.eye(dim))

    def varying(points):
        s = 1.0 + 0.5 * np.sin(3.0 * points[:, 0])
        t = np.zeros((len(points), dim, dim))
        t[:] = np.eye(dim)
        t[:, 0, 0] = 1.0 + s
        if dim > 1:
            t[:, 0, 1] = t[:, 1, 0] = 0.4 * s
        return t

    yield TensorField(func=varying)


@pytest.mark.parametrize("cloud", CLOUDS, ids=IDS)
@pytest.mark.parametrize("scheme", ["lukyanov-vuik", "two-step"])
@pytest.mark.parametrize("gradient", ["sph", "quadratic"])
def test_two_step_operators_match(cloud, scheme: str, gradient: str, numpy_path) -> None:
    for field in tensor_fields(cloud.dim):
        fast = anisph.assemble(scheme, Geometry(cloud, eta=2.0, gradient=gradient), field)
        with numpy_path:
            ref = anisph.assemble(scheme, Geometry(cloud, eta=2.0, gradient=gradient), field)
        assert isinstance(fast, sp.csr_matrix) and fast.shape == ref.shape
        diff = abs(fast - ref).max()
        assert diff <= 1e-12 * abs(ref).max()
        # Same stored pattern, not only the same values (no explicit zeros, no missing entries).
        assert fast.nnz == ref.nnz
        np.testing.assert_array_equal(np.diff(fast.indptr), np.diff(ref.indptr))


def difference_dense(indptr, j, coeff, n):
    """Dense (L p)_I = sum_J c_IJ (p_J - p_I) of one component, by a Python loop over pairs."""
    out = np.zeros((n, n))
    for i in range(n):
        for q in range(indptr[i], indptr[i + 1]):
            out[i, j[q]] += coeff[q]
            out[i, i] -= coeff[q]
    return out


def test_two_step_product_small_chain() -> None:
    # A 4-particle chain 0-1-2-3 (pairs grouped by row), 2-vectors per pair, hand-sized.
    indptr = np.array([0, 1, 3, 5, 6])
    j = np.array([1, 0, 2, 1, 3, 2], dtype=np.int32)
    rng = np.random.default_rng(7)
    w, s_pairs = rng.normal(size=(6, 2)), rng.normal(size=6)
    t = rng.normal(size=(4, 2, 2))
    out_ptr, out_idx, out_data = compiled.two_step_product(indptr, j, w, t, s_pairs)
    got = sp.csr_matrix((out_data, out_idx, out_ptr), shape=(4, 4))
    comp = [difference_dense(indptr, j, w[:, a], 4) for a in range(2)]
    # D blockdiag(T) G = sum_ab D_a diag(T_ab) G_b with D_a = G_a (the same weights).
    want = difference_dense(indptr, j, s_pairs, 4)
    want += sum(comp[a] @ np.diag(t[:, a, b]) @ comp[b] for a in range(2) for b in range(2))
    np.testing.assert_allclose(got.toarray(), want, rtol=1e-13, atol=1e-13)
    constant = compiled.two_step_product(indptr, j, w, t[:1], s_pairs)
    want_c = difference_dense(indptr, j, s_pairs, 4)
    want_c += sum(t[0, a, b] * comp[a] @ comp[b] for a in range(2) for b in range(2))
    np.testing.assert_allclose(
        sp.csr_matrix(constant[::-1], shape=(4, 4)).toarray(), want_c, rtol=1e-13, atol=1e-13
    )
    # Row I reaches its neighbours of neighbours and no further: 0 -> {0, 1, 2}, 1 -> {0..3}.
    np.testing.assert_array_equal(np.diff(out_ptr), [3, 4, 4, 3])
    assert len(set(out_idx[: out_ptr[1]].tolist())) == 3


@pytest.mark.parametrize("cloud", CLOUDS, ids=IDS)
def test_gradient_matrix_identical(cloud, numpy_path) -> None:
    fast = Geometry(cloud, eta=1.5).gradient_matrix
    with numpy_path:
        ref = Geometry(cloud, eta=1.5).gradient_matrix
    np.testing.assert_array_equal(fast.indptr, ref.indptr)
    np.testing.assert_array_equal(fast.indices, ref.indices)
    # The diagonals -sum_J w_IJ are summed in another order: equal to rounding.
    np.testing.assert_allclose(fast.data, ref.data, rtol=0, atol=1e-13 * np.abs(ref.data).max())


@pytest.mark.parametrize(("scheme", "flux_tol"), [("auto", 1e-9), ("full-moment", 1e-11)])
def test_solve_same_answer_on_both_paths(scheme, flux_tol, numpy_path) -> None:
    # The default's degree-4 fit (condition number about 1e5) is inverted by Cholesky on the
    # compiled path and by LU on the numpy one: its fluxes agree to 1e-9 of their size.
    cloud = jitter(lattice((21, 21)), amplitude=0.3, seed=4)
    problem = anisph.cases.get_case("seed", tensor="N").problem(cloud)
    fast = anisph.solve(problem, scheme=scheme, solver="direct")
    with numpy_path:
        ref = anisph.solve(problem, scheme=scheme, solver="direct")
    assert fast.info["compiled"] is True and ref.info["compiled"] is False
    np.testing.assert_allclose(fast.pressure, ref.pressure, rtol=0, atol=1e-11)
    size = np.abs(ref.flux).max()
    np.testing.assert_allclose(fast.flux, ref.flux, rtol=0, atol=flux_tol * size)


@pytest.mark.parametrize("cloud", CLOUDS, ids=IDS)
def test_flux_operator_matches(cloud, numpy_path) -> None:
    from anisph.system.flux import flux_operator

    for field in tensor_fields(cloud.dim):
        tensors = field.evaluate(cloud.points)
        fast = flux_operator(Geometry(cloud, eta=2.0), tensors, "quadratic")
        with numpy_path:
            ref = flux_operator(Geometry(cloud, eta=2.0), tensors, "quadratic")
        np.testing.assert_array_equal(fast.indices, ref.indices)
        np.testing.assert_allclose(fast.data, ref.data, rtol=0, atol=1e-12 * np.abs(ref.data).max())


def test_filtered_matrix_matches(numpy_path) -> None:
    from anisph.system.solvers import filtered_matrix

    cloud = jitter(lattice((25, 25)), amplitude=0.3, seed=5)
    A = anisph.assemble(
        "lukyanov-vuik", Geometry(cloud, eta=2.0), TensorField.constant([[1.5, 0.5], [0.5, 1.5]])
    )
    # One row without a stored diagonal, with weak entries to lump.
    A = sp.csr_matrix(A)
    row = 40
    A.data[A.indptr[row] : A.indptr[row + 1]][
        A.indices[A.indptr[row] : A.indptr[row + 1]] == row
    ] = 0.0
    A.eliminate_zeros()
    for theta in (0.05, 0.1, 0.3):
        fast = filtered_matrix(A, theta)
        with numpy_path:
            ref = filtered_matrix(A, theta)
        assert fast.nnz == ref.nnz
        assert abs(fast - ref).max() <= 1e-14 * abs(A).max()
        np.testing.assert_allclose(
            np.asarray(fast.sum(axis=1)).ravel(), np.asarray(A.sum(axis=1)).ravel(), atol=1e-10
        )


def test_threaded_chunks_give_the_answer_of_one_chunk(monkeypatch: pytest.MonkeyPatch) -> None:
    # Every kernel runs its rows in chunks on the thread pool from THREADED_MIN rows on; a
    # threshold of one row sends even these small clouds through the pool (two threads).
    cloud = jitter(lattice((31, 29)), amplitude=0.3, seed=5)
    problem = anisph.cases.get_case("seed", tensor="N").problem(cloud)

    def run():
        geo = Geometry(cloud, eta=2.0, gradient="quadratic")
        sol = anisph.solve(
            problem, "lukyanov-vuik", geometry=geo, solver="amg", tol=1e-12, matrix_free=True
        )
        ops = (
            geo.gamma,
            geo.least_squares_gradient_weights,
            geo.sph_gradient_weights,
            geo.gradient_matrix.toarray(),
            anisph.assemble(
                "lukyanov-vuik", geo, TensorField.constant([[1.5, 0.5], [0.5, 1.5]])
            ).toarray(),
            anisph.shepard_volumes(cloud.points, 0.1),
        )
        return sol.pressure, ops

    p_one, ops_one = run()
    monkeypatch.setattr(runtime, "THREADED_MIN", 1)
    monkeypatch.setattr(numba.config, "NUMBA_NUM_THREADS", 2)
    p_many, ops_many = run()
    np.testing.assert_allclose(p_many, p_one, rtol=0, atol=1e-10)
    for many, one in zip(ops_many, ops_one):
        np.testing.assert_allclose(many, one, rtol=0, atol=1e-12 * np.abs(one).max())


@pytest.mark.parametrize("cloud", CLOUDS[:3], ids=IDS[:3])
@pytest.mark.parametrize("constant", [True, False])
def test_full_moment_operator_matches(cloud, constant: bool, numpy_path) -> None:
    # The fused fourth moments and pair weights against the numpy path's per-pair arrays, with
    # and without the (div M) . grad p term of a heterogeneous field.
    d = cloud.dim
    if constant:
        field = TensorField.constant(np.eye(d) + 0.3 * (np.ones((d, d)) - np.eye(d)))
    else:
        field = TensorField.from_callable(
            lambda x: (1.0 + 0.5 * np.sin(3.0 * x[:, 0]))[:, None, None] * np.eye(x.shape[1])
        )
    fast = anisph.assemble("full-moment", cloud, field, eta=1.3)
    with numpy_path:
        ref = anisph.assemble("full-moment", cloud, field, eta=1.3)
    np.testing.assert_allclose(
        fast.toarray(), ref.toarray(), rtol=0, atol=1e-12 * np.abs(ref).max()
    )


def test_certified_inverse_decides_as_the_exact_ratio() -> None:
    # A jittered lattice squashed in y by eps: the normal matrices' lambda_min / lambda_max falls
    # like eps^4 through RCOND_MIN_LSQ. The Cholesky bound clears the well-conditioned ones, the
    # rest get Jacobi's exact ratio, so ratio >= 1e-12 passes or fails as the eigenvalues say.
    from anisph.core.compiled.geometry import least_squares_inverse_rows

    decided = set()
    for eps in (1.0, 1e-2, 1e-3, 3e-4, 1e-4):
        points = jitter(lattice((15, 15)), 0.3, seed=4).points * [1.0, eps]
        cloud = anisph.ParticleCloud(points, spacing=1 / 14)
        geo = Geometry(cloud, eta=2.0)
        fused = geo.fused_pairs()
        inv, ratio = least_squares_inverse_rows(fused, 1e-12)
        exact_inv, exact = least_squares_inverse_rows(fused, np.inf)
        np.testing.assert_array_equal(ratio >= 1e-12, exact >= 1e-12)
        assert (ratio <= exact + 1e-9 * np.abs(exact)).all()
        good = exact >= 1e-6
        if good.any():
            np.testing.assert_allclose(
                inv[good], exact_inv[good], rtol=0, atol=1e-9 * np.abs(exact_inv[good]).max()
            )
        decided |= set((exact >= 1e-12).tolist())
    assert decided == {True, False}


@pytest.mark.parametrize("cloud", CLOUDS, ids=IDS)
@pytest.mark.parametrize("kernel", ["cubic", "wendland"])
def test_cell_list_shepard_sums_match_the_trees_pairs(cloud, kernel: str) -> None:
    # The cell list visits every pair the tree finds within 2h (ties at exactly 2h on the lattice
    # add W = 0 either way) and each once per end.
    from scipy.spatial import cKDTree

    from anisph.core.compiled import shepard
    from anisph.core.kernels import get_kernel

    ker = get_kernel(kernel, cloud.dim)
    h = 2.0 * cloud.spacing
    code, scale = (0 if kernel == "cubic" else 1), ker.sigma / h**cloud.dim
    half = cKDTree(cloud.points).query_pairs(ker.support * h, output_type="ndarray")
    want, _ = shepard.shepard_sums(half, cloud.points, h, code, scale)
    got, a, b = shepard.cell_shepard_sums(cloud.points, h, code, scale, ker.support)
    np.testing.assert_allclose(got, want, rtol=1e-13)
    assert (a, b) == (-1, -1)


def test_cell_list_leaves_a_sparse_cloud_to_the_tree() -> None:
    from anisph.core.compiled import shepard

    points = np.array([[0.0, 0.0], [1e3, 0.0], [0.0, 1e3], [0.5, 0.5]])
    assert shepard.cell_shepard_sums(points, 1.0, 0, 1.0, 2.0) is None
    # The volumes are still the Shepard ones, from the tree's pairs: 1 / (W(0) + W(r)) for the
    # two near particles, 1 / W(0) for the far ones.
    from anisph.core.kernels import get_kernel

    ker = get_kernel("cubic", 2)
    volumes = anisph.core.cloud.shepard_volumes(points, 1.0)
    near = 1.0 / (ker.value(0.0, 1.0) + ker.value(np.sqrt(0.5), 1.0))
    np.testing.assert_allclose(
        volumes, [near, 1 / ker.value(0.0, 1.0), 1 / ker.value(0.0, 1.0), near]
    )


def graded_clouds():
    box = anisph.domains.Box((0.0, 0.0), (1.0, 1.0))
    yield anisph.fill(box, lambda x: 0.04 * (1 + 9 * x[:, 0] ** 2), jitter=0.3, seed=1)
    box3 = anisph.domains.Box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))
    yield anisph.fill(box3, lambda x: 0.12 * (1 + 2 * x[:, 0] ** 2), jitter=0.2, seed=2)


GRADED = list(graded_clouds())


@pytest.mark.parametrize("cloud", GRADED, ids=[f"{c.dim}d-{c.n}" for c in GRADED])
def test_variable_lengths_take_the_compiled_kernels(cloud, numpy_path) -> None:
    # Each pair at h_IJ = (h_I + h_J) / 2, each row's offsets over h_I: the fused kernels with a
    # length per particle against the numpy path's per-pair arrays, the lengths (and their
    # growth) the same on both.
    m = 1.0 + 0.5 * np.sin(4.0 * cloud.points[:, 0])
    names = ("gamma", "first_moment", "sph_gradient_weights", "least_squares_gradient_weights")
    field = TensorField.constant(np.eye(cloud.dim) + 0.3 * (1 - np.eye(cloud.dim)))

    def values():
        geo = Geometry(cloud, eta=1.3, smoothing="variable")
        out = {name: getattr(geo, name) for name in names}
        out["spherical"] = spherical_coefficients(geo, m)
        out["full-moment"] = anisph.assemble("full-moment", geo, field).toarray()
        return geo, out

    geo, fast = values()
    assert geo.fused_kernel() is not None and geo.h_particles is not None
    with numpy_path:
        ref_geo, ref = values()
        assert ref_geo.fused_kernel() is None
    np.testing.assert_array_equal(geo.h_particles, ref_geo.h_particles)
    for name, want in ref.items():
        np.testing.assert_allclose(
            fast[name], want, rtol=0, atol=1e-11 * np.abs(want).max(), err_msg=name
        )
