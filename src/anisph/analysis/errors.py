"""Error norms of a solution against a known solution (theory §7)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..system.fields import field_values
from ..system.problem import Problem
from ..system.solution import Solution

Exact = ArrayLike | Callable[..., ArrayLike]


def errors(
    solution: Solution,
    pressure: Exact | None = None,
    flux: Exact | None = None,
) -> dict[str, float]:
    """Relative errors over interior particles: e_p = sqrt( sum V (p_h - p)^2 / sum V p^2 ), e_u
    likewise with |u_h - u|.

    Also the max-norm variants e_p_max = max |p_h - p| / max |p| and e_u_max. ``pressure`` and
    ``flux`` are arrays or callables of the points; by default the problem's exact solution. For
    a pure Neumann problem both pressures are compared after removing their volume-weighted means.
    """
    return relative_errors(solution.problem, solution.pressure, solution.flux, pressure, flux)


def _local(value: float) -> float:
    return float(value)


def relative_errors(
    problem: Problem,
    pressure_h: NDArray[np.float64],
    flux_h: NDArray[np.float64],
    pressure: Exact | None = None,
    flux: Exact | None = None,
    *,
    total: Callable[[float], float] = _local,
    top: Callable[[float], float] = _local,
    anywhere: Callable[[bool], bool] = bool,
) -> dict[str, float]:
    """:func:`errors` of p_h ``pressure_h`` (N,) and u_h ``flux_h`` (N, d) on ``problem``'s
    particles, from sums and maxima over them that ``total``, ``top`` and ``anywhere`` complete.

    Serially those are the identity; a rank of a distributed solution passes the reductions over
    the ranks (sum, max, logical or), so that the norms are those of the whole problem:
    e_p = sqrt( total(sum V (p_h - p)^2) / total(sum V p^2) ), e_p_max = top(max |p_h - p|) /
    top(max |p|), and likewise e_u, e_u_max with |u_h - u| and |u|; for a pure Neumann problem the
    means are total(sum V p) / total(sum V).
    """
    cloud = problem.cloud
    pts = cloud.points
    pressure = problem.exact_pressure if pressure is None else pressure
    flux = problem.exact_flux if flux is None else flux
    if pressure is None and flux is None:
        raise ValueError("errors needs pressure= or flux= (the problem has no exact solution)")
    mask = problem.unknown_mask & cloud.interior
    if not anywhere(bool(mask.any())):
        raise ValueError("errors: the problem has no interior unknown particle")
    v = cloud.volumes[mask]
    out: dict[str, float] = {}
    if pressure is not None:
        p = field_values(pressure, pts, (cloud.n,), "pressure")
        ph = pressure_h
        if problem.pure_neumann:
            vol = cloud.volumes
            weight = total(vol.sum())
            p = p - total(np.dot(vol, p)) / weight
            ph = ph - total(np.dot(vol, ph)) / weight
        diff = (ph - p)[mask]
        norm = total(np.sum(v * p[mask] ** 2))
        if not norm > 0:
            raise ValueError(
                "errors: the exact pressure vanishes on every interior unknown particle, so its "
                "relative error is undefined (refine the cloud, or compare absolute values)"
            )
        out["e_p"] = float(np.sqrt(total(np.sum(v * diff**2)) / norm))
        out["e_p_max"] = top(np.abs(diff).max(initial=0.0)) / top(np.abs(p[mask]).max(initial=0.0))
    if flux is not None:
        u = field_values(flux, pts, (cloud.n, cloud.dim), "flux")
        diff = np.linalg.norm(flux_h - u, axis=1)[mask]
        mag = np.linalg.norm(u, axis=1)[mask]
        norm = total(np.sum(v * mag**2))
        if not norm > 0:
            raise ValueError(
                "errors: the exact flux vanishes on every interior unknown particle, so its "
                "relative error is undefined (refine the cloud, or compare absolute values)"
            )
        out["e_u"] = float(np.sqrt(total(np.sum(v * diff**2)) / norm))
        out["e_u_max"] = top(diff.max(initial=0.0)) / top(mag.max(initial=0.0))
    return out
