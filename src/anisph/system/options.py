"""What travels together through :func:`anisph.solve` and its wrappers: the discretisation and the
solver options.

:class:`Discretisation` is how the operator is built (scheme and its options, kernel, smoothing
length, the gradients of the correction terms, the flux and the Neumann rows);
:class:`SolverOptions` is how the linear system is solved. Both are small frozen dataclasses
validated when built, so that a wrapper (a convergence study, the sweep, a command) takes one of
each and passes it on whole. :func:`merged` combines one with keyword arguments and refuses a
keyword that contradicts it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from ..core.cloud import DEFAULT_ETA, ParticleCloud
from ..core.kernels import DEFAULT_KERNEL, KERNELS, Kernel, get_kernel
from ..core.smoothing import DEFAULT_SMOOTHING, check_smoothing
from ..core.sph import DEFAULT_GRADIENT, GRADIENTS, Geometry
from ..operators import AUTO, DEFAULT_SCHEME, SCHEMES, check_name, get_scheme
from ..operators.base import FLUXES, NEUMANN_ROWS
from .solvers import KRYLOV, SOLVERS


class FrozenOptions(dict):
    """A scheme's options: a dict that refuses changes (the discretisation holding it is frozen),
    picklable."""

    def _refuse(self, *args: Any, **kwargs: Any) -> None:
        raise TypeError(
            "a Discretisation's options are read-only; build a new one (dataclasses.replace)"
        )

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = _refuse  # type: ignore[assignment]

    def __reduce__(self) -> tuple[type, tuple[dict[str, Any]]]:
        return (type(self), (dict(self),))


@dataclasses.dataclass(frozen=True)
class Discretisation:
    """How a problem is discretised.

    Parameters
    ----------
    scheme : one of :data:`anisph.SCHEMES`, or "auto" (default: chosen from the medium and the
        cloud by :func:`anisph.operators.auto.choose` when the problem is solved)
    eta : h / dx, the smoothing length in units of the spacing (support radius 2h); None
        (default): the scheme's own (``capabilities.default_eta``: full-moment 1.3, the others
        :data:`anisph.core.cloud.DEFAULT_ETA`), resolved when the scheme is known
        (:attr:`eta_in_effect`)
    kernel : "cubic" (default), "wendland" or a :class:`~anisph.core.kernels.Kernel`
    smoothing : "auto" (default), "uniform" or "variable" (:mod:`anisph.core.smoothing`): one
        smoothing length h = eta dx, or one per particle from its local spacing; "auto" takes
        variable lengths where one would leave a strongly graded cloud's coarsest particles
        without neighbours (:func:`anisph.core.smoothing.resolve`)
    gradient : the <grad p> of the scheme's correction terms, "quadratic" (default,
        :data:`anisph.core.sph.DEFAULT_GRADIENT`) or "sph"
    flux : the flux reconstruction: u = -M <grad p> with the gradient "quadratic" or "sph", or
        "pairs" (from the scheme's pair fluxes, :mod:`anisph.system.flux`); None (default): the
        scheme's own (its ``capabilities.default_flux``: voronoi "pairs", the others
        "quadratic"), resolved when the scheme is known (:attr:`flux_method`)
    neumann_rows : the Neumann flux rows, "quadratic", "sph", "positive", "conservative"; None
        (default): the scheme's own (``capabilities.default_neumann_rows``: voronoi
        "conservative", mfdm "positive") or else ``gradient`` (:attr:`rows`)
    options : the scheme's own options (e.g. ``{"mean": "arithmetic"}``): the fields of its
        ``Options`` dataclass (:meth:`anisph.operators.base.Scheme.options`), checked here; with
        "auto", against the chosen scheme when the problem is solved
    """

    scheme: str = DEFAULT_SCHEME
    eta: float | None = None
    kernel: str | Kernel = DEFAULT_KERNEL
    gradient: str = DEFAULT_GRADIENT
    flux: str | None = None
    smoothing: str = DEFAULT_SMOOTHING
    neumann_rows: str | None = None
    options: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        check_name(self.scheme)
        if self.eta is not None:
            if isinstance(self.eta, bool) or not isinstance(
                self.eta, (int, float, np.integer, np.floating)
            ):
                raise TypeError(f"eta must be a number (h / dx), got {self.eta!r}")
            if not (self.eta > 0 and math.isfinite(self.eta)):
                raise ValueError(f"eta (h / dx) must be positive and finite, got {self.eta}")
            object.__setattr__(self, "eta", float(self.eta))
        if isinstance(self.kernel, str):
            if self.kernel not in KERNELS:
                raise ValueError(
                    f"kernel {self.kernel!r} is unknown; known kernels: {', '.join(KERNELS)}"
                )
        elif not isinstance(self.kernel, Kernel):
            raise TypeError(f"kernel must be a name or a Kernel, got {type(self.kernel).__name__}")
        if self.gradient not in GRADIENTS:
            raise ValueError(
                f"gradient must be one of {', '.join(GRADIENTS)}, got {self.gradient!r}"
            )
        check_smoothing(self.smoothing)
        if self.flux is not None and self.flux not in FLUXES:
            raise ValueError(f"flux must be one of {', '.join(FLUXES)}, got {self.flux!r}")
        if self.neumann_rows is not None and self.neumann_rows not in NEUMANN_ROWS:
            raise ValueError(
                f"neumann_rows must be one of {', '.join(NEUMANN_ROWS)}, got {self.neumann_rows!r}"
            )
        if not isinstance(self.options, Mapping):
            raise TypeError(
                f"options must be a mapping of scheme options, got {type(self.options).__name__}"
            )
        if self.scheme == AUTO:
            known = {name for s in SCHEMES for name in get_scheme(s).option_names()}
            for key in self.options:
                if key not in known:
                    raise ValueError(
                        f"no scheme has an option {key!r} (scheme 'auto'); the schemes' options: "
                        f"{', '.join(sorted(known))}"
                    )
        else:
            # Checked now: a wrong option should fail where it is given, not at the solve.
            get_scheme(self.scheme).options(self.options)
        object.__setattr__(self, "options", FrozenOptions(self.options))

    @property
    def kernel_name(self) -> str:
        return self.kernel if isinstance(self.kernel, str) else self.kernel.name

    @property
    def scheme_options(self) -> Any:
        """The scheme's typed options (its ``Options`` dataclass) from :attr:`options`;
        ValueError for "auto" (resolve the scheme first)."""
        return get_scheme(self.scheme).options(self.options)

    @property
    def flux_method(self) -> str | None:
        """The flux reconstruction in effect: ``flux``, or when that is None the scheme's own;
        None while the scheme is "auto"."""
        if self.flux is not None:
            return self.flux
        if self.scheme == AUTO:
            return None
        return get_scheme(self.scheme).capabilities.default_flux

    @property
    def eta_in_effect(self) -> float | None:
        """h / dx in effect: ``eta``, or when that is None the scheme's own; None while the
        scheme is "auto" and no eta is named."""
        if self.eta is not None:
            return self.eta
        if self.scheme == AUTO:
            return None
        return get_scheme(self.scheme).capabilities.default_eta

    @property
    def volume_eta(self) -> float:
        """h / dx of the Shepard volumes a study or case file gives its clouds: ``eta`` where one
        is named, else the clouds' own :data:`anisph.core.cloud.DEFAULT_ETA` (volumes belong to
        the cloud, not to a scheme's support)."""
        return DEFAULT_ETA if self.eta is None else self.eta

    @property
    def rows(self) -> str | None:
        """The Neumann rows in effect: ``neumann_rows``, or when that is None the scheme's own or
        else ``gradient``; None while the scheme is "auto" and none is named."""
        if self.neumann_rows is not None:
            return self.neumann_rows
        if self.scheme == AUTO:
            return None
        own = get_scheme(self.scheme).capabilities.default_neumann_rows
        return self.gradient if own is None else own

    def geometry(
        self, cloud: ParticleCloud, lengths: NDArray[np.float64] | None = None
    ) -> Geometry:
        """The :class:`Geometry` of ``cloud`` this discretisation needs (pairs at 2h, its kernel,
        gradient and smoothing lengths, "auto" decided on ``cloud``; ``lengths``: variable ones
        given, :class:`Geometry`'s); while the scheme is "auto" and no eta is named, at
        :data:`anisph.core.cloud.DEFAULT_ETA` (the geometry then fixes it for the scheme
        chosen)."""
        eta = self.eta_in_effect
        if eta is None:
            eta = DEFAULT_ETA
        return Geometry(cloud, eta, self.kernel, self.gradient, self.smoothing, lengths)

    @classmethod
    def of(cls, geometry: Geometry, **changes: Any) -> Discretisation:
        """The discretisation whose eta, kernel and gradient are those of ``geometry``, with
        ``changes``."""
        return cls(
            **{
                "eta": geometry.eta,
                "kernel": geometry.kernel,
                "gradient": geometry.gradient_method,
                "smoothing": geometry.smoothing,
                **changes,
            }
        )

    def check_geometry(self, geometry: Geometry) -> None:
        """ValueError unless ``geometry`` was built with this eta, kernel and gradient."""
        kernel = (
            self.kernel
            if isinstance(self.kernel, Kernel)
            else get_kernel(self.kernel, geometry.dim)
        )
        theirs = {
            "eta": geometry.eta,
            "kernel": geometry.kernel,
            "gradient": geometry.gradient_method,
        }
        ours = {"eta": self.eta_in_effect, "kernel": kernel, "gradient": self.gradient}
        if ours["eta"] is None:
            ours["eta"] = geometry.eta
        if self.smoothing != "auto":
            theirs["smoothing"] = geometry.smoothing
            ours["smoothing"] = self.smoothing
        for key, value in ours.items():
            if value != theirs[key]:
                raise ValueError(
                    f"{key}={_show(value)} conflicts with the geometry, built with "
                    f"{key}={_show(theirs[key])}; "
                    "a geometry fixes eta, kernel, gradient and smoothing (give them when building "
                    "it, or leave them out here)"
                )

    def summary(self) -> dict[str, Any]:
        """JSON-ready fields (the kernel by name; the eta, the flux and the Neumann rows in effect,
        None while the scheme is "auto")."""
        out = dataclasses.asdict(self)
        out["kernel"] = self.kernel_name
        out["eta"] = self.eta_in_effect
        out["flux"] = self.flux_method
        out["neumann_rows"] = self.rows
        out["options"] = dict(self.options)
        return out


