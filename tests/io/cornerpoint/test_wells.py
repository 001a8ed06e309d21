"""Peaceman's well indices: hand-computed cells (isotropic, anisotropic, X/Y/Z directions, NTG,
skin, deck CF and Kh), Eclipse's cell extents, OPM's connection factors of SPE9, the errors."""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest

from anisph.cases.deck import DECKS
from anisph.core.exceptions import AnisphWarning
from anisph.io.cornerpoint.grid import DARCY
from anisph.io.cornerpoint.wells import cell_dimensions, peaceman_index

from .handmade import box_record, make_well

SPE9_CP = DECKS["spe9"]
EXACT_FIELD = 9.869233e-16 * 0.3048 * 6894.757293168 / 1e-3 / 0.158987294928 * 86400.0


def one_cell(size, perm, ntg=None, **well):
    grid = box_record((1, 1, 1), size, perm, ntg=ntg)
    return grid, make_well("W", "producer", [0], [(1, 1, 1)], **well)


def test_square_isotropic_cell_uses_0198_dx():
    # r_o = 0.28 sqrt(2 dx^2) / 2 = 0.1980 dx = 19.80 for dx = dy = 100; Kh = 50 * 10.
    grid, well = one_cell((100.0, 100.0, 10.0), 50.0, diameter=0.5)
    r_o = 0.28 / math.sqrt(2.0) * 100.0
    expected = 2 * math.pi * 50.0 * 10.0 / math.log(r_o / 0.25)
    assert peaceman_index(grid, well, darcy=False) == pytest.approx([expected], rel=1e-14)
    assert peaceman_index(grid, well) == pytest.approx([expected * DARCY["FIELD"]], rel=1e-14)


def test_anisotropic_cell_radius_by_hand():
    # kx = 4 ky, dx = 2 dy: sqrt(ky/kx) dx^2 + sqrt(kx/ky) dy^2 = 2 dy^2 + 2 dy^2, so
    # r_o = 0.28 * 2 dy / (4^(-1/4) + 4^(1/4)) = 0.28 * 2 dy / (3 / sqrt 2) = 0.2640 dy;
    # Kh = sqrt(kx ky) dz = 2 ky dz.
    dy, ky, dz = 10.0, 3.0, 2.0
    grid, well = one_cell((2 * dy, dy, dz), [4 * ky, ky, 1.0], diameter=0.3, skin=1.5)
    r_o = 0.28 * 2 * dy * math.sqrt(2.0) / 3.0
    expected = 2 * math.pi * 2 * ky * dz / (math.log(r_o / 0.15) + 1.5)
    assert peaceman_index(grid, well, darcy=False) == pytest.approx([expected], rel=1e-14)


@pytest.mark.parametrize(
    "direction, across, along",
    # X: permeabilities (ky, kz) across (dy, dz), length dx; Y: (kz, kx) across (dz, dx), dy.
    [("X", ((2.0, 8.0), (4.0, 6.0)), 30.0), ("Y", ((8.0, 0.5), (6.0, 30.0)), 4.0)],
)
def test_horizontal_directions_permute(direction, across, along):
    (k1, k2), (d1, d2) = across
    grid, well = one_cell((30.0, 4.0, 6.0), [0.5, 2.0, 8.0], diameter=0.2, direction=direction)
    r_o = (
        0.28
        * math.sqrt(math.sqrt(k2 / k1) * d1**2 + math.sqrt(k1 / k2) * d2**2)
        / ((k2 / k1) ** 0.25 + (k1 / k2) ** 0.25)
    )
    expected = 2 * math.pi * math.sqrt(k1 * k2) * along / math.log(r_o / 0.1)
    assert peaceman_index(grid, well, darcy=False) == pytest.approx([expected], rel=1e-14)


def test_ntg_scales_the_vertical_extent():
    # Z: Kh = k NTG dz, r_o unchanged (dx, dy); X: r_o from (dy, NTG dz) = (10, 10), i.e.
    # 0.198 * 10, Kh = k dx.
    size, k, ntg = (40.0, 10.0, 20.0), 7.0, 0.5
    grid, z_well = one_cell(size, k, ntg=ntg, diameter=0.5)
    r_z = 0.28 * math.sqrt(40.0**2 + 10.0**2) / 2
    assert peaceman_index(grid, z_well, darcy=False)[0] == pytest.approx(
        2 * math.pi * k * ntg * 20.0 / math.log(r_z / 0.25), rel=1e-14
    )
    _, x_well = one_cell(size, k, ntg=ntg, diameter=0.5, direction="X")
    r_x = 0.28 / math.sqrt(2.0) * 10.0
    assert peaceman_index(grid, x_well, darcy=False)[0] == pytest.approx(
        2 * math.pi * k * 40.0 / math.log(r_x / 0.25), rel=1e-14
    )


