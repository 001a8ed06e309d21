"""A :class:`~anisph.io.eclipse.deck.Deck` as a grid: Cartesian where it can be, else corner-point.

:func:`build` returns a :class:`~anisph.io.grids.CartesianGrid` for a deck that is one: no
COORD/ZCORN, one DX, DY and DZ each for the whole grid, a constant top depth (TOPS of deeper
layers, where given, those of stacked layers), every cell active, no transmissibility
multipliers other than 1 and no wells. Any other deck becomes a
:class:`~anisph.io.cornerpoint.grid.CornerPointGrid`: the cells' corners from COORD and ZCORN or
from DX, DY, DZ and TOPS (:mod:`~anisph.io.cornerpoint.geometry`), the active cells, their
connections (:func:`~anisph.io.cornerpoint.faces.connections`) and the wells.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...core.exceptions import AnisphWarning
from ..cornerpoint.faces import connections
from ..cornerpoint.geometry import block_centred, hexahedra, pillar_corners
from ..cornerpoint.grid import CornerPointGrid, Well
from ..grids import CartesianGrid
from .deck import FIELD_RB, M3_PER_FT3, Deck, box_index, cell_of

__all__ = ["DEFAULT_MINPV_RM3", "FACE_MULTIPLIERS", "PINCH_MESSAGE", "build", "face_multipliers"]

DEFAULT_MINPV_RM3 = 1e-6
"""The minimum pore volume of a deck without MINPV, rm3 (converted to rb in FIELD decks)."""

FACE_MULTIPLIERS = ("MULTX", "MULTX-", "MULTY", "MULTY-", "MULTZ", "MULTZ-")
"""The columns of :func:`face_multipliers`: a cell's X+, X-, Y+, Y-, Z+ and Z- faces."""

PINCH_MESSAGE = (
    "PINCH is not supported: it connects cells across pinched-out layers, which neither this "
    "reader nor anisph's OPM reader (anisph.io.eclipse.opm) builds; remove PINCH to read the "
    "grid without those connections"
)

_PERMS = ("PERMX", "PERMY", "PERMZ")
_FACE_COLUMN = {"X": 0, "X-": 1, "Y": 2, "Y-": 3, "Z": 4, "Z-": 5}


