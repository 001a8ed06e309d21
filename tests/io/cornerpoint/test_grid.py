"""CornerPointGrid's integration layer: the cells' frames and permeability tensors, the cell faces
whose transmissibilities are Eclipse's, the grid's cloud, cells by (i, j, k), own wells and
Darcy's constant."""

from __future__ import annotations

import dataclasses
import math
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

import anisph
from anisph.core.cells import CellFaces
from anisph.core.exceptions import AnisphWarning
from anisph.io.cornerpoint.grid import DARCY, CornerPointGrid, Well
from anisph.io.cornerpoint.transmissibility import transmissibilities

from .handmade import box_record, make_well

SHIPPED = Path(anisph.__file__).parent / "data" / "spe9"
FAULT = Path(__file__).resolve().parents[1] / "eclipse" / "data" / "FAULT.DATA"
DECKS = {
    "SPE9_CP": SHIPPED / "SPE9_CP.DATA",
    "SPE9": SHIPPED / "SPE9.DATA",
    "FAULT": FAULT,
}


@pytest.fixture(scope="module")
def decks() -> dict[str, CornerPointGrid]:
    out = {}
    for name, path in DECKS.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", AnisphWarning)  # keywords outside the grid
            grid = anisph.read_grid(path)
        assert isinstance(grid, CornerPointGrid)
        out[name] = grid
    return out


def sheared_box(shear_degrees=20.0, ntg=0.5):
    """2 x 2 x 2 cells of (10, 8, 4), pillars leaning by ``shear_degrees`` in the x-z plane,
    k = (300, 200, 2) along the cells' I, J, K."""
    s = math.tan(math.radians(shear_degrees))
    return box_record((2, 2, 2), (10.0, 8.0, 4.0), [300.0, 200.0, 2.0], shear=s, ntg=ntg)


def _axes_columns(grid):
    return np.swapaxes(grid.axes, 1, 2)


# -- frames ------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(DECKS))
def test_frames_are_rotations(decks, name):
    grid = decks[name]
    r = grid.frames()
    assert r.shape == (grid.n_active, 3, 3)
    np.testing.assert_allclose(
        np.einsum("nab,nac->nbc", r, r), np.tile(np.eye(3), (len(r), 1, 1)), atol=1e-14
    )
    # Right-handed like the cells' own axes (x, y, depth down).
    assert np.all(np.linalg.det(_axes_columns(grid)) > 0)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-14)


def test_frames_are_the_axes_where_these_are_orthogonal(decks):
    # SPE9.DATA (DX/DY/DZ/TOPS): flat boxes, axes x, y, depth.
    grid = decks["SPE9"]
    x = _axes_columns(grid)
    np.testing.assert_allclose(
        np.einsum("nab,nac->nbc", x, x), np.tile(np.eye(3), (9000, 1, 1)), atol=1e-15
    )
    np.testing.assert_allclose(grid.frames(), x, atol=1e-15)
    box = box_record((3, 2, 2), (1.0, 2.0, 3.0), 1.0)
    np.testing.assert_allclose(box.frames(), np.tile(np.eye(3), (12, 1, 1)), atol=1e-15)


def test_frame_of_a_sheared_cell_splits_the_shear_between_i_and_k():
    # Pillars leaning by phi = 20 degrees: I = (1, 0, 0), K = (sin phi, 0, cos phi), 70 degrees
    # apart. The nearest rotation treats both alike: each turns by phi / 2 = 10 degrees,
    # I to (cos 10, 0, -sin 10), K to (sin 10, 0, cos 10); J stays (0, 1, 0).
    grid = sheared_box(20.0)
    half = math.radians(10.0)
    c, s = math.cos(half), math.sin(half)
    expected = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])  # columns I, J, K
    np.testing.assert_allclose(grid.frames(), np.tile(expected, (8, 1, 1)), atol=1e-14)


# -- tensors -----------------------------------------------------------------------------------


def test_tensor_of_a_sheared_cell_by_hand():
    # With the frame above, K = ntg kx e_I e_I^T + ntg ky e_J e_J^T + kz e_K e_K^T:
    # Kxx = ntg kx c^2 + kz s^2, Kzz = ntg kx s^2 + kz c^2, Kxz = (kz - ntg kx) c s, Kyy = ntg ky.
    grid = sheared_box(20.0, ntg=0.5)
    c, s = math.cos(math.radians(10.0)), math.sin(math.radians(10.0))
    kx, ky, kz = 0.5 * 300.0, 0.5 * 200.0, 2.0
    expected = np.array(
        [
            [kx * c**2 + kz * s**2, 0.0, (kz - kx) * c * s],
            [0.0, ky, 0.0],
            [(kz - kx) * c * s, 0.0, kx * s**2 + kz * c**2],
        ]
    )
    np.testing.assert_allclose(grid.tensors(), np.tile(expected, (8, 1, 1)), rtol=1e-13, atol=1e-12)


