"""build / read_grid: Cartesian or corner-point, active cells, multipliers, wells, SPE9.

Small decks are 3 x 2 x 2 (or 3 x 2 x 1) cells; global cell (i, j, k), 1-based, is at position
(i - 1) + 3 (j - 1) + 6 (k - 1). Their COORD/ZCORN are written here from DX, DY, DZ by Eclipse's
layout (vertical pillars; per layer the top face, then the bottom face, (2 ny, 2 nx) x fastest).
"""

from __future__ import annotations

import re
import time
from pathlib import Path

import numpy as np
import pytest

import anisph
from anisph.core.exceptions import AnisphWarning
from anisph.io.cornerpoint.grid import CornerPointGrid
from anisph.io.eclipse.build import PINCH_MESSAGE, build, face_multipliers
from anisph.io.eclipse.deck import read_deck
from anisph.io.grids import CartesianGrid
from anisph.io.reservoir import read_grid

SPE9 = Path(anisph.__file__).parent / "data" / "spe9"


def _g(i, j, k, nx=3, ny=2):
    return (i - 1) + nx * (j - 1) + nx * ny * (k - 1)


def _coord_zcorn(dx, dy, dz, top=1000.0):
    """COORD and ZCORN keywords of a rectilinear grid: cell (i, j, k) spans [x_i, x_i + dx_i] x
    [y_j, y_j + dy_j] in plan, from top + the DZ of the cells above it in its column down by its
    own DZ (``dz`` per cell, i fastest)."""
    nx, ny = len(dx), len(dy)
    dz = np.asarray(dz, dtype=float).reshape(-1, ny, nx)
    nz = dz.shape[0]
    x = np.concatenate([[0.0], np.cumsum(dx)])
    y = np.concatenate([[0.0], np.cumsum(dy)])
    bottom = top + dz.sum(axis=0).max() + 1.0
    coord = [
        f"{x[i]} {y[j]} {top} {x[i]} {y[j]} {bottom}" for j in range(ny + 1) for i in range(nx + 1)
    ]
    zcorn = np.empty((nz, 2, 2 * ny, 2 * nx))
    depth = np.full((ny, nx), top)
    for k in range(nz):
        for j in range(ny):
            for i in range(nx):
                for dj in (0, 1):
                    for di in (0, 1):
                        zcorn[k, 0, 2 * j + dj, 2 * i + di] = depth[j, i]
                        zcorn[k, 1, 2 * j + dj, 2 * i + di] = depth[j, i] + dz[k, j, i]
        depth = depth + dz[k]
    values = " ".join(repr(float(v)) for v in zcorn.ravel())
    return f"COORD\n{chr(10).join(coord)}\n/\nZCORN\n{values}\n/\n"


UNIFORM = "DX\n12*10 /\nDY\n12*20 /\nDZ\n12*5 /\n"
PERMS = "PERMX\n12*100 /\nPERMY\n12*50 /\nPERMZ\n12*10 /\n"


def _path(tmp_path, body, name="deck.data"):
    path = tmp_path / name
    path.write_text(body)
    return path


def _grid(tmp_path, body, name="deck.data", **kwargs):
    return read_grid(_path(tmp_path, body, name), **kwargs)


def _raises(tmp_path, body, pattern, **kwargs):
    with pytest.raises(ValueError, match=r"bad\.data.*" + pattern):
        _grid(tmp_path, body, "bad.data", **kwargs)


# -- Cartesian or corner-point --------------------------------------------------------------------


def test_a_cartesian_deck_is_a_cartesian_grid(tmp_path):
    body = "DIMENS\n3 2 2 /\nGRID\n" + UNIFORM + "TOPS\n6*1000 6*1005 /\nACTNUM\n12*1 /\n"
    body += PERMS + "MULTX\n12*1 /\nFAULTS\n F 1 1 1 2 1 2 X /\n/\n"
    grid = _grid(tmp_path, body)
    assert isinstance(grid, CartesianGrid)
    assert grid.shape == (3, 2, 2) and grid.cell_size == (10.0, 20.0, 5.0)
    assert grid.origin == (0.0, 0.0, 1000.0)
    np.testing.assert_array_equal(grid.permeability, np.tile([100.0, 50.0, 10.0], (12, 1)))


