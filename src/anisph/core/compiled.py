"""Compiled (numba) kernels of the hot paths; the numpy/scipy code beside each caller is the
reference.

Unless the environment variable ``ANISPH_NUMBA`` is ``0`` these steps run here (:func:`enabled`);
otherwise the numpy/scipy code next to each caller runs:

- the pair list: symmetrisation of the tree's pairs (:mod:`anisph.core.neighbours`), offsets and
  distances only on request (:func:`pair_offsets`);
- the geometry of the built-in kernels, W and F evaluated pair by pair from the points: moments
  (:func:`pair_moments`), least-squares normal matrices diagonalised per particle
  (:func:`least_squares_inverse_rows`, :func:`symmetric_inverse`), both gradient weights
  (:func:`gradient_weights`) and the spherical coefficients (:func:`spherical_pairs`), so that
  neither offsets nor kernel values are stored (:meth:`anisph.core.sph.Geometry.fused_kernel`); the
  kernel formulas are those of :mod:`anisph.core.kernels`, compiled;
- Shepard volumes from the tree's pairs (:func:`shepard_sums`);
- the Lukyanov-Vuik two-step part: applied (:func:`two_step_apply`,
  :class:`anisph.operators.two_step.TwoStepOperator`),
  its 2h part (:func:`two_step_compact`) and assembled (:func:`two_step_product`) without laying
  out G, D or H;
- gradient-shaped matrices (G, the flux operator) and the flux itself (:func:`tensor_gradient`);
- the AMG filter (:func:`anisph.system.solvers.filtered_matrix`).

Both paths give the same pairs, weights and operators to rounding (tests/core/test_compiled.py,
tests/system/test_matrix_free.py). Each kernel is written once for every dimension, as a serial
loop over a range of rows that releases the GIL; :func:`_in_threads` runs the ranges of a call on a
pool of ``NUMBA_NUM_THREADS`` threads. (numba's ``parallel=True`` would do the same at about 1.5 s
more compile time per kernel: the first ``anisph run`` of a fresh install compiled for 28 s with it,
benchmarks/README.md.) The kernels compile on first use, each the first time it runs, and are
cached on disk (``cache=True``: next to this file, or under ``NUMBA_CACHE_DIR``).

The operators' time on these shared 2-core machines is mostly memory: a fresh page costs ~3-5 ns
per byte on first touch, so the kernels exist as much to avoid pair- and matrix-sized
temporaries as for their arithmetic.
"""

from __future__ import annotations

import contextlib
import os
import warnings
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

# numba highlights its error messages through colorama, whose exit handler then writes a colour
# reset to stdout: into the JSON of `anisph solve --json` (seen on the ranks of an MPI run).
os.environ.setdefault("NUMBA_DISABLE_ERROR_MESSAGE_HIGHLIGHTING", "1")

import numba  # noqa: E402
import numpy as np
from numpy.typing import NDArray
from threadpoolctl import threadpool_limits

from . import kernels

ENV = "ANISPH_NUMBA"
"""Set to 0 to use the numpy/scipy path (the reference) instead of the compiled kernels."""

CHUNKS_PER_THREAD = 8
"""Row chunks per thread of the threaded loops (load balance; each chunk of the two-step products
owns an N-sized workspace)."""

THREADED_MIN = 4096
"""Calls on fewer rows (or pairs) run in the calling thread: handing chunks to the pool costs
more."""

_POOL: ThreadPoolExecutor | None = None


def enabled() -> bool:
    """Whether the compiled kernels are used: ``ANISPH_NUMBA`` is not ``0``."""
    return os.environ.get(ENV, "1") != "0"


def exclusive_threads() -> contextlib.AbstractContextManager:
    """Context in which BLAS runs on one thread, so that the parallel kernels have the cores to
    themselves.

    OpenBLAS threads keep spinning for a while after each call (GMRES's dot products): interleaved
    with the matrix-free products they took a core from them (measured in benchmarks/README.md).
    """
    return threadpool_limits(limits=1, user_api="blas")


def threads() -> int:
    """Threads of the compiled kernels: ``NUMBA_NUM_THREADS`` (numba's default: the CPUs)."""
    return max(1, int(numba.config.NUMBA_NUM_THREADS))


def _forget_pool() -> None:
    # A forked child (mfdm's LP workers) has none of the parent's pool threads.
    global _POOL
    _POOL = None


os.register_at_fork(after_in_child=_forget_pool)


def _chunks(n: int, per_thread: int = CHUNKS_PER_THREAD) -> NDArray[np.int64]:
    count = max(1, min(n, per_thread * threads()))
    return np.linspace(0, n, count + 1).astype(np.int64)


_COMPILED: set[tuple[Any, ...]] = set()


def _key(kernel: Callable[..., Any], args: tuple[Any, ...]) -> tuple[Any, ...]:
    # What numba compiles one version of a kernel for: the arguments' types, arrays by dtype,
    # dimension, layout and writability.
    return (
        kernel,
        *(
            (a.dtype, a.ndim, a.flags.c_contiguous, a.flags.writeable)
            if isinstance(a, np.ndarray)
            else type(a)
            for a in args
        ),
    )


def _call(kernel: Callable[..., Any], *args: Any) -> Any:
    """``kernel(*args)``; the first call for a new kind of arguments compiles, without numba's
    parallel-pipeline warning."""
    key = _key(kernel, args)
    if key in _COMPILED:
        return kernel(*args)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=numba.NumbaPerformanceWarning)
        out = kernel(*args)
    _COMPILED.add(key)
    return out


