"""voronoi on a grid's own cells: the grid's two-point fluxes (TPFA) exactly."""

from __future__ import annotations

import numpy as np
import pytest

import anisph
from anisph.core.cells import CellFaces
from anisph.io.grids import CartesianGrid
from anisph.reference import tpfa


def box_cells(shape, h, perm):
    """The cloud of a Cartesian grid carrying its faces, built by hand: cell centres, volumes,
    and for each axis the faces between neighbours (area vector along the axis, D = h_a / 2)."""
    shape = tuple(shape)
    h = np.asarray(h, dtype=float)
    idx = np.stack(
        [g.ravel(order="F") for g in np.meshgrid(*[np.arange(s) for s in shape], indexing="ij")],
        axis=1,
    )
    centres = (idx + 0.5) * h
    number = np.arange(len(idx)).reshape(shape, order="F")
    a, b, area, da, db = [], [], [], [], []
    for ax in range(len(shape)):
        lo = [slice(None)] * len(shape)
        hi = [slice(None)] * len(shape)
        lo[ax] = slice(0, -1)
        hi[ax] = slice(1, None)
        fa = number[tuple(lo)].ravel()
        fb = number[tuple(hi)].ravel()
        e = np.zeros(len(shape))
        e[ax] = 1.0
        a.append(fa)
        b.append(fb)
        area.append(np.tile(e * np.prod(h) / h[ax], (len(fa), 1)))
        da.append(np.tile(e * h[ax] / 2, (len(fa), 1)))
        db.append(np.tile(-e * h[ax] / 2, (len(fa), 1)))
    faces = CellFaces(
        np.concatenate(a),
        np.concatenate(b),
        np.concatenate(area),
        np.concatenate(da),
        np.concatenate(db),
        1.0,
    )
    tensors = np.einsum("na,ab->nab", perm, np.eye(len(shape)))
    cloud = anisph.ParticleCloud(
        centres,
        volumes=np.full(len(idx), np.prod(h)),
        cells=faces,
        fields={"permeability": tensors},
    )
    return cloud, tensors


@pytest.mark.parametrize("shape", [(7, 5), (4, 3, 5)])
def test_voronoi_on_grid_cells_is_tpfa(shape):
    rng = np.random.default_rng(3)
    d = len(shape)
    h = (3.0, 1.0, 0.5)[:d]
    perm = np.exp(rng.normal(0, 2, size=(int(np.prod(shape)), d)))
    cloud, tensors = box_cells(shape, h, perm)
    grid = CartesianGrid(shape, h, perm)
    inj, prod = (1,) * d, tuple(shape)
    ref = tpfa(grid, wells={inj: 1.0, prod: 0.0})
    wells = np.zeros(cloud.n, dtype=bool)
    ci, cp = grid.cell(*inj), grid.cell(*prod)
    wells[[ci, cp]] = True
    problem = anisph.Problem(
        cloud,
        tensors,
        dirichlet=np.where(np.arange(cloud.n) == ci, 1.0, 0.0),
        dirichlet_on=wells,
    )
    sol = anisph.solve(problem, scheme="voronoi", tol=1e-12)
    assert sol.info["voronoi"]["cells"] == "grid"
    np.testing.assert_allclose(sol.pressure, ref.pressure.ravel(order="F"), atol=1e-9)
    rate = sol.boundary_flux(np.arange(cloud.n) == cp)
    assert rate == pytest.approx(ref.well_rates[prod], rel=1e-8)


def test_auto_takes_the_grid_cells():
    cloud, tensors = box_cells((5, 4), (1.0, 1.0), np.exp(np.linspace(0, 5, 20))[:, None] * [1, 2])
    sel = np.zeros(cloud.n, dtype=bool)
    sel[[0, cloud.n - 1]] = True
    problem = anisph.Problem(cloud, tensors, dirichlet=np.arange(cloud.n) == 0, dirichlet_on=sel)
    sol = anisph.solve(problem)
    assert sol.scheme == "voronoi"
    assert sol.info["voronoi"]["cells"] == "grid"


def test_peaceman_wells_in_the_balance():
    """One Peaceman producer in a grid held at p = 1 at one cell: its rate is WI (p_bh - p_c)
    and the held cell's reaction balances it."""
    cloud, tensors = box_cells((6, 6), (1.0, 1.0), np.ones((36, 2)))
    held = np.zeros(cloud.n, dtype=bool)
    held[0] = True
    well = anisph.system.wells.WellCondition("P", [35], 0.0, index=[0.7])
    problem = anisph.Problem(cloud, tensors, dirichlet=1.0, dirichlet_on=held, wells=[well])
    sol = anisph.solve(problem, scheme="voronoi", tol=1e-12)
    rate = sol.well_rates["P"]
    assert rate == pytest.approx(0.7 * (0.0 - sol.pressure[35]), rel=1e-12)
    assert rate < 0
    assert sol.boundary_flux(held) == pytest.approx(rate, rel=1e-8)
    assert sol.boundary_flux(np.arange(36) == 35) == pytest.approx(-rate, rel=1e-8)
