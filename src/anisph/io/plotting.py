"""Figures of particle data with matplotlib's Agg backend, without pyplot (no global figure state).

Every function builds on a :class:`matplotlib.figure.Figure` of its own; :func:`save` writes one.
Building blocks: :func:`scalar_map` (a colour map of values on scattered 2D points, Gouraud-shaded
on their Delaunay triangulation), :func:`arrows` (a quiver of vectors on an evenly spread
subsample), :func:`mid_slice` (the particles of a 3D cloud nearest to its mid-plane);
:func:`plot_solution` composes them (2D: pressure and flux arrows; 3D: the mid-plane z slice; 1D:
pressure and flux lines).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import ArrayLike, NDArray

from ..system.options import eta_text

MAX_ARROWS = 324
"""Default largest number of flux arrows of a 2D plot (one per cell of an 18 x 18 grid)."""


def new_figure(
    width: float = 6.4, height: float = 5.2, ncols: int = 1
) -> tuple[Figure, list[Axes]]:
    """A Figure with an Agg canvas and ``ncols`` axes side by side."""
    fig = Figure(figsize=(width * ncols, height), layout="constrained")
    FigureCanvasAgg(fig)
    axes = [fig.add_subplot(1, ncols, k + 1) for k in range(ncols)]
    return fig, axes


def save(fig: Figure, path: str | os.PathLike[str], dpi: int = 120) -> Path:
    """Write ``fig`` to ``path`` (format by suffix, e.g. .png, .pdf, .svg) and return the path."""
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    return path


def scalar_map(
    ax: Axes, points: ArrayLike, values: ArrayLike, label: str = "", cmap: str = "viridis"
) -> Any:
    """Colour map of ``values`` (N,) on 2D ``points`` (N, 2) with a colour bar; returns the
    mappable."""
    pts = np.asarray(points, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"points must be (N, 2), got shape {pts.shape}")
    if v.shape != (pts.shape[0],):
        raise ValueError(f"values must have shape ({pts.shape[0]},), got {v.shape}")
    if len(pts) >= 3 and np.linalg.matrix_rank(pts[1:] - pts[0]) == 2:
        mappable = ax.tripcolor(pts[:, 0], pts[:, 1], v, shading="gouraud", cmap=cmap)
    else:
        mappable = ax.scatter(pts[:, 0], pts[:, 1], c=v, cmap=cmap, s=12)
    ax.figure.colorbar(mappable, ax=ax, label=label)
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    return mappable


def spread_subsample(points: ArrayLike, count: int = MAX_ARROWS) -> NDArray[np.intp]:
    """Indices of at most ``count`` points spread evenly: in each cell of a k^d grid over the
    bounding box (k = floor(count^(1/d))), the point nearest to the cell's centre."""
    pts = np.asarray(points, dtype=np.float64)
    if count < 1:
        raise ValueError(f"count must be >= 1, got {count}")
    if len(pts) <= count:
        return np.arange(len(pts))
    d = pts.shape[1]
    k = max(int(np.floor(count ** (1.0 / d) + 1e-9)), 1)
    lo = pts.min(axis=0)
    ext = np.where(pts.max(axis=0) > lo, pts.max(axis=0) - lo, 1.0)
    scaled = (pts - lo) / ext * k
    cell = np.minimum(scaled.astype(np.int64), k - 1)
    offset = np.linalg.norm(scaled - (cell + 0.5), axis=1)
    key = np.ravel_multi_index(tuple(cell.T), (k,) * d)
    order = np.lexsort((offset, key))
    first = np.unique(key[order], return_index=True)[1]
    return np.sort(order[first])


def arrows(
    ax: Axes, points: ArrayLike, vectors: ArrayLike, count: int = MAX_ARROWS, color: str = "white"
) -> Any:
    """Quiver of 2D ``vectors`` at ``points`` on an even subsample of at most ``count`` of them."""
    pts = np.asarray(points, dtype=np.float64)
    vec = np.asarray(vectors, dtype=np.float64)
    if vec.shape != pts.shape or pts.shape[1] != 2:
        raise ValueError(f"points and vectors must both be (N, 2), got {pts.shape} and {vec.shape}")
    idx = spread_subsample(pts, count)
    return ax.quiver(
        pts[idx, 0],
        pts[idx, 1],
        vec[idx, 0],
        vec[idx, 1],
        color=color,
        pivot="mid",
        edgecolor="black",
        linewidth=0.3,
    )


