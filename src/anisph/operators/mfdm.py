"""Meshless finite differences with positive stencils (Seibold 2006/2008, MFDM; METHOD §5.5).

For every interior particle I with candidate neighbours J within a radius R (offsets d_J = r_J - r_I),
the linear program

    minimise sum_J |d_J|^3 s_J   s.t.   s_J >= 0,   sum_J s_J d_J = b_I,   sum_J s_J d_J (x) d_J = 2 M_I,
                                        sum_J s_J d_J (x) d_J (x) d_J = 0     (third moments)

with b_I = div M (r_I) (0 for a constant field) gives the row (L p)_I = sum_J s_J (p_J - p_I). A
Taylor expansion shows (L p)_I = b_I . grad p + M_I : grad grad p + O(R^2) = div(M grad p)(r_I) +
O(R^2): a feasible row is consistent to second order and, its off-diagonals being >= 0, an M-matrix
row of A = -L. Only the independent components enter: d first, d(d+1)/2 second and d(d+1)(d+2)/6
third moments. Without the third moments the LP picks lopsided stencils and the order drops to 1
for rotated tensors (METHOD §9).

Particles closer than ~dx to the boundary (one-sided neighbourhoods) often admit no stencil with
third moments: on jittered clouds ~1.6 % of the rows drop them (first-order truncation on one layer),
which leaves the global order at 2 (measured: alpha_p 1.97-2.01, n = 20..160, tensors D and N,
jitter 0 / 0.1 / 0.3).

Robustness (a stencil may not exist within R, strong anisotropy needs wide ones — for
R(40 deg) diag(1, 1e-3) R^T on a lattice the first positive consistent stencils appear at 7.8 dx,
so the default R_max = 6 dx leaves every row to the fallback there; pass ``max_radius=8`` or more):

1. the LP with third moments at the radii R_0 = 2h, R_k = min(R_0 g^k, R_max), g = RADIUS_GROWTH;
2. particles infeasible at every radius: the LP without third moments at the same radii (the
   particle is listed in ``info["mfdm"]["third_moment_dropped"]``: consistent to first order only);
3. still infeasible: non-negative least squares on the first and second moments at R_max
   (``scipy.optimize.nnls``, consistency relaxed), listed in ``info["mfdm"]["fallback"]`` and
   warned with :class:`anisph.exceptions.AnisphWarning` — never silent.

``max_radius`` R_max is in units of dx (h = eta dx; the first radius is the pair radius 2h = 2 eta dx).

Every LP solution is verified, not trusted: weights >= 0 and each moment constraint met to
RESIDUAL_TOL relative to the largest absolute moment sum of the row; an LP "success" that violates
a constraint counts as infeasible at that radius. The solution is polished on its support (least
squares on the <= m columns with s_J > 0) before the check.

Speed. The LPs are solved in scaled units (e_J = d_J / dx, s^_J = s_J dx^2 / mu_I, mu_I = tr M_I / d),
with HiGHS called directly through the binding that ships with SciPy (or the ``highspy`` package;
``scipy.optimize.linprog`` otherwise): 0.13-0.2 ms per 2D LP on one core, about 10x faster than a
``linprog`` loop (measured, benchmarks/bench_mfdm.py).
Rows whose quantised scaled offsets (QUANTUM) and scaled right-hand side coincide share one LP
(a lattice with a constant tensor has a few dozen distinct neighbourhoods); the LPs left are spread
over processes (fork). Results do not depend on the number of processes.

Boundary particles get zero rows: the problem replaces them by its boundary rows.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
import time
import warnings
from dataclasses import dataclass
from itertools import combinations_with_replacement
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.optimize import linprog, nnls
from scipy.spatial import cKDTree

from ..exceptions import AnisphWarning
from ..sph import Geometry
from ..tensors import TensorField

DEFAULT_MAX_RADIUS = 6.0
"""Largest candidate radius, in units of dx (not h), unless ``max_radius`` says otherwise."""

RADIUS_GROWTH = 1.25
"""Factor between successive candidate radii (the last one is capped at ``max_radius``)."""

QUANTUM = 1e-9
"""Quantisation of scaled offsets and right-hand sides for the stencil cache (units of dx, of M / mu)."""

RESIDUAL_TOL = 1e-10
"""Accepted moment residual, relative to the largest absolute moment sum max_r sum_J s^_J |A_rJ| of the row."""

PARALLEL_MIN_LPS = 1500
"""Fewer distinct LPs than this are solved in the calling process (a pool costs ~50 ms)."""

CHUNK_LPS = 400
"""LPs per chunk (one task of the process pool): bounds the memory of the constraint matrices."""

BLOCK = 1 << 22
"""Candidate pairs per block of the vectorised cache work (hashing, mapping): bounds its memory."""

BACKENDS = ("auto", "highs", "linprog")

_SOLVED, _INFEASIBLE, _FAILED = 0, 1, 2


# ---- constraint rows ------------------------------------------------------------------------------


def _moment_indices(dim: int, third: bool) -> list[tuple[int, ...]]:
    """Independent monomials e_a, e_a e_b (a <= b) and, if ``third``, e_a e_b e_c (a <= b <= c)."""
    orders = (1, 2, 3) if third else (1, 2)
    return [t for k in orders for t in combinations_with_replacement(range(dim), k)]


def _monomials(e: NDArray[np.float64], index: list[tuple[int, ...]]) -> NDArray[np.float64]:
    """(P, m) values of the monomials of ``index`` at the scaled offsets e (P, d)."""
    # Contiguous per-axis rows and reuse of the lower-order products: this is memory-bound.
    rows = {(a,): np.ascontiguousarray(e[:, a]) for a in range(e.shape[1])}
    out = np.empty((e.shape[0], len(index)))
    for k, t in enumerate(index):
        if t not in rows:
            rows[t] = rows[t[:-1]] * rows[t[-1:]]
        out[:, k] = rows[t]
    return out


def _rhs(mhat: NDArray[np.float64], bhat: NDArray[np.float64], index: list[tuple[int, ...]]) -> NDArray[np.float64]:
    """(K, m) right-hand sides: b^ for first moments, 2 M^ for second, 0 for third."""
    out = np.zeros((mhat.shape[0], len(index)))
    for k, t in enumerate(index):
        if len(t) == 1:
            out[:, k] = bhat[:, t[0]]
        elif len(t) == 2:
            out[:, k] = 2.0 * mhat[:, t[0], t[1]]
    return out


# ---- hashing (stencil cache) ----------------------------------------------------------------------

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_AXIS = np.array([0x8CB92BA72F3D8DD7, 0xD6E8FEB86659FD93, 0xA0761D6478BD642F, 0xE7037ED1A0B428DB], dtype=np.uint64)


def _mix(z: NDArray[np.uint64]) -> NDArray[np.uint64]:
    """splitmix64 finaliser, element-wise (wrapping uint64 arithmetic)."""
    z = z + _GOLDEN
    z ^= z >> np.uint64(30)
    z *= _MIX1
    z ^= z >> np.uint64(27)
    z *= _MIX2
    z ^= z >> np.uint64(31)
    return z


def _hash_rows(values: NDArray[np.float64], scale: float) -> NDArray[np.uint64]:
    """One uint64 per row of ``values`` (P, k), from the values rounded to multiples of ``scale``."""
    out = np.empty(len(values), dtype=np.uint64)
    axis = np.resize(_AXIS, values.shape[1])
    for a in range(0, len(values), BLOCK):
        q = np.rint(values[a : a + BLOCK] * (1.0 / scale)).astype(np.int64).view(np.uint64)
        q *= axis
        out[a : a + BLOCK] = _mix(q.sum(axis=1, dtype=np.uint64))
    return out


class _KeyTable:
    """Exact lookup of uint64 keys: a direct-address table on the low bits, sorted search if crowded."""

    def __init__(self, keys: NDArray[np.uint64]) -> None:
        self.keys = keys
        bits = max(8, int(np.ceil(np.log2(max(len(keys), 1)))) + 3)
        self.slots: NDArray[np.int64] | None = None
        while bits <= 22:
            mask = np.uint64((1 << bits) - 1)
            slot = (keys & mask).astype(np.int64)
            if len(np.unique(slot)) == len(keys):
                self.mask = mask
                self.slots = np.full(1 << bits, -1, dtype=np.int64)
                self.slots[slot] = np.arange(len(keys))
                break
            bits += 1
        if self.slots is None:
            self.order = np.argsort(keys)
            self.sorted = keys[self.order]

    def find(self, queries: NDArray[np.uint64]) -> NDArray[np.int64]:
        """Position of each query in ``keys``, -1 where absent."""
        if len(self.keys) == 0:
            return np.full(len(queries), -1, dtype=np.int64)
        if self.slots is not None:
            at = self.slots[(queries & self.mask).astype(np.int64)]
            ok = at >= 0
            ok[ok] = self.keys[at[ok]] == queries[ok]
            return np.where(ok, at, -1)
        pos = np.minimum(np.searchsorted(self.sorted, queries), len(self.sorted) - 1)
        return np.where(self.sorted[pos] == queries, self.order[pos], -1)


# ---- candidate neighbourhoods ---------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _Candidates:
    """Candidate neighbours of ``particles`` in CSR form; ``x`` are the physical offsets r_J - r_I."""

    particles: NDArray[np.int64]
    indptr: NDArray[np.int64]
    cols: NDArray[np.integer]
    x: NDArray[np.float64]


def _ranges(start: NDArray[np.int64], stop: NDArray[np.int64]) -> NDArray[np.int64]:
    """Concatenation of arange(start[k], stop[k])."""
    counts = stop - start
    total = int(counts.sum())
    shift = np.repeat(start - np.concatenate(([0], np.cumsum(counts)[:-1])), counts)
    return shift + np.arange(total, dtype=np.int64)


def _candidates_from_tree(
    tree: cKDTree, points: NDArray[np.float64], particles: NDArray[np.int64], radius: float
) -> _Candidates:
    """Candidates J != I with |r_J - r_I| < radius of each of ``particles``, sorted by J."""
    found = cKDTree(points[particles]).sparse_distance_matrix(tree, radius, output_type="ndarray")
    k, j, r = found["i"].astype(np.int64), found["j"].astype(np.int64), found["v"]
    keep = (r < radius) & (j != particles[k])
    k, j = k[keep], j[keep]
    order = np.lexsort((j, k))
    k, j = k[order], j[order]
    indptr = np.zeros(len(particles) + 1, dtype=np.int64)
    np.cumsum(np.bincount(k, minlength=len(particles)), out=indptr[1:])
    return _Candidates(particles, indptr, j, points[j] - points[particles[k]])


# ---- LP backends ----------------------------------------------------------------------------------


def _highs_module() -> Any:
    """The HiGHS binding: SciPy's bundled one, else the ``highspy`` package, else None."""
    try:
        # Private to SciPy (what linprog wraps since SciPy 1.15), with highspy's API: probed, not assumed.
        from scipy.optimize._highspy import _core as core

        if hasattr(core, "_Highs") and hasattr(core, "HighsLp"):
            return core
    except ImportError:
        pass
    try:
        import highspy

        return highspy
    except ImportError:
        return None


