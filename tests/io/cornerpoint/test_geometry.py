"""Corner-point geometry: corners from pillars and depths, exact hexahedra, block-centred decks."""

from __future__ import annotations

import os
import re
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import ConvexHull

import anisph
from anisph.io.cornerpoint.geometry import (
    block_centred,
    grid_shape,
    handedness,
    hexahedra,
    pillar_corners,
)

SPE9 = Path(
    os.environ.get(
        "ANISPH_SPE9",
        next(
            (
                folder
                for folder in (
                    Path(anisph.__file__).parent / "data" / "spe9",
                    Path(__file__).resolve().parents[3].parent / "shared" / "data" / "spe9",
                )
                if folder.is_dir()
            ),
            "spe9-not-found",
        ),
    )
)
"""The SPE9 decks: ``$ANISPH_SPE9``, else the package's copy, else ``../shared/data/spe9``
beside the repository (tests that need them are skipped where none is)."""

THICKNESS = np.array([20, 15, 26, 15, 16, 14, 8, 8, 18, 12, 19, 18, 20, 50, 100], dtype=float)
"""SPE9's layer thicknesses (ft), from the data's README."""

UNIT_CUBE = np.array([[di, dj, dk] for dk in (0, 1) for dj in (0, 1) for di in (0, 1)], float)
"""The corners of the unit cube in the record's order (corner c = di + 2 dj + 4 dk)."""


def keyword(path: Path, name: str) -> np.ndarray:
    """The numbers of keyword ``name`` in an Eclipse file (comments dropped, N*v expanded)."""
    if not path.is_file():
        pytest.skip(f"SPE9 data not found at {path.parent} (set ANISPH_SPE9)")
    text = re.sub(r"--[^\n]*", "", path.read_text())
    match = re.search(rf"^{name}\s*$(.*?)/", text, re.M | re.S)
    assert match, f"{name} not in {path}"
    values: list[float] = []
    for token in match.group(1).split():
        count, star, value = token.rpartition("*")
        values += [float(value)] * (int(count) if star else 1)
    return np.array(values)


def lattice(dx, dy, dz, origin=(0.0, 0.0, 0.0)):
    """COORD and ZCORN of a Cartesian grid, written out by hand: vertical pillars at the running
    sums of dx and dy, layers at the running sum of dz."""
    x = origin[0] + np.concatenate([[0], np.cumsum(dx)])
    y = origin[1] + np.concatenate([[0], np.cumsum(dy)])
    z = origin[2] + np.concatenate([[0], np.cumsum(dz)])
    nx, ny, nz = len(dx), len(dy), len(dz)
    coord = [[x[i], y[j], z[0], x[i], y[j], z[-1]] for j in range(ny + 1) for i in range(nx + 1)]
    zcorn = [z[k + dk] for k in range(nz) for dk in (0, 1) for _ in range(4 * nx * ny)]
    return (nx, ny, nz), np.array(coord, float), np.array(zcorn, float)


# ---- pillar_corners ---------------------------------------------------------------------------


def test_box_lattice_corners_centres_volumes_axes():
    dx, dy, dz = [1.0, 2.0, 4.0], [3.0, 5.0], [0.5, 1.5]
    shape, coord, zcorn = lattice(dx, dy, dz, origin=(10.0, 20.0, 1000.0))
    corners = pillar_corners(shape, coord, zcorn)
    assert corners.shape == (12, 8, 3)
    # Cell (i, j, k) = (2, 1, 1) (0-based) is [13, 17] x [23, 28] x [1000.5, 1002].
    cell = 2 + 3 * 1 + 6 * 1
    lo, hi = np.array([13.0, 23.0, 1000.5]), np.array([17.0, 28.0, 1002.0])
    np.testing.assert_array_equal(corners[cell], lo + UNIT_CUBE * (hi - lo))
    centres, volumes, axes = hexahedra(corners)
    size = np.array([[a, b, c] for c in dz for b in dy for a in dx])
    np.testing.assert_allclose(volumes, size.prod(axis=1), rtol=1e-14)
    np.testing.assert_allclose(centres[cell], (lo + hi) / 2, rtol=1e-14)
    np.testing.assert_allclose(axes, np.broadcast_to(np.eye(3), (12, 3, 3)), atol=1e-15)


