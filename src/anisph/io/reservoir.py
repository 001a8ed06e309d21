"""Reservoir grids from files: SPE10's permeability file and Eclipse decks.

:func:`read_grid` reads two formats, plain or gzip-compressed (a ``.gz`` suffix or the gzip magic
bytes), told apart by the first token that is not blank or a ``--`` comment:

- a number: SPE10's ``spe_perm.dat`` layout, whitespace-separated numbers: all kx (i fastest, then
  j, then k), then all ky, then all kz, as a :class:`~anisph.io.grids.CartesianGrid`. The shape
  defaults to SPE10 model 2's (60, 220, 85) and the cell size to its 20 x 10 x 2 ft.
- a keyword: an Eclipse deck (:mod:`anisph.io.eclipse`), read into a
  :class:`~anisph.io.eclipse.deck.Deck` (:func:`~anisph.io.eclipse.deck.read_deck` lists the
  keywords it reads, refuses and skips) and built (:func:`~anisph.io.eclipse.build.build`) as a
  :class:`~anisph.io.grids.CartesianGrid` where the deck is a plain Cartesian grid, else as a
  :class:`~anisph.io.cornerpoint.grid.CornerPointGrid`.

Errors are :class:`ValueError` whose message names the file (for decks: the keyword and its line).
"""

from __future__ import annotations

import math
import os
import re
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .cornerpoint.grid import CornerPointGrid
from .eclipse.build import build
from .eclipse.deck import read_deck
from .eclipse.parser import read_text
from .grids import CartesianGrid

__all__ = ["SPE10_CELL_SIZE", "SPE10_SHAPE", "read_grid"]

SPE10_SHAPE: tuple[int, int, int] = (60, 220, 85)
"""The grid of SPE10 model 2 (i, j, k)."""

SPE10_CELL_SIZE: tuple[float, float, float] = (20.0, 10.0, 2.0)
"""The cell size of SPE10 model 2, ft."""

_REPEAT = re.compile(r"(\d+)\*(.*)\Z")


def read_grid(
    path: str | os.PathLike[str],
    shape: Sequence[int] | None = None,
    cell_size: Sequence[float] | None = None,
) -> CartesianGrid | CornerPointGrid:
    """Read a reservoir grid: SPE10's ``spe_perm.dat`` layout or an Eclipse deck.

    An Eclipse deck is a CartesianGrid when it has no COORD/ZCORN, one DX, DY and DZ each, a
    constant top depth, every cell active (ACTNUM and MINPV), no multipliers other than 1 and no
    wells; any other deck (corner-point, DX/DY/DZ/TOPS varying, inactive cells, faults with
    MULTFLT, wells) is a CornerPointGrid: active cells (ACTNUM, volume > 0, pore volume >= MINPV),
    their corners, centroids, volumes and axes, permeability (PERMX, PERMY, PERMZ along the cells'
    I, J, K), porosity, NTG, connections with their multipliers (MULT*, MULTFLT) and the initial
    wells (WELSPECS, COMPDAT, WCONINJE, WCONPROD before the first TSTEP/DATES).

    Supported deck keywords (:mod:`anisph.io.eclipse.deck`): DIMENS, SPECGRID, FIELD, METRIC,
    COORD, ZCORN, MAPAXES (kept in ``info``; the geometry stays in grid coordinates), DX DY DZ
    (or DXV DYV DZV), TOPS, PERMX PERMY PERMZ (required), PORO, NTG, ACTNUM, MULTX MULTX- MULTY
    MULTY- MULTZ MULTZ-, BOX/ENDBOX, EQUALS, COPY, MULTIPLY, ADD, MINPV, FAULTS, MULTFLT,
    WELSPECS, COMPDAT, WCONINJE, WCONPROD; INCLUDE (nested, relative to the including file,
    else to the top deck's folder), ``N*value`` repeats, ``N*`` defaults in records, quotes,
    ``--`` comments, ENDINC and END.
    Limits: PINCH, NNC, MULTREGT, OPERATE, region edits, PORV, TRAN*, local refinements, radial
    and dual-porosity grids, LAB units are refused; grid arrays are read from the GRID section
    only; permeabilities must be > 0 in active cells; other keywords with data (PVT, saturation
    tables, SUMMARY, the schedule after its first time step) are skipped and named in one
    :class:`~anisph.core.exceptions.AnisphWarning` per file.

    Parameters
    ----------
    path : str or path-like
        The file, plain text or gzip-compressed.
    shape : 3 positive integers, optional
        SPE layout: the grid (default :data:`SPE10_SHAPE`). Eclipse: must agree with ``DIMENS``.
    cell_size : 3 positive numbers, optional
        SPE layout: the cell size (default :data:`SPE10_CELL_SIZE`). Eclipse: the sizes of the
        axes the deck gives none for (``DX``/``DXV`` ...); where it gives them they must agree;
        not allowed with COORD/ZCORN.

    Returns
    -------
    CartesianGrid or CornerPointGrid
        CartesianGrid: 3D, permeability (n, 3) principal values (kx, ky, kz), cells i fastest,
        then j, then k; origin (0, 0, top depth). Named "spe10" for an SPE file of the default
        shape, else by the file name. CornerPointGrid: see
        :func:`anisph.io.eclipse.build.build` (its ``info``: the MINPV threshold and the cells it
        removed, the geometry's method, skipped keywords, MAPAXES).

    Raises
    ------
    ValueError
        A malformed or unsupported file; for decks the message names the file, the keyword and
        its line.
    """
    path = Path(path)
    text = read_text(path)
    if _starts_with_number(text):
        return _read_spe(path, text, shape, cell_size)
    if cell_size is not None and len(np.atleast_1d(cell_size)) not in (1, 3):
        raise ValueError(f"{path}: cell_size must be 3 positive numbers, got {cell_size!r}")
    return build(read_deck(path, text), shape=shape, cell_size=cell_size)


