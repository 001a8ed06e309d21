"""Two-point flux finite volumes on the active cells of a corner-point grid, with its wells.

One unknown per active cell, the pressure at its centre; the flux through connection f from cell
a to cell b is

    F_f = T_f (p_a - p_b),

T_f Eclipse's two-point transmissibility
(:func:`anisph.io.cornerpoint.transmissibility.transmissibilities`). Every face without a
connection is no-flow. The wells close the problem, as either

- fixed-pressure wells: the cells of the well's open connections are Dirichlet cells at the
  well's pressure; its rate is the reaction of those cells, the net flow they send into the rest
  of the grid;
- Peaceman wells under bottom-hole pressure control: connection c of a well adds
  q_c = WI_c (p_bh - p_c) to the balance of its cell, WI_c the well index
  (:func:`anisph.io.cornerpoint.wells.peaceman_index`); the well's rate is the sum of its q_c.

Cell balance: sum of the outward fluxes of cell i = g_i V_i + sum of the q_c of its connections.
The matrix, M_ii = sum of T over the connections of i + sum of the WI_c of its connections,
M_ij = -T_ij, is a symmetric M-matrix, positive definite once one fixed-pressure cell or one
Peaceman connection exists.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from ..io.cornerpoint.grid import CornerPointGrid, Well
from ..io.cornerpoint.transmissibility import transmissibilities
from ..io.cornerpoint.wells import peaceman_index
from ..system.wells import superpose_rates
from .two_point import _SOLVERS, _check_tol, _pressure, _solve

__all__ = ["WELL_MODES", "CellTPFASolution", "tpfa_cells"]

WELL_MODES = ("fixed", "peaceman")
"""How :func:`tpfa_cells` closes the problem with a well: its cells at a fixed pressure, or
Peaceman's well index under bottom-hole pressure control."""

_DEFAULT_PRESSURE = {"injector": 1.0, "producer": 0.0}


class CellTPFASolution:
    """The TPFA pressure of a corner-point grid's active cells, its fluxes and well rates.

    Units: pressures are those given (the deck's pressure unit for physical values); with
    ``darcy`` (the default of :func:`tpfa_cells`) transmissibilities, well indices, fluxes and
    rates carry Darcy's constant: rates in rb/day per cP of viscosity (FIELD, pressures in psi)
    or rm3/day per cP (METRIC, bar); without it they are in mD ft psi (mD m bar).

    Attributes
    ----------
    grid : CornerPointGrid
    pressure : (n,) array
        Cell-centre pressures per active cell (fixed-pressure cells at their well's pressure).
    transmissibility : (F,) array
        T of every connection of ``grid.connections``.
    connection_flux : (F,) array
        F = T (p_a - p_b), positive from cell ``a`` to cell ``b``.
    well_rates : dict name -> float
        Each well's rate, positive into the reservoir (injection), negative for production.
    connection_rates : dict name -> (m,) array
        Per open connection of a Peaceman well: q_c = WI_c (p_bh - p_c); per cell of a
        fixed-pressure well (its distinct cells, ascending): the reaction of the cell.
    well_index : dict name -> (m,) array
        WI_c of each Peaceman well's connections, in COMPDAT order.
    well_pressures : dict name -> float
        The pressure each well was held at (cells or bottom hole).
    modes : dict name -> "fixed" or "peaceman"
    matrix : (n, n) scipy.sparse.csr_matrix
        The assembled matrix of all active cells before the fixed cells are eliminated
        (Peaceman well indices on its diagonal).
    rhs : (n,) array
        b = g V + sum over the cell's Peaceman connections of WI_c p_bh.
    info : dict
        ``solver`` ("direct", "amg" or "none" when every cell is fixed), ``iterations``,
        ``residual`` (true relative residual of the solved system), ``time`` (seconds, assembly
        and solve), ``assembly_time``, ``solve_time``, ``unknowns``.
    """

    def __init__(
        self,
        grid: CornerPointGrid,
        pressure: NDArray[np.float64],
        transmissibility: NDArray[np.float64],
        matrix: sp.csr_matrix,
        rhs: NDArray[np.float64],
        well_rates: dict[str, float],
        connection_rates: dict[str, NDArray[np.float64]],
        well_index: dict[str, NDArray[np.float64]],
        well_pressures: dict[str, float],
        modes: dict[str, str],
        info: dict[str, Any],
    ) -> None:
        self.grid = grid
        self.pressure = pressure
        self.transmissibility = transmissibility
        conn = grid.connections
        self.connection_flux = transmissibility * (pressure[conn.a] - pressure[conn.b])
        self.matrix = matrix
        self.rhs = rhs
        self.well_rates = well_rates
        self.connection_rates = connection_rates
        self.well_index = well_index
        self.well_pressures = well_pressures
        self.modes = modes
        self.info = info
        for array in (self.pressure, self.transmissibility, self.connection_flux):
            array.flags.writeable = False

    def __repr__(self) -> str:
        return (
            f"CellTPFASolution({self.grid.name or 'grid'!r}, n={self.pressure.size}, "
            f"wells={len(self.well_rates)}, solver={self.info.get('solver')}, "
            f"residual={self.info.get('residual', float('nan')):.2e})"
        )


