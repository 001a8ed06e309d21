"""The nonlinear iteration of a scheme whose operator depends on the pressure (ntpfa): Picard,
A(p_k) g_k = b(p_k), with Anderson acceleration (Walker and Ni 2011),

    p_{k+1} = g_k - sum_j gamma_j (g_j+1 - g_j),   gamma = argmin || f_k - sum_j gamma_j
    (f_j+1 - f_j) ||,   f_j = g_j - p_j,

over the last ``depth`` iterates, until the nonlinear residual ||D (A(p) p - b(p))|| / ||D b(p)||
(D: each row over its largest entry) is below the form's tolerance. SolverError, with the
residual history, when it is not reached.

The same loop runs on one process and on the ranks of a distributed system
(:mod:`anisph.parallel`): a :class:`Layout` says which rows of the system a process holds, how
its pressure reaches the particles its rows read (its ghosts) and how sums are taken over every
process. The least-squares problem of Anderson's step is solved on the R factor of
[dF f] (TSQR: each process's R, stacked, factored again), so that its answer does not depend on
how the rows are spread.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..core.exceptions import SolverError
from ..core.progress import Reporter
from ..operators.base import Assembly, NonlinearForm
from .assembled import Assembled

LinearSolve = Callable[[Any, NDArray[np.float64]], tuple[NDArray[np.float64], dict[str, Any]]]


class Layout:
    """Where the iteration's vectors live: here one process holding every row of the system.
    A distributed solve subclasses it (:mod:`anisph.parallel.driver`): a rank's pressure holds
    its own rows' values, its systems hold rows for its particles and ghosts."""

    def rows(self, values: Any) -> Any:
        """The process's own rows of a system's matrix or vector (here all)."""
        return values

    def extend(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        """The pressure at every particle the process's rows read, from its own rows' ``p``
        (here ``p`` itself; a rank's ghosts receive their owners' values)."""
        return p

    def sum(self, values: NDArray[np.float64]) -> NDArray[np.float64]:
        """Element-wise sums of ``values`` over the processes (here ``values``)."""
        return values

    def gather(self, block: NDArray[np.float64]) -> list[NDArray[np.float64]]:
        """Every process's ``block``, in process order (here ``[block]``)."""
        return [block]


SERIAL = Layout()
"""The layout of :func:`anisph.solve`: one process, every row."""


def iterate(
    form: NonlinearForm,
    p0: NDArray[np.float64],
    rebuild: Callable[[Assembly], Assembled],
    solve: LinearSolve,
    fixed: NDArray[np.bool_],
    say: Reporter | None = None,
    layout: Layout = SERIAL,
) -> tuple[NDArray[np.float64], Assembled, dict[str, Any]]:
    """The pressure where the nonlinear residual is below ``form.tol``, from ``p0``.

    Parameters
    ----------
    form : the scheme's operator as a function of the pressure (of every particle the
        process's rows read)
    p0 : (N,) the warm start's solution at the process's own rows
    rebuild : the system (:class:`Assembled`) around a scheme's assembly
    solve : solve(A, b) -> (x, linear solver's report), A and b the process's system, x at its
        own rows
    fixed : (N,) the own rows whose values the system fixes (identity rows): not mixed
    say : progress lines
    layout : which rows the process holds and how sums run over the processes (default: one
        process, every row)

    Returns
    -------
    p : (N,) the pressure where ||D (A(p) p - b(p))|| / ||D b(p)|| <= ``form.tol``, D the rows'
        largest entries' inverses, the norms over every process's rows
    system : the system at p (its operator's residual is the nonlinear one)
    report : iterations, residual, residuals, linear iterations
    """
    p = np.array(p0, dtype=np.float64)
    free = ~fixed
    residuals: list[float] = []
    linear_iterations = 0
    f_hist: list[NDArray[np.float64]] = []
    g_hist: list[NDArray[np.float64]] = []
    for k in range(form.maxiter + 1):
        at = layout.extend(p)
        built = rebuild(form.at(at))
        A, b = layout.rows(built.A), layout.rows(built.b)
        # Rows equilibrated by their largest entry: a small cell's row (1 / V_I) must not
        # dominate the norm with its round-off.
        rows = 1.0 / np.maximum(abs(A).max(axis=1).toarray().ravel(), 1e-300)
        r, s = rows * (A @ at - b), rows * b
        squares = layout.sum(np.array([r @ r, s @ s]))
        residual = float(np.sqrt(squares[0])) / max(float(np.sqrt(squares[1])), 1e-300)
        residuals.append(residual)
        if residual <= form.tol:
            break
        if k == form.maxiter:
            raise SolverError(
                f"the nonlinear iteration did not converge: residual {residual:.3g} after "
                f"{k} Picard iterations (tol {form.tol:g}); raise the scheme's "
                "picard_maxiter, try anderson=0 or a larger depth, or use scheme='voronoi' "
                "(linear, monotone) or 'mfdm'",
                residuals,
                "picard",
            )
        g, lin = solve(built.A, built.b)
        linear_iterations += int(lin.get("iterations", 0))
        f = g - p
        f_hist.append(f[free])
        g_hist.append(g[free])
        if form.depth and len(f_hist) > 1:
            f_hist, g_hist = f_hist[-form.depth - 1 :], g_hist[-form.depth - 1 :]
            dF = np.diff(np.array(f_hist), axis=0).T
            dG = np.diff(np.array(g_hist), axis=0).T
            gamma = least_squares(dF, f_hist[-1], layout)
            p = g.copy()
            p[free] = g_hist[-1] - dG @ gamma
        else:
            p = g
        if say is not None and k % 10 == 9:
            say(f"picard: iteration {k + 1}, nonlinear residual {residual:.3g}")
    report = {
        "iterations": len(residuals) - 1,
        "residual": residuals[-1],
        "residuals": residuals,
        "linear_iterations": linear_iterations,
        "anderson": form.depth,
    }
    if say is not None:
        say(f"picard: {report['iterations']} iterations, nonlinear residual {residuals[-1]:.3g}")
    return p, built, report


def least_squares(
    D: NDArray[np.float64], f: NDArray[np.float64], layout: Layout = SERIAL
) -> NDArray[np.float64]:
    """gamma = argmin ||f - D gamma|| over the rows of every process (D (n, m), f (n,) a
    process's rows), the minimum-norm one where D is rank-deficient.

    [D f] = Q [[R, z], [0, rho]] by TSQR (each process's R factor, stacked and factored again):
    ||f - D gamma||^2 = ||z - R gamma||^2 + rho^2, solved by ``numpy.linalg.lstsq`` with its
    default cutoff of the whole D's singular values (eps max(rows, m)), which R shares.
    """
    m = D.shape[1]
    block = np.column_stack([D, f])
    mine = np.linalg.qr(block, mode="r") if len(block) else np.zeros((0, m + 1))
    R = np.linalg.qr(np.vstack(layout.gather(mine)), mode="r")
    n = float(layout.sum(np.array([float(len(block))]))[0])
    cutoff = float(np.finfo(np.float64).eps) * max(n, m)
    return np.linalg.lstsq(R[:, :m], R[:, m], rcond=cutoff)[0]
