"""read_grid: SPE10's spe_perm.dat (the real file first) and Eclipse decks (Cartesian ones here;
corner-point decks in tests/io/eclipse)."""

from __future__ import annotations

import gzip
import re

import numpy as np
import pytest

from anisph.core.exceptions import AnisphWarning
from anisph.io.cornerpoint.grid import CornerPointGrid
from anisph.io.grids import CartesianGrid
from anisph.io.reservoir import read_grid


@pytest.fixture(scope="module")
def spe10(spe10_file):
    return read_grid(spe10_file)


# -- the real SPE10 file ---------------------------------------------------------------------------


def test_spe10_shape_and_values(spe10):
    assert spe10.shape == (60, 220, 85)
    assert spe10.n_cells == 1_122_000
    assert spe10.cell_size == (20.0, 10.0, 2.0)
    assert spe10.name == "spe10"
    k = spe10.permeability
    assert k.shape == (1_122_000, 3)
    assert np.array_equal(k[:, 0], k[:, 1])
    # The file prints 6 significant digits: kz / kx is 0.3 or 1e-4 to the rounding of two such
    # numbers (measured: at most 5.0e-6 relative), not to 1e-6.
    ratio = k[:, 2] / k[:, 0]
    near_03 = np.isclose(ratio, 0.3, rtol=1e-5, atol=0)
    near_1e4 = np.isclose(ratio, 1e-4, rtol=1e-5, atol=0)
    assert (near_03 | near_1e4).all()
    assert near_03.any() and near_1e4.any()
    assert np.isclose(k[:, 0].min(), 6.65e-4, rtol=1e-2)
    assert np.isclose(k[:, 0].max(), 2e4, rtol=1e-2)


def test_spe10_upper_ness_spread_exceeds_tarbert(spe10):
    logk = np.log10(spe10.as_array(spe10.permeability[:, 0]))  # [i, j, k]
    tarbert = logk[:, :, :35].std()
    upper_ness = logk[:, :, 35:].std()
    assert upper_ness > 1.5 * tarbert
    layer50 = spe10.select(k=50)
    assert layer50.shape == (60, 220)
    assert np.array_equal(
        layer50.permeability[:, 0], spe10.as_array(spe10.permeability)[:, :, 49, 0].ravel(order="F")
    )


# -- SPE layout round trip ------------------------------------------------------------------------


def _spe_values(shape, seed=1):
    rng = np.random.default_rng(seed)
    n = int(np.prod(shape))
    return 10.0 ** rng.uniform(-3, 4, size=(3, n))  # kx, ky, kz blocks, i fastest


@pytest.mark.parametrize("gz", [False, True])
def test_spe_round_trip(tmp_path, gz):
    shape = (4, 3, 2)
    blocks = _spe_values(shape)
    path = tmp_path / ("perm.dat.gz" if gz else "perm.dat")
    text = "\n".join(" ".join(repr(float(v)) for v in row) for row in blocks.reshape(-1, 6))
    if gz:
        with gzip.open(path, "wt") as f:
            f.write(text)
    else:
        path.write_text(text)
    grid = read_grid(path, shape=shape, cell_size=(1.0, 2.0, 3.0))
    assert grid.shape == shape
    assert grid.cell_size == (1.0, 2.0, 3.0)
    assert grid.name == path.name
    assert np.array_equal(grid.permeability, blocks.T)
    # Layer 2 computed independently: cell (i, j, k) is at i + 4 j + 12 k (0-based).
    layer = np.array(
        [[blocks[a, i + 4 * j + 12 * 1] for a in range(2)] for j in range(3) for i in range(4)]
    )
    assert np.array_equal(grid.select(k=2).permeability, layer)


def test_spe_gzip_detected_by_magic_bytes(tmp_path):
    shape = (2, 2, 1)
    blocks = _spe_values(shape)
    path = tmp_path / "perm_compressed"
    path.write_bytes(gzip.compress(" ".join(repr(float(v)) for v in blocks.ravel()).encode()))
    assert np.array_equal(read_grid(path, shape=shape).permeability, blocks.T)


def test_spe_wrong_count(tmp_path):
    path = tmp_path / "perm.dat"
    path.write_text(" ".join(["1.0"] * 23))
    with pytest.raises(ValueError, match=r"perm\.dat.*found 23 numbers, expected 72"):
        read_grid(path, shape=(4, 3, 2))


