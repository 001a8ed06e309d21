"""The positive-stencil linear programs shared by MFDM and the positive Neumann rows."""

from __future__ import annotations

import numpy as np
import pytest

import anisph
from anisph.operators import positive, simplex
from anisph.operators.positive import (
    RADIUS_GROWTH,
    BoxBoundary,
    moment_indices,
    positive_stencils,
    radii,
    selling,
    stencil_width,
)
from anisph.operators.positive.backends import _HighsSolver
from anisph.operators.positive.moments import _monomials


def test_radii_grow_geometrically_to_the_cap():
    r = radii(4.0, 8.0)
    assert r[0] == 4.0 and r[-1] == 8.0
    np.testing.assert_allclose(np.diff(np.log(r[:-1])), np.log(RADIUS_GROWTH))
    assert r[-2] < 8.0 <= r[-2] * RADIUS_GROWTH
    assert radii(4.0, 4.0) == [4.0]


def test_moment_indices():
    assert moment_indices(2, (1,)) == [(0,), (1,)]
    assert moment_indices(2, (1, 2)) == [(0,), (1,), (0, 0), (0, 1), (1, 1)]
    assert len(moment_indices(3, (1, 2, 3))) == 3 + 6 + 10


def _entries(found, cloud, particle):
    rows = found.rows == particle
    return cloud.points[found.cols[rows]] - cloud.points[particle], found.weights[rows]


def test_stencils_are_positive_and_meet_their_moments():
    cloud = anisph.jitter(anisph.lattice((15, 15)), 0.3, seed=2)
    geometry = anisph.Geometry(cloud)
    inner = np.flatnonzero(cloud.interior)
    # A second-moment set (a unit "Laplacian"): sum s e = 0, sum s e e^T = 2 I in units of dx.
    index = moment_indices(2, (1, 2))
    rhs = np.tile([0.0, 0.0, 2.0, 0.0, 2.0], (len(inner), 1))
    found = positive_stencils(geometry, inner, [(index, rhs)], 6.0, cost_power=3.0)
    assert found.fallback.size == 0 and (found.constraint_set == 0).all()
    assert (found.weights > 0).all() and found.max_residual <= 1e-10
    assert sum(found.radius_counts.values()) == len(inner) and found.radii[0] == pytest.approx(
        geometry.pairs.radius / cloud.spacing
    )
    for particle in inner[::17]:
        offsets, s = _entries(found, cloud, particle)
        e = offsets / cloud.spacing
        np.testing.assert_allclose(s @ e, 0.0, atol=1e-9)
        np.testing.assert_allclose(np.einsum("k,ka,kb->ab", s, e, e), 2.0 * np.eye(2), atol=1e-9)


def test_the_next_set_and_the_fallback_take_what_the_first_cannot():
    cloud = anisph.lattice((9, 9))
    geometry = anisph.Geometry(cloud, eta=1.0)
    corner = np.array([0], dtype=np.int64)  # particle 0 sits at the corner (0, 0)
    outward = np.array([[-1.0, -1.0]]) / np.sqrt(2.0)  # no neighbour lies that way
    inward = np.array([[1.0, 1.0]]) / np.sqrt(2.0)
    index = moment_indices(2, (1,))
    found = positive_stencils(
        geometry, corner, [(index, outward), (index, inward)], 3.0, cost_power=2.0
    )
    assert found.constraint_set.tolist() == [1] and found.fallback.size == 0
    alone = positive_stencils(geometry, corner, [(index, outward)], 3.0, cost_power=2.0)
    assert alone.constraint_set.tolist() == [-1] and alone.fallback.tolist() == [0]
    assert alone.fallback_residual > 0.1  # the fit is not consistent, and says so
    assert (alone.weights >= 0).all()


# ---- lattice reduction ---------------------------------------------------------------------------


def _rotated(angle, ratio):
    t = np.radians(angle)
    r = np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
    return r @ np.diag([1.0, ratio]) @ r.T


@pytest.mark.parametrize("dim", [2, 3])
def test_selling_decomposes_spd_tensors_exactly(dim):
    rng = np.random.default_rng(3)
    q = np.linalg.qr(rng.normal(size=(40, dim, dim)))[0]
    lam = 10.0 ** rng.uniform(-4, 0, size=(40, dim))
    tensors = np.einsum("kab,kb,kcb->kac", q, lam, q)
    rho, e = selling(tensors)
    assert e.dtype.kind == "i" and (rho >= 0).all()
    rebuilt = np.einsum("kr,kra,krb->kab", rho, e.astype(float), e.astype(float))
    np.testing.assert_allclose(rebuilt, tensors, rtol=0, atol=1e-12)


