"""The driver of the FVCA5 report: :func:`fvca5_report` solves each test on each cloud family
with each scheme and measures it (:mod:`~anisph.analysis.fvca5.quantities`)."""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ...cases import get_case
from ...cases.fvca5 import FVCA5_GRID
from ...core.cloud import DEFAULT_ETA, ParticleCloud, jitter, lattice
from ...core.exceptions import SolverError
from ...core.kernels import DEFAULT_KERNEL
from ...core.progress import Reporter, reporter
from ...core.sph import Geometry
from ...io.fvca5 import mesh_cloud, read_fvca5_mesh
from ...operators import AUTO, SCHEMES
from ...system.driver import solve
from ...system.options import Discretisation, SolverOptions, merged, shared_geometries
from ...system.solution import Solution
from ..monotonicity import DMP_TOL, dmp
from .benchmark import (
    BOUNDS,
    CLOUD_FAMILIES,
    DEFAULT_SIZES,
    FVCA5_TESTS,
    JITTER,
    MISSING_MESH,
    TEST_CASES,
    TEST_MESHES,
)
from .quantities import exact_side_fluxes, fitted_orders, level_rates, measure
from .report import Fvca5Field, Fvca5Report, Fvca5Row

CAUGHT = (SolverError, ValueError, RuntimeError, np.linalg.LinAlgError)
"""What a failed solve raises (a refused cloud, a solver that did not converge, a singular
factorisation): reported in its row, the report goes on."""


def _check_names(values: Sequence[str] | None, known: Sequence[str], what: str) -> list[str]:
    if values is None:
        return list(known)
    if isinstance(values, str) or not isinstance(values, Sequence):
        raise TypeError(f"{what} must be a sequence of names, got {values!r}")
    names = list(values)
    if not names:
        raise ValueError(f"{what} must name at least one of {', '.join(known)}")
    for name in names:
        if name not in known:
            raise ValueError(f"{what}: {name!r} is unknown; known: {', '.join(known)}")
    if len(set(names)) != len(names):
        raise ValueError(f"{what} has repeated names: {names}")
    return names


def _check_sizes(sizes: Sequence[int] | None) -> list[int]:
    if sizes is None:
        return list(DEFAULT_SIZES)
    values = list(sizes)
    if not values:
        raise ValueError("sizes must hold at least one lattice size")
    for n in values:
        if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or n < 4:
            raise ValueError(f"sizes must be integers >= 4 (lattice intervals), got {values}")
    if len(set(values)) != len(values):
        raise ValueError(f"sizes has repeated values: {values}")
    return sorted(int(n) for n in values)


def _variant_label(options: dict[str, Any]) -> str:
    return ", ".join(
        f"{k} = {v:.0e}".replace("e+0", "e").replace("e+", "e") for k, v in options.items()
    )


