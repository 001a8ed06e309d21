"""Peers (issue 28): scikit-fem P1 and P2 with pyamg against anisph's default path, same nodes.

Problems: the seed problem ``get_case("seed", tensor="N")`` on the unit square (M = [[1.5, .5],
[.5, 1.5]], p = sin(pi x) sin(pi y)) and ``get_case("seed-3d")`` on the unit cube (M = R diag(3, 2,
1) R^T, p = sin(pi x) sin(pi y) sin(pi z)), Dirichlet data from p, the source g = -div(M grad p)
of the case. Clouds: ``anisph.jitter(anisph.lattice((n+1,) * d), 0.3, seed=0)`` (boundary
particles stay on the boundary).

- anisph: ``anisph.solve(case.problem(cloud))`` at every default (``--scheme`` names one);
  error e_p of :func:`anisph.errors` (sqrt(sum (p_h - p)^2 / sum p^2) over the particles); time
  of ``case.problem`` + ``anisph.solve``.
- P1 / P2 (scikit-fem): the Delaunay triangulation (tetrahedra in 3D) of the cloud's points
  (``scipy.spatial.Delaunay``; in 3D the flat tetrahedra Qhull leaves on the cube's coplanar face
  points are dropped), a(u, v) = int M grad u . grad v, l(v) = int g v with g at the quadrature
  points, u = p at the DOFs on the box's boundary (P2: p at its DOF locations, edge midpoints
  included), pyamg smoothed aggregation + CG to 1e-10 relative residual. Error: the same nodal
  norm sqrt(sum (u - p)^2 / sum p^2) over the mesh vertices (= the particles); time of mesh +
  assembly + solve.

Times are medians of ``--repeats`` runs in this process, the three methods interleaved.
Time-to-accuracy: for each method the log-log line through the two sizes that bracket an error
e* gives the time it needs to reach it (an extrapolation from the two nearest sizes where e* lies
outside the method's errors), for two e*: the finest anisph error and ``--target`` (1e-5, issue
28's); the ratios are anisph's time over P1's and over P2's.

scikit-fem is an optional extra (``pip install '.[bench]'``): without it the peers are skipped,
saying so, and anisph's rows are still printed. Writes ``benchmarks/results/peers.json``.
Usage::

    python -m benchmarks peers                 # 2D n = 16, 25, 50, ..., 400; 3D n = 10, 16, 24
    python -m benchmarks peers --large         # adds 2D n = 1000
    python -m benchmarks peers --sizes-2d 50 100 --sizes-3d 10 --repeats 1
    python -m benchmarks peers --scheme high-order --sizes-2d --sizes-3d 8 12 16 24
"""

from __future__ import annotations

import argparse
import gc
import math
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np
import pyamg
from numpy.typing import NDArray
from scipy.spatial import Delaunay

import anisph
from anisph.cases import get_case
from benchmarks.bench_core import environment, write_results

try:
    import skfem
    from skfem import Basis, BilinearForm, LinearForm, condense
except ImportError:
    skfem = None

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OUTPUT = ROOT / "benchmarks" / "results" / "peers.json"
SIZES_2D = [16, 25, 50, 100, 200, 400]
LARGE_2D = [1000]
SIZES_3D = [10, 16, 24]
CASES = {2: ("seed", {"tensor": "N"}), 3: ("seed-3d", {"tensor": "N"})}
JITTER = 0.3
RTOL = 1e-10
TARGET = 1e-5
"""The error whose time-to-accuracy the issue compares (e_p <= 1e-5)."""
MISSING = "scikit-fem is not installed (pip install '.[bench]'): the peers are skipped"


def cloud_of(dim: int, n: int) -> anisph.ParticleCloud:
    """The jittered lattice of (n + 1)^dim particles on the unit box."""
    return anisph.jitter(anisph.lattice((n + 1,) * dim), JITTER, seed=0)


def nodal_error(u: NDArray, p: NDArray) -> float:
    """sqrt(sum (u - p)^2 / sum p^2): anisph's e_p norm, over the mesh vertices."""
    return float(np.sqrt(np.sum((u - p) ** 2) / np.sum(p**2)))


def run_anisph(case: Any, cloud: anisph.ParticleCloud, scheme: str = "auto") -> dict[str, Any]:
    gc.collect()
    t0 = time.perf_counter()
    solution = anisph.solve(case.problem(cloud), scheme=scheme)
    elapsed = time.perf_counter() - t0
    info = solution.info
    return {
        "time": elapsed,
        "error": float(anisph.errors(solution)["e_p"]),
        "scheme": str(info.get("scheme")),
        "solver": str(info.get("solver")),
        "iterations": info.get("iterations"),
    }


