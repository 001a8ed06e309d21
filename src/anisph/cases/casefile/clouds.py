"""The [cloud] table: a generated lattice, a point file, an FVCA5 mesh or a reservoir grid."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from ...core.cloud import ParticleCloud, jitter, lattice, smooth_map
from ...io.fvca5 import BOUNDARY_VOLUMES, read_fvca5
from ...io.grids import SIDES, CartesianGrid
from ...io.points import read_cloud
from ...io.reservoir import read_grid
from ...system.options import Discretisation
from .schema import CLOUD_SOURCES, Reader, describe

GENERATORS = ("lattice", "jitter", "smooth_map")
"""The values of [cloud] generator: :func:`anisph.lattice`, :func:`anisph.jitter` and
:func:`anisph.smooth_map` of a lattice."""


def cloud_from_table(
    r: Reader, table: Mapping[str, Any], disc: Discretisation
) -> tuple[ParticleCloud, str, CartesianGrid | None]:
    """The cloud of the [cloud] table, a one-line description of where it came from, and the grid
    of a ``grid`` source (after ``select``; None for the other sources).

    Exactly one source key (generator, file, fvca5, grid) and only that source's keys
    (:data:`~anisph.cases.casefile.schema.CLOUD_SOURCES`); ``volumes = "shepard"`` recomputes the
    volumes with ``disc``'s eta and kernel.
    """
    where = "[cloud]"
    given = [k for k in CLOUD_SOURCES if k in table]
    if len(given) != 1:
        raise r.error(
            where,
            f"needs exactly one of generator, file, fvca5, grid; got {', '.join(given) or 'none'}",
        )
    source = given[0]
    allowed = CLOUD_SOURCES[source]
    for key in table:
        if key not in allowed:
            raise r.error(
                where,
                f"key {key!r} does not apply to a cloud from {source!r}; its keys: "
                f"{', '.join(allowed)}",
            )
    grid = None
    if source == "generator":
        cloud, text = _generate(r, table)
    elif source == "grid":
        cloud, text, grid = grid_cloud(r, table)
    else:
        value = r.string(table, source, where)
        assert value is not None
        volumes_choice = r.string(table, "boundary_volumes", where, BOUNDARY_VOLUMES)
        try:
            if source == "fvca5":
                target = (
                    value if not (r.path.parent / value).is_file() else str(r.path.parent / value)
                )
                cloud = read_fvca5(target, boundary_volumes=volumes_choice or "shepard")
            else:
                target = str(r.path.parent / value)
                if target.lower().endswith(".typ1"):
                    cloud = read_fvca5(target, boundary_volumes=volumes_choice or "shepard")
                elif volumes_choice is not None:
                    raise r.error(f"{where} boundary_volumes", "applies to .typ1 meshes only")
                else:
                    cloud = read_cloud(target)
        except (ValueError, TypeError, FileNotFoundError) as exc:
            raise type(exc)(f"{r.path}: {where} {source}: {exc}") from None
        text = f"{source} {value}"
    volumes = r.string(table, "volumes", where, ("given", "shepard"))
    if volumes == "shepard":
        eta = disc.volume_eta
        cloud = cloud.with_shepard_volumes(eta, disc.kernel)
        text += f", Shepard volumes (eta={eta}, {disc.kernel_name})"
    return cloud, text, grid


def grid_cloud(
    r: Reader,
    table: Mapping[str, Any],
    make: Callable[..., Any] = CartesianGrid.cloud,
) -> tuple[Any, str, CartesianGrid]:
    """[cloud] grid = "path": read_grid (shape, cell_size), select, then the grid's cloud (jitter,
    seed, faces) from ``make(grid, jitter=, seed=, faces=)``.

    ``make`` is :meth:`~anisph.io.grids.CartesianGrid.cloud`, or a rank's part of it
    (:mod:`anisph.parallel.casefile`). Returns (what ``make`` built, a one-line description, the
    selected grid).
    """
    where = "[cloud]"
    value = r.string(table, "grid", where)
    assert value is not None
    shape = r.numbers(table, "shape", where, length=3, integer=True)
    cell_size = r.numbers(table, "cell_size", where, length=3)
    try:
        grid = read_grid(r.path.parent / value, shape=shape, cell_size=cell_size)
    except (ValueError, TypeError) as exc:
        raise type(exc)(f"{r.path}: {where} grid: {exc}") from None
    if not isinstance(grid, CartesianGrid):
        raise r.error(
            f"{where} grid",
            f"{value} is a corner-point (or non-uniform, faulted, partly inactive) deck: solve it "
            f'as [case] name = "deck", path = "{value}" (its cells, wells and their pressures)',
        )
    text = f"grid {value}"
    if "select" in table:
        picks = _select(r, table["select"])
        try:
            grid = grid.select(**picks)
        except (ValueError, TypeError) as exc:
            raise r.error(f"{where} select", str(exc).removeprefix("select: "), type(exc)) from None
        text += " select " + ", ".join(
            f"{key}={v if isinstance(v, int) else f'{v[0]}..{v[1]}'}" for key, v in picks.items()
        )
    jitter_amplitude = r.number(table, "jitter", where)
    seed = r.integer(table, "seed", where)
    faces = table.get("faces", "all")
    if not (
        isinstance(faces, str)
        or (isinstance(faces, list) and all(isinstance(f, str) for f in faces))
    ):
        raise r.error(
            f"{where} faces",
            f'must be "all", "none" or a list of side names ({", ".join(SIDES)}), got '
            f"{describe(faces)}",
            TypeError,
        )
    try:
        cloud = make(
            grid,
            jitter=0.0 if jitter_amplitude is None else jitter_amplitude,
            seed=0 if seed is None else seed,
            faces=faces,
        )
    except ValueError as exc:
        message = str(exc)
        key = next((k for k in ("jitter", "faces") if message.startswith(k)), "grid")
        raise r.error(f"{where} {key}", message.removeprefix("faces: ")) from None
    text += f": {' x '.join(map(str, grid.shape))} cells"
    if jitter_amplitude:
        text += f", jitter {jitter_amplitude} (seed {0 if seed is None else seed})"
    if faces != "all":
        text += f", faces {faces if isinstance(faces, str) else ' '.join(faces)}"
    return cloud, text, grid


def _select(r: Reader, spec: Any) -> dict[str, int | tuple[int, int]]:
    where = "[cloud] select"
    if not isinstance(spec, dict):
        raise r.error(
            where,
            f"must be a table {{ i = ..., j = ..., k = ... }} (1-based cell numbers), got "
            f"{describe(spec)}",
            TypeError,
        )
    r.keys(spec, ("i", "j", "k"), where)
    picks: dict[str, int | tuple[int, int]] = {}
    for key, pick in spec.items():
        if isinstance(pick, int) and not isinstance(pick, bool):
            picks[key] = pick
            continue
        pair = (
            r.numbers(spec, key, where, length=2, integer=True) if isinstance(pick, list) else None
        )
        if pair is None:
            raise r.error(
                f"{where} {key}",
                f"must be a cell number or a [first, last] pair (1-based, inclusive), got "
                f"{describe(pick)}",
                TypeError,
            )
        picks[key] = (pair[0], pair[1])
    return picks


@dataclass(frozen=True)
class GeneratorSpec:
    """A checked [cloud] generator table: the generator, its lattice and its distortion."""

    generator: str
    shape: tuple[int, ...]
    lower: list[float] | None
    upper: list[float] | None
    ghost_layers: int
    amplitude: float | None
    seed: int

    def text(self) -> str:
        """The generated cloud as the case file's description names it."""
        ghost = f", ghost_layers={self.ghost_layers}" if self.ghost_layers else ""
        base = f"lattice({self.shape}{ghost})"
        if self.generator == "jitter":
            return f"jitter({base}, amplitude={self.amplitude}, seed={self.seed})"
        if self.generator == "smooth_map":
            return f"smooth_map({base}, amplitude={self.amplitude})"
        return base


