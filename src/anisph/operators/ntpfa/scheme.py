"""The ntpfa scheme (theory §14): its options, its contract (:class:`NTPFA`) and the nonlinear
form the driver iterates (the package docstring states the method).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...core.progress import Reporter
from ...core.sph import Geometry
from ...core.tensors import TensorField
from ..base import Assembly, Capabilities, Part, Reach, Scheme, check_choice
from ..frame import Frame
from ..positive import BoxBoundary
from ..voronoi.cells import lattice_cells
from ..voronoi.patches import boundary_areas
from ..voronoi.scheme import REACH
from ..voronoi.tessellation import tessellate
from .faces import FaceGeometry, from_grid, from_tessellation
from .fluxes import FaceFluxes, OneSided, Share, assembly, one_sided

STARTS = ("two-point", "average")
"""The warm starts: every face's two-point flux (voronoi's, monotone), or the linear average of
the one-sided fluxes (consistent)."""

DEFAULT_TOL = 1e-10
"""The Picard iteration's relative nonlinear residual."""

DEFAULT_MAXITER = 300
"""Picard iterations at most."""

DEFAULT_DEPTH = 5
"""Anderson acceleration's depth (previous iterates mixed)."""

COUNTS = tuple(
    ("ntpfa", key)
    for key in (
        "faces",
        "boundary_faces",
        "sides",
        "no_cone",
        "neighbour_cones",
        "nonlinear",
        "mixed_signs",
        "one_sided",
        "two_point",
    )
)
"""The diagnostics that count faces and sides: on a part of a distributed cloud each counts those
of the part's owned rows (a face: its particle with the smaller number), summed over the parts."""


@dataclass(frozen=True)
class NTPFAOptions:
    """The options of ntpfa.

    Attributes
    ----------
    start : the warm start, one of :data:`STARTS` (default "two-point")
    picard_tol : relative nonlinear residual ||D (A(p) p - b(p))|| / ||D b(p)|| (rows scaled by
        their largest entries) the Picard iteration must reach (default :data:`DEFAULT_TOL`)
    picard_maxiter : Picard iterations at most (default :data:`DEFAULT_MAXITER`)
    anderson : Anderson acceleration's depth, 0 for plain Picard (default :data:`DEFAULT_DEPTH`)
    frame : the box and kind of cells of the whole cloud and the part's particles when the
        geometry holds a part of it (set by :meth:`NTPFA.for_part`; None: this cloud's own)
    """

    start: str = "two-point"
    picard_tol: float = DEFAULT_TOL
    picard_maxiter: int = DEFAULT_MAXITER
    anderson: int = DEFAULT_DEPTH
    frame: Frame | None = None

    def __post_init__(self) -> None:
        check_choice("start", self.start, STARTS)
        tol = self.picard_tol
        if not isinstance(tol, (int, float)) or isinstance(tol, bool) or not 0 < tol < 1:
            raise ValueError(f"picard_tol must be a number in (0, 1), got {tol!r}")
        for name in ("picard_maxiter", "anderson"):
            value = getattr(self, name)
            low = 1 if name == "picard_maxiter" else 0
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < low:
                raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
        if self.frame is not None and not isinstance(self.frame, Frame):
            raise TypeError(f"frame must be a Frame, got {type(self.frame).__name__}")


@dataclass(frozen=True, eq=False)
class Form:
    """ntpfa's operator as a function of the pressure
    (:class:`~anisph.operators.base.NonlinearForm`); ``data``: whether its assemblies carry
    data terms (a boundary was given)."""

    fluxes: FaceFluxes
    report: dict[str, Any]
    boundary_area: NDArray[np.float64] | None
    data: bool
    tol: float
    maxiter: int
    depth: int

    def at(self, pressure: NDArray[np.float64]) -> Assembly:
        phi, e, counts = self.fluxes.fluxes(pressure)
        built = assembly(self.fluxes, phi, e, {"ntpfa": {**self.report, **counts}}, False)
        built.boundary_area = self.boundary_area
        if not self.data:
            built.boundary_rhs = None
        return built