def simplices(points: NDArray) -> NDArray:
    """Delaunay simplices of ``points`` without the (near-)flat ones.

    Qhull triangulates the coplanar boundary points of a cube face into tetrahedra of zero
    volume; they carry no area of the domain and a singular affine map, so they are dropped.
    """
    tri = Delaunay(points).simplices
    edges = points[tri[:, 1:]] - points[tri[:, :1]]
    measure = np.abs(np.linalg.det(edges))
    scale = np.mean(measure)
    return tri[measure > 1e-8 * scale]


def run_fem(case: Any, cloud: anisph.ParticleCloud, order: int) -> dict[str, Any]:
    """scikit-fem P1 or P2 on the Delaunay mesh of the cloud's points (module docstring)."""
    dim = cloud.dim
    mobility = case.constant_tensor()
    points = cloud.points
    gc.collect()
    t0 = time.perf_counter()
    mesh_type = skfem.MeshTri if dim == 2 else skfem.MeshTet
    element = {
        (2, 1): skfem.ElementTriP1,
        (2, 2): skfem.ElementTriP2,
        (3, 1): skfem.ElementTetP1,
        (3, 2): skfem.ElementTetP2,
    }[(dim, order)]()
    mesh = mesh_type(np.ascontiguousarray(points.T), np.ascontiguousarray(simplices(points).T))
    basis = Basis(mesh, element)
    t_mesh = time.perf_counter()

    @BilinearForm
    def stiffness(u, v, w):  # type: ignore[no-untyped-def]
        return sum(mobility[i, j] * u.grad[j] * v.grad[i] for i in range(dim) for j in range(dim))

    @LinearForm
    def load(v, w):  # type: ignore[no-untyped-def]
        x = np.asarray(w.x)
        g = case.source(x.reshape(dim, -1).T).reshape(x.shape[1:])
        return g * v

    matrix = stiffness.assemble(basis)
    rhs = load.assemble(basis)
    locations = basis.doflocs
    on_box = np.any((np.abs(locations) < 1e-12) | (np.abs(locations - 1.0) < 1e-12), axis=0)
    fixed = np.flatnonzero(on_box)
    u = np.zeros(basis.N)
    u[fixed] = case.pressure(locations[:, fixed].T)
    a_free, b_free, _, free = condense(matrix, rhs, x=u, D=fixed)
    t_assembly = time.perf_counter()
    ml = pyamg.smoothed_aggregation_solver(a_free.tocsr())
    residuals: list[float] = []
    u[free] = ml.solve(b_free, tol=RTOL, accel="cg", residuals=residuals)
    t_solve = time.perf_counter()
    vertices = basis.nodal_dofs[0]
    return {
        "time": t_solve - t0,
        "error": nodal_error(u[vertices], case.pressure(points)),
        "dofs": int(basis.N),
        "cells": int(mesh.t.shape[1]),
        "mesh_s": t_mesh - t0,
        "assembly_s": t_assembly - t_mesh,
        "solve_s": t_solve - t_assembly,
        "iterations": len(residuals) - 1,
        "relative_residual": residuals[-1] / residuals[0],
    }


def run_size(dim: int, n: int, repeats: int, peers: bool, scheme: str = "auto") -> dict[str, Any]:
    """One size: every method ``repeats`` times, interleaved; medians of the times."""
    name, options = CASES[dim]
    case = get_case(name, **options)
    cloud = cloud_of(dim, n)
    methods = {"anisph": lambda: run_anisph(case, cloud, scheme)}
    if peers:
        methods["P1"] = lambda: run_fem(case, cloud, 1)
        methods["P2"] = lambda: run_fem(case, cloud, 2)
    runs: dict[str, list[dict[str, Any]]] = {key: [] for key in methods}
    for _ in range(repeats):
        for key, method in methods.items():
            runs[key].append(method())
    row: dict[str, Any] = {"dim": dim, "n": n, "nodes": cloud.n}
    for key, results in runs.items():
        row[key] = {**results[-1], "time": statistics.median(r["time"] for r in results)}
        row[key]["times"] = [r["time"] for r in results]
    return row


def time_to_accuracy(rows: list[dict[str, Any]], method: str, target: float) -> float | None:
    """The time at error ``target`` on the log-log line through the two sizes that bracket it,
    or, outside the method's errors, through the two nearest it (small sizes are dominated by
    fixed costs, so one line through every size would bend the answer)."""
    data = sorted((r[method]["error"], r[method]["time"]) for r in rows if method in r)
    if len(data) < 2:
        return None
    log_e, log_t = np.log(np.array(data)).T
    k = int(np.clip(np.searchsorted(log_e, math.log(target)), 1, len(data) - 1))
    slope = (log_t[k] - log_t[k - 1]) / (log_e[k] - log_e[k - 1])
    return float(math.exp(log_t[k - 1] + slope * (math.log(target) - log_e[k - 1])))