def test_spe_non_positive_value_named_with_cell(tmp_path):
    blocks = np.ones((3, 24))
    blocks[1, 0 + 4 * 2 + 12 * 1] = -2.0  # ky of cell (1, 3, 2), 1-based
    path = tmp_path / "perm.dat"
    path.write_text(" ".join(repr(float(v)) for v in blocks.ravel()))
    with pytest.raises(
        ValueError, match=r"perm\.dat.*ky of cell \(i, j, k\) = \(1, 3, 2\) is -2\.0"
    ):
        read_grid(path, shape=(4, 3, 2))


def test_spe_nan_value(tmp_path):
    blocks = np.ones((3, 24))
    blocks[2, 0] = np.nan
    path = tmp_path / "perm.dat"
    path.write_text(" ".join(str(v) for v in blocks.ravel()))
    with pytest.raises(ValueError, match=r"kz of cell \(i, j, k\) = \(1, 1, 1\) is nan"):
        read_grid(path, shape=(4, 3, 2))


# -- Eclipse decks ---------------------------------------------------------------------------------

SHAPE = (4, 3, 2)
N = 24


def _values(seed):
    return np.round(10.0 ** np.random.default_rng(seed).uniform(-2, 3, size=N), 6)


def _fmt(values, per_line=5):
    vals = [repr(float(v)) for v in values]
    return "\n".join(" ".join(vals[i : i + per_line]) for i in range(0, len(vals), per_line))


def _deck(tmp_path, body, name="deck.data"):
    path = tmp_path / name
    path.write_text(body)
    return path


def test_eclipse_full_deck(tmp_path):
    kx = _values(2)
    kz = _values(3)
    (tmp_path / "inc").mkdir()
    (tmp_path / "inc" / "permx.inc").write_text(f"-- permx include\nPERMX\n{_fmt(kx)} /\n")
    body = f"""-- a small test deck
RUNSPEC
DIMENS
 4 3 2 /
GRID
DXV
 4*25.0 /  -- repeated
DYV
 30 30 30 /
DZ
 24*2.5
/
TOPS
 12*1000.0 /
INCLUDE
 'inc/permx.inc' /
COPY
 PERMX PERMY /
/
SATNUM
 24*1 /
PERMZ
{_fmt(kz * 10.0)}/
MULTIPLY
 PERMZ 0.1 /
/
EDIT
END
PERMX
 this is never read
"""
    path = _deck(tmp_path, body)
    with pytest.warns(AnisphWarning, match=r"deck\.data: skipped keywords SATNUM \(line 20\)"):
        grid = read_grid(path)
    assert grid.shape == SHAPE
    assert grid.cell_size == (25.0, 30.0, 2.5)
    assert grid.origin == (0.0, 0.0, 1000.0)
    assert grid.name == "deck.data"
    assert np.array_equal(grid.permeability[:, 0], kx)
    assert np.array_equal(grid.permeability[:, 1], kx)
    assert np.allclose(grid.permeability[:, 2], kz, rtol=1e-14)


def test_eclipse_specgrid_gzip_and_cell_size_argument(tmp_path):
    k = _values(4)
    body = f"SPECGRID\n 4 3 2 1 F /\nPERMX\n{_fmt(k)} /\nPERMY\n{_fmt(k)} /\nPERMZ\n{_fmt(k)} /\n"
    path = tmp_path / "deck.grdecl.gz"
    path.write_bytes(gzip.compress(body.encode()))
    grid = read_grid(path, shape=SHAPE, cell_size=(1.0, 2.0, 3.0))
    assert grid.cell_size == (1.0, 2.0, 3.0)
    assert grid.origin == (0.0, 0.0, 0.0)
    assert np.array_equal(grid.permeability, np.stack([k, k, k], axis=1))


def test_eclipse_equals_spe(tmp_path):
    blocks = _spe_values(SHAPE, seed=5)
    spe = tmp_path / "perm.dat"
    spe.write_text(_fmt(blocks.ravel(), 6))
    deck = _deck(
        tmp_path,
        "DIMENS\n4 3 2 /\nDX\n24*20 /\nDY\n24*10 /\nDZ\n24*2 /\n"
        + "".join(f"PERM{a}\n{_fmt(blocks[i])}\n/\n" for i, a in enumerate("XYZ")),
    )
    a = read_grid(spe, shape=SHAPE)
    b = read_grid(deck)
    assert a.shape == b.shape and a.cell_size == b.cell_size and a.origin == b.origin
    assert np.array_equal(a.permeability, b.permeability)


def test_eclipse_big_array_is_fast(tmp_path):
    import time

    nx, ny, nz = 100, 100, 100
    k = np.random.default_rng(0).uniform(1, 100, size=nx * ny * nz)
    text = _fmt(k, 8)
    body = f"DIMENS\n{nx} {ny} {nz} /\nDX\n1000000*1 /\nDY\n1000000*1 /\nDZ\n1000000*1 /\n"
    body += f"PERMX\n{text}\n/\nCOPY\nPERMX PERMY /\nPERMX PERMZ /\n/\n"
    path = _deck(tmp_path, body)
    start = time.perf_counter()
    grid = read_grid(path)
    assert time.perf_counter() - start < 10.0
    assert np.array_equal(grid.permeability[:, 2], k)


