"""Two-point fluxes on the Voronoi cells of the cloud in the metric of M: conservative, monotone,
exact for series flow across jumps (theory §12).

In the frame y = S r, S = Mbar^(-1/2) (det S = 1) with Mbar the log-Euclidean mean of M over the
particles, -div(M grad p) = g reads -div_y(M~ grad_y p) = g with M~ = S M S. The Voronoi cells of
the particles in y, clipped to the domain's box, are an admissible finite-volume mesh: the face
between I and J (area A_IJ, from the Delaunay triangulation's dual; on a tensor-grid cloud the
boxes between the grid lines' mid-points, without triangulation) is orthogonal to y_J - y_I. The
flux through it is

    F_IJ = T_IJ (p_I - p_J),   T_IJ = A_IJ k_IJ / |y_J - y_I|,
    k_IJ = |y_J - y_I| / int_I^J ds / (e^T M~(s) e)      (series mean, e = unit y_J - y_I)

and the operator is (L p)_I = sum_J T_IJ (p_J - p_I) / V_I with V_I the volume of I's clipped
cell (``info["volumes"]``, which :func:`anisph.solve` uses for the boundary fluxes and the
conservative Neumann rows). T_IJ = T_JI >= 0: antisymmetric fluxes (conservative to round-off) and
-L with Dirichlet rows an M-matrix for any medium. The series mean is the exact transmissibility
of flow across layers: integrated along the segment when the mobility is a function of position
(``samples`` intervals, a jump located by bisection), the harmonic mean 2 k_I k_J / (k_I + k_J) of
the two particles' directional mobilities (a jump assumed midway) when it is given per particle.
Where a cell reaches the box face between boundary particles (in y the boundary particles of a
face are sparse along it at strong anisotropy), that patch of face carries a boundary point: on a
Dirichlet part of the face a two-point flux T (p_I - p_D(r_f)) to the foot r_f of the particle
on the face (along the face's normal in y), on a flux part the prescribed flux q A, q the face's
Neumann data fitted along it (``boundary=``, as :mod:`anisph.operators.mfdm`). The particle flux
(``info["pair_flux"]``) is the least-squares fit of the face fluxes, one-sided next to jumps.

Consistency: the cell faces are orthogonal to the pair in the frame where M~ = Mbar~ is isotropic,
so the scheme is exact for linear p, and second order in p, wherever M is a scalar multiple of Mbar
(constant tensors of any anisotropy, isotropic media of any contrast, layered media), and on
lattice clouds for tensors diagonal in the lattice axes (cell-centre clouds of reservoir grids: it
is then TPFA). Where the anisotropy of M varies in direction or ratio, the faces are not
M-orthogonal and the flux carries an O(1) error in the non-orthogonal part (the inconsistency of
TPFA on non-K-orthogonal grids); ``info["voronoi"]["anisotropy_defect"]`` measures it. A jump that
cuts a cell obliquely (a jittered cloud across layers) leaves the series transmissibilities first
order; where the mobility is a function of position, the jump fit (``jump_fit=True``,
:mod:`anisph.operators.jump_fit`, theory §12.5) changes the transmissibilities next to the located
jumps, keeping T_IJ = T_JI >= 0, so that the rows are exact for pressures linear on each side of a
planar jump.

Domains: the clipping mirrors the particles across the faces of the cloud's bounding box (as far
from each face as its cells reach: every particle at strong anisotropy), so the boundary particles
must lie on that box (ValueError otherwise), in 2D or 3D.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.spatial import Delaunay, cKDTree

from ..core.assembly import listed_gradient_matrix
from ..core.hashing import GOLDEN_GAMMA, splitmix64
from ..core.progress import Reporter
from ..core.sph import Geometry
from ..core.tensors import TensorField
from .base import Assembly, Capabilities, Part, Reach, Scheme, check_bool
from .frame import (
    BOX_TOLERANCE,
    Frame,
    anisotropy_defect,
    anisotropy_of,
    box_faces,
    metric_anisotropy,
    metric_of,
    metric_transform,
)
from .jump_fit import fit as fit_jumps
from .jump_fit import gathered_solver
from .positive import DIRICHLET, FLUX, BoxBoundary

DEFAULT_SAMPLES = 8
"""Intervals of the series integral along a pair when the mobility is a function of position."""

JUMP = 0.1
"""An interval whose ends' directional mobilities differ by more than this fraction holds a jump:
it is split where the jump lies (bisection) instead of integrated by the trapezoid rule."""

BISECTIONS = 30
"""Bisection steps that locate a jump inside an interval (to 2^-30 of its length)."""

PATCH_TOLERANCE = 1e-6
"""A face centroid within this fraction of the box's extent of a box face lies on it (the 3D
joggle moves centroids by about 1e-7 spacings)."""

FLAT = 1e-12
"""Simplices whose volume is below this fraction of spacing^d are dropped as flat."""

NEAR_PLANE = 1e-6
"""A particle this close to a box face (in spacings) has no image across it: the image would
nearly coincide with it."""

MIRROR_LAYERS = 2.5
"""Particles within this many (stretched) spacings of a box face are mirrored across it."""

JOGGLE = 1e-7
"""Relative random offset (units of the stretched spacing) that breaks the co-sphericity of 3D
lattices before the triangulation: Qhull's time on an exact cubic lattice grows tens of times."""

LATTICE_TOLERANCE = 1e-9
"""Coordinates equal to this fraction of the box's extent lie on one grid line (the lattice
test)."""

AREA_FLOOR = 1e-12
"""Faces smaller than this fraction of the mean face are dropped (round-off of co-spherical
points, and the joggle's slivers)."""

ONE_SIDED = 1e-3
"""Weight, in the flux fit of a particle, of the faces whose path leaves its material."""

_CHUNK = 1 << 20


REACH = 2.0 * MIRROR_LAYERS
"""Ghost layer of voronoi in units of sqrt(cond(Mbar)) dx: twice the layer its clipping mirrors,
in spacings."""


