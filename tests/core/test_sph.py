"""Corrected SPH gradient and divergence: exactness on linear fields, moments, ill-conditioning."""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest

from anisph.core.cloud import ParticleCloud, jitter, lattice, smooth_map
from anisph.core.kernels import get_kernel
from anisph.core.sph import RCOND_MIN, Geometry, batched_inverse, divergence_matrix, gradient_matrix

KERNELS = ["cubic", "wendland"]
DIMS = [1, 2, 3]
DISTRIBUTIONS = ["lattice", "jitter", "smooth", "random"]
SHAPES = {1: (41,), 2: (15, 15), 3: (8, 8, 8)}
# A non-unit box with unequal spacing per axis, so that no test relies on the unit square.
BOXES = {1: ((-1.0,), (1.5,)), 2: ((0.0, -1.0), (2.0, 0.5)), 3: ((0.0, 0.0, 1.0), (1.0, 1.5, 2.0))}
EXACT = 1e-10


@cache
def make_cloud(distribution: str, dim: int) -> ParticleCloud:
    lo, hi = BOXES[dim]
    base = lattice(SHAPES[dim], lo, hi)
    if distribution == "lattice":
        return base
    if distribution == "jitter":
        return jitter(base, 0.3, seed=7)
    if distribution == "smooth":
        return smooth_map(base, 0.06)
    rng = np.random.default_rng(100 + dim)
    return ParticleCloud(rng.uniform(lo, hi, size=(base.n, dim)))


@cache
def make_geometry(distribution: str, dim: int, kernel: str) -> Geometry:
    return Geometry(make_cloud(distribution, dim), eta=2.0, kernel=kernel, gradient=CORRECTED)


CORRECTED = "sph"
"""The corrected SPH gradient this module tests (Geometry's default is the quadratic fit)."""


def cases():
    for dim in DIMS:
        for dist in DISTRIBUTIONS:
            for kernel in KERNELS:
                yield pytest.param(dist, dim, kernel, id=f"{dist}-{dim}d-{kernel}")


def linear_field(dim: int, seed: int) -> tuple[np.ndarray, float]:
    rng = np.random.default_rng(seed)
    return rng.normal(size=dim), float(rng.normal())


def pair_sum(geo: Geometry, values: np.ndarray) -> np.ndarray:
    """sum over pairs of row I, by np.add.at (independent of the package's row_sums)."""
    out = np.zeros((geo.n,) + values.shape[1:])
    np.add.at(out, geo.pairs.i, values)
    return out


@pytest.mark.parametrize("dist,dim,kernel", list(cases()))
def test_corrected_gradient_exact_for_linear_fields(dist: str, dim: int, kernel: str) -> None:
    geo = make_geometry(dist, dim, kernel)
    grad, const = linear_field(dim, seed=dim)
    p = geo.cloud.points @ grad + const
    out = geo.gradient(p)
    assert out.shape == (geo.n, dim)
    np.testing.assert_allclose(out, np.broadcast_to(grad, out.shape), rtol=0, atol=EXACT)
    # Boundary particles (truncated support) are exact too.
    b = geo.cloud.boundary
    if b.any():
        assert np.abs(out[b] - grad).max() < EXACT
    gmat = geo.gradient_matrix @ p
    np.testing.assert_allclose(gmat.reshape(geo.n, dim), out, rtol=0, atol=EXACT)


@pytest.mark.parametrize("dist,dim,kernel", list(cases()))
def test_moment_identity(dist: str, dim: int, kernel: str) -> None:
    # sum_J V_J x_IJ (x) g~_IJ = I at every particle, to rounding.
    geo = make_geometry(dist, dim, kernel)
    x, gt = geo.pairs.x, geo.corrected_gradient
    moment = pair_sum(geo, geo.vj[:, None, None] * x[:, :, None] * gt[:, None, :])
    np.testing.assert_allclose(
        moment, np.broadcast_to(np.eye(dim), moment.shape), rtol=0, atol=1e-12
    )


