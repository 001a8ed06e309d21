"""anisph: meshless (SPH) discretisation of -div(M grad p) for anisotropic, heterogeneous media."""

from importlib.metadata import PackageNotFoundError, version

from . import kernels, sph
from .cloud import ParticleCloud, jitter, lattice, shepard_volumes, smooth_map
from .sph import Geometry
from .tensors import TensorField

try:
    __version__ = version("anisph")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

__all__ = [
    "Geometry",
    "ParticleCloud",
    "TensorField",
    "__version__",
    "jitter",
    "kernels",
    "lattice",
    "shepard_volumes",
    "smooth_map",
    "sph",
]
