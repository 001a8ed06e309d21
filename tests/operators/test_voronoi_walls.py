"""voronoi (and the cell schemes on its tessellation) on a cloud's own domain: cells clipped by
the domain's walls (anisph.operators.voronoi.walls)."""

from __future__ import annotations

import itertools
import warnings

import numpy as np
import pytest
import scipy.sparse as sp

import anisph
from anisph.analysis.convergence import fit_rate
from anisph.core.domains import Polygon, Surface, ball, disc
from anisph.core.fill import fill
from anisph.operators.voronoi.patches import neumann_on_walls
from anisph.operators.voronoi.tessellation import tessellate
from anisph.operators.voronoi.walls import simplex_distance
from anisph.system.box import box_boundary

N2 = np.array([[1.5, 0.5], [0.5, 1.5]])
N3 = np.array([[1.5, 0.5, 0.2], [0.5, 1.5, 0.3], [0.2, 0.3, 1.2]])
L_SHAPE = [(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)]


def smooth(x):
    return np.sin(np.pi * x[:, 0]) * np.cos(np.pi * x[:, 1]) + x[:, 0] ** 2


def smooth_source(x):
    # -div(N grad p) of smooth(), its second derivatives by hand.
    s, c = np.sin(np.pi * x[:, 0]), np.cos(np.pi * x[:, 1])
    cx, sy = np.cos(np.pi * x[:, 0]), np.sin(np.pi * x[:, 1])
    pxx = -(np.pi**2) * s * c + 2.0
    pyy = -(np.pi**2) * s * c
    pxy = -(np.pi**2) * cx * sy
    return -(N2[0, 0] * pxx + 2 * N2[0, 1] * pxy + N2[1, 1] * pyy)


def smooth3(x):
    return np.sin(np.pi * x[:, 0]) * np.cos(np.pi * x[:, 1]) * np.cos(0.5 * np.pi * x[:, 2])


def smooth3_source(x):
    # -div(N grad p) of smooth3(): p_ab by hand, p = S_x C_y C_z (C_z = cos(pi z / 2)).
    sx, cx = np.sin(np.pi * x[:, 0]), np.cos(np.pi * x[:, 0])
    sy, cy = np.sin(np.pi * x[:, 1]), np.cos(np.pi * x[:, 1])
    sz, cz = np.sin(0.5 * np.pi * x[:, 2]), np.cos(0.5 * np.pi * x[:, 2])
    pi2 = np.pi**2
    hess = np.empty((len(x), 3, 3))
    hess[:, 0, 0] = -pi2 * sx * cy * cz
    hess[:, 1, 1] = -pi2 * sx * cy * cz
    hess[:, 2, 2] = -0.25 * pi2 * sx * cy * cz
    hess[:, 0, 1] = hess[:, 1, 0] = -pi2 * cx * sy * cz
    hess[:, 0, 2] = hess[:, 2, 0] = -0.5 * pi2 * cx * cy * sz
    hess[:, 1, 2] = hess[:, 2, 1] = 0.5 * pi2 * sx * sy * sz
    return -np.einsum("ab,nab->n", N3, hess)


def l_shape_jump():
    """Two isotropic materials (1 and 100) split by the line n . x = 1.1, n at 30 degrees, and the
    pressure linear on each side with continuous value and normal flux (g2 from g1 by hand:
    the tangential part kept, the normal part scaled by k1 / k2)."""
    n = np.array([np.cos(np.pi / 6), np.sin(np.pi / 6)])
    k1, k2, c0 = 1.0, 100.0, 1.1
    g1 = np.array([1.0, 0.5])
    g2 = g1 - (g1 @ n) * n + (k1 / k2) * (g1 @ n) * n
    x0 = c0 * n

    def far(x):
        return x @ n > c0

    def pressure(x):
        return np.where(far(x), g1 @ x0 + (x - x0) @ g2, x @ g1)

    def mobility(x):
        return np.where(far(x), k2, k1)[:, None, None] * np.eye(2)

    return pressure, mobility


def rate(spacings, errors):
    return fit_rate(spacings, errors)[1]


@pytest.mark.parametrize("scheme", ["voronoi", "ntpfa"])
def test_linear_pressure_exact_on_a_disc_and_an_l_shape(scheme):
    # Closed cells (the walls' patches included) make a two-point scheme exact for linear p in
    # the metric of a constant tensor.
    g = np.array([1.0, -0.5])
    for domain in (disc((0.0, 0.0), 1.0), Polygon(L_SHAPE)):
        cloud = fill(domain, 0.1, jitter=0.3, seed=1)
        problem = anisph.Problem(cloud, mobility=N2, source=0.0, dirichlet=lambda x: x @ g + 0.3)
        sol = anisph.solve(problem, scheme=scheme)
        assert np.abs(sol.pressure - cloud.points @ g - 0.3).max() < 1e-8


