"""How particle irregularity affects accuracy, convergence and stability: errors, fitted rates and
the smallest singular value of every scheme against the jitter amplitude.

The talk closes with the remark that stability, accuracy and convergence are understood only for
uniform particles. This study measures them on clouds of growing irregularity. For every scheme,
jitter amplitude a and seed, the case is solved on each level's cloud: the (n + 1)^d lattice on
the case's box (dx = 1/n on the unit box) whose interior particles moved by U(-a, a) dx per axis
(:func:`anisph.core.cloud.jitter`), with the volumes of their Voronoi cells in the box or Shepard
volumes (``volumes``, as :func:`anisph.analysis.convergence.level_cloud`). Amplitude 0 is the
lattice itself with its exact cell volumes (the "uniform" distribution of
:mod:`anisph.analysis.convergence`; the same cloud for every seed, so it is solved once);
amplitudes 0.1 and 0.3 are its "weak" and "high". Voronoi volumes tend to the lattice's as a -> 0;
with Shepard volumes the step from 0 to the first positive amplitude also changes the volumes,
and a tiny amplitude such as 1e-9 (the lattice with Shepard volumes) separates the two effects.

Per run (scheme, amplitude, seed): e_p and e_u per level (:func:`anisph.analysis.errors.errors`),
the rates alpha_p, alpha_u of e = C h^alpha fitted over the levels
(:func:`~anisph.analysis.convergence.fit_rate`, h = dx), and the stability indicator

    sigma_min(A_UU) = 1 / || A_UU^-1 ||_2,

the smallest singular value of the system matrix restricted to the particles that are not
Dirichlet particles (the error obeys A_UU e = tau with tau the truncation error, so ||e|| <=
||tau|| / sigma_min: a scheme is stable when sigma_min stays bounded away from 0 as h -> 0). It is
computed as 1 / sqrt(mu_max) of mu_max, the largest eigenvalue of A_UU^-T A_UU^-1 (Lanczos on a
sparse LU factorisation), on the levels with at most ``stability_max`` particles, and reported
also relative to the lattice's: sigma_rel = sigma_min(cloud) / sigma_min(lattice), same scheme
and level. Per (scheme, amplitude) the summary gives median, min, max and count over the seeds.

A scheme that fails on a cloud (SolverError or ValueError of the solve, a non-finite error, a
singular factorisation) is recorded in the run's ``failures`` with the level and the message; its
values there are None, the run has no rate, and the summary's statistics are over the runs that
have the value.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..cases import Case, get_case
from ..core.cloud import DEFAULT_ETA, ParticleCloud, jitter, lattice
from ..core.exceptions import AnisphWarning, SolverError
from ..core.kernels import Kernel, get_kernel
from ..core.progress import Reporter, reporter
from ..operators import SCHEMES, check_name
from ..system.driver import solve
from ..system.options import Discretisation, SolverOptions, merged, shared_geometries
from .convergence import DEFAULT_VOLUMES, check_levels, check_volumes, fit_rate
from .errors import errors as solution_errors

AMPLITUDES: tuple[float, ...] = tuple(round(0.05 * k, 2) for k in range(10))
"""Default jitter amplitudes of :func:`irregularity_study`, in units of dx: 0, 0.05, ..., 0.45."""

SEEDS: tuple[int, ...] = (0, 1, 2, 3, 4)
"""Default jitter seeds (the same seed at every level)."""

LEVELS: tuple[int, ...] = (12, 24, 48)
"""Default levels n ((n + 1)^d particles, dx = 1/n)."""

STABILITY_MAX = 2500
"""Default largest number of particles of a level on which sigma_min is computed."""

MIN_LEVELS = 3
"""Fewest levels of a study: a rate fitted over three refinements or more."""

STABILITY_TOL = 1e-6
"""Relative accuracy of the Lanczos estimate of mu_max = 1 / sigma_min^2."""

Progress = Callable[[str], Any] | Reporter


@dataclass(frozen=True)
class Spread:
    """Median, smallest and largest of the available values of a quantity over seeds, and how many
    there were (None when none)."""

    median: float | None
    min: float | None
    max: float | None
    count: int

    @classmethod
    def of(cls, values: Sequence[float | None]) -> Spread:
        """The spread of ``values``, skipping None (a failed run); the median of an even count is
        the mean of the two middle values."""
        have = np.array([v for v in values if v is not None], dtype=np.float64)
        if not have.size:
            return cls(None, None, None, 0)
        return cls(float(np.median(have)), float(have.min()), float(have.max()), int(have.size))


@dataclass
class IrregularityRun:
    """One scheme on one amplitude and seed over the levels (seed None on the lattice).

    ``e_p``, ``e_u``: per level; ``sigma_min``, ``sigma_rel``: per stability level; None where
    the run failed (``failures``: {"level", "stage", "error"}). ``alpha_p``, ``alpha_u``: fitted
    over all levels, None unless every level has its error.
    """

    scheme: str
    amplitude: float
    seed: int | None
    e_p: list[float | None] = field(default_factory=list)
    e_u: list[float | None] = field(default_factory=list)
    sigma_min: list[float | None] = field(default_factory=list)
    sigma_rel: list[float | None] = field(default_factory=list)
    alpha_p: float | None = None
    alpha_u: float | None = None
    failures: list[dict[str, Any]] = field(default_factory=list)
    seconds: float = 0.0


@dataclass
class IrregularitySummary:
    """One scheme at one amplitude: the spreads over its runs (one per seed; one on the lattice).

    ``e_p``, ``e_u``: one Spread per level; ``sigma_min``, ``sigma_rel``: one per stability level;
    ``failed``: runs with at least one failure, out of ``runs``.
    """

    scheme: str
    amplitude: float
    runs: int
    failed: int
    e_p: list[Spread]
    e_u: list[Spread]
    alpha_p: Spread
    alpha_u: Spread
    sigma_min: list[Spread]
    sigma_rel: list[Spread]


@dataclass
class IrregularityResult:
    """An irregularity study: settings, every run, and the summary per scheme x amplitude."""

    case: str
    tensor: str
    schemes: list[str]
    amplitudes: list[float]
    seeds: list[int]
    levels: list[int]
    stability_levels: list[int]
    eta: float | None
    kernel: str
    solver: str
    volumes: str
    runs: list[IrregularityRun]
    summary: list[IrregularitySummary]
    seconds: float

    def summary_of(self, scheme: str, amplitude: float) -> IrregularitySummary:
        """The summary of ``scheme`` at ``amplitude`` (ValueError if the study has none)."""
        for row in self.summary:
            if row.scheme == scheme and row.amplitude == amplitude:
                return row
        raise ValueError(
            f"no summary for scheme {scheme!r} at amplitude {amplitude!r}; schemes "
            f"{', '.join(self.schemes)}, amplitudes {self.amplitudes}"
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (strict: missing values are None): the settings, ``runs`` and ``summary``."""
        return asdict(self)


