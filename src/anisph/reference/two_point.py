"""Two-point flux approximation (TPFA): the cell-centred finite-volume reference on Cartesian grids.

The reservoir engineer's standard scheme for -div(K grad p) = g on a K-orthogonal grid (principal
permeabilities along the axes; of a full tensor only the directional values e_a^T K e_a are used,
:meth:`~anisph.io.grids.CartesianGrid.principal`). One unknown per cell, the pressure at its
centre; the flux through the face between neighbours L and R along axis a is

    F = T (p_L - p_R),    T = A_a / (h_a / (2 k_L) + h_a / (2 k_R)),    A_a = V / h_a,

with k = k_a of each cell (the harmonic average of the two half-cell transmissibilities), V the
cell volume and h_a the cell size along a. A boundary face on a Dirichlet side gets the half-cell
transmissibility T_b = A_a k / (h_a / 2) to the prescribed face pressure, F = T_b (p_cell - p_face)
(outward); every other boundary face is no-flow. Cell balance: sum of the outward face fluxes of a
cell = g V. The matrix is a symmetric M-matrix, positive definite as soon as one Dirichlet face or
one well (fixed-pressure cell) exists.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import ArrayLike, NDArray

from ..core.exceptions import SolverError
from ..io.cornerpoint.grid import CornerPointGrid
from ..io.grids import SIDES, CartesianGrid
from ..system.solvers import DIRECT_MAX_NNZ

if TYPE_CHECKING:
    from .cells import CellTPFASolution

__all__ = ["TPFASolution", "effective_permeability", "tpfa"]


_SOLVERS = ("auto", "direct", "amg")
_DIRECT_RESIDUAL = 1e-8

DirichletValue = float | Callable[[NDArray[np.float64]], ArrayLike]


def _lower(shape: tuple[int, ...], axis: int) -> tuple[slice, ...]:
    return tuple(slice(0, -1) if a == axis else slice(None) for a in range(len(shape)))


def _upper(shape: tuple[int, ...], axis: int) -> tuple[slice, ...]:
    return tuple(slice(1, None) if a == axis else slice(None) for a in range(len(shape)))


def _layer(shape: tuple[int, ...], axis: int, high: bool) -> tuple[slice | int, ...]:
    return tuple((-1 if high else 0) if a == axis else slice(None) for a in range(len(shape)))


def _side_index(side: str, dim: int, name: str) -> tuple[int, bool]:
    known = SIDES[: 2 * dim]
    if not isinstance(side, str) or side not in known:
        raise ValueError(
            f"{name}: {side!r} is not a side of a {dim}D grid; sides: {', '.join(known)}"
        )
    axis, high = divmod(known.index(side), 2)
    return axis, bool(high)


class TPFASolution:
    """The TPFA pressure of a grid and the fluxes that go with it.

    Attributes
    ----------
    grid : CartesianGrid
    pressure : (n,) array
        Cell-centre pressures in the grid's order (well cells at their prescribed pressure).
    matrix : (n, n) scipy.sparse.csr_matrix
        The assembled TPFA matrix of all cells, before the wells are eliminated:
        M_LL = sum of the transmissibilities of the faces of L (Dirichlet half-faces included),
        M_LR = -T_LR. Symmetric, an M-matrix.
    rhs : (n,) array
        Its right-hand side b = g V + sum over the Dirichlet faces of the cell of T_b p_face.
    info : dict
        ``solver`` ("direct" or "amg"), ``iterations`` (CG iterations; 0 for direct),
        ``residual`` (true relative residual ||b_f - M_ff p_f|| / ||b_f|| of the solved system),
        ``time`` (seconds, assembly and solve), ``assembly_time``, ``solve_time``, ``unknowns``.
    """

    def __init__(
        self,
        grid: CartesianGrid,
        pressure: NDArray[np.float64],
        matrix: sp.csr_matrix,
        rhs: NDArray[np.float64],
        transmissibility: list[NDArray[np.float64]],
        boundary: dict[str, tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]],
        wells: dict[tuple[int, ...], int],
        info: dict[str, Any],
    ) -> None:
        self.grid = grid
        self.pressure = pressure
        self.matrix = matrix
        self.rhs = rhs
        self.info = info
        self._trans = transmissibility
        self._boundary = boundary
        self._wells = wells
        self.pressure.flags.writeable = False

    def __repr__(self) -> str:
        return (
            f"TPFASolution({self.grid!r}, solver={self.info.get('solver')}, "
            f"iterations={self.info.get('iterations')}, residual={self.info.get('residual'):.2e})"
        )

    def transmissibility(self, axis: int) -> NDArray[np.float64]:
        """Interior face transmissibilities T along ``axis``, indexed [i, j, k] like
        :meth:`face_flux` (the grid's shape with one face fewer along ``axis``)."""
        return self._trans[self._axis(axis)]

    def _axis(self, axis: int) -> int:
        if (
            not isinstance(axis, (int, np.integer))
            or isinstance(axis, bool)
            or not 0 <= axis < self.grid.dim
        ):
            raise ValueError(f"axis must be an integer in 0..{self.grid.dim - 1}, got {axis!r}")
        return int(axis)

    def face_flux(self, axis: int) -> NDArray[np.float64]:
        """Darcy fluxes F = T (p_L - p_R) through the interior faces normal to ``axis``.

        Positive from the lower-index cell L towards the higher-index cell R. Indexed [i, j, k]
        (0-based) by the lower cell: shape = the grid's shape with n_a - 1 along ``axis``.
        """
        a = self._axis(axis)
        p = self.grid.as_array(self.pressure)
        shape = self.grid.shape
        return self._trans[a] * (p[_lower(shape, a)] - p[_upper(shape, a)])

    def boundary_face_flux(self, side: str) -> NDArray[np.float64]:
        """Outward fluxes T_b (p_cell - p_face) through the faces of ``side``, indexed like the
        side's layer of cells ([i, j, k] with the side's axis dropped); zeros on a no-flow
        side."""
        axis, high = _side_index(side, self.grid.dim, "side")
        layer_shape = tuple(s for a, s in enumerate(self.grid.shape) if a != axis)
        if side not in self._boundary:
            return np.zeros(layer_shape)
        tb, cells, pf = self._boundary[side]
        flux = tb * (self.pressure[cells] - pf)
        return flux.reshape(layer_shape, order="F")

    def boundary_flux(self, side: str) -> float:
        """Total outward flux through ``side``: sum over its faces of T_b (p_cell - p_face)
        (0 on a no-flow side)."""
        axis, _ = _side_index(side, self.grid.dim, "side")
        if side not in self._boundary:
            return 0.0
        tb, cells, pf = self._boundary[side]
        return float(np.sum(tb * (self.pressure[cells] - pf)))

    @property
    def well_rates(self) -> dict[tuple[int, ...], float]:
        """Production rate of each well: the outflow of the domain through the well.

        For a well cell c, rate_c = g_c V - (sum of the fluxes leaving c through its faces)
        = -(M p - b)_c: positive for a producer (a sink, at low pressure), negative for an
        injector. Balance of the whole grid: sum of :meth:`boundary_flux` over the sides + sum
        of the rates = sum of g V.
        """
        if not self._wells:
            return {}
        cells = np.fromiter(self._wells.values(), dtype=np.int64, count=len(self._wells))
        rows = self.matrix[cells]
        rate = self.rhs[cells] - rows @ self.pressure
        return {key: float(r) for key, r in zip(self._wells, rate, strict=True)}


def _check_tol(tol: float) -> float:
    try:
        t = float(tol)
    except (TypeError, ValueError):
        raise TypeError(f"tol must be a number, got {tol!r}") from None
    if not (math.isfinite(t) and 0.0 < t < 1.0):
        raise ValueError(f"tol must lie in (0, 1), got {tol!r}")
    return t


def _face_values(
    grid: CartesianGrid, side: str, value: DirichletValue, axis: int, high: bool
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Cells next to ``side`` (grid order of the layer) and the Dirichlet values at the centres
    of their faces."""
    shape = grid.shape
    index = np.arange(grid.n_cells).reshape(shape, order="F")
    cells = index[_layer(shape, axis, high)].ravel(order="F")
    m = cells.size
    if callable(value):
        points = grid.centres()[cells]
        points[:, axis] = grid.upper[axis] if high else grid.lower[axis]
        try:
            vals = np.asarray(value(points), dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise TypeError(
                f"dirichlet[{side!r}]: the callable must return {m} numbers for points of shape "
                f"({m}, {grid.dim}): {exc}"
            ) from None
        if vals.shape == ():
            vals = np.full(m, float(vals))
        if vals.shape != (m,):
            raise ValueError(
                f"dirichlet[{side!r}]: the callable must return shape ({m},), got {vals.shape}"
            )
    else:
        if isinstance(value, bool):
            raise TypeError(f"dirichlet[{side!r}] must be a number or a callable, got {value!r}")
        try:
            v = float(value)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise TypeError(
                f"dirichlet[{side!r}] must be a number or a callable, got {value!r}"
            ) from None
        vals = np.full(m, v)
    if not np.isfinite(vals).all():
        raise ValueError(f"dirichlet[{side!r}]: the face pressures must be finite")
    return cells, vals


def _well_cells(
    grid: CartesianGrid, wells: Mapping[tuple[int, ...], float] | None
) -> tuple[dict[tuple[int, ...], int], NDArray[np.float64]]:
    if wells is None:
        return {}, np.zeros(0)
    if not isinstance(wells, Mapping):
        raise TypeError(
            f"wells must be a mapping of cell numbers (i, j[, k]) to pressures, got {wells!r}"
        )
    out: dict[tuple[int, ...], int] = {}
    values = []
    for key, value in wells.items():
        if not isinstance(key, tuple):
            raise TypeError(f"wells: key {key!r} must be a tuple of {grid.dim} cell numbers")
        try:
            cell = grid.cell(*key)
        except ValueError as exc:
            raise ValueError(
                f"wells: cell {key!r} is not in the grid {grid.shape}: {exc}"
            ) from None
        v = _pressure(value, f"wells[{key!r}]")
        k = tuple(int(i) for i in key)
        if k in out:
            raise ValueError(f"wells: cell {key!r} is given twice")
        out[k] = cell
        values.append(v)
    return out, np.array(values, dtype=np.float64)


def _pressure(value: Any, what: str) -> float:
    """``value`` as a finite pressure; TypeError / ValueError naming ``what`` otherwise."""
    if isinstance(value, bool):
        raise TypeError(f"{what} must be a number (a pressure), got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{what} must be a number (a pressure), got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{what} must be finite, got {value!r}")
    return v


def _solve(
    A: sp.csr_matrix, b: NDArray[np.float64], solver: str, tol: float
) -> tuple[NDArray[np.float64], dict[str, Any]]:
    n = A.shape[0]
    # The rule of anisph.solve (by nonzeros, not unknowns): SuperLU's fill-in on a 3D grid of
    # 1.4e5 cells took 348 s where AMG-CG takes 12 s.
    method = solver if solver != "auto" else ("direct" if A.nnz <= DIRECT_MAX_NNZ else "amg")
    normb = float(np.linalg.norm(b))
    if normb == 0.0:
        return np.zeros(n), {"solver": method, "iterations": 0, "residual": 0.0}
    if method == "direct":
        x = np.asarray(spla.spsolve(A.tocsc(), b), dtype=np.float64)
        iterations = 0
        limit = max(_DIRECT_RESIDUAL, 10.0 * tol)
    else:
        import pyamg

        ml = pyamg.smoothed_aggregation_solver(A, symmetry="symmetric")
        history: list[float] = []
        maxiter = 1000
        x = ml.solve(b, tol=tol, accel="cg", maxiter=maxiter, residuals=history)
        x = np.asarray(x, dtype=np.float64)
        iterations = max(len(history) - 1, 0)
        limit = 10.0 * tol
    residual = float(np.linalg.norm(b - A @ x)) / normb
    if not np.isfinite(residual) or residual > limit:
        detail = f"after {iterations} AMG-CG iterations" if method == "amg" else "direct solve"
        raise SolverError(
            f"TPFA {detail}: relative residual {residual:.3e} exceeds {limit:.1e}; "
            "try solver='direct' or a looser tol",
            residuals=[residual],
            solver=method,
        )
    return x, {"solver": method, "iterations": iterations, "residual": residual}


def tpfa(
    grid: CartesianGrid | CornerPointGrid,
    dirichlet: Mapping[str, DirichletValue] | None = None,
    wells: Mapping[tuple[int, ...], float] | str | Mapping[str, str] | None = None,
    source: ArrayLike | None = None,
    tol: float = 1e-10,
    solver: str = "auto",
    **cornerpoint: Any,
) -> TPFASolution | CellTPFASolution:
    """Solve -div(K grad p) = g on ``grid`` with the two-point flux approximation.

    A :class:`~anisph.io.cornerpoint.grid.CornerPointGrid` goes to
    :func:`anisph.reference.cells.tpfa_cells` (``wells``, ``source``, ``tol``, ``solver`` and the
    keywords ``cornerpoint``: ``pressures``, ``darcy``; no ``dirichlet``), which returns a
    :class:`~anisph.reference.cells.CellTPFASolution`. The rest of this docstring is the
    :class:`CartesianGrid`'s.

    Parameters
    ----------
    grid : CartesianGrid
        Permeabilities k_a = e_a^T K e_a (:meth:`CartesianGrid.principal`) are used.
    dirichlet : mapping side name -> float or callable, optional
        Prescribed face pressures on the sides of :data:`~anisph.io.grids.SIDES` ("x-", "x+",
        ...). A callable gets the face centres, (m, d), and returns (m,) pressures. The faces of
        such a side get T_b = A_a k / (h_a / 2), flux T_b (p_cell - p_face) outward; every other
        boundary face is no-flow.
    wells : mapping (i, j[, k]) -> pressure, optional
        1-based cell numbers of fixed-pressure cells (interior Dirichlet cells). Their rates are
        the reactions of their rows, :attr:`TPFASolution.well_rates`.
    source : (n,) array, optional
        Rate density g per cell (volume integral g V per cell); default 0.
    tol : float
        Relative residual tolerance ||b - M p|| / ||b|| of AMG-CG (direct: checked to
        max(1e-8, 10 tol)).
    solver : "auto", "direct" or "amg"
        "direct": sparse LU (scipy spsolve); "amg": pyamg smoothed aggregation (symmetric) as
        preconditioner of CG; "auto": direct while the matrix has at most
        :data:`~anisph.system.solvers.DIRECT_MAX_NNZ` nonzeros (the rule of
        :func:`anisph.solve`), AMG above.

    Returns
    -------
    TPFASolution

    Raises
    ------
    ValueError
        Neither a Dirichlet side nor a well (the pure Neumann problem is singular), unknown side
        names or solver, wrong shapes, well cells outside the grid, non-finite values.
    TypeError
        Arguments of the wrong kind.
    SolverError
        The true relative residual of the solve exceeds 10 tol (AMG) or max(1e-8, 10 tol)
        (direct).

    Notes
    -----
    Interior faces along axis a between L and R: T = A_a / (h_a / (2 k_L) + h_a / (2 k_R)),
    A_a = V / h_a. The assembled system M p = b has M_LL = sum of T over the faces of L
    (Dirichlet half-faces included), M_LR = -T, b = g V + sum of T_b p_face. Well cells are
    eliminated: M_ff p_f = b_f - M_fw p_w on the free cells f, which keeps M_ff symmetric positive
    definite for CG.
    """
    if isinstance(grid, CornerPointGrid):
        from .cells import tpfa_cells

        if dirichlet is not None:
            raise ValueError(
                "dirichlet: a CornerPointGrid has no Dirichlet sides; its wells close the problem"
            )
        return tpfa_cells(grid, wells, source=source, tol=tol, solver=solver, **cornerpoint)
    if cornerpoint:
        raise TypeError(
            f"tpfa: {', '.join(sorted(cornerpoint))} only for a CornerPointGrid, got a "
            f"{type(grid).__name__}"
        )
    t0 = time.perf_counter()
    if not isinstance(grid, CartesianGrid):
        raise TypeError(
            f"grid must be a CartesianGrid or a CornerPointGrid, got {type(grid).__name__}"
        )
    if solver not in _SOLVERS:
        raise ValueError(f"solver must be one of {', '.join(_SOLVERS)}, got {solver!r}")
    tol = _check_tol(tol)
    d = grid.dim
    n = grid.n_cells
    shape = grid.shape
    h = np.asarray(grid.cell_size)
    volume = grid.cell_volume

    if dirichlet is None:
        dirichlet = {}
    if not isinstance(dirichlet, Mapping):
        raise TypeError(f"dirichlet must be a mapping of side names to values, got {dirichlet!r}")
    for side in dirichlet:
        _side_index(side, d, "dirichlet")
    well_cells, well_p = _well_cells(grid, wells)
    if not dirichlet and not well_cells:
        raise ValueError(
            "dirichlet and wells: at least one Dirichlet side or one well is needed (with no-flow "
            "on every side the pressure is defined only up to a constant)"
        )

    if source is None:
        g = np.zeros(n)
    else:
        try:
            g = np.asarray(source, dtype=np.float64)
        except (TypeError, ValueError):
            raise TypeError("source must be a numeric array of one rate density per cell") from None
        if g.shape != (n,):
            raise ValueError(f"source must have shape ({n},), got {g.shape}")
        if not np.isfinite(g).all():
            raise ValueError("source must be finite")

    k = grid.principal()
    index = np.arange(n).reshape(shape, order="F")
    strides = np.cumprod((1,) + shape[:-1])
    diag = np.zeros(n)
    offsets: list[int] = []
    bands: list[NDArray[np.float64]] = []
    trans: list[NDArray[np.float64]] = []
    for a in range(d):
        area = volume / h[a]
        ka = grid.as_array(k[:, a])
        kl, kr = ka[_lower(shape, a)], ka[_upper(shape, a)]
        t = area / (h[a] / (2.0 * kl) + h[a] / (2.0 * kr))
        trans.append(t)
        if t.size == 0:
            continue
        left = index[_lower(shape, a)].ravel(order="F")
        tf = t.ravel(order="F")
        s = int(strides[a])
        band = np.zeros(n - s)
        band[left] = -tf
        offsets += [s, -s]
        bands += [band, band]
        diag += np.bincount(left, tf, minlength=n)
        diag += np.bincount(left + s, tf, minlength=n)

    rhs = g * volume
    boundary: dict[str, tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]] = {}
    for side, value in dirichlet.items():
        axis, high = _side_index(side, d, "dirichlet")
        cells, pf = _face_values(grid, side, value, axis, high)
        tb = (volume / h[axis]) * k[cells, axis] / (h[axis] / 2.0)
        diag += np.bincount(cells, tb, minlength=n)
        rhs += np.bincount(cells, tb * pf, minlength=n)
        boundary[side] = (tb, cells, pf)

    matrix = sp.diags([diag] + bands, [0] + offsets, shape=(n, n), format="csr")
    t1 = time.perf_counter()

    pressure = np.empty(n)
    if well_cells:
        wc = np.fromiter(well_cells.values(), dtype=np.int64, count=len(well_cells))
        free = np.ones(n, dtype=bool)
        free[wc] = False
        fidx = np.flatnonzero(free)
        pressure[wc] = well_p
        if fidx.size:
            rows = matrix[fidx]
            A = rows[:, fidx]
            b = rhs[fidx] - rows[:, wc] @ well_p
        else:
            A, b = None, None
    else:
        fidx = np.arange(n)
        A, b = matrix, rhs
    if A is not None:
        x, info = _solve(sp.csr_matrix(A), np.asarray(b), solver, tol)
        pressure[fidx] = x
    else:
        info = {"solver": "none", "iterations": 0, "residual": 0.0}
    t2 = time.perf_counter()
    info.update(
        {"time": t2 - t0, "assembly_time": t1 - t0, "solve_time": t2 - t1, "unknowns": fidx.size}
    )
    return TPFASolution(grid, pressure, matrix, rhs, trans, boundary, well_cells, info)


def effective_permeability(
    grid: CartesianGrid, axis: int = 0, solver: str = "auto", tol: float = 1e-10
) -> float:
    """Upscaled permeability of ``grid`` along ``axis`` by TPFA.

    Pressure 1 on the low side of ``axis``, 0 on the high side, no flow elsewhere;
    k_eff = Q L / (A dp), Q the inflow through the low side, L = extent[axis], A the cross
    section (product of the other extents; 1 in 1D), dp = 1.

    Raises
    ------
    ValueError
        ``axis`` not an axis of the grid; see :func:`tpfa` for the others.
    """
    if not isinstance(grid, CartesianGrid):
        raise TypeError(f"grid must be a CartesianGrid, got {type(grid).__name__}")
    if (
        not isinstance(axis, (int, np.integer))
        or isinstance(axis, bool)
        or not 0 <= axis < grid.dim
    ):
        raise ValueError(f"axis must be an integer in 0..{grid.dim - 1}, got {axis!r}")
    a = int(axis)
    low, high = SIDES[2 * a], SIDES[2 * a + 1]
    sol = tpfa(grid, dirichlet={low: 1.0, high: 0.0}, solver=solver, tol=tol)
    q = -sol.boundary_flux(low)
    ext = grid.extent
    cross = float(np.prod(np.delete(ext, a))) if grid.dim > 1 else 1.0
    return float(q * ext[a] / cross)