# -- malformed decks ---------------------------------------------------------------------------

GOOD_HEAD = "DIMENS\n4 3 2 /\nDX\n24*1 /\nDY\n24*1 /\nDZ\n24*1 /\n"  # lines 1-8
PERMS = "PERMX\n24*1 /\nPERMY\n24*1 /\nPERMZ\n24*1 /\n"  # lines 9-14


def _raises(tmp_path, body, pattern, **kwargs):
    path = _deck(tmp_path, body, "bad.data")
    with pytest.raises(ValueError, match=r"bad\.data.*" + pattern):
        read_grid(path, **kwargs)


def test_bad_permx_count(tmp_path):
    _raises(
        tmp_path, GOOD_HEAD + "PERMX\n23*1 /\n", r"PERMX \(line 9\).*found 23 values, expected 24"
    )


def test_bad_negative_permy(tmp_path):
    _raises(
        tmp_path,
        GOOD_HEAD + "PERMX\n24*1 /\nPERMY\n5*1 -3.0 18*1 /\n",
        r"PERMY \(line 11\).*-3\.0 of cell \(i, j, k\) = \(2, 2, 1\)",
    )


@pytest.mark.parametrize("bad", ["nan", "inf"])
def test_bad_non_finite_permz(tmp_path, bad):
    _raises(
        tmp_path,
        GOOD_HEAD + f"PERMX\n24*1 /\nPERMY\n24*1 /\nPERMZ\n23*1\n{bad} /\n",
        r"PERMZ \(line 13\).*(nan|inf).*must be finite",
    )


@pytest.mark.parametrize("token", ["1.0e", "abc", "1.5.2"])
def test_bad_number_token(tmp_path, token):
    _raises(
        tmp_path,
        GOOD_HEAD + f"PERMX\n10*1\n1 {token} 2\n11*1 /\n",
        rf"PERMX \(line 9\): bad number '{re.escape(token)}' on line 11",
    )


def test_bad_number_token_with_repeats(tmp_path):
    _raises(
        tmp_path,
        GOOD_HEAD + "PERMX\n22*1\nabc 1 /\n",
        r"PERMX \(line 9\): bad number 'abc' on line 11",
    )


def test_unterminated_data(tmp_path):
    _raises(tmp_path, GOOD_HEAD + "PERMX\n24*1\n", r"PERMX \(line 9\).*not terminated by '/'.*end")


def test_unterminated_before_next_keyword(tmp_path):
    _raises(
        tmp_path,
        GOOD_HEAD + "PERMX\n24*1\nPERMY\n24*1 /\n",
        r"PERMX \(line 9\).*not terminated by '/' before keyword PERMY \(line 11\)",
    )


@pytest.mark.parametrize("dims", ["4 3", "4 0 2", "4 3 2 5", "4 -3 2"])
def test_bad_dimens(tmp_path, dims):
    _raises(
        tmp_path, f"RUNSPEC\nDIMENS\n{dims} /\n", r"DIMENS \(line 2\).*(positive integers|positive)"
    )


def test_missing_dimens(tmp_path):
    _raises(tmp_path, "GRID\nPERMX\n24*1 /\n", r"PERMX \(line 2\).*before DIMENS or SPECGRID")
    _raises(tmp_path, "GRID\nEDIT\n", r"no DIMENS or SPECGRID")


@pytest.mark.parametrize("token", ["0*5", "3*", "x*2", "2.5*1"])
def test_bad_repeat(tmp_path, token):
    _raises(
        tmp_path,
        GOOD_HEAD + f"PERMX\n20*1\n1 1 1 {token} /\n",
        rf"PERMX \(line 9\): bad repeat '{re.escape(token)}' on line 11",
    )


def test_missing_include(tmp_path):
    _raises(
        tmp_path,
        GOOD_HEAD + "INCLUDE\n 'nowhere.inc' /\n",
        r"INCLUDE \(line 9\).*nowhere\.inc.*not found",
    )


def test_include_cycle(tmp_path):
    (tmp_path / "a.inc").write_text("INCLUDE\n'bad.data' /\n")
    with pytest.raises(ValueError, match=r"a\.inc: INCLUDE \(line 1\): include cycle: bad\.data"):
        read_grid(_deck(tmp_path, GOOD_HEAD + "INCLUDE\n'a.inc' /\n", "bad.data"))


