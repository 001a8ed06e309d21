"""Particle data in and out: solutions and clouds to VTU, CSV and NPZ; clouds from CSV, NPZ, VTK
files and meshes.

Point data written for a :class:`~anisph.system.solution.Solution` (the names
:func:`read_cloud` gives back):

- ``volume`` (V_I), ``boundary`` (0/1), ``normal`` (outward unit normals, if the cloud has them);
- ``pressure`` p_h, ``flux`` u_h = -M <grad p_h> (vector), ``mobility`` M_I (tensor);
- ``dirichlet``, ``neumann`` (0/1: the condition carried by each particle);
- with a known exact solution: ``pressure_exact``, ``pressure_error`` = p_h - p, ``flux_exact``,
  ``flux_error`` = u_h - u;
- then every field the cloud carries (for instance read from a file), unless its name is one of
  the above (the solution's own value is written).

Layouts. VTU (ParaView): vertex cells, points and vectors padded to 3 components with zeros, tensors
as 9 components in row-major order (xx, xy, xz, yx, ..., zz) padded with zeros — ParaView's
conventions for vectors and tensors; flags as UInt8. CSV: a header row ``x, y[, z], volume,
boundary, ...``, a vector ``u`` as columns ``u_x, u_y[, u_z]``, a tensor ``M`` as ``M_xx, M_xy,
...`` (d^2 columns, row-major), any other (N, k) array as ``a_0 ... a_(k-1)``; floats with 17
significant digits, so float64 values come back bit for bit. NPZ: each array under its name with its
own shape and dtype, plus ``points`` and ``spacing`` (VTU: field data ``spacing``).

Reading (:func:`read_cloud`): the dimension of a VTK file's points is the number of coordinate
columns left after dropping trailing columns that are zero everywhere (a flat cloud is a
lower-dimensional one); in a cloud of dimension d < 3, 3-component arrays whose padding is zero
become (N, d) vectors and 9-component arrays whose padding is zero (N, d, d) tensors.
"""

from __future__ import annotations

import os
import re
import tempfile
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from ..core.cloud import ParticleCloud
from ..system.fields import field_values
from ..system.solution import Solution
from .fvca5 import read_fvca5

WRITE_FORMATS = (".vtu", ".csv", ".npz")
"""Suffixes :func:`write` understands."""

READ_FORMATS = (".csv", ".npz", ".vtu", ".vtp", ".vtk", ".typ1")
"""Suffixes :func:`read_cloud` understands (``.typ1``: an FVCA5 mesh, see
:mod:`anisph.io.fvca5`)."""

AXES = "xyz"

_T = TypeVar("_T")

NPZ_POINTS = "points"
"""The array of an .npz archive that holds the particles' coordinates, (N, d) or (N,) in 1D."""

NPZ_SPACING = "spacing"
"""The array of an .npz archive that holds the cloud's spacing dx, a single number."""

NPZ_ALIASES = {"volumes": "volume", "normals": "normal"}
"""Array names of an .npz archive read as another name (a ParticleCloud's attribute names, as in
``np.savez(path, points=cloud.points, volumes=cloud.volumes)``)."""


def point_data(data: Solution | ParticleCloud) -> dict[str, NDArray[Any]]:
    """The named per-particle arrays :func:`write` stores, in their natural shapes ((N,), (N, d),
    (N, d, d))."""
    if isinstance(data, Solution):
        cloud = data.cloud
    elif isinstance(data, ParticleCloud):
        cloud = data
    else:
        raise TypeError(f"data must be a Solution or a ParticleCloud, got {type(data).__name__}")
    out: dict[str, NDArray[Any]] = {"volume": cloud.volumes, "boundary": cloud.boundary}
    if cloud.normals is not None:
        out["normal"] = cloud.normals
    if isinstance(data, Solution):
        problem = data.problem
        out["pressure"] = np.asarray(data.pressure, dtype=np.float64)
        out["flux"] = np.asarray(data.flux, dtype=np.float64)
        out["mobility"] = np.ascontiguousarray(problem.mobility_values, dtype=np.float64)
        out["dirichlet"] = problem.dirichlet_mask
        out["neumann"] = problem.neumann_mask
        pts = cloud.points
        if problem.exact_pressure is not None:
            p = field_values(problem.exact_pressure, pts, (cloud.n,), "problem.exact_pressure")
            out["pressure_exact"] = p
            out["pressure_error"] = out["pressure"] - p
        if problem.exact_flux is not None:
            u = field_values(problem.exact_flux, pts, (cloud.n, cloud.dim), "problem.exact_flux")
            out["flux_exact"] = u
            out["flux_error"] = out["flux"] - u
    for name, value in cloud.fields.items():
        if name not in out:
            out[name] = value
    return out


