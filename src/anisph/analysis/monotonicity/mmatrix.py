"""The M-matrix certificate: sign pattern, diagonal dominance and the exact M-matrix verdict.

A is a *Z-matrix* when every off-diagonal is <= 0 and a *nonsingular M-matrix* when it is a
Z-matrix with A^{-1} >= 0. For weakly diagonally dominant Z-matrices :func:`certificate` decides
the M-matrix property exactly by the weakly-chained-diagonal-dominance test (Azimzadeh, Math.
Comp. 88, 2019), in time linear in nnz(A).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.csgraph import breadth_first_order

from .matrices import entries, offdiagonal, square_csr

DOMINANCE_RTOL = 1e-10
"""Relative tolerance of diagonal dominance. With d_i = a_ii - sum_(j != i) |a_ij| and
s_i = |a_ii| + sum_(j != i) |a_ij|, row i is weakly dominant if d_i >= -rtol s_i and strictly
dominant if d_i > rtol s_i. Assembled difference-form rows have d_i = 0 up to a rounding of about
nnz_i eps s_i (< 1e-13 s_i for 200 entries); 1e-10 keeps such rows weak, so that rounding cannot
make a singular matrix look nonsingular."""

DENSE_CHECK_MAX = 3000
"""Largest n for which :func:`certificate` forms the dense inverse (72 MB of float64 at n =
3000)."""

INVERSE_RTOL = 1e-10
"""A^{-1} counts as nonnegative when min(A^{-1}) >= -INVERSE_RTOL max|A^{-1}| (rounding of entries
that vanish exactly, e.g. the Dirichlet block). Monotonicity failures of the schemes measured in the
prototype are 5e-5 and larger relative to max A^{-1}."""


@dataclass(frozen=True, eq=False)
class MonotonicityReport:
    """Sign pattern, diagonal dominance and M-matrix verdict of a square sparse matrix A.

    Attributes
    ----------
    n : int
        Order of A.
    offdiagonal_count : int
        Number of stored off-diagonal entries a_ij != 0 (i != j); explicit zeros are not counted.
    is_z_matrix : bool
        Every off-diagonal entry <= 0 (exact: no tolerance).
    wrong_sign_count : int
        Number of off-diagonal entries > 0.
    wrong_sign_fraction : float
        wrong_sign_count / offdiagonal_count (0 when A has no off-diagonal entry).
    wrong_sign_mass : float
        sum of the positive off-diagonal entries.
    wrong_sign_mass_relative : float
        wrong_sign_mass / sum_(i != j) |a_ij| (0 when A has no off-diagonal entry).
    worst_rows : tuple of (row, value)
        Rows with the largest positive off-diagonal entry, that entry, in decreasing order.
    row_sums : (n,) array
        sum_j a_ij.
    diagonal_dominance : (n,) array
        a_ii - sum_(j != i) |a_ij| (signed: a negative diagonal counts against dominance).
    is_weakly_diagonally_dominant : bool
        Every row weakly dominant up to :data:`DOMINANCE_RTOL` (see there).
    strictly_dominant_count : int
        Rows strictly dominant beyond the tolerance.
    is_m_matrix : bool
        A is certified a nonsingular M-matrix. False with ``m_matrix_decided`` False means "not
        certified": the WCDD test does not apply to a Z-matrix that is not weakly diagonally
        dominant.
    m_matrix_decided : bool
        The verdict is exact (WCDD test, a sign failure, or the dense inverse of a Z-matrix).
    reason : str
        One sentence explaining the verdict.
    inverse_nonnegative : bool or None
        With ``dense_check``: A^{-1} >= 0 up to :data:`INVERSE_RTOL` (False if A is singular).
    inverse_min_ratio : float or None
        With ``dense_check``: min(A^{-1}) / max|A^{-1}| (equal to min/max for a monotone A); NaN if
        singular.
    rtol : float
        The dominance tolerance used.
    """

    n: int
    offdiagonal_count: int
    is_z_matrix: bool
    wrong_sign_count: int
    wrong_sign_fraction: float
    wrong_sign_mass: float
    wrong_sign_mass_relative: float
    worst_rows: tuple[tuple[int, float], ...]
    row_sums: NDArray[np.float64]
    diagonal_dominance: NDArray[np.float64]
    is_weakly_diagonally_dominant: bool
    strictly_dominant_count: int
    is_m_matrix: bool
    m_matrix_decided: bool
    reason: str
    inverse_nonnegative: bool | None = None
    inverse_min_ratio: float | None = None
    rtol: float = DOMINANCE_RTOL

    def summary(self) -> dict[str, Any]:
        """The scalar fields as a JSON-ready dict (arrays left out, worst rows as lists)."""
        return {
            "n": self.n,
            "offdiagonal_count": self.offdiagonal_count,
            "is_z_matrix": self.is_z_matrix,
            "wrong_sign_count": self.wrong_sign_count,
            "wrong_sign_fraction": self.wrong_sign_fraction,
            "wrong_sign_mass": self.wrong_sign_mass,
            "wrong_sign_mass_relative": self.wrong_sign_mass_relative,
            "worst_rows": [[r, v] for r, v in self.worst_rows],
            "is_weakly_diagonally_dominant": self.is_weakly_diagonally_dominant,
            "strictly_dominant_count": self.strictly_dominant_count,
            "min_diagonal_dominance": float(self.diagonal_dominance.min()),
            "is_m_matrix": self.is_m_matrix,
            "m_matrix_decided": self.m_matrix_decided,
            "reason": self.reason,
            "inverse_nonnegative": self.inverse_nonnegative,
            "inverse_min_ratio": self.inverse_min_ratio,
        }


def _check_rtol(rtol: float, name: str) -> float:
    rtol = float(rtol)
    if not (0.0 <= rtol < 1.0):
        raise ValueError(f"{name} must lie in [0, 1), got {rtol}")
    return rtol


def _chained(
    n: int, rows: NDArray[np.int64], cols: NDArray[np.integer], strict: NDArray[np.bool_]
) -> NDArray[np.bool_]:
    """Rows with a walk i -> i_1 -> ... -> i_k (a_(i_l, i_(l+1)) != 0) ending at a strict row.

    One BFS on the reversed graph (edge j -> i for a_ij != 0) from a super-source n that points at
    every strict row: linear in nnz.
    """
    src = np.concatenate([cols.astype(np.int64), np.full(int(strict.sum()), n, dtype=np.int64)])
    dst = np.concatenate([rows, np.flatnonzero(strict)])
    graph = sp.csr_matrix((np.ones(len(src), dtype=np.int8), (src, dst)), shape=(n + 1, n + 1))
    order = breadth_first_order(graph, n, directed=True, return_predecessors=False)
    reached = np.zeros(n + 1, dtype=bool)
    reached[order] = True
    return reached[:n]


def _worst_rows(
    csr: sp.csr_matrix, rows: NDArray[np.int64], worst: int
) -> tuple[tuple[int, float], ...]:
    """The ``worst`` rows with the largest positive off-diagonal, (row, value) in decreasing
    value; O(nnz)."""
    n = csr.shape[0]
    wrong = np.where((rows != csr.indices) & (csr.data > 0), csr.data, 0.0)
    row_max = np.zeros(n)
    start = csr.indptr[:-1]
    nonempty = np.diff(csr.indptr) > 0
    if wrong.size:
        row_max[nonempty] = np.maximum.reduceat(wrong, start[nonempty])
    cand = np.flatnonzero(row_max > 0)
    if 0 < worst < cand.size:
        cand = cand[np.argpartition(-row_max[cand], worst - 1)[:worst]]
    cand = cand[np.lexsort((cand, -row_max[cand]))][:worst]
    return tuple((int(k), float(row_max[k])) for k in cand)


def _dense_inverse_check(csr: sp.csr_matrix, inverse_rtol: float) -> tuple[bool, float]:
    dense = csr.toarray()
    n = dense.shape[0]
    try:
        inv = np.linalg.inv(dense)
    except np.linalg.LinAlgError:
        return False, math.nan
    if not np.isfinite(inv).all():
        return False, math.nan
    rcond = 1.0 / (np.abs(dense).sum(axis=0).max() * np.abs(inv).sum(axis=0).max())
    if rcond < n * np.finfo(np.float64).eps:
        return False, math.nan
    big = float(np.abs(inv).max())
    low = float(inv.min())
    return bool(low >= -inverse_rtol * big), low / big


def certificate(
    A: Any,
    *,
    dense_check: bool = False,
    worst: int = 10,
    rtol: float = DOMINANCE_RTOL,
    inverse_rtol: float = INVERSE_RTOL,
) -> MonotonicityReport:
    """M-matrix certificate of a square sparse A: A is a nonsingular M-matrix iff it is WCDD (for
    WDD Z-matrices).

    A weakly diagonally dominant (WDD) Z-matrix is a nonsingular M-matrix if and only if it is
    weakly chained diagonally dominant (WCDD): every row is strictly dominant or has a walk
    i -> i_1 -> ... -> i_k in the graph of A (edges i -> j for a_ij != 0) to a strictly dominant row
    (Azimzadeh, Math. Comp. 88, 2019). Decided by one BFS, linear in nnz(A).

    Where the test does not apply the verdict is still exact when possible: a matrix with a
    positive off-diagonal is not an M-matrix (it is not a Z-matrix) and one with a_ii <= 0 is not
    either. A Z-matrix that is not WDD may still be an M-matrix, and a non-Z matrix may still be
    monotone (A^{-1} >= 0): ``dense_check=True`` decides both for n <= :data:`DENSE_CHECK_MAX`.

    Parameters
    ----------
    A : scipy.sparse matrix or array, square, real
        Converted once to a private CSR copy; A itself is not modified.
    dense_check : bool
        Also form the dense A^{-1} and test A^{-1} >= 0 (only for n <= 3000, else ValueError).
    worst : int >= 0
        Number of rows listed in ``worst_rows``.
    rtol : float
        Relative tolerance of weak and strict dominance (see :data:`DOMINANCE_RTOL`).
    inverse_rtol : float
        Relative tolerance of the dense check (see :data:`INVERSE_RTOL`).

    Returns
    -------
    MonotonicityReport

    Examples
    --------
    >>> import scipy.sparse as sp
    >>> from anisph.analysis.monotonicity import certificate
    >>> A = sp.diags([[-1.0] * 4, [2.0] * 5, [-1.0] * 4], [-1, 0, 1])   # 1D Laplacian, Dirichlet
    >>> certificate(A).is_m_matrix
    True
    """
    csr = square_csr(A, "A")
    n = csr.shape[0]
    if isinstance(worst, bool) or not isinstance(worst, (int, np.integer)) or worst < 0:
        raise ValueError(f"worst must be a nonnegative integer, got {worst!r}")
    rtol = _check_rtol(rtol, "rtol")
    inverse_rtol = _check_rtol(inverse_rtol, "inverse_rtol")
    if dense_check and n > DENSE_CHECK_MAX:
        raise ValueError(
            f"dense_check needs n <= {DENSE_CHECK_MAX} (a dense inverse), A has n = {n}"
        )

    rows, _, vals = entries(csr)
    diag = csr.diagonal()
    row_sums = np.bincount(rows, weights=vals, minlength=n)
    r_off, c_off, v_off = offdiagonal(csr)
    abs_off = np.bincount(r_off, weights=np.abs(v_off), minlength=n)
    dominance = diag - abs_off
    scale = np.abs(diag) + abs_off
    weak = dominance >= -rtol * scale
    strict = dominance > rtol * scale

    positive = v_off > 0
    wrong = int(positive.sum())
    n_off = len(v_off)
    mass = float(v_off[positive].sum())
    total = float(abs_off.sum())
    worst_rows = _worst_rows(csr, rows, worst)

    inverse_ok: bool | None = None
    inverse_ratio: float | None = None
    if dense_check:
        inverse_ok, inverse_ratio = _dense_inverse_check(csr, inverse_rtol)

    decided = True
    if wrong:
        k = int(np.argmax(v_off))
        reason = (
            f"not a Z-matrix: {wrong} positive off-diagonal(s), largest a_ij = {v_off[k]:.3g} at "
            f"row {int(r_off[k])}, "
            f"column {int(c_off[k])}"
        )
        if inverse_ok is None:
            reason += (
                f"; it may still be monotone (dense_check=True decides for n <= {DENSE_CHECK_MAX})"
            )
        elif inverse_ok:
            reason += "; dense inverse: A^{-1} >= 0, monotone all the same"
        else:
            reason += (
                "; dense inverse: not monotone "
                f"(min A^{{-1}} / max |A^{{-1}}| = {inverse_ratio:.3g})"
            )
        is_m = False
    elif (diag <= 0).any():
        k = int(np.argmax(diag <= 0))
        reason = f"row {k} has a_ii = {diag[k]:.3g} <= 0: an M-matrix has a positive diagonal"
        is_m = False
    elif not weak.all():
        bad = np.flatnonzero(~weak)
        k = int(bad[0])
        reason = (
            f"row {k} not weakly diagonally dominant (a_ii - sum |a_ij| = {dominance[k]:.3g}; "
            f"{bad.size} row(s) in all)"
        )
        if inverse_ok is None:
            decided = False
            is_m = False
            reason += (
                ": not certified; a Z-matrix may still be an M-matrix "
                f"(dense_check=True decides for n <= {DENSE_CHECK_MAX})"
            )
        else:
            is_m = inverse_ok
            verdict = "A^{-1} >= 0: a nonsingular" if is_m else "A^{-1} not >= 0: not a nonsingular"
            reason += f"; Z-matrix with {verdict} M-matrix (dense inverse)"
    else:
        chained = _chained(n, r_off, c_off, strict)
        if chained.all():
            is_m = True
            reason = (
                f"weakly chained diagonally dominant Z-matrix ({int(strict.sum())} strictly "
                "dominant row(s)): "
                "a nonsingular M-matrix"
            )
        else:
            bad = np.flatnonzero(~chained)
            is_m = False
            reason = (
                f"weakly diagonally dominant Z-matrix, not weakly chained: {bad.size} row(s) "
                f"(first: {int(bad[0])}) "
                "have no walk to a strictly dominant row, so A is a singular M-matrix"
            )

    for arr in (row_sums, dominance):
        arr.flags.writeable = False
    return MonotonicityReport(
        n=n,
        offdiagonal_count=n_off,
        is_z_matrix=wrong == 0,
        wrong_sign_count=wrong,
        wrong_sign_fraction=wrong / n_off if n_off else 0.0,
        wrong_sign_mass=mass,
        wrong_sign_mass_relative=mass / total if total > 0 else 0.0,
        worst_rows=worst_rows,
        row_sums=row_sums,
        diagonal_dominance=dominance,
        is_weakly_diagonally_dominant=bool(weak.all()),
        strictly_dominant_count=int(strict.sum()),
        is_m_matrix=bool(is_m),
        m_matrix_decided=decided,
        reason=reason,
        inverse_nonnegative=inverse_ok,
        inverse_min_ratio=inverse_ratio,
        rtol=rtol,
    )
