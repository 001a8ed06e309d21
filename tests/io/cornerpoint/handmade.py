"""Corner-point records built by hand for the transmissibility, well and TPFA tests: boxes of
parallelepiped cells (Cartesian or with inclined pillars) and their single-cell wells, made
with numpy and nothing of the geometry modules, so that the tests do not rely on them."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from anisph.io.cornerpoint.grid import Connections, CornerPointGrid, Well

# Corners of the minus and plus face of each direction, Eclipse's corner order.
FACES = (((0, 2, 4, 6), (1, 3, 5, 7)), ((0, 1, 4, 5), (2, 3, 6, 7)), ((0, 1, 2, 3), (4, 5, 6, 7)))


def box_corners(shape, size, shear=0.0):
    """(n, 8, 3) corners of a box of nx x ny x nz cells of size (dx, dy, dz), i fastest; with
    ``shear`` the pillars lean: x = i dx + shear z."""
    nx, ny, nz = shape
    dx, dy, dz = size
    i, j, k = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    i, j, k = (v.ravel(order="F") for v in (i, j, k))
    corners = np.empty((i.size, 8, 3))
    for c in range(8):
        di, dj, dk = c & 1, (c >> 1) & 1, c >> 2
        z = (k + dk) * dz
        corners[:, c] = np.stack([(i + di) * dx + shear * z, (j + dj) * dy, z], axis=1)
    return corners


def quad_area(p):
    """Area vector of the bilinear quadrilaterals p (m, 4, 3), corners in the order (0, 0),
    (1, 0), (0, 1), (1, 1): half the cross product of the diagonals."""
    return 0.5 * np.cross(p[:, 3] - p[:, 0], p[:, 2] - p[:, 1])


def make_well(name, kind, cells, ijk, direction="Z", diameter=1.0, cf=np.nan, kh=np.nan, skin=0.0):
    m = len(cells)

    def column(v):
        return np.broadcast_to(np.asarray(v, dtype=np.float64), (m,)).copy()

    ijk = np.asarray(ijk, dtype=np.int64).reshape(m, 3)
    return Well(
        name=name,
        kind=kind,
        head=(int(ijk[0, 0]), int(ijk[0, 1])),
        reference_depth=None,
        cells=np.asarray(cells, dtype=np.int64),
        ijk=ijk,
        cf=column(cf),
        kh=column(kh),
        diameter=column(diameter),
        skin=column(skin),
        direction=np.array([direction] * m if isinstance(direction, str) else direction),
    )


def box_record(
    shape,
    size,
    permeability,
    shear=0.0,
    ntg=None,
    wells: Sequence[tuple] = (),
    multiplier=None,
    units="FIELD",
):
    """A CornerPointGrid of :func:`box_corners` with every cell active.

    ``permeability``: (n, 3) or a scalar; ``wells``: (name, kind, [(i, j, k), ...] 1-based[,
    dict of make_well keywords]) tuples; ``multiplier``: (F,) or None."""
    nx, ny, nz = shape
    n = nx * ny * nz
    corners = box_corners(shape, size, shear)
    perm = np.broadcast_to(np.asarray(permeability, dtype=np.float64), (n, 3)).copy()
    index = np.arange(n).reshape((nx, ny, nz), order="F")
    a_, b_, d_, area_, centre_ = [], [], [], [], []
    for axis in range(3):
        lo = [slice(None)] * 3
        hi = [slice(None)] * 3
        lo[axis] = slice(0, -1)
        hi[axis] = slice(1, None)
        a = index[tuple(lo)].ravel(order="F")
        b = index[tuple(hi)].ravel(order="F")
        face = corners[a][:, FACES[axis][1]]
        area = quad_area(face)
        towards = corners[b].mean(axis=1) - corners[a].mean(axis=1)
        area *= np.sign(np.einsum("ij,ij->i", area, towards))[:, None]
        a_.append(a)
        b_.append(b)
        d_.append(np.full(a.size, axis, dtype=np.int8))
        area_.append(area)
        centre_.append(face.mean(axis=1))
    f = sum(a.size for a in a_)
    centre = np.concatenate(centre_)
    connections = Connections(
        a=np.concatenate(a_),
        b=np.concatenate(b_),
        direction=np.concatenate(d_),
        area=np.concatenate(area_),
        centre_a=centre,
        centre_b=centre.copy(),
        multiplier=np.ones(f) if multiplier is None else np.asarray(multiplier, dtype=float),
        nnc=np.zeros(f, dtype=bool),
    )
    axes = np.empty((n, 3, 3))
    for axis, (minus, plus) in enumerate(FACES):
        v = corners[:, plus].mean(axis=1) - corners[:, minus].mean(axis=1)
        axes[:, axis] = v / np.linalg.norm(v, axis=1)[:, None]
    records = {}
    for spec in wells:
        name, kind, ijk = spec[:3]
        options = spec[3] if len(spec) > 3 else {}
        ijk = np.asarray(ijk, dtype=np.int64).reshape(-1, 3)
        cells = index[ijk[:, 0] - 1, ijk[:, 1] - 1, ijk[:, 2] - 1]
        records[name] = make_well(name, kind, cells, ijk, **options)
    return CornerPointGrid(
        shape=(nx, ny, nz),
        active=np.ones(n, dtype=bool),
        corners=corners,
        centres=corners.mean(axis=1),
        volumes=np.full(n, float(np.prod(size))),
        axes=axes,
        permeability=perm,
        porosity=np.ones(n),
        ntg=np.ones(n) if ntg is None else np.broadcast_to(np.asarray(ntg, float), (n,)).copy(),
        connections=connections,
        wells=records,
        units=units,
        name="box",
    )