def _suffix(path: Path, formats: tuple[str, ...], what: str) -> str:
    suffix = path.suffix.lower()
    if suffix not in formats:
        raise ValueError(
            f"{what} {str(path)!r}: unknown format {suffix or '(no suffix)'!r}; supported: "
            f"{', '.join(formats)}"
        )
    return suffix


def write(data: Solution | ParticleCloud, path: str | os.PathLike[str]) -> Path:
    """Write a solution (or a bare cloud) to ``path``; the format follows the suffix: .vtu, .csv or
    .npz.

    The arrays are those of :func:`point_data`; the layouts are in the module docstring. Returns the
    path.
    """
    path = Path(path)
    suffix = _suffix(path, WRITE_FORMATS, "path")
    cloud = data.cloud if isinstance(data, Solution) else data
    arrays = point_data(data)
    for name, value in arrays.items():
        if value.dtype.kind not in "biuf":
            raise TypeError(
                f"field {name!r} has dtype {value.dtype}; only numbers and booleans can be written"
            )
    if suffix == ".vtu":
        _write_vtu(path, cloud, arrays)
    elif suffix == ".csv":
        _write_csv(path, cloud, arrays)
    else:
        for reserved in (NPZ_POINTS, NPZ_SPACING):
            if reserved in arrays:
                raise ValueError(
                    f"field name {reserved!r} is reserved in .npz files (the cloud's {reserved}); "
                    "rename the field"
                )
        np.savez_compressed(
            path, **{NPZ_POINTS: cloud.points, NPZ_SPACING: np.float64(cloud.spacing)}, **arrays
        )
    return path


def _write_vtu(path: Path, cloud: ParticleCloud, arrays: Mapping[str, NDArray[Any]]) -> None:
    import meshio
    import meshio.vtu

    n, d = cloud.n, cloud.dim
    points = np.zeros((n, 3))
    points[:, :d] = cloud.points
    data: dict[str, NDArray[Any]] = {}
    for name, value in arrays.items():
        if value.dtype == bool:
            value = value.astype(np.uint8)
        if value.shape == (n, d) and d < 3:
            pad = np.zeros((n, 3), dtype=value.dtype)
            pad[:, :d] = value
            value = pad
        elif value.shape == (n, d, d):
            pad = np.zeros((n, 3, 3), dtype=value.dtype)
            pad[:, :d, :d] = value
            value = pad.reshape(n, 9)
        elif value.ndim > 2:
            value = value.reshape(n, -1)
        data[name] = np.ascontiguousarray(value)
    mesh = meshio.Mesh(points, [("vertex", np.arange(n).reshape(n, 1))], point_data=data)
    meshio.vtu.write(str(path), mesh, binary=True, compression="zlib")
    # meshio writes no FieldData; the spacing (h = eta dx) goes in as a one-value ascii array.
    field = (
        '<UnstructuredGrid><FieldData><DataArray type="Float64" Name="spacing" NumberOfTuples="1" '
        f'format="ascii">{cloud.spacing!r}</DataArray></FieldData>'
    ).encode()
    raw = path.read_bytes()
    path.write_bytes(raw.replace(b"<UnstructuredGrid>", field, 1))


def _csv_columns(name: str, value: NDArray[Any], d: int) -> list[str]:
    n = value.shape[0]
    if value.ndim == 1:
        return [name]
    if value.shape == (n, d):
        return [f"{name}_{AXES[a]}" for a in range(d)]
    if value.shape == (n, d, d):
        return [f"{name}_{AXES[a]}{AXES[b]}" for a in range(d) for b in range(d)]
    return [f"{name}_{k}" for k in range(int(np.prod(value.shape[1:])))]


