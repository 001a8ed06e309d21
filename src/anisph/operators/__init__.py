"""The schemes: every one assembles L_h ~ div(M grad .) on the pair list as an (N, N) CSR matrix
(theory §5).

Each scheme lives in its own module as a :class:`~anisph.operators.base.Scheme` (the contract:
capabilities, options dataclass, :class:`~anisph.operators.base.Assembly` returned, halo reach),
its instance ``SCHEME``; :func:`get_scheme` returns it by name. Rows of interior particles
approximate div(M grad p); rows of boundary particles are replaced by the problem's boundary rows.

:mod:`~anisph.operators.brookshaw`
    kernel sum with a pair mean of tr M / d (§5.1)
:mod:`~anisph.operators.schwaiger`
    Brookshaw normalised and first-moment corrected (§5.2)
:mod:`~anisph.operators.lukyanov_vuik`
    spherical Schwaiger part + deviatoric two-step part (§5.3)
:mod:`~anisph.operators.full_moment`
    fourth-moment tensor correction + (div M) . grad p (§5.4)
:mod:`~anisph.operators.two_step`
    D blockdiag(M) G alone, and the two-step product assembled or applied (§5.3)
:mod:`~anisph.operators.mfdm`
    positive stencils by linear programming (§5.5), on :mod:`~anisph.operators.positive`
:mod:`~anisph.operators.high_order`
    the kernel-weighted least-squares fit of degree q (4): high order on smooth media (§5.6)
:mod:`~anisph.operators.voronoi`
    two-point fluxes on the Voronoi cells in the metric of M, series means across jumps (§12)
:mod:`~anisph.operators.ntpfa`
    nonlinear two-point fluxes on the same cells (or a grid's): monotone, conservative and
    consistent for full tensors whose directions vary (§14)
:mod:`~anisph.operators.auto`
    the default: a scheme chosen from the medium and the cloud (§12.4)
:mod:`~anisph.operators.frame`
    the metric, anisotropy and box of a medium on a cloud (voronoi's cells, auto's choice)
"""

from __future__ import annotations

import importlib
from typing import Any

import scipy.sparse as sp

from ..core.cloud import ParticleCloud
from ..core.kernels import DEFAULT_KERNEL, Kernel, get_kernel
from ..core.progress import Reporter
from ..core.sph import DEFAULT_GRADIENT, Geometry
from ..core.tensors import TensorField
from .base import Scheme

_MODULES = {
    "brookshaw": "brookshaw",
    "schwaiger": "schwaiger",
    "lukyanov-vuik": "lukyanov_vuik",
    "full-moment": "full_moment",
    "two-step": "two_step",
    "mfdm": "mfdm",
    "high-order": "high_order",
    "voronoi": "voronoi",
    "ntpfa": "ntpfa",
}

SCHEMES: tuple[str, ...] = tuple(_MODULES)
"""Names of the schemes, in the order of theory §5 (§5.6: high-order after mfdm; §12: voronoi,
§14: ntpfa)."""

AUTO = "auto"
"""The scheme name that chooses from the medium and the cloud (:mod:`anisph.operators.auto`)."""

DEFAULT_SCHEME = AUTO

SCHEME_NAMES: tuple[str, ...] = (*SCHEMES, AUTO)
"""Every name a scheme may be given by: the schemes and "auto"."""


def get_scheme(name: str) -> Scheme:
    """The :class:`Scheme` named ``name`` (one of :data:`SCHEMES`); ValueError listing the known
    names otherwise ("auto" is resolved by :func:`resolve` first)."""
    if not isinstance(name, str) or name not in _MODULES:
        hint = (
            "; 'auto' names no scheme until resolved (anisph.operators.resolve)"
            if name == AUTO
            else ""
        )
        raise ValueError(
            f"scheme {name!r} is unknown; known schemes: {', '.join(SCHEMES)} (or {AUTO!r}){hint}"
        )
    return importlib.import_module(f"{__name__}.{_MODULES[name]}").SCHEME