@pytest.mark.parametrize(
    "change",
    [
        ("ACTNUM\n12*1 /", "ACTNUM\n5*1 0 6*1 /"),  # an inactive cell
        ("MULTX\n12*1 /", "MULTX\n11*1 0.5 /"),  # a multiplier
        ("/\nEND", "/\nMULTFLT\n F 0.5 /\n/\nEND"),  # a fault's multiplier
        ("DX\n12*10 /", "DXV\n10 20 10 /"),  # DX varies
        ("TOPS\n6*1000 6*1005 /", "TOPS\n5*1000 1001 /"),  # TOPS varies
        ("TOPS\n6*1000 6*1005 /", "TOPS\n6*1000 6*1006 /"),  # layers not stacked
        ("ACTNUM\n12*1 /", "PORO\n11*0.2 0 /"),  # a cell below MINPV
        ("END", "SCHEDULE\nWELSPECS\n W G 1 1 /\n/\nCOMPDAT\n W 2* 1 1 /\n/\nEND"),  # a well
    ],
)
def test_what_makes_a_deck_corner_point(tmp_path, change):
    body = "DIMENS\n3 2 2 /\nGRID\n" + UNIFORM + "TOPS\n6*1000 6*1005 /\nACTNUM\n12*1 /\n"
    body += PERMS + "MULTX\n12*1 /\nFAULTS\n F 1 1 1 2 1 2 X /\n/\nEND\n"
    assert isinstance(_grid(tmp_path, body), CartesianGrid)
    grid = _grid(tmp_path, body.replace(*change))
    assert isinstance(grid, CornerPointGrid)
    assert grid.info["geometry"] == "DX/DY/DZ/TOPS"


# -- geometry -------------------------------------------------------------------------------------


def test_block_centred_geometry(tmp_path):
    body = "DIMENS\n3 2 2 /\nGRID\nDXV\n10 20 30 /\nDYV\n5 7 /\nDZV\n2 4 /\nTOPS\n6*1000 /\n"
    body += "PERMX\n1 2 3 4 5 6 7 8 9 10 11 12 /\nCOPY\n PERMX PERMY /\n PERMX PERMZ /\n/\n"
    grid = _grid(tmp_path, body)
    assert isinstance(grid, CornerPointGrid) and grid.n_active == 12
    # Centres of the boxes: x = 5, 20, 45; y = 2.5, 8.5; z = 1001, 1004 (i fastest).
    want = np.array([[x, y, z] for z in (1001, 1004) for y in (2.5, 8.5) for x in (5, 20, 45)])
    np.testing.assert_allclose(grid.centres, want, rtol=1e-13)
    vol = np.array([dx * dy * dz for dz in (2, 4) for dy in (5, 7) for dx in (10, 20, 30)])
    np.testing.assert_allclose(grid.volumes, vol, rtol=1e-12)
    np.testing.assert_array_equal(grid.permeability[:, 0], np.arange(1, 13))
    np.testing.assert_array_equal(grid.porosity, 1.0)
    np.testing.assert_array_equal(grid.ntg, 1.0)
    # Faces: I (3 - 1) 2 2 = 8, J 3 (2 - 1) 2 = 6, K 3 2 (2 - 1) = 6.
    assert grid.connections.n == 20
    np.testing.assert_array_equal(np.bincount(grid.connections.direction), [8, 6, 6])
    assert grid.units == "METRIC" and grid.name == "deck.data"