def _modes(grid: CornerPointGrid, wells: object) -> dict[str, str]:
    if wells is None or isinstance(wells, str):
        mode = "fixed" if wells is None else wells
        if mode not in WELL_MODES:
            raise ValueError(
                f"wells must be None, {', '.join(map(repr, WELL_MODES))} or a mapping of well "
                f"names to modes, got {wells!r}"
            )
        return {name: mode for name in grid.wells}
    if not isinstance(wells, Mapping):
        raise TypeError(
            f"wells must be None, a mode ({', '.join(WELL_MODES)}) or a mapping of well names to "
            f"modes, got {type(wells).__name__}"
        )
    out = {}
    for name, mode in wells.items():
        if name not in grid.wells:
            raise ValueError(
                f"wells: {name!r} is not a well of the grid (wells: "
                f"{', '.join(map(str, grid.wells)) or 'none'})"
            )
        if mode not in WELL_MODES:
            raise ValueError(
                f"wells[{name!r}] must be one of {', '.join(map(repr, WELL_MODES))}, got {mode!r}"
            )
        out[name] = mode
    return out


def _pressures(
    grid: CornerPointGrid, modes: Mapping[str, str], pressures: object
) -> dict[str, float]:
    if pressures is None:
        pressures = {}
    if not isinstance(pressures, Mapping):
        raise TypeError(
            "pressures must be a mapping of well names to pressures, got "
            f"{type(pressures).__name__}"
        )
    for name in pressures:
        if name not in modes:
            raise ValueError(f"pressures: {name!r} is not one of the wells solved for")
    out = {}
    for name in modes:
        if name in pressures:
            v = _pressure(pressures[name], f"pressures[{name!r}]")
        else:
            kind = grid.wells[name].kind
            if kind not in _DEFAULT_PRESSURE:
                raise ValueError(
                    f"pressures: well {name!r} is of kind {kind!r} (not injector or producer) "
                    "and has no pressure given"
                )
            v = _DEFAULT_PRESSURE[kind]
        out[name] = v
    return out


def _rates(modes: Mapping[str, str], rates: Mapping[str, float] | None) -> dict[str, float]:
    if rates is None:
        return {}
    if not isinstance(rates, Mapping):
        raise TypeError(f"rates must be a mapping well name -> rate, got {type(rates).__name__}")
    out = {}
    for name, q in rates.items():
        if name not in modes or modes[name] != "peaceman":
            raise ValueError(
                f"rates: {name!r} is not a Peaceman well in use (rate control needs its well index)"
            )
        q = float(q)
        if not np.isfinite(q):
            raise ValueError(f"rates: the rate of {name!r} must be finite, got {q!r}")
        out[str(name)] = q
    return out


def _well_cells(grid: CornerPointGrid, well: Well) -> NDArray[np.int64]:
    cells = np.asarray(well.cells)
    n = grid.n_active
    if cells.ndim != 1 or not (cells.size == 0 or np.issubdtype(cells.dtype, np.integer)):
        raise ValueError(f"grid.wells[{well.name!r}].cells must be a 1D array of cell indices")
    if cells.size == 0:
        raise ValueError(f"grid.wells[{well.name!r}] has no open connection")
    if cells.min() < 0 or cells.max() >= n:
        raise ValueError(
            f"grid.wells[{well.name!r}].cells: active cell indices must lie in 0..{n - 1}"
        )
    return cells.astype(np.int64)


