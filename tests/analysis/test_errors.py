"""anisph.errors: the relative norms of theory §7 and every error path."""

from __future__ import annotations

import numpy as np
import pytest

import anisph


def solved(exact_pressure=None, exact_flux=None):
    cloud = anisph.lattice((9, 9))
    problem = anisph.Problem(
        cloud,
        dirichlet=lambda x: x[:, 0],
        exact_pressure=exact_pressure,
        exact_flux=exact_flux,
    )
    return anisph.solve(problem, scheme="voronoi")


def test_relative_norms_by_hand():
    # p = x is exact for voronoi on a lattice; measured against 2 x the errors are 1/2 by
    # construction: |p_h - 2 x| / |2 x| = 1/2 at every particle.
    solution = solved(lambda x: x[:, 0])
    assert anisph.errors(solution)["e_p"] < 1e-12
    errors = anisph.errors(solution, pressure=lambda x: 2 * x[:, 0])
    assert errors["e_p"] == pytest.approx(0.5, rel=1e-9)
    assert errors["e_p_max"] == pytest.approx(0.5, rel=1e-9)


def test_errors_refuse_what_they_cannot_measure():
    solution = solved()
    with pytest.raises(ValueError, match="errors needs pressure= or flux="):
        anisph.errors(solution)
    with pytest.raises(ValueError, match="exact pressure vanishes"):
        anisph.errors(solution, pressure=lambda x: np.zeros(len(x)))
    with pytest.raises(ValueError, match="exact flux vanishes"):
        anisph.errors(solution, flux=lambda x: np.zeros_like(x))