def test_coord_zcorn_geometry_and_mapaxes(tmp_path):
    geometry = _coord_zcorn([10, 20, 30], [5, 7], [2] * 6 + [4] * 6)
    body = "SPECGRID\n3 2 2 1 F /\n" + geometry + PERMS
    grid = _grid(tmp_path, body)
    assert grid.info["geometry"] == "COORD/ZCORN" and grid.info["mapaxes"] is None
    want = np.array([[x, y, z] for z in (1001, 1004) for y in (2.5, 8.5) for x in (5, 20, 45)])
    np.testing.assert_allclose(grid.centres, want, rtol=1e-13)
    # MAPAXES is kept; the geometry stays in grid coordinates.
    mapped = _grid(tmp_path, body + "MAPAXES\n 0 100 0 0 100 0 /\n", "mapped.data")
    assert mapped.info["mapaxes"] == (0.0, 100.0, 0.0, 0.0, 100.0, 0.0)
    np.testing.assert_array_equal(mapped.centres, grid.centres)


# -- active cells ---------------------------------------------------------------------------------


def test_minpv_removes_exactly_the_cells_below_it(tmp_path):
    # METRIC, 1 m cubes: the pore volume is PORO NTG rm3.
    poro = [0.5, 0.1000001, 0.0999999, 0.2, 1e-7, 0.3]
    body = "DIMENS\n3 2 1 /\nGRID\nDX\n6*1 /\nDY\n6*1 /\nDZ\n6*1 /\n"
    body += "PORO\n" + " ".join(map(str, poro)) + " /\nNTG\n3*1 1 0.4 1 /\n"
    body += "PERMX\n6*1 /\nPERMY\n6*1 /\nPERMZ\n6*1 /\nMINPV\n 0.1 /\n"
    grid = _grid(tmp_path, body)
    # Pore volumes 0.5, 0.1000001, 0.0999999, 0.2, 4e-8, 0.3 * 0.4 = 0.12 against 0.1.
    np.testing.assert_array_equal(grid.active, [True, True, False, True, False, True])
    assert grid.info["minpv"] == 0.1 and grid.info["minpv_removed"] == 2
    assert grid.info["minpv_from"].endswith("MINPV (line 20)")
    np.testing.assert_array_equal(grid.porosity, [0.5, 0.1000001, 0.2, 0.3])
    pairs = set(zip(grid.connections.a.tolist(), grid.connections.b.tolist()))
    # Active indices 0..3 are cells (1, 1), (2, 1), (1, 2), (3, 2): (1, 1) has an I neighbour
    # and a J neighbour; (2, 1) and (3, 2) touch only along an edge.
    assert pairs == {(0, 1), (0, 2)}


@pytest.mark.parametrize(
    ("units", "ft_or_m", "below", "above", "threshold"),
    [
        # 1e-6 rm3 = 1e-6 / (5.614583 * 0.3048^3) rb = 6.289811e-6 rb; a 1 ft cube holds
        # 1 / 5.614583 = 0.1781076 rb: PORO 3e-5 gives 5.34e-6 rb, 4e-5 gives 7.12e-6 rb.
        ("FIELD", 1.0, 3e-5, 4e-5, 6.289811e-6),
        ("METRIC", 1.0, 9e-7, 1.1e-6, 1e-6),
    ],
)
def test_default_minpv(tmp_path, units, ft_or_m, below, above, threshold):
    body = f"RUNSPEC\n{units}\nDIMENS\n3 2 1 /\nGRID\nDX\n6*{ft_or_m} /\nDY\n6*1 /\nDZ\n6*1 /\n"
    body += f"PORO\n{below} 5*{above} /\nPERMX\n6*1 /\nPERMY\n6*1 /\nPERMZ\n6*1 /\n"
    grid = _grid(tmp_path, body)
    np.testing.assert_array_equal(grid.active, [False] + [True] * 5)
    assert np.isclose(grid.info["minpv"], threshold, rtol=1e-6)
    assert grid.info["minpv_from"].startswith("the default 1e-06 rm3")


