"""The result of a distributed solve: each rank's own particles' pressure, flux and outflow.

:class:`ParallelSolution` holds what its rank owns (in the order of the particles' input index)
and computes what concerns the whole problem collectively: the errors, the boundary fluxes, the
solution gathered on one rank in the input order, and the output: one VTU piece per rank and a
parallel ``.pvtu`` that ParaView opens as one data set.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from ..analysis.errors import relative_errors
from ..core.cloud import ParticleCloud
from ..core.tensors import TensorField
from ..io.points import write
from ..system.selection import Where, selected
from ..system.solution import Solution, undefined_outflow
from ._mpi import mpi
from .problem import FIELD, LocalProblem


class ParallelSolution:
    """Pressure and flux of a problem solved on several ranks (:func:`anisph.parallel.solve`).

    Attributes
    ----------
    comm : the communicator
    problem : the :class:`~anisph.parallel.problem.LocalProblem` of the rank's own particles
    index : (n,) the rank's particles' rows in the input (the whole cloud's order)
    first : the rank's first row of the global numbering (the solver's)
    n_global : the number of particles of the whole problem
    pressure : (n,) p_h at the rank's particles
    flux : (n, d) u_h there
    outflow : (n,) Q_I (as :attr:`anisph.system.solution.Solution.outflow`)
    info : the solve's info, the same on every rank (as :func:`anisph.solve`'s, with ``ranks``,
        ``owned`` and ``ghosts`` per rank, ``halo_width`` in dx, ``peak_memory_mb`` per rank,
        the timings' maxima over the ranks)
    """

    def __init__(
        self,
        comm: Any,
        problem: LocalProblem,
        index: NDArray[np.int64],
        first: int,
        n: int,
        pressure: NDArray[np.float64],
        flux: NDArray[np.float64],
        outflow: NDArray[np.float64],
        info: dict[str, Any],
        system: tuple[sp.csr_matrix, NDArray[np.float64], NDArray[np.int64]] | None = None,
    ) -> None:
        self.comm = comm
        self.problem = problem
        self.index = index
        self.first = first
        self.n_global = n
        self.pressure = pressure
        self.flux = flux
        self.outflow = outflow
        self.info = info
        self._system = system

    @property
    def cloud(self) -> Any:
        """The rank's own particles as a ParticleCloud."""
        return self.problem.cloud

    def __repr__(self) -> str:
        return (
            f"ParallelSolution({self.info.get('scheme')}, n={self.n_global}, "
            f"ranks={self.comm.Get_size()}, solver={self.info.get('solver')}, "
            f"residual={self.info.get('residual', float('nan')):.2g})"
        )

    def gather(self, root: int = 0) -> dict[str, NDArray[Any]] | None:
        """The solution of the whole problem on rank ``root``, in the input order: ``points``,
        ``volumes``, ``pressure``, ``flux``, ``outflow`` (None on the other ranks; collective)."""
        arrays = {
            "points": self.cloud.points,
            "volumes": self.cloud.volumes,
            "pressure": self.pressure,
            "flux": self.flux,
            "outflow": self.outflow,
        }
        return self._gathered(arrays, root)

    def _gathered(
        self, arrays: dict[str, NDArray[Any]], root: int
    ) -> dict[str, NDArray[Any]] | None:
        """The ranks' ``arrays`` (per owned particle) on rank ``root``, put in the input order
        by the ranks' global indices (None on the other ranks; collective)."""
        parts = self.comm.gather((self.index, arrays), root=root)
        if parts is None:
            return None
        index = np.concatenate([i for i, _ in parts])
        out = {}
        for name in arrays:
            values = np.concatenate([a[name] for _, a in parts])
            ordered = np.empty_like(values)
            ordered[index] = values
            out[name] = ordered
        return out

    def gather_solution(self, root: int = 0) -> Solution | None:
        """The whole solution as a serial :class:`~anisph.system.solution.Solution` on rank
        ``root`` (its problem a :class:`~anisph.parallel.problem.LocalProblem` of every particle,
        in the input order; no matrix or flux operator), for the serial writers and plots; None
        on the other ranks (collective)."""
        problem = self.problem
        cloud = problem.cloud
        dirichlet = np.zeros(cloud.n)
        dirichlet[problem.dirichlet_mask] = problem.dirichlet_values
        neumann = np.zeros(cloud.n)
        neumann[problem.neumann_mask] = problem.neumann_values
        arrays = {
            "points": cloud.points,
            "volumes": cloud.volumes,
            "boundary": cloud.boundary,
            "mobility": problem.mobility_values,
            "source": problem.source_values,
            "dirichlet_mask": problem.dirichlet_mask,
            "dirichlet": dirichlet,
            "neumann_mask": problem.neumann_mask,
            "neumann": neumann,
            "pressure": self.pressure,
            "flux": self.flux,
            "outflow": self.outflow,
            **({"normals": cloud.normals} if cloud.normals is not None else {}),
            **{FIELD + k: v for k, v in cloud.fields.items()},
        }
        whole = self._gathered(arrays, root)
        if whole is None:
            return None
        full = ParticleCloud(
            whole["points"],
            volumes=whole["volumes"],
            boundary=whole["boundary"],
            spacing=cloud.spacing,
            normals=whole.get("normals"),
            fields={k[len(FIELD) :]: v for k, v in whole.items() if k.startswith(FIELD)},
            scale=cloud.scale,
            domain=cloud.domain,
        )
        object.__setattr__(full, "volume_method", cloud.volume_method)
        mobility = problem.mobility
        if not (mobility.is_function or mobility.is_constant):
            mobility = TensorField.per_particle(whole["mobility"])
        dmask, nmask = whole["dirichlet_mask"], whole["neumann_mask"]
        gathered = LocalProblem(
            full,
            mobility,
            source_values=whole["source"],
            dirichlet_mask=dmask,
            dirichlet_values=whole["dirichlet"][dmask],
            neumann_mask=nmask,
            neumann_values=whole["neumann"][nmask],
            pure_neumann=problem.pure_neumann,
            exact_pressure=problem.exact_pressure,
            exact_flux=problem.exact_flux,
            name=problem.name,
        )
        return _serial_solution(
            gathered, whole["pressure"], whole["flux"], whole["outflow"], self.info
        )

    def gather_system(self, root: int = 0) -> tuple[sp.csr_matrix, NDArray[np.float64]] | None:
        """The system matrix A and right-hand side b in the input numbering on rank ``root``, as
        the serial :attr:`~anisph.system.solution.Solution.matrix` and ``rhs`` (the solve must
        have run with ``keep_system=True``; None on the other ranks; collective)."""
        if self._system is None:
            raise ValueError("the solve did not keep its system: pass keep_system=True")
        rows, b, columns = self._system
        coo = rows.tocoo()
        mine = (self.index[coo.row], columns[coo.col], coo.data, self.index, b)
        parts = self.comm.gather(mine, root=root)
        if parts is None:
            return None
        r, c, v, i, bb = (np.concatenate([p[k] for p in parts]) for k in range(5))
        n = self.n_global
        rhs = np.empty(n)
        rhs[i] = bb
        return sp.csr_matrix((v, (r, c)), shape=(n, n)), rhs

    def errors(
        self,
        pressure: ArrayLike | Callable[..., ArrayLike] | None = None,
        flux: ArrayLike | Callable[..., ArrayLike] | None = None,
    ) -> dict[str, float]:
        """:func:`anisph.errors` of the whole solution, from the ranks' particles (collective):
        the relative errors over the interior unknown particles, e_p, e_p_max, e_u, e_u_max.

        ``pressure`` and ``flux``: callables of the points, or arrays of the rank's particles;
        by default the problem's exact solution.
        """
        MPI = mpi()
        comm = self.comm
        return relative_errors(
            self.problem,
            self.pressure,
            self.flux,
            pressure,
            flux,
            total=lambda value: float(comm.allreduce(float(value), op=MPI.SUM)),
            top=lambda value: float(comm.allreduce(float(value), op=MPI.MAX)),
            anywhere=lambda value: bool(comm.allreduce(bool(value), op=MPI.LOR)),
        )

    def boundary_flux(self, where: Where) -> float:
        """The total outward flux through the selected particles, summed over the ranks
        (:meth:`anisph.system.solution.Solution.boundary_flux`; collective).

        Parameters
        ----------
        where : "dirichlet", "neumann", "boundary", a boolean mask of the rank's particles,
            indices of particles in the input order (the same on every rank), or a
            callable(points) returning a mask (:func:`~anisph.system.selection.selected`)
        """
        MPI = mpi()
        mask = selected(where, self.problem, index=self.index, n_total=self.n_global)
        chosen = self.outflow[mask]
        if self.comm.allreduce(bool(np.isnan(chosen).any()), op=MPI.LOR):
            raise undefined_outflow(str(self.info.get("scheme")), "some selected particles")
        return float(self.comm.allreduce(float(chosen.sum()), op=MPI.SUM))

    def write(self, path: str | Path) -> Path:
        """Write the solution as a parallel VTU: ``path`` (``.pvtu``) and one piece per rank
        next to it, ``<stem>_<rank>.vtu`` (the arrays of :func:`anisph.write`); collective.
        Returns ``path``."""
        path = Path(path)
        if path.suffix.lower() != ".pvtu":
            raise ValueError(f"path must end in .pvtu, got {str(path)!r}")
        comm = self.comm
        size, rank = comm.Get_size(), comm.Get_rank()
        width = max(4, len(str(size - 1)))
        names = [f"{path.stem}_{r:0{width}d}.vtu" for r in range(size)]
        piece = path.with_name(names[rank])
        if rank == 0:
            path.parent.mkdir(parents=True, exist_ok=True)
        comm.Barrier()
        error = None
        try:
            write(self._serial(), piece)
        except (OSError, ValueError, TypeError) as exc:
            error = f"{piece}: {exc}"
        errors = [e for e in comm.allgather(error) if e is not None]
        if errors:
            raise ValueError(errors[0])
        found = comm.gather(_declarations(piece.read_bytes()) if self.cloud.n else None, root=0)
        if rank == 0:
            declared = next(f for f in found if f is not None)
            path.write_text(_pvtu(*declared, names), encoding="utf-8")
        comm.Barrier()
        return path

    def _serial(self) -> Solution:
        """The rank's part as a serial Solution, for the serial writer."""
        return _serial_solution(self.problem, self.pressure, self.flux, self.outflow, self.info)


