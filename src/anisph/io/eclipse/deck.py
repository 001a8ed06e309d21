"""An Eclipse deck's meaning: the grid's arrays and geometry, its faults and its initial wells.

:func:`read_deck` reads the keywords of a deck (:mod:`~anisph.io.eclipse.parser`) into a
:class:`Deck`. What it reads:

- RUNSPEC: ``DIMENS``, the units ``FIELD`` or ``METRIC`` (the default; ``LAB`` and ``PVT-M`` are
  refused).
- GRID: ``SPECGRID`` (must agree with ``DIMENS``), ``COORD``, ``ZCORN``, ``MAPAXES``, ``DX``
  ``DY`` ``DZ`` (or ``DXV`` ``DYV`` ``DZV``), ``TOPS`` (every cell, or the top layer of the grid or
  of the current box), ``PERMX`` ``PERMY`` ``PERMZ`` ``PORO`` ``NTG`` ``ACTNUM`` and the
  transmissibility multipliers ``MULTX`` ``MULTX-`` ``MULTY`` ``MULTY-`` ``MULTZ`` ``MULTZ-``;
  ``BOX`` / ``ENDBOX`` (an array keyword then gives the box's cells only); ``EQUALS``, ``COPY``,
  ``MULTIPLY``, ``ADD`` (their box items defaulted: the current box's, or the whole grid's);
  ``MINPV``, ``PINCH`` (recorded); ``FAULTS`` and ``MULTFLT`` (in the GRID section a
  MULTFLT sets the fault's factor, in EDIT or SCHEDULE it multiplies it, as OPM reads them).
- SCHEDULE, up to its first ``TSTEP`` or ``DATES`` (the initial wells only): ``WELSPECS``,
  ``COMPDAT``, ``WCONINJE`` and ``WCONPROD`` (which wells inject, which produce). Well names in
  ``COMPDAT``, ``WCONINJE``, ``WCONPROD`` and fault names in ``MULTFLT`` may be templates with
  ``*`` and ``?``.

Keywords that change the flow model in ways not represented here (``NNC``, ``MULTREGT``,
``OPERATE``, ``PORV``, local refinements, radial or dual-porosity grids ...) are refused; other
keywords with data are skipped: in the GRID, EDIT and SCHEDULE sections they are named in one
:class:`~anisph.core.exceptions.AnisphWarning` per file; those of RUNSPEC (dimensions), PROPS
(PVT and saturation tables), REGIONS, SOLUTION, SUMMARY and of the schedule after its first time
step enter no pressure solve and are only listed in :attr:`Deck.skipped` (a warning says that the
schedule was read up to its first time step).

Errors are :class:`ValueError` whose message names the file, the keyword and its line.
"""

from __future__ import annotations

import fnmatch
import math
import os
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ...core.exceptions import AnisphWarning
from .parser import Keyword, Record, read_keywords

__all__ = [
    "ARRAYS",
    "DEFAULTS",
    "Completion",
    "Deck",
    "DeckWell",
    "box_index",
    "cell_of",
    "read_deck",
]

ARRAYS = (
    "PERMX",
    "PERMY",
    "PERMZ",
    "PORO",
    "NTG",
    "ACTNUM",
    "DX",
    "DY",
    "DZ",
    "TOPS",
    "MULTX",
    "MULTX-",
    "MULTY",
    "MULTY-",
    "MULTZ",
    "MULTZ-",
)
"""The per-cell arrays a :class:`Deck` keeps."""

DEFAULTS: Mapping[str, float] = {
    "NTG": 1.0,
    "ACTNUM": 1.0,
    **{name: 1.0 for name in ARRAYS if name.startswith("MULT")},
}
"""Eclipse's value of a cell the deck does not give, for the arrays that have one; the others
are NaN there."""

FIELD_RB = 5.614583
"""ft3 per reservoir barrel."""

M3_PER_FT3 = 0.3048**3

_SECTIONS = ("RUNSPEC", "GRID", "EDIT", "PROPS", "REGIONS", "SOLUTION", "SUMMARY", "SCHEDULE")
_UNITS = ("FIELD", "METRIC", "LAB", "PVT-M")
_VECTORS = {"DXV": "DX", "DYV": "DY", "DZV": "DZ"}
_OPERATIONS = ("EQUALS", "COPY", "MULTIPLY", "ADD")
_SCHEDULE = ("WELSPECS", "COMPDAT", "WCONINJE", "WCONPROD")
_FORMATS: dict[str, str] = {
    **{name: "none" for name in (*_SECTIONS, *_UNITS, "ENDBOX")},
    "TITLE": "text",
    **{name: "array" for name in (*ARRAYS, *_VECTORS, "COORD", "ZCORN", "MAPAXES")},
    **{name: "record" for name in ("DIMENS", "SPECGRID", "BOX", "MINPV", "PINCH")},
    **{name: "records" for name in (*_OPERATIONS, "FAULTS", "MULTFLT", *_SCHEDULE)},
}
_GRID_SECTIONS = (None, "RUNSPEC", "GRID")
_END_OF_INITIAL = ("TSTEP", "DATES")
_UNREAD_SECTIONS = ("RUNSPEC", "PROPS", "REGIONS", "SOLUTION", "SUMMARY")
"""Sections whose skipped keywords (dimensions, fluids, regions, the initial state, reports) are
listed in :attr:`Deck.skipped` but not warned about: none of them enters the pressure solve."""

