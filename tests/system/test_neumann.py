"""Neumann rows: positive flux stencils (monotone) and the gradient-based ones."""

import warnings

import numpy as np
import pytest

import anisph
from anisph.analysis import monotonicity as mono
from anisph.cases import get_case
from anisph.system.neumann import _corner_weights, neumann_rows, positive_rows

M_ANISO = anisph.TensorField.rotated(30.0, (1.0, 0.1))


def problem_on(cloud, mobility, neumann_on=None):
    return anisph.Problem(
        cloud,
        mobility,
        0.0,
        0.0,
        0.0,
        neumann_on=neumann_on
        if neumann_on is not None
        else cloud.boundary & (cloud.points[:, 0] == 1.0),
    )


def _exact_problem(cloud, tensor, neumann_on, degree):
    """Problem with the data of p = x^T Q x / 2 + c . x (degree 2) or c . x (degree 1)."""
    q = np.array([[0.8, -0.3], [-0.3, -0.5]]) if degree == 2 else np.zeros((2, 2))
    c = np.array([0.7, -1.2])

    def p(x):
        return 0.5 * np.einsum("na,ab,nb->n", x, q, x) + x @ c

    def flux(x, normals):
        return -np.einsum("na,ab,nb->n", normals, tensor, x @ q + c)

    problem = anisph.Problem(
        cloud,
        tensor,
        -np.trace(tensor @ q),
        p,
        flux,
        dirichlet_on=cloud.boundary & ~neumann_on,
        neumann_on=neumann_on,
    )
    return problem, p


@pytest.mark.parametrize("jitter", [0.0, 0.3])
@pytest.mark.parametrize("tensor", [M_ANISO, anisph.TensorField.rotated(67.5, (1.0, 1e-3))])
def test_positive_rows_are_positive_and_consistent(jitter, tensor):
    # Balance rows (the PDE with the condition folded in) are exact for quadratic p, flux rows
    # (first moments only) for linear p; both are weakly dominant Z-matrix rows.
    cloud = anisph.lattice((25, 25))
    if jitter:
        cloud = anisph.jitter(cloud, jitter, seed=4)
    m = tensor.evaluate(cloud.points[:1])[0]
    x = cloud.points
    right = cloud.boundary & ((x[:, 0] == 1.0) | (x[:, 1] == 1.0))
    for degree in (1, 2):
        problem, p = _exact_problem(cloud, m, right, degree)
        rows = positive_rows(problem, anisph.Geometry(cloud))
        R, info = rows.matrix, rows.diagnostics
        assert info["neumann_fallback"] == []
        balance = info["neumann_balance_rows"]
        assert balance >= right.sum() - 4, "all but a few corner rows are balance rows"
        dense = R.toarray()
        for k, I in enumerate(np.flatnonzero(right)):
            assert (np.delete(dense[k], I) >= 0).all() and dense[k, I] < 0
            # Zero row sum, less the weights of boundary points (Dirichlet data): dominant.
            assert dense[k].sum() < 1e-12 * np.abs(dense[k]).max()
        residual = np.abs(R @ p(x) - rows.rhs)
        scale = np.abs(R).max(axis=1).toarray().ravel()
        if degree == 1 or balance == right.sum():
            assert (residual <= 1e-9 * scale).all()
        else:
            assert np.sort(residual / scale)[balance - 1] <= 1e-9


