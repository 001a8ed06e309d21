"""A deck's results per cell: write_cells (VTU hexahedra in VTK's order, CSV rows), write_well_rates
and deck_units."""

from __future__ import annotations

import csv
import dataclasses

import meshio
import numpy as np
import pytest
from scipy.spatial import ConvexHull

import anisph
from anisph.io.cells import CELL_FORMATS, cell_table, deck_units, write_cells, write_well_rates
from anisph.io.cornerpoint.grid import DARCY
from anisph.system.wells import WellCondition

from .cornerpoint.handmade import box_record

SHAPE, SIZE = (4, 3, 2), (10.0, 20.0, 5.0)

# The outward faces of a VTK hexahedron: its face (0, 1, 2, 3) has, by the right-hand rule, its
# normal towards the opposite face (4, 5, 6, 7), so outward it is (0, 3, 2, 1).
VTK_FACES = ((0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7))


def signed_volumes(points, hexahedra):
    """Volumes of hexahedra with planar faces by the divergence theorem, V = 1/3 sum_faces
    x_f . A_f, each face split into two triangles in VTK's orientation: positive for cells in
    VTK's order, negative for mirrored ones."""
    p = points[hexahedra]
    total = np.zeros(len(hexahedra))
    for f in VTK_FACES:
        a, b, c, d = (p[:, k] for k in f)
        for u, v, w in ((a, b, c), (a, c, d)):
            total += np.einsum("ij,ij->i", u, np.cross(v, w)) / 6.0
    return total


@pytest.fixture(scope="module")
def solved():
    """A box grid of 24 cells with a heterogeneous permeability, an injector held at 2 in cell
    (1, 1, 1) and a Peaceman producer in (4, 3, 2); its cloud, problem and solution."""
    perm = np.exp(np.random.default_rng(0).normal(0, 1, (24, 3)))
    grid = box_record(SHAPE, SIZE, perm)
    cloud = grid.cloud()
    wells = [WellCondition("INJ", [0], 2.0), WellCondition("PROD", [23], 0.5, [3.0])]
    problem = anisph.Problem(cloud, anisph.TensorField.per_particle(grid.tensors()), wells=wells)
    return grid, anisph.solve(problem, solver="direct")


def test_vtu_hexahedra_in_vtk_order(solved, tmp_path):
    grid, sol = solved
    path = write_cells(sol, grid, tmp_path / "cells.vtu")
    assert path == tmp_path / "cells.vtu"
    mesh = meshio.read(path)
    assert len(mesh.cells) == 1 and mesh.cells[0].type == "hexahedron"
    hexahedra = mesh.cells[0].data
    assert hexahedra.shape == (24, 8)
    volumes = signed_volumes(mesh.points, hexahedra)
    np.testing.assert_allclose(volumes, np.prod(SIZE), rtol=1e-12)
    hull = np.array([ConvexHull(mesh.points[h]).volume for h in hexahedra])
    np.testing.assert_allclose(volumes, hull, rtol=1e-12)
    # Each hexahedron is its cell: the mean of its points is the cell's centre.
    np.testing.assert_allclose(mesh.points[hexahedra].mean(axis=1), grid.centres, atol=1e-12)
    data = mesh.cell_data
    assert set(data) == {"pressure", "flux", "permeability", "porosity", "ijk", "volume"}
    np.testing.assert_allclose(data["pressure"][0], sol.pressure, rtol=1e-15)
    np.testing.assert_allclose(data["flux"][0], sol.flux * DARCY["FIELD"], rtol=1e-15)
    np.testing.assert_array_equal(data["permeability"][0], grid.permeability)
    np.testing.assert_array_equal(data["ijk"][0], grid.ijk())
    np.testing.assert_allclose(data["volume"][0], grid.volumes, rtol=1e-15)
    np.testing.assert_array_equal(data["porosity"][0], grid.porosity)


def test_vtu_of_a_sheared_grid_keeps_positive_volumes(tmp_path):
    # Inclined pillars x = i dx + 0.4 z: parallelepipeds of the same volume dx dy dz.
    grid = box_record((2, 2, 2), (3.0, 2.0, 1.0), 1.0, shear=0.4)
    problem = anisph.Problem(grid.cloud(), 1.0, wells=[WellCondition("W", [0], 1.0)])
    path = write_cells(anisph.solve(problem), grid, tmp_path / "sheared.vtu")
    mesh = meshio.read(path)
    np.testing.assert_allclose(signed_volumes(mesh.points, mesh.cells[0].data), 6.0, rtol=1e-12)


def test_csv_rows_columns_and_round_trip(solved, tmp_path):
    grid, sol = solved
    path = write_cells(sol, grid, tmp_path / "cells.CSV")  # the suffix in any case
    with open(path, encoding="utf-8") as f:
        rows = list(csv.reader(f))
    names = [
        "cell", "i", "j", "k", "x", "y", "depth", "volume", "pressure", "flux_x", "flux_y",
        "flux_z", "permx", "permy", "permz", "porosity",
    ]  # fmt: skip
    assert rows[0] == names
    assert len(rows) == 1 + 24
    columns = {name: [row[c] for row in rows[1:]] for c, name in enumerate(names)}
    np.testing.assert_array_equal(np.array(columns["cell"], dtype=int), np.arange(24))
    ijk = np.stack([np.array(columns[k], dtype=int) for k in "ijk"], axis=1)
    np.testing.assert_array_equal(ijk, grid.ijk())
    # Floats are written with repr: they come back exactly.
    values = {name: np.array(columns[name], dtype=float) for name in names[4:]}
    np.testing.assert_array_equal(values["pressure"], sol.pressure)
    np.testing.assert_array_equal(
        np.stack([values["x"], values["y"], values["depth"]], axis=1), grid.centres
    )
    np.testing.assert_array_equal(values["volume"], grid.volumes)
    np.testing.assert_array_equal(values["flux_y"], sol.flux[:, 1] * DARCY["FIELD"])
    np.testing.assert_array_equal(values["permz"], grid.permeability[:, 2])
    np.testing.assert_array_equal(values["porosity"], grid.porosity)


