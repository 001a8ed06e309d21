"""The LP solvers of the positive stencils: the LP  min c.s, A s = rhs, s >= 0  of one row.

"simplex" is the compiled dense simplex method (:mod:`anisph.operators.simplex`), which solves
the LPs of a chunk at once and leaves the few it cannot decide to the exact solver (HiGHS, or
``scipy.optimize.linprog`` without it); "highs" calls HiGHS directly through the binding that
ships with SciPy (or ``highspy``), one reusable instance per chunk; "linprog" goes through
``scipy.optimize.linprog``. "auto" is the compiled simplex, or HiGHS without the compiled kernels
(``ANISPH_NUMBA=0``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linprog

from ...core import compiled

BACKENDS = ("auto", "simplex", "highs", "linprog")
"""The LP solvers a caller may name (``backend``)."""

_SOLVED, _INFEASIBLE, _FAILED = 0, 1, 2


def _highs_module() -> Any:
    """The HiGHS binding: SciPy's bundled one, else the ``highspy`` package, else None."""
    try:
        # Private to SciPy (what linprog wraps since SciPy 1.15), with highspy's API: probed, not
        # assumed.
        from scipy.optimize._highspy import _core as core

        if hasattr(core, "_Highs") and hasattr(core, "HighsLp"):
            return core
    except ImportError:
        pass
    try:
        import highspy

        return highspy
    except ImportError:
        return None


class _HighsSolver:
    """One reusable HiGHS instance; the LP  min c.s, A s = rhs, s >= 0  with A column-wise dense."""

    def __init__(self, m: int) -> None:
        core = _highs_module()
        cls = core._Highs if hasattr(core, "_Highs") else core.Highs
        self.h = cls()
        self.h.setOptionValue("output_flag", False)
        # Measured on these tiny dense, already scaled LPs: presolve and scaling cost more than
        # they save.
        self.h.setOptionValue("presolve", "off")
        self.h.setOptionValue("solver", "simplex")
        self.h.setOptionValue("simplex_strategy", 1)
        self.h.setOptionValue("simplex_scale_strategy", 0)
        self.optimal = core.HighsModelStatus.kOptimal
        self.infeasible = core.HighsModelStatus.kInfeasible
        self.lp = core.HighsLp()
        self.lp.num_row_ = m
        self.lp.num_col_ = 0
        self.lp.a_matrix_.format_ = core.MatrixFormat.kColwise
        self.m = m
        self._size = 0

    def _grow(self, n: int) -> None:
        size = max(n, 2 * self._size, 64)
        self._zeros = np.zeros(size)
        self._inf = np.full(size, np.inf)
        self._start = np.arange(0, self.m * size + 1, self.m, dtype=np.int32)
        self._index = np.tile(np.arange(self.m, dtype=np.int32), size)
        self._size = size

    def solve(
        self, cost: NDArray[np.float64], a: NDArray[np.float64], rhs: NDArray[np.float64]
    ) -> tuple[int, NDArray[np.float64] | None]:
        n = len(cost)
        lp = self.lp
        if n != lp.num_col_:
            if n > self._size:
                self._grow(n)
            lp.num_col_ = n
            lp.col_lower_ = self._zeros[:n]
            lp.col_upper_ = self._inf[:n]
            lp.a_matrix_.start_ = self._start[: n + 1]
            lp.a_matrix_.index_ = self._index[: n * self.m]
        lp.col_cost_ = cost
        lp.row_lower_ = rhs
        lp.row_upper_ = rhs
        lp.a_matrix_.value_ = a
        self.h.passModel(lp)
        self.h.run()
        status = self.h.getModelStatus()
        if status == self.optimal:
            return _SOLVED, np.asarray(self.h.getSolution().col_value)
        return (_INFEASIBLE if status == self.infeasible else _FAILED), None


class _LinprogSolver:
    def __init__(self, m: int) -> None:
        self.m = m

    def solve(
        self, cost: NDArray[np.float64], a: NDArray[np.float64], rhs: NDArray[np.float64]
    ) -> tuple[int, NDArray[np.float64] | None]:
        res = linprog(
            cost, A_eq=a.reshape(len(cost), self.m).T, b_eq=rhs, bounds=(0, None), method="highs"
        )
        if res.status == 0:
            return _SOLVED, res.x
        return (_INFEASIBLE if res.status == 2 else _FAILED), None


def _resolve_backend(backend: str) -> str:
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "auto" and compiled.enabled():
        return "simplex"
    if backend in ("linprog", "simplex"):
        return backend
    if _highs_module() is None:
        if backend == "highs":
            raise ValueError(
                "backend='highs' needs SciPy's bundled HiGHS binding (SciPy >= 1.15) or highspy"
            )
        return "linprog"
    return "highs"


def _exact_solver(m: int) -> Any:
    """HiGHS (or linprog where it is missing) for the problems the compiled simplex leaves."""
    return _HighsSolver(m) if _highs_module() is not None else _LinprogSolver(m)