def _in_threads(
    kernel: Callable[..., Any], n: int, *args: Any, bounds: Sequence[int] | None = None
) -> list[Any]:
    """[kernel(lo, hi, *args) for each chunk lo:hi of range(n)], the chunks run on the thread pool.

    ``bounds`` gives the chunks (default: :data:`CHUNKS_PER_THREAD` per thread); small calls
    (n < :data:`THREADED_MIN`, or one thread) run as one chunk in the calling thread unless
    ``bounds`` is given. The kernels release the GIL (``nogil``), so the chunks run concurrently;
    the first chunk of a call that compiles runs in the calling thread (:func:`_call`).
    """
    global _POOL
    if bounds is None:
        if n < THREADED_MIN or threads() == 1:
            return [_call(kernel, 0, n, *args)]
        bounds = _chunks(n)
    spans = [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]
    first = _call(kernel, spans[0][0], spans[0][1], *args)
    if len(spans) == 1 or threads() == 1:
        return [first] + [kernel(a, b, *args) for a, b in spans[1:]]
    if _POOL is None:
        _POOL = ThreadPoolExecutor(max_workers=threads(), thread_name_prefix="anisph")
    return [first, *_POOL.map(lambda span: kernel(span[0], span[1], *args), spans[1:])]


def two_step_product(
    indptr: NDArray[np.int64],
    j: NDArray[np.integer],
    weights: NDArray[np.float64],
    tensors: NDArray[np.float64],
    s_pairs: NDArray[np.float64],
) -> tuple[NDArray[np.int64], NDArray[np.integer], NDArray[np.float64]]:
    """CSR arrays of S + D blockdiag(T) G on the pair list, (N, N).

    (G p)_I = sum_J w_IJ (p_J - p_I) and (D q)_I = sum_K w_IK . (q_K - q_I) with the (P, d) pair
    weights ``weights``; T is ``tensors`` (N, d, d), or (1, d, d) for a constant tensor; (S p)_I =
    sum_J s_IJ (p_J - p_I) with ``s_pairs`` (P,), or empty for S = 0. The pairs are grouped by row
    (``indptr``, columns ``j``); the diagonals -sum_J are implicit, so neither G, D nor H is laid
    out. Gustavson's row-by-row product with a position map per chunk of rows, in parallel; entry
    (I, J) sums (T_K^T w_IK) . w_KJ over K, with T_K^T w_IK formed once per (I, K). Column indices
    of a row come in accumulation order (not sorted), as scipy's own product leaves them.
    """
    n = len(indptr) - 1
    counts = np.empty(n, dtype=np.int64)
    _in_threads(_two_step_counts, n, indptr, j, counts)
    out_indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=out_indptr[1:])
    return _two_step_rows(_two_step_fill, indptr, j, weights, tensors, s_pairs, out_indptr)


def _two_step_rows(
    fill: Callable[..., Any],
    indptr: NDArray[np.int64],
    j: NDArray[np.integer],
    weights: NDArray[np.float64],
    tensors: NDArray[np.float64],
    s_pairs: NDArray[np.float64],
    out_indptr: NDArray[np.int64],
) -> tuple[NDArray[np.int64], NDArray[np.integer], NDArray[np.float64]]:
    """CSR arrays of S + D blockdiag(T) G on the row pointers ``out_indptr``, filled by ``fill``."""
    w_diag = -_row_sums_of(indptr, weights)
    s_diag = _difference_diagonal(indptr, s_pairs)
    out_indices = np.empty(out_indptr[-1], dtype=j.dtype)
    out_data = np.empty(out_indptr[-1])
    t = np.ascontiguousarray(tensors, dtype=np.float64)
    rows = (indptr, j, weights, w_diag, t, s_pairs, s_diag, out_indptr, out_indices, out_data)
    _in_threads(fill, len(indptr) - 1, *rows)
    return out_indptr, out_indices, out_data


KERNEL_CODES = {"cubic": 0, "wendland": 1}
"""The kernels of :mod:`anisph.core.kernels` that the pair kernels below evaluate themselves (by
name)."""


def kernel_code(kernel: kernels.Kernel) -> int | None:
    """The code of ``kernel`` in :data:`KERNEL_CODES` where the compiled kernels can evaluate it,
    else None.

    None where the compiled kernels are off or the kernel is not one of :mod:`anisph.core.kernels`'
    own (a user subclass, even of the same name, runs on the numpy path).
    """
    code = KERNEL_CODES.get(kernel.name)
    if not enabled() or code is None or type(kernel) is not kernels.KERNELS[kernel.name]:
        return None
    return code


def shepard_sums(
    half: NDArray[np.integer], points: NDArray[np.float64], h: float, code: int, scale: float
) -> tuple[NDArray[np.float64], int]:
    """sum_(J != I) W_IJ for every particle from the unordered pairs ``half`` (P, 2), and the first
    pair at distance 0 (-1: none).

    W = ``scale`` f(r / h) with the shape ``code`` (:data:`KERNEL_CODES`); each pair adds to both
    ends, in per-thread sums, so that neither the ordered pair list nor the distances are stored.
    """
    pts = np.ascontiguousarray(points, dtype=np.float64)
    # One sum per thread (not per chunk): each is N long.
    bounds = (
        _chunks(len(half), per_thread=1) if len(half) >= THREADED_MIN else np.array([0, len(half)])
    )
    sums = np.zeros((len(bounds) - 1, len(pts)))
    zero = _in_threads(
        _shepard, len(half), half, pts, float(h), code, float(scale), bounds, sums, bounds=bounds
    )
    found = [z for z in zero if z >= 0]
    return sums.sum(axis=0), min(found) if found else -1


