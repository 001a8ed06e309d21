"""Two-point transmissibilities fitted to be exact across located jumps: conservative, monotone,
and exact for the pressures of a medium with a planar jump (theory §12.5).

A two-point flux T_IJ (p_I - p_J) through a face that a jump cuts obliquely cannot be exact: the
normal part of the flux needs the series mean along the pair, the tangential part the mean over
the face. A row needs less. For every pressure that is linear on each side of a planar jump,
continuous, with a continuous normal flux across it (g = 0 there), the row of particle I,
sum_J T_IJ (p_J - p_I), must vanish. On I's side p = p_I + g . (r - r_I); across a jump that the
segment r_IJ crosses at the fraction s, with unit normal nu, the gradient is
g + nu nu^T (M_I - M_J) g / (nu^T M_J nu), so that

    p_J - p_I = w_IJ . g,   w_IJ = r_IJ + (1 - s) (r_IJ . nu) (M_I - M_J) nu / (nu^T M_J nu)

(the effective displacement; w_IJ = r_IJ along a pair without a jump), and the row is exact iff

    sum_J T_IJ w_IJ = 0                                                    (d equations).

The series transmissibilities T0 of the cells do not satisfy it next to an oblique jump. The fit
changes the transmissibilities of the pairs there as little as it can (least squares in
(T_P - T0_P) / T0_P), subject to these equations at every particle with a located jump, and at
its neighbours to their moment sum_J T_IJ r_IJ unchanged, with T_P >= FLOOR T0_P > 0 and one T_P
per pair. So the fluxes stay antisymmetric (conservative to round-off) and -L an M-matrix, as
before. Rows that the equations cannot make exact (with the floor) keep T0 (:func:`solve_fit`).

The jump of a pair is the one its series integral located by bisection (a mobility that is a
function of position). Its normal is that of the plane fitted (least squares) to the jump points
within REACH spacings of its own, of the pairs that join the same two materials; trusted where
those points span a plane (SPREAD spacings) and lie on it (PLANAR). A particle next to a jump
that the fit cannot describe (two jumps along one pair, an untrusted normal, a patch of the box
face in its cell) keeps its series transmissibilities, and so do its pairs: first order there, as
without the fit. Its particle flux is u_I = -M_I g_I, g_I the weighted least-squares solution of
p_J - p_I = w_IJ . g over I's pairs (weights 1 / |w_IJ|^2): exact for the same pressures.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ..core.assembly import listed_gradient_matrix

REACH = 2.0
"""The jump points within this many spacings of a pair's own (of pairs that join the same two
materials) give its normal."""

PLANAR = 0.1
"""Largest rms distance, in spacings, of the jump points from their fitted plane for its normal to
be trusted (a curved jump of radius R: about 0.25 spacing^2 / R)."""

SPREAD = 0.25
"""Least rms spread, in spacings, of the jump points along each direction of the fitted plane."""

SAME_MATERIAL = 0.1
"""Two pairs join the same two materials when their ends' tensors agree to this fraction
(Frobenius norm), in the same or the swapped order."""

FLOOR = 1e-3
"""The fit keeps every transmissibility at least this fraction of its series value: a row whose
pairs all vanished would have no diagonal. At high contrasts exactness can need pairs cut to
almost nothing (benchmarks/README.md, "the jump fit")."""

NEWTON = 60
"""Most semismooth Newton steps of the least-norm solve (:func:`_least_norm`)."""

TIKHONOV = 1e-10
"""Shift of C_F C_F^T in the Newton steps, relative to its largest diagonal (at least 1): rows
whose pairs all sit at the floor leave it singular; the next steps correct the shift's error."""

REFINED = 1e-15
"""The Newton steps stop when the equations' residual is this fraction of their right-hand
side."""

DROPS = 8
"""Rounds that drop the rows left inexact from the fit (their pairs keep T0) and fit the rest."""

DROP = 0.25
"""A round drops the rows whose residual exceeds this fraction of the largest: the least-norm
solve spreads a residual from the rows that cause it to their neighbours."""

EXACT = 1e-9
"""A row's residual, relative to sum_J T0_IJ |w_IJ|, below which the fit made it exact."""


