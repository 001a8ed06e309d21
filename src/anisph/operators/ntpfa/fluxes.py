"""ntpfa's fluxes (theory §14.2-14.3): the one-sided fluxes of every face from each of its cells,
their nonlinear two-point combination at a pressure, and the Picard operator it gives.

One-sided flux from cell I through face f (co-normal l = A M_I n = sum_k alpha_k t_k, alpha >= 0,
t_k = y_k - y_I to I's averaging points, u(y_k) = w_k u_I + (1 - w_k) u_{J_k}):

    q_I = sum_k alpha_k (u_I - u(y_k)) = a_I u_I - b_I u_J - d_I(u),

b_I the part of the face's own neighbour J, d_I = sum over the other points (their neighbours'
values or boundary data) >= 0 for u >= 0. The face's flux from I to J,

    F = mu_I q_I - mu_J q_J,   mu_I = |d_J| / (|d_I| + |d_J|),   mu_J = |d_I| / (|d_I| + |d_J|)

(1/2 each where both vanish), has mu_I d_I = mu_J d_J where d_I d_J >= 0: then
F = (mu_I a_I + mu_J b_J) u_I - (mu_I b_I + mu_J a_J) u_J, two points with non-negative
coefficients frozen at the previous iterate (Picard). Where the residuals have opposite signs
(a pressure of both signs) the combination keeps its residual terms (consistent, not two-point).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ..base import Assembly
from ..voronoi.fluxes import face_gram, inverse_grams
from .averaging import harmonic_points
from .cone import decompose
from .faces import FaceGeometry

ROUND_OFF = 1e-10
"""Residual parts below this fraction of the largest are zero: round-off about a zero pressure
(homogeneous Dirichlet data) must not flip their signs from one iterate to the next."""


@dataclass(frozen=True, eq=False)
class OneSided:
    """The one-sided fluxes q_s = (Q u)_s - data_s of the sides s (module docstring).

    Attributes
    ----------
    cell, other : (S,) the side's cell and the face's other particle (-1: a boundary face)
    face : (S,) the side's face (interior faces first, then the boundary faces)
    Q : (S, N) the linear part
    data : (S,) the data part
    diag, own : (S,) a_s and b_s
    R : (S, N) the residual part over the unknowns (entries >= 0)
    r_data : (S,) the residual's data part
    ok : (S,) whether the co-normal has a decomposition
    first, second : (F + K,) each face's side from a (from the owner for a boundary face) and
        from b (-1: none)
    neighbour : (S,) whether it needed the particles' neighbours (no averaging point cone held
        it: consistent only where the medium is continuous there)
    """

    cell: NDArray[np.int64]
    other: NDArray[np.int64]
    face: NDArray[np.int64]
    Q: sp.csr_matrix
    data: NDArray[np.float64]
    diag: NDArray[np.float64]
    own: NDArray[np.float64]
    R: sp.csr_matrix
    r_data: NDArray[np.float64]
    ok: NDArray[np.bool_]
    first: NDArray[np.int64]
    second: NDArray[np.int64]
    neighbour: NDArray[np.bool_]


def _candidates(
    geo: FaceGeometry,
    averaging: tuple[NDArray[np.float64], NDArray[np.float64]],
    with_neighbours: bool,
) -> tuple[
    NDArray[np.int64],
    NDArray[np.float64],
    NDArray[np.int64],
    NDArray[np.float64],
    NDArray[np.float64],
]:
    """The cells' candidate points as CSR by cell: (ptr, vectors t, neighbour J (-1 for data),
    weight c of u_J (or of the datum), datum); ``averaging`` the faces' averaging points and
    weights."""
    y, n = geo.y, geo.n
    a, b = geo.a, geo.b
    point, w = averaging
    cell = [a, b, geo.owner]
    vec = [point - y[a], point - y[b], geo.b_point - y[geo.owner]]
    nb = [b, a, np.full(len(geo.owner), -1, dtype=np.int64)]
    c = [1.0 - w, w, np.ones(len(geo.owner))]
    value = [np.zeros(len(a)), np.zeros(len(a)), geo.b_value]
    if with_neighbours:
        cell += [a, b]
        vec += [y[b] - y[a], y[a] - y[b]]
        nb += [b, a]
        c += [np.ones(len(a)), np.ones(len(a))]
        value += [np.zeros(len(a)), np.zeros(len(a))]
    cells = np.concatenate(cell)
    vecs = np.concatenate(vec)
    # A particle on its face (d_b = 0) is its own averaging point there: no vector.
    live = np.linalg.norm(vecs, axis=1) > 0
    order = np.argsort(cells[live], kind="stable")
    ptr = np.concatenate([[0], np.cumsum(np.bincount(cells[live], minlength=n))])
    pick = np.flatnonzero(live)[order]
    return (
        ptr,
        vecs[pick],
        np.concatenate(nb)[pick],
        np.concatenate(c)[pick],
        np.concatenate(value)[pick],
    )


def one_sided(geo: FaceGeometry) -> OneSided:
    """The one-sided fluxes of every interior face from both its cells (from a only where b lies
    on the face) and of every boundary face from its owner: decomposed on the averaging points
    and boundary points, and where no cone of those holds the co-normal, on those and the
    neighbours' particles."""
    n = geo.n
    a, b, normal, area = geo.a, geo.b, geo.normal, geo.area
    n_faces = len(a)
    two_sided = geo.d_b > 0
    faces = np.arange(n_faces)
    cell = np.concatenate([a, b[two_sided], geo.owner])
    other = np.concatenate([b, a[two_sided], np.full(len(geo.owner), -1, dtype=np.int64)])
    face = np.concatenate([faces, faces[two_sided], n_faces + np.arange(len(geo.owner))])
    n_two = int(two_sided.sum())
    second = np.full(n_faces + len(geo.owner), -1, dtype=np.int64)
    second[faces[two_sided]] = n_faces + np.arange(n_two)
    direction = np.concatenate([normal, -normal[two_sided], geo.b_normal])
    size = np.concatenate([area, area[two_sided], geo.b_area])
    # The cones hold the direction M n, their coefficients then scaled by the area A: which of
    # two candidates at equal angles a cone takes must not turn on the round-off of A (a part
    # of a distributed cloud sums its faces' areas in another order).
    toward = np.einsum("sij,sj->si", geo.tensors[cell], direction)
    y = geo.y
    averaging = harmonic_points(
        y[a], y[b], geo.tensors[a], geo.tensors[b], normal, geo.d_a, geo.d_b
    )
    table = _candidates(geo, averaging, with_neighbours=False)
    chosen, alpha, ok = decompose(toward, cell, table[0], table[1])
    picks = [_picked(table, chosen, size[:, None] * alpha)]
    neighbour = np.zeros(len(cell), dtype=bool)
    if not ok.all():
        wide = _candidates(geo, averaging, with_neighbours=True)
        retry = np.flatnonzero(~ok)
        found = decompose(toward[retry], cell[retry], wide[0], wide[1])
        neighbour[retry[found[2]]] = True
        s_idx, coef, j, value = _picked(wide, found[0], size[retry, None] * found[1])
        picks.append((retry[s_idx], coef, j, value))
        ok = ok | neighbour
    s_idx, coef, j, value = (np.concatenate(parts) for parts in zip(*picks, strict=True))
    count = len(cell)
    known = j < 0
    mine = ~known & (j == other[s_idx])
    rest = ~known & ~mine
    Q = sp.csr_matrix(
        (
            np.concatenate([coef, -coef[~known]]),
            (np.concatenate([s_idx, s_idx[~known]]), np.concatenate([cell[s_idx], j[~known]])),
        ),
        shape=(count, n),
    )
    R = sp.csr_matrix((coef[rest], (s_idx[rest], j[rest])), shape=(count, n))
    data = np.bincount(s_idx[known], weights=coef[known] * value[known], minlength=count)
    # A boundary face's own point is a datum: the residual holds only the other points' data.
    residual_datum = known & (other[s_idx] >= 0)
    r_data = np.bincount(
        s_idx[residual_datum], weights=(coef * value)[residual_datum], minlength=count
    )
    return OneSided(
        cell=cell,
        other=other,
        face=face,
        Q=Q,
        data=data,
        diag=np.bincount(s_idx, weights=coef, minlength=count),
        own=np.bincount(s_idx[mine], weights=coef[mine], minlength=count),
        R=R,
        r_data=r_data,
        ok=ok,
        first=np.concatenate([faces, n_faces + n_two + np.arange(len(geo.owner))]),
        second=second,
        neighbour=neighbour,
    )


