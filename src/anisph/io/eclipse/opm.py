"""Eclipse decks read by OPM (OPM-Common's Python package ``opm``): the reference reader.

:func:`read_opm` lets OPM parse the deck and process its keywords (INCLUDE, EQUALS, COPY,
MULTIPLY, BOX, ACTNUM, FAULTS, units) and builds the same :class:`CornerPointGrid` record as
anisph's own reader, with anisph's geometry (:mod:`anisph.io.cornerpoint.geometry`,
:mod:`anisph.io.cornerpoint.faces`): a reading of the deck independent of anisph's parser, to
check that parser against, and the grid OPM's simulator Flow discretises.

What OPM decides and the record keeps:

- active cells: ACTNUM and PORV > 0 (OPM's EclipseState), and PORV >= MINPV (or MINPORV,
  MINPVV), which OPM's simulator applies and EclipseState does not;
- PERMX/Y/Z, PORO, NTG and the transmissibility multipliers per cell after OPM's processing;
  the fault multipliers (MULTFLT) on the faces OPM lists for each fault (a GRID-section MULTFLT
  replaces the fault's value, an EDIT-section one multiplies it, as in OPM);
- wells: WELSPECS/COMPDAT as OPM's Schedule holds them at the report step each well first
  appears, the open connections only.

The Python API of OPM does not expose the processed geometry; COORD/ZCORN (or DX/DY/DZ/TOPS)
are read from the deck as given (OPM refuses EQUALS, COPY, ... on them) and checked against
OPM's cell volumes.
"""

from __future__ import annotations

import fnmatch
import importlib.metadata
import os
import re
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..cornerpoint.grid import CornerPointGrid, Well

__all__ = ["read_opm"]

_MILLIDARCY = 1e-3 * 1e-3 * 1e-4 / 101325.0
"""m^2 per mD as OPM defines it: a darcy is 1 cP cm^2 / (s atm), 9.869232667e-13 m^2."""

_UNITS: dict[str, dict[str, float]] = {
    # SI size of one deck unit: length, pore volume, connection factor (cP rb/day/psi or
    # cP rm3/day/bar: Pa s m^3 / (s Pa) = m^3), Kh (mD ft or mD m).
    "FIELD": {
        "length": 0.3048,
        "porv": 0.158987294928,
        "cf": 1e-3 * 0.158987294928 / 86400.0 / 6894.757293168361,
        "kh": _MILLIDARCY * 0.3048,
    },
    "METRIC": {
        "length": 1.0,
        "porv": 1.0,
        "cf": 1e-3 / 86400.0 / 1e5,
        "kh": _MILLIDARCY,
    },
}

_SECTIONS = ("RUNSPEC", "GRID", "EDIT", "PROPS", "REGIONS", "SOLUTION", "SUMMARY", "SCHEDULE")

_UNSUPPORTED = {
    "PINCH": "pinched-out layers get connections across them",
    "MULTREGT": "region multipliers change the transmissibilities",
    "NNC": "explicit non-neighbour connections",
    "EDITNNC": "non-neighbour connections are edited",
    "EDITNNCR": "non-neighbour connections are edited",
    "TRANX": "transmissibilities are given",
    "TRANY": "transmissibilities are given",
    "TRANZ": "transmissibilities are given",
}
"""Keywords of the GRID and EDIT sections whose effect the record cannot represent."""

_OPERATORS = ("EQUALS", "COPY", "ADD", "MULTIPLY", "MINVALUE", "MAXVALUE", "OPERATE")
"""Keywords that change arrays by name (item 1, or item 2 of COPY and OPERATE); OPM refuses
them on the geometry's arrays."""

_VOLUME_SAMPLE = 10_000
"""How many active cells, evenly spread, are checked against OPM's volumes."""

_MARKERS = ("FLUXNUM", "MULTNUM", "OPERNUM")
"""Integer GRID keywords that leave the cells' activity alone: one of them, absent from the
deck, carries each cell's global index through OPM's processing (see :func:`_active_cells`)."""

_FACE_COLUMN = {"X+": 0, "X": 0, "X-": 1, "Y+": 2, "Y": 2, "Y-": 3, "Z+": 4, "Z": 4, "Z-": 5}
"""Column of a face in :func:`anisph.io.cornerpoint.faces.connections`' multipliers."""