def build(
    deck: Deck,
    shape: Sequence[int] | None = None,
    cell_size: Sequence[float] | None = None,
) -> CartesianGrid | CornerPointGrid:
    """The grid of ``deck``: a CartesianGrid where the deck is one (module docstring), else a
    CornerPointGrid.

    Active cells: ACTNUM (default 1), a volume V > 0 (a collapsed cell is inactive) and a pore
    volume V PORO NTG >= MINPV, in rb (FIELD; 1 rb = 5.614583 ft3) or rm3 (METRIC); a deck without
    MINPV has :data:`DEFAULT_MINPV_RM3` rm3. The face multipliers are :func:`face_multipliers`.
    A well's connections are its OPEN and AUTO COMPDAT cells that are active (a connection in an
    inactive cell is dropped with a warning); wells SHUT or STOPped by WCONINJE / WCONPROD are
    left out, with a warning; a well controlled by neither is a producer.

    Parameters
    ----------
    deck : Deck
    shape : 3 positive integers, optional
        Must agree with the deck's DIMENS / SPECGRID.
    cell_size : 3 positive numbers, optional
        The cell sizes along the axes the deck gives no DX (DXV) ... for; where it gives them they
        must agree (uniform, equal). Not allowed with COORD/ZCORN.

    Returns
    -------
    CartesianGrid or CornerPointGrid
        CartesianGrid: permeability (n, 3) (PERMX, PERMY, PERMZ), origin (0, 0, top depth), named
        by the deck's file. CornerPointGrid: its ``info`` holds "geometry" ("COORD/ZCORN" or
        "DX/DY/DZ/TOPS"), "minpv" (the threshold, deck units), "minpv_from", "minpv_removed" (cells
        with ACTNUM 1 and V > 0 that MINPV makes inactive), "collapsed" (cells with ACTNUM 1 and
        V = 0), "actnum_inactive", "mapaxes" (None or the 6 numbers: the geometry stays in grid
        coordinates), "skipped" (the deck's skipped keywords), "schedule_end", "uncontrolled_wells",
        "shut_wells" and "dropped_connections" ([(well, (i, j, k))]).

    Raises
    ------
    ValueError
        PINCH; PERMX/Y/Z missing, or not given or <= 0 in an active cell, or < 0 in a cell with
        ACTNUM 1; PORO or DX/DY/DZ partly given; ACTNUM other than 0/1; PORO, NTG or multipliers
        < 0; bad geometry; a well with no open active connection. The message names the file,
        keyword and line.
    TypeError
        ``deck`` is not a Deck.

    Warns
    -----
    AnisphWarning
        A connection in an inactive cell dropped; a shut well left out.
    """
    if not isinstance(deck, Deck):
        raise TypeError(
            f"deck must be a Deck (anisph.io.eclipse.read_deck), got {type(deck).__name__}"
        )
    if shape is not None and tuple(int(s) for s in shape) != deck.shape:
        raise ValueError(
            f"{deck.path}: shape={tuple(shape)} disagrees with {deck.where['shape']}: {deck.shape}"
        )
    if deck.pinch:
        raise ValueError(f"{deck.where['PINCH']}: {PINCH_MESSAGE}")
    actnum = _actnum(deck)
    for key in _PERMS:
        if key in deck.arrays:
            _check(deck, key, actnum, lambda v: v >= 0, "permeabilities must be >= 0")
    for key in _PERMS:
        if key not in deck.arrays:
            raise ValueError(f"{deck.path}: {key} missing (PERMX, PERMY, PERMZ are required)")
    everywhere = np.ones(deck.n_cells, dtype=bool)
    for key in ("PORO", "NTG", *FACE_MULTIPLIERS):
        if key in deck.arrays:
            cells = actnum if key in ("PORO", "NTG") else everywhere
            _check(deck, key, cells, lambda v: v >= 0, f"{key} must be >= 0")
    if deck.coord is not None or deck.zcorn is not None:
        if cell_size is not None:
            have = deck.where.get("COORD") or deck.where["ZCORN"]
            raise ValueError(
                f"{deck.path}: cell_size is for decks without COORD/ZCORN; this one has {have}"
            )
        return _corner_point(deck, actnum, None)
    sizes = _sizes(deck, cell_size)
    tops = _tops(deck, sizes[2])
    grid = _cartesian(deck, sizes, tops, actnum)
    if grid is not None:
        return grid
    return _corner_point(deck, actnum, (sizes, tops))


def face_multipliers(deck: Deck) -> NDArray[np.float64]:
    """The transmissibility multipliers of every global cell's 6 faces, (nx ny nz, 6).

    Columns :data:`FACE_MULTIPLIERS`: MULTX, MULTX-, MULTY, MULTY-, MULTZ, MULTZ- (default 1),
    times, for each fault with a MULTFLT factor f, f on the faces it lists: face "X" of a listed
    cell is its X+ face (column 0), "X-" its X- face (column 1), and so on. A face listed twice by
    one fault gets f once; one listed by two faults gets both factors.
    """
    n = deck.n_cells
    mult = np.ones((n, 6))
    for column, name in enumerate(FACE_MULTIPLIERS):
        if name in deck.arrays:
            mult[:, column] = deck.arrays[name]
    for name, factor in deck.multflt.items():
        listed = np.zeros((n, 6), dtype=bool)
        for *box, face in deck.faults[name]:
            listed[box_index(deck.shape, box), _FACE_COLUMN[face]] = True  # type: ignore[index]
        mult[listed] *= factor
    return mult


# -- checks ---------------------------------------------------------------------------------------


def _actnum(deck: Deck) -> NDArray[np.bool_]:
    if "ACTNUM" not in deck.arrays:
        return np.ones(deck.n_cells, dtype=bool)
    act = deck.arrays["ACTNUM"]
    bad = ~np.isin(act, (0.0, 1.0))
    if bad.any():
        p = int(np.argmax(bad))
        i, j, k = cell_of(p, deck.shape)
        raise ValueError(
            f"{deck.where['ACTNUM']}: value {float(act[p])!r} of cell (i, j, k) = ({i}, {j}, {k}): "
            "values must be 0 or 1"
        )
    return act != 0