def test_actnum_and_collapsed_cells(tmp_path):
    dz = [2.0] * 12
    dz[_g(3, 2, 2)] = 0.0  # a cell of zero thickness: zero volume, inactive
    body = "SPECGRID\n3 2 2 /\n" + _coord_zcorn([10, 20, 30], [5, 7], dz)
    body += "ACTNUM\n1 0 10*1 /\n" + PERMS.replace("12*100", "1 0 10*100")  # 0 mD where inactive
    grid = _grid(tmp_path, body)
    want = np.ones(12, dtype=bool)
    want[[_g(2, 1, 1), _g(3, 2, 2)]] = False
    np.testing.assert_array_equal(grid.active, want)
    assert grid.n_active == 10 and grid.volumes.shape == (10,)
    assert grid.info["collapsed"] == 1 and grid.info["actnum_inactive"] == 1
    assert grid.info["minpv_removed"] == 0
    np.testing.assert_array_equal(grid.global_index, np.flatnonzero(want))
    # No connection reaches an inactive cell: cell (1, 1, 1) (active 0) has only J and K ones.
    first = grid.connections.a == 0
    assert sorted(grid.connections.direction[first].tolist()) == [1, 2]


# -- multipliers ----------------------------------------------------------------------------------

FAULTED = """FAULTS
 'F1' 2 2 1 1 1 2 'X' /
 'F1' 2 2 1 1 1 1 'X' /
 'F1' 3 3 2 2 1 1 'X-' /
 'F2' 1 3 1 1 1 1 'J' /
 'F3' 1 1 1 1 1 1 'K' /
/
MULTFLT
 'F1' 0.7 /
 'F2' 0.5 /
/
MULTFLT
 'F1' 0.1 /
/
EQUALS
 MULTX 0.5 2 2 1 1 1 1 /
 'MULTZ-' 0.3 1 1 1 1 2 2 /
/
EDIT
MULTFLT
 'F2' 0.4 /
/
"""


def test_multflt_folded_into_exactly_the_listed_faces(tmp_path):
    body = "DIMENS\n3 2 2 /\nGRID\n" + UNIFORM + PERMS + FAULTED
    path = _path(tmp_path, body)
    deck = read_deck(path)
    # Columns X+, X-, Y+, Y-, Z+, Z-.
    want = np.ones((12, 6))
    want[_g(2, 1, 1), 0] = 0.5 * 0.1  # MULTX and F1's X face (listed twice by F1: once)
    want[_g(2, 1, 2), 0] = 0.1
    want[_g(3, 2, 1), 1] = 0.1  # F1's X- face
    # F1: the second GRID MULTFLT (0.1) replaces the first; F2: GRID's 0.5 times EDIT's 0.4.
    want[[_g(1, 1, 1), _g(2, 1, 1), _g(3, 1, 1)], 2] = 0.5 * 0.4
    want[_g(1, 1, 2), 5] = 0.3  # MULTZ-; F3 has no MULTFLT
    np.testing.assert_allclose(face_multipliers(deck), want, rtol=1e-15)
    grid = build(deck)
    c = grid.connections
    got = {
        (int(a), int(b), int(d)): float(m)
        for a, b, d, m in zip(c.a, c.b, c.direction, c.multiplier)
    }
    special = {
        (_g(2, 1, 1), _g(3, 1, 1), 0): 0.05,
        (_g(2, 1, 2), _g(3, 1, 2), 0): 0.1,
        (_g(2, 2, 1), _g(3, 2, 1), 0): 0.1,
        (_g(1, 1, 1), _g(1, 2, 1), 1): 0.2,
        (_g(2, 1, 1), _g(2, 2, 1), 1): 0.2,
        (_g(3, 1, 1), _g(3, 2, 1), 1): 0.2,
        (_g(1, 1, 1), _g(1, 1, 2), 2): 0.3,
    }
    assert len(got) == 20
    for key, m in got.items():
        assert np.isclose(m, special.get(key, 1.0), rtol=1e-14), key


# -- wells ----------------------------------------------------------------------------------------

WELLS = """SCHEDULE
WELSPECS
 'INJ' 'G' 1 1 1* 'WATER' /
 'P1' 'G' 3 2 1000 'OIL' /
 'P2' 'G' 2 2 /
/
COMPDAT
 'INJ' 2* 1 2 'OPEN' 1* 12.5 0.5 /
 'P1' 0 0 1 1 'SHUT' /
 'P1' 1* 1* 2 2 'OPEN' 1* 1* 0.3 1* 2.0 /
 'P1' 2 1 1 1 'AUTO' /
 'P2' 2 2 1 2 /
/
WCONINJE
 'INJ' 'WATER' 'OPEN' 'RATE' 100 /
/
WCONPROD
 'P1' 'OPEN' 'ORAT' 10 /
/
"""