_VOLUME_RTOL = 1e-6
"""How closely the cells' volumes must agree with OPM's: both are the exact volume of the
trilinear hexahedron, up to rounding."""


def _import_opm() -> dict[str, Any]:
    try:
        import opm.io.deck  # noqa: F401  (adds .defaulted and .value to DeckItem)
        from opm.io.ecl_state import EclipseState
        from opm.io.parser import Parser
        from opm.io.schedule import Schedule
    except ImportError as error:
        raise ImportError(
            "anisph.io.eclipse.opm.read_opm needs OPM-Common's Python package 'opm': "
            "install anisph[eclipse] (or: pip install opm)"
        ) from error
    return {
        "EclipseState": EclipseState,
        "Parser": Parser,
        "Schedule": Schedule,
    }


def read_opm(path: str | os.PathLike[str]) -> CornerPointGrid:
    """The corner-point grid of an Eclipse deck, as OPM reads it.

    OPM (``opm.io``: Parser, EclipseState, Schedule) parses the deck and processes its keywords;
    the record is built from what it decided, with anisph's geometry:

    - corners from COORD/ZCORN (:func:`~anisph.io.cornerpoint.geometry.pillar_corners`) or from
      DX/DY/DZ/TOPS (:func:`~anisph.io.cornerpoint.geometry.block_centred`), as the deck gives
      them; the trilinear volumes of up to 10^4 active cells, evenly spread, must equal OPM's
      (relative 1e-6);
    - active cells: OPM's (ACTNUM and PORV > 0) with PORV >= MINPV (or MINPORV; MINPVV per cell
      replaces them), PORV = V PORO NTG MULTPV as OPM computes it (OPM's simulator applies MINPV
      so, its EclipseState does not);
    - centroids, volumes, axes (:func:`~anisph.io.cornerpoint.geometry.hexahedra`) and the
      connections (:func:`~anisph.io.cornerpoint.faces.connections`) with the multipliers
      m = MULT(a, plus face) MULT-(b, minus face), the MULTFLT of a fault folded into the
      multiplier of each face OPM lists for it;
    - per active cell PERMX/Y/Z (mD), PORO and NTG (1 where the deck gives none);
    - wells as OPM's Schedule holds them at the report step each first appears (ACTIONX blocks,
      conditional, left out): injector or producer, the open connections (COMPDAT order; OPM
      leaves out those in inactive cells, MINPV's included); ``cf``, ``kh`` COMPDAT items 8
      and 10 (NaN where defaulted), ``skin`` item 11 (0 where defaulted), ``diameter`` item 9
      (OPM's where defaulted), ``direction`` item 13.

    ``info`` holds ``reader`` ("opm"), ``opm_version``, ``geometry`` ("COORD/ZCORN" or
    "DX/DY/DZ/TOPS"), ``minpv`` (the threshold in rb or rm3, per global cell for MINPVV, None
    without), ``minpv_removed`` (the global indices of the cells MINPV deactivated), ``opm_cf``
    and ``opm_kh`` ({well: the connection factor and Kh OPM computed, in deck units}).

    Parameters
    ----------
    path : str or path-like
        The deck's main file (``.DATA``).

    Returns
    -------
    CornerPointGrid

    Raises
    ------
    ImportError
        ``opm`` is not installed.
    TypeError
        ``path`` is not a str or path-like.
    ValueError
        The file does not exist or OPM cannot read it; units other than FIELD or METRIC; a
        keyword whose effect the record cannot represent (PINCH, MULTREGT, NNC, EDITNNC, TRANX,
        ...); no COORD/ZCORN and no DX/DY/DZ/TOPS arrays; no PERMX, PERMY or PERMZ; geometry
        that disagrees with OPM's cell volumes; a connection of OPM's schedule that no COMPDAT
        record names (COMPTRAJ ...).
    """
    if not isinstance(path, str | os.PathLike):
        raise TypeError(f"path must be a str or path-like, got {type(path).__name__}")
    file = Path(path)
    if not file.is_file():
        raise ValueError(f"path: no such file {str(file)!r}")
    opm = _import_opm()
    from ..cornerpoint.faces import connections
    from ..cornerpoint.geometry import hexahedra

    try:
        deck = opm["Parser"]().parse(str(file))
        state = opm["EclipseState"](deck)
        schedule = opm["Schedule"](deck, state)
    except (RuntimeError, ValueError) as error:
        raise ValueError(f"{file}: OPM cannot read the deck: {error}") from error
    units = deck.active_unit_system().name.upper()
    if units not in _UNITS:
        raise ValueError(f"{file}: units {units} are not supported (FIELD or METRIC)")
    unit = _UNITS[units]
    sections = _sections(deck)
    for name, why in _UNSUPPORTED.items():
        if name in sections.get("GRID", {}) or name in sections.get("EDIT", {}):
            raise ValueError(f"{file}: keyword {name} is not supported by read_opm ({why})")

    grid = state.grid()
    shape = (int(grid.nx), int(grid.ny), int(grid.nz))
    corners, geometry = _corners(file, shape, sections)

    props = state.field_props()
    opm_active = _active_cells(file, opm, deck, state, shape, sections)
    porv = np.asarray(props.get_double_array("PORV"), dtype=np.float64) / unit["porv"]
    minpv, keep = _minpv(sections, opm_active, porv, unit)
    active = np.zeros(opm_active.size, dtype=bool)
    active[np.flatnonzero(opm_active)[keep]] = True

    centres, volumes, axes = hexahedra(corners[active])
    _check_volumes(file, grid, shape, active, volumes, unit["length"] ** 3, geometry)

    def per_cell(keyword: str, scale: float = 1.0) -> NDArray[np.float64]:
        if keyword not in props:
            return np.ones(int(keep.sum()))
        return np.asarray(props.get_double_array(keyword), dtype=np.float64)[keep] / scale

    missing = [k for k in ("PERMX", "PERMY", "PERMZ") if k not in props]
    if missing:
        raise ValueError(f"{file}: the deck gives no {', '.join(missing)}")
    permeability = np.stack([per_cell(k, _MILLIDARCY) for k in ("PERMX", "PERMY", "PERMZ")], 1)
    multipliers = _multipliers(state, sections, opm_active, shape)
    conn = connections(shape, corners, active, multipliers)

    index = np.full(active.size, -1, dtype=np.int64)
    index[active] = np.arange(int(active.sum()))
    wells, opm_cf, opm_kh = _wells(file, deck, schedule, shape, index, unit)
    return CornerPointGrid(
        shape=shape,
        active=active,
        corners=corners[active],
        centres=centres,
        volumes=volumes,
        axes=axes,
        permeability=permeability,
        porosity=per_cell("PORO"),
        ntg=per_cell("NTG"),
        connections=conn,
        wells=wells,
        units=units,
        name=file.stem,
        info={
            "reader": "opm",
            "opm_version": _version(),
            "geometry": geometry,
            "minpv": minpv,
            "minpv_removed": np.flatnonzero(opm_active)[~keep],
            "opm_cf": opm_cf,
            "opm_kh": opm_kh,
        },
    )


