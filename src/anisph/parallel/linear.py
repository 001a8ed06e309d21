"""The distributed system in PETSc: an MPIAIJ matrix from each rank's rows, and its solve with a
KSP, checked like the serial solver (:func:`anisph.system.solvers.solve_linear`).

- ``"direct"``: LU (MUMPS where PETSc has it, which it needs on several ranks), then iterative
  refinement as the serial direct solve does;
- ``"amg"``: GMRES (restart 50, right-preconditioned, so that it tracks the true residual) with
  algebraic multigrid built on the AMG matrix the serial solver would build on (A less its weak
  entries, :func:`anisph.system.solvers.filtered_matrix`), or CG where the system reduced to its
  unknowns and scaled by the volumes is symmetric (the conservative schemes, as in serial);
  the preconditioner is :data:`DEFAULT_PC` (GAMG, or hypre's BoomerAMG, ``-pc_type hypre``).

Every choice can be overridden from PETSc's options database (``-ksp_type``, ``-pc_type``,
``-pc_gamg_threshold``, ... in PETSC_OPTIONS or ``anisph solve --petsc-options``); the KSP reads
it last. The true relative residual ||b - A x|| / ||b|| is computed after every solve; above
``tol`` (and above the round-off floor, as in serial) the solve raises
:class:`~anisph.core.exceptions.SolverError` with the KSP's converged reason.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ..core.exceptions import SolverError
from ..system.solvers import (
    FLOOR_MIN_TOL,
    REFINEMENT_STEPS,
    ROUNDOFF_FACTOR,
    failure_advice,
)
from ._mpi import mpi, petsc

DEFAULT_PC = "gamg"
"""The multigrid preconditioner of ``solver="amg"`` unless the options database names another."""

GMRES_RESTART = 50
"""Krylov vectors kept by GMRES, as the serial solver."""

PETSC_ADVICE = (
    "a larger maxiter (-ksp_max_it) or a looser tol, another preconditioner (-pc_type hypre, "
    "-pc_type gamg -pc_gamg_threshold 0.02), or solver='direct' (-pc_type lu "
    "-pc_factor_mat_solver_type mumps)"
)
"""The alternatives :func:`~anisph.system.solvers.failure_advice` suggests after a PETSc Krylov
solve missed its tolerance: the serial ones, spelled as PETSc options."""

DEFAULT_MAXITER = 500
"""Krylov iteration limit when none is given, as the serial solver."""


def create_matrix(comm: Any, rows: sp.csr_matrix, first: int, n_global: int) -> Any:
    """The PETSc matrix (MPIAIJ; SeqAIJ on one rank) of this rank's rows ``rows`` (n_own,
    n_global), global row ``first`` onwards, preallocated exactly from the rows' entries in the
    rank's own column block (the diagonal part) and outside it."""
    PETSc = petsc()
    rows = sp.csr_matrix(rows)
    n = rows.shape[0]
    indptr = rows.indptr.astype(PETSc.IntType)
    cols = rows.indices.astype(PETSc.IntType)
    counts = np.diff(rows.indptr)
    owner = np.repeat(np.arange(n), counts)
    inside = (cols >= first) & (cols < first + n)
    d_nnz = np.bincount(owner, weights=inside, minlength=n).astype(PETSc.IntType)
    o_nnz = (counts - d_nnz).astype(PETSc.IntType)
    A = PETSc.Mat().create(comm=comm)
    A.setSizes(((n, n_global), (n, n_global)))
    A.setType(PETSc.Mat.Type.AIJ)
    A.setPreallocationNNZ((d_nnz, o_nnz))
    A.setValuesCSR(indptr, cols, np.ascontiguousarray(rows.data, dtype=PETSc.ScalarType))
    A.assemble()
    return A


def vector(comm: Any, values: NDArray[np.float64], n_global: int) -> Any:
    """A PETSc vector holding this rank's ``values`` (its block of a global vector)."""
    PETSc = petsc()
    v = PETSc.Vec().createMPI((len(values), n_global), comm=comm)
    v.setArray(np.ascontiguousarray(values, dtype=PETSc.ScalarType))
    return v


def reason_name(reason: int) -> str:
    """The name of a KSP converged reason (CONVERGED_RTOL, DIVERGED_ITS, ...)."""
    PETSc = petsc()
    for name in dir(PETSc.KSP.ConvergedReason):
        if not name.startswith("_") and getattr(PETSc.KSP.ConvergedReason, name) == reason:
            return name
    return str(reason)


