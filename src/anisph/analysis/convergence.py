"""Convergence studies (theory §7, §9): errors over refinement levels, fitted e = C h^alpha, the
talk's table.

Levels: a level ``n`` is the lattice of n + 1 particles per axis on the case's box (faces included),
so dx = 1 / n on the unit box; the talk's "levels 20, 40, 80" are n = 20, 40, 80 (dx = 1/20, ...).
The lattice is then distorted by ``distribution``:

- "uniform": the lattice itself, with its exact cell volumes;
- "weak": ``jitter(amplitude=0.1, seed)``; "high": ``jitter(amplitude=0.3, seed)``;
- "smooth": ``smooth_map(amplitude=0.06)``;

(theory §6). Distorted clouds carry the volumes of their Voronoi cells in the box
(``volumes="voronoi"``, the default) or, as in the talk, Shepard volumes computed with the study's
eta and kernel (``volumes="shepard"``). On a jittered cloud Shepard volumes miss the cells' by an
error that does not shrink under refinement; the kernel sums of the schemes inherit it as an O(1)
error of their moments, which leaves a rough part in the pressure error whose gradient costs the
flux its order. The same ``seed`` at every level makes a study reproducible bit for bit.

Rates: least squares on log e = log C + alpha log h over all levels, with h = dx (theory §7); C is
also reported with h = the support radius 2 eta dx (``C_support``; alpha is the same), the reading
under which the talk's C_p (0.23-0.39) compares (theory §9). The rate between successive levels is
log(e_k / e_k+1) / log(h_k / h_k+1).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ..cases import Case, get_case
from ..core.cloud import DEFAULT_ETA, ParticleCloud, jitter, lattice, smooth_map
from ..core.kernels import Kernel, get_kernel
from ..core.progress import Reporter, reporter
from ..operators import check_name
from ..system.driver import solve
from ..system.options import Discretisation, SolverOptions, merged, shared_geometries
from .errors import errors as solution_errors

DISTRIBUTIONS: dict[str, tuple[str, float] | None] = {
    "uniform": None,
    "weak": ("jitter", 0.1),
    "high": ("jitter", 0.3),
    "smooth": ("smooth_map", 0.06),
}
"""Particle distributions of the seed study (theory §6): None = the lattice, else (generator,
amplitude)."""

VOLUMES = ("voronoi", "shepard")
"""Volumes of the distorted level clouds: their Voronoi cells in the box, or Shepard volumes."""

DEFAULT_VOLUMES = "voronoi"
"""The volumes of :func:`level_cloud` and the studies when none are named."""

TABLE_TENSORS = ("D", "N")
TABLE_DISTRIBUTIONS = ("uniform", "weak", "high")

TALK_SCHEME = "lukyanov-vuik"
"""The scheme of :func:`talk_table` when none is given."""

TALK_TABLE: dict[tuple[str, str], dict[str, float]] = {
    ("D", "uniform"): {"C_p": 0.348, "alpha_p": 1.991, "C_u": 0.325, "alpha_u": 1.891},
    ("D", "weak"): {"C_p": 0.231, "alpha_p": 1.923, "C_u": 0.247, "alpha_u": 1.873},
    ("D", "high"): {"C_p": 0.257, "alpha_p": 1.732, "C_u": 0.257, "alpha_u": 1.638},
    ("N", "uniform"): {"C_p": 0.391, "alpha_p": 1.990, "C_u": 0.301, "alpha_u": 1.872},
    ("N", "weak"): {"C_p": 0.272, "alpha_p": 1.919, "C_u": 0.216, "alpha_u": 1.803},
    ("N", "high"): {"C_p": 0.293, "alpha_p": 1.727, "C_u": 0.225, "alpha_u": 1.612},
}
"""The talk's table (theory §7): (tensor, distribution) -> C_p, alpha_p, C_u, alpha_u."""

GOAL_HIGH = {"alpha_p": 1.85, "alpha_u": 1.75}
"""Our target on the highly distorted cloud, beyond the talk's floor (issue 5)."""

DEFAULT_TABLE_LEVELS = (20, 40, 80)
"""Levels of ``anisph run`` (run times in the documentation's "Measured results")."""

Progress = Callable[[str], Any] | Reporter


