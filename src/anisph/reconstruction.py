"""Gradient reconstructions used for the flux u = -M grad p.

Two pair-weight families, both in the difference form <grad p>_I = sum_J w_IJ (p_J - p_I):

- ``"sph"``: the corrected SPH gradient V_J C_I^{-T} g_IJ (exact for linear p; on disordered clouds
  the flux error is then only first order, METHOD §9);
- ``"quadratic"``: local weighted least squares for gradient and Hessian together, weights V_J W_IJ,
  same neighbours — exact for quadratic p on any cloud, so the flux keeps second order.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .assembly import row_sums
from .sph import Geometry

RCOND_MIN_LSQ = 1e-12
"""Smallest accepted lambda_min / lambda_max of a least-squares normal matrix (scaled offsets)."""

GRADIENTS = ("quadratic", "sph")


def _monomials(s: NDArray[np.float64]) -> list[NDArray[np.float64]]:
    d = s.shape[1]
    cols = [s[:, a] for a in range(d)]
    cols += [s[:, a] * s[:, b] for a in range(d) for b in range(a, d)]
    return cols


def quadratic_gradient_weights(geometry: Geometry) -> NDArray[np.float64]:
    """Pair weights of the least-squares gradient: w_IJ = V_J W_IJ (A_I^{-1} phi_IJ)[:d] / h, (P, d).

    phi_IJ = (s, s_a s_b for a <= b) with s = x_IJ / h, and A_I = sum_J V_J W_IJ phi_IJ phi_IJ^T; the
    fit p_J - p_I ~ grad p . x_IJ + 1/2 x_IJ^T H x_IJ is exact for quadratic p.
    """
    pairs = geometry.pairs
    d = geometry.dim
    s = pairs.x / geometry.h
    omega = geometry.vj * geometry.w
    phi = _monomials(s)
    k = len(phi)
    normal = np.empty((geometry.n, k, k))
    for m in range(k):
        for q in range(m, k):
            normal[:, m, q] = row_sums(pairs, omega * phi[m] * phi[q])
            normal[:, q, m] = normal[:, m, q]
    lam = np.linalg.eigvalsh(normal)
    rcond = np.where(lam[:, -1] > 0, lam[:, 0] / np.where(lam[:, -1] > 0, lam[:, -1], 1.0), 0.0)
    bad = np.flatnonzero(~(rcond >= RCOND_MIN_LSQ))
    if bad.size:
        kk = int(bad[0])
        raise ValueError(
            f"cloud: {bad.size} particle(s) have too few or degenerate neighbours for the quadratic flux "
            f"reconstruction ({k} unknowns); first: particle {kk} at {geometry.cloud.points[kk].tolist()} with "
            f"{int(pairs.counts[kk])} neighbours (rcond {rcond[kk]:.2g}). Increase eta or use flux='sph'."
        )
    inv = np.linalg.inv(normal)
    out = np.zeros((len(pairs), d))
    for a in range(d):
        for m in range(k):
            out[:, a] += inv[:, a, m][pairs.i] * phi[m]
    out *= (omega / geometry.h)[:, None]
    return out


def gradient_weights(geometry: Geometry, method: str = "quadratic") -> NDArray[np.float64]:
    """Pair weights (P, d) of the gradient reconstruction ``method`` ("quadratic" or "sph")."""
    if method == "quadratic":
        return quadratic_gradient_weights(geometry)
    if method == "sph":
        return geometry.gradient_weights
    raise ValueError(f"flux must be one of {', '.join(GRADIENTS)}, got {method!r}")