def _serial_solution(
    problem: LocalProblem,
    pressure: NDArray[np.float64],
    flux: NDArray[np.float64],
    outflow: NDArray[np.float64],
    info: dict[str, Any],
) -> Solution:
    """A serial Solution of gathered or per-rank values (no matrix, no flux operator)."""

    def unavailable() -> sp.csr_matrix:
        raise ValueError(
            "a distributed solution has no serial matrix; gather_system() gives the system"
        )

    return Solution(
        problem=problem,
        geometry=None,
        pressure=pressure,
        flux=flux,
        matrix=unavailable,
        rhs=np.zeros(problem.cloud.n),
        flux_operator=unavailable,
        info=info,
        outflow=outflow,
    )


_ATTRIBUTE = re.compile(rb'(\w+)="([^"]*)"')


def _declarations(piece: bytes) -> tuple[str, list[str]]:
    """The VTKFile attributes and the point arrays' declarations of a VTU piece."""
    vtk = re.search(rb"<VTKFile\b([^>]*)>", piece)
    attributes = dict(_ATTRIBUTE.findall(vtk.group(1))) if vtk else {}
    head = " ".join(
        f'{k.decode()}="{v.decode()}"'
        for k, v in attributes.items()
        if k in (b"version", b"byte_order", b"header_type")
    )
    point_data = re.search(rb"<PointData\b[^>]*>(.*?)</PointData>", piece, re.DOTALL)
    arrays = []
    for match in re.finditer(rb"<DataArray\b([^>]*)>", point_data.group(1) if point_data else b""):
        found = dict(_ATTRIBUTE.findall(match.group(1)))
        declared = {k: found[k] for k in (b"type", b"Name", b"NumberOfComponents") if k in found}
        arrays.append(" ".join(f'{k.decode()}="{v.decode()}"' for k, v in declared.items()))
    return head, arrays


def _pvtu(head: str, arrays: list[str], pieces: list[str]) -> str:
    """The .pvtu of VTU pieces with the VTKFile attributes ``head`` and point arrays
    ``arrays``."""
    lines = [
        '<?xml version="1.0"?>',
        f'<VTKFile type="PUnstructuredGrid" {head}>',
        '  <PUnstructuredGrid GhostLevel="0">',
        "    <PPointData>",
        *(f"      <PDataArray {a}/>" for a in arrays),
        "    </PPointData>",
        "    <PPoints>",
        '      <PDataArray type="Float64" NumberOfComponents="3"/>',
        "    </PPoints>",
        *(f'    <Piece Source="{name}"/>' for name in pieces),
        "  </PUnstructuredGrid>",
        "</VTKFile>",
    ]
    return "\n".join(lines) + "\n"
