"""The runtime of the compiled kernels: the switch, the threads, and how a kernel is compiled and
called.

Unless the environment variable ``ANISPH_NUMBA`` is ``0`` the kernels run (:func:`enabled`);
otherwise the numpy/scipy code next to each caller runs. Each kernel is written once for every
dimension, as a serial loop over a range of rows that releases the GIL; :func:`in_threads` runs the
ranges of a call on a pool of ``NUMBA_NUM_THREADS`` threads. (numba's ``parallel=True`` would do
the same at about 1.5 s more compile time per kernel: the first ``anisph run`` of a fresh install
compiled for 28 s with it, benchmarks/README.md.) The kernels, compiled by ``jit_kernel`` and
``jit_helper``, compile on first use, each the first time it runs, and are cached on disk
(``cache=True``: next to their module, or under ``NUMBA_CACHE_DIR``).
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


def chunks(n: int, per_thread: int = CHUNKS_PER_THREAD) -> NDArray[np.int64]:
    """Bounds of the chunks of range(n), (count + 1,): ``per_thread`` chunks per thread, count =
    max(1, min(n, per_thread threads)), of equal length to one row."""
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


def call(kernel: Callable[..., Any], *args: Any) -> Any:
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


def in_threads(
    kernel: Callable[..., Any], n: int, *args: Any, bounds: Sequence[int] | None = None
) -> list[Any]:
    """``[kernel(lo, hi, *args) for each chunk lo:hi of range(n)]``, the chunks run on the thread
    pool.

    ``bounds`` gives the chunks (default: :data:`CHUNKS_PER_THREAD` per thread); small calls
    (n < :data:`THREADED_MIN`, or one thread) run as one chunk in the calling thread unless
    ``bounds`` is given. The kernels release the GIL (``nogil``), so the chunks run concurrently;
    the first chunk of a call that compiles runs in the calling thread (:func:`call`).
    """
    global _POOL
    if bounds is None:
        if n < THREADED_MIN or threads() == 1:
            return [call(kernel, 0, n, *args)]
        bounds = chunks(n)
    spans = [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]
    first = call(kernel, spans[0][0], spans[0][1], *args)
    if len(spans) == 1 or threads() == 1:
        return [first] + [kernel(a, b, *args) for a, b in spans[1:]]
    if _POOL is None:
        _POOL = ThreadPoolExecutor(max_workers=threads(), thread_name_prefix="anisph")
    return [first, *_POOL.map(lambda span: kernel(span[0], span[1], *args), spans[1:])]


# The kernels: serial loops over the rows lo:hi (or pairs) of one chunk, GIL released. The helpers
# of their inner loops are inlined into them. Compiled through numba's parallel pipeline with
# every parallel transformation off: no loop becomes a parallel one (so no gufunc is built, which
# is what costs parallel=True its compile time), but the pipeline's IR clean-up of the inlined
# helpers makes the loops 3-4x faster than the plain pipeline's (the compact 2h product of a 1e6
# lattice: 8 s with numba's prange, 24 s plain, as fast as prange here; benchmarks/README.md).
# numba warns that nothing was parallelised, which is the point: :func:`call` compiles each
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

jit_kernel = numba.njit(
    cache=True, nogil=True, error_model="numpy", parallel=_NO_PARALLEL_TRANSFORMS
)
"""Decorator of the kernels (serial loops over the rows lo:hi of a chunk, run by
:func:`in_threads`)."""

jit_helper = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
"""Decorator of the helpers of the kernels' inner loops (inlined into each kernel)."""
