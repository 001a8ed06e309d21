"""Cartesian reservoir grids: validation, boxes, refinement and their particle clouds."""

from __future__ import annotations

import numpy as np
import pytest

from anisph import solve
from anisph.core.tensors import TensorField
from anisph.io.grids import (
    CELL,
    FACE_VOLUME,
    SIDES,
    CartesianGrid,
    side_conditions,
    side_mask,
)
from anisph.reference import tpfa
from anisph.system.problem import Problem


def _grid(shape=(4, 3, 2), size=None, seed=0):
    size = (20.0, 10.0, 2.0)[: len(shape)] if size is None else size
    n = int(np.prod(shape))
    perm = np.random.default_rng(seed).uniform(1.0, 100.0, size=(n, len(shape)))
    return CartesianGrid(shape, size, perm), perm


def test_cells_are_ordered_i_fastest_then_j_then_k():
    grid, perm = _grid()
    idx = grid.cell_indices()
    # By hand: position = i + nx (j + ny k).
    assert np.array_equal(idx[:, 0] + 4 * (idx[:, 1] + 3 * idx[:, 2]), np.arange(24))
    assert grid.cell(2, 3, 2) == 1 + 4 * (2 + 3 * 1)
    centres = grid.centres()
    assert np.allclose(centres[grid.cell(2, 3, 2)], [30.0, 25.0, 3.0])
    assert grid.as_array(perm)[1, 2, 1].tolist() == perm[grid.cell(2, 3, 2)].tolist()


def test_select_a_layer_drops_the_axis_and_keeps_the_values():
    grid, perm = _grid()
    layer = grid.select(k=2)
    assert layer.shape == (4, 3) and layer.cell_size == (20.0, 10.0)
    # Layer 2 holds cells 12..23 in the file order; kx, ky only.
    assert np.array_equal(layer.permeability, perm[12:24, :2])
    assert layer.origin == (0.0, 0.0)
    box = grid.select(i=(2, 3), k=(2, 2))
    assert box.shape == (2, 3, 1)
    expected = [perm[i + 4 * (j + 3 * 1)] for j in range(3) for i in (1, 2)]
    assert np.array_equal(box.permeability, np.array(expected))
    assert box.origin == (20.0, 0.0, 2.0)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"k": 3}, "outside 1..2"),
        ({"i": (3, 2)}, "first > last"),
        ({"i": "a"}, "must be an int or a"),
        ({"i": 1, "j": 1, "k": 1}, "at least one axis"),
    ],
)
def test_select_refuses_bad_boxes(kwargs, message):
    grid, _ = _grid()
    with pytest.raises((ValueError, TypeError), match=message):
        grid.select(**kwargs)


def test_refined_then_coarsened_is_the_identity_and_keeps_the_extent():
    grid, perm = _grid(shape=(3, 2))
    fine = grid.refined(4)
    assert fine.shape == (12, 8) and np.allclose(fine.extent, grid.extent)
    assert np.allclose(fine.coarsened_values(fine.permeability, 4), perm, rtol=1e-14, atol=0)
    # The fine cell (5, 1) (0-based) lies in the coarse cell (1, 0).
    assert np.array_equal(fine.as_array(fine.permeability)[5, 1], grid.as_array(perm)[1, 0])


@pytest.mark.parametrize(
    "args, message",
    [
        (((0, 3), (1, 1), np.ones(0)), "positive integers"),
        (((2, 2), (1, -1), np.ones(4)), "cell_size must be positive"),
        (((2, 2), (1, 1), np.ones(5)), "permeability must have shape"),
        (((2, 2), (1, 1), -np.ones(4)), "not positive"),
        (((2, 2), (1, 1), np.array([1, 1, np.nan, 1.0])), "not finite"),
        (((2, 1), (1, 1), np.array([[[1, 2], [0, 1]]] * 2, dtype=float)), "not symmetric"),
        (((2, 1), (1, 1), np.array([[[1, 2], [2, 1]]] * 2, dtype=float)), "positive definite"),
    ],
)
def test_bad_grids_are_refused(args, message):
    with pytest.raises(ValueError, match=message):
        CartesianGrid(*args)