@dataclass(frozen=True)
class VoronoiOptions:
    """The options of voronoi.

    Attributes
    ----------
    samples : intervals of the series integral along a pair (a mobility that is a function;
        default DEFAULT_SAMPLES)
    jump_fit : where the mobility is a function of position and a pair's series integral located
        a jump, fit the transmissibilities near the jumps so that the rows are exact for
        pressures linear on each side of a planar jump (:mod:`anisph.operators.jump_fit`; the
        numbers in the diagnostics' ``voronoi.jump_fit``). False: the series transmissibilities
        (first order where a jump cuts a cell obliquely).
    frame : the metric and box of the whole cloud when the geometry holds a part of it
        (:class:`~anisph.operators.frame.Frame`, set by :meth:`Voronoi.for_part`; None: this
        cloud's own)
    """

    samples: int = DEFAULT_SAMPLES
    jump_fit: bool = True
    frame: Frame | None = None

    def __post_init__(self) -> None:
        samples = self.samples
        if not isinstance(samples, (int, np.integer)) or isinstance(samples, bool) or samples < 1:
            raise ValueError(f"samples must be a positive integer, got {samples!r}")
        check_bool("jump_fit", self.jump_fit)
        if self.frame is not None and not isinstance(self.frame, Frame):
            raise TypeError(f"frame must be a Frame, got {type(self.frame).__name__}")


class Voronoi(Scheme):
    """Voronoi two-point operator: (L p)_I = sum_J T_IJ (p_J - p_I) / V~_I,
    T_IJ = A_IJ k_IJ / |y_IJ| (module docstring); options :class:`VoronoiOptions`.

    Only the geometry's cloud is used (the pairs are the cells' neighbours, not the kernel's). A
    mobility that is a function of position gives the series mean along each pair;
    per-particle values the harmonic mean of the two ends. The :class:`Assembly` carries the
    cells' volumes, each boundary particle's area on the box, the particle-flux operator (the
    least-squares fit of the face fluxes, one-sided next to jumps; away from jumps, ``smooth``,
    -M <grad p> with the quadratic fit takes over on scattered cells) and, with ``boundary``,
    the data terms of the box patches.

    ``boundary`` (the conditions on the box faces, :func:`anisph.system.box.box_boundary`): a
    box patch of the cell of particle I (off that face) takes the condition of the nearest
    boundary particle on the same face: DIRICHLET, the flux T (p_I - p_D(r_f)) to the foot
    y_f = y_I + delta n (delta the height of I above the face in y, n its outward unit normal
    in y, r_f = S^-1 y_f; the nearest point of the face where a non-diagonal S puts it off the
    face next to an edge): -T / V_I on the diagonal and T p_D(r_f) / V_I in ``boundary_rhs``;
    FLUX, the prescribed outflow q A (q the face's Neumann data fitted linearly along it at the
    patch's centroid, A = |S n| A~ the patch's area in r): -q A / V_I in ``boundary_rhs``.
    Either way the patch's outflow is reported at that boundary particle (its row's data term in
    ``boundary_rhs``, and for DIRICHLET the column T / V_B at I in its row), so the outflows of
    :attr:`anisph.Solution.outflow` still sum to the sources. Without ``boundary``, and on parts
    of the faces known by values only (condition 0), a patch is a two-point flux to the nearest
    boundary particle, whose value or balance then applies (first order: the particle lies off
    the patch along the face).

    Diagnostics ``voronoi``: the metric S, the numbers of faces, box patches and mirror images,
    ``cells`` ("lattice" or "delaunay"), the smallest face area relative to the mean (negative
    dual areas are round-off, dropped), the ratio of the cells' volumes to the cloud's (min,
    max), the anisotropy defect max_I (cond(S M_I S) - 1), whether the series means were
    integrated or harmonic, and the jump fit's numbers.
    """

    name = "voronoi"
    Options = VoronoiOptions
    # Pair fluxes from the face fluxes, not -M <grad p> fitted across jumps; the Neumann rows
    # the half-cell's flux balance.
    capabilities = Capabilities(
        default_flux="pairs",
        default_neumann_rows="conservative",
        boundary_points=True,
        own_pair_flux=True,
        kernel_pairs=False,
        symmetric_with_volumes=True,
    )

    def assemble(
        self,
        geometry: Geometry,
        mobility: TensorField,
        options: VoronoiOptions,
        *,
        boundary: BoxBoundary | None = None,
        progress: Reporter | None = None,
    ) -> Assembly:
        return _cells(geometry, mobility, options, boundary, progress)

    def reach(self, options: VoronoiOptions, reach: Reach) -> float:
        """The points that decide a cell: empty circles of the triangulation span a few spacings
        in the frame of the metric, :data:`REACH` sqrt(cond(Mbar)) dx in r (the cells of a
        strongly anisotropic medium are long), plus 2h when the flux blends in the kernel's
        fit."""
        width = REACH * math.sqrt(reach.anisotropy)
        return max(width + (reach.pairs if reach.flux == "pairs" else 0.0), reach.pairs)

    def for_part(self, options: VoronoiOptions, part: Part) -> VoronoiOptions:
        """The whole cloud's frame (metric, anisotropy, box; whether its cells are a lattice's:
        then so is every part's, the parts overlapping by the halo), the part's particle numbers
        and owned rows, and the jump fit solved on the gathered pieces of every part."""
        metric = metric_of(part.log_mean)
        lower, upper = part.box
        lattice = bool(part.reduce(lattice_cells(part.points, metric, lower, upper), "and"))
        frame = Frame(
            metric=metric,
            anisotropy=anisotropy_of(part.log_mean),
            lower=lower,
            upper=upper,
            lattice=lattice,
            ids=np.asarray(part.ids, dtype=np.int64),
            owned=part.owned,
            fit_solver=gathered_solver(part.allgather, part.rank),
        )
        return dataclasses.replace(options, frame=frame)


SCHEME = Voronoi()


