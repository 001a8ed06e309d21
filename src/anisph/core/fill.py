"""Particle clouds that fill a domain (:func:`fill`): any :class:`~anisph.core.domains.Domain`,
a constant or a graded spacing."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import Delaunay, cKDTree

from .cloud import ParticleCloud
from .domains import Domain, Implicit, Spacing
from .domains._sampling import check_count, check_spacing, spacing_at, thin
from .domains.implicit import LIPSCHITZ

SUBSAMPLES = {2: 6, 3: 4}
"""Sub-samples per axis of a lattice cell near the boundary, whose shares make the volumes there
(2D, 3D); even, so that none lies on a plane of lattice nodes (a box's face)."""

RADIUS = 0.85
"""A graded cloud keeps no two particles closer than this many local spacings."""

JOGGLE = 1e-7
"""Random offset, in spacings, of the 3D points that Qhull triangulates for the lumped mass: the
boundary's points lie on the surface, whose co-sphericity slows Qhull."""

ROOT_BLOCKS = 8
"""The lattice search starts from blocks of about 1 / ROOT_BLOCKS of the lattice per axis."""


def fill(
    domain: Domain,
    spacing: Spacing,
    jitter: float = 0.0,
    seed: int | None = 0,
    *,
    boundary: bool = True,
) -> ParticleCloud:
    """A particle cloud filling ``domain`` at ``spacing``.

    Constant spacing s: the nodes lower + i s of a lattice over the bounding box, moved by
    U(-jitter, jitter) s per axis, are the interior particles where phi < -s / 2; the boundary
    particles are ``domain.sample_boundary(s)`` with their normals, and interior particles closer
    than s / 2 to one are dropped. Volumes tile the domain: a particle whose cell (the lattice
    cell centred on its node) lies farther than a cell diagonal inside the boundary keeps s^d;
    the rest of |Omega| goes to the others (the particles of the cells near the boundary and the
    boundary particles) in proportion to the sub-samples (:data:`SUBSAMPLES` per axis of each
    such cell, those inside the domain) nearest to each: sum V = |Omega|. A particle that no
    sub-sample reaches counts one.

    Callable spacing s(x) (graded): candidates on a lattice at the smallest spacing s_min (over a
    coarse lattice, and over the candidates themselves), coarsened by powers of two in blocks
    where s allows (the candidates' spacing in (s / 2, s]), moved by U(-jitter, jitter) times
    their local lattice spacing, kept where phi < -s(x) / 2, then thinned with the boundary
    particles (kept first) to a Poisson-disc set: no two closer than ``RADIUS``
    min(s(x_i), s(x_j)) (``thin``, random order). Volumes:
    the lumped P1 mass of the Delaunay triangulation of all particles without its simplices
    whose centroid lies outside the domain, 1 / (d + 1) of each simplex's volume to each of its
    vertices.

    Parameters
    ----------
    domain : Domain
    spacing : float or callable (Q, d) -> (Q,)
        Positive and finite.
    jitter : float in [0, 0.5)
    seed : int or None
        The same seed gives the same cloud.
    boundary : bool, keyword-only
        False: no boundary particles (their volume goes to the interior ones near the boundary).

    Returns
    -------
    ParticleCloud
        Interior particles, then boundary particles (``boundary`` mask, outward unit
        ``normals``), ``volumes`` as above, ``spacing`` s (graded: mean(V)^(1/d)), ``domain``.

    Raises
    ------
    TypeError
        ``domain`` is not a Domain.
    ValueError
        A bad ``spacing`` or ``jitter``; a cloud of more than
        ``MAX_POINTS`` particles; no interior particle.
    """
    if not isinstance(domain, Domain):
        raise TypeError(f"domain must be a Domain, got {type(domain).__name__}")
    spacing = check_spacing(spacing)
    try:
        a = float(jitter)
    except (TypeError, ValueError):
        raise ValueError(f"jitter must be a number in [0, 0.5), got {jitter!r}") from None
    if not (0.0 <= a < 0.5):
        raise ValueError(f"jitter must lie in [0, 0.5), got {jitter!r}")
    rng = np.random.default_rng(seed)
    lip = LIPSCHITZ if isinstance(domain, Implicit) else 1.0
    if callable(spacing):
        return _graded(domain, spacing, a, rng, boundary, lip)
    return _uniform(domain, spacing, a, rng, boundary, lip)


def _uniform(
    domain: Domain,
    s: float,
    jitter: float,
    rng: np.random.Generator,
    with_boundary: bool,
    lip: float,
) -> ParticleCloud:
    d = domain.dim
    check_count(domain.measure / s**d, "the cloud")
    half = 0.5 * math.sqrt(d) * s
    counts = np.floor((domain.upper - domain.lower) / s + 0.5).astype(np.int64) + 1
    index, phi = _classify(domain, s, counts, lip, deep=-3.0 * half, touch=half)
    deep = np.isneginf(phi)
    nodes = domain.lower + index * s
    x = nodes.copy()
    if jitter:
        x += rng.uniform(-jitter, jitter, size=x.shape) * s
    band = np.flatnonzero(~deep)
    phi_x = phi[band] if not jitter else domain.distance(x[band])
    keep = deep.copy()
    keep[band] = phi_x < -0.5 * s
    if with_boundary:
        bpts, bnrm = domain.sample_boundary(s)
        inner = band[keep[band]]
        if len(inner) and len(bpts):
            gap, _ = cKDTree(bpts).query(x[inner], distance_upper_bound=0.5 * s)
            keep[inner[gap < 0.5 * s]] = False
    else:
        bpts, bnrm = np.zeros((0, d)), np.zeros((0, d))
    if not keep.any():
        raise ValueError(f"spacing {s}: the domain holds no interior particle at this spacing")
    owners = np.concatenate([x[band[keep[band]]], bpts])
    volumes = np.full(len(x), s**d)
    share = _band_shares(domain, nodes[band], phi[band], s, owners, lip)
    area = domain.measure - float(deep.sum()) * s**d
    if area <= 0:
        raise ValueError(
            f"domain: its measure {domain.measure:.6g} does not exceed the volume of the lattice "
            "cells deep inside it"
        )
    share *= area / share.sum()
    inner = band[keep[band]]
    volumes[inner] = share[: len(inner)]
    return _cloud(domain, x[keep], volumes[keep], bpts, bnrm, share[len(inner) :], s)


def _classify(
    domain: Domain,
    s: float,
    counts: NDArray[np.int64],
    lip: float,
    deep: float,
    touch: float,
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """The lattice nodes lower + i s (0 <= i < ``counts``) with phi < ``touch``, in raster order:
    their indices (N, d) and phi, -inf for the nodes with phi < ``deep`` (not evaluated there).

    Blocks of 2^L nodes per axis are decided from phi at their centre c and their half-diagonal
    rho: all deep where phi(c) + lip rho < ``deep``, all out where phi(c) - lip rho >= ``touch``,
    else halved; single nodes by their own phi.
    """
    d = domain.dim
    level = max(0, math.ceil(math.log2(max(1.0, float(counts.max()) / ROOT_BLOCKS))))
    grid = np.meshgrid(*(np.arange(math.ceil(c / 2**level)) for c in counts), indexing="ij")
    start = np.stack([g.reshape(-1) for g in grid], axis=1) * 2**level
    deep_parts: list[tuple[NDArray[np.int64], int]] = []
    nodes, values = [], []
    corners = np.stack(np.meshgrid(*([[0, 1]] * d), indexing="ij"), axis=-1).reshape(-1, d)
    while len(start):
        size = 2**level
        centre = domain.lower + (start + 0.5 * (size - 1)) * s
        phi = domain.distance(centre)
        if size == 1:
            inside = phi < touch
            nodes.append(start[inside])
            values.append(np.where(phi[inside] < deep, -np.inf, phi[inside]))
            break
        rho = 0.5 * math.sqrt(d) * (size - 1) * s
        all_deep = phi + lip * rho < deep
        deep_parts.append((start[all_deep], size))
        open_ = ~all_deep & (phi - lip * rho < touch)
        level -= 1
        child = (start[open_][:, None] + corners[None] * 2**level).reshape(-1, d)
        start = child[(child < counts).all(axis=1)]
        check_count(float(len(start)), "the lattice search")
    for blocks, size in deep_parts:
        nodes.append(_expand(blocks, size, counts))
        values.append(np.full(len(nodes[-1]), -np.inf))
    index = np.concatenate(nodes) if nodes else np.zeros((0, d), dtype=np.int64)
    value = np.concatenate(values) if values else np.zeros(0)
    order = np.argsort(np.ravel_multi_index(index.T, counts), kind="stable")
    return index[order], value[order]


def _expand(blocks: NDArray[np.int64], size: int, counts: NDArray[np.int64]) -> NDArray[np.int64]:
    """The nodes of the blocks of ``size``^d nodes starting at ``blocks`` (B, d), within
    ``counts``."""
    d = blocks.shape[1]
    offsets = np.stack(np.meshgrid(*([np.arange(size)] * d), indexing="ij"), axis=-1)
    part = (blocks[:, None] + offsets.reshape(-1, d)[None]).reshape(-1, d)
    return part[(part < counts).all(axis=1)]


def _band_shares(
    domain: Domain,
    nodes: NDArray[np.float64],
    phi: NDArray[np.float64],
    s: float,
    owners: NDArray[np.float64],
    lip: float,
) -> NDArray[np.float64]:
    """Sub-samples of the cells at ``nodes`` inside the domain, counted at their nearest owner
    (at least one each): (len(owners),). Only the cells that phi at their node says the boundary
    may cross (|phi| <= lip times the half-diagonal) have their sub-samples' phi evaluated."""
    d = domain.dim
    k = SUBSAMPLES[d]
    ticks = (np.arange(k) + 0.5) / k - 0.5
    offsets = np.stack(np.meshgrid(*([ticks] * d), indexing="ij"), axis=-1).reshape(-1, d) * s
    straddle = np.abs(phi) <= lip * 0.5 * math.sqrt(d) * s
    full = nodes[~straddle & (phi < 0)]
    cut = (nodes[straddle][:, None] + offsets[None]).reshape(-1, d)
    cut = cut[domain.distance(cut) < 0] if len(cut) else cut
    samples = np.concatenate([(full[:, None] + offsets[None]).reshape(-1, d), cut])
    if not len(owners):
        raise ValueError("spacing: no particle near the boundary holds the volume there")
    _, owner = cKDTree(owners).query(samples, workers=-1)
    count = np.bincount(owner, minlength=len(owners)).astype(np.float64)
    return np.maximum(count, 1.0)


def _cloud(
    domain: Domain,
    interior: NDArray[np.float64],
    interior_volumes: NDArray[np.float64],
    bpts: NDArray[np.float64],
    bnrm: NDArray[np.float64],
    boundary_volumes: NDArray[np.float64],
    spacing: float | None,
) -> ParticleCloud:
    points = np.concatenate([interior, bpts])
    mask = np.zeros(len(points), dtype=bool)
    mask[len(interior) :] = True
    normals = np.zeros_like(points)
    normals[len(interior) :] = bnrm
    return ParticleCloud(
        points,
        volumes=np.concatenate([interior_volumes, boundary_volumes]),
        boundary=mask,
        spacing=spacing,
        normals=normals,
        domain=domain,
    )


def _graded(
    domain: Domain,
    spacing: Callable[..., NDArray[np.float64]],
    jitter: float,
    rng: np.random.Generator,
    with_boundary: bool,
    lip: float,
) -> ParticleCloud:
    d = domain.dim
    coarse = domain.extent / 32.0
    while True:
        counts = np.floor((domain.upper - domain.lower) / coarse + 0.5).astype(np.int64) + 1
        index, _ = _classify(domain, coarse, counts, lip, deep=-np.inf, touch=0.5 * coarse)
        if len(index):
            break
        # A domain thinner than the coarse lattice: halve it until it holds a node.
        coarse *= 0.5
    local = spacing_at(spacing, domain.lower + index * coarse)
    check_count(domain.measure * float(np.mean(local**-d)), "the cloud")
    smin, smax = float(local.min()), float(local.max())
    if with_boundary:
        bpts, bnrm = domain.sample_boundary(spacing)
    else:
        bpts, bnrm = np.zeros((0, d)), np.zeros((0, d))
    while True:
        x, step = _candidates(domain, spacing, smin, smax, lip)
        x = x + rng.uniform(-jitter, jitter, size=x.shape) * step[:, None]
        local = spacing_at(spacing, x)
        if not len(x) or local.min() >= 0.99 * smin:
            break
        smin = float(local.min())
    inside = domain.distance(x) < -0.5 * local
    x, local = x[inside], local[inside]
    if not len(x):
        raise ValueError("spacing: the domain holds no interior particle at this spacing")
    points = np.concatenate([bpts, x])
    radius = RADIUS * np.concatenate([spacing_at(spacing, bpts), local])
    priority = np.concatenate([np.full(len(bpts), np.inf), rng.random(len(x))])
    keep = thin(points, radius, priority)[len(bpts) :]
    x = x[keep]
    volumes = _lumped_mass(domain, np.concatenate([x, bpts]))
    return _cloud(domain, x, volumes[: len(x)], bpts, bnrm, volumes[len(x) :], None)


def _candidates(
    domain: Domain,
    spacing: Callable[..., NDArray[np.float64]],
    h: float,
    smax: float,
    lip: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Lattice nodes lower + i h, coarsened: in blocks of 2^L nodes per axis (2^L h <= s_max),
    a block whose smallest spacing over its corners and centre is s keeps the nodes of the
    sub-lattice of step 2^l, l = floor(log2(s / h)) (at most L); blocks outside the domain are
    dropped. Returns the nodes in raster order and their step 2^l h."""
    d = domain.dim
    levels = min(12, max(0, int(math.floor(math.log2(smax / h)))))
    block = 2**levels
    counts = np.floor((domain.upper - domain.lower) / h + 0.5).astype(np.int64) + 1
    coarse = -(-counts // block)
    # A block's nodes lie within sqrt(d) 2^L h of its first node, where _classify measures phi.
    index, _ = _classify(
        domain, h * block, coarse, lip, deep=-np.inf, touch=lip * math.sqrt(d) * h * block
    )
    if not len(index):
        return np.zeros((0, d)), np.zeros(0)
    corners = np.stack(np.meshgrid(*([[0.0, 1.0]] * d), indexing="ij"), axis=-1).reshape(-1, d)
    probe = np.concatenate([corners, np.full((1, d), 0.5)]) * (block - 1)
    where = domain.lower + (index[:, None] * block + probe[None]) * h
    local = spacing_at(spacing, where.reshape(-1, d)).reshape(len(index), -1).min(axis=1)
    level = np.clip(np.floor(np.log2(local / h)), 0, levels).astype(np.int64)
    check_count(float(np.sum((block // 2**level) ** d)), "the graded lattice")
    nodes, steps = [], []
    for lv in np.unique(level):
        stride = 2**lv
        ticks = np.arange(0, block, stride)
        offsets = np.stack(np.meshgrid(*([ticks] * d), indexing="ij"), axis=-1).reshape(-1, d)
        part = (index[level == lv][:, None] * block + offsets[None]).reshape(-1, d)
        part = part[(part < counts).all(axis=1)]
        nodes.append(part)
        steps.append(np.full(len(part), stride * h))
    index = np.concatenate(nodes)
    order = np.argsort(np.ravel_multi_index(index.T, counts), kind="stable")
    return domain.lower + index[order] * h, np.concatenate(steps)[order]


def _lumped_mass(domain: Domain, points: NDArray[np.float64]) -> NDArray[np.float64]:
    """V_I = 1 / (d + 1) of the volumes of the Delaunay simplices at I whose centroid lies inside
    ``domain``; ValueError where a particle has none. In 3D the triangulation is of the points
    moved by :data:`JOGGLE` spacings (fixed seed), the volumes of the exact points."""
    d = domain.dim
    shaken = points
    if d == 3:
        scale = (float(np.prod(domain.upper - domain.lower)) / len(points)) ** (1.0 / 3.0)
        shaken = points + JOGGLE * scale * np.random.default_rng(0).standard_normal(points.shape)
    simplices = Delaunay(shaken).simplices
    vertices = points[simplices]
    inside = domain.distance(vertices.mean(axis=1)) <= 0
    simplices, vertices = simplices[inside], vertices[inside]
    volume = np.abs(np.linalg.det(vertices[:, 1:] - vertices[:, :1])) / math.factorial(d)
    lumped = np.bincount(
        simplices.reshape(-1), weights=np.repeat(volume / (d + 1), d + 1), minlength=len(points)
    )
    if (lumped <= 0).any():
        raise ValueError(
            f"spacing: {int((lumped <= 0).sum())} particle(s) lie in no Delaunay simplex inside "
            "the domain (a spacing too coarse for its features)"
        )
    return lumped
