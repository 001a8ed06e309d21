"""Linear solvers for the assembled systems, each followed by a check of the true residual.

- ``"direct"``: SuperLU (scipy.sparse.linalg.splu, COLAMD ordering).
- ``"amg"``: pyamg smoothed aggregation (restriction P^T, :data:`AMG_SYMMETRY`), built on A less its
  weak off-diagonals (:func:`filtered_matrix`), one W-cycle as the preconditioner of GMRES (default)
  or BiCGSTAB on A itself — the matrices of the corrected schemes are not symmetric. A matrix-free A
  (a LinearOperator, :class:`~anisph.system.boundary.SystemOperator`) comes with the matrix the
  hierarchy is built on.
- ``"auto"``: direct while nnz(A) <= :data:`DIRECT_MAX_NNZ`, AMG-Krylov above.

GMRES runs its restart cycles one at a time and checks the true residual after each: it stops at
0.1 ``tol``, or where a cycle leaves the residual above :data:`STALL` of the previous one's
(round-off, or a preconditioner that no longer helps), and says so (``info["stalled"]``).
Every solve computes ||b - A x|| / ||b|| afterwards; above ``tol`` it raises
:class:`~anisph.core.exceptions.SolverError` with the residual history, never returns silently.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from ..core import compiled
from ..core.compiled.filtered import filtered_csr
from ..core.exceptions import SolverError

DIRECT_MAX_NNZ = 600_000
"""``solver="auto"`` uses SuperLU up to this many nonzeros: about 4000 particles of a 2D
lukyanov-vuik system at eta = 2, where SuperLU and AMG-GMRES cost about the same
(benchmarks/README.md, "Solver defaults")."""

FILTER_THETA = 0.1
"""The AMG hierarchy is built on A less its off-diagonals weaker than FILTER_THETA times the row's
largest (lumped into the diagonal); the Krylov method iterates on A itself. The corrected schemes'
two-step part fills 4h stencils (167 nonzeros per row in 2D at eta = 2) with many small entries,
which make smoothed aggregation on A itself an order of magnitude dearer to set up, for more
iterations (benchmarks/README.md, "Solver defaults")."""

FILTER_BLOCK = 1 << 20
"""Matrix entries per block of :func:`filtered_matrix`."""

AMG_STRENGTH = None
"""Strength of connection on the filtered matrix: None, every stored entry is strong (the filter
already removed the weak couplings; pyamg's "symmetric" test with theta 0 kept the same entries
at twice the setup cost, mostly copies of the matrix)."""

AMG_SYMMETRY = "symmetric"
"""The hierarchy's restriction is P^T ("symmetric"): the filtered matrices are close to symmetric
and it is only the preconditioner (GMRES iterates on A itself). Against pyamg's "nonsymmetric"
(R smoothed with A^T) it needs the same iterations within a few, at a cheaper setup
(benchmarks/README.md, "Solver defaults")."""

AMG_SMOOTHERS = (
    ("gauss_seidel", {"sweep": "forward"}),
    ("gauss_seidel", {"sweep": "backward"}),
)
"""Pre- and post-smoother of the hierarchy: one forward Gauss-Seidel sweep down, one backward up
(a symmetric cycle with half of pyamg's default sweeps, which are symmetric both ways): about the
same iterations for a quarter less time per cycle (benchmarks/README.md, "Solver defaults")."""

AMG_CYCLE = "W"
"""Multigrid cycle of the preconditioner. The hierarchy on the filtered matrix is thin (operator
complexity ~1.04), so a W-cycle costs about a V-cycle and holds the iteration count as N grows
(benchmarks/README.md, "Solver defaults")."""

SOLVERS = ("auto", "direct", "amg")
KRYLOV = ("gmres", "bicgstab")


def solve_linear(
    A: sp.spmatrix | spla.LinearOperator,
    b: NDArray[np.float64],
    solver: str = "auto",
    tol: float = 1e-10,
    maxiter: int | None = None,
    krylov: str = "gmres",
    preconditioner: sp.spmatrix | None = None,
    filtered: bool = False,
    monitor: Callable[[float], Any] | None = None,
    row_scale: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], dict[str, Any]]:
    """Solve A x = b; returns (x, info) with info: solver, iterations, residual, residuals,
    setup/solve time.

    ``row_scale`` s (N,): where diag(s) A, less its identity rows (Dirichlet) and their columns
    (moved to the right-hand side), is symmetric with a positive diagonal (a conservative scheme:
    s = the volumes), "amg" solves that reduced system with AMG-preconditioned CG instead of GMRES
    on A (``info["reduced"]``); otherwise s is ignored.

    ``preconditioner`` is the sparse matrix the AMG hierarchy is built on after
    :func:`filtered_matrix` (default: A itself), or as it is with ``filtered``; a LinearOperator
    ``A`` (a matrix-free system, :class:`~anisph.system.boundary.SystemOperator`) needs one and is
    solved with "amg" ("auto" means "amg" then). ``monitor`` receives the relative residual of every
    Krylov iteration (the one the method tracks: preconditioned for GMRES). Raises SolverError when
    the true relative residual ||b - A x|| / ||b|| exceeds ``tol``.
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
    if sp.issparse(A):
        A = sp.csr_matrix(A)
        if solver == "auto":
            solver = "direct" if A.nnz <= DIRECT_MAX_NNZ else "amg"
    elif isinstance(A, spla.LinearOperator):
        if solver == "direct":
            raise ValueError("solver='direct' needs an assembled matrix A, got a LinearOperator")
        if preconditioner is None:
            raise ValueError(
                "a LinearOperator A needs preconditioner= (the sparse matrix AMG is built on)"
            )
        solver = "amg"
    else:
        raise TypeError(f"A must be a sparse matrix or a LinearOperator, got {type(A).__name__}")
    if preconditioner is not None and not (
        sp.issparse(preconditioner) and preconditioner.shape == A.shape
    ):
        raise ValueError(
            f"preconditioner must be a sparse matrix of shape {A.shape}, got "
            f"{type(preconditioner).__name__} "
            f"of shape {getattr(preconditioner, 'shape', None)}"
        )
    bnorm = float(np.linalg.norm(b))
    if bnorm == 0.0:
        return np.zeros_like(b), {
            "solver": solver,
            "iterations": 0,
            "residual": 0.0,
            "residuals": [0.0],
            "setup_time": 0.0,
            "solve_time": 0.0,
        }
    reduced = (
        _symmetric_reduction(A, b, row_scale)
        if solver == "amg" and row_scale is not None and sp.issparse(A) and preconditioner is None
        else None
    )
    if solver == "direct":
        x, info = _direct(A, b)
    elif reduced is not None:
        K, rhs_u, unknown = reduced
        # The hierarchy is built on K itself: a row-wise filter would make the preconditioner,
        # and so CG, nonsymmetric. CG runs to 0.1 tol (_krylov) as the other methods do; the
        # whole system's true residual is checked below.
        x_u, info = _amg(K, rhs_u, tol, maxiter, "cg", K, monitor)
        info["reduced"] = int(unknown.sum())
        x = b.astype(np.float64, copy=True)
        x[unknown] = x_u
    else:
        t0 = time.perf_counter()
        base = A if preconditioner is None else preconditioner
        base = base if filtered else filtered_matrix(base, FILTER_THETA)
        t_filter = time.perf_counter() - t0
        x, info = _amg(A, b, tol, maxiter, krylov, base, monitor)
        info["setup_time"] += t_filter
    finite = bool(np.isfinite(x).all())
    residual = float(np.linalg.norm(b - A @ x)) / bnorm if finite else float("inf")
    info["residual"] = residual
    # The residual cannot be computed below round-off of A x: eps || |A| |x| || / ||b||, which
    # exceeds tol when ||b|| is small next to the operator (Dirichlet data against rows of order
    # m / dx^2 across a contrast). A solve at that floor is accurate to round-off.
    floor = (
        _residual_floor(A, x, bnorm) if finite and tol >= FLOOR_MIN_TOL and residual > tol else 0.0
    )
    info["residual_floor"] = floor
    if not residual <= max(tol, floor):
        history = info["residuals"] + [residual]
        stalled = (
            f" (stalled: a restart cycle of {RESTART} left the true residual above {STALL:g} of "
            "the previous cycle's)"
            if info.get("stalled")
            else ""
        )
        raise SolverError(
            f"{info['solver']} solve did not reach tol={tol:g}: true relative residual "
            f"{residual:.3g} after {info['iterations']} iterations{stalled}. "
            + failure_advice(residual, direct=info["solver"] == "direct"),
            residuals=history,
            solver=info["solver"],
        )
    return x, info


ITERATIVE_ADVICE = (
    "a larger maxiter or a looser tol, or solver='direct' (up to a few 1e5 particles)"
)
"""What :func:`failure_advice` suggests after an iterative solve missed its tolerance."""


def failure_advice(residual: float, direct: bool, iterative: str = ITERATIVE_ADVICE) -> str:
    """What to try after a solve missed its tolerance with the true relative residual
    ``residual``: "Try ..." (the end of a :class:`~anisph.core.exceptions.SolverError`'s message).

    Parameters
    ----------
    residual : ||b - A x|| / ||b|| reached; above 0.1 the advice adds that a stalled residual
        points at the discrete operator rather than at the solver
    direct : the solve was a factorisation (its failure means data, not iterations)
    iterative : the alternatives of an iterative solve (the distributed solver's name PETSc's
        options)
    """
    advice = (
        iterative
        if not direct
        else "a looser tol, or check that the problem determines p (boundary data on a "
        "connected cloud)"
    )
    stalled = (
        "; a residual that stalls near 1 means the discrete operator itself is unstable for "
        "this medium (jumps of M: scheme='voronoi' is conservative and monotone at any "
        "contrast)"
        if residual > 0.1
        else ""
    )
    return f"Try {advice}{stalled}"


FLOOR_MIN_TOL = 1e-12
"""A tol below this asks for more than round-off: the floor is not applied, the solve fails."""

ROUNDOFF_FACTOR = 64.0
"""The accepted residual floor in machine epsilons of || |A| |x| || / ||b|| (solve_linear)."""


def _residual_floor(A: Any, x: NDArray[np.float64], bnorm: float) -> float:
    if not sp.issparse(A):
        return 0.0
    magnitude = float(np.linalg.norm(abs(A) @ np.abs(x)))
    return ROUNDOFF_FACTOR * float(np.finfo(np.float64).eps) * magnitude / bnorm


def filtered_matrix(A: sp.csr_matrix, theta: float) -> sp.csr_matrix:
    """A without its weak off-diagonals |a_IJ| < theta max_K |a_IK| (K != I), each added to the
    diagonal (row sums kept)."""
    A = sp.csr_matrix(A)
    if compiled.enabled():
        indptr, indices, data = filtered_csr(A.indptr, A.indices, A.data, theta)
        out = sp.csr_matrix((data, indices, indptr), shape=A.shape)
        # Sorted rows on both paths: pyamg's aggregation follows the column order (measured, 1e5
        # seed system: 19 GMRES iterations sorted, 21-23 in accumulation orders).
        out.sort_indices()
        return out
    n = A.shape[0]
    indptr = A.indptr.astype(np.int64)
    keep = np.empty(A.nnz, dtype=bool)
    lumped = np.zeros(n)
    # Row blocks of about FILTER_BLOCK entries: block-sized temporaries are recycled, nnz-sized
    # ones cost fresh pages (more than the arithmetic).
    start = 0
    while start < n:
        stop = int(np.searchsorted(indptr, indptr[start] + FILTER_BLOCK, side="right"))
        stop = min(max(stop - 1, start + 1), n)
        a, b = indptr[start], indptr[stop]
        counts = np.diff(indptr[start : stop + 1])
        rows = np.repeat(np.arange(start, stop, dtype=A.indices.dtype), counts)
        magnitude = np.abs(A.data[a:b])
        magnitude[A.indices[a:b] == rows] = 0.0
        top = np.zeros(stop - start)
        nonempty = counts > 0
        top[nonempty] = np.maximum.reduceat(magnitude, (indptr[start:stop] - a)[nonempty])
        weak = magnitude < np.repeat(theta * top, counts)
        weak &= magnitude > 0.0
        np.logical_not(weak, out=keep[a:b])
        if nonempty.any():
            lumped[start:stop][nonempty] = np.add.reduceat(
                np.where(weak, A.data[a:b], 0.0), (indptr[start:stop] - a)[nonempty]
            )
        start = stop
    new_indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(
        np.add.reduceat(keep, indptr[:-1], dtype=np.int64) * (np.diff(indptr) > 0),
        out=new_indptr[1:],
    )
    strong = sp.csr_matrix((A.data[keep], A.indices[keep], new_indptr), shape=A.shape)
    out = sp.csr_matrix(strong + sp.diags(lumped))
    out.sort_indices()
    return out


REFINEMENT_STEPS = 3
"""Iterative-refinement steps after the LU solve (stopped early when one fails to halve the
residual)."""


def _direct(A: sp.csr_matrix, b: NDArray[np.float64]) -> tuple[NDArray[np.float64], dict[str, Any]]:
    t0 = time.perf_counter()
    try:
        lu = spla.splu(A.tocsc(), permc_spec="COLAMD")
    except RuntimeError as exc:
        raise SolverError(
            f"direct solve failed: {exc} (is the matrix singular?)", solver="direct"
        ) from None
    t1 = time.perf_counter()
    x = lu.solve(b)
    # Rows of very different scales (identity boundary rows next to rows of order m / dx^2 across
    # a contrast) leave LU a residual of 1e-12..1e-10; iterative refinement recovers round-off.
    norm_b = float(np.linalg.norm(b)) or 1.0
    residual = float(np.linalg.norm(b - A @ x)) / norm_b
    steps = 0
    while steps < REFINEMENT_STEPS and residual > 1e-15:
        candidate = x + lu.solve(b - A @ x)
        better = float(np.linalg.norm(b - A @ candidate)) / norm_b
        if not better < 0.5 * residual:
            break
        x, residual, steps = candidate, better, steps + 1
    t2 = time.perf_counter()
    return x, {
        "solver": "direct",
        "refinement_steps": steps,
        "iterations": 1,
        "residuals": [],
        "setup_time": t1 - t0,
        "solve_time": t2 - t1,
    }


def _amg(
    A: sp.csr_matrix | spla.LinearOperator,
    b: NDArray[np.float64],
    tol: float,
    maxiter: int | None,
    krylov: str,
    base: sp.spmatrix,
    monitor: Callable[[float], Any] | None = None,
) -> tuple[NDArray[np.float64], dict[str, Any]]:
    import pyamg

    t0 = time.perf_counter()
    ml = pyamg.smoothed_aggregation_solver(
        base,
        symmetry=AMG_SYMMETRY,
        strength=AMG_STRENGTH,
        smooth=("jacobi", {"weighting": "local"}),
        improve_candidates=None,
        max_coarse=1000,
        presmoother=AMG_SMOOTHERS[0],
        postsmoother=AMG_SMOOTHERS[1],
    )
    # pyamg leaves the coarse operators and transfers in BSR format (1 x 1 blocks here), whose
    # Gauss-Seidel and products are slower than CSR's: 1e6 seed system, one W-cycle 0.25 s
    # instead of 0.32 s, GMRES 13.4 s instead of 14.8 s, the same iterations.
    for level in ml.levels:
        for name in ("A", "P", "R"):
            if hasattr(level, name):
                setattr(level, name, sp.csr_matrix(getattr(level, name)))
    t1 = time.perf_counter()
    history: list[float] = []

    def record(residual: float) -> None:
        history.append(float(residual))
        if monitor is not None:
            monitor(float(residual))

    maxit = 500 if maxiter is None else int(maxiter)
    M = ml.aspreconditioner(cycle=AMG_CYCLE)
    threads = contextlib.nullcontext() if sp.issparse(A) else compiled.exclusive_threads()
    with threads:
        x, stalled = _krylov(A, b, M, tol, maxit, krylov, record)
    t2 = time.perf_counter()
    return x, {
        "solver": f"amg-{krylov}",
        "iterations": len(history),
        "residuals": history,
        "stalled": stalled,
        "setup_time": t1 - t0,
        "solve_time": t2 - t1,
        "levels": len(ml.levels),
        "cycle": AMG_CYCLE,
        "operator_complexity": float(ml.operator_complexity()),
    }


RESTART = 50
"""GMRES restart length (50 vectors of N floats: 400 MB at 1e6 unknowns)."""

STALL = 0.9
"""A GMRES restart cycle that leaves the true residual above this fraction of the previous
cycle's has stalled (round-off of A x, or a preconditioner that no longer helps): the iteration
stops there and the true-residual check of :func:`solve_linear` decides."""

SYMMETRY_TOL = 1e-10
"""Largest |K - K^T| relative to max |K| for the reduced system of :func:`solve_linear` to count
as symmetric."""


def _symmetric_reduction(
    A: sp.csr_matrix, b: NDArray[np.float64], scale: NDArray[np.float64]
) -> tuple[sp.csr_matrix, NDArray[np.float64], NDArray[np.bool_]] | None:
    """(K, rhs, unknown) with K = (diag(s) A)[U, U], rhs = (s b)[U] - (diag(s) A)[U, D] b[D], D
    the identity rows; None unless K is symmetric with a positive diagonal."""
    counts = np.diff(A.indptr)
    diag = A.diagonal()
    # One stored entry and a unit diagonal: that entry is the diagonal, an identity row.
    fixed = (counts == 1) & (diag == 1.0)
    unknown = ~fixed
    if not unknown.any() or not (np.isfinite(scale).all() and (scale[unknown] > 0).all()):
        return None
    rows = sp.csr_matrix(sp.diags(scale) @ A)[unknown]
    K = rows[:, unknown].tocsr()
    if not (K.diagonal() > 0).all():
        return None
    size = float(np.abs(K.data).max()) if K.nnz else 0.0
    gap = abs(K - K.T)
    if gap.nnz and float(gap.data.max()) > SYMMETRY_TOL * size:
        return None
    rhs = scale[unknown] * b[unknown] - rows[:, fixed] @ b[fixed]
    K.sort_indices()
    return K, rhs, unknown


def _krylov(
    A: sp.csr_matrix | spla.LinearOperator,
    b: NDArray[np.float64],
    M: spla.LinearOperator,
    tol: float,
    maxit: int,
    krylov: str,
    record: Callable[[float], None],
) -> tuple[NDArray[np.float64], bool]:
    """x and whether the iteration stalled (GMRES: a restart cycle that left the true residual
    above :data:`STALL` of the previous cycle's)."""
    # Krylov's own stopping test uses the preconditioned (GMRES) or recursive (BiCGSTAB) residual;
    # iterate a little past tol and let the true-residual check decide.
    bnorm = float(np.linalg.norm(b))
    if krylov == "gmres":
        # Restart cycles one at a time, each judged by the true residual: at 1e6 particles the
        # preconditioned residual of the second cycle after a converged first one sits at the
        # round-off of A x, and GMRES(50) iterated there ten times as long as the solve took.
        count = [0]

        def counted(residual: float) -> None:
            count[0] += 1
            record(residual)

        x = np.zeros_like(b)
        last, target = 1.0, 0.1 * tol
        while count[0] < maxit:
            start, cycle = count[0], min(RESTART, maxit - count[0])
            x, _ = spla.gmres(
                A,
                b,
                x0=x,
                M=M,
                rtol=target,
                atol=0.0,
                restart=cycle,
                maxiter=1,
                callback=counted,
                callback_type="pr_norm",
            )
            true = float(np.linalg.norm(b - A @ x)) / bnorm
            if true <= 0.1 * tol:
                break
            used = count[0] - start
            if used:
                if true > STALL * last:
                    return x, True
                last = true
            if used < cycle:
                # The preconditioned residual met the target and the true one did not: ask the
                # next cycle for that much more (scipy's own restarts adapt the same way).
                target *= 0.1 * tol / true
                if target < float(np.finfo(np.float64).eps):
                    return x, True
        return x, False

    def residual(xk: NDArray[np.float64]) -> None:
        record(float(np.linalg.norm(b - A @ xk)) / bnorm)

    if krylov == "cg":
        x, _ = spla.cg(A, b, M=M, rtol=0.1 * tol, atol=0.0, maxiter=maxit, callback=residual)
        return x, False
    x, _ = spla.bicgstab(A, b, M=M, rtol=0.1 * tol, atol=0.0, maxiter=maxit, callback=residual)
    return x, False
