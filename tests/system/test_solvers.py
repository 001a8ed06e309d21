"""Linear solvers: every path reaches its tolerance, and a missed tolerance raises SolverError."""

import numpy as np
import pytest
import scipy.sparse as sp

import anisph
from anisph.system import solvers
from anisph.system.solvers import DIRECT_MAX_NNZ, solve_linear


def laplacian_2d(n: int) -> sp.csr_matrix:
    t = sp.diags([-1.0, 2.0, -1.0], [-1, 0, 1], shape=(n, n))
    eye = sp.identity(n)
    return sp.csr_matrix(sp.kron(t, eye) + sp.kron(eye, t))


def anisotropic_system(n: int = 41):
    cloud = anisph.lattice((n, n))
    M = anisph.TensorField.rotated(40.0, (1.0, 1e-3))
    sol = anisph.solve(anisph.Problem(cloud, M, 1.0, 0.0), "lukyanov-vuik", solver="direct")
    return sol.matrix, sol.rhs, sol.pressure


@pytest.mark.parametrize(
    "solver, krylov",
    [("direct", "gmres"), ("amg", "gmres"), ("amg", "bicgstab"), ("auto", "gmres")],
)
def test_paths_reach_tolerance(solver, krylov):
    A = laplacian_2d(30)
    rng = np.random.default_rng(1)
    x_true = rng.standard_normal(A.shape[0])
    b = A @ x_true
    x, info = solve_linear(A, b, solver=solver, tol=1e-10, krylov=krylov)
    assert np.linalg.norm(b - A @ x) / np.linalg.norm(b) <= 1e-10
    assert info["residual"] <= 1e-10
    np.testing.assert_allclose(x, x_true, atol=1e-6)


def test_auto_switches_on_size(monkeypatch):
    A = laplacian_2d(10)
    _, info = solve_linear(A, np.ones(A.shape[0]), solver="auto")
    assert A.nnz <= DIRECT_MAX_NNZ and info["solver"] == "direct"
    monkeypatch.setattr(solvers, "DIRECT_MAX_NNZ", A.nnz - 1)
    _, info = solve_linear(A, np.ones(A.shape[0]), solver="auto", tol=1e-8)
    assert info["solver"].startswith("amg")


@pytest.mark.parametrize("krylov", ["gmres", "bicgstab"])
def test_amg_converges_on_anisotropy_1e3(krylov):
    A, b, reference = anisotropic_system()
    x, info = solve_linear(A, b, solver="amg", tol=1e-10, krylov=krylov)
    assert info["iterations"] < 100
    np.testing.assert_allclose(x, reference, atol=1e-7 * np.abs(reference).max())


def test_missed_tolerance_raises_with_history():
    A, b, _ = anisotropic_system()
    with pytest.raises(anisph.SolverError) as err:
        solve_linear(A, b, solver="amg", tol=1e-12, maxiter=1)
    assert err.value.residuals, "the residual history is attached"
    assert err.value.residual > 1e-12
    assert "did not reach" in str(err.value)
    assert str(err.value).endswith(solvers.failure_advice(err.value.residual, direct=False))


def test_the_advice_follows_the_solver_and_the_residual():
    iterative = solvers.failure_advice(1e-6, direct=False)
    assert iterative == f"Try {solvers.ITERATIVE_ADVICE}" and "maxiter" in iterative
    direct = solvers.failure_advice(1e-6, direct=True)
    assert "maxiter" not in direct and "determines p" in direct
    assert "-ksp_max_it" in solvers.failure_advice(1e-6, direct=False, iterative="-ksp_max_it")
    # A residual that stays near 1 points at the operator, not at the solver.
    for direct in (False, True):
        assert "stalls near 1" in solvers.failure_advice(0.5, direct=direct)
        assert "stalls" not in solvers.failure_advice(0.05, direct=direct)


def test_singular_direct_raises():
    A = sp.csr_matrix(np.array([[1.0, -1.0], [-1.0, 1.0]]))
    with pytest.raises(anisph.SolverError):
        solve_linear(A, np.array([1.0, 0.0]), solver="direct")


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"solver": "cg"}, "solver must be"),
        ({"krylov": "cg"}, "krylov must be"),
        ({"tol": 0.0}, "tol"),
        ({"maxiter": 0}, "maxiter"),
    ],
)
def test_bad_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message):
        solve_linear(laplacian_2d(4), np.ones(16), **kwargs)


def test_zero_rhs_gives_zero():
    x, info = solve_linear(laplacian_2d(5), np.zeros(25))
    assert not x.any() and info["residual"] == 0.0


def test_filtered_matrix_lumps_weak_couplings_and_keeps_row_sums():
    A = sp.csr_matrix(
        np.array(
            [
                [4.0, -1.0, -0.05, 0.0],
                [-2.0, 5.0, 0.01, -1.0],
                [0.0, -3.0, 6.0, -0.2],
                [-1.0, 0.0, 0.0, 2.0],
            ]
        )
    )
    F = solvers.filtered_matrix(A, 0.1).toarray()
    expected = np.array(
        [
            [3.95, -1.0, 0.0, 0.0],
            [-2.0, 5.01, 0.0, -1.0],
            [0.0, -3.0, 5.8, 0.0],
            [-1.0, 0.0, 0.0, 2.0],
        ]
    )
    np.testing.assert_allclose(F, expected, atol=1e-15)
    np.testing.assert_allclose(F.sum(axis=1), A.toarray().sum(axis=1), atol=1e-15)