def _cells(
    geometry: Geometry,
    mobility: TensorField,
    options: VoronoiOptions,
    boundary: BoxBoundary | None,
    progress: Reporter | None,
) -> Assembly:
    """The operator of :class:`Voronoi` (its docstring)."""
    samples, frame, jump_fit = options.samples, options.frame, options.jump_fit
    cloud = geometry.cloud
    pts = cloud.points
    n, d = pts.shape
    if boundary is not None:
        if not isinstance(boundary, BoxBoundary):
            raise TypeError(f"boundary must be a BoxBoundary, got {type(boundary).__name__}")
        if boundary.points.shape[1] != d:
            raise ValueError(
                f"boundary: its points are {boundary.points.shape[1]}D, the cloud {d}D"
            )
    if d not in (2, 3):
        raise ValueError(
            f"scheme 'voronoi' works on 2D and 3D clouds, got a {d}D one (in 1D, brookshaw with "
            "the harmonic mean is the two-point scheme)"
        )
    tensors = mobility.evaluate(pts)
    if frame is None:
        metric = metric_transform(tensors)
        lo, hi, on_low, on_high = box_faces(pts)
    else:
        metric = frame.metric
        lo, hi, on_low, on_high = box_faces(pts, frame.lower, frame.upper)
    y = pts @ metric
    _check_box(cloud.boundary, on_low | on_high, pts)

    spacing = cloud.spacing * float(np.linalg.norm(metric, 2))
    lattice = _rectilinear_faces(pts, metric, lo, hi) if frame is None or frame.lattice else None
    if lattice is not None:
        # A lattice (a subset of a tensor grid missing at most edge and corner nodes) has boxes
        # for cells: no triangulation.
        a, b, area, box_volume = lattice
        patches = _no_patches(d)
        n_images, smallest, method = 0, 1.0, "lattice"
    else:
        box_volume = None
        # A cell next to a face reaches about one stretched spacing times the metric's
        # anisotropy ratio from it: mirror that far (every particle, for a strong anisotropy).
        anisotropy = metric_anisotropy(tensors) if frame is None else frame.anisotropy
        reach = spacing * np.sqrt(anisotropy)
        images, sources, faces = _mirror_images(y, on_low, on_high, lo, hi, metric, reach)
        allpts = np.vstack([y, images]) if len(images) else y
        if d == 3:
            allpts = allpts + JOGGLE * spacing * _joggle(pts, sources, faces)
        if progress is not None:
            progress(f"voronoi: Delaunay of {len(allpts)} points ({len(images)} mirror images)")
        tri = Delaunay(allpts, qhull_options="Qbb Qc Qz Q12" if d == 3 else "Qbb Qc Qz")
        simplices = _proper(allpts, tri.simplices, spacing)
        a, b, area, moment = (_dual_areas_2d if d == 2 else _dual_areas_3d)(allpts, simplices)
        patches = _box_patches(
            a, b, area, moment, n, pts, y, lo, hi, metric, cloud.boundary, on_low, on_high
        )
        keep = (a < n) & (b < n)
        a, b, area = a[keep], b[keep], area[keep]
        # A face between two particles on the same box face is cut in half by it (in quarters
        # on an edge): the diagram is symmetric about the face.
        shared = ((on_low[a] & on_low[b]) | (on_high[a] & on_high[b])).sum(axis=1)
        area = area * 0.5**shared
        mean_area = float(np.mean(np.abs(area))) if len(area) else 1.0
        smallest = float(area.min() / mean_area) if len(area) else 0.0
        live = area > AREA_FLOOR * mean_area
        a, b, area = a[live], b[live], area[live]
        n_images, method = len(images), "delaunay"
    n_faces = len(a)
    gap = y[b] - y[a]
    length = np.linalg.norm(gap, axis=1)
    unit = gap / length[:, None]
    k, cut, several = _series_mobility(mobility, tensors, pts, a, b, metric, unit, samples)
    t = area * k / length
    # Patches of the box face that belong to a cell of a particle off that face: a two-point
    # flux from the particle to the face (height delta, its own mobility along the face's
    # normal), with the face's condition there (``boundary``) or handed to the nearest boundary
    # particle of the face, whose value or balance then applies.
    owner, target, p_area, height, normal, side, centroid = patches
    k_patch = np.einsum("pa,pab,pb->p", normal @ metric, tensors[owner], normal @ metric)
    t_patch = p_area * k_patch / height
    kind = _patch_conditions(boundary, pts[target])
    fitted = None
    if jump_fit and not np.isnan(cut).all():
        with_patch = np.zeros(n, dtype=bool)
        with_patch[owner] = True
        fitted = fit_jumps(
            pts,
            tensors,
            a,
            b,
            t,
            cut,
            several,
            cloud.spacing,
            cloud.boundary,
            _dirichlet_particles(boundary, pts, cloud.boundary),
            with_patch,
            ids=None if frame is None else frame.ids,
            owned=None if frame is None else frame.owned,
            solver=None if frame is None else frame.fit_solver,
        )
        t = fitted.t
        if progress is not None:
            r = fitted.report
            progress(
                f"voronoi: jump fit exact at {r['rows']} rows next to jumps and {r['ring']} "
                f"neighbours; {r['first_order']} rows next to jumps keep the series "
                "transmissibilities (first order there)"
            )
    a = np.concatenate([a, owner])
    b = np.concatenate([b, target])
    area = np.concatenate([area, p_area])
    t = np.concatenate([t, t_patch])
    # Which side of each face sees its own material along the face's path (one-sided fluxes).
    se = unit @ metric
    k_a = np.einsum("pa,pab,pb->p", se, tensors[a[:n_faces]], se)
    k_b = np.einsum("pa,pab,pb->p", se, tensors[b[:n_faces]], se)
    same_a = np.concatenate([np.abs(k - k_a) <= JUMP * k_a, np.ones(len(owner), dtype=bool)])
    same_b = np.concatenate([np.abs(k - k_b) <= JUMP * k_b, np.zeros(len(owner), dtype=bool)])
    direction = np.concatenate([unit, normal])

    # det S = 1: volumes in y are volumes in r. Each cell is the union of the pyramids on its
    # faces with apex at the particle, height |y_IJ| / 2 (delta for a patch, whose pyramid is
    # the owner's alone).
    pyramid = np.concatenate([area[:n_faces] * length / (2 * d), p_area * height / d])
    pyramid_b = np.concatenate([pyramid[:n_faces], np.zeros(len(owner))])
    vol = (
        box_volume
        if box_volume is not None
        else np.bincount(
            np.concatenate([a, b]), weights=np.concatenate([pyramid, pyramid_b]), minlength=n
        )
    )
    if not (vol > 0).all():
        k0 = int(np.argmin(vol))
        raise ValueError(
            f"scheme 'voronoi': particle {k0} at {pts[k0].tolist()} has an empty Voronoi cell "
            "(a duplicate point?)"
        )
    # The faces between particles, and the patches handed to a boundary particle, couple their
    # two ends symmetrically; a patch with a boundary point couples its owner to the data.
    pair = np.concatenate([np.ones(n_faces, dtype=bool), kind == 0])
    rows = np.concatenate([a[pair], b[pair]])
    cols = np.concatenate([b[pair], a[pair]])
    vals = np.concatenate([t[pair], t[pair]]) / vol[rows]
    diag = -np.bincount(rows, weights=vals, minlength=n)
    data = np.zeros(n)
    dirichlet = kind == DIRICHLET
    if dirichlet.any():
        o, g, tp = owner[dirichlet], target[dirichlet], t_patch[dirichlet]
        # The foot of the owner on the face: p_D there makes the flux exact for linear p. Where
        # the face is oblique to the particle's (non-diagonal S, next to an edge of the box) the
        # foot may fall off the face: the nearest point of the face instead.
        foot = (y[o] + height[dirichlet, None] * normal[dirichlet]) @ np.linalg.inv(metric)
        foot = np.clip(foot, lo, hi)
        face = side[dirichlet]
        foot[np.arange(len(o)), face % d] = np.where(face < d, lo[face % d], hi[face % d])
        p_foot = _dirichlet_at(boundary, foot)
        diag += np.bincount(o, weights=-tp / vol[o], minlength=n)
        # The boundary particle reports the patch's outflow T (p_I - p_D) in its own row.
        rows = np.concatenate([rows, g])
        cols = np.concatenate([cols, o])
        vals = np.concatenate([vals, tp / vol[g]])
        data += np.bincount(o, weights=tp * p_foot / vol[o], minlength=n)
        data -= np.bincount(g, weights=tp * p_foot / vol[g], minlength=n)
    flux = kind == FLUX
    if flux.any():
        o, g = owner[flux], target[flux]
        q = _neumann_on_faces(boundary, pts, centroid[flux], side[flux], on_low, on_high)
        outflow = q * p_area[flux] * np.linalg.norm(normal[flux] @ metric, axis=1)
        data -= np.bincount(o, weights=outflow / vol[o], minlength=n)
        data += np.bincount(g, weights=outflow / vol[g], minlength=n)
    matrix = sp.csr_matrix(
        (
            np.concatenate([vals, diag]),
            (np.concatenate([rows, np.arange(n)]), np.concatenate([cols, np.arange(n)])),
        ),
        shape=(n, n),
    )
    matrix.sum_duplicates()
    matrix.sort_indices()
    ratio = vol / cloud.volumes
    smooth = None if method == "lattice" else _uncut(a, b, same_a, same_b, n_faces, n)
    pair_flux = _flux_operator(
        a[pair],
        b[pair],
        t[pair],
        area[pair],
        direction[pair],
        same_a[pair],
        same_b[pair],
        metric,
        n,
    )
    if fitted is not None and fitted.flux is not None:
        # The fitted faces' fluxes are exact only in their sums over each cell: the
        # particle flux is the gradient that the effective displacements give.
        keep = np.repeat(~fitted.fitted, d).astype(np.float64)
        pair_flux = (sp.diags(keep) @ pair_flux + fitted.flux).tocsr()
        if smooth is not None:
            smooth = smooth & ~fitted.fitted
    # On a lattice the face fluxes are second order already (symmetric cells); on scattered
    # cells only first: there the quadratic fit takes over away from jumps (``smooth``). A patch
    # with a boundary point has a datum in its flux, not a column: the fit of its cell leaves it
    # out (still exact for a constant flux).
    return Assembly(
        matrix,
        {
            "voronoi": {
                "metric": metric.tolist(),
                "faces": int(n_faces),
                "patches": int(len(owner)),
                "boundary_points": int(dirichlet.sum() + flux.sum()),
                "images": int(n_images),
                "cells": method,
                "smallest_area": smallest,
                "volume_ratio": [float(ratio.min()), float(ratio.max())],
                "anisotropy_defect": anisotropy_defect(tensors, metric),
                "series": "integrated" if mobility.is_function else "harmonic",
                "jump_fit": None if fitted is None else fitted.report,
            }
        },
        volumes=vol,
        boundary_rhs=None if boundary is None else data,
        pair_flux=pair_flux,
        boundary_area=_boundary_areas(a, b, area, direction, n_faces, metric, cloud),
        smooth=smooth,
    )


