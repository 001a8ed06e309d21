"""The cells a cloud's particles stand for, when they come from a grid (theory §13).

A grid's cloud (:meth:`anisph.io.cornerpoint.CornerPointGrid.cloud`, a reservoir deck's cells)
puts one particle in each cell and carries the grid's faces with it as :class:`CellFaces`, so
that the conservative scheme takes its faces, areas and volumes from the grid instead of a
Voronoi tessellation of the centres. A face joins two particles a, b through the area vector A
(from a to b) and the vectors D_a, D_b from each cell's centre to the point of the face its
half-transmissibility is measured to; the two-point transmissibility with mobilities M_a, M_b is

    T = m / (1 / T_a + 1 / T_b),   T_a = (e_a . M_a e_a) |A . D_a| / |D_a|^2,

m the face's multiplier and e_a the unit direction along which a's half reads its mobility: the
cell's own axis of the face where the grid gives one (a reservoir grid: its I, J or K axis, so
that T_a is Eclipse's half-transmissibility k_dir |A . D_a| / |D_a|^2 when M_a has the cell's
axes for principal directions), else D_a / |D_a|. D_b = 0 marks a face particle b on the face
itself: its half has no resistance, T = m T_a.

Why a direction and not |(M_a A) . D_a|: on a cell whose axes are not orthogonal (a dipping
corner-point cell) no symmetric M_a has all three axes for eigenvectors, and the co-normal form
mixes the large horizontal permeability into the vertical faces (75 % more vertical
transmissibility at 10 degrees of dip and kv / kh = 0.01).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["CellFaces"]


@dataclass(frozen=True, eq=False)
class CellFaces:
    """The faces between a grid cloud's cells (module docstring).

    Attributes
    ----------
    a, b : (F,) int64, the particles of the two cells
    area : (F, d) area vectors, oriented from a to b
    da, db : (F, d) from the centre of a's (b's) cell to its half's point on the face; a row of
        ``db`` is 0 where b is a particle on the face
    multiplier : (F,) transmissibility multipliers, >= 0
    axis_a, axis_b : (F, d) unit directions along which each half reads its mobility, or None
        (then D_a / |D_a|, D_b / |D_b|)
    """

    a: NDArray[np.int64]
    b: NDArray[np.int64]
    area: NDArray[np.float64]
    da: NDArray[np.float64]
    db: NDArray[np.float64]
    multiplier: NDArray[np.float64]
    axis_a: NDArray[np.float64] | None = None
    axis_b: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        a, b = (_indices(getattr(self, k), k) for k in ("a", "b"))
        f = a.shape[0]
        if b.shape != (f,):
            raise ValueError(f"b must have {f} entries like a, got {b.shape[0]}")
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "b", b)
        for name in ("area", "da", "db", "axis_a", "axis_b"):
            if getattr(self, name) is None:
                continue
            v = np.asarray(getattr(self, name), dtype=np.float64)
            if v.ndim != 2 or v.shape[0] != f or v.shape[1] not in (1, 2, 3):
                raise ValueError(f"{name} must have shape ({f}, d), got {v.shape}")
            if not np.isfinite(v).all():
                raise ValueError(f"{name} must be finite")
            object.__setattr__(self, name, v)
        shapes = {
            getattr(self, k).shape
            for k in ("area", "da", "db", "axis_a", "axis_b")
            if getattr(self, k) is not None
        }
        if len(shapes) != 1:
            raise ValueError("area, da, db (and axis_a, axis_b) must have the same shape")
        m = np.asarray(self.multiplier, dtype=np.float64).reshape(-1)
        if m.size == 1:
            m = np.full(f, float(m[0]))
        if m.shape != (f,):
            raise ValueError(f"multiplier must be one number or {f}, got {m.size}")
        if not (np.isfinite(m) & (m >= 0)).all():
            raise ValueError("multiplier must be finite and >= 0")
        object.__setattr__(self, "multiplier", m)
        if (a == b).any():
            k = int(np.argmax(a == b))
            raise ValueError(f"face {k} joins particle {a[k]} to itself")
        if (np.einsum("fa,fa->f", self.da, self.da) == 0).any():
            k = int(np.argmax(np.einsum("fa,fa->f", self.da, self.da) == 0))
            raise ValueError(f"da of face {k} is 0: a's cell centre lies on the face")

    @property
    def n(self) -> int:
        """The number of faces."""
        return int(self.a.shape[0])

    @property
    def dim(self) -> int:
        return int(self.area.shape[1])

    def check(self, n: int, dim: int) -> None:
        """Raise ValueError unless the faces fit a cloud of ``n`` particles in ``dim``-D."""
        if self.dim != dim:
            raise ValueError(f"cells: faces are {self.dim}D, the cloud {dim}D")
        if self.n and (min(self.a.min(), self.b.min()) < 0 or max(self.a.max(), self.b.max()) >= n):
            raise ValueError(f"cells: face particle numbers must lie in [0, {n})")

    def renumbered(self, order: ArrayLike) -> CellFaces:
        """The faces of the cloud whose particle k is particle ``order[k]`` of this one."""
        order = np.asarray(order, dtype=np.int64)
        new = np.empty_like(order)
        new[order] = np.arange(order.shape[0])
        return dataclasses.replace(self, a=new[self.a], b=new[self.b])

    def restricted(self, keep: ArrayLike) -> CellFaces:
        """The faces between the particles ``keep`` (indices, in their new order), renumbered
        0..len(keep)-1; faces with an end outside are dropped."""
        keep = np.asarray(keep, dtype=np.int64)
        top = int(max(self.a.max(initial=-1), self.b.max(initial=-1), keep.max(initial=-1))) + 1
        new = np.full(top, -1, dtype=np.int64)
        new[keep] = np.arange(keep.shape[0])
        na, nb = new[self.a], new[self.b]
        inside = (na >= 0) & (nb >= 0)
        return CellFaces(
            na[inside],
            nb[inside],
            self.area[inside],
            self.da[inside],
            self.db[inside],
            self.multiplier[inside],
            None if self.axis_a is None else self.axis_a[inside],
            None if self.axis_b is None else self.axis_b[inside],
        )

    def transmissibilities(self, tensors: NDArray[np.float64]) -> NDArray[np.float64]:
        """T = m / (1 / T_a + 1 / T_b) per face (module docstring), ``tensors`` (N, d, d) the
        particles' mobilities."""
        t_a = _half(tensors[self.a], self.area, self.da, self.axis_a)
        on_face = np.einsum("fa,fa->f", self.db, self.db) == 0
        t_b = np.where(on_face, np.inf, _half(tensors[self.b], self.area, self.db, self.axis_b))
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where((t_a > 0) & (t_b > 0), t_a * t_b / (t_a + t_b), 0.0)
        t = np.where(on_face, t_a, t)
        return self.multiplier * t


def _indices(value: ArrayLike, name: str) -> NDArray[np.int64]:
    v = np.asarray(value).reshape(-1)
    if v.size and v.dtype.kind not in "iu":
        raise TypeError(f"{name} must be integer particle numbers, got dtype {v.dtype}")
    return v.astype(np.int64)


def _half(
    tensors: NDArray[np.float64],
    area: NDArray[np.float64],
    d: NDArray[np.float64],
    axis: NDArray[np.float64] | None,
) -> NDArray[np.float64]:
    dd = np.einsum("fa,fa->f", d, d)
    with np.errstate(divide="ignore", invalid="ignore"):
        e = d / np.sqrt(dd)[:, None] if axis is None else axis
        k = np.einsum("fa,fab,fb->f", e, tensors, e)
        return k * np.abs(np.einsum("fa,fa->f", area, d)) / dd
