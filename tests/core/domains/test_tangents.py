"""The domain of a cloud's boundary points and normals (anisph.core.domains.tangents)."""

from __future__ import annotations

import numpy as np
import pytest

from anisph.core.domains.tangents import Tangents


def square_points():
    # The mid-points of the unit square's sides with their outward normals.
    points = np.array([[0.5, 0.0], [1.0, 0.5], [0.5, 1.0], [0.0, 0.5]])
    normals = np.array([[0.0, -1.0], [1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]])
    return points, normals


def test_distance_is_the_nearest_points_tangent_plane():
    domain = Tangents(*square_points(), measure=1.0)
    # (0.5, 0.2): nearest the bottom point, 0.2 inside; (1.3, 0.5): 0.3 beyond the right side.
    np.testing.assert_allclose(domain.distance([[0.5, 0.2], [1.3, 0.5]]), [-0.2, 0.3])
    foot, normal = domain.closest([[0.5, 0.2]])
    np.testing.assert_allclose(foot, [[0.5, 0.0]])
    np.testing.assert_allclose(normal, [[0.0, -1.0]])
    assert domain.contains([[0.5, 0.5]]).all() and domain.facets is None
    assert domain.measure == 1.0


def test_scaled_maps_points_normals_and_measure():
    domain = Tangents(*square_points(), measure=1.0).scaled([2.0, 0.5])
    # The right side's point to (2, 0.25); a normal is a covector, (1, 0) stays (1, 0).
    np.testing.assert_allclose(domain.points[1], [2.0, 0.25])
    np.testing.assert_allclose(domain.normals[1], [1.0, 0.0])
    assert domain.measure == pytest.approx(1.0)


@pytest.mark.parametrize(
    "points, normals, measure, message",
    [
        (np.zeros((0, 2)), np.zeros((0, 2)), 1.0, "points must be"),
        (np.zeros((2, 2)), np.zeros((3, 2)), 1.0, "normals must have the shape"),
        (np.zeros((1, 2)), np.array([[2.0, 0.0]]), 1.0, "unit vectors"),
        (np.zeros((1, 2)), np.array([[1.0, 0.0]]), 0.0, "measure must be positive"),
    ],
)
def test_bad_input_is_refused(points, normals, measure, message):
    with pytest.raises(ValueError, match=message):
        Tangents(points, normals, measure)
