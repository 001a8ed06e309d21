"""The benchmark suite of issue 8: pairs, assembly, linear solve and end-to-end solve against the
pair search.

For every (dimension, N) of ``--sizes`` each stage runs in a fresh worker process (so that its peak
RSS, ``resource.getrusage``, is its own) and is timed ``--repeats`` times, interleaved with the bare
reference ``cKDTree(points).query_pairs(2h, output_type="ndarray")`` of the same process; medians
are reported with each figure's ratio to the reference and its peak RSS per particle:

- ``pairs``, ``G``: :mod:`benchmarks.bench_core` (neighbour pairs; corrected gradient matrix);
- ``assembly <scheme> eta``: :mod:`benchmarks.bench_operators` (jitter 0.3, constant full tensor,
  from scratch: pair search included);
- ``solve <solver>``: :func:`anisph.system.solvers.solve_linear` on the seed system (tol 1e-8);
  ``direct`` only while nnz <= ``--direct-max-nnz``;
- ``end-to-end``: ``anisph.solve`` of the seed problem (``get_case("seed", tensor="N")``, in 3D
  ``"seed-3d"``) on a lattice at each ``--etas`` value, the default scheme (named in the figure;
  ``--schemes`` is the assembly stage's), default gradient and flux, tol 1e-8.

Whether the numba kernels ran (:mod:`anisph.core.compiled`) is recorded in the JSON's ``meta``;
compare with ``ANISPH_NUMBA=0 python -m benchmarks ...`` for the numpy/scipy path.
``meta["memory"]`` is the rate of writing 1 GiB of fresh memory in a new process before the stages,
and of writing it again: on the shared VMs of this project the first is ~0.2-0.3 GB/s against ~5-10
GB/s once the machine has been idle a few seconds (the host reclaims freed guest memory), so every
byte of peak RSS costs ~3-5 ns there and large runs are bound by it.

The fitted cost exponent of every figure is the least-squares slope of log(time) over log(N)
across the sizes of one dimension. mfdm has its own benchmark (:mod:`benchmarks.bench_mfdm`).
Usage::

    python -m benchmarks --quick
    python -m benchmarks --sizes 2:1e4,1e5,1e6 3:1e5,1e6 --output benchmarks/results/run.json
    python -m benchmarks --sizes 2:1e6 --stages end-to-end --repeats 3 --append
"""

from __future__ import annotations

import argparse
import gc
import json
import statistics
import time
from pathlib import Path

import numpy as np

import anisph
from anisph.cases import get_case
from anisph.cli._common import progress_printer
from anisph.core.progress import Reporter, Task
from anisph.core.sph import Geometry
from anisph.system.boundary import system
from anisph.system.flux import flux_operator
from anisph.system.solvers import solve_linear
from benchmarks import bench_core, bench_operators
from benchmarks.bench_core import (
    jittered_lattice,
    merged,
    parse_sizes,
    peak_rss_mb,
    time_bare,
    write_results,
)

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SIZES = ["2:1e4,1e5,1e6", "3:1e5,1e6"]
QUICK_SIZES = ["2:2e3,1e4", "3:4e3"]
DEFAULT_SCHEMES = ["lukyanov-vuik", bench_operators.MATRIX_FREE, "full-moment", "brookshaw"]
DEFAULT_ETAS = [1.3, 2.0]
STAGES = ("pairs", "G", "assembly", "solve", "end-to-end")
SOLVE_TOL = 1e-8
DEFAULT_OUTPUT = ROOT / "benchmarks" / "results" / "run.json"


def seed_problem(dim: int, n: int) -> anisph.Problem:
    case = get_case("seed", tensor="N") if dim == 2 else get_case("seed-3d", tensor="N")
    return case.problem(jittered_lattice(dim, n, 0.0, 0))


def solve_worker(spec: dict) -> dict:
    """``solve_linear`` on the seed system (assembled once), interleaved with the bare reference."""
    problem = seed_problem(spec["dim"], spec["n"])
    cloud = problem.cloud
    geo = Geometry(cloud, spec["eta"], spec["kernel"], "quadratic")
    L = anisph.assemble("lukyanov-vuik", geo, problem.mobility)
    A, b = system(problem, L, flux_operator(geo, problem.mobility_values, "quadratic"))
    del L, geo
    out: dict = {"n": cloud.n, "nnz": int(A.nnz), "bare": [], "time": [], "iterations": []}
    if spec["solver"] == "direct" and A.nnz > spec["direct_max_nnz"]:
        out["skipped"] = f"nnz {A.nnz} > --direct-max-nnz {spec['direct_max_nnz']}"
        return out
    radius = 2.0 * spec["eta"] * cloud.spacing
    for _ in range(spec["repeats"]):
        out["bare"].append(time_bare(cloud.points, radius)[0])
        gc.collect()
        t0 = time.perf_counter()
        _, info = solve_linear(A, b, solver=spec["solver"], tol=SOLVE_TOL, krylov=spec["krylov"])
        out["time"].append(time.perf_counter() - t0)
        out["iterations"].append(info["iterations"])
    out["rss_peak_mb"] = peak_rss_mb()
    return out


