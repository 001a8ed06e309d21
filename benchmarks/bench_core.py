"""Benchmark of the core layer: neighbour pairs and the corrected gradient matrix G.

For each (dimension, N) a jittered lattice is built and, in one worker process per stage (so that
the peak RSS of the stage is its own), timed against a bare
``cKDTree(points).query_pairs(2h, output_type="ndarray")`` in the same process:

- ``pairs``: :func:`anisph.neighbours.neighbour_pairs` (radius 2h);
- ``G``: ``Geometry(cloud, eta, gradient="sph").gradient_matrix`` from scratch (pair search
  included), split into the pair search and the rest (``G after pairs``).

Median of ``--repeats`` runs after ``--warmup`` discarded ones, interleaved with the reference.
Printed as a table and written as JSON. Usage::

    python -m benchmarks.bench_core --sizes 2:1e4,1e5 3:1e5 --eta 2.0

The clouds keep the lattice volumes (no Shepard volumes): volumes do not change the work, and a
Shepard computation would run one more pair search before every measurement.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import scipy
from scipy.spatial import cKDTree

import anisph
from anisph.core import compiled
from anisph.core.cloud import ParticleCloud, lattice
from anisph.core.neighbours import neighbour_pairs
from anisph.core.sph import Geometry

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SIZES = ["2:1e4,1e5,1e6", "3:1e5,1e6"]
DEFAULT_OUTPUT = ROOT / "benchmarks" / "results" / "core.json"


def parse_sizes(tokens: list[str]) -> list[tuple[int, int]]:
    """``["2:1e4,1e5", "3:1e5"]`` -> ``[(2, 10000), (2, 100000), (3, 100000)]``."""
    cases = []
    for token in tokens:
        dim_text, _, sizes = token.partition(":")
        if not sizes:
            raise ValueError(f"--sizes entries look like DIM:N1,N2 (e.g. 2:1e4,1e5), got {token!r}")
        dim = int(dim_text)
        if dim not in (1, 2, 3):
            raise ValueError(f"--sizes: dimension must be 1, 2 or 3, got {dim}")
        for size in sizes.split(","):
            n = int(float(size))
            if n < 2**dim:
                raise ValueError(f"--sizes: N must be at least {2**dim} in {dim}D, got {size}")
            cases.append((dim, n))
    return cases


def jittered_lattice(dim: int, n: int, amplitude: float, seed: int) -> ParticleCloud:
    """Lattice of about n particles, interior moved by U(-a, a) dx per axis, lattice volumes
    kept."""
    m = max(2, round(n ** (1.0 / dim)))
    base = lattice((m,) * dim)
    rng = np.random.default_rng(seed)
    pts = base.points.copy()
    inner = base.interior
    pts[inner] += rng.uniform(-amplitude, amplitude, size=(int(inner.sum()), dim)) * base.spacing
    return base.replace(points=pts)


def peak_rss_mb() -> float:
    # ru_maxrss is in KiB on Linux, bytes on macOS.
    scale = 1.0 if sys.platform == "darwin" else 1024.0
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * scale / 2**20


def time_bare(points: np.ndarray, radius: float) -> tuple[float, int]:
    gc.collect()
    t0 = time.perf_counter()
    half = cKDTree(points).query_pairs(radius, output_type="ndarray")
    elapsed = time.perf_counter() - t0
    count = len(half)
    del half
    return elapsed, count


def worker(spec: dict) -> dict:
    """One stage of one case, in this process: raw timings and the peak RSS."""
    cloud = jittered_lattice(spec["dim"], spec["n"], spec["amplitude"], spec["seed"])
    eta, kernel = spec["eta"], spec["kernel"]
    radius = 2.0 * eta * cloud.spacing
    out: dict = {"n": cloud.n, "rss_cloud_mb": peak_rss_mb()}
    times: dict[str, list[float]] = {}
    # Warm-up runs are discarded: the first touch of fresh memory can cost more than the work.
    for rep in range(spec["warmup"] + spec["repeats"]):
        run: dict[str, float] = {}
        run["bare"], out["half_pairs"] = time_bare(cloud.points, radius)
        gc.collect()
        if spec["stage"] == "pairs":
            t0 = time.perf_counter()
            pairs = neighbour_pairs(cloud.points, radius)
            run["pairs"] = time.perf_counter() - t0
            out["ordered_pairs"] = len(pairs)
            del pairs
        else:
            geo = Geometry(cloud, eta=eta, kernel=kernel, gradient="sph")
            t0 = time.perf_counter()
            _ = geo.pairs
            t1 = time.perf_counter()
            gmat = geo.gradient_matrix
            t2 = time.perf_counter()
            run["G"], run["G_after_pairs"] = t2 - t0, t2 - t1
            out["G_nnz"] = int(gmat.nnz)
            del geo, gmat
        if rep >= spec["warmup"]:
            for key, value in run.items():
                times.setdefault(key, []).append(value)
    out.update(times)
    out["rss_peak_mb"] = peak_rss_mb()
    return out


def run_worker(module: str, spec: dict) -> dict:
    """Run ``python -m module --worker spec`` in a fresh process (its own peak RSS); its last
    stdout line is JSON."""
    proc = subprocess.run(
        [sys.executable, "-m", module, "--worker", json.dumps(spec)],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    if proc.returncode != 0:
        raise RuntimeError(f"worker {spec} failed:\n{proc.stderr}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def environment() -> dict:
    """Versions, machine, date, the numba switch and the reference of every benchmark's JSON
    meta."""
    return {
        "anisph": anisph.__version__,
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "date": time.strftime("%Y-%m-%dT%H:%M:%S"),
        "numba_kernels": compiled.enabled(),
        "reference": 'cKDTree(points).query_pairs(2h, output_type="ndarray"), tree build included',
    }


def merged(path: Path, rows: list[dict], key) -> list[dict]:
    """The rows already in ``path`` whose ``key`` no new row has, then ``rows`` (for
    ``--append``)."""
    if not path.exists():
        return rows
    fresh = {key(r) for r in rows}
    return [r for r in json.loads(path.read_text())["results"] if key(r) not in fresh] + rows


def write_results(path: Path, meta: dict, rows: list[dict], **extra) -> None:
    """Write {"meta": meta, "results": rows, **extra} as JSON to ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"meta": meta, "results": rows, **extra}, indent=2) + "\n")
    print(f"written {path}")