def test_positive_rows_keep_the_wells_case_monotone():
    problem = get_case("wells").problem(anisph.lattice((33, 33)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", anisph.AnisphWarning)
        sol = anisph.solve(
            problem, "mfdm", solver="direct", neumann_rows="positive", max_radius=8.0
        )
    cert = mono.certificate(sol.matrix)
    assert cert.is_z_matrix and cert.is_m_matrix
    p = sol.pressure[~problem.dirichlet_mask]
    assert p.min() >= 0.0 and p.max() <= 1.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", anisph.AnisphWarning)
        gradient = anisph.solve(
            problem, "mfdm", solver="direct", neumann_rows="quadratic", max_radius=8.0
        )
    assert not mono.certificate(gradient.matrix).is_z_matrix
    # mfdm's own Neumann rows are the positive ones.
    default = anisph.solve(problem, "mfdm", solver="direct")
    assert default.info["neumann_rows"] == "positive"
    assert mono.certificate(default.matrix).is_m_matrix


def test_corner_weights_point_into_the_corner():
    # The wells tensor at the corner (1, 0): -M n with the averaged normal leaves the corner.
    m = anisph.TensorField.rotated(67.5, (1.0, 1e-3)).evaluate(np.zeros((1, 2)))[0]
    normals = np.array([[1.0, 0.0], [0.0, -1.0]])
    average = normals.sum(axis=1) / np.sqrt(2.0)
    assert ((-m @ average) @ normals > 0).any()
    alpha = _corner_weights(m, normals)
    assert alpha is not None and (alpha >= 0).all()
    assert ((-m @ normals @ alpha) @ normals < 0).all()


def test_pure_neumann_rows_have_no_fallback_at_corners():
    cloud = anisph.lattice((17, 17))
    mobility = anisph.TensorField.rotated(30.0, (1.0, 1e-3))
    problem = anisph.Problem(cloud, mobility, 0.0, neumann=0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", anisph.AnisphWarning)
        rows = positive_rows(problem, anisph.Geometry(cloud))
        R, info = rows.matrix, rows.diagnostics
    assert info["neumann_fallback"] == []
    dense = R.toarray()
    for k, I in enumerate(np.flatnonzero(cloud.boundary)):
        assert dense[k, I] < 0, "every row is a nonzero positive stencil"
        assert (np.delete(dense[k], I) >= 0).all()
    # Consistent: constants and, with zero data, nothing else is forced.
    np.testing.assert_allclose(R @ np.ones(cloud.n), 0.0, atol=1e-9 * np.abs(dense).max())
    np.testing.assert_allclose(rows.rhs, 0.0)


def test_positive_rows_converge_first_order():
    errs, hs = [], []
    pi = np.pi
    for n in (16, 32, 64):
        cloud = anisph.lattice((n + 1, n + 1))

        def p(x):
            return np.sin(pi * x[:, 0]) * np.sin(pi * x[:, 1]) + x[:, 0]

        def u(x):
            return -np.stack(
                [
                    pi * np.cos(pi * x[:, 0]) * np.sin(pi * x[:, 1]) + 1.0,
                    pi * np.sin(pi * x[:, 0]) * np.cos(pi * x[:, 1]),
                ],
                1,
            )

        right = cloud.boundary & (cloud.points[:, 0] == 1.0)
        problem = anisph.Problem(
            cloud,
            1.0,
            lambda x: 2 * pi**2 * np.sin(pi * x[:, 0]) * np.sin(pi * x[:, 1]),
            p,
            lambda x, nrm: np.einsum("ij,ij->i", u(x), nrm),
            neumann_on=right,
            exact_pressure=p,
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", anisph.AnisphWarning)
            sol = anisph.solve(problem, "mfdm", neumann_rows="positive")
        errs.append(anisph.errors(sol)["e_p"])
        hs.append(1.0 / n)
    assert np.polyfit(np.log(hs), np.log(errs), 1)[0] >= 0.9


def test_unknown_rows_method():
    cloud = anisph.lattice((9, 9))
    problem = problem_on(cloud, 1.0)
    with pytest.raises(ValueError, match="neumann_rows must be one of"):
        neumann_rows(problem, anisph.Geometry(cloud), "upwind")
    with pytest.raises(ValueError, match="neumann_rows must be one of"):
        anisph.solve(problem, neumann_rows="upwind")


@pytest.mark.parametrize("method", ["quadratic", "sph"])
def test_flux_rows_are_the_normal_flux_of_the_flux_operator(method):
    from anisph.system.flux import flux_operator
    from anisph.system.neumann import flux_rows

    cloud = anisph.jitter(anisph.lattice((15, 14)), 0.2, seed=2)
    problem = problem_on(cloud, M_ANISO, cloud.boundary & (cloud.points[:, 0] == 1.0))
    geo = anisph.Geometry(cloud, 2.0, "cubic", "quadratic")
    R = flux_rows(problem, geo, method)
    rows = np.flatnonzero(problem.neumann_mask)
    F = flux_operator(geo, problem.mobility_values, method).toarray().reshape(cloud.n, 2, cloud.n)
    want = np.einsum("ka,kaj->kj", cloud.normals[rows], F[rows])
    np.testing.assert_allclose(R.toarray(), want, atol=1e-12 * np.abs(want).max())
    # The rows annihilate constants and give -(M grad p) . n exactly for linear p.
    c = np.array([0.7, -1.3])
    np.testing.assert_allclose(R @ np.ones(cloud.n), 0.0, atol=1e-10)
    np.testing.assert_allclose(
        R @ (cloud.points @ c),
        -cloud.normals[rows] @ (M_ANISO.evaluate(cloud.points[:1])[0] @ c),
        atol=1e-9,
    )