@pytest.mark.parametrize("name", ["SPE9_CP", "FAULT"])
def test_tensors_have_the_frames_for_eigenvectors(decks, name):
    # K r_I = NTG PERMX r_I, K r_J = NTG PERMY r_J, K r_K = PERMZ r_K; K symmetric.
    grid = decks[name]
    k = grid.tensors()
    r = grid.frames()
    values = grid.permeability * np.stack([grid.ntg, grid.ntg, np.ones(grid.n_active)], axis=1)
    scale = np.abs(values).max(axis=1)[:, None]
    np.testing.assert_allclose(
        k / scale[:, None], np.swapaxes(k, 1, 2) / scale[:, None], atol=1e-15
    )
    for axis in range(3):
        v = r[:, :, axis]
        np.testing.assert_allclose(
            np.einsum("nab,nb->na", k, v) / scale,
            values[:, axis, None] * v / scale,
            atol=1e-13,
        )
    eig = np.linalg.eigvalsh(k)
    np.testing.assert_allclose(eig / scale, np.sort(values, axis=1) / scale, atol=1e-13)
    if name == "FAULT":
        # NTG 0.8 in layer 3 scales PERMX and PERMY there, not PERMZ.
        layer3 = grid.ijk()[:, 2] == 3
        assert np.all(grid.ntg[layer3] == 0.8) and np.all(grid.ntg[~layer3] == 1.0)


# -- cell faces: Eclipse's transmissibilities -------------------------------------------------


@pytest.mark.parametrize("name", list(DECKS))
def test_cell_faces_transmissibilities_are_eclipses(decks, name):
    grid = decks[name]
    faces = grid.cell_faces()
    assert isinstance(faces, CellFaces)
    c = grid.connections
    np.testing.assert_array_equal(faces.a, c.a)
    np.testing.assert_array_equal(faces.b, c.b)
    np.testing.assert_array_equal(faces.multiplier, c.multiplier)
    centre = grid.corners.mean(axis=1)  # Eclipse's cell centre: the mean of the 8 corners
    np.testing.assert_allclose(faces.da, c.centre_a - centre[c.a], rtol=0, atol=0)
    np.testing.assert_allclose(faces.db, c.centre_b - centre[c.b], rtol=0, atol=0)
    frames = grid.frames()
    direction = c.direction.astype(int)
    np.testing.assert_array_equal(faces.axis_a, frames[c.a, :, direction])
    np.testing.assert_array_equal(faces.axis_b, frames[c.b, :, direction])
    t = faces.transmissibilities(grid.tensors()) * DARCY[grid.units]
    eclipse = transmissibilities(grid)
    assert np.all(eclipse > 0)
    np.testing.assert_allclose(t, eclipse, rtol=1e-12, atol=0)


def test_fault_deck_multipliers_reach_the_faces(decks):
    # MULTX 0.5 on i = 1 (times 0.3 on cells (2, 1, k)) and MULTFLT 0.1 across the fault i = 2|3:
    # the faces' T are Eclipse's with them, and 0.1 x less across the fault than without.
    grid = decks["FAULT"]
    faces = grid.cell_faces()
    m = faces.multiplier
    assert {0.5, 0.1} <= set(np.round(m, 12))
    bare = dataclasses.replace(faces, multiplier=np.ones(faces.n))
    t, t1 = faces.transmissibilities(grid.tensors()), bare.transmissibilities(grid.tensors())
    np.testing.assert_allclose(t, m * t1, rtol=1e-15)
    np.testing.assert_allclose(t * grid.darcy, transmissibilities(grid), rtol=1e-12)


def test_sheared_box_faces_are_eclipses():
    # On a sheared cell the co-normal |(K A) . D| would mix kx into the K faces; read along the
    # frame's K axis the half is kz |A . D| / |D|^2 as Eclipse's.
    grid = sheared_box(20.0)
    t = grid.cell_faces().transmissibilities(grid.tensors())
    np.testing.assert_allclose(t, transmissibilities(grid, darcy=False), rtol=1e-13)


