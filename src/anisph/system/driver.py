"""From a :class:`Problem` to a :class:`Solution`: pairs, scheme, boundary rows, linear solve, flux.

:func:`solve` is the one driver; its arguments travel as a
:class:`~anisph.system.options.Discretisation` and :class:`~anisph.system.options.SolverOptions`
(keywords still work). System rows (theory §6, :mod:`anisph.system.boundary`):

- unknown particles: -(L_h p)_I = g_I with the chosen scheme;
- Dirichlet particles: identity rows p_I = p_D(r_I);
- Neumann particles: the flux balance u_h . n_I = -(M_I <grad p>_I) . n_I = q_N(r_I) with the
  scheme's own gradient (``neumann_rows``; by default the scheme's
  ``capabilities.default_neumann_rows``, else the discretisation's ``gradient``): "quadratic"
  imposes the condition to O(h^2), "sph" to O(h); "positive" uses positive stencils (monotone:
  the PDE with the condition folded in where such a row exists, else a first-order flux row;
  mfdm's default, see :mod:`anisph.system.neumann`); "conservative" the balance of the
  particle's cell (voronoi's default). Matching the scheme matters more than the order
  (measured: benchmarks/README.md, "Neumann rows"). Known weakness: the gradient rows have no
  sign structure, and at anisotropy 1e-3 with no-flow boundaries (the wells case)
  lukyanov-vuik overshoots badly;
- pure Neumann problems: the constant is fixed by the zero-mean constraint sum_I V_I p_I = 0 through
  a Lagrange multiplier lambda that adds a uniform source to the unknown rows. lambda measures the
  incompatibility of the data; beyond ``neumann_tol`` (relative to the size of g and q_N) the
  problem is refused.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from ..core import compiled
from ..core.exceptions import AnisphWarning
from ..core.kernels import Kernel
from ..core.progress import Reporter, Task, reporter
from ..core.sph import Geometry
from ..operators import get_scheme, resolve
from ..operators.base import Scheme
from .assembled import assemble_system, kernel_pairs_needed, system_around
from .boundary import SystemOperator, system
from .flux import flux_operator, flux_values
from .options import Discretisation, SolverOptions, merged
from .picard import iterate
from .problem import Problem
from .solution import Solution
from .solvers import DIRECT_MAX_NNZ, solve_linear
from .wells import superpose_rates

ORDER_CHECK_MIN = 50_000
"""From this many particles solve() warns when the cloud is not in spatial order (neighbours more
than N / 4 apart in index, as in a shuffled cloud; raster and lattice orders stay far below)."""

PROGRESS_MIN = 100_000
"""From this many particles solve() reports the Krylov iterations as a task (a bar on a
terminal)."""


def _warn_unstable(A: sp.csr_matrix, problem: Problem, scheme: str) -> None:
    """Warn where the system has rows whose diagonal is not positive: the operator is then not
    stable for the medium (lukyanov-vuik across the jumps of SPE10 layers: negative diagonals and
    eigenvalues of negative real part), and no solver fixes that."""
    diag = A.diagonal()[problem.unknown_mask]
    bad = int((diag <= 0).sum())
    if bad:
        warnings.warn(
            f"scheme {scheme!r}: {bad} of {diag.size} rows have a non-positive diagonal, so the "
            "discrete operator is not stable for this medium (typically jumps of M) and its "
            "solution may leave the data's bounds or not be found; scheme='voronoi' is "
            "conservative and monotone at any contrast",
            AnisphWarning,
            stacklevel=3,
        )


def _matrix_free_wanted(options: SolverOptions, scheme: Scheme, geometry: Geometry) -> bool:
    has_form = scheme.capabilities.matrix_free
    if options.matrix_free is None:
        # The matrix-free form pays where AMG would run: estimate nnz of the 4h stencil as 2^d
        # times the 2h one.
        estimate = 2**geometry.dim * (len(geometry.pairs) + geometry.n)
        large = options.solver == "amg" or (options.solver == "auto" and estimate > DIRECT_MAX_NNZ)
        return has_form and compiled.enabled() and large
    if options.matrix_free and not has_form:
        raise ValueError(
            f"matrix_free=True: scheme {scheme.name!r} has no matrix-free form (lukyanov-vuik has)"
        )
    return options.matrix_free


def resolve_options(
    geometry: Geometry | None,
    discretisation: Discretisation | None,
    solver_options: SolverOptions | None,
    discretisation_keywords: dict[str, Any],
    solver_keywords: dict[str, Any],
) -> tuple[Discretisation, SolverOptions]:
    """The discretisation and solver options of a call: the dataclasses given, with the keywords
    that are not None.

    A keyword that contradicts the dataclass raises ValueError; so do an eta, kernel or gradient
    that contradict ``geometry`` (it fixes them: without a discretisation they are taken from it).
    """
    if geometry is not None and not isinstance(geometry, Geometry):
        raise TypeError(f"geometry must be a Geometry, got {type(geometry).__name__}")
    if discretisation is None and geometry is not None:
        given = {key: value for key, value in discretisation_keywords.items() if value is not None}
        disc = Discretisation.of(geometry, **given)
    else:
        disc = merged(Discretisation, discretisation, "discretisation", **discretisation_keywords)
    if geometry is not None:
        disc.check_geometry(geometry)
    return disc, merged(SolverOptions, solver_options, "solver_options", **solver_keywords)


def solve(
    problem: Problem,
    scheme: str | None = None,
    eta: float | None = None,
    kernel: str | Kernel | None = None,
    solver: str | None = None,
    tol: float | None = None,
    maxiter: int | None = None,
    *,
    flux: str | None = None,
    gradient: str | None = None,
    neumann_rows: str | None = None,
    smoothing: str | None = None,
    krylov: str | None = None,
    geometry: Geometry | None = None,
    neumann_tol: float | None = None,
    matrix_free: bool | None = None,
    progress: Callable[[str], Any] | Reporter | None = None,
    discretisation: Discretisation | None = None,
    solver_options: SolverOptions | None = None,
    **scheme_options: Any,
) -> Solution:
    """Solve -div(M grad p) = g: assemble L_h, put the boundary rows around it, solve A p = b, then
    u_h = -M <grad p_h>.

    The discretisation (scheme, eta, kernel, gradient, flux, neumann_rows, smoothing, scheme
    options) and the
    solver options (solver, tol, maxiter, krylov, matrix_free, neumann_tol) come as the dataclasses
    ``discretisation`` and ``solver_options`` or as keywords; a keyword left at None takes the
    dataclass's value (by default those of :class:`~anisph.system.options.Discretisation` and
    :class:`~anisph.system.options.SolverOptions`), one that contradicts it raises ValueError.

    Parameters
    ----------
    problem : Problem
    scheme : one of :data:`anisph.SCHEMES`, or "auto" (default: chosen from the medium and the
        cloud, :func:`anisph.operators.auto.choose`)
    eta : h / dx (support radius 2h; default 2.0)
    kernel : "cubic" (default), "wendland" or a Kernel
    solver : "auto" (default), "direct" or "amg"
        AMG-preconditioned GMRES/BiCGSTAB for "amg", see :mod:`anisph.system.solvers`.
    tol : relative residual ||b - A p|| / ||b|| that the solve must reach
        Checked after the solve; SolverError otherwise.
    maxiter : Krylov iteration limit
    flux : "quadratic" (least squares, exact for quadratic p), "sph" (the corrected SPH
        gradient) or "pairs" (the scheme's pair fluxes, :mod:`anisph.system.flux`); None
        (default): the scheme's own (``capabilities.default_flux``: "pairs" for voronoi,
        "quadratic" for the others)
    gradient : "quadratic" (default, :data:`anisph.core.sph.DEFAULT_GRADIENT`, as for
        :class:`Geometry` and :func:`anisph.assemble`) or "sph"
        The <grad p> inside the scheme's correction terms: "quadratic" (least squares, exact for
        quadratic p, which keeps the corrections consistent next to the boundary and on jittered
        clouds) or "sph" (the corrected SPH gradient of Lukyanov and Vuik); measured in the
        documentation's "Measured results"
    neumann_rows : the Neumann rows, "quadratic", "sph" (that gradient), "positive" (monotone
        positive stencils; :mod:`anisph.system.neumann`) or "conservative" (cell balances);
        None (default): the scheme's own (``capabilities.default_neumann_rows``) where it names
        them, else ``gradient``
    smoothing : "auto" (default), "uniform" or "variable": one smoothing length, or one per
        particle from its local spacing (:mod:`anisph.core.smoothing`; "auto" takes variable
        lengths where one would leave a strongly graded cloud's coarsest particles without
        neighbours)
    krylov : "gmres" (default) or "bicgstab"
    geometry : a ready Geometry of ``problem.cloud``, to share pairs and gradients across solves; it
        fixes eta, kernel, gradient and smoothing (a contradicting value raises ValueError)
    neumann_tol : largest relative imbalance accepted for pure Neumann data (default 0.05)
    matrix_free : True, False or None
        Apply the operator without assembling it
        (:class:`anisph.operators.two_step.TwoStepOperator`; schemes with an ``operator`` form:
        lukyanov-vuik with a deviatoric part), AMG built on its
        2h part. None (default): where numba runs and AMG would be used (the 4h system estimated
        above :data:`anisph.system.solvers.DIRECT_MAX_NNZ`). ``solution.matrix`` is then assembled
        on first access, and ``info["nnz"]`` counts the stored preconditioner matrix (the 2h part,
        filtered).
    progress : a callable receiving one line per stage, or a :class:`~anisph.core.progress.Reporter`
        (which also gets the Krylov iterations of solves from :data:`PROGRESS_MIN` particles as a
        task)
    discretisation, solver_options : the dataclasses, passed whole by wrappers
    **scheme_options : the scheme's own options (e.g. mean="arithmetic")
        Merged into the discretisation's.
    """
    if not isinstance(problem, Problem):
        raise TypeError(f"problem must be a Problem, got {type(problem).__name__}")
    if problem.cloud.scale is not None:
        # The kernels work on the reference cloud; the equation is transformed exactly there.
        reference = solve(
            problem.reference(),
            scheme,
            eta,
            kernel,
            solver,
            tol,
            maxiter,
            flux=flux,
            gradient=gradient,
            neumann_rows=neumann_rows,
            smoothing=smoothing,
            krylov=krylov,
            geometry=geometry,
            neumann_tol=neumann_tol,
            matrix_free=matrix_free,
            progress=progress,
            discretisation=discretisation,
            solver_options=solver_options,
            **scheme_options,
        )
        return _in_physical_frame(problem, reference)
    disc, opts = resolve_options(
        geometry,
        discretisation,
        solver_options,
        dict(
            scheme=scheme,
            eta=eta,
            kernel=kernel,
            gradient=gradient,
            flux=flux,
            neumann_rows=neumann_rows,
            smoothing=smoothing,
            options=scheme_options or None,
        ),
        dict(
            solver=solver,
            tol=tol,
            maxiter=maxiter,
            krylov=krylov,
            matrix_free=matrix_free,
            neumann_tol=neumann_tol,
        ),
    )
    say = reporter(progress)
    scheme_name, chosen = resolve(disc.scheme, problem.cloud, problem.mobility)
    if chosen is not None:
        # The chosen scheme's own flux and Neumann rows apply, and its options are checked.
        disc = dataclasses.replace(disc, scheme=scheme_name)
        say(f"scheme auto: {scheme_name} ({chosen['reason']})")
    scheme = get_scheme(disc.scheme)
    if scheme.capabilities.kernel_pairs and not problem.cloud.boundary.any():
        warnings.warn(
            f"scheme {disc.scheme!r}: the cloud has no boundary particles, so the rows next to "
            "its edge carry no boundary condition (a kernel scheme's support is merely cut off "
            "there; cell schemes close such an edge by themselves) and the solution may be far "
            "from any no-flow one (theory §13); give the edge boundary particles (a grid's cloud: "
            "grid.cloud(faces=True), DeckCase(faces=True)) or use scheme='voronoi'",
            AnisphWarning,
            stacklevel=2,
        )
    flux = disc.flux_method
    t_start = time.perf_counter()
    own_geometry = geometry is None
    if own_geometry:
        geometry = disc.geometry(problem.cloud)
    elif geometry.cloud is not problem.cloud:
        raise ValueError("geometry was built for another cloud than problem.cloud")
    timings: dict[str, float] = {}

    t0 = time.perf_counter()
    needed = kernel_pairs_needed(scheme, disc, bool(problem.neumann_mask.any()))
    pairs = geometry.pairs if needed else None
    timings["pairs"] = time.perf_counter() - t0
    if pairs is not None:
        say(f"pairs: {len(pairs)} ordered pairs in {timings['pairs']:.2f} s")
    n = problem.cloud.n
    if pairs is not None and n >= ORDER_CHECK_MIN and pairs.bandwidth > n // 4:
        warnings.warn(
            f"cloud: neighbours are up to {pairs.bandwidth} indices apart among {n} particles; the "
            "particles "
            "are not in spatial order, which makes large solves several times slower "
            "(benchmarks/README.md). "
            "Reorder them with cloud.spatially_sorted() (anisph.core.cloud.spatial_order).",
            AnisphWarning,
            stacklevel=2,
        )

    # Conservative Neumann rows and pair fluxes read the assembled operator.
    needs_matrix = disc.rows == "conservative" or flux == "pairs"
    built = assemble_system(
        problem,
        geometry,
        disc,
        matrix_free=not needs_matrix and _matrix_free_wanted(opts, scheme, geometry),
        drop_cache=own_geometry,
        timings=timings,
        say=say,
    )
    if (
        built.nonlinear is not None
        and problem.well_index is not None
        and problem.wells.rate_controlled
    ):
        raise ValueError(
            f"scheme {disc.scheme!r} is nonlinear: rate-controlled wells (solved by "
            "superposition) need a linear scheme; give the wells a bottom-hole pressure or "
            "use scheme='voronoi'"
        )
    scheme_info = built.info
    A, b, L, unassembled = built.A, built.b, built.L, built.unassembled
    boundary_rhs, held, volumes = built.boundary_rhs, built.held, built.volumes
    if not unassembled:
        _warn_unstable(A, problem, disc.scheme)

    smoothing_in_effect, h_in_effect = geometry.lengths_in_effect()
    info: dict[str, Any] = {
        "scheme": disc.scheme,
        "auto": chosen,
        "eta": geometry.eta,
        "kernel": geometry.kernel.name,
        "h": h_in_effect,
        "n": problem.cloud.n,
        "dim": problem.cloud.dim,
        "pairs": 0 if pairs is None else len(pairs),
        "bandwidth": None if pairs is None else pairs.bandwidth,
        "nnz": built.nnz,
        "matrix_free": unassembled,
        "flux_method": flux,
        "gradient": geometry.gradient_method,
        "smoothing": smoothing_in_effect,
        "compiled": compiled.enabled(),
    }
    # The scheme's diagnostics join info without overriding the system's own keys (its nnz is L's).
    for key, value in scheme_info.items():
        info.setdefault(key, value)

    t0 = time.perf_counter()
    with _iterations_task(say, n, opts.tol) as task:
        monitor = None if task is None else _monitor(task)

        def linear(rhs: NDArray[np.float64]) -> tuple[NDArray[np.float64], dict[str, Any]]:
            return linear_of(A, rhs)

        def linear_of(
            matrix: Any, rhs: NDArray[np.float64]
        ) -> tuple[NDArray[np.float64], dict[str, Any]]:
            if problem.pure_neumann:
                return _solve_pure_neumann(
                    problem, matrix, rhs, opts, built.preconditioner, monitor
                )
            return solve_linear(
                matrix,
                rhs,
                solver=opts.solver,
                tol=opts.tol,
                maxiter=opts.maxiter,
                krylov=opts.krylov,
                preconditioner=built.preconditioner,
                filtered=built.preconditioner is not None,
                monitor=monitor,
                row_scale=built.row_scale,
            )

        p, lin = linear(b)
        if built.nonlinear is not None:
            # The warm start's solution, then the scheme's nonlinear iteration; the system at
            # its fixed point gives the outflows and the fluxes.
            p[problem.dirichlet_mask] = problem.dirichlet_values
            p, built, info["picard"] = iterate(
                built.nonlinear,
                p,
                lambda again: system_around(problem, geometry, disc, again),
                linear_of,
                problem.dirichlet_mask,
                say,
            )
            A, b, L = built.A, built.b, built.L
            boundary_rhs, held, volumes = built.boundary_rhs, built.held, built.volumes
            info.update(built.info)
            lin["iterations"] = info["picard"]["linear_iterations"] + lin["iterations"]
            lin["residual"] = info["picard"]["residual"]
        if problem.well_index is not None and problem.wells.rate_controlled:
            p, b, lin = _rate_wells(problem, A, b, p, lin, volumes, linear)
    # Identity rows: an iterative solve meets them only to its tolerance; the data are known
    # exactly.
    p[problem.dirichlet_mask] = problem.dirichlet_values
    timings["solve"] = time.perf_counter() - t0
    say(
        f"solve ({lin['solver']}): {lin['iterations']} iterations, residual {lin['residual']:.2g} "
        f"in {timings['solve']:.2f} s"
    )

    t0 = time.perf_counter()
    if unassembled:
        Lp = L.matvec(p)
    else:
        Lp = -(A @ p)
        if boundary_rhs is not None:
            # The data terms of rows with boundary points belong to L_h p, not to g.
            Lp += boundary_rhs
        Lp[held] = built.boundary_rows @ p
        if boundary_rhs is not None:
            Lp[held] += boundary_rhs[held]
        # A scheme without rows at its boundary particles (mfdm) has no reactions there.
        Lp[held[np.diff(built.boundary_rows.indptr) == 0]] = np.nan
    if problem.well_index is not None:
        info["well_pressures"] = lin.get("well_pressures") or dict(
            (name, v)
            for name, v, wi in zip(
                problem.wells.names, problem.wells.pressure, problem.wells.index, strict=True
            )
            if wi is not None
        )
        # The outflow is the scheme's own balance: a Peaceman well's production at its particles.
        Lp += np.where(problem.unknown_mask, problem.well_index * p / volumes, 0.0)
    outflow = volumes * (problem.source_values + Lp)
    mobility = problem.mobility_values
    if flux == "pairs":
        F = built.pair_flux(geometry, mobility)
        u = (F @ p).reshape(n, -1)
        del L
    else:
        u = flux_values(geometry, mobility, p, flux)
    matrix: sp.csr_matrix | Callable[[], sp.csr_matrix] = A
    if unassembled:

        def matrix() -> sp.csr_matrix:
            return system(problem, L.tocsr(), built.R, overwrite=True)[0]

    timings["flux"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - t_start
    info.update(lin)
    info["timings"] = timings
    return Solution(
        problem=problem,
        geometry=geometry,
        pressure=p,
        flux=u,
        matrix=matrix,
        rhs=b,
        flux_operator=(
            (F.tocsr if isinstance(F, spla.LinearOperator) else F)
            if flux == "pairs"
            else (lambda: flux_operator(geometry, mobility, flux))
        ),
        info=info,
        outflow=outflow,
        volumes=volumes,
    )


def _in_physical_frame(problem: Problem, reference: Solution) -> Solution:
    """The solution of ``problem`` (on a scaled cloud) from that of ``problem.reference()``:
    u = S u', F = S F' row by row, outflows det S times the reference ones (theory §11)."""
    scale = problem.cloud.scale
    d = scale.shape[0]

    def flux_matrix() -> sp.csr_matrix:
        rows = np.tile(scale, problem.cloud.n)
        return sp.csr_matrix(sp.diags(rows) @ reference.flux_operator)

    info = dict(reference.info)
    info["scale"] = [float(v) for v in scale]
    return Solution(
        problem=problem,
        geometry=reference.geometry,
        pressure=reference.pressure,
        flux=reference.flux * scale.reshape(1, d),
        matrix=lambda: reference.matrix,
        rhs=reference.rhs,
        flux_operator=flux_matrix,
        info=info,
        outflow=reference.outflow * float(np.prod(scale)),
        volumes=reference.volumes * float(np.prod(scale)),
    )


def _iterations_task(say: Reporter, n: int, tol: float) -> AbstractContextManager[Task | None]:
    """A task counting the decades of residual reduction (-log10 of the relative residual) for
    large solves."""
    if n < PROGRESS_MIN:
        return nullcontext()
    return say.task("Krylov iterations", total=-math.log10(tol), unit="decade")


def _monitor(task: Task) -> Callable[[float], None]:
    def update(residual: float) -> None:
        if residual > 0 and math.isfinite(residual):
            task.set(-math.log10(residual))

    return update


def _bordered(A: sp.csr_matrix, c: NDArray[np.float64], vol: NDArray[np.float64]) -> sp.csr_matrix:
    return sp.bmat(
        [[A, sp.csr_matrix(c[:, None])], [sp.csr_matrix(vol[None, :]), None]], format="csr"
    )


def _solve_pure_neumann(
    problem: Problem,
    A: sp.csr_matrix | SystemOperator,
    b: NDArray[np.float64],
    opts: SolverOptions,
    preconditioner: sp.csr_matrix | None = None,
    monitor: Callable[[float], None] | None = None,
) -> tuple[NDArray[np.float64], dict[str, Any]]:
    cloud = problem.cloud
    c = problem.unknown_mask.astype(np.float64)
    vol = cloud.volumes
    n = cloud.n
    if sp.issparse(A):
        K, K_pre = _bordered(A, c, vol), None
    else:

        def bordered(x: NDArray[np.float64]) -> NDArray[np.float64]:
            x = np.asarray(x).reshape(-1)
            return np.append(A.matvec(x[:n]) + c * x[n], vol @ x[:n])

        K = spla.LinearOperator((n + 1, n + 1), matvec=bordered, dtype=np.float64)
        K_pre = _bordered(preconditioner, c, vol)
    x, lin = solve_linear(
        K,
        np.append(b, 0.0),
        solver=opts.solver,
        tol=opts.tol,
        maxiter=opts.maxiter,
        krylov=opts.krylov,
        preconditioner=K_pre,
        monitor=monitor,
    )
    p, lam = x[:-1], float(x[-1])
    g = problem.source_values[problem.unknown_mask]
    extent = float(np.mean(cloud.points.max(axis=0) - cloud.points.min(axis=0)))
    scale = float(np.mean(np.abs(g))) if g.size else 0.0
    scale += 2.0 * cloud.dim / extent * float(np.mean(np.abs(problem.neumann_values)))
    imbalance = abs(lam) / scale if scale > 0 else abs(lam)
    lin["neumann_multiplier"] = lam
    lin["neumann_imbalance"] = imbalance
    if imbalance > opts.neumann_tol:
        raise ValueError(
            f"neumann: the data are incompatible with the source (a pure Neumann problem needs "
            f"int g dV = int q_N dS): the zero-mean multiplier is a uniform source of {lam:.4g}, "
            f"{imbalance:.3g} of the data's size (neumann_tol = {opts.neumann_tol:g})"
        )
    return p, lin


def _rate_wells(
    problem: Problem,
    A: Any,
    b: NDArray[np.float64],
    p0: NDArray[np.float64],
    lin: dict[str, Any],
    volumes: NDArray[np.float64],
    linear: Callable[[NDArray[np.float64]], tuple[NDArray[np.float64], dict[str, Any]]],
) -> tuple[NDArray[np.float64], NDArray[np.float64], dict[str, Any]]:
    """The solve with the rate-controlled wells' bottom-hole pressures as unknowns: one more
    ``linear`` solve of A per such well (:func:`anisph.system.wells.superpose_rates`); the
    right-hand side and the solver's report with them, ``lin["well_pressures"]`` every Peaceman
    well's."""
    wells = problem.wells
    rate_wells = wells.rate_controlled
    units, connections, targets = [], [], []
    for k in rate_wells:
        part, wi = wells.particles[k], wells.index[k]
        assert wi is not None
        unit = np.zeros(problem.cloud.n)
        np.add.at(unit, part, wi / volumes[part])
        unit[~problem.unknown_mask] = 0.0
        units.append(unit)
        connections.append((part, wi))
        targets.append(float(wells.rate[k]))  # type: ignore[arg-type]
    iterations = [lin["iterations"]]

    def solve(rhs: NDArray[np.float64]) -> NDArray[np.float64]:
        x, more = linear(rhs)
        iterations.append(more["iterations"])
        return x

    p, beta = superpose_rates(p0, solve, units, connections, targets)
    b = b + sum((v * u for v, u in zip(beta, units, strict=True)), np.zeros_like(b))
    pressures = {
        name: v
        for name, v, wi in zip(wells.names, wells.pressure, wells.index, strict=True)
        if wi is not None
    }
    pressures.update({wells.names[k]: float(v) for k, v in zip(rate_wells, beta, strict=True)})
    lin = {
        **lin,
        "iterations": int(sum(iterations)),
        "solves": len(iterations),
        "residual": float(np.linalg.norm(b - A @ p) / max(np.linalg.norm(b), 1e-300)),
        "well_pressures": pressures,
    }
    return p, b, lin