# -- files ---------------------------------------------------------------------------------------


def _starts_with_number(text: str) -> bool:
    for line in text.splitlines():
        line = line.split("--", 1)[0].strip()
        if not line or line.startswith("#"):
            continue
        token = line.split(None, 1)[0]
        if _REPEAT.match(token):
            return True
        try:
            float(token)
        except ValueError:
            return False
        return True
    return False


def _parse_floats(text: str) -> NDArray[np.float64] | None:
    """Whitespace-separated numbers, or None when a token is not a number."""
    if not text.strip():
        return np.zeros(0)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            return np.fromstring(text, sep=" ")
    except (ValueError, DeprecationWarning):
        return None


def _bad_token(chunks: Sequence[tuple[int, str]]) -> tuple[int, str]:
    """The line and text of the first token of ``chunks`` that is not a number (slow path)."""
    for line, text in chunks:
        for token in text.split():
            m = _REPEAT.match(token)
            try:
                float(m.group(2) if m else token)
            except ValueError:
                return line, token
    return chunks[0][0] if chunks else 0, ""


def _cell_of(position: int, shape: Sequence[int]) -> tuple[int, int, int]:
    nx, ny = shape[0], shape[1]
    return position % nx + 1, (position // nx) % ny + 1, position // (nx * ny) + 1


# -- SPE10 ---------------------------------------------------------------------------------------


def _read_spe(
    path: Path,
    text: str,
    shape: Sequence[int] | None,
    cell_size: Sequence[float] | None,
) -> CartesianGrid:
    shp = SPE10_SHAPE if shape is None else tuple(int(s) for s in shape)
    if len(shp) != 3 or min(shp) < 1:
        raise ValueError(f"{path}: shape must be 3 positive integers, got {shape!r}")
    size = SPE10_CELL_SIZE if cell_size is None else cell_size
    n = math.prod(shp)
    values = _parse_floats(text)
    if values is None:
        lines = list(enumerate(text.splitlines(), start=1))
        line, token = _bad_token(lines)
        raise ValueError(f"{path}: SPE permeability file: bad number {token!r} on line {line}")
    if values.size != 3 * n:
        raise ValueError(
            f"{path}: SPE permeability file: found {values.size} numbers, expected "
            f"{3 * n} (kx, ky, kz for {n} cells of shape {shp})"
        )
    perm = values.reshape(3, n)
    bad = ~(np.isfinite(perm) & (perm > 0))
    if bad.any():
        p = int(np.argmax(bad.ravel()))
        block, cell = divmod(p, n)
        i, j, k = _cell_of(cell, shp)
        raise ValueError(
            f"{path}: SPE permeability file: {'kx ky kz'.split()[block]} of cell "
            f"(i, j, k) = ({i}, {j}, {k}) is {float(perm[block, cell])!r}: permeabilities must be "
            "finite and positive"
        )
    name = "spe10" if shp == SPE10_SHAPE else path.name
    return CartesianGrid(
        shape=shp, cell_size=size, permeability=np.ascontiguousarray(perm.T), name=name
    )