def generator_spec(r: Reader, table: Mapping[str, Any]) -> GeneratorSpec:
    """The [cloud] generator table checked (its keys, their types, which generator takes
    amplitude and seed), for the serial reader and a rank's (:mod:`anisph.parallel.casefile`)."""
    where = "[cloud]"
    generator = r.string(table, "generator", where, GENERATORS)
    shape = r.numbers(table, "shape", where, integer=True)
    if shape is None:
        raise r.error(
            where, f"generator {generator!r} needs shape = [n_x, ...] (particles per axis)"
        )
    d = len(shape)
    lower = r.numbers(table, "lower", where, length=d)
    upper = r.numbers(table, "upper", where, length=d)
    ghost = r.integer(table, "ghost_layers", where, minimum=0) or 0
    amplitude = r.number(table, "amplitude", where)
    seed = r.integer(table, "seed", where)
    if generator == "lattice" and amplitude is not None:
        raise r.error(f"{where} amplitude", "applies to the jitter and smooth_map generators only")
    if generator != "jitter" and seed is not None:
        raise r.error(f"{where} seed", "applies to the jitter generator only")
    if generator != "lattice" and amplitude is None:
        raise r.error(where, f"generator {generator!r} needs amplitude")
    return GeneratorSpec(
        generator=generator,
        shape=tuple(shape),
        lower=lower,
        upper=upper,
        ghost_layers=ghost,
        amplitude=amplitude,
        seed=0 if seed is None else seed,
    )


def _generate(r: Reader, table: Mapping[str, Any]) -> tuple[ParticleCloud, str]:
    spec = generator_spec(r, table)
    try:
        cloud = lattice(
            spec.shape, lower=spec.lower, upper=spec.upper, ghost_layers=spec.ghost_layers
        )
        if spec.generator == "jitter":
            cloud = jitter(cloud, spec.amplitude, seed=spec.seed)
        elif spec.generator == "smooth_map":
            cloud = smooth_map(cloud, spec.amplitude)
    except (ValueError, TypeError) as exc:
        raise type(exc)(f"{r.path}: [cloud]: {exc}") from None
    return cloud, spec.text()