def mid_slice(points: ArrayLike, spacing: float, axis: int = 2) -> NDArray[np.bool_]:
    """Mask of the particles within spacing / 2 of the layer nearest to the mid-plane of
    ``axis``."""
    pts = np.asarray(points, dtype=np.float64)
    coord = pts[:, axis]
    middle = 0.5 * (coord.min() + coord.max())
    nearest = coord[np.argmin(np.abs(coord - middle))]
    return np.abs(coord - nearest) <= 0.5 * spacing


def plot_solution(
    solution: Any,
    path: str | os.PathLike[str] | None = None,
    title: str | None = None,
    max_arrows: int = MAX_ARROWS,
) -> Figure:
    """Figure of a :class:`~anisph.system.solution.Solution`; written to ``path`` when given.

    2D: pressure colour map with flux arrows; 3D: the same on the slice of particles nearest the
    mid-plane z = (z_min + z_max) / 2; 1D: pressure and flux against x (with the exact solution
    when the problem knows it).
    """
    cloud = solution.cloud
    d = cloud.dim
    pts = cloud.points
    p = np.asarray(solution.pressure)
    u = np.asarray(solution.flux)
    heading = title if title is not None else (solution.problem.name or "solution")
    if d == 1:
        fig, (ax_p, ax_u) = new_figure(width=5.0, height=4.0, ncols=2)
        order = np.argsort(pts[:, 0])
        x = pts[order, 0]
        ax_p.plot(x, p[order], ".-", label="p_h")
        ax_u.plot(x, u[order, 0], ".-", label="u_h")
        exact_p = solution.problem.exact_pressure
        exact_u = solution.problem.exact_flux
        if callable(exact_p):
            ax_p.plot(x, np.asarray(exact_p(pts))[order], "k--", label="exact")
        if callable(exact_u):
            ax_u.plot(x, np.asarray(exact_u(pts))[order, 0], "k--", label="exact")
        for ax, name in ((ax_p, "pressure"), (ax_u, "flux")):
            ax.set_xlabel("x")
            ax.set_ylabel(name)
            ax.legend()
        fig.suptitle(heading)
    else:
        fig, (ax,) = new_figure()
        if d == 3:
            mask = mid_slice(pts, cloud.spacing)
            heading += f" (slice z = {pts[mask, 2].mean():.4g})"
        else:
            mask = np.ones(cloud.n, dtype=bool)
        scalar_map(ax, pts[mask, :2], p[mask], label="pressure")
        arrows(ax, pts[mask, :2], u[mask, :2], count=max_arrows)
        ax.set_title(heading)
    if path is not None:
        save(fig, path)
    return fig


def _annotate(ax: Axes, texts: list[list[str]], colours: NDArray[np.float64]) -> None:
    """Write texts[i][j] on cell (i, j) of an image, dark on light cells and light on dark ones."""
    for i, row in enumerate(texts):
        for j, text in enumerate(row):
            ax.text(
                j,
                i,
                text,
                ha="center",
                va="center",
                fontsize=7,
                color="white" if colours[i, j] > 0.6 else "black",
            )