def _version() -> str:
    try:
        return importlib.metadata.version("opm")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def _sections(deck: Any) -> dict[str, dict[str, list[Any]]]:
    """The deck's keywords by section and name, in deck order."""
    out: dict[str, dict[str, list[Any]]] = {}
    section = "RUNSPEC"
    for keyword in deck:
        name = keyword.name
        if name in _SECTIONS:
            section = name
            continue
        out.setdefault(section, {}).setdefault(name, []).append(keyword)
    return out


def _corners(
    file: Path, shape: tuple[int, int, int], sections: dict[str, dict[str, list[Any]]]
) -> tuple[NDArray[np.float64], str]:
    """Every cell's corners from the GRID section's COORD/ZCORN, else DX(V)/DY(V)/DZ(V)/TOPS."""
    from ..cornerpoint.geometry import block_centred, pillar_corners

    grid = sections.get("GRID", {})
    nx, ny, nz = shape

    def last(name: str) -> NDArray[np.float64]:
        return np.asarray(grid[name][-1].get_raw_array(), dtype=np.float64)

    if "COORD" in grid and "ZCORN" in grid:
        try:
            return pillar_corners(shape, last("COORD"), last("ZCORN")), "COORD/ZCORN"
        except ValueError as error:
            raise ValueError(f"{file}: keywords COORD/ZCORN: {error}") from error
    arrays = {}
    for axis, size, tile in (
        ("X", nx, lambda v: np.tile(v, ny * nz)),
        ("Y", ny, lambda v: np.tile(np.repeat(v, nx), nz)),
        ("Z", nz, lambda v: np.repeat(v, nx * ny)),
    ):
        if f"D{axis}" in grid:
            arrays[axis] = last(f"D{axis}")
        elif f"D{axis}V" in grid:
            values = last(f"D{axis}V")
            if values.size != size:
                raise ValueError(
                    f"{file}: keyword D{axis}V: expected {size} numbers, got {values.size}"
                )
            arrays[axis] = tile(values)
    missing = [f"D{a}" for a in "XYZ" if a not in arrays] + ([] if "TOPS" in grid else ["TOPS"])
    if missing:
        raise ValueError(
            f"{file}: GRID has neither COORD and ZCORN nor the arrays DX, DY, DZ, TOPS "
            f"(missing: {', '.join(missing)}); read_opm reads the geometry as the deck gives it"
        )
    try:
        coord, zcorn = block_centred(shape, arrays["X"], arrays["Y"], arrays["Z"], last("TOPS"))
    except ValueError as error:
        raise ValueError(f"{file}: keywords DX/DY/DZ/TOPS: {error}") from error
    return pillar_corners(shape, coord, zcorn), "DX/DY/DZ/TOPS"


