"""Brookshaw (1985) kernel-sum Laplacian for a scalar, heterogeneous mobility (theory §5.1).

    (L p)_I = sum_J V_J c_IJ F_IJ (p_J - p_I),   c_IJ = 4 m_I m_J / (m_I + m_J)  or  m_I + m_J,

with m = tr M / d. Every off-diagonal is >= 0, so -L with Dirichlet rows is an M-matrix, and
diag(V) L is symmetric. The scheme is not consistent next to a truncated support (boundary rows'
neighbours: an O(1/h) first-moment error N_I . grad p) nor on disordered clouds, carries a lattice
bias of about 1 % (tr Gamma_I / d != 1 at finite h), and sees only tr M of a full tensor.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..core.assembly import difference_matrix
from ..core.progress import Reporter
from ..core.sph import Geometry
from ..core.tensors import MEANS, TensorField, pair_coefficient
from .base import Assembly, Capabilities, Scheme, check_choice
from .positive import BoxBoundary


@dataclass(frozen=True)
class MeanOptions:
    """The pair mean of a kernel-sum scheme.

    Attributes
    ----------
    mean : "harmonic" (default) or "arithmetic": c_IJ = 4 m_I m_J / (m_I + m_J) (twice the
        harmonic mean) or m_I + m_J; both give 2m for constant m
    """

    mean: str = "harmonic"

    def __post_init__(self) -> None:
        check_choice("mean", self.mean, MEANS)


def kernel_sum_coefficients(
    geometry: Geometry, m: NDArray[np.float64], mean: str = "harmonic"
) -> NDArray[np.float64]:
    """a_IJ = V_J c_IJ F_IJ (P,) for the scalar field m (N,): the pair weights of every
    kernel-sum Laplacian."""
    pairs = geometry.pairs
    coeff = pair_coefficient(m, pairs.i, pairs.j, mean)
    coeff *= geometry.vf
    return coeff


class Brookshaw(Scheme):
    """Brookshaw operator: (L p)_I = sum_J V_J c_IJ F_IJ (p_J - p_I), c_IJ from m = tr M / d
    (only the spherical part of M enters).

    An M-matrix with Dirichlet rows, and diag(V) L is symmetric (CG on the reduced system).
    Diagnostics: ``mean``.
    """

    name = "brookshaw"
    Options = MeanOptions
    capabilities = Capabilities(symmetric_with_volumes=True)

    def assemble(
        self,
        geometry: Geometry,
        mobility: TensorField,
        options: MeanOptions,
        *,
        boundary: BoxBoundary | None = None,
        progress: Reporter | None = None,
        matrix_only: bool = False,
    ) -> Assembly:
        m = mobility.scalar(geometry.cloud.points)
        coeff = kernel_sum_coefficients(geometry, m, options.mean)
        matrix = difference_matrix(geometry.pattern, geometry.pairs, coeff)
        return Assembly(matrix, {"mean": options.mean})


SCHEME = Brookshaw()
