"""The result of a solve: pressure, flux, the system it solved and what it cost."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ..core.sph import Geometry
from .problem import Problem
from .selection import Where, selected


class Solution:
    """Pressure and flux of a solved :class:`Problem`.

    Attributes
    ----------
    pressure : (N,) p_h at every particle (Dirichlet particles carry their data)
    flux : (N, d) u_h = -M_I <grad p_h>_I at every particle, Dirichlet and Neumann ones included
    matrix : CSR (N, N) system matrix A
        Interior rows -L_h, identity Dirichlet rows, Neumann flux rows.
    rhs : (N,) right-hand side b
    flux_operator : CSR (N d, N) F with flux.ravel() == F @ pressure (rows I d + a)
    info : dict of scheme, eta, kernel, h, sizes, timings (s), solver, iterations, residual
    volumes : (N,) the volumes V_I the scheme used (its own cells for voronoi, else the cloud's)
    outflow : (N,) Q_I = V_I (g_I + (L_h p_h)_I), the flux leaving the domain through particle I
        The residual of the scheme's own row at I (theory §11): zero at unknown particles (to the
        solver's tolerance); at a Dirichlet particle the reaction of its row, at a Neumann one
        the flux its row lets through. For a conservative scheme (pair fluxes antisymmetric:
        brookshaw) sum_I Q_I = sum_I V_I g_I to round-off, so the totals of
        :meth:`boundary_flux` balance; for the others they are the scheme's own balance. NaN at
        a boundary particle where the scheme has no row of its own (mfdm).

    ``matrix`` and ``flux_operator`` may be given as callables that build them: they are then
    assembled on first access and kept (a matrix-free solve never needs them; at 1e6 particles
    they are the largest arrays of a solve).
    """

    def __init__(
        self,
        problem: Problem,
        geometry: Geometry,
        pressure: NDArray[np.float64],
        flux: NDArray[np.float64],
        matrix: sp.csr_matrix | Callable[[], sp.csr_matrix],
        rhs: NDArray[np.float64],
        flux_operator: sp.csr_matrix | Callable[[], sp.csr_matrix],
        info: dict[str, Any] | None = None,
        outflow: NDArray[np.float64] | None = None,
        volumes: NDArray[np.float64] | None = None,
    ) -> None:
        self.problem = problem
        self.geometry = geometry
        self.pressure = pressure
        self.flux = flux
        self.rhs = rhs
        self.info = {} if info is None else info
        self.outflow = outflow
        self.volumes = problem.cloud.volumes if volumes is None else volumes
        self._built = {"matrix": matrix, "flux_operator": flux_operator}

    def _get(self, name: str) -> sp.csr_matrix:
        value = self._built[name]
        if callable(value):
            value = self._built[name] = value()
        return value

    @property
    def matrix(self) -> sp.csr_matrix:
        return self._get("matrix")

    @property
    def flux_operator(self) -> sp.csr_matrix:
        return self._get("flux_operator")

    def boundary_flux(self, where: Where) -> float:
        """The total outward flux sum_(I in where) Q_I through the selected particles
        (:attr:`outflow`): a well's rate, a face's inflow.

        Parameters
        ----------
        where : "dirichlet", "neumann", "boundary", a boolean mask (N,), an array of particle
            indices, or a callable(points) returning a mask
            (:func:`~anisph.system.selection.selected`). Positive values leave the domain (a
            producer, an outlet), negative ones enter it.
        """
        if self.outflow is None:
            raise ValueError("this solution carries no outflow (it was not built by solve())")
        mask = selected(where, self.problem)
        chosen = self.outflow[mask]
        if np.isnan(chosen).any():
            k = int(np.flatnonzero(mask)[np.argmax(np.isnan(chosen))])
            raise undefined_outflow(self.scheme, f"particle {k}")
        return float(chosen.sum())

    @property
    def well_rates(self) -> dict[str, float]:
        """Each well's rate into the medium, {name: rate} (positive: injection), for the wells
        of the problem (:mod:`anisph.system.wells`): sum_c WI_c (p_bh - p_c) for a Peaceman
        well, minus the outflow of its particles (their reaction) for a fixed-pressure one. In
        the units of the solve: mobility times pressure times length (a deck's rates are these
        times its Darcy constant, :attr:`anisph.io.cornerpoint.CornerPointGrid.darcy`)."""
        wells = getattr(self.problem, "wells", None)
        if wells is None or not wells.names:
            return {}
        solved = self.well_pressures
        rates: dict[str, float] = {}
        for name, p, wi in zip(wells.names, wells.particles, wells.index, strict=True):
            if wi is None:
                rates[name] = -self.boundary_flux(p)
            else:
                rates[name] = float(np.sum(wi * (solved[name] - self.pressure[p])))
        return rates

    @property
    def well_pressures(self) -> dict[str, float]:
        """Each Peaceman well's bottom-hole pressure, {name: p_bh}: the one given, or the one
        solved for with its rate (:mod:`anisph.system.wells`)."""
        wells = getattr(self.problem, "wells", None)
        given = (
            {}
            if wells is None
            else {
                name: v
                for name, v, wi in zip(wells.names, wells.pressure, wells.index, strict=True)
                if wi is not None
            }
        )
        return {**given, **self.info.get("well_pressures", {})}

    @property
    def cloud(self) -> Any:
        return self.problem.cloud

    @property
    def scheme(self) -> str:
        return str(self.info.get("scheme", ""))

    def __repr__(self) -> str:
        residual = self.info.get("residual", float("nan"))
        return (
            f"Solution({self.scheme}, n={self.cloud.n}, solver={self.info.get('solver')}, "
            f"residual={residual:.2g})"
        )


def undefined_outflow(scheme: str, where: str) -> ValueError:
    """The error of a boundary flux summed over particles ``where`` at which ``scheme`` has no row
    of its own (NaN outflow: mfdm)."""
    return ValueError(
        f"boundary_flux: scheme {scheme!r} has no row of its own at {where} (it assembles the "
        "unknown particles' rows only), so its flux there is not defined; use a scheme with pair "
        "fluxes (brookshaw) for boundary and well rates"
    )