def _active_cells(
    file: Path,
    opm: dict[str, Any],
    deck: Any,
    state: Any,
    shape: tuple[int, int, int],
    sections: dict[str, dict[str, list[Any]]],
) -> NDArray[np.bool_]:
    """OPM's active cells (ACTNUM and PORV > 0), per global cell.

    OPM's Python API gives the cell properties per active cell but not which cells are active:
    the deck up to its PROPS section, as OPM prints it, is read again with an integer keyword
    holding each cell's global index 1..N inserted at the start of GRID, and OPM hands that
    back per active cell. Where no keyword changes ACTNUM and OPM keeps as many cells as ACTNUM
    (none has PORV = 0) the deck's ACTNUM is the answer, OPM's active cells being a subset."""
    n = shape[0] * shape[1] * shape[2]
    grid = sections.get("GRID", {})
    if "ACTNUM" not in _touched(sections):
        actnum = (
            np.asarray(grid["ACTNUM"][-1].get_int_array(), dtype=np.int64) != 0
            if "ACTNUM" in grid
            else np.ones(n, dtype=bool)
        )
        if actnum.size == n and int(actnum.sum()) == state.grid().nactive:
            return actnum
    present = {keyword.name for keyword in deck}
    marker = next((m for m in _MARKERS if m not in present), None)
    if marker is None:
        raise ValueError(
            f"{file}: the deck uses all of {', '.join(_MARKERS)}; read_opm needs one of them "
            "free to find OPM's active cells"
        )
    text = str(deck)
    start = re.search(r"^GRID[ \t]*$", text, re.MULTILINE)
    if start is None:
        raise ValueError(f"{file}: the deck has no GRID section")
    stop = re.compile(r"^(PROPS|REGIONS|SOLUTION|SUMMARY|SCHEDULE)[ \t]*$", re.MULTILINE)
    after = stop.search(text, start.end())
    tag = f"{marker}\n" + " ".join(map(str, range(1, n + 1))) + " /\n"
    at = start.end() + 1
    grid_text = text[:at] + tag + text[at : after.start() if after else len(text)]
    try:
        tagged = opm["EclipseState"](opm["Parser"]().parse_string(grid_text))
    except (RuntimeError, ValueError) as error:
        raise ValueError(f"{file}: OPM cannot re-read the deck's GRID section: {error}") from error
    cells = np.asarray(tagged.field_props().get_int_array(marker), dtype=np.int64) - 1
    if cells.size != state.grid().nactive:
        raise ValueError(
            f"{file}: the GRID section as OPM prints it has {cells.size} active cells, the deck "
            f"{state.grid().nactive} (values lost in printing)"
        )
    active = np.zeros(n, dtype=bool)
    active[cells] = True
    return active