def _flux_operator(
    a: NDArray[np.int64],
    b: NDArray[np.int64],
    t: NDArray[np.float64],
    area: NDArray[np.float64],
    direction: NDArray[np.float64],
    same_a: NDArray[np.bool_],
    same_b: NDArray[np.bool_],
    metric: NDArray[np.float64],
    n: int,
) -> sp.csr_matrix:
    """F (N d, N): u_I = S^-1 u~_I, u~_I the least-squares fit of the face fluxes,
    u~_I = argmin sum_f w_f (F_f - A_f n_f . u~)^2 / A_f with F_f = T_f (p_I - p_J).

    Exact for a flux constant around I. One-sided next to jumps: faces whose path leaves I's
    material (series mean off I's own directional mobility by more than JUMP) weigh ONE_SIDED,
    unless the faces left would not determine u~ (then all weigh 1).
    """
    d = direction.shape[1]
    owner = np.concatenate([a, b])
    other = np.concatenate([b, a])
    normal = np.concatenate([direction, -direction])
    tt = np.concatenate([t, t])
    aa = np.concatenate([area, area])
    same = np.concatenate([same_a, same_b])
    outer = aa[:, None, None] * normal[:, :, None] * normal[:, None, :]
    full = np.zeros((n, d, d))
    np.add.at(full, owner, outer)
    weight = np.where(same, 1.0, ONE_SIDED)
    one = np.zeros((n, d, d))
    np.add.at(one, owner, weight[:, None, None] * outer)
    ev_full = np.linalg.eigvalsh(full)
    ev_one = np.linalg.eigvalsh(one)
    with np.errstate(divide="ignore", invalid="ignore"):
        cond_full = ev_full[:, 0] / ev_full[:, -1]
        cond_one = ev_one[:, 0] / ev_one[:, -1]
    # One-sided only where the particle's own faces still span every direction.
    sided = cond_one >= 0.1 * cond_full
    weight = np.where(sided[owner], weight, 1.0)
    gram = np.where(sided[:, None, None], one, full)
    # A particle whose faces do not span every direction (a corner of the box) gets the
    # least-norm fit.
    inv_gram = np.linalg.pinv(gram, rcond=1e-12, hermitian=True)
    back = np.linalg.inv(metric)
    coeff = np.einsum("ab,pbc,pc->pa", back, inv_gram[owner], normal) * (weight * tt)[:, None]
    # F_f = T_f (p_I - p_J): the coefficient of p_J - p_I is -coeff.
    return listed_gradient_matrix(owner, other, -coeff, n)


