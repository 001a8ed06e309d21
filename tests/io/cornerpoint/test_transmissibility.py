"""Eclipse's two-point transmissibilities: hand-computed boxes (Cartesian, inclined pillars, NTG,
multipliers), the cell-centre convention, OPM Flow's TRANX/Y/Z of SPE9, the error paths."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from anisph.cases.deck import DECKS
from anisph.core.exceptions import AnisphWarning
from anisph.io.cornerpoint import transmissibility as tr
from anisph.io.cornerpoint.grid import DARCY
from anisph.io.cornerpoint.transmissibility import (
    cell_centres,
    half_transmissibilities,
    transmissibilities,
)

from .handmade import box_record

SPE9_CP = DECKS["spe9"]

# Darcy's constant of FIELD units from the exact conversions (mD ft psi / cP -> rb/day), computed
# here independently of DARCY; Eclipse's rounded 0.001127 differs from it by 1e-4.
EXACT_FIELD = 9.869233e-16 * 0.3048 * 6894.757293168 / 1e-3 / 0.158987294928 * 86400.0


def _pick(grid, direction):
    c = grid.connections
    return c.direction == direction


def test_cartesian_box_harmonic_mean_by_hand():
    # Two cells along x, dx = 2, dy = 3, dz = 0.5, kx = 10 and 40:
    # halves k A / (dx / 2) = 10 * 1.5 / 1 = 15 and 60, T = 15 * 60 / 75 = 12 (mD ft).
    perm = np.array([[10.0, 1.0, 1.0], [40.0, 2.0, 3.0]])
    grid = box_record((2, 1, 1), (2.0, 3.0, 0.5), perm)
    np.testing.assert_allclose(half_transmissibilities(grid), [[15.0, 60.0]], rtol=1e-14)
    np.testing.assert_allclose(transmissibilities(grid, darcy=False), [12.0], rtol=1e-14)
    np.testing.assert_allclose(transmissibilities(grid), [12.0 * DARCY["FIELD"]], rtol=1e-14)
    metric = dataclasses.replace(grid, units="METRIC")
    np.testing.assert_allclose(transmissibilities(metric), [12.0 * DARCY["METRIC"]], rtol=1e-14)


def test_each_direction_uses_its_permeability_and_ntg_only_laterally():
    # One column of 2 x 2 x 2 cells of size (1, 2, 4), k = (3, 5, 7), NTG 0.5:
    # I face: 2 * 3 * 0.5 * (2 * 4) / 1 / 2 (two halves in series) = 12
    # J face: 2 * 5 * 0.5 * (1 * 4) / 2 / 2 = 5
    # K face: 2 * 7 * (1 * 2) / 4 / 2 = 3.5 (no NTG)
    grid = box_record((2, 2, 2), (1.0, 2.0, 4.0), [3.0, 5.0, 7.0], ntg=0.5)
    t = transmissibilities(grid, darcy=False)
    for axis, value in enumerate((12.0, 5.0, 3.5)):
        np.testing.assert_allclose(t[_pick(grid, axis)], value, rtol=1e-14)


def test_inclined_pillars_by_hand():
    # Pillars x = i dx + s z: the I faces are the planes through the pillars, area vector
    # dy dz (1, 0, -s), the vector to their centre (dx / 2, 0, 0): A . D / |D|^2 = 2 dy dz / dx,
    # as on the Cartesian box. The K faces keep A = dx dy (0, 0, 1) while their centre moves to
    # (s dz / 2, 0, dz / 2): A . D / |D|^2 = 2 dx dy / (dz (1 + s^2)).
    s, dx, dy, dz, k = 0.75, 2.0, 1.5, 3.0, 4.0
    grid = box_record((2, 1, 2), (dx, dy, dz), k, shear=s)
    half = half_transmissibilities(grid)
    np.testing.assert_allclose(half[_pick(grid, 0)], k * 2 * dy * dz / dx, rtol=1e-13)
    vertical = half[_pick(grid, 2)]
    np.testing.assert_allclose(vertical, k * 2 * dx * dy / (dz * (1 + s * s)), rtol=1e-13)


def test_multiplier_and_zero_permeability():
    # Multipliers scale the connection; a cell of zero permeability closes its faces (T = 0,
    # not NaN: 0 / 0 of the harmonic sum).
    grid = box_record((3, 1, 1), (1.0, 1.0, 1.0), 2.0, multiplier=[0.25, 1.0])
    np.testing.assert_allclose(transmissibilities(grid, darcy=False), [0.5, 2.0], rtol=1e-14)
    perm = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    closed = box_record((3, 1, 1), (1.0, 1.0, 1.0), perm)
    np.testing.assert_array_equal(transmissibilities(closed), [0.0, 0.0])


def test_the_cell_centre_is_the_mean_of_the_corners(monkeypatch):
    # A record whose centroids are deliberately off the corners' mean: the default measures
    # from the mean (Eclipse's and OPM's cell centre), "centroid" from grid.centres.
    grid = box_record((2, 1, 1), (2.0, 1.0, 1.0), 1.0)
    shifted = dataclasses.replace(grid, centres=grid.centres + [0.5, 0.0, 0.0])
    assert tr.CELL_CENTRE == "corners"
    np.testing.assert_array_equal(cell_centres(shifted), grid.corners.mean(axis=1))
    np.testing.assert_allclose(half_transmissibilities(shifted), [[1.0, 1.0]], rtol=1e-14)
    monkeypatch.setattr(tr, "CELL_CENTRE", "centroid")
    # Face at x = 2; centroids at 1.5 and 3.5: halves 1 * 1 / 0.5 and 1 / 1.5.
    np.testing.assert_allclose(half_transmissibilities(shifted), [[2.0, 1 / 1.5]], rtol=1e-14)
    monkeypatch.setattr(tr, "CELL_CENTRE", "middle")
    with pytest.raises(ValueError, match="CELL_CENTRE"):
        cell_centres(grid)


def test_errors():
    grid = box_record((2, 1, 1), (1.0, 1.0, 1.0), 1.0)
    with pytest.raises(TypeError, match="grid must be a CornerPointGrid"):
        transmissibilities("grid")
    with pytest.raises(TypeError, match="darcy"):
        transmissibilities(grid, darcy=1)
    conn = grid.connections
    bad_direction = dataclasses.replace(conn, direction=np.array([3], dtype=np.int8))
    with pytest.raises(ValueError, match="direction"):
        half_transmissibilities(dataclasses.replace(grid, connections=bad_direction))
    centre = grid.corners[0].mean(axis=0)[None]
    collapsed = dataclasses.replace(conn, centre_a=centre)
    with pytest.raises(ValueError, match="connection 0: the face centre coincides"):
        half_transmissibilities(dataclasses.replace(grid, connections=collapsed))


# -- SPE9 against OPM Flow ---------------------------------------------------------------------

# TRANX, TRANY, TRANZ of OPM Flow 2026.4's INIT file for SPE9_CP.DATA (float32), by the minus
# cell's 1-based (i, j, k).
OPM_TRAN = {
    0: {
        (1, 1, 1): 1.6546198,
        (2, 1, 1): 5.1830125,
        (22, 20, 7): 0.7208049893379211,
        (4, 3, 5): 0.06882400810718536,
        (16, 19, 6): 4.101400375366211,
        (13, 20, 7): 0.1470411717891693,
        (15, 22, 2): 1.3405210971832275,
        (7, 9, 7): 0.09313791245222092,
    },
    1: {
        (1, 1, 1): 1.2141718,
        (16, 5, 8): 0.00484050577506423,
        (18, 21, 7): 0.26238754391670227,
        (20, 4, 6): 0.3544473648071289,
        (22, 2, 11): 0.06681150943040848,
        (11, 17, 5): 0.09727796912193298,
        (12, 19, 13): 0.1998014748096466,
    },
    2: {
        (1, 1, 1): 1.7814596,
        (13, 12, 3): 1.401618242263794,
        (13, 12, 6): 2.159252882003784,
        (14, 4, 10): 0.18163228034973145,
        (17, 15, 2): 5.743030548095703,
        (21, 10, 9): 0.2466045767068863,
        (10, 24, 6): 1.4883092641830444,
    },
}


@pytest.fixture(scope="module")
def spe9():
    import anisph

    if not SPE9_CP.exists():
        pytest.skip(f"{SPE9_CP} is not here")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", AnisphWarning)  # the deck's keywords outside the grid
        return anisph.read_grid(SPE9_CP)


def test_spe9_agrees_with_opm_flow(spe9):
    # With Darcy's constant from the exact unit conversions (DARCY's) the halves-and-harmonic-sum
    # formula reproduces OPM's float32 values to their precision; with Eclipse's rounded 0.001127
    # only to 1e-4.
    t = transmissibilities(spe9, darcy=False)
    c = spe9.connections
    nx, ny, _ = spe9.shape
    g = spe9.global_index
    for axis, values in OPM_TRAN.items():
        step = (1, nx, nx * ny)[axis]
        for (i, j, k), ref in values.items():
            cell = (i - 1) + nx * (j - 1) + nx * ny * (k - 1)
            f = np.flatnonzero((g[c.a] == cell) & (g[c.b] == cell + step) & (c.direction == axis))
            assert f.size == 1
            assert t[f[0]] * EXACT_FIELD == pytest.approx(ref, rel=1e-6)
            assert t[f[0]] * DARCY["FIELD"] == pytest.approx(ref, rel=1e-6)
            assert t[f[0]] * 0.001127 != pytest.approx(ref, rel=5e-5)
