"""Meshless finite differences with positive stencils (Seibold 2006/2008, MFDM; theory §5.5).

For every interior particle I with candidate neighbours J within a radius R (offsets d_J = r_J -
r_I), the linear program

    minimise sum_J |d_J|^3 s_J   s.t.   s_J >= 0,   sum_J s_J d_J = b_I,
                                        sum_J s_J d_J (x) d_J = 2 M_I,
                                        sum_J s_J d_J (x) d_J (x) d_J = 0     (third moments)

with b_I = div M (r_I) (0 for a constant field) gives the row (L p)_I = sum_J s_J (p_J - p_I). A
Taylor expansion shows (L p)_I = b_I . grad p + M_I : grad grad p + O(R^2) = div(M grad p)(r_I) +
O(R^2): a feasible row is consistent to second order and, its off-diagonals being >= 0, an M-matrix
row of A = -L. Only the independent components enter: d first, d(d+1)/2 second and d(d+1)(d+2)/6
third moments. Without the third moments the LP picks lopsided stencils and the order drops to 1
for rotated tensors (theory §9).

Width (theory §5.5): a positive stencil with the second moments of M needs offsets nearly along
M's principal directions. On a lattice the shortest such stencil is that of Selling's reduction
M = sum_k rho_k e_k e_k^T (:func:`anisph.operators.positive.reduction.selling`); its width w(M) =
max |e_k| grows with the anisotropy (up to ~sqrt(kappa) / 2: for R(40 deg) diag(1, 1e-3) R^T the
offsets (1, 1), (5, 4), (6, 5), w = 7.8 dx; at 67.5 deg (1, 2), (1, 3), (2, 5), w = 5.4 dx).
Hence the default radii of row I: from max(2h, w(M_I)) up to max(DEFAULT_MAX_RADIUS, WIDTH_FACTOR
w(M_I)) dx, growing by :data:`anisph.operators.positive.stencils.RADIUS_GROWTH`, and the
candidates beyond 2h in an ellipse along M_I's principal axis (METRIC_BLEND). Within w of the
boundary the particles alone carry no such stencil; with the problem's boundary (``boundary``,
which :func:`anisph.solve` passes) the rows also take

- boundary points: where a ray of the stencil leaves the box through its Dirichlet part, the exit
  point y with the data p_D(y) (Shortley-Weller): s_y (p_D(y) - p_I) goes to the diagonal and to
  the right-hand side (:attr:`anisph.operators.base.Assembly.boundary_rhs`);
- flux columns next to Neumann particles: each one's no-flow (or flux) condition enters the
  moments through a free multiplier lambda_B (:mod:`anisph.operators.positive`), lambda_B q_B to
  the right-hand side;

which keeps such rows positive and consistent to first order. The error constant pays for the
width: the truncation error of a positive second-order stencil is (1/12) sum_k rho_k |e_k|^4 dx^2
d^4 p / d e_k^4, so its constant grows like w^2 against a compact stencil.

Robustness (a stencil may not exist within R):

1. the LP with third moments at the radii of the row
   (:func:`anisph.operators.positive.stencils.radii`);
2. rows infeasible at every radius, and rows next to the boundary infeasible at a radius that
   reaches it (they try this set at that radius first): the LP without third moments (with the
   flux columns) at the same radii (listed in ``info["mfdm"]["third_moment_dropped"]``:
   consistent to first order);
3. still infeasible: non-negative least squares on the first and second moments at the largest
   radius (``scipy.optimize.nnls``, consistency relaxed), listed in ``info["mfdm"]["fallback"]``
   and warned with :class:`anisph.core.exceptions.AnisphWarning` — never silent.

The LPs are solved in scaled units (e_J = d_J / dx, s^_J = s_J dx^2 / mu_I, mu_I = tr M_I / d)
by :func:`anisph.operators.positive.stencils.positive_stencils`, which verifies every solution,
shares one LP among equal neighbourhoods and spreads the rest over workers.

Particles that are not unknowns (boundary particles; with ``boundary``, also interior Dirichlet
particles) get zero rows: the problem replaces them by its boundary rows. The scheme's Neumann rows
are the positive ones (``DEFAULT_NEUMANN_ROWS``, :func:`anisph.system.neumann.positive_rows`:
the PDE at the Neumann particle with the condition folded in by flux columns where feasible), so
that the whole system stays an M-matrix.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import time
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ..core.exceptions import AnisphWarning
from ..core.progress import Reporter
from ..core.sph import Geometry
from ..core.tensors import TensorField
from .base import Assembly, Capabilities, Part, Reach, Scheme, check_bool, check_choice
from .positive import (
    BACKENDS,
    BoxBoundary,
    default_max_radius,
    default_processes,
    moment_indices,
    positive_stencils,
    selling,
    stencil_width,
)

METRIC_BLEND = 0.1
"""theta of the candidate ellipse beyond 2h: |d| < R and d^T P^-1 d < R^2 with P = M^ / lambda_max
+ theta I, i.e. semi-axes R along M's principal axis and R sqrt(lambda_k / lambda_max + theta)
across."""

COST_POWER = 3.0
"""q of the LP cost sum_J |e_J|^q s_J (Seibold's |d|^3)."""


def moment_rhs(
    mhat: NDArray[np.float64], bhat: NDArray[np.float64], index: list[tuple[int, ...]]
) -> NDArray[np.float64]:
    """(K, m) right-hand sides of the moment constraints ``index``: b^ for first moments, 2 M^ for
    second, 0 for third (scaled tensors M^ (K, d, d) and divergences b^ (K, d))."""
    out = np.zeros((mhat.shape[0], len(index)))
    for k, t in enumerate(index):
        if len(t) == 1:
            out[:, k] = bhat[:, t[0]]
        elif len(t) == 2:
            out[:, k] = 2.0 * mhat[:, t[0], t[1]]
    return out


def _metric(mhat: NDArray[np.float64]) -> NDArray[np.float64]:
    """G = P^-1, P = M^ / lambda_max + theta I, (K, d, d)."""
    lam, vec = np.linalg.eigh(mhat)
    p = lam / lam[:, -1:] + METRIC_BLEND
    return np.einsum("kab,kb,kcb->kac", vec, 1.0 / p, vec)


@dataclass(frozen=True)
class MfdmOptions:
    """The options of mfdm's positive stencils.

    Attributes
    ----------
    max_radius : largest candidate radius **in units of dx** for every row (at least 2h / dx,
        checked on assembly); None (default): per row max(DEFAULT_MAX_RADIUS, WIDTH_FACTOR w(M_I))
    third_moments : impose sum_J s_J d_J (x) d_J (x) d_J = 0 where feasible (default; order 2
        for rotated tensors)
    processes : workers for the LPs (threads for the compiled simplex, forked processes
        otherwise); None (default): the CPUs available. The result does not depend on it.
    cache : solve one LP per distinct quantised neighbourhood and right-hand side (default)
    backend : "auto", "simplex", "highs" or "linprog"
        "simplex": the compiled batch simplex (:mod:`anisph.operators.simplex`); "highs": the
        HiGHS binding directly (SciPy's bundled one or highspy); "linprog":
        ``scipy.optimize.linprog(method="highs")``; "auto": the simplex with the compiled
        kernels, else the first available (benchmarks/bench_mfdm.py).
    metric : candidates beyond 2h in the ellipse of M_I (default) instead of the disc
    """

    max_radius: float | None = None
    third_moments: bool = True
    processes: int | None = None
    cache: bool = True
    backend: str = "auto"
    metric: bool = True

    def __post_init__(self) -> None:
        for name in ("third_moments", "cache", "metric"):
            check_bool(name, getattr(self, name))
        check_choice("backend", self.backend, BACKENDS)
        processes = self.processes
        if processes is not None and (
            isinstance(processes, bool)
            or not isinstance(processes, (int, np.integer))
            or processes < 1
        ):
            raise ValueError(f"processes must be a positive integer, got {processes!r}")
        if (
            processes is not None
            and processes > 1
            and self.backend in ("highs", "linprog")
            and "fork" not in multiprocessing.get_all_start_methods()
        ):
            raise ValueError(
                f"processes > 1 with backend={self.backend!r} needs the 'fork' start method, not "
                "available on this platform"
            )
        if self.max_radius is not None:
            radius = float(self.max_radius)
            if not np.isfinite(radius):
                raise ValueError(
                    f"max_radius (in units of dx) must be finite, got {self.max_radius}"
                )
            object.__setattr__(self, "max_radius", radius)


class Mfdm(Scheme):
    """MFDM positive stencils: (L p)_I = sum_J s_J (p_J - p_I), s >= 0 from Seibold's LP
    (module docstring); options :class:`MfdmOptions`.

    With the problem's box boundary (``boundary``), boundary points and flux columns for the
    rows next to it (their data terms in :attr:`Assembly.boundary_rhs`), rows only for its
    ``unknown`` particles. Off-diagonals s_J >= 0, diagonal -sum_J s_J (boundary points included);
    zero rows for the particles that are not unknowns (the problem replaces them). Its Neumann
    rows are positive stencils too (an M-matrix system).

    Diagnostics ``mfdm``: radii (dx, tried), radius_counts {radius in dx: particles},
    third_moment_dropped, fallback (particle indices), fallback_residual, max_residual,
    stencils, lps (LPs solved), lp_failures (LPs that failed for another reason than
    infeasibility, or whose solution missed the tolerance; such a particle moves on like an
    infeasible one), cache_hits, cache_hit_rate, seconds, stencils_per_second, backend,
    processes, nnz_per_row, width (w(M) in dx, largest), boundary_point_rows, flux_rows (rows
    using boundary points / flux columns).
    """

    name = "mfdm"
    Options = MfdmOptions
    # With pair fluxes read from the matrix, boundary points would put part of them in the data.
    capabilities = Capabilities(
        default_neumann_rows="positive",
        boundary_points=True,
        positive_stencils=True,
        index_lists=(("mfdm", "fallback"), ("mfdm", "third_moment_dropped")),
    )

    def assemble(
        self,
        geometry: Geometry,
        mobility: TensorField,
        options: MfdmOptions,
        *,
        boundary: BoxBoundary | None = None,
        progress: Reporter | None = None,
        matrix_only: bool = False,
    ) -> Assembly:
        return _stencils(geometry, mobility, options, boundary, progress)

    def reach(self, options: MfdmOptions, reach: Reach) -> float:
        """The largest candidate radius."""
        radius = self.candidate_radius(options)
        return max(reach.positive_radius if radius is None else radius, reach.pairs)

    def candidate_radius(self, options: MfdmOptions) -> float | None:
        return options.max_radius

    def for_part(self, options: MfdmOptions, part: Part) -> MfdmOptions:
        """One LP worker: forked workers inside each part's process would oversubscribe."""
        return dataclasses.replace(options, processes=1)


SCHEME = Mfdm()


def _stencils(
    geometry: Geometry,
    mobility: TensorField,
    options: MfdmOptions,
    boundary: BoxBoundary | None,
    progress: Reporter | None,
) -> Assembly:
    """The stencils of :class:`Mfdm` (its docstring)."""
    t0 = time.perf_counter()
    if not isinstance(geometry, Geometry):
        raise TypeError(f"geometry must be a Geometry, got {type(geometry).__name__}")
    if not isinstance(mobility, TensorField):
        raise TypeError(f"mobility must be a TensorField, got {type(mobility).__name__}")
    if boundary is not None and not isinstance(boundary, BoxBoundary):
        raise TypeError(f"boundary must be a BoxBoundary, got {type(boundary).__name__}")
    max_radius, third_moments, backend = options.max_radius, options.third_moments, options.backend
    cache, metric = options.cache, options.metric
    processes = default_processes() if options.processes is None else options.processes

    cloud = geometry.cloud
    dx = cloud.spacing
    dim = cloud.dim
    n = cloud.n
    first = geometry.pairs.radius / dx
    if max_radius is not None:
        if max_radius < first * (1 - 1e-12):
            raise ValueError(
                "max_radius (in units of dx) must be finite and at least the pair radius 2h / dx "
                f"= {first:.6g}, got {max_radius}"
            )
    if boundary is not None and boundary.lower.size != dim:
        raise ValueError(f"boundary is {boundary.lower.size}D, the cloud {dim}D")

    tensors = mobility.evaluate(cloud.points)
    mu = np.trace(tensors, axis1=1, axis2=2) / dim
    mhat = tensors / mu[:, None, None]
    if mobility.is_constant:
        bhat = np.zeros((n, dim))
    else:
        bhat = geometry.tensor_divergence(np.ascontiguousarray(tensors)) * (dx / mu[:, None])

    rows_mask = cloud.interior.copy()
    if boundary is not None and boundary.unknown is not None:
        rows_mask &= boundary.unknown
    inner = np.flatnonzero(rows_mask).astype(np.int64)
    # One tensor stands for all where the field is constant (reduction and metric once).
    shared = mhat[inner[:1]] if mobility.is_constant and inner.size else mhat[inner]
    width = stencil_width(shared) if inner.size else np.zeros(0)
    start = np.maximum(first, width * (1 + 1e-6))
    if max_radius is None:
        cap = np.maximum(default_max_radius(shared), start) if inner.size else start
    else:
        cap = np.full(len(width), max_radius)
    if len(shared) == 1:
        start, cap = np.full(len(inner), start[0]), np.full(len(inner), cap[0])
    rays = selling(shared)[1].astype(np.float64) if boundary is not None and inner.size else None

    orders = [(1, 2, 3), (1, 2)] if third_moments else [(1, 2)]
    constraints = []
    for order in orders:
        index = moment_indices(dim, order)
        constraints.append((index, moment_rhs(mhat[inner], bhat[inner], index), 3 not in order))
    found = positive_stencils(
        geometry,
        inner,
        constraints,
        cap,
        cost_power=COST_POWER,
        backend=backend,
        processes=processes,
        cache=cache,
        progress=progress,
        label="mfdm",
        first_radius=start,
        metric=_metric(shared) if metric and inner.size else None,
        boundary=boundary,
        rays=rays,
        tensors=shared if inner.size else None,
        relax_within=None if boundary is None else boundary.distance(cloud.points[inner]) / dx,
    )
    fallback = found.fallback
    if fallback.size:
        hint = (
            "a larger max_radius may help"
            if boundary is not None and boundary.dirichlet is not None
            else "a larger max_radius, or solving through anisph.solve with the Dirichlet data "
            "as a callable (boundary points), may help"
        )
        warnings.warn(
            f"mfdm: {fallback.size} particle(s) have no positive consistent stencil within their "
            f"largest radius (up to {float(cap.max()):.4g} dx); they use non-negative "
            "least-squares stencils (consistency relaxed, largest relative moment residual "
            f"{found.fallback_residual:.3g}); first: particle {int(fallback[0])} at "
            f"{cloud.points[fallback[0]].tolist()}. Indices in info['mfdm']['fallback']; {hint}.",
            AnisphWarning,
            stacklevel=3,
        )
    dropped = inner[found.constraint_set == 1] if third_moments else inner[:0]

    scale = mu / dx**2
    rows, cols = found.rows, found.cols
    w = found.weights * scale[rows]
    keep = w > 0
    rows, cols, w = rows[keep], cols[keep], w[keep]
    w_points = found.boundary_weights * scale[found.boundary_rows]
    diag = -np.bincount(rows, weights=w, minlength=n) - np.bincount(
        found.boundary_rows, weights=w_points, minlength=n
    )
    matrix = sp.csr_matrix(
        (
            np.concatenate([w, diag[inner]]),
            (np.concatenate([rows, inner]), np.concatenate([cols, inner])),
        ),
        shape=(n, n),
    )
    matrix.sort_indices()

    boundary_rhs = None
    if boundary is not None:
        data = w_points * boundary.dirichlet_at(found.boundary_points)
        # lambda = lambda^ / dx in physical units (the moments are scaled by mu / dx).
        flux = (
            found.flux_weights / dx * boundary.neumann_values[found.flux_cols]
            if found.flux_rows.size
            else np.zeros(0)
        )
        boundary_rhs = np.bincount(found.boundary_rows, weights=data, minlength=n) + np.bincount(
            found.flux_rows, weights=flux, minlength=n
        )
    seconds = time.perf_counter() - t0
    stencils = int(inner.size)
    report = {
        "radii": found.radii,
        "radius_unit": "dx",
        "radius_counts": found.radius_counts,
        "width": float(width.max()) if width.size else 0.0,
        "third_moments": bool(third_moments),
        "third_moment_dropped": sorted(int(i) for i in dropped),
        "fallback": [int(i) for i in fallback],
        "fallback_residual": found.fallback_residual,
        "max_residual": found.max_residual,
        "stencils": stencils,
        "boundary_point_rows": int(np.unique(found.boundary_rows).size),
        "flux_rows": int(np.unique(found.flux_rows).size),
        "lps": found.lps,
        "lp_failures": found.lp_failures,
        "cache_hits": found.cache_hits,
        "cache_hit_rate": found.cache_hits / (found.lps + found.cache_hits)
        if found.lps + found.cache_hits
        else 0.0,
        "seconds": seconds,
        "stencils_per_second": stencils / seconds if seconds > 0 else float("inf"),
        "backend": found.backend,
        "processes": int(processes),
        "nnz_per_row": float(len(w)) / stencils if stencils else 0.0,
    }
    return Assembly(matrix, {"mfdm": report}, boundary_rhs=boundary_rhs)