@dataclasses.dataclass(frozen=True)
class SolverOptions:
    """How the linear system is solved and checked.

    Parameters
    ----------
    solver : "auto", "direct" or "amg" (AMG-preconditioned Krylov, :mod:`anisph.system.solvers`)
    tol : relative residual ||b - A p|| / ||b|| the solve must reach
        Checked after the solve; SolverError otherwise.
    maxiter : Krylov iteration limit (None: the solver's default)
    krylov : "gmres" or "bicgstab"
    matrix_free : apply the operator without assembling it (True / False), or None: where it pays
        (numba runs and AMG would be used); schemes with an ``operator`` form only (lukyanov-vuik)
    neumann_tol : largest relative data imbalance accepted for a pure Neumann problem
    """

    solver: str = "auto"
    tol: float = 1e-10
    maxiter: int | None = None
    krylov: str = "gmres"
    matrix_free: bool | None = None
    neumann_tol: float = 0.05

    def __post_init__(self) -> None:
        if self.solver not in SOLVERS:
            raise ValueError(f"solver must be one of {', '.join(SOLVERS)}, got {self.solver!r}")
        if self.krylov not in KRYLOV:
            raise ValueError(f"krylov must be one of {', '.join(KRYLOV)}, got {self.krylov!r}")
        if isinstance(self.tol, bool) or not isinstance(
            self.tol, (int, float, np.integer, np.floating)
        ):
            raise TypeError(f"tol must be a number, got {self.tol!r}")
        if not (0 < self.tol < 1):
            raise ValueError(f"tol must lie in (0, 1), got {self.tol}")
        object.__setattr__(self, "tol", float(self.tol))
        if self.maxiter is not None and (
            isinstance(self.maxiter, bool)
            or not isinstance(self.maxiter, (int, np.integer))
            or self.maxiter < 1
        ):
            raise ValueError(f"maxiter must be a positive integer, got {self.maxiter!r}")
        if self.matrix_free is not None and not isinstance(self.matrix_free, bool):
            raise TypeError(
                f"matrix_free must be True, False or None (automatic), got {self.matrix_free!r}"
            )
        if self.matrix_free and self.solver == "direct":
            raise ValueError(
                "matrix_free=True needs an iterative solver: solver='direct' factorises the matrix"
            )
        if not (self.neumann_tol > 0 and math.isfinite(self.neumann_tol)):
            raise ValueError(f"neumann_tol must be positive and finite, got {self.neumann_tol}")

    def summary(self) -> dict[str, Any]:
        """JSON-ready fields."""
        return dataclasses.asdict(self)