def summary(rows: list[dict[str, Any]], target: float | None = None) -> dict[str, Any]:
    """The time each method needs for ``target`` (by default the finest anisph error of
    ``rows``) and the ratios."""
    if target is None:
        target = min(r["anisph"]["error"] for r in rows)
    times = {m: time_to_accuracy(rows, m, target) for m in ("anisph", "P1", "P2")}
    # A target outside a method's errors is reached by extrapolating its fit.
    extrapolated = {
        m: not min(r[m]["error"] for r in rows) <= target <= max(r[m]["error"] for r in rows)
        for m in times
        if times[m] is not None
    }
    ratios = {
        f"anisph/{m}": times["anisph"] / times[m]
        for m in ("P1", "P2")
        if times[m] is not None and times["anisph"] is not None
    }
    return {
        "target_error": target,
        "time_to_target": times,
        "extrapolated": extrapolated,
        "ratios": ratios,
    }


def fmt(entry: dict[str, Any] | None) -> str:
    return "— | —" if entry is None else f"{entry['time']:.3g} | {entry['error']:.2e}"


def table(rows: list[dict[str, Any]], ttas: list[tuple[str, dict[str, Any]]]) -> str:
    head = (
        "| d | n | nodes | anisph s | anisph e_p | P1 s | P1 error | P2 s | P2 error |\n"
        "|---|---|---|---|---|---|---|---|---|"
    )
    lines = [head]
    for r in rows:
        lines.append(
            f"| {r['dim']} | {r['n']} | {r['nodes']} | {fmt(r['anisph'])} | "
            f"{fmt(r.get('P1'))} | {fmt(r.get('P2'))} |"
        )
    for label, tta in ttas:
        ratios = ", ".join(f"{k} = {v:.3g}" for k, v in tta["ratios"].items()) or "—"
        lines.append(
            f"\nTime to e = {tta['target_error']:.2e} ({label}; log-log between sizes): "
            f"anisph {seconds(tta, 'anisph')}, P1 {seconds(tta, 'P1')}, P2 {seconds(tta, 'P2')}; "
            f"ratio {ratios}"
        )
    return "\n".join(lines)


def seconds(tta: dict[str, Any], key: str) -> str:
    """The time to the target of method ``key`` in a :func:`summary`, marked where extrapolated."""
    time_ = tta["time_to_target"][key]
    if time_ is None:
        return "—"
    return f"{time_:.3g} s" + (" (extrapolated)" if tta["extrapolated"][key] else "")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes-2d", type=int, nargs="*", default=SIZES_2D)
    parser.add_argument("--sizes-3d", type=int, nargs="*", default=SIZES_3D)
    parser.add_argument("--large", action="store_true", help="add 2D n = 1000")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--scheme", default="auto", help="anisph's scheme (default: auto)")
    parser.add_argument("--target", type=float, default=TARGET, help="the fixed target error")
    parser.add_argument("--output", default=str(DEFAULT_OUTPUT))
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error(f"--repeats must be at least 1, got {args.repeats}")
    for flag, sizes in (("--sizes-2d", args.sizes_2d), ("--sizes-3d", args.sizes_3d)):
        if any(n < 2 for n in sizes):
            parser.error(f"{flag}: n must be at least 2, got {sizes}")
    peers = skfem is not None
    if not peers:
        print(MISSING, flush=True)
    sizes = {2: args.sizes_2d + (LARGE_2D if args.large else []), 3: args.sizes_3d}
    results = []
    for dim, ns in sizes.items():
        if not ns:
            continue
        rows = [run_size(dim, n, args.repeats, peers, args.scheme) for n in ns]
        tta = summary(rows)
        fixed = summary(rows, args.target)
        print(
            f"\n{dim}D, {CASES[dim][0]}, anisph scheme {args.scheme} (median of {args.repeats}):\n",
            flush=True,
        )
        print(table(rows, [("the finest anisph error", tta), ("the target", fixed)]), flush=True)
        results.append({"dim": dim, "rows": rows, "time_to_accuracy": tta, "time_to_target": fixed})
    meta = {
        **environment(),
        "scikit-fem": skfem.__version__ if peers else None,
        "pyamg": pyamg.__version__,
        "repeats": args.repeats,
        "scheme": args.scheme,
        "target": args.target,
        "jitter": JITTER,
        "rtol": RTOL,
        "reference": "scikit-fem P1/P2 on the Delaunay mesh of the same nodes, pyamg SA + CG",
    }
    write_results(Path(args.output), meta, results)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
