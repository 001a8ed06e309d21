"""FVCA5 .typ1 meshes as particle clouds: a hand-computed mesh, the 17 shipped meshes, and every
error path."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import anisph
from anisph.cases import get_case
from anisph.io.fvca5 import (
    FVCA5_MESHES,
    fvca5_mesh_path,
    mesh_cloud,
    parse_fvca5,
    read_fvca5,
    read_fvca5_mesh,
)

# The rectangle [0, 4] x [0, 2] cut into a triangle T (on top) and two trapezoids A (left), B
# (right): v1 (0,0)  v2 (2,0)  v3 (4,0)  v4 (0,2)  v5 (2,1)  v6 (4,2) T = v4 v6 v5 (clockwise), A =
# v1 v2 v5 v4 (counter-clockwise), B = v2 v5 v6 v3 (clockwise). Cell numbers: T = 1, A = 2, B = 3
# (triangles first).
SMALL = """\
 vertices
  6
  0.0 0.0
  2.0 0.0
  4.0 0.0
  0.0 2.0
  2.0 1.0
  4.0 2.0
 triangles
  1
  4 6 5
 quadrangles
  2
  1 2 5 4
  2 5 6 3
 edges of the boundary
  5
  1 2
  2 3
  3 6
  6 4
  4 1
 all edges
  8
  1 2 2 0
  2 3 3 0
  3 6 3 0
  4 6 1 0
  1 4 2 0
  2 5 2 3
  4 5 1 2
  5 6 1 3