@dataclass(frozen=True)
class Faces:
    """The two-point faces the fit changes: pairs ``a``-``b`` with their series
    transmissibilities and the jumps their series integrals located.

    Attributes
    ----------
    a, b : (P,) the pairs
    t0 : (P,) their series transmissibilities
    cut : (P,) where along r_ab the pair's jump lies (fraction from a), NaN without one
    several : (P,) pairs with more than one jump
    """

    a: NDArray[np.int64]
    b: NDArray[np.int64]
    t0: NDArray[np.float64]
    cut: NDArray[np.float64]
    several: NDArray[np.bool_]


@dataclass(frozen=True)
class FitProblem:
    """The least-change problem of the fit, by global particle numbers (:mod:`anisph.parallel`
    gathers the ranks' parts of it).

    Attributes
    ----------
    keys : (P, 2) global numbers of the ends of the free pairs, the smaller first
    t0 : (P,) their series transmissibilities
    rows, cols, vals : the equations' entries: equation ``rows`` (global particle number times d
        plus the component), pair ``cols`` (an index into ``keys``), coefficient ``vals`` (a
        component of w_IJ)
    equations : (E,) the equations posed here (each once over the parts)
    rhs : (E,) their right-hand sides (the targets less the fixed pairs' terms)
    scale : (E,) sum_J T0_IJ |w_IJ| of their rows
    dim : d, the equations per row (equation number // d is the row's global number)
    """

    keys: NDArray[np.int64]
    t0: NDArray[np.float64]
    rows: NDArray[np.int64]
    cols: NDArray[np.int64]
    vals: NDArray[np.float64]
    equations: NDArray[np.int64]
    rhs: NDArray[np.float64]
    scale: NDArray[np.float64]
    dim: int


FitSolver = Callable[
    [FitProblem],
    tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64], NDArray[np.bool_]],
]
"""Solves a FitProblem (:func:`solve_fit`): T of its pairs, and of the equations of all parts
(sorted) their numbers, residuals relative to their scale, and whether each was kept."""


@dataclass(frozen=True)
class Fit:
    """The outcome of :func:`fit` on a cloud.

    Attributes
    ----------
    t : (P,) the transmissibilities of the pairs (the series ones where not fitted)
    flux : (N d, N) or None, the particle-flux rows of the ``fitted`` particles (zero elsewhere)
    fitted : (N,) the particles whose rows the fit poses (jumps and their neighbours) and the
        boundary particles with a fitted pair
    report : numbers for ``info["voronoi"]["jump_fit"]``
    """

    t: NDArray[np.float64]
    flux: sp.csr_matrix | None
    fitted: NDArray[np.bool_]
    report: dict[str, float | int]


def solve_fit(
    problem: FitProblem,
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64], NDArray[np.bool_]]:
    """The fit's least change: T_P = T0_P (1 + x_P) with x of least norm subject to
    sum_P a_EP T_P = rhs_E at every equation kept and x_P >= FLOOR - 1.

    x = max(FLOOR - 1, C^T y) with C x = r (C the equations scaled by T0 / scale, r the scaled
    right-hand sides), the dual solved by semismooth Newton (:func:`_least_norm`). Rows whose
    equations stay inexact (none of their solutions has T >= FLOOR T0) are dropped (their pairs
    keep T0) and the rest solved again (DROPS rounds, the worst DROP of the residual each); a
    connected group of rows still inexact after them keeps T0 whole. Unique and continuous in the
    data (a strictly convex problem): the ranks that solve one gathered problem get the serial
    transmissibilities to round-off. The problem is put in a canonical order (pairs by their
    ends, equations by number) first.

    Returns
    -------
    (T (P,) in the order of ``problem.keys``, the equations' numbers sorted (E,), their
    |residual| / scale (E,), whether each is kept (E,))
    """
    n_var, n_eq = len(problem.t0), len(problem.equations)
    eq_order = np.argsort(problem.equations, kind="stable")
    equations = problem.equations[eq_order]
    if n_eq == 0 or n_var == 0:
        residual = (np.abs(problem.rhs) / problem.scale)[eq_order]
        return problem.t0.copy(), equations, residual, residual <= EXACT
    order = np.lexsort((problem.keys[:, 1], problem.keys[:, 0]))
    rank = np.empty(n_var, dtype=np.int64)
    rank[order] = np.arange(n_var)
    keys = problem.keys[order]
    eq = np.searchsorted(equations, problem.rows)
    scale = problem.scale[eq_order]
    coeff = sp.csr_matrix(
        (problem.vals * problem.t0[problem.cols] / scale[eq], (eq, rank[problem.cols])),
        shape=(n_eq, n_var),
    )
    coeff.sum_duplicates()
    target = problem.rhs[eq_order] / scale - coeff @ np.ones(n_var)
    row_of = equations // problem.dim
    kept = np.ones(n_eq, dtype=bool)
    movable = np.ones(n_var, dtype=bool)
    x = np.zeros(n_var)
    for drop in range(DROPS + 1):
        x = _least_norm(coeff, target, kept, movable)
        residual = np.abs(coeff @ x - target)
        worst = float(residual[kept].max()) if kept.any() else 0.0
        if worst <= EXACT:
            break
        if drop == DROPS:
            # A group of rows linked by movable pairs that is still inexact keeps T0 whole.
            groups = _groups(coeff, movable)
            wrong = np.unique(groups[kept & (residual > EXACT)])
            gone = np.isin(groups, wrong) & kept
        else:
            gone = kept & (residual > max(EXACT, DROP * worst))
        dropped_rows = np.unique(row_of[gone])
        kept &= ~np.isin(row_of, dropped_rows)
        movable &= ~(np.isin(keys[:, 0], dropped_rows) | np.isin(keys[:, 1], dropped_rows))
    x = np.where(movable, x, 0.0)
    residual = np.abs(coeff @ x - target)
    t = np.empty(n_var)
    t[order] = problem.t0[order] * (1.0 + x)
    return t, equations, residual, kept


