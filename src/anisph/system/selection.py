"""Which particles a boundary flux sums over: the ``where`` of
:meth:`anisph.system.solution.Solution.boundary_flux` (and of its distributed twin) as a mask."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .problem import Problem

Where = str | ArrayLike | Callable[[NDArray[np.float64]], ArrayLike]
"""A selection of particles: a name of :data:`NAMED`, a boolean mask, particle indices, or a
callable(points) returning a mask."""

NAMED = ("dirichlet", "neumann", "boundary")
"""The named selections: the Dirichlet particles, the Neumann ones, both (every particle that is
not an unknown)."""


def selected(
    where: Where,
    problem: Problem,
    index: NDArray[np.int64] | None = None,
    n_total: int | None = None,
) -> NDArray[np.bool_]:
    """The mask (n,) of the particles of ``problem`` that ``where`` selects.

    Parameters
    ----------
    where : "dirichlet", "neumann", "boundary" (``problem.dirichlet_mask``,
        ``problem.neumann_mask``, ``~problem.unknown_mask``), a boolean mask (n,) of the problem's
        particles, integer indices of particles, or a callable(points) returning such a mask
    problem : a :class:`~anisph.system.problem.Problem` (or a rank's
        :class:`~anisph.parallel.problem.LocalProblem`): its cloud and condition masks
    index : (n,) the particles' rows in the whole problem, which integer indices refer to (a
        rank's part of a distributed problem); None: the particles themselves, 0..n-1
    n_total : the number of particles of the whole problem (None: n), the range of the indices

    Raises
    ------
    ValueError
        An unknown name, a mask of the wrong shape, indices outside 0..n_total-1.
    TypeError
        An array that is neither boolean nor integer.
    """
    n = problem.cloud.n
    if isinstance(where, str):
        named = {
            "dirichlet": problem.dirichlet_mask,
            "neumann": problem.neumann_mask,
            "boundary": ~problem.unknown_mask,
        }
        if where not in named:
            raise ValueError(
                f"where must be {', '.join(map(repr, NAMED))}, a mask, indices or a callable, "
                f"got {where!r}"
            )
        return named[where]
    raw = np.asarray(where(problem.cloud.points) if callable(where) else where)
    if raw.dtype == bool:
        if raw.shape != (n,):
            raise ValueError(f"where: a mask must have shape ({n},), got {raw.shape}")
        return raw
    if not np.issubdtype(raw.dtype, np.integer):
        raise TypeError(f"where must be a boolean mask or integer indices, got {raw.dtype}")
    total = n if n_total is None else n_total
    if raw.size and (raw.min() < 0 or raw.max() >= total):
        raise ValueError(f"where: particle indices must lie in 0..{total - 1}")
    if index is None:
        mask = np.zeros(n, dtype=bool)
        mask[raw] = True
        return mask
    return np.isin(index, raw)
