"""Parts built without the whole cloud are the whole cloud's rows bit for bit; the partition is
balanced and spatial; the halo holds every particle within its reach."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

import anisph
from anisph.parallel import halo as halos
from anisph.parallel.exchange import migrate
from anisph.parallel.inputs import (
    grid_part,
    jitter_part,
    lattice_part,
    read_part,
    smooth_map_part,
)
from anisph.parallel.partition import bisect
from anisph.parallel.problem import FIELD, Part

from .conftest import SIZES, needs_mpi, split

pytestmark = needs_mpi


def whole(comm, part: Part) -> dict[str, np.ndarray] | None:
    """Every rank's arrays concatenated in rank order, on rank 0."""
    parts = comm.gather(dict(part.arrays), root=0)
    if parts is None:
        return None
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def same_cloud(arrays: dict[str, np.ndarray], cloud: anisph.ParticleCloud) -> None:
    assert np.array_equal(arrays["index"], np.arange(cloud.n))
    assert np.array_equal(arrays["points"], cloud.points)
    assert np.array_equal(arrays["boundary"], cloud.boundary)
    if "volumes" in arrays:
        assert np.array_equal(arrays["volumes"], cloud.volumes)
    if cloud.normals is not None:
        assert np.array_equal(arrays["normals"], cloud.normals)
    for name, value in cloud.fields.items():
        assert np.array_equal(arrays[FIELD + name], value)


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize(("shape", "ghost"), [((7, 5), 0), ((4, 3, 5), 0), ((6, 4), 2), ((9,), 0)])
def test_lattice_jitter_and_smooth_map_parts_are_the_serial_rows(shape, ghost, size):
    comm = split(size)
    if comm is None:
        return
    part = lattice_part(
        comm, shape, lower=[0.5] * len(shape), upper=[2.0] * len(shape), ghost_layers=ghost
    )
    serial = anisph.lattice(shape, [0.5] * len(shape), [2.0] * len(shape), ghost_layers=ghost)
    assert part.n == serial.n and part.spacing == serial.spacing
    jittered = jitter_part(comm, part, 0.3, seed=7)
    mapped = smooth_map_part(comm, part, 0.1) if len(shape) > 1 and not ghost else None
    arrays = [whole(comm, p) for p in (part, jittered, mapped) if p is not None]
    if comm.Get_rank() == 0:
        same_cloud(arrays[0], serial)
        moved = anisph.jitter(serial, 0.3, seed=7)
        same_cloud(arrays[1], moved)
        assert "volumes" not in arrays[1] and jittered.volume_method == moved.volume_method
        if mapped is not None:
            same_cloud(arrays[2], anisph.smooth_map(serial, 0.1))
    comm.Free()


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("faces", ["all", ["x-", "y+"]])
def test_grid_parts_are_the_grid_cloud_rows(faces, size):
    comm = split(size)
    if comm is None:
        return
    rng = np.random.default_rng(5)
    grid = anisph.CartesianGrid(
        shape=(4, 3, 2), cell_size=(2.0, 1.0, 0.5), permeability=rng.uniform(1, 10, (24, 3))
    )
    part = grid_part(comm, grid, jitter=0.2, seed=3, faces=faces)
    arrays = whole(comm, part)
    if comm.Get_rank() == 0:
        cloud = grid.cloud(jitter=0.2, seed=3, faces=faces)
        assert part.n == cloud.n and part.spacing == cloud.spacing
        assert np.array_equal(part.scale, cloud.scale)
        same_cloud(arrays, cloud)
    comm.Free()


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_files_are_read_by_row_ranges(suffix, size, tmp_path):
    comm = split(size)
    if comm is None:
        return
    cloud = anisph.jitter(anisph.lattice((9, 7)), 0.2).replace(
        fields={"perm": np.arange(63.0), "tensor": np.tile(np.eye(2), (63, 1, 1))}
    )
    folder = comm.bcast(str(tmp_path) if comm.Get_rank() == 0 else None, root=0)
    path = f"{folder}/cloud{suffix}"
    if comm.Get_rank() == 0:
        anisph.write(cloud, path)
    comm.Barrier()
    part = read_part(path, comm)
    arrays = whole(comm, part)
    if comm.Get_rank() == 0:
        serial = anisph.read_cloud(path)
        assert part.n == serial.n
        assert part.spacing == pytest.approx(serial.spacing, rel=1e-12)
        same_cloud(arrays, serial)
    comm.Free()


