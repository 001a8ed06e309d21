"""High-order least-squares operator: the kernel-weighted polynomial fit of degree q (theory §5.6).

    (L p)_I = sum_J w_IJ (p_J - p_I),   w_IJ = V_J W_IJ (A_I^{-1} l_I) . phi(x_IJ / h_I),
    A_I = sum_J V_J W_IJ phi_IJ phi_IJ^T,   phi = (s^alpha, 1 <= |alpha| <= q),
    l_I = ((div M)_I / h_I, 2 M_I,ab / h_I^2 for a <= b, 0 above degree 2),

(:func:`anisph.core.fits.operator_weights`): the row applies M_I : grad grad + (div M)_I . grad to
the weighted least-squares polynomial of degree q through the neighbours' differences (a
generalised finite difference, or moving least squares with the SPH kernel as weight). It is exact
for every polynomial p of degree <= q with constant M, and its truncation error is O(h^(q - 1)) on
any cloud whose fits are well posed: q = 4 (the default) is third order on scattered clouds and
fourth on lattices and their jitter, where the odd terms of the error cancel to leading order. Its
rows carry both signs (no M-matrix), like full-moment's, and it is for smooth media: across a jump
of M the polynomial is the wrong model. The fit of degree q has m = C(q + d, d) - 1 unknowns (14
in 2D, 34 in 3D at q = 4), so its support must hold some 2.5 m neighbours: :data:`ETA` in 2D.

A particle whose fit of degree q is not well posed (lambda_min / lambda_max of A_I below
:data:`~anisph.core.smoothing.RCOND_FIT`: the corners of a box see a quarter of a support) takes
the highest lower degree whose fit is, down to 2, so its row stays exact for quadratics:
``info["lowered"]`` counts them, ``info["lowered_interior"]`` those that are not boundary
particles (whose rows the boundary rows do not replace). A particle without a well-posed fit of
degree 2 raises ValueError, unless it is a boundary particle: its row is then left empty
(``info["unfitted"]``) for the boundary row to replace.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.linalg import LinearOperator

from ..core import compiled
from ..core.assembly import difference_matrix
from ..core.compiled.gradients import tensor_gradient
from ..core.fits import operator_weights
from ..core.progress import Reporter
from ..core.smoothing import RCOND_FIT
from ..core.sph import Geometry
from ..core.tensors import TensorField
from .base import Assembly, Capabilities, Part, Scheme
from .positive import BoxBoundary

ETA = 1.7
"""high-order's own h / dx: a support of radius 3.4 dx holds about 36 neighbours in 2D, 2.5 times
the 14 unknowns of the degree-4 fit. At 1.5 the fit is well posed but the operator is not stable
on jittered clouds (GMRES stalls from 4e4 particles; benchmarks/README.md, issue 28)."""

DEGREES = (2, 3, 4, 5, 6)
"""The fits' degrees q accepted."""


@dataclass(frozen=True)
class HighOrderOptions:
    """Options of the high-order scheme.

    Attributes
    ----------
    degree : q, the fit's polynomial degree (one of :data:`DEGREES`; a higher degree needs a
        larger eta)
    owned : (N,) the rows a part of a distributed cloud owns (set by :meth:`HighOrder.for_part`;
        None: every row): only they are counted and checked, a ghost's support is cut by the
        part's halo
    """

    degree: int = 4
    owned: NDArray[np.bool_] | None = dataclasses.field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        if isinstance(self.degree, bool) or not isinstance(self.degree, (int, np.integer)):
            raise TypeError(f"degree must be an integer, got {self.degree!r}")
        if self.degree not in DEGREES:
            raise ValueError(
                f"degree must be one of {', '.join(map(str, DEGREES))}, got {self.degree}"
            )


