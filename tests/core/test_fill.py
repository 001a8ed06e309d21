"""fill: clouds in any domain - the lattice of a box, particles on and inside the boundary,
volumes that tile the domain, graded spacing, determinism, every error path, and a solve."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

import anisph
from anisph import lattice
from anisph.core.domains import Box, Implicit, Polygon, Surface, ball, disc
from anisph.core.fill import _lumped_mass, fill

L_SHAPE = Polygon([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]])
CUBE = Surface(
    np.array([[(k >> 2) & 1, (k >> 1) & 1, k & 1] for k in range(8)], dtype=float),
    np.array(
        [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
         [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]
    ),
)  # fmt: skip


def _level(x):
    return 0.5 * ((x**2).sum(axis=1) - 1.0)


def _check(cloud, domain, s, *, min_gap=None):
    """The properties every filled cloud has."""
    assert cloud.domain is domain
    b = cloud.boundary
    phi = domain.distance(cloud.points)
    assert np.abs(phi[b]).max() < 1e-10 * domain.extent
    assert (phi[~b] < 0).all()
    n = cloud.normals[b]
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    assert (domain.distance(cloud.points[b] + 1e-3 * s * n) > 0).all()
    assert (cloud.volumes > 0).all()
    if min_gap is not None:
        near, _ = cKDTree(cloud.points).query(cloud.points, k=2)
        assert near[:, 1].min() > min_gap


def test_a_box_without_jitter_is_anisph_lattice():
    for dim in (2, 3):
        box = Box(np.zeros(dim), np.ones(dim))
        cloud = fill(box, 0.1)
        ref = lattice((11,) * dim)
        order = np.lexsort(cloud.points.T[::-1])
        ref_order = np.lexsort(ref.points.T[::-1])
        np.testing.assert_allclose(cloud.points[order], ref.points[ref_order], atol=1e-15)
        np.testing.assert_array_equal(cloud.boundary[order], ref.boundary[ref_order])
        np.testing.assert_allclose(cloud.volumes[order], ref.volumes[ref_order], rtol=1e-12)
        np.testing.assert_allclose(cloud.normals[order], ref.normals[ref_order], atol=1e-15)
        assert cloud.spacing == 0.1
        assert not cloud.boundary[: int((~cloud.boundary).sum())].any()  # interior first


@pytest.mark.parametrize("domain", [Box([0, 0], [2, 1]), L_SHAPE, disc([0.5, 0], 1.5)])
def test_jittered_clouds_tile_the_domain(domain):
    s = 0.05
    cloud = fill(domain, s, jitter=0.3, seed=3)
    _check(cloud, domain, s, min_gap=0.3 * s)
    # volumes sum to the exact measure (the band's shares are scaled to it)
    assert cloud.volumes.sum() == pytest.approx(domain.measure, rel=1e-12)
    interior = ~cloud.boundary
    assert (domain.distance(cloud.points[interior]) < -0.5 * s).all()


def test_volumes_integrate_to_second_order():
    # int_disc r^2 dA = pi / 2; the error falls about fourfold per halving of the spacing
    errors = []
    for s in (0.05, 0.025):
        cloud = fill(disc([0, 0], 1), s)
        errors.append(abs(np.sum(cloud.volumes * (cloud.points**2).sum(axis=1)) - math.pi / 2))
    assert errors[0] / errors[1] > 3.0


def test_an_implicit_domain_and_its_estimated_measure():
    domain = Implicit(_level, [-1, -1], [1, 1])
    cloud = fill(domain, 0.05, jitter=0.2)
    _check(cloud, domain, 0.05, min_gap=0.3 * 0.05)
    assert cloud.volumes.sum() == pytest.approx(domain.measure, rel=1e-12)
    assert cloud.volumes.sum() == pytest.approx(math.pi, rel=1e-5)


def test_3d_domains():
    for domain, measure in ((ball([0, 0, 0], 1), 4 * math.pi / 3), (CUBE, 1.0)):
        cloud = fill(domain, 0.1, jitter=0.3)
        _check(cloud, domain, 0.1, min_gap=0.3 * 0.1 * 0.5)
        assert cloud.volumes.sum() == pytest.approx(measure, rel=1e-12)


def test_graded_3d():
    box = Box([0, 0, 0], [1, 1, 1])
    cloud = fill(box, lambda x: 0.1 * (1 + x[:, 2]), jitter=0.2)
    _check(cloud, box, 0.1)
    # the lumped mass of a triangulation of the box (of points joggled by 1e-7 spacings)
    assert cloud.volumes.sum() == pytest.approx(1.0, rel=1e-6)


def test_without_boundary_particles():
    cloud = fill(L_SHAPE, 0.1, boundary=False)
    assert not cloud.boundary.any()
    assert cloud.volumes.sum() == pytest.approx(3.0, rel=1e-12)


def test_the_same_seed_gives_the_same_cloud():
    a = fill(L_SHAPE, 0.1, jitter=0.3, seed=7)
    b = fill(L_SHAPE, 0.1, jitter=0.3, seed=7)
    c = fill(L_SHAPE, 0.1, jitter=0.3, seed=8)
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.volumes, b.volumes)
    assert a.points.shape != c.points.shape or not np.array_equal(a.points, c.points)
    g = [fill(disc([0, 0], 1), lambda x: 0.05 + 0.05 * x[:, 0] ** 2, 0.3, seed=1) for _ in "ab"]
    np.testing.assert_array_equal(g[0].points, g[1].points)


def test_graded_cloud_follows_the_spacing():
    def s(x):
        return 0.01 * (1 + 2 * x[:, 0])

    box = Box([0, 0], [1, 1])
    cloud = fill(box, s, jitter=0.3)
    _check(cloud, box, 0.01)
    # the Delaunay triangulation of points that include the corners covers the box
    assert cloud.volumes.sum() == pytest.approx(1.0, rel=1e-12)
    assert cloud.spacing == pytest.approx(math.sqrt(cloud.volumes.mean()), rel=1e-12)
    near, _ = cKDTree(cloud.points).query(cloud.points, k=2)
    x = cloud.points[:, 0]
    left, right = x < 0.1, x > 0.9
    ratio = near[left, 1].mean() / near[right, 1].mean()
    expected = s(np.array([[0.05, 0]]))[0] / s(np.array([[0.95, 0]]))[0]
    assert ratio == pytest.approx(expected, rel=0.3)
    # no two particles closer than 0.85 of the smaller of their spacings
    _, pair = cKDTree(cloud.points).query(cloud.points, k=2)
    gap = np.linalg.norm(cloud.points - cloud.points[pair[:, 1]], axis=1)
    assert (
        gap >= 0.85 * np.minimum(s(cloud.points), s(cloud.points[pair[:, 1]])) * (1 - 1e-9)
    ).all()


def test_graded_disc_volumes_converge_to_second_order():
    # the triangulated region is the disc less the segments cut off by the boundary chords
    errors = []
    for f in (1.0, 0.5):
        cloud = fill(disc([0, 0], 1), lambda x, f=f: f * 0.04 * (1 + 0.5 * x[:, 0]), jitter=0.3)
        _check(cloud, cloud.domain, f * 0.02)
        errors.append(math.pi - cloud.volumes.sum())
    assert errors[0] > 0 and errors[1] > 0
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=0.1)


def test_graded_non_convex_domain_drops_the_hull_simplices():
    cloud = fill(L_SHAPE, lambda x: 0.05 + 0.02 * x[:, 1])
    _check(cloud, L_SHAPE, 0.05)
    # straight edges, vertices included: the kept simplices cover the polygon
    assert cloud.volumes.sum() == pytest.approx(3.0, rel=1e-12)


@pytest.mark.parametrize("spacing", [0.0, -0.1, np.nan, np.inf, "0.1x", True])
def test_bad_spacing(spacing):
    with pytest.raises(ValueError, match="spacing"):
        fill(L_SHAPE, spacing)


def test_errors():
    with pytest.raises(TypeError, match="domain must be a Domain"):
        fill("square", 0.1)
    with pytest.raises(ValueError, match="spacing must return an array of shape"):
        fill(L_SHAPE, lambda x: np.ones(2))
    with pytest.raises(ValueError, match="spacing must return positive finite"):
        fill(L_SHAPE, lambda x: np.zeros(len(x)))
    for jitter in (-0.1, 0.5, "x"):
        with pytest.raises(ValueError, match="jitter"):
            fill(L_SHAPE, 0.1, jitter=jitter)
    with pytest.raises(ValueError, match=r"spacing: the cloud would have about 3e\+10 points"):
        fill(L_SHAPE, 1e-5)
    with pytest.raises(ValueError, match="spacing: the cloud would have about"):
        fill(L_SHAPE, lambda x: np.full(len(x), 1e-5))
    with pytest.raises(ValueError, match="no interior particle"):
        fill(disc([0, 0], 1), 3.0)
    with pytest.raises(ValueError, match="no interior particle"):
        fill(disc([0, 0], 1), lambda x: np.full(len(x), 3.0))
    wrong = Implicit(lambda x: np.linalg.norm(x, axis=1) - 1, [-1, -1], [1, 1], measure=0.5)
    with pytest.raises(ValueError, match="does not exceed the volume"):
        fill(wrong, 0.05)


def test_a_particle_in_no_simplex_inside_is_refused():
    # the far particle's simplices all have their centroid outside the box
    points = np.array([[0, 0], [1, 0], [0, 1], [1, 1], [5, 5]], dtype=float)
    with pytest.raises(ValueError, match="1 particle"):
        _lumped_mass(Box([0, 0], [1, 1]), points)


M = np.array([[1.5, 0.5], [0.5, 1.5]])


def _pressure(x):
    return np.sin(np.pi * x[:, 0]) * np.cos(np.pi * x[:, 1]) + x[:, 0] ** 2


def _source(x):
    # -div(M grad p) with p_xx = -pi^2 sin cos + 2, p_yy = -pi^2 sin cos, p_xy = -pi^2 cos sin
    sc = np.sin(np.pi * x[:, 0]) * np.cos(np.pi * x[:, 1])
    cs = np.cos(np.pi * x[:, 0]) * np.sin(np.pi * x[:, 1])
    pxx, pyy, pxy = -(np.pi**2) * sc + 2, -(np.pi**2) * sc, -(np.pi**2) * cs
    return -(M[0, 0] * pxx + M[1, 1] * pyy + 2 * M[0, 1] * pxy)


def test_the_default_scheme_converges_on_a_filled_disc():
    spacings = np.array([0.1, 0.05, 0.025])
    errors = []
    for s in spacings:
        cloud = fill(disc([0, 0], 1), s)
        problem = anisph.Problem(cloud, mobility=M, source=_source, dirichlet=_pressure)
        errors.append(anisph.errors(anisph.solve(problem), pressure=_pressure)["e_p"])
    rate = np.polyfit(np.log(spacings), np.log(errors), 1)[0]
    assert rate >= 1.8
    assert errors[-1] < 5e-3
