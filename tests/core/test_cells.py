"""CellFaces (a grid's faces carried by a cloud): validation, renumbering, restriction, the
two-point transmissibilities by hand, and ParticleCloud(cells=...)."""

from __future__ import annotations

import numpy as np
import pytest

import anisph
from anisph.core.cells import CellFaces


def two_faces():
    """Three particles in a row along x, faces 0-1 and 1-2: unit areas, half-distances 1/2."""
    e = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    return CellFaces([0, 1], [1, 2], e, 0.5 * e, -0.5 * e, 1.0)


def reference_transmissibility(faces, tensors):
    """The module docstring's formula, face by face in plain Python (independent of the
    vectorised code): T = m / (1/T_a + 1/T_b), T_side = (e . M e) |A . D| / |D|^2 with e the
    given axis or D / |D|; a face particle (D_b = 0) has T = m T_a."""
    out = []
    for f in range(faces.n):
        halves = []
        for cell, d, axis in (
            (faces.a[f], faces.da[f], faces.axis_a),
            (faces.b[f], faces.db[f], faces.axis_b),
        ):
            dd = float(d @ d)
            if dd == 0.0:
                halves.append(np.inf)
                continue
            e = d / np.sqrt(dd) if axis is None else axis[f]
            halves.append(float(e @ tensors[cell] @ e) * abs(float(faces.area[f] @ d)) / dd)
        t_a, t_b = halves
        if t_b == np.inf:
            t = t_a
        elif t_a > 0 and t_b > 0:
            t = 1.0 / (1.0 / t_a + 1.0 / t_b)
        else:
            t = 0.0
        out.append(faces.multiplier[f] * t)
    return np.array(out)


# -- validation ----------------------------------------------------------------------------------


def test_fields_are_coerced_and_the_multiplier_broadcast():
    f = CellFaces(np.array([0, 1]), [[1], [2]], np.ones((2, 2)), np.ones((2, 2)), [[0, 0]] * 2, 0.5)
    assert f.a.dtype == np.int64 and f.b.dtype == np.int64
    np.testing.assert_array_equal(f.b, [1, 2])
    np.testing.assert_array_equal(f.multiplier, [0.5, 0.5])
    assert f.n == 2 and f.dim == 2
    assert f.axis_a is None and f.axis_b is None


@pytest.mark.parametrize(
    "change, message",
    [
        ({"b": [1]}, r"b must have 2 entries like a, got 1"),
        ({"area": np.ones(2)}, r"area must have shape \(2, d\), got \(2,\)"),
        ({"area": np.ones((3, 3))}, r"area must have shape \(2, d\), got \(3, 3\)"),
        ({"da": np.ones((2, 4))}, r"da must have shape \(2, d\), got \(2, 4\)"),
        ({"db": np.full((2, 3), np.nan)}, "db must be finite"),
        ({"area": np.ones((2, 2))}, "area, da, db .* must have the same shape"),
        ({"axis_a": np.ones((2, 2))}, "area, da, db .* must have the same shape"),
        ({"axis_b": np.full((2, 3), np.inf)}, "axis_b must be finite"),
        ({"multiplier": [1.0, -0.1]}, "multiplier must be finite and >= 0"),
        ({"multiplier": np.nan}, "multiplier must be finite and >= 0"),
        ({"b": [1, 1]}, "face 1 joins particle 1 to itself"),
        ({"da": [[0.5, 0, 0], [0, 0, 0]]}, "da of face 1 is 0: a's cell centre lies on the face"),
    ],
)
def test_invalid_faces(change, message):
    e = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    args = {"a": [0, 1], "b": [1, 2], "area": e, "da": 0.5 * e, "db": -0.5 * e, "multiplier": 1.0}
    args.update(change)
    with pytest.raises(ValueError, match=message):
        CellFaces(**args)


def test_a_multiplier_of_the_wrong_length_is_named():
    e = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match="multiplier"):
        CellFaces([0, 1], [1, 2], e, 0.5 * e, -0.5 * e, [1.0, 1.0, 1.0])


def test_check_against_a_cloud():
    f = two_faces()
    f.check(3, 3)
    with pytest.raises(ValueError, match="cells: faces are 3D, the cloud 2D"):
        f.check(3, 2)
    with pytest.raises(ValueError, match=r"must lie in \[0, 2\)"):
        f.check(2, 3)
    negative = CellFaces([0, -1], [1, 2], f.area, f.da, f.db, 1.0)
    with pytest.raises(ValueError, match=r"must lie in \[0, 3\)"):
        negative.check(3, 3)
    # No faces fit any cloud.
    CellFaces([], [], np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), 1.0).check(1, 3)


# -- renumbered, restricted --------------------------------------------------------------------


