"""Polygon: exact signed distances (by hand, against Box and matplotlib's point-in-polygon test),
closest points, facets and the boundary sampling."""

from __future__ import annotations

import math

import numpy as np
import pytest
from matplotlib.path import Path

from anisph.core.domains import Box, Polygon

L_SHAPE = [[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]]


def test_square_is_the_box():
    square = Polygon([[0, 0], [1, 0], [1, 1], [0, 1]])
    x = np.random.default_rng(0).uniform(-1, 2, (5000, 2))
    np.testing.assert_allclose(square.distance(x), Box([0, 0], [1, 1]).distance(x), atol=1e-15)


def test_l_shape_by_hand():
    shape = Polygon(L_SHAPE)
    x = [[1.5, 1.5], [0.5, 0.5], [1.5, 0.5], [0.9, 0.9], [1.2, 1.1], [3.0, 0.5], [1.0, 1.0]]
    # (1.5, 1.5) in the notch is 0.5 from x = 1; (0.9, 0.9) sees the re-entrant vertex (1, 1) at
    # sqrt(0.02); (1.2, 1.1) is 0.1 above y = 1 in the notch.
    expected = [0.5, -0.5, -0.5, -math.sqrt(0.02), 0.1, 1.0, 0.0]
    np.testing.assert_allclose(shape.distance(x), expected, atol=1e-15)


def test_sign_agrees_with_matplotlib():
    shape = Polygon(L_SHAPE)
    x = np.random.default_rng(1).uniform(-0.5, 2.5, (20000, 2))
    inside = Path(np.array(L_SHAPE)).contains_points(x)
    phi = shape.distance(x)
    clear = np.abs(phi) > 1e-9
    assert ((phi < 0) == inside)[clear].all()


def test_many_edges_against_brute_force():
    # a 300-gon with a wavy radius: more edges than the brute-force limit, so the KD-tree path
    t = np.linspace(0, 2 * np.pi, 300, endpoint=False)
    r = 1 + 0.3 * np.sin(5 * t)
    v = np.column_stack([r * np.cos(t), r * np.sin(t)])
    shape = Polygon(v)
    x = np.random.default_rng(2).uniform(-1.5, 1.5, (4000, 2))
    a, b = v, np.roll(v, -1, axis=0)
    e = b - a
    tt = np.clip(((x[:, None] - a) * e).sum(2) / (e * e).sum(1), 0, 1)
    ref = np.linalg.norm(x[:, None] - a - tt[..., None] * e, axis=2).min(axis=1)
    ref = np.where(Path(v).contains_points(x), -ref, ref)
    np.testing.assert_allclose(shape.distance(x), ref, atol=1e-14)


def test_orientation_is_counter_clockwise():
    clockwise = Polygon(L_SHAPE[::-1])
    v = clockwise.vertices
    assert 0.5 * np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1]) > 0
    x = np.random.default_rng(3).uniform(-0.5, 2.5, (1000, 2))
    np.testing.assert_allclose(clockwise.distance(x), Polygon(L_SHAPE).distance(x), atol=1e-15)


def test_closest_points_and_normals():
    y, n = Polygon(L_SHAPE).closest([[0.9, 0.9], [0.5, -1.0], [2.5, -0.5], [1.5, 0.9]])
    np.testing.assert_allclose(y, [[1, 1], [0.5, 0], [2, 0], [1.5, 1]], atol=1e-15)
    r = 1 / math.sqrt(2)
    # (1, 1): edges (2,1)-(1,1) with normal (0, 1) and (1,1)-(1,2) with normal (1, 0)
    np.testing.assert_allclose(n, [[r, r], [0, -1], [r, -r], [0, 1]], atol=1e-15)


def test_measure_by_the_shoelace_formula():
    assert Polygon(L_SHAPE).measure == pytest.approx(3.0, rel=1e-15)
    assert Polygon([[0, 0], [4, 0], [0, 3]]).measure == pytest.approx(6.0, rel=1e-15)
    assert Polygon(L_SHAPE).scaled([2, 3]).measure == pytest.approx(18.0, rel=1e-15)