def _resolve_backend(backend: str) -> str:
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "linprog":
        return backend
    if _highs_module() is None:
        if backend == "highs":
            raise ValueError("backend='highs' needs SciPy's bundled HiGHS binding (SciPy >= 1.15) or highspy")
        return "linprog"
    return "highs"


class _HighsSolver:
    """One reusable HiGHS instance; the LP  min c.s, A s = rhs, s >= 0  with A column-wise dense."""

    def __init__(self, m: int) -> None:
        core = _highs_module()
        cls = core._Highs if hasattr(core, "_Highs") else core.Highs
        self.h = cls()
        self.h.setOptionValue("output_flag", False)
        # Measured on these tiny dense, already scaled LPs: presolve and scaling cost more than they save.
        self.h.setOptionValue("presolve", "off")
        self.h.setOptionValue("solver", "simplex")
        self.h.setOptionValue("simplex_strategy", 1)
        self.h.setOptionValue("simplex_scale_strategy", 0)
        self.optimal = core.HighsModelStatus.kOptimal
        self.infeasible = core.HighsModelStatus.kInfeasible
        self.lp = core.HighsLp()
        self.lp.num_row_ = m
        self.lp.num_col_ = 0
        self.lp.a_matrix_.format_ = core.MatrixFormat.kColwise
        self.m = m
        self._size = 0

    def _grow(self, n: int) -> None:
        size = max(n, 2 * self._size, 64)
        self._zeros = np.zeros(size)
        self._inf = np.full(size, np.inf)
        self._start = np.arange(0, self.m * size + 1, self.m, dtype=np.int32)
        self._index = np.tile(np.arange(self.m, dtype=np.int32), size)
        self._size = size

    def solve(self, cost: NDArray[np.float64], a: NDArray[np.float64], rhs: NDArray[np.float64]) -> tuple[int, NDArray[np.float64] | None]:
        n = len(cost)
        lp = self.lp
        if n != lp.num_col_:
            if n > self._size:
                self._grow(n)
            lp.num_col_ = n
            lp.col_lower_ = self._zeros[:n]
            lp.col_upper_ = self._inf[:n]
            lp.a_matrix_.start_ = self._start[: n + 1]
            lp.a_matrix_.index_ = self._index[: n * self.m]
        lp.col_cost_ = cost
        lp.row_lower_ = rhs
        lp.row_upper_ = rhs
        lp.a_matrix_.value_ = a
        self.h.passModel(lp)
        self.h.run()
        status = self.h.getModelStatus()
        if status == self.optimal:
            return _SOLVED, np.asarray(self.h.getSolution().col_value)
        return (_INFEASIBLE if status == self.infeasible else _FAILED), None


