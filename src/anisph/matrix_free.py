"""Matrix-free operators: the two-step product S + D blockdiag(T) G on the pair list, and the system around it.

Assembled, the Lukyanov-Vuik operator L = L^S + D blockdiag(M^D) G has the 4h stencil of a product
of two 2h stencils: ~170 nonzeros per row in 2D at eta = 2 (2.2 KB per particle); from scratch at
1e6 particles it takes 12.9x the bare pair search to assemble, against 3.3x to make it ready to
apply (jitter 0.3, benchmarks/README.md). Applied, it is two passes over the pair list that the
geometry holds anyway: g = G p, q_I = T_I g_I, then y = D q + S p.

The AMG preconditioner needs a matrix; :meth:`TwoStepOperator.compact` gives the part of L on the
2h pair pattern, every entry outside it added to the row's diagonal. The AMG filter
(:func:`anisph.solvers.filtered_matrix`) had dropped those entries anyway: measured with one
W-cycle, GMRES to 1e-8, 2D, eta 2, the hierarchy on the compact matrix needs exactly the iterations
of the hierarchy on the full matrix (seed system 1e5 lattice / jitter 0.3: 15 / 18; rotated tensor
of anisotropy 1e-2 / 1e-3 on 4e4 particles: 48 / 60; the layered case: 24), where the spherical
part alone needs 18 / 21 / 77 / 105 / 24.

:class:`SystemOperator` puts the problem's rows around an operator: -L p on unknown rows, p_I on
Dirichlet rows, -R p on Neumann rows, as :func:`anisph.solve.system` does for a matrix.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from . import compiled
from .assembly import difference_matrix
from .operators.two_step import two_step_matrix
from .problem import Problem
from .sph import Geometry


class TwoStepOperator(spla.LinearOperator):
    """(L p)_I = sum_J s_IJ (p_J - p_I) + sum_K w_IK . (T_K g_K - T_I g_I), g = G p, applied on the pair list.

    Parameters
    ----------
    geometry : Geometry
        Pairs and gradient weights w_IJ (:attr:`Geometry.gradient_weights`), read at every product.
    tensors : (N, d, d) or one (d, d)
        The tensors T (the deviatoric part M^D for Lukyanov-Vuik).
    plus : (P,), optional
        Pair coefficients s_IJ of a difference stencil S added to the product (the spherical part);
        None means S = 0.

    With numba (:mod:`anisph.compiled`) a product is one parallel sweep over the pairs where
    neighbours are close in index (:attr:`anisph.neighbours.Pairs.bandwidth`), two passes otherwise;
    without numba scipy multiplies G, D and S, built on first use. :meth:`tocsr` assembles the same operator
    (:func:`anisph.operators.two_step.two_step_matrix`), :meth:`compact` its 2h part.
    """

    def __init__(self, geometry: Geometry, tensors: NDArray[np.float64], plus: NDArray[np.float64] | None = None) -> None:
        t = np.asarray(tensors, dtype=np.float64)
        d, n = geometry.dim, geometry.n
        if t.shape not in ((n, d, d), (d, d)):
            raise ValueError(f"tensors must have shape ({n}, {d}, {d}) or ({d}, {d}), got {t.shape}")
        npairs = len(geometry.pairs)
        if plus is not None and np.shape(plus) != (npairs,):
            raise ValueError(f"plus must have shape ({npairs},) (one coefficient per pair), got {np.shape(plus)}")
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
                pairs.indptr, pairs.j, geo.gradient_weights, self._stacked(), self._s_pairs(), x, self._work, pairs.bandwidth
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
        """L on the pair pattern (pairs and diagonal), each row's entries outside it added to its diagonal, CSR (N, N).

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


class SystemOperator(spla.LinearOperator):
    """A p: -(L p)_I on unknown rows, p_I on Dirichlet rows, -(R p) on Neumann rows, for an operator L.

    ``R`` (n_Neumann, N) holds the Neumann flux balances (:func:`anisph.neumann.neumann_rows`), or
    None for a problem without Neumann particles. The matrix form is :func:`anisph.solve.system`.
    """

    def __init__(self, problem: Problem, L: spla.LinearOperator, R: sp.csr_matrix | None = None) -> None:
        n = problem.cloud.n
        if L.shape != (n, n):
            raise ValueError(f"L must have shape ({n}, {n}), got {L.shape}")
        if problem.neumann_mask.any() and R is None:
            raise ValueError("the problem has Neumann particles: SystemOperator needs their rows R")
        super().__init__(dtype=np.float64, shape=(n, n))
        self.L = L
        self.R = None if R is None else sp.csr_matrix(R)
        self._zero = ~problem.unknown_mask
        self._dirichlet = np.flatnonzero(problem.dirichlet_mask)
        self._neumann = np.flatnonzero(problem.neumann_mask)

    def _matvec(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        x = np.asarray(p, dtype=np.float64).reshape(-1)
        y = self.L.matvec(x)
        np.negative(y, out=y)
        y[self._zero] = 0.0
        y[self._dirichlet] = x[self._dirichlet]
        if self.R is not None:
            y[self._neumann] = -(self.R @ x)
        return y
