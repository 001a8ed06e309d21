"""Smoothing lengths: one for the whole cloud, or one per particle from its local spacing
(theory §15.3).

``"uniform"``: h = eta dx everywhere (dx the cloud's spacing). ``"variable"``: h_I = eta s_I with
s_I = (mean of V_J over the SPACING_NEIGHBOURS nearest particles J, I included)^(1/d), the local
spacing the volumes give, no shorter than the support needs to reach those neighbours, and grown
where they are still degenerate for a quadratic fit (a thin layer under wide cells, the edge of a
grid whose cells are 10:1; :func:`starting_lengths`, :func:`grown_lengths`, applied by
:class:`~anisph.core.sph.Geometry` on its pairs); a pair's kernel takes h_IJ = (h_I + h_J) /
2, so that W_IJ = W_JI and every pair sum stays symmetric. ``"auto"`` takes "variable" where one
smoothing length would leave the coarsest particles without neighbours: where the widest interior
spacing V_I^(1/d) exceeds VARIABLE_REACH max(eta, 1) dx (a strongly graded cloud, :func:`graded`,
decided here by :func:`resolve`), or, at eta >= 1, where one length leaves some particle's
quadratic fit singular (decided on the pairs by :class:`~anisph.core.sph.Geometry`); else
"uniform", the cheaper (one search radius, no lengths to find) and, on a mildly graded cloud, the
more accurate (its h is smaller where the cloud is coarse).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from .cloud import ParticleCloud
from .kernels import Kernel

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


GROWTH = 1.25
"""Factor by which :func:`grown_lengths` lengthens h_I, step by step, while the particle's
neighbours are degenerate."""

GROWTH_STEPS = 16
"""Most lengthening steps (1.25^16 = 35: a layer 35 times thinner than its cells are wide)."""

RCOND_FIT = 1e-8
"""lambda_min / lambda_max of the quadratic fit's normal matrix (offsets over h_I) below which
:func:`grown_lengths` lengthens h_I: 1e4 times the geometry's failure threshold, so that a
grown support is well posed, not merely non-singular; a full support's ratio is 1e-2."""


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


def starting_lengths(cloud: ParticleCloud, eta: float, support: float) -> NDArray[np.float64]:
    """max(eta s_I, r_I / support), (N,): s_I = (mean of V_J over the SPACING_NEIGHBOURS nearest
    particles J, I included)^(1/d) the local spacing, r_I the distance to the farthest of those
    neighbours, so that the support reaches them (a corner's quarter cell would otherwise keep
    too few for a quadratic fit at small eta)."""
    reach, spacing = _nearest(cloud)
    return np.maximum(eta * spacing, reach / support)


def grown_lengths(
    cloud: ParticleCloud,
    h: NDArray[np.float64],
    kernel: Kernel,
    rows: NDArray[np.int64],
    rcond: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """``h`` (a copy) with the lengths of degenerate fits grown, checking ``rows`` first.

    At most GROWTH_STEPS times, every particle of ``rows`` whose normal matrix A_I = sum_J V_J
    W(r_IJ, h_IJ) phi_IJ phi_IJ^T, phi_IJ = (s, s_a s_b for a <= b), s = x_IJ / h_I, has
    lambda_min / lambda_max < RCOND_FIT (:func:`fit_rcond`; ``rcond``: those of ``rows``
    already known) takes h_I <- GROWTH h_I and stays in ``rows``: where the nearest neighbours
    all lie in one plane (a thin layer's cells beside thick ones, a grid's edge) the support grows
    until it reaches out of it. Only those particles' rows are searched again.
    """
    h = np.array(h, dtype=np.float64)
    for _ in range(GROWTH_STEPS):
        ratio = fit_rcond(cloud, h, kernel, rows) if rcond is None else rcond
        rcond = None
        rows = rows[~(ratio >= RCOND_FIT)]
        if not len(rows):
            break
        h[rows] *= GROWTH
    return h


def fit_rcond(
    cloud: ParticleCloud, h: NDArray[np.float64], kernel: Kernel, rows: NDArray[np.int64]
) -> NDArray[np.float64]:
    """lambda_min / lambda_max of the quadratic fit's normal matrix A_I of each particle in
    ``rows`` (:func:`grown_lengths`), at the pairs r_IJ < support (h_I + h_J) / 2; 0 where
    A_I vanishes."""
    pts = cloud.points
    # A pair within support h_IJ of I lies within support (h_I + max h) / 2 of it.
    balls = cKDTree(pts).query_ball_point(
        pts[rows], 0.5 * kernel.support * (h[rows] + h.max()), return_sorted=False
    )
    counts = np.fromiter((len(b) for b in balls), dtype=np.int64, count=len(rows))
    row = np.repeat(np.arange(len(rows)), counts)
    other = np.concatenate([np.asarray(b, dtype=np.int64) for b in balls])
    i = rows[row]
    x = pts[other] - pts[i]
    r = np.sqrt(np.einsum("pk,pk->p", x, x))
    h_pair = 0.5 * (h[i] + h[other])
    keep = (r > 0) & (r < kernel.support * h_pair)
    row, other, i, x, r, h_pair = row[keep], other[keep], i[keep], x[keep], r[keep], h_pair[keep]
    omega = cloud.volumes[other] * kernel.value(r, h_pair)
    phi = quadratic_monomials(x / h[i][:, None])
    return spread(normal_matrices(row, omega, phi, len(rows)))


def quadratic_monomials(s: NDArray[np.float64]) -> list[NDArray[np.float64]]:
    """phi = (s_a, s_a s_b for a <= b): the quadratic fit's monomials of the scaled offsets s
    (P, d), k = d (d + 3) / 2 arrays of (P,)."""
    d = s.shape[1]
    return [s[:, a] for a in range(d)] + [s[:, a] * s[:, b] for a in range(d) for b in range(a, d)]


def normal_matrices(
    row: NDArray[np.integer], omega: NDArray[np.float64], phi: list[NDArray[np.float64]], n: int
) -> NDArray[np.float64]:
    """A_I = sum over the pairs of row I of omega phi phi^T, (n, k, k)."""
    k = len(phi)
    normal = np.empty((n, k, k))
    for m in range(k):
        wphi = omega * phi[m]
        for q in range(m, k):
            normal[:, m, q] = np.bincount(row, wphi * phi[q], minlength=n)
            normal[:, q, m] = normal[:, m, q]
    return normal


def spread(normal: NDArray[np.float64]) -> NDArray[np.float64]:
    """lambda_min / lambda_max of each symmetric matrix of ``normal`` (n, k, k); 0 where it
    vanishes."""
    lam = np.linalg.eigvalsh(normal)
    top = np.where(lam[:, -1] > 0, lam[:, -1], 1.0)
    return np.where(lam[:, -1] > 0, lam[:, 0] / top, 0.0)


def _nearest(cloud: ParticleCloud) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The distance to the farthest of the SPACING_NEIGHBOURS nearest particles (I included) and
    the local spacing s_I, each (N,)."""
    k = min(SPACING_NEIGHBOURS[cloud.dim], cloud.n)
    distance, nearest = cKDTree(cloud.points).query(cloud.points, k=k, workers=-1)
    nearest = np.asarray(nearest).reshape(cloud.n, k)
    distance = np.asarray(distance).reshape(cloud.n, k)
    return distance[:, -1], np.mean(cloud.volumes[nearest], axis=1) ** (1.0 / cloud.dim)
