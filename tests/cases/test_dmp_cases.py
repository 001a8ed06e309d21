"""The maximum-principle cases: FVCA5 test 3 and the wells (theory §7, §8); FVCA5 test 4 in
test_fvca5.py."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse.linalg as spla

import anisph
from anisph.analysis import monotonicity as mono
from anisph.cases import bounded_cases, exact_cases, get_case
from anisph.cases.fvca5 import fvca5_test3_dirichlet
from anisph.cases.wells import wells_dirichlet
from anisph.operators import assemble


def test_registry_sorts_the_cases():
    assert set(bounded_cases()) == {"fvca5-3", "fvca5-4", "fvca5-9", "wells"}
    assert not set(bounded_cases()) & set(exact_cases())
    for name in bounded_cases():
        assert get_case(name).bounds == (0.0, 1.0)
        with pytest.raises(ValueError, match="no exact solution"):
            get_case(name).pressure(np.zeros((1, 2)))


def test_fvca5_test3_dirichlet_values():
    pts = np.array(
        [
            [0.0, 0.0],
            [1.0, 0.0],
            [0.0, 1.0],
            [1.0, 1.0],  # corners
            [0.1, 0.0],
            [0.25, 0.0],
            [0.5, 0.0],  # bottom: 1, ramp, 1/2
            [0.0, 0.15],
            [0.0, 0.28],
            [0.0, 0.9],  # left
            [0.3, 1.0],
            [0.75, 1.0],
            [0.9, 1.0],  # top: 1/2, ramp, 0
            [1.0, 0.5],
            [1.0, 0.72],
            [1.0, 0.85],  # right
        ]
    )
    expected = [1.0, 0.5, 0.5, 0.0, 1.0, 0.75, 0.5, 1.0, 0.6, 0.5, 0.5, 0.25, 0.0, 0.5, 0.4, 0.0]
    np.testing.assert_allclose(fvca5_test3_dirichlet(pts), expected, atol=1e-15)
    K = get_case("fvca5-3").mobility.evaluate(np.zeros((1, 2)))[0]
    t = math.radians(40.0)
    e1 = np.array([math.cos(t), math.sin(t)])
    np.testing.assert_allclose(K @ e1, e1, atol=1e-14)
    np.testing.assert_allclose(
        K @ np.array([-e1[1], e1[0]]), 1e-3 * np.array([-e1[1], e1[0]]), atol=1e-14
    )


def test_fvca5_test3_dirichlet_rejects_points_off_the_boundary():
    with pytest.raises(ValueError, match="not on the boundary.*first: 1"):
        fvca5_test3_dirichlet([[0.0, 0.5], [0.5, 0.5]])
    with pytest.raises(ValueError, match="not on the boundary"):
        fvca5_test3_dirichlet([[1.5, 0.0]])
    with pytest.raises(ValueError, match=r"\(N, 2\)"):
        fvca5_test3_dirichlet(np.zeros((3, 3)))


def test_fvca5_test3_problem_and_options():
    cloud = anisph.lattice((9, 9))
    problem = get_case("fvca5-3").problem(cloud)
    np.testing.assert_array_equal(problem.dirichlet_mask, cloud.boundary)
    np.testing.assert_array_equal(
        problem.dirichlet_values, fvca5_test3_dirichlet(cloud.points[cloud.boundary])
    )
    np.testing.assert_array_equal(problem.source_values, 0.0)
    assert problem.exact_pressure is None
    K = get_case("fvca5-3", angle=0.0, eigenvalues=(1.0, 1e-2)).constant_tensor()
    np.testing.assert_array_equal(K, np.diag([1.0, 1e-2]))  # exactly diagonal at angle 0
    np.testing.assert_array_equal(
        get_case("fvca5-3", eigenvalues=(2.0, 2.0)).constant_tensor(), 2.0 * np.eye(2)
    )
    with pytest.raises(ValueError, match="eigenvalues"):
        get_case("fvca5-3", eigenvalues=(1.0, -1.0))


def test_fvca5_test3_brookshaw_respects_the_bounds():
    cloud = anisph.lattice((33, 33))
    case = get_case("fvca5-3")
    A = mono.identity_rows(-assemble("brookshaw", cloud, case.mobility), cloud.boundary)
    assert mono.certificate(A).is_m_matrix
    b = np.zeros(cloud.n)
    b[cloud.boundary] = fvca5_test3_dirichlet(cloud.points[cloud.boundary])
    u = spla.spsolve(A.tocsc(), b)
    r = mono.dmp((u, cloud), 0.0, 1.0, tol=0.0)
    assert r.ok, (r.umin, r.umax)
    assert 0.0 <= r.umin < 0.5 < r.umax <= 1.0
    # the same through the case's problem and anisph.solve
    solution = anisph.solve(case.problem(cloud), "brookshaw", solver="direct")
    np.testing.assert_allclose(solution.pressure, u, atol=1e-12)


def test_wells_problem_geometry():
    case = get_case("wells")
    cloud = anisph.lattice((41, 41))
    problem = case.problem(cloud)
    pts = cloud.points
    c = np.asarray(case.centres)
    in0 = np.linalg.norm(pts - c[0], axis=1) <= case.radius
    in1 = np.linalg.norm(pts - c[1], axis=1) <= case.radius
    assert in0.sum() > 1 and in1.sum() > 1
    np.testing.assert_array_equal(problem.dirichlet_mask, in0 | in1)
    assert not np.any(problem.dirichlet_mask & cloud.boundary)  # wells are interior
    values = np.full(cloud.n, np.nan)
    values[problem.dirichlet_mask] = problem.dirichlet_values
    np.testing.assert_array_equal(values[in0], 0.0)
    np.testing.assert_array_equal(values[in1], 1.0)
    np.testing.assert_array_equal(
        case.dirichlet(pts[problem.dirichlet_mask]), problem.dirichlet_values
    )
    np.testing.assert_array_equal(problem.neumann_mask, cloud.boundary)
    np.testing.assert_array_equal(problem.neumann_values, 0.0)
    K = case.mobility.evaluate(np.zeros((1, 2)))[0]
    t = math.radians(67.5)
    np.testing.assert_allclose(
        K @ [math.cos(t), math.sin(t)], [math.cos(t), math.sin(t)], atol=1e-14
    )
    assert np.linalg.eigvalsh(K)[0] == pytest.approx(1e-3, rel=1e-10)


def test_wells_case_rejects_bad_input():
    with pytest.raises(ValueError, match="disjoint"):
        get_case("wells", centres=((0.5, 0.5), (0.55, 0.5)))
    with pytest.raises(ValueError, match="inside the unit square"):
        get_case("wells", centres=((0.02, 0.5), (0.75, 0.5)))
    with pytest.raises(ValueError, match="no particle inside a well"):
        get_case("wells", radius=0.01).problem(anisph.lattice((4, 4)))
    with pytest.raises(ValueError, match="in neither well"):
        wells_dirichlet([[0.5, 0.5]])


def test_wells_brookshaw_respects_the_bounds():
    # Brookshaw's truncated-support rows on the faces are its natural no-flow rows (zero row sums)
    case = get_case("wells")
    cloud = anisph.lattice((31, 31))
    wells = case.problem(cloud).dirichlet_mask
    L = assemble("brookshaw", cloud, case.mobility)
    A = mono.identity_rows(-L, wells)
    r = mono.certificate(A)
    assert r.is_m_matrix and r.strictly_dominant_count == int(wells.sum())
    b = np.zeros(cloud.n)
    b[wells] = case.dirichlet(cloud.points[wells])
    u = spla.spsolve(A.tocsc(), b)
    d = mono.dmp((u, cloud), *case.bounds, mask=~wells, tol=0.0)
    assert d.ok and d.checked == cloud.n - int(wells.sum())
    assert (
        0.0 < d.umin < d.umax < 1.0
    )  # strictly inside: every unknown row is chained to both wells