@pytest.mark.parametrize("dist,dim,kernel", list(cases()))
def test_divergence_exact_for_linear_vector_fields(dist: str, dim: int, kernel: str) -> None:
    geo = make_geometry(dist, dim, kernel)
    rng = np.random.default_rng(10 + dim)
    a, c = rng.normal(size=(dim, dim)), rng.normal(size=dim)
    q = geo.cloud.points @ a.T + c
    np.testing.assert_allclose(geo.divergence(q), np.trace(a), rtol=0, atol=EXACT)
    np.testing.assert_allclose(geo.divergence_matrix @ q.ravel(), np.trace(a), rtol=0, atol=EXACT)


@pytest.mark.parametrize("dist,dim,kernel", list(cases()))
def test_tensor_divergence_exact_for_linear_tensor_fields(dist: str, dim: int, kernel: str) -> None:
    geo = make_geometry(dist, dim, kernel)
    rng = np.random.default_rng(20 + dim)
    m0, t = rng.normal(size=(dim, dim)), rng.normal(size=(dim, dim, dim))
    m = m0 + np.einsum("abc,nc->nab", t, geo.cloud.points)
    # (div M)_a = sum_b d_b M_ab = sum_b T_abb.
    expected = np.einsum("abb->a", t)
    np.testing.assert_allclose(
        geo.tensor_divergence(m), np.broadcast_to(expected, (geo.n, dim)), rtol=0, atol=EXACT
    )


@pytest.mark.parametrize("dim", DIMS)
def test_gradient_matrix_agrees_with_gradient_on_arbitrary_fields(dim: int) -> None:
    geo = make_geometry("jitter", dim, "cubic")
    rng = np.random.default_rng(3)
    p = np.sin(3 * geo.cloud.points).sum(axis=1) + rng.normal(size=geo.n)
    out = geo.gradient(p)
    from_matrix = (geo.gradient_matrix @ p).reshape(geo.n, dim)
    np.testing.assert_allclose(from_matrix, out, rtol=1e-12, atol=1e-12 * np.abs(out).max())
    several = np.column_stack([p, 2 * p, np.cos(p)])
    multi = geo.gradient(several)
    assert multi.shape == (geo.n, 3, dim)
    np.testing.assert_allclose(multi[:, 0], out, rtol=1e-14, atol=0)
    np.testing.assert_allclose(multi[:, 2], geo.gradient(np.cos(p)), rtol=1e-14, atol=0)
    q = rng.normal(size=(geo.n, dim))
    div = geo.divergence(q)
    np.testing.assert_allclose(
        geo.divergence_matrix @ q.ravel(), div, rtol=1e-12, atol=1e-12 * np.abs(div).max()
    )


@pytest.mark.parametrize("dim", DIMS)
def test_module_functions_match_geometry(dim: int) -> None:
    cloud = make_cloud("smooth", dim)
    geo = Geometry(cloud, eta=1.6, kernel="wendland", gradient=CORRECTED)
    assert (gradient_matrix(cloud, 1.6, "wendland") != geo.gradient_matrix).nnz == 0
    assert (divergence_matrix(cloud, 1.6, "wendland") != geo.divergence_matrix).nnz == 0


@pytest.mark.parametrize("dist,dim,kernel", list(cases()))
def test_corrected_gradient_is_c_inverse_transpose_times_g(
    dist: str, dim: int, kernel: str
) -> None:
    geo = make_geometry(dist, dim, kernel)
    ker = get_kernel(kernel, dim)
    f = ker.gradient_factor(geo.pairs.r, geo.h)
    x = geo.pairs.x
    c = pair_sum(
        geo, (geo.cloud.volumes[geo.pairs.j] * f)[:, None, None] * x[:, :, None] * x[:, None, :]
    )
    np.testing.assert_allclose(geo.correction, c, rtol=1e-12, atol=1e-12 * np.abs(c).max())
    g = f[:, None] * geo.pairs.x
    expected = np.linalg.solve(np.transpose(c, (0, 2, 1))[geo.pairs.i], g[:, :, None])[:, :, 0]
    np.testing.assert_allclose(
        geo.corrected_gradient, expected, rtol=1e-10, atol=1e-10 * np.abs(expected).max()
    )