def pair_moments(
    indptr: NDArray[np.int64],
    j: NDArray[np.integer],
    points: NDArray[np.float64],
    volumes: NDArray[np.float64],
    h: float,
    kernel: tuple[int, float, float],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Gamma_I = sum_J V_J F_IJ x_IJ (x) x_IJ (N, d, d) and N_I = sum_J V_J F_IJ x_IJ (N, d), x and
    F evaluated per pair.

    ``kernel`` is (code of :data:`KERNEL_CODES`, sigma / h^d, -sigma / h^(d + 2)) (see
    :meth:`anisph.sph.Geometry.fused_kernel`).
    """
    code, _, sf = kernel
    n, d = points.shape
    gamma, first = np.zeros((n, d, d)), np.zeros((n, d))
    _in_threads(
        _moments,
        n,
        indptr,
        j,
        np.ascontiguousarray(points),
        volumes,
        float(h),
        code,
        sf,
        gamma,
        first,
    )
    return gamma, first


def least_squares_inverse_rows(
    indptr: NDArray[np.int64],
    j: NDArray[np.integer],
    points: NDArray[np.float64],
    volumes: NDArray[np.float64],
    h: float,
    kernel: tuple[int, float, float],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The first d rows of A_I^{-1} (N, d, k) and lambda_min / lambda_max of A_I (N,), A_I = sum_J
    V_J W_IJ phi_IJ phi_IJ^T.

    phi = (s, s_a s_b for a <= b), s = x_IJ / h, k = d (d + 3) / 2: the least-squares normal
    matrices, each formed, diagonalised (:func:`symmetric_inverse`) and dropped in one pass, so
    that neither (N, k, k) stack is stored (1.3 GB at 1e6 particles in 3D); only the gradient
    rows of the inverse enter the weights.
    """
    code, sw, _ = kernel
    n, d = points.shape
    k = d * (d + 3) // 2
    inv, ratio = np.empty((n, d, k)), np.empty(n)
    _in_threads(
        _normal_inverse,
        n,
        indptr,
        j,
        np.ascontiguousarray(points),
        volumes,
        float(h),
        code,
        sw,
        k,
        inv,
        ratio,
    )
    return inv, ratio


def symmetric_inverse(
    matrices: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Inverses and lambda_min / lambda_max of a stack of symmetric (k, k) matrices, (N, k, k) and
    (N,).

    Cyclic Jacobi rotations to full accuracy, A^{-1} = V diag(1 / lambda) V^T; the ratio is 0 where
    lambda_max <= 0, and the inverse is then meaningless (the caller refuses such matrices, as it
    does on the numpy path with ``eigvalsh`` and ``inv``).
    """
    mats = np.ascontiguousarray(matrices, dtype=np.float64)
    inv, ratio = np.empty_like(mats), np.empty(len(mats))
    _in_threads(_symmetric_inverse, len(mats), mats, inv, ratio)
    return inv, ratio


def small_inverse(c: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Inverses and reciprocal 1-norm condition numbers of a stack of (d, d) matrices, d <= 3, (N,
    d, d) and (N,).

    The closed-form adjugate / determinant of :func:`anisph.sph.batched_inverse`, one matrix at a
    time (no stack-sized temporaries): singular matrices get rcond = 0 and a NaN inverse.
    """
    mats = np.ascontiguousarray(c, dtype=np.float64)
    inv, rcond = np.empty_like(mats), np.zeros(len(mats))
    _in_threads(_small_inverse, len(mats), mats, inv, rcond)
    return inv, rcond


def gradient_weights(
    indptr: NDArray[np.int64],
    j: NDArray[np.integer],
    points: NDArray[np.float64],
    volumes: NDArray[np.float64],
    h: float,
    kernel: tuple[int, float, float],
    method: str,
    inverse: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Gradient weights w_IJ (P, d): "sph" V_J F_IJ C_I^{-T} x_IJ (``inverse`` C_I^{-1}, (N, d, d));
    "quadratic" V_J W_IJ / h (A_I^{-1} phi_IJ)[:d] (``inverse``: the first d rows of A_I^{-1}, (N,
    d, k), :func:`least_squares_inverse_rows`)."""
    code, sw, sf = kernel
    pts = np.ascontiguousarray(points)
    if method == "sph":
        rows, factor = np.ascontiguousarray(np.swapaxes(inverse, 1, 2)), sf
    else:
        rows, factor = np.ascontiguousarray(inverse), sw / h
    out = np.empty((len(j), pts.shape[1]))
    _in_threads(
        _gradient_weights,
        len(indptr) - 1,
        indptr,
        j,
        pts,
        volumes,
        float(h),
        code,
        float(factor),
        method == "quadratic",
        rows,
        out,
    )
    return out


def spherical_pairs(
    indptr: NDArray[np.int64],
    j: NDArray[np.integer],
    points: NDArray[np.float64],
    volumes: NDArray[np.float64],
    h: float,
    kernel: tuple[int, float, float],
    m: NDArray[np.float64],
    harmonic: bool,
    kappa: NDArray[np.float64],
    moment: NDArray[np.float64],
    weights: NDArray[np.float64],
) -> NDArray[np.float64]:
    """a_IJ = kappa_I (V_J c_IJ F_IJ - moment_I . w_IJ), (P,): c_IJ = 4 m_I m_J / (m_I + m_J)
    (harmonic) or m_I + m_J.

    Empty ``moment`` and ``weights`` (shape (0, d)) drop the moment term.
    """
    code, _, sf = kernel
    out = np.empty(len(j))
    _in_threads(
        _spherical,
        len(indptr) - 1,
        indptr,
        j,
        np.ascontiguousarray(points),
        volumes,
        float(h),
        code,
        sf,
        m,
        harmonic,
        kappa,
        np.ascontiguousarray(moment),
        weights,
        out,
    )
    return out


def symmetric_pairs(
    half: NDArray[np.integer], points: NDArray[np.float64], radius: float, index_dtype: type
) -> tuple[NDArray[np.integer], NDArray[np.int64], tuple[int, int] | None]:
    """Both orientations of the unordered pairs ``half`` with r < radius, grouped by row.

    Returns ``(j, indptr, coincident)``: within a row, the pairs with I first in ``half`` come
    first, in their order, then those with I second (the order of the numpy path); ``coincident``
    is the first pair of ``half`` at distance 0, or None. Offsets and distances are not stored
    (:func:`pair_offsets` computes them on demand).
    """
    pts = np.ascontiguousarray(points)
    n = len(pts)
    keep, first, zero = _call(_pair_counts, half, pts, float(radius), n)
    counts = first[0] + first[1]
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=indptr[1:])
    j = np.empty(int(indptr[-1]), dtype=index_dtype)
    # Side 0 (I first in the pair) fills the start of each row, side 1 the rest: two threads.
    starts = np.stack([indptr[:-1], indptr[:-1] + first[0]])
    if len(half) >= THREADED_MIN:
        _in_threads(_pair_fill_side, 2, half, keep, starts, j, bounds=[0, 1, 2])
    else:
        _call(_pair_fill_side, 0, 2, half, keep, starts, j)
    coincident = None if zero < 0 else (int(half[zero, 0]), int(half[zero, 1]))
    return j, indptr, coincident


def pair_offsets(
    indptr: NDArray[np.int64], j: NDArray[np.integer], points: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """xt = (r_J - r_I) as (d, P) and r = |r_J - r_I| (P,) for the pairs grouped by row."""
    pts = np.ascontiguousarray(points, dtype=np.float64)
    xt = np.empty((pts.shape[1], len(j)))
    r = np.empty(len(j))
    _in_threads(_offsets_fill, len(indptr) - 1, indptr, j, pts, xt, r)
    return xt, r


def gradient_csr(
    indptr: NDArray[np.int64],
    j: NDArray[np.integer],
    weights: NDArray[np.float64],
    tensors: NDArray[np.float64],
) -> tuple[NDArray[np.int64], NDArray[np.integer], NDArray[np.float64]]:
    """CSR arrays of (G p)_(I d + a) = sum_J (T_I w_IJ)_a (p_J - p_I), (N d, N), straight from the
    pair list.

    ``tensors`` T is (N, d, d), or (1, d, d) for one constant tensor (the identity: G itself).
    Row I d + a holds the pairs of I in their order, then the diagonal: the layout of
    :func:`anisph.assembly.gradient_difference_matrix`.
    """
    n, d = len(indptr) - 1, weights.shape[1]
    counts = np.diff(indptr) + 1
    out_indptr = np.zeros(n * d + 1, dtype=np.int64)
    np.cumsum(np.repeat(counts, d), out=out_indptr[1:])
    wide = max(int(out_indptr[-1]), n) >= np.iinfo(np.int32).max
    out_indices = np.empty(out_indptr[-1], dtype=np.int64 if wide else np.int32)
    out_data = np.empty(out_indptr[-1])
    _in_threads(
        _gradient_fill,
        n,
        indptr,
        j,
        weights,
        np.ascontiguousarray(tensors, dtype=np.float64),
        out_indices,
        out_data,
    )
    return out_indptr, out_indices, out_data


def filtered_csr(
    indptr: NDArray[np.integer],
    indices: NDArray[np.integer],
    data: NDArray[np.float64],
    theta: float,
) -> tuple[NDArray[np.int64], NDArray[np.integer], NDArray[np.float64]]:
    """CSR arrays of A less its off-diagonals |a_IJ| < theta max_(K != I) |a_IK|, lumped into the
    diagonal.

    Rows keep their order of entries; a row without a stored diagonal gets one at its end when it
    has weak entries to lump; entries that are exactly zero are not stored (the result of
    :func:`anisph.solvers.filtered_matrix`'s numpy path).
    """
    n = len(indptr) - 1
    counts = np.empty(n, dtype=np.int64)
    lumped = np.zeros(n)
    has_diag = np.zeros(n, dtype=np.bool_)
    _in_threads(_filter_count, n, indptr, indices, data, float(theta), counts, lumped, has_diag)
    out_indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=out_indptr[1:])
    out_indices = np.empty(out_indptr[-1], dtype=indices.dtype)
    out_data = np.empty(out_indptr[-1])
    _in_threads(
        _filter_fill,
        n,
        indptr,
        indices,
        data,
        float(theta),
        lumped,
        has_diag,
        out_indptr,
        out_indices,
        out_data,
    )
    return out_indptr, out_indices, out_data


def _difference_diagonal(
    indptr: NDArray[np.int64], s_pairs: NDArray[np.float64]
) -> NDArray[np.float64]:
    """-sum_J s_IJ per row, (N,); zeros for an empty ``s_pairs`` (S = 0)."""
    if len(s_pairs) == 0:
        return np.zeros(len(indptr) - 1)
    return -_row_sums_of(indptr, s_pairs[:, None])[:, 0]


def _row_sums_of(indptr: NDArray[np.int64], values: NDArray[np.float64]) -> NDArray[np.float64]:
    """sum over each row's pairs of ``values`` (P, k), (N, k)."""
    out = np.zeros((len(indptr) - 1, values.shape[1]))
    _in_threads(_row_sums, len(indptr) - 1, indptr, values, out)
    return out


def two_step_apply(
    indptr: NDArray[np.int64],
    j: NDArray[np.integer],
    weights: NDArray[np.float64],
    tensors: NDArray[np.float64],
    s_pairs: NDArray[np.float64],
    p: NDArray[np.float64],
    work: NDArray[np.float64] | None = None,
    reach: int | None = None,
) -> NDArray[np.float64]:
    """(S + D blockdiag(T) G) p on the pair list, (N,), no matrix.

    g_I = sum_J w_IJ (p_J - p_I), q_I = T_I g_I, then y_I = sum_K w_IK . (q_K - q_I) +
    sum_J s_IJ (p_J - p_I); the arguments are those of :func:`two_step_product` (``s_pairs``
    may be empty for S = 0). Where neighbours are close in index (``reach``, the
    :func:`bandwidth`, small against N: clouds in lattice or space-filling order) one sweep per
    thread computes q a ``reach`` of rows ahead of the divergence, so the pairs stream from memory
    once (benchmarks/README.md, "Matrix-free product"); otherwise two passes, with q in ``work``
    (N, d) if given.
    """
    x = np.ascontiguousarray(p, dtype=np.float64)
    t = np.ascontiguousarray(tensors, dtype=np.float64)
    out = np.empty(len(x))
    n = len(x)
    reach = bandwidth(indptr, j) if reach is None else reach
    count = threads()
    if n >= 4 * count * reach:
        # One chunk per thread: each recomputes q on a band of `reach` rows on either side.
        _in_threads(
            _two_step_lagged,
            n,
            indptr,
            j,
            weights,
            t,
            s_pairs,
            x,
            reach,
            out,
            bounds=_chunks(n, per_thread=1),
        )
        return out
    q = np.empty((n, weights.shape[1])) if work is None else work
    _in_threads(_tensor_gradient, n, indptr, j, weights, t, x, q)
    _in_threads(_divergence_plus, n, indptr, j, weights, q, s_pairs, x, out)
    return out


def bandwidth(indptr: NDArray[np.int64], j: NDArray[np.integer]) -> int:
    """max |J - I| over the pairs (I, J): how far apart in index neighbours are (0 without
    pairs)."""
    return max(int(top) for top in _in_threads(_bandwidth, len(indptr) - 1, indptr, j))


def tensor_gradient(
    indptr: NDArray[np.int64],
    j: NDArray[np.integer],
    weights: NDArray[np.float64],
    tensors: NDArray[np.float64],
    p: NDArray[np.float64],
) -> NDArray[np.float64]:
    """T_I sum_J w_IJ (p_J - p_I), (N, d), for tensors (N, d, d) or (1, d, d): the gradient (T =
    I) or the flux (T = -M) of p."""
    out = np.empty((len(indptr) - 1, weights.shape[1]))
    _in_threads(
        _tensor_gradient,
        len(indptr) - 1,
        indptr,
        j,
        weights,
        np.ascontiguousarray(tensors, dtype=np.float64),
        np.ascontiguousarray(p, dtype=np.float64),
        out,
    )
    return out


def two_step_compact(
    indptr: NDArray[np.int64],
    j: NDArray[np.integer],
    weights: NDArray[np.float64],
    tensors: NDArray[np.float64],
    s_pairs: NDArray[np.float64],
) -> tuple[NDArray[np.int64], NDArray[np.integer], NDArray[np.float64]]:
    """CSR arrays of S + D blockdiag(T) G restricted to the pair pattern, the rest of each row
    lumped into its diagonal.

    Row I holds the columns of its pairs in their order, then I (the layout of
    :class:`anisph.assembly.StencilPattern`); entries of the product outside the pattern (the
    neighbours of neighbours, 2h < r < 4h) are added to the diagonal, so row sums are those of the
    full product. Same arithmetic as :func:`two_step_product`, but only P + N entries are stored.
    """
    out_indptr = indptr + np.arange(len(indptr), dtype=np.int64)
    return _two_step_rows(_compact_fill, indptr, j, weights, tensors, s_pairs, out_indptr)


# The kernels: serial loops over the rows lo:hi (or pairs) of one chunk, GIL released. The helpers
# of their inner loops are inlined into them. Compiled through numba's parallel pipeline with
# every parallel transformation off: no loop becomes a parallel one (so no gufunc is built, which
# is what costs parallel=True its compile time), but the pipeline's IR clean-up of the inlined
# helpers makes the loops 3-4x faster than the plain pipeline's (the compact 2h product of a 1e6
# lattice: 8 s with numba's prange, 24 s plain, as fast as prange here; benchmarks/README.md).
# numba warns that nothing was parallelised, which is the point: :func:`_call` compiles each
# kernel with that warning silenced. Division by zero gives inf or nan, as in numpy (a singular
# matrix is then refused by its caller).
_NO_PARALLEL_TRANSFORMS = {
    "comprehension": False,
    "reduction": False,
    "inplace_binop": False,
    "setitem": False,
    "numpy": False,
    "stencil": False,
    "fusion": False,
    "prange": False,
}
_kernel = numba.njit(cache=True, nogil=True, error_model="numpy", parallel=_NO_PARALLEL_TRANSFORMS)
_helper = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")


@_kernel
def _pair_counts(half, pts, radius, n):  # pragma: no cover - compiled
    keep = np.empty(len(half), dtype=np.bool_)
    counts = np.zeros((2, n), dtype=np.int64)
    dim = pts.shape[1]
    zero = -1
    for p in range(len(half)):
        a = half[p, 0]
        b = half[p, 1]
        r2 = 0.0
        for k in range(dim):
            dx = pts[b, k] - pts[a, k]
            r2 += dx * dx
        if r2 == 0.0 and zero < 0:
            zero = p
        # query_pairs keeps r <= radius; the kernels need the strict r < 2h.
        keep[p] = np.sqrt(r2) < radius
        if keep[p]:
            counts[0, a] += 1
            counts[1, b] += 1
    return keep, counts, zero


@_kernel
def _pair_fill_side(lo, hi, half, keep, starts, j):  # pragma: no cover - compiled
    # Sides lo:hi (of 0, 1): side 0 writes the start of each row, side 1 the rest.
    for side in range(lo, hi):
        fill = starts[side].copy()
        for p in range(len(half)):
            if keep[p]:
                a = half[p, side]
                j[fill[a]] = half[p, 1 - side]
                fill[a] += 1


@_kernel
def _offsets_fill(lo, hi, indptr, j, pts, xt, r):  # pragma: no cover - compiled
    dim = pts.shape[1]
    for i in range(lo, hi):
        for e in range(indptr[i], indptr[i + 1]):
            b = j[e]
            r2 = 0.0
            for k in range(dim):
                dx = pts[b, k] - pts[i, k]
                xt[k, e] = dx
                r2 += dx * dx
            r[e] = np.sqrt(r2)


@_kernel
def _gradient_fill(lo, hi, indptr, j, w, t, out_indices, out_data):  # pragma: no cover - compiled
    d = w.shape[1]
    constant = t.shape[0] == 1
    for i in range(lo, hi):
        ti = 0 if constant else np.int64(i)
        cnt = indptr[i + 1] - indptr[i] + 1
        for a in range(d):
            off = d * (indptr[i] + i) + a * cnt
            total = 0.0
            for q in range(indptr[i], indptr[i + 1]):
                v = 0.0
                for b in range(d):
                    v += t[ti, a, b] * w[q, b]
                e = off + q - indptr[i]
                out_indices[e] = j[q]
                out_data[e] = v
                total += v
            out_indices[off + cnt - 1] = i
            out_data[off + cnt - 1] = -total


@_helper
def _row_threshold(indptr, indices, data, i, theta):  # pragma: no cover - compiled
    top = 0.0
    for q in range(indptr[i], indptr[i + 1]):
        if indices[q] != i and abs(data[q]) > top:
            top = abs(data[q])
    return theta * top


@_kernel
def _filter_count(
    lo, hi, indptr, indices, data, theta, counts, lumped, has_diag
):  # pragma: no cover - compiled
    for i in range(lo, hi):
        cut = _row_threshold(indptr, indices, data, i, theta)
        for q in range(indptr[i], indptr[i + 1]):
            if indices[q] == i:
                has_diag[i] = True
            elif 0.0 < abs(data[q]) < cut:
                lumped[i] += data[q]
        cnt = 0
        for q in range(indptr[i], indptr[i + 1]):
            if _kept(indices[q], data[q], i, cut, lumped[i]):
                cnt += 1
        counts[i] = cnt + (1 if lumped[i] != 0.0 and not has_diag[i] else 0)


@_kernel
def _filter_fill(
    lo, hi, indptr, indices, data, theta, lumped, has_diag, out_indptr, out_indices, out_data
):  # pragma: no cover - compiled
    for i in range(lo, hi):
        cut = _row_threshold(indptr, indices, data, i, theta)
        e = out_indptr[i]
        for q in range(indptr[i], indptr[i + 1]):
            if _kept(indices[q], data[q], i, cut, lumped[i]):
                out_indices[e] = indices[q]
                out_data[e] = data[q] + lumped[i] if indices[q] == i else data[q]
                e += 1
        if e < out_indptr[i + 1]:
            out_indices[e] = i
            out_data[e] = lumped[i]


@_helper
def _kept(col, value, i, cut, lumped):  # pragma: no cover - compiled
    # Entries that end up exactly zero are not stored (as scipy's sum in the numpy path).
    if col == i:
        return value + lumped != 0.0
    return not (abs(value) < cut) and value != 0.0


@_kernel
def _row_sums(lo, hi, indptr, values, out):  # pragma: no cover - compiled
    for i in range(lo, hi):
        for p in range(indptr[i], indptr[i + 1]):
            for a in range(values.shape[1]):
                out[i, a] += values[p, a]


@_kernel
def _two_step_counts(lo, hi, indptr, j, counts):  # pragma: no cover - compiled
    n = len(indptr) - 1
    mark = np.full(n, -1, dtype=np.int64)
    for i in range(lo, hi):
        cnt = 0
        # Entry q = indptr[i + 1] of a row stands for its diagonal.
        for q in range(indptr[i], indptr[i + 1] + 1):
            k = j[q] if q < indptr[i + 1] else i
            for r in range(indptr[k], indptr[k + 1] + 1):
                col = j[r] if r < indptr[k + 1] else k
                if mark[col] != i:
                    mark[col] = i
                    cnt += 1
        counts[i] = cnt


@_kernel
def _two_step_fill(
    lo, hi, indptr, j, w, w_diag, t, s_pairs, s_diag, out_indptr, out_indices, out_data
):  # pragma: no cover - compiled
    n = len(indptr) - 1
    dim = w.shape[1]
    # pos[col]: where column col sits in the output; below the row's start = not in this row yet.
    pos = np.full(n, -1, dtype=np.int64)
    u = np.empty(dim)
    for i in range(lo, hi):
        start = out_indptr[i]
        end = start
        for q in range(indptr[i], indptr[i + 1] + 1):
            k = _left_factor(q, i, indptr, j, w, w_diag, t, u)
            for r in range(indptr[k], indptr[k + 1] + 1):
                col, v = _right_entry(r, k, indptr, j, w, w_diag, u)
                p = pos[col]
                if p < start:
                    pos[col] = end
                    out_indices[end] = col
                    out_data[end] = v
                    end += 1
                else:
                    out_data[p] += v
        # Every column of S (the pairs of I and I) is a column of D H: its row holds K = I.
        if len(s_pairs) > 0:
            for q in range(indptr[i], indptr[i + 1]):
                out_data[pos[j[q]]] += s_pairs[q]
        out_data[pos[i]] += s_diag[i]


@_helper
def _row_tensor_gradient(indptr, j, w, t, p, r, g, out, row):  # pragma: no cover - compiled
    """out[row] = T_r sum_J w_rJ (p_J - p_r) for particle r; g (d,) is scratch."""
    dim = w.shape[1]
    for k in range(dim):
        g[k] = 0.0
    pr = p[r]
    for e in range(indptr[r], indptr[r + 1]):
        dp = p[j[e]] - pr
        for k in range(dim):
            g[k] += w[e, k] * dp
    tr = 0 if t.shape[0] == 1 else np.int64(r)
    for k in range(dim):
        acc = 0.0
        for m in range(dim):
            acc += t[tr, k, m] * g[m]
        out[row, k] = acc


@_helper
def _row_divergence(indptr, j, w, q, lo, s_pairs, p, i):  # pragma: no cover - compiled
    """sum_K w_iK . (q_K - q_i) + sum_J s_iJ (p_J - p_i), with q of particle K in row K - lo."""
    acc = 0.0
    pi = p[i]
    for e in range(indptr[i], indptr[i + 1]):
        kk = j[e]
        for k in range(w.shape[1]):
            acc += w[e, k] * (q[kk - lo, k] - q[i - lo, k])
        if len(s_pairs) > 0:
            acc += s_pairs[e] * (p[kk] - pi)
    return acc


@_kernel
def _tensor_gradient(lo, hi, indptr, j, w, t, p, out):  # pragma: no cover - compiled
    g = np.empty(w.shape[1])
    for i in range(lo, hi):
        _row_tensor_gradient(indptr, j, w, t, p, i, g, out, i)


@_kernel
def _bandwidth(lo, hi, indptr, j):  # pragma: no cover - compiled
    top = 0
    for i in range(lo, hi):
        for e in range(indptr[i], indptr[i + 1]):
            top = max(top, abs(np.int64(j[e]) - i))
    return top


@_kernel
def _two_step_lagged(a, b, indptr, j, w, t, s_pairs, p, reach, out):  # pragma: no cover - compiled
    # One sweep per chunk: q = T G p for row r, then the divergence for row r - reach, whose
    # neighbours' q are all known by then; its pairs were read `reach` rows earlier and are
    # still in cache, so the pair weights stream from memory once per product, not twice.
    n = len(indptr) - 1
    lo = max(a - reach, 0)
    hi = min(b + reach, n)
    q = np.empty((hi - lo, w.shape[1]))
    g = np.empty(w.shape[1])
    for r in range(lo, hi + reach):
        if r < hi:
            _row_tensor_gradient(indptr, j, w, t, p, r, g, q, r - lo)
        i = r - reach
        if a <= i < b:
            out[i] = _row_divergence(indptr, j, w, q, lo, s_pairs, p, i)


@_kernel
def _divergence_plus(lo, hi, indptr, j, w, v, s_pairs, p, out):  # pragma: no cover - compiled
    for i in range(lo, hi):
        out[i] = _row_divergence(indptr, j, w, v, 0, s_pairs, p, i)


@_kernel
def _compact_fill(
    lo, hi, indptr, j, w, w_diag, t, s_pairs, s_diag, out_indptr, out_indices, out_data
):  # pragma: no cover - compiled
    n = len(indptr) - 1
    dim = w.shape[1]
    with_s = len(s_pairs) > 0
    # pos[col]: the entry of column col in the current row; below the row's start = outside its
    # pattern.
    pos = np.full(n, -1, dtype=np.int64)
    u = np.empty(dim)
    for i in range(lo, hi):
        start = out_indptr[i]
        diag = out_indptr[i + 1] - 1
        for q in range(indptr[i], indptr[i + 1]):
            e = start + q - indptr[i]
            pos[j[q]] = e
            out_indices[e] = j[q]
            out_data[e] = s_pairs[q] if with_s else 0.0
        pos[i] = diag
        out_indices[diag] = i
        out_data[diag] = s_diag[i]
        for q in range(indptr[i], indptr[i + 1] + 1):
            k = _left_factor(q, i, indptr, j, w, w_diag, t, u)
            for r in range(indptr[k], indptr[k + 1] + 1):
                col, v = _right_entry(r, k, indptr, j, w, w_diag, u)
                e = pos[col]
                # Outside the pattern (a position of an earlier row) means the diagonal:
                # a select, not a branch (about half of the entries fall outside).
                out_data[e if e >= start else diag] += v


@_helper
def _left_factor(q, i, indptr, j, w, w_diag, t, u):  # pragma: no cover - compiled
    """K of entry q of row i (its pairs, then q = indptr[i + 1] for K = i), and u = T_K^T w_iK."""
    dim = w.shape[1]
    k = j[q] if q < indptr[i + 1] else i
    tk = 0 if t.shape[0] == 1 else k
    for b in range(dim):
        acc = 0.0
        for a in range(dim):
            acc += (w[q, a] if q < indptr[i + 1] else w_diag[i, a]) * t[tk, a, b]
        u[b] = acc
    return k


@_helper
def _right_entry(r, k, indptr, j, w, w_diag, u):  # pragma: no cover - compiled
    """Column and value u . w_KJ of entry r of row K (r = indptr[K + 1]: the diagonal, J = K)."""
    if r < indptr[k + 1]:
        return j[r], _dot(u, w, r, w.shape[1])
    return k, _dot(u, w_diag, k, w.shape[1])


@_helper
def _dot(v, b, r, dim):  # pragma: no cover - compiled
    if dim == 2:
        return v[0] * b[r, 0] + v[1] * b[r, 1]
    if dim == 3:
        return v[0] * b[r, 0] + v[1] * b[r, 1] + v[2] * b[r, 2]
    return v[0] * b[r, 0]


@_kernel
def _small_inverse(lo, hi, c, inv, rcond):  # pragma: no cover - compiled
    d = c.shape[1]
    for i in range(lo, hi):
        a = c[i]
        out = inv[i]
        if d == 1:
            det = a[0, 0]
            out[0, 0] = 1.0
        elif d == 2:
            det = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
            out[0, 0] = a[1, 1]
            out[1, 1] = a[0, 0]
            out[0, 1] = -a[0, 1]
            out[1, 0] = -a[1, 0]
        else:
            out[0, 0] = a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]
            out[0, 1] = a[0, 2] * a[2, 1] - a[0, 1] * a[2, 2]
            out[0, 2] = a[0, 1] * a[1, 2] - a[0, 2] * a[1, 1]
            out[1, 0] = a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2]
            out[1, 1] = a[0, 0] * a[2, 2] - a[0, 2] * a[2, 0]
            out[1, 2] = a[0, 2] * a[1, 0] - a[0, 0] * a[1, 2]
            out[2, 0] = a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]
            out[2, 1] = a[0, 1] * a[2, 0] - a[0, 0] * a[2, 1]
            out[2, 2] = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
            det = a[0, 0] * out[0, 0] + a[0, 1] * out[1, 0] + a[0, 2] * out[2, 0]
        if det == 0.0:
            for p in range(d):
                for q in range(d):
                    out[p, q] = np.nan
            continue
        for p in range(d):
            for q in range(d):
                out[p, q] /= det
        norm = 0.0
        inorm = 0.0
        for q in range(d):
            col = 0.0
            icol = 0.0
            for p in range(d):
                col += abs(a[p, q])
                icol += abs(out[p, q])
            norm = max(norm, col)
            inorm = max(inorm, icol)
        if norm > 0.0:
            rcond[i] = 1.0 / (norm * inorm)


@_helper
def _jacobi_inverse(a, v, out):  # pragma: no cover - compiled
    """Overwrites a (k, k) and v; out (rows, k) gets the first rows of a^{-1}; returns lambda_min
    / lambda_max."""
    k = a.shape[0]
    for p in range(k):
        for q in range(k):
            v[p, q] = 1.0 if p == q else 0.0
    scale = 0.0
    for p in range(k):
        for q in range(k):
            scale += a[p, q] * a[p, q]
    for _ in range(100):
        off = 0.0
        for p in range(k):
            for q in range(p + 1, k):
                off += a[p, q] * a[p, q]
        if off <= 1e-34 * scale:
            break
        for p in range(k - 1):
            for q in range(p + 1, k):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                t = 1.0 / (abs(theta) + np.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
                c = 1.0 / np.sqrt(t * t + 1.0)
                s = t * c
                for r in range(k):
                    arp = a[r, p]
                    arq = a[r, q]
                    a[r, p] = c * arp - s * arq
                    a[r, q] = s * arp + c * arq
                for r in range(k):
                    apr = a[p, r]
                    aqr = a[q, r]
                    a[p, r] = c * apr - s * aqr
                    a[q, r] = s * apr + c * aqr
                for r in range(k):
                    vrp = v[r, p]
                    vrq = v[r, q]
                    v[r, p] = c * vrp - s * vrq
                    v[r, q] = s * vrp + c * vrq
    top = a[0, 0]
    low = a[0, 0]
    for p in range(1, k):
        top = max(top, a[p, p])
        low = min(low, a[p, p])
    for p in range(out.shape[0]):
        for q in range(k):
            acc = 0.0
            for r in range(k):
                acc += v[p, r] * v[q, r] / a[r, r]
            out[p, q] = acc
    return low / top if top > 0.0 else 0.0


@_kernel
def _symmetric_inverse(lo, hi, mats, inv, ratio):  # pragma: no cover - compiled
    k = mats.shape[1]
    v = np.empty((k, k))
    for i in range(lo, hi):
        ratio[i] = _jacobi_inverse(mats[i].copy(), v, inv[i])


@_kernel
def _normal_inverse(
    lo, hi, indptr, j, pts, vol, h, code, sw, k, inv, ratio
):  # pragma: no cover - compiled
    dim = pts.shape[1]
    x = np.empty(dim)
    phi = np.empty(k)
    a = np.empty((k, k))
    v = np.empty((k, k))
    for i in range(lo, hi):
        for m in range(k):
            for q in range(k):
                a[m, q] = 0.0
        for e in range(indptr[i], indptr[i + 1]):
            b = j[e]
            r = _offset(pts, i, b, x)
            omega = vol[b] * (sw * _shape(r / h, code, dim)[0])
            _monomials(x, h, phi, dim)
            for m in range(k):
                wm = omega * phi[m]
                for q in range(m, k):
                    a[m, q] += wm * phi[q]
        for m in range(k):
            for q in range(m):
                a[m, q] = a[q, m]
        ratio[i] = _jacobi_inverse(a, v, inv[i])


_cubic_value = _helper(kernels.cubic_value)
_cubic_dz_over_z = _helper(kernels.cubic_dz_over_z)
_wendland_value = _helper(kernels.wendland_value)
_wendland_dz_over_z = _helper(kernels.wendland_dz_over_z)


@_helper
def _shape(z, code, dim):  # pragma: no cover - compiled
    """(f(z), f'(z) / z) of the kernel ``code``: the formulas of anisph.core.kernels, compiled."""
    if code == 0:
        return _cubic_value(z), _cubic_dz_over_z(z)
    return _wendland_value(z, dim), _wendland_dz_over_z(z, dim)


@_helper
def _offset(pts, i, b, x):  # pragma: no cover - compiled
    r2 = 0.0
    for k in range(pts.shape[1]):
        x[k] = pts[b, k] - pts[i, k]
        r2 += x[k] * x[k]
    return np.sqrt(r2)


@_helper
def _monomials(x, h, phi, dim):  # pragma: no cover - compiled
    for a in range(dim):
        phi[a] = x[a] / h
    m = dim
    for a in range(dim):
        for b in range(a, dim):
            phi[m] = phi[a] * phi[b]
            m += 1


@_kernel
def _shepard(lo, hi, half, pts, h, code, sw, bounds, sums):  # pragma: no cover - compiled
    # The pairs lo:hi are chunk c of bounds; they add to row c of sums (one row per chunk).
    c = np.searchsorted(bounds, lo, side="right") - 1
    dim = pts.shape[1]
    x = np.empty(dim)
    first = -1
    for p in range(lo, hi):
        a = half[p, 0]
        b = half[p, 1]
        r = _offset(pts, a, b, x)
        if r == 0.0 and first < 0:
            first = p
        w = sw * _shape(r / h, code, dim)[0]
        sums[c, a] += w
        sums[c, b] += w
    return first


@_kernel
def _moments(lo, hi, indptr, j, pts, vol, h, code, sf, gamma, first):  # pragma: no cover - compiled
    dim = pts.shape[1]
    x = np.empty(dim)
    for i in range(lo, hi):
        for e in range(indptr[i], indptr[i + 1]):
            b = j[e]
            r = _offset(pts, i, b, x)
            vf = vol[b] * (sf * _shape(r / h, code, dim)[1])
            for a in range(dim):
                first[i, a] += vf * x[a]
                for c in range(a, dim):
                    gamma[i, a, c] += vf * x[a] * x[c]
        for a in range(dim):
            for c in range(a):
                gamma[i, a, c] = gamma[i, c, a]


@_kernel
def _gradient_weights(
    lo, hi, indptr, j, pts, vol, h, code, factor, quadratic, rows, out
):  # pragma: no cover - compiled
    # w_IJ = factor V_J K(r_IJ) rows_I phi_IJ: K = W and phi the monomials (quadratic), or
    # K = F and phi = x_IJ (sph, rows = C_I^{-T}).
    dim = pts.shape[1]
    k = rows.shape[2]
    x = np.empty(dim)
    phi = np.empty(k)
    for i in range(lo, hi):
        for e in range(indptr[i], indptr[i + 1]):
            b = j[e]
            r = _offset(pts, i, b, x)
            value, dfz = _shape(r / h, code, dim)
            scale = vol[b] * factor * (value if quadratic else dfz)
            if quadratic:
                _monomials(x, h, phi, dim)
            else:
                for a in range(dim):
                    phi[a] = x[a]
            for a in range(dim):
                v = 0.0
                for m in range(k):
                    v += rows[i, a, m] * phi[m]
                out[e, a] = scale * v


@_kernel
def _spherical(
    lo, hi, indptr, j, pts, vol, h, code, sf, m, harmonic, kappa, moment, w, out
):  # pragma: no cover - compiled
    dim = pts.shape[1]
    with_moment = len(moment) > 0
    x = np.empty(dim)
    for i in range(lo, hi):
        mi = m[i]
        for e in range(indptr[i], indptr[i + 1]):
            b = j[e]
            r = _offset(pts, i, b, x)
            mj = m[b]
            c = 4.0 * mi * mj / (mi + mj) if harmonic else mi + mj
            v = c * (vol[b] * (sf * _shape(r / h, code, dim)[1]))
            if with_moment:
                for a in range(dim):
                    v -= moment[i, a] * w[e, a]
            out[e] = v * kappa[i]
