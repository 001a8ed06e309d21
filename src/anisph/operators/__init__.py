"""Scheme registry: every scheme assembles L_h ~ div(M grad .) as an (N, N) CSR matrix.

Each scheme lives in its own module with one function
``assemble(geometry, mobility, info=None, **options) -> scipy.sparse.csr_matrix``; ``geometry`` is an
:class:`anisph.sph.Geometry` (cloud, pairs, kernel, h), ``mobility`` a :class:`TensorField`, and
``info`` an optional dict the scheme fills with diagnostics. Rows of interior particles
approximate div(M grad p); rows of boundary particles are replaced by the problem's boundary rows.
"""

from __future__ import annotations

import importlib
from typing import Any

import scipy.sparse as sp

from ..cloud import DEFAULT_ETA, ParticleCloud
from ..kernels import Kernel
from ..sph import Geometry
from ..tensors import TensorField

_MODULES = {
    "brookshaw": "brookshaw",
    "schwaiger": "schwaiger",
    "lukyanov-vuik": "lukyanov_vuik",
    "full-moment": "full_moment",
    "two-step": "two_step",
    "mfdm": "mfdm",
}

SCHEMES: tuple[str, ...] = tuple(_MODULES)
"""Names of the schemes, in the order of METHOD §5."""

DEFAULT_SCHEME = "lukyanov-vuik"


def scheme_module(name: str) -> Any:
    """The module implementing scheme ``name`` (ValueError listing the known names otherwise)."""
    if not isinstance(name, str) or name not in _MODULES:
        raise ValueError(f"scheme {name!r} is unknown; known schemes: {', '.join(SCHEMES)}")
    return importlib.import_module(f"{__name__}.{_MODULES[name]}")


def assemble(
    name: str,
    cloud: ParticleCloud | Geometry,
    mobility: Any,
    eta: float = DEFAULT_ETA,
    kernel: str | Kernel = "cubic",
    info: dict[str, Any] | None = None,
    gradient: str = "sph",
    **options: Any,
) -> sp.csr_matrix:
    """Assemble scheme ``name``: (L p)_I ~ div(M grad p)(r_I) on interior rows, CSR (N, N).

    ``cloud`` may be a ready :class:`Geometry` (then ``eta``, ``kernel`` and ``gradient`` are taken from
    it), which lets several schemes share one pair search and gradient. ``gradient`` ("sph" or
    "quadratic") is the <grad p> of the correction terms, see :class:`Geometry`.
    """
    module = scheme_module(name)
    geometry = cloud if isinstance(cloud, Geometry) else Geometry(cloud, eta, kernel, gradient)
    field = TensorField.coerce(mobility)
    return module.assemble(geometry, field, info=info, **options)