def solve(
    comm: Any,
    A: Any,
    b: Any,
    *,
    solver: str,
    tol: float,
    maxiter: int | None,
    krylov: str = "gmres",
    symmetric: bool = False,
    preconditioner: Any = None,
    residual: Callable[[Any], float] | None = None,
    residual_floor: Callable[[Any], float] | None = None,
) -> tuple[Any, dict[str, Any]]:
    """Solve A x = b (PETSc objects) by ``solver`` ("direct" or "amg"; ``symmetric``: CG);
    returns x and info (solver, ksp and pc types, iterations, residual, converged reason,
    residuals, setup and solve times).

    ``residual(x)``: the true relative residual that decides (default ||b - A x|| / ||b||; the
    driver passes that of the unreduced system, as the serial solver checks it);
    ``residual_floor(x)``: its round-off floor (|| |A| |x| || / ||b|| times
    :data:`~anisph.system.solvers.ROUNDOFF_FACTOR` eps), consulted as in serial when the residual
    misses ``tol``. Raises SolverError when the residual misses ``tol`` and the floor.
    """
    PETSc = petsc()
    t0 = time.perf_counter()
    ksp = PETSc.KSP().create(comm=comm)
    ksp.setOperators(A, A if preconditioner is None else preconditioner)
    pc = ksp.getPC()
    maxit = DEFAULT_MAXITER if maxiter is None else int(maxiter)
    if solver == "direct":
        ksp.setType(PETSc.KSP.Type.PREONLY)
        pc.setType(PETSc.PC.Type.LU)
        if comm.Get_size() > 1 or PETSc.Sys.hasExternalPackage("mumps"):
            pc.setFactorSolverType("mumps")
    else:
        ksp.setType(
            PETSc.KSP.Type.CG if symmetric else {"gmres": "gmres", "bicgstab": "bcgs"}[krylov]
        )
        if not symmetric and krylov == "gmres":
            ksp.setGMRESRestart(GMRES_RESTART)
            ksp.setPCSide(PETSc.PC.Side.RIGHT)
        ksp.setNormType(PETSc.KSP.NormType.UNPRECONDITIONED)
        pc.setType(DEFAULT_PC)
        # The Krylov method's own test runs a decade past tol; the true residual decides.
        ksp.setTolerances(rtol=0.1 * tol, atol=0.0, max_it=maxit)
    ksp.setConvergenceHistory()
    ksp.setFromOptions()
    x = b.duplicate()
    x.set(0.0)
    ksp.setUp()
    t1 = time.perf_counter()
    ksp.solve(b, x)
    reason = int(ksp.getConvergedReason())
    iterations = int(ksp.getIterationNumber())
    history = [float(v) for v in ksp.getConvergenceHistory()]
    bnorm = b.norm()
    r = b.duplicate()

    def relative_residual(y: Any) -> float:
        A.mult(y, r)
        r.aypx(-1.0, b)
        return r.norm() / bnorm if bnorm > 0 else r.norm()

    current = relative_residual(x) if bnorm > 0 else 0.0
    steps = 0
    if ksp.getType() == PETSc.KSP.Type.PREONLY:
        # As the serial LU solve: refine while a step halves the residual.
        correction = x.duplicate()
        while steps < REFINEMENT_STEPS and current > 1e-15 and np.isfinite(current):
            A.mult(x, r)
            r.aypx(-1.0, b)
            ksp.solve(r, correction)
            candidate = x.copy()
            candidate.axpy(1.0, correction)
            better = relative_residual(candidate)
            if not better < 0.5 * current:
                break
            x, current, steps = candidate, better, steps + 1
    t2 = time.perf_counter()
    final = current if residual is None else float(residual(x))
    info: dict[str, Any] = {
        "solver": f"petsc-{ksp.getType()}-{pc.getType()}",
        "ksp_type": ksp.getType(),
        "pc_type": pc.getType(),
        "iterations": iterations if ksp.getType() != PETSc.KSP.Type.PREONLY else 1,
        "converged_reason": reason_name(reason),
        "residuals": [v / history[0] for v in history] if history and history[0] > 0 else history,
        "setup_time": t1 - t0,
        "solve_time": t2 - t1,
        "refinement_steps": steps,
    }
    if ksp.getType() == PETSc.KSP.Type.PREONLY:
        info["factor_solver"] = pc.getFactorSolverType()
    ksp.destroy()
    r.destroy()
    finite = bool(np.isfinite(final))
    floor = 0.0
    if finite and final > tol and tol >= FLOOR_MIN_TOL and residual_floor is not None:
        floor = float(residual_floor(x))
    info["residual"] = float(final) if finite else float("inf")
    info["residual_floor"] = floor
    if not final <= max(tol, floor):
        raise SolverError(
            f"{info['solver']} solve did not reach tol={tol:g}: true relative residual "
            f"{info['residual']:.3g} after {info['iterations']} iterations (KSP "
            f"{info['converged_reason']}). "
            + failure_advice(
                final, direct=info["ksp_type"] == PETSc.KSP.Type.PREONLY, iterative=PETSC_ADVICE
            ),
            residuals=info["residuals"] + [info["residual"]],
            solver=info["solver"],
        )
    return x, info


def residual_floor(
    comm: Any, rows: sp.csr_matrix, x_local: NDArray[np.float64], bnorm: float
) -> float:
    """ROUNDOFF_FACTOR eps || |A| |x| || / ||b|| from this rank's rows (local columns) and x at
    its particles and ghosts."""
    MPI = mpi()
    local = abs(rows) @ np.abs(x_local)
    total = comm.allreduce(float(local @ local), op=MPI.SUM)
    return ROUNDOFF_FACTOR * float(np.finfo(np.float64).eps) * float(np.sqrt(total)) / bnorm
