"""Wells of a problem: fixed-pressure cells or Peaceman connections at a bottom-hole pressure.

A :class:`WellCondition` names the particles a well is completed in. Without a well index the
particles are held at the well's pressure (Dirichlet particles inside the domain: the cells of a
fixed-pressure well); with one, each connection c adds the inflow

    q_c = WI_c (p_bh - p_c)

to its particle's balance (Peaceman's well model, :func:`anisph.io.cornerpoint.wells.peaceman_index`
gives WI for a deck's completions), so row I of the system reads
-(L p)_I + (WI_I / V_I) p_I = g_I + WI_I p_bh / V_I. A well's rate is the flow into the medium:
sum_c q_c for a Peaceman well, the reaction of its held particles for a fixed one
(:attr:`anisph.Solution.well_rates`).

A Peaceman well may be controlled by its rate instead: ``rate=q`` makes its bottom-hole pressure
an unknown with sum_c WI_c (p_bh - p_c) = q. The system is linear in the unknown pressures
beta_w of the k rate-controlled wells, so :func:`superpose_rates` solves it with k + 1 solves of
the same matrix: p = p_0 + sum_w beta_w phi_w, p_0 with beta = 0 and phi_w the response to
beta_w = 1, and beta from the k x k system sum_c WI_c (beta_w - p_c) = q_w (the Schur complement
of the wells' unknowns: nonsingular when some pressure is held or some well is at a pressure).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["WellCondition", "Wells", "check_wells", "superpose_rates"]


@dataclass(frozen=True, eq=False)
class WellCondition:
    """One well of a :class:`~anisph.Problem` (module docstring).

    Parameters
    ----------
    name : str
    particles : (m,) particle indices, or an (N,) boolean mask (turned into indices by the
        problem)
    pressure : float or None
        The bottom-hole pressure (Peaceman) or the held pressure (fixed); None with ``rate``.
    index : (m,) array of well indices WI_c >= 0 (one per connection, in the units of the
        solve: mobility times length, no Darcy constant), or None for a fixed-pressure well
    rate : float, optional
        A Peaceman well's rate into the medium (the units of the solve), its bottom-hole pressure
        then solved for (module docstring); give either ``pressure`` or ``rate``.
    """

    name: str
    particles: ArrayLike
    pressure: float | None
    index: ArrayLike | None = None
    rate: float | None = None

    @property
    def peaceman(self) -> bool:
        """Whether the well has well indices (else its particles are held at its pressure)."""
        return self.index is not None


@dataclass(frozen=True, eq=False)
class Wells:
    """The wells of a problem on a cloud of ``n`` particles, checked.

    Attributes
    ----------
    names : the wells' names, in the order given
    particles : per well, its particles (indices)
    pressure : per well, its pressure (0 for a rate-controlled one: the terms of p_0)
    index : per well, its WI per particle, or None (fixed)
    rate : per well, its target rate, or None (pressure-controlled)
    """

    names: tuple[str, ...]
    particles: tuple[NDArray[np.int64], ...]
    pressure: tuple[float, ...]
    index: tuple[NDArray[np.float64] | None, ...]
    rate: tuple[float | None, ...] = ()

    @property
    def rate_controlled(self) -> list[int]:
        """The positions of the rate-controlled wells."""
        return [k for k, q in enumerate(self.rate) if q is not None]

    def held(self, n: int) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
        """The particles of the fixed-pressure wells (N,) and their pressures there (N,)."""
        mask = np.zeros(n, dtype=bool)
        values = np.zeros(n)
        for p, v, wi in zip(self.particles, self.pressure, self.index, strict=True):
            if wi is None:
                mask[p] = True
                values[p] = v
        return mask, values

    def terms(self, n: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """sum_c WI_c and sum_c WI_c p_bh per particle, (N,) each (the Peaceman wells)."""
        index = np.zeros(n)
        inflow = np.zeros(n)
        for p, v, wi in zip(self.particles, self.pressure, self.index, strict=True):
            if wi is not None:
                np.add.at(index, p, wi)
                np.add.at(inflow, p, wi * v)
        return index, inflow

    @property
    def any_peaceman(self) -> bool:
        return any(wi is not None for wi in self.index)


def check_wells(wells: Sequence[WellCondition], n: int) -> Wells:
    """The wells ``wells`` of a problem on ``n`` particles as :class:`Wells`.

    Raises
    ------
    TypeError
        An item that is not a :class:`WellCondition`.
    ValueError
        Duplicate names, particles out of range, no particles, a well index of the wrong length
        or negative, a non-finite pressure, a particle of a fixed well in another well.
    """
    if isinstance(wells, WellCondition):
        wells = [wells]
    names: list[str] = []
    parts: list[NDArray[np.int64]] = []
    pressures: list[float] = []
    rates: list[float | None] = []
    indices: list[NDArray[np.float64] | None] = []
    for w in wells:
        if not isinstance(w, WellCondition):
            raise TypeError(f"wells: expected WellCondition items, got {type(w).__name__}")
        name = str(w.name)
        if name in names:
            raise ValueError(f"wells: two wells are named {name!r}")
        p = np.asarray(w.particles)
        if p.size == 0:
            raise ValueError(f"well {name!r}: no particles")
        if p.dtype == bool:
            if p.shape != (n,):
                raise ValueError(f"well {name!r}: a mask must have shape ({n},), got {p.shape}")
            p = np.flatnonzero(p)
        try:
            p = p.astype(np.int64, casting="safe").reshape(-1)
        except TypeError:
            raise TypeError(f"well {name!r}: particles must be integer indices or a mask") from None
        if p.size == 0:
            raise ValueError(f"well {name!r}: no particles")
        if p.min() < 0 or p.max() >= n:
            raise ValueError(f"well {name!r}: particle numbers must lie in [0, {n})")
        if (w.pressure is None) == (w.rate is None):
            raise ValueError(f"well {name!r}: give either a pressure or a rate")
        if w.rate is not None and w.index is None:
            raise ValueError(f"well {name!r}: a rate needs well indices (a Peaceman well)")
        value = w.pressure if w.rate is None else w.rate
        if not np.isfinite(float(value)):  # type: ignore[arg-type]
            what = "pressure" if w.rate is None else "rate"
            raise ValueError(f"well {name!r}: {what} must be finite, got {value!r}")
        pressure = 0.0 if w.pressure is None else float(w.pressure)
        rates.append(None if w.rate is None else float(w.rate))
        wi = None
        if w.index is not None:
            wi = np.asarray(w.index, dtype=np.float64).reshape(-1)
            if wi.size == 1:
                wi = np.full(p.shape, float(wi[0]))
            if wi.shape != p.shape:
                raise ValueError(
                    f"well {name!r}: {wi.size} well indices for {p.size} particles (one per "
                    "particle)"
                )
            if not (np.isfinite(wi) & (wi >= 0)).all():
                raise ValueError(f"well {name!r}: well indices must be finite and >= 0")
        names.append(name)
        parts.append(p)
        pressures.append(pressure)
        indices.append(wi)
    out = Wells(tuple(names), tuple(parts), tuple(pressures), tuple(indices), tuple(rates))
    # A particle held by a fixed well has an identity row: no other well can act on it, and two
    # wells' reactions at one particle cannot be told apart.
    owner = np.full(n, -1, dtype=np.int64)
    for k, (p, wi) in enumerate(zip(parts, indices, strict=True)):
        if wi is None:
            taken = owner[p] >= 0
            if taken.any():
                raise ValueError(
                    f"well {names[k]!r}: particle {int(p[taken][0])} is also held by well "
                    f"{names[owner[p][taken][0]]!r}"
                )
            owner[p] = k
    for k, (p, wi) in enumerate(zip(parts, indices, strict=True)):
        if wi is not None and (owner[p] >= 0).any():
            j = int(p[owner[p] >= 0][0])
            raise ValueError(
                f"well {names[k]!r}: particle {j} is held at a fixed pressure by well "
                f"{names[owner[j]]!r}; a Peaceman connection there would act on an identity row"
            )
    return out


def superpose_rates(
    p0: NDArray[np.float64],
    solve: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    units: Sequence[NDArray[np.float64]],
    connections: Sequence[tuple[NDArray[np.int64], NDArray[np.float64]]],
    targets: Sequence[float],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The pressure and the bottom-hole pressures of rate-controlled wells by superposition
    (module docstring).

    Parameters
    ----------
    p0 : the solution with every rate-controlled well at p_bh = 0
    solve : x -> A^-1 x, the system's solve
    units : per rate-controlled well w, the change of the right-hand side for p_bh,w = 1
    connections : per rate-controlled well, (the unknowns of its connections, their WI)
    targets : per rate-controlled well, its rate q_w = sum_c WI_c (p_bh,w - p_c)

    Returns
    -------
    (p, beta) : the pressure p_0 + sum_w beta_w phi_w and the bottom-hole pressures beta

    Raises
    ------
    ValueError
        The wells' k x k system is singular (every pressure free: only rates given).
    """
    phi = [solve(u) for u in units]
    k = len(units)
    gram = np.zeros((k, k))
    residual = np.zeros(k)
    for v, (cells, wi) in enumerate(connections):
        residual[v] = targets[v] + float(np.sum(wi * p0[cells]))
        for w in range(k):
            gram[v, w] = (float(wi.sum()) if v == w else 0.0) - float(np.sum(wi * phi[w][cells]))
    if not np.isfinite(np.linalg.cond(gram)) or np.linalg.cond(gram) > 1e14:
        raise ValueError(
            "rate-controlled wells: their pressures are not determined (no pressure is held and "
            "no well is at a pressure): give one well a pressure"
        )
    beta = np.linalg.solve(gram, residual)
    p = p0 + sum((b * f for b, f in zip(beta, phi, strict=True)), np.zeros_like(p0))
    return p, beta
