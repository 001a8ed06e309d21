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
    def from_pairs(cls, pairs: Pairs) -> "StencilPattern":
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

    def fill(self, pair_values: NDArray[np.float64], diag_values: NDArray[np.float64]) -> NDArray[np.float64]:
        """Data array of the pattern: pair values at ``pair_pos``, diagonal values at ``diag_pos``."""
        shape = (self.nnz,) + pair_values.shape[1:]
        data = np.empty(shape, dtype=np.float64)
        data[self.pair_pos] = pair_values
        data[self.diag_pos] = diag_values
        return data

    def matrix(self, data: NDArray[np.float64]) -> sp.csr_matrix:
        """The (N, N) CSR matrix with this pattern and ``data``."""
        n = self.n
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(n, n))


def row_sums(pairs: Pairs, values: NDArray[np.float64]) -> NDArray[np.float64]:
    """sum_J values_IJ for each row I; ``values`` is (P,) or (P, k)."""
    n = pairs.n_points
    if values.ndim == 1:
        return np.bincount(pairs.i, weights=values, minlength=n)
    out = np.empty((n,) + values.shape[1:], dtype=np.float64)
    flat = values.reshape(len(values), -1)
    out2 = out.reshape(n, -1)
    for k in range(flat.shape[1]):
        out2[:, k] = np.bincount(pairs.i, weights=flat[:, k], minlength=n)
    return out


def difference_matrix(pattern: StencilPattern, pairs: Pairs, coeff: NDArray[np.float64]) -> sp.csr_matrix:
    """(L p)_I = sum_J a_IJ (p_J - p_I) as an (N, N) CSR matrix: off-diagonals a_IJ, diagonal -sum_J a_IJ."""
    return pattern.matrix(pattern.fill(coeff, -row_sums(pairs, coeff)))


def vector_difference_matrices(
    pattern: StencilPattern, pairs: Pairs, weights: NDArray[np.float64]
) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """Gradient- and divergence-shaped matrices of pair weights w_IJ (P, d), difference form.

    Returns ``(G, D)``: G is (N d, N) with rows I d + a, (G p)_(I, a) = sum_J w_IJa (p_J - p_I);
    D is (N, N d) with columns J d + a, (D q)_I = sum_J w_IJ . (q_J - q_I).
    """
    n = pattern.n
    d = weights.shape[1]
    ext = pattern.fill(weights, -row_sums(pairs, weights))
    length = np.diff(pattern.indptr)
    start = pattern.indptr[:-1]

    rows_of_entry = np.repeat(np.arange(n, dtype=np.int64), length)
    base = np.arange(pattern.nnz, dtype=np.int64) + (d - 1) * start[rows_of_entry]
    seg = length[rows_of_entry]
    g_data = np.empty(d * pattern.nnz, dtype=np.float64)
    g_indices = np.empty(d * pattern.nnz, dtype=pattern.indices.dtype)
    for a in range(d):
        pos = base + a * seg
        g_data[pos] = ext[:, a]
        g_indices[pos] = pattern.indices
    g_indptr = np.empty(n * d + 1, dtype=np.int64)
    g_indptr[:-1] = (d * start[:, None] + np.arange(d)[None, :] * length[:, None]).ravel()
    g_indptr[-1] = d * pattern.nnz
    G = sp.csr_matrix((g_data, g_indices, g_indptr), shape=(n * d, n))

    d_indices = (pattern.indices.astype(np.int64)[:, None] * d + np.arange(d)[None, :]).ravel()
    D = sp.csr_matrix((ext.ravel(), d_indices, d * pattern.indptr), shape=(n, n * d))
    return G, D
