"""Parts of clouds built on each rank without the whole cloud: generators, point files by row
ranges, reservoir grids by cell ranges.

Each rank gets the contiguous block :func:`~anisph.parallel.problem.block` of the whole cloud's
rows, and the particles of that block are bit for bit those of the serial constructor:

- :func:`lattice_part`, :func:`jitter_part`, :func:`smooth_map_part`: the rows of
  :func:`anisph.lattice` (C order), moved as :func:`anisph.jitter` moves them (the random stream
  skipped ahead to the block's first interior particle) or as :func:`anisph.smooth_map` maps them;
- :func:`read_part`: a CSV file's data rows or an NPZ archive's array rows of the block (read
  line by line, or streamed out of the archive; the other formats of :func:`anisph.read_cloud`
  are read whole and cut);
- :func:`grid_part`: the particles of the block of cells of :meth:`anisph.CartesianGrid.cloud`
  (each cell's particle followed by its face particles), the grid's jitter skipped ahead likewise.

The spacing is the whole cloud's (the generators know it; for files it comes from the volumes or
the bounding box, reduced over the ranks).
"""

from __future__ import annotations

import itertools
import math
import os
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..core.cloud import DEFAULT_ETA, lattice_rows, smooth_map_bound
from ..io.grids import CartesianGrid
from ..io.points import (
    AXES,
    NPZ_POINTS,
    NPZ_SPACING,
    READ_FORMATS,
    _group_columns,
    npz_dtype,
    npz_names,
    npz_points,
    npz_spacing,
    read_cloud,
)
from ._mpi import mpi
from .problem import FIELD, Part, block, global_spacing

SHEPARD = f"shepard(eta={DEFAULT_ETA}, cubic)"
"""``volume_method`` of a cloud whose volumes are Shepard's default."""


def lattice_part(
    comm: Any,
    shape: Sequence[int],
    lower: Sequence[float] | None = None,
    upper: Sequence[float] | None = None,
    ghost_layers: int = 0,
) -> Part:
    """This rank's block of the rows of :func:`anisph.lattice` ``(shape, lower, upper,
    ghost_layers)``: the same points, boundary flags, normals and volumes
    (:func:`anisph.core.cloud.lattice_rows`)."""
    n = lattice_rows(shape, lower, upper, ghost_layers, stop=0)["n"]
    start, stop = block(n, comm)
    rows = lattice_rows(shape, lower, upper, ghost_layers, start, stop)
    arrays: dict[str, NDArray[Any]] = {
        "points": rows["points"],
        "index": np.arange(start, stop, dtype=np.int64),
        "boundary": rows["boundary"],
        "volumes": rows["volumes"],
    }
    if "normals" in rows:
        arrays["normals"] = rows["normals"]
    return Part(arrays=arrays, n=n, dim=rows["points"].shape[1], spacing=rows["spacing"])


def jitter_part(comm: Any, part: Part, amplitude: float, seed: int | None = 0) -> Part:
    """:func:`anisph.jitter` of a cloud given in parts: each part's interior particles move by
    the draws the serial stream gives them (the ranks' parts are consecutive blocks of the
    cloud's rows, in rank order); Shepard volumes, the same boundary, normals and spacing."""
    MPI = mpi()
    a = float(amplitude)
    if not (0.0 <= a < 0.5):
        raise ValueError(f"amplitude must lie in [0, 0.5), got {amplitude}")
    if part.scale is not None:
        raise ValueError("jitter_part: a scaled cloud's part is not supported")
    inner = ~part.arrays["boundary"]
    count = int(inner.sum())
    before = comm.exscan(count, op=MPI.SUM) if comm.Get_size() > 1 else 0
    rng = np.random.default_rng(seed)
    rng.bit_generator.advance(int(before or 0) * part.dim)
    pts = part.arrays["points"].copy()
    pts[inner] += rng.uniform(-a, a, size=(count, part.dim)) * part.spacing
    arrays = {k: v for k, v in part.arrays.items() if k != "volumes"}
    arrays["points"] = pts
    return Part(arrays=arrays, n=part.n, dim=part.dim, spacing=part.spacing, volume_method=SHEPARD)


def smooth_map_part(comm: Any, part: Part, amplitude: float) -> Part:
    """:func:`anisph.smooth_map` of a cloud given in parts (the bounding box reduced over the
    ranks); Shepard volumes."""
    MPI = mpi()
    a = float(amplitude)
    bound = smooth_map_bound(part.dim)
    if not (abs(a) < bound):
        raise ValueError(
            f"amplitude must satisfy |a| < {bound:.6f} in {part.dim}D (bijection bound), got "
            f"{amplitude}"
        )
    points = part.arrays["points"]
    d = part.dim
    lo = points.min(axis=0) if len(points) else np.full(d, np.inf)
    hi = points.max(axis=0) if len(points) else np.full(d, -np.inf)
    comm.Allreduce(MPI.IN_PLACE, lo, op=MPI.MIN)
    comm.Allreduce(MPI.IN_PLACE, hi, op=MPI.MAX)
    ext = hi - lo
    if (ext <= 0).any():
        raise ValueError("smooth_map needs a cloud with a positive extent on every axis")
    s = (points - lo) / ext
    bump = np.prod(np.sin(2.0 * math.pi * s), axis=1)
    bump[((s <= 1e-14) | (s >= 1.0 - 1e-14)).any(axis=1)] = 0.0
    arrays = {k: v for k, v in part.arrays.items() if k != "volumes"}
    arrays["points"] = points + a * ext[None, :] * bump[:, None]
    return Part(arrays=arrays, n=part.n, dim=d, spacing=part.spacing, volume_method=SHEPARD)