# -- the grid's cloud ----------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(DECKS))
def test_cloud_of_the_grid(decks, name):
    grid = decks[name]
    cloud = grid.cloud()
    n = grid.n_active
    assert cloud.n == n and cloud.dim == 3
    np.testing.assert_array_equal(cloud.points, grid.centres)
    np.testing.assert_array_equal(cloud.volumes, grid.volumes)
    assert not cloud.boundary.any() and cloud.normals is None and cloud.scale is None
    assert cloud.cells is not None and cloud.cells.n == grid.connections.n
    fields = cloud.fields
    assert set(fields) == {"cell", "ijk", "permeability", "porosity", "ntg"}
    np.testing.assert_array_equal(fields["cell"], np.arange(n))
    np.testing.assert_array_equal(fields["ijk"], grid.ijk())
    np.testing.assert_array_equal(fields["permeability"], grid.tensors())
    np.testing.assert_array_equal(fields["porosity"], grid.porosity)
    np.testing.assert_array_equal(fields["ntg"], grid.ntg)


def test_spe9_cloud_volume_is_the_models(decks):
    # 24 x 25 columns of 300 ft x 300 ft, 359 ft of layers (README: 20 + 15 + 26 + 15 + 16 + 14
    # + 8 + 8 + 18 + 12 + 19 + 18 + 20 + 50 + 100), on both the corner-point and the DX/DY/DZ deck.
    expected = 24 * 300.0 * 25 * 300.0 * 359.0
    for name in ("SPE9_CP", "SPE9"):
        assert decks[name].cloud().volumes.sum() == pytest.approx(expected, rel=1e-12)


def test_spe9_closed_sides_are_the_models_hull(decks):
    # 24 x 25 x 15 cells, all active, no faults: the closed sides are the hull's, 25 x 15 I
    # sides, 24 x 15 J sides and 24 x 25 K sides on each end; vertical pillars, layers of
    # constant thickness (359 ft in all) over 300 ft x 300 ft columns.
    owner, side, centre, area = decks["SPE9_CP"].closed_sides()
    np.testing.assert_array_equal(np.bincount(side), [375, 375, 360, 360, 600, 600])
    size = np.linalg.norm(area, axis=1)
    assert size[side == 0].sum() == pytest.approx(25 * 300.0 * 359.0, rel=1e-12)
    assert size[side == 2].sum() == pytest.approx(24 * 300.0 * 359.0, rel=1e-12)
    # The dipping top and bottom project onto the plan's rectangle.
    for k in (4, 5):
        assert np.abs(area[side == k, 2]).sum() == pytest.approx(24 * 25 * 300.0**2, rel=1e-12)
    # Outward: I- along -x, J+ along +y, the top (K-, depth downwards) upwards.
    unit = area / size[:, None]
    assert (unit[side == 0, 0] < -0.999).all() and (unit[side == 3, 1] > 0.999).all()
    assert (unit[side == 4, 2] < -0.9).all()
    ijk = decks["SPE9_CP"].ijk()[owner]
    assert (ijk[side == 1, 0] == 24).all() and (ijk[side == 5, 2] == 15).all()
    # A side's centre lies on its cell's hull, half a cell from the centre along the normal.
    depth = np.einsum("fk,fk->f", centre - decks["SPE9_CP"].centres[owner], unit)
    np.testing.assert_allclose(depth[side < 2], 150.0, rtol=1e-9)


def test_closed_sides_face_an_inactive_cell(decks):
    # FAULT.DATA: (3, 2, 2) is inactive; its neighbours' sides towards it are closed (the I-
    # neighbour's faces a fault, across which it meets other cells, and stays open).
    grid = decks["FAULT"]
    owner, side, _, _ = grid.closed_sides()
    ijk = grid.ijk()
    for cell, facing in [
        ((4, 2, 2), 0),
        ((3, 1, 2), 3),
        ((3, 3, 2), 2),
        ((3, 2, 1), 5),
        ((3, 2, 3), 4),
    ]:
        (index,) = np.flatnonzero((ijk == cell).all(axis=1))
        assert ((owner == index) & (side == facing)).any(), (cell, facing)
    # No closed side is one a connection passes through.
    c = grid.connections
    plus = set(zip(c.a.tolist(), (2 * c.direction + 1).tolist(), strict=True))
    minus = set(zip(c.b.tolist(), (2 * c.direction).tolist(), strict=True))
    assert not (set(zip(owner.tolist(), side.tolist(), strict=True)) & (plus | minus))