_REGIONS = "region-wise array edits are not supported"
_LGR = "local grid refinements are not supported"
_RADIAL = "radial grids are not supported"
_REFUSED: Mapping[str, str] = {
    "OPERATE": "OPERATE is not supported",
    "OPERATER": _REGIONS,
    "EQUALREG": _REGIONS,
    "ADDREG": _REGIONS,
    "MULTIREG": _REGIONS,
    "COPYREG": _REGIONS,
    "COPYBOX": "COPYBOX is not supported",
    "MULTREGT": "MULTREGT (multipliers between regions) is not supported",
    "MULTREGP": "MULTREGP (pore volume multipliers of regions) is not supported",
    "NNC": "explicit non-neighbour connections (NNC) are not supported",
    "EDITNNC": "explicit non-neighbour connections (EDITNNC) are not supported",
    "TRANX": "transmissibilities given directly (TRANX) are not supported",
    "TRANY": "transmissibilities given directly (TRANY) are not supported",
    "TRANZ": "transmissibilities given directly (TRANZ) are not supported",
    "PORV": "pore volumes given directly (PORV) are not supported",
    "MULTPV": "pore volume multipliers (MULTPV) are not supported",
    "MINPORV": "MINPORV is not supported (MINPV is)",
    "MINPVV": "per-cell minimum pore volumes (MINPVV) are not supported (MINPV is)",
    "PINCHREG": "PINCHREG is not supported",
    "PERMXY": "off-diagonal permeabilities (PERMXY) are not supported",
    "PERMYZ": "off-diagonal permeabilities (PERMYZ) are not supported",
    "PERMZX": "off-diagonal permeabilities (PERMZX) are not supported",
    "NINEPOIN": "nine-point transmissibilities (NINEPOIN) are not supported",
    "OLDTRAN": "OLDTRAN is not supported (transmissibilities by Eclipse's NEWTRAN rule only)",
    "OLDTRANR": "OLDTRANR is not supported (transmissibilities by Eclipse's NEWTRAN rule only)",
    "CARFIN": _LGR,
    "RADFIN": _LGR,
    "RADFIN4": _LGR,
    "REFINE": _LGR,
    "LGR": _LGR,
    "RADIAL": _RADIAL,
    "DR": _RADIAL,
    "DRV": _RADIAL,
    "DTHETA": _RADIAL,
    "DTHETAV": _RADIAL,
    "INRAD": _RADIAL,
    "DUALPORO": "dual-porosity grids are not supported",
    "DUALPERM": "dual-permeability grids are not supported",
    "GDFILE": "grids read from a GRID/EGRID file (GDFILE) are not supported",
}
_FACES = {
    "X": "X",
    "I": "X",
    "X-": "X-",
    "I-": "X-",
    "Y": "Y",
    "J": "Y",
    "Y-": "Y-",
    "J-": "Y-",
    "Z": "Z",
    "K": "Z",
    "Z-": "Z-",
    "K-": "Z-",
}
_STATUS = ("OPEN", "SHUT", "AUTO")
_WELL_STATUS = ("OPEN", "SHUT", "STOP", "AUTO")


@dataclass(frozen=True, eq=False)
class Completion:
    """One COMPDAT connection of a well (the cell's items, defaults resolved).

    Attributes
    ----------
    ijk : (i, j, k), 1-based
    status : "OPEN", "SHUT" or "AUTO" (item 6, default "OPEN")
    cf : the connection transmissibility factor (item 8), NaN where defaulted
    diameter : the wellbore diameter (item 9), NaN where defaulted
    kh : the effective Kh (item 10), NaN where defaulted
    skin : item 11, 0 where defaulted
    direction : "X", "Y" or "Z" (item 13, default "Z")
    where : "file: COMPDAT (line N), record on line M"
    """

    ijk: tuple[int, int, int]
    status: str
    cf: float
    diameter: float
    kh: float
    skin: float
    direction: str
    where: str