def test_facets():
    assert Polygon(L_SHAPE).facets.count == 6
    # a collinear vertex splits an edge: 5 segments on 4 planes
    f = Polygon([[0, 0], [0.5, 0], [1, 0], [1, 1], [0, 1]]).facets
    assert len(f.simplices) == 5 and f.count == 4
    # the two top edges of a U lie on y = 2 with the same normal: one plane
    u = Polygon([[0, 0], [3, 0], [3, 2], [2, 2], [2, 1], [1, 1], [1, 2], [0, 2]]).facets
    assert u.count == 7
    top = np.flatnonzero(np.all(u.simplices[:, :, 1] == 2, axis=1))
    assert len(top) == 2 and u.plane[top[0]] == u.plane[top[1]]
    np.testing.assert_allclose(u.normal[u.plane[top[0]]], [0, 1], atol=1e-15)
    assert u.offset[u.plane[top[0]]] == pytest.approx(2.0)


def test_boundary_sampling_constant():
    shape = Polygon(L_SHAPE)
    pts, nrm = shape.sample_boundary(0.3)
    # edges of length 2, 1, 1, 1, 1, 2: ceil(L / 0.3) = 7, 4, 4, 4, 4, 7 points each
    assert len(pts) == 30
    assert np.abs(shape.distance(pts)).max() < 1e-12
    for v in L_SHAPE:
        assert (np.abs(pts - v).max(axis=1) == 0).sum() == 1
    gap = np.linalg.norm(np.roll(pts, -1, axis=0) - pts, axis=1)
    assert gap.max() <= 0.3 * (1 + 1e-12)
    np.testing.assert_allclose(np.linalg.norm(nrm, axis=1), 1.0, atol=1e-15)
    _, ref = shape.closest(pts)
    np.testing.assert_allclose(nrm, ref, atol=1e-15)
    assert (shape.distance(pts + 1e-6 * nrm) > 0).all()


def test_boundary_sampling_graded():
    square = Polygon([[0, 0], [1, 0], [1, 1], [0, 1]])

    def s(x):
        return 0.02 * (1 + x[:, 0])

    pts, _ = square.sample_boundary(s)
    # intervals ceil(int ds / s): bottom and top ln 2 / 0.02 = 34.7 -> 35, x = 1: 25, x = 0: 50
    assert len(pts) == 35 + 25 + 35 + 50
    gap = np.linalg.norm(np.roll(pts, -1, axis=0) - pts, axis=1)
    assert (gap <= np.maximum(s(pts), s(np.roll(pts, -1, axis=0))) * (1 + 1e-9)).all()


@pytest.mark.parametrize(
    ("vertices", "match"),
    [
        ([[0, 0], [1, 0]], "at least 3 vertices"),
        ([[0, 0], [1, 0], [1, 1], [0, 0]], "repeated"),
        ([[0, 0], [1, 0], [2, 0]], "zero area"),
        ([[0, 0], [2, 2], [2, 0], [0, 1]], "self-intersects"),
        ([[0, 0], [2, 0], [2, 2], [2, 1]], "self-intersects"),
        ([[0, 0], [3, 0], [3, 1], [1, 1], [1, -1], [0, -1]], "self-intersects"),
        ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], r"\(n, 2\)"),
        ([[0, 0], [1, np.nan], [0, 1]], "finite"),
        ("abc", "vertices must be"),
    ],
)
def test_bad_vertices(vertices, match):
    with pytest.raises(ValueError, match=match):
        Polygon(vertices)


def test_bad_spacing():
    with pytest.raises(ValueError, match="spacing"):
        Polygon(L_SHAPE).sample_boundary(-1)
    with pytest.raises(ValueError, match="spacing: the boundary would have about"):
        Polygon(L_SHAPE).sample_boundary(1e-9)
    with pytest.raises(ValueError, match="factors"):
        Polygon(L_SHAPE).scaled([0, 1])