def _minpv(
    sections: dict[str, dict[str, list[Any]]],
    opm_active: NDArray[np.bool_],
    porv: NDArray[np.float64],
    unit: dict[str, float],
) -> tuple[float | NDArray[np.float64] | None, NDArray[np.bool_]]:
    """The minimum pore volume (deck units: MINPV or MINPORV, a number; MINPVV, one per global
    cell, which replaces MINPV in OPM's simulator; None without) and which of OPM's active cells
    keep (PORV >= it). OPM refuses MINPV with MINPORV and a MINPVV of the wrong size."""
    grid = sections.get("GRID", {})
    if "MINPVV" in grid:
        per_cell = np.asarray(grid["MINPVV"][-1].get_SI_array(), dtype=np.float64) / unit["porv"]
        return per_cell, porv >= per_cell[opm_active]
    names = [name for name in ("MINPV", "MINPORV") if name in grid]
    if not names:
        return None, np.ones(porv.size, dtype=bool)
    threshold = float(grid[names[0]][-1][0][0].get_SI(0)) / unit["porv"]
    return threshold, porv >= threshold


def _check_volumes(
    file: Path,
    grid: Any,
    shape: tuple[int, int, int],
    active: NDArray[np.bool_],
    ours: NDArray[np.float64],
    unit_volume: float,
    geometry: str,
) -> None:
    """Our volumes of an even sample of the active cells against OPM's (a sample: OPM computes
    its volumes cell by cell)."""
    cells = np.flatnonzero(active)
    pick = np.unique(np.linspace(0, cells.size - 1, min(cells.size, _VOLUME_SAMPLE)).astype(int))
    mask = np.zeros(active.size, dtype=np.int32)
    mask[cells[pick]] = 1
    theirs = np.asarray(grid.getCellVolume(mask), dtype=np.float64)[cells[pick]] / unit_volume
    ours = ours[pick]
    scale = max(float(np.abs(theirs).max(initial=0.0)), 1e-300)
    bad = np.flatnonzero(np.abs(ours - theirs) > _VOLUME_RTOL * np.maximum(np.abs(theirs), scale))
    if bad.size:
        g = int(cells[pick[bad[0]]])
        nx, ny, _ = shape
        ijk = (g % nx + 1, g // nx % ny + 1, g // (nx * ny) + 1)
        raise ValueError(
            f"{file}: the cells built from {geometry} as the deck gives them disagree with OPM's "
            f"grid ({bad.size} of {pick.size} cells checked; cell (i, j, k) = {ijk}: volume "
            f"{ours[bad[0]]:.9g} against OPM's {theirs[bad[0]]:.9g})"
        )


def _touched(sections: dict[str, dict[str, list[Any]]]) -> dict[str, str]:
    """The arrays the GRID and EDIT sections change by EQUALS, COPY, ... : {array: operator}."""
    out: dict[str, str] = {}
    for section in ("GRID", "EDIT"):
        for operator in _OPERATORS:
            target = 1 if operator in ("COPY", "OPERATE") else 0
            for keyword in sections.get(section, {}).get(operator, []):
                for record in keyword:
                    out.setdefault(str(record[target].value).upper(), operator)
    return out


def _multipliers(
    state: Any,
    sections: dict[str, dict[str, list[Any]]],
    opm_active: NDArray[np.bool_],
    shape: tuple[int, int, int],
) -> NDArray[np.float64]:
    """(N, 6): per global cell the multipliers of its X+, X-, Y+, Y-, Z+, Z- faces, the faults'
    MULTFLT folded in."""
    props = state.field_props()
    n = opm_active.size
    mult = np.ones((n, 6))
    for column, name in enumerate(("MULTX", "MULTX-", "MULTY", "MULTY-", "MULTZ", "MULTZ-")):
        if name in props:
            mult[opm_active, column] = np.asarray(props.get_double_array(name), dtype=np.float64)
    faults = {name: 1.0 for name in state.faultNames()}
    for section, replace in (("GRID", True), ("EDIT", False)):
        for keyword in sections.get(section, {}).get("MULTFLT", []):
            for record in keyword:
                pattern, value = record[0].value, float(record[1].value)
                for name in fnmatch.filter(faults, pattern):
                    faults[name] = value if replace else faults[name] * value
    nx, ny, _ = shape
    for name, value in faults.items():
        if value == 1.0:
            continue
        for i, j, k, face in state.faultFaces(name):
            mult[i + nx * (j + ny * k), _FACE_COLUMN[face]] *= value
    return mult


def _schedule_records(deck: Any) -> tuple[dict[str, tuple[int, bool]], list[tuple[int, Any]]]:
    """From the SCHEDULE section, leaving out the conditional ACTIONX blocks: for each well the
    report step of its first WELSPECS and whether that WELSPECS defaults the reference depth;
    the COMPDAT records with their step."""
    welspecs: dict[str, tuple[int, bool]] = {}
    compdat: list[tuple[int, Any]] = []
    step, in_schedule, in_action = 0, False, False
    for keyword in deck:
        name = keyword.name
        if name == "SCHEDULE":
            in_schedule = True
        elif name in ("ACTIONX", "ENDACTIO"):
            in_action = name == "ACTIONX"
        if not in_schedule or in_action:
            continue
        if name == "DATES":
            step += len(keyword)
        elif name == "TSTEP":
            step += sum(len(record[0].get_raw_data_list()) for record in keyword)
        elif name == "WELSPECS":
            for record in keyword:
                welspecs.setdefault(record[0].value, (step, bool(record[4].defaulted)))
        elif name == "COMPDAT":
            compdat.extend((step, record) for record in keyword)
    return welspecs, compdat


def _wells(
    file: Path,
    deck: Any,
    schedule: Any,
    shape: tuple[int, int, int],
    index: NDArray[np.int64],
    unit: dict[str, float],
) -> tuple[dict[str, Well], dict[str, NDArray], dict[str, NDArray]]:
    nx, ny, _ = shape
    welspecs, compdat = _schedule_records(deck)
    wells: dict[str, Well] = {}
    opm_cf: dict[str, NDArray] = {}
    opm_kh: dict[str, NDArray] = {}
    for name, (step, depth_defaulted) in welspecs.items():
        well = next(w for w in schedule.get_wells(step) if w.name == name)
        head_i, head_j, ref_depth = well.pos()
        # The COMPDAT items of a connection: the last record up to the well's step that names
        # the well and covers the cell (COMPDAT I, J default to the WELSPECS head).
        items: dict[tuple[int, int, int], tuple[float, float, float, float | None]] = {}
        for at, record in compdat:
            if at > step or not fnmatch.fnmatchcase(name, record[0].value):
                continue
            i = head_i + 1 if record[1].defaulted or record[1].value == 0 else record[1].value
            j = head_j + 1 if record[2].defaulted or record[2].value == 0 else record[2].value
            cf = np.nan if record[7].defaulted else float(record[7].value)
            kh = np.nan if record[9].defaulted else float(record[9].value)
            skin = 0.0 if record[10].defaulted else float(record[10].value)
            diameter = None if record[8].defaulted else float(record[8].value)
            for k in range(record[3].value, record[4].value + 1):
                items[(i, j, k)] = (cf, kh, skin, diameter)
        rows = []
        for c in well.connections():
            if c.state != "OPEN":
                continue
            ijk = (c.i + 1, c.j + 1, c.k + 1)
            cell = int(index[c.i + nx * (c.j + ny * c.k)])
            if cell < 0:
                raise ValueError(
                    f"{file}: well {name}: OPM's schedule connects cell (i, j, k) = {ijk}, "
                    "which is inactive"
                )
            if ijk not in items:
                raise ValueError(
                    f"{file}: well {name}: OPM's schedule connects cell (i, j, k) = {ijk}, "
                    "which no COMPDAT record of the deck names"
                )
            cf, kh, skin, diameter = items[ijk]
            if diameter is None:
                diameter = 2.0 * c.rw / unit["length"]
            rows.append(
                (
                    cell,
                    ijk,
                    cf,
                    kh,
                    diameter,
                    skin,
                    c.direction,
                    c.cf / unit["cf"],
                    c.kh / unit["kh"],
                )
            )
        columns = list(zip(*rows)) if rows else [()] * 9
        wells[name] = Well(
            name=name,
            kind="injector" if well.isinjector() else "producer",
            head=(head_i + 1, head_j + 1),
            reference_depth=None if depth_defaulted else ref_depth / unit["length"],
            cells=np.asarray(columns[0], dtype=np.int64),
            ijk=np.asarray(columns[1], dtype=np.int64).reshape(-1, 3),
            cf=np.asarray(columns[2], dtype=np.float64),
            kh=np.asarray(columns[3], dtype=np.float64),
            diameter=np.asarray(columns[4], dtype=np.float64),
            skin=np.asarray(columns[5], dtype=np.float64),
            direction=np.asarray(columns[6], dtype=np.str_),
        )
        opm_cf[name] = np.asarray(columns[7], dtype=np.float64)
        opm_kh[name] = np.asarray(columns[8], dtype=np.float64)
    return wells, opm_cf, opm_kh
