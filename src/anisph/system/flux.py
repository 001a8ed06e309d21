"""The flux u = -M grad p at every particle: from the pressure with a gradient fit, or from the
scheme's own pair fluxes.

- ``"quadratic"`` / ``"sph"``: u_I = -M_I <grad p>_I with that gradient;
- ``"pairs"``: u_I = 1/2 sum_J L_IJ (p_I - p_J) (r_J - r_I), the pair fluxes of the assembled
  operator L_h weighed by their lever arms (theory §11). For a conservative scheme these are the
  fluxes that cross between particles, so next to a jump of M the reconstruction is made of
  continuous fluxes instead of -M_I times a gradient fitted across the jump; it equals -M_I grad p
  for linear p wherever the scheme's second moment 1/2 sum_J L_IJ r_IJ r_IJ^T is M_I, first order
  otherwise (one-sided at boundary particles).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ..core import compiled
from ..core.compiled.gradients import tensor_gradient
from ..core.sph import Geometry


def pair_flux_operator(L: sp.csr_matrix, points: NDArray[np.float64]) -> sp.csr_matrix:
    """F (N d, N) with (F p)_(I d + a) = 1/2 sum_J L_IJ (p_I - p_J) (r_J - r_I)_a (see the module
    docstring), from the assembled operator L (N, N)."""
    L = sp.csr_matrix(L)
    n, d = points.shape
    rows = np.repeat(np.arange(n), np.diff(L.indptr))
    cols = L.indices
    lever = 0.5 * L.data[:, None] * (points[cols] - points[rows])
    out_rows = (rows[:, None] * d + np.arange(d)).ravel()
    # Column J gets -1/2 L_IJ (r_J - r_I); the diagonal gets the sum over J, so rows sum to 0.
    off = sp.csr_matrix((-lever.ravel(), (out_rows, np.repeat(cols, d))), shape=(n * d, n))
    diag = np.zeros((n, d))
    np.add.at(diag, rows, lever)
    return sp.csr_matrix(
        off
        + sp.csr_matrix(
            (diag.ravel(), (np.arange(n * d), np.repeat(np.arange(n), d))), shape=(n * d, n)
        )
    )


def flux_operator(
    geometry: Geometry, mobility: NDArray[np.float64], method: str = "quadratic"
) -> sp.csr_matrix:
    """Flux matrix F (N d, N): (F p)_(I d + a) = -(M_I <grad p>_I)_a with the gradient
    ``method``."""
    w = geometry.gradient_weights_for(method)
    return geometry.gradient_shaped(w, -np.asarray(mobility, dtype=np.float64))


def flux_values(
    geometry: Geometry,
    mobility: NDArray[np.float64],
    pressure: NDArray[np.float64],
    method: str = "quadratic",
) -> NDArray[np.float64]:
    """u_I = -M_I <grad p>_I, (N, d), with the gradient ``method``: F p, without F where numba
    runs."""
    n, d = geometry.n, geometry.dim
    if not compiled.enabled():
        return (flux_operator(geometry, mobility, method) @ pressure).reshape(n, d)
    pairs = geometry.pairs
    w = geometry.gradient_weights_for(method)
    tensors = -np.asarray(mobility, dtype=np.float64).reshape(-1, d, d)
    return tensor_gradient(
        pairs.indptr, pairs.j, w, tensors, np.asarray(pressure, dtype=np.float64)
    )


SMOOTH_MIN_FRACTION = 0.5
"""Below this fraction of particles away from jumps, the blend is not worth the kernel's pairs."""


def blended_flux_operator(
    geometry: Geometry,
    mobility: NDArray[np.float64],
    own: sp.csr_matrix,
    smooth: NDArray[np.bool_],
) -> sp.csr_matrix:
    """A scheme's own flux operator ``own`` (N d, N) next to jumps, -M <grad p> (quadratic fit,
    second order on smooth media) at the particles whose whole kernel support is ``smooth``.

    Returns ``own`` itself when fewer than :data:`SMOOTH_MIN_FRACTION` of the particles are
    smooth (a medium that jumps everywhere: the kernel's pairs would cost without a gain).
    """
    n, d = geometry.n, geometry.dim
    if smooth.mean() < SMOOTH_MIN_FRACTION:
        return own
    pairs = geometry.pairs
    # Smooth across the whole support: no kernel neighbour next to a jump.
    rough = np.bincount(pairs.i, weights=~smooth[pairs.j], minlength=n) > 0
    use = np.repeat(smooth & ~rough, d)
    if not use.any():
        return own
    fitted = flux_operator(geometry, mobility, "quadratic")
    keep = sp.diags(use.astype(np.float64))
    return sp.csr_matrix(keep @ fitted + sp.diags((~use).astype(np.float64)) @ own)