def _write_csv(path: Path, cloud: ParticleCloud, arrays: Mapping[str, NDArray[Any]]) -> None:
    n, d = cloud.n, cloud.dim
    header = list(AXES[:d])
    columns: list[NDArray[Any]] = [cloud.points]
    formats = ["%.17g"] * d
    for name, value in arrays.items():
        names = _csv_columns(name, value, d)
        header += names
        columns.append(value.reshape(n, -1).astype(np.float64))
        formats += ["%d" if value.dtype.kind in "biu" else "%.17g"] * len(names)
    if len(set(header)) != len(header):
        dup = next(h for h in header if header.count(h) > 1)
        raise ValueError(
            f"CSV column {dup!r} would appear twice; rename the cloud field that produces it"
        )
    np.savetxt(
        path, np.hstack(columns), fmt=formats, delimiter=",", header=",".join(header), comments=""
    )


# ---- reading -------------------------------------------------------------------------------------


def read_cloud(path: str | os.PathLike[str]) -> ParticleCloud:
    """Read a particle cloud from .csv, .npz, .vtu, .vtp, .vtk (point data) or .typ1 (an FVCA5
    mesh).

    Columns / arrays named ``volume``, ``boundary`` (0/1) and ``normal`` become the cloud's volumes,
    boundary mask and normals; every other one becomes an entry of ``cloud.fields`` (CSV: grouped
    into vectors and tensors by the suffixes of the module docstring). Without volumes the cloud
    gets Shepard volumes; an NPZ ``spacing`` (a VTU field-data ``spacing``) is used as the spacing.
    Errors name the file (and the line, for CSV).
    """
    path = Path(path)
    suffix = _suffix(path, READ_FORMATS, "file")
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    if suffix == ".typ1":
        return read_fvca5(path)
    if suffix == ".csv":
        return _read_csv(path)
    if suffix == ".npz":
        return _read_npz(path)
    return _read_vtk(path, suffix)


