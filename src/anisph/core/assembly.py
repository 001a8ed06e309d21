"""CSR assembly straight from the sorted pair list.

Every operator of anisph is a pair stencil plus a diagonal. The pattern "pairs of row I, then the
diagonal of row I" is built once per pair list (:class:`StencilPattern`); operators only fill its
data arrays, so no COO -> CSR sort happens anywhere.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .neighbours import Pairs


@dataclass(frozen=True, eq=False)
class StencilPattern:
    """CSR pattern of the pair list with one diagonal entry appended to every row.

    Attributes
    ----------
    indptr : (N + 1,) int64
        Row pointers of the extended pattern (``pairs.indptr + arange(N + 1)``).
    indices : (P + N,) int
        Column of each entry: the pair columns ``j`` of row I, then I.
    pair_pos : (P,) int64
        Position of pair p in the extended arrays (``p + i[p]``).
    diag_pos : (N,) int64
        Position of the diagonal of row I (``indptr[I + 1] - 1``).
    """

    indptr: NDArray[np.int64]
    indices: NDArray[np.integer]
    pair_pos: NDArray[np.int64]
    diag_pos: NDArray[np.int64]

    @property
    def n(self) -> int:
        return len(self.indptr) - 1

    @property
    def nnz(self) -> int:
        return len(self.indices)

    @classmethod
    def from_pairs(cls, pairs: Pairs) -> StencilPattern:
        n = pairs.n_points
        rows = np.arange(n + 1, dtype=np.int64)
        indptr = pairs.indptr + rows
        diag_pos = indptr[1:] - 1
        pair_pos = np.arange(len(pairs), dtype=np.int64) + pairs.i
        indices = np.empty(len(pairs) + n, dtype=pairs.j.dtype)
        indices[pair_pos] = pairs.j
        indices[diag_pos] = rows[:-1]
        for arr in (indptr, indices, pair_pos, diag_pos):
            arr.flags.writeable = False
        return cls(indptr=indptr, indices=indices, pair_pos=pair_pos, diag_pos=diag_pos)

    def fill(
        self, pair_values: NDArray[np.float64], diag_values: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Data array of the pattern: pair values at ``pair_pos``, diagonal values at
        ``diag_pos``."""
        shape = (self.nnz,) + pair_values.shape[1:]
        data = np.empty(shape, dtype=np.float64)
        data[self.pair_pos] = pair_values
        data[self.diag_pos] = diag_values
        return data

    def matrix(self, data: NDArray[np.float64]) -> sp.csr_matrix:
        """The (N, N) CSR matrix with this pattern and ``data``.

        The index arrays are copied: the pattern's are read-only, and scipy sorts indices in place
        (``abs``, ``sum_duplicates``, ``eliminate_zeros`` ...).
        """
        n = self.n
        return sp.csr_matrix((data, self.indices.copy(), self.indptr.copy()), shape=(n, n))


def row_sums(pairs: Pairs, values: NDArray[np.float64]) -> NDArray[np.float64]:
    """sum_J values_IJ for each row I; ``values`` is (P,) or (P, k, ...)."""
    values = np.asarray(values, dtype=np.float64)
    out = np.zeros((pairs.n_points,) + values.shape[1:])
    if len(values) == 0:
        return out
    # Rows are contiguous runs of the sorted pair list: reduceat is ~8x faster than bincount. Its
    # segment starts must be valid indices, so empty rows are left out (their sum stays 0).
    counts = pairs.counts
    starts = pairs.indptr[:-1]
    if counts.all():
        return np.add.reduceat(values, starts, axis=0)
    nonempty = counts > 0
    out[nonempty] = np.add.reduceat(values, starts[nonempty], axis=0)
    return out


