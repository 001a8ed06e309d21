"""SPH approximations on a particle cloud: sums, moments, corrected gradient and divergence.

Conventions (theory §2, §4): x_IJ = r_J - r_I, g_IJ = grad_{r_I} W(|r_I - r_J|, h) = F_IJ x_IJ with
F_IJ = -W'(r_IJ) / r_IJ >= 0; correction matrix C_I = sum_J V_J x_IJ (x) g_IJ; corrected kernel
gradient g~_IJ = C_I^{-T} g_IJ, so that sum_J V_J x_IJ (x) g~_IJ = I exactly.

:class:`Geometry` computes each of these once per (cloud, eta, kernel) and caches it, so that
several schemes (and the flux reconstruction) share the pair search and the gradient.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from . import compiled
from .assembly import (
    StencilPattern,
    divergence_difference_matrix,
    gradient_difference_matrix,
    row_sums,
)
from .blocks import pair_blocks
from .cloud import DEFAULT_ETA, ParticleCloud
from .compiled.geometry import (
    FusedPairs,
    gradient_weights,
    least_squares_inverse_rows,
    pair_moments,
)
from .compiled.gradients import gradient_csr
from .compiled.inverses import small_inverse
from .compiled.shapes import kernel_code
from .kernels import DEFAULT_KERNEL, Kernel, get_kernel
from .neighbours import Pairs, neighbour_pairs, variable_pairs
from .smoothing import (
    RCOND_FIT,
    check_smoothing,
    grown_lengths,
    normal_matrices,
    quadratic_monomials,
    resolve,
    spread,
    starting_lengths,
)
from .tensors import pair_tensor_products

RCOND_MIN = 1e-8
"""Smallest accepted reciprocal 1-norm condition number of a correction matrix C_I."""

RCOND_MIN_LSQ = 1e-12
"""Smallest accepted lambda_min / lambda_max of a least-squares normal matrix (offsets scaled by
h)."""

GRADIENTS = ("sph", "quadratic")
"""Gradient reconstructions: the corrected SPH gradient (exact for linear p) and the local
least-squares fit of gradient and Hessian together (exact for quadratic p)."""

DEFAULT_GRADIENT = "quadratic"
"""The <grad p> of the correction terms, the Neumann rows and the flux unless one is named: the
least-squares fit, exact for quadratic p (``"sph"``, the talk's corrected SPH gradient, is exact
for linear p only and loses consistency next to a truncated support)."""

GRADIENT_WEIGHTS = {"sph": "sph_gradient_weights", "quadratic": "least_squares_gradient_weights"}
"""The cached :class:`Geometry` attribute holding the pair weights of each gradient method."""


def _check_eta(eta: float) -> float:
    eta = float(eta)
    if not (eta > 0 and np.isfinite(eta)):
        raise ValueError(f"eta (h / dx) must be positive and finite, got {eta}")
    return eta


def batched_inverse(c: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Inverses and reciprocal 1-norm condition numbers of a stack of (d, d) matrices, d <= 3.

    Closed-form adjugate / determinant; singular matrices get rcond = 0 and a NaN inverse. With
    numba one matrix at a time (:func:`anisph.core.compiled.inverses.small_inverse`, no
    stack-sized temporaries).
    """
    if compiled.enabled():
        return small_inverse(c)
    d = c.shape[-1]
    if d == 1:
        det = c[:, 0, 0].copy()
        adj = np.ones_like(c)
    elif d == 2:
        det = c[:, 0, 0] * c[:, 1, 1] - c[:, 0, 1] * c[:, 1, 0]
        adj = np.empty_like(c)
        adj[:, 0, 0] = c[:, 1, 1]
        adj[:, 1, 1] = c[:, 0, 0]
        adj[:, 0, 1] = -c[:, 0, 1]
        adj[:, 1, 0] = -c[:, 1, 0]
    else:
        adj = np.empty_like(c)
        for a in range(3):
            for b in range(3):
                r0, r1 = [k for k in range(3) if k != b]
                c0, c1 = [k for k in range(3) if k != a]
                minor = c[:, r0, c0] * c[:, r1, c1] - c[:, r0, c1] * c[:, r1, c0]
                adj[:, a, b] = (-1) ** (a + b) * minor
        det = np.einsum("nk,nk->n", c[:, 0, :], adj[:, :, 0])
    ok = np.abs(det) > 0
    inv = np.full_like(c, np.nan)
    inv[ok] = adj[ok] / det[ok, None, None]
    norm = np.abs(c).sum(axis=1).max(axis=1)
    inorm = np.abs(inv).sum(axis=1).max(axis=1)
    rcond = np.zeros(len(c))
    good = ok & (norm > 0)
    rcond[good] = 1.0 / (norm[good] * inorm[good])
    return inv, rcond