def test_wells_open_active_connections(tmp_path):
    # Cell (2, 1, 1) inactive: P1's AUTO connection there is dropped, with a warning.
    body = "DIMENS\n3 2 2 /\nGRID\n" + UNIFORM + "ACTNUM\n1 0 10*1 /\n" + PERMS + WELLS
    with pytest.warns(
        AnisphWarning,
        match=r"well P1: connections in inactive cells dropped: \(i, j, k\) = \(2, 1, 1\)",
    ):
        grid = _grid(tmp_path, body)
    assert list(grid.wells) == ["INJ", "P1", "P2"]
    inj, p1, p2 = grid.wells.values()
    # Active index = global position minus the one inactive cell before it (position 1).
    assert inj.kind == "injector" and inj.head == (1, 1) and inj.reference_depth is None
    np.testing.assert_array_equal(inj.ijk, [[1, 1, 1], [1, 1, 2]])
    np.testing.assert_array_equal(inj.cells, [0, 6 - 1])
    np.testing.assert_array_equal(inj.cf, [12.5, 12.5])
    np.testing.assert_array_equal(inj.diameter, [0.5, 0.5])
    assert np.isnan(inj.kh).all()
    # P1: (3, 2, 1) SHUT left out; (3, 2, 2) from the defaulted I, J (the head).
    assert p1.kind == "producer" and p1.reference_depth == 1000.0
    np.testing.assert_array_equal(p1.ijk, [[3, 2, 2]])
    np.testing.assert_array_equal(p1.cells, [_g(3, 2, 2) - 1])
    np.testing.assert_array_equal(p1.skin, [2.0])
    assert np.isnan(p1.cf).all() and p1.diameter.tolist() == [0.3]
    assert p1.direction.tolist() == ["Z"]
    # P2: neither WCONINJE nor WCONPROD: a producer, said in info.
    assert p2.kind == "producer" and grid.info["uncontrolled_wells"] == ["P2"]
    np.testing.assert_array_equal(p2.cells, [_g(2, 2, 1) - 1, _g(2, 2, 2) - 1])


def test_a_well_without_open_active_connections(tmp_path):
    body = "DIMENS\n3 2 2 /\nGRID\n" + UNIFORM + PERMS
    shut = WELLS.replace(" 'P2' 2 2 1 2 /", " 'P2' 2 2 1 2 'SHUT' /")
    _raises(
        tmp_path, body + shut, r"WELSPECS \(line \d+\), record on line \d+: well P2 has no open"
    )
    inactive = body.replace(UNIFORM, UNIFORM + "ACTNUM\n4*1 0 7*1 /\n") + WELLS.replace(
        " 'P2' 2 2 1 2 /", " 'P2' 2 2 1 1 /"
    )
    with pytest.warns(AnisphWarning, match="well P2"):
        _raises(tmp_path, inactive, r"well P2 has no open connection in an active cell")


def test_a_shut_well_is_left_out(tmp_path):
    body = "DIMENS\n3 2 2 /\nGRID\n" + UNIFORM + PERMS
    body += WELLS.replace("'P1' 'OPEN' 'ORAT'", "'P1' 'SHUT' 'ORAT'")
    with pytest.warns(
        AnisphWarning, match=r"wells shut or stopped by WCONINJE/WCONPROD left out: P1"
    ):
        grid = _grid(tmp_path, body)
    assert list(grid.wells) == ["INJ", "P2"] and grid.info["shut_wells"] == ["P1"]


# -- errors ---------------------------------------------------------------------------------------


def test_pinch_refused(tmp_path):
    body = "DIMENS\n3 2 2 /\nGRID\n" + UNIFORM + PERMS + "PINCH\n 0.1 /\n"
    _raises(tmp_path, body, r"PINCH \(line 16\): " + re.escape(PINCH_MESSAGE))


