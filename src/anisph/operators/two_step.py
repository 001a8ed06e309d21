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

from ..assembly import gradient_difference_matrix
from ..sph import Geometry
from ..tensors import TensorField


def two_step_matrix(geometry: Geometry, tensors: NDArray[np.float64]) -> sp.csr_matrix:
    """L = D . blockdiag(T_1 ... T_N) . G for tensors T, (N, d, d) or one constant (d, d), CSR (N, N).

    H = blockdiag(T) G has the pattern of G: its weights are T_I V_J g~_IJ, so it is built
    directly from the pair list; the only sparse product is D @ H. Column indices of the result
    are not sorted (scipy's product leaves them in accumulation order).
    """
    t = np.asarray(tensors, dtype=np.float64)
    d = geometry.dim
    if t.shape not in ((geometry.n, d, d), (d, d)):
        raise ValueError(f"tensors must have shape ({geometry.n}, {d}, {d}) or ({d}, {d}), got {t.shape}")
    pairs = geometry.pairs
    weights = geometry.gradient_weights
    # Column by column: numpy's matmul of a (P, d) array by a (d, d) one is ~15x slower, and
    # repeating T to its pairs (sorted by I) at once would cost d^2 P memory.
    pre = np.zeros_like(weights)
    for a in range(d):
        for b in range(d):
            pre[:, a] += (t[a, b] if t.ndim == 2 else np.repeat(t[:, a, b], pairs.counts)) * weights[:, b]
    h_matrix = gradient_difference_matrix(geometry.pattern, pairs, pre)
    return geometry.divergence_matrix @ h_matrix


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
