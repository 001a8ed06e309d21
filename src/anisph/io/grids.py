"""Cartesian reservoir grids: cells of one size per axis, a permeability per cell, and their clouds.

A :class:`CartesianGrid` is what a geomodel gives: ``shape`` (nx[, ny[, nz]]) cells of size
``cell_size``, from ``origin``, with a permeability per cell in the reservoir order (i fastest, then
j, then k; layer k = 1 first). Permeabilities are principal values (kx, ky[, kz]) along the axes,
(n, d), or full symmetric tensors, (n, d, d). Cell numbers i, j, k are 1-based, as in the reservoir
files (:func:`anisph.read_grid` reads them).

:meth:`CartesianGrid.cloud` turns a grid into particles (theory §11): one at each cell centre
(optionally jittered inside its cell), one at the centre of every boundary face on the sides that
carry boundary conditions, with outward normals; volumes split the grid exactly as the Voronoi
cells of these particles do (a face particle gets the strip A h_n / 4 between its face and the
mid-line to its cell's centre, h_n the cell size across the face, shared half and half where two
strips of a corner cell overlap, in thirds where three do; its cell keeps the rest); the cell's
permeability on each particle (field ``"permeability"``, (N, d, d)); and ``scale = cell_size``, so
that the kernels see unit cells whatever the aspect ratio (an isotropic kernel on 20 x 10 x 2 ft
cells would otherwise reach no neighbour along x). With ``cells=True`` the cloud carries the grid's
faces instead (:meth:`CartesianGrid.cell_faces`, theory §13): voronoi is then the grid's two-point
flux approximation.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..core.cells import CellFaces
from ..core.cloud import ParticleCloud

AXES = "xyz"
SIDES: tuple[str, ...] = ("x-", "x+", "y-", "y+", "z-", "z+")
"""Names of the grid's sides: axis and direction of the outward normal (z is depth in reservoir
files: "z-" is the top)."""

CELL = -1
"""The ``"face"`` field of a cell particle."""

FACE_VOLUME = 1e-12
"""The volume of a face particle of a cloud with cells (:meth:`CartesianGrid.cloud`), relative to
its cell's: a face holds none, and a particle needs a positive one."""


def _tuple_of_floats(value: ArrayLike, dim: int, name: str) -> tuple[float, ...]:
    try:
        arr = np.array(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be {dim} numbers, got {value!r}") from None
    if arr.shape == (1,) and dim > 1:
        arr = np.repeat(arr, dim)
    if arr.shape != (dim,) or not np.isfinite(arr).all():
        raise ValueError(f"{name} must be {dim} finite numbers, got {np.asarray(value).tolist()}")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True, eq=False)
