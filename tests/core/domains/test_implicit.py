"""Implicit domains: the disc and ball by hand, a level-set function that is not a distance, the
Newton projection, the estimated measure and the boundary sampling."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from anisph.core.domains import Implicit, ball, disc
from anisph.core.domains.implicit import RADIUS


def _level(x):
    """(|x|^2 - 1) / 2: the unit disc, grad = x (|grad| <= sqrt(2) in [-1, 1]^2), not a distance."""
    return 0.5 * ((x**2).sum(axis=1) - 1.0)


def test_disc_by_hand():
    d = disc([1.0, 2.0], 0.5)
    np.testing.assert_allclose(d.distance([[1, 2], [2, 2], [1, 2.25]]), [-0.5, 0.5, -0.25])
    y, n = d.closest([[2.0, 2.0], [1.0, 2.1]])
    np.testing.assert_allclose(y, [[1.5, 2.0], [1.0, 2.5]], atol=1e-15)
    np.testing.assert_allclose(n, [[1, 0], [0, 1]], atol=1e-15)
    assert d.measure == pytest.approx(math.pi / 4, rel=1e-15)
    assert d.facets is None
    np.testing.assert_array_equal(d.lower, [0.5, 1.5])


def test_disc_boundary_constant():
    pts, nrm = disc([0, 0], 1).sample_boundary(0.1)
    assert len(pts) == math.ceil(2 * math.pi / 0.1)  # 63 equal angles
    np.testing.assert_allclose(np.linalg.norm(pts, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(nrm, pts, atol=1e-15)
    gap = np.linalg.norm(np.roll(pts, -1, axis=0) - pts, axis=1)
    assert gap.max() <= 0.1


def test_disc_boundary_graded():
    def s(x):
        return 0.02 * (2 + x[:, 0])

    pts, _ = disc([0, 0], 1).sample_boundary(s)
    gap = np.linalg.norm(np.roll(pts, -1, axis=0) - pts, axis=1)
    assert (gap <= np.maximum(s(pts), s(np.roll(pts, -1, axis=0))) * (1 + 1e-9)).all()
    # n = ceil(int_0^2pi dt / (0.02 (2 + cos t))) = ceil(2 pi / (0.02 sqrt 3)) = 182
    assert len(pts) == math.ceil(2 * math.pi / (0.02 * math.sqrt(3)))


def test_ball_by_hand():
    b = ball([0, 0, 0], 2.0)
    np.testing.assert_allclose(b.distance([[0, 0, 0], [3, 0, 0], [1, 1, 1]]), [-2, 1, 3**0.5 - 2])
    assert b.measure == pytest.approx(32 * math.pi / 3, rel=1e-15)
    pts, nrm = b.sample_boundary(0.3)
    assert np.abs(b.distance(pts)).max() < 1e-12 * b.extent
    np.testing.assert_allclose(nrm, pts / 2, atol=1e-12)
    near, _ = cKDTree(pts).query(pts, k=2)
    assert near[:, 1].min() >= RADIUS * 0.3 * (1 - 1e-9)


def test_level_set_newton_projection_and_gradient():
    dom = Implicit(_level, [-1, -1], [1, 1])
    x = np.array([[2.0, 0.0], [0.3, 0.4], [-0.1, 0.7]])
    np.testing.assert_allclose(dom.grad(x), x, atol=1e-8)  # central differences of |x|^2 / 2
    y, n = dom.closest(x)
    # on a radial line the Newton steps stay radial: the closest point is x / |x|
    ref = x / np.linalg.norm(x, axis=1, keepdims=True)
    np.testing.assert_allclose(y, ref, atol=1e-12)
    np.testing.assert_allclose(n, ref, atol=1e-8)
    analytic = Implicit(_level, [-1, -1], [1, 1], gradient=lambda p: p)
    np.testing.assert_allclose(analytic.closest(x)[0], ref, atol=1e-12)


def test_estimated_measure():
    # the smoothed-indicator rule on cells of extent / 4096 gives pi to well below 1e-5
    assert Implicit(_level, [-1, -1], [1, 1]).measure == pytest.approx(math.pi, rel=1e-5)
    exact = Implicit(lambda x: np.linalg.norm(x, axis=1) - 1, [-1, -1, -1], [1, 1, 1])
    assert exact.measure == pytest.approx(4 * math.pi / 3, rel=1e-4)
    assert Implicit(_level, [-1, -1], [1, 1], measure=3.0).measure == 3.0


def test_level_set_boundary_sampling():
    dom = Implicit(_level, [-1, -1], [1, 1])
    pts, nrm = dom.sample_boundary(0.05)
    assert np.abs(dom.distance(pts)).max() < 1e-12 * dom.extent
    np.testing.assert_allclose(nrm, pts, atol=1e-8)
    # the contour is sampled like a curve: ceil(perimeter / s) points about s apart (the
    # projection from the inscribed polyline stretches the steps by O(h^2))
    assert len(pts) == math.ceil(2 * math.pi / 0.05)
    gap = np.linalg.norm(np.roll(pts, -1, axis=0) - pts, axis=1)
    assert gap.max() <= 0.05 * (1 + 1e-3) and gap.min() >= 0.05 * 0.99


def test_several_contours():
    # a disc of radius 0.4 with a hole of radius 0.2, and a disc of radius 0.3
    def phi(x):
        left = np.linalg.norm(x - [-0.5, 0], axis=1)
        right = np.linalg.norm(x - [0.5, 0], axis=1)
        return np.maximum(np.minimum(left - 0.4, right - 0.3), 0.2 - left)

    dom = Implicit(phi, [-1, -1], [1, 1])
    pts, nrm = dom.sample_boundary(0.02)
    assert np.abs(dom.distance(pts)).max() < 1e-12
    # ceil(2 pi r / s) on each circle: 126 + 95 + 63
    assert len(pts) == 126 + 95 + 63
    assert (dom.distance(pts + 1e-4 * nrm) > 0).all()
    assert dom.measure == pytest.approx(math.pi * (0.16 - 0.04 + 0.09), rel=1e-5)


def test_graded_level_set_sampling():
    dom = Implicit(_level, [-1, -1], [1, 1])

    def s(x):
        return 0.03 * (2 + x[:, 0])

    pts, _ = dom.sample_boundary(s)
    near, _ = cKDTree(pts).query(pts, k=2)
    left, right = pts[:, 0] < -0.8, pts[:, 0] > 0.8
    # local spacing follows s: s(-1) / s(1) = 1 / 3
    ratio = near[left, 1].mean() / near[right, 1].mean()
    assert ratio == pytest.approx(1 / 3, rel=0.3)


def test_scaled():
    assert disc([1, 0], 1).scaled([2, 2]).measure == pytest.approx(4 * math.pi, rel=1e-15)
    ellipse = disc([0, 0], 1).scaled([2, 1])
    assert ellipse.measure == pytest.approx(2 * math.pi, rel=1e-15)
    np.testing.assert_array_equal(ellipse.distance([[1.9, 0], [0, 1.1], [0, 0.9]]) < 0, [1, 0, 1])
    level = Implicit(_level, [-1, -1], [1, 1], gradient=lambda p: p).scaled([3, 1])
    y, _ = level.closest([[4.0, 0.0]])
    np.testing.assert_allclose(y, [[3.0, 0.0]], atol=1e-12)


def test_errors():
    with pytest.raises(TypeError, match="function must be callable"):
        Implicit(3.0, [0, 0], [1, 1])
    with pytest.raises(TypeError, match="gradient must be callable"):
        Implicit(_level, [-1, -1], [1, 1], gradient=1)
    with pytest.raises(ValueError, match="upper must exceed lower"):
        Implicit(_level, [1, 1], [-1, -1])
    with pytest.raises(ValueError, match="upper must exceed lower"):
        Implicit(_level, [1, 1], [2, 2, 2])
    for bad in (0.0, -1.0, np.nan, "x"):
        with pytest.raises(ValueError, match="measure must be"):
            Implicit(_level, [-1, -1], [1, 1], measure=bad)
    with pytest.raises(ValueError, match=r"function must return shape \("):
        Implicit(lambda x: np.zeros(3), [-1, -1], [1, 1])
    with pytest.raises(ValueError, match="function must be finite"):
        Implicit(lambda x: np.full(len(x), np.nan), [-1, -1], [1, 1])
    with pytest.raises(ValueError, match="the box must contain the domain"):
        Implicit(_level, [-0.5, -0.5], [0.5, 0.5])
    with pytest.raises(ValueError, match="gradient must return"):
        Implicit(_level, [-1, -1], [1, 1], gradient=lambda p: p[:, :1]).closest([[2.0, 0]])
    with pytest.raises(ValueError, match="grad phi vanishes"):
        disc([0, 0], 1).closest([[0.0, 0.0]])
    nowhere = Implicit(lambda x: (x**2).sum(axis=1) + 1.0, [-1, -1], [1, 1])
    with pytest.raises(ValueError, match="did not converge"):
        nowhere.closest([[0.5, 0.5]])
    with pytest.raises(ValueError, match="nowhere negative"):
        _ = nowhere.measure
    with pytest.raises(ValueError, match="radius must be positive"):
        disc([0, 0], 0)
    with pytest.raises(ValueError, match="radius must be a positive number"):
        ball([0, 0, 0], "r")
    with pytest.raises(ValueError, match="centre must be 2 numbers"):
        disc([0, 0, 0], 1)
    with pytest.raises(ValueError, match="centre must be 3 numbers"):
        ball([0, 0], 1)
    with pytest.raises(ValueError, match="spacing"):
        disc([0, 0], 1).sample_boundary(0)
    steep = Implicit(lambda x: 100 * (np.linalg.norm(x, axis=1) - 0.5), [-1, -1], [1, 1])
    with pytest.raises(ValueError, match="no lattice node lies near phi = 0"):
        steep.sample_boundary(0.05)

    def lopsided(x):
        return (np.linalg.norm(x, axis=1) - 0.5) * np.where(x[:, 0] > 0, 30.0, 1.0)

    with pytest.raises(ValueError, match="breaks off"):
        Implicit(lopsided, [-1, -1], [1, 1]).sample_boundary(0.05)
