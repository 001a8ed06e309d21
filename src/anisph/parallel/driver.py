"""The distributed solve: :func:`solve` runs the serial discretisation on each rank's particles
and ghosts and solves the assembled system with PETSc.

Steps (every one collective over the communicator):

1. partition: recursive coordinate bisection by particle count (:mod:`anisph.parallel.partition`);
   the particles move to their ranks, each rank owning a contiguous block of the global numbering
   (its particles in the order of their input index);
2. what the whole problem decides, from all ranks' particles: Shepard volumes where the cloud has
   none (on each rank, with a 2h halo), the scheme where it is "auto" (the statistics of
   :class:`anisph.operators.auto.Medium` reduced over the ranks), and what the scheme takes from
   the whole cloud (:meth:`anisph.operators.base.Scheme.for_part`: voronoi's metric, box and kind
   of cells);
3. the ghosts: every particle within the rows' reach (:mod:`anisph.parallel.reach`);
4. each rank builds the serial scheme, Neumann rows and boundary rows on its particles and ghosts
   (:class:`~anisph.parallel.problem.LocalProblem`) as :func:`anisph.solve` does, keeps its own
   rows, maps their columns to the global numbering and hands them to a PETSc matrix, which is
   solved (:mod:`anisph.parallel.linear`);
5. a nonlinear scheme (ntpfa) iterates from that solve as in serial
   (:func:`anisph.system.picard.iterate` on the rank's rows, its
   :class:`~anisph.system.picard.Layout`): at each iterate the ghosts receive the pressure,
   each rank rebuilds its rows at it, the residual's norms and Anderson's least squares run
   over every rank's rows, and the linear step is step 4's solve;
6. the pressure reaches the ghosts again; flux and outflow are computed on each rank's own
   particles, as in serial.

The rows are the serial rows: the same arithmetic on the same particles, up to the order of
additions (a row's pairs come out of another tree).
"""

from __future__ import annotations

import dataclasses
import resource
import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ..core.cloud import DEFAULT_ETA, ParticleCloud
from ..core.exceptions import AnisphWarning
from ..core.kernels import Kernel
from ..core.neighbours import Pairs
from ..core.progress import Reporter, reporter
from ..core.smoothing import graded, widest_spacing
from ..core.sph import Geometry
from ..operators import AUTO, get_scheme
from ..operators.auto import Medium, decide
from ..operators.base import Part as SchemePart
from ..operators.frame import anisotropy_of
from ..operators.positive import DEFAULT_MAX_RADIUS, default_max_radius
from ..system.assembled import Assembled, assemble_system, kernel_pairs_needed, system_around
from ..system.driver import resolve_options
from ..system.flux import flux_values
from ..system.options import Discretisation, SolverOptions
from ..system.picard import Layout, iterate
from ..system.problem import Problem
from ..system.solvers import DIRECT_MAX_NNZ, FILTER_THETA, SYMMETRY_TOL, filtered_matrix
from . import halo as halos
from . import linear
from ._mpi import mpi
from .exchange import migrate
from .partition import bisect, offsets
from .problem import DistributedProblem, LocalProblem, Part
from .reach import kernel_reach, scheme_reach
from .solution import ParallelSolution


class _Ranks:
    """This rank's particles: its own (sorted by input index, with their global row ``gid``) and,
    once a halo is built, its ghosts, merged with them in the order of the input index (the local
    order, in which the serial code sees them)."""

    def __init__(self, comm: Any, owned: dict[str, NDArray[Any]]) -> None:
        self.comm = comm
        self.owned = owned
        self.halo: halos.Halo | None = None
        self.local: dict[str, NDArray[Any]] = owned
        self.owned_rows = np.arange(self.n_owned)
        self.ghost_rows = np.zeros(0, dtype=np.int64)
        self._cloud: tuple[Any, ParticleCloud] | None = None

    @property
    def n_owned(self) -> int:
        return int(self.owned["points"].shape[0])

    @property
    def n_local(self) -> int:
        return int(self.local["points"].shape[0])

    @property
    def is_owned(self) -> NDArray[np.bool_]:
        mask = np.zeros(self.n_local, dtype=bool)
        mask[self.owned_rows] = True
        return mask

    def cloud(self, part: Part) -> ParticleCloud:
        """The ParticleCloud of the particles and ghosts (built once per halo and volumes)."""
        key = (id(self.local), "volumes" in self.local)
        if self._cloud is None or self._cloud[0] != key:
            self._cloud = (key, part.cloud(self.local))
        return self._cloud[1]

    def grow(self, width: NDArray[np.float64]) -> None:
        """Ghosts within the physical ``width`` (d,) of the owned particles, unless the halo there
        covers it."""
        if self.halo is not None and (self.halo.width >= width).all():
            return
        self.halo = halos.build(self.comm, self.owned["points"], width)
        ghosts = self.halo.ghosts(self.comm, self.owned)
        merged = {k: np.concatenate([v, ghosts[k]]) for k, v in self.owned.items()}
        order = np.argsort(merged["index"], kind="stable")
        place = np.empty(len(order), dtype=np.int64)
        place[order] = np.arange(len(order))
        self.local = {k: v[order] for k, v in merged.items()}
        self.owned_rows = place[: self.n_owned]
        self.ghost_rows = place[self.n_owned :]

    def to_local(self, values: NDArray[Any]) -> NDArray[Any]:
        """Values on the owned particles extended to the ghosts, in the local order."""
        out = np.empty((self.n_local, *values.shape[1:]), dtype=values.dtype)
        out[self.owned_rows] = values
        if self.halo is not None:
            out[self.ghost_rows] = self.halo.ghosts(self.comm, {"v": values})["v"]
        return out

    def add(self, name: str, values: NDArray[Any]) -> None:
        """A new per-particle array, given on the owned particles (ghosts get theirs)."""
        self.owned[name] = values
        if self.halo is not None:
            self.local[name] = self.to_local(values)


