"""Schwaiger (2008)-type corrected kernel-sum Laplacian for a scalar mobility (theory §5.2).

    (L p)_I = kappa_I [ sum_J V_J c_IJ F_IJ (p_J - p_I) - 2 m_I N_I . <grad p>_I ],
    kappa_I = d / tr Gamma_I,   N_I = sum_J V_J F_IJ x_IJ,

with m = tr M / d and c_IJ the pair mean of :func:`anisph.core.tensors.pair_coefficient`. kappa
removes the lattice bias of Brookshaw, the N-term its first-moment error next to a truncated
support. The N-term uses 2 m_I N_I, not the c-weighted moment, so that the physical grad m . grad p
carried by c_IJ survives for variable m. The N-term has no sign: the M-matrix property is lost. The
normalised-only variant (kappa, no N-term) keeps it but keeps the first-moment error too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ..core import compiled
from ..core.assembly import difference_matrix
from ..core.blocks import pair_blocks
from ..core.progress import Reporter
from ..core.sph import Geometry
from ..core.tensors import TensorField, pair_tensor_products
from .base import Assembly, Scheme, check_bool
from .brookshaw import MeanOptions, kernel_sum_coefficients
from .positive import BoxBoundary


@dataclass(frozen=True)
class SphericalOptions(MeanOptions):
    """The options of the corrected kernel sums (schwaiger, lukyanov-vuik's spherical part).

    Attributes
    ----------
    mean : "harmonic" (default) or "arithmetic", the pair mean c_IJ
        (:func:`anisph.core.tensors.pair_coefficient`)
    normalised_only : keep kappa, drop the N-term: an M-matrix, not consistent next to a truncated
        support
    """

    normalised_only: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        check_bool("normalised_only", self.normalised_only)


def normalisation(geometry: Geometry) -> NDArray[np.float64]:
    """kappa_I = d / tr Gamma_I, (N,); ValueError naming the particles with tr Gamma_I = 0 (no
    neighbours)."""
    trace = np.trace(geometry.gamma, axis1=1, axis2=2)
    bad = np.flatnonzero(~(trace > 0))
    if bad.size:
        k = int(bad[0])
        raise ValueError(
            f"cloud: {bad.size} particle(s) have no neighbours within 2h = "
            f"{geometry.kernel.support * geometry.h:.4g} "
            f"(tr Gamma = 0); first: particle {k} at {geometry.cloud.points[k].tolist()}; "
            "increase eta"
        )
    return geometry.dim / trace


def spherical_coefficients(
    geometry: Geometry,
    m: NDArray[np.float64],
    mean: str = "harmonic",
    normalised_only: bool = False,
) -> NDArray[np.float64]:
    """Pair coefficients a_IJ (P,) of the spherical operator for the scalar field m (N,).

    a_IJ = kappa_I (V_J c_IJ F_IJ - 2 m_I N_I . V_J g~_IJ); the N-term is dropped when
    ``normalised_only``. With them (L p)_I = sum_J a_IJ (p_J - p_I). With numba and a built-in
    kernel (:meth:`Geometry.fused_kernel`) in one pass over the pairs, F_IJ and c_IJ evaluated
    there.
    """
    m = np.asarray(m, dtype=np.float64)
    if m.shape != (geometry.n,):
        raise ValueError(f"m must have shape ({geometry.n},), got {m.shape}")
    if not (np.isfinite(m).all() and (m > 0).all()):
        k = int(np.argmax(~(np.isfinite(m) & (m > 0))))
        raise ValueError(f"m must be positive and finite; particle {k} has m = {m[k]}")
    pairs = geometry.pairs
    fused = geometry.fused_pairs()
    if fused is not None:
        if mean not in ("harmonic", "arithmetic"):
            raise ValueError(f"mean must be 'harmonic' or 'arithmetic', got {mean!r}")
        if normalised_only:
            moment, weights = np.zeros((0, geometry.dim)), np.zeros((0, geometry.dim))
        else:
            moment, weights = 2.0 * m[:, None] * geometry.first_moment, geometry.gradient_weights
        return compiled.spherical_pairs(
            fused,
            m,
            mean == "harmonic",
            normalisation(geometry),
            moment,
            weights,
        )
    coeff = kernel_sum_coefficients(geometry, m, mean)
    if not normalised_only:
        moment = 2.0 * m[:, None] * geometry.first_moment
        coeff -= pair_tensor_products(moment[:, None, :], pairs.i, geometry.gradient_weights)[:, 0]
    kappa = normalisation(geometry)
    for blk in pair_blocks(len(pairs)):
        coeff[blk] *= kappa[pairs.i[blk]]
    return coeff


def spherical_operator(
    geometry: Geometry,
    m: NDArray[np.float64],
    mean: str = "harmonic",
    normalised_only: bool = False,
) -> sp.csr_matrix:
    """(L p)_I = kappa_I [ sum_J V_J c_IJ F_IJ (p_J - p_I) - 2 m_I N_I . <grad p>_I ] for m (N,),
    CSR (N, N)."""
    coeff = spherical_coefficients(geometry, m, mean=mean, normalised_only=normalised_only)
    return difference_matrix(geometry.pattern, geometry.pairs, coeff)


class Schwaiger(Scheme):
    """Schwaiger operator: (L p)_I = kappa_I [ sum_J V_J c_IJ F_IJ (p_J - p_I) - 2 m_I N_I .
    <grad p>_I ] for m = tr M / d (only the spherical part of M enters).

    Diagnostics: ``mean``, ``normalised_only``.
    """

    name = "schwaiger"
    Options = SphericalOptions

    def assemble(
        self,
        geometry: Geometry,
        mobility: TensorField,
        options: SphericalOptions,
        *,
        boundary: BoxBoundary | None = None,
        progress: Reporter | None = None,
        matrix_only: bool = False,
    ) -> Assembly:
        m = mobility.scalar(geometry.cloud.points)
        matrix = spherical_operator(
            geometry, m, mean=options.mean, normalised_only=options.normalised_only
        )
        return Assembly(
            matrix, {"mean": options.mean, "normalised_only": bool(options.normalised_only)}
        )


SCHEME = Schwaiger()