def _check(
    deck: Deck,
    key: str,
    cells: NDArray[np.bool_],
    ok: Callable[[NDArray[np.float64]], NDArray[np.bool_]],
    rule: str,
) -> None:
    """``ok(value)`` in the ``cells`` where ``key`` is given; the message states ``rule``."""
    v = deck.arrays[key]
    with np.errstate(invalid="ignore"):
        bad = cells & ~np.isnan(v) & ~ok(v)
    if bad.any():
        p = int(np.argmax(bad))
        i, j, k = cell_of(p, deck.shape)
        raise ValueError(
            f"{deck.where[key]}: value {float(v[p])!r} of cell (i, j, k) = ({i}, {j}, {k}): {rule}"
        )


def _given(deck: Deck, key: str, cells: NDArray[np.bool_], what: str) -> NDArray[np.float64]:
    """``key`` where it must be given (``cells``): NaN there is an error."""
    v = deck.arrays[key]
    missing = cells & np.isnan(v)
    if missing.any():
        i, j, k = cell_of(int(np.argmax(missing)), deck.shape)
        raise ValueError(
            f"{deck.where[key]}: {key} is not given for {int(missing.sum())} {what} (first "
            f"(i, j, k) = ({i}, {j}, {k}))"
        )
    return v


def _sizes(
    deck: Deck, cell_size: Sequence[float] | None
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """DX, DY, DZ per cell, from the deck or ``cell_size``."""
    n = deck.n_cells
    everywhere = np.ones(n, dtype=bool)
    given = None if cell_size is None else np.broadcast_to(np.asarray(cell_size, float), 3)
    shown = None if cell_size is None else np.atleast_1d(cell_size).tolist()
    sizes = []
    for a, axis in enumerate("XYZ"):
        key = f"D{axis}"
        if key in deck.arrays:
            values = _given(deck, key, everywhere, "cells")
            if axis == "Z":  # a layer of zero thickness is a collapsed, inactive cell
                _check(deck, key, everywhere, lambda v: v >= 0, f"{key} must be >= 0")
            else:
                _check(deck, key, everywhere, lambda v: v > 0, f"{key} must be positive")
            if given is not None:
                lo, hi = float(values.min()), float(values.max())
                if not (
                    math.isclose(lo, given[a], rel_tol=1e-9)
                    and math.isclose(hi, given[a], rel_tol=1e-9)
                ):
                    raise ValueError(
                        f"{deck.where[key]}: cell size {lo:g}..{hi:g} along {axis.lower()} "
                        f"disagrees with cell_size={shown}"
                    )
            sizes.append(values)
        elif given is not None:
            if not (math.isfinite(given[a]) and given[a] > 0):
                raise ValueError(f"{deck.path}: cell_size must be positive, got {shown}")
            sizes.append(np.full(n, float(given[a])))
        else:
            raise ValueError(
                f"{deck.path}: {key} (or {key}V) missing and no cell_size given: the cell size "
                f"along {axis.lower()}"
            )
    return sizes[0], sizes[1], sizes[2]


def _tops(deck: Deck, dz: NDArray[np.float64]) -> NDArray[np.float64]:
    """The top depth of every cell: TOPS where given, else the bottom of the cell above (0 for
    the top layer of a deck without TOPS)."""
    nx, ny, nz = deck.shape
    if "TOPS" not in deck.arrays:
        tops = np.full((nz, ny, nx), np.nan)
        tops[0] = 0.0
    else:
        layer = np.zeros(deck.n_cells, dtype=bool)
        layer[: nx * ny] = True
        tops = _given(deck, "TOPS", layer, "cells of the top layer").reshape(nz, ny, nx).copy()
    thick = dz.reshape(nz, ny, nx)
    for k in range(1, nz):
        missing = np.isnan(tops[k])
        tops[k][missing] = (tops[k - 1] + thick[k - 1])[missing]
    return tops.reshape(-1)


# -- Cartesian ------------------------------------------------------------------------------------


def _uniform(values: NDArray[np.float64]) -> float:
    """The value of an array that has one (to 1e-9 relative), else NaN."""
    lo, hi = float(values.min()), float(values.max())
    return float(values[0]) if hi - lo <= 1e-9 * max(abs(hi), abs(lo)) else math.nan


def _cartesian(
    deck: Deck,
    sizes: tuple[NDArray[np.float64], ...],
    tops: NDArray[np.float64],
    actnum: NDArray[np.bool_],
) -> CartesianGrid | None:
    hx, hy, hz = (_uniform(s) for s in sizes)
    if not min(hx, hy, hz) > 0:  # NaN where a size varies
        return None
    nx, ny, nz = deck.shape
    top = float(tops[0])
    stacked = top + hz * np.arange(nz)
    if np.abs(tops.reshape(nz, nx * ny) - stacked[:, None]).max() > 1e-9 * max(
        abs(top), hz * nz, 1.0
    ):
        return None
    if not actnum.all() or deck.wells or (face_multipliers(deck) != 1).any():
        return None
    if not _pore_volume_ok(deck, np.full(deck.n_cells, hx * hy * hz), actnum):
        return None
    _positive(deck, actnum)
    perm = np.stack([deck.arrays[k] for k in _PERMS], axis=1)
    return CartesianGrid(
        shape=deck.shape,
        cell_size=(hx, hy, hz),
        permeability=perm,
        origin=(0.0, 0.0, top),
        name=deck.path.name,
    )


def _positive(deck: Deck, active: NDArray[np.bool_]) -> None:
    for key in _PERMS:
        _given(deck, key, active, "active cells")
        _check(deck, key, active, lambda v: v > 0, "permeabilities must be finite and positive")


def _threshold(deck: Deck) -> tuple[float, str]:
    if deck.minpv is not None:
        return deck.minpv, deck.where["MINPV"]
    if deck.units == "FIELD":
        rb = DEFAULT_MINPV_RM3 / (FIELD_RB * M3_PER_FT3)
        return rb, f"the default {DEFAULT_MINPV_RM3:g} rm3 = {rb:.6g} rb"
    return DEFAULT_MINPV_RM3, f"the default {DEFAULT_MINPV_RM3:g} rm3"


def _pore_volumes(
    deck: Deck, volumes: NDArray[np.float64], actnum: NDArray[np.bool_]
) -> NDArray[np.float64]:
    """V PORO NTG in deck units (rb or rm3): PORO must be given in the cells with ACTNUM 1."""
    poro = _given(deck, "PORO", actnum, "cells with ACTNUM 1") if "PORO" in deck.arrays else 1.0
    ntg = deck.arrays.get("NTG", 1.0)
    pv = np.where(actnum, volumes * poro * ntg, 0.0)
    return pv / FIELD_RB if deck.units == "FIELD" else pv


def _pore_volume_ok(deck: Deck, volumes: NDArray[np.float64], actnum: NDArray[np.bool_]) -> bool:
    return bool((_pore_volumes(deck, volumes, actnum)[actnum] >= _threshold(deck)[0]).all())


# -- corner-point ---------------------------------------------------------------------------------


def _corner_point(
    deck: Deck,
    actnum: NDArray[np.bool_],
    blocks: tuple[tuple[NDArray[np.float64], ...], NDArray[np.float64]] | None,
) -> CornerPointGrid:
    shape = deck.shape
    if blocks is None:
        if deck.coord is None or deck.zcorn is None:
            have, lack = ("COORD", "ZCORN") if deck.coord is not None else ("ZCORN", "COORD")
            raise ValueError(f"{deck.where[have]}: {have} without {lack}")
        given = [key for key in ("DX", "DY", "DZ", "TOPS") if key in deck.arrays]
        if given:
            raise ValueError(
                f"{deck.where[given[0]]}: {given[0]} given with COORD/ZCORN "
                f"({deck.where['COORD']}): one geometry only"
            )
        geometry = "COORD/ZCORN"
        where = f"{deck.where['COORD']}, {deck.where['ZCORN']}"
        coord, zcorn = deck.coord, deck.zcorn
    else:
        geometry = "DX/DY/DZ/TOPS"
        where = ", ".join(deck.where[k] for k in ("DX", "DY", "DZ", "TOPS") if k in deck.where)
        (dx, dy, dz), tops = blocks
        try:
            coord, zcorn = block_centred(shape, dx, dy, dz, tops)
        except ValueError as exc:
            raise ValueError(f"{where or deck.path}: {exc}") from None
    try:
        corners = pillar_corners(shape, coord, zcorn)
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None
    centres, volumes, axes = hexahedra(corners)
    pv = _pore_volumes(deck, volumes, actnum)
    threshold, threshold_from = _threshold(deck)
    solid = actnum & (volumes > 0)
    active = solid & (pv >= threshold)
    _positive(deck, active)
    conn = connections(shape, corners, active, face_multipliers(deck))
    wells, info_wells = _wells(deck, active)
    arrays = deck.arrays
    info: dict[str, Any] = {
        "geometry": geometry,
        "minpv": threshold,
        "minpv_from": threshold_from,
        "minpv_removed": int((solid & ~active).sum()),
        "collapsed": int((actnum & (volumes <= 0)).sum()),
        "actnum_inactive": int((~actnum).sum()),
        "mapaxes": None if deck.mapaxes is None else tuple(float(v) for v in deck.mapaxes),
        "skipped": list(deck.skipped),
        "schedule_end": deck.where.get("schedule end"),
        **info_wells,
    }
    return CornerPointGrid(
        shape=shape,
        active=active,
        corners=corners[active],
        centres=centres[active],
        volumes=volumes[active],
        axes=axes[active],
        permeability=np.stack([arrays[k][active] for k in _PERMS], axis=1),
        porosity=arrays["PORO"][active] if "PORO" in arrays else np.ones(int(active.sum())),
        ntg=arrays["NTG"][active] if "NTG" in arrays else np.ones(int(active.sum())),
        connections=conn,
        wells=wells,
        units=deck.units,
        name=deck.path.name,
        info=info,
    )


def _wells(deck: Deck, active: NDArray[np.bool_]) -> tuple[dict[str, Well], dict[str, Any]]:
    nx, ny, _ = deck.shape
    position = np.full(deck.n_cells, -1, dtype=np.int64)
    position[active] = np.arange(int(active.sum()))
    wells: dict[str, Well] = {}
    shut: list[str] = []
    uncontrolled: list[str] = []
    dropped: list[tuple[str, tuple[int, int, int]]] = []
    for name, well in deck.wells.items():
        if well.status in ("SHUT", "STOP"):
            shut.append(name)
            continue
        if well.kind is None:
            uncontrolled.append(name)
        conns = [c for c in well.completions if c.status in ("OPEN", "AUTO")]
        ijk = np.array([c.ijk for c in conns], dtype=np.int64).reshape(-1, 3)
        glob = (ijk[:, 0] - 1) + nx * (ijk[:, 1] - 1) + nx * ny * (ijk[:, 2] - 1)
        keep = active[glob]
        if not keep.all():
            cells = [(int(i), int(j), int(k)) for i, j, k in ijk[~keep]]
            dropped += [(name, c) for c in cells]
            warnings.warn(
                f"{well.where}: well {name}: connections in inactive cells dropped: (i, j, k) = "
                f"{', '.join(map(str, cells))}",
                AnisphWarning,
                stacklevel=4,
            )
        if not keep.any():
            raise ValueError(
                f"{well.where}: well {name} has no open connection in an active cell (COMPDAT "
                "before the schedule's first TSTEP/DATES, status OPEN or AUTO)"
            )
        kept = [c for c, k in zip(conns, keep) if k]
        wells[name] = Well(
            name=name,
            kind=well.kind or "producer",
            head=well.head,
            reference_depth=well.reference_depth,
            cells=position[glob[keep]],
            ijk=ijk[keep],
            cf=np.array([c.cf for c in kept]),
            kh=np.array([c.kh for c in kept]),
            diameter=np.array([c.diameter for c in kept]),
            skin=np.array([c.skin for c in kept]),
            direction=np.array([c.direction for c in kept], dtype=np.str_),
        )
    if shut:
        warnings.warn(
            f"{deck.path}: wells shut or stopped by WCONINJE/WCONPROD left out: {', '.join(shut)}",
            AnisphWarning,
            stacklevel=4,
        )
    info = {"uncontrolled_wells": uncontrolled, "shut_wells": shut, "dropped_connections": dropped}
    return wells, info