def test_selling_offsets_of_the_fvca5_tensors():
    # FVCA5 test 3: R(40) diag(1, 1e-3) R^T -> offsets (1, 1), (5, 4), (6, 5): 7.8 dx wide.
    rho, e = selling(_rotated(40.0, 1e-3))
    offsets = {tuple(sorted([tuple(v), tuple(-v)])[1]) for v in e[0]}
    assert offsets == {(1, 1), (5, 4), (6, 5)}
    assert stencil_width(_rotated(40.0, 1e-3))[0] == pytest.approx(61**0.5)
    assert stencil_width(_rotated(67.5, 1e-3))[0] == pytest.approx(29**0.5)
    # Mild anisotropy: the compact stencils.
    assert stencil_width(np.eye(2))[0] == pytest.approx(1.0)
    assert stencil_width(_rotated(45.0, 0.5))[0] <= 2**0.5 + 1e-12


# ---- the compiled simplex ------------------------------------------------------------------------


def test_simplex_matches_highs_on_stencil_lps():
    cloud = anisph.jitter(anisph.lattice((21, 21)), 0.3, seed=5)
    geometry = anisph.Geometry(cloud)
    inner = np.flatnonzero(cloud.interior)
    pairs = geometry.pairs
    index = moment_indices(2, (1, 2, 3))
    m = _rotated(30.0, 0.2)
    rhs = np.array([2.0 * m[t] if len(t) == 2 else 0.0 for t in index]) / (np.trace(m) / 2)
    offs = np.concatenate(([0], np.cumsum(np.diff(pairs.indptr)[inner])))
    e = np.concatenate([pairs.x[pairs.indptr[i] : pairs.indptr[i + 1]] for i in inner])
    e = e / cloud.spacing
    mon = _monomials(e, index)
    cost = np.linalg.norm(e, axis=1) ** 3
    status, x = simplex.solve_batch(mon, offs, cost, np.tile(rhs, (len(inner), 1)))
    assert (status != simplex.FAILED).all()
    exact = _HighsSolver(len(index))
    solved = infeasible = 0
    for k in range(len(inner)):
        a, b = offs[k], offs[k + 1]
        st, s = exact.solve(cost[a:b], mon[a:b].ravel(), rhs)
        if status[k] == simplex.SOLVED:
            solved += 1
            w = x[a:b]
            assert st == 0 and (w >= 0).all()
            np.testing.assert_allclose(mon[a:b].T @ w, rhs, atol=1e-12)
            # HiGHS accepts weights down to -1e-7 (its tolerance): it may be a hair lower.
            assert cost[a:b] @ w <= cost[a:b] @ s * (1 + 1e-6)
            assert np.count_nonzero(w) <= len(index), "a vertex"
        elif status[k] == simplex.INFEASIBLE:
            infeasible += 1
            assert st == 1
    assert solved > 0.8 * len(inner) and infeasible > 0


def test_simplex_reports_infeasible_and_empty_problems():
    # s >= 0 with s_1 - s_2 = 0 and s_1 + s_2 = -1: infeasible; an empty problem likewise.
    mon = np.array([[1.0, 1.0], [-1.0, 1.0]])
    status, _ = simplex.solve_batch(
        mon, np.array([0, 2, 2]), np.ones(2), np.array([[0.0, -1.0]] * 2)
    )
    assert status.tolist() == [simplex.INFEASIBLE, simplex.INFEASIBLE]


# ---- the boundary: boundary points and flux columns ----------------------------------------------


def _box(cloud, condition, dirichlet=None, neumann=None):
    on = cloud.boundary
    values = np.zeros(cloud.n)
    return BoxBoundary(
        lower=np.zeros(2),
        upper=np.ones(2),
        points=cloud.points[on],
        condition=np.full(int(on.sum()), condition),
        dirichlet=dirichlet,
        neumann=neumann,
        normals=None if neumann is None else cloud.normals,
        neumann_values=None if neumann is None else values,
    )


def test_box_boundary_refuses_bad_input():
    pts = np.array([[0.0, 0.5]])
    with pytest.raises(ValueError, match="bound a box"):
        BoxBoundary(np.ones(2), np.zeros(2), pts, np.array([1]))
    with pytest.raises(ValueError, match="must match"):
        BoxBoundary(np.zeros(2), np.ones(2), pts, np.array([1, 1]))
    with pytest.raises(ValueError, match="needs boundary particles"):
        BoxBoundary(np.zeros(2), np.ones(2), np.zeros((0, 2)), np.zeros(0))
    with pytest.raises(ValueError, match="normals"):
        BoxBoundary(np.zeros(2), np.ones(2), pts, np.array([2]), neumann=np.array([True]))
    box = BoxBoundary(np.zeros(2), np.ones(2), pts, np.array([1]))
    with pytest.raises(ValueError, match="callable"):
        box.dirichlet_at(pts)