def interior_mask(cloud: ParticleCloud, h: float) -> np.ndarray:
    lo, hi = cloud.points.min(axis=0), cloud.points.max(axis=0)
    return np.all((cloud.points - lo >= 2 * h) & (hi - cloud.points >= 2 * h), axis=1)


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("dim", DIMS)
def test_moments_on_lattice(dim: int, kernel: str) -> None:
    cloud = lattice({1: (41,), 2: (21, 21), 3: (13, 13, 13)}[dim])
    geo = Geometry(cloud, kernel=kernel, gradient=CORRECTED)
    deep = interior_mask(cloud, geo.h)
    assert deep.sum() > 0
    scale = pair_sum(geo, geo.vf * geo.pairs.r)  # sum_J V_J F_IJ |x_IJ|, the size of N_I's terms
    n_deep = np.linalg.norm(geo.first_moment[deep], axis=1)
    assert np.all(n_deep <= 1e-12 * scale[deep])
    # Truncated support: N_I points inwards, against the outward normal, and is O(1/h).
    b = cloud.boundary
    assert np.all(np.einsum("nk,nk->n", geo.first_moment[b], cloud.normals[b]) < -0.1 / geo.h)
    # Gamma_I is symmetric and, in the interior, the identity up to the ~1 % lattice bias.
    np.testing.assert_array_equal(geo.gamma, np.transpose(geo.gamma, (0, 2, 1)))
    np.testing.assert_allclose(
        geo.gamma[deep], np.broadcast_to(np.eye(dim), geo.gamma[deep].shape), atol=0.01
    )
    np.testing.assert_allclose(geo.shepard()[deep], 1.0, atol=0.01)


def test_interpolation_and_shepard() -> None:
    geo = make_geometry("jitter", 2, "cubic")
    np.testing.assert_allclose(geo.interpolate(np.ones(geo.n)), geo.shepard(), rtol=1e-14)
    w0 = float(geo.kernel.value(0.0, geo.h))
    v = geo.cloud.volumes
    dense = np.zeros((geo.n, geo.n))
    dense[geo.pairs.i, geo.pairs.j] = geo.w * geo.vj
    dense[np.arange(geo.n), np.arange(geo.n)] = v * w0
    vals = np.column_stack([np.sin(geo.cloud.points[:, 0]), geo.cloud.points[:, 1] ** 2])
    np.testing.assert_allclose(geo.interpolate(vals), dense @ vals, rtol=1e-12)


def test_cached_quantities_and_repr() -> None:
    cloud = make_cloud("lattice", 2)
    geo = Geometry(cloud, eta=1.5, kernel="wendland", gradient=CORRECTED)
    assert geo.h == pytest.approx(1.5 * cloud.spacing)
    assert geo.pairs is geo.pairs and geo.gradient_matrix is geo.gradient_matrix
    assert geo.pairs.radius == pytest.approx(3.0 * cloud.spacing)
    assert geo.n == cloud.n and geo.dim == 2
    assert "wendland" in repr(geo)
    np.testing.assert_allclose(geo.vf, geo.vj * geo.f, rtol=0)
    np.testing.assert_allclose(
        geo.gradient_weights, geo.vj[:, None] * geo.corrected_gradient, rtol=1e-15
    )


# ----------------------------------------------------------------------- ill-conditioning


def test_isolated_particle_is_reported_by_index() -> None:
    base = lattice((9, 9))
    pts = np.vstack([base.points, [[10.0, 10.0]]])
    cloud = ParticleCloud(
        pts, volumes=np.append(base.volumes, base.volumes[-1]), spacing=base.spacing
    )
    geo = Geometry(cloud, gradient=CORRECTED)
    with pytest.raises(
        ValueError, match=r"1 particle\(s\).*particle 81 at \[10\.0, 10\.0\] with 0 neighbours"
    ):
        _ = geo.gradient_matrix
    with pytest.raises(ValueError, match="particle 81"):
        geo.gradient(np.ones(cloud.n))


