"""The particles a boundary flux sums over (anisph.system.selection.selected): names, masks,
indices (a rank's by their global rows), callables, and the errors of each."""

from __future__ import annotations

import numpy as np
import pytest

from anisph.core.cloud import lattice
from anisph.system.problem import Problem
from anisph.system.selection import selected


@pytest.fixture(scope="module")
def problem():
    # 5 x 5 lattice: Dirichlet on x = 0, Neumann on the other sides.
    cloud = lattice((5, 5))
    left = cloud.boundary & (cloud.points[:, 0] == 0.0)
    return Problem(
        cloud,
        dirichlet=0.0,
        neumann=0.0,
        dirichlet_on=left,
        neumann_on=cloud.boundary & ~left,
    )


def test_names_are_the_condition_masks(problem):
    cloud = problem.cloud
    left = cloud.boundary & (cloud.points[:, 0] == 0.0)
    np.testing.assert_array_equal(selected("dirichlet", problem), left)
    np.testing.assert_array_equal(selected("neumann", problem), cloud.boundary & ~left)
    np.testing.assert_array_equal(selected("boundary", problem), cloud.boundary)


def test_masks_indices_and_callables_select_the_same_particles(problem):
    chosen = np.array([0, 7, 24])
    mask = np.zeros(25, dtype=bool)
    mask[chosen] = True
    np.testing.assert_array_equal(selected(mask, problem), mask)
    np.testing.assert_array_equal(selected(chosen, problem), mask)
    np.testing.assert_array_equal(selected(list(chosen), problem), mask)
    np.testing.assert_array_equal(selected(np.array([], dtype=int), problem), np.zeros(25, bool))
    top = selected(lambda x: x[:, 1] == 1.0, problem)
    assert top.sum() == 5 and (problem.cloud.points[top, 1] == 1.0).all()


def test_indices_of_a_part_are_its_global_rows(problem):
    # A rank holding rows 10..34 of a 40-particle problem (here: the 25 particles of `problem`).
    index = np.arange(10, 35)
    mask = selected(np.array([3, 12, 34, 39]), problem, index=index, n_total=40)
    np.testing.assert_array_equal(np.flatnonzero(mask), [2, 24])
    with pytest.raises(ValueError, match=r"particle indices must lie in 0\.\.39"):
        selected(np.array([40]), problem, index=index, n_total=40)


@pytest.mark.parametrize(
    ("where", "error", "match"),
    [
        ("wells", ValueError, r"where must be 'dirichlet', 'neumann', 'boundary', a mask"),
        ("Dirichlet", ValueError, r"got 'Dirichlet'"),
        (np.ones(24, dtype=bool), ValueError, r"a mask must have shape \(25,\), got \(24,\)"),
        (np.ones((5, 5), dtype=bool), ValueError, r"a mask must have shape \(25,\)"),
        (np.array([25]), ValueError, r"particle indices must lie in 0\.\.24"),
        (np.array([-1, 3]), ValueError, r"particle indices must lie in 0\.\.24"),
        (np.array([0.0, 1.0]), TypeError, r"boolean mask or integer indices, got float64"),
        (lambda x: x[:, 0], TypeError, r"boolean mask or integer indices, got float64"),
        (lambda x: x[:, 0][:3] > 0, ValueError, r"a mask must have shape \(25,\), got \(3,\)"),
    ],
)
def test_bad_selections_name_where(problem, where, error, match):
    with pytest.raises(error, match=match):
        selected(where, problem)