def test_zcorn_order_places_each_depth_at_its_corner():
    # 2 x 1 x 1 cells, every ZCORN value distinct: value = 100 + position in the file. The
    # depth of corner (di, dj, dk) of cell i is at (2 i + di) + 4 (2 * 0 + dj) + 8 dk.
    shape, coord, _ = lattice([1.0, 1.0], [1.0], [1.0])
    zcorn = 100.0 + np.arange(16)
    corners = pillar_corners(shape, coord, zcorn)
    for i in range(2):
        for c, (di, dj, dk) in enumerate(UNIT_CUBE.astype(int)):
            assert corners[i, c, 2] == 100 + (2 * i + di) + 4 * dj + 8 * dk
            assert corners[i, c, 0] == i + di and corners[i, c, 1] == dj


def test_slanted_pillar_places_corners_along_it():
    # One cell; the pillar at (i, j) = (1, 0) runs from (1, 0, 0) to (3, 1, 10): at depth 5 the
    # corner is halfway, (2, 0.5).
    shape, coord, _ = lattice([1.0], [1.0], [10.0])
    coord = coord.reshape(4, 6)
    coord[1] = [1.0, 0.0, 0.0, 3.0, 1.0, 10.0]
    zcorn = np.array([0, 5, 0, 0, 10, 10, 10, 10], float)
    corners = pillar_corners(shape, coord.ravel(), zcorn)
    np.testing.assert_allclose(corners[0, 1], [2.0, 0.5, 5.0])
    np.testing.assert_allclose(corners[0, 5], [3.0, 1.0, 10.0])


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            lambda c, z: (c.ravel()[:-1], z),
            r"coord: expected 6 \(nx\+1\) \(ny\+1\) = 36 numbers, got 35",
        ),
        (lambda c, z: (c, z[:-1]), r"zcorn: expected 8 nx ny nz = 16 numbers, got 15"),
        (lambda c, z: (c, np.where(np.arange(16) == 3, np.nan, z)), "zcorn: value 3"),
    ],
)
def test_pillar_corners_refuses_wrong_counts_and_nan(change, message):
    shape, coord, zcorn = lattice([1.0, 1.0], [1.0], [1.0])
    with pytest.raises(ValueError, match=message):
        pillar_corners(shape, *change(coord, zcorn))


def test_pillar_corners_names_a_pillar_with_no_depth_range():
    shape, coord, zcorn = lattice([1.0, 1.0], [1.0], [1.0])
    coord = coord.reshape(6, 6)
    coord[1, 5] = coord[1, 2]  # pillar (i, j) = (2, 1), 1-based
    with pytest.raises(ValueError, match=r"pillar \(i, j\) = \(2, 1\).*same depth"):
        pillar_corners(shape, coord.ravel(), zcorn)


@pytest.mark.parametrize(
    ("shape", "error"),
    [((2, 2), TypeError), ((1.5, 1, 1), TypeError), ((0, 1, 1), ValueError), (3, TypeError)],
)
def test_grid_shape_refuses_bad_shapes(shape, error):
    with pytest.raises(error, match="shape"):
        grid_shape(shape)


# ---- hexahedra --------------------------------------------------------------------------------