def check_name(name: str) -> str:
    """``name`` if it names a scheme or "auto"; ValueError listing the known names otherwise."""
    if name != AUTO:
        get_scheme(name)
    return name


def resolve(name: str, cloud: ParticleCloud, mobility: Any) -> tuple[str, dict[str, str] | None]:
    """The scheme that ``name`` stands for on ``cloud`` with ``mobility``: ``name`` itself, or
    for "auto" the choice of :func:`anisph.operators.auto.choose`; with the choice and its
    reason ({"scheme", "reason"}) or None."""
    if check_name(name) != AUTO:
        return name, None
    from .auto import choose

    scheme, reason = choose(cloud, mobility)
    return scheme, {"scheme": scheme, "reason": reason}


def assemble(
    name: str,
    cloud: ParticleCloud | Geometry,
    mobility: Any,
    eta: float | None = None,
    kernel: str | Kernel | None = None,
    info: dict[str, Any] | None = None,
    gradient: str | None = None,
    progress: Reporter | None = None,
    **options: Any,
) -> sp.csr_matrix:
    """Assemble scheme ``name``: (L p)_I ~ div(M grad p)(r_I) on interior rows, CSR (N, N).

    Parameters
    ----------
    name : one of :data:`SCHEMES`, or "auto" (:func:`anisph.operators.auto.choose`)
    cloud : a ParticleCloud, or a ready :class:`Geometry` (which lets several schemes share one pair
        search and gradient; it fixes eta, kernel and gradient, and a contradicting value raises
        ValueError)
    mobility : anything :meth:`TensorField.coerce` accepts
    eta : h / dx (support radius 2h; default: the scheme's own, ``capabilities.default_eta``)
    kernel : "cubic" (default) or "wendland", or a Kernel
    info : dict filled with the scheme's diagnostics (``scheme``, ``nnz``, ``auto`` where chosen)
    gradient : the <grad p> of the correction terms, "quadratic" (default, as :func:`anisph.solve`)
        or "sph" (the talk's corrected SPH gradient), see :class:`Geometry`
    progress : receives the stages of long assemblies (:mod:`anisph.core.progress`)
    **options : the scheme's own options (the fields of its ``Options``)

    The matrix alone: a scheme's rows with the problem's boundary points (mfdm, voronoi) and the
    arrays besides the matrix (voronoi's cells) come from
    ``get_scheme(name).assemble(geometry, field, options, boundary=...)``, an
    :class:`~anisph.operators.base.Assembly`.
    """
    if isinstance(cloud, Geometry):
        geometry = cloud
        for key, value, theirs in (
            ("eta", eta, geometry.eta),
            ("gradient", gradient, geometry.gradient_method),
        ):
            if value is not None and value != theirs:
                raise ValueError(
                    f"{key}={value!r} conflicts with the geometry, built with {key}={theirs!r}"
                )
        if kernel is not None and get_kernel(kernel, geometry.dim) != geometry.kernel:
            raise ValueError(
                f"kernel={kernel!r} conflicts with the geometry, built with "
                f"kernel={geometry.kernel.name!r}"
            )
        field = TensorField.coerce(mobility)
        resolved, chosen = resolve(name, geometry.cloud, field)
    else:
        field = TensorField.coerce(mobility)
        resolved, chosen = resolve(name, cloud, field)
        geometry = Geometry(
            cloud,
            get_scheme(resolved).capabilities.default_eta if eta is None else eta,
            DEFAULT_KERNEL if kernel is None else kernel,
            DEFAULT_GRADIENT if gradient is None else gradient,
        )
    scheme = get_scheme(resolved)
    built = scheme.assemble(
        geometry, field, scheme.options(options), progress=progress, matrix_only=True
    )
    matrix = built.matrix
    if info is not None:
        info.update(scheme=resolved, nnz=matrix.nnz, **built.diagnostics)
        if chosen is not None:
            info["auto"] = chosen
    return matrix