def test_deck_cf_and_kh():
    # Two connections in a 2-cell column: the first with CF given (deck units, Darcy's constant
    # included), the second with Kh given (replaces k h in Peaceman's formula).
    grid = box_record((1, 1, 2), (100.0, 100.0, 10.0), 50.0)
    well = make_well(
        "W", "injector", [0, 1], [(1, 1, 1), (1, 1, 2)], diameter=0.5,
        cf=[3.5, np.nan], kh=[np.nan, 123.0],
    )  # fmt: skip
    r_o = 0.28 / math.sqrt(2.0) * 100.0
    peaceman = 2 * math.pi * 123.0 / math.log(r_o / 0.25)
    wi = peaceman_index(grid, well)
    assert wi == pytest.approx([3.5, peaceman * DARCY["FIELD"]], rel=1e-14)
    wi = peaceman_index(grid, well, darcy=False)
    assert wi == pytest.approx([3.5 / DARCY["FIELD"], peaceman], rel=1e-14)


def test_cell_dimensions_of_leaning_and_dipping_cells():
    # Leaning pillars (x = i dx + s z) move the I faces' centres together: dx stays dx. A layer
    # dipping along x (depth + t x) keeps the horizontal dx and the vertical thickness dz.
    grid = box_record((2, 1, 1), (3.0, 2.0, 5.0), 1.0, shear=0.4)
    np.testing.assert_allclose(cell_dimensions(grid), [[3.0, 2.0, 5.0]] * 2, rtol=1e-14)
    flat = box_record((2, 1, 1), (3.0, 2.0, 5.0), 1.0)
    corners = flat.corners.copy()
    corners[..., 2] += 0.3 * corners[..., 0]
    dipping = dataclasses.replace(flat, corners=corners)
    np.testing.assert_allclose(cell_dimensions(dipping, np.array([1])), [[3.0, 2.0, 5.0]])


def test_errors():
    grid, well = one_cell((100.0, 100.0, 10.0), 50.0)
    with pytest.raises(TypeError, match="grid must be a CornerPointGrid"):
        peaceman_index(None, well)
    with pytest.raises(TypeError, match="well must be a Well"):
        peaceman_index(grid, "W")
    with pytest.raises(TypeError, match="darcy"):
        peaceman_index(grid, well, darcy="yes")
    with pytest.raises(ValueError, match="cells"):
        cell_dimensions(grid, np.array([1]))
    cases = [
        (dict(cells=np.array([1])), "active cell indices"),
        (dict(cf=np.array([1.0, 2.0])), "cf has shape"),
        (dict(direction=np.array(["W"])), "direction must be 'X', 'Y' or 'Z'"),
        (dict(cf=np.array([0.0])), "cf must be positive"),
        (dict(kh=np.array([-1.0])), "kh must be positive"),
        (dict(skin=np.array([np.inf])), "skin must be finite"),
        (dict(diameter=np.array([np.nan])), r"connection 0 \(cell \(1, 1, 1\)\): diameter"),
        (dict(diameter=np.array([50.0])), "wellbore radius 25 is not below Peaceman's radius"),
        (dict(skin=np.array([-6.0])), r"ln\(r_o / r_w\) \+ skin must be positive"),
    ]
    for change, message in cases:
        with pytest.raises(ValueError, match=message):
            peaceman_index(grid, dataclasses.replace(well, **change))
    closed = dataclasses.replace(grid, permeability=np.array([[0.0, 1.0, 1.0]]))
    with pytest.raises(ValueError, match="permeability must be positive"):
        peaceman_index(closed, well)
    # A CF given needs no cell properties at all.
    assert peaceman_index(closed, dataclasses.replace(well, cf=np.array([2.0]))) == [2.0]


def test_spe9_defaulted_cf_agrees_with_opm():
    # SPE9's COMPDAT gives the 1 ft diameter and defaults CF: OPM computes it with the same
    # formula and extents; with the exact Darcy constant the two agree to rounding.
    import anisph

    schedule = pytest.importorskip("opm.io.schedule")
    from opm.io.ecl_state import EclipseState
    from opm.io.parser import Parser

    if not SPE9_CP.exists():
        pytest.skip(f"{SPE9_CP} is not here")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", AnisphWarning)  # the deck's keywords outside the grid
        grid = anisph.read_grid(SPE9_CP)
    deck = Parser().parse(str(SPE9_CP))
    opm_schedule = schedule.Schedule(deck, EclipseState(deck))
    si = 1e-3 * 0.158987294928 / 86400.0 / 6894.757293168  # m^3 of 1 cP rb/day/psi
    assert len(grid.wells) == 26
    for name, well in grid.wells.items():
        ref = {c.pos: c.cf / si for c in opm_schedule.get_well(name, 0).connections()}
        wi = peaceman_index(grid, well, darcy=False) * EXACT_FIELD
        opm = [ref[tuple(int(v) - 1 for v in ijk)] for ijk in well.ijk]
        np.testing.assert_allclose(wi, opm, rtol=1e-7)
