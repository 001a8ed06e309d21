"""The least-squares fits of any degree (anisph.core.fits): the monomials, the compiled kernel
against the numpy path, the gradient weights' exactness and the lowered degrees."""

from __future__ import annotations

import numpy as np
import pytest

import anisph
from anisph.core.fits import exponents, operator_weights, sizes
from anisph.core.smoothing import RCOND_FIT
from anisph.core.sph import Geometry


def test_monomials_are_ordered_by_degree_with_the_quadratic_fits_first():
    expo = exponents(2, 4)
    assert len(expo) == 14 and (expo.sum(axis=1) == np.repeat([1, 2, 3, 4], [2, 3, 4, 5])).all()
    # The linear and quadratic ones in the order of the geometry's quadratic fit: s_a, s_a s_b.
    assert expo[:5].tolist() == [[1, 0], [0, 1], [2, 0], [1, 1], [0, 2]]
    assert sizes(3, 4).tolist() == [34, 19, 9]
    assert sizes(1, 4).tolist() == [4, 3, 2]


def heterogeneous(points: np.ndarray) -> np.ndarray:
    x, y = points[:, 0], points[:, 1]
    m = np.empty((len(points), 2, 2))
    m[:, 0, 0] = 1.0 + 0.5 * np.sin(3 * x)
    m[:, 1, 1] = 2.0 + y**2
    m[:, 0, 1] = m[:, 1, 0] = 0.2 * x * y
    return m


@pytest.mark.parametrize("smoothing", ["uniform", "variable"])
def test_compiled_kernel_equals_the_numpy_path(smoothing, numpy_path):
    cloud = anisph.jitter(anisph.lattice((17, 17)), 0.3, seed=7)
    tensors = heterogeneous(cloud.points)
    fast = operator_weights(
        Geometry(cloud, 1.7, smoothing=smoothing), 4, tensors, RCOND_FIT, gradient=True
    )
    with numpy_path:
        ref = operator_weights(
            Geometry(cloud, 1.7, smoothing=smoothing), 4, tensors, RCOND_FIT, gradient=True
        )
    np.testing.assert_array_equal(fast.level, ref.level)
    assert (fast.level >= 0).all() and (fast.level > 0).any()
    # Cholesky against LU of normal matrices of condition number up to 1e6.
    scale = np.abs(ref.weights).max()
    np.testing.assert_allclose(fast.weights, ref.weights, rtol=0, atol=1e-9 * scale)
    gscale = np.abs(ref.gradient).max()
    np.testing.assert_allclose(fast.gradient, ref.gradient, rtol=0, atol=1e-9 * gscale)


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_gradient_weights_are_exact_for_quartics(dim):
    n = {1: 41, 2: 17, 3: 9}[dim]
    cloud = anisph.jitter(anisph.lattice((n,) * dim), 0.25, seed=dim)
    geometry = Geometry(cloud, 1.7)
    fit = operator_weights(geometry, 4, np.eye(dim)[None], RCOND_FIT, gradient=True)
    pts = cloud.points
    rng = np.random.default_rng(dim)
    a = rng.normal(size=dim)
    p = (pts @ a) ** 4 + pts[:, 0] ** 3
    grad = 4 * (pts @ a)[:, None] ** 3 * a[None, :]
    grad[:, 0] += 3 * pts[:, 0] ** 2
    pairs = geometry.pairs
    got = np.zeros((cloud.n, dim))
    np.add.at(got, pairs.i, fit.gradient * (p[pairs.j] - p[pairs.i])[:, None])
    exact = fit.level == 0
    assert exact.sum() > cloud.n // 4
    np.testing.assert_allclose(got[exact], grad[exact], rtol=0, atol=1e-8 * np.abs(grad).max())
