"""The voronoi jump fit (:mod:`anisph.operators.jump_fit`) on layered media: accuracy with and
without it, and what it costs.

- ``convergence``: :func:`anisph.analysis.convergence.convergence_study` of voronoi with
  ``jump_fit`` True and False on the ``layered`` case (piecewise-linear p), at a contrast of 1e6
  (mobilities 1, 1e4, 0.01), with p curved across the jumps (``LayeredCase(a=2)``, source -2) and
  along them (``LayeredCase(e=1)``, source -2 m(x)), and a disc of mobility 10 in 1 (the
  ``inclusion`` case, a curved jump, source -4), on the lattice and on jitter 0.3: the
  errors of every level and the fitted rates over ``--levels`` (meaningless where the errors are
  round-off: the scheme is exact there).
- ``cost``: ``anisph.solve`` of the layered case on jitter 0.3 with about ``--particles``
  particles, fit and series interleaved ``--repeats`` times in this process: median assembly and
  end-to-end times, the solver's iterations, the fit's rows and pairs.

Usage::

    python -m benchmarks.bench_jumps
    python -m benchmarks.bench_jumps --levels 16,32,64 --particles 2e4 --repeats 1
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from pathlib import Path

import numpy as np

import anisph
from anisph.analysis.convergence import convergence_study, level_cloud
from anisph.cases import get_case
from anisph.cases.layered import InclusionCase, LayeredCase
from benchmarks.bench_core import write_results

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OUTPUT = ROOT / "benchmarks" / "results" / "jumps.json"
CASES = {
    "layered": LayeredCase(),
    "layered 1e6": LayeredCase(mobilities=(1.0, 1e4, 0.01)),
    "layered a=2": LayeredCase(a=2.0),
    "layered e=1": LayeredCase(e=1.0),
    "inclusion": InclusionCase(),
}


def convergence(levels: list[int]) -> list[dict]:
    """One row per case, distribution and jump_fit."""
    rows = []
    for name, case in CASES.items():
        for distribution in ("uniform", "high"):
            for fit in (True, False):
                t0 = time.perf_counter()
                result = convergence_study(
                    case, scheme="voronoi", distribution=distribution, levels=levels, jump_fit=fit
                )
                rows.append(
                    {
                        "case": name,
                        "distribution": distribution,
                        "jump_fit": fit,
                        "e_p": [level.e_p for level in result.errors],
                        "e_u": [level.e_u for level in result.errors],
                        "alpha_p": result.rates["p"],
                        "alpha_u": result.rates["u"],
                        "seconds": time.perf_counter() - t0,
                    }
                )
                r = rows[-1]
                print(
                    f"{name:<12} {distribution:<8} {'fit' if fit else 'series':<7} "
                    f"e_p {' '.join(f'{v:8.1e}' for v in r['e_p'])} "
                    f"e_u {' '.join(f'{v:8.1e}' for v in r['e_u'])} "
                    f"alpha_p {r['alpha_p']:6.2f} alpha_u {r['alpha_u']:6.2f}",
                    flush=True,
                )
    return rows


def cost(particles: float, repeats: int) -> dict:
    """Fit against series on one cloud, interleaved."""
    case = get_case("layered")
    n = max(4, int(round(math.sqrt(particles))) - 1)
    problem = case.problem(level_cloud(case, n, "high"))
    runs: dict[bool, list[dict]] = {True: [], False: []}
    for _ in range(repeats):
        for fit in (True, False):
            t0 = time.perf_counter()
            solution = anisph.solve(problem, scheme="voronoi", solver="amg", jump_fit=fit)
            wall = time.perf_counter() - t0
            exact = case.pressure(problem.cloud.points)
            runs[fit].append(
                {
                    "wall_s": wall,
                    "assembly_s": solution.info["timings"]["assembly"],
                    "iterations": solution.info["iterations"],
                    "e_p": float(
                        np.sqrt(np.mean((solution.pressure - exact) ** 2) / np.mean(exact**2))
                    ),
                    "jump_fit": solution.info["voronoi"]["jump_fit"],
                }
            )
    out: dict = {"particles": problem.cloud.n, "repeats": repeats}
    for fit, values in runs.items():
        key = "fit" if fit else "series"
        out[key] = {
            "wall_median_s": statistics.median(v["wall_s"] for v in values),
            "assembly_median_s": statistics.median(v["assembly_s"] for v in values),
            "iterations": values[-1]["iterations"],
            "e_p": values[-1]["e_p"],
            "jump_fit": values[-1]["jump_fit"],
        }
        print(
            f"{key:<7} N {problem.cloud.n}: end to end {out[key]['wall_median_s']:.2f} s, "
            f"assembly {out[key]['assembly_median_s']:.2f} s, "
            f"{out[key]['iterations']} iterations, e_p {out[key]['e_p']:.2e}",
            flush=True,
        )
    out["assembly_ratio"] = out["fit"]["assembly_median_s"] / out["series"]["assembly_median_s"]
    out["wall_ratio"] = out["fit"]["wall_median_s"] / out["series"]["wall_median_s"]
    print(f"fit / series: assembly {out['assembly_ratio']:.2f}, end to end {out['wall_ratio']:.2f}")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--levels", default="20,40,80", help="comma-separated levels")
    parser.add_argument("--particles", type=float, default=1e5, help="particles of the cost run")
    parser.add_argument("--repeats", type=int, default=3, help="repeats of the cost run")
    parser.add_argument("--output", default=str(DEFAULT_OUTPUT), help="JSON file")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error(f"--repeats must be >= 1, got {args.repeats}")
    levels = [int(v) for v in args.levels.split(",")]
    rows = convergence(levels)
    spent = cost(args.particles, args.repeats)
    write_results(Path(args.output), {"levels": levels}, rows, cost=spent)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