def test_linear_pressure_exact_in_a_ball():
    # 3D: exact up to the triangulation's joggle (1e-7 spacings).
    g = np.array([1.0, 0.5, -0.3])
    cloud = fill(ball((0.0, 0.0, 0.0), 1.0), 0.25, jitter=0.3, seed=1)
    problem = anisph.Problem(cloud, mobility=N3, source=0.0, dirichlet=lambda x: x @ g)
    sol = anisph.solve(problem, scheme="voronoi")
    assert np.abs(sol.pressure - cloud.points @ g).max() < 1e-6


def test_cells_close_and_tile_the_domain():
    # Every interior cell is closed: sum_J A_IJ e_IJ + sum_patches A n = 0; the volumes sum to
    # |Omega| to O(dx^2).
    domain = Polygon(L_SHAPE)
    cloud = fill(domain, 0.1, jitter=0.3, seed=2)
    problem = anisph.Problem(cloud, mobility=1.0, source=0.0, dirichlet=lambda x: x[:, 0])
    tess = tessellate(
        anisph.Geometry(cloud),
        anisph.TensorField.constant(np.eye(2)),
        None,
        box_boundary(problem),
        "voronoi",
    )
    cells = tess.cells
    vec = np.zeros((cloud.n, 2))
    np.add.at(vec, cells.a, cells.area[:, None] * tess.unit)
    np.add.at(vec, cells.b, -cells.area[:, None] * tess.unit)
    np.add.at(vec, cells.patches.owner, cells.patches.area[:, None] * cells.patches.normal)
    assert np.abs(vec[~cloud.boundary]).max() < 1e-12
    assert abs(tess.volumes.sum() / domain.measure - 1.0) < 0.01


def test_piecewise_linear_jump_exact_on_an_l_shape():
    # The default takes voronoi for isotropic jumps on a domain (no brookshaw fallback), and its
    # jump fit makes it exact for the piecewise-linear pressure.
    pressure, mobility = l_shape_jump()
    for jitter in (0.3,):
        cloud = fill(Polygon(L_SHAPE), 0.05, jitter=jitter, seed=3)
        problem = anisph.Problem(cloud, mobility=mobility, source=0.0, dirichlet=pressure)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            sol = anisph.solve(problem)
        assert sol.info["scheme"] == "voronoi"
        assert np.abs(sol.pressure - pressure(cloud.points)).max() < 1e-8


@pytest.mark.parametrize("scheme", ["voronoi", "ntpfa", "mfdm"])
def test_second_order_and_monotone_on_a_disc(scheme):
    spacings, errors = (0.1, 0.05, 0.025), []
    for s in spacings:
        cloud = fill(disc((0.0, 0.0), 1.0), s, jitter=0.3, seed=4)
        problem = anisph.Problem(cloud, mobility=N2, source=smooth_source, dirichlet=smooth)
        sol = anisph.solve(problem, scheme=scheme)
        errors.append(anisph.errors(sol, pressure=smooth)["e_p"])
        if scheme == "voronoi":
            assert anisph.monotonicity.certificate(sol.matrix).is_m_matrix
    assert rate(spacings, errors) >= 1.8


def test_second_order_on_an_l_shape():
    spacings, errors = (0.1, 0.05, 0.025), []
    for s in spacings:
        cloud = fill(Polygon(L_SHAPE), s, jitter=0.3, seed=5)
        problem = anisph.Problem(cloud, mobility=N2, source=smooth_source, dirichlet=smooth)
        sol = anisph.solve(problem, scheme="voronoi")
        errors.append(anisph.errors(sol, pressure=smooth)["e_p"])
    assert rate(spacings, errors) >= 1.8


@pytest.mark.slow
def test_second_order_in_a_ball():
    spacings, errors = (0.2, 0.14, 0.1), []
    for s in spacings:
        cloud = fill(ball((0.0, 0.0, 0.0), 1.0), s, jitter=0.3, seed=6)
        problem = anisph.Problem(cloud, mobility=N3, source=smooth3_source, dirichlet=smooth3)
        sol = anisph.solve(problem, scheme="voronoi")
        errors.append(anisph.errors(sol, pressure=smooth3)["e_p"])
        assert anisph.monotonicity.certificate(sol.matrix).is_m_matrix
    assert rate(spacings, errors) >= 1.8


def test_simplex_distance_by_hand():
    # A segment (0,0)-(1,0): a point above its middle, one beyond an end; a triangle in z = 0:
    # a point above it, one off its edge x + y = 1.
    seg = np.array([[[0.0, 0.0], [1.0, 0.0]]] * 2)
    d = simplex_distance(np.array([[0.5, 0.3], [2.0, 1.0]]), seg)
    assert np.allclose(d, [0.3, np.sqrt(2.0)])
    tri = np.array([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]] * 2)
    d = simplex_distance(np.array([[0.2, 0.2, 0.5], [1.0, 1.0, 0.0]]), tri)
    assert np.allclose(d, [0.5, np.sqrt(0.5)])