class _LinprogSolver:
    def __init__(self, m: int) -> None:
        self.m = m

    def solve(self, cost: NDArray[np.float64], a: NDArray[np.float64], rhs: NDArray[np.float64]) -> tuple[int, NDArray[np.float64] | None]:
        res = linprog(cost, A_eq=a.reshape(len(cost), self.m).T, b_eq=rhs, bounds=(0, None), method="highs")
        if res.status == 0:
            return _SOLVED, res.x
        return (_INFEASIBLE if res.status == 2 else _FAILED), None


# ---- solving a batch of stencils ------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _Task:
    """Distinct problems to solve: candidates ``start:stop`` of ``x`` (offsets, scaled by 1/dx) with ``rhs``."""

    x: NDArray[np.float64]
    dx: float
    start: NDArray[np.int64]
    stop: NDArray[np.int64]
    rhs: NDArray[np.float64]
    index: list[tuple[int, ...]]
    kind: str
    backend: str


def _solve_range(task: _Task, k0: int, k1: int) -> tuple[NDArray[np.int8], NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
    """Solve problems k0..k1-1; returns status (K,), support counts (K,), support positions, weights."""
    sel = _ranges(task.start[k0:k1], task.stop[k0:k1])
    e = task.x[sel] / task.dx
    mon = _monomials(e, task.index)
    m = len(task.index)
    offs = np.concatenate(([0], np.cumsum(task.stop[k0:k1] - task.start[k0:k1])))
    status = np.full(k1 - k0, _FAILED, dtype=np.int8)
    supports: list[NDArray[np.int64]] = []
    weights: list[NDArray[np.float64]] = []
    counts = np.zeros(k1 - k0, dtype=np.int64)
    if task.kind == "nnls":
        for k in range(k1 - k0):
            a, b = offs[k], offs[k + 1]
            status[k] = _SOLVED
            if b == a:
                supports.append(np.zeros(0, dtype=np.int64))
                weights.append(np.zeros(0))
                continue
            s, _ = nnls(mon[a:b].T, task.rhs[k0 + k])
            nz = np.flatnonzero(s > 0)
            supports.append(task.start[k0 + k] + nz)
            weights.append(s[nz])
            counts[k] = len(nz)
    else:
        solver = _HighsSolver(m) if task.backend == "highs" else _LinprogSolver(m)
        cost = np.einsum("pk,pk->p", e, e) ** 1.5
        flat = mon.ravel()
        found: dict[int, tuple[NDArray[np.int64], NDArray[np.float64]]] = {}
        # Same-size LPs in a row spare the solver the unchanged column bounds and pattern.
        for k in np.argsort(np.diff(offs), kind="stable"):
            a, b = offs[k], offs[k + 1]
            if b == a:
                continue
            st, s = solver.solve(cost[a:b], flat[a * m : b * m], task.rhs[k0 + k])
            status[k] = st
            if st == _SOLVED:
                nz = np.flatnonzero(s > 0)
                found[int(k)] = (nz, s[nz])
        solved = np.flatnonzero(status == _SOLVED)
        supports = [found[int(k)][0] for k in solved]
        weights = [found[int(k)][1] for k in solved]
        counts[solved] = [len(z) for z in supports]
        _polish(mon, offs, status, supports, weights, task.rhs[k0:k1])
        for q, k in enumerate(solved):
            supports[q] = task.start[k0 + k] + supports[q]
    sup = np.concatenate(supports) if supports else np.zeros(0, dtype=np.int64)
    wts = np.concatenate(weights) if weights else np.zeros(0)
    return status, counts, sup, wts


def _polish(
    mon: NDArray[np.float64],
    offs: NDArray[np.int64],
    status: NDArray[np.int8],
    supports: list[NDArray[np.int64]],
    weights: list[NDArray[np.float64]],
    rhs: NDArray[np.float64],
) -> None:
    """Re-solve A_S s_S = rhs on each support S by a batched pseudo-inverse (HiGHS leaves ~1e-10)."""
    solved = np.flatnonzero(status == _SOLVED)
    if solved.size == 0:
        return
    m = mon.shape[1]
    sizes = np.array([len(s) for s in supports])
    vertex = np.flatnonzero((sizes <= m) & (sizes > 0))
    mats = np.zeros((len(vertex), m, m))
    for q, v in enumerate(vertex):
        mats[q, :, : sizes[v]] = mon[offs[solved[v]] + supports[v]].T
    b = rhs[solved[vertex]]
    sol = np.empty_like(b)
    # A nondegenerate vertex has m positive weights: a square solve; degenerate ones least squares.
    square = sizes[vertex] == m
    if square.any():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            try:
                sol[square] = np.linalg.solve(mats[square], b[square][..., None])[..., 0]
            except np.linalg.LinAlgError:
                square[:] = False
    if (~square).any():
        sol[~square] = np.einsum("kij,kj->ki", np.linalg.pinv(mats[~square]), b[~square])
    for q, v in enumerate(vertex):
        new = sol[q, : sizes[v]]
        if np.isfinite(new).all() and new.min() > 0:
            weights[v] = new


_POOL_TASK: _Task | None = None
_POOL_LOCK = threading.Lock()


def _pool_worker(bounds: tuple[int, int]) -> tuple[NDArray[np.int8], NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
    assert _POOL_TASK is not None
    return _solve_range(_POOL_TASK, *bounds)


def _solve_task(task: _Task, processes: int) -> tuple[NDArray[np.int8], NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
    """Solve every problem of ``task`` in chunks, in ``processes`` forked workers when there are enough."""
    k = len(task.start)
    bounds = [(a, min(a + CHUNK_LPS, k)) for a in range(0, k, CHUNK_LPS)]
    if processes <= 1 or k < PARALLEL_MIN_LPS:
        parts = [_solve_range(task, a, b) for a, b in bounds]
    else:
        global _POOL_TASK
        with _POOL_LOCK:
            _POOL_TASK = task
            try:
                with multiprocessing.get_context("fork").Pool(processes) as pool:
                    parts = pool.map(_pool_worker, bounds, chunksize=1)
            finally:
                _POOL_TASK = None
    if not parts:
        return np.zeros(0, dtype=np.int8), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0)
    return (
        np.concatenate([p[0] for p in parts]),
        np.concatenate([p[1] for p in parts]),
        np.concatenate([p[2] for p in parts]),
        np.concatenate([p[3] for p in parts]),
    )


def _residuals(
    rows: NDArray[np.int64], e: NDArray[np.float64], w: NDArray[np.float64], rhs: NDArray[np.float64], index: list[tuple[int, ...]]
) -> NDArray[np.float64]:
    """max_r |sum_J w_J A_rJ - rhs_r| / max_r sum_J w_J |A_rJ| per row (rows 0..K-1); inf for an empty row."""
    k = len(rhs)
    mon = _monomials(e, index)
    weights = sp.csr_matrix((w, (rows, np.arange(len(w)))), shape=(k, len(w)))
    err = np.abs(weights @ mon - rhs).max(axis=1)
    scale = (np.abs(weights) @ np.abs(mon)).max(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(scale > 0, err / scale, np.inf)


@dataclass
class _StageResult:
    """Per solved row (in the order of ``rows``): status and residual; entries (row, candidate, s^)."""

    status: NDArray[np.int8]
    residual: NDArray[np.float64]
    entry_row: NDArray[np.int64]
    entry_pos: NDArray[np.int64]
    entry_w: NDArray[np.float64]
    lps: int
    hits: int


def _solve_stage(
    cands: _Candidates,
    rows: NDArray[np.int64],
    dx: float,
    rhs: NDArray[np.float64],
    index: list[tuple[int, ...]],
    kind: str,
    backend: str,
    processes: int,
    cache: bool,
) -> _StageResult:
    """Stencils of the candidate rows ``rows``: group equal problems, solve one each, map, verify.

    Rows are grouped by a 64-bit key of their quantised offset multiset (order-independent sum of
    per-offset hashes), their count and their right-hand side. A member of a group takes the
    representative's weights at the candidates with the same quantised offset; every row is then
    verified with its own offsets, and a member that fails is solved on its own.
    """
    k = len(rows)
    start = cands.indptr[rows]
    stop = cands.indptr[rows + 1]
    counts = stop - start
    if cache:
        pair_hash = _hash_rows(cands.x, dx * QUANTUM)
        csum = np.zeros(len(pair_hash) + 1, dtype=np.uint64)
        np.cumsum(pair_hash, out=csum[1:])
        key = _mix((csum[stop] - csum[start]) ^ _hash_rows(rhs, QUANTUM)) + _mix(counts.astype(np.uint64))
        _, rep, group = np.unique(key, return_index=True, return_inverse=True)
        group = group.ravel()
    else:
        rep = np.arange(k)
        group = rep

    def solve(sub: NDArray[np.int64]) -> tuple[NDArray[np.int8], NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
        task = _Task(cands.x, dx, start[sub], stop[sub], rhs[sub], index, kind, backend)
        return _solve_task(task, processes)

    rep_status, rep_counts, rep_pos, rep_w = solve(rep)
    status = rep_status[group]
    is_rep = np.zeros(k, dtype=bool)
    is_rep[rep] = True
    rep_row = np.repeat(rep, rep_counts)
    rows_l, pos_l, w_l = [rep_row], [rep_pos], [rep_w]

    members = np.flatnonzero(~is_rep & (status == _SOLVED))
    retry = np.zeros(0, dtype=np.int64)
    if members.size:
        salt = _mix(group.astype(np.uint64))
        table = _KeyTable(pair_hash[rep_pos] + salt[rep_row])
        expected = np.zeros(k, dtype=np.int64)
        expected[rep] = rep_counts
        # Blocks of members with about BLOCK candidates each.
        edges = np.searchsorted(np.cumsum(counts[members]), np.arange(BLOCK, int(counts[members].sum()), BLOCK))
        incomplete = []
        for block in np.split(members, edges):
            sel = _ranges(start[block], stop[block])
            owner = np.repeat(block, counts[block])
            at = table.find(pair_hash[sel] + salt[owner])
            hit = at >= 0
            complete = np.zeros(k, dtype=bool)
            complete[block] = np.bincount(owner[hit], minlength=k)[block] == expected[rep[group[block]]]
            take = hit & complete[owner]
            rows_l.append(owner[take])
            pos_l.append(sel[take])
            w_l.append(rep_w[at[take]])
            incomplete.append(block[~complete[block]])
        retry = np.concatenate(incomplete)

    entry_row = np.concatenate(rows_l)
    entry_pos = np.concatenate(pos_l)
    entry_w = np.concatenate(w_l)
    residual = _residuals(entry_row, cands.x[entry_pos] / dx, entry_w, rhs, index)
    if kind != "nnls":
        bad = (status == _SOLVED) & ~(residual <= RESIDUAL_TOL)
        retry = np.union1d(retry, np.flatnonzero(bad & ~is_rep))
        status[bad & is_rep] = _FAILED
    lps = len(rep)
    if retry.size:
        keep = ~np.isin(entry_row, retry)
        st, cnt, pos, w = solve(retry)
        status[retry] = st
        entry_row = np.concatenate([entry_row[keep], np.repeat(retry, cnt)])
        entry_pos = np.concatenate([entry_pos[keep], pos])
        entry_w = np.concatenate([entry_w[keep], w])
        residual[retry] = _residuals(np.repeat(np.arange(len(retry)), cnt), cands.x[pos] / dx, w, rhs[retry], index)
        if kind != "nnls":
            status[retry[(st == _SOLVED) & ~(residual[retry] <= RESIDUAL_TOL)]] = _FAILED
        lps += len(retry)
    accepted = status[entry_row] == _SOLVED
    return _StageResult(status, residual, entry_row[accepted], entry_pos[accepted], entry_w[accepted], lps, k - lps)


# ---- the scheme -----------------------------------------------------------------------------------


def _radii(first: float, max_radius: float) -> list[float]:
    radii = [first]
    while radii[-1] < max_radius * (1 - 1e-12):
        radii.append(min(radii[-1] * RADIUS_GROWTH, max_radius))
    return radii


def _default_processes() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def assemble(
    geometry: Geometry,
    mobility: TensorField,
    info: dict[str, Any] | None = None,
    *,
    max_radius: float | None = None,
    third_moments: bool = True,
    processes: int | None = None,
    cache: bool = True,
    backend: str = "auto",
) -> sp.csr_matrix:
    """MFDM positive stencils: (L p)_I = sum_J s_J (p_J - p_I), s >= 0 from Seibold's LP, CSR (N, N).

    Parameters
    ----------
    geometry : Geometry
        Cloud and pair radius 2h = 2 eta dx (the first candidate radius).
    mobility : TensorField
        M (full, heterogeneous); b_I = div M from ``geometry.tensor_divergence`` unless constant.
    info : dict, optional
        Receives ``info["mfdm"]``: radii (dx), radius_counts {radius in dx: particles}, third_moment_dropped,
        fallback (particle indices), fallback_residual, max_residual, lps (LPs solved), lp_failures (LPs
        that failed for another reason than infeasibility, or whose solution missed the tolerance; such
        a particle moves on like an infeasible one), cache_hits, cache_hit_rate, seconds,
        stencils_per_second, backend, processes, nnz_per_row.
    max_radius : float, optional
        Largest candidate radius **in units of dx** (default DEFAULT_MAX_RADIUS = 6, at least 2h / dx).
    third_moments : bool
        Impose sum_J s_J d_J (x) d_J (x) d_J = 0 where feasible (default; order 2 for rotated tensors).
    processes : int, optional
        Worker processes for the LPs (fork start method); default: the CPUs available, 1 where fork
        is not available. The result does not depend on it.
    cache : bool
        Solve one LP per distinct quantised neighbourhood and right-hand side (default).
    backend : "auto", "highs" or "linprog"
        "highs": the HiGHS binding directly (SciPy's bundled one or highspy); "linprog":
        ``scipy.optimize.linprog(method="highs")`` (about 10x slower); "auto": the first available.

    Returns
    -------
    scipy.sparse.csr_matrix
        Off-diagonals s_J >= 0 (at most as many per row as constraints), diagonal -sum_J s_J; zero rows
        for boundary particles (the problem replaces them).
    """
    t0 = time.perf_counter()
    if not isinstance(geometry, Geometry):
        raise TypeError(f"geometry must be a Geometry, got {type(geometry).__name__}")
    if not isinstance(mobility, TensorField):
        raise TypeError(f"mobility must be a TensorField, got {type(mobility).__name__}")
    if not isinstance(third_moments, (bool, np.bool_)):
        raise TypeError(f"third_moments must be a bool, got {type(third_moments).__name__}")
    if not isinstance(cache, (bool, np.bool_)):
        raise TypeError(f"cache must be a bool, got {type(cache).__name__}")
    backend = _resolve_backend(backend)
    if processes is None:
        processes = _default_processes() if "fork" in multiprocessing.get_all_start_methods() else 1
    elif isinstance(processes, bool) or not isinstance(processes, (int, np.integer)) or processes < 1:
        raise ValueError(f"processes must be a positive integer, got {processes!r}")
    elif processes > 1 and "fork" not in multiprocessing.get_all_start_methods():
        raise ValueError("processes > 1 needs the 'fork' start method, not available on this platform")

    cloud = geometry.cloud
    dx = cloud.spacing
    dim = cloud.dim
    n = cloud.n
    first = geometry.pairs.radius / dx
    if max_radius is None:
        max_radius = max(DEFAULT_MAX_RADIUS, first)
    max_radius = float(max_radius)
    if not np.isfinite(max_radius) or max_radius < first * (1 - 1e-12):
        raise ValueError(
            f"max_radius (in units of dx) must be finite and at least the pair radius 2h / dx = {first:.6g}, got {max_radius}"
        )
    radii = _radii(first, max_radius)

    tensors = mobility.evaluate(cloud.points)
    mu = np.trace(tensors, axis1=1, axis2=2) / dim
    mhat = tensors / mu[:, None, None]
    if mobility.is_constant:
        bhat = np.zeros((n, dim))
    else:
        bhat = geometry.tensor_divergence(np.ascontiguousarray(tensors)) * (dx / mu[:, None])

    pending = np.flatnonzero(cloud.interior).astype(np.int64)
    stages = [(r, True) for r in radii] if third_moments else []
    stages += [(r, False) for r in radii]
    tree: cKDTree | None = None
    rows_l, cols_l, w_l = [], [], []
    radius_counts: dict[float, int] = {}
    dropped: list[NDArray[np.int64]] = []
    max_res = 0.0
    lps = hits = failures = 0
    for radius, third in stages:
        if pending.size == 0:
            break
        index = _moment_indices(dim, third)
        if radius == first:
            pairs = geometry.pairs
            cands = _Candidates(np.arange(n), pairs.indptr, pairs.j, pairs.x)
            rows = pending
        else:
            if tree is None:
                tree = cKDTree(cloud.points)
            cands = _candidates_from_tree(tree, cloud.points, pending, radius * dx)
            rows = np.arange(len(pending))
        rhs = _rhs(mhat[pending], bhat[pending], index)
        res = _solve_stage(cands, rows, dx, rhs, index, "lp", backend, processes, cache)
        lps += res.lps
        hits += res.hits
        failures += int((res.status == _FAILED).sum())
        done = res.status == _SOLVED
        rows_l.append(pending[res.entry_row])
        cols_l.append(cands.cols[res.entry_pos])
        w_l.append(res.entry_w)
        if done.any():
            key = round(radius, 9)
            radius_counts[key] = radius_counts.get(key, 0) + int(done.sum())
            max_res = max(max_res, float(res.residual[done].max()))
            if third_moments and not third:
                dropped.append(pending[done])
        pending = pending[~done]

    fallback = pending
    fallback_res = 0.0
    if fallback.size:
        index = _moment_indices(dim, False)
        if tree is None:
            tree = cKDTree(cloud.points)
        cands = _candidates_from_tree(tree, cloud.points, fallback, radii[-1] * dx)
        rhs = _rhs(mhat[fallback], bhat[fallback], index)
        res = _solve_stage(cands, np.arange(len(fallback)), dx, rhs, index, "nnls", backend, 1, cache)
        lps += res.lps
        hits += res.hits
        rows_l.append(fallback[res.entry_row])
        cols_l.append(cands.cols[res.entry_pos])
        w_l.append(res.entry_w)
        fallback_res = float(np.max(res.residual))
        warnings.warn(
            f"mfdm: {fallback.size} particle(s) have no positive consistent stencil within max_radius = "
            f"{radii[-1]:.4g} dx; they use non-negative least-squares stencils (consistency relaxed, largest "
            f"relative moment residual {fallback_res:.3g}); first: particle {int(fallback[0])} at "
            f"{cloud.points[fallback[0]].tolist()}. Indices in info['mfdm']['fallback']; a larger max_radius may help.",
            AnisphWarning,
            stacklevel=3,
        )

    rows = np.concatenate(rows_l) if rows_l else np.zeros(0, dtype=np.int64)
    cols = np.concatenate(cols_l).astype(np.int64) if cols_l else np.zeros(0, dtype=np.int64)
    w = np.concatenate(w_l) * (mu[rows] / dx**2) if w_l else np.zeros(0)
    keep = w > 0
    rows, cols, w = rows[keep], cols[keep], w[keep]
    diag = -np.bincount(rows, weights=w, minlength=n)
    inner = np.flatnonzero(cloud.interior)
    matrix = sp.csr_matrix(
        (np.concatenate([w, diag[inner]]), (np.concatenate([rows, inner]), np.concatenate([cols, inner]))),
        shape=(n, n),
    )
    matrix.sort_indices()

    if info is not None:
        seconds = time.perf_counter() - t0
        stencils = int(inner.size)
        info["mfdm"] = {
            "radii": [float(r) for r in radii],
            "radius_unit": "dx",
            "radius_counts": radius_counts,
            "third_moments": bool(third_moments),
            "third_moment_dropped": sorted(int(i) for part in dropped for i in part),
            "fallback": [int(i) for i in fallback],
            "fallback_residual": fallback_res,
            "max_residual": max_res,
            "stencils": stencils,
            "lps": lps,
            "lp_failures": failures,
            "cache_hits": hits,
            "cache_hit_rate": hits / (lps + hits) if lps + hits else 0.0,
            "seconds": seconds,
            "stencils_per_second": stencils / seconds if seconds > 0 else float("inf"),
            "backend": backend,
            "processes": int(processes),
            "nnz_per_row": float(len(w)) / stencils if stencils else 0.0,
        }
    return matrix