def test_cloud_has_cell_and_face_particles_with_exact_volumes():
    grid, perm = _grid()
    cloud = grid.cloud()
    face = cloud.fields["face"]
    cells = face == CELL
    nx, ny, nz = grid.shape
    assert cells.sum() == 24
    assert (~cells).sum() == 2 * (ny * nz + nx * nz + nx * ny)
    assert np.array_equal(cloud.boundary, ~cells)
    # The volumes partition the box.
    assert cloud.volumes.sum() == pytest.approx(np.prod(grid.extent), rel=1e-12)
    # Face particles lie on their side with the outward normal of that side.
    pts = cloud.points
    for s, name in enumerate(SIDES):
        on = face == s
        axis, high = divmod(s, 2)
        wall = grid.upper[axis] if high else grid.lower[axis]
        assert np.allclose(pts[on, axis], wall), name
        expected = np.zeros(3)
        expected[axis] = 1.0 if high else -1.0
        assert np.allclose(cloud.normals[on], expected), name
        area = np.prod(grid.cell_size) / grid.cell_size[axis]
        assert np.allclose(cloud.fields["area"][on], area)
    # Every particle carries its cell's tensor.
    tensors = cloud.fields["permeability"]
    assert np.allclose(np.diagonal(tensors, axis1=1, axis2=2), perm[cloud.fields["cell"]])
    # Cell particles at the centres, face particles next to their cell in index.
    assert np.allclose(pts[cells], grid.centres())
    assert np.abs(np.diff(cloud.fields["cell"])).max() <= 1


def test_cloud_reference_frame_has_unit_cells():
    grid, _ = _grid()
    cloud = grid.cloud(faces=("x-", "x+"))
    assert np.array_equal(cloud.scale, grid.cell_size)
    ref = cloud.reference()
    assert ref.spacing == pytest.approx(1.0)
    cells = cloud.fields["face"] == CELL
    assert np.allclose(ref.volumes[cells].max(), 1.0)
    assert np.allclose(np.diff(np.unique(ref.points[cells, 0])), 1.0)
    assert np.allclose(np.diff(np.unique(ref.points[cells, 2])), 1.0)
    # An x face of 10 x 2 ft has reference area 1.
    assert np.allclose(ref.fields["area"][~cells], 1.0)
    assert cloud.boundary.sum() == 2 * 3 * 2


def test_jittered_particles_stay_in_their_cells():
    grid, _ = _grid(shape=(6, 5))
    a = 0.3
    cloud = grid.cloud(jitter=a, seed=3)
    cells = cloud.fields["face"] == CELL
    offset = (cloud.points[cells] - grid.centres()) / np.asarray(grid.cell_size)
    assert np.abs(offset).max() <= a
    assert np.abs(offset).max() > 0.2
    again = grid.cloud(jitter=a, seed=3)
    assert np.array_equal(again.points, cloud.points)


@pytest.mark.parametrize(
    "kwargs, message",
    [({"jitter": 0.5}, "jitter must lie"), ({"faces": ("w-",)}, "is not a side")],
)
def test_cloud_refuses_bad_options(kwargs, message):
    grid, _ = _grid()
    with pytest.raises(ValueError, match=message):
        grid.cloud(**kwargs)


@pytest.mark.parametrize("jitter", [0.0, 0.3])
@pytest.mark.parametrize("faces", ["all", ("x-", "x+")])
def test_cloud_rows_in_blocks_are_the_cloud(jitter, faces):
    grid, _ = _grid()
    whole = grid.cloud(jitter=jitter, seed=5, faces=faces)
    cuts = [0, 5, 5, 13, grid.n_cells]
    blocks = [grid.cloud_rows(jitter, 5, faces, start, stop) for start, stop in zip(cuts, cuts[1:])]
    for name, value in (
        ("points", whole.points),
        ("volumes", whole.volumes),
        ("boundary", whole.boundary),
        ("normals", whole.normals),
        *((field, whole.fields[field]) for field in ("cell", "face", "area", "permeability")),
    ):
        np.testing.assert_array_equal(np.concatenate([b[name] for b in blocks]), value)


def test_cloud_rows_refuses_a_bad_range():
    grid, _ = _grid()
    with pytest.raises(ValueError, match="start and stop"):
        grid.cloud_rows(start=3, stop=2)


# -- clouds that carry the grid's cells -----------------------------------------------------------


def _lognormal_grid(shape, size, seed=4):
    n = int(np.prod(shape))
    k = np.exp(np.random.default_rng(seed).normal(0.0, 1.5, size=(n, len(shape))))
    return CartesianGrid(shape, size, k)


def _drop_problem(cloud, source=0.0):
    """p = 1 on x-, 0 on x+, no flow through the other face particles."""
    return Problem(
        cloud,
        mobility=TensorField.per_particle(cloud.fields["permeability"]),
        source=source,
        **side_conditions(cloud, {"x-": 1.0, "x+": 0.0}),
    )


def _by_cell(grid, cloud, values, side=None):
    """Per-particle ``values`` of the cell particles (side None) or of the face particles of
    ``side``, indexed by their cell's position in the grid's order (NaN elsewhere)."""
    face = cloud.fields["face"]
    on = face == (CELL if side is None else SIDES.index(side))
    out = np.full(grid.n_cells, np.nan)
    out[cloud.fields["cell"][on]] = values[on]
    return out


