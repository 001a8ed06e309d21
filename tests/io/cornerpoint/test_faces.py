"""The connections of corner-point grids: neighbour faces, overlaps across faults, multipliers."""

from __future__ import annotations

import numpy as np
import pytest

from anisph.io.cornerpoint.faces import connections
from anisph.io.cornerpoint.geometry import block_centred, hexahedra, pillar_corners

from .test_geometry import SPE9, THICKNESS, keyword, lattice


def two_columns(left, right, width=1.0, slant=(0.0, 0.0)):
    """Corners of a 2 x 1 x nz grid: columns i = 0 and 1 of unit width along x, ``width`` along y,
    on pillars that lean by ``slant[j]`` in x per unit depth on row j; ``left`` and ``right``
    (nz, 2, 2) give each cell's (top, bottom) depth at the pillar row j = 0 and j = 1 of the
    shared pillar pair (the other pillars carry the same depths)."""
    nz = len(left)
    coord = np.array(
        [
            [i, j * width, 0.0, i + 100 * slant[j], j * width, 100.0]
            for j in (0, 1)
            for i in (0, 1, 2)
        ]
    )
    zcorn = np.empty((nz, 2, 1, 2, 2, 2))  # k, dk, j, dj, i, di
    for column, depths in ((0, np.asarray(left, float)), (1, np.asarray(right, float))):
        for dj in (0, 1):
            zcorn[:, 0, 0, dj, column, :] = depths[:, dj, 0, None]
            zcorn[:, 1, 0, dj, column, :] = depths[:, dj, 1, None]
    return pillar_corners((2, 1, nz), coord.ravel(), zcorn.ravel())


def layers(tops, thickness, n):
    """(n, 2, 2) depths of n stacked cells whose top at the first pillar is ``tops[0]``, at the
    second ``tops[1]``."""
    return np.array(
        [[[t + k * thickness, t + (k + 1) * thickness] for t in tops] for k in range(n)]
    )


def table(con, direction):
    """{(a, b): row} of the connections of one direction."""
    rows = np.flatnonzero(con.direction == direction)
    return {(int(con.a[r]), int(con.b[r])): r for r in rows}