def test_rays_leave_the_box_on_its_faces():
    box = BoxBoundary(np.zeros(2), np.ones(2), np.array([[0.0, 0.5]]), np.array([1]))
    x = np.array([[0.3, 0.4], [0.9, 0.9], [0.5, 0.5]])
    v = np.array([[-1.0, 0.1], [1.0, 3.0], [0.0, -2.0]])
    t, y = box.exit(x, v)
    np.testing.assert_allclose(t, [0.3, 0.1 / 3.0, 0.25])
    np.testing.assert_allclose(y, x + t[:, None] * v, atol=1e-15)
    assert y[0, 0] == 0.0 and y[1, 1] == 1.0 and y[2, 1] == 0.0, "exactly on the face"


def _moments(cloud, found, particle, points=None):
    """First and second moments of a row, boundary points included (offsets in dx)."""
    sel = found.rows == particle
    e = (cloud.points[found.cols[sel]] - cloud.points[particle]) / cloud.spacing
    w = found.weights[sel]
    if points is not None:
        bsel = found.boundary_rows == particle
        e = np.vstack([e, (found.boundary_points[bsel] - cloud.points[particle]) / cloud.spacing])
        w = np.append(w, found.boundary_weights[bsel])
    return w, e


def test_boundary_points_make_rows_next_to_a_dirichlet_face_feasible():
    # FVCA5 test 3's tensor: within 7.8 dx of the boundary the particles carry no positive
    # consistent stencil; the exits of the stencil's rays through the Dirichlet faces do.
    cloud = anisph.lattice((25, 25))
    geometry = anisph.Geometry(cloud)
    m = _rotated(40.0, 1e-3)
    mhat = m / (np.trace(m) / 2)
    inner = np.flatnonzero(cloud.interior)
    index = moment_indices(2, (1, 2))
    rhs = np.tile([0.0, 0.0, 2 * mhat[0, 0], 2 * mhat[0, 1], 2 * mhat[1, 1]], (len(inner), 1))
    alone = positive_stencils(geometry, inner, [(index, rhs)], 9.0, cost_power=3.0)
    assert alone.fallback.size > 0.2 * len(inner)
    box = _box(cloud, positive.DIRICHLET, dirichlet=lambda y: np.zeros(len(y)))
    found = positive_stencils(
        geometry,
        inner,
        [(index, rhs)],
        9.0,
        cost_power=3.0,
        boundary=box,
        rays=selling(m)[1][0].astype(float),
        tensors=mhat,
    )
    assert found.fallback.size == 0 and found.boundary_rows.size > 0
    assert (found.boundary_weights > 0).all() and (found.weights > 0).all()
    on_face = np.isclose(found.boundary_points, 0.0) | np.isclose(found.boundary_points, 1.0)
    assert on_face.any(axis=1).all()
    for particle in np.unique(found.boundary_rows)[::7]:
        w, e = _moments(cloud, found, particle, points=True)
        np.testing.assert_allclose(w @ e, 0.0, atol=1e-9)
        np.testing.assert_allclose(np.einsum("k,ka,kb->ab", w, e, e), 2 * mhat, atol=1e-9)


def test_flux_columns_make_rows_next_to_a_no_flow_face_feasible():
    # The wells tensor next to no-flow faces: sum s d = sum_B lambda_B c_B and
    # sum s d d^T - 2 sum_B lambda_B sym(c_B (r_B - r_I)^T) = 2 M, c_B = M n_B.
    cloud = anisph.lattice((25, 25))
    geometry = anisph.Geometry(cloud)
    m = _rotated(67.5, 1e-3)
    mhat = m / (np.trace(m) / 2)
    inner = np.flatnonzero(cloud.interior)
    index = moment_indices(2, (1, 2))
    rhs = np.tile([0.0, 0.0, 2 * mhat[0, 0], 2 * mhat[0, 1], 2 * mhat[1, 1]], (len(inner), 1))
    box = _box(cloud, positive.FLUX, neumann=cloud.boundary.copy())
    plain = positive_stencils(
        geometry, inner, [(index, rhs)], 8.0, cost_power=3.0, boundary=box, tensors=mhat
    )
    assert plain.fallback.size > 0.05 * len(inner), "without flux columns many rows fail"
    found = positive_stencils(
        geometry, inner, [(index, rhs, True)], 8.0, cost_power=3.0, boundary=box, tensors=mhat
    )
    assert found.fallback.size == 0 and found.boundary_rows.size == 0
    assert found.flux_rows.size > 0 and cloud.boundary[found.flux_cols].all()
    dx = cloud.spacing
    for particle in np.unique(found.flux_rows)[::5]:
        w, e = _moments(cloud, found, particle)
        sel = found.flux_rows == particle
        lam = found.flux_weights[sel]
        c = np.einsum("ab,kb->ka", mhat, cloud.normals[found.flux_cols[sel]])
        xb = (cloud.points[found.flux_cols[sel]] - cloud.points[particle]) / dx
        np.testing.assert_allclose(w @ e, lam @ c, atol=1e-9)
        second = np.einsum("k,ka,kb->ab", w, e, e)
        correction = np.einsum("k,ka,kb->ab", lam, c, xb)
        np.testing.assert_allclose(second - correction - correction.T, 2 * mhat, atol=1e-9)
