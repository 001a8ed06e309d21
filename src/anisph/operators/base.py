"""The contract of a scheme: what it can do, its options, what it builds and how far it reaches.

Every scheme is a :class:`Scheme` (one per module of :mod:`anisph.operators`) and the drivers,
serial (:func:`anisph.solve`) and parallel (:mod:`anisph.parallel`), read only this contract:

- :attr:`Scheme.capabilities` (:class:`Capabilities`): its default flux and Neumann rows, whether
  it takes the problem's boundary points, has its own cells and pair fluxes, needs the kernel's
  pairs, has a matrix-free form, and whether diag(V) L is symmetric;
- :attr:`Scheme.Options`: a frozen dataclass of its own options, checked when built
  (:meth:`Scheme.options`);
- :meth:`Scheme.assemble` (and :meth:`Scheme.operator`, matrix-free): an :class:`Assembly`,
  the operator L_h ~ div(M grad .) with the arrays the system needs besides it (the scheme's
  volumes, the data terms of boundary points, its particle-flux operator, boundary areas) and its
  diagnostics;
- :meth:`Scheme.reach`: the width of the ghost layer its rows need (:class:`Reach`), and
  :meth:`Scheme.for_part`: its options on a part of a distributed cloud (:class:`Part`).
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, ClassVar, Protocol

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ..core.cloud import DEFAULT_ETA
from ..core.progress import Reporter
from ..core.sph import Geometry
from ..core.tensors import TensorField
from .frame import log_sum
from .positive import BoxBoundary

FLUXES = ("quadratic", "sph", "pairs")
"""The flux reconstructions: u = -M <grad p> with the gradient "quadratic" or "sph", or "pairs"
(the scheme's pair fluxes, :mod:`anisph.system.flux`)."""

NEUMANN_ROWS = ("quadratic", "sph", "positive", "conservative")
"""The Neumann rows (:mod:`anisph.system.neumann`)."""


@dataclass(frozen=True)
class Capabilities:
    """What a scheme can do, read by the drivers instead of its name.

    Attributes
    ----------
    default_flux : the flux reconstruction unless the user names one (one of :data:`FLUXES`)
    default_neumann_rows : the Neumann rows unless the user names them (one of
        :data:`NEUMANN_ROWS`), or None: those of the discretisation's ``gradient``
    default_eta : h / dx unless the user names it (:data:`anisph.core.cloud.DEFAULT_ETA` but
        where the scheme's error constant is measured to be lower at a smaller support)
    boundary_points : takes the problem's boundary (``boundary=``, a :class:`BoxBoundary`):
        its rows next to the box use points of the faces and their data
    own_pair_flux : its :class:`Assembly` carries its own particle-flux operator (``flux="pairs"``
        is then not read from the matrix, and boundary points stay on with it)
    kernel_pairs : its rows use the kernel's pairs (False: its own connectivity, voronoi's cells)
    symmetric_with_volumes : diag(V) L is symmetric (V the scheme's volumes), so that the solver
        may run CG on the system reduced to the unknowns
    matrix_free : has :meth:`Scheme.operator`, applied without assembling its matrix
    positive_stencils : its rows are positive stencils found within a candidate radius
        (:meth:`Scheme.candidate_radius`); a part of a distributed cloud needs ghosts that far
    index_lists : the paths in :attr:`Assembly.diagnostics` of lists of particle indices (a
        distributed solve renumbers them to the whole cloud's)
    counts : the paths in :attr:`Assembly.diagnostics` of counts that a distributed solve sums
        over the parts (each part counting its owned rows' share: :meth:`Scheme.for_part`)
    nonlinear : its operator depends on the pressure: its :class:`Assembly` carries a
        :class:`NonlinearForm` and the driver iterates (:mod:`anisph.system.picard`)
    """

    default_flux: str = "quadratic"
    default_neumann_rows: str | None = None
    default_eta: float = DEFAULT_ETA
    boundary_points: bool = False
    own_pair_flux: bool = False
    kernel_pairs: bool = True
    symmetric_with_volumes: bool = False
    matrix_free: bool = False
    positive_stencils: bool = False
    index_lists: tuple[tuple[str, ...], ...] = ()
    counts: tuple[tuple[str, ...], ...] = ()
    nonlinear: bool = False

    def __post_init__(self) -> None:
        if self.default_flux not in FLUXES:
            raise ValueError(f"default_flux must be one of {', '.join(FLUXES)}")
        if self.default_neumann_rows is not None and self.default_neumann_rows not in NEUMANN_ROWS:
            raise ValueError(f"default_neumann_rows must be one of {', '.join(NEUMANN_ROWS)}")
        if not self.default_eta > 0:
            raise ValueError(f"default_eta must be positive, got {self.default_eta}")


@dataclass(frozen=True)
class NoOptions:
    """The options of a scheme that has none."""


class NonlinearForm(Protocol):
    """The operator of a nonlinear scheme as a function of the pressure: the driver's Picard
    iteration (:mod:`anisph.system.picard`) solves A(p_k) p_{k+1} = b(p_k) until the residual
    ||D (A(p) p - b(p))|| / ||D b(p)|| (D: each row over its largest entry) is below :attr:`tol`,
    at most :attr:`maxiter` times, with
    Anderson acceleration of depth :attr:`depth` (0: plain Picard)."""

    tol: float
    maxiter: int
    depth: int

    def at(self, pressure: NDArray[np.float64]) -> Assembly:
        """The scheme's :class:`Assembly` frozen at ``pressure`` (N,): its operator, data terms
        and particle-flux operator there."""
        ...


@dataclass
class Assembly:
    """What a scheme builds.

    Attributes
    ----------
    operator : L_h, (N, N): a CSR matrix, or (:meth:`Scheme.operator`) a
        :class:`scipy.sparse.linalg.LinearOperator` with ``tocsr()`` and ``compact()``
    diagnostics : JSON-ready numbers of the assembly (they join ``Solution.info``)
    volumes : (N,) the scheme's own volumes V~_I (its cells), or None: the cloud's
    boundary_rhs : (N,) the data terms of rows with boundary points, (L_h p)_I = (row . p) +
        boundary_rhs_I, or None
    pair_flux : (N d, N) the scheme's own particle-flux operator (``own_pair_flux``): a CSR
        matrix or a :class:`scipy.sparse.linalg.LinearOperator` with ``tocsr()``; or None
    boundary_area : (N,) the area of each boundary particle's cell on the box, or None
    smooth : (N,) where the quadratic fit -M <grad p> replaces the scheme's own particle flux,
        or None (nowhere)
    nonlinear : the operator as a function of the pressure (schemes with ``nonlinear``; this
        assembly is its warm start), or None
    """

    operator: Any
    diagnostics: dict[str, Any] = field(default_factory=dict)
    volumes: NDArray[np.float64] | None = None
    boundary_rhs: NDArray[np.float64] | None = None
    pair_flux: sp.csr_matrix | Any | None = None
    boundary_area: NDArray[np.float64] | None = None
    smooth: NDArray[np.bool_] | None = None
    nonlinear: NonlinearForm | None = None

    @property
    def assembled(self) -> bool:
        """Whether :attr:`operator` is a sparse matrix."""
        return bool(sp.issparse(self.operator))

    @property
    def matrix(self) -> sp.csr_matrix:
        """:attr:`operator` as a CSR matrix (assembled here when it is matrix-free)."""
        return self.operator if self.assembled else self.operator.tocsr()


@dataclass(frozen=True)
class Reach:
    """What the ghost layer of a scheme's rows depends on, lengths in units of dx.

    Attributes
    ----------
    pairs : 2h / dx, the radius of the kernel's pairs
    anisotropy : cond(Mbar) of the whole medium (its log-Euclidean mean tensor)
    positive_radius : the largest default candidate radius of positive stencils over the medium
    flux : the flux reconstruction in effect
    """

    pairs: float
    anisotropy: float
    positive_radius: float
    flux: str


@dataclass(frozen=True, eq=False)
class Part:
    """A part of a distributed cloud as a scheme sees it: its particles (owned ones and ghosts)
    and the collective operations over all parts (:mod:`anisph.parallel` builds it).

    Attributes
    ----------
    points : (n, d) the part's particles, in the frame the kernels see
    tensors : (n, d, d) M at them
    owned : (n,) the particles whose rows the part owns
    ids : (n,) the particles' numbers in the whole cloud
    n : the number of particles of the whole cloud
    reduce : reduce(value, op) over all parts, op "sum", "min", "max", "and" or "or" (arrays
        element-wise)
    allgather : the list of every part's value, in part order
    rank : this part's number
    """

    points: NDArray[np.float64]
    tensors: NDArray[np.float64]
    owned: NDArray[np.bool_]
    ids: NDArray[np.int64]
    n: int
    reduce: Callable[[Any, str], Any]
    allgather: Callable[[Any], list[Any]]
    rank: int

    @cached_property
    def log_mean(self) -> NDArray[np.float64]:
        """log Mbar of the whole cloud, (d, d): the parts' sums of log M over their owned
        particles (:func:`anisph.operators.frame.log_sum`), over the whole cloud's count
        (collective)."""
        owned = self.tensors[self.owned]
        d = self.points.shape[1]
        total = log_sum(owned) if len(owned) else np.zeros((d, d))
        return np.asarray(self.reduce(np.ascontiguousarray(total), "sum")) / self.n

    @cached_property
    def box(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The whole cloud's bounding box (lower, upper), from the parts' owned particles
        (collective)."""
        own = self.points[self.owned]
        big = np.full(self.points.shape[1], np.inf)
        lower = own.min(axis=0) if len(own) else big
        upper = own.max(axis=0) if len(own) else -big
        return np.asarray(self.reduce(lower, "min")), np.asarray(self.reduce(upper, "max"))


class Scheme(ABC):
    """A discretisation of div(M grad p) on a particle cloud (module docstring).

    A subclass sets :attr:`name`, :attr:`Options` (a frozen dataclass whose fields are the
    scheme's options and whose ``__post_init__`` checks them) and :attr:`capabilities`, and
    implements :meth:`assemble`.
    """

    name: ClassVar[str]
    Options: ClassVar[type] = NoOptions
    capabilities: ClassVar[Capabilities] = Capabilities()

    def option_names(self) -> tuple[str, ...]:
        """The names of the scheme's options (the fields of :attr:`Options`)."""
        return tuple(f.name for f in dataclasses.fields(self.Options))

    def options(self, given: Any = None) -> Any:
        """The scheme's :attr:`Options` from a mapping of option values (or an instance, returned
        as it is); ValueError naming an option the scheme does not have."""
        if isinstance(given, self.Options):
            return given
        if given is None:
            given = {}
        if not isinstance(given, Mapping):
            raise TypeError(
                f"options of scheme {self.name!r} must be a mapping or {self.Options.__name__}, "
                f"got {type(given).__name__}"
            )
        names = self.option_names()
        for key in given:
            if key not in names:
                raise ValueError(
                    f"scheme {self.name!r} has no option {key!r}; its options: "
                    f"{', '.join(names) or 'none'}"
                )
        return self.Options(**given)

    @abstractmethod
    def assemble(
        self,
        geometry: Geometry,
        mobility: TensorField,
        options: Any,
        *,
        boundary: BoxBoundary | None = None,
        progress: Reporter | None = None,
        matrix_only: bool = False,
    ) -> Assembly:
        """The scheme's operator on ``geometry`` as a CSR matrix, with what the system needs of
        it.

        Parameters
        ----------
        geometry : cloud, pairs and kernel at h = eta dx
        mobility : the tensor field M
        options : the scheme's :attr:`Options`
        boundary : the problem's box boundary (schemes with ``boundary_points`` only)
        progress : receives the assembly's stages
        matrix_only : only the operator is wanted (:func:`anisph.assemble`): the arrays beside
            it that cost work of their own (voronoi's particle-flux fit, boundary areas) may be
            left None
        """

    def operator(
        self,
        geometry: Geometry,
        mobility: TensorField,
        options: Any,
        *,
        boundary: BoxBoundary | None = None,
        progress: Reporter | None = None,
        matrix_only: bool = False,
    ) -> Assembly:
        """The operator applied without assembling it (schemes with ``matrix_free``); the
        arguments of :meth:`assemble`."""
        raise ValueError(
            f"scheme {self.name!r} has no matrix-free form (lukyanov-vuik has); use "
            "matrix_free=False"
        )

    def reach(self, options: Any, reach: Reach) -> float:
        """The ghost layer (in dx) the rows need: by default the kernel's pairs."""
        return reach.pairs

    def candidate_radius(self, options: Any) -> float | None:
        """The largest candidate radius (in dx) of positive stencils that the options fix, or
        None: the medium's default."""
        return None

    def for_part(self, options: Any, part: Part) -> Any:
        """The options on a part of a distributed cloud, so that the part's owned rows are the
        whole cloud's (by default the options themselves)."""
        return options

    def __repr__(self) -> str:
        return f"<scheme {self.name!r}>"


def check_bool(name: str, value: Any) -> None:
    """TypeError unless ``value`` is a bool (an option's check)."""
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be True or False, got {value!r}")


def check_choice(name: str, value: Any, choices: tuple[str, ...]) -> None:
    """ValueError unless ``value`` is one of ``choices`` (an option's check)."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(choices)}, got {value!r}")
