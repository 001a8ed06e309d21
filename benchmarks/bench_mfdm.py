"""Benchmark of the MFDM positive-stencil operator (``anisph.operators.mfdm``): stencils per second.

Cases (``--sizes``):

- ``jitter:N1,N2``: a lattice of about N particles, interior jittered by 0.3 dx (seed 0), with the
  anisotropic constant tensor R(angle) diag(1, ratio) R^T (default: 45 degrees, ratio 0.5, i.e. the
  seed problem's tensor N up to a factor) — every row is a distinct LP;
- ``lattice:S1,S2``: an S x S lattice with the same tensor — the stencil cache collapses the LPs to
  a few dozen.

For every case and every ``--processes`` value, the assembly (``mfdm.SCHEME.assemble(geometry,
...)`` on a ready :class:`anisph.Geometry`, so the pair search is timed apart as ``pairs_s``; with
the boundary points that :func:`anisph.solve` gives the rows, Dirichlet data 0 on the unit square,
unless ``--no-boundary``) is timed ``--repeats`` times; the median is reported. The reference, timed
in the same process, is the plain loop the issue starts from: one
``scipy.optimize.linprog(method="highs")`` call per stencil, on a sample of ``--reference-sample``
rows of the same cloud (same LPs: scaled offsets, first to third moments, radius 2h); ``speedup`` is
the ratio of the two stencil rates. Printed as a table and written as JSON, with the stencil count
(rows) and the LP count (distinct LPs solved, every radius and constraint set; the cache shares one
among equal rows). ``--backend`` picks the LP solver (default auto: the compiled simplex; "highs" is
HiGHS per LP). Usage::

    python -m benchmarks.bench_mfdm --sizes jitter:1e4,1e5 lattice:101,317 --processes 1,2
    python -m benchmarks.bench_mfdm --sizes jitter:1e5 --backend highs
    python -m benchmarks.bench_mfdm --sizes jitter:1e4 --angle 40 --ratio 1e-3   # anisotropy 1e-3

The machine may be shared: the JSON records the load average before and after each case and the
CPU seconds (process and its workers) of every run beside the wall-clock time.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import scipy
from scipy.optimize import linprog

import anisph
from anisph.core.cloud import jitter, lattice
from anisph.core.sph import Geometry
from anisph.operators import mfdm, positive
from anisph.operators.positive.moments import _monomials
from anisph.system.box import box_boundary

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SIZES = ["jitter:1e4,1e5", "lattice:101,317,1001"]
DEFAULT_OUTPUT = ROOT / "benchmarks" / "results" / "mfdm.json"


def parse_sizes(tokens: list[str]) -> list[tuple[str, int]]:
    """``["jitter:1e4", "lattice:101,317"]`` -> ``[("jitter", 10000), ("lattice", 101),
    ("lattice", 317)]``."""
    cases = []
    for token in tokens:
        kind, _, sizes = token.partition(":")
        if kind not in ("jitter", "lattice") or not sizes:
            raise ValueError(
                f"--sizes entries look like jitter:N1,N2 or lattice:S1,S2, got {token!r}"
            )
        for size in sizes.split(","):
            n = int(float(size))
            if n < 3:
                raise ValueError(f"--sizes: {size} is too small")
            cases.append((kind, n))
    return cases


def build_cloud(kind: str, size: int) -> anisph.ParticleCloud:
    if kind == "lattice":
        return lattice((size, size))
    side = max(3, round(size**0.5))
    return jitter(lattice((side, side)), 0.3, seed=0)


def reference_rate(geometry: Geometry, tensor: np.ndarray, sample: int) -> float:
    """Stencils per second of one linprog call per row (third moments, radius 2h) on ``sample``
    rows."""
    cloud = geometry.cloud
    pairs = geometry.pairs
    dx = cloud.spacing
    index = positive.moment_indices(cloud.dim, (1, 2, 3))
    mu = np.trace(tensor) / cloud.dim
    rhs = mfdm.moment_rhs(np.broadcast_to(tensor / mu, (1, 2, 2)), np.zeros((1, 2)), index)[0]
    rows = np.flatnonzero(cloud.interior)
    rows = rows[np.linspace(0, len(rows) - 1, min(sample, len(rows))).astype(int)]
    start = time.perf_counter()
    for i in rows:
        e = pairs.x[pairs.indptr[i] : pairs.indptr[i + 1]] / dx
        a = _monomials(e, index).T
        cost = np.linalg.norm(e, axis=1) ** 3
        linprog(cost, A_eq=a, b_eq=rhs, bounds=(0, None), method="highs")
    return len(rows) / (time.perf_counter() - start)


def run_case(
    kind: str,
    size: int,
    tensor: np.ndarray,
    processes: list[int],
    repeats: int,
    sample: int,
    backend: str,
    with_boundary: bool,
) -> dict[str, Any]:
    load_before = os.getloadavg()
    cloud = build_cloud(kind, size)
    # What anisph.solve passes: the box with Dirichlet data (here 0) at any boundary point.
    boundary = (
        box_boundary(anisph.Problem(cloud, tensor, dirichlet=lambda x: np.zeros(len(x))))
        if with_boundary
        else None
    )
    start = time.perf_counter()
    geometry = Geometry(cloud, 2.0)
    assert len(geometry.pairs) > 0
    pairs_s = time.perf_counter() - start
    field = anisph.TensorField.constant(tensor)
    runs: dict[int, list[float]] = {}
    cpu: dict[int, list[float]] = {}
    info: dict[str, Any] = {}
    for proc in processes:
        runs[proc] = []
        cpu[proc] = []
        for _ in range(repeats):
            options = mfdm.SCHEME.options({"processes": proc, "backend": backend})
            before = os.times()
            start = time.perf_counter()
            info = mfdm.SCHEME.assemble(geometry, field, options, boundary=boundary).diagnostics
            runs[proc].append(time.perf_counter() - start)
            after = os.times()
            cpu[proc].append(sum(after[:4]) - sum(before[:4]))
    ref = reference_rate(geometry, tensor, sample)
    report = info["mfdm"]
    stencils = report["stencils"]
    per_proc = {}
    for proc, times in runs.items():
        med = statistics.median(times)
        per_proc[str(proc)] = {
            "seconds": times,
            "median_s": med,
            "cpu_seconds": cpu[proc],
            "median_cpu_s": statistics.median(cpu[proc]),
            "stencils_per_second": stencils / med,
            "speedup_vs_linprog_loop": stencils / med / ref,
        }
    return {
        "kind": kind,
        "size": size,
        "n": cloud.n,
        "stencils": stencils,
        "pairs": len(geometry.pairs),
        "pairs_s": pairs_s,
        "processes": per_proc,
        "reference_linprog_stencils_per_second": ref,
        "boundary_points": with_boundary,
        "boundary_point_rows": report["boundary_point_rows"],
        "lps": report["lps"],
        "lp_failures": report["lp_failures"],
        "cache_hits": report["cache_hits"],
        "cache_hit_rate": report["cache_hit_rate"],
        "radius_counts": {str(k): v for k, v in report["radius_counts"].items()},
        "third_moment_dropped": len(report["third_moment_dropped"]),
        "fallback": len(report["fallback"]),
        "nnz_per_row": report["nnz_per_row"],
        "max_residual": report["max_residual"],
        "backend": report["backend"],
        "load_average": {"before": load_before, "after": os.getloadavg()},
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--sizes",
        nargs="+",
        default=DEFAULT_SIZES,
        help="jitter:N1,N2 and/or lattice:S1,S2 (lattice side)",
    )
    parser.add_argument(
        "--processes", default="1,2", help="comma-separated process counts (default 1,2)"
    )
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--backend",
        default="auto",
        choices=positive.BACKENDS,
        help="LP solver (default auto: the compiled simplex)",
    )
    parser.add_argument("--angle", type=float, default=45.0, help="tensor rotation in degrees")
    parser.add_argument(
        "--ratio", type=float, default=0.5, help="eigenvalue ratio of the tensor (<= 1)"
    )
    parser.add_argument(
        "--reference-sample", type=int, default=300, help="rows timed with the linprog loop"
    )
    parser.add_argument(
        "--no-boundary",
        action="store_true",
        help="particles only, without the boundary points anisph.solve gives the rows",
    )
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT)
    args = parser.parse_args(argv)
    cases = parse_sizes(args.sizes)
    processes = [int(p) for p in args.processes.split(",")]
    if args.repeats < 1 or any(p < 1 for p in processes):
        parser.error("--repeats and --processes must be positive")
    tensor = anisph.TensorField.rotated(angle=args.angle, eigenvalues=(1.0, args.ratio)).evaluate(
        np.zeros((1, 2))
    )[0]

    results = []
    header = (
        f"{'case':>16} {'N':>9} {'pairs s':>8} {'proc':>4} {'backend':>8} {'assembly s':>10} "
        f"{'cpu s':>7} {'stencils':>9} {'LPs':>8} {'stencils/s':>11} {'x linprog':>9} "
        f"{'hit rate':>8} {'drop3':>6} {'fallback':>8}"
    )
    print(header)
    for kind, size in cases:
        res = run_case(
            kind,
            size,
            tensor,
            processes,
            args.repeats,
            args.reference_sample,
            args.backend,
            not args.no_boundary,
        )
        results.append(res)
        for proc, row in res["processes"].items():
            print(
                f"{kind + ':' + str(size):>16} {res['n']:>9} {res['pairs_s']:>8.2f} {proc:>4} "
                f"{res['backend']:>8} {row['median_s']:>10.2f} {row['median_cpu_s']:>7.2f} "
                f"{res['stencils']:>9} {res['lps']:>8} "
                f"{row['stencils_per_second']:>11.0f} {row['speedup_vs_linprog_loop']:>9.1f} "
                f"{res['cache_hit_rate']:>8.3f} {res['third_moment_dropped']:>6} "
                f"{res['fallback']:>8}",
                flush=True,
            )
        print(f"{'':>16} radius counts (dx): {res['radius_counts']}", flush=True)

    out = {
        "benchmark": "mfdm",
        "tensor": {"angle": args.angle, "eigenvalues": [1.0, args.ratio]},
        "backend": args.backend,
        "boundary_points": not args.no_boundary,
        "eta": 2.0,
        "repeats": args.repeats,
        "machine": {
            "platform": platform.platform(),
            "python": sys.version.split()[0],
            "numpy": np.__version__,
            "scipy": scipy.__version__,
            "cpus": os.cpu_count(),
        },
        "cases": results,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(out, indent=2))
    print(f"written {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
