"""Box: exact signed distances, closest points, facets and the boundary lattice, by hand and
against anisph.lattice."""

from __future__ import annotations

import math

import numpy as np
import pytest

from anisph import lattice
from anisph.core.domains import Box


def _rows(a):
    return a[np.lexsort(a.T[::-1])]


def test_distance_of_the_unit_square_by_hand():
    box = Box([0, 0], [1, 1])
    x = [[0.5, 0.5], [0.2, 0.9], [2.0, 0.5], [2.0, 3.0], [-1.0, -1.0], [1.0, 0.3]]
    # inside: minus the nearest face; outside: the Euclidean distance to the square.
    expected = [-0.5, -0.1, 1.0, math.sqrt(5.0), math.sqrt(2.0), 0.0]
    np.testing.assert_allclose(box.distance(x), expected, atol=1e-15)


def test_distance_of_a_3d_box_by_hand():
    box = Box([0, 0, 0], [1, 2, 3])
    x = [[0.5, 1.0, 1.5], [2.0, 3.0, 4.0], [0.5, 1.0, 3.5], [0.5, 0.1, 1.5]]
    np.testing.assert_allclose(box.distance(x), [-0.5, math.sqrt(3.0), 0.5, -0.1], atol=1e-15)


def test_closest_points_and_normals():
    box = Box([0, 0], [1, 1])
    y, n = box.closest([[0.2, 0.5], [2.0, 3.0], [0.5, -1.0], [0.7, 0.5]])
    np.testing.assert_allclose(y, [[0, 0.5], [1, 1], [0.5, 0], [1, 0.5]], atol=1e-15)
    r = 1 / math.sqrt(2)
    np.testing.assert_allclose(n, [[-1, 0], [r, r], [0, -1], [1, 0]], atol=1e-15)
    y, n = Box([0, 0, 0], [1, 1, 1]).closest([[2.0, 2.0, 2.0], [1.5, 1.5, 0.5]])
    np.testing.assert_allclose(y, [[1, 1, 1], [1, 1, 0.5]], atol=1e-15)
    np.testing.assert_allclose(n, [[1, 1, 1] / np.sqrt(3), [r, r, 0]], atol=1e-15)


def test_measure():
    assert Box([0, 0], [2, 3]).measure == 6.0
    assert Box([1, 1, 1], [2, 3, 4]).measure == 6.0


@pytest.mark.parametrize("dim", [2, 3])
def test_facets_are_the_faces_outward(dim):
    box = Box(np.zeros(dim), np.arange(1, dim + 1))
    f = box.facets
    assert f.count == 2 * dim
    assert len(f.simplices) == (4 if dim == 2 else 12)
    # every vertex lies on its plane n . x = c
    on = np.einsum("tka,ta->tk", f.simplices, f.normal[f.plane]) - f.offset[f.plane, None]
    np.testing.assert_allclose(on, 0.0, atol=1e-15)
    s = f.simplices
    if dim == 2:
        edge = s[:, 1] - s[:, 0]
        rotated = np.stack([edge[:, 1], -edge[:, 0]], axis=1)  # ccw: outward = direction by -90
    else:
        rotated = np.cross(s[:, 1] - s[:, 0], s[:, 2] - s[:, 0])
    assert (np.einsum("ta,ta->t", rotated, f.normal[f.plane]) > 0).all()
    # the faces' areas add up to the boundary's
    size = np.linalg.norm(rotated, axis=1) / (1 if dim == 2 else 2)
    side = np.arange(1, dim + 1)
    expected = 2 * sum(np.prod(np.delete(side, k)) for k in range(dim))
    assert size.sum() == pytest.approx(expected, rel=1e-14)


def test_boundary_lattice_is_anisph_lattice_boundary_2d():
    # [0, 1] x [0, 2] at 0.3: ceil(1/0.3) = 4 and ceil(2/0.3) = 7 steps, 2 (5 + 8) - 4 = 22 nodes
    pts, nrm = Box([0, 0], [1, 2]).sample_boundary(0.3)
    assert len(pts) == 22
    ref = lattice((5, 8), [0, 0], [1, 2])
    b = ref.boundary
    order, ref_order = np.lexsort(pts.T[::-1]), np.lexsort(ref.points[b].T[::-1])
    np.testing.assert_allclose(pts[order], ref.points[b][ref_order], atol=1e-15)
    np.testing.assert_allclose(nrm[order], ref.normals[b][ref_order], atol=1e-15)


