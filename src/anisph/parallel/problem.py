"""A problem spread over the ranks: each rank holds a part of the particles (:class:`Part`) and
the data of :class:`~anisph.system.problem.Problem`, evaluated where the rank needs them.

- :class:`Part`: one rank's rows of a cloud (points, input index, boundary flags, volumes,
  normals, fields) and what the whole cloud shares (size, spacing, scale). A part comes from a
  whole cloud (:meth:`Part.of_cloud`, a block of its rows) or from a reader that never builds the
  whole cloud (:mod:`anisph.parallel.inputs`).
- :class:`DistributedProblem`: a part with the problem's data as :class:`Problem` takes them
  (numbers, callables of the points, tensor fields), or per-particle arrays of the part (they
  travel with the particles), or :class:`OnCloud` functions of the rank's cloud (a case file's
  mobility layers and boundary conditions).
- :class:`LocalProblem`: the :class:`Problem` of one rank's particles and ghosts, which the serial
  assembly code takes as it is (its masks and values are those of the whole problem at these
  particles; the checks that concern the whole problem were made on all ranks together).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..core.cells import CellFaces
from ..core.cloud import ParticleCloud
from ..core.domains import Domain
from ..core.tensors import TensorField
from ..operators.voronoi.walls import clipping_domain
from ..system.problem import Problem, _check_length, _mask, _subset_values, _values
from ._mpi import mpi

FIELD = "field:"
"""Prefix of a cloud field among a part's arrays."""

DATA = "data:"
"""Prefix of a per-particle problem value among a part's arrays."""


def block(n: int, comm: Any) -> tuple[int, int]:
    """This rank's rows ``start:stop`` of ``n`` rows split into ``comm.size`` near-equal
    contiguous blocks (the first ``n % size`` one longer)."""
    size, rank = comm.Get_size(), comm.Get_rank()
    base, extra = divmod(int(n), size)
    start = rank * base + min(rank, extra)
    return start, start + base + (1 if rank < extra else 0)