def solve(
    problem: Problem | DistributedProblem,
    scheme: str | None = None,
    eta: float | None = None,
    kernel: str | Kernel | None = None,
    solver: str | None = None,
    tol: float | None = None,
    maxiter: int | None = None,
    *,
    flux: str | None = None,
    gradient: str | None = None,
    neumann_rows: str | None = None,
    krylov: str | None = None,
    neumann_tol: float | None = None,
    comm: Any = None,
    keep_system: bool = False,
    progress: Callable[[str], Any] | Reporter | None = None,
    discretisation: Discretisation | None = None,
    solver_options: SolverOptions | None = None,
    **scheme_options: Any,
) -> ParallelSolution:
    """Solve -div(M grad p) = g on the ranks of ``comm``: the discretisation of
    :func:`anisph.solve`, its system solved by PETSc (collective).

    Parameters
    ----------
    problem : a whole :class:`~anisph.system.problem.Problem` (the same on every rank; each takes
        its block of it) or a :class:`~anisph.parallel.problem.DistributedProblem` (each rank
        holds a part)
    scheme, eta, kernel, solver, tol, maxiter : as :func:`anisph.solve`
        ``solver``: "auto" (direct while the system has at most
        :data:`~anisph.system.solvers.DIRECT_MAX_NNZ` entries, as in serial), "direct" (LU,
        MUMPS) or "amg" (:mod:`anisph.parallel.linear`); every operator is assembled.
    flux, gradient, neumann_rows, krylov, neumann_tol : as :func:`anisph.solve`
    comm : the mpi4py communicator (default COMM_WORLD)
    keep_system : keep each rank's rows of the system for
        :meth:`~anisph.parallel.solution.ParallelSolution.gather_system`
    progress : a callable receiving one line per stage (on rank 0), or a Reporter
    discretisation, solver_options, **scheme_options : as :func:`anisph.solve`

    Returns
    -------
    ParallelSolution : pressure, flux and outflow of each rank's own particles, and the solve's
        info (the same keys as serial, with the ranks, ghosts, memory and timings)
    """
    MPI = mpi()
    comm = MPI.COMM_WORLD if comm is None else comm
    rank = comm.Get_rank()
    say = reporter(progress if rank == 0 else None)
    t_start = time.perf_counter()
    timings: dict[str, float] = {}
    disc, opts = resolve_options(
        None,
        discretisation,
        solver_options,
        dict(
            scheme=scheme,
            eta=eta,
            kernel=kernel,
            gradient=gradient,
            flux=flux,
            neumann_rows=neumann_rows,
            options=scheme_options or None,
        ),
        dict(solver=solver, tol=tol, maxiter=maxiter, krylov=krylov, neumann_tol=neumann_tol),
    )
    if opts.matrix_free:
        raise ValueError("matrix_free=True: the petsc backend assembles every operator")
    if isinstance(problem, Problem):
        distributed = DistributedProblem.from_problem(problem, comm)
    elif isinstance(problem, DistributedProblem):
        distributed = problem
    else:
        raise TypeError(
            f"problem must be a Problem or a DistributedProblem, got {type(problem).__name__}"
        )
    part = distributed.part
    d = part.dim

    t0 = time.perf_counter()
    moved = migrate(comm, part.arrays, bisect(part.arrays["points"], comm))
    order = np.argsort(moved["index"], kind="stable")
    owned = {k: v[order] for k, v in moved.items()}
    starts = offsets(len(order), comm)
    first, n_global = int(starts[rank]), int(starts[-1])
    owned["gid"] = np.arange(first, first + len(order), dtype=np.int64)
    ranks = _Ranks(comm, owned)
    timings["partition"] = time.perf_counter() - t0
    say(
        f"partition: {n_global} particles on {comm.Get_size()} ranks ({timings['partition']:.2f} s)"
    )

    # Lengths in units of the kernels' spacing (of the reference cloud) to physical widths.
    scale = np.ones(d) if part.scale is None else np.asarray(part.scale, dtype=np.float64)
    dx = part.spacing / float(np.prod(scale)) ** (1.0 / d)

    def physical(width: float) -> NDArray[np.float64]:
        return width * dx * scale

    t0 = time.perf_counter()
    if "volumes" not in owned:
        eta_v, kernel_v = part.shepard or (DEFAULT_ETA, "cubic")
        ranks.grow(physical(kernel_reach(eta_v, kernel_v, d)))
        cloud = ranks.cloud(part)
        if part.shepard is not None:
            cloud = cloud.with_shepard_volumes(eta_v, kernel_v)
        volumes = cloud.volumes
        ranks.add("volumes", np.ascontiguousarray(volumes[ranks.owned_rows]))
    # One smoothing length or one per particle, decided on the whole cloud.
    inner = ~owned["boundary"]
    widest = widest_spacing(owned["volumes"], owned["boundary"], part.spacing, d)
    widest = float(comm.allreduce(widest if inner.any() else 0.0, op=mpi().MAX))
    chosen = None
    if disc.scheme == AUTO:
        # The medium's jump test reads nearest neighbours: ghosts to the widest default support.
        eta = DEFAULT_ETA if disc.eta is None else disc.eta
        ranks.grow(physical(kernel_reach(eta, disc.kernel, d)))
    whole = _part(ranks, distributed, part)
    if disc.scheme == AUTO:
        with warnings.catch_warnings():
            if rank:
                warnings.simplefilter("ignore", AnisphWarning)
            boundary = _reference(ranks, distributed, part)[0].boundary
            name, reason = decide(
                Medium.of_part(whole, boundary, part.cells is not None, part.domain is not None)
            )
        disc = dataclasses.replace(disc, scheme=name)
        chosen = {"scheme": name, "reason": reason}
        say(f"scheme auto: {name} ({reason})")
    scheme = get_scheme(disc.scheme)
    smoothing = disc.smoothing
    if smoothing == "auto":
        smoothing = "variable" if graded(widest, disc.eta_in_effect) else "uniform"
    reach_disc = disc = dataclasses.replace(disc, smoothing=smoothing)
    if smoothing == "variable":
        if not isinstance(problem, Problem):
            raise ValueError(
                "smoothing: variable smoothing lengths need the whole cloud (each particle's "
                "from its neighbours, grown where they are degenerate): pass the whole Problem "
                "(every rank its copy), or smoothing='uniform'"
            )
        # The serial lengths of the whole reference cloud, the same on every rank; the halo
        # reaches as far as the longest of them.
        whole_h = disc.geometry(problem.reference().cloud).h_particles
        assert whole_h is not None
        ranks.add("smoothing_length", whole_h[owned["index"]])
        reach_disc = dataclasses.replace(disc, eta=float(whole_h.max()) / dx)
    any_neumann = _any(comm, distributed.masks(ranks.cloud(part), ranks.local)[1])
    positive = scheme.capabilities.positive_stencils or (any_neumann and disc.rows == "positive")
    width = scheme_reach(
        reach_disc,
        d,
        any_neumann,
        anisotropy_of(whole.log_mean),
        _positive_radius(whole) if positive else DEFAULT_MAX_RADIUS,
    )
    # A grid's cells: every face of an owned cell within the halo (its faces are the pairs).
    width = max(width, part.cell_reach() / dx)
    ranks.grow(physical(width))
    # The ghosts have grown: the scheme sees the part it assembles on.
    options = scheme.for_part(disc.scheme_options, _part(ranks, distributed, part))
    timings["halo"] = time.perf_counter() - t0
    n_ghosts = ranks.n_local - ranks.n_owned
    say(
        f"halo: {width:.3g} dx, rank 0 has {n_ghosts} ghosts "
        f"({n_ghosts / max(ranks.n_owned, 1):.3g} of its own particles)"
    )

    t0 = time.perf_counter()
    cloud = ranks.cloud(part)
    physical_problem = distributed.local(cloud, ranks.local, ranks.is_owned)
    local = physical_problem.reference()
    own_points = local.cloud.points[ranks.owned_rows]
    box = _box(comm, own_points)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", AnisphWarning)
        lengths = ranks.local.get("smoothing_length")
        geometry, pairs, built = _assemble(local, disc, options, box, any_neumann, say, lengths)
    _warn_once(comm, caught)
    timings["assembly"] = time.perf_counter() - t0

    own = ranks.owned_rows
    rows = _own_rows(built.A, own)
    nnz = int(comm.allreduce(int(rows.nnz), op=MPI.SUM))
    _warn_unstable(comm, rows, own, local, disc.scheme)
    solver = _Solver(comm, local, ranks, first, n_global, opts, built.row_scale, timings)
    # The rank's rows are taken from A; the Assembled no longer holds it.
    A_local, built.A = built.A, None
    p_own, lin = solver(A_local, built.b, say, rows)
    del A_local
    # Identity rows: an iterative solve meets them to its tolerance; the data are known exactly.
    fixed = local.dirichlet_mask[own]
    known = local.dirichlet_values[(np.cumsum(local.dirichlet_mask) - 1)[own][fixed]]
    p_own[fixed] = known
    picard = None
    if built.nonlinear is not None:
        # The warm start's solution, then the scheme's nonlinear iteration on the ranks'
        # rows (the pressure's ghosts exchanged before each rebuild, the norms and Anderson's
        # least squares reduced over the ranks); the system at its fixed point gives the
        # outflows and the fluxes, as in serial.
        t0 = time.perf_counter()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", AnisphWarning)
            p_own, built, picard = iterate(
                built.nonlinear,
                p_own,
                lambda again: system_around(local, geometry, disc, again),
                solver,
                fixed,
                say,
                _Layout(ranks),
            )
        _warn_once(comm, caught)
        lin["iterations"] = picard["linear_iterations"] + lin["iterations"]
        lin["residual"] = picard["residual"]
        p_own[fixed] = known
        rows = _own_rows(built.A, own)
        timings["picard"] = time.perf_counter() - t0
    b_own = built.b[own]
    paths = INDEX_LISTS + scheme.capabilities.index_lists
    _global_indices(comm, built.info, paths, ranks.local["index"], ranks.is_owned)
    _summed(comm, built.info, scheme.capabilities.counts)

    t0 = time.perf_counter()
    p = ranks.to_local(p_own)
    u, outflow = _flux_and_outflow(local, disc, geometry, built, rows, p, own)
    if part.scale is not None:
        u = u * scale[None, :]
        outflow = outflow * float(np.prod(scale))
    timings["flux"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - t_start

    info: dict[str, Any] = {
        "backend": "petsc",
        "scheme": disc.scheme,
        "auto": chosen,
        "eta": geometry.eta,
        "kernel": geometry.kernel.name,
        "h": float(comm.allreduce(geometry.h, op=MPI.MAX)),
        "smoothing": disc.smoothing,
        "n": n_global,
        "dim": d,
        "pairs": int(
            comm.allreduce(0 if pairs is None else int(pairs.counts[own].sum()), op=MPI.SUM)
        ),
        "nnz": nnz,
        "matrix_free": False,
        "flux_method": disc.flux_method,
        "gradient": geometry.gradient_method,
        "ranks": comm.Get_size(),
        "halo_width": width,
        "owned": comm.allgather(ranks.n_owned),
        "ghosts": comm.allgather(n_ghosts),
        "peak_memory_mb": comm.allgather(
            resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
        ),
    }
    for key, value in built.info.items():
        info.setdefault(key, value)
    info.update(lin)
    if picard is not None:
        info["picard"] = picard
    info["timings"] = {key: comm.allreduce(value, op=MPI.MAX) for key, value in timings.items()}
    return ParallelSolution(
        comm=comm,
        problem=physical_problem.subset(own),
        index=ranks.owned["index"],
        first=first,
        n=n_global,
        pressure=p_own,
        flux=u,
        outflow=outflow,
        info=info,
        system=(rows, b_own, ranks.local["index"]) if keep_system else None,
    )


class _Solver:
    """The distributed solves of a rank's systems: A p = b from the rows of its particles and
    ghosts (local columns), as the serial driver solves it (``solver`` "auto": direct up to
    :data:`~anisph.system.solvers.DIRECT_MAX_NNZ` entries; the symmetric reduction with the
    warm start's ``row_scale`` where AMG runs; the bordered system of a pure Neumann problem);
    a nonlinear scheme's Picard iteration calls it once per iterate."""

    def __init__(
        self,
        comm: Any,
        local: LocalProblem,
        ranks: _Ranks,
        first: int,
        n_global: int,
        opts: SolverOptions,
        row_scale: NDArray[np.float64] | None,
        timings: dict[str, float],
    ) -> None:
        self.comm, self.local, self.ranks = comm, local, ranks
        self.first, self.n_global = first, n_global
        self.opts, self.row_scale, self.timings = opts, row_scale, timings

    def __call__(
        self,
        A_local: sp.csr_matrix,
        b_local: NDArray[np.float64],
        say: Reporter | None = None,
        rows: sp.csr_matrix | None = None,
    ) -> tuple[NDArray[np.float64], dict[str, Any]]:
        """p at the rank's own particles and the solver's report (``say``: its lines; ``rows``:
        the rank's own rows of ``A_local`` where the caller holds them); the PETSc set-up and
        solve times add to ``timings``."""
        comm, local, ranks, opts = self.comm, self.local, self.ranks, self.opts
        first, n_global = self.first, self.n_global
        MPI = mpi()
        t0 = time.perf_counter()
        own = ranks.owned_rows
        if rows is None:
            rows = _own_rows(A_local, own)
        b_own = b_local[own]
        gid = ranks.local["gid"]
        nnz = int(comm.allreduce(int(rows.nnz), op=MPI.SUM))
        method = opts.solver
        if method == "auto":
            method = "direct" if nnz <= DIRECT_MAX_NNZ else "amg"
        symmetric = None
        if method == "amg" and self.row_scale is not None and not local.pure_neumann:
            symmetric = _symmetric_system(
                comm, local, A_local, b_local, self.row_scale, own, gid, first, n_global
            )
        P = None
        if symmetric is not None:
            A, b = symmetric
        elif local.pure_neumann:
            A, b = _bordered(comm, local, rows, b_own, gid, first, n_global, own)
        else:
            A = linear.create_matrix(comm, _to_global(rows, gid, n_global), first, n_global)
            b = linear.vector(comm, b_own, n_global)
            if method == "amg":
                filtered = filtered_matrix(A_local, FILTER_THETA)
                filtered = filtered if len(own) == filtered.shape[0] else filtered[own]
                P = linear.create_matrix(comm, _to_global(filtered, gid, n_global), first, n_global)
        setup = time.perf_counter() - t0
        self._add("petsc_setup", setup)
        if say is not None:
            kind = " (CG on the symmetric system)" if symmetric is not None else ""
            say(f"system: {n_global} rows, nnz {nnz}, {method}{kind} ({setup:.2f} s)")

        # The serial solver's check: the true residual of A itself (also after the reduction).
        bnorm = float(np.sqrt(comm.allreduce(float(b_own @ b_own), op=MPI.SUM)))

        def at_particles(x: Any) -> NDArray[np.float64]:
            return ranks.to_local(np.asarray(x.getArray(readonly=True))[: ranks.n_owned].copy())

        def residual(x: Any) -> float:
            r = b_own - rows @ at_particles(x)
            norm = float(np.sqrt(comm.allreduce(float(r @ r), op=MPI.SUM)))
            return norm / bnorm if bnorm > 0 else norm

        def floor(x: Any) -> float:
            return linear.residual_floor(comm, rows, at_particles(x), bnorm)

        t0 = time.perf_counter()
        x, lin = linear.solve(
            comm,
            A,
            b,
            solver=method,
            tol=opts.tol,
            maxiter=opts.maxiter,
            krylov=opts.krylov,
            symmetric=symmetric is not None,
            preconditioner=P,
            residual=None if local.pure_neumann else residual,
            residual_floor=None if local.pure_neumann else floor,
        )
        elapsed = time.perf_counter() - t0
        self._add("solve", elapsed)
        values = np.asarray(x.getArray(readonly=True)).copy()
        for obj in (A, P, b, x):
            if obj is not None:
                obj.destroy()
        if local.pure_neumann:
            lin.update(_neumann_multiplier(comm, local, values, own, opts.neumann_tol))
        if say is not None:
            say(
                f"solve ({lin['solver']}): {lin['iterations']} iterations, residual "
                f"{lin['residual']:.2g} in {elapsed:.2f} s"
            )
        return values[: ranks.n_owned], lin

    def _add(self, key: str, seconds: float) -> None:
        self.timings[key] = self.timings.get(key, 0.0) + seconds


class _Layout(Layout):
    """A rank's rows of the distributed system for the Picard iteration
    (:class:`~anisph.system.picard.Layout`): its own rows, its ghosts' pressure from their
    owners, sums and gathers over the communicator."""

    def __init__(self, ranks: _Ranks) -> None:
        self.ranks = ranks

    def rows(self, values: Any) -> Any:
        own = self.ranks.owned_rows
        return values if len(own) == values.shape[0] else values[own]

    def extend(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        return self.ranks.to_local(p)

    def sum(self, values: NDArray[np.float64]) -> NDArray[np.float64]:
        out = np.array(values, dtype=np.float64)
        self.ranks.comm.Allreduce(mpi().IN_PLACE, out, op=mpi().SUM)
        return out

    def gather(self, block: NDArray[np.float64]) -> list[NDArray[np.float64]]:
        return list(self.ranks.comm.allgather(block))


def _warn_once(comm: Any, caught: list[warnings.WarningMessage]) -> None:
    """The warnings of the ranks' assemblies, each distinct one once, from rank 0 (a scheme's
    warning counts and names the particles of the rank that raised it, ghosts included)."""
    mine = [(str(w.message), w.category) for w in caught]
    found = comm.gather(mine, root=0)
    if found is None:
        return
    seen: set[str] = set()
    for rank, messages in enumerate(found):
        for message, category in messages:
            if message in seen:
                continue
            seen.add(message)
            where = (
                f" (rank {rank}; particle indices of that rank's cloud)" if len(found) > 1 else ""
            )
            warnings.warn(f"{message}{where}", category, stacklevel=3)


INDEX_LISTS = (("neumann_fallback",),)
"""Lists of particle indices in the Neumann rows' diagnostics (the scheme's own are its
``capabilities.index_lists``): renumbered to the input's rows (owned only)."""


def _at(comm: Any, info: dict[str, Any], path: tuple[str, ...]) -> tuple[Any, bool, bool]:
    """(the dict of ``info`` on this rank that would hold ``path``, or None; whether it holds its
    last key here; whether some rank does): collective, so that every rank takes the same
    branch."""
    holder: Any = info
    for key in path[:-1]:
        holder = holder.get(key) if isinstance(holder, dict) else None
    present = isinstance(holder, dict) and path[-1] in holder
    return holder, present, bool(comm.allreduce(present, op=mpi().LOR))


def _global_indices(
    comm: Any,
    info: dict[str, Any],
    paths: tuple[tuple[str, ...], ...],
    index: NDArray[np.int64],
    owned: NDArray[np.bool_],
) -> None:
    """Replace the lists of local particle indices at ``paths`` of ``info`` by the whole
    problem's lists of input rows (the owned particles' of every rank)."""
    for path in paths:
        holder, present, anywhere = _at(comm, info, path)
        if not anywhere:
            continue
        local = np.asarray(holder[path[-1]] if present else [], dtype=np.int64)
        mine = [int(i) for i in index[local[owned[local]]]] if local.size else []
        everything = sorted(i for part in comm.allgather(mine) for i in part)
        if isinstance(holder, dict):
            holder[path[-1]] = everything


def _summed(comm: Any, info: dict[str, Any], paths: tuple[tuple[str, ...], ...]) -> None:
    """Replace the counts at ``paths`` of ``info`` (each rank's share, its owned rows') by their
    sums over the ranks."""
    for path in paths:
        holder, present, anywhere = _at(comm, info, path)
        if not anywhere:
            continue
        total = int(comm.allreduce(int(holder[path[-1]]) if present else 0, op=mpi().SUM))
        if isinstance(holder, dict):
            holder[path[-1]] = total


def _any(comm: Any, mask: NDArray[np.bool_]) -> bool:
    return bool(comm.allreduce(bool(mask.any()), op=mpi().LOR))


def _own_rows(A_local: sp.csr_matrix, own: NDArray[np.int64]) -> sp.csr_matrix:
    """The rank's own rows of its system (local columns); every row where it has no ghosts
    (one rank): no copy."""
    return A_local if len(own) == A_local.shape[0] else sp.csr_matrix(A_local[own])


def _diagonal(rows: sp.csr_matrix, own: NDArray[np.int64]) -> NDArray[np.float64]:
    """The diagonal entries of the rank's rows: row k's entry in column own[k]."""
    counts = np.diff(rows.indptr)
    owner = np.repeat(np.arange(rows.shape[0]), counts)
    on = rows.indices == own[owner]
    return np.bincount(owner[on], weights=rows.data[on], minlength=rows.shape[0])


def _to_global(rows: sp.csr_matrix, gid: NDArray[np.int64], n_global: int) -> sp.csr_matrix:
    """Rows with their local columns renumbered to the global rows ``gid`` of the particles."""
    rows = sp.csr_matrix(rows)
    return sp.csr_matrix(
        (rows.data, gid[rows.indices], rows.indptr), shape=(rows.shape[0], n_global)
    )


def _reference(ranks: _Ranks, distributed: DistributedProblem, part: Part) -> tuple[Any, Any]:
    """The rank's reference cloud (particles and ghosts) and the mobility in its frame."""
    cloud = ranks.cloud(part)
    mobility = distributed.mobility_on(cloud, ranks.local)
    if part.scale is None:
        return cloud, mobility
    return cloud.reference(), mobility.in_frame(part.scale)


def _box(comm: Any, points: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    MPI = mpi()
    d = points.shape[1]
    low = points.min(axis=0) if len(points) else np.full(d, np.inf)
    high = points.max(axis=0) if len(points) else np.full(d, -np.inf)
    comm.Allreduce(MPI.IN_PLACE, low, op=MPI.MIN)
    comm.Allreduce(MPI.IN_PLACE, high, op=MPI.MAX)
    return low, high


def _positive_radius(whole: SchemePart) -> float:
    """The largest default candidate radius of positive stencils (in dx) over the whole medium:
    :func:`anisph.operators.positive.default_max_radius` on every rank's own particles,
    maximised."""
    own = whole.tensors[whole.owned]
    local = float(default_max_radius(own).max()) if len(own) else 0.0
    return float(whole.reduce(local, "max"))


def _assemble(
    local: LocalProblem,
    disc: Discretisation,
    options: Any,
    box: tuple[NDArray[np.float64], NDArray[np.float64]],
    any_neumann: bool,
    say: Reporter,
    lengths: NDArray[np.float64] | None = None,
) -> tuple[Geometry, Pairs | None, Assembled]:
    """The serial driver's assembly (:func:`anisph.system.assembled.assemble_system`) on a rank's
    particles and ghosts, with the whole cloud's box and the scheme's options for the rank's
    part (:meth:`~anisph.operators.base.Scheme.for_part`): the geometry (on the whole cloud's
    variable ``lengths`` where given), the kernel's pairs where needed, and the system."""
    geometry = disc.geometry(local.cloud, lengths)
    needed = kernel_pairs_needed(get_scheme(disc.scheme), disc, any_neumann)
    pairs = geometry.pairs if needed else None
    built = assemble_system(local, geometry, disc, box=box, options=options, say=say)
    return geometry, pairs, built


def _part(ranks: _Ranks, distributed: DistributedProblem, part: Part) -> SchemePart:
    """The rank's particles and ghosts as a scheme sees a part of the whole cloud (reference
    frame), with the ranks' collective operations."""
    cloud, mobility = _reference(ranks, distributed, part)
    comm = ranks.comm
    return SchemePart(
        points=cloud.points,
        tensors=mobility.evaluate(cloud.points),
        owned=ranks.is_owned,
        ids=np.asarray(ranks.local["index"], dtype=np.int64),
        n=part.n,
        reduce=_reducer(comm),
        allgather=comm.allgather,
        rank=comm.Get_rank(),
    )


def _reducer(comm: Any) -> Callable[[Any, str], Any]:
    """reduce(value, op) over the ranks: arrays element-wise (float64), scalars and flags as
    they are."""
    MPI = mpi()
    ops = {"sum": MPI.SUM, "min": MPI.MIN, "max": MPI.MAX, "and": MPI.LAND, "or": MPI.LOR}

    def reduce(value: Any, op: str) -> Any:
        if isinstance(value, np.ndarray):
            out = np.array(value, dtype=np.float64)
            comm.Allreduce(MPI.IN_PLACE, out, op=ops[op])
            return out
        return comm.allreduce(value, op=ops[op])

    return reduce


def _warn_unstable(
    comm: Any, rows: sp.csr_matrix, own: NDArray[np.int64], local: LocalProblem, scheme: str
) -> None:
    """The serial driver's warning on rows with a non-positive diagonal, counted over all
    ranks."""
    MPI = mpi()
    counts = np.zeros(2, dtype=np.int64)
    unknown = local.unknown_mask[own]
    if rows.shape[0]:
        diag = _diagonal(rows, own)
        counts[:] = int((diag[unknown] <= 0).sum()), int(unknown.sum())
    comm.Allreduce(MPI.IN_PLACE, counts, op=MPI.SUM)
    if counts[0] and comm.Get_rank() == 0:
        warnings.warn(
            f"scheme {scheme!r}: {counts[0]} of {counts[1]} rows have a non-positive diagonal, "
            "so the discrete operator is not stable for this medium (typically jumps of M) and "
            "its solution may leave the data's bounds or not be found; scheme='voronoi' is "
            "conservative and monotone at any contrast",
            AnisphWarning,
            stacklevel=3,
        )


def _symmetric_system(
    comm: Any,
    local: LocalProblem,
    A_local: sp.csr_matrix,
    b: NDArray[np.float64],
    scale: NDArray[np.float64],
    own: NDArray[np.int64],
    gid: NDArray[np.int64],
    first: int,
    n_global: int,
) -> tuple[Any, Any] | None:
    """The serial solver's symmetric reduction (diag(s) A on the unknowns, s = ``scale``, the
    Dirichlet columns moved to the right-hand side), with the Dirichlet rows kept as identity
    rows so that the numbering stays; (PETSc matrix, right-hand side), or None where
    the reduced system is not symmetric with a positive diagonal (then GMRES, as in serial)."""
    MPI = mpi()
    fixed = local.dirichlet_mask
    unknown_own = ~fixed[own]
    ok = bool(np.isfinite(scale[own]).all() and (scale[own][unknown_own] > 0).all())
    scaled = sp.csr_matrix(sp.diags(scale[own]) @ A_local[own])
    keep_columns = sp.diags((~fixed).astype(np.float64))
    inner = sp.csr_matrix(scaled @ keep_columns)
    moved = scaled @ np.where(fixed, b, 0.0)
    rhs_own = np.where(unknown_own, scale[own] * b[own] - moved, b[own])
    # Dirichlet rows: the identity (their entries are dropped, the unit diagonal put back).
    inner = sp.csr_matrix(sp.diags(unknown_own.astype(np.float64)) @ inner)
    identity = sp.csr_matrix(
        (np.ones(int((~unknown_own).sum())), (np.flatnonzero(~unknown_own), own[~unknown_own])),
        shape=inner.shape,
    )
    rows = sp.csr_matrix(inner + identity)
    rows.eliminate_zeros()
    diag = _diagonal(rows, own)
    ok = ok and bool((diag > 0).all())
    if not comm.allreduce(ok, op=MPI.LAND):
        return None
    size = comm.allreduce(float(np.abs(inner.data).max()) if inner.nnz else 0.0, op=MPI.MAX)
    K = linear.create_matrix(comm, _to_global(rows, gid, n_global), first, n_global)
    if not K.isSymmetric(SYMMETRY_TOL * size):
        K.destroy()
        return None
    return K, linear.vector(comm, rhs_own, n_global)


def _bordered(
    comm: Any,
    local: LocalProblem,
    rows: sp.csr_matrix,
    b_own: NDArray[np.float64],
    gid: NDArray[np.int64],
    first: int,
    n_global: int,
    own: NDArray[np.int64],
) -> tuple[Any, Any]:
    """The serial bordered system of a pure Neumann problem, [[A, c], [V^T, 0]] (c = 1 on the
    unknown rows): the multiplier's row and column are global row n, held by the last rank."""
    size, rank = comm.Get_size(), comm.Get_rank()
    last = rank == size - 1
    unknown = local.unknown_mask[own]
    global_rows = _to_global(rows, gid, n_global + 1)
    column = sp.csr_matrix(
        (
            np.ones(int(unknown.sum())),
            (np.flatnonzero(unknown), np.full(int(unknown.sum()), n_global)),
        ),
        shape=global_rows.shape,
    )
    block = sp.csr_matrix(global_rows + column)
    volumes = np.ascontiguousarray(local.cloud.volumes[own])
    counts = comm.allgather(len(volumes))
    everything = np.empty(n_global if last else 0)
    comm.Gatherv(volumes, [everything, counts] if last else None, root=size - 1)
    rhs_own = b_own
    if last:
        border = sp.csr_matrix(
            (everything, (np.zeros(n_global, dtype=np.int64), np.arange(n_global))),
            shape=(1, n_global + 1),
        )
        block = sp.vstack([block, border], format="csr")
        rhs_own = np.append(b_own, 0.0)
    A = linear.create_matrix(comm, block, first, n_global + 1)
    return A, linear.vector(comm, rhs_own, n_global + 1)


def _neumann_multiplier(
    comm: Any, local: LocalProblem, values: NDArray[np.float64], own: NDArray[np.int64], tol: float
) -> dict[str, float]:
    """The zero-mean multiplier of a pure Neumann solve (on the last rank) and the serial
    compatibility check of the data (ValueError beyond ``neumann_tol``)."""
    MPI = mpi()
    size = comm.Get_size()
    lam = float(values[-1]) if comm.Get_rank() == size - 1 else 0.0
    lam = float(comm.bcast(lam, root=size - 1))
    g = local.source_values[own][local.unknown_mask[own]]
    cloud = local.cloud
    low, high = _box(comm, cloud.points[own])
    extent = float(np.mean(high - low))
    nmask = local.neumann_mask
    q = local.neumann_values[(np.cumsum(nmask) - 1)[own][nmask[own]]]
    sums = np.array([np.abs(g).sum(), len(g), np.abs(q).sum(), len(q)], dtype=np.float64)
    comm.Allreduce(MPI.IN_PLACE, sums, op=MPI.SUM)
    scale = sums[0] / sums[1] if sums[1] else 0.0
    scale += 2.0 * cloud.dim / extent * (sums[2] / sums[3] if sums[3] else 0.0)
    imbalance = abs(lam) / scale if scale > 0 else abs(lam)
    if imbalance > tol:
        raise ValueError(
            f"neumann: the data are incompatible with the source (a pure Neumann problem needs "
            f"int g dV = int q_N dS): the zero-mean multiplier is a uniform source of {lam:.4g}, "
            f"{imbalance:.3g} of the data's size (neumann_tol = {tol:g})"
        )
    return {"neumann_multiplier": lam, "neumann_imbalance": imbalance}


def _flux_and_outflow(
    local: LocalProblem,
    disc: Discretisation,
    geometry: Geometry,
    built: Assembled,
    rows: sp.csr_matrix,
    p: NDArray[np.float64],
    own: NDArray[np.int64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """u_h and the outflow Q at the rank's own particles from p at its particles and ghosts, as
    the serial driver computes them (in the frame of ``local``)."""
    n, d = local.cloud.n, local.cloud.dim
    Lp = -(rows @ p)
    if built.boundary_rhs is not None:
        # The data terms of rows with boundary points belong to L_h p, not to g.
        Lp += built.boundary_rhs[own]
    held = built.held
    is_held = np.zeros(n, dtype=bool)
    is_held[held] = True
    mine = is_held[own]
    boundary_rows = built.boundary_rows
    at = np.cumsum(is_held) - 1
    chosen = at[own][mine]
    reaction = boundary_rows[chosen] @ p
    if built.boundary_rhs is not None:
        reaction += built.boundary_rhs[held[chosen]]
    empty = np.diff(boundary_rows.indptr)[chosen] == 0
    reaction[empty] = np.nan
    Lp[mine] = reaction
    if local.well_index is not None:
        # The outflow is the scheme's own balance: a Peaceman well's production (as serially).
        Lp += np.where(local.unknown_mask, local.well_index * p / built.volumes, 0.0)[own]
    outflow = built.volumes[own] * (local.source_values[own] + Lp)
    mobility = local.mobility_values
    flux = disc.flux_method
    if flux == "pairs":
        u = (built.pair_flux(geometry, mobility) @ p).reshape(n, d)[own]
    else:
        u = flux_values(geometry, mobility, p, flux)[own]
    return np.ascontiguousarray(u), outflow