NPZ_ARCHIVES = {
    "aliases": {
        "points": np.eye(3),
        "boundary": np.array([True, False, False]),
        "normals": np.eye(3) * [1.0, 0.0, 0.0],
        "volumes": np.full(3, 0.5),
    },
    "both": {"points": np.eye(3), "volume": np.ones(3), "volumes": np.ones(3)},
    "nopoints": {"coords": np.zeros((3, 2))},
    "flags": {"points": np.eye(3, dtype=bool)},
    "wide": {"points": np.zeros((3, 4))},
    "spacing": {"points": np.eye(3), "spacing": np.ones(2)},
    "text": {"points": np.eye(3), "tag": np.array(["a", "b", "c"])},
}


def _outcome(read, *args):
    """What reading gives: the cloud's arrays, or the error's type and message."""
    try:
        return read(*args)
    except ValueError as exc:
        return type(exc), str(exc)


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("name", NPZ_ARCHIVES)
def test_npz_names_and_errors_are_those_of_read_cloud(name, size, tmp_path):
    comm = split(size)
    if comm is None:
        return
    folder = comm.bcast(str(tmp_path) if comm.Get_rank() == 0 else None, root=0)
    path = f"{folder}/{name}.npz"
    if comm.Get_rank() == 0:
        np.savez(path, **NPZ_ARCHIVES[name])
    comm.Barrier()
    serial = _outcome(anisph.read_cloud, path)
    part = _outcome(read_part, path, comm)
    if name == "aliases":
        # volumes and normals are read as the cloud's volume and normal.
        assert np.array_equal(serial.volumes, np.full(3, 0.5)) and serial.volume_method == "given"
        assert np.array_equal(serial.normals[0], [1.0, 0.0, 0.0])
        arrays = whole(comm, part)
        if comm.Get_rank() == 0:
            same_cloud(arrays, serial)
    else:
        assert isinstance(serial, tuple) and part == serial, (serial, part)
    comm.Free()


@pytest.mark.parametrize("size", SIZES)
def test_bisection_balances_counts_and_cuts_between_lattice_rows(size):
    comm = split(size)
    if comm is None:
        return
    part = lattice_part(comm, (30, 20))
    owned = migrate(comm, part.arrays, bisect(part.arrays["points"], comm))
    counts = comm.allgather(len(owned["index"]))
    assert sum(counts) == 600
    # Cuts fall between lattice rows: counts differ by less than two rows.
    assert max(counts) - min(counts) <= 2 * 30
    boxes = comm.allgather(
        (owned["points"].min(axis=0), owned["points"].max(axis=0))
        if counts[comm.Get_rank()]
        else None
    )
    for a in range(size):
        for b in range(a + 1, size):
            # The parts' boxes overlap in no open set (a spatial partition).
            low = np.maximum(boxes[a][0], boxes[b][0])
            high = np.minimum(boxes[a][1], boxes[b][1])
            assert (high < low).any() or np.isclose(high, low).any()
    comm.Free()


@pytest.mark.parametrize("size", SIZES)
def test_the_halo_holds_every_particle_within_its_width(size):
    comm = split(size)
    if comm is None:
        return
    cloud = anisph.jitter(anisph.lattice((25, 20)), 0.3)
    part = Part.of_cloud(cloud, comm)
    owned = migrate(comm, part.arrays, bisect(part.arrays["points"], comm))
    width = 3.0 * cloud.spacing
    halo = halos.build(comm, owned["points"], np.full(2, width))
    ghosts = halo.ghosts(comm, owned)
    have = set(owned["index"].tolist()) | set(ghosts["index"].tolist())
    need = set()
    for found in cKDTree(cloud.points).query_ball_point(owned["points"], width):
        need.update(found)
    assert need <= have
    assert np.array_equal(cloud.points[ghosts["index"]], ghosts["points"])
    assert not set(ghosts["index"].tolist()) & set(owned["index"].tolist())
    comm.Free()
