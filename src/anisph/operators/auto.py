"""The default scheme: chosen from the medium and the cloud (theory §12.4).

- ``high-order`` where M is smooth (no neighbouring particles whose tr M differ by more than
  :data:`JUMP_RATIO`) in 1D and 2D: the degree-4 least-squares fit, fourth order in p and u
  for any smooth tensor field, not monotone; ``full-moment`` there in 3D (second order): the
  degree-4 fit's 34 unknowns need some 120 neighbours per particle, 8x full-moment's assembly
  time per particle, and at 1e6 particles a matrix of 1.2e8 entries (:data:`HIGH_ORDER_DIMS`);
  except, in every dimension, where M is a multiple of one tensor
  more anisotropic than :data:`STRONG` (FVCA5 test 3, the wells case): there ``voronoi``,
  monotone and second order in p;
- ``voronoi`` where M jumps and voronoi is consistent for it: M a scalar multiple of its mean
  tensor (isotropic media of any contrast) or diagonal in the axes (reservoir grids; on lattices
  it is TPFA), in 2D or 3D on a box or the cloud's own domain; conservative and monotone at any
  contrast;
- ``voronoi`` on a cloud that carries its grid's cells (a reservoir grid's cloud): the grid's
  own faces, two-point fluxes (TPFA on the grid), whatever the medium;
- ``ntpfa`` where M jumps and neither holds (its anisotropy varies in direction), in 2D or 3D on
  a box or the cloud's own domain: nonlinear two-point fluxes, conservative, monotone and
  consistent for full tensors;
- ``brookshaw`` with an :class:`~anisph.core.exceptions.AnisphWarning` where M jumps and no cell
  scheme applies (1D, or boundary particles off the bounding box of a cloud without a domain):
  monotone and conservative, but not consistent in the anisotropic part.

``anisph run`` keeps the talk's scheme (lukyanov-vuik), which stays available by name.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from ..core.cloud import ParticleCloud
from ..core.exceptions import AnisphWarning
from ..core.tensors import TensorField
from .base import Part
from .frame import (
    anisotropy_defect,
    anisotropy_of,
    box_faces,
    metric_anisotropy,
    metric_of,
    metric_transform,
)
from .voronoi.walls import clipping_domain

ISOTROPY_TOL = 1e-8
"""Largest cond(S M_I S) - 1 for which M counts as a multiple of its mean tensor."""

DIAGONAL_TOL = 1e-12
"""Largest |M_ab| / sqrt(M_aa M_bb), a != b, for which M counts as diagonal."""

STRONG = 10.0
"""Condition number of a smooth medium's mean tensor above which voronoi (monotone) is chosen where
it is consistent (M a multiple of the mean tensor): the kernel schemes overshoot there (FVCA5
test 3 at 1e-3)."""

JUMP_RATIO = 2.0
"""Neighbouring particles whose tr M differ by more than this factor see a jump."""

HIGH_ORDER_DIMS = (1, 2)
"""The dimensions where a smooth medium takes ``high-order`` (elsewhere ``full-moment``): its
time to accuracy and its cost at 1e6 particles are in benchmarks/README.md (issue 28)."""


@dataclass(frozen=True)
class Medium:
    """What :func:`decide` reads of a medium on a cloud.

    Attributes
    ----------
    dim : the cloud's dimension
    box : whether the cells can be clipped (voronoi applies): the cloud has a domain
        (:attr:`ParticleCloud.domain`) or every boundary particle lies on its bounding box
    jumps : whether some particle's tr M differs from one of its 2d nearest neighbours' by more
        than :data:`JUMP_RATIO`
    defect : max_I cond(S M_I S) - 1 against the log-Euclidean mean tensor
        (:func:`anisph.operators.frame.anisotropy_defect`)
    anisotropy : cond(Mbar) (:func:`anisph.operators.frame.metric_anisotropy`)
    coupling : max_I,a!=b |M_ab| / sqrt(M_aa M_bb) (0 for a diagonal field)
    cells : whether the cloud carries its grid's cells (:attr:`ParticleCloud.cells`)
    """

    dim: int
    box: bool
    jumps: bool
    defect: float
    anisotropy: float
    coupling: float
    cells: bool = False

    @classmethod
    def of(cls, cloud: ParticleCloud, mobility: Any) -> Medium:
        """The medium ``mobility`` (anything :meth:`TensorField.coerce` accepts) on ``cloud``."""
        field = TensorField.coerce(mobility)
        # A constant field's measures are those of its one tensor (at 1e6 particles the
        # per-particle eigen-decompositions took a second).
        tensors = field.evaluate(cloud.points[:1] if field.is_constant else cloud.points)
        return cls(
            dim=cloud.dim,
            box=_on_box(cloud),
            jumps=not field.is_constant
            and _jumps(cloud.points, np.trace(tensors, axis1=1, axis2=2)),
            defect=anisotropy_defect(tensors, metric_transform(tensors)),
            anisotropy=metric_anisotropy(tensors),
            coupling=coupling(tensors),
            cells=cloud.cells is not None,
        )

    @classmethod
    def of_part(
        cls,
        part: Part,
        boundary: NDArray[np.bool_],
        cells: bool = False,
        domain: bool = False,
    ) -> Medium:
        """:meth:`of` the whole cloud from a part of it (collective): sums, extremes and flags
        over the parts' owned particles; the jump test's nearest neighbours among the part's
        particles and ghosts. ``boundary``: the part's boundary mask; ``domain``: whether the
        cloud has a domain."""
        points, tensors, own = part.points, part.tensors, part.owned
        mine = np.ascontiguousarray(tensors[own])
        d = points.shape[1]
        trace = np.trace(tensors, axis1=1, axis2=2)
        jumps = False
        if own.any():
            k = min(part.n, 2 * d + 1)
            _, nearest = cKDTree(points).query(points[own], k=k)
            ratio = trace[nearest] / trace[own][:, None]
            jumps = bool(np.max(np.maximum(ratio, 1.0 / ratio)) > JUMP_RATIO)
        mean = part.log_mean
        metric = metric_of(mean)
        low, high = part.box
        own_points = points[own]
        _, _, on_low, on_high = box_faces(own_points, low, high)
        on_box = domain or bool((on_low | on_high).any(axis=1)[boundary[own]].all())
        defect = anisotropy_defect(mine, metric) if len(mine) else -1.0
        return cls(
            dim=d,
            box=bool(part.reduce(on_box, "and")),
            jumps=bool(part.reduce(jumps, "or")),
            defect=float(part.reduce(defect, "max")),
            anisotropy=anisotropy_of(mean),
            coupling=float(part.reduce(coupling(mine) if len(mine) else 0.0, "max")),
            cells=cells,
        )


def choose(cloud: ParticleCloud, mobility: Any) -> tuple[str, str]:
    """The scheme for ``mobility`` on ``cloud`` and the reason, as the module docstring says:
    :func:`decide` on :meth:`Medium.of`.

    Parameters
    ----------
    cloud : ParticleCloud
    mobility : anything :meth:`TensorField.coerce` accepts

    Returns
    -------
    (scheme, reason)
    """
    if cloud.cells is not None:
        # The grid's cells decide alone (theory §13): none of the medium's measures is needed.
        return decide(Medium(cloud.dim, True, False, 0.0, 1.0, 0.0, cells=True))
    return decide(Medium.of(cloud, mobility))


def decide(medium: Medium) -> tuple[str, str]:
    """The scheme for ``medium`` and the reason (the module docstring's rules); warns where M
    jumps and no cell scheme applies."""
    if medium.cells:
        return "voronoi", (
            "the cloud carries its grid's cells: voronoi takes their faces (two-point fluxes on "
            "the grid, conservative and monotone)"
        )
    box = medium.box and medium.dim in (2, 3)
    defect = medium.defect
    if not medium.jumps:
        if box and defect <= ISOTROPY_TOL and medium.anisotropy > STRONG:
            return "voronoi", (
                "M is a strongly anisotropic multiple of one tensor: voronoi is monotone and "
                "second order in p there (the kernel schemes overshoot)"
            )
        if medium.dim in HIGH_ORDER_DIMS:
            return "high-order", (
                "M is smooth: high-order's degree-4 least-squares fit is fourth order in p and u"
            )
        return "full-moment", (
            "M is smooth: full-moment is second order in p and u (high-order's degree-4 fit costs "
            "too much per particle in 3D; it is available by name)"
        )
    if box and defect <= ISOTROPY_TOL:
        return "voronoi", "M jumps and is a multiple of its mean tensor: voronoi is consistent"
    if box and medium.coupling <= DIAGONAL_TOL:
        return "voronoi", "M jumps and is diagonal: voronoi is consistent on lattices (TPFA)"
    if box:
        return "ntpfa", (
            f"M jumps and its anisotropy varies in direction (cond(S M S) - 1 up to {defect:.3g} "
            "against the mean tensor): ntpfa's nonlinear two-point fluxes are conservative, "
            "monotone and consistent there"
        )
    warnings.warn(
        "M jumps and no cell scheme applies (1D, or boundary particles off the bounding box of a "
        "cloud without a domain: anisph.fill gives a cloud its domain): the default "
        "scheme 'brookshaw' is monotone and conservative there, but not consistent in the "
        "anisotropic part; compare with scheme='mfdm' (positive stencils) or "
        "scheme='full-moment' (consistent, not monotone)",
        AnisphWarning,
        stacklevel=4,
    )
    return (
        "brookshaw",
        "M jumps and no cell scheme applies: 1D, or boundary particles off the box of a cloud "
        "without a domain (warned)",
    )


def coupling(tensors: NDArray[np.float64]) -> float:
    """max over the particles and a != b of |M_ab| / sqrt(M_aa M_bb), tensors (N, d, d)."""
    d = tensors.shape[1]
    diag = np.einsum("naa->na", tensors)
    off = tensors - diag[:, :, None] * np.eye(d)[None]
    return float(np.max(np.abs(off) / np.sqrt(diag[:, :, None] * diag[:, None, :])))


def _on_box(cloud: ParticleCloud) -> bool:
    if cloud.domain is not None or clipping_domain(cloud) is not None:
        return True
    _, _, on_low, on_high = box_faces(cloud.points)
    return bool((on_low | on_high).any(axis=1)[cloud.boundary].all())


def _jumps(points: NDArray[np.float64], trace: NDArray[np.float64]) -> bool:
    k = min(len(points), 2 * points.shape[1] + 1)
    _, nearest = cKDTree(points).query(points, k=k)
    ratio = trace[nearest] / trace[:, None]
    return bool(np.max(np.maximum(ratio, 1.0 / ratio)) > JUMP_RATIO)