def _build(
    path: Path,
    points: NDArray[np.float64],
    arrays: dict[str, NDArray[Any]],
    spacing: float | None = None,
    locate: Callable[[str, int], str] | None = None,
) -> ParticleCloud:
    """A cloud from points and named arrays; ``locate(name, row)`` turns a bad row into a
    'file:line' prefix."""

    def where(name: str, row: int) -> str:
        return locate(name, row) if locate else f"{path}: {name!r}, particle {row}"

    n = points.shape[0]
    bad = ~np.isfinite(points).all(axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        raise ValueError(
            f"{where('points', k)}: coordinates must be finite, got {points[k].tolist()}"
        )
    volume = arrays.pop("volume", None)
    boundary = arrays.pop("boundary", None)
    normal = arrays.pop("normal", None)
    if volume is not None:
        volume = np.asarray(volume, dtype=np.float64)
        if volume.shape != (n,):
            raise ValueError(
                f"{path}: 'volume' must have one value per particle, got shape {volume.shape}"
            )
        bad = ~(np.isfinite(volume) & (volume > 0))
        if bad.any():
            k = int(np.argmax(bad))
            raise ValueError(
                f"{where('volume', k)}: volume must be positive and finite, got {volume[k]}"
            )
    if boundary is not None:
        if boundary.shape != (n,):
            raise ValueError(
                f"{path}: 'boundary' must have one value per particle, got shape {boundary.shape}"
            )
        if boundary.dtype != bool:
            bad = ~np.isin(boundary, (0, 1))
            if bad.any():
                k = int(np.argmax(bad))
                raise ValueError(
                    f"{where('boundary', k)}: boundary must be 0 or 1, got {boundary[k]}"
                )
            boundary = boundary.astype(bool)
    if normal is not None:
        normal = np.asarray(normal, dtype=np.float64)
        if normal.shape != points.shape:
            raise ValueError(f"{path}: 'normal' must have shape {points.shape}, got {normal.shape}")
        if boundary is None:
            raise ValueError(
                f"{path}: 'normal' needs a 'boundary' column telling which particles carry a normal"
            )
    for name, value in arrays.items():
        if value.ndim == 0 or value.shape[0] != n:
            raise ValueError(
                f"{path}: {name!r} must have one row per particle ({n}), got shape {value.shape}"
            )
    try:
        return ParticleCloud(
            points,
            volumes=volume,
            boundary=boundary,
            spacing=spacing,
            normals=normal,
            fields=arrays,
        )
    except (ValueError, TypeError) as exc:
        raise type(exc)(f"{path}: {exc}") from None


def _read_csv(path: Path) -> ParticleCloud:
    header: list[str] | None = None
    header_line = 0
    with open(path, encoding="utf-8") as f:
        for number, line in enumerate(f, start=1):
            text = line.strip()
            if text and not text.startswith("#"):
                header = [h.strip() for h in text.split(",")]
                header_line = number
                break
    if header is None:
        raise ValueError(f"{path}: empty file; expected a header row such as 'x,y,volume,boundary'")
    if any(not h for h in header):
        raise ValueError(f"{path}:{header_line}: the header has an empty column name")
    if len(set(header)) != len(header):
        dup = next(h for h in header if header.count(h) > 1)
        raise ValueError(f"{path}:{header_line}: column {dup!r} appears twice in the header")
    dim = 3 if "z" in header else 2 if "y" in header else 1
    if "x" not in header or ("z" in header and "y" not in header):
        raise ValueError(
            f"{path}:{header_line}: the header needs coordinate columns x[, y[, z]], got "
            f"{', '.join(header)}"
        )
    try:
        with warnings.catch_warnings():
            # An empty body is reported below, with the file name, instead of loadtxt's warning.
            warnings.filterwarnings(
                "ignore", message="loadtxt: input contained no data", category=UserWarning
            )
            table = np.loadtxt(
                path, delimiter=",", skiprows=header_line, comments="#", ndmin=2, dtype=np.float64
            )
    except ValueError:
        raise _csv_error(path, header, header_line) from None
    if table.shape[0] == 0:
        raise ValueError(f"{path}: no data rows after the header (line {header_line})")
    if table.shape[1] != len(header):
        raise _csv_error(path, header, header_line)

    def locate(name: str, row: int) -> str:
        return f"{path}:{_data_lines(path, header_line)[row]}: column {name!r}"

    col = {h: table[:, k] for k, h in enumerate(header)}
    points = np.stack([col.pop(a) for a in AXES[:dim]], axis=1)
    return _build(path, points, _group_columns(col, dim), locate=locate)


def _data_lines(path: Path, header_line: int) -> list[int]:
    with open(path, encoding="utf-8") as f:
        return [
            k
            for k, line in enumerate(f, start=1)
            if k > header_line and line.strip() and not line.lstrip().startswith("#")
        ]


def _csv_error(path: Path, header: list[str], header_line: int) -> ValueError:
    """The error of the first malformed data row, found by a line-by-line scan (only after the
    fast read failed)."""
    with open(path, encoding="utf-8") as f:
        for number, line in enumerate(f, start=1):
            text = line.strip()
            if number <= header_line or not text or text.startswith("#"):
                continue
            cells = [c.strip() for c in text.split("#")[0].split(",")]
            if len(cells) != len(header):
                return ValueError(
                    f"{path}:{number}: expected {len(header)} values ({', '.join(header)}), found "
                    f"{len(cells)}"
                )
            for name, cell in zip(header, cells):
                try:
                    float(cell)
                except ValueError:
                    return ValueError(f"{path}:{number}: column {name!r}: {cell!r} is not a number")
    return ValueError(f"{path}: the data rows cannot be read as numbers")


def _group_columns(
    columns: dict[str, NDArray[np.float64]], dim: int
) -> dict[str, NDArray[np.float64]]:
    """Columns u_x, u_y -> vector u (N, d); M_xx ... -> tensor M (N, d, d); a_0 ... a_(k-1) ->
    (N, k)."""
    out: dict[str, NDArray[np.float64]] = {}
    names = list(columns)
    used: set[str] = set()
    for name in names:
        if name in used:
            continue
        base, _, tail = name.rpartition("_")
        if base:
            groups = (
                ((dim,), [f"{base}_{AXES[a]}" for a in range(dim)]),
                (
                    (dim, dim),
                    [f"{base}_{AXES[a]}{AXES[b]}" for a in range(dim) for b in range(dim)],
                ),
            )
            for shape, group in groups:
                if name == group[0] and all(g in columns for g in group) and base not in columns:
                    out[base] = np.stack([columns[g] for g in group], axis=1).reshape((-1, *shape))
                    used.update(group)
                    break
            else:
                if tail == "0" and base not in columns:
                    group = []
                    while f"{base}_{len(group)}" in columns:
                        group.append(f"{base}_{len(group)}")
                    out[base] = np.stack([columns[g] for g in group], axis=1)
                    used.update(group)
            if name in used:
                continue
        out[name] = columns[name]
        used.add(name)
    return out


def _read_npz(path: Path) -> ParticleCloud:
    try:
        archive = np.load(path, allow_pickle=False)
    except (ValueError, OSError) as exc:
        raise ValueError(f"{path}: not a readable .npz archive ({exc})") from None
    with archive:
        try:
            arrays = {name: archive[name] for name in archive.files}
        except ValueError as exc:
            raise ValueError(f"{path}: {exc} (only numeric and boolean arrays are read)") from None
    arrays = npz_names(path, arrays)
    points = npz_points(path, arrays.pop(NPZ_POINTS))
    spacing = None
    if NPZ_SPACING in arrays:
        spacing = npz_spacing(path, arrays.pop(NPZ_SPACING))
    for name, value in arrays.items():
        npz_dtype(path, name, value.dtype)
    return _build(path, points, arrays, spacing=spacing)


def npz_names(path: Path, arrays: Mapping[str, _T]) -> dict[str, _T]:
    """The entries of ``arrays`` (by the array names of the archive ``path``) under the names
    :func:`read_cloud` reads: each name of :data:`NPZ_ALIASES` renamed.

    Raises
    ------
    ValueError
        An alias and its name both given, or no :data:`NPZ_POINTS` array.
    """
    out = dict(arrays)
    for alias, name in NPZ_ALIASES.items():
        if alias in out:
            if name in out:
                raise ValueError(f"{path}: both {name!r} and {alias!r} are given; keep one")
            out[name] = out.pop(alias)
    if NPZ_POINTS not in out:
        raise ValueError(
            f"{path}: no {NPZ_POINTS!r} array (N, d); arrays found: {', '.join(arrays) or 'none'}"
        )
    return out


def npz_dtype(path: Path, name: str, dtype: np.dtype) -> None:
    """ValueError unless the array ``name`` of the archive ``path`` holds numbers or booleans
    (the only fields a cloud reads)."""
    if dtype.kind not in "biuf":
        raise ValueError(
            f"{path}: array {name!r} has dtype {dtype}; only numbers and booleans are read"
        )


def npz_points(
    path: Path, points: NDArray[Any], shape: tuple[int, ...] | None = None
) -> NDArray[np.float64]:
    """The ``points`` array of the archive ``path`` (or a block of its rows, the whole array of
    ``shape``) as float64 coordinates (N, d), d in 1..3 (a 1D archive may hold (N,)); ValueError
    otherwise."""
    points = np.asarray(points)
    shape = points.shape if shape is None else tuple(shape)
    if points.dtype.kind not in "iuf":
        raise ValueError(f"{path}: 'points' must be numeric, got dtype {points.dtype}")
    if len(shape) not in (1, 2) or (len(shape) == 2 and shape[1] not in (1, 2, 3)):
        raise ValueError(f"{path}: 'points' must have shape (N, d) with d in 1..3, got {shape}")
    points = points.astype(np.float64)
    return points[:, None] if points.ndim == 1 else points


def npz_spacing(path: Path, spacing: NDArray[Any]) -> float:
    """The ``spacing`` array of the archive ``path`` as a number; ValueError unless it is one."""
    s = np.asarray(spacing)
    if s.shape != () or s.dtype.kind not in "iuf":
        raise ValueError(
            f"{path}: 'spacing' must be a single number, got shape {s.shape}, dtype {s.dtype}"
        )
    return float(s)


def _read_vtk(path: Path, suffix: str) -> ParticleCloud:
    # meshio's own reader modules: meshio.read() prints and calls sys.exit on a malformed file.
    import meshio
    import meshio.vtk
    import meshio.vtu

    try:
        if suffix == ".vtp":
            mesh = _read_vtp(path)
        elif suffix == ".vtu":
            mesh = meshio.vtu.read(str(path))
        else:
            mesh = meshio.vtk.read(str(path))
    except (meshio.ReadError, ValueError, KeyError, IndexError) as exc:
        raise ValueError(
            f"{path}: cannot read as {suffix[1:].upper()}: {exc or 'malformed file'}"
        ) from None
    points = np.asarray(mesh.points, dtype=np.float64)
    if points.ndim != 2 or points.shape[0] == 0:
        raise ValueError(f"{path}: the file has no points")
    dim = points.shape[1]
    while dim > 1 and not points[:, dim - 1].any():
        dim -= 1
    n = points.shape[0]
    arrays: dict[str, NDArray[Any]] = {}
    for name, value in mesh.point_data.items():
        value = np.asarray(value)
        value = value.astype(value.dtype.newbyteorder("="))
        if value.ndim == 2 and value.shape[1] == 1:
            value = value[:, 0]
        if dim < 3 and value.shape == (n, 3) and not value[:, dim:].any():
            value = value[:, :dim]
        elif value.shape == (n, 9):
            block = value.reshape(n, 3, 3)
            inner = np.zeros((3, 3), dtype=bool)
            inner[:dim, :dim] = True
            value = block[:, :dim, :dim] if not block[:, ~inner].any() else block
        arrays[str(name)] = value
    spacing = None
    if "spacing" in mesh.field_data:
        s = np.asarray(mesh.field_data["spacing"], dtype=np.float64).ravel()
        if s.shape != (1,):
            raise ValueError(
                f"{path}: field data 'spacing' must be a single number, got shape {s.shape}"
            )
        spacing = float(s[0])
    return _build(path, points[:, :dim], arrays, spacing=spacing)


# meshio's VTU reader needs a Cells section with at least one cell: one vertex cell on point 0.
_ONE_VERTEX = (
    b'<Cells><DataArray type="Int64" Name="connectivity" format="ascii">0</DataArray>'
    b'<DataArray type="Int64" Name="offsets" format="ascii">1</DataArray>'
    b'<DataArray type="UInt8" Name="types" format="ascii">1</DataArray></Cells>'
)
_VTP_CELLS = re.compile(rb"<(Verts|Lines|Strips|Polys)\b[^>]*?(?:/>|>.*?</\1\s*>)", re.DOTALL)


def _read_vtp(path: Path) -> Any:
    """A VTK XML PolyData file read through meshio's VTU reader (its point data only; cells are
    dropped)."""
    import meshio
    import meshio.vtu

    raw = path.read_bytes()
    cut = raw.find(b"<AppendedData")
    head, tail = (raw, b"") if cut < 0 else (raw[:cut], raw[cut:])
    if not re.search(rb'<VTKFile[^>]*type="PolyData"', head):
        raise meshio.ReadError('not a VTK PolyData file (no <VTKFile type="PolyData">)')
    head = re.sub(rb'(<VTKFile[^>]*type=")PolyData"', rb'\1UnstructuredGrid"', head, count=1)
    head = re.sub(rb"<(/?)PolyData\b", rb"<\1UnstructuredGrid", head)
    head = _VTP_CELLS.sub(b"", head)
    head = re.sub(rb"(<Piece\b)([^>]*>)", rb'\1 NumberOfCells="1"\2' + _ONE_VERTEX, head)
    with tempfile.TemporaryDirectory() as tmp:
        target = Path(tmp) / "points.vtu"
        target.write_bytes(head + tail)
        return meshio.vtu.read(str(target))