@pytest.mark.parametrize(
    ("body", "message"),
    [
        (
            "SPECGRID\n3 2 2 /\n"
            + _coord_zcorn([1, 1, 1], [1, 1], [1] * 12).split("ZCORN")[0]
            + PERMS,
            r"COORD \(line 3\): COORD without ZCORN",
        ),
        (
            "SPECGRID\n3 2 2 /\n" + _coord_zcorn([1, 1, 1], [1, 1], [1] * 12) + UNIFORM + PERMS,
            r"DX \(line \d+\): DX given with COORD/ZCORN",
        ),
        (
            "DIMENS\n3 2 2 /\n" + UNIFORM + PERMS.replace("12*50", "11*50 0"),
            r"PERMY \(line 11\): value 0\.0 of cell \(i, j, k\) = \(3, 2, 2\): permeabilities must "
            r"be finite and positive",
        ),
        (
            "DIMENS\n3 2 2 /\n" + UNIFORM + PERMS + "EQUALS\n PERMZ -1 1 1 1 1 1 1 /\n/\n",
            r"EQUALS \(line 15\), record on line 16: value -1\.0 of cell \(i, j, k\) = "
            r"\(1, 1, 1\): permeabilities must be >= 0",
        ),
        (
            "DIMENS\n3 2 2 /\n" + UNIFORM + "PERMX\n12*1 /\nPERMY\n12*1 /\nBOX\n1 3 1 2 1 1 /\n"
            "PERMZ\n6*1 /\n",
            r"PERMZ \(line 15\): PERMZ is not given for 6 active cells \(first \(i, j, k\) = "
            r"\(1, 1, 2\)\)",
        ),
        (
            "DIMENS\n3 2 2 /\n" + UNIFORM + PERMS + "BOX\n1 3 1 2 1 1 /\nPORO\n6*0.2 /\n",
            r"PORO \(line 17\): PORO is not given for 6 cells with ACTNUM 1",
        ),
        (
            "DIMENS\n3 2 2 /\n" + UNIFORM + PERMS + "ACTNUM\n11*1 2 /\n",
            r"ACTNUM \(line 15\): value 2\.0 of cell \(i, j, k\) = \(3, 2, 2\): values must be 0",
        ),
        (
            "DIMENS\n3 2 2 /\n" + UNIFORM + PERMS + "MULTY\n11*1 -1 /\n",
            r"MULTY \(line 15\): value -1\.0 .*MULTY must be >= 0",
        ),
        (
            "DIMENS\n3 2 2 /\n" + UNIFORM.replace("12*5", "11*5 -1") + PERMS,
            r"DZ \(line 7\): value -1\.0 of cell \(i, j, k\) = \(3, 2, 2\): DZ must be >= 0",
        ),
    ],
)
def test_bad_decks(tmp_path, body, message):
    _raises(tmp_path, body, message)


def test_zero_dz_cell_is_inactive(tmp_path):
    body = "DIMENS\n3 2 2 /\nGRID\n" + UNIFORM.replace("12*5", "11*5 0") + PERMS
    grid = _grid(tmp_path, body)
    assert grid.n_active == 11 and grid.info["collapsed"] == 1


def test_cell_size_and_shape_arguments(tmp_path):
    body = "DIMENS\n3 2 2 /\nGRID\nDZ\n12*5 /\n" + PERMS
    grid = _grid(tmp_path, body, cell_size=(10.0, 20.0, 5.0))
    assert isinstance(grid, CartesianGrid) and grid.cell_size == (10.0, 20.0, 5.0)
    _raises(
        tmp_path, body, r"DZ \(line 4\): cell size 5\.\.5 along z disagrees", cell_size=(1, 1, 1)
    )
    _raises(
        tmp_path, body, r"shape=\(3, 2, 3\) disagrees with .*DIMENS \(line 1\)", shape=(3, 2, 3)
    )
    cp = "SPECGRID\n3 2 2 /\n" + _coord_zcorn([1, 1, 1], [1, 1], [1] * 12) + PERMS
    _raises(tmp_path, cp, r"cell_size is for decks without COORD/ZCORN", cell_size=(1, 1, 1))


