"""Benchmark of the scheme operators: assembly time of every scheme against the bare pair search.

For each (dimension, N, eta, scheme) one worker process (so that the peak RSS is the scheme's own)
builds a jittered lattice with lattice volumes and a constant full tensor (2D: [[1.5, 0.5],
[0.5, 1.5]]; 3D: R diag(2, 1, 0.5) R^T; 1D: 1.7), and times, interleaved, ``--repeats`` times:

- ``bare``: ``cKDTree(points).query_pairs(2h, output_type="ndarray")`` (the reference);
- ``total``: ``anisph.assemble(scheme, Geometry(cloud, eta, gradient="sph"), M)`` from scratch: pair
  search, kernel sums, corrected gradient where the scheme needs it, and the scheme itself;
- ``after pairs``: ``total`` less the pair search;
- ``scheme``: the same call again on the now warm Geometry (pairs, moments, G and D cached): the
  scheme's own work.

``lukyanov-vuik/matrix-free`` times :meth:`anisph.operators.lukyanov_vuik.LukyanovVuik.operator`
instead (the operator ready to apply, :class:`anisph.operators.two_step.TwoStepOperator`; with numba
nothing else is laid out), and ``compact`` the 2h part built on it for the AMG preconditioner; its
nnz/row is that part's.

Medians are reported with nnz per row and the ratios to ``bare`` of the same process. Usage::

    python -m benchmarks.bench_operators --sizes 2:1e5 3:1e5 --etas 1.3 2.0
    python -m benchmarks.bench_operators --sizes 2:1e6 --etas 1.3 2.0 \\
        --schemes lukyanov-vuik --append

mfdm is left out unless named in ``--schemes`` (it solves one LP per particle). The two-step
products (lukyanov-vuik, two-step) reach 4h: in 3D at eta = 2.0 they hold about 2000 nonzeros per
row (2.5 GB at N = 1e5) and take minutes.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import anisph
from anisph.core.sph import Geometry
from anisph.core.tensors import TensorField
from anisph.operators import SCHEMES, lukyanov_vuik
from benchmarks.bench_core import (
    environment,
    jittered_lattice,
    merged,
    parse_sizes,
    peak_rss_mb,
    run_worker,
    time_bare,
    write_results,
)

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SIZES = ["2:1e5,1e6", "3:1e5"]
DEFAULT_ETAS = [1.3, 2.0]
MATRIX_FREE = "lukyanov-vuik/matrix-free"
DEFAULT_SCHEMES = [s for s in SCHEMES if s != "mfdm"] + [MATRIX_FREE]
DEFAULT_OUTPUT = ROOT / "benchmarks" / "results" / "operators.json"


def full_tensor(dim: int) -> np.ndarray:
    if dim == 1:
        return np.array([[1.7]])
    if dim == 2:
        return np.array([[1.5, 0.5], [0.5, 1.5]])
    a, b = 0.4, -0.7
    rz = np.array(
        [[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0.0, 0.0, 1.0]]
    )
    ry = np.array(
        [[math.cos(b), 0.0, math.sin(b)], [0.0, 1.0, 0.0], [-math.sin(b), 0.0, math.cos(b)]]
    )
    r = rz @ ry
    return r @ np.diag([2.0, 1.0, 0.5]) @ r.T


def worker(spec: dict) -> dict:
    """All measurements of one (dim, N, eta, scheme) in this process: raw timings and peak RSS."""
    cloud = jittered_lattice(spec["dim"], spec["n"], spec["amplitude"], spec["seed"])
    eta, scheme = spec["eta"], spec["scheme"]
    mobility = TensorField.constant(full_tensor(spec["dim"]))
    radius = 2.0 * eta * cloud.spacing
    out: dict = {
        "n": cloud.n,
        "bare": [],
        "total": [],
        "after_pairs": [],
        "scheme": [],
        "compact": [],
    }
    matrix_free = scheme == MATRIX_FREE

    def build(geo: Geometry):
        return (
            lukyanov_vuik.SCHEME.operator(geo, mobility, lukyanov_vuik.SCHEME.options()).operator
            if matrix_free
            else anisph.assemble(scheme, geo, mobility)
        )

    for _ in range(spec["repeats"]):
        elapsed, _count = time_bare(cloud.points, radius)
        out["bare"].append(elapsed)
        gc.collect()
        geo = Geometry(cloud, eta=eta, kernel=spec["kernel"], gradient="sph")
        t0 = time.perf_counter()
        _ = geo.pairs
        t1 = time.perf_counter()
        matrix = build(geo)
        t2 = time.perf_counter()
        out["total"].append(t2 - t0)
        out["after_pairs"].append(t2 - t1)
        if matrix_free:
            compact = matrix.compact()
            out["compact"].append(time.perf_counter() - t2)
            out["nnz"] = int(compact.nnz)
            del compact
        else:
            out["nnz"] = int(matrix.nnz)
        out["pairs"] = len(geo.pairs)
        del matrix
        gc.collect()
        if scheme != "brookshaw" and not matrix_free:
            _ = geo.divergence_matrix, geo.first_moment
        t3 = time.perf_counter()
        matrix = build(geo)
        out["scheme"].append(time.perf_counter() - t3)
        del matrix, geo
        gc.collect()
    out["rss_peak_mb"] = peak_rss_mb()
    return out


def run_case(dim: int, n: int, eta: float, scheme: str, args: argparse.Namespace) -> dict:
    spec = {
        "dim": dim,
        "n": n,
        "eta": eta,
        "scheme": scheme,
        "kernel": args.kernel,
        "amplitude": args.amplitude,
        "seed": args.seed,
        "repeats": args.repeats,
    }
    raw = run_worker("benchmarks.bench_operators", spec)
    med = statistics.median
    bare = med(raw["bare"])
    return {
        "dim": dim,
        "n": raw["n"],
        "eta": eta,
        "scheme": scheme,
        "nnz_per_row": raw["nnz"] / raw["n"],
        "ordered_pairs": raw["pairs"],
        "bare_s": bare,
        "total_s": med(raw["total"]),
        "total_ratio": med(raw["total"]) / bare,
        "after_pairs_s": med(raw["after_pairs"]),
        "scheme_s": med(raw["scheme"]),
        "scheme_ratio": med(raw["scheme"]) / bare,
        "compact_s": med(raw["compact"]) if raw["compact"] else None,
        "peak_rss_mb": raw["rss_peak_mb"],
        "runs": raw,
    }


def case_key(row: dict) -> tuple:
    return (row["dim"], row["n"], row["eta"], row["scheme"])


def format_table(rows: list[dict]) -> str:
    head = (
        f"{'d':>2} {'N':>9} {'eta':>4} {'scheme':<26} {'nnz/row':>8} {'bare s':>7} {'total s':>8} "
        f"{'x bare':>7} {'-pairs s':>8} {'scheme s':>8} {'x bare':>7} {'2h s':>6} {'RSS':>8}"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(
            f"{r['dim']:>2} {r['n']:>9} {r['eta']:>4} {r['scheme']:<26} {r['nnz_per_row']:>8.1f} "
            f"{r['bare_s']:>7.3f} {r['total_s']:>8.3f} {r['total_ratio']:>7.1f} "
            f"{r['after_pairs_s']:>8.3f} "
            f"{r['scheme_s']:>8.3f} {r['scheme_ratio']:>7.1f} "
            f"{'' if r.get('compact_s') is None else format(r['compact_s'], '.2f'):>6} "
            f"{r['peak_rss_mb']:>6.0f}MB"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--sizes",
        nargs="+",
        default=DEFAULT_SIZES,
        help="entries DIM:N1,N2,... (default: %(default)s)",
    )
    parser.add_argument(
        "--etas",
        nargs="+",
        type=float,
        default=DEFAULT_ETAS,
        help="h / dx values (default %(default)s)",
    )
    parser.add_argument(
        "--schemes", nargs="+", default=DEFAULT_SCHEMES, help="schemes (default: all but mfdm)"
    )
    parser.add_argument("--kernel", default="cubic", choices=["cubic", "wendland"])
    parser.add_argument(
        "--amplitude", type=float, default=0.3, help="jitter amplitude in dx (default 0.3)"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--repeats", type=int, default=3, help="runs per measurement, median reported (>= 3)"
    )
    parser.add_argument(
        "--output", type=Path, default=DEFAULT_OUTPUT, help="JSON file (default %(default)s)"
    )
    parser.add_argument(
        "--append",
        action="store_true",
        help="merge into the rows already in --output (same dim, N, eta, scheme replaced)",
    )
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)

    if args.worker:
        print(json.dumps(worker(json.loads(args.worker))))
        return 0
    if args.repeats < 3:
        parser.error("--repeats must be at least 3 (median of >= 3 runs)")
    unknown = [s for s in args.schemes if s not in SCHEMES + (MATRIX_FREE,)]
    if unknown:
        parser.error(
            f"--schemes: unknown {unknown}; known schemes: {', '.join(SCHEMES + (MATRIX_FREE,))}"
        )
    cases = parse_sizes(args.sizes)

    rows = []
    for dim, n in cases:
        for eta in args.etas:
            for scheme in args.schemes:
                rows.append(run_case(dim, n, eta, scheme, args))
                print(
                    f"done {dim}D N={rows[-1]['n']} eta={eta} {scheme}", file=sys.stderr, flush=True
                )
    print(
        f"kernel = {args.kernel}, jitter {args.amplitude}, constant full tensor, median of "
        f"{args.repeats}; "
        "'x bare' = time / bare cKDTree.query_pairs(2h) in the same process; "
        "'-pairs' = total without the pair search; 'scheme' = on a warm Geometry; '2h s' = the "
        "matrix-free "
        "operator's 2h part (AMG's matrix)"
    )
    print(format_table(rows))

    meta = {
        "kernel": args.kernel,
        "amplitude": args.amplitude,
        "seed": args.seed,
        "repeats": args.repeats,
        "tensor": "constant full (see full_tensor)",
        **environment(),
    }
    write_results(args.output, meta, merged(args.output, rows, case_key) if args.append else rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