def _check_box(
    boundary: NDArray[np.bool_], on_box: NDArray[np.bool_], pts: NDArray[np.float64]
) -> None:
    off = boundary & ~on_box.any(axis=1)
    if off.any():
        k = int(np.flatnonzero(off)[0])
        raise ValueError(
            f"scheme 'voronoi' clips its cells to the cloud's bounding box, but boundary particle "
            f"{k} at {pts[k].tolist()} is not on it ({int(off.sum())} such particles); use a "
            "kernel scheme (brookshaw with neumann_rows='conservative' is monotone) for other "
            "domains"
        )


def _uncut(
    a: NDArray[np.int64],
    b: NDArray[np.int64],
    same_a: NDArray[np.bool_],
    same_b: NDArray[np.bool_],
    n_faces: int,
    n: int,
) -> NDArray[np.bool_]:
    """Particles none of whose faces' paths leaves their material (no jump at the cell)."""
    cut = np.zeros(n, dtype=bool)
    cut[a[:n_faces][~same_a[:n_faces]]] = True
    cut[b[:n_faces][~same_b[:n_faces]]] = True
    return ~cut


def _boundary_areas(
    a: NDArray[np.int64],
    b: NDArray[np.int64],
    area: NDArray[np.float64],
    direction: NDArray[np.float64],
    n_faces: int,
    metric: NDArray[np.float64],
    cloud: Any,
) -> NDArray[np.float64]:
    """The area of each boundary particle's cell on the box, in r: a closed cell's face vectors
    sum to zero, so its box part is -sum_J A_IJ e_IJ (in y; patches count for their owner only),
    and an area A~ in y with normal n in r is A |S^-1 n| (det S = 1)."""
    n, d = cloud.n, cloud.dim
    vec = np.zeros((n, d))
    np.add.at(vec, a, area[:, None] * direction)
    np.add.at(vec, b[:n_faces], -area[:n_faces, None] * direction[:n_faces])
    out = np.zeros(n)
    normals = cloud.normals
    rows = np.flatnonzero(cloud.boundary)
    if len(rows) and normals is not None:
        # Along the outward normal in y, S^-1 n / |S^-1 n|: a cell next to a missing edge node
        # (a grid cloud) is not closed there, and only its part on its own face counts.
        along = normals[rows] @ np.linalg.inv(metric)
        stretch = np.linalg.norm(along, axis=1)
        out[rows] = np.maximum(-np.einsum("pa,pa->p", vec[rows], along) / stretch, 0.0) / stretch
    return out


def _no_patches(d: int) -> tuple[NDArray[Any], ...]:
    empty = np.zeros(0, dtype=np.int64)
    return empty, empty, np.zeros(0), np.zeros(0), np.zeros((0, d)), empty, np.zeros((0, d))


def lattice_cells(
    pts: NDArray[np.float64],
    metric: NDArray[np.float64],
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
) -> bool:
    """Whether :meth:`Voronoi.assemble` takes box cells for these points (the nodes of a tensor
    grid, missing at most edge and corner nodes, and S diagonal) instead of triangulating them."""
    return _rectilinear_faces(pts, metric, lower, upper) is not None


def _rectilinear_faces(
    pts: NDArray[np.float64],
    metric: NDArray[np.float64],
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]] | None:
    """(a, b, area, volumes) of the box cells when the particles are the nodes of a tensor grid
    (every node present but edge and corner ones, as on a reservoir grid's cloud) and S is
    diagonal; None otherwise. Cells are the boxes between the mid-points of the grid lines in y;
    faces join nodes that are neighbours along an axis."""
    n, d = pts.shape
    scale = float(np.abs(metric).max())
    if np.abs(metric - np.diag(np.diag(metric))).max() > 1e-12 * scale:
        return None
    extent = float(np.max(hi - lo))
    index = np.empty((n, d), dtype=np.int64)
    lines = []
    for axis in range(d):
        key = np.round((pts[:, axis] - lo[axis]) / extent / LATTICE_TOLERANCE)
        values, inverse = np.unique(key, return_inverse=True)
        if len(values) < 2:
            return None
        index[:, axis] = inverse.ravel()
        centre = np.bincount(index[:, axis], weights=pts[:, axis]) / np.bincount(index[:, axis])
        lines.append(centre * metric[axis, axis])
    sizes = tuple(len(c) for c in lines)
    total = int(np.prod(sizes))
    if total > 2 * n + 8 * sum(sizes) ** (d - 1):
        return None
    flat = np.ravel_multi_index(tuple(index.T), sizes)
    lookup = np.full(total, -1, dtype=np.int64)
    lookup[flat] = np.arange(n)
    if (lookup >= 0).sum() != n:
        return None
    missing = np.flatnonzero(lookup < 0)
    if len(missing):
        at = np.stack(np.unravel_index(missing, sizes), axis=1)
        extremes = ((at == 0) | (at == np.array(sizes) - 1)).sum(axis=1)
        if (extremes < 2).any():
            return None
    widths = []
    for c in lines:
        mid = 0.5 * (c[1:] + c[:-1])
        w = np.empty(len(c))
        w[0], w[-1] = mid[0] - c[0], c[-1] - mid[-1]
        w[1:-1] = np.diff(mid)
        widths.append(w)
    parts_a, parts_b, parts_area = [], [], []
    for axis in range(d):
        src = np.flatnonzero(index[:, axis] < sizes[axis] - 1)
        step = index[src].copy()
        step[:, axis] += 1
        dst = lookup[np.ravel_multi_index(tuple(step.T), sizes)]
        src, dst = src[dst >= 0], dst[dst >= 0]
        area = np.ones(len(src))
        for other in range(d):
            if other != axis:
                area *= widths[other][index[src, other]]
        parts_a.append(src)
        parts_b.append(dst)
        parts_area.append(area)
    volume = np.ones(n)
    for axis in range(d):
        volume *= widths[axis][index[:, axis]]
    return np.concatenate(parts_a), np.concatenate(parts_b), np.concatenate(parts_area), volume