def _source(grid: CornerPointGrid, source: ArrayLike | None) -> NDArray[np.float64]:
    n = grid.n_active
    if source is None:
        return np.zeros(n)
    try:
        g = np.asarray(source, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError("source must be a numeric array of one rate density per cell") from None
    if g.shape != (n,):
        raise ValueError(f"source must have shape ({n},), got {g.shape}")
    if not np.isfinite(g).all():
        raise ValueError("source must be finite")
    return g


def _connection_matrix(
    grid: CornerPointGrid, t: NDArray[np.float64], diagonal: NDArray[np.float64]
) -> sp.csr_matrix:
    """sum over the connections of T (e_a - e_b)(e_a - e_b)^T, plus ``diagonal``."""
    n = grid.n_active
    conn = grid.connections
    a = np.asarray(conn.a, dtype=np.int64)
    b = np.asarray(conn.b, dtype=np.int64)
    if a.size and (min(a.min(), b.min()) < 0 or max(a.max(), b.max()) >= n):
        raise ValueError(f"grid.connections: cell indices must lie in 0..{n - 1}")
    if np.any(a == b):
        bad = int(np.flatnonzero(a == b)[0])
        raise ValueError(f"grid.connections: connection {bad} joins cell {int(a[bad])} to itself")
    diag = diagonal + np.bincount(a, t, minlength=n) + np.bincount(b, t, minlength=n)
    rows = np.concatenate([a, b, np.arange(n)])
    cols = np.concatenate([b, a, np.arange(n)])
    vals = np.concatenate([-t, -t, diag])
    return sp.csr_matrix(sp.coo_matrix((vals, (rows, cols)), shape=(n, n)))


def tpfa_cells(
    grid: CornerPointGrid,
    wells: str | Mapping[str, str] | None = None,
    pressures: Mapping[str, float] | None = None,
    source: ArrayLike | None = None,
    tol: float = 1e-10,
    solver: str = "auto",
    darcy: bool = True,
    rates: Mapping[str, float] | None = None,
) -> CellTPFASolution:
    """Solve -div(K grad p) = g on the active cells of ``grid`` by TPFA, closed by its wells.

    Parameters
    ----------
    grid : CornerPointGrid
    wells : None, "fixed", "peaceman" or mapping well name -> "fixed" / "peaceman"
        None or "fixed": every well of ``grid.wells`` with its cells held at the well's
        pressure; "peaceman": every well under bottom-hole pressure control through Peaceman's
        well indices; a mapping: the wells named, each in its mode (the others shut).
    pressures : mapping well name -> float, optional
        The pressure of each well (its cells' or its bottom-hole pressure); wells not named get
        1 (injectors) or 0 (producers).
    source : (n,) array, optional
        Rate density g per active cell (cell rate g V, V = ``grid.volumes``), in the units of the
        rates per unit volume; default 0.
    tol : float
        Relative residual tolerance of AMG-CG (direct: checked to max(1e-8, 10 tol)).
    solver : "auto", "direct" or "amg"
        As in :func:`anisph.reference.two_point.tpfa`.
    darcy : bool
        Transmissibilities and well indices times ``grid.darcy`` (rates in rb/day per cP in
        FIELD); False: in mD times length.
    rates : mapping well name -> float, optional
        Peaceman wells under rate control: the rate into the reservoir (the units of the
        result's rates), the bottom-hole pressure solved for
        (:func:`anisph.system.wells.superpose_rates`: one more solve per such well) and
        reported in ``well_pressures``.

    Returns
    -------
    CellTPFASolution

    Raises
    ------
    ValueError
        No well in use (the no-flow problem fixes the pressure only up to a constant), unknown
        well names or modes, a cell in two wells, a well without connections, bad records (see
        :func:`~anisph.io.cornerpoint.wells.peaceman_index`), wrong shapes, non-finite values.
    TypeError
        Arguments of the wrong kind.
    SolverError
        The true relative residual of the solve exceeds its limit.

    Notes
    -----
    Assembly: M = sum over the connections of T (e_a - e_b)(e_a - e_b)^T + sum over the Peaceman
    connections of WI_c e_c e_c^T, b = g V + sum of WI_c p_bh e_c. The fixed cells w are
    eliminated, M_ff p_f = b_f - M_fw p_w, which keeps the system symmetric positive definite.
    Rates: Peaceman well: sum of WI_c (p_bh - p_c); fixed well: sum over its cells of
    (M p - b)_c. With no source the rates of all wells sum to zero.
    """
    t0 = time.perf_counter()
    if not isinstance(grid, CornerPointGrid):
        raise TypeError(f"grid must be a CornerPointGrid, got {type(grid).__name__}")
    if solver not in _SOLVERS:
        raise ValueError(f"solver must be one of {', '.join(_SOLVERS)}, got {solver!r}")
    tol = _check_tol(tol)
    if not isinstance(darcy, (bool, np.bool_)):
        raise TypeError(f"darcy must be True or False, got {darcy!r}")
    modes = _modes(grid, wells)
    if not modes:
        raise ValueError(
            "wells: no well to solve for (the grid has none, or none was named); with no-flow "
            "on every face the pressure is defined only up to a constant"
        )
    p_well = _pressures(grid, modes, pressures)
    controlled = _rates(modes, rates)
    for name in controlled:
        # Assembled at p_bh = 0; the pressure comes from the rate below.
        p_well[name] = 0.0
    n = grid.n_active
    g = _source(grid, source)

    owner = np.full(n, -1, dtype=np.int64)
    names = list(modes)
    cells_of: dict[str, NDArray[np.int64]] = {}
    for w, name in enumerate(names):
        cells = _well_cells(grid, grid.wells[name])
        distinct = np.unique(cells)
        taken = owner[distinct] >= 0
        if np.any(taken):
            c = int(distinct[np.flatnonzero(taken)[0]])
            raise ValueError(
                f"wells: cell {c} belongs to wells {names[owner[c]]!r} and {name!r}; a cell may "
                "belong to one well only"
            )
        owner[distinct] = w
        cells_of[name] = cells

    t = transmissibilities(grid, darcy=darcy)
    diag = np.zeros(n)
    rhs = g * np.asarray(grid.volumes, dtype=np.float64)
    index: dict[str, NDArray[np.float64]] = {}
    for name, mode in modes.items():
        if mode == "peaceman":
            wi = peaceman_index(grid, grid.wells[name], darcy=darcy)
            index[name] = wi
            diag += np.bincount(cells_of[name], wi, minlength=n)
            rhs += np.bincount(cells_of[name], wi * p_well[name], minlength=n)
    matrix = _connection_matrix(grid, t, diag)
    t1 = time.perf_counter()

    fixed_names = [name for name, mode in modes.items() if mode == "fixed"]
    pressure = np.empty(n)
    free = np.ones(n, dtype=bool)
    for name in fixed_names:
        pressure[cells_of[name]] = p_well[name]
        free[cells_of[name]] = False
    fidx = np.flatnonzero(free)
    widx = np.flatnonzero(~free)
    if fidx.size:
        rows = matrix[fidx]
        A = sp.csr_matrix(rows[:, fidx])
        b = rhs[fidx] - rows[:, widx] @ pressure[widx]
        x, info = _solve(A, np.asarray(b), solver, tol)
        if controlled:
            position = np.full(n, -1, dtype=np.int64)
            position[fidx] = np.arange(fidx.size)
            units, connections = [], []
            for name in controlled:
                cells, wi = cells_of[name], index[name]
                units.append(np.bincount(cells, wi, minlength=n)[fidx])
                connections.append((position[cells], wi))

            def again(rhs: NDArray[np.float64]) -> NDArray[np.float64]:
                return _solve(A, rhs, solver, tol)[0]

            x, beta = superpose_rates(x, again, units, connections, list(controlled.values()))
            for name, v in zip(controlled, beta, strict=True):
                p_well[name] = float(v)
                rhs += np.bincount(cells_of[name], index[name] * v, minlength=n)
            info["solves"] = 1 + len(controlled)
        pressure[fidx] = x
    else:
        info = {"solver": "none", "iterations": 0, "residual": 0.0}
    t2 = time.perf_counter()

    reaction = matrix @ pressure - rhs
    rates: dict[str, float] = {}
    per_connection: dict[str, NDArray[np.float64]] = {}
    for name, mode in modes.items():
        cells = cells_of[name]
        if mode == "peaceman":
            q = index[name] * (p_well[name] - pressure[cells])
        else:
            q = reaction[np.unique(cells)]
        per_connection[name] = q
        rates[name] = float(q.sum())
    info.update(
        {"time": t2 - t0, "assembly_time": t1 - t0, "solve_time": t2 - t1, "unknowns": fidx.size}
    )
    return CellTPFASolution(
        grid, pressure, t, matrix, rhs, rates, per_connection, index, p_well, modes, info
    )