def test_boundary_lattice_is_anisph_lattice_boundary_3d():
    pts, nrm = Box([0, 0, 0], [1, 1, 2]).sample_boundary(0.25)
    ref = lattice((5, 5, 9), [0, 0, 0], [1, 1, 2])
    b = ref.boundary
    assert len(pts) == int(b.sum()) == 5 * 5 * 9 - 3 * 3 * 7
    order, ref_order = np.lexsort(pts.T[::-1]), np.lexsort(ref.points[b].T[::-1])
    np.testing.assert_allclose(pts[order], ref.points[b][ref_order], atol=1e-15)
    np.testing.assert_allclose(nrm[order], ref.normals[b][ref_order], atol=1e-15)


def test_graded_boundary_2d():
    box = Box([0, 0], [1, 1])

    def s(x):
        return 0.02 * (1 + x[:, 0])

    pts, nrm = box.sample_boundary(s)
    assert np.abs(box.distance(pts)).max() < 1e-12
    for corner in [[0, 0], [1, 0], [1, 1], [0, 1]]:
        assert (np.abs(pts - corner).max(axis=1) == 0).sum() == 1
    # consecutive points (ordered around the square) no farther apart than the larger spacing
    gap = np.linalg.norm(np.roll(pts, -1, axis=0) - pts, axis=1)
    bound = np.maximum(s(pts), s(np.roll(pts, -1, axis=0)))
    assert (gap <= bound * (1 + 1e-9)).all()
    np.testing.assert_allclose(np.linalg.norm(nrm, axis=1), 1.0, atol=1e-15)


def test_graded_boundary_3d():
    box = Box([0, 0, 0], [1, 1, 1])

    def s(x):
        return 0.08 * (1 + x[:, 2])

    pts, nrm = box.sample_boundary(s)
    assert np.abs(box.distance(pts)).max() < 1e-12
    corners = np.array(np.meshgrid([0, 1], [0, 1], [0, 1], indexing="ij")).reshape(3, -1).T
    for corner in corners:
        at = np.flatnonzero(np.abs(pts - corner).max(axis=1) == 0)
        assert len(at) == 1
        np.testing.assert_allclose(nrm[at[0]], (2 * corner - 1) / np.sqrt(3), atol=1e-15)
    _, ref = box.closest(pts)
    np.testing.assert_allclose(nrm, ref, atol=1e-12)
    # every point of a face lies within the local spacing of a sample
    rng = np.random.default_rng(1)
    probe = rng.uniform(0, 1, (2000, 3))
    probe[np.arange(2000), rng.integers(0, 3, 2000)] = rng.integers(0, 2, 2000)
    from scipy.spatial import cKDTree

    gap, _ = cKDTree(pts).query(probe)
    assert (gap <= 1.2 * s(probe)).all()


def test_scaled():
    box = Box([0, 1], [1, 2]).scaled([2, 3])
    np.testing.assert_array_equal(box.lower, [0, 3])
    np.testing.assert_array_equal(box.upper, [2, 6])


@pytest.mark.parametrize(
    ("lower", "upper", "match"),
    [
        ([0], [1], "lower must be 2 or 3"),
        ([0, 0, 0, 0], [1, 1, 1, 1], "lower must be 2 or 3"),
        ([0, 0], [1, np.nan], "upper must be 2 or 3 finite"),
        ([0, 0], [1, 1, 1], "same length"),
        ([0, 0], [1, 0], "upper must exceed lower"),
        ("ab", [1, 1], "lower must be"),
    ],
)
def test_bad_corners(lower, upper, match):
    with pytest.raises(ValueError, match=match):
        Box(lower, upper)


@pytest.mark.parametrize("spacing", [0.0, -1.0, np.nan, np.inf, "x", True, None])
def test_bad_spacing(spacing):
    with pytest.raises(ValueError, match="spacing"):
        Box([0, 0], [1, 1]).sample_boundary(spacing)


def test_bad_callable_spacing():
    box = Box([0, 0], [1, 1])
    with pytest.raises(ValueError, match="spacing must return an array of shape"):
        box.sample_boundary(lambda x: np.ones(3))
    with pytest.raises(ValueError, match="spacing must return positive finite"):
        box.sample_boundary(lambda x: -np.ones(len(x)))


def test_too_fine_a_spacing():
    with pytest.raises(ValueError, match="spacing: the boundary would have about"):
        Box([0, 0, 0], [1, 1, 1]).sample_boundary(1e-5)


def test_bad_points_and_factors():
    box = Box([0, 0], [1, 1])
    with pytest.raises(ValueError, match=r"points must be an \(Q, 2\) array"):
        box.distance([[0, 0, 0]])
    with pytest.raises(ValueError, match="factors"):
        box.scaled([1, -1])
    with pytest.raises(ValueError, match="factors"):
        box.scaled([1, 1, 1])
