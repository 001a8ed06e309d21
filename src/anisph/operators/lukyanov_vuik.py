"""Lukyanov-Vuik modified SPH for a full mobility tensor (the talk's main scheme, theory §5.3).

    L = L^S + L^D,   M = m I + M^D,  m = tr M / d,  tr M^D = 0,
    (L^S p)_I = kappa_I [ sum_J V_J c_IJ F_IJ (p_J - p_I) - 2 m_I N_I . <grad p>_I ],
    (L^D p)_I = sum_J V_J (M^D_J <grad p>_J - M^D_I <grad p>_I) . g~_IJ,   L^D = D blockdiag(M^D) G.

L^S is the Schwaiger operator with the harmonic pair mean c_IJ. L^D reaches neighbours of neighbours
(4h) and is assembled with one sparse product, or applied without a matrix
(:meth:`LukyanovVuik.operator`, :class:`anisph.operators.two_step.TwoStepOperator`); for an
isotropic field (M^D = 0) it is skipped.
L^S must stay: the two-step operator alone annihilates the lattice checkerboard mode (odd-even
decoupling, see :mod:`anisph.operators.two_step`), the kernel-sum spherical part damps it. The
N-term of L^S and the many small entries of L^D carry both signs: -L is not an M-matrix.
"""

from __future__ import annotations

import numpy as np

from ..core.assembly import difference_matrix
from ..core.progress import Reporter
from ..core.sph import Geometry
from ..core.tensors import TensorField
from .base import Assembly, Capabilities, Reach, Scheme
from .positive import BoxBoundary
from .schwaiger import SphericalOptions, spherical_coefficients
from .two_step import TwoStepOperator


class LukyanovVuik(Scheme):
    """Lukyanov-Vuik operator: L = L^S(m = tr M / d) + D blockdiag(M - m I) G (module
    docstring); L^D reaches 4h.

    Options: ``mean`` (the pair mean of the spherical part, "harmonic" by default: the talk's
    M^S_eff) and ``normalised_only`` (the spherical part without the N-term, see
    :mod:`anisph.operators.schwaiger`). Diagnostics: those two and ``deviatoric`` (whether L^D
    is there). :meth:`operator` gives L unassembled (:class:`TwoStepOperator`); for an isotropic
    field (no deviatoric part) L = L^S, a CSR matrix of the 2h stencil, either way.
    """

    name = "lukyanov-vuik"
    Options = SphericalOptions
    capabilities = Capabilities(matrix_free=True)

    def operator(
        self,
        geometry: Geometry,
        mobility: TensorField,
        options: SphericalOptions,
        *,
        boundary: BoxBoundary | None = None,
        progress: Reporter | None = None,
        matrix_only: bool = False,
    ) -> Assembly:
        points = geometry.cloud.points
        m, deviatoric = mobility.split(points)
        has_deviatoric = not mobility.is_isotropic and bool(np.any(deviatoric))
        diagnostics = {
            "mean": options.mean,
            "normalised_only": bool(options.normalised_only),
            "deviatoric": has_deviatoric,
        }
        coeff = spherical_coefficients(
            geometry, m, mean=options.mean, normalised_only=options.normalised_only
        )
        if not has_deviatoric:
            return Assembly(difference_matrix(geometry.pattern, geometry.pairs, coeff), diagnostics)
        L = TwoStepOperator(
            geometry, deviatoric[0] if mobility.is_constant else deviatoric, plus=coeff
        )
        return Assembly(L, diagnostics)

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
        built = self.operator(geometry, mobility, options, progress=progress)
        built.operator = built.matrix
        return built

    def reach(self, options: SphericalOptions, reach: Reach) -> float:
        """Products of two 2h stencils: 4h."""
        return 2.0 * reach.pairs


SCHEME = LukyanovVuik()
