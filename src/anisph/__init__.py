"""anisph: meshless (SPH) discretisation of -div(M grad p) for anisotropic, heterogeneous media."""

from importlib.metadata import PackageNotFoundError, version

from . import cases, kernels, monotonicity, sph, study
from .cloud import ParticleCloud, jitter, lattice, shepard_volumes, smooth_map
from .exceptions import AnisphWarning, SolverError
from .fvca5 import read_fvca5
from .io import read_cloud, write
from .operators import SCHEMES, assemble
from .problem import Problem
from .solution import Solution, errors
from .solve import solve
from .sph import Geometry
from .tensors import TensorField

try:
    __version__ = version("anisph")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

__all__ = [
    "SCHEMES",
    "AnisphWarning",
    "Geometry",
    "ParticleCloud",
    "Problem",
    "Solution",
    "SolverError",
    "TensorField",
    "__version__",
    "assemble",
    "cases",
    "errors",
    "jitter",
    "kernels",
    "lattice",
    "monotonicity",
    "read_cloud",
    "read_fvca5",
    "shepard_volumes",
    "smooth_map",
    "solve",
    "sph",
    "study",
    "write",
]