@dataclass(frozen=True, eq=False)
class DeckWell:
    """A well of the deck's initial schedule.

    Attributes
    ----------
    name, group : str (WELSPECS items 1-2)
    head : (i, j), 1-based (items 3-4)
    reference_depth : float or None (item 5; None where defaulted)
    phase : str or None (item 6)
    kind : "injector" (WCONINJE), "producer" (WCONPROD), or None (neither)
    status : the status of the last WCONINJE / WCONPROD record naming it ("OPEN", "SHUT", "STOP",
        "AUTO"); "OPEN" where none does
    completions : tuple of :class:`Completion`, in COMPDAT order (a cell given again replaces its
        earlier connection in place)
    where : "file: WELSPECS (line N), record on line M"
    control : where the last WCONINJE / WCONPROD record naming it is, or None
    """

    name: str
    group: str | None
    head: tuple[int, int]
    reference_depth: float | None
    phase: str | None
    kind: str | None
    status: str
    completions: tuple[Completion, ...]
    where: str
    control: str | None = None


@dataclass(frozen=True, eq=False)
class Deck:
    """What a deck says about its grid and its initial wells.

    Attributes
    ----------
    path : Path, the deck
    shape : (nx, ny, nz)
    units : "FIELD" or "METRIC"
    arrays : mapping name -> (nx ny nz,) float, per global cell (i fastest, then j, then k), for
        the names of :data:`ARRAYS` the deck gives (DXV ... expanded to DX ...); the cells it does
        not give hold :data:`DEFAULTS` or NaN. Read-only.
    coord : (6 (nx + 1) (ny + 1),) float or None
    zcorn : (8 nx ny nz,) float or None
    mapaxes : (6,) float or None; the geometry stays in grid coordinates (MAPAXES is a rigid
        map, which changes no transmissibility)
    minpv : float or None, the MINPV threshold in deck units (rb or rm3); None: not given
    pinch : whether the deck has PINCH
    faults : mapping name -> list of (i1, i2, j1, j2, k1, k2, face), 1-based, face one of
        "X", "X-", "Y", "Y-", "Z", "Z-" ("I" read as "X" ...)
    multflt : mapping fault name -> its MULTFLT factor: the last GRID-section one times those of
        the EDIT and SCHEDULE sections (faults without: absent)
    wells : mapping name -> :class:`DeckWell`, in WELSPECS order
    where : mapping -> "file: KEYWORD (line N)" of what gave each array (the last keyword that
        changed it), "shape", "units", "COORD", "ZCORN", "MAPAXES", "MINPV", "PINCH",
        "fault NAME", "MULTFLT NAME", "schedule end" (the first TSTEP or DATES)
    skipped : "file: KEYWORD (line N)" of the keywords skipped with data
    """

    path: Path
    shape: tuple[int, int, int]
    units: str
    arrays: Mapping[str, NDArray[np.float64]]
    coord: NDArray[np.float64] | None = None
    zcorn: NDArray[np.float64] | None = None
    mapaxes: NDArray[np.float64] | None = None
    minpv: float | None = None
    pinch: bool = False
    faults: Mapping[str, list[tuple[int, int, int, int, int, int, str]]] = field(
        default_factory=dict
    )
    multflt: Mapping[str, float] = field(default_factory=dict)
    wells: Mapping[str, DeckWell] = field(default_factory=dict)
    where: Mapping[str, str] = field(default_factory=dict)
    skipped: tuple[str, ...] = ()

    @property
    def n_cells(self) -> int:
        return math.prod(self.shape)

    def cell(self, position: int) -> tuple[int, int, int]:
        """1-based (i, j, k) of the global cell at ``position`` (0-based, i fastest)."""
        return cell_of(position, self.shape)