SOLVER_OPTIONS = SolverOptions(solver="direct")
"""The solves of a study unless others are given: direct, so that the errors are the
discretisation's."""


def check_amplitudes(amplitudes: Sequence[float]) -> list[float]:
    """The amplitudes sorted ascending; ValueError unless distinct, in [0, 0.5) and including 0
    (the lattice, the reference of sigma_rel)."""
    try:
        values = [float(a) for a in amplitudes]
    except (TypeError, ValueError):
        raise TypeError(f"amplitudes must be a sequence of numbers, got {amplitudes!r}") from None
    if not values:
        raise ValueError("amplitudes must not be empty")
    for a in values:
        if not (math.isfinite(a) and 0.0 <= a < 0.5):
            raise ValueError(
                f"amplitudes must lie in [0, 0.5) (units of dx; from 0.5 neighbours may "
                f"coincide), got {values}"
            )
    if len(set(values)) != len(values):
        raise ValueError(f"amplitudes has repeated values: {values}")
    if 0.0 not in values:
        raise ValueError(
            f"amplitudes must include 0 (the lattice, the reference of the stability "
            f"indicator), got {values}"
        )
    return sorted(values)


def check_seeds(seeds: Sequence[int]) -> list[int]:
    """The seeds as given; TypeError unless a sequence of integers, ValueError unless non-empty,
    distinct and >= 0."""
    if isinstance(seeds, (str, bytes)) or not isinstance(seeds, Sequence):
        raise TypeError(f"seeds must be a sequence of integers, got {type(seeds).__name__}")
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)):
            raise TypeError(f"seeds must be integers, got {list(seeds)}")
        if s < 0:
            raise ValueError(f"seeds must be >= 0, got {list(seeds)}")
    if not seeds:
        raise ValueError("seeds must not be empty")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds has repeated values: {list(seeds)}")
    return [int(s) for s in seeds]