def fvca5_report(
    tests: Sequence[str] | None = None,
    schemes: Sequence[str] | None = None,
    clouds: Sequence[str] | None = None,
    sizes: Sequence[int] | None = None,
    *,
    jitter_amplitude: float = JITTER,
    seed: int = 0,
    eta: float | None = None,
    kernel: str | None = None,
    solver: str | None = None,
    tol: float | None = None,
    solver_options: SolverOptions | None = None,
    progress: Callable[[str], Any] | Reporter | None = None,
) -> Fvca5Report:
    """Run the FVCA5 tests on the cloud families with the schemes and measure them.

    Parameters
    ----------
    tests : names of :data:`FVCA5_TESTS` (default all)
    schemes : names of :data:`anisph.SCHEMES` or "auto" (default every scheme)
    clouds : families of :data:`CLOUD_FAMILIES` (default all)
    sizes : lattice intervals n of the lattice and jitter families (default
        :data:`DEFAULT_SIZES`); tests without an exact solution use the largest only, tests 8
        and 9 round n to a multiple of 11
    jitter_amplitude, seed : the jitter family's amplitude (dx units, in [0, 0.5)) and seed
    eta, kernel : the discretisation's h / dx and kernel (None: those of
        :class:`~anisph.system.options.Discretisation`)
    solver, tol, solver_options : the linear solver: the fields ``solver`` and ``tol`` of
        :class:`~anisph.system.options.SolverOptions`, or the whole of them (the keywords combine
        with it as in :func:`anisph.solve`; None: the defaults)
    progress : one line per solve; a :class:`Reporter` also gets a task over the solves

    Returns
    -------
    Fvca5Report
        A solve that raises SolverError, ValueError, RuntimeError or LinAlgError gives a row with
        that status and message instead of numbers.
    """
    started = time.perf_counter()
    test_names = _check_names(tests, FVCA5_TESTS, "tests")
    scheme_names = (
        list(SCHEMES) if schemes is None else _check_names(schemes, (*SCHEMES, AUTO), "schemes")
    )
    families = _check_names(clouds, CLOUD_FAMILIES, "clouds")
    lattice_sizes = _check_sizes(sizes)
    a = float(jitter_amplitude)
    if not 0.0 <= a < 0.5:
        raise ValueError(f"jitter_amplitude must lie in [0, 0.5), got {jitter_amplitude}")
    template = merged(Discretisation, None, "discretisation", eta=eta, kernel=kernel)
    solving = merged(SolverOptions, solver_options, "solver_options", solver=solver, tol=tol)
    per_scheme = {
        s: Discretisation(scheme=s, eta=template.eta, kernel=template.kernel) for s in scheme_names
    }
    say = reporter(progress)

    clouds_cache: dict[tuple[str, str], tuple[ParticleCloud, dict[float, Geometry]]] = {}
    volume_eta = template.volume_eta

    def cloud_of(family: str, label: str, n: int) -> tuple[ParticleCloud, dict[float, Geometry]]:
        """The cloud and its Geometry per eta in effect (each scheme's own where none is named)."""
        key = (family, label)
        if key not in clouds_cache:
            if family == "mesh":
                cloud = mesh_cloud(read_fvca5_mesh(label), eta=volume_eta, kernel=template.kernel)
            else:
                cloud = lattice((n + 1, n + 1))
                if family == "jitter":
                    cloud = jitter(cloud, a, seed=seed)
                    # jitter() gives the Shepard volumes of the default kernel and eta.
                    if volume_eta != DEFAULT_ETA or template.kernel != DEFAULT_KERNEL:
                        cloud = cloud.with_shepard_volumes(volume_eta, template.kernel)
            clouds_cache[key] = (cloud, shared_geometries(cloud, per_scheme.values()))
        return clouds_cache[key]

    plan = []
    skipped = []
    for test in test_names:
        case_name, variants = TEST_CASES[test]
        exact = get_case(case_name).exact
        for family in families:
            if family == "mesh":
                levels = [(name, 0) for name in TEST_MESHES[test]]
                if not levels:
                    skipped.append({"test": test, "family": family, "reason": MISSING_MESH[test]})
                    continue
            else:
                chosen = lattice_sizes if exact else lattice_sizes[-1:]
                if test in ("8", "9"):
                    chosen = sorted({FVCA5_GRID * max(1, round(n / FVCA5_GRID)) for n in chosen})
                levels = [(f"n={n}", n) for n in chosen]
            for options in variants:
                plan.append((test, case_name, options, family, levels))
    total = sum(len(levels) for *_, levels in plan) * len(scheme_names)

    rows: list[Fvca5Row] = []
    fields: list[Fvca5Field] = []
    rates: list[dict[str, Any]] = []
    with say.task("FVCA5 solves", total=total, unit="solve") as task:
        for test, case_name, options, family, levels in plan:
            case = get_case(case_name, **options)
            variant = _variant_label(options)
            bounds = BOUNDS.get(test)
            fluxes = exact_side_fluxes(case) if case.exact else None
            family_rows: dict[str, list[Fvca5Row]] = {s: [] for s in scheme_names}
            for level, (label, n) in enumerate(levels):
                cloud, geometries = cloud_of(family, label, n)
                for scheme in scheme_names:
                    row = Fvca5Row(test, variant, family, label, level, scheme, cloud.n)
                    t0 = time.perf_counter()
                    with warnings.catch_warnings(record=True) as caught:
                        warnings.simplefilter("always")
                        try:
                            problem = case.problem(cloud)
                            sol = solve(
                                problem,
                                geometry=geometries.get(per_scheme[scheme].eta_in_effect),
                                discretisation=per_scheme[scheme],
                                solver_options=solving,
                            )
                        except CAUGHT as exc:
                            row.status, row.error = type(exc).__name__, str(exc)
                        else:
                            row.values = measure(case, sol, bounds, fluxes)
                            if sol.info.get("auto"):
                                row.values["auto"] = sol.info["auto"]["scheme"]
                            for key in ("neumann_multiplier", "neumann_imbalance"):
                                if key in sol.info:
                                    row.values[key] = sol.info[key]
                            if bounds is not None and level == len(levels) - 1:
                                fields.append(_field(row, sol, bounds))
                    row.warnings = list(dict.fromkeys(str(w.message) for w in caught))
                    row.seconds = time.perf_counter() - t0
                    rows.append(row)
                    family_rows[scheme].append(row)
                    say(_progress_line(row))
                    task.advance()
            if case.exact:
                for scheme, chain in family_rows.items():
                    for prev, row in zip(chain, chain[1:]):
                        if prev.status == "ok" and row.status == "ok":
                            row.values.update(level_rates(prev.values, row.values))
                    # A family's order needs every level: one failed level leaves it undefined.
                    complete = all(r.status == "ok" for r in chain)
                    rates.append(
                        {
                            "test": test,
                            "variant": variant,
                            "family": family,
                            "scheme": scheme,
                            "levels": len(chain),
                            **fitted_orders([r.values for r in chain] if complete else []),
                        }
                    )
    settings = {
        "tests": test_names,
        "schemes": scheme_names,
        "clouds": families,
        "sizes": lattice_sizes,
        "jitter": a,
        "seed": int(seed),
        "eta": template.eta,
        "kernel": template.kernel if isinstance(template.kernel, str) else template.kernel.name,
        "solver": solving.solver,
        "tol": solving.tol,
        "dmp_tol": DMP_TOL,
        "meshes": {t: list(TEST_MESHES[t]) for t in test_names},
    }
    return Fvca5Report(
        rows=rows,
        rates=rates,
        skipped=skipped,
        settings=settings,
        seconds=time.perf_counter() - started,
        fields=fields,
    )