class NTPFA(Scheme):
    """Nonlinear two-point fluxes on the particles' cells (package docstring); options
    :class:`NTPFAOptions`.

    The cells are the Voronoi cells of the particles in r, clipped to the box
    (:mod:`anisph.operators.voronoi.tessellation` with S = I: on a lattice the boxes between its
    mid-planes, so that an interface between lattice planes lies on faces), or the grid's own
    (``cloud.cells``). Not voronoi's metric frame: ntpfa is consistent without M-orthogonal
    faces, and on FVCA5 test 5 the metric's long cells left hundreds of sides without a cone.
    The assembly is the warm start's operator with the nonlinear form that the driver iterates;
    its volumes are the cells', its particle flux the fit of the face fluxes.

    Diagnostics ``ntpfa``: the numbers of faces, boundary faces and sides, sides without a cone
    of averaging points (``no_cone``), those decomposed on the neighbours' particles instead
    (``neighbour_cones``), and at each iterate the faces combined nonlinearly
    (``nonlinear``), with residuals of both signs (``mixed_signs``), taking one side's flux
    (``one_sided``) or the two-point flux (``two_point``).
    """

    name = "ntpfa"
    Options = NTPFAOptions
    capabilities = Capabilities(
        default_flux="pairs",
        default_neumann_rows="conservative",
        boundary_points=True,
        own_pair_flux=True,
        kernel_pairs=False,
        nonlinear=True,
        counts=COUNTS,
    )

    def assemble(
        self,
        geometry: Geometry,
        mobility: TensorField,
        options: NTPFAOptions,
        *,
        boundary: BoxBoundary | None = None,
        progress: Reporter | None = None,
        matrix_only: bool = False,
    ) -> Assembly:
        cloud = geometry.cloud
        if cloud.cells is not None:
            geo = from_grid(cloud, mobility)
            cells = cloud.cells
            on_face = np.einsum("fa,fa->f", cells.db, cells.db) == 0
            magnitude = np.linalg.norm(cells.area, axis=1)
            area = np.bincount(cells.b[on_face], weights=magnitude[on_face], minlength=cloud.n)
        else:
            tess = tessellate(
                geometry,
                mobility,
                options.frame,
                boundary,
                self.name,
                progress,
                in_metric=False,
            )
            geo = from_tessellation(tess, cloud.spacing)
            patches = tess.cells.patches
            area = boundary_areas(
                np.concatenate([geo.a, patches.owner]),
                np.concatenate([geo.b, patches.target]),
                np.concatenate([geo.area, patches.area]),
                np.concatenate([geo.normal, patches.normal]),
                len(geo.a),
                tess.metric,
                cloud,
            )
        sides = one_sided(geo)
        fluxes = FaceFluxes(geo, sides, _share(geo, sides, options.frame))
        report = _report(geo, fluxes)
        if progress is not None:
            progress(
                f"ntpfa: {report['faces']} faces, {report['no_cone']} sides without a cone of "
                f"averaging points ({report['neighbour_cones']} on the neighbours instead)"
            )
        form = Form(
            fluxes,
            report,
            area,
            boundary is not None,
            options.picard_tol,
            options.picard_maxiter,
            options.anderson,
        )
        if options.start == "two-point":
            phi, e = fluxes.two_point()
            counts = {"start": "two-point"}
        else:
            phi, e, counts = fluxes.fluxes(None)
            counts = {"start": "average", **counts}
        built = assembly(fluxes, phi, e, {"ntpfa": {**report, **counts}}, matrix_only)
        built.boundary_area = area
        if boundary is None:
            # No boundary, no data terms: every patch is a two-point flux to a boundary particle.
            built.boundary_rhs = None
        built.nonlinear = form
        return built

    def reach(self, options: NTPFAOptions, reach: Reach) -> float:
        """voronoi's cells and one more ring, in r: a face's flux combines the one-sided fluxes
        of both its cells, whose cones read the averaging points (and, as the fallback, the
        particles) of their own neighbours, so that row I reads the cells of I's neighbours and
        the points that decide them. Twice voronoi's :data:`~anisph.operators.voronoi.REACH`
        dx (its bound on the points that decide a cell, for a neighbour's), without its
        anisotropy factor: the cells are built in r, S = I. A margin: 4 dx gave the whole
        cloud's rows on 0.2-0.3 jittered lattices in 2D and 3D."""
        return max(2.0 * REACH, reach.pairs)

    def for_part(self, options: NTPFAOptions, part: Part) -> NTPFAOptions:
        """The whole cloud's box and kind of cells (in r: S = I), so that a part's owned cells
        are the whole cloud's; the part's particle numbers and owned rows, which its
        diagnostics count (:data:`COUNTS`); the parts' reduction, for the round-off threshold
        of the residual parts, the whole cloud's at each pressure."""
        metric = np.eye(part.points.shape[1])
        lower, upper = part.box
        lattice = bool(part.reduce(lattice_cells(part.points, metric, lower, upper), "and"))
        frame = Frame(
            metric=metric,
            anisotropy=1.0,
            lower=lower,
            upper=upper,
            lattice=lattice,
            ids=np.asarray(part.ids, dtype=np.int64),
            owned=part.owned,
            reduce=part.reduce,
        )
        return dataclasses.replace(options, frame=frame)


def _share(geo: FaceGeometry, sides: OneSided, frame: Frame | None) -> Share | None:
    """A part's share of the faces (:class:`~anisph.operators.ntpfa.fluxes.Share`) from the
    whole cloud's frame; None on a whole cloud."""
    if frame is None or frame.owned is None or frame.ids is None or frame.reduce is None:
        return None
    ids, owned, reduce = frame.ids, frame.owned, frame.reduce
    first = np.where(ids[geo.a] < ids[geo.b], geo.a, geo.b)
    return Share(
        faces=np.concatenate([owned[first], owned[geo.owner]]),
        sides=owned[sides.cell],
        maximum=lambda value: float(reduce(value, "max")),
    )


def _report(geo: FaceGeometry, fluxes: FaceFluxes) -> dict[str, Any]:
    """The counts of faces and sides (a part's: those of its owned rows)."""
    sides, share = fluxes.sides, fluxes.share
    n_faces = len(geo.a)
    faces = np.ones(n_faces + len(geo.owner), dtype=bool) if share is None else share.faces
    mine = np.ones(len(sides.cell), dtype=bool) if share is None else share.sides
    return {
        "faces": int(faces[:n_faces].sum()),
        "boundary_faces": int(faces[n_faces:].sum()),
        "sides": int(mine.sum()),
        "no_cone": int((~sides.ok & mine).sum()),
        "neighbour_cones": int((sides.neighbour & mine).sum()),
    }


SCHEME = NTPFA()