def _box_patches(
    a: NDArray[np.int64],
    b: NDArray[np.int64],
    area: NDArray[np.float64],
    moment: NDArray[np.float64],
    n: int,
    pts: NDArray[np.float64],
    y: NDArray[np.float64],
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    metric: NDArray[np.float64],
    boundary: NDArray[np.bool_],
    on_low: NDArray[np.bool_],
    on_high: NDArray[np.bool_],
) -> tuple[NDArray[Any], ...]:
    """Faces between a particle and a mirror image that lie on a box face the particle is not
    on: (owner, nearest boundary particle on that face (in y; off the box's edges where the face
    has such particles, any boundary particle where it has none), area, height of the owner above
    the face in y, unit normal of the face in y, the face (axis, + d for the high one), centroid
    in r)."""
    d = pts.shape[1]
    mixed = (a < n) != (b < n)
    owner = np.where(a < n, a, b)[mixed]
    p_area = area[mixed]
    centroid = moment[mixed] / np.where(p_area != 0.0, p_area, 1.0)[:, None]
    inv = np.linalg.inv(metric)
    at = centroid @ inv
    extent = float(np.max(hi - lo))
    planes = np.concatenate([at - lo, at - hi], axis=1)
    side = np.argmin(np.abs(planes), axis=1)
    on_plane = np.abs(planes[np.arange(len(at)), side]) <= PATCH_TOLERANCE * extent
    axis = side % d
    value = np.where(side < d, lo[axis], hi[axis])
    gap = pts[owner, axis] - value
    off = np.abs(gap) > BOX_TOLERANCE * extent
    live = on_plane & off & (p_area > 0)
    owner, p_area, centroid, axis, gap = (
        owner[live],
        p_area[live],
        centroid[live],
        axis[live],
        gap[live],
    )
    nu = inv[:, axis].T
    nu_norm = np.linalg.norm(nu, axis=1)
    height = np.abs(gap) / nu_norm
    # Outward: from the owner toward the face (x_axis - value = gap shrinks).
    normal = -np.sign(gap)[:, None] * nu / nu_norm[:, None]
    side = side[live]
    target = np.full(len(owner), -1, dtype=np.int64)
    anywhere = np.flatnonzero(boundary)
    # A particle on an edge or corner of the box has its condition (and normal) from another
    # face too: the face's own particles come first.
    single = (on_low.sum(axis=1) + on_high.sum(axis=1)) == 1
    for face in np.unique(side):
        here = side == face
        on = (on_low if face < d else on_high)[:, face % d] & boundary
        inner = on & single
        candidates = np.flatnonzero(inner if inner.any() else on) if on.any() else anywhere
        if len(candidates):
            _, nearest = cKDTree(y[candidates]).query(centroid[here])
            target[here] = candidates[nearest]
    keep = (target >= 0) & (target != owner)
    return (
        owner[keep],
        target[keep],
        p_area[keep],
        height[keep],
        normal[keep],
        side[keep],
        centroid[keep] @ inv,
    )


def _patch_conditions(boundary: BoxBoundary | None, at: NDArray[np.float64]) -> NDArray[np.int8]:
    """The condition (:class:`BoxBoundary`) of the boundary particles at ``at`` (the patches'
    targets): 0 where ``boundary`` is None or does not list the particle."""
    kind = np.zeros(len(at), dtype=np.int8)
    if boundary is None or not len(at):
        return kind
    dist, index = cKDTree(boundary.points).query(at)
    listed = dist <= BOX_TOLERANCE * float(np.max(boundary.upper - boundary.lower))
    kind[listed] = boundary.condition[index[listed]]
    return kind


def _dirichlet_particles(
    boundary: BoxBoundary | None, pts: NDArray[np.float64], on_boundary: NDArray[np.bool_]
) -> NDArray[np.bool_]:
    """The boundary particles whose condition (``boundary``) is a prescribed value, (N,)."""
    out = np.zeros(len(pts), dtype=bool)
    out[on_boundary] = _patch_conditions(boundary, pts[on_boundary]) == DIRICHLET
    return out


def _dirichlet_at(boundary: BoxBoundary, points: NDArray[np.float64]) -> NDArray[np.float64]:
    """p_D at ``points`` on the Dirichlet part of the faces."""
    if boundary.dirichlet is None:
        raise ValueError("boundary: DIRICHLET points need the Dirichlet data as a callable")
    values = np.asarray(boundary.dirichlet(points), dtype=np.float64).reshape(-1)
    if values.shape != (len(points),) or not np.isfinite(values).all():
        raise ValueError(
            f"boundary: the Dirichlet callable must return {len(points)} finite values at the "
            f"patches' feet, got shape {values.shape}"
        )
    return values


def _neumann_on_faces(
    boundary: BoxBoundary,
    pts: NDArray[np.float64],
    at: NDArray[np.float64],
    side: NDArray[np.int64],
    on_low: NDArray[np.bool_],
    on_high: NDArray[np.bool_],
) -> NDArray[np.float64]:
    """q_N at points ``at`` of the faces ``side`` (axis, + d for the high one): the least-squares
    linear fit, in the face's coordinates, of the data of the d + 1 nearest Neumann particles of
    the face off its edges (exact for linear data; the nearest one's datum where the face has
    fewer than d such particles)."""
    if boundary.neumann is None or boundary.neumann_values is None:
        raise ValueError("boundary: FLUX points need the Neumann particles and neumann_values")
    d = pts.shape[1]
    values = np.asarray(boundary.neumann_values, dtype=np.float64)
    single = (on_low.sum(axis=1) + on_high.sum(axis=1)) == 1
    out = np.empty(len(at))
    for face in np.unique(side):
        here = np.flatnonzero(side == face)
        on = (on_low if face < d else on_high)[:, face % d] & boundary.neumann
        inner = on & single
        candidates = np.flatnonzero(inner if inner.sum() >= d else on)
        if not len(candidates):
            raise ValueError(
                f"boundary: a FLUX patch lies on box face {face} (axis {face % d}), which has no "
                "Neumann particle"
            )
        tangent = [a for a in range(d) if a != face % d]
        k = min(d + 1, len(candidates))
        if k < d:
            _, nearest = cKDTree(pts[candidates]).query(at[here])
            out[here] = values[candidates[nearest]]
            continue
        _, near = cKDTree(pts[candidates]).query(at[here], k=k)
        offsets = pts[candidates[near]][:, :, tangent] - at[here][:, None, tangent]
        design = np.concatenate([np.ones((len(here), k, 1)), offsets], axis=2)
        coeff = np.einsum("pmk,pk->pm", np.linalg.pinv(design), values[candidates[near]])
        out[here] = coeff[:, 0]
    return out


