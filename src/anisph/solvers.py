"""Linear solvers for the assembled systems, each followed by a check of the true residual.

- ``"direct"``: SuperLU (scipy.sparse.linalg.splu, COLAMD ordering).
- ``"amg"``: pyamg smoothed aggregation (symmetry="nonsymmetric", evolution strength) as the
  preconditioner of GMRES (default) or BiCGSTAB — the matrices of the corrected schemes are not
  symmetric.
- ``"auto"``: direct while nnz(A) <= :data:`DIRECT_MAX_NNZ`, AMG-Krylov above.

Every solve computes ||b - A x|| / ||b|| afterwards; above ``tol`` it raises
:class:`~anisph.exceptions.SolverError` with the residual history, never returns silently.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from .exceptions import SolverError

DIRECT_MAX_NNZ = 600_000
"""``solver="auto"`` uses SuperLU up to this many nonzeros: about 4000 particles of a 2D lukyanov-vuik
system at eta = 2, where SuperLU and AMG-GMRES cost the same (measured: 81^2 particles, 1.0e6 nonzeros:
SuperLU 2.3 s, AMG-GMRES 1.4 s; 161^2, 4.3e6 nonzeros: SuperLU 31 s, AMG-GMRES 4.5 s)."""

SOLVERS = ("auto", "direct", "amg")
KRYLOV = ("gmres", "bicgstab")


def solve_linear(
    A: sp.spmatrix,
    b: NDArray[np.float64],
    solver: str = "auto",
    tol: float = 1e-10,
    maxiter: int | None = None,
    krylov: str = "gmres",
) -> tuple[NDArray[np.float64], dict[str, Any]]:
    """Solve A x = b; returns (x, info) with info: solver, iterations, residual, residuals, setup/solve time.

    Raises SolverError when the true relative residual ||b - A x|| / ||b|| exceeds ``tol``.
    """
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {', '.join(SOLVERS)}, got {solver!r}")
    if krylov not in KRYLOV:
        raise ValueError(f"krylov must be one of {', '.join(KRYLOV)}, got {krylov!r}")
    tol = float(tol)
    if not (0 < tol < 1):
        raise ValueError(f"tol must lie in (0, 1), got {tol}")
    if maxiter is not None and (not isinstance(maxiter, (int, np.integer)) or maxiter < 1):
        raise ValueError(f"maxiter must be a positive integer, got {maxiter!r}")
    A = sp.csr_matrix(A)
    if solver == "auto":
        solver = "direct" if A.nnz <= DIRECT_MAX_NNZ else "amg"
    bnorm = float(np.linalg.norm(b))
    if bnorm == 0.0:
        return np.zeros_like(b), {"solver": solver, "iterations": 0, "residual": 0.0, "residuals": [0.0],
                                  "setup_time": 0.0, "solve_time": 0.0}
    if solver == "direct":
        x, info = _direct(A, b)
    else:
        x, info = _amg(A, b, tol, maxiter, krylov)
    residual = float(np.linalg.norm(b - A @ x)) / bnorm if np.isfinite(x).all() else float("inf")
    info["residual"] = residual
    if not residual <= tol:
        history = info["residuals"] + [residual]
        raise SolverError(
            f"{info['solver']} solve did not reach tol={tol:g}: true relative residual {residual:.3g} "
            f"after {info['iterations']} iterations",
            residuals=history,
            solver=info["solver"],
        )
    return x, info


def _direct(A: sp.csr_matrix, b: NDArray[np.float64]) -> tuple[NDArray[np.float64], dict[str, Any]]:
    t0 = time.perf_counter()
    try:
        lu = spla.splu(A.tocsc(), permc_spec="COLAMD")
    except RuntimeError as exc:
        raise SolverError(f"direct solve failed: {exc} (is the matrix singular?)", solver="direct") from None
    t1 = time.perf_counter()
    x = lu.solve(b)
    t2 = time.perf_counter()
    return x, {"solver": "direct", "iterations": 1, "residuals": [], "setup_time": t1 - t0, "solve_time": t2 - t1}


def _amg(
    A: sp.csr_matrix, b: NDArray[np.float64], tol: float, maxiter: int | None, krylov: str
) -> tuple[NDArray[np.float64], dict[str, Any]]:
    import pyamg

    t0 = time.perf_counter()
    ml = pyamg.smoothed_aggregation_solver(
        A,
        symmetry="nonsymmetric",
        strength=("evolution", {"k": 2, "proj_type": "D_A", "epsilon": 4.0}),
        max_coarse=500,
    )
    t1 = time.perf_counter()
    bnorm = float(np.linalg.norm(b))
    history: list[float] = []
    maxit = 500 if maxiter is None else int(maxiter)
    M = ml.aspreconditioner(cycle="V")
    # Krylov's own stopping test uses the preconditioned (GMRES) or recursive (BiCGSTAB) residual;
    # iterate a little past tol and let the true-residual check decide.
    if krylov == "gmres":
        restart = min(50, maxit)
        x, _ = spla.gmres(A, b, M=M, rtol=0.1 * tol, atol=0.0, restart=restart, maxiter=-(-maxit // restart),
                          callback=history.append, callback_type="pr_norm")
    else:

        def record(xk: NDArray[np.float64]) -> None:
            history.append(float(np.linalg.norm(b - A @ xk)) / bnorm)

        x, _ = spla.bicgstab(A, b, M=M, rtol=0.1 * tol, atol=0.0, maxiter=maxit, callback=record)
    t2 = time.perf_counter()
    return x, {
        "solver": f"amg-{krylov}",
        "iterations": len(history),
        "residuals": history,
        "setup_time": t1 - t0,
        "solve_time": t2 - t1,
        "levels": len(ml.levels),
        "operator_complexity": float(ml.operator_complexity()),
    }