def end_to_end_worker(spec: dict) -> dict:
    """``anisph.solve`` of the seed problem from scratch, interleaved with the bare reference."""
    problem = seed_problem(spec["dim"], spec["n"])
    cloud = problem.cloud
    radius = 2.0 * spec["eta"] * cloud.spacing
    out: dict = {"n": cloud.n, "bare": [], "time": [], "timings": [], "iterations": []}
    for _ in range(spec["repeats"]):
        out["bare"].append(time_bare(cloud.points, radius)[0])
        gc.collect()
        t0 = time.perf_counter()
        sol = anisph.solve(
            problem,
            eta=spec["eta"],
            kernel=spec["kernel"],
            tol=SOLVE_TOL,
            matrix_free=None if spec.get("matrix_free", "auto") == "auto" else False,
        )
        out["time"].append(time.perf_counter() - t0)
        out["timings"].append(sol.info["timings"])
        out["iterations"].append(sol.info["iterations"])
        out["solver"], out["nnz"] = sol.info["solver"], sol.info["nnz"]
        out["scheme"] = sol.info["scheme"]
        out["matrix_free"] = sol.info["matrix_free"]
        out["e_p"] = float(anisph.errors(sol)["e_p"])
        del sol
        gc.collect()
    out["rss_peak_mb"] = peak_rss_mb()
    return out


def first_touch_worker(spec: dict) -> dict:
    """GB/s of writing ``spec["bytes"]`` of fresh memory in a new process, and of writing it
    again."""
    n = spec["bytes"] // 8
    t0 = time.perf_counter()
    a = np.empty(n)
    a[:] = 1.0
    t1 = time.perf_counter()
    a[:] = 2.0
    t2 = time.perf_counter()
    return {"first_touch_gb_s": n * 8 / 1e9 / (t1 - t0), "rewrite_gb_s": n * 8 / 1e9 / (t2 - t1)}


WORKERS = {
    "core": bench_core.worker,
    "operator": bench_operators.worker,
    "solve": solve_worker,
    "end-to-end": end_to_end_worker,
    "first-touch": first_touch_worker,
}


def run_worker(spec: dict) -> dict:
    return bench_core.run_worker("benchmarks.run", spec)


def row(
    dim: int,
    n: int,
    figure: str,
    eta: float,
    times: list[float],
    bare: list[float],
    rss_mb: float,
    **extra,
) -> dict:
    med = statistics.median
    return {
        "dim": dim,
        "n": n,
        "figure": figure,
        "eta": eta,
        "runs": len(times),
        "time_s": med(times),
        "bare_s": med(bare),
        "ratio": med(times) / med(bare),
        "peak_rss_mb": rss_mb,
        "rss_bytes_per_particle": rss_mb * 2**20 / n,
        **extra,
    }


def planned_workers(args: argparse.Namespace) -> int:
    """Worker processes one size of the suite starts (a task of the progress bar each)."""
    per = {
        "pairs": len(args.etas),
        "G": len(args.etas),
        "assembly": len(args.etas) * len(args.schemes),
        "solve": len(args.solvers),
        "end-to-end": len(args.etas),
    }
    return sum(per[stage] for stage in args.stages)