def run_case(dim: int, n: int, args: argparse.Namespace) -> dict:
    spec = {
        "dim": dim,
        "n": n,
        "eta": args.eta,
        "kernel": args.kernel,
        "amplitude": args.amplitude,
        "seed": args.seed,
        "repeats": args.repeats,
        "warmup": args.warmup,
    }
    pairs_run = run_worker("benchmarks.bench_core", {**spec, "stage": "pairs"})
    g_run = run_worker("benchmarks.bench_core", {**spec, "stage": "G"})
    med = statistics.median
    bare_p, bare_g = med(pairs_run["bare"]), med(g_run["bare"])
    return {
        "dim": dim,
        "n": pairs_run["n"],
        "ordered_pairs": pairs_run["ordered_pairs"],
        "G_nnz": g_run["G_nnz"],
        "bare_s": bare_p,
        "pairs_s": med(pairs_run["pairs"]),
        "pairs_ratio": med(pairs_run["pairs"]) / bare_p,
        "G_s": med(g_run["G"]),
        "G_ratio": med(g_run["G"]) / bare_g,
        "G_after_pairs_s": med(g_run["G_after_pairs"]),
        "G_after_pairs_ratio": med(g_run["G_after_pairs"]) / bare_g,
        "bare_in_G_process_s": bare_g,
        "peak_rss_pairs_mb": pairs_run["rss_peak_mb"],
        "peak_rss_G_mb": g_run["rss_peak_mb"],
        "rss_cloud_mb": pairs_run["rss_cloud_mb"],
        "runs": {"pairs_process": pairs_run, "G_process": g_run},
    }


def format_table(rows: list[dict]) -> str:
    head = (
        f"{'d':>2} {'N':>9} {'pairs P':>11} {'bare s':>8} {'pairs s':>8} {'x bare':>6} | "
        f"{'bare s':>8} "
        f"{'G s':>8} {'x bare':>6} {'G-only s':>8} {'x bare':>6} | {'RSS pairs':>10} {'RSS G':>9}"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(
            f"{r['dim']:>2} {r['n']:>9} {r['ordered_pairs']:>11} {r['bare_s']:>8.3f} "
            f"{r['pairs_s']:>8.3f} "
            f"{r['pairs_ratio']:>6.2f} | {r['bare_in_G_process_s']:>8.3f} {r['G_s']:>8.3f} "
            f"{r['G_ratio']:>6.2f} "
            f"{r['G_after_pairs_s']:>8.3f} {r['G_after_pairs_ratio']:>6.2f} | "
            f"{r['peak_rss_pairs_mb']:>8.0f}MB {r['peak_rss_G_mb']:>7.0f}MB"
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
    parser.add_argument("--eta", type=float, default=2.0, help="h / dx (default 2.0)")
    parser.add_argument("--kernel", default="cubic", choices=["cubic", "wendland"])
    parser.add_argument(
        "--amplitude", type=float, default=0.3, help="jitter amplitude in dx (default 0.3)"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--repeats", type=int, default=3, help="runs per measurement, median reported (>= 3)"
    )
    parser.add_argument(
        "--warmup", type=int, default=1, help="discarded runs before the timed ones (default 1)"
    )
    parser.add_argument(
        "--output", type=Path, default=DEFAULT_OUTPUT, help="JSON file (default %(default)s)"
    )
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)

    if args.worker:
        print(json.dumps(worker(json.loads(args.worker))))
        return 0
    if args.repeats < 3:
        parser.error("--repeats must be at least 3 (median of >= 3 runs)")
    cases = parse_sizes(args.sizes)

    rows = []
    for dim, n in cases:
        rows.append(run_case(dim, n, args))
        print(f"done {dim}D N={rows[-1]['n']}", file=sys.stderr, flush=True)
    print(
        f"eta = {args.eta}, kernel = {args.kernel}, jitter {args.amplitude}, median of "
        f"{args.repeats}; "
        "'x bare' = time / bare cKDTree.query_pairs(2h) timed in the same process (left: pairs "
        "process, right: G process)"
    )
    print(format_table(rows))

    meta = {
        "eta": args.eta,
        "kernel": args.kernel,
        "amplitude": args.amplitude,
        "seed": args.seed,
        "repeats": args.repeats,
        "warmup": args.warmup,
        **environment(),
    }
    write_results(args.output, meta, rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
