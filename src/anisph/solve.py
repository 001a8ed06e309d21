"""From a :class:`Problem` to a :class:`Solution`: pairs, scheme, boundary rows, linear solve, flux.

System rows (METHOD §6):

- unknown particles: -(L_h p)_I = g_I with the chosen scheme;
- Dirichlet particles: identity rows p_I = p_D(r_I);
- Neumann particles: the flux balance u_h . n_I = -(M_I <grad p>_I) . n_I = q_N(r_I) with the scheme's
  own gradient (``neumann_rows``, by default the geometry's ``gradient``): "quadratic" imposes the
  condition to O(h^2), "sph" to O(h); "positive" uses positive stencils (first order, monotone, see
  :mod:`anisph.neumann`). Matching the scheme matters more than the order (seed problem,
  tensor N, lattice 16-64, alpha_p mixed / pure Neumann: lukyanov-vuik quadratic+quadratic 2.02 / 1.74,
  sph+sph 2.15 / 1.87, mixed pairings 0.9-1.8; mfdm with quadratic rows 1.99 / 1.86, with sph rows
  1.43 / 0.99). Known weakness: these rows have no sign structure, and at anisotropy 1e-3 with
  no-flow boundaries (the wells case) lukyanov-vuik overshoots badly (u in [-29, 30] at n = 16);
- pure Neumann problems: the constant is fixed by the zero-mean constraint sum_I V_I p_I = 0 through a
  Lagrange multiplier lambda that adds a uniform source to the unknown rows. lambda measures the
  incompatibility of the data; beyond ``neumann_tol`` (relative to the size of g and q_N) the problem
  is refused.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from . import compiled
from .assembly import with_identity_rows
from .exceptions import AnisphWarning
from .neumann import NEUMANN_ROWS
from .neumann import neumann_rows as neumann_rows_of
from .cloud import DEFAULT_ETA
from .kernels import Kernel
from .operators import DEFAULT_SCHEME, scheme_module
from .problem import Problem
from .solution import Solution
from .matrix_free import SystemOperator
from .solvers import DIRECT_MAX_NNZ, FILTER_THETA, filtered_matrix, solve_linear
from .sph import GRADIENT_WEIGHTS, Geometry

ORDER_CHECK_MIN = 50_000
"""From this many particles solve() warns when the cloud is not in spatial order (neighbours more
than N / 4 apart in index, as in a shuffled cloud; raster and lattice orders stay far below)."""

DEFAULT_GRADIENT = "quadratic"
"""The <grad p> of the correction terms and Neumann rows in :func:`solve` (see its ``gradient``)."""


def flux_operator(geometry: Geometry, mobility: NDArray[np.float64], method: str = "quadratic") -> sp.csr_matrix:
    """Flux matrix F (N d, N): (F p)_(I d + a) = -(M_I <grad p>_I)_a with the gradient ``method``."""
    w = geometry.gradient_weights_for(method)
    return geometry.gradient_shaped(w, -np.asarray(mobility, dtype=np.float64))


def flux_values(
    geometry: Geometry, mobility: NDArray[np.float64], pressure: NDArray[np.float64], method: str = "quadratic"
) -> NDArray[np.float64]:
    """u_I = -M_I <grad p>_I, (N, d), with the gradient ``method``: F p, without F where numba runs."""
    n, d = geometry.n, geometry.dim
    if not compiled.enabled():
        return (flux_operator(geometry, mobility, method) @ pressure).reshape(n, d)
    pairs = geometry.pairs
    w = geometry.gradient_weights_for(method)
    tensors = -np.asarray(mobility, dtype=np.float64).reshape(-1, d, d)
    return compiled.tensor_gradient(pairs.indptr, pairs.j, w, tensors, np.asarray(pressure, dtype=np.float64))


def rhs(problem: Problem) -> NDArray[np.float64]:
    """Right-hand side b: g on unknown rows, p_D on Dirichlet rows, -q_N on Neumann rows."""
    b = np.where(problem.unknown_mask, problem.source_values, 0.0)
    b[problem.dirichlet_mask] = problem.dirichlet_values
    b[problem.neumann_mask] = -problem.neumann_values
    return b


def system(
    problem: Problem, L: sp.csr_matrix, R: sp.csr_matrix | None = None, overwrite: bool = False
) -> tuple[sp.csr_matrix, NDArray[np.float64]]:
    """System matrix and right-hand side: -L on unknown rows, identity on Dirichlet rows, -R on Neumann rows.

    ``R`` (n_Neumann, N) holds the Neumann flux balances R p = q_N (:func:`anisph.neumann.neumann_rows`);
    they enter as -R p = -q_N, so a positive stencil gives a Z-matrix row. ``overwrite`` builds A
    in L's own arrays (no copy of the largest matrix; L is invalid afterwards). The matrix-free
    form is :class:`anisph.matrix_free.SystemOperator`.
    """
    n = problem.cloud.n
    A = with_identity_rows(L, problem.dirichlet_mask, keep=problem.unknown_mask, scale=-1.0, overwrite=overwrite)
    if problem.neumann_mask.any():
        if R is None:
            raise ValueError("the problem has Neumann particles: system() needs their rows R")
        rows = np.flatnonzero(problem.neumann_mask)
        scatter = sp.csr_matrix((np.ones(len(rows)), rows, np.arange(len(rows) + 1)), shape=(len(rows), n)).T
        A = A - scatter @ sp.csr_matrix(R)
    return sp.csr_matrix(A), rhs(problem)


def _matrix_free_wanted(choice: bool | None, module: Any, scheme: str, solver: str, geometry: Geometry) -> bool:
    if choice is None:
        # The matrix-free form pays where AMG would run: estimate nnz of the 4h stencil as 2^d
        # times the 2h one.
        estimate = 2**geometry.dim * (len(geometry.pairs) + geometry.n)
        large = solver == "amg" or (solver == "auto" and estimate > DIRECT_MAX_NNZ)
        return hasattr(module, "operator") and compiled.enabled() and large
    if not isinstance(choice, bool):
        raise TypeError(f"matrix_free must be True, False or None (automatic), got {choice!r}")
    if choice and not hasattr(module, "operator"):
        raise ValueError(f"matrix_free=True: scheme {scheme!r} has no matrix-free form (lukyanov-vuik has)")
    if choice and solver == "direct":
        raise ValueError("matrix_free=True needs an iterative solver: solver='direct' factorises the matrix")
    return choice


def solve(
    problem: Problem,
    scheme: str = DEFAULT_SCHEME,
    eta: float = DEFAULT_ETA,
    kernel: str | Kernel = "cubic",
    solver: str = "auto",
    tol: float = 1e-10,
    maxiter: int | None = None,
    *,
    flux: str = "quadratic",
    gradient: str = DEFAULT_GRADIENT,
    neumann_rows: str | None = None,
    krylov: str = "gmres",
    geometry: Geometry | None = None,
    neumann_tol: float = 0.05,
    matrix_free: bool | None = None,
    progress: Callable[[str], None] | None = None,
    **scheme_options: Any,
) -> Solution:
    """Solve -div(M grad p) = g with ``scheme``: A p = b, then u_h = F p.

    Parameters
    ----------
    problem : Problem
    scheme : one of :data:`anisph.SCHEMES` (default "lukyanov-vuik")
    eta : h / dx (support radius 2h); ignored when ``geometry`` is given
    kernel : "cubic", "wendland" or a Kernel
    solver : "auto", "direct" or "amg" (AMG-preconditioned GMRES/BiCGSTAB, see :mod:`anisph.solvers`)
    tol : relative residual ||b - A p|| / ||b|| that the solve must reach (checked; SolverError otherwise)
    maxiter : Krylov iteration limit
    flux : "quadratic" (least squares, exact for quadratic p) or "sph" (corrected SPH gradient)
    gradient : the <grad p> inside the scheme's correction terms: "quadratic" (default; least squares,
        exact for quadratic p, which keeps the corrections consistent next to the boundary and on
        jittered clouds) or "sph" (the talk's corrected SPH gradient, the default of
        :class:`Geometry` and :func:`anisph.assemble`). Measured on the talk's table (lukyanov-vuik,
        eta 2, levels 20-160): alpha_p 1.94-2.04 on every row (jitter 0.3: 2.03, against 1.63 with "sph"),
        alpha_u 1.92-1.98 on lattices and jitter 0.1 (tensor N lattice: 1.98 against 1.63).
        Ignored when ``geometry`` is given.
    neumann_rows : the Neumann flux rows, "quadratic", "sph" (that gradient) or "positive" (monotone
        positive stencils, first order; see :mod:`anisph.neumann`); None: the geometry's gradient
    krylov : "gmres" or "bicgstab"
    geometry : a ready Geometry of ``problem.cloud`` to reuse pairs and gradients across solves
    neumann_tol : largest relative imbalance accepted for pure Neumann data
    matrix_free : apply the operator without assembling it (:mod:`anisph.matrix_free`; schemes with an
        ``operator`` form: lukyanov-vuik with a deviatoric part), AMG built on its 2h part. None
        (default): where numba runs and AMG would be used (the 4h system estimated above
        :data:`anisph.solvers.DIRECT_MAX_NNZ`). ``solution.matrix`` is then assembled on first access,
        and ``info["nnz"]`` counts the stored preconditioner matrix (the 2h part, filtered).
    progress : callable receiving one-line progress messages (the library never prints)
    **scheme_options : passed to the scheme's assemble (e.g. mean="arithmetic")
    """
    if not isinstance(problem, Problem):
        raise TypeError(f"problem must be a Problem, got {type(problem).__name__}")
    module = scheme_module(scheme)
    say = progress or (lambda message: None)
    t_start = time.perf_counter()
    own_geometry = geometry is None
    if own_geometry:
        geometry = Geometry(problem.cloud, eta, kernel, gradient)
    elif geometry.cloud is not problem.cloud:
        raise ValueError("geometry was built for another cloud than problem.cloud")
    if flux not in GRADIENT_WEIGHTS:
        raise ValueError(f"flux must be one of {', '.join(GRADIENT_WEIGHTS)}, got {flux!r}")
    rows_method = geometry.gradient_method if neumann_rows is None else neumann_rows
    if rows_method not in NEUMANN_ROWS:
        raise ValueError(f"neumann_rows must be one of {', '.join(NEUMANN_ROWS)}, got {rows_method!r}")
    timings: dict[str, float] = {}

    t0 = time.perf_counter()
    pairs = geometry.pairs
    timings["pairs"] = time.perf_counter() - t0
    say(f"pairs: {len(pairs)} ordered pairs in {timings['pairs']:.2f} s")
    n = problem.cloud.n
    if n >= ORDER_CHECK_MIN and pairs.bandwidth > n // 4:
        warnings.warn(
            f"cloud: neighbours are up to {pairs.bandwidth} indices apart among {n} particles; the particles "
            "are not in spatial order, which makes large solves ~3x slower (1e6 particles: 87 s instead of 27 s). "
            "Reorder them with cloud.spatially_sorted() (anisph.cloud.spatial_order).",
            AnisphWarning,
            stacklevel=2,
        )

    t0 = time.perf_counter()
    scheme_info: dict[str, Any] = {}
    if _matrix_free_wanted(matrix_free, module, scheme, solver, geometry):
        L = module.operator(geometry, problem.mobility, info=scheme_info, **scheme_options)
    else:
        L = module.assemble(geometry, problem.mobility, info=scheme_info, **scheme_options)
    unassembled = not sp.issparse(L)
    timings["assembly"] = time.perf_counter() - t0
    form = "matrix-free" if unassembled else f"nnz {L.nnz}"
    say(f"assembly ({scheme}): {form} in {timings['assembly']:.2f} s")

    t0 = time.perf_counter()
    R = None
    if problem.neumann_mask.any():
        R, neumann_info = neumann_rows_of(problem, geometry, rows_method)
        scheme_info.update(neumann_info)
    b = rhs(problem)
    if unassembled:
        A: sp.csr_matrix | SystemOperator = SystemOperator(problem, L, R)
        # Filtered here, so that the 2h matrix itself is not held during the solve.
        preconditioner = filtered_matrix(system(problem, L.compact(), R, overwrite=True)[0], FILTER_THETA)
        nnz = preconditioner.nnz
    else:
        A, _ = system(problem, L, R, overwrite=True)
        preconditioner, nnz = None, A.nnz
        del L
    if own_geometry:
        # The operators are built: the kernel sums and the other weights (~40 % of the solve's
        # peak memory at 1e6) are not needed for the solve and come back on demand.
        keep = {"pairs", GRADIENT_WEIGHTS[flux]} | ({GRADIENT_WEIGHTS[geometry.gradient_method]} if unassembled else set())
        geometry.drop_cached(keep=tuple(keep))
    timings["system"] = time.perf_counter() - t0

    info: dict[str, Any] = {
        "scheme": scheme,
        "eta": geometry.eta,
        "kernel": geometry.kernel.name,
        "h": geometry.h,
        "n": problem.cloud.n,
        "dim": problem.cloud.dim,
        "pairs": len(pairs),
        "bandwidth": pairs.bandwidth,
        "nnz": int(nnz),
        "matrix_free": unassembled,
        "flux_method": flux,
        "gradient": geometry.gradient_method,
        "compiled": compiled.enabled(),
    }
    # The scheme's diagnostics join info without overriding the system's own keys (its nnz is L's).
    for key, value in scheme_info.items():
        info.setdefault(key, value)

    t0 = time.perf_counter()
    if problem.pure_neumann:
        p, lin = _solve_pure_neumann(problem, A, b, solver, tol, maxiter, krylov, neumann_tol, preconditioner)
    else:
        p, lin = solve_linear(A, b, solver=solver, tol=tol, maxiter=maxiter, krylov=krylov, preconditioner=preconditioner,
                              filtered=preconditioner is not None)
    # Identity rows: an iterative solve meets them only to its tolerance; the data are known exactly.
    p[problem.dirichlet_mask] = problem.dirichlet_values
    timings["solve"] = time.perf_counter() - t0
    say(f"solve ({lin['solver']}): {lin['iterations']} iterations, residual {lin['residual']:.2g} in {timings['solve']:.2f} s")

    t0 = time.perf_counter()
    mobility = problem.mobility_values
    u = flux_values(geometry, mobility, p, flux)
    matrix: sp.csr_matrix | Callable[[], sp.csr_matrix] = A
    if unassembled:
        matrix = lambda: system(problem, L.tocsr(), R, overwrite=True)[0]
    timings["flux"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - t_start
    info.update(lin)
    info["timings"] = timings
    return Solution(problem=problem, geometry=geometry, pressure=p, flux=u, matrix=matrix, rhs=b,
                    flux_operator=lambda: flux_operator(geometry, mobility, flux), info=info)


def _bordered(A: sp.csr_matrix, c: NDArray[np.float64], vol: NDArray[np.float64]) -> sp.csr_matrix:
    return sp.bmat([[A, sp.csr_matrix(c[:, None])], [sp.csr_matrix(vol[None, :]), None]], format="csr")


def _solve_pure_neumann(
    problem: Problem,
    A: sp.csr_matrix | SystemOperator,
    b: NDArray[np.float64],
    solver: str,
    tol: float,
    maxiter: int | None,
    krylov: str,
    neumann_tol: float,
    preconditioner: sp.csr_matrix | None = None,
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
    x, lin = solve_linear(K, np.append(b, 0.0), solver=solver, tol=tol, maxiter=maxiter, krylov=krylov, preconditioner=K_pre)
    p, lam = x[:-1], float(x[-1])
    g = problem.source_values[problem.unknown_mask]
    extent = float(np.mean(cloud.points.max(axis=0) - cloud.points.min(axis=0)))
    scale = float(np.mean(np.abs(g))) if g.size else 0.0
    scale += 2.0 * cloud.dim / extent * float(np.mean(np.abs(problem.neumann_values)))
    imbalance = abs(lam) / scale if scale > 0 else abs(lam)
    lin["neumann_multiplier"] = lam
    lin["neumann_imbalance"] = imbalance
    if imbalance > neumann_tol:
        raise ValueError(
            f"neumann: the data are incompatible with the source (a pure Neumann problem needs "
            f"int g dV = int q_N dS): the zero-mean multiplier is a uniform source of {lam:.4g}, "
            f"{imbalance:.3g} of the data's size (neumann_tol = {neumann_tol:g})"
        )
    return p, lin
