"""Two-step operator D . blockdiag(M) . G alone (a diagnostic, theory §5.3).

    (L p)_I = <div(M <grad p>)>_I = sum_J V_J (M_J <grad p>_J - M_I <grad p>_I) . g~_IJ,

with the corrected gradient G and divergence D of :class:`anisph.core.sph.Geometry`. It is
consistent (second order on a lattice), but its stencil reaches neighbours of neighbours (4h) and it
suffers odd-even decoupling: on a lattice the checkerboard mode (-1)^(i+j+...) has <grad p> = 0 at
every particle with a full, symmetric neighbourhood, so L annihilates it (a spurious null mode), and
the scheme oscillates and diverges on distorted clouds. Do not use it for solving; it is here to
show why Lukyanov-Vuik keeps the spherical kernel-sum part.

The product S + D blockdiag(T) G also carries the deviatoric part of Lukyanov-Vuik, assembled
(:func:`two_step_matrix`) or applied without a matrix (:class:`TwoStepOperator`). Assembled it has
the 4h stencil of a product of two 2h stencils (~170 nonzeros per row in 2D at eta = 2); applied,
it is two passes over the pair list that the geometry holds anyway: g = G p, q_I = T_I g_I, then
y = D q + S p. The AMG preconditioner needs a matrix: :meth:`TwoStepOperator.compact` gives the part
of L on the 2h pair pattern with every entry outside it added to the row's diagonal, which the AMG
filter (:func:`anisph.system.solvers.filtered_matrix`) would have dropped anyway; the hierarchy
built on it needs the iterations of the one built on the full matrix (benchmarks/README.md).
"""

from __future__ import annotations

from functools import cached_property

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from ..core import compiled
from ..core.assembly import difference_matrix
from ..core.progress import Reporter
from ..core.sph import Geometry
from ..core.tensors import TensorField
from .base import Assembly, NoOptions, Reach, Scheme
from .positive import BoxBoundary


def two_step_matrix(
    geometry: Geometry, tensors: NDArray[np.float64], plus: NDArray[np.float64] | None = None
) -> sp.csr_matrix:
    """L = S + D . blockdiag(T_1 ... T_N) . G for tensors T, (N, d, d) or one constant (d, d), CSR
    (N, N).

    H = blockdiag(T) G has the pattern of G: its weights are T_I w_IJ, so it is built directly
    from the pair list. ``plus`` holds the pair coefficients s_IJ (P,) of a difference stencil
    (S p)_I = sum_J s_IJ (p_J - p_I) (the spherical part of Lukyanov-Vuik), added in the same
    pass; None means S = 0. With numba (:mod:`anisph.core.compiled`) the product runs row by row, in
    parallel, on the pair list itself; otherwise scipy's D @ H. Column indices of the result are
    not sorted (either product leaves them in accumulation order).
    """
    t = np.asarray(tensors, dtype=np.float64)
    d = geometry.dim
    if t.shape not in ((geometry.n, d, d), (d, d)):
        raise ValueError(
            f"tensors must have shape ({geometry.n}, {d}, {d}) or ({d}, {d}), got {t.shape}"
        )
    pairs = geometry.pairs
    if plus is not None and np.shape(plus) != (len(pairs),):
        raise ValueError(
            f"plus must have shape ({len(pairs)},) (one coefficient per pair), got {np.shape(plus)}"
        )
    weights = geometry.gradient_weights
    if compiled.enabled():
        s_pairs = np.empty(0) if plus is None else plus
        indptr, indices, data = compiled.two_step_product(
            pairs.indptr, pairs.j, weights, t.reshape(-1, d, d), s_pairs
        )
        return sp.csr_matrix((data, indices, indptr), shape=(geometry.n, geometry.n))
    product = geometry.divergence_matrix @ geometry.gradient_shaped(weights, t)
    return (
        product
        if plus is None
        else sp.csr_matrix(difference_matrix(geometry.pattern, pairs, plus) + product)
    )


class TwoStep(Scheme):
    """Two-step operator alone: (L p)_I = sum_J V_J (M_J <grad p>_J - M_I <grad p>_I) . g~_IJ,
    L = D blockdiag(M) G; the stencil reaches 4h. No options, no diagnostics."""

    name = "two-step"

    def assemble(
        self,
        geometry: Geometry,
        mobility: TensorField,
        options: NoOptions,
        *,
        boundary: BoxBoundary | None = None,
        progress: Reporter | None = None,
        matrix_only: bool = False,
    ) -> Assembly:
        tensors = mobility.evaluate(geometry.cloud.points)
        return Assembly(two_step_matrix(geometry, tensors[0] if mobility.is_constant else tensors))

    def reach(self, options: NoOptions, reach: Reach) -> float:
        """Products of two 2h stencils: 4h."""
        return 2.0 * reach.pairs


