"""System rows: an operator L with the problem's boundary rows around it, assembled or applied.

- unknown particles: -(L p)_I = g_I (the scheme's interior row);
- Dirichlet particles: identity rows p_I = p_D(r_I);
- Neumann particles: -(R p)_I = -q_N(r_I) with the flux rows R of :mod:`anisph.system.neumann`.

:func:`system` builds the CSR matrix and :func:`rhs` the right-hand side; :class:`SystemOperator`
applies the same rows around an unassembled operator
(:class:`anisph.operators.two_step.TwoStepOperator`).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from ..core.assembly import with_identity_rows
from .problem import Problem


def rhs(problem: Problem) -> NDArray[np.float64]:
    """Right-hand side b: g on unknown rows, p_D on Dirichlet rows, -q_N on Neumann rows."""
    b = np.where(problem.unknown_mask, problem.source_values, 0.0)
    b[problem.dirichlet_mask] = problem.dirichlet_values
    b[problem.neumann_mask] = -problem.neumann_values
    return b


def system(
    problem: Problem, L: sp.csr_matrix, R: sp.csr_matrix | None = None, overwrite: bool = False
) -> tuple[sp.csr_matrix, NDArray[np.float64]]:
    """System matrix and right-hand side: -L on unknown rows, identity on Dirichlet rows, -R on
    Neumann rows.

    ``R`` (n_Neumann, N) holds the Neumann flux balances R p = q_N
    (:func:`anisph.system.neumann.neumann_rows`); they enter as -R p = -q_N, so a positive stencil
    gives a Z-matrix row. ``overwrite`` builds A in L's own arrays (no copy of the largest matrix; L
    is invalid afterwards). The matrix-free form is :class:`SystemOperator`.
    """
    n = problem.cloud.n
    A = with_identity_rows(
        L, problem.dirichlet_mask, keep=problem.unknown_mask, scale=-1.0, overwrite=overwrite
    )
    if problem.neumann_mask.any():
        if R is None:
            raise ValueError("the problem has Neumann particles: system() needs their rows R")
        rows = np.flatnonzero(problem.neumann_mask)
        scatter = sp.csr_matrix(
            (np.ones(len(rows)), rows, np.arange(len(rows) + 1)), shape=(len(rows), n)
        ).T
        A = A - scatter @ sp.csr_matrix(R)
    return sp.csr_matrix(A), rhs(problem)


class SystemOperator(spla.LinearOperator):
    """A p: -(L p)_I on unknown rows, p_I on Dirichlet rows, -(R p) on Neumann rows, for an operator
    L.

    ``R`` (n_Neumann, N) holds the Neumann flux balances
    (:func:`anisph.system.neumann.neumann_rows`), or None for a problem without Neumann particles.
    The matrix form is :func:`system`.
    """

    def __init__(
        self, problem: Problem, L: spla.LinearOperator, R: sp.csr_matrix | None = None
    ) -> None:
        n = problem.cloud.n
        if L.shape != (n, n):
            raise ValueError(f"L must have shape ({n}, {n}), got {L.shape}")
        if problem.neumann_mask.any() and R is None:
            raise ValueError("the problem has Neumann particles: SystemOperator needs their rows R")
        super().__init__(dtype=np.float64, shape=(n, n))
        self.L = L
        self.R = None if R is None else sp.csr_matrix(R)
        self._zero = ~problem.unknown_mask
        self._dirichlet = np.flatnonzero(problem.dirichlet_mask)
        self._neumann = np.flatnonzero(problem.neumann_mask)

    def _matvec(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        x = np.asarray(p, dtype=np.float64).reshape(-1)
        y = self.L.matvec(x)
        np.negative(y, out=y)
        y[self._zero] = 0.0
        y[self._dirichlet] = x[self._dirichlet]
        if self.R is not None:
            y[self._neumann] = -(self.R @ x)
        return y