def test_cell_faces_of_two_cells_are_the_hand_computed_transmissibilities():
    # Two 4 x 2 cells along x (V = 8), kx = 3 and 6, ky = 1 and 5. x faces: A = V / h_x = 2,
    # h_x / 2 = 2, halves k A / (h_x / 2) = kx = 3 and 6, the interior face
    # T = 1 / (1/3 + 1/6) = 2, the x- and x+ face particles their cell's half, 3 and 6. y faces:
    # A = 4, h_y / 2 = 1, halves 4 ky = 4 and 20 (one y- and one y+ face particle per cell).
    grid = CartesianGrid((2, 1), (4.0, 2.0), np.array([[3.0, 1.0], [6.0, 5.0]]))
    cloud = grid.cloud(cells=True)
    faces = cloud.cells
    assert cloud.scale is None and faces.n == 1 + 2 + 4
    t = faces.transmissibilities(cloud.fields["permeability"])
    face, cell = cloud.fields["face"], cloud.fields["cell"]
    assert (face[faces.a] == CELL).all()
    got = {
        ("interior" if face[b] == CELL else SIDES[face[b]], int(cell[a])): float(tk)
        for a, b, tk in zip(faces.a, faces.b, t, strict=True)
    }
    expected = {
        ("interior", 0): 2.0,
        ("x-", 0): 3.0,
        ("x+", 1): 6.0,
        ("y-", 0): 4.0,
        ("y+", 0): 4.0,
        ("y-", 1): 20.0,
        ("y+", 1): 20.0,
    }
    assert got.keys() == expected.keys()
    for key, value in expected.items():
        assert got[key] == pytest.approx(value, rel=1e-14), key
    # Outward area vectors of the face particles, D from the cell's centre to the face.
    x_minus = face[faces.b] == SIDES.index("x-")
    np.testing.assert_array_equal(faces.area[x_minus], [[-2.0, 0.0]])
    np.testing.assert_array_equal(faces.da[x_minus], [[-2.0, 0.0]])
    np.testing.assert_array_equal(faces.db[x_minus], [[0.0, 0.0]])


def test_cloud_with_cells_has_the_grid_volumes_and_faces():
    grid, _ = _grid()
    cloud = grid.cloud(cells=True)
    plain = grid.cloud()
    cells = cloud.fields["face"] == CELL
    np.testing.assert_array_equal(cloud.points, plain.points)
    np.testing.assert_array_equal(cloud.boundary, plain.boundary)
    assert cloud.scale is None and cloud.spacing == plain.spacing
    np.testing.assert_allclose(cloud.volumes[cells], 400.0, rtol=1e-15)
    np.testing.assert_allclose(cloud.volumes[~cells], 400.0 * FACE_VOLUME, rtol=1e-15)
    # 4 x 3 x 2 cells: interior faces 3*3*2 + 4*2*2 + 4*3*1 = 46, plus one per face particle.
    assert cloud.cells.n == 46 + (~cells).sum()
    # Without cells the cloud is the one it was (its volumes split the box, its scale the cells).
    assert plain.cells is None and np.array_equal(plain.scale, grid.cell_size)
    assert plain.volumes.sum() == pytest.approx(np.prod(grid.extent), rel=1e-12)
    again = grid.cloud(cells=False)
    np.testing.assert_array_equal(again.volumes, plain.volumes)
    np.testing.assert_array_equal(again.points, plain.points)


@pytest.mark.parametrize(
    "shape, size", [((9, 7), (20.0, 10.0)), ((6, 5, 4), (20.0, 10.0, 2.0))], ids=["2d", "3d"]
)
def test_voronoi_on_the_cells_is_the_tpfa_of_the_grid(shape, size):
    grid = _lognormal_grid(shape, size)
    ref = tpfa(grid, dirichlet={"x-": 1.0, "x+": 0.0})
    cloud = grid.cloud(cells=True)
    solution = solve(_drop_problem(cloud), scheme="voronoi")
    np.testing.assert_allclose(_by_cell(grid, cloud, solution.pressure), ref.pressure, atol=1e-10)
    # Outward fluxes through each face (Solution.outflow, TPFASolution.boundary_face_flux), both
    # positive out of the domain: the inflow side x- is negative.
    for side in ("x-", "x+"):
        got = _by_cell(grid, cloud, solution.outflow, side)
        layer = ref.boundary_face_flux(side).ravel(order="F")
        np.testing.assert_allclose(got[~np.isnan(got)], layer, rtol=1e-10, atol=1e-13)
        total = solution.boundary_flux(side_mask(cloud, side))
        assert total == pytest.approx(ref.boundary_flux(side), rel=1e-10)
    assert ref.boundary_flux("x-") < 0
    # The no-flow face particles pass nothing and take their cell's pressure.
    no_flow = cloud.boundary & ~side_mask(cloud, "x-") & ~side_mask(cloud, "x+")
    scale = abs(ref.boundary_flux("x-"))
    assert np.abs(solution.outflow[no_flow]).max() <= 1e-12 * scale
    cell_of = np.flatnonzero(cloud.fields["face"] == CELL)[cloud.fields["cell"][no_flow]]
    np.testing.assert_allclose(
        solution.pressure[no_flow], solution.pressure[cell_of], rtol=0, atol=1e-12
    )