def run_case(dim: int, n: int, args: argparse.Namespace, say: Reporter, task: Task) -> list[dict]:
    base = {
        "dim": dim,
        "n": n,
        "kernel": args.kernel,
        "amplitude": args.amplitude,
        "seed": args.seed,
        "repeats": args.repeats,
    }
    rows: list[dict] = []

    def run_worker(spec: dict) -> dict:
        raw = bench_core.run_worker("benchmarks.run", spec)
        task.advance()
        return raw

    def note(r: dict) -> None:
        rows.append(r)
        say(
            f"{dim}D N={r['n']} {r['figure']} eta={r['eta']}: {r['time_s']:.3f} s, "
            f"{r['ratio']:.2f} x bare, "
            f"{r['peak_rss_mb']:.0f} MB"
        )

    for stage in ("pairs", "G"):
        if stage in args.stages:
            for eta in args.etas:
                raw = run_worker({**base, "kind": "core", "stage": stage, "eta": eta, "warmup": 0})
                key = "pairs" if stage == "pairs" else "G"
                note(row(dim, raw["n"], stage, eta, raw[key], raw["bare"], raw["rss_peak_mb"]))
    if "assembly" in args.stages:
        for eta in args.etas:
            for scheme in args.schemes:
                raw = run_worker({**base, "kind": "operator", "eta": eta, "scheme": scheme})
                note(
                    row(
                        dim,
                        raw["n"],
                        f"assembly {scheme}",
                        eta,
                        raw["total"],
                        raw["bare"],
                        raw["rss_peak_mb"],
                        nnz_per_row=raw["nnz"] / raw["n"],
                        scheme_only_s=statistics.median(raw["scheme"]),
                    )
                )
    if "solve" in args.stages:
        for solver in args.solvers:
            raw = run_worker(
                {
                    **base,
                    "kind": "solve",
                    "eta": 2.0,
                    "solver": solver,
                    "krylov": args.krylov,
                    "direct_max_nnz": args.direct_max_nnz,
                }
            )
            if "skipped" in raw:
                say(f"{dim}D N={raw['n']} solve {solver}: skipped ({raw['skipped']})")
                continue
            note(
                row(
                    dim,
                    raw["n"],
                    f"solve {solver}",
                    2.0,
                    raw["time"],
                    raw["bare"],
                    raw["rss_peak_mb"],
                    iterations=statistics.median(raw["iterations"]),
                    nnz_per_row=raw["nnz"] / raw["n"],
                )
            )
    if "end-to-end" in args.stages:
        for eta in args.etas:
            raw = run_worker(
                {**base, "kind": "end-to-end", "eta": eta, "matrix_free": args.matrix_free}
            )
            stages = {k: statistics.median(t[k] for t in raw["timings"]) for k in raw["timings"][0]}
            # The scheme is the default's choice (full-moment on this M since c797652; lukyanov-vuik
            # in the first release): named, so that figures of different schemes are not compared.
            figure = f"end-to-end {raw['scheme']}" + (
                "" if args.matrix_free == "auto" else " assembled"
            )
            note(
                row(
                    dim,
                    raw["n"],
                    figure,
                    eta,
                    raw["time"],
                    raw["bare"],
                    raw["rss_peak_mb"],
                    iterations=statistics.median(raw["iterations"]),
                    solver=raw["solver"],
                    e_p=raw["e_p"],
                    nnz_per_row=raw["nnz"] / raw["n"],
                    stage_s=stages,
                    matrix_free=raw["matrix_free"],
                )
            )
    return rows