def irregular_cloud(
    case: Case,
    n: int,
    amplitude: float,
    seed: int = 0,
    eta: float = DEFAULT_ETA,
    kernel: str | Kernel = "cubic",
    volumes: str = DEFAULT_VOLUMES,
) -> ParticleCloud:
    """The (n + 1)^d lattice on the case's box, interior particles moved by U(-a, a) dx per axis.

    Amplitude 0 is the lattice with its exact volumes; otherwise the cloud carries, as
    :func:`~anisph.analysis.convergence.level_cloud` does, with ``volumes`` "voronoi" the volumes
    of its Voronoi cells clipped to the case's box, with "shepard" Shepard volumes V_I = 1 /
    sum_J W_IJ with the given eta and kernel.
    """
    check_volumes(volumes)
    cloud = lattice((n + 1,) * case.dim, lower=case.lower, upper=case.upper)
    if amplitude == 0.0:
        return cloud
    cloud = jitter(cloud, amplitude, seed=seed)
    if volumes == "voronoi":
        return cloud.with_voronoi_volumes(case.lower, case.upper)
    if float(eta) != DEFAULT_ETA or get_kernel(kernel, case.dim).name != "cubic":
        cloud = cloud.with_shepard_volumes(eta, kernel)
    return cloud


def smallest_singular_value(matrix: sp.spmatrix, rows: np.ndarray | None = None) -> float:
    """sigma_min of ``matrix`` restricted to ``rows`` (rows and columns; default all): 1 /
    sqrt(mu_max), mu_max the largest eigenvalue of B^-T B^-1 (Lanczos on a sparse LU of B).

    0.0 when B is exactly singular. Relative accuracy :data:`STABILITY_TOL`; the start vector is
    fixed, so the value is reproducible.
    """
    A = sp.csr_matrix(matrix)
    if A.shape[0] != A.shape[1]:
        raise ValueError(f"matrix must be square, got shape {A.shape}")
    B = A if rows is None else A[rows][:, rows]
    if B.shape[0] == 0:
        raise ValueError("smallest_singular_value: no rows selected")
    try:
        lu = spla.splu(sp.csc_matrix(B))
    except RuntimeError:
        # SuperLU's "Factor is exactly singular".
        return 0.0
    m = B.shape[0]
    if m == 1:
        return float(abs(B[0, 0]))
    op = spla.LinearOperator(
        (m, m), matvec=lambda x: lu.solve(lu.solve(x), trans="T"), dtype=np.float64
    )
    start = np.random.default_rng(0).standard_normal(m)
    mu = spla.eigsh(op, k=1, which="LM", tol=STABILITY_TOL, v0=start, return_eigenvectors=False)
    top = float(mu[0])
    return 0.0 if not (math.isfinite(top) and top > 0) else 1.0 / math.sqrt(top)


def _failure(level: int, stage: str, exc: BaseException | str) -> dict[str, Any]:
    text = exc if isinstance(exc, str) else f"{type(exc).__name__}: {exc}"
    return {"level": int(level), "stage": stage, "error": text}


def _measure(
    problem: Any,
    geometry: Any,
    disc: Discretisation,
    solving: SolverOptions,
    n: int,
    stability: bool,
    failures: list[dict[str, Any]],
) -> tuple[float | None, float | None, float | None]:
    """(e_p, e_u, sigma_min) of one scheme on one cloud; None for what failed, recorded in
    ``failures``."""
    try:
        with warnings.catch_warnings():
            # A study over many clouds: the schemes' documented compromises would repeat per
            # solve; failures are recorded instead.
            warnings.simplefilter("ignore", AnisphWarning)
            sol = solve(problem, geometry=geometry, discretisation=disc, solver_options=solving)
        err = solution_errors(sol)
    except (SolverError, ValueError) as exc:
        failures.append(_failure(n, "solve", exc))
        return None, None, None
    e_p: float | None = err["e_p"]
    e_u: float | None = err["e_u"]
    if not (math.isfinite(err["e_p"]) and math.isfinite(err["e_u"])):
        failures.append(_failure(n, "solve", f"non-finite error: e_p {e_p}, e_u {e_u}"))
        e_p = e_u = None
    if not stability:
        return e_p, e_u, None
    free = np.flatnonzero(~problem.dirichlet_mask)
    try:
        sigma = smallest_singular_value(sol.matrix, free)
    except (ValueError, spla.ArpackNoConvergence) as exc:
        failures.append(_failure(n, "stability", exc))
        return e_p, e_u, None
    if sigma == 0.0:
        failures.append(_failure(n, "stability", "system matrix exactly singular"))
    return e_p, e_u, sigma