@pytest.mark.parametrize("name", ["SPE9_CP", "FAULT"])
def test_cloud_with_faces(decks, name):
    grid = decks[name]
    cloud = grid.cloud(faces=True)
    n = grid.n_active
    owner, _, centre, area = grid.closed_sides()
    assert cloud.n == n + len(owner) and cloud.cells is None
    np.testing.assert_array_equal(cloud.boundary, np.arange(cloud.n) >= n)
    np.testing.assert_array_equal(cloud.points[n:], centre)
    np.testing.assert_allclose(cloud.normals[n:], area / np.linalg.norm(area, axis=1)[:, None])
    # The strips come out of their cells: the volumes still sum to the grid's, all positive.
    assert cloud.volumes.sum() == pytest.approx(grid.volumes.sum(), rel=1e-12)
    assert (cloud.volumes > 0).all() and (cloud.volumes[:n] >= 0.5 * grid.volumes - 1e-9).all()
    fields = cloud.fields
    np.testing.assert_array_equal(fields["cell"], np.r_[np.arange(n), np.full(len(owner), -1)])
    np.testing.assert_array_equal(fields["permeability"][n:], grid.tensors()[owner])
    np.testing.assert_allclose(fields["area"][n:], np.linalg.norm(area, axis=1))
    if name == "SPE9_CP":
        # The closed sides close: the cloud carries them as its domain, of the grid's volume.
        assert cloud.domain.measure == pytest.approx(grid.volumes.sum(), rel=1e-12)
        inside = cloud.domain.distance(cloud.points[:n])
        assert (inside < 0).all()
    else:
        # FAULT.DATA's fault leaves sides partly open: no hull, no domain.
        assert cloud.domain is None
        with pytest.raises(ValueError, match="closed sides do not close"):
            grid.hull()


def test_kernel_schemes_reproduce_a_linear_pressure_on_spe9s_cells():
    # The deck's own geometry (dipping layers 8 to 100 ft under 300 ft columns) with its closed
    # sides as Dirichlet particles, a constant full tensor: the consistent kernel schemes are
    # exact for linear p on it (their lengths grown where the layers leave fits degenerate).
    cloud = anisph.cases.get_case("deck", faces=True).cloud()
    m = np.array([[100.0, 20.0, 5.0], [20.0, 80.0, 3.0], [5.0, 3.0, 10.0]])

    def linear(x):
        return 1.0 + x[:, 0] / 7200 + 0.5 * x[:, 1] / 7500 + (x[:, 2] - 9700) / 400

    problem = anisph.Problem(cloud, mobility=m, dirichlet=linear, exact_pressure=linear)
    for scheme in ("full-moment", "lukyanov-vuik"):
        solution = anisph.solve(problem, scheme=scheme, solver="direct")
        assert anisph.errors(solution)["e_p"] < 1e-8, scheme


# -- active cells --------------------------------------------------------------------------------


def test_active_cells_by_hand(decks):
    # FAULT.DATA: 4 x 3 x 4, (3, 2, 2) inactive (global 2 + 4 (1 + 3 * 1) = 18): cells before it
    # keep their global number, those after it one less.
    grid = decks["FAULT"]
    np.testing.assert_array_equal(
        grid.active_cells([(1, 1, 1), (2, 2, 2), (4, 2, 2), (4, 3, 4)]), [0, 17, 18, 46]
    )
    np.testing.assert_array_equal(grid.active_cells([1, 1, 2]), [12])
    np.testing.assert_array_equal(grid.ijk()[grid.active_cells([(4, 2, 2)])], [[4, 2, 2]])


def test_active_cells_errors(decks):
    grid = decks["FAULT"]
    with pytest.raises(ValueError, match=r"cell \(3, 2, 2\) is inactive"):
        grid.active_cells([(1, 1, 1), (3, 2, 2)])
    for bad in [(0, 1, 1), (5, 1, 1), (1, 4, 1), (1, 1, 5)]:
        with pytest.raises(
            ValueError, match=re.escape(f"cell {bad} lies outside the grid (4, 3, 4)")
        ):
            grid.active_cells([bad])
    with pytest.raises(ValueError, match=r"ijk must be \(m, 3\) 1-based cell numbers"):
        grid.active_cells([1, 1])
    with pytest.raises(ValueError, match=r"ijk must be \(m, 3\)"):
        grid.active_cells(np.zeros((0, 3), dtype=int))
    with pytest.raises(TypeError, match="ijk must be integers"):
        grid.active_cells([(1.5, 1, 1)])


# -- own wells -----------------------------------------------------------------------------------