def read_part(path: str | os.PathLike[str], comm: Any) -> Part:
    """This rank's block of the rows of the cloud file ``path`` (:func:`anisph.read_cloud`'s
    formats and names: ``volume``, ``boundary``, ``normal``, fields). CSV and NPZ are read by
    row ranges; VTU, VTP, VTK and FVCA5 meshes are read whole on every rank and cut."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in READ_FORMATS:
        raise ValueError(
            f"file {str(path)!r}: unknown format {suffix or '(no suffix)'!r}; supported: "
            f"{', '.join(READ_FORMATS)}"
        )
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    if suffix == ".csv":
        points, arrays, spacing, n = _csv_rows(path, comm)
    elif suffix == ".npz":
        points, arrays, spacing, n = _npz_rows(path, comm)
    else:
        cloud = read_cloud(path)
        start, stop = block(cloud.n, comm)
        points = cloud.points[start:stop]
        arrays = {"boundary": cloud.boundary[start:stop]}
        if cloud.volume_method == "given":
            arrays["volume"] = cloud.volumes[start:stop]
        if cloud.normals is not None:
            arrays["normal"] = cloud.normals[start:stop]
        arrays.update({k: v[start:stop] for k, v in cloud.fields.items()})
        spacing, n = cloud.spacing, cloud.n
    return _part(path, points, arrays, spacing, n, comm)


def _part(
    path: Path,
    points: NDArray[np.float64],
    arrays: dict[str, NDArray[Any]],
    spacing: float | None,
    n: int,
    comm: Any,
) -> Part:
    """A Part from a block of a file's rows (the checks of :func:`anisph.read_cloud`)."""
    size = points.shape[0]
    start = block(n, comm)[0]
    bad = ~np.isfinite(points).all(axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        raise ValueError(
            f"{path}: 'points', particle {start + k}: coordinates must be finite, got "
            f"{points[k].tolist()}"
        )
    out: dict[str, NDArray[Any]] = {
        "points": points,
        "index": np.arange(start, start + size, dtype=np.int64),
    }
    volume = arrays.pop("volume", None)
    if volume is not None:
        volume = np.asarray(volume, dtype=np.float64)
        bad = ~(np.isfinite(volume) & (volume > 0))
        if bad.any():
            k = int(np.argmax(bad))
            raise ValueError(
                f"{path}: 'volume', particle {start + k}: volume must be positive and finite, "
                f"got {volume[k]}"
            )
        out["volumes"] = volume
    boundary = arrays.pop("boundary", None)
    if boundary is None:
        boundary = np.zeros(size, dtype=bool)
    elif boundary.dtype != bool:
        bad = ~np.isin(boundary, (0, 1))
        if bad.any():
            k = int(np.argmax(bad))
            raise ValueError(
                f"{path}: 'boundary', particle {start + k}: boundary must be 0 or 1, got "
                f"{boundary[k]}"
            )
        boundary = boundary.astype(bool)
    out["boundary"] = boundary
    normal = arrays.pop("normal", None)
    if normal is not None:
        normal = np.array(normal, dtype=np.float64)
        normal[~boundary] = 0.0
        out["normals"] = normal
    for name, value in arrays.items():
        out[FIELD + name] = value
    if spacing is None:
        spacing = global_spacing(points, out.get("volumes"), n, comm)
    return Part(
        arrays=out,
        n=n,
        dim=points.shape[1],
        spacing=float(spacing),
        volume_method="given" if "volumes" in out else SHEPARD,
    )


def _data_lines(path: Path) -> tuple[list[str], int]:
    """The header of a CSV file and its number of data rows (a scan of the file)."""
    header: list[str] | None = None
    rows = 0
    with open(path, encoding="utf-8") as f:
        for line in f:
            text = line.strip()
            if not text or text.startswith("#"):
                continue
            if header is None:
                header = [h.strip() for h in text.split(",")]
            else:
                rows += 1
    if header is None:
        raise ValueError(f"{path}: empty file; expected a header row such as 'x,y,volume,boundary'")
    if rows == 0:
        raise ValueError(f"{path}: no data rows after the header")
    return header, rows


def _csv_rows(
    path: Path, comm: Any
) -> tuple[NDArray[np.float64], dict[str, NDArray[Any]], float | None, int]:
    header, n = comm.bcast(_data_lines(path) if comm.Get_rank() == 0 else None, root=0)
    if any(not h for h in header) or len(set(header)) != len(header):
        raise ValueError(f"{path}: the header has an empty or repeated column name: {header}")
    if "x" not in header or ("z" in header and "y" not in header):
        raise ValueError(
            f"{path}: the header needs coordinate columns x[, y[, z]], got {', '.join(header)}"
        )
    dim = 3 if "z" in header else 2 if "y" in header else 1
    start, stop = block(n, comm)
    with open(path, encoding="utf-8") as f:
        data = (line for line in f if line.strip() and not line.lstrip().startswith("#"))
        next(data)
        chunk = list(itertools.islice(data, start, stop))
    table = np.loadtxt(chunk, delimiter=",", comments="#", ndmin=2, dtype=np.float64)
    if chunk and table.shape[1] != len(header):
        raise ValueError(
            f"{path}: rows {start}..{stop - 1} do not have {len(header)} values ({header})"
        )
    table = table.reshape(len(chunk), len(header))
    columns = {h: table[:, k] for k, h in enumerate(header)}
    points = np.stack([columns.pop(a) for a in AXES[:dim]], axis=1)
    return points, _group_columns(columns, dim), None, n


def _npy_header(stream: Any) -> tuple[tuple[int, ...], bool, np.dtype]:
    version = np.lib.format.read_magic(stream)
    if version == (1, 0):
        return np.lib.format.read_array_header_1_0(stream)
    return np.lib.format.read_array_header_2_0(stream)


def _npz_rows(
    path: Path, comm: Any
) -> tuple[NDArray[np.float64], dict[str, NDArray[Any]], float | None, int]:
    """Rows of every array of an NPZ archive, each streamed out of the archive up to the end of
    this rank's block (never the whole array in memory)."""
    try:
        archive = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as exc:
        raise ValueError(f"{path}: not a readable .npz archive ({exc})") from None
    with archive:
        names = [name[:-4] for name in archive.namelist() if name.endswith(".npy")]
        # Each array's member by the name read_cloud reads it under.
        members = npz_names(path, {name: name for name in names})
        headers = {}
        for name, member in members.items():
            with archive.open(member + ".npy") as stream:
                headers[name] = _npy_header(stream)
        n = headers[NPZ_POINTS][0][0]
        start, stop = block(n, comm)
        arrays: dict[str, NDArray[Any]] = {}
        spacing = None
        for name, member in members.items():
            shape, fortran, dtype = headers[name]
            npz_dtype(path, member, dtype)
            with archive.open(member + ".npy") as stream:
                _npy_header(stream)
                if name == NPZ_SPACING:
                    count = math.prod(shape)
                    value = np.frombuffer(stream.read(dtype.itemsize * count), dtype, count)
                    spacing = npz_spacing(path, value.reshape(shape))
                    continue
                if not shape or shape[0] != n:
                    raise ValueError(
                        f"{path}: {member!r} must have one row per particle ({n}), got shape "
                        f"{shape}"
                    )
                if fortran:
                    raise ValueError(
                        f"{path}: array {member!r} is stored in Fortran order; only C-ordered "
                        "arrays are read by rows (np.savez writes C order)"
                    )
                row = dtype.itemsize * math.prod(shape[1:])
                _skip(stream, start * row)
                raw = stream.read((stop - start) * row)
                arrays[name] = np.frombuffer(raw, dtype).reshape((stop - start, *shape[1:])).copy()
    points = npz_points(path, arrays.pop(NPZ_POINTS), headers[NPZ_POINTS][0])
    return points, arrays, spacing, n


def _skip(stream: Any, count: int) -> None:
    """Read past ``count`` bytes of a (possibly compressed) archive member in bounded chunks."""
    chunk = 1 << 24
    while count > 0:
        got = len(stream.read(min(chunk, count)))
        if got == 0:
            raise ValueError("the archive member ends early")
        count -= got


def grid_part(
    comm: Any,
    grid: CartesianGrid,
    jitter: float = 0.0,
    seed: int | None = 0,
    faces: str | Sequence[str] = "all",
) -> Part:
    """This rank's part of :meth:`CartesianGrid.cloud` ``(jitter, seed, faces)``: the particles of
    its block of cells (each cell's particle followed by its face particles), with the same
    points, volumes, normals and fields."""
    MPI = mpi()
    c0, c1 = block(grid.n_cells, comm)
    rows = grid.cloud_rows(jitter, seed, faces, c0, c1)
    count = len(rows["points"])
    before = comm.exscan(count, op=MPI.SUM) if comm.Get_size() > 1 else 0
    total = comm.allreduce(count, op=MPI.SUM)
    first = int(before or 0)
    arrays: dict[str, NDArray[Any]] = {
        "index": np.arange(first, first + count, dtype=np.int64),
        **{name: rows[name] for name in ("points", "boundary", "volumes", "normals")},
        **{FIELD + name: rows[name] for name in ("cell", "face", "area", "permeability")},
    }
    d = grid.dim
    h = np.asarray(grid.cell_size)
    return Part(
        arrays=arrays,
        n=int(total),
        dim=d,
        spacing=grid.cell_volume ** (1.0 / d),
        scale=h,
    )