class CartesianGrid:
    """A Cartesian cell grid with a permeability per cell.

    Parameters
    ----------
    shape : (nx,), (nx, ny) or (nx, ny, nz), positive integers
    cell_size : d positive numbers (one number: cubic cells)
    permeability : (n,), (n, d) or (n, d, d) array, n = prod(shape), cells in the order i fastest,
        then j, then k
        Isotropic values, principal values (kx, ky[, kz]) along the axes, or full symmetric
        positive definite tensors. Stored as (n, d) or (n, d, d), read-only.
    origin : d numbers, optional
        The corner of cell (1, 1, 1); default 0.
    name : str, optional
        A label for reports (e.g. "spe10 layer 50").
    """

    shape: tuple[int, ...]
    cell_size: tuple[float, ...]
    permeability: NDArray[np.float64]
    origin: tuple[float, ...] | None = None
    name: str = ""
    offset: tuple[int, ...] = field(default=(), repr=False)
    """1-based cell numbers of this grid's first cell in the grid it was selected from (all 1 for
    a grid read from a file); keeps the labels of :meth:`select`."""

    def __post_init__(self) -> None:
        shape = self.shape
        if isinstance(shape, (int, np.integer)):
            shape = (shape,)
        try:
            shape = tuple(int(s) for s in shape)
        except (TypeError, ValueError):
            raise TypeError(f"shape must be a sequence of integers, got {self.shape!r}") from None
        if len(shape) not in (1, 2, 3) or min(shape) < 1:
            raise ValueError(f"shape must be 1 to 3 positive integers, got {self.shape!r}")
        dim = len(shape)
        object.__setattr__(self, "shape", shape)
        size = _tuple_of_floats(self.cell_size, dim, "cell_size")
        if min(size) <= 0:
            raise ValueError(f"cell_size must be positive, got {size}")
        object.__setattr__(self, "cell_size", size)
        origin = (0.0,) * dim if self.origin is None else self.origin
        object.__setattr__(self, "origin", _tuple_of_floats(origin, dim, "origin"))
        offset = self.offset or (1,) * dim
        object.__setattr__(self, "offset", tuple(int(o) for o in offset))
        object.__setattr__(self, "permeability", _permeability(self.permeability, shape))

    # -- sizes and coordinates ------------------------------------------------------------------

    @property
    def dim(self) -> int:
        return len(self.shape)

    @property
    def n_cells(self) -> int:
        return math.prod(self.shape)

    @property
    def lower(self) -> NDArray[np.float64]:
        """The grid's lower corner, (d,)."""
        return np.array(self.origin)

    @property
    def upper(self) -> NDArray[np.float64]:
        """The grid's upper corner, (d,)."""
        return self.lower + self.extent

    @property
    def extent(self) -> NDArray[np.float64]:
        """Side lengths L_a = n_a h_a, (d,)."""
        return np.asarray(self.shape) * np.asarray(self.cell_size)

    @property
    def cell_volume(self) -> float:
        return float(np.prod(self.cell_size))

    @property
    def diagonal(self) -> bool:
        """True when the permeability is given by principal values along the axes."""
        return self.permeability.ndim == 2

    def cell_indices(self) -> NDArray[np.int64]:
        """0-based (i, j, k) of every cell, (n, d), in the grid's order."""
        grids = np.meshgrid(*[np.arange(s) for s in self.shape], indexing="ij")
        # The grid's order has i fastest: ravel in Fortran order.
        return np.stack([g.ravel(order="F") for g in grids], axis=1)

    def centres(self) -> NDArray[np.float64]:
        """Cell centres, (n, d)."""
        return self.lower + (self.cell_indices() + 0.5) * np.asarray(self.cell_size)

    def tensors(self) -> NDArray[np.float64]:
        """The permeability as full tensors, (n, d, d)."""
        if not self.diagonal:
            return self.permeability
        out = np.zeros((self.n_cells, self.dim, self.dim))
        idx = np.arange(self.dim)
        out[:, idx, idx] = self.permeability
        return out

    def principal(self) -> NDArray[np.float64]:
        """Directional permeabilities e_a^T K e_a along the axes, (n, d) (the values TPFA uses)."""
        if self.diagonal:
            return self.permeability
        return np.ascontiguousarray(np.diagonal(self.permeability, axis1=1, axis2=2))

    def cell(self, *index: int) -> int:
        """The 0-based position in the grid's order of the cell with 1-based numbers ``index``
        (i[, j[, k]])."""
        if len(index) != self.dim:
            raise ValueError(f"cell() needs {self.dim} cell numbers, got {index}")
        flat = 0
        stride = 1
        for a, (i, n) in enumerate(zip(index, self.shape, strict=True)):
            if not isinstance(i, (int, np.integer)) or isinstance(i, bool) or not 1 <= i <= n:
                raise ValueError(f"cell number {AXES[a]} = {i!r} must be an integer in 1..{n}")
            flat += (int(i) - 1) * stride
            stride *= n
        return flat

    def as_array(self, values: ArrayLike) -> NDArray[np.float64]:
        """Per-cell ``values`` (n, ...) as an array indexed [i, j, k, ...] (0-based)."""
        v = np.asarray(values)
        if v.shape[:1] != (self.n_cells,):
            raise ValueError(f"values must have {self.n_cells} rows, got shape {v.shape}")
        return v.reshape(self.shape + v.shape[1:], order="F")

    def __repr__(self) -> str:
        kind = "diagonal" if self.diagonal else "full"
        label = f"{self.name}: " if self.name else ""
        return (
            f"CartesianGrid({label}shape={self.shape}, cell_size={self.cell_size}, "
            f"permeability {kind} in [{self.permeability.min():.3g}, "
            f"{self.permeability.max():.3g}])"
        )

    # -- new grids ------------------------------------------------------------------------------

    def select(
        self,
        i: int | tuple[int, int] | None = None,
        j: int | tuple[int, int] | None = None,
        k: int | tuple[int, int] | None = None,
    ) -> CartesianGrid:
        """A box of cells: for each axis an int (that slab only: the axis is dropped, so that
        ``select(k=50)`` is the 2D layer 50), a ``(first, last)`` pair (inclusive, the axis kept),
        or None (all).

        Numbers are 1-based, as in the reservoir files, and count in this grid's own cells.
        """
        picks = {"i": i, "j": j, "k": k}
        for a, key in enumerate("ijk"):
            if a >= self.dim and picks[key] is not None:
                raise ValueError(f"select: the grid is {self.dim}D and has no axis {key}")
        ranges: list[slice] = []
        keep: list[int] = []
        for a in range(self.dim):
            pick = picks["ijk"[a]]
            n = self.shape[a]
            if pick is None:
                first, last, kept = 1, n, True
            elif isinstance(pick, (int, np.integer)) and not isinstance(pick, bool):
                first = last = int(pick)
                kept = False
            else:
                try:
                    first, last = (int(v) for v in pick)
                except (TypeError, ValueError):
                    raise TypeError(
                        f"select: {'ijk'[a]} must be an int or a (first, last) pair, got {pick!r}"
                    ) from None
                kept = True
            if not 1 <= first <= last <= n:
                raise ValueError(
                    f"select: {'ijk'[a]} = {pick!r} is outside 1..{n} (or first > last)"
                )
            ranges.append(slice(first - 1, last))
            if kept:
                keep.append(a)
        if not keep:
            raise ValueError("select: at least one axis must keep more than a single number")
        box = self.as_array(self.permeability)[tuple(ranges)]
        new_shape = tuple(box.shape[a] for a in keep)
        tail = self.permeability.shape[1:]
        # The dropped axes have length 1: the grid's order of the box is its Fortran order.
        perm = box.reshape((math.prod(new_shape),) + tail, order="F")
        perm = perm[:, keep] if self.diagonal else perm[:, keep][:, :, keep]
        lower = self.lower + np.array([r.start for r in ranges]) * np.asarray(self.cell_size)
        offset = [o + r.start for o, r in zip(self.offset, ranges, strict=True)]
        labels = []
        for a in range(self.dim):
            r = ranges[a]
            if a not in keep:
                labels.append(f"{'ijk'[a]}={offset[a]}")
            elif (r.start, r.stop) != (0, self.shape[a]):
                labels.append(f"{'ijk'[a]}={offset[a]}..{offset[a] + r.stop - r.start - 1}")
        name = f"{self.name} [{', '.join(labels)}]" if self.name and labels else self.name
        return CartesianGrid(
            shape=new_shape,
            cell_size=tuple(self.cell_size[a] for a in keep),
            permeability=np.ascontiguousarray(perm),
            origin=tuple(lower[a] for a in keep),
            name=name,
            offset=tuple(offset[a] for a in keep),
        )

    def refined(self, factor: int) -> CartesianGrid:
        """Every cell split into factor^d equal cells of the same permeability."""
        if not isinstance(factor, (int, np.integer)) or isinstance(factor, bool) or factor < 1:
            raise ValueError(f"factor must be a positive integer, got {factor!r}")
        r = int(factor)
        perm = self.as_array(self.permeability)
        for a in range(self.dim):
            perm = np.repeat(perm, r, axis=a)
        shape = tuple(s * r for s in self.shape)
        n = math.prod(shape)
        tail = self.permeability.shape[1:]
        return CartesianGrid(
            shape=shape,
            cell_size=tuple(h / r for h in self.cell_size),
            permeability=np.ascontiguousarray(perm.reshape((n,) + tail, order="F")),
            origin=self.origin,
            name=f"{self.name} refined {r}x" if self.name else "",
        )

    def coarsened_values(self, values: ArrayLike, factor: int) -> NDArray[np.float64]:
        """Per-cell ``values`` of this grid averaged over blocks of factor^d cells: values on
        the cells of the grid ``factor`` times coarser (the inverse of :meth:`refined` for
        values)."""
        r = int(factor)
        if any(s % r for s in self.shape):
            raise ValueError(f"factor {factor} does not divide the grid's shape {self.shape}")
        v = self.as_array(values)
        coarse = tuple(s // r for s in self.shape)
        blocks: list[int] = []
        for c in coarse:
            blocks += [c, r]
        v = v.reshape(tuple(blocks) + v.shape[self.dim :])
        v = v.mean(axis=tuple(2 * a + 1 for a in range(self.dim)))
        return v.reshape((math.prod(coarse),) + v.shape[self.dim :], order="F")

    # -- particles ------------------------------------------------------------------------------

    def cloud(
        self,
        jitter: float = 0.0,
        seed: int | None = 0,
        faces: str | Sequence[str] = "all",
        cells: bool = False,
    ) -> ParticleCloud:
        """Particles at the cell centres and on the boundary faces of ``faces`` (theory §11).

        Parameters
        ----------
        jitter : float in [0, 0.5)
            Cell particles move by U(-a, a) h_a along each axis a (inside their cells); face
            particles stay at their face centres.
        seed : int or None
            Of the jitter.
        faces : "all", "none" or a sequence of side names (:data:`SIDES`)
            The sides that get face particles (those where boundary conditions are imposed:
            Dirichlet sides always; no-flow sides too for the schemes that need Neumann rows).
        cells : bool
            Carry the grid's cells (:class:`~anisph.core.cells.CellFaces`, :meth:`cell_faces`),
            so that voronoi (which ``scheme="auto"`` then picks) takes the grid's faces: its
            operator is then the grid's two-point flux approximation (:func:`anisph.reference.tpfa`)
            whatever the jitter. Such a cloud has no ``scale`` (the faces fix the frame): a kernel
            scheme on it sees the physical coordinates, and the volumes below; use
            ``cells=False`` for the kernel schemes.

        Returns
        -------
        ParticleCloud
            Cell particles and face particles interleaved in the grid's order (each face particle
            right after its cell, so that neighbours are close in index); face particles are the
            cloud's boundary, with outward normals. Fields: ``"cell"`` (0-based position of the
            particle's cell), ``"face"`` (:data:`CELL` = -1 for a cell particle, else the index of
            its side in :data:`SIDES`), ``"area"`` (the face area of a face particle, 0 for a
            cell), ``"permeability"`` (the cell's tensor, (N, d, d)). ``spacing`` is the cell
            volume to the power 1/d. Without ``cells``: ``scale`` is ``cell_size`` (the
            reference cloud has unit cells and unit spacing) and the volumes are the Voronoi split
            of the module docstring. With ``cells``: no scale, and the volumes are the grid's: V
            for a cell particle, :data:`FACE_VOLUME` V for a face particle (a face holds no
            volume; a particle needs a positive one), so that sum_I V_I g_I is the grid's source
            and a no-flow face loses none of it.
        """
        rows = self.cloud_rows(jitter, seed, faces)
        fields = {name: rows[name] for name in ("cell", "face", "area", "permeability")}
        spacing = self.cell_volume ** (1.0 / self.dim)
        if not cells:
            return ParticleCloud(
                rows["points"],
                volumes=rows["volumes"],
                boundary=rows["boundary"],
                spacing=spacing,
                normals=rows["normals"],
                fields=fields,
                scale=np.asarray(self.cell_size),
            )
        volumes = np.where(rows["face"] == CELL, 1.0, FACE_VOLUME) * self.cell_volume
        return ParticleCloud(
            rows["points"],
            volumes=volumes,
            boundary=rows["boundary"],
            spacing=spacing,
            normals=rows["normals"],
            fields=fields,
            cells=self.cell_faces(rows["cell"], rows["face"]),
        )

    def cell_faces(self, cell: ArrayLike, face: ArrayLike) -> CellFaces:
        """The grid's faces between the particles of a cloud whose fields ``"cell"`` and
        ``"face"`` are ``cell`` and ``face`` (:meth:`cloud`; each cell once with face
        :data:`CELL`).

        Interior faces between cells a (lower) and b (upper along axis e_a): area vector
        A = (V / h_a) e_a, D_a = (h_a / 2) e_a from a's centre (not its particle: jitter leaves the
        faces alone), D_b = -(h_a / 2) e_a, both halves along e_a, so that
        T = 1 / (1 / T_a + 1 / T_b), T_a = k_a A / (h_a / 2), the TPFA transmissibility of
        :func:`anisph.reference.tpfa`. A face particle f of side n (outward unit normal) joins its
        cell c with A = (V / h_a) n, D_c = (h_a / 2) n, D_f = 0: T = T_c, the half-cell
        transmissibility of a Dirichlet face. Multipliers 1.

        Raises
        ------
        ValueError
            ``cell`` and ``face`` differ in length, a cell position or a side is out of range, or
            the cell particles are not each of the grid's cells once.
        """
        cell = np.asarray(cell, dtype=np.int64).reshape(-1)
        face = np.asarray(face, dtype=np.int64).reshape(-1)
        if cell.shape != face.shape:
            raise ValueError(
                f"cell and face must have the same length, got {cell.shape[0]} and {face.shape[0]}"
            )
        d = self.dim
        if cell.size and not 0 <= cell.min() <= cell.max() < self.n_cells:
            raise ValueError(f"cell: cell positions must lie in 0..{self.n_cells - 1}")
        if not np.isin(face, np.arange(-1, 2 * d)).all():
            raise ValueError(f"face: entries must be {CELL} (a cell) or a side in 0..{2 * d - 1}")
        is_cell = face == CELL
        particle = np.full(self.n_cells, -1, dtype=np.int64)
        particle[cell[is_cell]] = np.flatnonzero(is_cell)
        if is_cell.sum() != self.n_cells or (particle < 0).any():
            raise ValueError(
                f"cell: the cell particles must be each of the {self.n_cells} cells once"
            )
        h = np.asarray(self.cell_size)
        eye = np.eye(d)
        idx = self.cell_indices()
        a_list, b_list, area, da, db, axes = [], [], [], [], [], []
        stride = 1
        for axis in range(d):
            lower = np.flatnonzero(idx[:, axis] < self.shape[axis] - 1)
            m = lower.size
            e = np.broadcast_to(eye[axis], (m, d))
            a_list.append(particle[lower])
            b_list.append(particle[lower + stride])
            area.append(e * (self.cell_volume / h[axis]))
            da.append(e * (h[axis] / 2))
            db.append(e * (-h[axis] / 2))
            axes.append(e)
            stride *= self.shape[axis]
        on_face = np.flatnonzero(~is_cell)
        axis, high = np.divmod(face[on_face], 2)
        normal = eye[axis] * np.where(high == 1, 1.0, -1.0)[:, None]
        a_list.append(particle[cell[on_face]])
        b_list.append(on_face)
        area.append(normal * (self.cell_volume / h[axis])[:, None])
        da.append(normal * (h[axis] / 2)[:, None])
        db.append(np.zeros((on_face.size, d)))
        axes.append(eye[axis])
        axis_a = np.concatenate(axes)
        return CellFaces(
            np.concatenate(a_list),
            np.concatenate(b_list),
            np.concatenate(area),
            np.concatenate(da),
            np.concatenate(db),
            1.0,
            axis_a=axis_a,
            axis_b=axis_a,
        )

    def cloud_rows(
        self,
        jitter: float = 0.0,
        seed: int | None = 0,
        faces: str | Sequence[str] = "all",
        start: int = 0,
        stop: int | None = None,
    ) -> dict[str, NDArray[Any]]:
        """The particles of the cells ``start:stop`` (grid order) of :meth:`cloud` ``(jitter,
        seed, faces)``, as arrays: "points", "volumes", "boundary", "normals" and the fields
        "cell" (global cell positions), "face", "area", "permeability"; the same values as the
        whole cloud's (a cell's jitter draws are those of the whole stream). A distributed cloud
        builds its blocks with it.
        """
        a = float(jitter)
        if not 0.0 <= a < 0.5:
            raise ValueError(f"jitter must lie in [0, 0.5), got {jitter}")
        stop = self.n_cells if stop is None else int(stop)
        if not 0 <= int(start) <= stop <= self.n_cells:
            raise ValueError(
                f"start and stop must satisfy 0 <= start <= stop <= {self.n_cells}, got "
                f"{start}, {stop}"
            )
        c0 = int(start)
        sides = _sides(faces, self.dim)
        d = self.dim
        h = np.asarray(self.cell_size)
        idx = self.cell_indices()[c0:stop]
        centres = self.lower + (idx + 0.5) * h
        n = stop - c0
        if a > 0:
            rng = np.random.default_rng(seed)
            # One double per axis and cell: skip the draws of the cells before this block.
            rng.bit_generator.advance(c0 * d)
            centres = centres + rng.uniform(-a, a, size=centres.shape) * h
        volume = np.full(n, self.cell_volume)

        face_cells: list[NDArray[np.int64]] = []
        face_side: list[NDArray[np.int64]] = []
        for side in sides:
            axis, high = divmod(side, 2)
            on = idx[:, axis] == (self.shape[axis] - 1 if high else 0)
            cells = np.flatnonzero(on)
            face_cells.append(cells)
            face_side.append(np.full(len(cells), side))
        fcell = np.concatenate(face_cells) if face_cells else np.zeros(0, dtype=np.int64)
        fside = np.concatenate(face_side) if face_side else np.zeros(0, dtype=np.int64)
        faxis, fhigh = np.divmod(fside, 2)
        fpts = self.lower + (idx[fcell] + 0.5) * h
        fpts[np.arange(len(fcell)), faxis] = (
            self.lower[faxis] + (idx[fcell, faxis] + fhigh) * h[faxis]
        )
        fnormal = np.zeros((len(fcell), d))
        fnormal[np.arange(len(fcell)), faxis] = np.where(fhigh == 1, 1.0, -1.0)
        # The Voronoi split of the cell among its centre and its face particles: each face's
        # strip (a quarter of the cell across the face), where two strips of different axes
        # overlap half each, where three do a third each.
        per_axis = np.zeros((n, d))
        np.add.at(per_axis, (fcell, faxis), 1.0)
        counts = per_axis[fcell]
        others = counts.sum(axis=1) - counts[np.arange(len(fcell)), faxis]
        if d == 3:
            rest = np.where(np.arange(3)[None, :] == faxis[:, None], 1.0, counts)
            triples = np.prod(rest, axis=1)
        else:
            triples = np.zeros(len(fcell))
        farea = self.cell_volume / h[faxis]
        fvolume = self.cell_volume * (0.25 - others / 32.0 + triples / 192.0)
        np.subtract.at(volume, fcell, fvolume)

        # Each face particle right after its cell: a stable sort on the cell position.
        cell_of = np.concatenate([np.arange(n), fcell])
        order = np.argsort(cell_of, kind="stable")
        points = np.concatenate([centres, fpts])[order]
        volumes = np.concatenate([volume, fvolume])[order]
        boundary = np.concatenate([np.zeros(n, dtype=bool), np.ones(len(fcell), dtype=bool)])
        normals = np.concatenate([np.zeros((n, d)), fnormal])[order]
        side_field = np.concatenate([np.full(n, CELL), fside])[order]
        area = np.concatenate([np.zeros(n), farea])[order]
        cell_field = cell_of[order] + c0
        return {
            "points": points,
            "volumes": volumes,
            "boundary": boundary[order],
            "normals": normals,
            "cell": cell_field,
            "face": side_field,
            "area": area,
            "permeability": self.tensors()[cell_field],
        }


def side_mask(cloud: ParticleCloud, side: str) -> NDArray[np.bool_]:
    """The face particles of ``side`` (a name of :data:`SIDES`) of a grid's cloud
    (:meth:`CartesianGrid.cloud`; its ``"face"`` field), (N,) bool."""
    face = cloud.fields.get("face")
    if face is None:
        raise ValueError(
            "the cloud has no 'face' field: side names need a grid's cloud (CartesianGrid.cloud)"
        )
    known = SIDES[: 2 * cloud.dim]
    if side not in known:
        raise ValueError(
            f"{side!r} is not a side of a {cloud.dim}D grid; sides: {', '.join(known)}"
        )
    return np.asarray(face) == known.index(side)


def side_conditions(cloud: ParticleCloud, dirichlet: Mapping[str, float]) -> dict[str, Any]:
    """Boundary data of a grid's cloud by side: p = ``dirichlet[side]`` on the face particles of
    those sides, no flow (q_N = 0) through every other face particle.

    Returns the keyword arguments ``dirichlet``, ``dirichlet_on``, ``neumann``, ``neumann_on`` of
    :class:`~anisph.system.problem.Problem` (``neumann`` and ``neumann_on`` only where face
    particles are left). ValueError for an unknown side or a side without face particles.
    """
    if not dirichlet:
        raise ValueError("dirichlet needs at least one side")
    n = cloud.n
    mask = np.zeros(n, dtype=bool)
    values = np.zeros(n)
    for side, value in dirichlet.items():
        on = side_mask(cloud, side)
        if not on.any():
            raise ValueError(
                f"side {side!r} has no face particles (the cloud was built without its faces)"
            )
        mask |= on
        values[on] = float(value)
    out: dict[str, Any] = {"dirichlet": values[mask], "dirichlet_on": mask}
    rest = cloud.boundary & ~mask
    if rest.any():
        out.update(neumann=0.0, neumann_on=rest)
    return out


def _sides(faces: str | Sequence[str], dim: int) -> list[int]:
    known = SIDES[: 2 * dim]
    if isinstance(faces, str):
        if faces == "all":
            return list(range(2 * dim))
        if faces == "none":
            return []
        faces = [faces]
    out = []
    for f in faces:
        if f not in known:
            raise ValueError(
                f"faces: {f!r} is not a side of a {dim}D grid; sides: {', '.join(known)} (or "
                "'all', 'none')"
            )
        out.append(known.index(f))
    return sorted(set(out))


def _permeability(value: ArrayLike, shape: tuple[int, ...]) -> NDArray[np.float64]:
    n = math.prod(shape)
    d = len(shape)
    try:
        k = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError("permeability must be a numeric array") from None
    if k.shape == (n,):
        k = np.repeat(k[:, None], d, axis=1)
    if k.shape not in ((n, d), (n, d, d)):
        raise ValueError(
            f"permeability must have shape ({n},), ({n}, {d}) or ({n}, {d}, {d}) for a grid of "
            f"shape {shape}, got {k.shape}"
        )
    bad = ~np.isfinite(k).reshape(n, -1).all(axis=1)
    if bad.any():
        c = int(np.argmax(bad))
        raise ValueError(f"permeability of cell {c} (0-based) is not finite: {k[c].tolist()}")
    if k.ndim == 2:
        bad = (k <= 0).any(axis=1)
        if bad.any():
            c = int(np.argmax(bad))
            raise ValueError(f"permeability of cell {c} (0-based) is not positive: {k[c].tolist()}")
    else:
        asym = np.abs(k - np.swapaxes(k, 1, 2)).max(axis=(1, 2)) > 1e-12 * np.abs(k).max(
            axis=(1, 2)
        )
        if asym.any():
            c = int(np.argmax(asym))
            raise ValueError(f"permeability of cell {c} (0-based) is not symmetric")
        lam = np.linalg.eigvalsh(k)[:, 0]
        if (lam <= 0).any():
            c = int(np.argmax(lam <= 0))
            raise ValueError(
                f"permeability of cell {c} (0-based) is not positive definite (smallest "
                f"eigenvalue {lam[c]:.3g})"
            )
    k.flags.writeable = False
    return k
