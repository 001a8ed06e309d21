"""One maximum-principle case measured: solved on a lattice, its system matrix certified, its
solution checked against the data's bounds, and Bouchon's condition evaluated where it applies.

This is what ``anisph monotonicity --case C --scheme S`` reports (:mod:`anisph.cli.monotonicity`
parses the arguments, calls :func:`analyse_case` and prints the report).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, NamedTuple

from ...cases import bounded_cases, get_case
from ...core.cloud import ParticleCloud, lattice
from ...core.progress import Reporter, reporter
from ...system.driver import solve
from ...system.options import Discretisation, SolverOptions
from ...system.solution import Solution
from .bouchon import SPLIT_SCHEMES, bouchon_margin, scheme_split
from .maximum_principle import DMPReport, dmp
from .mmatrix import DENSE_CHECK_MAX, certificate

DEFAULT_CASE = "fvca5-3"
"""The case :func:`analyse_case` measures by default: FVCA5 test 3 (``anisph.cases.fvca5``)."""

DEFAULT_N = 64
"""Lattice intervals per axis of :func:`analyse_case` by default (dx = 1/64, 65^2 particles)."""

MIN_N = 4
"""The coarsest lattice :func:`analyse_case` takes (intervals per axis)."""


class CaseAnalysis(NamedTuple):
    """What :func:`analyse_case` returns: the report, the solution and its maximum-principle
    check."""

    report: dict[str, Any]
    solution: Solution
    check: DMPReport


def case_cloud(n: int) -> ParticleCloud:
    """The cloud of :func:`analyse_case`: the (n + 1) x (n + 1) lattice of the unit square,
    dx = 1/n."""
    if isinstance(n, bool) or not isinstance(n, int) or n < MIN_N:
        raise ValueError(f"n must be an integer >= {MIN_N}, got {n!r}")
    return lattice((n + 1, n + 1))


def analyse_case(
    case: str = DEFAULT_CASE,
    n: int = DEFAULT_N,
    *,
    discretisation: Discretisation | None = None,
    solver_options: SolverOptions | None = None,
    dense_check: bool = False,
    progress: Callable[[str], Any] | Reporter | None = None,
) -> CaseAnalysis:
    """Solve the maximum-principle ``case`` on the (n + 1)^2 lattice and measure its monotonicity.

    The system matrix A gets the M-matrix :func:`~anisph.analysis.monotonicity.mmatrix.certificate`;
    the solution is checked by :func:`~anisph.analysis.monotonicity.maximum_principle.dmp` against
    the bounds of the data on every particle that is not a Dirichlet one; for the schemes of
    :data:`~anisph.analysis.monotonicity.bouchon.SPLIT_SCHEMES` without Neumann rows, Bouchon's
    margin ||A_pert||_inf / (C m(A_core)) is evaluated
    (:func:`~anisph.analysis.monotonicity.bouchon.bouchon_margin`).

    Parameters
    ----------
    case : a case of :func:`anisph.cases.bounded_cases` ("fvca5-3", "wells", ...)
    n : lattice intervals per axis (>= 4), dx = 1/n
    discretisation : the scheme and its options (default: ``Discretisation()``, the scheme "auto")
    solver_options : how the system is solved (default: ``SolverOptions()``)
    dense_check : also test A^{-1} >= 0 from the dense inverse (at most
        :data:`~anisph.analysis.monotonicity.mmatrix.DENSE_CHECK_MAX` particles)
    progress : a callable receiving one line per stage, or a Reporter

    Returns
    -------
    CaseAnalysis
        ``report``: a JSON-ready dict with the case, the scheme that ran (``"scheme"``; with
        "auto" also ``"auto"``: the choice and its reason), n, the particles, eta, kernel, solver,
        the bounds and the extremes of the solution (``lower``, ``upper``, ``umin``, ``umax``),
        the violations, the certificate's sign counts and verdict, ``bouchon`` (the margin's
        dict, or None) and ``mfdm`` (its stencil counts, or None) and the timings;
        ``solution``: the Solution; ``check``: the DMPReport.

    Raises
    ------
    ValueError
        ``case`` is not a maximum-principle case, ``n`` is below 4, or ``dense_check`` is asked
        for more than DENSE_CHECK_MAX particles.
    """
    cases = bounded_cases()
    if case not in cases:
        raise ValueError(f"case {case!r} is unknown; known cases: {', '.join(cases)}")
    cloud = case_cloud(n)
    if dense_check and cloud.n > DENSE_CHECK_MAX:
        raise ValueError(
            f"dense_check needs at most {DENSE_CHECK_MAX} particles, n = {n} gives {cloud.n}"
        )
    disc = Discretisation() if discretisation is None else discretisation
    options = SolverOptions() if solver_options is None else solver_options
    say = reporter(progress)
    timings: dict[str, float] = {}
    spec = get_case(case)
    problem = spec.problem(cloud)
    lower, upper = spec.bounds
    say(f"{case}: {cloud.n} particles (n = {n}), scheme {disc.scheme}")
    solution = solve(problem, progress=say, discretisation=disc, solver_options=options)
    scheme = solution.info["scheme"]
    geometry = solution.geometry

    t0 = time.perf_counter()
    cert = certificate(solution.matrix, dense_check=dense_check)
    timings["certificate"] = time.perf_counter() - t0
    # Every particle that is not a Dirichlet one: Neumann particles obey the maximum principle too.
    check = dmp(solution, lower, upper, mask=~problem.dirichlet_mask)
    say(f"certificate in {timings['certificate']:.2f} s: {cert.reason}")

    bouchon: dict[str, Any] | None = None
    bouchon_note = ""
    if scheme in SPLIT_SCHEMES and not problem.neumann_mask.any():
        t0 = time.perf_counter()
        parts = scheme_split(scheme, geometry, problem.mobility)
        bouchon = bouchon_margin(parts.core, parts.perturbation)
        timings["bouchon"] = time.perf_counter() - t0
        say(f"Bouchon margin in {timings['bouchon']:.2f} s: log10 = {bouchon['log10_margin']:.4g}")
    elif scheme in SPLIT_SCHEMES:
        bouchon_note = (
            f"not evaluated: the no-flow rows of the {case} system have no spherical Brookshaw core"
        )

    report: dict[str, Any] = {
        "case": case,
        "scheme": scheme,
        "n": n,
        "particles": cloud.n,
        "eta": geometry.eta,
        "kernel": geometry.kernel.name,
        "solver": solution.info.get("solver"),
        "lower": check.lower,
        "upper": check.upper,
        "umin": check.umin,
        "umax": check.umax,
        "violations": check.count,
        "dmp_tol": check.tol,
        "undershoot": check.undershoot,
        "overshoot": check.overshoot,
        "wrong_sign_fraction": cert.wrong_sign_fraction,
        "wrong_sign_count": cert.wrong_sign_count,
        "offdiagonal_count": cert.offdiagonal_count,
        "wrong_sign_mass_relative": cert.wrong_sign_mass_relative,
        "is_z_matrix": cert.is_z_matrix,
        "is_m_matrix": cert.is_m_matrix,
        "m_matrix_decided": cert.m_matrix_decided,
        "reason": cert.reason,
        "inverse_nonnegative": cert.inverse_nonnegative,
        "bouchon": bouchon,
        "mfdm": _mfdm_counts(solution),
        "timings": {**solution.info.get("timings", {}), **timings},
    }
    if solution.info.get("auto") is not None:
        report["auto"] = solution.info["auto"]
    if bouchon_note:
        report["bouchon_note"] = bouchon_note
    return CaseAnalysis(report, solution, check)


def _mfdm_counts(solution: Solution) -> dict[str, Any] | None:
    """The stencil counts of an mfdm solve (None for the other schemes)."""
    if "mfdm" not in solution.info:
        return None
    m = solution.info["mfdm"]
    return {
        "max_radius": m["radii"][-1],
        "width": m["width"],
        "fallback": len(m["fallback"]),
        "third_moment_dropped": len(m["third_moment_dropped"]),
        "fallback_residual": m["fallback_residual"],
        "stencils": m["stencils"],
        "boundary_point_rows": m["boundary_point_rows"],
        "flux_rows": m["flux_rows"],
        "neumann_fallback": len(solution.info.get("neumann_fallback", ())),
        "neumann_rows": solution.info.get("neumann_rows"),
        "lps": m["lps"],
        "stencils_per_second": m["stencils_per_second"],
    }