def test_a_sorted_cloud_is_written_in_the_grids_order(solved, tmp_path):
    # The particles of a reordered cloud are mapped back to their cells by the "cell" field.
    grid, sol = solved
    cloud, order = grid.cloud().spatially_sorted()
    assert not np.array_equal(order, np.arange(24))
    cell = cloud.fields["cell"]
    inj, prod = int(np.flatnonzero(cell == 0)[0]), int(np.flatnonzero(cell == 23)[0])
    wells = [WellCondition("INJ", [inj], 2.0), WellCondition("PROD", [prod], 0.5, [3.0])]
    tensors = anisph.TensorField.per_particle(cloud.fields["permeability"])
    shuffled = anisph.solve(anisph.Problem(cloud, tensors, wells=wells), solver="direct")
    table = cell_table(shuffled, grid)
    np.testing.assert_allclose(table["pressure"], sol.pressure, rtol=1e-12, atol=1e-14)
    write_cells(shuffled, grid, tmp_path / "sorted.vtu")
    mesh = meshio.read(tmp_path / "sorted.vtu")
    np.testing.assert_allclose(mesh.cell_data["pressure"][0], sol.pressure, rtol=1e-12)


def test_write_cells_errors(solved, tmp_path):
    grid, sol = solved
    assert CELL_FORMATS == (".vtu", ".csv")
    with pytest.raises(
        ValueError, match=r"path: cells.vtk must end in one of .vtu, .csv, got '.vtk'"
    ):
        write_cells(sol, grid, tmp_path / "cells.vtk")
    with pytest.raises(ValueError, match="got 'no suffix'"):
        write_cells(sol, grid, tmp_path / "cells")
    # A solution on another cloud: no "cell" field, another size, or not one particle per cell.
    lattice = anisph.solve(anisph.Problem(anisph.lattice((5, 5, 5)), 1.0, dirichlet=0.0))
    with pytest.raises(ValueError, match=r"must be on the grid's own cloud .* 24\), got 125"):
        write_cells(lattice, grid, tmp_path / "x.vtu")
    other = box_record((2, 1, 1), (1.0, 1.0, 1.0), 1.0)
    with pytest.raises(ValueError, match=r"one particle per active cell, 2\), got 24 particles"):
        write_cells(sol, other, tmp_path / "x.csv")
    fields = dict(sol.cloud.fields, cell=np.zeros(24, dtype=int))
    twice = sol.cloud.replace(fields=fields)
    problem = anisph.Problem(twice, 1.0, wells=[WellCondition("W", [0], 1.0)])
    with pytest.raises(ValueError, match="the cloud's 'cell' field is not one particle per cell"):
        write_cells(anisph.solve(problem), grid, tmp_path / "x.csv")
    assert not any(tmp_path.glob("x.*"))


# -- well rates and units ----------------------------------------------------------------------


def test_write_well_rates_columns_and_darcy(solved, tmp_path):
    grid, sol = solved
    rates = sol.well_rates
    path = write_well_rates(
        rates,
        tmp_path / "wells.csv",
        grid,
        kinds={"INJ": "injector"},
        pressures={"INJ": 2.0, "PROD": 0.5},
    )
    with open(path, encoding="utf-8") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["well", "kind", "pressure_psi", "rate_solve", "rate (rb/day per cP)"]
    assert [r[0] for r in rows[1:]] == ["INJ", "PROD"]
    assert [r[1] for r in rows[1:]] == ["injector", ""]
    np.testing.assert_array_equal([float(r[2]) for r in rows[1:]], [2.0, 0.5])
    np.testing.assert_array_equal([float(r[3]) for r in rows[1:]], [rates["INJ"], rates["PROD"]])
    np.testing.assert_array_equal(
        [float(r[4]) for r in rows[1:]],
        [rates["INJ"] * DARCY["FIELD"], rates["PROD"] * DARCY["FIELD"]],
    )
    assert rates["INJ"] > 0 and rates["INJ"] + rates["PROD"] == pytest.approx(0, abs=1e-12)
    metric = dataclasses.replace(grid, units="METRIC")
    path = write_well_rates({"W": 2.0}, tmp_path / "metric.csv", metric)
    with open(path, encoding="utf-8") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["well", "kind", "pressure_bar", "rate_solve", "rate (rm3/day per cP)"]
    assert rows[1][:2] == ["W", ""] and rows[1][2] == "nan"
    assert float(rows[1][4]) == 2.0 * DARCY["METRIC"]


def test_deck_units():
    grid = box_record((2, 1, 1), (1.0, 1.0, 1.0), 1.0)
    field = deck_units(grid)
    assert {k: field[k] for k in ("system", "pressure", "length", "permeability")} == {
        "system": "FIELD",
        "pressure": "psi",
        "length": "ft",
        "permeability": "mD",
    }
    assert field["rate"] == "rb/day per cP" and field["flux"] == "rb/day/ft2 per cP"
    assert field["darcy"] == DARCY["FIELD"] and "cP" in field["viscosity"]
    metric = deck_units(dataclasses.replace(grid, units="METRIC"))
    assert (metric["system"], metric["pressure"], metric["length"]) == ("METRIC", "bar", "m")
    assert metric["rate"] == "rm3/day per cP" and metric["flux"] == "rm3/day/m2 per cP"
    assert metric["darcy"] == DARCY["METRIC"]