def irregularity_study(
    case: Case | str = "seed",
    schemes: Sequence[str] = SCHEMES,
    amplitudes: Sequence[float] = AMPLITUDES,
    seeds: Sequence[int] = SEEDS,
    levels: Sequence[int] = LEVELS,
    *,
    stability_max: int = STABILITY_MAX,
    volumes: str = DEFAULT_VOLUMES,
    eta: float | None = None,
    kernel: str | Kernel | None = None,
    solver: str | None = None,
    tol: float | None = None,
    progress: Progress | None = None,
    discretisation: Discretisation | None = None,
    solver_options: SolverOptions | None = None,
) -> IrregularityResult:
    """Errors e_p, e_u, fitted rates alpha_p, alpha_u (e = C h^alpha, h = dx) and sigma_min(A_UU)
    of every scheme against the jitter amplitude, over seeds; median, min and max per scheme x
    amplitude.

    Parameters
    ----------
    case : a Case with an exact solution or a registry name (default "seed": tensor N, p = sin(pi
        x) sin(pi y))
    schemes : scheme names (default every one of :data:`anisph.SCHEMES`)
    amplitudes : jitter amplitudes in [0, 0.5), units of dx, including 0 (default
        :data:`AMPLITUDES`)
    seeds : jitter seeds, the same at every level (default :data:`SEEDS`)
    levels : >= :data:`MIN_LEVELS` levels n, (n + 1)^d particles (default :data:`LEVELS`)
    stability_max : sigma_min is computed on the levels of at most this many particles (0: none)
    volumes : "voronoi" (default) or "shepard": the volumes of the jittered clouds
    eta, kernel : as in :func:`anisph.solve` (None: each scheme's own eta; one Geometry per cloud
        serves the schemes of one eta)
    solver, tol : of every solve (default "direct": the errors are the discretisation's)
    progress : a callable receiving one line per cloud, or a Reporter (also a task over solves)
    discretisation, solver_options : templates (the schemes replace the discretisation's scheme)

    Returns
    -------
    IrregularityResult
    """
    obj = get_case(case) if isinstance(case, str) else case
    if not isinstance(obj, Case):
        raise TypeError(f"case must be a Case or a case name, got {type(case).__name__}")
    if not obj.exact:
        raise ValueError(
            f"case {obj.name!r} has no exact solution: an irregularity study needs one"
        )
    if isinstance(schemes, str) or not isinstance(schemes, Sequence) or not schemes:
        raise TypeError("schemes must be a non-empty sequence of scheme names")
    names = list(schemes)
    for name in names:
        check_name(name)
    if len(set(names)) != len(names):
        raise ValueError(f"schemes has repeated names: {names}")
    amps = check_amplitudes(amplitudes)
    seed_list = check_seeds(seeds)
    lv = check_levels(levels)
    if len(lv) < MIN_LEVELS:
        raise ValueError(f"an irregularity study fits rates over >= {MIN_LEVELS} levels, got {lv}")
    if isinstance(stability_max, bool) or not isinstance(stability_max, (int, np.integer)):
        raise TypeError(f"stability_max must be an integer, got {stability_max!r}")
    if stability_max < 0:
        raise ValueError(f"stability_max must be >= 0, got {stability_max}")
    check_volumes(volumes)
    template = merged(Discretisation, discretisation, "discretisation", eta=eta, kernel=kernel)
    solving = merged(
        SolverOptions,
        solver_options or SOLVER_OPTIONS,
        "solver_options",
        solver=solver,
        tol=tol,
    )
    per_scheme = {s: dataclasses.replace(template, scheme=s) for s in names}
    stab_levels = [n for n in lv if (n + 1) ** obj.dim <= stability_max]
    clouds = [(a, None) if a == 0.0 else (a, s) for a in amps for s in seed_list]
    clouds = list(dict.fromkeys(clouds))
    runs = {
        (scheme, a, s): IrregularityRun(scheme=scheme, amplitude=a, seed=s)
        for scheme in names
        for (a, s) in clouds
    }
    lattice_sigma: dict[tuple[str, int], float | None] = {}
    say = reporter(progress)
    t_start = time.perf_counter()
    work = len(lv) * len(clouds) * len(names)
    with say.task(f"irregularity study, {obj.label}", total=work, unit="solve") as task:
        for n in lv:
            stability = n in stab_levels
            for a, s in clouds:
                t0 = time.perf_counter()
                cloud = irregular_cloud(
                    obj, n, a, 0 if s is None else s, template.volume_eta, template.kernel, volumes
                )
                geometries = shared_geometries(cloud, per_scheme.values())
                problem = obj.problem(cloud)
                t_cloud = time.perf_counter() - t0
                for scheme in names:
                    run = runs[(scheme, a, s)]
                    t1 = time.perf_counter()
                    disc = per_scheme[scheme]
                    e_p, e_u, sigma = _measure(
                        problem,
                        geometries.get(disc.eta_in_effect),
                        disc,
                        solving,
                        n,
                        stability,
                        run.failures,
                    )
                    run.e_p.append(e_p)
                    run.e_u.append(e_u)
                    if stability:
                        if a == 0.0:
                            lattice_sigma[(scheme, n)] = sigma
                        ref = lattice_sigma[(scheme, n)]
                        run.sigma_min.append(sigma)
                        run.sigma_rel.append(sigma / ref if sigma is not None and ref else None)
                    run.seconds += time.perf_counter() - t1 + t_cloud / len(names)
                    task.advance()
                where = "lattice" if s is None else f"amplitude {a:g}, seed {s}"
                failed = [name for name in names if runs[(name, a, s)].e_p[-1] is None]
                say(
                    f"n={n} (N={cloud.n}), {where}: {len(names) - len(failed)} scheme(s) solved"
                    + (f", failed: {', '.join(failed)}" if failed else "")
                    + f" in {time.perf_counter() - t0:.2f} s"
                )

    h = [1.0 / n for n in lv]
    for run in runs.values():
        if all(v is not None and v > 0 for v in run.e_p):
            run.alpha_p = fit_rate(h, run.e_p)[1]
        if all(v is not None and v > 0 for v in run.e_u):
            run.alpha_u = fit_rate(h, run.e_u)[1]
    ordered = [runs[(scheme, a, s)] for scheme in names for (a, s) in clouds]
    return IrregularityResult(
        case=obj.name,
        tensor=obj.tensor_label,
        schemes=names,
        amplitudes=amps,
        seeds=seed_list,
        levels=lv,
        stability_levels=stab_levels,
        eta=template.eta,
        kernel=template.kernel_name,
        solver=solving.solver,
        volumes=volumes,
        runs=ordered,
        summary=summarise(ordered, names, amps, len(lv), len(stab_levels)),
        seconds=time.perf_counter() - t_start,
    )