def _mirror_images(
    y: NDArray[np.float64],
    on_low: NDArray[np.bool_],
    on_high: NDArray[np.bool_],
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    metric: NDArray[np.float64],
    reach: float,
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]]:
    """Reflections in y, across each box face, of the particles within MIRROR_LAYERS ``reach`` of
    it, excluding the particles on the face itself; with the particle and the face (2 axis + 1
    for the high one) of each image.

    Single reflections only: an image across one face never beats its own particle inside the box
    (reflection moves it to the far side), so with every particle that a face's cells reach
    mirrored across it, the cells inside are exactly the unclipped ones cut by the box. A
    composition of two reflections is a rotation in y (faces at an oblique angle) and can land
    inside the box.
    """
    inv = np.linalg.inv(metric)
    out, sources, faces = [], [], []
    for axis in range(y.shape[1]):
        # The face r_a = c is the plane nu . y = c, nu = S^-1 e_a; the reflection in y is the
        # orthogonal one, so that the bisector of a particle and its image is the face.
        nu = inv[:, axis]
        norm = float(nu @ nu)
        for high, value, on in ((0, lo[axis], on_low[:, axis]), (1, hi[axis], on_high[:, axis])):
            offset = y @ nu - value
            dist = np.abs(offset) / np.sqrt(norm)
            near = (dist <= MIRROR_LAYERS * reach) & (dist > NEAR_PLANE * reach) & ~on
            if near.any():
                out.append(y[near] - 2.0 * (offset[near] / norm)[:, None] * nu[None, :])
                sources.append(np.flatnonzero(near))
                faces.append(np.full(int(near.sum()), 2 * axis + high))
    if not out:
        empty = np.zeros(0, dtype=np.int64)
        return np.empty((0, y.shape[1])), empty, empty
    return np.vstack(out), np.concatenate(sources), np.concatenate(faces)


def _joggle(
    pts: NDArray[np.float64], sources: NDArray[np.int64], faces: NDArray[np.int64]
) -> NDArray[np.float64]:
    """Offsets of unit variance, uniform per axis, for the particles and then their mirror
    images, each a hash of the particle's coordinates (and of the face of an image): a function of
    the point, not of its place in the array, so that a part of the cloud gets the offsets the
    whole does (:class:`Frame`)."""
    n, d = pts.shape
    bits = np.ascontiguousarray(pts).view(np.uint64)
    key = np.zeros(n, dtype=np.uint64)
    for a in range(d):
        key = splitmix64(key ^ bits[:, a])
    keys = np.concatenate([key, splitmix64(key[sources] ^ faces.astype(np.uint64))])
    out = np.empty((len(keys), d))
    with np.errstate(over="ignore"):
        for a in range(d):
            word = splitmix64(keys + np.uint64(a + 1) * GOLDEN_GAMMA) >> np.uint64(11)
            out[:, a] = word * 2.0**-53
    return (2.0 * out - 1.0) * np.sqrt(3.0)