def test_neumann_fit_exact_for_linear_data_on_a_wall():
    # Neumann particles on the edge x = 2 (one wall) with data q = 1 + 3 y: the fit at points of
    # the edge returns q there.
    y = np.linspace(0.0, 1.0, 11)
    pts = np.column_stack([np.full(11, 2.0), y])
    values = 1.0 + 3.0 * pts[:, 1]
    at = np.array([[2.0, 0.33], [2.0, 0.71]])
    incidence = sp.csr_matrix(np.ones((11, 1)))
    q = neumann_on_walls(
        np.ones(11, dtype=bool),
        values,
        pts,
        at,
        np.array([[1.0, 0.0]] * 2),
        np.zeros(2, dtype=np.int64),
        incidence,
    )
    assert np.allclose(q, 1.0 + 3.0 * at[:, 1], atol=1e-12)


def test_a_boundary_particle_off_the_domain_is_refused():
    cloud = fill(disc((0.0, 0.0), 1.0), 0.2, seed=0)
    pts = cloud.points.copy()
    k = int(np.flatnonzero(cloud.boundary)[0])
    pts[k] *= 0.97
    moved = cloud.replace(points=pts)
    problem = anisph.Problem(moved, mobility=1.0, source=0.0, dirichlet=lambda x: x[:, 0])
    with pytest.raises(ValueError, match=f"boundary particle {k} .* not on its boundary"):
        anisph.solve(problem, scheme="voronoi")


def test_a_particle_outside_the_domain_is_refused():
    cloud = fill(disc((0.0, 0.0), 1.0), 0.2, seed=0)
    pts = cloud.points.copy()
    k = int(np.flatnonzero(~cloud.boundary)[0])
    pts[k] = (1.5, 0.0)
    moved = cloud.replace(points=pts)
    problem = anisph.Problem(moved, mobility=1.0, source=0.0, dirichlet=lambda x: x[:, 0])
    with pytest.raises(ValueError, match=f"particle {k} .* outside the cloud's domain"):
        anisph.solve(problem, scheme="voronoi")


def test_a_cloud_without_a_domain_is_clipped_by_its_boundary_tangents():
    # The disc's particles with their normals but no domain (as read from a file): the tangent
    # planes of the boundary particles clip the cells; linear p exact, second order, and the
    # default keeps a cell scheme for a jump (no brookshaw fallback).
    g = np.array([1.0, -0.5])
    spacings, errors = (0.1, 0.05, 0.025), []
    for s in spacings:
        cloud = fill(disc((0.0, 0.0), 1.0), s, jitter=0.3, seed=7).replace(domain=None)
        linear = anisph.Problem(cloud, mobility=N2, source=0.0, dirichlet=lambda x: x @ g)
        sol = anisph.solve(linear, scheme="voronoi")
        assert np.abs(sol.pressure - cloud.points @ g).max() < 1e-8
        problem = anisph.Problem(cloud, mobility=N2, source=smooth_source, dirichlet=smooth)
        errors.append(
            anisph.errors(anisph.solve(problem, scheme="voronoi"), pressure=smooth)["e_p"]
        )
    assert rate(spacings, errors) >= 1.8

    def mobility(x):
        return np.where(x[:, 0] + 0.5 * x[:, 1] > 0.2, 100.0, 1.0)[:, None, None] * np.eye(2)

    jump = anisph.Problem(cloud, mobility=mobility, source=0.0, dirichlet=smooth)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert anisph.solve(jump).info["scheme"] == "voronoi"


def test_a_rotated_cube_is_clipped_by_its_facets():
    # A closed surface whose faces are not the axes' planes: the 3D facets' path (six planes of
    # twelve triangles); exact for linear p up to the triangulation's joggle, an M-matrix.
    corners = np.array(list(itertools.product((0.0, 1.0), repeat=3)))
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    triangles = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])
    turn = np.deg2rad(30.0)
    rotation = np.array(
        [[np.cos(turn), -np.sin(turn), 0.0], [np.sin(turn), np.cos(turn), 0.0], [0.0, 0.0, 1.0]]
    )
    domain = Surface(corners @ rotation.T, triangles)
    assert not domain.is_box and domain.facets.count == 6
    g = np.array([1.0, 0.5, -0.3])
    cloud = fill(domain, 0.15, jitter=0.3, seed=8)
    problem = anisph.Problem(cloud, mobility=N3, source=0.0, dirichlet=lambda x: x @ g)
    sol = anisph.solve(problem, scheme="voronoi")
    assert np.abs(sol.pressure - cloud.points @ g).max() < 1e-6
    assert anisph.monotonicity.certificate(sol.matrix).is_m_matrix
