"""Positive stencils of many rows (theory §5.5): the driver of the linear programs.

For a particle I with candidate neighbours J (offsets d_J = r_J - r_I, scaled e_J = d_J / dx) and
a set of moment constraints (monomials phi_r of the offsets with right-hand sides c_r,
:mod:`~anisph.operators.positive.moments`), the linear program

    minimise sum_J |e_J|^q s_J   s.t.   s_J >= 0,   sum_J s_J phi_r(e_J) = c_r  for every r

gives a stencil (S p)_I = sum_J s_J (p_J - p_I) whose off-diagonals are >= 0: its negative is a
Z-matrix row with zero row sum. :func:`positive_stencils` tries a list of constraint sets (the
strictest first) at growing candidate radii, per row (:func:`radii`: R_0, R_0 g, ... up to the
row's largest radius), and rows that stay infeasible get the non-negative least-squares fit of the
last set at the largest radius (``scipy.optimize.nnls``, flagged: consistency relaxed). MFDM
(:mod:`anisph.operators.mfdm`) imposes first, second and third moments (first and second next to
the boundary); positive Neumann rows (:mod:`anisph.system.neumann`) first and second moments with
flux columns (balance rows), else the first moments only.

Each step (a constraint set at a radius per row) gathers the candidates
(:mod:`~anisph.operators.positive.candidates`, with the boundary points and flux columns of
:mod:`~anisph.operators.positive.boundary`) and solves its LPs as one batch
(:mod:`~anisph.operators.positive.batches`, the solvers of
:mod:`~anisph.operators.positive.backends`).
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from ...core.progress import Reporter, reporter
from ...core.sph import Geometry
from .backends import _FAILED, _SOLVED, _resolve_backend
from .batches import _solve_stage, _StageResult
from .boundary import BoxBoundary, _with_boundary
from .candidates import (
    _FLUX_PLUS,
    _PARTICLE,
    _POINT,
    _Candidates,
    _in_metric,
    _pair_candidates,
    _tree_candidates,
)

RADIUS_GROWTH = 1.25
"""Factor between successive candidate radii (the last one is capped at the largest radius)."""

NEAR_RADIUS = 2.0
"""With a metric (:func:`positive_stencils`), particles closer than this (in dx) stay candidates
whatever the metric says."""


def radii(first: float, max_radius: float) -> list[float]:
    """Candidate radii first, first g, first g^2, ..., capped at and ending with ``max_radius``
    (g = :data:`RADIUS_GROWTH`)."""
    out = [first]
    while out[-1] < max_radius * (1 - 1e-12):
        out.append(min(out[-1] * RADIUS_GROWTH, max_radius))
    return out


def default_processes() -> int:
    """The CPUs this process may run on (1 where the fork start method is missing: no pool then)."""
    if "fork" not in multiprocessing.get_all_start_methods():
        return 1
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


@dataclass(frozen=True, eq=False)
class Stencils:
    """Positive stencils of some particles, as entries (row, col, scaled weight s_J).

    Attributes
    ----------
    rows, cols : (E,) int arrays
        The particle I of each entry and its neighbour J.
    weights : (E,) float array
        s_J > 0 in the units of the constraints (offsets scaled by 1/dx); the caller rescales.
    constraint_set : (K,) int array
        For each particle of the call (in its order), the index of the constraint set that its
        stencil meets, or -1 for a non-negative least-squares fallback.
    radius : (K,) float array
        The candidate radius (dx) at which each particle's stencil was found (the largest for a
        fallback).
    radius_counts : dict
        {radius in dx: particles solved at that radius} over every constraint set.
    fallback : (F,) int array
        Particles without a feasible stencil (NNLS fits; consistency relaxed).
    fallback_residual, max_residual : float
        Largest relative moment residual of the fallback rows and of the LP rows.
    lps, cache_hits, lp_failures : int
        LPs solved, rows that took a cached stencil, LPs that failed for another reason than
        infeasibility or missed the residual tolerance.
    radii : list of float
        The candidate radii tried, in dx.
    backend : str
        The LP solver that ran ("simplex", "highs" or "linprog").
    boundary_rows, boundary_points, boundary_weights : (Eb,), (Eb, d), (Eb,) arrays
        Boundary-point entries: particle I, the point y, s_y (scaled like ``weights``).
    flux_rows, flux_cols, flux_weights : (Ef,) arrays
        Flux-column entries: particle I, Neumann particle B and the multiplier lambda^_B =
        lambda_B dx (signed; scaled like the right-hand side).
    """

    rows: NDArray[np.int64]
    cols: NDArray[np.int64]
    weights: NDArray[np.float64]
    constraint_set: NDArray[np.int64]
    radius: NDArray[np.float64]
    radius_counts: dict[float, int]
    fallback: NDArray[np.int64]
    fallback_residual: float
    max_residual: float
    lps: int
    cache_hits: int
    lp_failures: int
    radii: list[float]
    backend: str
    boundary_rows: NDArray[np.int64]
    boundary_points: NDArray[np.float64]
    boundary_weights: NDArray[np.float64]
    flux_rows: NDArray[np.int64]
    flux_cols: NDArray[np.int64]
    flux_weights: NDArray[np.float64]


def _per_particle(value: float | ArrayLike, k: int, name: str) -> NDArray[np.float64]:
    out = np.asarray(value, dtype=np.float64)
    if out.ndim == 0:
        out = np.full(k, float(out))
    if out.shape != (k,) or not (np.isfinite(out).all() and (out > 0).all()):
        raise ValueError(f"{name} must be a positive number or {k} of them, got shape {out.shape}")
    return out


def _stack(a: ArrayLike | None, dim: int) -> NDArray[np.float64] | None:
    """(d, d) or (K, d, d) as (1 or K, d, d)."""
    return None if a is None else np.asarray(a, dtype=np.float64).reshape(-1, dim, dim)


def _per_row(a: NDArray[Any] | None, rows: NDArray[np.int64]) -> NDArray[Any] | None:
    """Rows ``rows`` of a per-particle array, or the array itself when it is shared (length 1)."""
    if a is None or len(a) == 1:
        return a
    return a[rows]


def positive_stencils(
    geometry: Geometry,
    particles: NDArray[np.int64],
    constraints: Sequence[tuple[Any, ...]],
    max_radius: float | ArrayLike,
    *,
    cost_power: float,
    backend: str = "auto",
    processes: int = 1,
    cache: bool = True,
    progress: Reporter | None = None,
    label: str = "stencils",
    first_radius: float | ArrayLike | None = None,
    metric: NDArray[np.float64] | None = None,
    boundary: BoxBoundary | None = None,
    rays: NDArray[np.float64] | None = None,
    tensors: NDArray[np.float64] | None = None,
    relax_within: float | ArrayLike | None = None,
) -> Stencils:
    """Positive stencils of ``particles`` meeting the first feasible constraint set at the smallest
    feasible radius of each particle.

    Parameters
    ----------
    geometry : Geometry
        Cloud, spacing dx and the pairs (their radius 2h is the default first candidate radius).
    particles : (K,) int array
    constraints : sequence of (monomials, rhs) or (monomials, rhs, relaxed)
        Constraint sets, strictest first: the monomials of
        :func:`~anisph.operators.positive.moments.moment_indices` and their right-hand sides
        (K, m), one row per particle; ``relaxed`` (default False) admits the flux columns of a
        ``boundary`` (first and second moments only). Every set is tried at every radius of a
        particle before the next set.
    max_radius : float or (K,) floats
        Largest candidate radius of each particle, in units of dx.
    cost_power : float
        q in the LP cost sum_J |e_J|^q s_J.
    backend, processes, cache
        The LP solver ("auto": the compiled simplex, or HiGHS without the compiled kernels;
        "simplex", "highs", "linprog"), workers, and the stencil cache.
    progress : Reporter, optional
        One task per constraint set and radius step (its LPs), one line at the end.
    label : str
        What the stencils are, in the progress.
    first_radius : float or (K,) floats, optional
        First candidate radius of each particle in dx (default the pair radius 2h / dx); the
        radii of a particle are :func:`radii` (first, max).
    metric : (d, d) or (K, d, d) array, optional
        Beyond the pair radius, candidates J of particle I with d_J^T G_I d_J < R_I^2 only
        (particles closer than NEAR_RADIUS dx always): the disc of radius R_I cut by an
        ellipse.
    boundary : BoxBoundary, optional
        The box and its conditions: boundary points on its Dirichlet part, flux columns of its
        Neumann particles (relaxed sets).
    rays : (r, d) or (K, r, d) array, optional
        Offsets in dx (the lattice reduction of M_I) along which boundary points are also sought.
    tensors : (d, d) or (K, d, d) array, optional
        The scaled tensors M^_I of the right-hand sides (needed for flux columns: c^ = M^_I n_B).
    relax_within : float or (K,) floats, optional
        Distance of each particle to the boundary, in dx: a row that fails a set at a radius
        beyond it tries the next set at that radius before a larger one (next to the boundary a
        less strict stencil at a small radius beats a strict one at a large radius).
    """
    say = reporter(progress)
    backend = _resolve_backend(backend)
    cloud = geometry.cloud
    dx = cloud.spacing
    dim = cloud.dim
    pair_radius = geometry.pairs.radius / dx
    particles = np.asarray(particles, dtype=np.int64)
    k_all = len(particles)
    cap = _per_particle(max_radius, k_all, "max_radius")
    first = _per_particle(
        pair_radius if first_radius is None else first_radius, k_all, "first_radius"
    )
    first = np.minimum(first, cap)
    sets = [(c[0], np.asarray(c[1]), bool(c[2]) if len(c) > 2 else False) for c in constraints]
    metric_k = _stack(metric, dim)
    tensors_k = _stack(tensors, dim)
    rays_k = (
        None
        if rays is None
        else np.asarray(rays, dtype=np.float64).reshape(-1, *np.shape(rays)[-2:])
    )
    solved_by = np.full(k_all, -1, dtype=np.int64)
    found_radius = cap.copy()
    tree: cKDTree | None = None
    entries: list[tuple[NDArray[np.int64], _Candidates, _StageResult]] = []
    radius_counts: dict[float, int] = {}
    tried: set[float] = set()
    max_res = 0.0
    lps = hits = failures = 0

    stretched: tuple[cKDTree, NDArray[np.float64]] | None = None

    def candidates(local: NDArray[np.int64], radius: NDArray[np.float64], relaxed: bool):
        nonlocal tree, stretched
        rows = particles[local]
        if np.all(np.abs(radius - pair_radius) <= 1e-12 * pair_radius):
            cands = _pair_candidates(geometry, rows)
            if metric_k is not None:
                cands = _in_metric(
                    cands, _per_row(metric_k, local), pair_radius * dx, NEAR_RADIUS * dx
                )
        else:
            if tree is None:
                tree = cKDTree(cloud.points)
            g = None
            if metric_k is not None:
                g = _per_row(metric_k, local)
            if metric_k is not None and len(metric_k) == 1 and stretched is None:
                lam, vec = np.linalg.eigh(metric_k[0])
                image = cloud.points @ (vec * np.sqrt(lam)) @ vec.T
                stretched = (cKDTree(image), image)
            cands = _tree_candidates(
                tree,
                cloud.points,
                rows,
                radius * dx,
                g,
                NEAR_RADIUS * dx,
                dx,
                stretched if g is not None and len(g) == 1 else None,
            )
        if boundary is not None:
            cands = _with_boundary(
                cands,
                cloud.points,
                boundary,
                radius * dx,
                None if rays_k is None else _per_row(rays_k, local) * dx,
                _per_row(tensors_k, local) if relaxed else None,
                dx,
            )
        return cands

    def attempt(
        k: int, pending: NDArray[np.int64], radius: NDArray[np.float64]
    ) -> NDArray[np.bool_]:
        """Constraint set k for the rows ``pending`` at their ``radius``: record, return solved."""
        nonlocal lps, hits, failures, max_res
        index, rhs, relaxed = sets[k]
        cands = candidates(pending, radius, relaxed)
        low, high = float(radius.min()), float(radius.max())
        span = f"{low:.3g} dx" if high - low <= 1e-9 * high else f"{low:.3g}-{high:.3g} dx"
        with say.task(
            f"{label}: constraint set {k + 1} of {len(sets)}, radius {span}",
            total=len(pending),
            unit="LP",
        ) as task:
            res = _solve_stage(
                cands,
                np.arange(len(pending)),
                dx,
                rhs[pending],
                index,
                "lp",
                backend,
                processes,
                cache,
                cost_power,
                task.advance,
            )
        lps += res.lps
        hits += res.hits
        failures += int((res.status == _FAILED).sum())
        tried.update(np.round(radius, 9).tolist())
        done = res.status == _SOLVED
        entries.append((pending, cands, res))
        if done.any():
            for value, count in zip(*np.unique(np.round(radius[done], 9), return_counts=True)):
                radius_counts[float(value)] = radius_counts.get(float(value), 0) + int(count)
            max_res = max(max_res, float(res.residual[done].max()))
            solved_by[pending[done]] = k
            found_radius[pending[done]] = radius[done]
        return done

    near = None if relax_within is None else _per_particle(relax_within, k_all, "relax_within")
    for k in range(len(sets)):
        pending = np.flatnonzero(solved_by < 0)
        level = 0
        previous = np.zeros(k_all)
        while pending.size:
            radius = np.minimum(first[pending] * RADIUS_GROWTH**level, cap[pending])
            if level:
                grown = radius > previous[pending] * (1 + 1e-12)
                pending, radius = pending[grown], radius[grown]
                if pending.size == 0:
                    break
            previous[pending] = radius
            done = attempt(k, pending, radius)
            pending, radius = pending[~done], radius[~done]
            if near is not None and k + 1 < len(sets):
                # Rows whose candidates reach the boundary take the next set at this radius.
                early = np.flatnonzero(near[pending] < radius)
                if early.size:
                    solved = attempt(k + 1, pending[early], radius[early])
                    keep = np.ones(len(pending), dtype=bool)
                    keep[early[solved]] = False
                    pending = pending[keep]
            level += 1

    fallback = np.flatnonzero(solved_by < 0)
    fallback_res = 0.0
    if fallback.size:
        index, rhs, relaxed = sets[-1]
        cands = candidates(fallback, cap[fallback], relaxed)
        res = _solve_stage(
            cands,
            np.arange(len(fallback)),
            dx,
            rhs[fallback],
            index,
            "nnls",
            backend,
            1,
            cache,
            cost_power,
        )
        lps += res.lps
        hits += res.hits
        entries.append((fallback, cands, res))
        fallback_res = float(np.max(res.residual))
    say(
        f"{label}: {k_all} stencils, {lps} LPs, {hits} cached, {fallback.size} fallback"
        + (f" ({backend})" if backend != "simplex" else "")
    )
    return _gather(
        entries,
        cloud.points,
        particles,
        dim,
        solved_by,
        found_radius,
        radius_counts,
        particles[fallback],
        fallback_res,
        max_res,
        lps,
        hits,
        failures,
        sorted(tried) or [float(first.min())],
        backend,
    )


def _gather(
    entries: list[tuple[NDArray[np.int64], _Candidates, _StageResult]],
    points: NDArray[np.float64],
    particles: NDArray[np.int64],
    dim: int,
    solved_by: NDArray[np.int64],
    found_radius: NDArray[np.float64],
    radius_counts: dict[float, int],
    fallback: NDArray[np.int64],
    fallback_res: float,
    max_res: float,
    lps: int,
    hits: int,
    failures: int,
    tried: list[float],
    backend: str,
) -> Stencils:
    """The :class:`Stencils` of the accepted entries of every stage."""
    rows_l, cols_l, w_l = [], [], []
    b_rows, b_pts, b_w = [], [], []
    f_rows, f_cols, f_w = [], [], []
    for pending, cands, res in entries:
        owner = pending[res.entry_row]
        pos = res.entry_pos
        kind = np.zeros(len(pos), dtype=np.int8) if cands.kind is None else cands.kind[pos]
        part = kind == _PARTICLE
        rows_l.append(particles[owner[part]])
        cols_l.append(np.asarray(cands.cols[pos[part]], dtype=np.int64))
        w_l.append(res.entry_w[part])
        if cands.kind is None:
            continue
        base = points[particles[owner]] + cands.x[pos]
        point = kind == _POINT
        b_rows.append(particles[owner[point]])
        b_pts.append(base[point])
        b_w.append(res.entry_w[point])
        flux = kind >= _FLUX_PLUS
        f_rows.append(particles[owner[flux]])
        f_cols.append(np.asarray(cands.cols[pos[flux]], dtype=np.int64))
        f_w.append(np.where(kind[flux] == _FLUX_PLUS, 1.0, -1.0) * res.entry_w[flux])

    def cat(parts, shape=(0,), dtype=np.float64):
        return np.concatenate(parts) if parts else np.zeros(shape, dtype=dtype)

    return Stencils(
        rows=cat(rows_l, dtype=np.int64),
        cols=cat(cols_l, dtype=np.int64),
        weights=cat(w_l),
        constraint_set=solved_by,
        radius=found_radius,
        radius_counts=radius_counts,
        fallback=fallback,
        fallback_residual=fallback_res,
        max_residual=max_res,
        lps=lps,
        cache_hits=hits,
        lp_failures=failures,
        radii=[float(r) for r in tried],
        backend=backend,
        boundary_rows=cat(b_rows, dtype=np.int64),
        boundary_points=cat(b_pts, (0, dim)),
        boundary_weights=cat(b_w),
        flux_rows=cat(f_rows, dtype=np.int64),
        flux_cols=cat(f_cols, dtype=np.int64),
        flux_weights=cat(f_w),
    )