def test_well_of_ones_own(decks):
    grid = decks["FAULT"]
    w = grid.well(
        "OBS", [(2, 2, 1), (2, 2, 3)], kind="injector", diameter=0.5, skin=2.0, direction="X"
    )
    assert isinstance(w, Well)
    assert (w.name, w.kind, w.head, w.reference_depth) == ("OBS", "injector", (2, 2), None)
    np.testing.assert_array_equal(w.cells, [5, 28])  # 1 + 4 * 1 and 1 + 4 (1 + 3 * 2) - 1
    np.testing.assert_array_equal(w.ijk, [[2, 2, 1], [2, 2, 3]])
    assert np.isnan(w.cf).all() and np.isnan(w.kh).all()
    np.testing.assert_array_equal(w.diameter, [0.5, 0.5])
    np.testing.assert_array_equal(w.skin, [2.0, 2.0])
    np.testing.assert_array_equal(w.direction, ["X", "X"])
    default = grid.well("P", [1, 1, 1])
    assert default.kind == "producer" and default.direction.tolist() == ["Z"]
    assert np.isnan(default.diameter).all() and default.skin.tolist() == [0.0]


def test_well_errors(decks):
    grid = decks["FAULT"]
    with pytest.raises(ValueError, match="kind must be 'injector' or 'producer', got 'observer'"):
        grid.well("W", [(1, 1, 1)], kind="observer")
    with pytest.raises(ValueError, match="direction must be 'X', 'Y' or 'Z', got 'z'"):
        grid.well("W", [(1, 1, 1)], direction="z")
    with pytest.raises(ValueError, match=r"cell \(3, 2, 2\) is inactive"):
        grid.well("W", [(3, 2, 2)])


def test_with_wells(decks):
    grid = decks["FAULT"]
    assert list(grid.wells) == ["INJ", "PROD"]
    obs = grid.well("OBS", [(2, 2, 1)])
    inj = grid.well("INJ", [(1, 1, 1)], kind="injector")
    added = grid.with_wells({"OBS": obs, "INJ": inj})
    assert list(added.wells) == ["INJ", "PROD", "OBS"]
    assert added.wells["INJ"] is inj and added.wells["PROD"] is grid.wells["PROD"]
    assert list(grid.wells) == ["INJ", "PROD"] and grid.wells["INJ"].cells.size == 4  # unchanged
    only = grid.with_wells({"OBS": obs}, replace_all=True)
    assert list(only.wells) == ["OBS"]
    assert only.connections is grid.connections and only.shape == grid.shape
    with pytest.raises(TypeError, match=r"wells\['X'\] must be a Well, got dict"):
        grid.with_wells({"X": {"cells": [0]}})


def test_handmade_wells_survive_with_wells():
    grid = box_record((2, 1, 1), (1.0, 1.0, 1.0), 1.0, wells=[("A", "injector", [(1, 1, 1)])])
    extra = make_well("B", "producer", [1], [(2, 1, 1)])
    assert list(grid.with_wells({"B": extra}).wells) == ["A", "B"]


# -- Darcy's constant ----------------------------------------------------------------------------


def test_darcy_from_si_factors():
    # 1 D = 1 cP cm^2 / (s atm) = 1e-3 Pa s 1e-4 m^2 / (s 101325 Pa); 1 psi = 1 lbf / in^2 =
    # 0.45359237 kg 9.80665 m/s^2 / 0.0254^2 m^2; 1 bbl = 42 US gal of 3.785411784 L.
    # Transmissibility (mD ft) x psi / cP is m^3/s, x 86400 / bbl rb/day; (mD m) x bar / cP x
    # 86400 is m^3/day.
    millidarcy = 1e-3 * 1e-3 * 1e-4 / 101325.0
    psi = 0.45359237 * 9.80665 / 0.0254**2
    barrel = 42 * 3.785411784e-3
    field = millidarcy * 0.3048 * psi / 1e-3 * 86400.0 / barrel
    metric = millidarcy * 1e5 / 1e-3 * 86400.0
    assert DARCY["FIELD"] == pytest.approx(field, rel=1e-10)
    assert DARCY["METRIC"] == pytest.approx(metric, rel=1e-10)
    # Eclipse's rounded constants (the README's 0.001127).
    assert DARCY["FIELD"] == pytest.approx(0.001127, rel=1.1e-4)
    assert DARCY["METRIC"] == pytest.approx(0.008527, rel=2.1e-6)
    assert set(DARCY) == {"FIELD", "METRIC"}


def test_grid_darcy_follows_its_units():
    grid = box_record((2, 1, 1), (1.0, 1.0, 1.0), 1.0)
    assert grid.darcy == DARCY["FIELD"]
    assert dataclasses.replace(grid, units="METRIC").darcy == DARCY["METRIC"]