@dataclass
class LevelResult:
    """Errors and cost of one level: n (particles per axis minus one), h = dx, support = 2 eta dx
    (``eta`` that of the solve).

    ``timings`` (s): "cloud" (generating the cloud) and the solve's own timings; the Geometry is
    shared by the schemes of one eta, so the pair search and gradients are paid by the first of
    their solves on each cloud.
    """

    n: int
    h: float
    support: float
    N: int
    e_p: float
    e_u: float
    e_p_max: float
    e_u_max: float
    solver: str
    iterations: int
    eta: float
    timings: dict[str, float] = field(default_factory=dict)


@dataclass
class ConvergenceResult:
    """A convergence study: per-level errors and the fits e = C h^alpha (h = dx; C_support: h = 2
    eta dx)."""

    case: str
    tensor: str
    distribution: str
    scheme: str
    eta: float
    kernel: str
    seed: int
    flux: str
    gradient: str
    levels: list[int]
    errors: list[LevelResult]
    rates: dict[str, float]
    C: dict[str, float]
    C_support: dict[str, float]
    successive_rates: dict[str, list[float]]
    volumes: str = DEFAULT_VOLUMES

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict with the keys of API.md (case, tensor, distribution, scheme, levels,
        errors, rates, C) and more."""
        return asdict(self)


def fit_rate(h: Sequence[float], e: Sequence[float]) -> tuple[float, float]:
    """Least squares on log e = log C + alpha log h: returns (C, alpha).

    Needs at least two distinct h and positive errors (ValueError otherwise).
    """
    hh = np.asarray(h, dtype=np.float64)
    ee = np.asarray(e, dtype=np.float64)
    if hh.shape != ee.shape or hh.ndim != 1 or hh.size < 2:
        raise ValueError(
            f"fit_rate needs two equal-length sequences of >= 2 values, got {hh.shape} and "
            f"{ee.shape}"
        )
    if not ((hh > 0).all() and (ee > 0).all() and np.isfinite(ee).all()):
        raise ValueError(
            f"fit_rate needs positive finite h and errors, got h={hh.tolist()}, e={ee.tolist()}"
        )
    if np.unique(hh).size < 2:
        raise ValueError("fit_rate needs at least two distinct h")
    alpha, logc = np.polyfit(np.log(hh), np.log(ee), 1)
    return float(math.exp(logc)), float(alpha)


def successive_rates(h: Sequence[float], e: Sequence[float]) -> list[float]:
    """Rates between successive levels: log(e_k / e_k+1) / log(h_k / h_k+1)."""
    hh = np.asarray(h, dtype=np.float64)
    ee = np.asarray(e, dtype=np.float64)
    return [float(v) for v in np.log(ee[:-1] / ee[1:]) / np.log(hh[:-1] / hh[1:])]


def check_distribution(distribution: str) -> None:
    """ValueError unless ``distribution`` is one of :data:`DISTRIBUTIONS`."""
    if not isinstance(distribution, str) or distribution not in DISTRIBUTIONS:
        raise ValueError(
            f"distribution {distribution!r} is unknown; known distributions: "
            f"{', '.join(DISTRIBUTIONS)}"
        )


def check_volumes(volumes: str) -> None:
    """ValueError unless ``volumes`` is one of :data:`VOLUMES`."""
    if not isinstance(volumes, str) or volumes not in VOLUMES:
        raise ValueError(f"volumes {volumes!r} is unknown; known volumes: {', '.join(VOLUMES)}")


def check_levels(levels: Sequence[int]) -> list[int]:
    """The levels sorted ascending; ValueError unless >= 2 distinct integers >= 2."""
    try:
        values = list(levels)
    except TypeError:
        raise TypeError(
            f"levels must be a sequence of integers, got {type(levels).__name__}"
        ) from None
    for v in values:
        if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < 2:
            raise ValueError(
                f"levels must be integers >= 2 (particles per axis minus one), got {values}"
            )
    if len(set(values)) != len(values):
        raise ValueError(f"levels must be distinct, got {values}")
    if len(values) < 2:
        raise ValueError(f"a convergence study needs at least 2 levels, got {values}")
    return sorted(int(v) for v in values)


def level_cloud(
    case: Case,
    n: int,
    distribution: str = "uniform",
    seed: int = 0,
    eta: float = DEFAULT_ETA,
    kernel: str | Kernel = "cubic",
    volumes: str = DEFAULT_VOLUMES,
) -> ParticleCloud:
    """The cloud of level ``n``: an (n + 1)^d lattice on the case's box, distorted by
    ``distribution``.

    The lattice carries its exact cell volumes. Distorted clouds carry, with ``volumes``
    "voronoi", the volumes of their Voronoi cells clipped to the case's box
    (:func:`anisph.core.cloud.voronoi_volumes`, independent of eta and kernel), with "shepard"
    Shepard volumes V_I = 1 / sum_J W_IJ with the given eta and kernel.
    """
    check_distribution(distribution)
    check_volumes(volumes)
    cloud = lattice((n + 1,) * case.dim, lower=case.lower, upper=case.upper)
    spec = DISTRIBUTIONS[distribution]
    if spec is None:
        return cloud
    generator, amplitude = spec
    cloud = (
        jitter(cloud, amplitude, seed=seed)
        if generator == "jitter"
        else smooth_map(cloud, amplitude)
    )
    if volumes == "voronoi":
        return cloud.with_voronoi_volumes(case.lower, case.upper)
    name = get_kernel(kernel, case.dim).name
    if float(eta) != DEFAULT_ETA or name != "cubic":
        cloud = cloud.with_shepard_volumes(eta, kernel)
    return cloud


def convergence_studies(
    cases: Sequence[Case | str],
    schemes: Sequence[str] | None,
    distribution: str,
    levels: Sequence[int],
    eta: float | None = None,
    kernel: str | Kernel | None = None,
    seed: int = 0,
    solver: str | None = None,
    *,
    flux: str | None = None,
    gradient: str | None = None,
    tol: float | None = None,
    progress: Progress | None = None,
    discretisation: Discretisation | None = None,
    solver_options: SolverOptions | None = None,
    volumes: str = DEFAULT_VOLUMES,
    **scheme_options: Any,
) -> list[ConvergenceResult]:
    """Several studies on the same clouds: one cloud and one Geometry per level serve every case and
    scheme.

    Returns one :class:`ConvergenceResult` per (case, scheme), cases outermost. The cases must share
    dimension and box. ``discretisation`` is the template of every study (``schemes`` replace its
    scheme; None: its own scheme alone); the keywords combine with it and ``solver_options`` as in
    :func:`anisph.solve`. ``progress`` gets one line per solve and, if a Reporter, a task weighted
    by the particles of every solve. ``volumes``: those of the distorted clouds,
    :func:`level_cloud`.
    """
    objs = [get_case(c) if isinstance(c, str) else c for c in cases]
    if not objs or not all(isinstance(c, Case) for c in objs):
        raise TypeError("cases must be a non-empty sequence of Case objects or case names")
    for case in objs:
        if not case.exact:
            raise ValueError(
                f"case {case.name!r} has no exact solution: a convergence study needs one"
            )
    template = merged(
        Discretisation,
        discretisation,
        "discretisation",
        eta=eta,
        kernel=kernel,
        flux=flux,
        gradient=gradient,
        options=scheme_options or None,
    )
    solving = merged(SolverOptions, solver_options, "solver_options", solver=solver, tol=tol)
    if schemes is None:
        schemes = [template.scheme]
    if isinstance(schemes, str) or not schemes:
        raise TypeError("schemes must be a non-empty sequence of scheme names")
    for s in schemes:
        check_name(s)
    per_scheme = [dataclasses.replace(template, scheme=s) for s in schemes]
    check_distribution(distribution)
    check_volumes(volumes)
    lv = check_levels(levels)
    first = objs[0]
    if any(c.dim != first.dim or c.lower != first.lower or c.upper != first.upper for c in objs):
        raise ValueError("cases of one study must share dimension and box (they share the clouds)")
    say = reporter(progress)
    per_combo: list[list[LevelResult]] = [[] for _ in range(len(objs) * len(schemes))]
    work = sum((n + 1) ** first.dim for n in lv) * len(objs) * len(schemes)

    with say.task(
        f"{distribution} clouds, levels {','.join(map(str, lv))}", total=work, unit="particle"
    ) as task:
        for n in lv:
            t0 = time.perf_counter()
            cloud = level_cloud(
                first, n, distribution, seed, template.volume_eta, template.kernel, volumes
            )
            geometries = shared_geometries(cloud, per_scheme)
            t_cloud = time.perf_counter() - t0
            k = 0
            for case in objs:
                problem = case.problem(cloud)
                for disc in per_scheme:
                    geometry = geometries.get(disc.eta_in_effect)
                    sol = solve(
                        problem, geometry=geometry, discretisation=disc, solver_options=solving
                    )
                    err = solution_errors(sol)
                    timings = {"cloud": t_cloud, **sol.info["timings"]}
                    per_combo[k].append(
                        LevelResult(
                            n=n,
                            h=cloud.spacing,
                            support=get_kernel(sol.info["kernel"], cloud.dim).support
                            * float(sol.info["h"]),
                            N=cloud.n,
                            e_p=err["e_p"],
                            e_u=err["e_u"],
                            e_p_max=err["e_p_max"],
                            e_u_max=err["e_u_max"],
                            solver=str(sol.info["solver"]),
                            iterations=int(sol.info["iterations"]),
                            eta=float(sol.info["eta"]),
                            timings=timings,
                        )
                    )
                    say(
                        f"{case.label}, {distribution}, {disc.scheme}, n={n} (N={cloud.n}): "
                        f"e_p={err['e_p']:.3e} e_u={err['e_u']:.3e} in {timings['total']:.2f} s"
                    )
                    task.advance(cloud.n)
                    k += 1

    results = []
    k = 0
    for case in objs:
        for disc in per_scheme:
            results.append(_summarise(case, disc, distribution, seed, lv, per_combo[k], volumes))
            k += 1
    return results


def _summarise(
    case: Case,
    disc: Discretisation,
    distribution: str,
    seed: int,
    levels: list[int],
    rows: list[LevelResult],
    volumes: str,
) -> ConvergenceResult:
    h = [r.h for r in rows]
    support = [r.support for r in rows]
    rates: dict[str, float] = {}
    C: dict[str, float] = {}
    C_support: dict[str, float] = {}
    succ: dict[str, list[float]] = {}
    for key, attr in (("p", "e_p"), ("u", "e_u"), ("p_max", "e_p_max"), ("u_max", "e_u_max")):
        e = [getattr(r, attr) for r in rows]
        C[key], rates[key] = fit_rate(h, e)
        C_support[key] = fit_rate(support, e)[0]
        succ[key] = successive_rates(h, e)
    return ConvergenceResult(
        case=case.name,
        tensor=case.tensor_label,
        distribution=distribution,
        scheme=disc.scheme,
        eta=rows[0].eta,
        kernel=disc.kernel_name,
        seed=int(seed),
        flux=disc.flux_method,
        gradient=disc.gradient,
        levels=levels,
        errors=rows,
        rates=rates,
        C=C,
        C_support=C_support,
        successive_rates=succ,
        volumes=volumes,
    )


def convergence_study(
    case: Case | str,
    scheme: str | None = None,
    distribution: str = "uniform",
    levels: Sequence[int] = (20, 40, 80),
    eta: float | None = None,
    kernel: str | Kernel | None = None,
    seed: int = 0,
    solver: str | None = None,
    *,
    flux: str | None = None,
    gradient: str | None = None,
    tol: float | None = None,
    progress: Progress | None = None,
    discretisation: Discretisation | None = None,
    solver_options: SolverOptions | None = None,
    volumes: str = DEFAULT_VOLUMES,
    **scheme_options: Any,
) -> ConvergenceResult:
    """Errors of a scheme on ``case`` over ``levels`` and the fit log e = log C + alpha log h (h =
    dx).

    Parameters
    ----------
    case : a Case with an exact solution, or a registry name (see :mod:`anisph.cases`)
    scheme : one of :data:`anisph.SCHEMES` or "auto" (default: the discretisation's, "auto")
    distribution : "uniform", "weak" (jitter 0.1), "high" (jitter 0.3) or "smooth" (smooth map 0.06)
    levels : >= 2 values of n; level n is the (n + 1)^d lattice, dx = 1/n on the unit box
    eta : h / dx of the scheme and of the Shepard volumes (support radius 2 eta dx)
    kernel : "cubic", "wendland" or a Kernel
    seed : jitter seed, the same at every level (bit-for-bit reproducible)
    solver, flux, gradient, tol, scheme_options : as in :func:`anisph.solve` (the gradient through
        the level's Geometry)
    progress : a callable receiving one line per level, or a Reporter
    discretisation, solver_options : the dataclasses of :func:`anisph.solve`, passed whole
    volumes : "voronoi" (default) or "shepard": the volumes of the distorted clouds
        (:func:`level_cloud`)
    """
    disc = merged(
        Discretisation,
        discretisation,
        "discretisation",
        scheme=scheme,
        eta=eta,
        kernel=kernel,
        flux=flux,
        gradient=gradient,
        options=scheme_options or None,
    )
    solving = merged(SolverOptions, solver_options, "solver_options", solver=solver, tol=tol)
    return convergence_studies(
        [case],
        None,
        distribution,
        levels,
        seed=seed,
        progress=progress,
        discretisation=disc,
        solver_options=solving,
        volumes=volumes,
    )[0]


@dataclass
class TalkTable:
    """The talk's table recomputed: one row per tensor x distribution, the talk's values beside
    ours."""

    rows: list[dict[str, Any]]
    studies: list[ConvergenceResult]
    settings: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        """{"table": rows, "settings": ..., "studies": [per-level errors of every row]}."""
        return {
            "table": self.rows,
            "settings": self.settings,
            "studies": [s.to_dict() for s in self.studies],
        }


def talk_table(
    levels: Sequence[int] = DEFAULT_TABLE_LEVELS,
    scheme: str | None = None,
    eta: float | None = None,
    kernel: str | Kernel | None = None,
    seed: int = 0,
    solver: str | None = None,
    *,
    flux: str | None = None,
    gradient: str | None = None,
    tol: float | None = None,
    solution: str = "p1",
    progress: Progress | None = None,
    discretisation: Discretisation | None = None,
    solver_options: SolverOptions | None = None,
    volumes: str = DEFAULT_VOLUMES,
) -> TalkTable:
    """The seed problem for tensors D and N on the uniform, weak and high distributions, fitted as
    the talk's table.

    Each row holds tensor, distribution, C_p, alpha_p, C_u, alpha_u (h = dx), C_p_support and
    C_u_support (h = 2 eta dx), alpha_p_last and alpha_u_last (the rates between the two finest
    levels, which show a pre-asymptotic fit) and ``talk``: the talk's C_p, alpha_p, C_u, alpha_u
    (:data:`TALK_TABLE`). Both tensors run on the same clouds (one Geometry per level). The
    discretisation and solver options combine as in :func:`anisph.solve` (default: the talk's
    scheme, lukyanov-vuik). ``volumes``: those of the distorted clouds (:func:`level_cloud`; the
    talk's were "shepard").
    """
    # The talk's table is the talk's scheme unless told otherwise (the library's default is
    # "auto").
    if scheme is None and discretisation is None:
        scheme = TALK_SCHEME
    disc = merged(
        Discretisation,
        discretisation,
        "discretisation",
        scheme=scheme,
        eta=eta,
        kernel=kernel,
        flux=flux,
        gradient=gradient,
    )
    solving = merged(SolverOptions, solver_options, "solver_options", solver=solver, tol=tol)
    cases = [get_case("seed", tensor=t, solution=solution) for t in TABLE_TENSORS]
    by_key: dict[tuple[str, str], ConvergenceResult] = {}
    for dist in TABLE_DISTRIBUTIONS:
        results = convergence_studies(
            cases,
            None,
            dist,
            levels,
            seed=seed,
            progress=progress,
            discretisation=disc,
            solver_options=solving,
            volumes=volumes,
        )
        for res in results:
            by_key[(res.tensor, dist)] = res
    rows = []
    studies = []
    for tensor in TABLE_TENSORS:
        for dist in TABLE_DISTRIBUTIONS:
            res = by_key[(tensor, dist)]
            studies.append(res)
            rows.append(
                {
                    "tensor": tensor,
                    "distribution": dist,
                    "C_p": res.C["p"],
                    "alpha_p": res.rates["p"],
                    "C_u": res.C["u"],
                    "alpha_u": res.rates["u"],
                    "C_p_support": res.C_support["p"],
                    "C_u_support": res.C_support["u"],
                    "alpha_p_last": res.successive_rates["p"][-1],
                    "alpha_u_last": res.successive_rates["u"][-1],
                    "talk": dict(TALK_TABLE[(tensor, dist)]),
                }
            )
    settings = {
        "case": "seed",
        "solution": solution,
        "scheme": disc.scheme,
        "levels": check_levels(levels),
        "eta": studies[0].eta,
        "kernel": disc.kernel_name,
        "seed": int(seed),
        "solver": solving.solver,
        "gradient": disc.gradient,
        "flux": disc.flux_method,
        "tol": solving.tol,
        "distributions": {d: DISTRIBUTIONS[d] for d in TABLE_DISTRIBUTIONS},
        "volumes": volumes,
        "h": "dx = 1/n (C_*_support: h = 2 eta dx)",
    }
    return TalkTable(rows=rows, studies=studies, settings=settings)