# -- SPE9 -----------------------------------------------------------------------------------------


def _permvalues():
    """PERMX of PERMVALUES.DATA read here: the numbers between the keyword and its '/'."""
    lines = [line.split("--")[0] for line in (SPE9 / "PERMVALUES.DATA").read_text().splitlines()]
    text = " ".join(lines)
    data = text[text.index("PERMX") + len("PERMX") : text.index("/")]
    return np.array(data.split(), dtype=float)


@pytest.fixture(scope="module")
def spe9():
    with pytest.warns(AnisphWarning, match=r"SPE9_CP\.DATA: skipped keywords"):
        start = time.perf_counter()
        grid = read_grid(SPE9 / "SPE9_CP.DATA")
        seconds = time.perf_counter() - start
    print(f"read_grid(SPE9_CP.DATA): {seconds:.3f} s")
    return grid


def test_spe9_corner_point_deck(spe9):
    grid = spe9
    assert isinstance(grid, CornerPointGrid)
    assert grid.shape == (24, 25, 15) and grid.n_active == 9000 and grid.units == "FIELD"
    assert grid.info["geometry"] == "COORD/ZCORN"
    permx = _permvalues()
    assert permx.size == 9000
    np.testing.assert_array_equal(grid.permeability[:, 0], permx)
    np.testing.assert_array_equal(grid.permeability[:, 1], permx)
    np.testing.assert_allclose(grid.permeability[:, 2], 0.01 * permx, rtol=1e-15)
    # Table 1 of Killough's paper: porosity per layer.
    layers = [0.087, 0.097, 0.111, 0.16, 0.13, 0.17, 0.17, 0.08, 0.14, 0.13, 0.12, 0.105, 0.12]
    layers += [0.116, 0.157]
    np.testing.assert_array_equal(grid.porosity, np.repeat(layers, 600))
    assert len(grid.wells) == 26
    inj = grid.wells["INJE1"]
    assert inj.kind == "injector"
    np.testing.assert_array_equal(inj.ijk, [[24, 25, k] for k in range(11, 16)])
    producers = [w for w in grid.wells.values() if w.kind == "producer"]
    assert [w.name for w in producers] == [f"PRODU{n}" for n in range(2, 27)]
    for w in producers:
        np.testing.assert_array_equal(w.ijk[:, 2], [2, 3, 4])
        assert (w.ijk[:, :2] == w.head).all()
    # Active index = global index (all active): i - 1 + 24 (j - 1) + 600 (k - 1).
    np.testing.assert_array_equal(inj.cells, [23 + 24 * 24 + 600 * (k - 1) for k in range(11, 16)])


def test_spe9_cartesian_deck_gives_the_same_cells(spe9):
    with pytest.warns(AnisphWarning, match=r"SPE9\.DATA: skipped keywords"):
        grid = read_grid(SPE9 / "SPE9.DATA")
    assert isinstance(grid, CornerPointGrid) and grid.info["geometry"] == "DX/DY/DZ/TOPS"
    np.testing.assert_array_equal(grid.active, spe9.active)
    np.testing.assert_array_equal(grid.permeability, spe9.permeability)
    np.testing.assert_array_equal(grid.porosity, spe9.porosity)
    assert grid.units == spe9.units
    assert list(grid.wells) == list(spe9.wells)
    for name, well in grid.wells.items():
        other = spe9.wells[name]
        assert (well.kind, well.head) == (other.kind, other.head)
        np.testing.assert_array_equal(well.cells, other.cells)
    # 300 x 300 ft columns and the layers' thicknesses: the same volumes.
    np.testing.assert_allclose(grid.volumes, spe9.volumes, rtol=1e-9)


def test_build_needs_a_deck():
    with pytest.raises(TypeError, match=r"deck must be a Deck .*got str"):
        build("deck.data")