def cell_of(position: int, shape: tuple[int, int, int]) -> tuple[int, int, int]:
    """1-based (i, j, k) of the global cell ``position`` (0-based, i fastest) of ``shape``."""
    nx, ny = shape[0], shape[1]
    return position % nx + 1, (position // nx) % ny + 1, position // (nx * ny) + 1


def read_deck(path: str | os.PathLike[str], text: str | None = None) -> Deck:
    """Read an Eclipse deck (and the files it includes) into a :class:`Deck`.

    The module's docstring lists the keywords read. Arrays are assigned in the order of the
    deck: a keyword inside ``BOX`` ... ``ENDBOX`` gives the box's cells (i fastest within the
    box), ``EQUALS`` v sets, ``ADD`` v adds v, ``MULTIPLY`` v multiplies by v and ``COPY`` a b
    copies a to b, in the record's box. Connections are the COMPDAT cells (I, J defaulted or 0:
    the well's head) of the schedule before its first ``TSTEP`` / ``DATES``.

    Parameters
    ----------
    path : str or path-like
        The deck, plain or gzip-compressed.
    text : str, optional
        Its text, when the caller has read it already.

    Returns
    -------
    Deck

    Warns
    -----
    AnisphWarning
        Once per file that has skipped keywords with data, naming them.

    Raises
    ------
    ValueError
        A malformed or unsupported deck; the message names the file, the keyword and its line.
    """
    reader = _DeckReader(Path(path))
    for kw in read_keywords(path, _FORMATS, text):
        reader.keyword(kw)
    return reader.deck()


# -- the reader -----------------------------------------------------------------------------------


class _DeckReader:
    """The state of one read: keywords in order."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.shape: tuple[int, int, int] | None = None
        self.units: str | None = None
        self.arrays: dict[str, NDArray[np.float64]] = {}
        self.where: dict[str, str] = {}
        self.box: tuple[int, int, int, int, int, int] | None = None  # 1-based, inclusive
        self.section: str | None = None
        self.coord: NDArray[np.float64] | None = None
        self.zcorn: NDArray[np.float64] | None = None
        self.mapaxes: NDArray[np.float64] | None = None
        self.minpv: float | None = None
        self.pinch = False
        self.faults: dict[str, list[tuple[int, int, int, int, int, int, str]]] = {}
        self.multflt: dict[str, float] = {}
        self.wells: dict[str, DeckWell] = {}
        self.completions: dict[str, dict[tuple[int, int, int], Completion]] = {}
        self.schedule_end: str | None = None
        self.skipped: dict[Path, list[str]] = {}
        self.unread: list[str] = []

    def deck(self) -> Deck:
        for file, names in self.skipped.items():
            note = ""
            if self.schedule_end is not None and self.schedule_end.startswith(f"{file}: "):
                note = (
                    f" (the SCHEDULE is read up to its first TSTEP/DATES, "
                    f"{self.schedule_end.removeprefix(f'{file}: ')}: the initial wells only)"
                )
            warnings.warn(
                f"{file}: skipped keywords {', '.join(names)}{note}", AnisphWarning, stacklevel=3
            )
        if not self.skipped and self.schedule_end is not None:
            # The only news of the time steps: the wells are the initial ones.
            warnings.warn(
                f"{self.schedule_end}: the SCHEDULE is read up to its first TSTEP/DATES: the "
                "initial wells only",
                AnisphWarning,
                stacklevel=3,
            )
        if self.shape is None:
            raise ValueError(f"{self.path}: no DIMENS or SPECGRID keyword: the grid's shape")
        for array in self.arrays.values():
            array.flags.writeable = False
        wells = {
            name: replace(well, completions=tuple(self.completions[name].values()))
            for name, well in self.wells.items()
        }
        return Deck(
            path=self.path,
            shape=self.shape,
            units=self.units or "METRIC",
            arrays=self.arrays,
            coord=self.coord,
            zcorn=self.zcorn,
            mapaxes=self.mapaxes,
            minpv=self.minpv,
            pinch=self.pinch,
            faults=self.faults,
            multflt=self.multflt,
            wells=wells,
            where=self.where,
            skipped=tuple(f"{f}: {name}" for f, names in self.skipped.items() for name in names)
            + tuple(self.unread),
        )

    def skip(self, kw: Keyword, what: str | None = None, line: int | None = None) -> None:
        what = kw.name if what is None else what
        text = f"{what} (line {kw.line if line is None else line})"
        if self.section in _UNREAD_SECTIONS or self.schedule_end is not None:
            # Fluids, regions, initial state, reports and later time steps: nothing of them
            # enters a single-phase pressure solve; listed in Deck.skipped, not warned about.
            self.unread.append(f"{kw.file}: {text}")
            return
        self.skipped.setdefault(kw.file, []).append(text)

    # -- dispatch --

    def keyword(self, kw: Keyword) -> None:
        name = kw.name
        if name in _REFUSED:
            raise ValueError(f"{kw.where}: {_REFUSED[name]}")
        if name in _SECTIONS:
            self.section = name
            self.box = None
            return
        if self.schedule_end is not None:
            if kw.skipped and not kw.has_data:
                return
            self.skip(kw)
            return
        if kw.skipped:
            if self.section == "SCHEDULE" and name in _END_OF_INITIAL:
                self.schedule_end = kw.where
                self.where["schedule end"] = kw.where
            if kw.has_data:
                self.skip(kw)
            return
        if name in _UNITS:
            self._units(kw)
        elif name in ("DIMENS", "SPECGRID"):
            self._shape(kw)
        elif name == "TITLE":
            return
        elif name in _SCHEDULE:
            self._schedule(kw)
        else:
            self._grid(kw)

    def _units(self, kw: Keyword) -> None:
        if self.section not in (None, "RUNSPEC"):
            self.skip(kw, f"{kw.name} outside RUNSPEC")
            return
        if kw.name in ("LAB", "PVT-M"):
            raise ValueError(f"{kw.where}: {kw.name} units are not supported (FIELD or METRIC)")
        if self.units is not None and self.units != kw.name:
            raise ValueError(f"{kw.where}: disagrees with {self.where['units']}: {self.units}")
        self.units = kw.name
        self.where["units"] = kw.where

    def _shape(self, kw: Keyword) -> None:
        items = list(kw.records[0].items)
        want = "exactly 3" if kw.name == "DIMENS" else "at least 3"
        if len(items) < 3 or (kw.name == "DIMENS" and len(items) != 3):
            raise ValueError(f"{kw.where}: expected {want} positive integers, got {len(items)}")
        try:
            dims = tuple(int(t) for t in items[:3])  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise ValueError(
                f"{kw.where}: expected {want} positive integers, got {_show(items)}"
            ) from None
        if min(dims) < 1:
            raise ValueError(f"{kw.where}: grid dimensions must be positive, got {dims}")
        if kw.name == "SPECGRID":
            extra = [*items[3:5], None, None][:2]
            if extra[0] not in (None, "1"):
                raise ValueError(f"{kw.where}: {extra[0]} reservoirs (item 4): only 1 is supported")
            if extra[1] is not None and extra[1].upper() not in ("F", "T"):
                raise ValueError(f"{kw.where}: item 5 must be F or T, got {extra[1]!r}")
            if extra[1] is not None and extra[1].upper() == "T":
                raise ValueError(f"{kw.where}: {_RADIAL} (item 5 is T)")
        if self.shape is not None and dims != self.shape:
            raise ValueError(
                f"{kw.where}: {dims} disagrees with {self.where['shape']}: {self.shape}"
            )
        self.shape = dims  # type: ignore[assignment]
        self.where["shape"] = kw.where

    # -- the grid --

    def _need_shape(self, kw: Keyword) -> tuple[int, int, int]:
        if self.shape is None:
            raise ValueError(f"{kw.where}: comes before DIMENS or SPECGRID (the grid's shape)")
        return self.shape

    def _check_section(self, kw: Keyword, what: str) -> None:
        if self.section not in _GRID_SECTIONS:
            raise ValueError(
                f"{kw.where}: {what} in the {self.section} section is not supported (the grid's "
                "arrays are read from the GRID section)"
            )

    def _grid(self, kw: Keyword) -> None:
        name = kw.name
        if name in _OPERATIONS:
            for record in kw.records:
                self._operation(kw, record)
            return
        if name in ("FAULTS", "MULTFLT"):
            for record in kw.records:
                (self._fault if name == "FAULTS" else self._multflt)(kw, record)
            return
        shape = self._need_shape(kw)
        if name == "BOX":
            self.box = self._box(kw, kw.records[0], list(kw.records[0].items), (None,) * 6)
        elif name == "ENDBOX":
            self.box = None
        elif name == "MINPV":
            self.minpv = self._single(kw, "a minimum pore volume >= 0", lambda v: v >= 0)
            self.where["MINPV"] = kw.where
        elif name == "PINCH":
            self.pinch = True
            self.where["PINCH"] = kw.where
        elif name in ("COORD", "ZCORN", "MAPAXES"):
            self._check_section(kw, name)
            nx, ny, nz = shape
            count = {"COORD": 6 * (nx + 1) * (ny + 1), "ZCORN": 8 * nx * ny * nz, "MAPAXES": 6}
            values = _finite(kw, kw.values, shape, cells=False)
            if values.size != count[name]:
                raise ValueError(f"{kw.where}: found {values.size} values, expected {count[name]}")
            if self.box is not None and name != "MAPAXES":
                raise ValueError(f"{kw.where}: {name} inside a BOX is not supported")
            setattr(self, name.lower(), values)
            self.where[name] = kw.where
        else:
            self._check_section(kw, name)
            self._array(kw, shape)

    def _single(self, kw: Keyword, what: str, ok: Callable[[float], bool]) -> float:
        items = list(kw.records[0].items)
        try:
            value = float(items[0]) if len(items) >= 1 and items[0] is not None else None
        except ValueError:
            value = None
        if value is None or not (math.isfinite(value) and ok(value)):
            raise ValueError(f"{kw.where}: expected {what}, got {_show(items)}")
        return value

    def _array(self, kw: Keyword, shape: tuple[int, int, int]) -> None:
        nx, ny, nz = shape
        assert kw.values is not None
        if kw.name in _VECTORS:
            axis = "XYZ".index(kw.name[1])
            values = _finite(kw, kw.values, shape, cells=False)
            if values.size != shape[axis]:
                raise ValueError(f"{kw.where}: found {values.size} values, expected {shape[axis]}")
            target = _VECTORS[kw.name]
            grid = np.broadcast_to(values.reshape(_vector_shape(axis, values.size)), (nz, ny, nx))
            self.arrays[target] = grid.reshape(-1).astype(np.float64)
            self.where[target] = kw.where
            return
        box = self.box or (1, nx, 1, ny, 1, nz)
        index = box_index(shape, box)
        counts = [index.size]
        if kw.name == "TOPS":
            counts.append((box[1] - box[0] + 1) * (box[3] - box[2] + 1))
        values = kw.values
        if values.size not in counts:
            expected = " or ".join(str(c) for c in counts)
            raise ValueError(f"{kw.where}: found {values.size} values, expected {expected}")
        index = index[: values.size]  # TOPS of the top layer: the box's first layer
        _finite(kw, values, shape, index=index)
        array = self._get(kw.name)
        array[index] = values
        self.where[kw.name] = kw.where

    def _get(self, name: str) -> NDArray[np.float64]:
        if name not in self.arrays:
            assert self.shape is not None
            self.arrays[name] = np.full(math.prod(self.shape), DEFAULTS.get(name, np.nan))
        return self.arrays[name]

    def _box(
        self,
        kw: Keyword,
        record: Record,
        items: list[str | None],
        defaults: tuple[int | None, ...],
    ) -> tuple[int, int, int, int, int, int]:
        """I1 I2 J1 J2 K1 K2 from ``items`` (up to 6; defaulted ones from ``defaults`` or, where
        that is None, the whole grid), checked against the grid."""
        shape = self._need_shape(kw)
        at = f"{kw.where}, record on line {record.line}"
        if len(items) > 6:
            raise ValueError(
                f"{at}: expected at most 6 box items I1 I2 J1 J2 K1 K2, got {_show(items)}"
            )
        items = items + [None] * (6 - len(items))
        full = (1, shape[0], 1, shape[1], 1, shape[2])
        box = []
        for pos, item in enumerate(items):
            if item is None:
                d = defaults[pos]
                box.append(full[pos] if d is None else d)
                continue
            try:
                box.append(int(item))
            except ValueError:
                raise ValueError(
                    f"{at}: box item {pos + 1} must be an integer, got {item!r}"
                ) from None
        for a, axis in enumerate("IJK"):
            lo, hi = box[2 * a], box[2 * a + 1]
            if not 1 <= lo <= hi <= shape[a]:
                raise ValueError(
                    f"{at}: box {axis}1..{axis}2 = {lo}..{hi} is not within 1..{shape[a]}"
                )
        return tuple(box)  # type: ignore[return-value]

    def _operation(self, kw: Keyword, record: Record) -> None:
        shape = self._need_shape(kw)
        at = f"{kw.where}, record on line {record.line}"
        items = list(record.items)
        if len(items) < 2 or items[0] is None or items[1] is None:
            raise ValueError(
                f"{at}: expected an array name and a {'target' if kw.name == 'COPY' else 'value'}, "
                f"got {_show(items)}"
            )
        name = items[0].upper()
        if kw.name == "COPY":
            dest = items[1].upper()
            for array in (name, dest):
                if array in _REFUSED:
                    raise ValueError(f"{at}: {_REFUSED[array]}")
            if dest not in ARRAYS:
                self.skip(kw, f"COPY {name} {dest}", record.line)
                return
            if name not in ARRAYS:
                raise ValueError(
                    f"{at}: {dest} copied from {name}, an array this reader does not keep "
                    f"(it keeps {', '.join(ARRAYS)})"
                )
        else:
            if name in _REFUSED:
                raise ValueError(f"{at}: {_REFUSED[name]}")
            if name not in ARRAYS:
                self.skip(kw, f"{kw.name} {name}", record.line)
                return
        self._check_section(kw, f"{kw.name} of {name}")
        box = self._box(kw, record, items[2:], self.box or (None,) * 6)
        index = box_index(shape, box)
        if kw.name == "COPY":
            source = self._defined(at, name, index, "copied")
            self._get(dest)[index] = source
            self.where[dest] = at
            return
        try:
            value = float(items[1])
        except ValueError:
            raise ValueError(
                f"{at}: bad {'value' if kw.name != 'MULTIPLY' else 'factor'} {items[1]!r}"
            ) from None
        if not math.isfinite(value):
            raise ValueError(f"{at}: the value must be finite, got {items[1]}")
        if kw.name == "EQUALS":
            self._get(name)[index] = value
        else:
            verb = "multiplied" if kw.name == "MULTIPLY" else "added to"
            current = self._defined(at, name, index, verb)
            self.arrays[name][index] = current * value if kw.name == "MULTIPLY" else current + value
        self.where[name] = at

    def _defined(
        self, at: str, name: str, index: NDArray[np.int64], verb: str
    ) -> NDArray[np.float64]:
        """The values of ``name`` in the cells ``index``, all of which must be defined."""
        if name not in self.arrays and name not in DEFAULTS:
            raise ValueError(f"{at}: {name} is {verb} before it is defined")
        values = self._get(name)[index]
        missing = np.isnan(values)
        if missing.any():
            assert self.shape is not None
            i, j, k = cell_of(int(index[np.argmax(missing)]), self.shape)
            raise ValueError(
                f"{at}: {name} is {verb} where it is not defined: {int(missing.sum())} cells of "
                f"the box (first (i, j, k) = ({i}, {j}, {k}))"
            )
        return values

    # -- faults --

    def _fault(self, kw: Keyword, record: Record) -> None:
        at = f"{kw.where}, record on line {record.line}"
        items = list(record.items)
        if len(items) < 8 or any(item is None for item in items[:8]):
            raise ValueError(
                f"{at}: expected a name, I1 I2 J1 J2 K1 K2 and a face (none defaulted), got "
                f"{_show(items)}"
            )
        name = items[0]
        face = _FACES.get(items[7].upper())  # type: ignore[union-attr]
        if face is None:
            raise ValueError(
                f"{at}: face {items[7]!r} is not one of X, X-, Y, Y-, Z, Z- (or I, J, K)"
            )
        box = self._box(kw, record, items[1:7], (None,) * 6)
        axis = "XYZ".index(face[0])
        if box[2 * axis] != box[2 * axis + 1]:
            letter = "IJK"[axis]
            raise ValueError(
                f"{at}: a face {face} needs {letter}1 = {letter}2, got "
                f"{box[2 * axis]}..{box[2 * axis + 1]}"
            )
        self.faults.setdefault(name, []).append((*box, face))  # type: ignore[arg-type]
        self.where.setdefault(f"fault {name}", at)

    def _multflt(self, kw: Keyword, record: Record) -> None:
        at = f"{kw.where}, record on line {record.line}"
        items = list(record.items)
        if len(items) < 2 or items[0] is None or items[1] is None:
            raise ValueError(f"{at}: expected a fault name and a factor, got {_show(items)}")
        try:
            factor = float(items[1])
        except ValueError:
            factor = math.nan
        if not (math.isfinite(factor) and factor >= 0):
            raise ValueError(f"{at}: the factor must be finite and >= 0, got {items[1]!r}")
        names = _matching(items[0], self.faults)
        if not names:
            raise ValueError(
                f"{at}: no fault {items[0]!r} (FAULTS defines {_show(list(self.faults))})"
            )
        cumulative = self.section in ("EDIT", "SCHEDULE")  # in GRID a MULTFLT sets the factor
        for name in names:
            self.multflt[name] = factor * (self.multflt.get(name, 1.0) if cumulative else 1.0)
            self.where[f"MULTFLT {name}"] = at

    # -- the schedule --

    def _schedule(self, kw: Keyword) -> None:
        if self.section != "SCHEDULE":
            raise ValueError(f"{kw.where}: {kw.name} outside the SCHEDULE section")
        shape = self._need_shape(kw)
        for record in kw.records:
            at = f"{kw.where}, record on line {record.line}"
            items = list(record.items)
            if not items or items[0] is None:
                raise ValueError(f"{at}: expected a well name first, got {_show(items)}")
            if kw.name == "WELSPECS":
                self._welspecs(at, items, shape)
            elif kw.name == "COMPDAT":
                self._compdat(at, items, shape)
            else:
                self._control(kw.name, at, items)

    def _welspecs(self, at: str, items: list[str | None], shape: tuple[int, int, int]) -> None:
        items = items + [None] * (6 - len(items))
        name = items[0]
        assert name is not None
        if "*" in name or "?" in name:
            raise ValueError(f"{at}: a well name may not be a template, got {name!r}")
        head = tuple(
            _integer(at, items[2 + a], f"item {3 + a} ({'IJ'[a]} of the well head)", 1, shape[a])
            for a in range(2)
        )
        depth = None if items[4] is None else _number(at, items[4], "item 5 (the reference depth)")
        old = self.wells.get(name)
        self.wells[name] = DeckWell(
            name=name,
            group=items[1],
            head=head,  # type: ignore[arg-type]
            reference_depth=depth,
            phase=items[5],
            kind=None if old is None else old.kind,
            status="OPEN" if old is None else old.status,
            completions=(),
            where=at,
            control=None if old is None else old.control,
        )
        self.completions.setdefault(name, {})

    def _wells(self, at: str, pattern: str, keyword: str) -> list[str]:
        if pattern.startswith("*") and len(pattern) > 1:
            raise ValueError(f"{at}: well lists ({pattern!r}) are not supported")
        names = _matching(pattern, self.wells)
        if not names:
            raise ValueError(
                f"{at}: no well {pattern!r} in WELSPECS before this {keyword} (wells: "
                f"{_show(list(self.wells))})"
            )
        return names

    def _compdat(self, at: str, items: list[str | None], shape: tuple[int, int, int]) -> None:
        items = items + [None] * (14 - len(items))
        names = self._wells(at, items[0], "COMPDAT")  # type: ignore[arg-type]
        status = (items[5] or "OPEN").upper()
        if status not in _STATUS:
            raise ValueError(f"{at}: item 6 (status) must be OPEN, SHUT or AUTO, got {items[5]!r}")
        k1 = _integer(at, items[3], "item 4 (K1)", 1, shape[2])
        k2 = _integer(at, items[4], "item 5 (K2)", 1, shape[2])
        if k2 < k1:
            raise ValueError(f"{at}: K1 = {k1} > K2 = {k2}")
        cf = _optional(at, items[7], "item 8 (connection factor)", 0.0)
        diameter = _optional(at, items[8], "item 9 (diameter)", 0.0, strict=True)
        kh = _optional(at, items[9], "item 10 (Kh)", 0.0)
        skin = 0.0 if items[10] is None else _number(at, items[10], "item 11 (skin)")
        direction = (items[12] or "Z").upper()
        if direction not in ("X", "Y", "Z"):
            raise ValueError(f"{at}: item 13 (direction) must be X, Y or Z, got {items[12]!r}")
        for name in names:
            well = self.wells[name]
            ij = []
            for a in range(2):
                item = items[1 + a]
                if item is None or item.strip() == "0":
                    ij.append(well.head[a])
                else:
                    ij.append(_integer(at, item, f"item {2 + a} ({'IJ'[a]})", 1, shape[a]))
            for k in range(k1, k2 + 1):
                ijk = (ij[0], ij[1], k)
                self.completions[name][ijk] = Completion(
                    ijk=ijk,
                    status=status,
                    cf=cf,
                    diameter=diameter,
                    kh=kh,
                    skin=skin,
                    direction=direction,
                    where=at,
                )

    def _control(self, keyword: str, at: str, items: list[str | None]) -> None:
        status_item = 2 if keyword == "WCONINJE" else 1
        items = items + [None] * (3 - len(items))
        status = (items[status_item] or "OPEN").upper()
        if status not in _WELL_STATUS:
            raise ValueError(
                f"{at}: item {status_item + 1} (status) must be one of {', '.join(_WELL_STATUS)}, "
                f"got {items[status_item]!r}"
            )
        kind = "injector" if keyword == "WCONINJE" else "producer"
        for name in self._wells(at, items[0], keyword):  # type: ignore[arg-type]
            self.wells[name] = replace(self.wells[name], kind=kind, status=status, control=at)


# -- helpers --------------------------------------------------------------------------------------


def _vector_shape(axis: int, size: int) -> tuple[int, int, int]:
    """The (k, j, i) broadcast shape of a DXV (axis 0), DYV (1) or DZV (2) vector."""
    shape = [1, 1, 1]
    shape[2 - axis] = size
    return tuple(shape)  # type: ignore[return-value]


def box_index(shape: tuple[int, int, int], box: Sequence[int]) -> NDArray[np.int64]:
    """Global positions of the cells of ``box`` (1-based inclusive), i fastest, then j, then k."""
    nx, ny, _ = shape
    i = np.arange(box[0] - 1, box[1])
    j = np.arange(box[2] - 1, box[3])
    k = np.arange(box[4] - 1, box[5])
    return (k[:, None, None] * (nx * ny) + j[None, :, None] * nx + i[None, None, :]).reshape(-1)


def _finite(
    kw: Keyword,
    values: NDArray[np.float64] | None,
    shape: tuple[int, int, int],
    cells: bool = True,
    index: NDArray[np.int64] | None = None,
) -> NDArray[np.float64]:
    assert values is not None
    bad = ~np.isfinite(values)
    if bad.any():
        p = int(np.argmax(bad))
        if cells:
            pos = p if index is None else int(index[p])
            i, j, k = cell_of(pos, shape)
            place = f"of cell (i, j, k) = ({i}, {j}, {k})"
        else:
            place = f"number {p + 1}"
        raise ValueError(f"{kw.where}: value {float(values[p])!r} {place}: values must be finite")
    return values


def _matching(pattern: str, names: Mapping[str, object]) -> list[str]:
    if "*" in pattern or "?" in pattern:
        return [name for name in names if fnmatch.fnmatchcase(name, pattern)]
    return [pattern] if pattern in names else []


def _show(items: list[str | None]) -> str:
    return repr(" ".join("1*" if i is None else i for i in items))


def _number(at: str, item: str, what: str) -> float:
    try:
        value = float(item)
    except ValueError:
        raise ValueError(f"{at}: {what} must be a number, got {item!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"{at}: {what} must be finite, got {item!r}")
    return value


def _optional(at: str, item: str | None, what: str, low: float, strict: bool = False) -> float:
    """A number >= ``low`` (> where ``strict``), or NaN where defaulted."""
    if item is None:
        return math.nan
    value = _number(at, item, what)
    if value < low or (strict and value == low):
        raise ValueError(f"{at}: {what} must be {'>' if strict else '>='} {low:g}, got {item!r}")
    return value


def _integer(at: str, item: str | None, what: str, low: int, high: int) -> int:
    if item is None:
        raise ValueError(f"{at}: {what} may not be defaulted")
    try:
        value = int(item)
    except ValueError:
        raise ValueError(f"{at}: {what} must be an integer, got {item!r}") from None
    if not low <= value <= high:
        raise ValueError(f"{at}: {what} = {value} is not within {low}..{high}")
    return value
