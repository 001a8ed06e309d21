"""Corner-point grids: the records a deck's geometry becomes (theory §13).

A :class:`CornerPointGrid` holds what a reservoir simulator keeps of an Eclipse deck's grid: the
active cells in Eclipse's order (i fastest, then j, then k, inactive cells left out), their
hexahedra, exact centroids and volumes, the cells' own I/J/K axes and the permeability along
them, the :class:`Connections` between active cells (logical neighbours and the non-matching
faces across faults) and the :class:`Well` completions. Depth is the third coordinate, positive
downwards, as in the decks.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ...core.cells import CellFaces
from ...core.cloud import ParticleCloud
from ...core.domains import Surface

__all__ = ["DARCY", "CornerPointGrid", "Connections", "Well"]

_MILLIDARCY = 9.869232667e-16
"""1 mD in m2 (OPM's darcy: 1 cP cm2 / (s atm))."""

DARCY: Mapping[str, float] = {
    # mD x ft / cP -> rb/day/psi: m2/mD x m/ft / (Pa s/cP) x s/day x Pa/psi / (m3/rb); and the
    # same in m, bar, m3.
    "FIELD": _MILLIDARCY * 0.3048 / 1e-3 * 86400 * 6894.757293168 / 0.158987294928,
    "METRIC": _MILLIDARCY / 1e-3 * 86400 * 1e5,
}
"""Darcy's constant of each unit system, the exact conversion (as OPM Flow; Eclipse's rounded
0.001127 and 0.008527 differ by 1e-4 and 2e-6): transmissibility k A / L (mD, ft or m) times this
is in rb/day/psi (FIELD) or rm3/day/bar (METRIC) per cP."""


_SIDE_CORNERS = (
    [0, 2, 6, 4],
    [1, 3, 7, 5],
    [0, 1, 5, 4],
    [2, 3, 7, 6],
    [0, 1, 3, 2],
    [4, 5, 7, 6],
)
"""The corners of sides I-, I+, J-, J+, K-, K+ of a cell, in cyclic order (corner di + 2 dj + 4 dk
of :attr:`CornerPointGrid.corners`)."""


@dataclass(frozen=True, eq=False)
class Connections:
    """The faces through which active cells exchange flow.

    Attributes
    ----------
    a, b : (F,) int64
        Active indices of the two cells; ``a`` on the minus side of the face (smaller i, j or k).
    direction : (F,) int8
        0, 1, 2: the face is an I, J or K face of its cells.
    area : (F, 3) float
        Area vector of the shared face (across a fault: of the overlap of the two cells' faces),
        oriented from ``a`` to ``b``.
    centre_a, centre_b : (F, 3) float
        The face centre each half-transmissibility is measured to (see
        :func:`anisph.io.cornerpoint.transmissibility.half_transmissibilities`).
    multiplier : (F,) float
        Product of the transmissibility multipliers of the face: MULTX/Y/Z of ``a``,
        MULTX-/Y-/Z- of ``b``, the MULTFLT of the faults through it.
    nnc : (F,) bool
        True for non-neighbour connections: cells that are not logical neighbours (across a
        fault, k of ``a`` differs from k of ``b``).
    """

    a: NDArray[np.int64]
    b: NDArray[np.int64]
    direction: NDArray[np.int8]
    area: NDArray[np.float64]
    centre_a: NDArray[np.float64]
    centre_b: NDArray[np.float64]
    multiplier: NDArray[np.float64]
    nnc: NDArray[np.bool_]

    @property
    def n(self) -> int:
        return int(self.a.shape[0])


@dataclass(frozen=True, eq=False)
class Well:
    """A well's open connections (WELSPECS and COMPDAT).

    Attributes
    ----------
    name : str
    kind : "injector" or "producer" (WCONINJE / WCONPROD of the schedule; "producer" when the
        deck controls it by neither)
    head : (i, j), 1-based, WELSPECS items 3-4
    reference_depth : float or None, WELSPECS item 5 (the depth of the bottom-hole pressure)
    cells : (m,) int64, active indices of the open connections' cells, in COMPDAT order
    ijk : (m, 3) int64, their 1-based (i, j, k)
    cf : (m,) float, the connection transmissibility factor (COMPDAT item 8), NaN where defaulted
    kh : (m,) float, COMPDAT item 10, NaN where defaulted
    diameter : (m,) float, the wellbore diameter (COMPDAT item 9)
    skin : (m,) float, COMPDAT item 11 (0 where defaulted)
    direction : (m,) str, penetration direction "X", "Y" or "Z" (COMPDAT item 13)
    """

    name: str
    kind: str
    head: tuple[int, int]
    reference_depth: float | None
    cells: NDArray[np.int64]
    ijk: NDArray[np.int64]
    cf: NDArray[np.float64]
    kh: NDArray[np.float64]
    diameter: NDArray[np.float64]
    skin: NDArray[np.float64]
    direction: NDArray[np.str_]


@dataclass(frozen=True, eq=False)
class CornerPointGrid:
    """A corner-point grid's active cells, their connections and wells.

    Attributes
    ----------
    shape : (nx, ny, nz)
    active : (nx * ny * nz,) bool, per global cell (i fastest): ACTNUM and the minimum pore
        volume
    corners : (n, 8, 3) float, the active cells' corners in Eclipse's order: the top face
        (i-, j-), (i+, j-), (i-, j+), (i+, j+), then the bottom face in the same order
    centres : (n, 3) float, the exact centroids of the trilinear hexahedra
    volumes : (n,) float, their exact volumes
    axes : (n, 3, 3) float, rows the unit I, J, K directions of each cell (from the centre of
        its minus face to the centre of its plus face)
    permeability : (n, 3) float, PERMX, PERMY, PERMZ: along the cell's I, J, K directions
    porosity : (n,) float (1 where the deck gives none)
    ntg : (n,) float (1 where the deck gives none)
    connections : Connections
    wells : mapping name -> Well, in WELSPECS order
    units : "FIELD" or "METRIC"
    name : str
    """

    shape: tuple[int, int, int]
    active: NDArray[np.bool_]
    corners: NDArray[np.float64]
    centres: NDArray[np.float64]
    volumes: NDArray[np.float64]
    axes: NDArray[np.float64]
    permeability: NDArray[np.float64]
    porosity: NDArray[np.float64]
    ntg: NDArray[np.float64]
    connections: Connections
    wells: Mapping[str, Well] = field(default_factory=dict)
    units: str = "FIELD"
    name: str = ""
    info: Mapping[str, Any] = field(default_factory=dict, repr=False)
    """What the reader decided (MINPV threshold and the cells it removed, the geometry's
    method, skipped keywords)."""

    @property
    def dim(self) -> int:
        return 3

    @property
    def n_active(self) -> int:
        return int(self.centres.shape[0])

    @property
    def global_index(self) -> NDArray[np.int64]:
        """The global (i fastest) position of each active cell, (n,)."""
        return np.flatnonzero(self.active)

    def ijk(self) -> NDArray[np.int64]:
        """1-based (i, j, k) of each active cell, (n, 3)."""
        nx, ny, _ = self.shape
        g = self.global_index
        return np.stack([g % nx + 1, (g // nx) % ny + 1, g // (nx * ny) + 1], axis=1)

    @property
    def darcy(self) -> float:
        """Darcy's constant of :attr:`units` (:data:`DARCY`)."""
        return DARCY[self.units]

    @property
    def flow_centres(self) -> NDArray[np.float64]:
        """The cell centres the half-transmissibilities are measured from, (n, 3):
        :func:`anisph.io.cornerpoint.transmissibility.cell_centres` (the mean of each cell's 8
        corners, Eclipse's and OPM Flow's convention), so that the scheme's faces and the
        reference's transmissibilities start from the same points."""
        from .transmissibility import cell_centres

        return cell_centres(self)

    def frames(self) -> NDArray[np.float64]:
        """Orthonormal frames of the cells, (n, 3, 3), columns the directions of I, J, K: the
        orthogonal matrix nearest to the cell's axes (the polar factor R = U V^T of the axes'
        matrix X = U S V^T), which treats the three axes alike."""
        cached = self.__dict__.get("_frames")
        if cached is None:
            u, _, vt = np.linalg.svd(np.swapaxes(self.axes, 1, 2))
            cached = u @ vt
            cached.flags.writeable = False
            # A batched SVD per cell: computed once (the cloud's tensors and faces both need it).
            object.__setattr__(self, "_frames", cached)
        return cached

    def tensors(self) -> NDArray[np.float64]:
        """The cells' permeability tensors, (n, 3, 3): K = R diag(NTG PERMX, NTG PERMY, PERMZ)
        R^T, R the cells' :meth:`frames` (Eclipse's meaning of PERMX/Y/Z: along the cell's own
        I, J, K; NTG scales the horizontal directions, as in Eclipse's transmissibilities). On
        a cell whose axes are orthogonal R is exact; on a sheared cell R is the nearest
        orthogonal frame."""
        k = self.permeability * np.stack([self.ntg, self.ntg, np.ones_like(self.ntg)], axis=1)
        r = self.frames()
        tensors = np.einsum("nab,nb,ncb->nac", r, k, r)
        # Symmetric to the last bit (an SPD check compares entries exactly).
        return 0.5 * (tensors + np.swapaxes(tensors, 1, 2))

    def cell_faces(self) -> CellFaces:
        """The connections as the :class:`~anisph.core.cells.CellFaces` of :meth:`cloud`:
        particle a, b = the active cells, D from :attr:`flow_centres` to each half's face
        centre, the connections' multipliers, each half's mobility read along its cell's
        :meth:`frames` axis of the face's direction (with :meth:`tensors` that is Eclipse's
        NTG k_dir: the scheme's transmissibilities are the deck's)."""
        c = self.connections
        centre = self.flow_centres
        frames = self.frames()
        direction = c.direction.astype(np.int64)
        return CellFaces(
            c.a,
            c.b,
            c.area,
            c.centre_a - centre[c.a],
            c.centre_b - centre[c.b],
            c.multiplier,
            axis_a=frames[c.a, :, direction],
            axis_b=frames[c.b, :, direction],
        )

    def cloud(self, faces: bool = False) -> ParticleCloud:
        """One particle at the centroid of each active cell, carrying the grid's cells; with
        ``faces``, one more on each closed side of a cell instead (for the kernel schemes).

        Parameters
        ----------
        faces : bool
            False (default): no boundary particles (the grid's outer faces are closed: no flow)
            and ``cells`` the connections (:meth:`cell_faces`), so that the conservative scheme
            (voronoi) takes the grid's faces. True: a boundary particle at the centre of each
            closed side (:meth:`closed_sides`) with its outward normal, and no ``cells``: a
            kernel scheme sees no-flow Neumann rows there instead of a support cut off with no
            boundary condition. Such a side's particle takes the strip A d / 2 between the face
            and the mid-plane to its cell's centre (d the centre's distance from the face), its
            cell the rest (the strips of a cell scaled down to half its volume where more of
            them would take more), so that the volumes still sum to the grid's.

        Returns
        -------
        ParticleCloud
            Points :attr:`centres` (then the side particles), volumes :attr:`volumes`. Fields:
            ``"cell"`` (the active index; -1 for a side particle), ``"ijk"`` (1-based; its
            cell's for a side particle), ``"permeability"`` (:meth:`tensors`; its cell's),
            ``"porosity"``, ``"ntg"``, and with ``faces`` ``"side"`` (-1 for a cell, else 0-5:
            I-, I+, J-, J+, K-, K+ of its cell) and ``"area"`` (the side's area, 0 for a cell).
        """
        fields = {
            "cell": np.arange(self.n_active),
            "ijk": self.ijk(),
            "permeability": self.tensors(),
            "porosity": self.porosity,
            "ntg": self.ntg,
        }
        if not faces:
            return ParticleCloud(
                self.centres, volumes=self.volumes, fields=fields, cells=self.cell_faces()
            )
        owner, side, centre, area = self.closed_sides()
        size = np.linalg.norm(area, axis=1)
        normal = area / size[:, None]
        depth = np.einsum("fk,fk->f", centre - self.centres[owner], normal)
        strip = 0.5 * size * depth
        taken = np.bincount(owner, strip, minlength=self.n_active)
        shrink = np.minimum(1.0, 0.5 * self.volumes / np.where(taken > 0, taken, 1.0))
        strip = strip * shrink[owner]
        volumes = self.volumes - np.bincount(owner, strip, minlength=self.n_active)
        n, m = self.n_active, len(owner)
        fields = {key: np.concatenate([v, v[owner]]) for key, v in fields.items()}
        fields["cell"][n:] = -1
        fields["side"] = np.concatenate([np.full(n, -1), side])
        fields["area"] = np.concatenate([np.zeros(n), size])
        try:
            domain = self.hull()
        except ValueError:
            # Sides partly open across a fault leave holes in the hull (the docstring's None).
            domain = None
        return ParticleCloud(
            np.concatenate([self.centres, centre]),
            volumes=np.concatenate([volumes, strip]),
            boundary=np.concatenate([np.zeros(n, dtype=bool), np.ones(m, dtype=bool)]),
            normals=np.concatenate([np.zeros((n, 3)), normal]),
            fields=fields,
            domain=domain,
        )

    def hull(self) -> Surface:
        """The surface of the :meth:`closed_sides`, each side's quadrilateral as two triangles: the
        domain the active cells fill, where those sides close.

        Raises
        ------
        ValueError
            The sides do not close (a fault leaves sides partly open: the uncovered parts of
            its faces are not sides here).
        """
        owner, side, _, _ = self.closed_sides()
        quads = self.corners[owner[:, None], np.asarray(_SIDE_CORNERS)[side]]
        corners = np.arange(4 * len(owner)).reshape(-1, 4)
        triangles = np.concatenate([corners[:, [0, 1, 2]], corners[:, [0, 2, 3]]])
        try:
            return Surface(quads.reshape(-1, 3), triangles)
        except ValueError as exc:
            raise ValueError(f"grid {self.name!r}: its closed sides do not close: {exc}") from None

    def closed_sides(
        self,
    ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
        """The sides of the active cells through which no connection passes: the grid's outer
        faces, those next to inactive cells, and sides a fault leaves entirely unconnected.

        A side is I-, I+, J-, J+, K-, K+ (0-5) of its cell, the quadrilateral of its four
        :attr:`corners`; it is closed when the cell has no connection of that direction on that
        side (a side across a fault that overlaps a neighbour anywhere counts as open).

        Returns
        -------
        owner : (m,) the active index of each side's cell
        side : (m,) 0-5
        centre : (m, 3) the mean of the side's corners (Eclipse's face centre)
        area : (m, 3) the side's area vector 1/2 (c2 - c0) x (c3 - c1) over its corners in
            cyclic order, pointing out of its cell
        """
        c = self.connections
        n = self.n_active
        owners, sides, centres, areas = [], [], [], []
        for direction in range(3):
            along = c.direction == direction
            for plus in (0, 1):
                connected = np.zeros(n, dtype=bool)
                connected[(c.a if plus else c.b)[along]] = True
                cells = np.flatnonzero(~connected)
                quad = self.corners[cells][:, _SIDE_CORNERS[2 * direction + plus]]
                area = 0.5 * np.cross(quad[:, 2] - quad[:, 0], quad[:, 3] - quad[:, 1])
                centre = quad.mean(axis=1)
                outward = np.einsum("fk,fk->f", area, centre - self.centres[cells]) >= 0
                area = np.where(outward[:, None], area, -area)
                # A pinched side (zero area) bounds nothing.
                keep = np.linalg.norm(area, axis=1) > 0
                owners.append(cells[keep])
                sides.append(np.full(int(keep.sum()), 2 * direction + plus))
                centres.append(centre[keep])
                areas.append(area[keep])
        return (
            np.concatenate(owners),
            np.concatenate(sides),
            np.concatenate(centres),
            np.concatenate(areas),
        )

    def active_cells(self, ijk: ArrayLike) -> NDArray[np.int64]:
        """The active indices of the cells ``ijk`` ((m, 3), 1-based (i, j, k)).

        Raises
        ------
        ValueError
            A cell outside the grid or inactive (named by its (i, j, k)).
        """
        cells = np.asarray(ijk)
        if cells.ndim == 1:
            cells = cells[None, :]
        if cells.ndim != 2 or cells.shape[1] != 3 or cells.size == 0:
            raise ValueError(f"ijk must be (m, 3) 1-based cell numbers, got shape {cells.shape}")
        try:
            cells = cells.astype(np.int64, casting="safe")
        except TypeError:
            raise TypeError("ijk must be integers (1-based i, j, k)") from None
        shape = np.asarray(self.shape)
        outside = ((cells < 1) | (cells > shape)).any(axis=1)
        if outside.any():
            raise ValueError(
                f"cell {tuple(int(v) for v in cells[outside][0])} lies outside the grid "
                f"{self.shape}"
            )
        nx, ny, _ = self.shape
        g = (cells[:, 0] - 1) + nx * ((cells[:, 1] - 1) + ny * (cells[:, 2] - 1))
        index = np.cumsum(self.active) - 1
        off = ~self.active[g]
        if off.any():
            raise ValueError(f"cell {tuple(int(v) for v in cells[off][0])} is inactive")
        return index[g]

    def well(
        self,
        name: str,
        ijk: ArrayLike,
        kind: str = "producer",
        diameter: float = float("nan"),
        skin: float = 0.0,
        direction: str = "Z",
    ) -> Well:
        """A well of one's own: open connections in the cells ``ijk`` ((m, 3), 1-based), a
        wellbore ``diameter`` (needed by Peaceman's index; in the deck's length unit), ``skin``
        and penetration ``direction`` ("X", "Y" or "Z") for all of them. Add it with
        :meth:`with_wells`."""
        if kind not in ("injector", "producer"):
            raise ValueError(f"kind must be 'injector' or 'producer', got {kind!r}")
        if direction not in ("X", "Y", "Z"):
            raise ValueError(f"direction must be 'X', 'Y' or 'Z', got {direction!r}")
        cells = self.active_cells(ijk)
        m = len(cells)
        ijk_rows = self.ijk()[cells]
        return Well(
            name=str(name),
            kind=kind,
            head=(int(ijk_rows[0, 0]), int(ijk_rows[0, 1])),
            reference_depth=None,
            cells=cells,
            ijk=ijk_rows,
            cf=np.full(m, np.nan),
            kh=np.full(m, np.nan),
            diameter=np.full(m, float(diameter)),
            skin=np.full(m, float(skin)),
            direction=np.full(m, direction),
        )

    def with_wells(self, wells: Mapping[str, Well], replace_all: bool = False) -> CornerPointGrid:
        """The same grid with ``wells`` added (a name of the deck's replaces its well), or, with
        ``replace_all``, instead of the deck's."""
        for name, w in wells.items():
            if not isinstance(w, Well):
                raise TypeError(f"wells[{name!r}] must be a Well, got {type(w).__name__}")
        merged = dict(wells) if replace_all else {**self.wells, **wells}
        return dataclasses.replace(self, wells=merged)