def sweep_heatmap(result: Any, scheme: str, path: str | os.PathLike[str] | None = None) -> Figure:
    """Heat maps of one scheme of a :class:`~anisph.analysis.sweep.SweepResult`: ratio x angle ->
    wrong-sign share, DMP overshoot.

    Left: the share of positive off-diagonals of A (annotated in %). Right: the overshoot
    max(umax - 1, -umin, 0), annotated with it and the violation count (and, for rows that fell back
    to NNLS stencils, ``fb`` and their count). Written to ``path`` when given.
    """
    s = result.scheme_index(scheme)
    share = np.asarray(result.wrong_sign_fraction[s], dtype=np.float64)
    over = np.asarray(result.overshoot[s], dtype=np.float64)
    violations = np.asarray(result.violations[s])
    fallback = np.asarray(result.fallback[s])
    fig, (ax_w, ax_o) = new_figure(width=5.2, height=4.2, ncols=2)
    top = float(over.max()) if over.max() > 0 else 1.0
    panels = (
        (ax_w, share, 0.0, 1.0, "Blues", "wrong-sign share of A"),
        (ax_o, over, 0.0, top, "Reds", "DMP overshoot max(umax - 1, -umin, 0)"),
    )
    for ax, data, lo, hi, cmap, label in panels:
        image = ax.imshow(data, origin="lower", cmap=cmap, vmin=lo, vmax=hi, aspect="auto")
        fig.colorbar(image, ax=ax, label=label)
        ax.set_xticks(range(len(result.angles)), [f"{a:g}" for a in result.angles])
        ax.set_yticks(range(len(result.ratios)), [f"{r:g}" for r in result.ratios])
        ax.set_xlabel("angle of the principal direction (deg)")
        ax.set_ylabel("anisotropy ratio")
    _annotate(ax_w, [[f"{100 * v:.1f}%" for v in row] for row in share], share)
    texts = [
        [
            f"{over[i, j]:.1e}\n{violations[i, j]} viol"
            + (f"\nfb {fallback[i, j]}" if fallback[i, j] else "")
            for j in range(over.shape[1])
        ]
        for i in range(over.shape[0])
    ]
    _annotate(ax_o, texts, over / top)
    ax_w.set_title("M-matrix sign pattern")
    ax_o.set_title("discrete maximum principle")
    fig.suptitle(
        f"{scheme}: {result.case}, K = R diag(1, 1/ratio) R^T, n = {result.n}, "
        f"eta = {eta_text(result.eta)}"
    )
    if path is not None:
        save(fig, path)
    return fig


def plot_violations(
    solution: Any, report: Any, path: str | os.PathLike[str] | None = None, title: str | None = None
) -> Figure:
    """Scatter of a 2D solution coloured by pressure, the particles of a
    :class:`~anisph.analysis.monotonicity.maximum_principle.DMPReport` marked red.

    The colour scale spans the pressure's own range, so under- and overshoots show at its ends.
    Written to ``path`` when given.
    """
    cloud = solution.cloud
    if cloud.dim != 2:
        raise ValueError(f"plot_violations needs a 2D cloud, got dim = {cloud.dim}")
    pts = cloud.points
    p = np.asarray(solution.pressure, dtype=np.float64)
    bad = np.asarray(report.indices)
    fig, (ax,) = new_figure()
    size = float(np.clip(2.4e4 / cloud.n, 2.0, 40.0))
    mappable = ax.scatter(pts[:, 0], pts[:, 1], c=p, cmap="viridis", s=size, linewidths=0)
    fig.colorbar(mappable, ax=ax, label="pressure")
    if bad.size:
        ax.scatter(
            pts[bad, 0],
            pts[bad, 1],
            s=3 * size + 8,
            facecolors="none",
            edgecolors="red",
            linewidths=1.0,
            label=f"{bad.size} outside [{report.lower:g}, {report.upper:g}]",
        )
        ax.legend(loc="upper right", fontsize=8, framealpha=0.8)
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    heading = title if title is not None else (solution.problem.name or "solution")
    ax.set_title(f"{heading}\nu in [{report.umin:.4g}, {report.umax:.4g}], {bad.size} violation(s)")
    if path is not None:
        save(fig, path)
    return fig


def plot_convergence(table: Any, path: str | os.PathLike[str] | None = None) -> Figure:
    """Log-log e_p and e_u against h of a convergence table
    (:class:`anisph.analysis.convergence.TalkTable`).

    One panel per tensor, one colour per distribution, the fitted slopes in the legend; written to
    ``path`` if given.
    """
    tensors = list(dict.fromkeys(study.tensor for study in table.studies))
    distributions = list(dict.fromkeys(study.distribution for study in table.studies))
    colours = dict(
        zip(distributions, ("tab:blue", "tab:orange", "tab:red", "tab:green", "tab:purple"))
    )
    fig, axes = new_figure(5.5, 4.8, ncols=len(tensors))
    for ax, tensor in zip(axes, tensors):
        for study in table.studies:
            if study.tensor != tensor:
                continue
            h = [row.h for row in study.errors]
            c = colours.get(study.distribution, "black")
            ax.loglog(
                h,
                [row.e_p for row in study.errors],
                "o-",
                color=c,
                label=f"{study.distribution} p: alpha={study.rates['p']:.2f}",
            )
            ax.loglog(
                h,
                [row.e_u for row in study.errors],
                "s--",
                color=c,
                mfc="none",
                label=f"{study.distribution} u: alpha={study.rates['u']:.2f}",
            )
        ax.set_title(f"tensor {tensor}, {table.settings['scheme']}")
        ax.set_xlabel("h = dx")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("relative L2 error")
    if path is not None:
        save(fig, path, dpi=110)
    return fig