def shared_geometries(
    cloud: ParticleCloud, discretisations: Iterable[Discretisation]
) -> dict[float, Geometry]:
    """One :class:`Geometry` of ``cloud`` per eta in effect among ``discretisations`` (studies that
    solve several schemes on one cloud share the pair search of the schemes with one eta); look
    one up with ``.get(disc.eta_in_effect)``: None for "auto" without an eta, whose solve builds
    its own at the chosen scheme's eta."""
    first: dict[float, Discretisation] = {}
    for disc in discretisations:
        eta = disc.eta_in_effect
        if eta is not None:
            first.setdefault(eta, dataclasses.replace(disc, eta=eta))
    return {eta: disc.geometry(cloud) for eta, disc in first.items()}


def eta_text(eta: float | None) -> str:
    """``eta`` for a report's heading: the number, or "each scheme's own" for None (a study whose
    schemes take their own etas)."""
    return "each scheme's own" if eta is None else f"{eta:g}"


Options = TypeVar("Options", Discretisation, SolverOptions)


def merged(cls: type[Options], given: Options | None, what: str, **keywords: Any) -> Options:
    """``given`` (or ``cls()``) with the keywords that are not None; ValueError where one
    contradicts ``given``.

    ``what`` names ``given`` in the message (the argument it came from). A keyword equal to the
    field of ``given``, or given where that field is None (left to its default), is accepted;
    Discretisation's ``options`` merge key by key.
    """
    explicit = {key: value for key, value in keywords.items() if value is not None}
    if given is None:
        return cls(**explicit)
    if not isinstance(given, cls):
        raise TypeError(f"{what} must be a {cls.__name__}, got {type(given).__name__}")
    changes: dict[str, Any] = {}
    for key, value in explicit.items():
        mine = getattr(given, key)
        if key == "options":
            for name, option in value.items():
                if name in mine and mine[name] != option:
                    raise ValueError(
                        f"{name}={option!r} conflicts with {what}.options[{name!r}] = "
                        f"{mine[name]!r}"
                    )
            changes[key] = {**mine, **value}
        elif mine is None:
            changes[key] = value
        elif not _same(mine, value):
            raise ValueError(
                f"{key}={_show(value)} conflicts with {what}.{key} = {_show(mine)}; give it in one "
                "place"
            )
    return dataclasses.replace(given, **changes) if changes else given


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, Kernel) or isinstance(b, Kernel):
        name_a = a if isinstance(a, str) else a.name
        name_b = b if isinstance(b, str) else b.name
        return name_a == name_b and (isinstance(a, str) or isinstance(b, str) or a == b)
    return bool(a == b)


def _show(value: Any) -> str:
    return value.name if isinstance(value, Kernel) else repr(value)