def exponents(rows: list[dict]) -> list[dict]:
    """Least-squares slope of log(time) over log(N) per (dim, figure, eta) with >= 2 sizes."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["dim"], r["figure"], r["eta"]), []).append(r)
    out = []
    for (dim, figure, eta), rs in sorted(
        groups.items(), key=lambda kv: (kv[0][0], kv[0][1], kv[0][2])
    ):
        ns = sorted({r["n"] for r in rs})
        if len(ns) < 2:
            continue
        x = np.log([r["n"] for r in rs])
        y = np.log([r["time_s"] for r in rs])
        out.append(
            {
                "dim": dim,
                "figure": figure,
                "eta": eta,
                "sizes": ns,
                "exponent": float(np.polyfit(x, y, 1)[0]),
            }
        )
    return out


def format_table(rows: list[dict], slopes: list[dict]) -> str:
    head = (
        f"{'d':>2} {'N':>8} {'figure':<36} {'eta':>4} {'runs':>4} {'time s':>8} {'bare s':>7} "
        f"{'x bare':>7} "
        f"{'nnz/row':>7} {'iter':>5} {'RSS MB':>7} {'B/part':>7}"
    )
    lines = [head, "-" * len(head)]
    for r in sorted(rows, key=lambda r: (r["dim"], r["figure"], r["eta"], r["n"])):
        nnz = f"{r['nnz_per_row']:.0f}" if "nnz_per_row" in r else ""
        its = f"{r['iterations']:.0f}" if "iterations" in r else ""
        lines.append(
            f"{r['dim']:>2} {r['n']:>8} {r['figure']:<36} {r['eta']:>4} {r['runs']:>4} "
            f"{r['time_s']:>8.3f} "
            f"{r['bare_s']:>7.3f} {r['ratio']:>7.2f} {nnz:>7} {its:>5} {r['peak_rss_mb']:>7.0f} "
            f"{r['rss_bytes_per_particle']:>7.0f}"
        )
    if slopes:
        lines += ["", "cost exponent (log-log fit of time over N):"]
        lines += [
            f"  {s['dim']}D {s['figure']:<36} eta {s['eta']}: {s['exponent']:.2f}  (N = "
            f"{s['sizes']})"
            for s in slopes
        ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks", description=__doc__.splitlines()[0]
    )
    parser.add_argument(
        "--sizes",
        nargs="+",
        default=None,
        help=f"entries DIM:N1,N2 (default {' '.join(DEFAULT_SIZES)})",
    )
    parser.add_argument(
        "--quick", action="store_true", help=f"smoke run: sizes {' '.join(QUICK_SIZES)}, eta 2.0"
    )
    parser.add_argument("--stages", nargs="+", default=list(STAGES), choices=STAGES)
    parser.add_argument("--schemes", nargs="+", default=DEFAULT_SCHEMES)
    parser.add_argument(
        "--etas",
        nargs="+",
        type=float,
        default=None,
        help="eta of pairs, G and assembly (default 1.3 2.0)",
    )
    parser.add_argument(
        "--solvers", nargs="+", default=["amg", "direct"], choices=["amg", "direct"]
    )
    parser.add_argument("--krylov", default="gmres", choices=["gmres", "bicgstab"])
    parser.add_argument(
        "--direct-max-nnz", type=int, default=2_000_000, help="skip SuperLU above this nnz"
    )
    parser.add_argument(
        "--matrix-free",
        default="auto",
        choices=["auto", "off"],
        help="end-to-end: anisph.solve's automatic choice, or the assembled matrix ('end-to-end "
        "assembled')",
    )
    parser.add_argument("--kernel", default="cubic", choices=["cubic", "wendland"])
    parser.add_argument(
        "--amplitude", type=float, default=0.3, help="jitter of the pairs/G/assembly clouds, in dx"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--repeats",
        type=int,
        default=3,
        help="runs per figure, median reported (>= 3; 1-2 only "
        "with --allow-few-repeats, e.g. for 1e6 3D)",
    )
    parser.add_argument("--allow-few-repeats", action="store_true")
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT)
    parser.add_argument(
        "--append",
        action="store_true",
        help="merge into --output (same dim, N, figure, eta replaced)",
    )
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)

    if args.worker:
        spec = json.loads(args.worker)
        print(json.dumps(WORKERS[spec.pop("kind")](spec)))
        return 0
    if args.repeats < 3 and not args.allow_few_repeats:
        parser.error(
            "--repeats must be at least 3 (median of >= 3 runs) unless --allow-few-repeats"
        )
    known = anisph.SCHEMES + (bench_operators.MATRIX_FREE,)
    unknown = [s for s in args.schemes if s not in known]
    if unknown:
        parser.error(f"--schemes: unknown {unknown}; known: {', '.join(known)}")
    sizes = args.sizes or (QUICK_SIZES if args.quick else DEFAULT_SIZES)
    if args.etas is None:
        args.etas = [2.0] if args.quick else DEFAULT_ETAS
    try:
        cases = parse_sizes(sizes)
    except ValueError as exc:
        parser.error(str(exc))

    # Before the stages: right after a large worker the guest still holds its freed pages warm.
    memory = run_worker({"kind": "first-touch", "bytes": 1 << 30})
    rows: list[dict] = []
    say = progress_printer(args.quiet)
    with say.task("benchmarks", total=len(cases) * planned_workers(args), unit="run") as task:
        for dim, n in cases:
            rows += run_case(dim, n, args, say, task)
    if args.append:
        rows = merged(args.output, rows, lambda r: (r["dim"], r["n"], r["figure"], r["eta"]))
    slopes = exponents(rows)
    print(
        f"median of {args.repeats}; 'x bare' = time / bare cKDTree.query_pairs(2h) timed in the "
        "same process; "
        "RSS = peak of the stage's worker process; B/part = RSS bytes per particle"
    )
    print(format_table(rows, slopes))
    meta = {
        "kernel": args.kernel,
        "amplitude": args.amplitude,
        "seed": args.seed,
        "repeats": args.repeats,
        "solve_tol": SOLVE_TOL,
        "memory": memory,
        **bench_core.environment(),
    }
    write_results(args.output, meta, rows, exponents=slopes)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