"""


def _write(tmp_path, text, name="mesh.typ1"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_small_mesh_centroids_areas_and_normals_by_hand(tmp_path):
    cloud = read_fvca5(_write(tmp_path, SMALL), boundary_volumes="split")
    # Centroids by hand: T is a triangle (vertex mean (2, 5/3)); A splits into the triangles
    # (0,0),(2,0),(2,1) (area 1, centroid (4/3, 1/3)) and (0,0),(2,1),(0,2) (area 2, centroid (2/3,
    # 1)), so A has area 3 and centroid (8/9, 7/9) — not its vertex mean (1, 3/4); B mirrors A about
    # x = 2.
    centroids = np.array([[2.0, 5.0 / 3.0], [8.0 / 9.0, 7.0 / 9.0], [4.0 - 8.0 / 9.0, 7.0 / 9.0]])
    midpoints = np.array([[1.0, 0.0], [3.0, 0.0], [4.0, 1.0], [2.0, 2.0], [0.0, 1.0]])
    normals = np.array([[0.0, -1.0], [0.0, -1.0], [1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]])
    np.testing.assert_allclose(cloud.points, np.vstack([centroids, midpoints]), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(cloud.boundary, [False] * 3 + [True] * 5)
    np.testing.assert_allclose(cloud.normals[3:], normals, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(cloud.normals[:3], 0.0)
    # Boundary volumes |e| d / 2: bottom of A and B: 2 * (7/9) / 2; left of A, right of B: 2 * (8/9)
    # / 2; top of T: 4 * (2 - 5/3) / 2 = 2/3. Each cell keeps the rest: 3 - 7/9 - 8/9 = 4/3, 2 - 2/3
    # = 4/3.
    expected = [4 / 3, 4 / 3, 4 / 3, 7 / 9, 7 / 9, 8 / 9, 2 / 3, 8 / 9]
    np.testing.assert_allclose(cloud.volumes, expected, rtol=1e-14)
    assert cloud.volumes.sum() == pytest.approx(8.0, rel=1e-14)
    np.testing.assert_array_equal(cloud.fields["cell"], [1, 2, 3, 2, 3, 3, 1, 2])
    assert cloud.spacing == pytest.approx(np.sqrt(8.0 / 3.0), rel=1e-14)


def test_small_mesh_parsed_structure(tmp_path):
    mesh = read_fvca5_mesh(_write(tmp_path, SMALL))
    assert mesh.n_cells == 3
    np.testing.assert_array_equal(mesh.cells[1], [0, 1, 4, 3])
    area, _, orientation = mesh.areas_and_centroids()
    np.testing.assert_allclose(np.abs(area), [2.0, 3.0, 3.0], rtol=1e-15)
    np.testing.assert_array_equal(orientation, [-1.0, 1.0, -1.0])
    np.testing.assert_array_equal(mesh.cell_lines, [11, 14, 15])
    assert mesh.edges is not None and mesh.edges.shape == (8, 4)


def test_shepard_boundary_volumes_keep_whole_cells(tmp_path):
    mesh = read_fvca5_mesh(_write(tmp_path, SMALL))
    split = mesh_cloud(mesh, boundary_volumes="split")
    cloud = mesh_cloud(mesh, boundary_volumes="shepard", eta=2.0)
    np.testing.assert_array_equal(cloud.points, split.points)
    np.testing.assert_allclose(cloud.volumes[:3], [2.0, 3.0, 3.0], rtol=1e-15)
    expected = anisph.shepard_volumes(cloud.points, 2.0 * cloud.spacing, "cubic")[3:]
    np.testing.assert_allclose(cloud.volumes[3:], expected, rtol=1e-14)
    with pytest.raises(ValueError, match="boundary_volumes must be one of"):
        mesh_cloud(mesh, boundary_volumes="tiny")


@pytest.mark.parametrize("name", FVCA5_MESHES)
def test_shipped_meshes_give_consistent_clouds(name):
    mesh = read_fvca5_mesh(name)
    cloud = mesh_cloud(mesh, boundary_volumes="split")
    nc = mesh.n_cells
    assert cloud.n == nc + len(mesh.boundary_edges)
    assert (cloud.volumes > 0).all()
    assert cloud.volumes.sum() == pytest.approx(1.0, rel=1e-12)
    inner = cloud.points[:nc]
    assert ((inner > 0) & (inner < 1)).all()
    # Boundary particles lie on the faces of the unit square with that face's outward normal.
    bp = cloud.points[nc:]
    nb = cloud.normals[nc:]
    face_normal = np.zeros_like(bp)
    face_normal[np.isclose(bp[:, 0], 0.0, atol=1e-12), 0] = -1.0
    face_normal[np.isclose(bp[:, 0], 1.0, atol=1e-12), 0] = 1.0
    face_normal[np.isclose(bp[:, 1], 0.0, atol=1e-12), 1] = -1.0
    face_normal[np.isclose(bp[:, 1], 1.0, atol=1e-12), 1] = 1.0
    np.testing.assert_allclose(nb, face_normal, atol=1e-12)
    # The boundary edges cover the perimeter exactly once.
    lengths = np.linalg.norm(
        mesh.vertices[mesh.boundary_edges[:, 1]] - mesh.vertices[mesh.boundary_edges[:, 0]], axis=1
    )
    assert lengths.sum() == pytest.approx(4.0, rel=1e-12)


def test_shipped_meshes_come_from_the_package():
    path = fvca5_mesh_path("mesh2_1")
    assert path.is_file()
    assert path.parent.parent.parent == Path(anisph.__file__).parent
    assert fvca5_mesh_path("mesh2_1.typ1") == path
    with pytest.raises(ValueError, match="not a shipped FVCA5 mesh; known meshes: mesh1_1"):
        fvca5_mesh_path("mesh5")
    with pytest.raises(FileNotFoundError, match="no such FVCA5 mesh file"):
        read_fvca5("no/such/mesh.typ1")
    with pytest.raises(TypeError, match="name_or_path"):
        read_fvca5(3)  # type: ignore[arg-type]


def test_centroid_is_not_the_vertex_mean_on_distorted_quadrangles():
    mesh = read_fvca5_mesh("mesh4_1_1")
    _, centroid, _ = mesh.areas_and_centroids()
    mean = np.array([mesh.vertices[c].mean(axis=0) for c in mesh.cells])
    assert np.abs(centroid - mean).max() > 1e-3


def test_fvca5_clouds_converge_on_test_1_1():
    """FVCA5 test 1.1 on the triangle meshes 1_1, 1_2, 1_3: the reader's clouds carry a second-order
    solve.

    Measured (Lukyanov–Vuik, eta 2, SPH gradient): alpha_p 1.74 with split boundary volumes, 1.95
    with Shepard ones.
    """
    case = get_case("fvca5-1.1")
    for volumes, floor in (("split", 1.6), ("shepard", 1.8)):
        h, e_p = [], []
        for name in ("mesh1_1", "mesh1_2", "mesh1_3"):
            cloud = read_fvca5(name, boundary_volumes=volumes)
            solution = anisph.solve(case.problem(cloud), scheme="lukyanov-vuik", gradient="sph")
            h.append(cloud.spacing)
            e_p.append(anisph.errors(solution)["e_p"])
        rate = np.polyfit(np.log(h), np.log(e_p), 1)[0]
        assert rate >= floor, (volumes, rate, e_p)


def test_the_default_is_exact_for_test_1_1_on_the_triangle_meshes_clouds():
    """Test 1.1's pressure 16 x (1 - x) y (1 - y) is a polynomial of degree 4: the default scheme
    on these unstructured clouds (high-order, the degree-4 fit) reproduces it to rounding."""
    case = get_case("fvca5-1.1")
    for name in ("mesh1_1", "mesh1_2", "mesh1_3"):
        solution = anisph.solve(case.problem(read_fvca5(name)))
        assert solution.info["scheme"] == "high-order"
        errors = anisph.errors(solution)
        assert errors["e_p"] < 1e-10 and errors["e_u"] < 1e-9, (name, errors)


TRUNCATED = SMALL.split(" edges of the boundary")[0] + " edges of the boundary\n  5\n  1 2\n"

BAD = [
    (SMALL.replace(" vertices", " points"), 1, "expected the section title 'vertices'"),
    (SMALL.replace("  6\n  0.0 0.0", "  six\n  0.0 0.0"), 2, "expected the number of vertices"),
    (SMALL.replace("  2.0 1.0\n", "  2.0\n"), 7, "a row of vertices needs 2 numbers, found 1"),
    (SMALL.replace("  2.0 1.0\n", "  2.0 abc\n"), 7, "needs 2 float numbers"),
    (SMALL.replace("  4 6 5\n", "  4 6 9\n"), 11, "refers to vertex 9, outside 1..6"),
    (SMALL.replace("  4 6 5\n", "  4 6 4\n"), 11, "repeats a vertex"),
    (
        SMALL.replace("  1\n  4 6 5\n", "  2\n  4 6 5\n"),
        12,
        "a row of triangles needs 3 numbers, found 1",
    ),
    (SMALL.replace("  1 2 5 4\n", "  1 2 5.0 4\n"), 14, "needs 4 int numbers"),
    (SMALL.replace("  4 6 5\n", "  1 2 3\n"), 11, "cell 1 has zero area"),
    (TRUNCATED, 18, "the file ends where row 2 of 5 of edges of the boundary was expected"),
    (SMALL.replace("  4 1\n all", "  4 5\n all"), 22, "boundary edge [4, 5] is shared by 2 cells"),
    (
        SMALL.replace("  4 1\n all", "  1 6\n all"),
        22,
        "boundary edge [1, 6] is not an edge of any cell",
    ),
    (SMALL.replace("  4 1\n all", "  1 2\n all"), 22, "is listed twice"),
    (SMALL.replace("  8\n  1 2 2 0", "  8\n  1 2 7 0"), 25, "refers to cell 7, outside 0..3"),
    (SMALL + " extra\n", 33, "unexpected text after the last section"),
]


@pytest.mark.parametrize(("text", "line", "message"), BAD)
def test_malformed_files_name_the_file_and_line(tmp_path, text, line, message):
    path = _write(tmp_path, text)
    with pytest.raises(ValueError) as info:
        read_fvca5(path)
    assert message in str(info.value)
    assert str(info.value).startswith(f"{path}:{line}:")


def test_parse_text_without_a_file():
    mesh = parse_fvca5(SMALL.split(" all edges")[0], source="inline")
    assert mesh.edges is None
    assert mesh_cloud(mesh).n == 8
    with pytest.raises(ValueError, match="^inline:2: expected the number of vertices"):
        parse_fvca5(" vertices\n x\n", source="inline")
    with pytest.raises(
        ValueError, match="the file ends where the section title 'vertices' was expected"
    ):
        parse_fvca5("", source="empty")