def test_non_uniform_dx_is_a_corner_point_grid(tmp_path):
    body = "DIMENS\n4 3 2 /\nDXV\n10 10 20 10 /\nDY\n24*1 /\nDZ\n24*1 /\n" + PERMS
    grid = read_grid(_deck(tmp_path, body))
    assert isinstance(grid, CornerPointGrid) and grid.n_active == N
    # Cell centres along x: 5, 15, 30, 45 (the cumulated sizes' midpoints).
    np.testing.assert_allclose(grid.centres[:4, 0], [5.0, 15.0, 30.0, 45.0], rtol=1e-14)
    np.testing.assert_allclose(grid.volumes[:4], [10.0, 10.0, 20.0, 10.0], rtol=1e-13)


def test_missing_dx(tmp_path):
    _raises(tmp_path, "DIMENS\n4 3 2 /\n" + PERMS, r"DX \(or DXV\) missing and no cell_size")


def test_missing_permz(tmp_path):
    _raises(tmp_path, GOOD_HEAD + "PERMX\n24*1 /\nPERMY\n24*1 /\n", r"PERMZ missing")


def test_actnum_zeros_give_inactive_cells(tmp_path):
    grid = read_grid(_deck(tmp_path, GOOD_HEAD + "ACTNUM\n5*1 0 18*1 /\n" + PERMS))
    assert isinstance(grid, CornerPointGrid) and grid.n_active == N - 1
    assert not grid.active[1 + 4 * 1] and grid.active.sum() == N - 1  # cell (2, 2, 1)
    assert grid.info["actnum_inactive"] == 1


def test_actnum_ones_accepted(tmp_path):
    grid = read_grid(_deck(tmp_path, GOOD_HEAD + "ACTNUM\n24*1 /\n" + PERMS))
    assert isinstance(grid, CartesianGrid) and grid.shape == SHAPE


def test_shape_disagrees_with_dimens(tmp_path):
    _raises(
        tmp_path,
        GOOD_HEAD + PERMS,
        r"shape=\(4, 3, 3\) disagrees with .*DIMENS \(line 1\)",
        shape=(4, 3, 3),
    )


def test_copy_with_box(tmp_path):
    body = (
        GOOD_HEAD
        + "PERMX\n24*1 /\nPERMY\n24*2 /\nPERMZ\n24*3 /\nCOPY\nPERMX PERMY 1 2 1 3 1 2 /\n/\n"
    )
    grid = read_grid(_deck(tmp_path, body))
    # PERMY is PERMX's 1 in the cells i = 1, 2 of every row, else its own 2.
    want = np.tile([1.0, 1.0, 2.0, 2.0], 6)
    np.testing.assert_array_equal(grid.permeability[:, 1], want)
    np.testing.assert_array_equal(grid.permeability[:, 0], 1.0)


def test_copy_with_full_box_accepted(tmp_path):
    body = GOOD_HEAD + "PERMX\n24*3 /\nCOPY\nPERMX PERMY 1 4 1 3 1 2 /\nPERMX PERMZ 6* /\n/\n"
    grid = read_grid(_deck(tmp_path, body))
    assert np.array_equal(grid.permeability, np.full((N, 3), 3.0))


def test_tops_varies_is_a_corner_point_grid(tmp_path):
    grid = read_grid(_deck(tmp_path, GOOD_HEAD + "TOPS\n11*100 101 /\n" + PERMS))
    assert isinstance(grid, CornerPointGrid)
    # Cell (4, 3, 1) starts at 101, the others of the top layer at 100; DZ = 1.
    np.testing.assert_allclose(grid.centres[:12, 2], [100.5] * 11 + [101.5], rtol=1e-14)
    np.testing.assert_allclose(grid.centres[12:, 2], [101.5] * 11 + [102.5], rtol=1e-14)


def test_unsupported_keyword(tmp_path):
    _raises(
        tmp_path,
        GOOD_HEAD + "OPERATE\n PERMX 1 4 1 3 1 2 'MULTX' PERMX 2 /\n/\n",
        r"OPERATE \(line 9\): OPERATE is not supported",
    )


def test_unknown_keyword_without_data_and_glued_slash(tmp_path):
    body = "NOSIM\nDIMENS\n4 3 2/\nDX\n24*1/\nDY\n24*1/\nDZ\n24*1/\n" + PERMS
    with pytest.warns(AnisphWarning, match=r"skipped keywords EQUIL \(line 16\)"):
        grid = read_grid(_deck(tmp_path, body + "EQUIL\n1000 200 /\n"))
    assert grid.shape == SHAPE