def summarise(
    runs: Sequence[IrregularityRun],
    schemes: Sequence[str],
    amplitudes: Sequence[float],
    levels: int,
    stability_levels: int,
) -> list[IrregularitySummary]:
    """One :class:`IrregularitySummary` per scheme x amplitude (schemes outermost): the
    :class:`Spread` over that pair's runs of each level's e_p and e_u, of alpha_p and alpha_u,
    and of each stability level's sigma_min and sigma_rel."""
    out = []
    for scheme in schemes:
        for a in amplitudes:
            group = [r for r in runs if r.scheme == scheme and r.amplitude == a]
            out.append(
                IrregularitySummary(
                    scheme=scheme,
                    amplitude=a,
                    runs=len(group),
                    failed=sum(1 for r in group if r.failures),
                    e_p=[Spread.of([r.e_p[k] for r in group]) for k in range(levels)],
                    e_u=[Spread.of([r.e_u[k] for r in group]) for k in range(levels)],
                    alpha_p=Spread.of([r.alpha_p for r in group]),
                    alpha_u=Spread.of([r.alpha_u for r in group]),
                    sigma_min=[
                        Spread.of([r.sigma_min[k] for r in group]) for k in range(stability_levels)
                    ],
                    sigma_rel=[
                        Spread.of([r.sigma_rel[k] for r in group]) for k in range(stability_levels)
                    ],
                )
            )
    return out