def gathered_solver(allgather: Callable[[Any], list[Any]], rank: int) -> FitSolver:
    """The fit of a whole cloud in parts: every part gathers the parts' equations (each of its
    own rows) and free pairs (by the particles' numbers in the whole cloud, so that the pieces
    join as the whole cloud numbers them), solves the one problem (:func:`solve_fit`) and takes
    its own pairs' transmissibilities.

    Parameters
    ----------
    allgather : the list of every part's value, in part order (a collective operation)
    rank : this part's number
    """

    def solve(
        problem: FitProblem,
    ) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64], NDArray[np.bool_]]:
        pieces = allgather(problem)
        keys = np.vstack([piece.keys for piece in pieces])
        unique, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
        inverse = inverse.ravel()
        starts = np.cumsum([0] + [len(piece.keys) for piece in pieces])
        merged = FitProblem(
            keys=unique,
            t0=np.concatenate([piece.t0 for piece in pieces])[first],
            rows=np.concatenate([piece.rows for piece in pieces]),
            cols=np.concatenate(
                [inverse[start + piece.cols] for start, piece in zip(starts, pieces, strict=False)]
            ),
            vals=np.concatenate([piece.vals for piece in pieces]),
            equations=np.concatenate([piece.equations for piece in pieces]),
            rhs=np.concatenate([piece.rhs for piece in pieces]),
            scale=np.concatenate([piece.scale for piece in pieces]),
            dim=problem.dim,
        )
        t, equations, residual, kept = solve_fit(merged)
        mine = inverse[starts[rank] : starts[rank] + len(problem.keys)]
        return t[mine], equations, residual, kept

    return solve


