"""The frame of a medium on a cloud: the metric of its mean tensor, its anisotropy and the box
(theory §12.1).

Mbar = exp(mean_I log M_I) is the log-Euclidean mean of the tensors, S = Mbar^(-1/2) (det S = 1)
the metric in which the Voronoi cells of :mod:`anisph.operators.voronoi` are built and
cond(Mbar) how far they stretch. A part of a distributed cloud takes them from the whole cloud
(:class:`Frame`), from sums over the parts (:func:`log_sum`), so that its cells are the whole
cloud's. :func:`anisph.operators.auto.choose` reads the same quantities.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .jump_fit import FitSolver

BOX_TOLERANCE = 1e-9
"""A particle within this fraction of the box's extent of a box face lies on it."""


@dataclass(frozen=True, eq=False)
class Frame:
    """What the cells of a part of a cloud take from the whole cloud, so that the cells of the
    part's inner particles are those of the whole (:mod:`anisph.parallel` builds each rank's rows
    on its particles and their ghosts).

    Attributes
    ----------
    metric : (d, d) S of the whole cloud (:func:`metric_of` its log-Euclidean mean tensor)
    anisotropy : cond(Mbar) of the whole cloud (:func:`anisotropy_of`): how far the clipping
        mirrors
    lower, upper : (d,) the whole cloud's bounding box, the box the cells are clipped to
    lattice : whether the whole cloud's cells are the boxes of a tensor grid (no triangulation,
        :func:`anisph.operators.voronoi.lattice_cells`)
    ids, owned : the part's particles' global numbers and those whose rows it owns (the jump
        fit's equations, :func:`anisph.operators.jump_fit.fit`); None: all, numbered in order
    fit_solver : solves the jump fit's least-change problem of the whole cloud from the parts'
        pieces (None: :func:`anisph.operators.jump_fit.solve_fit` on this part's)
    reduce : reduce(value, op) over every part (:attr:`anisph.operators.base.Part.reduce`), for
        what an assembly takes from the whole cloud at each pressure (ntpfa's round-off
        threshold); None: this part alone
    """

    metric: NDArray[np.float64]
    anisotropy: float
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    lattice: bool
    ids: NDArray[np.int64] | None = None
    owned: NDArray[np.bool_] | None = None
    fit_solver: FitSolver | None = None
    reduce: Callable[[Any, str], Any] | None = None


def log_sum(tensors: NDArray[np.float64]) -> NDArray[np.float64]:
    """sum_I log M_I, (d, d) (matrix logarithms, from the eigendecompositions): the log-Euclidean
    mean of a cloud in parts is the sum of their sums over the number of particles."""
    w, v = np.linalg.eigh(tensors)
    return np.einsum("nab,nb,ncb->ac", v, np.log(w), v)


def log_mean(tensors: NDArray[np.float64]) -> NDArray[np.float64]:
    """log Mbar = mean_I log M_I, (d, d): the log-Euclidean mean tensor's logarithm."""
    return log_sum(tensors) / len(tensors)


def anisotropy_defect(tensors: NDArray[np.float64], metric: NDArray[np.float64]) -> float:
    """max_I cond(S M_I S) - 1: zero where every M_I is a multiple of the mean tensor (the faces
    are then M-orthogonal)."""
    eig = np.linalg.eigvalsh(np.einsum("ab,nbc,cd->nad", metric, tensors, metric))
    return float(np.max(eig[:, -1] / eig[:, 0]) - 1.0)


def metric_anisotropy(tensors: NDArray[np.float64]) -> float:
    """Condition number of the log-Euclidean mean tensor Mbar (the stretch of the metric,
    squared)."""
    return anisotropy_of(log_mean(tensors))


def anisotropy_of(log_mean: NDArray[np.float64]) -> float:
    """cond(Mbar) = exp(lambda_max - lambda_min) of log Mbar = ``log_mean`` (d, d)."""
    lw = np.linalg.eigvalsh(log_mean)
    return float(np.exp(lw[-1] - lw[0]))


def metric_transform(tensors: NDArray[np.float64]) -> NDArray[np.float64]:
    """S = Mbar^(-1/2), Mbar = exp(mean_I log M_I) (log-Euclidean mean), normalised to det S = 1
    times a power of the mean scale so that S is dimensionless up to a scalar.

    Parameters
    ----------
    tensors : (N, d, d) SPD tensors

    Returns
    -------
    (d, d) symmetric positive definite S with S Mbar S = c I.
    """
    return metric_of(log_mean(tensors))


def metric_of(log_mean: NDArray[np.float64]) -> NDArray[np.float64]:
    """S = Mbar^(-1/2) with det S = 1 from log Mbar = ``log_mean`` (d, d), as
    :func:`metric_transform`."""
    lw, lv = np.linalg.eigh(log_mean)
    # Only the shape of Mbar matters (a scalar factor scales every T_IJ and V~_I alike): the
    # metric keeps det S = 1, so y is a volume-preserving stretch of r.
    lw = lw - lw.mean()
    return (lv * np.exp(-0.5 * lw)) @ lv.T


def box_faces(
    pts: NDArray[np.float64],
    lower: NDArray[np.float64] | None = None,
    upper: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_]]:
    """The bounding box (lo, hi) of the points (or the box ``lower``, ``upper``: the whole
    cloud's, for a part of it) and which points lie on its low and high face of each axis, (N, d)
    masks (within BOX_TOLERANCE of the extent)."""
    lo = pts.min(axis=0) if lower is None else np.asarray(lower, dtype=np.float64)
    hi = pts.max(axis=0) if upper is None else np.asarray(upper, dtype=np.float64)
    tol = BOX_TOLERANCE * float(np.max(hi - lo))
    return lo, hi, np.abs(pts - lo) <= tol, np.abs(pts - hi) <= tol
