"""anisph: meshless (SPH) discretisation of -div(M grad p) for anisotropic, heterogeneous media.

The packages follow the data flow, and each imports only from the ones before it:

    core -> operators -> system -> io -> reference -> cases -> analysis -> cli

``core`` (particles, pairs, kernels, SPH sums), ``operators`` (one module per scheme), ``system``
(problem, boundary rows, linear solve, the :func:`solve` driver), ``io`` (files, reservoir grids
and figures), ``reference`` (TPFA on reservoir grids), ``cases`` (named problems and TOML case
files), ``analysis`` (errors, convergence, monotonicity), ``cli`` (the ``anisph`` command).
The names below are the public API.
"""

import sys
from importlib.metadata import PackageNotFoundError, version

from . import cases, reference
from .analysis import monotonicity
from .analysis.errors import errors
from .cases.casefile import load_case
from .core import domains, kernels, sph
from .core.cloud import ParticleCloud, jitter, lattice, shepard_volumes, smooth_map
from .core.exceptions import AnisphWarning, SolverError
from .core.fill import fill
from .core.sph import Geometry
from .core.tensors import TensorField
from .io.cornerpoint import CornerPointGrid
from .io.fvca5 import read_fvca5
from .io.grids import CartesianGrid
from .io.points import read_cloud, write
from .io.reservoir import read_grid
from .io.surfaces import read_domain
from .operators import SCHEMES, assemble
from .system.driver import solve
from .system.options import Discretisation, SolverOptions
from .system.problem import Problem
from .system.solution import Solution
from .system.wells import WellCondition

try:
    __version__ = version("anisph")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

# The API's module names (anisph.sph, anisph.kernels, anisph.monotonicity) are their homes, so
# that ``from anisph.sph import gradient_matrix`` works as ``anisph.sph.gradient_matrix`` does.
for _name, _module in (("sph", sph), ("kernels", kernels), ("monotonicity", monotonicity)):
    sys.modules.setdefault(f"{__name__}.{_name}", _module)
del _name, _module


__all__ = [
    "SCHEMES",
    "AnisphWarning",
    "CartesianGrid",
    "CornerPointGrid",
    "Discretisation",
    "Geometry",
    "ParticleCloud",
    "Problem",
    "Solution",
    "SolverError",
    "SolverOptions",
    "TensorField",
    "WellCondition",
    "__version__",
    "assemble",
    "cases",
    "domains",
    "errors",
    "fill",
    "jitter",
    "kernels",
    "lattice",
    "load_case",
    "monotonicity",
    "read_cloud",
    "read_domain",
    "read_fvca5",
    "read_grid",
    "reference",
    "shepard_volumes",
    "smooth_map",
    "solve",
    "sph",
    "write",
]