def row_positions(
    indptr: NDArray[np.integer], rows: NDArray[np.integer]
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """``(k, pos)`` over the entries of the CSR rows ``rows``: positions pos in the data arrays,
    k = index in ``rows``."""
    starts = np.asarray(indptr[rows], dtype=np.int64)
    counts = np.asarray(indptr[np.asarray(rows) + 1], dtype=np.int64) - starts
    k = np.repeat(np.arange(len(starts)), counts)
    # Run k covers starts[k] .. starts[k] + counts[k] - 1.
    pos = np.arange(len(k), dtype=np.int64) + np.repeat(starts - np.cumsum(counts) + counts, counts)
    return k, pos


def with_identity_rows(
    A: sp.spmatrix,
    rows: NDArray[np.bool_],
    keep: NDArray[np.bool_] | None = None,
    scale: float = 1.0,
    overwrite: bool = False,
) -> sp.csr_matrix:
    """scale A with the rows of the mask ``rows`` replaced by identity rows (Dirichlet rows), CSR.

    Rows outside ``keep`` (default: all rows not in ``rows``) become zero; columns are kept, so
    the other rows still couple to the Dirichlet unknowns. Only the entries of the replaced rows
    are rewritten; entries equal to zero are not stored. With ``overwrite`` the result reuses A's
    arrays (A itself is then invalid: pass a CSR matrix nothing else holds); otherwise A is copied.
    """
    A = sp.csr_matrix(A)
    if not overwrite:
        A = A.copy()
    keep = ~rows if keep is None else keep
    if scale != 1.0:
        A.data *= scale
    special = np.flatnonzero(rows | ~keep)
    local, pos = row_positions(A.indptr, special)
    owner = special[local]
    A.data[pos] = 0.0
    diagonal = pos[(A.indices[pos] == owner) & rows[owner]]
    A.data[diagonal] = 1.0
    missing = rows.copy()
    missing[A.indices[diagonal]] = False
    if missing.any():
        return sp.csr_matrix(A + sp.diags(missing.astype(np.float64)))
    # In place, like scipy's sums, which store no zeros: the replaced rows leave none behind.
    A.eliminate_zeros()
    return A


def difference_matrix(
    pattern: StencilPattern, pairs: Pairs, coeff: NDArray[np.float64]
) -> sp.csr_matrix:
    """(L p)_I = sum_J a_IJ (p_J - p_I) as an (N, N) CSR matrix: off-diagonals a_IJ, diagonal
    -sum_J a_IJ."""
    return pattern.matrix(pattern.fill(coeff, -row_sums(pairs, coeff)))


def listed_gradient_matrix(
    owner: NDArray[np.int64], other: NDArray[np.int64], weights: NDArray[np.float64], n: int
) -> sp.csr_matrix:
    """(N d, N) with rows I d + a: (G p)_(I, a) = sum_k w_ka (p_other_k - p_I) over the entries k
    with owner_k = I, for a list of entries in any order (a scheme's own pairs, not a
    :class:`Pairs` list; repeated entries add up)."""
    d = weights.shape[1]
    rows = (owner[:, None] * d + np.arange(d)[None, :]).ravel()
    w = weights.ravel()
    return sp.csr_matrix(
        (
            np.concatenate([w, -w]),
            (
                np.concatenate([rows, rows]),
                np.concatenate([np.repeat(other, d), np.repeat(owner, d)]),
            ),
        ),
        shape=(n * d, n),
    )


def vector_difference_matrices(
    pattern: StencilPattern, pairs: Pairs, weights: NDArray[np.float64]
) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """Gradient- and divergence-shaped matrices of pair weights w_IJ (P, d), difference form.

    Returns ``(G, D)``: G is (N d, N) with rows I d + a, (G p)_(I, a) = sum_J w_IJa (p_J - p_I);
    D is (N, N d) with columns J d + a, (D q)_I = sum_J w_IJ . (q_J - q_I).
    """
    ext = pattern.fill(weights, -row_sums(pairs, weights))
    return _gradient_shaped(pattern, ext), _divergence_shaped(pattern, ext)


def gradient_difference_matrix(
    pattern: StencilPattern, pairs: Pairs, weights: NDArray[np.float64]
) -> sp.csr_matrix:
    """G alone of :func:`vector_difference_matrices`: (G p)_(I d + a) = sum_J w_IJa (p_J - p_I),
    (N d, N)."""
    return _gradient_shaped(pattern, pattern.fill(weights, -row_sums(pairs, weights)))


def divergence_difference_matrix(
    pattern: StencilPattern, pairs: Pairs, weights: NDArray[np.float64]
) -> sp.csr_matrix:
    """D alone of :func:`vector_difference_matrices`: (D q)_I = sum_J w_IJ . (q_J - q_I), (N, N
    d)."""
    return _divergence_shaped(pattern, pattern.fill(weights, -row_sums(pairs, weights)))


# G and D are block matrices on the pattern (d x 1 and 1 x d blocks = the rows of ext): scipy's
# BSR -> CSR conversion lays the components out in C, 10-50x faster than a numpy scatter.
def _gradient_shaped(pattern: StencilPattern, ext: NDArray[np.float64]) -> sp.csr_matrix:
    n, d = pattern.n, ext.shape[1]
    return sp.bsr_matrix(
        (ext[:, :, None], pattern.indices, pattern.indptr), shape=(n * d, n)
    ).tocsr()


def _divergence_shaped(pattern: StencilPattern, ext: NDArray[np.float64]) -> sp.csr_matrix:
    n, d = pattern.n, ext.shape[1]
    return sp.bsr_matrix(
        (ext[:, None, :], pattern.indices, pattern.indptr), shape=(n, n * d)
    ).tocsr()