@dataclass(frozen=True, eq=False)
class Part:
    """One rank's particles of a cloud.

    Attributes
    ----------
    arrays : per-particle arrays, each with one row per particle of the part: ``points`` (n, d),
        ``index`` (the particles' rows in the whole cloud, int64), ``boundary`` (bool), and when
        the cloud has them ``volumes``, ``normals``, ``field:<name>``; problem data ``data:<name>``
    n : particles in the whole cloud
    dim : dimension
    spacing : the whole cloud's spacing dx (``ParticleCloud.spacing``)
    scale : the cloud's axis units (``ParticleCloud.scale``) or None
    volume_method : ``ParticleCloud.volume_method`` of the whole cloud ("given" or Shepard's)
    shepard : where the cloud has no volumes, the (eta, kernel) of its Shepard volumes
        (:meth:`ParticleCloud.with_shepard_volumes`), or None for the cloud's own default
    cells : the whole cloud's grid faces (:attr:`ParticleCloud.cells`, in the whole cloud's
        numbers; every rank holds them all), or None
    domain : the whole cloud's domain (:attr:`ParticleCloud.domain`; every rank holds it), or
        None
    """

    arrays: Mapping[str, NDArray[Any]]
    n: int
    dim: int
    spacing: float
    scale: NDArray[np.float64] | None = None
    volume_method: str = "given"
    shepard: tuple[float, str] | None = None
    cells: CellFaces | None = None
    domain: Domain | None = None

    @property
    def size(self) -> int:
        """Particles in this part."""
        return int(self.arrays["points"].shape[0])

    @property
    def has_normals(self) -> bool:
        return "normals" in self.arrays

    @classmethod
    def of_cloud(cls, cloud: ParticleCloud, comm: Any) -> Part:
        """This rank's block of ``cloud``'s rows (:func:`block`)."""
        if not isinstance(cloud, ParticleCloud):
            raise TypeError(f"cloud must be a ParticleCloud, got {type(cloud).__name__}")
        start, stop = block(cloud.n, comm)
        rows = slice(start, stop)
        arrays: dict[str, NDArray[Any]] = {
            "points": cloud.points[rows],
            "index": np.arange(start, stop, dtype=np.int64),
            "boundary": cloud.boundary[rows],
        }
        if cloud.volume_method == "given":
            arrays["volumes"] = cloud.volumes[rows]
        if cloud.normals is not None:
            arrays["normals"] = cloud.normals[rows]
        for name, value in cloud.fields.items():
            arrays[FIELD + name] = value[rows]
        return cls(
            arrays=arrays,
            n=cloud.n,
            dim=cloud.dim,
            spacing=cloud.spacing,
            scale=cloud.scale,
            volume_method=cloud.volume_method,
            cells=cloud.cells,
            domain=cloud.domain if cloud.domain is not None else clipping_domain(cloud),
        )

    def with_arrays(self, **arrays: NDArray[Any]) -> Part:
        """The same part with more (or replaced) per-particle arrays."""
        for name, value in arrays.items():
            if np.shape(value)[:1] != (self.size,):
                raise ValueError(
                    f"{name} must have one row per particle of the part ({self.size}), got shape "
                    f"{np.shape(value)}"
                )
        return replace(self, arrays={**self.arrays, **arrays})

    def cloud(self, arrays: Mapping[str, NDArray[Any]] | None = None) -> ParticleCloud:
        """The cloud of the particles of ``arrays`` (default: this part's) with the whole cloud's
        spacing and scale (volumes only where given)."""
        a = self.arrays if arrays is None else arrays
        fields = {k[len(FIELD) :]: v for k, v in a.items() if k.startswith(FIELD)}
        return ParticleCloud(
            a["points"],
            volumes=a.get("volumes"),
            boundary=a["boundary"],
            spacing=self.spacing,
            normals=a.get("normals"),
            fields=fields,
            scale=self.scale,
            cells=None if self.cells is None else self.cells.restricted(a["index"]),
            domain=self.domain,
        )

    def cell_reach(self) -> float:
        """The longest path between the centres of two cells that share a face, |D_a| + |D_b|
        (0 without cells): the halo must reach that far for every face of an owned cell."""
        if self.cells is None or self.cells.n == 0:
            return 0.0
        c = self.cells
        return float(np.max(np.linalg.norm(c.da, axis=1) + np.linalg.norm(c.db, axis=1)))


@dataclass(frozen=True)
class OnCloud:
    """A problem datum that is a function of a rank's cloud (its particles and ghosts, as a
    :class:`~anisph.core.cloud.ParticleCloud`): it returns what :class:`Problem` accepts for that
    datum on that cloud (a mask, per-particle values, a tensor field).

    ``empty``: for a mask, the message of the ValueError raised when it selects no particle on any
    rank (None: no such check).
    """

    function: Callable[[ParticleCloud], Any]
    empty: str | None = None

    def __call__(self, cloud: ParticleCloud) -> Any:
        return self.function(cloud)


_KEYS = (
    "mobility",
    "source",
    "dirichlet",
    "neumann",
    "dirichlet_on",
    "neumann_on",
    "well_index",
    "well_inflow",
)