def _least_norm(
    coeff: sp.csr_matrix,
    target: NDArray[np.float64],
    kept: NDArray[np.bool_],
    movable: NDArray[np.bool_],
) -> NDArray[np.float64]:
    """x of least norm with coeff[kept] x = target[kept], x = 0 off ``movable``,
    x >= FLOOR - 1.

    The dual of min |x|^2 / 2 subject to C x = r, x >= l: x(y) = max(l, z), z = C^T y, and
    phi(y) = y . r + sum_P (x_P^2 / 2 - x_P z_P) is concave with gradient r - C x(y). Semismooth
    Newton steps (C_F C_F^T) dy = r - C x(y) over the pairs F above the floor, halved until phi
    rises, until the equations hold to REFINED (or NEWTON steps, where they admit no solution).
    """
    n_var = coeff.shape[1]
    x = np.zeros(n_var)
    if not kept.any() or not movable.any():
        return x
    floor = FLOOR - 1.0
    rows = coeff[kept][:, movable].tocsr()
    rhs = target[kept]
    size = max(float(np.linalg.norm(rhs)), 1e-300)

    def primal(y: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.maximum(floor, rows.T @ y)

    def dual(y: NDArray[np.float64]) -> float:
        z = rows.T @ y
        xy = np.maximum(floor, z)
        return float(y @ rhs + np.sum(0.5 * xy**2 - xy * z))

    y = np.zeros(rows.shape[0])
    value = dual(y)
    for _ in range(NEWTON):
        xy = primal(y)
        gradient = rhs - rows @ xy
        if np.linalg.norm(gradient) <= REFINED * size:
            break
        part = rows[:, (rows.T @ y) > floor].tocsc()
        normal = (part @ part.T).tocsc()
        shift = TIKHONOV * max(float(normal.diagonal().max(initial=0.0)), 1.0)
        step = spla.splu(normal + shift * sp.identity(normal.shape[0], format="csc")).solve(
            gradient
        )
        length = 1.0
        while length > 1e-6:
            trial = y + length * step
            trial_value = dual(trial)
            if trial_value >= value:
                break
            length *= 0.5
        if length <= 1e-6:
            break
        y, value = trial, trial_value
    x[movable] = primal(y)
    return x


def _groups(coeff: sp.csr_matrix, movable: NDArray[np.bool_]) -> NDArray[np.int64]:
    """The connected group of each equation: equations linked by a movable pair (those of one
    row share its pairs)."""
    link = abs(coeff[:, movable])
    _, label = connected_components((link @ link.T).tocsr(), directed=False)
    return np.asarray(label, dtype=np.int64)


def fit(
    points: NDArray[np.float64],
    tensors: NDArray[np.float64],
    faces: Faces,
    spacing: float,
    boundary: NDArray[np.bool_],
    dirichlet: NDArray[np.bool_],
    excluded: NDArray[np.bool_],
    ids: NDArray[np.int64] | None = None,
    owned: NDArray[np.bool_] | None = None,
    solver: FitSolver | None = None,
) -> Fit:
    """Transmissibilities of the ``faces`` exact across their located jumps (module docstring):
    sum_J T_IJ w_IJ = 0 at the particles next to a jump, T >= FLOOR T0, T_IJ = T_JI.

    Parameters
    ----------
    points, tensors : (N, d), (N, d, d) the particles and their mobilities
    faces : the pairs, their series transmissibilities and located jumps
    spacing : the cloud's spacing (the scale of PLANAR and SPREAD)
    boundary : (N,) boundary particles (their rows are not posed)
    dirichlet : (N,) boundary particles with a prescribed value: their pairs may change
    excluded : (N,) particles whose rows have terms other than pairs (patches of the box face)
    ids, owned : (N,) global numbers and the particles whose rows this part poses (a rank's part
        of a cloud, :mod:`anisph.parallel`); None: this cloud is the whole
    solver : solves the FitProblem (:func:`solve_fit` by default; the ranks' gathering one in
        parallel)

    Returns
    -------
    Fit
    """
    a, b, t0, cut, several = faces.a, faces.b, faces.t0, faces.cut, faces.several
    n, d = points.shape
    ids = np.arange(n, dtype=np.int64) if ids is None else ids
    owned = np.ones(n, dtype=bool) if owned is None else owned
    solver = solve_fit if solver is None else solver
    gap = points[b] - points[a]
    jumped = ~np.isnan(cut)
    normal, trusted = _normals(points, tensors, a, b, cut, jumped & ~several, spacing)
    usable = jumped & ~several & trusted
    w_ab, w_ba = gap.copy(), -gap
    if usable.any():
        w_ab[usable], w_ba[usable] = _effective(
            gap[usable], cut[usable], normal[usable], tensors[a[usable]], tensors[b[usable]]
        )
    has_jump = np.zeros(n, dtype=bool)
    has_jump[a[jumped]] = has_jump[b[jumped]] = True
    bad = excluded.copy()
    bad[a[jumped & ~usable]] = bad[b[jumped & ~usable]] = True
    posed = has_jump & ~bad & ~boundary
    ring = np.zeros(n, dtype=bool)
    ring[a[posed[b]]] = ring[b[posed[a]]] = True
    ring &= ~posed & ~bad & ~boundary & ~has_jump
    rows_fit = posed | ring
    free_end = rows_fit | (dirichlet & ~bad)
    free = free_end[a] & free_end[b] & (rows_fit[a] | rows_fit[b])
    # Both directions of every pair: rows a then b, with their effective displacements.
    row = np.concatenate([a, b])
    w = np.vstack([w_ab, w_ba])
    t = t0
    residual, kept = np.zeros(0), np.zeros(0, dtype=bool)
    if posed.any():
        # Pairs of an owned particle only: a part's cells of two ghosts may be cut by its edge.
        free &= owned[a] | owned[b]
        problem = _problem(ids, owned, row, w, t0, rows_fit, ring, free)
        t_free, equations, residual, kept = solver(problem)
        t = t0.copy()
        t[free] = t_free
        # The rows the solver dropped (inexact) keep the series transmissibilities.
        rows_fit &= np.isin(ids, equations[kept] // d)
    changed = np.abs(t - t0) > EXACT * t0
    # Boundary particles with a fitted pair lose their face fluxes' meaning too.
    flux_rows = rows_fit.copy()
    flux_rows[a[changed]] = flux_rows[b[changed]] = True
    flux = (
        _gradient_rows(row, np.concatenate([b, a]), w, tensors, flux_rows, n)
        if flux_rows.any()
        else None
    )
    worst = residual[kept] if len(residual) else np.zeros(0)
    report: dict[str, float | int] = {
        "jumps": int(jumped.sum()),
        "rows": int((rows_fit & has_jump & owned).sum()),
        "ring": int((rows_fit & ~has_jump & owned).sum()),
        "first_order": int((has_jump & ~rows_fit & ~boundary & owned).sum()),
        "pairs": int(free.sum()),
        "changed": int(changed.sum()),
        "residual": float(worst.max()) if len(worst) else 0.0,
    }
    return Fit(t, flux, flux_rows, report)


def _problem(
    ids: NDArray[np.int64],
    owned: NDArray[np.bool_],
    row: NDArray[np.int64],
    w: NDArray[np.float64],
    t0: NDArray[np.float64],
    rows_fit: NDArray[np.bool_],
    ring: NDArray[np.bool_],
    free: NDArray[np.bool_],
) -> FitProblem:
    """The equations sum_J T_IJ w_IJ = target_I of the owned fitted rows (0 at a jump, the series
    moment at a neighbour) in the free pairs, the fixed pairs' terms moved to the right; ``row``
    and ``w`` list both directions of the P pairs (rows a then b)."""
    n, d = len(ids), w.shape[1]
    n_pairs = len(t0)
    tt = np.concatenate([t0, t0])
    is_free = np.concatenate([free, free])
    pair = np.tile(np.arange(n_pairs), 2)
    mine = rows_fit[row] & owned[row]
    target = np.zeros((n, d))
    np.add.at(target, row[ring[row]], tt[ring[row], None] * w[ring[row]])
    fixed = mine & ~is_free
    np.add.at(target, row[fixed], -tt[fixed, None] * w[fixed])
    scale = np.bincount(row, weights=tt * np.linalg.norm(w, axis=1), minlength=n)
    posed_rows = np.nonzero(rows_fit & owned)[0]
    posed_rows = posed_rows[np.argsort(ids[posed_rows], kind="stable")]
    free_pairs = np.nonzero(free)[0]
    col_of = np.full(n_pairs, -1, dtype=np.int64)
    col_of[free_pairs] = np.arange(len(free_pairs))
    enter = mine & is_free
    comp = np.arange(d)
    ends = np.stack([row[free_pairs], row[n_pairs + free_pairs]], axis=1)
    return FitProblem(
        keys=np.sort(ids[ends], axis=1),
        t0=t0[free_pairs],
        rows=(ids[row[enter]][:, None] * d + comp).ravel(),
        cols=np.repeat(col_of[pair[enter]], d),
        vals=w[enter].ravel(),
        equations=(ids[posed_rows][:, None] * d + comp).ravel(),
        rhs=target[posed_rows].ravel(),
        scale=np.repeat(scale[posed_rows], d),
        dim=d,
    )


def _normals(
    points: NDArray[np.float64],
    tensors: NDArray[np.float64],
    a: NDArray[np.int64],
    b: NDArray[np.int64],
    cut: NDArray[np.float64],
    single: NDArray[np.bool_],
    spacing: float,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Unit normals of the pairs' jumps, (P, d), and whether each is trusted (module
    docstring): the plane of the nearby jump points between the same two materials."""
    n_pairs, d = len(a), points.shape[1]
    normal = np.full((n_pairs, d), np.nan)
    trusted = np.zeros(n_pairs, dtype=bool)
    crossing = np.nonzero(single)[0]
    if not len(crossing):
        return normal, trusted
    ca, cb = a[crossing], b[crossing]
    at = points[ca] + cut[crossing, None] * (points[cb] - points[ca])
    count = len(crossing)
    near = cKDTree(at).query_pairs(REACH * spacing, output_type="ndarray")
    self_ = np.arange(count)
    p = np.concatenate([near[:, 0], near[:, 1], self_])
    q = np.concatenate([near[:, 1], near[:, 0], self_])

    def same(x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.bool_]:
        size = np.maximum(np.linalg.norm(x, axis=(1, 2)), np.linalg.norm(y, axis=(1, 2)))
        return np.linalg.norm(x - y, axis=(1, 2)) <= SAME_MATERIAL * size

    ma, mb = tensors[ca], tensors[cb]
    match = (same(ma[p], ma[q]) & same(mb[p], mb[q])) | (same(ma[p], mb[q]) & same(mb[p], ma[q]))
    p, q = p[match], q[match]
    weight = np.bincount(p, minlength=count).astype(np.float64)
    mean = np.stack([np.bincount(p, weights=at[q, k], minlength=count) for k in range(d)], axis=1)
    mean /= weight[:, None]
    dev = at[q] - mean[p]
    cov = np.zeros((count, d, d))
    np.add.at(cov, p, dev[:, :, None] * dev[:, None, :])
    cov /= weight[:, None, None]
    values, vectors = np.linalg.eigh(cov)
    ok = (
        (weight >= d)
        & (values[:, 0] <= (PLANAR * spacing) ** 2)
        & (values[:, 1] >= (SPREAD * spacing) ** 2)
    )
    normal[crossing] = vectors[:, :, 0]
    trusted[crossing] = ok
    return normal, trusted


def _effective(
    gap: NDArray[np.float64],
    cut: NDArray[np.float64],
    normal: NDArray[np.float64],
    m_a: NDArray[np.float64],
    m_b: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """w_ab in a's gradient and w_ba in b's, (P, d) each (module docstring):
    w_ab = r_ab + (1 - s) (r_ab . nu) (M_a - M_b) nu / (nu^T M_b nu), and from b with 1 - s."""
    along = np.einsum("pa,pa->p", gap, normal)
    jump = np.einsum("pab,pb->pa", m_a - m_b, normal)
    into_b = np.einsum("pa,pab,pb->p", normal, m_b, normal)
    into_a = np.einsum("pa,pab,pb->p", normal, m_a, normal)
    w_ab = gap + ((1.0 - cut) * along / into_b)[:, None] * jump
    w_ba = -gap + (cut * along / into_a)[:, None] * jump
    return w_ab, w_ba


def _gradient_rows(
    row: NDArray[np.int64],
    other: NDArray[np.int64],
    w: NDArray[np.float64],
    tensors: NDArray[np.float64],
    rows_fit: NDArray[np.bool_],
    n: int,
) -> sp.csr_matrix:
    """(N d, N): u_I = -M_I g_I, g_I = argmin sum_J (p_J - p_I - w_IJ . g)^2 / |w_IJ|^2 over I's
    pairs, at the fitted particles (zero rows elsewhere)."""
    d = w.shape[1]
    keep = rows_fit[row]
    row, other, w = row[keep], other[keep], w[keep]
    weight = 1.0 / np.einsum("pa,pa->p", w, w)
    gram = np.zeros((n, d, d))
    np.add.at(gram, row, weight[:, None, None] * w[:, :, None] * w[:, None, :])
    inv = np.linalg.pinv(gram[rows_fit], rcond=1e-12, hermitian=True)
    full = np.zeros((n, d, d))
    full[rows_fit] = inv
    coeff = -np.einsum("pab,pbc,pc->pa", tensors[row], full[row], w) * weight[:, None]
    return listed_gradient_matrix(row, other, coeff, n)
