"""Solving the LPs of many rows at once: one stage of :mod:`~anisph.operators.positive.stencils`
(one constraint set at one radius per row).

Rows that share a cache key (:mod:`~anisph.operators.positive.cache`) share one LP; the LPs left
are solved in chunks, on workers when there are enough (threads for the compiled simplex, which
releases the GIL; forked processes otherwise). Results do not depend on the number of workers.

Every LP solution is verified, not trusted: weights >= 0 and each moment constraint met to
:data:`RESIDUAL_TOL` relative to the largest absolute moment sum of the row; an LP "success" that
violates a constraint counts as failed, and a row that took a cached stencil and fails is solved
on its own. HiGHS solutions are polished on their support (a batched square or least-squares
solve) first.
"""

from __future__ import annotations

import multiprocessing
import threading
import warnings
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.optimize import nnls

from ...core.hashing import splitmix64
from .. import simplex
from .backends import _FAILED, _SOLVED, _exact_solver, _HighsSolver, _LinprogSolver
from .cache import BLOCK, QUANTUM, _hash_rows, _KeyTable, _slot_hash
from .candidates import _Candidates, _ranges
from .moments import _columns, _costs

RESIDUAL_TOL = 1e-10
"""Accepted moment residual, relative to the largest absolute moment sum max_r sum_J s_J
|phi_r(e_J)| of the row."""

PARALLEL_MIN_LPS = 1500
"""Fewer distinct LPs than this are solved in the calling thread (starting workers costs more)."""

CHUNK_LPS = 400
"""LPs per chunk (one task of the workers): bounds the memory of the constraint matrices."""


@dataclass(frozen=True, eq=False)
class _Task:
    """Distinct problems to solve: candidates ``start:stop`` of ``x`` (offsets, scaled by 1/dx;
    ``kind``, ``aux`` as in :class:`_Candidates`) with ``rhs``."""

    x: NDArray[np.float64]
    kind: NDArray[np.int8] | None
    aux: NDArray[np.float64] | None
    dx: float
    start: NDArray[np.int64]
    stop: NDArray[np.int64]
    rhs: NDArray[np.float64]
    index: list[tuple[int, ...]]
    method: str
    backend: str
    cost_power: float