@dataclass(frozen=True, eq=False)
class DistributedProblem:
    """-div(M grad p) = g on a cloud whose particles are spread over the ranks of ``comm``.

    The data are those of :class:`~anisph.system.problem.Problem` (same defaults and rules: which
    particles are Dirichlet or Neumann, which values they carry), each one of: what Problem takes
    that is not per particle (a number, a constant tensor, a :class:`TensorField` that is a
    function or constant, a callable of the points), a per-particle array with one row per
    particle of this rank's ``part``, or an :class:`OnCloud`.

    Parameters
    ----------
    part : Part
    comm : the MPI communicator the particles are spread over
    mobility, source, dirichlet, neumann : as :class:`Problem` (arrays: one value per particle)
    dirichlet_on, neumann_on, exact_pressure, exact_flux, name : as :class:`Problem`
    well_index, well_inflow : the Peaceman wells' sum_c WI_c and sum_c WI_c p_bh per particle
        (:attr:`Problem.well_index`), or None
    per_particle : the data held as per-particle arrays in ``part`` (set on construction)
    """

    part: Part
    comm: Any
    mobility: Any = 1.0
    source: Any = 0.0
    dirichlet: Any = None
    neumann: Any = None
    dirichlet_on: Any = None
    neumann_on: Any = None
    exact_pressure: Callable[..., Any] | None = None
    exact_flux: Callable[..., Any] | None = None
    name: str = ""
    well_index: Any = None
    well_inflow: Any = None
    per_particle: tuple[str, ...] = field(default=(), repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.part, Part):
            raise TypeError(f"part must be a Part, got {type(self.part).__name__}")
        moved, arrays = list(self.per_particle), {}
        for key in _KEYS:
            value = getattr(self, key)
            if _is_per_particle(key, value):
                values = np.asarray(value)
                if values.shape[0] != self.part.size:
                    raise ValueError(
                        f"{key}: a per-particle array needs one row per particle of this rank's "
                        f"part ({self.part.size}), got shape {values.shape}"
                    )
                arrays[DATA + key] = values
                moved.append(key)
                object.__setattr__(self, key, None)
        if arrays:
            object.__setattr__(self, "part", self.part.with_arrays(**arrays))
        object.__setattr__(self, "per_particle", tuple(dict.fromkeys(moved)))
        if (
            self._given("neumann")
            and self._given("dirichlet")
            and not self._given("neumann_on")
            and not self._given("dirichlet_on")
        ):
            raise ValueError(
                "neumann_on is required when both dirichlet and neumann data are given"
            )
        for key in ("dirichlet", "neumann"):
            if self._given(f"{key}_on") and not self._given(key):
                raise ValueError(f"{key}_on was given without {key} data")
        if (
            not self._given("dirichlet")
            and not self._given("neumann")
            and not self._given("well_index")
        ):
            raise ValueError(
                "the problem needs Dirichlet or Neumann data: neither dirichlet nor neumann was "
                "given"
            )

    def _given(self, key: str) -> bool:
        return getattr(self, key) is not None or key in self.per_particle

    @classmethod
    def from_problem(cls, problem: Problem, comm: Any) -> DistributedProblem:
        """This rank's block of a whole ``problem`` (held by every rank): its part of the cloud
        and of the problem's values (:func:`block`)."""
        if not isinstance(problem, Problem):
            raise TypeError(f"problem must be a Problem, got {type(problem).__name__}")
        if problem.wells.rate_controlled:
            raise ValueError(
                "rate-controlled wells are solved by the serial backend only (anisph.solve): "
                "give the distributed solve their bottom-hole pressures"
            )
        part = Part.of_cloud(problem.cloud, comm)
        start, stop = block(problem.cloud.n, comm)
        rows = slice(start, stop)
        field_ = problem.mobility
        if field_.is_function or field_.is_constant:
            mobility: Any = field_
        elif field_.is_isotropic:
            mobility = problem.mobility_values[rows, 0, 0]
        else:
            mobility = problem.mobility_values[rows]
        n = problem.cloud.n
        dirichlet = np.zeros(n)
        dirichlet[problem.dirichlet_mask] = problem.dirichlet_values
        neumann = np.zeros(n)
        neumann[problem.neumann_mask] = problem.neumann_values
        has_d, has_n = problem.dirichlet_mask.any(), problem.neumann_mask.any()
        functions = (
            getattr(problem, "dirichlet_function", None),
            getattr(problem, "neumann_function", None),
        )
        return cls(
            part=part,
            comm=comm,
            mobility=mobility,
            source=problem.source_values[rows],
            # Data given as callables stay callables (schemes with boundary points read them).
            dirichlet=(functions[0] or dirichlet[rows]) if has_d else None,
            neumann=(functions[1] or neumann[rows]) if has_n else None,
            dirichlet_on=problem.dirichlet_mask[rows] if has_d else None,
            neumann_on=problem.neumann_mask[rows] if has_n else None,
            exact_pressure=problem.exact_pressure,
            exact_flux=problem.exact_flux,
            name=problem.name,
            well_index=None if problem.well_index is None else problem.well_index[rows],
            well_inflow=None if problem.well_inflow is None else problem.well_inflow[rows],
        )

    def with_part(self, part: Part) -> DistributedProblem:
        """The same problem on another part (the particles after a migration: the per-particle
        data travel in its arrays)."""
        return replace(self, part=part)

    def datum(self, key: str, cloud: ParticleCloud, arrays: Mapping[str, NDArray[Any]]) -> Any:
        """The datum ``key`` ("mobility", "source", "dirichlet", ...) as :class:`Problem` takes it
        on ``cloud``, whose particles are the rows of ``arrays``."""
        if key in self.per_particle:
            return arrays[DATA + key]
        value = getattr(self, key)
        return value(cloud) if isinstance(value, OnCloud) else value

    def mobility_on(self, cloud: ParticleCloud, arrays: Mapping[str, NDArray[Any]]) -> TensorField:
        """The mobility on ``cloud`` (rows of ``arrays``) as a TensorField."""
        return TensorField.coerce(self.datum("mobility", cloud, arrays))

    def masks(
        self, cloud: ParticleCloud, arrays: Mapping[str, NDArray[Any]]
    ) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
        """(Dirichlet, Neumann) masks on ``cloud`` (rows of ``arrays``), by :class:`Problem`'s
        rules."""
        pts = cloud.points
        if self.datum("neumann", cloud, arrays) is None:
            nmask = np.zeros(cloud.n, dtype=bool)
        else:
            spec = self.datum("neumann_on", cloud, arrays)
            nmask = cloud.boundary.copy() if spec is None else _mask(spec, pts, "neumann_on")
        if self.datum("dirichlet", cloud, arrays) is None:
            dmask = np.zeros(cloud.n, dtype=bool)
        else:
            spec = self.datum("dirichlet_on", cloud, arrays)
            dmask = (cloud.boundary & ~nmask) if spec is None else _mask(spec, pts, "dirichlet_on")
        return dmask, nmask

    def local(
        self, cloud: ParticleCloud, arrays: Mapping[str, NDArray[Any]], owned: NDArray[np.bool_]
    ) -> LocalProblem:
        """The :class:`LocalProblem` on a rank's ``cloud`` (its particles and ghosts, rows of
        ``arrays``); ``owned`` marks the rank's own particles. Collective: the checks that concern
        the whole problem are made over all ranks."""
        MPI = mpi()
        comm = self.comm
        pts = cloud.points
        index = arrays["index"]
        neumann = self.datum("neumann", cloud, arrays)
        dirichlet = self.datum("dirichlet", cloud, arrays)
        dmask, nmask = self.masks(cloud, arrays)
        problems: list[str] = []
        both = np.flatnonzero(dmask & nmask & owned)
        if both.size:
            problems.append(f"particle {int(index[both[0]])} is tagged both Dirichlet and Neumann")
        stray = np.flatnonzero(nmask & ~cloud.boundary & owned)
        if stray.size:
            k = int(stray[0])
            problems.append(
                f"neumann_on: particle {int(index[k])} at {pts[k].tolist()} is not a boundary "
                "particle"
            )
        if nmask.any() and cloud.normals is None:
            problems.append(
                "neumann data needs a cloud with outward normals of its boundary particles"
            )
        _raise_collectively(comm, problems)
        counts = np.array(
            [np.count_nonzero(dmask & owned), np.count_nonzero(nmask & owned)], dtype=np.int64
        )
        for key in ("dirichlet_on", "neumann_on"):
            spec = getattr(self, key)
            if isinstance(spec, OnCloud) and spec.empty is not None:
                mask = dmask if key == "dirichlet_on" else nmask
                if not comm.allreduce(bool((mask & owned).any()), op=MPI.LOR):
                    raise ValueError(spec.empty)
        comm.Allreduce(MPI.IN_PLACE, counts, op=MPI.SUM)
        if not counts.any() and not self._given("well_index"):
            raise ValueError(
                "the problem needs Dirichlet or Neumann data, and no particle carries either"
            )
        source = _values(self.datum("source", cloud, arrays), pts, "source")
        dvalues = _subset_values(dirichlet, pts, dmask, "dirichlet")
        if neumann is not None and callable(neumann):
            q = np.asarray(neumann(pts[nmask], cloud.normals[nmask]), dtype=np.float64)
            nvalues = _check_length(q, int(nmask.sum()), "neumann")
        else:
            nvalues = _subset_values(neumann, pts, nmask, "neumann")
        return LocalProblem(
            cloud,
            self.mobility_on(cloud, arrays),
            source_values=source,
            dirichlet_mask=dmask,
            dirichlet_values=dvalues,
            neumann_mask=nmask,
            neumann_values=nvalues,
            pure_neumann=bool(counts[0] == 0) and not self._given("well_index"),
            dirichlet_function=dirichlet if callable(dirichlet) else None,
            neumann_function=neumann if callable(neumann) else None,
            exact_pressure=self.exact_pressure,
            exact_flux=self.exact_flux,
            name=self.name,
            well_index=_well_values(self.datum("well_index", cloud, arrays), cloud.n),
            well_inflow=_well_values(self.datum("well_inflow", cloud, arrays), cloud.n),
        )