def test_trilinear_cell_with_one_corner_raised_is_exact():
    # The unit cube with corner 7 moved to (1, 1, 1 + d): x = (xi, eta, zeta + d xi eta zeta),
    # det J = 1 + d xi eta, so V = 1 + d / 4, V x_c = 1/2 + d/6, V y_c the same, and
    # V z_c = int zeta (1 + d xi eta)^2 = (1 + d/2 + d^2/9) / 2: degree 2 in xi and eta.
    d = 0.8
    corners = UNIT_CUBE.copy()
    corners[7, 2] += d
    centres, volumes, _ = hexahedra(corners[None])
    volume = 1 + d / 4
    assert volumes[0] == pytest.approx(volume, rel=1e-14)
    expected = [(0.5 + d / 6) / volume, (0.5 + d / 6) / volume, (1 + d / 2 + d**2 / 9) / 2 / volume]
    np.testing.assert_allclose(centres[0], expected, rtol=1e-14)


def test_frustum_matches_the_formula_and_the_convex_hull():
    # A square frustum: top a x a, bottom b x b, centred, height h. V = h (a^2 + ab + b^2) / 3;
    # with w(s) = a + (b - a) s / h the depth of the centroid is int s w^2 / int w^2
    # = h (a^2 + 2ab + 3b^2) / (4 (a^2 + ab + b^2)). Planar faces: the convex hull is the cell.
    a, b, h = 1.0, 2.0, 3.0
    half = np.where(UNIT_CUBE[:, 2:] == 0, a / 2, b / 2)
    corners = np.column_stack([(2 * UNIT_CUBE[:, :2] - 1) * half, h * UNIT_CUBE[:, 2]])
    centres, volumes, axes = hexahedra(corners[None])
    assert volumes[0] == pytest.approx(h * (a * a + a * b + b * b) / 3, rel=1e-14)
    assert volumes[0] == pytest.approx(ConvexHull(corners).volume, rel=1e-12)
    depth = h * (a * a + 2 * a * b + 3 * b * b) / (4 * (a * a + a * b + b * b))
    np.testing.assert_allclose(centres[0], [0.0, 0.0, depth], atol=1e-14)
    np.testing.assert_allclose(axes[0], np.eye(3), atol=1e-15)


def test_sheared_dipping_cell_is_plan_area_times_thickness():
    # A dipping cell as in SPE9: vertical pillars, top and bottom planes z = z0 + s x apart by
    # t. Cavalieri: V = (plan area) t; the centroid is the mean of the corners (parallelepiped).
    s, t = np.tan(np.radians(10.0)), 7.0
    plan = UNIT_CUBE * [300.0, 200.0, 0.0]
    corners = plan + np.column_stack([0 * plan[:, 0], 0 * plan[:, 0], 9000 + s * plan[:, 0]])
    corners[:, 2] += t * UNIT_CUBE[:, 2]
    centres, volumes, axes = hexahedra(corners[None])
    assert volumes[0] == pytest.approx(300 * 200 * t, rel=1e-13)
    np.testing.assert_allclose(centres[0], corners.mean(axis=0), rtol=1e-14)
    np.testing.assert_allclose(axes[0, 0], [np.cos(np.radians(10)), 0, np.sin(np.radians(10))])


def test_twisted_cells_agree_with_an_independent_quadrature():
    # Random non-planar cells against 6 x 6 x 6 Gauss-Legendre of the trilinear map's Jacobian,
    # written out here from the shape functions.
    rng = np.random.default_rng(7)
    corners = UNIT_CUBE[None] * [2.0, 3.0, 1.0] + 0.3 * rng.standard_normal((20, 8, 3))
    nodes, weights = np.polynomial.legendre.leggauss(6)
    s, w = (nodes + 1) / 2, weights / 2
    volume, moment = np.zeros(20), np.zeros((20, 3))
    for a, wa in zip(s, w):
        for b, wb in zip(s, w):
            for c, wc in zip(s, w):
                p = np.array([a, b, c])
                phi = np.prod(np.where(UNIT_CUBE == 1, p, 1 - p), axis=1)
                grad = np.empty((8, 3))
                for axis in range(3):
                    other = np.prod(np.delete(np.where(UNIT_CUBE == 1, p, 1 - p), axis, 1), 1)
                    grad[:, axis] = np.where(UNIT_CUBE[:, axis] == 1, 1, -1) * other
                jac = np.einsum("ncx,cd->nxd", corners, grad)
                det = np.linalg.det(jac) * wa * wb * wc
                volume += det
                moment += det[:, None] * np.einsum("ncx,c->nx", corners, phi)
    centres, volumes, _ = hexahedra(corners)
    assert (volume > 0).all()
    np.testing.assert_allclose(volumes, volume, rtol=1e-12)
    np.testing.assert_allclose(centres, moment / volume[:, None], rtol=1e-12, atol=1e-12)


