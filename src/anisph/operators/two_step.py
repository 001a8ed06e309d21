"""Two-step operator D . blockdiag(M) . G alone (a diagnostic, METHOD §5.3).

    (L p)_I = <div(M <grad p>)>_I = sum_J V_J (M_J <grad p>_J - M_I <grad p>_I) . g~_IJ,

with the corrected gradient G and divergence D of :class:`anisph.sph.Geometry`. It is consistent
(second order on a lattice), but its stencil reaches neighbours of neighbours (4h) and it suffers
odd-even decoupling: on a lattice the checkerboard mode (-1)^(i+j+...) has <grad p> = 0 at every
particle with a full, symmetric neighbourhood, so L annihilates it (a spurious null mode), and the
scheme oscillates and diverges on distorted clouds. Do not use it for solving; it is here to show
why Lukyanov-Vuik keeps the spherical kernel-sum part.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .. import compiled
from ..assembly import difference_matrix
from ..sph import Geometry
from ..tensors import TensorField


def two_step_matrix(
    geometry: Geometry, tensors: NDArray[np.float64], plus: NDArray[np.float64] | None = None
) -> sp.csr_matrix:
    """L = S + D . blockdiag(T_1 ... T_N) . G for tensors T, (N, d, d) or one constant (d, d), CSR (N, N).

    H = blockdiag(T) G has the pattern of G: its weights are T_I w_IJ, so it is built directly
    from the pair list. ``plus`` holds the pair coefficients s_IJ (P,) of a difference stencil
    (S p)_I = sum_J s_IJ (p_J - p_I) (the spherical part of Lukyanov-Vuik), added in the same
    pass; None means S = 0. With numba (:mod:`anisph.compiled`) the product runs row by row, in
    parallel, on the pair list itself; otherwise scipy's D @ H. Column indices of the result are
    not sorted (either product leaves them in accumulation order).
    """
    t = np.asarray(tensors, dtype=np.float64)
    d = geometry.dim
    if t.shape not in ((geometry.n, d, d), (d, d)):
        raise ValueError(f"tensors must have shape ({geometry.n}, {d}, {d}) or ({d}, {d}), got {t.shape}")
    pairs = geometry.pairs
    if plus is not None and np.shape(plus) != (len(pairs),):
        raise ValueError(f"plus must have shape ({len(pairs)},) (one coefficient per pair), got {np.shape(plus)}")
    weights = geometry.gradient_weights
    if compiled.enabled():
        s_pairs = np.empty(0) if plus is None else plus
        indptr, indices, data = compiled.two_step_product(pairs.indptr, pairs.j, weights, t.reshape(-1, d, d), s_pairs)
        return sp.csr_matrix((data, indices, indptr), shape=(geometry.n, geometry.n))
    product = geometry.divergence_matrix @ geometry.gradient_shaped(weights, t)
    return product if plus is None else sp.csr_matrix(difference_matrix(geometry.pattern, pairs, plus) + product)


def assemble(
    geometry: Geometry,
    mobility: TensorField,
    info: dict[str, Any] | None = None,
) -> sp.csr_matrix:
    """Two-step operator: (L p)_I = sum_J V_J (M_J <grad p>_J - M_I <grad p>_I) . g~_IJ, L = D blockdiag(M) G.

    Parameters
    ----------
    geometry : Geometry
        Cloud, pairs and kernel at h = eta dx (support 2h; the stencil reaches 4h).
    mobility : TensorField
        The full tensor M.
    info : dict, optional
        Filled with ``scheme`` and ``nnz``.

    Returns
    -------
    scipy.sparse.csr_matrix, (N, N)
    """
    tensors = mobility.evaluate(geometry.cloud.points)
    matrix = two_step_matrix(geometry, tensors[0] if mobility.is_constant else tensors)
    if info is not None:
        info.update(scheme="two-step", nnz=matrix.nnz)
    return matrix