def test_box_lattice_gives_the_cartesian_faces():
    dx, dy, dz = [1.0, 2.0, 3.0], [1.0, 2.0], [1.0, 3.0]
    shape, coord, zcorn = lattice(dx, dy, dz)
    corners = pillar_corners(shape, coord, zcorn)
    con = connections(shape, corners, np.ones(12, bool))
    # (nx - 1) ny nz + nx (ny - 1) nz + nx ny (nz - 1) = 8 + 6 + 6.
    assert con.n == 20 and not con.nnc.any()
    assert np.all(np.diff(con.a * 100 + con.b) > 0)  # sorted by (a, b)
    x, y, z = (np.concatenate([[0], np.cumsum(v)]) for v in (dx, dy, dz))
    for (a, b), r in table(con, 0).items():
        i, j, k = a % 3, (a // 3) % 2, a // 6
        assert b == a + 1
        np.testing.assert_allclose(con.area[r], [dy[j] * dz[k], 0, 0])
        centre = [x[i + 1], (y[j] + y[j + 1]) / 2, (z[k] + z[k + 1]) / 2]
        np.testing.assert_allclose(con.centre_a[r], centre)
        np.testing.assert_allclose(con.centre_b[r], centre)
    for (a, b), r in table(con, 1).items():
        i, k = a % 3, a // 6
        assert b == a + 3
        np.testing.assert_allclose(con.area[r], [0, dx[i] * dz[k], 0])
    for (a, b), r in table(con, 2).items():
        i, j = a % 3, (a // 3) % 2
        assert b == a + 6
        np.testing.assert_allclose(con.area[r], [0, 0, dx[i] * dy[j]])
        np.testing.assert_allclose(con.centre_a[r][2], z[1])
    np.testing.assert_array_equal(con.multiplier, 1.0)
    assert con.a.dtype == np.int64 and con.direction.dtype == np.int8


@pytest.mark.parametrize("shape", [(1, 1, 1), (1, 1, 3), (1, 3, 1), (3, 1, 1), (2, 2, 1)])
def test_grids_one_cell_wide_have_only_their_neighbours(shape):
    nx, ny, nz = shape
    _, coord, zcorn = lattice([1.0] * nx, [2.0] * ny, [3.0] * nz)
    con = connections(shape, pillar_corners(shape, coord, zcorn), np.ones(nx * ny * nz, bool))
    assert con.n == (nx - 1) * ny * nz + nx * (ny - 1) * nz + nx * ny * (nz - 1)
    assert con.area.shape == (con.n, 3) and con.area.flags.c_contiguous


def distorted_grid(seed=3):
    """A 3 x 3 x 3 matching grid on leaning pillars, each pillar's 4 depths different."""
    rng = np.random.default_rng(seed)
    n = 3
    top = np.stack(np.meshgrid(np.arange(n + 1.0), np.arange(n + 1.0)), -1)  # (y, x, 2)
    lean = 0.2 * rng.standard_normal((n + 1, n + 1, 2))
    coord = np.concatenate(
        [top, np.zeros((n + 1, n + 1, 1)), top + 10 * lean, np.full((n + 1, n + 1, 1), 10.0)], -1
    )
    depth = np.cumsum(0.5 + rng.random((n + 1, n + 1, n + 1)), axis=2)  # per pillar, k
    zcorn = np.empty((n, 2, n, 2, n, 2))
    for k in range(n):
        for dk in (0, 1):
            for dj in (0, 1):
                for di in (0, 1):
                    zcorn[k, dk, :, dj, :, di] = depth[dj : dj + n, di : di + n, k + dk]
    return pillar_corners((n, n, n), coord.ravel(), zcorn.ravel())


def test_closed_cell_faces_sum_to_zero_on_a_distorted_matching_grid():
    corners = distorted_grid()
    con = connections((3, 3, 3), corners, np.ones(27, bool))
    assert con.n == 3 * 2 * 9 and not con.nnc.any()
    # The centre cell (13) is closed by its 6 faces: outward areas (+ where it is a, - where b)
    # add up to 0 (the divergence theorem for the constant field).
    total = con.area[con.a == 13].sum(axis=0) - con.area[con.b == 13].sum(axis=0)
    scale = np.abs(con.area).max()
    np.testing.assert_allclose(total, 0.0, atol=1e-12 * scale)
    assert (con.a == 13).sum() + (con.b == 13).sum() == 6


def test_matching_faces_are_the_bilinear_vector_area():
    # Each face's area is 0.5 (p3 - p0) x (p2 - p1) of the cells' own corners (record's order:
    # of an I face the plus-face corners 1, 3, 5, 7; of a J face 2, 3, 6, 7; a K face 4, 5, 6, 7).
    corners = distorted_grid(seed=11)
    con = connections((3, 3, 3), corners, np.ones(27, bool))
    face = {0: [1, 3, 5, 7], 1: [2, 3, 6, 7], 2: [4, 5, 6, 7]}
    sign = {0: 1.0, 1: -1.0, 2: 1.0}  # (p3 - p0) x (p2 - p1) of a J face points towards -j
    for r in range(con.n):
        p = corners[con.a[r]][face[int(con.direction[r])]]
        expected = 0.5 * np.cross(p[3] - p[0], p[2] - p[1]) * sign[int(con.direction[r])]
        np.testing.assert_allclose(con.area[r], expected, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(con.centre_a[r], p.mean(axis=0), rtol=1e-14)


def test_a_fault_of_half_a_cell_gives_half_faces():
    # Cells of height 10, the right column 5 deeper: left cell k ([10k, 10k + 10]) touches right
    # cells k - 1 and k over [10k, 10k + 5] and [10k + 5, 10k + 10]: half its face each (the face
    # is 1 wide). Left 0 touches only right 0; right 2 only left 2... 5 I faces, 2 of them NNCs.
    corners = two_columns(layers((0, 0), 10, 3), layers((5, 5), 10, 3))
    con = connections((2, 1, 3), corners, np.ones(6, bool))
    faces = table(con, 0)
    # Active (= global) indices: left cell k is 2k, right cell k is 2k + 1.
    assert set(faces) == {(0, 1), (2, 1), (2, 3), (4, 3), (4, 5)}
    for r in faces.values():
        np.testing.assert_allclose(con.area[r], [5.0, 0, 0])
    assert {key for key, r in faces.items() if con.nnc[r]} == {(2, 1), (4, 3)}
    assert con.n == 5 + 4 and con.nnc.sum() == 2
    # The cells' own face centres, and the overlap's: left 1 - right 0 overlap [10, 15].
    r = faces[(2, 1)]
    np.testing.assert_allclose(con.centre_a[r], [1.0, 0.5, 15.0])
    np.testing.assert_allclose(con.centre_b[r], [1.0, 0.5, 10.0])
    over = connections((2, 1, 3), corners, np.ones(6, bool), face_centres="overlap")
    np.testing.assert_allclose(over.centre_a[r], [1.0, 0.5, 12.5])
    np.testing.assert_array_equal(over.centre_a, over.centre_b)
    np.testing.assert_array_equal(over.area, con.area)


def test_multipliers_apply_to_exactly_their_faces():
    corners = two_columns(layers((0, 0), 10, 3), layers((5, 5), 10, 3))
    mult = np.ones((6, 6))
    mult[2, 0] = 0.5  # MULTX of left cell 1: its X+ faces, to right 0 and right 1
    mult[3, 1] = 3.0  # MULTX- of right cell 1: its X- faces, from left 1 and left 2
    mult[2, 4] = 7.0  # MULTZ of left cell 1: the K face to left 2
    mult[0, 1] = 9.0  # MULTX- of left 0: no face (the boundary)
    con = connections((2, 1, 3), corners, np.ones(6, bool), mult)
    got = {
        (int(a), int(b), int(d)): m
        for a, b, d, m in zip(con.a, con.b, con.direction, con.multiplier)
    }
    expected = {key: 1.0 for key in got}
    expected.update({(2, 1, 0): 0.5, (2, 3, 0): 1.5, (4, 3, 0): 3.0, (2, 4, 2): 7.0})
    assert got == expected


def test_a_fault_whose_throw_grows_along_it_gives_triangles():
    # The right column's depths are 10 t deeper at t (t along y): left 0 = [0, 10] meets right
    # 0 = [10 t, 10 + 10 t] on the triangle (0, 0), (1, 10), (0, 10) of the (t, z) plane: area 5,
    # centroid (1/3, 20/3); left 1 = [10, 20] meets right 0 on (0, 10), (1, 10), (1, 20), centroid
    # (2/3, 40/3), and right 1 on (0, 10), (1, 20), (0, 20), centroid (1/3, 50/3). Face 2 wide.
    corners = two_columns(layers((0, 0), 10, 2), layers((0, 10), 10, 2), width=2.0)
    con = connections((2, 1, 2), corners, np.ones(4, bool), face_centres="overlap")
    faces = table(con, 0)
    assert set(faces) == {(0, 1), (2, 1), (2, 3)}
    expected = {(0, 1): (1 / 3, 20 / 3), (2, 1): (2 / 3, 40 / 3), (2, 3): (1 / 3, 50 / 3)}
    for key, (t, z) in expected.items():
        np.testing.assert_allclose(con.area[faces[key]], [10.0, 0, 0], rtol=1e-14)
        np.testing.assert_allclose(con.centre_a[faces[key]], [1.0, 2 * t, z], rtol=1e-14)


def test_a_scissor_fault_ends_the_overlap_inside_the_face():
    # The right cell crosses the left one: right 0 has its top at 12 - 10 t and its bottom at
    # 22 - 10 t, left 0 is [0, 10]. They overlap for t >= 0.2 only (where 12 - 10 t <= 10): the
    # triangle (0.2, 10), (1, 2), (1, 10), of area 0.8 x 8 / 2 = 3.2 and centroid
    # (2.2 / 3, 22 / 3). Left 1 = [10, 20] meets right 0 between 12 - 10 t and 20 for t <= 0.2
    # (height 8 + 10 t), between 10 and 22 - 10 t after (height 12 - 10 t): area 1.8 + 4.8; and
    # right 1 between 22 - 10 t and 20 for t >= 0.2: area 3.2.
    left = layers((0, 0), 10, 2)
    right = np.array([[[12, 22], [2, 12]], [[22, 32], [12, 22]]], float)
    con = connections((2, 1, 2), two_columns(left, right), np.ones(4, bool), face_centres="overlap")
    faces = table(con, 0)
    np.testing.assert_allclose(con.area[faces[(0, 1)]], [3.2, 0, 0], rtol=1e-14)
    np.testing.assert_allclose(con.centre_a[faces[(0, 1)]], [1.0, 2.2 / 3, 22 / 3], rtol=1e-14)
    np.testing.assert_allclose(con.area[faces[(2, 1)]], [6.6, 0, 0], rtol=1e-14)
    np.testing.assert_allclose(con.area[faces[(2, 3)]], [3.2, 0, 0], rtol=1e-14)
    assert set(faces) == {(0, 1), (2, 1), (2, 3)}


def test_slivers_below_tol_are_dropped():
    # A throw 1e-11 short of a whole cell: left k and right k overlap on a sliver of 1e-11 / 10
    # of their faces, dropped by the default tol and kept by tol = 0.
    corners = two_columns(layers((0, 0), 10, 2), layers((10 - 1e-11, 10 - 1e-11), 10, 2))
    assert set(table(connections((2, 1, 2), corners, np.ones(4, bool)), 0)) == {(2, 1)}
    kept = connections((2, 1, 2), corners, np.ones(4, bool), tol=0.0)
    assert set(table(kept, 0)) == {(0, 1), (2, 1), (2, 3)}


def test_leaning_parallel_pillars_scale_the_overlap():
    # Pillars leaning by s in x per unit depth: the face plane has the edge vectors (0, w, 0)
    # and (s, 0, 1) per unit of t and z, so an overlap of area 5 in (t, z) has the area vector
    # 5 (0, w, 0) x (s, 0, 1) = 5 w (1, 0, -s).
    s, w = 0.3, 2.0
    corners = two_columns(layers((0, 0), 10, 2), layers((0, 10), 10, 2), width=w, slant=(s, s))
    con = connections((2, 1, 2), corners, np.ones(4, bool))
    for r in table(con, 0).values():
        np.testing.assert_allclose(con.area[r], 5 * w * np.array([1.0, 0, -s]), rtol=1e-13)


def test_skew_pillars_with_level_overlaps_give_the_bilinear_quads():
    # Pillars leaning differently (s0 on row j = 0, s1 on row j = 1): the face surface is curved,
    # but an overlap between two depths z1, z2 is the bilinear quad P0(z1), P1(z1), P1(z2), P0(z2)
    # with P0(z) = (1 + s0 z, 0, z), P1(z) = (1 + s1 z, w, z) on the shared pillars; its vector
    # area is (p2 - p0) x (p3 - p1) / 2. The half-cell fault: left 1 meets right 0 on [10, 15].
    s0, s1, w = 0.1, -0.2, 2.0
    corners = two_columns(layers((0, 0), 10, 3), layers((5, 5), 10, 3), width=w, slant=(s0, s1))
    con = connections((2, 1, 3), corners, np.ones(6, bool), face_centres="overlap")

    def quad(z1, z2):
        p = [
            np.array([1 + s0 * z1, 0, z1]),
            np.array([1 + s1 * z1, w, z1]),
            np.array([1 + s1 * z2, w, z2]),
            np.array([1 + s0 * z2, 0, z2]),
        ]
        return 0.5 * np.cross(p[2] - p[0], p[3] - p[1])

    faces = table(con, 0)
    np.testing.assert_allclose(con.area[faces[(2, 1)]], quad(10, 15), rtol=1e-13)
    np.testing.assert_allclose(con.area[faces[(2, 3)]], quad(15, 20), rtol=1e-13)
    np.testing.assert_allclose(con.area[faces[(0, 1)]], quad(5, 10), rtol=1e-13)


def test_faces_meeting_along_an_edge_only_are_dropped():
    # A throw of a whole cell: left k faces right k - 1 exactly; left k and right k touch along
    # an edge only.
    corners = two_columns(layers((0, 0), 10, 3), layers((10, 10), 10, 3))
    con = connections((2, 1, 3), corners, np.ones(6, bool))
    assert set(table(con, 0)) == {(2, 1), (4, 3)}
    assert con.nnc.sum() == 2


def test_overlapping_and_collapsed_cells_in_a_column_are_found():
    # The right column's layers overlap (right 1 inside right 0) and one has no thickness: the
    # candidates are searched on running bounds, not on sorted layers. Left: [0, 10], [10, 20],
    # [20, 30]; right: [0, 20], [5, 10], [20, 30]. By hand: L0-R0 10, L0-R1 5, L1-R0 10, L2-R2 10.
    left = np.array([[[0, 10]] * 2, [[10, 20]] * 2, [[20, 30]] * 2], float)
    right = np.array([[[0, 20]] * 2, [[5, 10]] * 2, [[20, 30]] * 2], float)
    con = connections((2, 1, 3), two_columns(left, right), np.ones(6, bool))
    got = {key: con.area[r][0] for key, r in table(con, 0).items()}
    assert got == pytest.approx({(0, 1): 10.0, (0, 3): 5.0, (2, 1): 10.0, (4, 5): 10.0})
    pinched = right.copy()
    pinched[1] = [[20, 20]] * 2
    con = connections((2, 1, 3), two_columns(left, pinched), np.ones(6, bool))
    assert set(table(con, 0)) == {(0, 1), (2, 1), (4, 5)}


def test_inactive_cells_have_no_connections_and_the_rest_renumber():
    corners = two_columns(layers((0, 0), 10, 3), layers((5, 5), 10, 3))
    active = np.array([True, True, False, True, True, True])  # left cell 1 off
    con = connections((2, 1, 3), corners, active)
    # Active indices: left 0 -> 0, right 0 -> 1, right 1 -> 2, left 2 -> 3, right 2 -> 4.
    assert set(table(con, 0)) == {(0, 1), (3, 2), (3, 4)}
    assert set(table(con, 2)) == {(1, 2), (2, 4)}  # none through the inactive left 1


def test_j_towards_decreasing_y_keeps_areas_from_a_to_b():
    # The lattice mirrored in y: J runs towards -y, so J faces point along -y and the rest are
    # unchanged; each area points from a's centre towards b's.
    shape, coord, zcorn = lattice([1.0, 2.0], [1.0, 3.0], [2.0, 1.0])
    corners = pillar_corners(shape, coord, zcorn)
    mirrored = corners * [1.0, -1.0, 1.0]
    right = connections(shape, corners, np.ones(8, bool))
    left = connections(shape, mirrored, np.ones(8, bool))
    np.testing.assert_array_equal(left.a, right.a)
    np.testing.assert_array_equal(left.direction, right.direction)
    np.testing.assert_allclose(left.area, right.area * [1.0, -1.0, 1.0])
    centres = hexahedra(mirrored)[0]
    towards = np.einsum("fi,fi->f", left.area, centres[left.b] - centres[left.a])
    np.testing.assert_allclose(towards, np.abs(towards))
    assert (towards > 0).all()


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({"corners": np.zeros((5, 8, 3))}, ValueError, r"corners must be \(nx ny nz, 8, 3\)"),
        ({"corners": np.full((6, 8, 3), np.nan)}, ValueError, "corners: all coordinates"),
        ({"active": np.ones(6, int)}, TypeError, "active must be a boolean array"),
        ({"active": np.ones(5, bool)}, ValueError, r"active must be \(nx ny nz,\) = \(6,\)"),
        ({"multipliers": np.ones((6, 5))}, ValueError, r"multipliers must be \(nx ny nz, 6\)"),
        ({"multipliers": -np.ones((6, 6))}, ValueError, "multipliers must be finite and >= 0"),
        ({"tol": 1.0}, ValueError, "tol must be in"),
        ({"face_centres": "mean"}, ValueError, "face_centres must be 'cell' or 'overlap'"),
    ],
)
def test_connections_refuses_bad_input(kwargs, error, message):
    args = {
        "corners": two_columns(layers((0, 0), 10, 3), layers((5, 5), 10, 3)),
        "active": np.ones(6, bool),
    }
    args.update(kwargs)
    with pytest.raises(error, match=message):
        connections((2, 1, 3), **args)


# ---- SPE9 -------------------------------------------------------------------------------------


def test_spe9_corner_point_connections_are_the_logical_neighbours():
    grdecl = SPE9 / "SPE9.GRDECL"
    coord = keyword(grdecl, "COORD")
    corners = pillar_corners((24, 25, 15), coord, keyword(grdecl, "ZCORN"))
    con = connections((24, 25, 15), corners, np.ones(9000, bool))
    nx, ny, nz = 24, 25, 15
    assert con.n == (nx - 1) * ny * nz + nx * (ny - 1) * nz + nx * ny * (nz - 1)
    assert not con.nnc.any()
    k = con.a // (nx * ny)
    step = {0: 1, 1: nx, 2: nx * ny}
    for d in (0, 1, 2):
        m = con.direction == d
        np.testing.assert_array_equal(con.b[m] - con.a[m], step[d])
    # I and J faces: 300 ft wide, as high as the layer (vertical pillars), along +x and +y. The
    # dip is along x only: an I face's 4 depths are in pairs, a J face is a parallelogram.
    for d in (0, 1):
        m = con.direction == d
        expected = np.zeros((m.sum(), 3))
        expected[:, d] = 300 * THICKNESS[k[m]]
        np.testing.assert_allclose(con.area[m], expected, rtol=1e-9, atol=1e-6)
    # K faces: the plane z = z0 + s x over 300 x 300 ft has the downward area 90000 (-s, 0, 1),
    # s the pillars' depth step along x over 300 ft (from COORD's first two pillars).
    s = (coord[8] - coord[2]) / 300
    m = con.direction == 2
    np.testing.assert_allclose(con.area[m][:, 2], 90000.0, rtol=1e-12)
    np.testing.assert_allclose(con.area[m][:, 0], -90000.0 * s, rtol=1e-5)


def test_spe9_block_centred_overlaps_are_the_layers_interval_overlaps():
    # SPE9.DATA: flat cells at their TOPS, which step by 52.9 ft per column along i: the I faces
    # between columns are faults. Reference: for every pair of cells of neighbouring columns,
    # the overlap of their depth intervals times the 300 ft face width.
    data = SPE9 / "SPE9.DATA"
    dx, dy, dz = (keyword(data, name) for name in ("DX", "DY", "DZ"))
    tops = keyword(SPE9 / "TOPSVALUES.DATA", "TOPS")
    nx, ny, nz = 24, 25, 15
    coord, zcorn = block_centred((nx, ny, nz), dx, dy, dz, tops)
    corners = pillar_corners((nx, ny, nz), coord, zcorn)
    con = connections((nx, ny, nz), corners, np.ones(9000, bool))
    top = tops.reshape(1, ny, nx) + np.concatenate([[0], np.cumsum(THICKNESS)[:-1]])[:, None, None]
    bottom = top + THICKNESS[:, None, None]
    expected = {}
    for j in range(ny):
        for i in range(nx - 1):
            overlap = np.minimum(bottom[:, None, j, i], bottom[None, :, j, i + 1]) - np.maximum(
                top[:, None, j, i], top[None, :, j, i + 1]
            )
            for k, kk in zip(*np.nonzero(overlap > 1e-6)):
                expected[(i + nx * (j + ny * k), i + 1 + nx * (j + ny * kk))] = 300 * overlap[k, kk]
    faces = table(con, 0)
    assert set(faces) == set(expected)
    got = np.array([con.area[faces[key]] for key in expected])
    np.testing.assert_allclose(got[:, 0], list(expected.values()), rtol=1e-9)
    np.testing.assert_allclose(got[:, 1:], 0.0, atol=1e-9)
    assert con.nnc.sum() == sum(1 for a, b in expected if a // 600 != b // 600)
    # TOPS does not vary along j: the J faces match.
    assert (con.direction == 1).sum() == nx * (ny - 1) * nz


@pytest.mark.slow
def test_a_million_faulted_cells_close_every_cell():
    # 100^3 cells on parallel leaning pillars (plane faces), dipping layers, a throw of half a
    # cell every 10 columns along i and of 0.3 cells every 20 rows along j: every interior
    # cell's faces close (sum of outward areas 0, the overlaps across the faults included).
    n, h = 100, 10.0
    x = np.arange(n + 1) * 50.0
    X, Y = np.meshgrid(x, x)
    coord = np.stack([X, Y, 0 * X + 1000, X + 60, Y + 25, 0 * X + 1500], -1)
    i = np.arange(n)
    rows = np.arange(n)[:, None] + np.arange(2)
    dip = 0.01 * X[rows[:, :, None, None], rows[None, None, :, :]]  # (j, dj, i, di)
    zcorn = (
        1000
        + h * (i[:, None, None, None, None, None] + np.arange(2)[None, :, None, None, None, None])
        + 0.5 * h * (i // 10)[None, None, None, None, :, None]
        + 0.3 * h * (i // 20)[None, None, :, None, None, None]
        + dip[None, None]
    )
    corners = pillar_corners((n, n, n), coord.ravel(), zcorn.ravel())
    con = connections((n, n, n), corners, np.ones(n**3, bool))
    net = np.zeros((n**3, 3))
    np.add.at(net, con.a, con.area)
    np.add.at(net, con.b, -con.area)
    g = np.arange(n**3)
    gi, gj, gk = g % n, (g // n) % n, g // n**2
    interior = (gi > 0) & (gi < n - 1) & (gj > 0) & (gj < n - 1) & (gk > 0) & (gk < n - 1)
    assert np.abs(net[interior]).max() < 1e-9 * 50 * 50
    # Each fault face of a cell meets 2 cells of the other side: (n - 1) n n + 9 n n (n - 1)
    # I faces, 4 n n (n - 1) more J ones, less those at the top and bottom.
    assert con.nnc.sum() == 9 * n * (n - 1) + 4 * n * (n - 1)