def test_auto_picks_voronoi_and_jitter_leaves_the_cell_pressures():
    grid = _lognormal_grid((8, 6), (20.0, 10.0), seed=9)
    ref = tpfa(grid, dirichlet={"x-": 1.0, "x+": 0.0})
    still = solve(_drop_problem(grid.cloud(cells=True)))
    assert still.scheme == "voronoi"
    cloud = grid.cloud(jitter=0.4, seed=2, cells=True)
    moved = cloud.points[cloud.fields["face"] == CELL] - grid.centres()
    assert np.abs(moved / np.asarray(grid.cell_size)).max() > 0.3
    jittered = solve(_drop_problem(cloud))
    assert jittered.scheme == "voronoi"
    p = _by_cell(grid, cloud, jittered.pressure)
    np.testing.assert_allclose(p, ref.pressure, atol=1e-10)
    np.testing.assert_allclose(p, _by_cell(grid, cloud, still.pressure), atol=1e-13)


def test_no_flow_needs_no_face_particles_on_the_cells():
    # A side without face particles is a side without faces: no flow, as its Neumann rows say.
    grid = _lognormal_grid((5, 4, 3), (20.0, 10.0, 2.0), seed=1)
    every = grid.cloud(cells=True)
    dirichlet_only = grid.cloud(cells=True, faces=("x-", "x+"))
    a = solve(_drop_problem(every), scheme="voronoi")
    b = solve(_drop_problem(dirichlet_only), scheme="voronoi")
    np.testing.assert_allclose(
        _by_cell(grid, every, a.pressure), _by_cell(grid, dirichlet_only, b.pressure), atol=1e-12
    )


def test_voronoi_on_the_cells_keeps_a_source_and_reads_a_full_tensor_along_the_axes():
    # TPFA with a source: cell balance sum of outward fluxes = g V, so the cells must carry V
    # (not the Voronoi split) for the cell pressures to agree; TPFA reads only e_a.K e_a of a
    # full tensor, and so do the cells' halves (axis e_a).
    shape, size = (7, 5), (20.0, 10.0)
    n = 35
    rng = np.random.default_rng(3)
    k = np.exp(rng.normal(0.0, 1.0, size=(n, 2)))
    off = 0.5 * np.sqrt(k[:, 0] * k[:, 1]) * rng.uniform(-1.0, 1.0, size=n)
    tensors = np.stack([np.stack([k[:, 0], off], 1), np.stack([off, k[:, 1]], 1)], 1)
    grid = CartesianGrid(shape, size, tensors)
    g = rng.uniform(0.0, 1e-3, size=n)
    ref = tpfa(grid, dirichlet={"x-": 1.0, "x+": 0.0}, source=g)
    cloud = grid.cloud(cells=True)
    solution = solve(_drop_problem(cloud, source=g[cloud.fields["cell"]]), scheme="voronoi")
    np.testing.assert_allclose(_by_cell(grid, cloud, solution.pressure), ref.pressure, atol=1e-10)
    # The whole source leaves through x- and x+: sum g V (face particles hold FACE_VOLUME V).
    out = sum(solution.boundary_flux(side_mask(cloud, s)) for s in ("x-", "x+"))
    assert out == pytest.approx(float(g.sum()) * grid.cell_volume, rel=1e-9)
    for side in ("x-", "x+"):
        assert solution.boundary_flux(side_mask(cloud, side)) == pytest.approx(
            ref.boundary_flux(side), rel=1e-9
        )


@pytest.mark.parametrize(
    "cell, face, message",
    [
        ([0, 1], [CELL], "same length"),
        ([0, 7], [CELL, CELL], r"must lie in 0\.\.1"),
        ([0, 1, 0], [CELL, CELL, 4], "a side in 0..3"),
        ([0, 0], [CELL, CELL], "each of the 2 cells once"),
    ],
)
def test_cell_faces_refuses_bad_particles(cell, face, message):
    grid = CartesianGrid((2, 1), (1.0, 1.0), np.ones(2))
    with pytest.raises(ValueError, match=message):
        grid.cell_faces(cell, face)