def test_renumbered_maps_the_ends_and_keeps_the_transmissibilities():
    rng = np.random.default_rng(1)
    f = CellFaces(
        [0, 1, 2, 0],
        [1, 2, 3, 3],
        rng.normal(size=(4, 2)),
        rng.normal(size=(4, 2)),
        rng.normal(size=(4, 2)),
        [1.0, 0.5, 2.0, 1.0],
    )
    order = np.array([2, 0, 3, 1])  # new particle k is old particle order[k]
    g = f.renumbered(order)
    # Old 0 is new 1, old 1 new 3, old 2 new 0, old 3 new 2.
    np.testing.assert_array_equal(g.a, [1, 3, 0, 1])
    np.testing.assert_array_equal(g.b, [3, 0, 2, 2])
    np.testing.assert_array_equal(order[g.a], f.a)
    np.testing.assert_array_equal(g.area, f.area)
    np.testing.assert_array_equal(g.multiplier, f.multiplier)
    tensors = np.einsum("n,ab->nab", [1.0, 2.0, 3.0, 4.0], np.eye(2))
    np.testing.assert_allclose(
        g.transmissibilities(tensors[order]), f.transmissibilities(tensors), rtol=1e-15
    )


def test_restricted_keeps_the_inner_faces_renumbered():
    e = np.tile([1.0, 0.0], (4, 1))
    f = CellFaces([0, 1, 2, 3], [1, 2, 3, 4], e, 0.5 * e, -0.5 * e, [1.0, 2.0, 3.0, 4.0])
    # Keep particles 3, 1, 2 (new 0, 1, 2): faces 1-2 (new 1-2) and 2-3 (new 2-0) survive.
    g = f.restricted([3, 1, 2])
    np.testing.assert_array_equal(g.a, [1, 2])
    np.testing.assert_array_equal(g.b, [2, 0])
    np.testing.assert_array_equal(g.multiplier, [2.0, 3.0])
    assert g.axis_a is None
    g.check(3, 2)
    assert f.restricted([0, 4]).n == 0
    axes = CellFaces(f.a, f.b, e, e, -e, 1.0, axis_a=e, axis_b=e)
    np.testing.assert_array_equal(axes.restricted([1, 2]).axis_b, e[[1]])


# -- transmissibilities by hand ----------------------------------------------------------------


def test_transmissibility_of_an_axis_face_by_hand():
    # A = (2, 0, 0), D_a = (1/2, 0, 0), D_b = (-3/2, 0, 0), M_a = diag(4, 1, 1), M_b = 2 I:
    # T_a = 4 * |2 * 1/2| / (1/4) = 16, T_b = 2 * |2 * (-3/2)| / (9/4) = 8/3,
    # T = 1 / (1/16 + 3/8) = 16/7; with m = 1/2: 8/7.
    f = CellFaces([0], [1], [[2.0, 0, 0]], [[0.5, 0, 0]], [[-1.5, 0, 0]], 0.5)
    tensors = np.array([np.diag([4.0, 1.0, 1.0]), 2.0 * np.eye(3)])
    np.testing.assert_allclose(f.transmissibilities(tensors), [8 / 7], rtol=1e-15)


def test_oblique_half_reads_the_mobility_along_d():
    # D_a = (1, 1, 0), A = (2, 0, 0), M_a = [[3, 1, 0], [1, 2, 0], [0, 0, 1]]: e = (1, 1, 0)/sqrt 2,
    # e.M e = (3 + 1 + 1 + 2)/2 = 7/2, |A.D| / |D|^2 = 2 / 2: T_a = 7/2. (The co-normal form
    # |(M A).D| / |D|^2 would give 8/2 = 4.) b is a face particle: T = m T_a.
    m_a = np.array([[3.0, 1.0, 0.0], [1.0, 2.0, 0.0], [0.0, 0.0, 1.0]])
    f = CellFaces([0], [1], [[2.0, 0, 0]], [[1.0, 1.0, 0]], [[0.0, 0, 0]], 1.0)
    np.testing.assert_allclose(f.transmissibilities(np.array([m_a, np.eye(3)])), [3.5], rtol=1e-15)


def test_explicit_axis_on_a_sheared_cell():
    # A sheared cell: D_a = (1/2, 1/4, 0) leans off the face's normal axis (1, 0, 0);
    # M_a = diag(10, 1, 1), A = (1, 0, 0), b a face particle. Along the axis:
    # T_a = 10 * (1/2) / (1/4 + 1/16) = 16. Along D / |D| instead:
    # e.M e = (10/4 + 1/16) / (5/16) = 8.2, T_a = 8.2 * (1/2) / (5/16) = 13.12.
    area, d = [[1.0, 0, 0]], [[0.5, 0.25, 0]]
    tensors = np.array([np.diag([10.0, 1.0, 1.0]), np.eye(3)])
    along_axis = CellFaces([0], [1], area, d, [[0.0, 0, 0]], 1.0, axis_a=[[1.0, 0, 0]])
    along_d = CellFaces([0], [1], area, d, [[0.0, 0, 0]], 1.0)
    np.testing.assert_allclose(along_axis.transmissibilities(tensors), [16.0], rtol=1e-15)
    np.testing.assert_allclose(along_d.transmissibilities(tensors), [13.12], rtol=1e-14)


