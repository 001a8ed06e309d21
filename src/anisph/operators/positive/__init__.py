"""Positive stencils by linear programming (theory §5.5): the machinery shared by MFDM rows
(:mod:`anisph.operators.mfdm`) and positive Neumann rows (:mod:`anisph.system.neumann`).

:mod:`~anisph.operators.positive.stencils`
    the driver: constraint sets at growing radii per row, the NNLS fallback, the result
:mod:`~anisph.operators.positive.moments`
    the constraint rows (monomials of the offsets, flux columns) and the LP costs
:mod:`~anisph.operators.positive.reduction`
    Selling's and Voronoi's lattice reduction of a tensor, the width of its lattice stencil
:mod:`~anisph.operators.positive.candidates`
    candidate neighbourhoods: pairs, kd-tree radii, the metric's ellipse
:mod:`~anisph.operators.positive.boundary`
    a box domain's conditions, its boundary points and flux columns
:mod:`~anisph.operators.positive.cache`
    the stencil cache: quantised hashing of candidate rows, exact key lookup
:mod:`~anisph.operators.positive.backends`
    the LP solvers: compiled simplex, HiGHS, linprog
:mod:`~anisph.operators.positive.batches`
    one stage of LPs: grouped, chunked over workers, verified, polished
"""

from __future__ import annotations

from .backends import BACKENDS
from .batches import PARALLEL_MIN_LPS
from .boundary import DIRICHLET, FLUX, BoxBoundary
from .moments import moment_indices
from .reduction import DEFAULT_MAX_RADIUS, default_max_radius, selling, stencil_width
from .stencils import RADIUS_GROWTH, default_processes, positive_stencils, radii

__all__ = [
    "BACKENDS",
    "DEFAULT_MAX_RADIUS",
    "DIRICHLET",
    "FLUX",
    "PARALLEL_MIN_LPS",
    "RADIUS_GROWTH",
    "BoxBoundary",
    "default_max_radius",
    "default_processes",
    "moment_indices",
    "positive_stencils",
    "radii",
    "selling",
    "stencil_width",
]