def _well_values(value: Any, n: int) -> NDArray[np.float64] | None:
    return None if value is None else np.broadcast_to(np.asarray(value, dtype=float), (n,))


def _is_per_particle(key: str, value: Any) -> bool:
    if value is None or callable(value) or isinstance(value, (TensorField, OnCloud, str)):
        return False
    ndim = np.ndim(value)
    if key == "mobility":
        return ndim in (1, 3)
    return ndim == 1


def _raise_collectively(comm: Any, problems: list[str]) -> None:
    """Raise ValueError on every rank when any rank found a problem (the first one's message)."""
    found = comm.allgather(problems[0] if problems else None)
    first = next((message for message in found if message is not None), None)
    if first is not None:
        raise ValueError(first)


class LocalProblem(Problem):
    """The :class:`Problem` of a rank's particles and ghosts, as the serial code reads it.

    Built from masks and values already evaluated (:meth:`DistributedProblem.local`), so its
    checks are those of the whole problem; :attr:`pure_neumann` is the whole problem's.
    ``dirichlet_function`` / ``neumann_function``: the data as callables, where they are (the
    schemes that need the data off the particles read them, as from a Problem).
    """

    def __init__(
        self,
        cloud: ParticleCloud,
        mobility: TensorField,
        *,
        source_values: NDArray[np.float64],
        dirichlet_mask: NDArray[np.bool_],
        dirichlet_values: NDArray[np.float64],
        neumann_mask: NDArray[np.bool_],
        neumann_values: NDArray[np.float64],
        pure_neumann: bool,
        dirichlet_function: Callable[..., Any] | None = None,
        neumann_function: Callable[..., Any] | None = None,
        exact_pressure: Callable[..., Any] | None = None,
        exact_flux: Callable[..., Any] | None = None,
        name: str = "",
        well_index: NDArray[np.float64] | None = None,
        well_inflow: NDArray[np.float64] | None = None,
    ) -> None:
        self.cloud = cloud
        self.mobility = mobility
        self.well_index = well_index
        self.well_inflow = well_inflow
        self.name = name
        self.exact_pressure = exact_pressure
        self.exact_flux = exact_flux
        self.mobility_values = mobility.evaluate(cloud.points)
        self.dirichlet_mask = dirichlet_mask
        self.neumann_mask = neumann_mask
        self.unknown_mask = ~(dirichlet_mask | neumann_mask)
        self.source_values = source_values
        self.dirichlet_values = dirichlet_values
        self.neumann_values = neumann_values
        self.dirichlet_function = dirichlet_function
        self.neumann_function = neumann_function
        self._pure_neumann = pure_neumann

    @property
    def pure_neumann(self) -> bool:
        """Whether the whole problem has no Dirichlet particle."""
        return self._pure_neumann

    def reference(self) -> LocalProblem:
        """The same part on the reference cloud of a scaled cloud (as
        :meth:`Problem.reference`)."""
        scale = self.cloud.scale
        if scale is None:
            return self
        neumann = self.neumann_values
        if self.neumann_mask.any():
            length = np.linalg.norm(self.cloud.normals[self.neumann_mask] * scale, axis=1)
            neumann = neumann / length
        return LocalProblem(
            self.cloud.reference(),
            self.mobility.in_frame(scale),
            source_values=self.source_values,
            dirichlet_mask=self.dirichlet_mask,
            dirichlet_values=self.dirichlet_values,
            neumann_mask=self.neumann_mask,
            neumann_values=neumann,
            pure_neumann=self._pure_neumann,
            name=self.name,
            well_index=None if self.well_index is None else self.well_index / float(np.prod(scale)),
            well_inflow=None
            if self.well_inflow is None
            else self.well_inflow / float(np.prod(scale)),
        )

    def subset(self, rows: NDArray[np.int64]) -> LocalProblem:
        """The problem of the particles ``rows`` alone (a rank's own, for output)."""
        cloud = self.cloud
        fields = {k: v[rows] for k, v in cloud.fields.items()}
        sub = ParticleCloud(
            cloud.points[rows],
            volumes=cloud.volumes[rows],
            boundary=cloud.boundary[rows],
            spacing=cloud.spacing,
            normals=None if cloud.normals is None else cloud.normals[rows],
            fields=fields,
            scale=cloud.scale,
            domain=cloud.domain,
        )
        place = {
            "dirichlet": np.cumsum(self.dirichlet_mask) - 1,
            "neumann": np.cumsum(self.neumann_mask) - 1,
        }
        dmask, nmask = self.dirichlet_mask[rows], self.neumann_mask[rows]
        mobility = self.mobility
        if not (mobility.is_function or mobility.is_constant):
            mobility = TensorField.per_particle(self.mobility_values[rows])
        return LocalProblem(
            sub,
            mobility,
            source_values=self.source_values[rows],
            dirichlet_mask=dmask,
            dirichlet_values=self.dirichlet_values[place["dirichlet"][rows][dmask]],
            neumann_mask=nmask,
            neumann_values=self.neumann_values[place["neumann"][rows][nmask]],
            pure_neumann=self._pure_neumann,
            dirichlet_function=self.dirichlet_function,
            neumann_function=self.neumann_function,
            exact_pressure=self.exact_pressure,
            exact_flux=self.exact_flux,
            name=self.name,
            well_index=None if self.well_index is None else self.well_index[rows],
            well_inflow=None if self.well_inflow is None else self.well_inflow[rows],
        )


def global_spacing(
    points: NDArray[np.float64], volumes: NDArray[np.float64] | None, n: int, comm: Any
) -> float:
    """The spacing :class:`~anisph.core.cloud.ParticleCloud` would estimate for the whole cloud
    (mean(V)^(1/d) with volumes, else the bounding-box volume per particle to the power 1/d),
    from each rank's part."""
    MPI = mpi()
    d = points.shape[1]
    if volumes is not None:
        total = comm.allreduce(float(np.sum(volumes)), op=MPI.SUM)
        return float(total / n) ** (1.0 / d)
    low = points.min(axis=0) if len(points) else np.full(d, np.inf)
    high = points.max(axis=0) if len(points) else np.full(d, -np.inf)
    comm.Allreduce(MPI.IN_PLACE, low, op=MPI.MIN)
    comm.Allreduce(MPI.IN_PLACE, high, op=MPI.MAX)
    extent = high - low
    if not (extent > 0).all():
        raise ValueError(
            "the spacing of a flat cloud cannot be estimated from its parts; give the cloud's "
            "spacing"
        )
    return float(math.prod(extent) / n) ** (1.0 / d)
