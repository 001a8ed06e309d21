"""The sparse-matrix groundwork of the monotonicity checks: a canonical CSR copy, its entries,
and Dirichlet identity rows."""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from ...core.assembly import with_identity_rows


def square_csr(A: Any, name: str) -> sp.csr_matrix:
    """A private canonical float64 CSR copy of a square sparse matrix (duplicates summed, zeros
    dropped).

    The copy matters: anisph's operators share read-only index arrays, which scipy's in-place
    canonicalisation would try to write.

    Raises
    ------
    TypeError
        ``A`` is not a scipy.sparse matrix of a real dtype (the message names it ``name``).
    ValueError
        ``A`` is not square, is empty or has non-finite entries.
    """
    if not sp.issparse(A):
        raise TypeError(f"{name} must be a scipy.sparse matrix, got {type(A).__name__}")
    if len(A.shape) != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"{name} must be square, got shape {A.shape}")
    if A.shape[0] == 0:
        raise ValueError(f"{name} is empty (shape {A.shape})")
    if not (
        np.issubdtype(A.dtype, np.floating) or np.issubdtype(A.dtype, np.integer) or A.dtype == bool
    ):
        raise TypeError(f"{name} must have a real dtype, got {A.dtype}")
    csr = sp.csr_matrix(A, dtype=np.float64, copy=True)
    csr.sum_duplicates()
    if not np.isfinite(csr.data).all():
        raise ValueError(f"{name} has non-finite entries")
    csr.eliminate_zeros()
    return csr


def entries(
    csr: sp.csr_matrix,
) -> tuple[NDArray[np.int64], NDArray[np.integer], NDArray[np.float64]]:
    """(rows, columns, values) of the stored entries of a CSR matrix, in storage order."""
    rows = np.repeat(np.arange(csr.shape[0], dtype=np.int64), np.diff(csr.indptr))
    return rows, csr.indices, csr.data


def offdiagonal(
    csr: sp.csr_matrix,
) -> tuple[NDArray[np.int64], NDArray[np.integer], NDArray[np.float64]]:
    """(rows, columns, values) of the stored off-diagonal entries a_ij (i != j) of a CSR matrix."""
    rows, cols, vals = entries(csr)
    off = rows != cols
    return rows[off], cols[off], vals[off]


def identity_rows(A: Any, rows: ArrayLike) -> sp.csr_matrix:
    """A with the rows in the (N,) bool mask ``rows`` replaced by identity rows (Dirichlet rows),
    CSR.

    The columns are kept: interior rows still couple to the Dirichlet unknowns, as in
    :func:`anisph.system.boundary.system`.
    """
    a = square_csr(A, "A")
    mask = np.asarray(rows)
    if mask.shape != (a.shape[0],) or mask.dtype != bool:
        raise ValueError(
            f"rows must be a bool mask of shape ({a.shape[0]},), got {mask.dtype} {mask.shape}"
        )
    out = with_identity_rows(a, mask)
    out.eliminate_zeros()
    return out