def _field(row: Fvca5Row, solution: Solution, bounds: tuple[float, float | None]) -> Fvca5Field:
    lower, upper = bounds
    problem = solution.problem
    top = upper if upper is not None else max(row.values["umax"], lower)
    check = dmp(solution, lower, top, mask=~problem.dirichlet_mask)
    return Fvca5Field(
        test=row.test,
        variant=row.variant,
        family=row.family,
        cloud=row.cloud,
        scheme=row.scheme,
        points=problem.cloud.points,
        pressure=np.array(solution.pressure, dtype=np.float64),
        violations=np.asarray(check.indices),
        lower=lower,
        upper=upper,
        umin=row.values["umin"],
        umax=row.values["umax"],
    )


def _progress_line(row: Fvca5Row) -> str:
    head = f"test {row.test}{f' ({row.variant})' if row.variant else ''}, {row.family} {row.cloud}"
    head += f" (N={row.particles}), {row.scheme}"
    if row.status != "ok":
        return f"{head}: {row.status} in {row.seconds:.2f} s"
    v = row.values
    what = f"erl2 {v['erl2']:.3e}" if "erl2" in v else f"u in [{v['umin']:.4g}, {v['umax']:.4g}]"
    return f"{head}: {what} in {row.seconds:.2f} s"
