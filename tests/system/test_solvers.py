"""Linear solvers: every path reaches its tolerance, and a missed tolerance raises SolverError."""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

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


def test_gmres_stops_where_a_restart_cycle_stalls():
    # GMRES(m) makes no progress on the cyclic shift of n > m unknowns from b = e_1 (its Krylov
    # space of dimension m misses the solution): one cycle, then the stall is reported instead
    # of iterating to maxiter.
    n = 3 * solvers.RESTART
    shift = sp.csr_matrix((np.ones(n), (np.arange(n), (np.arange(n) + 1) % n)), shape=(n, n))
    b = np.zeros(n)
    b[0] = 1.0
    identity = spla.LinearOperator((n, n), matvec=lambda v: v)
    history: list[float] = []
    x, stalled = solvers._krylov(shift, b, identity, 1e-8, 500, "gmres", history.append)
    assert stalled and len(history) == solvers.RESTART
    assert np.linalg.norm(b - shift @ x) == pytest.approx(1.0)


def test_a_converged_cycle_is_not_iterated_to_round_off():
    # The true residual decides after every restart cycle: a well-preconditioned solve stops
    # within its first cycle even at a tolerance near round-off.
    case = anisph.cases.get_case("seed")
    seed = anisph.solve(
        case.problem(anisph.jitter(anisph.lattice((61, 61)), 0.3)), scheme="full-moment", tol=1e-8
    )
    A, b = seed.matrix, seed.rhs
    x, info = solve_linear(A, b, solver="amg", tol=1e-12)
    assert info["residual"] <= 1e-12 and not info["stalled"]
    assert info["iterations"] < solvers.RESTART


def test_gmres_keeps_restarting_while_each_cycle_makes_progress():
    # Eigenvalues spread over four decades: GMRES(50) without a preconditioner needs several
    # cycles, each cutting the true residual well below STALL of the last; none is a stall.
    n = 2000
    A = sp.diags(np.logspace(0, 4, n)).tocsr()
    b = np.ones(n)
    identity = spla.LinearOperator((n, n), matvec=lambda v: v)
    history: list[float] = []
    x, stalled = solvers._krylov(A, b, identity, 1e-8, 5000, "gmres", history.append)
    assert not stalled and len(history) > 2 * solvers.RESTART
    assert np.linalg.norm(b - A @ x) / np.linalg.norm(b) <= 1e-9