def _picked(
    table: tuple[NDArray[Any], ...], chosen: NDArray[np.int64], alpha: NDArray[np.float64]
) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
    """The chosen candidates' entries: (side, alpha c, neighbour J, datum)."""
    _, _, nbs, cs, values = table
    s_idx, k_idx = np.nonzero(chosen >= 0)
    cand = chosen[s_idx, k_idx]
    return s_idx, alpha[s_idx, k_idx] * cs[cand], nbs[cand], values[cand]


@dataclass(frozen=True, eq=False)
class Share:
    """A part of a distributed cloud's share of the faces (:meth:`NTPFA.for_part
    <anisph.operators.ntpfa.NTPFA.for_part>`): the cells of its owned rows are the whole
    cloud's, its ghosts' may not be.

    Attributes
    ----------
    faces : (F + K,) the faces its counts include: an interior face where it owns the face's
        particle with the smaller number, a boundary face where it owns its cell
    sides : (S,) the sides of its owned cells
    maximum : the largest of every part's value (collective)
    """

    faces: NDArray[np.bool_]
    sides: NDArray[np.bool_]
    maximum: Callable[[float], float]


@dataclass(frozen=True, eq=False)
class FaceFluxes:
    """The fluxes of every face of ``geo`` from its one-sided fluxes (module docstring) and the
    operator (L u)_I = -sum_f F_f / V_I they give.

    Faces whose two sides both have a decomposition take the nonlinear combination; a face with
    one (a particle on the face, or no cone on the other side) that side's flux, linear and
    consistent; a face with none the two-point flux T (u_a - u_b),
    T = A / (d_a / lambda_a + d_b / lambda_b) (consistent only where M n is along n). A boundary
    face with a known pressure takes its owner's one-sided flux (linear), else the two-point
    flux to its point.

    ``share``: a part of a distributed cloud's share of the faces (its counts and the round-off
    threshold's maximum over every part), None: a whole cloud.
    """

    geo: FaceGeometry
    sides: OneSided
    share: Share | None = None

    def fluxes(
        self, u: NDArray[np.float64] | None
    ) -> tuple[sp.csr_matrix, NDArray[np.float64], dict[str, int]]:
        """The face fluxes F = Phi u' + e frozen at ``u`` (Picard: u' the next iterate), as
        (Phi (F + K, N), e, counts); ``u`` None: mu = 1/2 on every face (the linear average of
        the one-sided fluxes)."""
        geo, s = self.geo, self.sides
        n_faces, n = len(geo.a), geo.n
        first, second = s.first, s.second
        count = len(first)
        ok1 = np.where(first >= 0, s.ok[np.maximum(first, 0)], False)
        ok2 = np.where(second >= 0, s.ok[np.maximum(second, 0)], False)
        paired = ok1 & ok2
        if u is None:
            mu1 = np.full(count, 0.5)
            same = np.zeros(count, dtype=bool)
        else:
            d = s.R @ u + s.r_data
            magnitude = np.abs(d)
            # A part's largest over its owned cells' sides (the ghosts' cells at the halo's edge
            # are not the whole cloud's: 1e-7 off with theirs), then over every part: the whole
            # cloud's threshold.
            mine = magnitude if self.share is None else magnitude[self.share.sides]
            largest = float(np.max(mine, initial=0.0))
            if self.share is not None:
                largest = self.share.maximum(largest)
            d[magnitude <= ROUND_OFF * largest] = 0.0
            d1 = np.where(first >= 0, d[np.maximum(first, 0)], 0.0)
            d2 = np.where(second >= 0, d[np.maximum(second, 0)], 0.0)
            total = np.abs(d1) + np.abs(d2)
            mu1 = np.where(total > 0, np.abs(d2) / np.where(total > 0, total, 1.0), 0.5)
            same = paired & (d1 * d2 >= 0)
        mu2 = 1.0 - mu1
        mixed = paired & ~same
        lone1 = ok1 & ~paired
        lone2 = ok2 & ~paired
        # The combination as rows of sides: F_f = sum_s P_fs q_s.
        rows = np.concatenate(
            [
                np.flatnonzero(mixed),
                np.flatnonzero(mixed),
                np.flatnonzero(lone1),
                np.flatnonzero(lone2),
            ]
        )
        cols = np.concatenate([first[mixed], second[mixed], first[lone1], second[lone2]])
        vals = np.concatenate(
            [mu1[mixed], -mu2[mixed], np.ones(lone1.sum()), -np.ones(lone2.sum())]
        )
        P = sp.csr_matrix((vals, (rows, cols)), shape=(count, len(s.cell)))
        phi = P @ s.Q
        e = -(P @ s.data)
        # Two-point rows: the nonlinear faces with residuals of one sign, and the faces without
        # a decomposition.
        two = np.flatnonzero(same)
        f1, f2 = first[two], second[two]
        c_a = mu1[two] * s.diag[f1] + mu2[two] * s.own[f2]
        c_b = mu1[two] * s.own[f1] + mu2[two] * s.diag[f2]
        none = np.flatnonzero(~ok1 & ~ok2)
        t, ends, datum = self._two_point(none)
        interior = none < n_faces
        tp_rows = np.concatenate([two, two, none[interior], none[interior], none[~interior]])
        tp_cols = np.concatenate(
            [geo.a[two], geo.b[two], ends[interior, 0], ends[interior, 1], ends[~interior, 0]]
        )
        tp_vals = np.concatenate([c_a, -c_b, t[interior], -t[interior], t[~interior]])
        e[none[~interior]] -= t[~interior] * datum[~interior]
        phi = phi + sp.csr_matrix((tp_vals, (tp_rows, tp_cols)), shape=(count, n))
        scale = np.concatenate([geo.multiplier, np.ones(len(geo.owner))])
        phi = sp.diags(scale) @ phi
        counted = np.ones(count, dtype=bool) if self.share is None else self.share.faces
        counts = {
            "nonlinear": int((paired & counted).sum()),
            "mixed_signs": int((mixed & counted).sum()),
            "one_sided": int(((lone1 | lone2) & counted).sum()),
            "two_point": int((~ok1 & ~ok2 & counted).sum()),
        }
        return phi.tocsr(), e * scale, counts

    def _two_point(
        self, faces: NDArray[np.int64]
    ) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
        """The two-point transmissibilities of ``faces`` (interior, then boundary numbers), their
        particles and, for boundary faces, the datum."""
        geo = self.geo
        n_faces = len(geo.a)
        inner = faces[faces < n_faces]
        outer = faces[faces >= n_faces] - n_faces
        nu = geo.normal[inner]
        lam_a = np.einsum("fi,fij,fj->f", nu, geo.tensors[geo.a[inner]], nu)
        lam_b = np.einsum("fi,fij,fj->f", nu, geo.tensors[geo.b[inner]], nu)
        t_in = geo.area[inner] / (geo.d_a[inner] / lam_a + geo.d_b[inner] / lam_b)
        o = geo.owner[outer]
        nb = geo.b_normal[outer]
        lam = np.einsum("fi,fij,fj->f", nb, geo.tensors[o], nb)
        height = np.einsum("fi,fi->f", nb, geo.b_point[outer] - geo.y[o])
        t_out = geo.b_area[outer] * lam / height
        t = np.empty(len(faces))
        ends = np.full((len(faces), 2), -1, dtype=np.int64)
        datum = np.zeros(len(faces))
        is_in = faces < n_faces
        t[is_in], t[~is_in] = t_in, t_out
        ends[is_in, 0], ends[is_in, 1] = geo.a[inner], geo.b[inner]
        ends[~is_in, 0] = o
        datum[~is_in] = geo.b_value[outer]
        return t, ends, datum

    def two_point(self) -> tuple[sp.csr_matrix, NDArray[np.float64]]:
        """Every face's two-point flux (the warm start: voronoi's transmissibilities with the
        harmonic mean), as (Phi, e)."""
        geo = self.geo
        faces = np.arange(len(geo.a) + len(geo.owner))
        t, ends, datum = self._two_point(faces)
        interior = ends[:, 1] >= 0
        rows = np.concatenate([faces, faces[interior]])
        cols = np.concatenate([ends[:, 0], ends[interior, 1]])
        vals = np.concatenate([t, -t[interior]])
        scale = np.concatenate([geo.multiplier, np.ones(len(geo.owner))])
        phi = sp.diags(scale) @ sp.csr_matrix((vals, (rows, cols)), shape=(len(faces), geo.n))
        return phi.tocsr(), -np.where(interior, 0.0, t * datum) * scale

    @cached_property
    def _incidence(self) -> sp.csr_matrix:
        """-V^-1 C, C (N, F + K) the faces' incidence: +1 at a (the owner), -1 at b (the boundary
        face's target)."""
        geo = self.geo
        count = len(geo.a) + len(geo.owner)
        faces = np.arange(count)
        inv_v = 1.0 / geo.volumes
        rows = np.concatenate([geo.a, geo.owner, geo.b, geo.target])
        signs = np.concatenate([-np.ones(count), np.ones(count)])
        return sp.csr_matrix(
            (signs * inv_v[rows], (rows, np.concatenate([faces, faces]))),
            shape=(geo.n, count),
        )

    def operator(
        self, phi: sp.csr_matrix, e: NDArray[np.float64]
    ) -> tuple[sp.csr_matrix, NDArray[np.float64]]:
        """L = -V^-1 C Phi (plus the linear part) and its data -V^-1 C e (plus the linear data),
        C the faces' incidence: +1 at a (the owner), -1 at b (the boundary face's target)."""
        geo = self.geo
        L = self._incidence @ phi
        if geo.linear is not None:
            L = L + geo.linear
        L = sp.csr_matrix(L)
        L.sum_duplicates()
        L.sort_indices()
        rhs = self._incidence @ e
        if geo.linear_rhs is not None:
            rhs = rhs + geo.linear_rhs
        return L, rhs

    @cached_property
    def _fit(self) -> sp.csr_matrix:
        """(N d, F + K): u_I = S^-1 G_I^-1 sum_f n_f F_f over I's interior faces."""
        geo = self.geo
        n, d, n_faces = geo.n, geo.y.shape[1], len(geo.a)
        owner = np.concatenate([geo.a, geo.b])
        normal = np.concatenate([geo.normal, geo.normal])
        gram = face_gram(owner, normal, np.concatenate([geo.area, geo.area]), n)
        inv = inverse_grams(gram, np.linalg.eigvalsh(gram))
        coeff = np.einsum("ab,pbc,pc->pa", np.linalg.inv(geo.metric), inv[owner], normal)
        faces = np.concatenate([np.arange(n_faces), np.arange(n_faces)])
        return sp.csr_matrix(
            (
                coeff.ravel(),
                ((owner[:, None] * d + np.arange(d)).ravel(), np.repeat(faces, d)),
            ),
            shape=(n * d, n_faces + len(geo.owner)),
        )

    def particle_flux(self, phi: sp.csr_matrix) -> sp.csr_matrix:
        """(N d, N): u_I = S^-1 u~_I, u~_I = G_I^-1 sum_f n_f F_f over I's interior faces
        (G_I = sum_f A_f n_f n_f^T: the least-squares fit of the face fluxes, exact for a flux
        constant around I; the pseudo-inverse where the faces do not span every direction)."""
        return (self._fit @ phi).tocsr()


def assembly(
    fluxes: FaceFluxes,
    phi: sp.csr_matrix,
    e: NDArray[np.float64],
    diagnostics: dict[str, Any],
    matrix_only: bool,
) -> Assembly:
    """The :class:`Assembly` of the face fluxes (Phi, e)."""
    L, rhs = fluxes.operator(phi, e)
    return Assembly(
        L,
        diagnostics,
        volumes=fluxes.geo.volumes,
        boundary_rhs=rhs,
        pair_flux=None if matrix_only else fluxes.particle_flux(phi),
        boundary_area=None,
    )