def _solve_range(
    task: _Task, k0: int, k1: int
) -> tuple[NDArray[np.int8], NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
    """Solve problems k0..k1-1; returns status (K,), support counts (K,), support positions,
    weights."""
    sel = _ranges(task.start[k0:k1], task.stop[k0:k1])
    e = task.x[sel] / task.dx
    kind = None if task.kind is None else task.kind[sel]
    aux = None if task.aux is None else task.aux[sel]
    mon = _columns(e, kind, aux, task.index)
    m = len(task.index)
    offs = np.concatenate(([0], np.cumsum(task.stop[k0:k1] - task.start[k0:k1])))
    status = np.full(k1 - k0, _FAILED, dtype=np.int8)
    supports: list[NDArray[np.int64]] = []
    weights: list[NDArray[np.float64]] = []
    counts = np.zeros(k1 - k0, dtype=np.int64)
    if task.method == "nnls":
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
        sup = np.concatenate(supports) if supports else np.zeros(0, dtype=np.int64)
        wts = np.concatenate(weights) if weights else np.zeros(0)
        return status, counts, sup, wts
    cost = _costs(e, kind, aux, task.cost_power)
    if task.backend == "simplex":
        status, x = simplex.solve_batch(mon, offs, cost, task.rhs[k0:k1])
        # The few it cannot decide (lost pivots, a phase I optimum near zero) go to HiGHS.
        redo = np.flatnonzero((status == simplex.FAILED) | (status == simplex.AMBIGUOUS))
        if redo.size:
            solver = _exact_solver(m)
            flat = mon.ravel()
            for k in redo:
                a, b = offs[k], offs[k + 1]
                st, s = solver.solve(cost[a:b], flat[a * m : b * m], task.rhs[k0 + k])
                status[k] = st
                x[a:b] = 0.0
                if st == _SOLVED:
                    x[a:b] = np.maximum(s, 0.0)
        x[np.repeat(status != _SOLVED, np.diff(offs))] = 0.0
        nz = np.flatnonzero(x > 0)
        counts = np.bincount(np.searchsorted(offs, nz, side="right") - 1, minlength=k1 - k0)
        return status.astype(np.int8), counts, sel[nz], x[nz]
    solver = _HighsSolver(m) if task.backend == "highs" else _LinprogSolver(m)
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
    """Re-solve A_S s_S = rhs on each support S by a batched pseudo-inverse (HiGHS leaves
    ~1e-10)."""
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


def _pool_worker(
    bounds: tuple[int, int],
) -> tuple[NDArray[np.int8], NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
    assert _POOL_TASK is not None
    return _solve_range(_POOL_TASK, *bounds)


def _solve_task(
    task: _Task, processes: int, advance: Callable[[float], None] | None = None
) -> tuple[NDArray[np.int8], NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
    """Solve every problem of ``task`` in chunks, on ``processes`` workers when there are enough:
    threads for the compiled simplex (it releases the GIL), forked processes otherwise.

    ``advance`` is told the number of problems of every chunk that is done.
    """
    k = len(task.start)
    bounds = [(a, min(a + CHUNK_LPS, k)) for a in range(0, k, CHUNK_LPS)]
    parts = []
    if processes <= 1 or k < PARALLEL_MIN_LPS:
        for a, b in bounds:
            parts.append(_solve_range(task, a, b))
            if advance is not None:
                advance(b - a)
    elif task.backend == "simplex" and task.method == "lp":
        # The first chunk in this thread: it compiles the kernel on a first call.
        parts.append(_solve_range(task, *bounds[0]))
        if advance is not None:
            advance(bounds[0][1] - bounds[0][0])
        with ThreadPoolExecutor(max_workers=processes) as pool:
            for (a, b), part in zip(
                bounds[1:], pool.map(lambda span: _solve_range(task, *span), bounds[1:])
            ):
                parts.append(part)
                if advance is not None:
                    advance(b - a)
    else:
        global _POOL_TASK
        with _POOL_LOCK:
            _POOL_TASK = task
            try:
                with multiprocessing.get_context("fork").Pool(processes) as pool:
                    # imap keeps the order of the chunks and hands each over as it is done.
                    for (a, b), part in zip(bounds, pool.imap(_pool_worker, bounds, chunksize=1)):
                        parts.append(part)
                        if advance is not None:
                            advance(b - a)
            finally:
                _POOL_TASK = None
    if not parts:
        return (
            np.zeros(0, dtype=np.int8),
            np.zeros(0, dtype=np.int64),
            np.zeros(0, dtype=np.int64),
            np.zeros(0),
        )
    return (
        np.concatenate([p[0] for p in parts]),
        np.concatenate([p[1] for p in parts]),
        np.concatenate([p[2] for p in parts]),
        np.concatenate([p[3] for p in parts]),
    )


def _residuals(
    rows: NDArray[np.int64],
    e: NDArray[np.float64],
    kind: NDArray[np.int8] | None,
    aux: NDArray[np.float64] | None,
    w: NDArray[np.float64],
    rhs: NDArray[np.float64],
    index: list[tuple[int, ...]],
) -> NDArray[np.float64]:
    """max_r |sum_J w_J A_rJ - rhs_r| / max_r sum_J w_J |A_rJ| per row (rows 0..K-1); inf for an
    empty row."""
    k = len(rhs)
    mon = _columns(e, kind, aux, index)
    weights = sp.csr_matrix((w, (rows, np.arange(len(w)))), shape=(k, len(w)))
    err = np.abs(weights @ mon - rhs).max(axis=1)
    scale = (np.abs(weights) @ np.abs(mon)).max(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(scale > 0, err / scale, np.inf)


@dataclass
class _StageResult:
    """Per solved row (in the order of ``rows``): status and residual; entries (row, candidate,
    s^)."""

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
    method: str,
    backend: str,
    processes: int,
    cache: bool,
    cost_power: float,
    advance: Callable[[float], None] | None = None,
) -> _StageResult:
    """Stencils of the candidate rows ``rows``: group equal problems, solve one each, map, verify.

    Rows are grouped by a 64-bit key of their quantised candidate multiset (order-independent sum
    of per-candidate hashes), their count and their right-hand side. A member of a group takes
    the representative's weights at the candidates with the same quantised offset and kind; every
    row is then verified with its own candidates, and a member that fails is solved on its own.
    """
    k = len(rows)
    start = cands.indptr[rows]
    stop = cands.indptr[rows + 1]
    counts = stop - start
    pair_hash = _slot_hash(cands, dx)
    if cache:
        csum = np.zeros(len(pair_hash) + 1, dtype=np.uint64)
        np.cumsum(pair_hash, out=csum[1:])
        key = splitmix64((csum[stop] - csum[start]) ^ _hash_rows(rhs, QUANTUM)) + splitmix64(
            counts.astype(np.uint64)
        )
        _, rep, group = np.unique(key, return_index=True, return_inverse=True)
        group = group.ravel()
    else:
        rep = np.arange(k)
        group = rep

    def solve(
        sub: NDArray[np.int64], report: Callable[[float], None] | None = None
    ) -> tuple[NDArray[np.int8], NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
        task = _Task(
            cands.x,
            cands.kind,
            cands.aux,
            dx,
            start[sub],
            stop[sub],
            rhs[sub],
            index,
            method,
            backend,
            cost_power,
        )
        return _solve_task(task, processes, report)

    rep_status, rep_counts, rep_pos, rep_w = solve(rep, advance)
    status = rep_status[group]
    is_rep = np.zeros(k, dtype=bool)
    is_rep[rep] = True
    rep_row = np.repeat(rep, rep_counts)
    rows_l, pos_l, w_l = [rep_row], [rep_pos], [rep_w]

    members = np.flatnonzero(~is_rep & (status == _SOLVED))
    retry = np.zeros(0, dtype=np.int64)
    if members.size:
        salt = splitmix64(group.astype(np.uint64))
        table = _KeyTable(pair_hash[rep_pos] + salt[rep_row])
        expected = np.zeros(k, dtype=np.int64)
        expected[rep] = rep_counts
        # Blocks of members with about BLOCK candidates each.
        edges = np.searchsorted(
            np.cumsum(counts[members]), np.arange(BLOCK, int(counts[members].sum()), BLOCK)
        )
        incomplete = []
        for block in np.split(members, edges):
            sel = _ranges(start[block], stop[block])
            owner = np.repeat(block, counts[block])
            at = table.find(pair_hash[sel] + salt[owner])
            hit = at >= 0
            complete = np.zeros(k, dtype=bool)
            complete[block] = (
                np.bincount(owner[hit], minlength=k)[block] == expected[rep[group[block]]]
            )
            take = hit & complete[owner]
            rows_l.append(owner[take])
            pos_l.append(sel[take])
            w_l.append(rep_w[at[take]])
            incomplete.append(block[~complete[block]])
        retry = np.concatenate(incomplete)

    entry_row = np.concatenate(rows_l)
    entry_pos = np.concatenate(pos_l)
    entry_w = np.concatenate(w_l)

    def residuals(row, pos, w, r):
        return _residuals(
            row,
            cands.x[pos] / dx,
            None if cands.kind is None else cands.kind[pos],
            None if cands.aux is None else cands.aux[pos],
            w,
            r,
            index,
        )

    residual = residuals(entry_row, entry_pos, entry_w, rhs)
    if method != "nnls":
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
        residual[retry] = residuals(np.repeat(np.arange(len(retry)), cnt), pos, w, rhs[retry])
        if method != "nnls":
            status[retry[(st == _SOLVED) & ~(residual[retry] <= RESIDUAL_TOL)]] = _FAILED
        lps += len(retry)
    accepted = status[entry_row] == _SOLVED
    return _StageResult(
        status, residual, entry_row[accepted], entry_pos[accepted], entry_w[accepted], lps, k - lps
    )
