"""SPE10 model 2 (Christie & Blunt 2001): a layer or the whole 60 x 220 x 85 grid, the field's
standard real data set for heterogeneous media (theory §10, §11).

The case reads SPE's ``spe_perm.dat`` (plain or gzipped; a user passes their own copy, or sets
``ANISPH_SPE10``) and solves on the grid's cloud (:meth:`CartesianGrid.cloud`):

- ``flow="x"`` (or "y", "z"): a pressure drop, p = 1 on the low side of that axis and 0 on the
  high side, no flow through the other sides (Neumann particles with q_N = 0);
- ``flow="five-spot"``: a quarter five-spot, an injector at p = 1 in the cells (1, 1) and a
  producer at p = 0 in the cells (nx, ny) (the whole column in 3D: interior Dirichlet particles at
  the cell centres), no flow through every side.

g = 0 and the data lie in [0, 1]: a monotone scheme keeps the pressure there
(:attr:`Spe10Case.bounds`).
:meth:`Spe10Case.reference` solves the same problem with two-point flux finite volumes on the
cells (:func:`anisph.reference.tpfa`), optionally refined.
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from ..core.cloud import ParticleCloud
from ..core.tensors import TensorField
from ..io.grids import SIDES, CartesianGrid, side_conditions
from ..io.reservoir import read_grid
from ..reference.two_point import TPFASolution, tpfa
from ..system.problem import Problem
from .base import Array, Case, check_choice

SPE10_ENV = "ANISPH_SPE10"
"""Environment variable naming the SPE10 permeability file when the case gets no ``path``."""

FLOWS = ("x", "y", "z", "five-spot")


@functools.lru_cache(maxsize=2)
def _read(path: str) -> CartesianGrid:
    return read_grid(path)


def spe10_path(path: str | os.PathLike[str] | None = None) -> Path:
    """The SPE10 file: ``path``, else ``$ANISPH_SPE10``; ValueError when neither names a file."""
    chosen = path if path is not None else os.environ.get(SPE10_ENV)
    if chosen is None:
        raise ValueError(f"the spe10 case needs SPE's spe_perm.dat: pass path= or set {SPE10_ENV}")
    p = Path(chosen)
    if not p.is_file():
        raise ValueError(f"spe10: {p} is not a file")
    return p


@dataclass(frozen=True)
class Spe10Case(Case):
    """SPE10 model 2: a layer (``layer=k``, 2D), a layer range (``layer=(first, last)``, 3D) or the
    whole model (``layer=None``), with a pressure drop along an axis or a quarter five-spot.

    Parameters
    ----------
    path : the SPE10 ``spe_perm.dat`` (plain or .gz); None: ``$ANISPH_SPE10``
    layer : int, (first, last) or None (1-based; 1-35 Tarbert, 36-85 Upper Ness)
    flow : "x", "y", "z" or "five-spot"
    """

    path: str | None = None
    layer: int | tuple[int, int] | None = 50
    flow: str = "x"

    name: ClassVar[str] = "spe10"
    exact: ClassVar[bool] = False
    own_cloud: ClassVar[bool] = True

    def __post_init__(self) -> None:
        check_choice(self.flow, FLOWS, "flow", self.name)
        if self.flow == "z" and isinstance(self.layer, int):
            raise ValueError("spe10: flow='z' needs a 3D model (layer=None or a range)")

    @property
    def dim(self) -> int:  # type: ignore[override]
        return 2 if isinstance(self.layer, (int, np.integer)) else 3

    @property
    def tensor_label(self) -> str:
        return "SPE10 K"

    @property
    def label(self) -> str:
        where = "3D" if self.layer is None else f"layer {self.layer}"
        return f"spe10 {where}, flow {self.flow}"

    @property
    def bounds(self) -> tuple[float, float]:
        return (0.0, 1.0)

    def grid(self) -> CartesianGrid:
        """The grid of the chosen layers (read once per path and kept)."""
        full = _read(str(spe10_path(self.path)))
        return full if self.layer is None else full.select(k=self.layer)

    @property
    def _dirichlet_sides(self) -> tuple[str, ...]:
        if self.flow == "five-spot":
            return ()
        axis = "xyz".index(self.flow)
        return (SIDES[2 * axis], SIDES[2 * axis + 1])

    def cloud(self, jitter: float = 0.0, seed: int | None = 0, cells: bool = True) -> ParticleCloud:
        """The grid's cloud: cell particles and face particles.

        With ``cells`` (the default) the cloud carries the grid's cells, so that voronoi (auto's
        choice) is the grid's two-point flux approximation, the reference's matrix itself; face
        particles sit on the Dirichlet sides only (no-flow sides need none). Without, face
        particles sit on every side (the Dirichlet sides carry the pressure drop, the others the
        no-flow rows): the cloud for the kernel schemes, whose rows next to a side need its
        particles.
        """
        faces = (self._dirichlet_sides or "none") if cells else "all"
        return self.grid().cloud(jitter=jitter, seed=seed, faces=faces, cells=cells)

    def well_cells(self) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """1-based (i, j) of the injector and the producer of the five-spot."""
        shape = self.grid().shape
        return (1, 1), (shape[0], shape[1])

    def well_masks(self, cloud: ParticleCloud) -> tuple[Array, Array]:
        """The cell particles of the injector's and the producer's cells (whole columns in 3D)."""
        grid = self.grid()
        cells = grid.cell_indices()[cloud.fields["cell"]]
        is_cell = cloud.fields["face"] == -1
        (i0, j0), (i1, j1) = self.well_cells()
        inj = is_cell & (cells[:, 0] == i0 - 1) & (cells[:, 1] == j0 - 1)
        prod = is_cell & (cells[:, 0] == i1 - 1) & (cells[:, 1] == j1 - 1)
        return inj, prod

    def mobility_values(self, points: Array) -> Array:
        raise ValueError("spe10: the permeability lives on the grid's cloud (case.cloud())")

    def source(self, points: Array) -> Array:
        return np.zeros(np.asarray(points).shape[0])

    def boundary_conditions(self, cloud: ParticleCloud) -> dict[str, Any]:
        """p = 1 / 0 on the Dirichlet sides or in the wells, q_N = 0 on the other face
        particles."""
        if self.flow != "five-spot":
            low, high = self._dirichlet_sides
            return side_conditions(cloud, {low: 1.0, high: 0.0})
        inj, prod = self.well_masks(cloud)
        dirichlet = inj | prod
        values = np.where(inj[dirichlet], 1.0, 0.0)
        out: dict[str, Any] = {"dirichlet": values, "dirichlet_on": dirichlet}
        rest = cloud.boundary & ~dirichlet
        if rest.any():
            out.update(neumann=0.0, neumann_on=rest)
        return out

    def problem(self, cloud: ParticleCloud | None = None) -> Problem:
        """The problem on the grid's ``cloud`` (default :meth:`cloud`)."""
        cloud = self.cloud() if cloud is None else cloud
        if not isinstance(cloud, ParticleCloud):
            raise TypeError(f"cloud must be a ParticleCloud, got {type(cloud).__name__}")
        if not {"cell", "face", "permeability"} <= set(cloud.fields):
            raise ValueError("spe10: the cloud must come from the case's grid (case.cloud())")
        return Problem(
            cloud,
            mobility=TensorField.per_particle(cloud.fields["permeability"]),
            source=0.0,
            name=self.label,
            **self.boundary_conditions(cloud),
        )

    def reference(self, refine: int = 1, solver: str = "auto", tol: float = 1e-10) -> TPFASolution:
        """The TPFA solution of the same problem on the cells, refined ``refine`` times per axis
        (wells: the refined cells inside the well cells)."""
        grid = self.grid().refined(refine) if refine > 1 else self.grid()
        if self.flow == "five-spot":
            (i0, j0), (i1, j1) = self.well_cells()
            wells: dict[tuple[int, ...], float] = {}
            layers = range(1, grid.shape[2] + 1) if grid.dim == 3 else [None]
            for a in range(refine):
                for b in range(refine):
                    for k in layers:
                        for (i, j), p in (((i0, j0), 1.0), ((i1, j1), 0.0)):
                            cell = ((i - 1) * refine + a + 1, (j - 1) * refine + b + 1)
                            wells[cell if k is None else cell + (k,)] = p
            return tpfa(grid, wells=wells, solver=solver, tol=tol)
        low, high = self._dirichlet_sides
        return tpfa(grid, dirichlet={low: 1.0, high: 0.0}, solver=solver, tol=tol)
