"""A closed triangulated surface (:class:`Surface`): the boundary of a 3D domain read from an STL,
OBJ, PLY or VTK file (:func:`anisph.io.surfaces.read_domain`)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order, connected_components

from ._nearest import Nearest
from ._planes import COPLANAR, group_planes
from ._sampling import check_count, check_factors, check_spacing, spacing_at, stations, thin_dense
from .base import Domain, Facets, Spacing
from .polygon import FEATURE_TOL

SHARP = 30.0
"""Degrees between the normals of two triangles above which their edge is sharp (a crease the
boundary sampling follows), and between two creases at a vertex above which it is a corner."""

RADIUS = 0.8
"""The boundary sampling keeps no two points (but creases and corners) closer than this many
local spacings."""

_OPPOSITE = np.array([[1, 2], [2, 0], [0, 1]])
"""The edge of a triangle opposite each of its vertices."""


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64]:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


class Surface(Domain):
    """The domain bounded by a closed triangulated surface.

    phi(x) = +/- min_t dist(x, T_t): the distance to the nearest triangle, with the sign of
    (x - y) . m at the closest point y, m the angle-weighted pseudo-normal of the face, edge or
    vertex y lies in (Baerentzen and Aanaes, IEEE TVCG 11, 2005: exact for a closed, consistently
    oriented surface). |Omega| = 1/6 sum_t v_a . (v_b x v_c) (divergence theorem).

    Parameters
    ----------
    vertices : (V, 3) array_like
    triangles : (T, 3) array_like of int
        Indices into ``vertices``; coincident vertices are merged first. The surface must be closed
        (every edge shared by exactly two triangles), orientable, without degenerate triangles
        and enclose a volume (ValueError otherwise). The triangles need no common orientation:
        they are oriented outward (neighbours across an edge made consistent, each connected
        component by the sign of its volume and whether it is a cavity).
    """

    def __init__(self, vertices: ArrayLike, triangles: ArrayLike) -> None:
        v, t = _check_mesh(vertices, triangles)
        t = _orient(v, t)
        self.dim = 3
        self.lower = v.min(axis=0)
        self.upper = v.max(axis=0)
        corners = v[t]
        volume = float(_signed_volumes(corners).sum())
        if volume <= 1e-12 * self.extent**3:
            raise ValueError("triangles: the surface encloses no volume")
        v.flags.writeable = False
        t.flags.writeable = False
        self.vertices: NDArray[np.float64] = v
        self.triangles: NDArray[np.int64] = t
        self._volume = volume
        cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        self._normal = _unit(cross)
        self._area = 0.5 * np.linalg.norm(cross, axis=1)
        self._longest = np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2).max(axis=1)
        # Edges: the one opposite vertex k of triangle t is edge[t, k]; its two triangles.
        ends = np.sort(t[:, _OPPOSITE], axis=2).reshape(-1, 2)
        self._ends, inverse = np.unique(ends, axis=0, return_inverse=True)
        self._edge = inverse.reshape(-1, 3)
        owners = np.argsort(self._edge.reshape(-1), kind="stable") // 3
        self._sides = owners.reshape(-1, 2)
        self._edge_pseudo = self._normal[self._sides].sum(axis=1)
        # Angle-weighted vertex pseudo-normals.
        pseudo = np.zeros_like(v)
        for k in range(3):
            u = corners[:, (k + 1) % 3] - corners[:, k]
            w = corners[:, (k + 2) % 3] - corners[:, k]
            cos = np.einsum("ta,ta->t", _unit(u), _unit(w))
            angle = np.arccos(np.clip(cos, -1.0, 1.0))
            np.add.at(pseudo, t[:, k], angle[:, None] * self._normal)
        self._vertex_pseudo = pseudo
        self._facets = group_planes(corners, self._normal, self.extent)
        plane = self._facets.plane
        pn = self._facets.normal
        # Output normals: the normalised sum of the distinct planes at an edge or a vertex.
        p0, p1 = plane[self._sides[:, 0]], plane[self._sides[:, 1]]
        self._edge_normal = _unit(pn[p0] + pn[p1])
        pairs = np.unique(np.column_stack([t.reshape(-1), np.repeat(plane, 3)]), axis=0)
        vertex_normal = np.zeros_like(v)
        np.add.at(vertex_normal, pairs[:, 0], pn[pairs[:, 1]])
        self._vertex_normal = _unit(vertex_normal)
        self._nearest = Nearest(corners)

    def __repr__(self) -> str:
        return (
            f"Surface({len(self.vertices)} vertices, {len(self.triangles)} triangles, "
            f"volume={self._volume:.6g})"
        )

    @property
    def measure(self) -> float:
        """The enclosed volume (class docstring)."""
        return self._volume

    @property
    def facets(self) -> Facets:
        """The triangles, grouped into planes (``group_planes``:
        a cube's 12 triangles make 6 planes)."""
        return self._facets

    def _nearest_point(
        self, x: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
        dist, tri, bary = self._nearest(x)
        closest = np.einsum("qk,qka->qa", bary, self.vertices[self.triangles[tri]])
        return dist, closest, tri, bary

    def distance(self, points: ArrayLike) -> NDArray[np.float64]:
        """phi at ``points`` (Q, 3), (Q,) (class docstring)."""
        x = self._points(points)
        dist, closest, tri, bary = self._nearest_point(x)
        pseudo = self._feature(
            tri, bary == 0.0, self._normal, self._edge_pseudo, self._vertex_pseudo
        )
        outside = np.einsum("qa,qa->q", x - closest, pseudo) > 0
        return np.where(outside, dist, -dist)

    def _feature(
        self,
        tri: NDArray[np.int64],
        zero: NDArray[np.bool_],
        face: NDArray[np.float64],
        edge: NDArray[np.float64],
        vertex: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """Per point, the row of ``face`` (T, 3), ``edge`` (E, 3) or ``vertex`` (V, 3) of the
        feature of triangle ``tri`` its closest point lies in: no zero barycentric coordinate, the
        face; one, the opposite edge; two, the remaining vertex."""
        count = zero.sum(axis=1)
        out = face[tri].copy()
        on_edge = count == 1
        k = np.argmax(zero[on_edge], axis=1)
        out[on_edge] = edge[self._edge[tri[on_edge], k]]
        at_vertex = count == 2
        k = np.argmin(zero[at_vertex], axis=1)
        out[at_vertex] = vertex[self.triangles[tri[at_vertex], k]]
        return out

    def closest(self, points: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The nearest point of the nearest triangle and the outward normal there: the plane's
        normal in a face, the normalised sum of the distinct planes' normals on an edge or at a
        vertex (within :data:`~anisph.core.domains.polygon.FEATURE_TOL` of the extent)."""
        x = self._points(points)
        _, closest, tri, bary = self._nearest_point(x)
        tol = FEATURE_TOL * self.extent / self._longest[tri]
        plane_normal = self._facets.normal[self._facets.plane]
        normal = self._feature(
            tri, bary <= tol[:, None], plane_normal, self._edge_normal, self._vertex_normal
        )
        return closest, normal

    def sample_boundary(self, spacing: Spacing) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Corners, creases and faces at about ``spacing``.

        The corners (vertices where the number of sharp edges, ``SHARP``, is not two or the
        two turn by more than ``SHARP``) all; the creases (chains of sharp edges between
        corners, or closed) at the local spacing or closer
        (``stations``); then candidates on the faces - each
        plane's lattice at its spacing first, in lattice order, then points at a third of the local
        spacing in every triangle, in random order (seed 0) - kept unless a point already kept
        lies within ``RADIUS`` local spacings
        (``thin_dense``).
        Normals: the vertex, edge and plane normals of :meth:`closest`.
        """
        spacing = check_spacing(spacing)
        sharp = np.einsum("ea,ea->e", *self._normal[self._sides].transpose(1, 0, 2)) < math.cos(
            math.radians(SHARP)
        )
        corners, chains = self._creases(sharp)
        fixed_pts = [self.vertices[corners]]
        fixed_nrm = [self._vertex_normal[corners]]
        for path, edges, closed in chains:
            pts, seg = _along(self.vertices[path], spacing, closed)
            fixed_pts.append(pts)
            fixed_nrm.append(self._edge_normal[edges[seg]])
        lattice_pts, lattice_nrm = self._plane_lattices(spacing)
        dense_pts, dense_nrm = self._dense(spacing)
        points = np.concatenate(fixed_pts + [lattice_pts, dense_pts])
        normals = np.concatenate(fixed_nrm + [lattice_nrm, dense_nrm])
        nfixed = sum(len(p) for p in fixed_pts)
        rng = np.random.default_rng(0)
        priority = np.concatenate(
            [
                np.full(nfixed, np.inf),
                2.0 - np.arange(len(lattice_pts)) / max(1, len(lattice_pts)),
                rng.random(len(dense_pts)),
            ]
        )
        local = spacing_at(spacing, points)
        keep = thin_dense(points, RADIUS * local, priority, float(local.min()) / 3.0)
        return points[keep], normals[keep]

    def _creases(
        self, sharp: NDArray[np.bool_]
    ) -> tuple[NDArray[np.int64], list[tuple[NDArray[np.int64], NDArray[np.int64], bool]]]:
        """The corner vertices, and the chains of sharp edges as (vertex path, edge per segment,
        closed)."""
        edges = np.flatnonzero(sharp)
        incident: dict[int, list[int]] = {}
        for e in edges:
            for vtx in self._ends[e]:
                incident.setdefault(int(vtx), []).append(int(e))
        cos_sharp = math.cos(math.radians(SHARP))
        corner = set()
        for vtx, es in incident.items():
            if len(es) != 2:
                corner.add(vtx)
                continue
            others = [
                int(self._ends[e][0] if self._ends[e][1] == vtx else self._ends[e][1]) for e in es
            ]
            into = self.vertices[vtx] - self.vertices[others[0]]
            out = self.vertices[others[1]] - self.vertices[vtx]
            if into @ out < cos_sharp * np.linalg.norm(into) * np.linalg.norm(out):
                corner.add(vtx)
        seen: set[int] = set()
        chains = []

        def walk(start: int, first: int) -> tuple[list[int], list[int]]:
            path, used = [start], []
            vtx, e = start, first
            while True:
                seen.add(e)
                used.append(e)
                a, b = (int(x) for x in self._ends[e])
                vtx = b if a == vtx else a
                path.append(vtx)
                if vtx in corner or vtx == start:
                    return path, used
                nxt = [f for f in incident[vtx] if f not in seen]
                if not nxt:
                    return path, used
                e = nxt[0]

        for c in sorted(corner):
            for e in incident[c]:
                if e not in seen:
                    path, used = walk(c, e)
                    chains.append((np.array(path), np.array(used), False))
        for e in edges:
            if int(e) not in seen:
                start = int(self._ends[e][0])
                path, used = walk(start, int(e))
                chains.append((np.array(path), np.array(used), path[-1] == path[0]))
        return np.array(sorted(corner), dtype=np.int64), chains

    def _plane_lattices(self, spacing: Spacing) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Each plane of area at least four spacings squared: its lattice (at the smallest spacing
        at its triangles' corners and centroids), the nodes on the plane's triangles."""
        facets = self._facets
        corners = self.vertices[self.triangles]
        probe = np.concatenate([corners, corners.mean(axis=1, keepdims=True)], axis=1)
        local = spacing_at(spacing, probe.reshape(-1, 3)).reshape(-1, 4).min(axis=1)
        area = np.bincount(facets.plane, weights=self._area, minlength=facets.count)
        smin = np.full(facets.count, np.inf)
        np.minimum.at(smin, facets.plane, local)
        candidates, owner = [np.zeros((0, 3))], [np.zeros(0, dtype=np.int64)]
        for p in np.flatnonzero(area >= 4.0 * smin**2):
            n = facets.normal[p]
            e1 = _unit(np.cross(n, np.eye(3)[np.argmin(np.abs(n))]))
            e2 = np.cross(n, e1)
            verts = corners[facets.plane == p].reshape(-1, 3)
            origin = verts[0]
            uv = (verts - origin) @ np.column_stack([e1, e2])
            lo, hi = uv.min(axis=0), uv.max(axis=0)
            steps = np.floor((hi - lo) / smin[p]).astype(np.int64) + 1
            check_count(float(np.prod(steps)), "the boundary")
            grid = np.meshgrid(
                *(lo[k] + smin[p] * np.arange(steps[k]) for k in range(2)), indexing="ij"
            )
            candidates.append(origin + grid[0].reshape(-1, 1) * e1 + grid[1].reshape(-1, 1) * e2)
            owner.append(np.full(grid[0].size, p))
        cand, plane = np.concatenate(candidates), np.concatenate(owner)
        dist, tri, _ = self._nearest(cand)
        on = (facets.plane[tri] == plane) & (dist <= COPLANAR * self.extent)
        return cand[on], facets.normal[plane[on]]

    def _dense(self, spacing: Spacing) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Points at about a third of the local spacing inside every triangle: the centroids of
        the upward half of its m^2 similar sub-triangles, m = ceil(3 * longest edge / spacing)."""
        corners = self.vertices[self.triangles]
        probe = np.concatenate([corners, corners.mean(axis=1, keepdims=True)], axis=1)
        local = spacing_at(spacing, probe.reshape(-1, 3)).reshape(-1, 4).min(axis=1)
        m = np.maximum(1, np.ceil(3.0 * self._longest / local)).astype(np.int64)
        check_count(float(np.sum(m * (m + 1) // 2)), "the boundary's candidates")
        plane_normal = self._facets.normal[self._facets.plane]
        points, normals = [], []
        for size in np.unique(m):
            tris = np.flatnonzero(m == size)
            i, j = np.triu_indices(size)
            j = j - i  # all (i, j) with i + j <= size - 1
            xi = (i + 1.0 / 3.0) / size
            eta = (j + 1.0 / 3.0) / size
            c = corners[tris]
            pts = (
                c[:, None, 0]
                + xi[None, :, None] * (c[:, None, 1] - c[:, None, 0])
                + eta[None, :, None] * (c[:, None, 2] - c[:, None, 0])
            )
            points.append(pts.reshape(-1, 3))
            normals.append(np.repeat(plane_normal[tris], len(xi), axis=0))
        return np.concatenate(points), np.concatenate(normals)

    def scaled(self, factors: ArrayLike) -> Surface:
        """The surface with vertices diag(``factors``) v."""
        return Surface(self.vertices * check_factors(factors, 3), self.triangles)


def _along(
    path: NDArray[np.float64], spacing: Spacing, closed: bool
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Points along the polyline ``path`` at the local spacing or closer, without its ends (a
    closed one: with its start once), and the segment each lies on."""
    seg_len = np.linalg.norm(np.diff(path, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])

    def locate(u: NDArray[np.float64]) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        seg = np.clip(np.searchsorted(cum, u, side="right") - 1, 0, len(seg_len) - 1)
        return seg, (u - cum[seg]) / seg_len[seg]

    def curve(u: NDArray[np.float64]) -> NDArray[np.float64]:
        seg, f = locate(u)
        return path[seg] + f[:, None] * (path[seg + 1] - path[seg])

    u = stations(float(cum[-1]), curve, spacing)
    u = u[:-1] if closed else u[1:-1]
    seg, _ = locate(u)
    return curve(u), seg


def _check_mesh(
    vertices: ArrayLike, triangles: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """The referenced vertices (coincident ones merged) and the triangles on them; ValueError
    naming the argument for a bad shape, an index out of range, a degenerate triangle or a surface
    that is not closed or not consistently oriented."""
    try:
        v = np.array(vertices, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError("vertices must be a (V, 3) array of numbers") from None
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"vertices must be a (V, 3) array, got shape {v.shape}")
    if not np.isfinite(v).all():
        raise ValueError("vertices must be finite")
    t = np.asarray(triangles)
    if t.ndim != 2 or t.shape[1] != 3 or len(t) < 4:
        raise ValueError(f"triangles must be a (T, 3) array with T >= 4, got shape {t.shape}")
    if not np.issubdtype(t.dtype, np.integer):
        raise ValueError(f"triangles must hold integer indices, got dtype {t.dtype}")
    t = t.astype(np.int64)
    if t.min() < 0 or t.max() >= len(v):
        raise ValueError(
            f"triangles: indices must lie in [0, {len(v)}), got [{t.min()}, {t.max()}]"
        )
    v, merged = np.unique(v, axis=0, return_inverse=True)
    t = merged.reshape(-1)[t]
    used, t = np.unique(t, return_inverse=True)
    v, t = v[used], t.reshape(-1, 3)
    c = v[t]
    extent = float(np.max(v.max(axis=0) - v.min(axis=0)))
    area = 0.5 * np.linalg.norm(np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]), axis=1)
    flat = area <= 1e-14 * extent**2
    if flat.any():
        raise ValueError(
            f"triangles: {int(flat.sum())} triangle(s) have zero area; first: triangle "
            f"{int(np.argmax(flat))}"
        )
    ends = np.sort(t[:, _OPPOSITE], axis=2).reshape(-1, 2)
    _, counts = np.unique(ends, axis=0, return_counts=True)
    if (counts != 2).any():
        raise ValueError(
            f"triangles: the surface is not closed ({int((counts == 1).sum())} edge(s) with one "
            f"triangle, {int((counts > 2).sum())} with more than two; every edge must be shared "
            "by exactly two)"
        )
    return v, t


def _signed_volumes(corners: NDArray[np.float64]) -> NDArray[np.float64]:
    """1/6 a . (b x c) of each triangle (a, b, c): the signed volumes of the tetrahedra with the
    origin, whose sum is the enclosed volume."""
    return np.einsum("ta,ta->t", corners[:, 0], np.cross(corners[:, 1], corners[:, 2])) / 6.0


def _orient(v: NDArray[np.float64], t: NDArray[np.int64]) -> NDArray[np.int64]:
    """The triangles of the closed surface (``v``, ``t``) oriented outward.

    Within each connected component, every triangle takes the orientation of its neighbour
    across a shared edge (traversed in opposite directions), propagated along a breadth-first
    tree (the parity of each path by pointer jumping); ValueError where that fails (a
    non-orientable surface). A component then faces out when it lies inside an even number of
    the others (winding number of one of its vertices, the sum of the solid angles of their
    triangles over 4 pi) and in otherwise (a cavity): its signed volume is made positive or
    negative accordingly.
    """
    n = len(t)
    directed = t[:, _OPPOSITE].reshape(-1, 2)
    _, edge = np.unique(np.sort(directed, axis=1), axis=0, return_inverse=True)
    sides = np.argsort(edge.reshape(-1), kind="stable").reshape(-1, 2)
    a, b = sides[:, 0] // 3, sides[:, 1] // 3
    same = (directed[sides[:, 0]] == directed[sides[:, 1]]).all(axis=1)
    graph = coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n)).tocsr()
    count, label = connected_components(graph, directed=False)
    key = np.minimum(a, b) * n + np.maximum(a, b)
    by_key = np.argsort(key)
    parent = np.arange(n)
    flip = np.zeros(n, dtype=bool)
    for c in range(count):
        root = int(np.argmax(label == c))
        order, pred = breadth_first_order(graph, root, directed=False)
        child = order[1:]
        parent[child] = pred[child]
        pair = np.minimum(child, pred[child]) * n + np.maximum(child, pred[child])
        flip[child] = same[by_key[np.searchsorted(key, pair, sorter=by_key)]]
    # flip[i] becomes the parity of the tree path from i to its root: pointer jumping.
    while (parent[parent] != parent).any():
        flip = flip ^ flip[parent]
        parent = parent[parent]
    t = np.where(flip[:, None], t[:, [0, 2, 1]], t)
    directed = t[:, _OPPOSITE].reshape(-1, 2)
    if len(np.unique(directed, axis=0)) < len(directed):
        raise ValueError("triangles: the surface is not orientable")
    corners = v[t]
    volume = np.bincount(label, weights=_signed_volumes(corners), minlength=count)
    depth = np.zeros(count, dtype=np.int64)
    if count > 1:
        probe = v[t[[int(np.argmax(label == c)) for c in range(count)], 0]]
        for c in range(count):
            winding = np.bincount(
                label, weights=_solid_angles(probe[c], corners), minlength=count
            ) / (4.0 * np.pi)
            inside = np.abs(winding) > 0.5
            inside[c] = False
            depth[c] = int(inside.sum())
    wrong = (volume > 0) != (depth % 2 == 0)
    return np.where(wrong[label][:, None], t[:, [0, 2, 1]], t)


def _solid_angles(p: NDArray[np.float64], corners: NDArray[np.float64]) -> NDArray[np.float64]:
    """The signed solid angle of each triangle seen from ``p``: 2 atan2(a . (b x c), |a||b||c| +
    (a . b)|c| + (a . c)|b| + (b . c)|a|) with a, b, c the corners relative to p (Van Oosterom
    and Strackee)."""
    r = corners - p
    a, b, c = r[:, 0], r[:, 1], r[:, 2]
    la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
    dot = lambda x, y: np.einsum("ta,ta->t", x, y)  # noqa: E731
    top = dot(a, np.cross(b, c))
    bottom = la * lb * lc + dot(a, b) * lc + dot(a, c) * lb + dot(b, c) * la
    return 2.0 * np.arctan2(top, bottom)
