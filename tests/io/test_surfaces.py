"""read_domain: closed surfaces and 2D outlines written with meshio, read back as domains."""

from __future__ import annotations

import math

import meshio
import numpy as np
import pytest

from anisph.core.domains import Box, Polygon, Surface
from anisph.io.surfaces import read_domain

CUBE_VERTICES = np.array([[(k >> 2) & 1, (k >> 1) & 1, k & 1] for k in range(8)], dtype=float)
CUBE = np.array(
    [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
     [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]
)  # fmt: skip
QUADS = np.array(
    [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
)


def _is_unit_cube(domain):
    assert isinstance(domain, Surface)
    assert domain.measure == pytest.approx(1.0, rel=1e-12)
    assert domain.facets.count == 6
    x = np.random.default_rng(0).uniform(-0.5, 1.5, (500, 3))
    np.testing.assert_allclose(
        domain.distance(x), Box([0, 0, 0], [1, 1, 1]).distance(x), atol=1e-12
    )


@pytest.mark.parametrize("name", ["cube.stl", "cube.obj", "cube.vtk", "cube.vtu", "cube.ply"])
def test_triangle_surfaces(tmp_path, name):
    path = tmp_path / name
    meshio.write(path, meshio.Mesh(CUBE_VERTICES, [("triangle", CUBE)]))
    _is_unit_cube(read_domain(path))


def test_ascii_stl_with_repeated_points(tmp_path):
    # an STL repeats each triangle's corners: they are merged
    path = tmp_path / "cube.stl"
    pts = CUBE_VERTICES[CUBE].reshape(-1, 3)
    meshio.write(path, meshio.Mesh(pts, [("triangle", np.arange(36).reshape(12, 3))]), binary=False)
    _is_unit_cube(read_domain(str(path)))


@pytest.mark.parametrize(("name", "kind"), [("quads.obj", "quad"), ("polygons.vtk", "polygon")])
def test_quads_and_polygons_are_triangulated(tmp_path, name, kind):
    path = tmp_path / name
    meshio.write(path, meshio.Mesh(CUBE_VERTICES, [(kind, QUADS)]))
    _is_unit_cube(read_domain(path))


def test_a_line_loop_is_a_polygon(tmp_path):
    path = tmp_path / "square.vtk"
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    lines = np.array([[2, 3], [0, 1], [3, 0], [2, 1]])  # out of order, one reversed
    meshio.write(path, meshio.Mesh(pts, [("line", lines)]))
    domain = read_domain(path)
    assert isinstance(domain, Polygon)
    assert domain.measure == pytest.approx(1.0, rel=1e-15)
    assert domain.distance([[0.5, 0.5]])[0] == pytest.approx(-0.5)


def test_a_planar_triangulation_is_its_outline(tmp_path):
    # the L-shape [0, 2]^2 without [1, 2]^2 as three unit squares, six triangles, z = 0
    pts = np.array([[x, y, 0] for y in range(3) for x in range(3)], dtype=float)
    squares = [(0, 1, 4, 3), (1, 2, 5, 4), (3, 4, 7, 6)]
    tris = np.array([t for a, b, c, d in squares for t in ((a, b, c), (a, c, d))])
    path = tmp_path / "l.vtu"
    meshio.write(path, meshio.Mesh(pts, [("triangle", tris)]))
    domain = read_domain(path)
    assert isinstance(domain, Polygon)
    assert domain.measure == pytest.approx(3.0, rel=1e-15)
    assert domain.facets.count == 6
    assert domain.distance([[1.5, 1.5]])[0] == pytest.approx(0.5)
    # 2D points (two columns) too
    meshio.write(tmp_path / "l2.vtu", meshio.Mesh(pts[:, :2], [("triangle", tris)]))
    assert read_domain(tmp_path / "l2.vtu").measure == pytest.approx(3.0, rel=1e-15)


def test_errors_name_the_file(tmp_path):
    open_cube = tmp_path / "open.stl"
    meshio.write(open_cube, meshio.Mesh(CUBE_VERTICES, [("triangle", CUBE[1:])]))
    with pytest.raises(ValueError, match=r"open\.stl: triangles: the surface is not closed"):
        read_domain(open_cube)
    points_only = tmp_path / "points.vtu"
    meshio.write(points_only, meshio.Mesh(CUBE_VERTICES, [("vertex", np.arange(8)[:, None])]))
    with pytest.raises(ValueError, match=r"points\.vtu: it has no triangle"):
        read_domain(points_only)
    flat_points = tmp_path / "flat.vtu"
    meshio.write(
        flat_points, meshio.Mesh(CUBE_VERTICES[:4] * [1, 1, 0], [("vertex", np.arange(4)[:, None])])
    )
    with pytest.raises(ValueError, match=r"flat\.vtu: it has no line or face"):
        read_domain(flat_points)
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    open_line = tmp_path / "open.vtk"
    meshio.write(open_line, meshio.Mesh(pts, [("line", np.array([[0, 1], [1, 2], [2, 3]]))]))
    with pytest.raises(ValueError, match=r"open\.vtk: its edges do not form a closed loop"):
        read_domain(open_line)
    two = tmp_path / "two.vtk"
    both = np.vstack([pts, pts + [3, 0, 0]])
    loops = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4]])
    meshio.write(two, meshio.Mesh(both, [("line", loops)]))
    with pytest.raises(ValueError, match=r"two\.vtk: its edges form more than one loop"):
        read_domain(two)
    garbage = tmp_path / "garbage.stl"
    garbage.write_text("this is not a mesh\n")
    with pytest.raises(ValueError, match=r"garbage\.stl: cannot read it"):
        read_domain(garbage)
    with pytest.raises(FileNotFoundError, match="missing.stl"):
        read_domain(tmp_path / "missing.stl")


def test_a_read_sphere_fills(tmp_path):
    from scipy.spatial import ConvexHull

    from anisph.core.fill import fill

    rng = np.random.default_rng(1)
    p = rng.normal(size=(300, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    hull = ConvexHull(p)
    path = tmp_path / "sphere.stl"
    meshio.write(path, meshio.Mesh(p, [("triangle", hull.simplices)]))
    domain = read_domain(path)
    # STL stores single precision: the volume of the rounded hull
    assert domain.measure == pytest.approx(hull.volume, rel=1e-6)
    cloud = fill(domain, 0.15, jitter=0.2)
    assert cloud.volumes.sum() == pytest.approx(domain.measure, rel=1e-12)
    assert math.isfinite(cloud.spacing)