SCHEME = TwoStep()


class TwoStepOperator(spla.LinearOperator):
    """(L p)_I = sum_J s_IJ (p_J - p_I) + sum_K w_IK . (T_K g_K - T_I g_I), g = G p, applied on the
    pair list.

    Parameters
    ----------
    geometry : Geometry
        Pairs and gradient weights w_IJ (:attr:`Geometry.gradient_weights`), read at every product.
    tensors : (N, d, d) or one (d, d)
        The tensors T (the deviatoric part M^D for Lukyanov-Vuik).
    plus : (P,), optional
        Pair coefficients s_IJ of a difference stencil S added to the product (the spherical part);
        None means S = 0.

    With numba (:mod:`anisph.core.compiled`) a product is one parallel sweep over the pairs where
    neighbours are close in index (:attr:`anisph.core.neighbours.Pairs.bandwidth`), two passes
    otherwise; without numba scipy multiplies G, D and S, built on first use. :meth:`tocsr`
    assembles the same operator (:func:`two_step_matrix`), :meth:`compact` its 2h part.
    """

    def __init__(
        self,
        geometry: Geometry,
        tensors: NDArray[np.float64],
        plus: NDArray[np.float64] | None = None,
    ) -> None:
        t = np.asarray(tensors, dtype=np.float64)
        d, n = geometry.dim, geometry.n
        if t.shape not in ((n, d, d), (d, d)):
            raise ValueError(
                f"tensors must have shape ({n}, {d}, {d}) or ({d}, {d}), got {t.shape}"
            )
        npairs = len(geometry.pairs)
        if plus is not None and np.shape(plus) != (npairs,):
            raise ValueError(
                f"plus must have shape ({npairs},) (one coefficient per pair), got {np.shape(plus)}"
            )
        super().__init__(dtype=np.float64, shape=(n, n))
        self.geometry = geometry
        self.tensors = t
        self.plus = None if plus is None else np.asarray(plus, dtype=np.float64)

    def _stacked(self) -> NDArray[np.float64]:
        d = self.geometry.dim
        return self.tensors.reshape(-1, d, d)

    def _s_pairs(self) -> NDArray[np.float64]:
        return np.empty(0) if self.plus is None else self.plus

    def _matvec(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        x = np.asarray(p, dtype=np.float64).reshape(-1)
        geo = self.geometry
        if compiled.enabled():
            pairs = geo.pairs
            return compiled.two_step_apply(
                pairs.indptr,
                pairs.j,
                geo.gradient_weights,
                self._stacked(),
                self._s_pairs(),
                x,
                self._work,
                pairs.bandwidth,
            )
        G, D, S = self._matrices
        g = (G @ x).reshape(geo.n, geo.dim)
        t = self._stacked()
        q = np.einsum("nab,nb->na", t, g) if len(t) > 1 else g @ t[0].T
        y = D @ q.ravel()
        return y if S is None else y + S @ x

    @cached_property
    def _work(self) -> NDArray[np.float64]:
        # The gradient of the product, kept between products (one less fresh (N, d) array each).
        return np.empty((self.geometry.n, self.geometry.dim))

    @cached_property
    def _matrices(self) -> tuple[sp.csr_matrix, sp.csr_matrix, sp.csr_matrix | None]:
        geo = self.geometry
        S = None if self.plus is None else difference_matrix(geo.pattern, geo.pairs, self.plus)
        return geo.gradient_matrix, geo.divergence_matrix, S

    def tocsr(self) -> sp.csr_matrix:
        """The assembled operator, CSR (N, N) (4h stencil)."""
        return two_step_matrix(self.geometry, self.tensors, plus=self.plus)

    def compact(self) -> sp.csr_matrix:
        """L on the pair pattern (pairs and diagonal), each row's entries outside it added to its
        diagonal, CSR (N, N).

        Row sums are those of L; rows hold their pairs in order, then the diagonal.
        """
        geo = self.geometry
        n = geo.n
        if compiled.enabled():
            pairs = geo.pairs
            indptr, indices, data = compiled.two_step_compact(
                pairs.indptr, pairs.j, geo.gradient_weights, self._stacked(), self._s_pairs()
            )
            return sp.csr_matrix((data, indices, indptr), shape=(n, n))
        full = self.tocsr()
        pattern = geo.pattern
        ones = sp.csr_matrix((np.ones(pattern.nnz), pattern.indices, pattern.indptr), shape=(n, n))
        inside = sp.csr_matrix(full.multiply(ones))
        outside = np.asarray(full.sum(axis=1)).ravel() - np.asarray(inside.sum(axis=1)).ravel()
        return sp.csr_matrix(inside + sp.diags(outside))