def _accumulate(
    parts_a: list[NDArray[np.int64]],
    parts_b: list[NDArray[np.int64]],
    parts_s: list[NDArray[np.float64]],
    parts_m: list[NDArray[np.float64]],
    n: int,
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """Sum the signed pieces (and their first moments) of each face over the simplices."""
    a, b = np.concatenate(parts_a), np.concatenate(parts_b)
    s, moment = np.concatenate(parts_s), np.concatenate(parts_m)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    key = lo.astype(np.int64) * n + hi
    uniq, inverse = np.unique(key, return_inverse=True)
    total = np.bincount(inverse, weights=s, minlength=len(uniq))
    moments = np.stack(
        [
            np.bincount(inverse, weights=moment[:, k], minlength=len(uniq))
            for k in range(moment.shape[1])
        ],
        axis=1,
    )
    return uniq // n, uniq % n, total, moments


def _dual_areas_2d(
    y: NDArray[np.float64], simplices: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """Lengths of the Voronoi edges dual to the Delaunay edges (sum over the one or two triangles
    of the signed distance from the edge's midpoint to the circumcentre) and their first
    moments."""
    p = y[simplices]
    centre = _circumcentre(p)
    parts_a, parts_b, parts_s, parts_m = [], [], [], []
    for i, j, o in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        mid = 0.5 * (p[:, i] + p[:, j])
        edge = p[:, j] - p[:, i]
        normal = np.stack([-edge[:, 1], edge[:, 0]], axis=1)
        normal /= np.linalg.norm(normal, axis=1)[:, None]
        toward = np.sign(np.einsum("ta,ta->t", p[:, o] - mid, normal))
        length = np.einsum("ta,ta->t", centre - mid, normal) * toward
        parts_s.append(length)
        parts_m.append(length[:, None] * 0.5 * (mid + centre))
        parts_a.append(simplices[:, i])
        parts_b.append(simplices[:, j])
    return _accumulate(parts_a, parts_b, parts_s, parts_m, len(y))


def _proper(
    y: NDArray[np.float64], simplices: NDArray[np.int64], spacing: float
) -> NDArray[np.int64]:
    """The simplices of nonzero volume (Qhull may return flat ones for co-linear or co-planar
    points; they bound no cell)."""
    p = y[simplices]
    e = p[:, 1:] - p[:, :1]
    volume = np.abs(np.linalg.det(e))
    return simplices[volume > FLAT * spacing ** y.shape[1]]


def _circumcentre(p: NDArray[np.float64]) -> NDArray[np.float64]:
    """Circumcentres of simplices p (T, d+1, d): 2 (p_k - p_0) . c' = |p_k - p_0|^2."""
    e = p[:, 1:] - p[:, :1]
    rhs = 0.5 * np.einsum("tka,tka->tk", e, e)
    return p[:, 0] + np.linalg.solve(e, rhs[..., None])[..., 0]


def _cross(u: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    out = np.empty_like(u)
    out[:, 0] = u[:, 1] * v[:, 2] - u[:, 2] * v[:, 1]
    out[:, 1] = u[:, 2] * v[:, 0] - u[:, 0] * v[:, 2]
    out[:, 2] = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
    return out


def _dot(u: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    return u[:, 0] * v[:, 0] + u[:, 1] * v[:, 1] + u[:, 2] * v[:, 2]


def _triangle_centre(
    p: NDArray[np.float64], q: NDArray[np.float64], r: NDArray[np.float64]
) -> NDArray[np.float64]:
    a, b = q - p, r - p
    axb = _cross(a, b)
    num = _dot(a, a)[:, None] * _cross(b, axb) + _dot(b, b)[:, None] * _cross(axb, a)
    return p + num / (2.0 * _dot(axb, axb))[:, None]


# Edge (i, j) of a tetrahedron, its other vertices (k, m): the faces ijk and ijm are those
# opposite m and k.
_EDGES_3D = ((0, 1, 2, 3), (0, 2, 1, 3), (0, 3, 1, 2), (1, 2, 0, 3), (1, 3, 0, 2), (2, 3, 0, 1))
_FACES_3D = ((1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2))


def _dual_areas_3d(
    y: NDArray[np.float64], simplices: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """Areas of the Voronoi faces dual to the Delaunay edges and their first moments: per
    tetrahedron and edge (a, b) the two signed triangles (midpoint, circumcentre of the face abc
    or abd, circumcentre of the tetrahedron), projected on the edge and oriented by the
    tetrahedron."""
    parts_a, parts_b, parts_s, parts_m = [], [], [], []
    for start in range(0, len(simplices), _CHUNK):
        s = simplices[start : start + _CHUNK]
        p = y[s]
        centre = _circumcentre(p)
        # The circumcentre of the face opposite each vertex, once per tetrahedron.
        faces = [_triangle_centre(p[:, u], p[:, v], p[:, w]) for u, v, w in _FACES_3D]
        for i, j, k, m in _EDGES_3D:
            pa, pb = p[:, i], p[:, j]
            mid = 0.5 * (pa + pb)
            e = pb - pa
            e /= np.sqrt(_dot(e, e))[:, None]
            orient = np.sign(_dot(_cross(p[:, k] - mid, p[:, m] - mid), e))
            f1, f2 = faces[m], faces[k]
            ct = centre - mid
            a1 = 0.5 * _dot(_cross(f1 - mid, ct), e) * orient
            a2 = 0.5 * _dot(_cross(ct, f2 - mid), e) * orient
            parts_s.append(a1 + a2)
            parts_m.append(
                a1[:, None] * (mid + f1 + centre) / 3.0 + a2[:, None] * (mid + centre + f2) / 3.0
            )
            parts_a.append(s[:, i])
            parts_b.append(s[:, j])
    return _accumulate(parts_a, parts_b, parts_s, parts_m, len(y))


def _series_mobility(
    mobility: TensorField,
    tensors: NDArray[np.float64],
    pts: NDArray[np.float64],
    a: NDArray[np.int64],
    b: NDArray[np.int64],
    metric: NDArray[np.float64],
    unit: NDArray[np.float64],
    samples: int,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """k_IJ = 1 / int_0^1 ds / k(s), k(s) = e^T M~(r_I + s r_IJ) e (module docstring), where the
    pair's jump lies (fraction s from I, NaN without one) and whether it has several.

    Per-particle data: the harmonic mean of the ends (no located jumps). A function: ``samples``
    intervals, each integrated by the trapezoid rule on 1 / k where k varies by less than JUMP
    between its ends, and where it jumps, split at the jump, located by bisection to
    2^-BISECTIONS of the interval (exact for piecewise-constant media).
    """
    # e^T S M S e = (S e)^T M (S e): M itself is evaluated, never M~.
    se = unit @ metric
    if not mobility.is_function:
        ka = np.einsum("pa,pab,pb->p", se, tensors[a], se)
        kb = np.einsum("pa,pab,pb->p", se, tensors[b], se)
        return 2.0 * ka * kb / (ka + kb), np.full(len(a), np.nan), np.zeros(len(a), dtype=bool)
    nodes = np.linspace(0.0, 1.0, samples + 1)
    out = np.empty(len(a))
    where = np.full(len(a), np.nan)
    several = np.zeros(len(a), dtype=bool)
    step = max(1, _CHUNK // (samples + 1))
    for start in range(0, len(a), step):
        sl = slice(start, start + step)
        ra, gap, dirs = pts[a[sl]], pts[b[sl]] - pts[a[sl]], se[sl]

        def k_at(
            s: NDArray[np.float64],
            which: NDArray[np.int64],
            ra: NDArray[np.float64] = ra,
            gap: NDArray[np.float64] = gap,
            dirs: NDArray[np.float64] = dirs,
        ) -> NDArray[np.float64]:
            m = mobility.evaluate(ra[which] + s[:, None] * gap[which])
            return np.einsum("pa,pab,pb->p", dirs[which], m, dirs[which])

        count = len(ra)
        pair = np.repeat(np.arange(count), samples + 1)
        k = k_at(np.tile(nodes, count), pair).reshape(count, samples + 1)
        left, right = k[:, :-1], k[:, 1:]
        width = 1.0 / samples
        resistance = 0.5 * width * (1.0 / left + 1.0 / right)
        jump = np.abs(right - left) > JUMP * np.minimum(left, right)
        if jump.any():
            p_idx, q_idx = np.nonzero(jump)
            lo, hi = nodes[q_idx].copy(), nodes[q_idx + 1].copy()
            k_lo, k_hi = left[p_idx, q_idx], right[p_idx, q_idx]
            for _ in range(BISECTIONS):
                mid = 0.5 * (lo + hi)
                k_mid = k_at(mid, p_idx)
                toward_lo = np.abs(k_mid - k_lo) <= np.abs(k_mid - k_hi)
                lo = np.where(toward_lo, mid, lo)
                hi = np.where(toward_lo, hi, mid)
            cut = 0.5 * (lo + hi)
            resistance[p_idx, q_idx] = (cut - nodes[q_idx]) / k_lo + (nodes[q_idx + 1] - cut) / k_hi
            found = np.bincount(p_idx, minlength=count)
            where[start + p_idx] = cut
            several[sl] = found > 1
        out[sl] = 1.0 / resistance.sum(axis=1)
    return out, where, several