class Geometry:
    """Pairs, kernel sums and corrected gradients of one cloud at h = eta dx, computed once.

    Parameters
    ----------
    cloud : ParticleCloud
    eta : float
        h / dx (the smoothing length in units of the spacing; the support radius is 2h).
    kernel : "cubic", "wendland" or a Kernel instance
    gradient : "quadratic" (default, :data:`DEFAULT_GRADIENT`) or "sph"
        The <grad p> of every scheme's correction terms (:attr:`gradient_weights`, G, D):
        the corrected SPH gradient V_J C_I^{-T} g_IJ of the talk, exact for linear p, or the
        least-squares fit of gradient and Hessian (:attr:`least_squares_gradient_weights`), exact
        for quadratic p, which keeps the correction terms consistent next to a truncated support.
    smoothing : "uniform" (default), "variable" or "auto" (:mod:`anisph.core.smoothing`)
        One smoothing length h = eta dx, or one per particle, h_I = eta s_I from its local
        spacing (:attr:`h_particles`), each pair's kernel at h_IJ = (h_I + h_J) / 2 and the pairs
        those with r_IJ < 2 h_IJ; ``h`` is then the largest h_I. The compiled pair kernels
        take a length per particle as well. "auto": variable where the
        cloud's widest spacing asks for it (:func:`~anisph.core.smoothing.resolve`), and also,
        at eta >= 1, where one length leaves a particle's quadratic fit degenerate (decided on
        the pairs, :attr:`pairs`); :attr:`smoothing` says which.
    lengths : (N,) positive floats, optional
        Variable smoothing lengths h_I given instead of computed (``smoothing="variable"``): a
        rank of the parallel backend takes the whole cloud's.
    """

    def __init__(
        self,
        cloud: ParticleCloud,
        eta: float = DEFAULT_ETA,
        kernel: str | Kernel = DEFAULT_KERNEL,
        gradient: str = DEFAULT_GRADIENT,
        smoothing: str = "uniform",
        lengths: ArrayLike | None = None,
    ) -> None:
        if not isinstance(cloud, ParticleCloud):
            raise TypeError(f"cloud must be a ParticleCloud, got {type(cloud).__name__}")
        if gradient not in GRADIENTS:
            raise ValueError(f"gradient must be one of {', '.join(GRADIENTS)}, got {gradient!r}")
        self.cloud = cloud
        self.eta = _check_eta(eta)
        self.kernel = get_kernel(kernel, cloud.dim)
        # "auto" may still switch to variable lengths once the pairs show degenerate neighbours;
        # a support below 2 dx (eta < 1) is a chosen nearest-neighbour stencil, which stays.
        self._may_grow = check_smoothing(smoothing) == "auto" and self.eta >= 1.0
        self._given = None
        if lengths is not None:
            if smoothing != "variable":
                raise ValueError(f"lengths are variable smoothing lengths: smoothing={smoothing!r}")
            given = np.array(lengths, dtype=np.float64)
            if given.shape != (cloud.n,) or not (np.isfinite(given).all() and (given > 0).all()):
                raise ValueError(
                    f"lengths must be ({cloud.n},) positive finite smoothing lengths, got shape "
                    f"{given.shape}"
                )
            self._given = given
        self._set_lengths(resolve(smoothing, cloud, self.eta))
        self.gradient_method = gradient

    def _set_lengths(self, smoothing: str) -> None:
        self._smoothing = smoothing
        self._h_particles: NDArray[np.float64] | None = None
        # Variable lengths of its own grow on the pairs (:attr:`pairs`), given ones stay.
        self._grows = smoothing == "variable" and self._given is None
        if smoothing == "variable":
            self._h_particles = (
                starting_lengths(self.cloud, self.eta, self.kernel.support)
                if self._given is None
                else self._given
            )
            self._h_particles.flags.writeable = False
            self._h = float(self._h_particles.max())
        else:
            self._h = self.eta * self.cloud.spacing

    def _settled(self) -> None:
        # "auto" and growing lengths decide on the pairs: every reader of the lengths waits.
        if self._may_grow or self._grows:
            self.pairs  # noqa: B018

    def lengths_in_effect(self) -> tuple[str, float]:
        """(:attr:`smoothing`, :attr:`h`) as they stand, without building the pairs to settle
        them: until the pairs are built nothing has used the lengths (a cell scheme never
        builds them), and the choice made so far is the one in effect."""
        return self._smoothing, self._h

    @property
    def smoothing(self) -> str:
        """ "uniform" or "variable": the smoothing lengths in effect."""
        self._settled()
        return self._smoothing

    @property
    def h(self) -> float:
        """The smoothing length, the largest h_I with variable lengths."""
        self._settled()
        return self._h

    @property
    def h_particles(self) -> NDArray[np.float64] | None:
        """h_I (N,) with variable lengths, else None."""
        self._settled()
        return self._h_particles

    def __repr__(self) -> str:
        return (
            f"Geometry(n={self.cloud.n}, dim={self.dim}, eta={self.eta}, "
            f"kernel={self.kernel.name}, "
            f"gradient={self.gradient_method}, smoothing={self.smoothing})"
        )

    @property
    def dim(self) -> int:
        return self.cloud.dim

    def drop_cached(self, keep: tuple[str, ...] = ("pairs",)) -> None:
        """Forget every cached quantity but those named in ``keep``; each is recomputed on its
        next use."""
        for name in [k for k, v in type(self).__dict__.items() if isinstance(v, cached_property)]:
            if name not in keep:
                self.__dict__.pop(name, None)

    @property
    def n(self) -> int:
        return self.cloud.n

    def fused_kernel(self) -> tuple[int, float, float, NDArray[np.float64]] | None:
        """(code, sigma / h^d, -sigma / h^(d + 2), lengths) of the kernel for the compiled pair
        kernels, or None.

        ``lengths``: :attr:`h_particles` with variable lengths (each pair then at h_IJ), else
        empty. None where the compiled kernels are off or the kernel is not one of
        :mod:`anisph.core.kernels`' own (:func:`anisph.core.compiled.shapes.kernel_code`; the
        compiled kernels evaluate W and F pair by pair from the offsets, so that neither the offsets
        nor W, F are stored).
        """
        code = kernel_code(self.kernel)
        if code is None:
            return None
        sigma, d = self.kernel.sigma, self.dim
        lengths = np.zeros(0) if self.h_particles is None else self.h_particles
        return code, sigma / self.h**d, -sigma / self.h ** (d + 2), lengths

    def fused_pairs(self, pairs: Pairs | None = None) -> FusedPairs | None:
        """``pairs`` (default :attr:`pairs`), the points, volumes, h and :meth:`fused_kernel` as
        every compiled pair kernel takes them (:mod:`anisph.core.compiled.geometry`), or None
        where :meth:`fused_kernel` is."""
        kernel = self.fused_kernel()
        if kernel is None:
            return None
        pairs = self.pairs if pairs is None else pairs
        return FusedPairs(
            pairs.indptr, pairs.j, self.cloud.points, self.cloud.volumes, self.h, kernel
        )

    @cached_property
    def _moments(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        fused = self.fused_pairs()
        assert fused is not None
        return pair_moments(fused)

    @cached_property
    def pairs(self) -> Pairs:
        """Ordered neighbour pairs with r_IJ < 2h (2 h_IJ with variable smoothing lengths).

        With ``smoothing="auto"`` resolved to one length, the quadratic fit's normal matrices are
        formed here (and kept for :attr:`least_squares_gradient_weights`): where one of them is
        degenerate the geometry takes variable lengths instead (``smoothing`` becomes
        "variable"), before anything has used the pairs. Variable lengths of its own (not
        given) start from :func:`~anisph.core.smoothing.starting_lengths`, and the same fit on
        their pairs says which must grow (:func:`~anisph.core.smoothing.grown_lengths`; the pairs
        are then searched again at the grown lengths).
        """
        may_grow, self._may_grow = self._may_grow, False
        support = self.kernel.support
        if self._h_particles is None:
            pairs = neighbour_pairs(self.cloud.points, support * self._h)
            if not may_grow:
                return pairs
            fit = self._least_squares_fit(pairs)
            if (fit[1] >= RCOND_MIN_LSQ).all():
                self.__dict__["_fit"] = fit
                return pairs
            self._set_lengths("variable")
        assert self._h_particles is not None
        pairs = variable_pairs(self.cloud.points, support * self._h_particles)
        if not self._grows:
            return pairs
        self._grows = False
        # The fit the gradient needs anyway says where the lengths must grow.
        fit = self._least_squares_fit(pairs)
        bad = np.flatnonzero(~(fit[1] >= RCOND_FIT))
        if not bad.size:
            self.__dict__["_fit"] = fit
            return pairs
        h = grown_lengths(self.cloud, self._h_particles, self.kernel, bad, fit[1][bad])
        h.flags.writeable = False
        self._h_particles, self._h = h, float(h.max())
        return variable_pairs(self.cloud.points, support * h)

    @cached_property
    def h_pairs(self) -> float | NDArray[np.float64]:
        """h_IJ = (h_I + h_J) / 2 per pair, (P,); h itself with one smoothing length."""
        if self.h_particles is None:
            return self.h
        hp = self.h_particles
        return 0.5 * (hp[self.pairs.i] + hp[self.pairs.j])

    @property
    def _w0(self) -> float | NDArray[np.float64]:
        """W(0, h_I): the particle's own term of the SPH sums."""
        if self.h_particles is None:
            return float(self.kernel.value(0.0, self.h))
        return self.kernel.value(np.zeros(self.n), self.h_particles)

    @property
    def _h_rows(self) -> float | NDArray[np.float64]:
        """h_I of each pair's row (the length that scales the least-squares offsets)."""
        if self.h_particles is None:
            return self.h
        return self.h_particles[self.pairs.i]

    @cached_property
    def pattern(self) -> StencilPattern:
        """CSR pattern of the pairs plus the diagonal."""
        return StencilPattern.from_pairs(self.pairs)

    @cached_property
    def w(self) -> NDArray[np.float64]:
        """Kernel value W_IJ per pair."""
        return self.kernel.value(self.pairs.r, self.h_pairs)

    @cached_property
    def f(self) -> NDArray[np.float64]:
        """F_IJ = -W'(r_IJ) / r_IJ >= 0 per pair."""
        return self.kernel.gradient_factor(self.pairs.r, self.h_pairs)

    @property
    def vj(self) -> NDArray[np.float64]:
        """V_J per pair (not cached: the products below gather it block by block)."""
        return self.cloud.volumes[self.pairs.j]

    def times_vj(self, values: NDArray[np.float64]) -> NDArray[np.float64]:
        """V_J values_IJ for a (P,) pair array, without a pair-sized V_J array."""
        out = np.empty(len(values))
        volumes, j = self.cloud.volumes, self.pairs.j
        for blk in pair_blocks(len(values)):
            np.multiply(volumes[j[blk]], values[blk], out=out[blk])
        return out

    @cached_property
    def vf(self) -> NDArray[np.float64]:
        """V_J F_IJ per pair: the weight of every kernel-sum Laplacian."""
        return self.times_vj(self.f)

    def shepard(self) -> NDArray[np.float64]:
        """Shepard sum S_I = sum_J V_J W_IJ, J = I included (1 in the continuum interior)."""
        return row_sums(self.pairs, self.times_vj(self.w)) + self.cloud.volumes * self._w0

    def interpolate(self, values: ArrayLike) -> NDArray[np.float64]:
        """SPH interpolation <A>_I = sum_J A_J W_IJ V_J, J = I included (talk eq. 3)."""
        a = self._per_particle(values, "values")
        w0 = self._w0
        pair = self.times_vj(self.w).reshape((-1,) + (1,) * (a.ndim - 1)) * a[self.pairs.j]
        self_term = (self.cloud.volumes * w0).reshape((-1,) + (1,) * (a.ndim - 1)) * a
        return row_sums(self.pairs, pair) + self_term

    @cached_property
    def first_moment(self) -> NDArray[np.float64]:
        """N_I = sum_J V_J F_IJ x_IJ, (N, d); 0 in the continuum interior."""
        if self.fused_kernel() is not None:
            return self._moments[1]
        x = self.pairs.x
        return np.column_stack([row_sums(self.pairs, self.vf * x[:, a]) for a in range(self.dim)])

    @cached_property
    def gamma(self) -> NDArray[np.float64]:
        """Gamma_I = sum_J V_J F_IJ x_IJ (x) x_IJ, (N, d, d); I in the continuum interior."""
        if self.fused_kernel() is not None:
            return self._moments[0]
        x = self.pairs.x
        d = self.dim
        out = np.empty((self.n, d, d))
        vfx = np.empty(len(x))
        term = np.empty(len(x))
        for a in range(d):
            np.multiply(self.vf, x[:, a], out=vfx)
            for b in range(a, d):
                np.multiply(vfx, x[:, b], out=term)
                out[:, a, b] = row_sums(self.pairs, term)
                out[:, b, a] = out[:, a, b]
        return out

    @cached_property
    def correction(self) -> NDArray[np.float64]:
        """C_I = sum_J V_J x_IJ (x) g_IJ, (N, d, d). Equal to Gamma_I for the radial kernels
        here."""
        return self.gamma

    @cached_property
    def correction_inverse(self) -> NDArray[np.float64]:
        """C_I^{-1}, (N, d, d); raises ValueError for particles with rcond(C_I) < RCOND_MIN."""
        inv, rcond = batched_inverse(self.correction)
        bad = np.flatnonzero(~(rcond >= RCOND_MIN))
        if bad.size:
            k = int(bad[0])
            counts = self.pairs.counts
            raise ValueError(
                f"cloud: {bad.size} particle(s) have a singular or ill-conditioned correction "
                "matrix "
                f"(rcond < {RCOND_MIN:g}); first: particle {k} at {self.cloud.points[k].tolist()} "
                "with "
                f"{int(counts[k])} neighbours within 2h = {self.kernel.support * self.h:.4g} "
                f"(rcond = {rcond[k]:.3g}); indices "
                f"{bad[:10].tolist()}{' ...' if bad.size > 10 else ''}. "
                "Increase eta or check the cloud for isolated or collinear particles."
            )
        return inv

    @cached_property
    def corrected_gradient(self) -> NDArray[np.float64]:
        """g~_IJ = C_I^{-T} g_IJ with g_IJ = F_IJ x_IJ, (P, d)."""
        return self._corrected_x(self.f)

    @cached_property
    def sph_gradient_weights(self) -> NDArray[np.float64]:
        """V_J g~_IJ, (P, d): <grad p>_I = sum_J V_J (p_J - p_I) g~_IJ, exact for linear p."""
        fused = self.fused_pairs()
        if fused is not None:
            return gradient_weights(fused, "sph", self.correction_inverse)
        return self._corrected_x(self.vf)

    def _least_squares_fit(self, pairs: Pairs) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The first d rows of A_I^{-1} (N, d, k; NaN where A_I is ill-conditioned) and lambda_min /
        lambda_max of A_I (N,) on ``pairs`` (:attr:`least_squares_gradient_weights`)."""
        d = self.dim
        fused = self.fused_pairs(pairs)
        if fused is not None:
            # Variable lengths grow below RCOND_FIT: the ratio must decide there as the exact one.
            certify = RCOND_FIT if self._h_particles is not None else RCOND_MIN_LSQ
            return least_squares_inverse_rows(fused, certify)
        omega, phi, _ = self._fit_terms(pairs)
        normal = normal_matrices(pairs.i, omega, phi, self.n)
        rcond = spread(normal)
        inv = np.full((self.n, d, len(phi)), np.nan)
        good = rcond >= RCOND_MIN_LSQ
        inv[good] = np.linalg.inv(normal[good])[:, :d, :]
        return inv, rcond

    def _fit_terms(
        self, pairs: Pairs
    ) -> tuple[NDArray[np.float64], list[NDArray[np.float64]], float | NDArray[np.float64]]:
        """V_J W_IJ, the monomials phi_IJ (k arrays of (P,)) and h_I per pair (or h), on
        ``pairs`` (which may not yet be :attr:`pairs`)."""
        omega, s, h_rows = self.fit_terms(pairs)
        return omega, quadratic_monomials(s), h_rows

    def fit_terms(
        self, pairs: Pairs, block: slice = slice(None)
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], float | NDArray[np.float64]]:
        """The terms of the least-squares fits on the pairs ``block`` of ``pairs`` (which may not
        yet be :attr:`pairs`): omega_IJ = V_J W(r_IJ, h_IJ), the offsets s = x_IJ / h_I (P, d)
        and h_I per pair (or h itself): h_IJ = (h_I + h_J) / 2 with variable lengths, as the
        compiled kernels' ``_pair_length``."""
        hp = self.h_particles
        i, j = pairs.i[block], pairs.j[block]
        h_rows: float | NDArray[np.float64] = self.h if hp is None else hp[i]
        h_pair = self.h if hp is None else 0.5 * (hp[i] + hp[j])
        omega = self.cloud.volumes[j] * self.kernel.value(pairs.r[block], h_pair)
        s = pairs.x[block] / (h_rows[:, None] if isinstance(h_rows, np.ndarray) else h_rows)
        return omega, s, h_rows

    @cached_property
    def _fit(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return self._least_squares_fit(self.pairs)

    @cached_property
    def least_squares_gradient_weights(self) -> NDArray[np.float64]:
        """Least-squares gradient weights w_IJ = V_J W_IJ (A_I^{-1} phi_IJ)[:d] / h, (P, d), exact
        for quadratic p.

        phi_IJ = (s, s_a s_b for a <= b) with s = x_IJ / h and A_I = sum_J V_J W_IJ phi_IJ phi_IJ^T:
        the fit p_J - p_I ~ grad p . x_IJ + 1/2 x_IJ^T H x_IJ over the same neighbours. Particles
        whose A_I is singular or ill-conditioned (too few or degenerate neighbours) raise
        ValueError.
        """
        pairs = self.pairs
        d = self.dim
        k = d + d * (d + 1) // 2
        inv, rcond = self._fit
        # The weights hold what the gradient needs of the fit: its inverse rows may go.
        del self.__dict__["_fit"]
        bad = np.flatnonzero(~(rcond >= RCOND_MIN_LSQ))
        if bad.size:
            kk = int(bad[0])
            raise ValueError(
                f"cloud: {bad.size} particle(s) have too few or degenerate neighbours for the "
                "quadratic "
                f"least-squares gradient ({k} unknowns); first: particle {kk} at "
                f"{self.cloud.points[kk].tolist()} "
                f"with {int(pairs.counts[kk])} neighbours (rcond {rcond[kk]:.2g}). Increase eta, "
                "pass smoothing='variable' (lengths grown where neighbours are degenerate) or use "
                "the 'sph' gradient."
            )
        fused = self.fused_pairs()
        if fused is not None:
            return gradient_weights(fused, "quadratic", inv)
        omega, phi, h_rows = self._fit_terms(pairs)
        rows = [[np.ascontiguousarray(inv[:, a, m]) for m in range(k)] for a in range(d)]
        out = np.empty((d, len(pairs)))
        # Block by block: block-sized temporaries are recycled, P-sized ones cost fresh pages.
        for blk in pair_blocks(len(pairs)):
            ib = pairs.i[blk]
            scale = omega[blk] / (h_rows[blk] if isinstance(h_rows, np.ndarray) else h_rows)
            for a in range(d):
                acc = rows[a][0][ib] * phi[0][blk]
                for m in range(1, k):
                    acc += rows[a][m][ib] * phi[m][blk]
                np.multiply(acc, scale, out=out[a, blk])
        return out.T

    def gradient_weights_for(self, method: str) -> NDArray[np.float64]:
        """Pair weights (P, d) of the gradient reconstruction ``method`` ("sph" or "quadratic")."""
        if method in GRADIENT_WEIGHTS:
            return getattr(self, GRADIENT_WEIGHTS[method])
        raise ValueError(f"gradient must be one of {', '.join(GRADIENTS)}, got {method!r}")

    @property
    def gradient_weights(self) -> NDArray[np.float64]:
        """Weights w_IJ (P, d) of the geometry's gradient: <grad p>_I = sum_J w_IJ (p_J - p_I)."""
        return self.gradient_weights_for(self.gradient_method)

    def _corrected_x(self, scale: NDArray[np.float64]) -> NDArray[np.float64]:
        """scale_IJ C_I^{-T} x_IJ, (P, d), stored column by column like ``pairs.x``."""
        cinv = self.correction_inverse
        i = self.pairs.i
        x = self.pairs.x
        d = self.dim
        entries = [[np.ascontiguousarray(cinv[:, b, a]) for b in range(d)] for a in range(d)]
        out = np.empty((d, len(x)))
        # Block by block: block-sized temporaries are recycled, P-sized ones cost fresh pages.
        for blk in pair_blocks(len(x)):
            ib, xb = i[blk], x[blk]
            for a in range(d):
                acc = entries[a][0][ib] * xb[:, 0]
                for b in range(1, d):
                    acc += entries[a][b][ib] * xb[:, b]
                np.multiply(acc, scale[blk], out=out[a, blk])
        return out.T

    # G and D separately: building both when one is asked for costs ~20 % more time and memory.
    @cached_property
    def gradient_matrix(self) -> sp.csr_matrix:
        """Gradient G, CSR (N d, N), rows I d + a: exact for linear p (quadratic p with
        gradient="quadratic")."""
        return self.gradient_shaped(self.gradient_weights)

    def gradient_shaped(
        self, weights: NDArray[np.float64], tensors: NDArray[np.float64] | None = None
    ) -> sp.csr_matrix:
        """(G_w p)_(I d + a) = sum_J (T_I w_IJ)_a (p_J - p_I) for pair weights w (P, d), CSR (N d,
        N).

        ``tensors`` T: (N, d, d), one (d, d), or None for the identity. With numba straight from
        the pair list (:func:`anisph.core.compiled.gradients.gradient_csr`); otherwise on
        :attr:`pattern` (:func:`anisph.core.assembly.gradient_difference_matrix`). Same layout.
        """
        d = weights.shape[1]
        if compiled.enabled():
            t = (
                np.eye(d)[None]
                if tensors is None
                else np.asarray(tensors, dtype=np.float64).reshape(-1, d, d)
            )
            indptr, indices, data = gradient_csr(self.pairs.indptr, self.pairs.j, weights, t)
            return sp.csr_matrix((data, indices, indptr), shape=(self.n * d, self.n))
        if tensors is not None:
            weights = pair_tensor_products(tensors, self.pairs.i, weights)
        return gradient_difference_matrix(self.pattern, self.pairs, weights)

    @cached_property
    def divergence_matrix(self) -> sp.csr_matrix:
        """Divergence D, CSR (N, N d), columns J d + a: exact for linear (or, "quadratic",
        quadratic) vector fields."""
        return divergence_difference_matrix(self.pattern, self.pairs, self.gradient_weights)

    def gradient(self, values: ArrayLike) -> NDArray[np.float64]:
        """<grad p>_I = sum_J w_IJ (p_J - p_I) (the geometry's gradient) for p (N,), or each
        column of p (N, k) -> (N, k, d)."""
        p = self._per_particle(values, "values")
        dp = p[self.pairs.j] - p[self.pairs.i]
        wts = self.gradient_weights
        if p.ndim == 1:
            return row_sums(self.pairs, wts * dp[:, None])
        return row_sums(self.pairs, dp[:, :, None] * wts[:, None, :])

    def divergence(self, values: ArrayLike) -> NDArray[np.float64]:
        """<div q>_I = sum_J w_IJ . (q_J - q_I) for q (N, d), w the geometry's gradient weights."""
        q = self._per_particle(values, "values")
        if q.shape[1:] != (self.dim,):
            raise ValueError(f"values must have shape ({self.n}, {self.dim}), got {q.shape}")
        dq = q[self.pairs.j] - q[self.pairs.i]
        return row_sums(self.pairs, np.einsum("pk,pk->p", dq, self.gradient_weights))

    def tensor_divergence(self, tensors: ArrayLike) -> NDArray[np.float64]:
        """(div M)_a = sum_b <d_b M_ab>_I from the corrected divergence of the rows of M (N, d,
        d)."""
        m = self._per_particle(tensors, "tensors")
        if m.shape[1:] != (self.dim, self.dim):
            raise ValueError(
                f"tensors must have shape ({self.n}, {self.dim}, {self.dim}), got {m.shape}"
            )
        dm = m[self.pairs.j] - m[self.pairs.i]
        return row_sums(self.pairs, np.einsum("pab,pb->pa", dm, self.gradient_weights))

    def _per_particle(self, values: ArrayLike, name: str) -> NDArray[np.float64]:
        a = np.asarray(values, dtype=np.float64)
        if a.ndim == 0 or a.shape[0] != self.n:
            raise ValueError(
                f"{name} must have {self.n} rows (one per particle), got shape {a.shape}"
            )
        if not np.isfinite(a).all():
            raise ValueError(f"{name} must be finite")
        return a


def gradient_matrix(
    cloud: ParticleCloud, eta: float = DEFAULT_ETA, kernel: str | Kernel = "cubic"
) -> sp.csr_matrix:
    """Corrected SPH gradient: (G p)_(I d + a) = sum_J V_J (p_J - p_I) (C_I^{-T} g_IJ)_a, CSR (N
    d, N)."""
    return Geometry(cloud, eta, kernel, "sph").gradient_matrix


def divergence_matrix(
    cloud: ParticleCloud, eta: float = DEFAULT_ETA, kernel: str | Kernel = "cubic"
) -> sp.csr_matrix:
    """Corrected SPH divergence: (D q)_I = sum_J V_J (q_J - q_I) . C_I^{-T} g_IJ, CSR (N, N d)."""
    return Geometry(cloud, eta, kernel, "sph").divergence_matrix
