"""The benchmark's quantities of one solve, and their rates over a family's levels.

The benchmark's quantities are defined on cells; here on particles I with volumes V_I (the
cloud's, unless said otherwise), pressures p_I, fluxes u_I = -M_I <grad p>_I (the scheme's flux
reconstruction, :attr:`~anisph.system.solution.Solution.flux`) and outflows Q_I
(:attr:`~anisph.system.solution.Solution.outflow`: the scheme's own row residual, the flux that
leaves the domain through particle I). Sums over "unknowns" run over the particles that are not
Dirichlet particles; "interior" means not a boundary particle of the cloud.

nunkw
    number of unknowns: particles that are not Dirichlet particles (interior and Neumann ones).
nnmat
    nonzeros of the system matrix restricted to the unknowns' rows and columns.
sumf
    sum_I W_I g_I over all particles, W_I the volumes the scheme's rows use
    (:attr:`~anisph.system.solution.Solution.volumes`: the cloud's, or the scheme's own cells for
    voronoi): the source the scheme injects.
flux0, flux1, fluy0, fluy1
    outward fluxes through x = 0, x = 1, y = 0, y = 1: sum of Q_I over the boundary particles on
    that side (:meth:`~anisph.system.solution.Solution.boundary_flux`); a lattice's corner
    particle lies on two sides and gives half its Q to each. flux_well0, flux_well1 (test 9): the
    same over the particles of the u = 0 and u = 1 wells. None for a scheme without rows of its
    own at boundary particles (mfdm).
sumflux
    flux0 + flux1 + fluy0 + fluy1 (+ the wells) - sumf: zero to round-off for a conservative
    scheme (``conservative``: brookshaw, voronoi, whose pair fluxes are antisymmetric, the
    capability ``symmetric_with_volumes`` of :class:`~anisph.operators.base.Capabilities`). For the
    others Q_I at a boundary particle is the residual of the scheme's own row there, near zero
    where that row is consistent: their side fluxes are no fluxes, and sumflux is about -sumf,
    their imbalance. The tables mark those schemes. In the pure Neumann test 2 the solve adds a
    uniform source lambda to the unknowns' rows to make the discrete data compatible
    (``neumann_multiplier``, and ``neumann_imbalance`` relative to the data): sumflux then
    carries its injection.
umin, umax
    extremes of p_I over the unknowns. violations (tests 3, 4, 9: bounds [0, 1]; test 8: u >= 0):
    unknowns beyond the bounds by more than 1e-8 of their range
    (:func:`anisph.analysis.monotonicity.dmp`; test 8's range is [0, umax]).
erl2
    relative discrete L2 pressure error over interior unknowns, sqrt(sum V_I (p_I - p(x_I))^2 /
    sum V_I p(x_I)^2) (:func:`anisph.analysis.errors.errors`; zero-mean pressures for the pure
    Neumann test 2).
ergrad
    relative discrete L2 gradient error over interior unknowns, sqrt(sum V_I |G_I - grad p(x_I)|^2
    / sum V_I |grad p(x_I)|^2) with the scheme's gradient G_I = -M_I^-1 u_I. (The benchmark's
    cell gradient or face fluxes have no meshless counterpart; the particle gradient behind the
    reported flux does.)
ratiol2, ratiograd
    erl2 (ergrad) of the previous level of the family divided by this level's: 4 for second order
    when h halves.
ocvl2, ocvgradl2
    order of convergence between successive levels, -2 ln(erl2_i / erl2_(i-1)) / ln(nunkw_i /
    nunkw_(i-1)) (h ~ nunkw^(-1/2) in 2D); likewise with ergrad. The family's least-squares
    order over all its levels is in :attr:`Fvca5Report.rates`.
erflx0, erflx1, erfly0, erfly1
    errors of the side fluxes, |F_h - F| / int_side |u . n| ds, F = int_side u . n ds the exact
    outward flux (4-point Gauss-Legendre on 16 panels). The denominator is |F| where u . n keeps
    one sign on the side (tests 1.1, 1.2, test 2's x sides) and stays finite where F vanishes
    (test 2's y sides).
ener1, ener2, eren
    ener1 = sum_I V_I G_I . M_I G_I over all particles but interior Dirichlet ones (the wells of
    test 9, holes in the benchmark's domain), G_I = <grad p>_I the cloud's quadratic
    least-squares gradient of p (the same post-processing for every scheme; the gradient behind
    a scheme's flux, M^-1 u_I, would carry the flux's error in the weak direction times the
    anisotropy): sum K grad u . grad u. ener2 =
    sum_I (W_I g_I - Q_I) p_I over all particles = -sum_I p_I W_I (L_h p)_I, the energy of the
    scheme's own fluxes (for a symmetric scheme the sum over pairs of T_IJ (p_I - p_J)^2, the
    benchmark's flux-based energy). eren = |ener1 - ener2| / ener1. None where Q is not defined
    (mfdm).

Sources of the benchmark's definitions: its text was not retrievable here, so ratiol2 (a ratio
of errors), ocvl2 (an order from nunkw) and the energies are our reading of the quantities'
names, as stated above.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...cases.base import Case
from ...cases.fvca5 import FVCA5Test9
from ...core.cloud import ParticleCloud
from ...operators import get_scheme
from ...system.flux import flux_values
from ...system.solution import Solution
from ..convergence import fit_rate
from ..errors import errors as solution_errors
from ..monotonicity import dmp

SIDES = ("flux0", "flux1", "fluy0", "fluy1")
"""Side flux names, for x = 0, x = 1, y = 0, y = 1."""

QUADRATURE_PANELS = 16
QUADRATURE_POINTS = 4
"""Composite Gauss-Legendre for the exact side fluxes: 16 panels of 4 points on each side."""


def side_masks(cloud: ParticleCloud) -> dict[str, NDArray[np.float64]]:
    """The share w_I of each boundary particle's outflow that goes through each side of the unit
    square, by side name of :data:`SIDES`: 1 on one side, 1/2 on each of a corner's two sides, 0
    for particles off the side or not boundary particles, (N,) each.

    The sides are found from the coordinates (within 1e-9): :func:`anisph.io.grids.side_mask`
    reads a grid cloud's ``"face"`` field, which lattice and mesh clouds do not have.
    """
    pts = cloud.points
    tol = 1e-9
    on = {
        "flux0": np.abs(pts[:, 0]) <= tol,
        "flux1": np.abs(pts[:, 0] - 1.0) <= tol,
        "fluy0": np.abs(pts[:, 1]) <= tol,
        "fluy1": np.abs(pts[:, 1] - 1.0) <= tol,
    }
    for mask in on.values():
        mask &= cloud.boundary
    count = sum(m.astype(np.float64) for m in on.values())
    share = np.divide(1.0, count, out=np.zeros(cloud.n), where=count > 0)
    return {side: np.where(mask, share, 0.0) for side, mask in on.items()}


def _side_geometry(side: str) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """Quadrature nodes on a side of the unit square, their weights and the outward normal's
    sign along its axis."""
    nodes, weights = np.polynomial.legendre.leggauss(QUADRATURE_POINTS)
    edges = np.linspace(0.0, 1.0, QUADRATURE_PANELS + 1)
    half = 0.5 * np.diff(edges)
    t = (edges[:-1, None] + half[:, None] * (nodes[None, :] + 1.0)).ravel()
    w = (half[:, None] * weights[None, :]).ravel()
    axis, value = {"flux0": (0, 0.0), "flux1": (0, 1.0), "fluy0": (1, 0.0), "fluy1": (1, 1.0)}[side]
    pts = np.empty((len(t), 2))
    pts[:, axis] = value
    pts[:, 1 - axis] = t
    normal = np.zeros((len(t), 2))
    normal[:, axis] = 1.0 if value == 1.0 else -1.0
    return pts, w, normal


def exact_side_fluxes(case: Case) -> dict[str, tuple[float, float]]:
    """(int_side u . n ds, int_side |u . n| ds) for each side of :data:`SIDES`, u = the case's
    exact flux -M grad p, n the outward normal (composite Gauss-Legendre)."""
    out = {}
    for side in SIDES:
        pts, w, normal = _side_geometry(side)
        un = np.einsum("na,na->n", case.flux(pts), normal)
        out[side] = (float(np.dot(w, un)), float(np.dot(w, np.abs(un))))
    return out


def _inverse_apply(mobility: NDArray[np.float64], flux: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.linalg.solve(mobility, flux[..., None])[..., 0]


def measure(
    case: Case,
    solution: Solution,
    bounds: tuple[float, float | None] | None = None,
    exact_fluxes: dict[str, tuple[float, float]] | None = None,
) -> dict[str, Any]:
    """The benchmark's quantities of one solve (module docstring), as a dict.

    Parameters
    ----------
    case : the solved case (its exact solution is used where it has one)
    solution : the solve
    bounds : (lower, upper) a monotone scheme keeps (upper None: no upper bound), or None
    exact_fluxes : :func:`exact_side_fluxes` of the case (exact cases only)
    """
    problem = solution.problem
    cloud = problem.cloud
    unknown = ~problem.dirichlet_mask
    p = np.asarray(solution.pressure, dtype=np.float64)
    # W: the volumes of the scheme's rows (voronoi: its own cells).
    volumes = solution.volumes
    out: dict[str, Any] = {
        "conservative": get_scheme(solution.scheme).capabilities.symmetric_with_volumes,
        "nunkw": int(unknown.sum()),
        "nnmat": int(solution.matrix[unknown][:, unknown].nnz),
        "umin": float(p[unknown].min()),
        "umax": float(p[unknown].max()),
    }
    g = problem.source_values
    out["sumf"] = float(np.dot(volumes, g))
    parts: dict[str, NDArray[np.float64]] = side_masks(cloud)
    if isinstance(case, FVCA5Test9):
        in0, in1 = case.well_masks(cloud)
        parts.update(flux_well0=in0.astype(np.float64), flux_well1=in1.astype(np.float64))
    outflow = solution.outflow
    has_outflow = outflow is not None and np.isfinite(outflow[~problem.unknown_mask]).all()
    if has_outflow:
        for name, share in parts.items():
            whole = share == 1.0
            out[name] = solution.boundary_flux(whole) + 0.5 * solution.boundary_flux(share == 0.5)
        out["sumflux"] = sum(out[name] for name in parts) - out["sumf"]
        out["ener2"] = float(np.dot(volumes * g - outflow, p))
    else:
        for name in (*parts, "sumflux", "ener2"):
            out[name] = None
        out["flux_note"] = (
            f"scheme {solution.scheme!r} has no rows of its own at boundary particles: no "
            "boundary fluxes"
        )
    mobility = problem.mobility_values
    # The cloud's own least-squares gradient G p (u = -I G p), the same for every scheme: M^-1 of
    # the scheme's flux would multiply its error in the weak direction by the anisotropy.
    fitted = -flux_values(solution.geometry, np.broadcast_to(np.eye(cloud.dim), mobility.shape), p)
    # Interior Dirichlet particles fill the wells, which are holes in the benchmark's domain.
    inside = ~(problem.dirichlet_mask & cloud.interior)
    density = np.einsum("na,nab,nb->n", fitted, mobility, fitted)
    out["ener1"] = float(np.dot(cloud.volumes[inside], density[inside]))
    out["eren"] = (
        abs(out["ener1"] - out["ener2"]) / out["ener1"]
        if out["ener2"] is not None and out["ener1"] > 0
        else None
    )
    if bounds is not None:
        lower, upper = bounds
        top = upper if upper is not None else max(out["umax"], lower)
        out["violations"] = dmp(solution, lower, top, mask=~problem.dirichlet_mask).count
    if case.exact:
        err = solution_errors(solution)
        out["erl2"] = err["e_p"]
        mask = unknown & cloud.interior
        gradient = -_inverse_apply(mobility, solution.flux)
        exact_grad = case.gradient(cloud.points)
        v = cloud.volumes[mask]
        diff = np.sum((gradient - exact_grad)[mask] ** 2, axis=1)
        out["ergrad"] = float(
            np.sqrt(np.dot(v, diff) / np.dot(v, np.sum(exact_grad[mask] ** 2, 1)))
        )
        if exact_fluxes is not None:
            for side, (total, magnitude) in exact_fluxes.items():
                name = "erflx" + side[-1] if side.startswith("flux") else "erfly" + side[-1]
                out[f"{side}_exact"] = total
                out[name] = abs(out[side] - total) / magnitude if out[side] is not None else None
    return out


def level_rates(previous: Mapping[str, Any], current: Mapping[str, Any]) -> dict[str, float]:
    """ratiol2, ocvl2, ratiograd and ocvgradl2 of a level ``current`` from the level before it,
    ``previous`` (the values of :func:`measure`): erl2_(i-1) / erl2_i and
    -2 ln(erl2_i / erl2_(i-1)) / ln(nunkw_i / nunkw_(i-1)), likewise with ergrad; none for an
    error that is zero on either level."""
    units = math.log(current["nunkw"] / previous["nunkw"])
    out = {}
    for err, ratio, order in (("erl2", "ratiol2", "ocvl2"), ("ergrad", "ratiograd", "ocvgradl2")):
        a, b = previous[err], current[err]
        if a > 0 and b > 0:
            out[ratio] = a / b
            out[order] = -2.0 * math.log(b / a) / units
    return out


def fitted_orders(levels: Sequence[Mapping[str, Any]]) -> dict[str, float | None]:
    """The least-squares orders ``l2`` of erl2 and ``grad`` of ergrad over a family's
    ``levels`` (the values of :func:`measure`, h ~ nunkw^(-1/2),
    :func:`anisph.analysis.convergence.fit_rate`); None with fewer than two levels or an error
    that is zero on one."""
    out: dict[str, float | None] = {"l2": None, "grad": None}
    if len(levels) < 2:
        return out
    h = [v["nunkw"] ** -0.5 for v in levels]
    for key, err in (("l2", "erl2"), ("grad", "ergrad")):
        e = [v[err] for v in levels]
        if all(x > 0 for x in e):
            out[key] = fit_rate(h, e)[1]
    return out