class HighOrder(Scheme):
    """High-order operator: (L p)_I = sum_J w_IJ (p_J - p_I) with the weights of the degree-q
    least-squares fit (module docstring).

    Options: ``degree`` (4). Diagnostics: ``degree``, ``lowered`` and ``lowered_interior``
    (particles whose rows took a lower degree, all and those that are not boundary particles),
    ``unfitted`` (boundary particles without a well-posed fit: empty rows) and
    ``divergence_term`` (whether (div M) . grad p is in the rows). Its particle flux
    (``flux="pairs"``, the default) is -M_I times the fit's own gradient (:class:`FitFlux`).
    """

    name = "high-order"
    Options = HighOrderOptions
    capabilities = Capabilities(
        default_eta=ETA,
        default_flux="pairs",
        own_pair_flux=True,
        counts=(("lowered",), ("lowered_interior",), ("unfitted",)),
    )

    def assemble(
        self,
        geometry: Geometry,
        mobility: TensorField,
        options: HighOrderOptions,
        *,
        boundary: BoxBoundary | None = None,
        progress: Reporter | None = None,
        matrix_only: bool = False,
    ) -> Assembly:
        cloud = geometry.cloud
        tensors = mobility.evaluate(cloud.points[:1] if mobility.is_constant else cloud.points)
        fit = operator_weights(
            geometry,
            int(options.degree),
            tensors,
            RCOND_FIT,
            gradient=not matrix_only,
        )
        level, ratio = fit.level, fit.ratio
        mine = np.ones(cloud.n, dtype=bool) if options.owned is None else options.owned
        # A boundary particle's row is the boundary row: it may have no fit at all (the end of a
        # 1D cloud sees one neighbour).
        bad = np.flatnonzero((level < 0) & ~cloud.boundary & mine)
        if bad.size:
            j = int(bad[0])
            raise ValueError(
                f"cloud: {bad.size} particle(s) have too few or degenerate neighbours for the "
                "least-squares fit of the high-order scheme, even at degree 2; first: particle "
                f"{j} at {cloud.points[j].tolist()} with {int(geometry.pairs.counts[j])} "
                "neighbours "
                f"within 2h = {geometry.kernel.support * geometry.h:.4g} (lambda_min / lambda_max "
                f"{ratio[j]:.2g} < {RCOND_FIT:g}); indices {bad[:10].tolist()}"
                f"{' ...' if bad.size > 10 else ''}. Increase eta or check the cloud for collinear "
                "particles."
            )
        matrix = difference_matrix(geometry.pattern, geometry.pairs, fit.weights)
        flux = None
        if fit.gradient is not None:
            flux = FitFlux(
                geometry, fit.gradient, -(tensors[0] if mobility.is_constant else tensors)
            )
        return Assembly(
            matrix,
            pair_flux=flux,
            diagnostics={
                "degree": int(options.degree),
                "lowered": int(np.count_nonzero((level > 0) & mine)),
                "lowered_interior": int(np.count_nonzero((level > 0) & ~cloud.boundary & mine)),
                "unfitted": int(np.count_nonzero((level < 0) & mine)),
                "divergence_term": not mobility.is_constant,
            },
        )

    def for_part(self, options: HighOrderOptions, part: Part) -> HighOrderOptions:
        """The part's owned rows, so that its counts and checks are those rows' (summed over the
        parts: ``capabilities.counts``)."""
        return dataclasses.replace(options, owned=np.asarray(part.owned, dtype=bool))


class FitFlux(LinearOperator):
    """The particle flux of the fit, (N d, N): (F p)_(I d + a) = (T_I sum_J g_IJ (p_J - p_I))_a
    with T = -M and g the fit's gradient weights (P, d), applied from the pair list (a CSR of
    d P entries at 1e6 particles costs as much memory as the operator); :meth:`tocsr` builds
    the matrix."""

    def __init__(
        self, geometry: Geometry, gradient: NDArray[np.float64], tensors: NDArray[np.float64]
    ) -> None:
        self.geometry = geometry
        self.gradient = gradient
        self.tensors = np.asarray(tensors, dtype=np.float64)
        d = geometry.dim
        super().__init__(np.float64, (geometry.n * d, geometry.n))

    def _matvec(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        p = np.asarray(p, dtype=np.float64).ravel()
        if not compiled.enabled():
            return self.tocsr() @ p
        pairs = self.geometry.pairs
        d = self.geometry.dim
        t = self.tensors.reshape(-1, d, d)
        return tensor_gradient(pairs.indptr, pairs.j, self.gradient, t, p).ravel()

    def tocsr(self) -> sp.csr_matrix:
        """F as a CSR matrix."""
        return self.geometry.gradient_shaped(self.gradient, self.tensors)


SCHEME = HighOrder()
