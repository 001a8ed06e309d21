"""The constraint rows of the positive-stencil linear programs (theory §5.5): the moments a
stencil meets and the cost it minimises.

For scaled candidate offsets e_J = d_J / dx, moment r of a stencil s is sum_J s_J phi_r(e_J), with
phi_r a monomial of order 1 (e_a), 2 (e_a e_b, a <= b) or 3 (e_a e_b e_c, a <= b <= c):
:func:`moment_indices`. A flux column of a Neumann particle B (offset e_B, conormal c = M^_I n_B;
:mod:`~anisph.operators.positive.boundary`) enters the first moments as -+c and the second as
-+(c_a e_b + c_b e_a), the third not at all. The LP cost of a column is |e_J|^q for particles and
boundary points, q |c_B| |e_B|^(q - 1) for a flux column.
"""

from __future__ import annotations

from itertools import combinations_with_replacement

import numpy as np
from numpy.typing import NDArray

from .candidates import _FLUX_PLUS


def moment_indices(dim: int, orders: tuple[int, ...]) -> list[tuple[int, ...]]:
    """The independent monomials of the given orders: e_a (order 1), e_a e_b with a <= b (2), e_a
    e_b e_c with a <= b <= c (3)."""
    return [t for k in orders for t in combinations_with_replacement(range(dim), k)]


def _monomials(e: NDArray[np.float64], index: list[tuple[int, ...]]) -> NDArray[np.float64]:
    """(P, m) values of the monomials of ``index`` at the scaled offsets e (P, d)."""
    # Contiguous per-axis rows and reuse of the lower-order products: this is memory-bound.
    rows = {(a,): np.ascontiguousarray(e[:, a]) for a in range(e.shape[1])}
    out = np.empty((e.shape[0], len(index)))
    for k, t in enumerate(index):
        if t not in rows:
            rows[t] = rows[t[:-1]] * rows[t[-1:]]
        out[:, k] = rows[t]
    return out


def _columns(
    e: NDArray[np.float64],
    kind: NDArray[np.int8] | None,
    aux: NDArray[np.float64] | None,
    index: list[tuple[int, ...]],
) -> NDArray[np.float64]:
    """(P, m) constraint columns of the candidates: monomials of e for particles and boundary
    points; for a flux column (offset e of its Neumann particle, conormal c = aux) -+c in the
    first moments, -+(c_a e_b + c_b e_a) in the second, 0 in the third."""
    out = _monomials(e, index)
    if kind is None:
        return out
    flux = np.flatnonzero(kind >= _FLUX_PLUS)
    if flux.size:
        c, x = aux[flux], e[flux]
        sign = np.where(kind[flux] == _FLUX_PLUS, -1.0, 1.0)
        for k, t in enumerate(index):
            if len(t) == 1:
                out[flux, k] = sign * c[:, t[0]]
            elif len(t) == 2:
                out[flux, k] = sign * (c[:, t[0]] * x[:, t[1]] + c[:, t[1]] * x[:, t[0]])
            else:
                out[flux, k] = 0.0
    return out


def _costs(
    e: NDArray[np.float64],
    kind: NDArray[np.int8] | None,
    aux: NDArray[np.float64] | None,
    power: float,
) -> NDArray[np.float64]:
    """|e|^q for particles and boundary points, q |c| |e|^(q - 1) for flux columns."""
    r2 = np.einsum("pk,pk->p", e, e)
    cost = r2 ** (0.5 * power)
    if kind is not None:
        flux = np.flatnonzero(kind >= _FLUX_PLUS)
        if flux.size:
            cost[flux] = (
                power * np.linalg.norm(aux[flux], axis=1) * r2[flux] ** (0.5 * (power - 1.0))
            )
    return cost