def test_face_particle_has_no_resistance_whatever_its_mobility():
    # D_b = 0: T = m T_a even where b's mobility is 0 (b's half is never evaluated).
    # T_a = 3 * |1 * 1/4| / (1/16) = 12, m = 0.25: T = 3.
    f = CellFaces([0], [1], [[1.0, 0]], [[0.25, 0]], [[0.0, 0]], 0.25)
    for m_b in (np.eye(2), np.zeros((2, 2))):
        t = f.transmissibilities(np.array([3.0 * np.eye(2), m_b]))
        np.testing.assert_allclose(t, [3.0], rtol=1e-15)


def test_zero_multiplier_and_zero_mobility_give_zero_not_nan():
    f = two_faces()
    tensors = np.array([np.eye(3), np.zeros((3, 3)), np.eye(3)])
    t = f.transmissibilities(tensors)
    np.testing.assert_array_equal(t, [0.0, 0.0])
    g = CellFaces(f.a, f.b, f.area, f.da, f.db, [0.0, 1.0])
    # Unit mobility: T_a = T_b = 1 * (1/2) / (1/4) = 2, T = 1 on face 1; face 0 is cut.
    np.testing.assert_array_equal(g.transmissibilities(np.tile(np.eye(3), (3, 1, 1))), [0.0, 1.0])


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_random_faces_match_the_formula(dim):
    rng = np.random.default_rng(7 + dim)
    n, f = 6, 15
    a = rng.integers(0, n, f)
    b = (a + rng.integers(1, n, f)) % n
    db = rng.normal(size=(f, dim))
    db[::4] = 0.0  # some face particles
    axis = rng.normal(size=(f, dim))
    axis /= np.linalg.norm(axis, axis=1)[:, None]
    q = rng.normal(size=(n, dim, dim))
    tensors = np.einsum("nab,ncb->nac", q, q) + 0.1 * np.eye(dim)
    kw = dict(area=rng.normal(size=(f, dim)), da=rng.normal(size=(f, dim)), db=db)
    for axes in ({}, {"axis_a": axis, "axis_b": axis[::-1]}):
        faces = CellFaces(a, b, multiplier=rng.uniform(0, 2, f), **kw, **axes)
        np.testing.assert_allclose(
            faces.transmissibilities(tensors),
            reference_transmissibility(faces, tensors),
            rtol=1e-13,
        )


# -- ParticleCloud(cells=...) --------------------------------------------------------------------


def _cloud(cells=None, **kw):
    pts = np.array([[0.5, 0.5, 0.5], [1.5, 0.5, 0.5], [2.5, 0.5, 0.5]])
    return anisph.ParticleCloud(pts, volumes=np.ones(3), cells=cells, **kw)


def test_cloud_keeps_its_checked_cells():
    f = two_faces()
    cloud = _cloud(f)
    assert cloud.cells is f
    assert _cloud().cells is None
    with pytest.raises(TypeError, match="cells must be a CellFaces, got dict"):
        _cloud({"a": [0]})
    with pytest.raises(ValueError, match=r"cells: face particle numbers must lie in \[0, 2\)"):
        anisph.ParticleCloud(np.eye(3)[:2], volumes=np.ones(2), cells=f)
    with pytest.raises(ValueError, match="cells: faces are 3D, the cloud 2D"):
        anisph.ParticleCloud(np.eye(3)[:, :2], volumes=np.ones(3), cells=f)


def test_cloud_with_cells_refuses_a_scale():
    with pytest.raises(ValueError, match="a cloud with cells takes no scale"):
        _cloud(two_faces(), scale=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="a cloud with cells takes no scale"):
        _cloud(two_faces()).replace(scale=[1.0, 1.0, 2.0])


def test_replace_keeps_or_drops_the_cells():
    f = two_faces()
    cloud = _cloud(f)
    assert cloud.replace(volumes=[1.0, 2.0, 3.0]).cells is f
    assert cloud.replace(cells=None).cells is None
    with pytest.raises(ValueError, match=r"must lie in \[0, 2\)"):
        cloud.replace(points=cloud.points[:2], volumes=np.ones(2), boundary=np.zeros(2, bool))


def test_spatially_sorted_renumbers_the_cells():
    # A reversed row of 5 cells: the raster order reverses it back, and every face joins the
    # same two points as before.
    x = np.arange(5.0)[::-1] + 0.5
    pts = np.stack([x, np.full(5, 0.5)], axis=1)
    e = np.tile([-1.0, 0.0], (4, 1))  # from particle k (at x) to k + 1 (at x - 1)
    f = CellFaces(np.arange(4), np.arange(1, 5), e, 0.5 * e, -0.5 * e, [1.0, 2.0, 3.0, 4.0])
    cloud = anisph.ParticleCloud(pts, volumes=np.ones(5), cells=f)
    new, order = cloud.spatially_sorted()
    np.testing.assert_array_equal(order, [4, 3, 2, 1, 0])
    c = new.cells
    np.testing.assert_array_equal(new.points[c.a], cloud.points[f.a])
    np.testing.assert_array_equal(new.points[c.b], cloud.points[f.b])
    np.testing.assert_array_equal(c.multiplier, f.multiplier)
    tensors = np.einsum("n,ab->nab", np.arange(1.0, 6.0), np.eye(2))
    np.testing.assert_allclose(
        c.transmissibilities(tensors[order]), f.transmissibilities(tensors), rtol=1e-15
    )