def test_map_coordinates_keep_their_digits():
    # The frustum moved to UTM-like coordinates: the same volume and the centre moved with it.
    a, b, h = 1.0, 2.0, 3.0
    half = np.where(UNIT_CUBE[:, 2:] == 0, a / 2, b / 2)
    corners = np.column_stack([(2 * UNIT_CUBE[:, :2] - 1) * half, h * UNIT_CUBE[:, 2]])
    shift = np.array([456789.0, 6789012.0, 2500.0])
    centres, volumes, _ = hexahedra((corners + shift)[None])
    assert volumes[0] == pytest.approx(7.0, rel=1e-9)
    np.testing.assert_allclose(centres[0] - shift, [0, 0, 51 / 28], atol=1e-8)


def test_collapsed_and_inverted_cells_get_zero_volume_without_warnings():
    shape, coord, zcorn = lattice([1.0, 1.0, 1.0], [1.0], [1.0])
    corners = pillar_corners(shape, coord, zcorn)
    corners[1, 4:, 2] = corners[1, :4, 2]  # cell 1: its bottom on its top
    corners[2, :, 2] = 1.0 - corners[2, :, 2]  # cell 2: upside down
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        centres, volumes, axes = hexahedra(corners)
    np.testing.assert_array_equal(volumes, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(centres[1], corners[1].mean(axis=0))
    np.testing.assert_array_equal(axes[1, 2], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(axes[1, :2], np.eye(3)[:2])


def test_a_grid_with_j_towards_decreasing_y_has_positive_volumes():
    shape, coord, zcorn = lattice([1.0, 2.0], [1.0, 3.0], [2.0])
    corners = pillar_corners(shape, coord, zcorn)
    mirrored = corners * [1.0, -1.0, 1.0]
    assert handedness(corners) == 1 and handedness(mirrored) == -1
    _, volumes, axes = hexahedra(mirrored)
    np.testing.assert_allclose(volumes, [2.0, 4.0, 6.0, 12.0])
    np.testing.assert_allclose(axes[:, 1], np.broadcast_to([0.0, -1.0, 0.0], (4, 3)))
    corners_one = corners.copy()
    corners_one[0, :, 2] = 2.0 - corners_one[0, :, 2]  # inverted in the right-handed grid
    assert hexahedra(corners_one)[1][0] == 0.0
    assert handedness(corners_one, np.array([True, False, False, False])) == -1


@pytest.mark.parametrize(
    ("corners", "kwargs", "message"),
    [
        (np.zeros((2, 8, 2)), {}, r"corners must be an \(n, 8, 3\) array"),
        (np.full((1, 8, 3), np.inf), {}, "corners: all coordinates must be finite"),
        (UNIT_CUBE[None], {"rtol": -1.0}, "rtol must be in"),
    ],
)
def test_hexahedra_refuses_bad_input(corners, kwargs, message):
    with pytest.raises(ValueError, match=message):
        hexahedra(corners, **kwargs)


def test_handedness_refuses_a_bad_mask():
    with pytest.raises(ValueError, match="where must be a boolean array of shape"):
        handedness(UNIT_CUBE[None], np.array([1]))


# ---- SPE9 -------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def spe9_cp() -> np.ndarray:
    grdecl = SPE9 / "SPE9.GRDECL"
    return pillar_corners((24, 25, 15), keyword(grdecl, "COORD"), keyword(grdecl, "ZCORN"))


def test_spe9_corner_point_volumes_are_plan_area_times_thickness(spe9_cp):
    # README: 300 x 300 ft cells, vertical pillars, layers of the listed thicknesses, centres
    # from 9010 to 10507 ft deep. A dipping cell between vertical pillars whose top and bottom
    # are parallel planes has volume plan area x thickness (Cavalieri).
    corners = spe9_cp
    assert corners.shape == (9000, 8, 3)
    centres, volumes, axes = hexahedra(corners)
    np.testing.assert_allclose(volumes, 300 * 300 * np.repeat(THICKNESS, 600), rtol=1e-9)
    assert volumes.sum() == pytest.approx(300 * 300 * 600 * THICKNESS.sum(), rel=1e-12)
    i, j = np.arange(9000) % 24, (np.arange(9000) // 24) % 25
    np.testing.assert_allclose(centres[:, 0], 150 + 300 * i, rtol=1e-12)
    np.testing.assert_allclose(centres[:, 1], 150 + 300 * j, rtol=1e-12)
    assert centres[:, 2].min() == pytest.approx(9010, abs=0.5)
    assert centres[:, 2].max() == pytest.approx(10507, abs=0.5)
    np.testing.assert_allclose(axes[:, 1], np.broadcast_to([0, 1, 0], (9000, 3)), atol=1e-14)


def opm_grid(deck: str):
    """OPM's grid of an SPE9 deck (the reference: OPM reports SI units)."""
    state = pytest.importorskip("opm.io.ecl_state")
    parser = pytest.importorskip("opm.io.parser")
    return state.EclipseState(parser.Parser().parse(str(SPE9 / deck))).grid()


def test_spe9_corner_point_volumes_and_depths_match_opm(spe9_cp):
    grid = opm_grid("SPE9_CP.DATA")
    centres, volumes, _ = hexahedra(spe9_cp)
    foot = 0.3048
    np.testing.assert_allclose(volumes * foot**3, np.array(grid.getCellVolume()), rtol=1e-10)
    np.testing.assert_allclose(centres[:, 2] * foot, np.array(grid.getCellDepth()), rtol=1e-10)


def test_block_centred_spe9_volumes_and_depths_match_opm():
    data = SPE9 / "SPE9.DATA"
    dx, dy, dz = (keyword(data, name) for name in ("DX", "DY", "DZ"))
    coord, zcorn = block_centred(
        (24, 25, 15), dx, dy, dz, keyword(SPE9 / "TOPSVALUES.DATA", "TOPS")
    )
    centres, volumes, _ = hexahedra(pillar_corners((24, 25, 15), coord, zcorn))
    grid = opm_grid("SPE9.DATA")
    foot = 0.3048
    np.testing.assert_allclose(volumes * foot**3, np.array(grid.getCellVolume()), rtol=1e-10)
    np.testing.assert_allclose(centres[:, 2] * foot, np.array(grid.getCellDepth()), rtol=1e-10)


def test_block_centred_spe9_puts_each_cell_at_its_tops():
    data = SPE9 / "SPE9.DATA"
    dx, dy, dz = (keyword(data, name) for name in ("DX", "DY", "DZ"))
    tops = keyword(SPE9 / "TOPSVALUES.DATA", "TOPS")
    assert tops.size == 600 and dz.size == 9000
    coord, zcorn = block_centred((24, 25, 15), dx, dy, dz, tops)
    corners = pillar_corners((24, 25, 15), coord, zcorn)
    # The tops of layer k: TOPS plus the README's thicknesses of the layers above; flat cells.
    above = np.concatenate([[0], np.cumsum(THICKNESS)[:-1]])
    expected_top = (tops[None, :] + above[:, None]).reshape(-1)
    np.testing.assert_allclose(corners[:, :4, 2], np.repeat(expected_top[:, None], 4, 1))
    np.testing.assert_allclose(
        corners[:, 4:, 2] - corners[:, :4, 2], np.repeat(np.repeat(THICKNESS, 600)[:, None], 4, 1)
    )
    i, j = np.arange(9000) % 24, (np.arange(9000) // 24) % 25
    np.testing.assert_array_equal(corners[:, 0, 0], 300.0 * i)
    np.testing.assert_array_equal(corners[:, 3, 1], 300.0 * (j + 1))
    pillars = coord.reshape(-1, 2, 3)
    np.testing.assert_array_equal(pillars[:, 0, :2], pillars[:, 1, :2])
    _, volumes, _ = hexahedra(corners)
    np.testing.assert_allclose(volumes, 300 * 300 * np.repeat(THICKNESS, 600), rtol=1e-12)


def test_block_centred_tops_of_every_cell_and_a_varying_dx():
    # 2 x 1 x 2 cells, DX 1 and 3; TOPS given for each cell: each cell starts at its own TOPS
    # (a gap of 1 under cell (1, 1, 1)).
    dx, dy, dz = [1.0, 3.0, 1.0, 3.0], [2.0] * 4, [1.0, 2.0, 1.0, 2.0]
    tops = [10.0, 20.0, 12.0, 22.0]
    coord, zcorn = block_centred((2, 1, 2), dx, dy, dz, tops)
    corners = pillar_corners((2, 1, 2), coord, zcorn)
    np.testing.assert_array_equal(corners[:, 0, 2], tops)
    np.testing.assert_array_equal(corners[:, 7, 2], [11.0, 22.0, 13.0, 24.0])
    np.testing.assert_array_equal(corners[1, :, 0], [1, 4, 1, 4, 1, 4, 1, 4])
    pillars = coord.reshape(2, 3, 2, 3)
    assert pillars[0, 0, 0, 2] == 10.0 and pillars[0, 0, 1, 2] == 24.0


def test_block_centred_flat_grid_still_has_pillars_of_some_length():
    coord, zcorn = block_centred((1, 1, 1), [1.0], [1.0], [0.0], [5.0])
    pillars = coord.reshape(4, 2, 3)
    assert (pillars[:, 1, 2] > pillars[:, 0, 2]).all()
    assert hexahedra(pillar_corners((1, 1, 1), coord, zcorn))[1][0] == 0.0


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"dx": [1.0, 1.0, 2.0, 1.0]}, r"dx: the cells of i = 1 have different DX .*along i only"),
        ({"dy": [1.0, 2.0, 1.0, 1.0]}, r"dy: the cells of j = 1 have different DY .*along j only"),
        ({"dy": [1.0, 1.0, 1.0, 2.0]}, r"dy: the cells of j = 1 have different DY"),
        ({"dx": [1.0, 0.0, 1.0, 0.0]}, r"dx: cell \(i, j, k\) = \(2, 1, 1\) has 0.0"),
        ({"dz": [1.0, 1.0, -1.0, 1.0]}, r"dz: cell \(i, j, k\) = \(1, 1, 2\) has -1.0"),
        ({"tops": [1.0, 2.0, 3.0]}, r"tops: expected nx ny = 2 or nx ny nz = 4 numbers, got 3"),
        ({"dz": [1.0]}, r"dz: expected nx ny nz = 4 numbers, got 1"),
    ],
)
def test_block_centred_refuses_bad_input(change, message):
    args = {"dx": [1.0] * 4, "dy": [1.0] * 4, "dz": [1.0] * 4, "tops": [0.0, 0.0]}
    args.update(change)
    with pytest.raises(ValueError, match=message):
        block_centred((2, 1, 2), args["dx"], args["dy"], args["dz"], args["tops"])