def plot_irregularity(result: Any, path: str | os.PathLike[str] | None = None) -> Figure:
    """Four panels of an irregularity study against the jitter amplitude, one colour per scheme
    (``result``: :class:`anisph.analysis.irregularity.IrregularityResult`).

    e_p and e_u on the finest level, the fitted rates alpha_p (solid) and alpha_u (dashed), and
    sigma_min of the system on the finest level where it was computed (amplitude 0: the lattice):
    the median over the seeds as a line, min to max as a band. Written to ``path`` when given.
    """
    fig = Figure(figsize=(11.0, 8.4), layout="constrained")
    FigureCanvasAgg(fig)
    ax_p, ax_u, ax_r, ax_s = (fig.add_subplot(2, 2, k + 1) for k in range(4))
    colours = [f"C{k}" for k in range(10)]
    finest = len(result.levels) - 1
    stable = len(result.stability_levels) - 1

    def band(ax: Axes, x: list[float], spreads: list[Any], colour: str, style: str) -> Any:
        med = [np.nan if s.median is None else s.median for s in spreads]
        lo = [np.nan if s.min is None else s.min for s in spreads]
        hi = [np.nan if s.max is None else s.max for s in spreads]
        ax.fill_between(x, lo, hi, color=colour, alpha=0.15, linewidth=0)
        return ax.plot(x, med, style, color=colour, markersize=4)[0]

    handles, labels = [], []
    for k, scheme in enumerate(result.schemes):
        rows = [result.summary_of(scheme, a) for a in result.amplitudes]
        x = list(result.amplitudes)
        c = colours[k % len(colours)]
        handles.append(band(ax_p, x, [r.e_p[finest] for r in rows], c, "o-"))
        band(ax_u, x, [r.e_u[finest] for r in rows], c, "o-")
        band(ax_r, x, [r.alpha_p for r in rows], c, "o-")
        band(ax_r, x, [r.alpha_u for r in rows], c, "s--")
        if stable >= 0:
            band(ax_s, x, [r.sigma_min[stable] for r in rows], c, "o-")
        failed = sum(r.failed for r in rows)
        labels.append(scheme + (f" ({failed} failed)" if failed else ""))
    n_fine = result.levels[finest]
    for ax, name in ((ax_p, "e_p"), (ax_u, "e_u")):
        ax.set_yscale("log")
        ax.set_ylabel(f"{name}, relative L2 (n = {n_fine})")
    ax_r.set_ylabel("fitted rate: alpha_p (solid), alpha_u (dashed)")
    ax_r.set_ylim(-1.0, 3.0)
    ax_r.axhline(2.0, color="grey", linewidth=0.6, linestyle=":")
    if stable >= 0:
        ax_s.set_yscale("log")
        ax_s.set_ylabel(f"sigma_min(A), n = {result.stability_levels[stable]}")
    else:
        ax_s.text(0.5, 0.5, "sigma_min not computed", ha="center", transform=ax_s.transAxes)
    levels = ",".join(map(str, result.levels))
    ax_p.set_title(f"pressure error, finest level (levels {levels})")
    ax_u.set_title("flux error, finest level")
    ax_r.set_title("rates of e = C h^alpha over the levels")
    ax_s.set_title("stability: smallest singular value of the system")
    for ax in (ax_p, ax_u, ax_r, ax_s):
        ax.set_xlabel("jitter amplitude (units of dx)")
        ax.grid(True, which="both", alpha=0.3)
    fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 4), fontsize=9)
    eta = eta_text(result.eta)
    fig.suptitle(
        f"particle irregularity: {result.case} (tensor {result.tensor}), median and min-max over "
        f"{len(result.seeds)} seed(s), eta {eta}, {result.volumes} volumes"
    )
    if path is not None:
        save(fig, path, dpi=110)
    return fig
