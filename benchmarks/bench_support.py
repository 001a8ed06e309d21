"""The default path's support and its cost at a million particles (issue 28).

- ``support``: e_p of each kernel scheme over eta (h / dx) on the seed problem (tensor N), its 3D
  analogue and the smooth heterogeneous case, lattices and jitter 0.3 (seed 0), three levels:
  the fitted order and constant per (case, cloud, scheme, eta), the pairs of the finest level.
  The figures behind each scheme's ``capabilities.default_eta``.
- ``million``: ``anisph.solve(case.problem(cloud))`` at every default on the 1001 x 1001 lattice
  jittered by 0.3 (seed problem, tensor N), and again at tol 1e-8: each run in a fresh worker
  process (end to end after the cloud, its stages, its peak RSS), medians of ``--repeats``.

Usage::

    python -m benchmarks support                  # both, 3 repeats of the million
    python -m benchmarks support --part support --quick
    python -m benchmarks support --part million --n 1000 --repeats 3
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import anisph
from anisph.analysis.convergence import fit_rate
from benchmarks.bench_core import environment, peak_rss_mb, run_worker, write_results

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OUTPUT = ROOT / "benchmarks" / "results" / "support.json"

ETAS = (1.1, 1.3, 1.5, 2.0)
SCHEMES = ("full-moment", "lukyanov-vuik", "mfdm")
STUDIES = (
    # (case, options, dim, levels n: (n + 1)^dim particles)
    ("seed", {"tensor": "N"}, 2, (50, 100, 200)),
    ("smooth-heterogeneous", {}, 2, (40, 80, 160)),
    ("seed-3d", {"tensor": "N"}, 3, (12, 20, 32)),
)
CLOUDS = ("lattice", "jitter 0.3")


def cloud_of(kind: str, dim: int, n: int) -> anisph.ParticleCloud:
    cloud = anisph.lattice((n + 1,) * dim)
    return cloud if kind == "lattice" else anisph.jitter(cloud, 0.3, seed=0)


def support_rows(studies: tuple[Any, ...]) -> list[dict[str, Any]]:
    """One row per (case, cloud, scheme, eta): e_p per level, the fitted order and constant."""
    rows = []
    for name, options, dim, levels in studies:
        case = anisph.cases.get_case(name, **options)
        for kind in CLOUDS:
            clouds = [cloud_of(kind, dim, n) for n in levels]
            for scheme in SCHEMES:
                for eta in ETAS:
                    errors, pairs, seconds = [], 0, 0.0
                    for cloud in clouds:
                        t0 = time.perf_counter()
                        try:
                            with warnings.catch_warnings():
                                warnings.simplefilter("ignore")
                                solution = anisph.solve(case.problem(cloud), scheme, eta=eta)
                        except (ValueError, anisph.SolverError) as exc:
                            errors.append(None)
                            failure = str(exc).split(";")[0][:80]
                            continue
                        seconds = time.perf_counter() - t0
                        errors.append(float(anisph.errors(solution)["e_p"]))
                        pairs = int(solution.info["pairs"])
                    row: dict[str, Any] = {
                        "case": name,
                        "cloud": kind,
                        "scheme": scheme,
                        "eta": eta,
                        "levels": list(levels),
                        "e_p": errors,
                        "pairs_finest": pairs,
                        "seconds_finest": seconds,
                    }
                    if None in errors:
                        row["failure"] = failure
                    else:
                        spacing = [1.0 / n for n in levels]
                        row["C_p"], row["alpha_p"] = fit_rate(spacing, errors)
                    rows.append(row)
                    print(support_line(row), flush=True)
    return rows


def support_line(row: dict[str, Any]) -> str:
    head = f"{row['case']:<21} {row['cloud']:<10} {row['scheme']:<13} {row['eta']:>4g}"
    if "failure" in row:
        return f"{head}  failed: {row['failure']}"
    errors = " ".join(f"{e:.3e}" for e in row["e_p"])
    return (
        f"{head}  e_p {errors}  alpha {row['alpha_p']:.2f}  pairs {row['pairs_finest']:>9}  "
        f"{row['seconds_finest']:.2f} s"
    )


def million_worker(spec: dict[str, Any]) -> dict[str, Any]:
    """One default solve in this process (fresh): its timings, iterations, e_p and peak RSS."""
    case = anisph.cases.get_case("seed", tensor="N")
    cloud = anisph.jitter(anisph.lattice((spec["n"] + 1,) * 2), 0.3, seed=0)
    problem = case.problem(cloud)
    t0 = time.perf_counter()
    tol = spec["tol"]
    solution = anisph.solve(problem) if tol is None else anisph.solve(problem, tol=tol)
    total = time.perf_counter() - t0
    info = solution.info
    return {
        "n": cloud.n,
        "tol": spec["tol"],
        "total": total,
        "timings": info["timings"],
        "scheme": info["scheme"],
        "eta": info["eta"],
        "nnz": info["nnz"],
        "solver": info["solver"],
        "iterations": info["iterations"],
        "e_p": float(anisph.errors(solution)["e_p"]),
        "rss_mb": peak_rss_mb(),
    }


def million(n: int, repeats: int) -> list[dict[str, Any]]:
    """Medians of ``repeats`` fresh workers per tolerance (the library's default, then 1e-8),
    interleaved."""
    runs: dict[Any, list[dict[str, Any]]] = {None: [], 1e-8: []}
    for _ in range(repeats):
        for tol in runs:
            runs[tol].append(run_worker("benchmarks.bench_support", {"n": n, "tol": tol}))
    out = []
    for tol, results in runs.items():
        solve_times = [r["timings"].get("solve", float("nan")) for r in results]
        row = {
            **results[-1],
            "total": statistics.median(r["total"] for r in results),
            "solve": statistics.median(solve_times),
            "totals": [r["total"] for r in results],
            "rss_mb": max(r["rss_mb"] for r in results),
        }
        out.append(row)
        print(
            f"n = {row['n']}, tol {'default' if tol is None else f'{tol:g}'}: "
            f"{row['total']:.1f} s end to end (solve {row['solve']:.1f} s, {row['solver']} "
            f"{row['iterations']} its), {row['scheme']} eta {row['eta']:g}, nnz {row['nnz']}, "
            f"e_p {row['e_p']:.3g}, peak {row['rss_mb'] / 1024:.2f} GB",
            flush=True,
        )
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--part", choices=("support", "million", "both"), default="both")
    parser.add_argument("--n", type=int, default=1000, help="million: lattice intervals per axis")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help="support: the 2D seed case only")
    parser.add_argument("--output", default=str(DEFAULT_OUTPUT))
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        print(json.dumps(million_worker(json.loads(args.worker))))
        return 0
    rows = support_rows(STUDIES[:1] if args.quick else STUDIES) if args.part != "million" else []
    big = million(args.n, args.repeats) if args.part != "support" else []
    write_results(Path(args.output), environment(), rows, million=big)
    return 0


if __name__ == "__main__":
    sys.exit(main())
