"""Smoothing lengths: one for the whole cloud, or one per particle from its local spacing
(theory §15.3).

``"uniform"``: h = eta dx everywhere (dx the cloud's spacing). ``"variable"``: h_I = eta s_I with
s_I = (mean of V_J over the SPACING_NEIGHBOURS nearest particles J, I included)^(1/d), the local
spacing the volumes give, and no shorter than the support needs to reach those neighbours
(:func:`smoothing_lengths`); a pair's kernel takes h_IJ = (h_I + h_J) / 2, so that W_IJ = W_JI and
every pair sum stays symmetric. ``"auto"`` takes "variable" where one smoothing length would leave
the coarsest particles without neighbours: where the widest interior spacing V_I^(1/d) exceeds
VARIABLE_REACH max(eta, 1) dx (a strongly graded cloud, :func:`graded`); else "uniform", which
keeps the compiled kernels and, on a mildly graded cloud, the smaller error (its h is smaller
where the cloud is coarse).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from .cloud import ParticleCloud

SMOOTHINGS = ("uniform", "variable", "auto")
"""The smoothing lengths a :class:`~anisph.core.sph.Geometry` takes (module docstring)."""

DEFAULT_SMOOTHING = "auto"
"""The smoothing of every driver unless one is named."""

VARIABLE_REACH = 1.2
"""``"auto"`` takes variable smoothing lengths where the widest interior spacing exceeds this
many times h = eta dx: the support 2h then spans less than 5/3 of it. Chosen between the widest
spacing of jittered lattices and that of the mildest graded cloud on which one length fails at
full-moment's eta (benchmarks/README.md, issue 26's section)."""

SPACING_NEIGHBOURS = {1: 3, 2: 9, 3: 27}
"""Particles (the particle included) whose mean volume gives its local spacing: a boundary
particle's half cell counts with its neighbours' whole ones."""


def check_smoothing(smoothing: str) -> str:
    """``smoothing`` if it is one of :data:`SMOOTHINGS`; ValueError naming it otherwise."""
    if smoothing not in SMOOTHINGS:
        raise ValueError(f"smoothing must be one of {', '.join(SMOOTHINGS)}, got {smoothing!r}")
    return smoothing


def widest_spacing(
    volumes: NDArray[np.float64], boundary: NDArray[np.bool_], spacing: float, dim: int
) -> float:
    """max of V_I^(1/d) over the interior particles, in units of the cloud's ``spacing`` (0 for a
    cloud without interior particles)."""
    inner = volumes[~boundary]
    return float(inner.max() ** (1.0 / dim) / spacing) if len(inner) else 0.0


def resolve(smoothing: str, cloud: ParticleCloud, eta: float) -> str:
    """The smoothing in effect, "uniform" or "variable": ``smoothing``, with "auto" decided on
    ``cloud`` at ``eta`` (module docstring)."""
    check_smoothing(smoothing)
    if smoothing != "auto":
        return smoothing
    widest = widest_spacing(cloud.volumes, cloud.boundary, cloud.spacing, cloud.dim)
    return "variable" if graded(widest, eta) else "uniform"


def graded(widest: float, eta: float) -> bool:
    """Whether "auto" takes variable lengths: the widest interior spacing (in dx) exceeds
    VARIABLE_REACH max(eta, 1) dx. A support below 2 dx (eta < 1) is a lattice's choice, a stencil
    of the nearest neighbours alone, which one length keeps."""
    return widest > VARIABLE_REACH * max(eta, 1.0)


def smoothing_lengths(cloud: ParticleCloud, eta: float, support: float) -> NDArray[np.float64]:
    """h_I = max(eta s_I, r_I / support), (N,): eta times the local spacing s_I = (mean of V_J
    over the SPACING_NEIGHBOURS nearest particles J, I included)^(1/d), at least so long that the
    support reaches the particle's SPACING_NEIGHBOURS - 1 nearest neighbours (r_I the distance to
    the farthest of them): a corner's quarter cell would otherwise leave it too few for a
    quadratic fit at small eta."""
    reach, spacing = _nearest(cloud)
    return np.maximum(eta * spacing, reach / support)


def _nearest(cloud: ParticleCloud) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The distance to the farthest of the SPACING_NEIGHBOURS nearest particles (I included) and
    the local spacing s_I, each (N,)."""
    k = min(SPACING_NEIGHBOURS[cloud.dim], cloud.n)
    distance, nearest = cKDTree(cloud.points).query(cloud.points, k=k)
    nearest = np.asarray(nearest).reshape(cloud.n, k)
    distance = np.asarray(distance).reshape(cloud.n, k)
    return distance[:, -1], np.mean(cloud.volumes[nearest], axis=1) ** (1.0 / cloud.dim)
