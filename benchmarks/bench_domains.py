"""Benchmark of clouds on domains and of voronoi's cells clipped by a domain's walls.

- ``fill disc`` / ``fill L-shape``: :func:`anisph.fill` of about ``--fill`` particles (2D, jitter
  0.3) in the unit disc and in the L-shaped polygon [0, 2]^2 minus [1, 2]^2;
- ``voronoi box`` / ``voronoi disc``: the assembly of voronoi (seed tensor, Dirichlet data, from
  scratch: the geometry's pair search included) on about ``--voronoi`` particles, a jittered
  lattice of the unit square (cells clipped by the box) and a filled disc (cells clipped by its
  curved wall), and the ratio of the two per particle;
- ``full-moment uniform`` / ``full-moment variable``: full-moment's solve less its linear
  solve (the smoothing lengths with their growth check, the pairs, the assembly; seed tensor,
  from scratch) on a jittered lattice of about ``--voronoi`` particles with one smoothing length
  (the compiled kernels) and with one per particle (:mod:`anisph.core.smoothing`, the numpy
  paths), and their ratio.

Medians of ``--repeats`` runs, each figure in a fresh worker process (its own peak RSS).
Usage::

    python -m benchmarks.bench_domains
    python -m benchmarks.bench_domains --fill 1e6 --voronoi 1e5 --repeats 3
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

from benchmarks.bench_core import environment, peak_rss_mb, run_worker, write_results

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OUTPUT = ROOT / "benchmarks" / "results" / "domains.json"

L_SHAPE = [(0.0, 0.0), (2.0, 0.0), (2.0, 1.0), (1.0, 1.0), (1.0, 2.0), (0.0, 2.0)]


def _domain(name: str):
    from anisph.core.domains import Polygon, disc

    return disc((0.0, 0.0), 1.0) if name == "disc" else Polygon(L_SHAPE)


def worker(spec: dict) -> dict:
    import anisph

    times = []
    if spec["stage"] == "fill":
        domain = _domain(spec["domain"])
        spacing = (domain.measure / spec["n"]) ** 0.5
        anisph.fill(domain, 10 * spacing, jitter=0.3)  # imports and first calls outside
        for seed in range(spec["repeats"]):
            t0 = time.perf_counter()
            cloud = anisph.fill(domain, spacing, jitter=0.3, seed=seed)
            times.append(time.perf_counter() - t0)
        return {"n": cloud.n, "time": times, "rss_peak_mb": peak_rss_mb()}
    case = anisph.cases.get_case("seed")
    if spec["stage"] == "smoothing":
        side = int(round(spec["n"] ** 0.5))
        cloud = anisph.jitter(anisph.lattice((side, side)), 0.3, seed=0)
        problem = case.problem(cloud)
        for _ in range(spec["repeats"]):
            # Everything but the linear solve: the lengths (with variable ones their growth
            # check), the pairs and the assembly.
            t0 = time.perf_counter()
            solution = anisph.solve(problem, scheme="full-moment", smoothing=spec["smoothing"])
            times.append(time.perf_counter() - t0 - solution.info["timings"]["solve"])
            del solution
        return {"n": cloud.n, "time": times, "rss_peak_mb": peak_rss_mb()}
    if spec["domain"] == "box":
        side = int(round(spec["n"] ** 0.5))
        cloud = anisph.jitter(anisph.lattice((side, side)), 0.3, seed=0)
    else:
        domain = _domain(spec["domain"])
        cloud = anisph.fill(domain, (domain.measure / spec["n"]) ** 0.5, jitter=0.3, seed=0)
    problem = anisph.Problem(
        cloud, mobility=case.mobility, source=case.source, dirichlet=case.pressure
    )
    for _ in range(spec["repeats"]):
        solution = anisph.solve(problem, scheme="voronoi")
        times.append(solution.info["timings"]["assembly"])
        del solution
    return {"n": cloud.n, "time": times, "rss_peak_mb": peak_rss_mb()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.bench_domains", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--fill", type=float, default=1e6, help="particles of the fill figures")
    parser.add_argument(
        "--voronoi", type=float, default=1e5, help="particles of the voronoi figures"
    )
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT)
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        print(json.dumps(worker(json.loads(args.worker))))
        return 0
    specs = [
        ("fill disc", {"stage": "fill", "domain": "disc", "n": int(args.fill)}),
        ("fill L-shape", {"stage": "fill", "domain": "L", "n": int(args.fill)}),
        ("voronoi box", {"stage": "voronoi", "domain": "box", "n": int(args.voronoi)}),
        ("voronoi disc", {"stage": "voronoi", "domain": "disc", "n": int(args.voronoi)}),
        (
            "full-moment uniform",
            {"stage": "smoothing", "smoothing": "uniform", "n": int(args.voronoi)},
        ),
        (
            "full-moment variable",
            {"stage": "smoothing", "smoothing": "variable", "n": int(args.voronoi)},
        ),
    ]
    rows = []
    for figure, spec in specs:
        raw = run_worker("benchmarks.bench_domains", {**spec, "repeats": args.repeats})
        rows.append(
            {
                "figure": figure,
                "n": raw["n"],
                "runs": len(raw["time"]),
                "time_s": statistics.median(raw["time"]),
                "peak_rss_mb": raw["rss_peak_mb"],
            }
        )
        print(f"  {figure}: N={raw['n']} {rows[-1]['time_s']:.3f} s", file=sys.stderr, flush=True)
    for prefix, reference in (("voronoi", "voronoi box"), ("full-moment", "full-moment uniform")):
        base = next(r for r in rows if r["figure"] == reference)
        for r in rows:
            if r["figure"].startswith(prefix):
                # Per particle: the clouds differ a little in size.
                r["ratio"] = (r["time_s"] / r["n"]) / (base["time_s"] / base["n"])
    print(f"{'figure':<20} {'N':>9} {'time s':>8} {'ratio':>7} {'RSS MB':>7}")
    for r in rows:
        ratio = f"{r['ratio']:7.2f}" if "ratio" in r else f"{'':7}"
        print(f"{r['figure']:<20} {r['n']:>9} {r['time_s']:8.3f} {ratio} {r['peak_rss_mb']:7.0f}")
    write_results(args.output, {"repeats": args.repeats, **environment()}, rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
