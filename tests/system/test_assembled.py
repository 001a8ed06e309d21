"""The shared system build (anisph.system.assembled): the rows it puts around the scheme's
operator, what it keeps for the flux and the reactions, and when it needs the kernel's pairs."""

from __future__ import annotations

import numpy as np

from anisph.cases import get_case
from anisph.core.cloud import jitter, lattice
from anisph.operators import get_scheme
from anisph.system.assembled import assemble_system, kernel_pairs_needed
from anisph.system.boundary import SystemOperator
from anisph.system.options import Discretisation


def _problem(n=13):
    return get_case("seed").problem(jitter(lattice((n, n)), 0.3, seed=4))


def test_dirichlet_rows_are_identity_rows_with_the_data():
    problem = _problem()
    disc = Discretisation(scheme="brookshaw")
    geometry = disc.geometry(problem.cloud)
    built = assemble_system(problem, geometry, disc)
    A = built.A.toarray()
    fixed = np.flatnonzero(problem.dirichlet_mask)
    np.testing.assert_array_equal(A[fixed], np.eye(problem.cloud.n)[fixed])
    np.testing.assert_allclose(built.b[fixed], problem.dirichlet_values)
    unknown = problem.unknown_mask
    np.testing.assert_allclose(built.b[unknown], problem.source_values[unknown])
    # The scheme's own rows of the held particles are kept for the reactions.
    np.testing.assert_array_equal(built.held, fixed)
    assert built.boundary_rows.shape == (len(fixed), problem.cloud.n)


def test_a_conservative_scheme_gets_the_row_scale_that_makes_it_symmetric():
    problem = _problem()
    disc = Discretisation(scheme="voronoi")
    geometry = disc.geometry(problem.cloud)
    built = assemble_system(problem, geometry, disc)
    unknown = np.flatnonzero(problem.unknown_mask)
    scaled = (built.row_scale[:, None] * built.A.toarray())[np.ix_(unknown, unknown)]
    np.testing.assert_allclose(scaled, scaled.T, atol=1e-12 * np.abs(scaled).max())
    assert built.own_flux is not None and built.L is not None


def test_the_kernel_pairs_are_skipped_only_where_nothing_needs_them():
    voronoi, brookshaw = get_scheme("voronoi"), get_scheme("brookshaw")
    pairs = Discretisation(scheme="voronoi", flux="pairs")
    assert not kernel_pairs_needed(voronoi, pairs, any_neumann=False)
    gradient_flux = Discretisation(scheme="voronoi", flux="quadratic")
    assert kernel_pairs_needed(voronoi, gradient_flux, any_neumann=False)
    assert kernel_pairs_needed(brookshaw, Discretisation(scheme="brookshaw"), any_neumann=False)


def test_a_matrix_free_system_keeps_its_operator_and_a_filtered_preconditioner():
    problem = _problem(9)
    disc = Discretisation(scheme="lukyanov-vuik", flux="quadratic", neumann_rows="quadratic")
    geometry = disc.geometry(problem.cloud)
    built = assemble_system(problem, geometry, disc, matrix_free=True)
    assert built.unassembled and isinstance(built.A, SystemOperator)
    assert built.preconditioner is not None and built.nnz == built.preconditioner.nnz
    assert built.boundary_rows is None and built.row_scale is None
    assembled = assemble_system(problem, geometry, disc)
    x = np.linspace(0.0, 1.0, problem.cloud.n)
    np.testing.assert_allclose(built.A @ x, assembled.A @ x, rtol=1e-10, atol=1e-10)
