"""Surface: exact signed distances (against Box, by hand, against a convex hull's half-spaces and
an extruded polygon), orientation, volume, facets and the boundary sampling."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import ConvexHull, cKDTree

from anisph.core.domains import Box, Polygon, Surface

# The unit cube by hand: corner k has coordinates the bits of k (x = bit 2, y = bit 1, z = bit 0).
CUBE_VERTICES = np.array([[(k >> 2) & 1, (k >> 1) & 1, k & 1] for k in range(8)], dtype=float)
CUBE = np.array(
    [
        [0, 1, 3], [0, 3, 2],  # x = 0
        [4, 6, 7], [4, 7, 5],  # x = 1
        [0, 4, 5], [0, 5, 1],  # y = 0
        [2, 3, 7], [2, 7, 6],  # y = 1
        [0, 2, 6], [0, 6, 4],  # z = 0
        [1, 5, 7], [1, 7, 3],  # z = 1
    ]
)  # fmt: skip
TETRA_VERTICES = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
TETRA = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])


def _cube(lo=0.0, hi=1.0):
    return lo + (hi - lo) * CUBE_VERTICES, CUBE


def test_cube_is_the_box():
    surface = Surface(*_cube())
    x = np.random.default_rng(0).uniform(-0.5, 1.5, (20000, 3))
    np.testing.assert_allclose(
        surface.distance(x), Box([0, 0, 0], [1, 1, 1]).distance(x), atol=1e-15
    )
    assert surface.measure == pytest.approx(1.0, rel=1e-15)
    assert surface.facets.count == 6


def test_orientation_is_made_outward():
    x = np.random.default_rng(1).uniform(-0.5, 1.5, (2000, 3))
    ref = Box([0, 0, 0], [1, 1, 1]).distance(x)
    # all reversed, and half of them reversed: propagated across the edges
    for flip in (np.ones(12, bool), np.arange(12) % 2 == 0):
        t = np.where(flip[:, None], CUBE[:, ::-1], CUBE)
        s = Surface(CUBE_VERTICES, t)
        assert s.measure == pytest.approx(1.0, rel=1e-15)
        np.testing.assert_allclose(s.distance(x), ref, atol=1e-15)


def test_a_cavity_faces_inward():
    # [0, 3]^3 without [1, 2]^3: 26, whatever the cavity's own orientation
    outer_v, outer_t = _cube(0.0, 3.0)
    inner_v, inner_t = _cube(1.0, 2.0)
    v = np.vstack([outer_v, inner_v])
    for inner in (inner_t, inner_t[:, ::-1]):
        s = Surface(v, np.vstack([outer_t, inner + 8]))
        assert s.measure == pytest.approx(26.0, rel=1e-14)
        np.testing.assert_allclose(
            s.distance([[1.5, 1.5, 1.5], [0.5, 1.5, 1.5], [4, 1.5, 1.5]]), [0.5, -0.5, 1.0]
        )


def test_tetrahedron_by_hand():
    s = Surface(TETRA_VERTICES, TETRA)
    assert s.measure == pytest.approx(1 / 6, rel=1e-15)
    assert s.facets.count == 4
    x = [[0.1, 0.1, 0.1], [1, 1, 1], [-1, -1, -1], [2, 0, 0]]
    # (1, 1, 1) is (3 - 1) / sqrt 3 from the face x + y + z = 1 (its foot (1/3, 1/3, 1/3) inside);
    # (-1, -1, -1) and (2, 0, 0) see the vertices 0 and 1.
    np.testing.assert_allclose(s.distance(x), [-0.1, 2 / math.sqrt(3), math.sqrt(3), 1.0])


def test_sphere_hull_against_half_spaces_and_brute_force():
    rng = np.random.default_rng(2)
    p = rng.normal(size=(400, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    hull = ConvexHull(p)  # its simplices are not consistently oriented
    s = Surface(p, hull.simplices)
    assert s.facets.count == len(hull.simplices)
    assert s.measure == pytest.approx(hull.volume, rel=1e-12)
    x = rng.uniform(-1.2, 1.2, (3000, 3))
    phi = s.distance(x)
    inside = (hull.equations[:, :3] @ x.T + hull.equations[:, 3:]).max(axis=0) < 0
    np.testing.assert_array_equal(phi < 0, inside)
    # unsigned distance: the smallest over all triangles of the distance to its plane where the
    # foot is inside, else to its edges (a convex polyhedron: outside points only)
    out = ~inside
    c = p[hull.simplices]
    best = np.full(out.sum(), np.inf)
    for k in range(3):
        a, b = c[:, k], c[:, (k + 1) % 3]
        e = b - a
        t = np.clip(np.einsum("qta,ta->qt", x[out][:, None] - a, e) / (e * e).sum(1), 0, 1)
        best = np.minimum(
            best, np.linalg.norm(x[out][:, None] - a - t[..., None] * e, axis=2).min(axis=1)
        )
    n = hull.equations[:, :3]
    height = hull.equations[:, :3] @ x[out].T + hull.equations[:, 3:]
    foot = x[out][None] - height[..., None] * n[:, None]
    for t, tri in enumerate(c):
        u, v = tri[1] - tri[0], tri[2] - tri[0]
        w = foot[t] - tri[0]
        g = np.linalg.solve(np.array([[u @ u, u @ v], [u @ v, v @ v]]), np.stack([w @ u, w @ v]))
        hit = (g >= 0).all(axis=0) & (g.sum(axis=0) <= 1) & (height[t] >= 0)
        best[hit] = np.minimum(best[hit], height[t][hit])
    np.testing.assert_allclose(phi[out], best, atol=1e-14)


def test_non_convex_extruded_l_against_the_polygon():
    poly = [[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]]
    v = np.array([[*q, z] for z in (0.0, 1.0) for q in poly])
    sides = [[i, (i + 1) % 6, 6 + (i + 1) % 6] for i in range(6)]
    sides += [[i, 6 + (i + 1) % 6, 6 + i] for i in range(6)]
    fan = [[3, 4, 5], [3, 5, 0], [3, 0, 1], [3, 1, 2]]  # from the re-entrant vertex (1, 1)
    t = np.array(sides + fan + [[a + 6, b + 6, c + 6] for a, b, c in fan])
    s = Surface(v, t)
    assert s.measure == pytest.approx(3.0, rel=1e-14)
    assert s.facets.count == 8
    x = np.random.default_rng(3).uniform(-0.5, 2.5, (5000, 3))
    # an extrusion's exact distance from the section's d and the slab's dz
    d = Polygon(poly).distance(x[:, :2])
    dz = np.maximum(-x[:, 2], x[:, 2] - 1)
    q = np.stack([d, dz], axis=1)
    ref = np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)
    np.testing.assert_allclose(s.distance(x), ref, atol=1e-14)


def test_many_triangles_against_brute_force():
    # a subdivided cube (T > the brute-force limit): distances against the box's
    n = 6
    g = np.linspace(0, 1, n + 1)
    tris, verts = [], []
    for axis in range(3):
        for side in (0.0, 1.0):
            u, w = np.meshgrid(g, g, indexing="ij")
            pts = np.zeros((n + 1, n + 1, 3))
            others = [k for k in range(3) if k != axis]
            pts[..., axis] = side
            pts[..., others[0]], pts[..., others[1]] = u, w
            base = sum(len(x) for x in verts)
            verts.append(pts.reshape(-1, 3))
            idx = base + np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
            a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
            tris.append(np.stack([a, b, c], -1).reshape(-1, 3))
            tris.append(np.stack([a, c, d], -1).reshape(-1, 3))
    s = Surface(np.vstack(verts), np.vstack(tris))
    assert len(s.triangles) == 6 * 2 * n * n and s.facets.count == 6
    x = np.random.default_rng(4).uniform(-0.5, 1.5, (20000, 3))
    np.testing.assert_allclose(s.distance(x), Box([0, 0, 0], [1, 1, 1]).distance(x), atol=1e-15)


def test_closest_points_and_normals():
    y, n = Surface(*_cube()).closest([[0.5, 0.5, -1.0], [1.5, 1.5, 0.5], [2.0, 2.0, 2.0]])
    np.testing.assert_allclose(y, [[0.5, 0.5, 0], [1, 1, 0.5], [1, 1, 1]], atol=1e-15)
    r = 1 / math.sqrt(2)
    np.testing.assert_allclose(n, [[0, 0, -1], [r, r, 0], [1 / 3**0.5] * 3], atol=1e-15)


def test_cube_boundary_sampling_is_the_lattice():
    pts, nrm = Surface(*_cube()).sample_boundary(0.1)
    # the boundary nodes of the 11^3 lattice: 11^3 - 9^3
    assert len(pts) == 11**3 - 9**3
    np.testing.assert_allclose(pts, np.round(pts * 10) / 10, atol=1e-12)
    _, ref = Box([0, 0, 0], [1, 1, 1]).closest(pts)
    np.testing.assert_allclose(nrm, ref, atol=1e-15)


def test_tetrahedron_boundary_sampling():
    s = Surface(TETRA_VERTICES, TETRA)
    pts, nrm = s.sample_boundary(0.1)
    assert np.abs(s.distance(pts)).max() < 1e-12
    for v in TETRA_VERTICES:
        assert (np.abs(pts - v).max(axis=1) == 0).sum() == 1
    near, _ = cKDTree(pts).query(pts, k=2)
    assert near[:, 1].min() >= 0.7 * 0.1
    np.testing.assert_allclose(np.linalg.norm(nrm, axis=1), 1.0, atol=1e-15)
    assert (s.distance(pts + 1e-4 * nrm) > 0).all()
    # every point of the faces lies within about a spacing of a sample
    rng = np.random.default_rng(5)
    a, b = rng.uniform(size=(2, 4000))
    fold = a + b > 1
    a[fold], b[fold] = 1 - a[fold], 1 - b[fold]
    face = TETRA[rng.integers(0, 4, 4000)]
    v = TETRA_VERTICES[face]
    probe = v[:, 0] + a[:, None] * (v[:, 1] - v[:, 0]) + b[:, None] * (v[:, 2] - v[:, 0])
    gap, _ = cKDTree(pts).query(probe)
    assert gap.max() <= 1.2 * 0.1


def test_scaled():
    s = Surface(*_cube()).scaled([2, 3, 4])
    assert s.measure == pytest.approx(24.0, rel=1e-14)
    np.testing.assert_allclose(s.upper, [2, 3, 4])


# The six-vertex real projective plane: closed (every edge in two triangles), not orientable.
PROJECTIVE = np.array(
    [[0, 1, 3], [0, 1, 5], [0, 2, 4], [0, 2, 5], [0, 3, 4],
     [1, 2, 3], [1, 2, 4], [1, 4, 5], [2, 3, 5], [3, 4, 5]]
)  # fmt: skip


@pytest.mark.parametrize(
    ("vertices", "triangles", "match"),
    [
        (CUBE_VERTICES[:, :2], CUBE, r"vertices must be a \(V, 3\)"),
        (np.full((8, 3), np.nan), CUBE, "vertices must be finite"),
        ("abc", CUBE, "vertices must be"),
        (CUBE_VERTICES, CUBE[:, :2], r"triangles must be a \(T, 3\)"),
        (CUBE_VERTICES, CUBE[:3], "T >= 4"),
        (CUBE_VERTICES, CUBE + 0.5, "integer indices"),
        (CUBE_VERTICES, CUBE + 1, "indices must lie in"),
        (CUBE_VERTICES, CUBE[1:], "not closed"),
        (CUBE_VERTICES, np.vstack([CUBE, [[0, 1, 6]]]), "not closed"),
        (
            np.vstack([CUBE_VERTICES, [[0.5, 0.5, 0.0]]]),
            np.vstack([CUBE, [[0, 4, 8]]]),
            "not closed",
        ),
        (np.vstack([TETRA_VERTICES, [[0, 0, 0.0]]]), np.vstack([TETRA, [[0, 4, 1]]]), "zero area"),
        (TETRA_VERTICES * [1, 1, 0] + [0, 0, 0], TETRA, "zero area|no volume"),
        (np.random.default_rng(6).normal(size=(6, 3)), PROJECTIVE, "not orientable"),
    ],
)
def test_bad_surfaces(vertices, triangles, match):
    with pytest.raises(ValueError, match=match):
        Surface(vertices, triangles)


def test_zero_volume():
    # four coplanar points, no three collinear: faces with area, no volume
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.2, 0.3, 0]], dtype=float)
    with pytest.raises(ValueError, match="encloses no volume"):
        Surface(v, TETRA)


def test_bad_spacing():
    with pytest.raises(ValueError, match="spacing"):
        Surface(*_cube()).sample_boundary(np.nan)