@pytest.mark.parametrize("direction", [(1.0, 0.0), (1.0, 0.5)])
def test_collinear_cloud_in_2d_is_reported(direction) -> None:
    t = np.linspace(0.0, 1.0, 30)
    pts = t[:, None] * np.asarray(direction)[None, :]
    cloud = ParticleCloud(pts, volumes=np.full(30, 1.0 / 29), spacing=1.0 / 29)
    with pytest.raises(ValueError, match=r"30 particle\(s\).*particle 0 at \[0\.0, 0\.0\]"):
        _ = Geometry(cloud, gradient=CORRECTED).correction_inverse


def test_coplanar_cloud_in_3d_is_reported() -> None:
    base = lattice((6, 6))
    pts = np.column_stack([base.points, np.zeros(base.n)])
    cloud = ParticleCloud(pts, volumes=base.volumes, spacing=base.spacing)
    with pytest.raises(ValueError, match=r"36 particle\(s\)"):
        _ = Geometry(cloud, gradient=CORRECTED).gradient_matrix


def test_batched_inverse() -> None:
    rng = np.random.default_rng(0)
    for d in (1, 2, 3):
        c = rng.normal(size=(50, d, d)) + 3 * np.eye(d)
        inv, rcond = batched_inverse(c)
        np.testing.assert_allclose(inv, np.linalg.inv(c), rtol=1e-10, atol=1e-12)
        expected = 1.0 / (
            np.linalg.norm(c, 1, axis=(1, 2)) * np.linalg.norm(np.linalg.inv(c), 1, axis=(1, 2))
        )
        np.testing.assert_allclose(rcond, expected, rtol=1e-10)
        singular = np.zeros((2, d, d))
        singular[1] = np.outer(np.arange(1, d + 1), np.ones(d))  # rank one
        sinv, srcond = batched_inverse(singular)
        assert srcond[0] == 0.0 and np.isnan(sinv[0]).all()
        if d > 1:
            assert srcond[1] < RCOND_MIN


# ---------------------------------------------------------------------------- error paths


def test_geometry_error_paths() -> None:
    cloud = make_cloud("lattice", 2)
    with pytest.raises(TypeError, match="cloud"):
        Geometry(cloud.points, gradient=CORRECTED)  # type: ignore[arg-type]
    for eta in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="eta"):
            Geometry(cloud, eta=eta, gradient=CORRECTED)
    with pytest.raises(ValueError, match="kernel"):
        Geometry(cloud, kernel="gauss", gradient=CORRECTED)
    with pytest.raises(ValueError, match="dimension"):
        Geometry(cloud, kernel=get_kernel("cubic", 3), gradient=CORRECTED)
    geo = Geometry(cloud, gradient=CORRECTED)
    with pytest.raises(ValueError, match="values"):
        geo.gradient(np.ones(cloud.n - 1))
    with pytest.raises(ValueError, match="values"):
        geo.gradient(np.full(cloud.n, np.nan))
    with pytest.raises(ValueError, match="values"):
        geo.gradient(1.0)
    with pytest.raises(ValueError, match="values"):
        geo.divergence(np.ones((cloud.n, 3)))
    with pytest.raises(ValueError, match="values"):
        geo.interpolate(np.ones(3))
    with pytest.raises(ValueError, match="tensors"):
        geo.tensor_divergence(np.ones((cloud.n, 2)))
    with pytest.raises(ValueError, match="tensors"):
        geo.tensor_divergence(np.ones((cloud.n, 2, 2)) * np.inf)


def test_drop_cached_recomputes_the_same_values():
    cloud = jitter(lattice((15, 15)), amplitude=0.2, seed=3)
    geo = Geometry(cloud, eta=1.6, gradient="quadratic")
    w, vf, weights = geo.w.copy(), geo.vf.copy(), geo.gradient_weights.copy()
    pairs = geo.pairs
    geo.drop_cached()
    assert "w" not in geo.__dict__ and "least_squares_gradient_weights" not in geo.__dict__
    assert geo.pairs is pairs
    np.testing.assert_array_equal(geo.w, w)
    np.testing.assert_array_equal(geo.vf, vf)
    np.testing.assert_array_equal(geo.gradient_weights, weights)
