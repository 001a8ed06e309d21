"""Full-moment tensor-corrected kernel-sum operator (Fatehi-Manzari type, theory §5.4).

    (L p)_I = sum_J w_IJ (p_J - p_I) - (sum_J w_IJ x_IJ) . <grad p>_I + (div M)_I . <grad p>_I,
    w_IJ = 2 V_J F_IJ e_IJ . B_I . e_IJ,
    B_I symmetric with sum_ab B_ab T_I^{cdab} = M_I^{cd},
    T_I^{abcd} = sum_J V_J F_IJ x^a x^b x^c x^d / r_IJ^2.

By construction sum_J w_IJ x_IJ^T A x_IJ = 2 tr(M_I A) on any cloud; the first-moment correction
makes the row exact for linear p, so it is exact for quadratic p with constant M wherever the odd
moments of the stencil vanish (lattice interior) and consistent to second order on smooth maps; it
is not consistent on randomly perturbed clouds. For heterogeneous M the sum approximates M : grad
grad p only, hence the (div M) . grad p term (div M from the corrected divergence of M's rows;
skipped for a constant field). Its stencil is that of the pairs (2h). Signs: on a lattice at
anisotropy 2 the interior rows are a Z-pattern; from anisotropy 10 (40 degrees) some w_IJ are
negative, and next to a truncated support the first-moment correction carries both signs.
"""

from __future__ import annotations

from itertools import combinations_with_replacement

import numpy as np
from numpy.typing import NDArray

from ..core.assembly import difference_matrix, row_sums
from ..core.compiled.geometry import fourth_moment_systems, full_moment_weights
from ..core.progress import Reporter
from ..core.sph import Geometry
from ..core.tensors import TensorField
from .base import Assembly, Capabilities, NoOptions, Scheme
from .positive import BoxBoundary

ETA = 1.3
"""full-moment's own h / dx: its moments are exact on any support, and a smaller one averages
the Hessian's variation over fewer neighbours, so e_p falls with eta at the same second order
and with fewer pairs (theory §5.4; benchmarks/README.md, issue 28's section). At eta 1 some
corner particles of a jittered lattice have too few neighbours for the quadratic gradient."""

MOMENT_RCOND_MIN = 1e-10
"""Smallest accepted ratio of extreme eigenvalues of a particle's (symmetric) moment system."""


def _quadratic_monomials(geometry: Geometry) -> list[NDArray[np.float64]]:
    """The per-pair monomials x^a x^b of :func:`_index`'s pairs, each a contiguous (P,) array
    (the numpy path)."""
    x = geometry.pairs.x
    columns = [np.ascontiguousarray(x[:, a]) for a in range(geometry.dim)]
    return [columns[a] * columns[b] for a, b in _index(geometry.dim)]


def _index(dim: int) -> list[tuple[int, int]]:
    """The unknowns' index pairs (a, b), a <= b."""
    return list(combinations_with_replacement(range(dim), 2))


def _multiplicity(index: list[tuple[int, int]]) -> NDArray[np.float64]:
    """mu_ab: 1 on the diagonal, 2 off it (the unknown B_ab stands for B_ab and B_ba)."""
    return np.array([1.0 if a == b else 2.0 for a, b in index])


def _systems(geometry: Geometry, index: list[tuple[int, int]]) -> NDArray[np.float64]:
    """S_I[p, q] = mu_p mu_q T_I^{abce}, (N, k, k) (:func:`moment_coefficients`)."""
    fused = geometry.fused_pairs()
    if fused is not None:
        return fourth_moment_systems(fused, np.array(index))
    monomials = _quadratic_monomials(geometry)
    pairs = geometry.pairs
    base = geometry.vf / pairs.r**2
    mult = _multiplicity(index)
    k = len(index)
    # T^{abce} depends on the sorted index tuple only: 5 distinct sums in 2D, 15 in 3D.
    quartic: dict[tuple[int, ...], NDArray[np.float64]] = {}
    buffer = np.empty(len(pairs))
    system = np.empty((geometry.n, k, k))
    for p, (c, e) in enumerate(index):
        for q in range(p, k):
            key = tuple(sorted(index[q] + (c, e)))
            if key not in quartic:
                np.multiply(monomials[p], monomials[q], out=buffer)
                buffer *= base
                quartic[key] = row_sums(pairs, buffer)
            system[:, p, q] = system[:, q, p] = mult[p] * mult[q] * quartic[key]
    return system


def _solve_moments(
    geometry: Geometry, tensors: NDArray[np.float64], index: list[tuple[int, int]]
) -> NDArray[np.float64]:
    """The unknowns B_ab, a <= b, as (N, k): see :func:`moment_coefficients`."""
    d = geometry.dim
    n = geometry.n
    t = np.asarray(tensors, dtype=np.float64)
    if t.shape not in ((n, d, d), (d, d)):
        raise ValueError(f"tensors must have shape ({n}, {d}, {d}) or ({d}, {d}), got {t.shape}")
    system = _systems(geometry, index)
    mult = _multiplicity(index)
    k = len(index)
    if t.ndim == 2:
        rhs = np.broadcast_to(
            np.array([mult[p] * t[c, e] for p, (c, e) in enumerate(index)]), (n, k)
        )
    else:
        rhs = np.stack([mult[p] * t[:, c, e] for p, (c, e) in enumerate(index)], axis=1)

    bad, inverse = _ill_conditioned(system)
    if bad.size:
        j = int(bad[0])
        raise ValueError(
            f"cloud: {bad.size} particle(s) have a singular fourth-moment system T_I (full-moment "
            "scheme); "
            f"first: particle {j} at {geometry.cloud.points[j].tolist()} with "
            f"{int(geometry.pairs.counts[j])} neighbours "
            f"within 2h = {geometry.kernel.support * geometry.h:.4g}; indices {bad[:10].tolist()}"
            f"{' ...' if bad.size > 10 else ''}. Increase eta or check the cloud for collinear "
            "particles."
        )
    return np.einsum("npq,nq->np", inverse, rhs)


