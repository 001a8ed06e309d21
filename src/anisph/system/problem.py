"""Boundary-value problems -div(M grad p) = g with Dirichlet and Neumann data on a particle cloud.

Which particle carries which condition:

- **Neumann** particles: ``neumann_on`` (a mask or a callable on points); by default all boundary
  particles when only ``neumann`` is given. They must be boundary particles with outward normals.
- **Dirichlet** particles: ``dirichlet_on`` (mask or callable); by default every boundary particle
  that is not Neumann. Interior Dirichlet particles (wells) are allowed.
- **Wells** (``wells``, :class:`~anisph.system.wells.WellCondition`): the particles of a
  fixed-pressure well are Dirichlet particles at its pressure; a Peaceman well adds
  WI_c (p_bh - p_c) to the balance of each of its particles (:mod:`anisph.system.wells`).
- Every other particle is an unknown with an interior row of the scheme.

Ghost layer: build the cloud with ``lattice(..., ghost_layers=k)`` (a band outside the box whose
particles are the cloud's boundary) and give ``dirichlet`` as a function defined outside the box:
the ghost values go to the right-hand side and the box's own faces become unknowns.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..core.cloud import ParticleCloud
from ..core.tensors import TensorField
from .wells import WellCondition, Wells, check_wells

Field = float | ArrayLike | Callable[..., ArrayLike]


class Problem:
    """-div(M grad p) = g on a cloud, p = p_D on Dirichlet particles, -(M grad p).n = q_N on Neumann
    ones.

    Parameters
    ----------
    cloud : ParticleCloud
    mobility : anything :meth:`TensorField.coerce` accepts
        A scalar, an (N,), (d, d) or (N, d, d) array, a TensorField or a callable.
    source : float, (N,) array or callable(points) -> (N,)
        g; rows of Dirichlet and Neumann particles ignore it.
    dirichlet : callable(points) -> values, or an array
        One value per Dirichlet particle (or per particle).
    neumann : callable(points, normals) -> outward flux q_N, or an array
        One value per Neumann particle (or per particle).
    dirichlet_on, neumann_on : (N,) bool mask or callable(points) -> mask, optional
    exact_pressure : callable(points) -> (N,), optional
        Known solution, used by :func:`anisph.errors` and written to output files.
    exact_flux : callable(points) -> (N, d), optional
    name : str, optional
    wells : sequence of WellCondition, optional
        Fixed-pressure wells (their particles join the Dirichlet particles) and Peaceman wells
        (their terms join the rows of their particles); rates in
        :attr:`anisph.Solution.well_rates`.
    """

    well_index: NDArray[np.float64] | None = None
    """Per particle, sum_c WI_c of the Peaceman wells, or None (no Peaceman well)."""
    well_inflow: NDArray[np.float64] | None = None
    """Per particle, sum_c WI_c p_bh of the Peaceman wells, or None."""

    def __init__(
        self,
        cloud: ParticleCloud,
        mobility: Any = 1.0,
        source: Field = 0.0,
        dirichlet: Field | None = None,
        neumann: Field | None = None,
        *,
        dirichlet_on: ArrayLike | Callable[..., ArrayLike] | None = None,
        neumann_on: ArrayLike | Callable[..., ArrayLike] | None = None,
        exact_pressure: Callable[..., ArrayLike] | None = None,
        exact_flux: Callable[..., ArrayLike] | None = None,
        name: str = "",
        wells: WellCondition | list[WellCondition] | tuple[WellCondition, ...] | None = None,
    ) -> None:
        if not isinstance(cloud, ParticleCloud):
            raise TypeError(f"cloud must be a ParticleCloud, got {type(cloud).__name__}")
        self.cloud = cloud
        self.mobility = TensorField.coerce(mobility)
        self.name = name
        self.exact_pressure = exact_pressure
        self.exact_flux = exact_flux
        n = cloud.n
        pts = cloud.points

        self.mobility_values = self.mobility.evaluate(pts)

        if (
            neumann is not None
            and neumann_on is None
            and dirichlet is not None
            and dirichlet_on is None
        ):
            raise ValueError(
                "neumann_on is required when both dirichlet and neumann data are given"
            )
        if neumann is None:
            if neumann_on is not None:
                raise ValueError("neumann_on was given without neumann data")
            nmask = np.zeros(n, dtype=bool)
        else:
            nmask = (
                cloud.boundary.copy()
                if neumann_on is None
                else _mask(neumann_on, pts, "neumann_on")
            )
        if dirichlet is None:
            if dirichlet_on is not None:
                raise ValueError("dirichlet_on was given without dirichlet data")
            dmask = np.zeros(n, dtype=bool)
        else:
            dmask = (
                (cloud.boundary & ~nmask)
                if dirichlet_on is None
                else _mask(dirichlet_on, pts, "dirichlet_on")
            )
        self.wells: Wells = check_wells(() if wells is None else wells, n)
        held, held_values = self.wells.held(n)
        if (held & (dmask | nmask)).any():
            k = int(np.argmax(held & (dmask | nmask)))
            raise ValueError(
                f"particle {k} is in a fixed-pressure well and also a Dirichlet or Neumann particle"
            )
        user_dmask = dmask
        dmask = dmask | held
        if (dmask & nmask).any():
            k = int(np.argmax(dmask & nmask))
            raise ValueError(f"particle {k} is tagged both Dirichlet and Neumann")
        if nmask.any():
            if (nmask & ~cloud.boundary).any():
                k = int(np.argmax(nmask & ~cloud.boundary))
                raise ValueError(
                    f"neumann_on: particle {k} at {pts[k].tolist()} is not a boundary particle"
                )
            if cloud.normals is None:
                raise ValueError(
                    "neumann data needs a cloud with outward normals of its boundary particles"
                )
        if not dmask.any() and not nmask.any() and not self.wells.any_peaceman:
            raise ValueError(
                "the problem needs Dirichlet or Neumann data or wells: neither dirichlet nor "
                "neumann nor wells was given"
            )
        self.dirichlet_mask = dmask
        self.neumann_mask = nmask
        self.unknown_mask = ~(dmask | nmask)

        self.source_values = _values(source, pts, "source")
        values = np.zeros(n)
        values[user_dmask] = _subset_values(dirichlet, pts, user_dmask, "dirichlet")
        values[held] = held_values[held]
        self.dirichlet_values = values[dmask]
        index, inflow = self.wells.terms(n)
        acting = (index > 0) & ~self.unknown_mask
        if acting.any():
            k = int(np.argmax(acting))
            raise ValueError(
                f"particle {k} has a Peaceman well connection and Dirichlet or Neumann data: its "
                "row is the condition's, the well's term would not act"
            )
        # Per particle: sum_c WI_c and sum_c WI_c p_bh of the Peaceman wells (None: none).
        self.well_index = index if self.wells.any_peaceman else None
        self.well_inflow = inflow if self.wells.any_peaceman else None
        # Kept for schemes that need the data off the particles (mfdm's boundary points).
        self.dirichlet_function = dirichlet if callable(dirichlet) else None
        self.neumann_function = neumann if callable(neumann) else None
        if neumann is not None and callable(neumann):
            q = np.asarray(neumann(pts[nmask], cloud.normals[nmask]), dtype=np.float64)
            self.neumann_values = _check_length(q, int(nmask.sum()), "neumann")
        else:
            self.neumann_values = _subset_values(neumann, pts, nmask, "neumann")

    def __repr__(self) -> str:
        return (
            f"Problem({self.name or 'unnamed'}: n={self.cloud.n}, "
            f"dirichlet={int(self.dirichlet_mask.sum())}, "
            f"neumann={int(self.neumann_mask.sum())})"
        )

    def reference(self) -> Problem:
        """The same problem on the reference cloud r' = S^-1 r of a scaled cloud (theory §11);
        the problem itself when the cloud has no scale.

        -div(M grad p) = g is -div'(M' grad' p) = g with M' = S^-1 M S^-1, so the source and the
        Dirichlet data are unchanged; an outward flux density q_N through a face of normal n is
        q_N / |S n| per unit reference area (totals scale by det S: Q = det S Q').
        """
        scale = self.cloud.scale
        if scale is None:
            return self
        ref = self.cloud.reference()
        neumann = None
        if self.neumann_mask.any():
            length = np.linalg.norm(self.cloud.normals[self.neumann_mask] * scale, axis=1)
            neumann = self.neumann_values / length
        det = float(np.prod(scale))
        # Rates scale by det S (Q = det S Q'): so do the well indices. The fixed wells' particles
        # are among the Dirichlet particles already.
        wells = [
            WellCondition(
                name, p, None if q is not None else v, wi / det, None if q is None else q / det
            )
            for name, p, v, wi, q in zip(
                self.wells.names,
                self.wells.particles,
                self.wells.pressure,
                self.wells.index,
                self.wells.rate,
                strict=True,
            )
            if wi is not None
        ]
        return Problem(
            ref,
            mobility=self.mobility.in_frame(scale),
            source=self.source_values,
            dirichlet=self.dirichlet_values if self.dirichlet_mask.any() else None,
            neumann=neumann,
            dirichlet_on=self.dirichlet_mask if self.dirichlet_mask.any() else None,
            neumann_on=self.neumann_mask if self.neumann_mask.any() else None,
            name=self.name,
            wells=wells,
        )

    @property
    def pure_neumann(self) -> bool:
        """True when no particle has a Dirichlet value (the constant is then fixed by a zero
        mean)."""
        return not self.dirichlet_mask.any() and self.well_index is None


def _mask(
    spec: ArrayLike | Callable[..., ArrayLike], pts: NDArray[np.float64], name: str
) -> NDArray[np.bool_]:
    raw = spec(pts) if callable(spec) else spec
    m = np.asarray(raw)
    if m.shape != (pts.shape[0],):
        raise ValueError(f"{name} must be a mask of shape ({pts.shape[0]},), got {m.shape}")
    if m.dtype != bool:
        raise TypeError(f"{name} must be boolean, got dtype {m.dtype}")
    return m.copy()


def _check_length(v: NDArray[np.float64], n: int, name: str) -> NDArray[np.float64]:
    if v.ndim == 0:
        v = np.full(n, float(v))
    if v.shape != (n,):
        raise ValueError(f"{name} must give {n} values, got shape {v.shape}")
    if not np.isfinite(v).all():
        k = int(np.argmax(~np.isfinite(v)))
        raise ValueError(f"{name}: value {k} is not finite ({v[k]})")
    return v


def _values(spec: Field, pts: NDArray[np.float64], name: str) -> NDArray[np.float64]:
    raw = spec(pts) if callable(spec) else spec
    try:
        v = np.asarray(raw, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a number, an array or a callable returning one") from None
    return _check_length(v, pts.shape[0], name)


def _subset_values(
    spec: Field | None, pts: NDArray[np.float64], mask: NDArray[np.bool_], name: str
) -> NDArray[np.float64]:
    count = int(mask.sum())
    if spec is None:
        return np.zeros(0)
    if callable(spec):
        v = np.asarray(spec(pts[mask]), dtype=np.float64)
        return _check_length(v, count, name)
    try:
        v = np.asarray(spec, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a number, an array or a callable") from None
    if v.ndim == 1 and v.shape[0] == pts.shape[0] and count != pts.shape[0]:
        v = v[mask]
    return _check_length(v, count, name)