def _ill_conditioned(
    system: NDArray[np.float64],
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """The particles whose lambda_min / lambda_max <= MOMENT_RCOND_MIN, and the inverses (N, k,
    k): eigenvalues only where the bound lambda_min / lambda_max >= 1 / (|S|_F |S^{-1}|_F) does
    not clear them (a batched inverse is a quarter of the cost of a batched eigvalsh, and the
    solve reuses it)."""
    inverse = None
    try:
        with np.errstate(all="ignore"):
            inverse = np.linalg.inv(system)
        bound = 1.0 / np.sqrt(
            np.einsum("nij,nij->n", system, system) * np.einsum("nij,nij->n", inverse, inverse)
        )
        doubt = np.flatnonzero(~(bound > MOMENT_RCOND_MIN))
    except np.linalg.LinAlgError:
        doubt = np.arange(len(system))
    lam = np.linalg.eigvalsh(system[doubt])
    bad = doubt[~(lam[:, 0] > MOMENT_RCOND_MIN * lam[:, -1])]
    if inverse is None:
        # LU found an exact zero pivot where the eigenvalues clear every system (round-off).
        inverse = np.linalg.pinv(system)
    return bad, inverse


def moment_coefficients(geometry: Geometry, tensors: NDArray[np.float64]) -> NDArray[np.float64]:
    """B_I (N, d, d), symmetric, solving sum_ab B_ab T_I^{cdab} = M_I^{cd} for every particle.

    ``tensors`` is (N, d, d) or one constant (d, d). The d(d+1)/2 unknowns B_ab (a <= b) solve the
    symmetric system sum_(a<=b) mu_cd mu_ab T^{cdab} B_ab = mu_cd M^{cd}, mu = 1 on and 2 off the
    diagonal (the off-diagonal unknown stands for B_ab and B_ba), batched over particles. Raises
    ValueError naming the particles whose system is singular or ill-conditioned (too few or
    degenerate neighbours).
    """
    index = _index(geometry.dim)
    sol = _solve_moments(geometry, tensors, index)
    d = geometry.dim
    out = np.empty((geometry.n, d, d))
    for p, (a, b) in enumerate(index):
        out[:, a, b] = out[:, b, a] = sol[:, p]
    return out


class FullMoment(Scheme):
    """Full-moment operator: (L p)_I = sum_J w_IJ (p_J - p_I) + ((div M)_I - sum_J w_IJ x_IJ) .
    <grad p>_I, (div M) added unless the field is constant (module docstring).

    No options. Diagnostics: ``divergence_term`` (whether (div M) . grad p was added).
    """

    name = "full-moment"
    capabilities = Capabilities(default_eta=ETA)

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
        pairs = geometry.pairs
        tensors = mobility.evaluate(geometry.cloud.points)
        index = _index(geometry.dim)
        sol = _solve_moments(geometry, tensors[0] if mobility.is_constant else tensors, index)
        mult = _multiplicity(index)
        extra = (
            np.zeros((geometry.n, geometry.dim))
            if mobility.is_constant
            else geometry.tensor_divergence(tensors)
        )
        fused = geometry.fused_pairs()
        if fused is not None:
            w = full_moment_weights(
                fused,
                np.array(index),
                sol * mult,
                extra,
                geometry.gradient_weights,
            )
        else:
            w = _weights(geometry, index, sol * mult, extra)
        matrix = difference_matrix(geometry.pattern, pairs, w)
        return Assembly(matrix, {"divergence_term": not mobility.is_constant})


def _weights(
    geometry: Geometry,
    index: list[tuple[int, int]],
    coefficients: NDArray[np.float64],
    extra: NDArray[np.float64],
) -> NDArray[np.float64]:
    """w_IJ + c_I . g_IJ (P,) on the numpy path: see
    :func:`anisph.core.compiled.geometry.full_moment_weights`."""
    pairs = geometry.pairs
    counts = pairs.counts
    monomials = _quadratic_monomials(geometry)
    # w_IJ = 2 V_J F_IJ / r^2 sum_(a<=b) mu_ab B_I,ab x^a x^b; pairs are sorted by I, so
    # per-particle values reach their pairs by np.repeat (a contiguous copy) rather than a
    # gather at pairs.i.
    w = np.zeros(len(pairs))
    for p in range(len(index)):
        w += np.repeat(coefficients[:, p], counts) * monomials[p]
    del monomials
    w *= 2.0 * geometry.vf / pairs.r**2
    correction = extra - row_sums(pairs, w[:, None] * pairs.x)
    w += np.einsum("pk,pk->p", np.repeat(correction, counts, axis=0), geometry.gradient_weights)
    return w


SCHEME = FullMoment()
