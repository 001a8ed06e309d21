"""Benchmark on real geology: SPE10 layers (and the 3D model) against the TPFA reference.

For each layer of ``--layers`` (pressure drop along x, no flow on y-/y+; the ``spe10`` case) and
each cloud of ``--jitter`` (cell-centre particles, jittered inside their cells): the TPFA reference
on the cells refined ``--refine`` x ``--refine`` (TPFA_r), TPFA on the cells themselves (TPFA_1),
and every scheme of ``--schemes`` on the grid's cloud. Per run:

- ``p_error``: relative L2 error of the cell pressures against TPFA_r averaged back onto the cells,
  sqrt(sum (p - p_ref)^2 / sum p_ref^2) over the cells;
- ``keff`` and ``keff_error``: k_eff = Q L / (A dp) with Q the inflow through x-
  (``Solution.boundary_flux``), relative to TPFA_r's;
- ``outside``: particles with p outside [0, 1] by more than 1e-12 (the maximum principle), and the
  range of p;
- ``balance``: |inflow - outflow| / outflow with inflow counted positive (0 to round-off for a
  conservative scheme); k_eff and balance are NaN for a scheme without rows at its boundary
  particles (mfdm);
- ``time``: the solve, seconds; ``error``: the message when a scheme fails (SolverError, ...).

brookshaw runs with ``neumann_rows="conservative"`` (its boundary fluxes then balance), the other
schemes with their defaults, unless ``--neumann-rows`` says otherwise. ``--full`` adds the 3D model
(1.122 M cells): TPFA_1 with AMG, and the schemes of ``--full-schemes``. Prints a Markdown table per
layer and writes JSON. Usage::

    python -m benchmarks geology --spe10 ../shared/data/spe10/spe_perm.dat.gz
    python -m benchmarks.bench_geology --layers 1 50 85 --jitter 0 0.3 --schemes brookshaw mfdm
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

import anisph
from anisph.cases import get_case
from anisph.core.exceptions import SolverError
from benchmarks.bench_core import environment, write_results

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SPE10 = ROOT.parent / "shared" / "data" / "spe10" / "spe_perm.dat.gz"
DEFAULT_OUTPUT = ROOT / "benchmarks" / "results" / "geology.json"
DEFAULT_SCHEMES = ("voronoi", "brookshaw", "schwaiger", "lukyanov-vuik", "full-moment", "mfdm")


def targets(tpfa_1: dict[str, float], jitter: float) -> tuple[float, float]:
    """The bounds of the discontinuous-media issue on (p error, |k_eff error|): cell-centre
    particles max(2 TPFA_1, 1e-2) and max(1.25 TPFA_1, 5 %), jittered ones max(3 TPFA_1, 2e-2)
    and max(2 TPFA_1, 10 %)."""
    p1, k1 = tpfa_1["p_error"], abs(tpfa_1["keff_error"])
    if jitter == 0:
        return max(2 * p1, 1e-2), max(1.25 * k1, 0.05)
    return max(3 * p1, 2e-2), max(2 * k1, 0.10)


def _keff(case: Any, inflow: float) -> float:
    extent = case.grid().extent
    area = float(np.prod(extent[1:]))
    return inflow * float(extent[0]) / area


def _rows(scheme: str, override: str | None) -> str | None:
    if override is not None:
        return override
    return "conservative" if scheme == "brookshaw" else None


def run_layer(
    case: Any, jitters: list[float], schemes: list[str], refine: int, rows: str | None
) -> dict[str, Any]:
    """Every figure of one case: the references, then each scheme on each cloud."""
    grid = case.grid()
    t0 = time.perf_counter()
    fine = case.reference(refine=refine)
    t_fine = time.perf_counter() - t0
    p_ref = (
        grid.refined(refine).coarsened_values(fine.pressure, refine)
        if refine > 1
        else (fine.pressure)
    )
    k_ref = _keff(case, -fine.boundary_flux("x-"))
    t0 = time.perf_counter()
    coarse = case.reference()
    t_coarse = time.perf_counter() - t0

    def p_error(p_cells: np.ndarray) -> float:
        return float(np.sqrt(np.sum((p_cells - p_ref) ** 2) / np.sum(p_ref**2)))

    out: dict[str, Any] = {
        "case": case.label,
        "cells": grid.n_cells,
        "reference": {"refine": refine, "keff": k_ref, "time": t_fine},
        "tpfa_1": {
            "p_error": p_error(coarse.pressure),
            "keff": _keff(case, -coarse.boundary_flux("x-")),
            "time": t_coarse,
        },
        "runs": [],
    }
    out["tpfa_1"]["keff_error"] = out["tpfa_1"]["keff"] / k_ref - 1.0
    for jitter in jitters:
        cloud = case.cloud(jitter=jitter, cells=False)
        problem = case.problem(cloud)
        cells = cloud.fields["face"] == -1
        # Cell particles are in the grid's order: their pressures are the cells'.
        face = cloud.fields["face"]
        for scheme in schemes:
            record: dict[str, Any] = {"jitter": jitter, "scheme": scheme}
            record["neumann_rows"] = _rows(scheme, rows)
            t0 = time.perf_counter()
            try:
                solution = anisph.solve(problem, scheme=scheme, neumann_rows=record["neumann_rows"])
            except (SolverError, ValueError) as exc:
                record["error"] = f"{type(exc).__name__}: {exc}"[:300]
                record["time"] = time.perf_counter() - t0
                out["runs"].append(record)
                continue
            record["time"] = time.perf_counter() - t0
            p = solution.pressure
            try:
                inflow = -solution.boundary_flux(face == 0)
                outflow = solution.boundary_flux(face == 1)
            except ValueError:  # no rows at the boundary particles (mfdm): no fluxes there
                inflow = outflow = float("nan")
            record.update(
                p_error=p_error(p[cells]),
                keff=_keff(case, inflow),
                keff_error=_keff(case, inflow) / k_ref - 1.0,
                outside=int(((p < -1e-12) | (p > 1 + 1e-12)).sum()),
                p_min=float(p.min()),
                p_max=float(p.max()),
                balance=abs(inflow - outflow) / max(abs(outflow), 1e-300),
                solver=solution.info.get("solver"),
                iterations=solution.info.get("iterations"),
            )
            out["runs"].append(record)
    return out


def table(result: dict[str, Any]) -> str:
    """A Markdown table of one case."""
    t1 = result["tpfa_1"]
    lines = [
        f"### {result['case']} ({result['cells']} cells; reference TPFA refined "
        f"{result['reference']['refine']}x, k_eff {result['reference']['keff']:.4g})",
        "",
        f"TPFA_1: p error {t1['p_error']:.3g}, k_eff error {100 * t1['keff_error']:+.1f} %, "
        f"{t1['time']:.2f} s",
        "",
        "| jitter | scheme | p error | k_eff error | outside [0,1] | p range | balance | targets | "
        "time |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in result["runs"]:
        if "error" in r:
            lines.append(
                f"| {r['jitter']:g} | {r['scheme']} | {r['error'][:80]} | | | | | no | "
                f"{r['time']:.1f} s |"
            )
            continue
        p_bound, k_bound = targets(t1, r["jitter"])
        met = (
            r["p_error"] <= p_bound
            and abs(r["keff_error"]) <= k_bound
            and r["p_min"] >= -1e-12
            and r["p_max"] <= 1 + 1e-12
        )
        lines.append(
            f"| {r['jitter']:g} | {r['scheme']} | {r['p_error']:.3g} | "
            f"{100 * r['keff_error']:+.1f} % | {r['outside']} | [{r['p_min']:.3g}, "
            f"{r['p_max']:.3g}] | {r['balance']:.1e} | {'yes' if met else 'no'} | "
            f"{r['time']:.1f} s |"
        )
    return "\n".join(lines)


def full_table(full: dict[str, Any]) -> str:
    """A Markdown table of the 3D model."""
    t1 = full["tpfa_1"]
    lines = [
        f"### {full['case']}",
        "",
        f"TPFA_1 (AMG): k_eff {t1['keff']:.4g}, {t1['iterations']} iterations, {t1['time']:.1f} s",
        "",
        "| scheme | k_eff vs TPFA_1 | p range | iterations | time | time / TPFA_1 |",
        "|---|---|---|---|---|---|",
    ]
    for r in full["runs"]:
        if "error" in r:
            lines.append(f"| {r['scheme']} | {r['error'][:80]} | | | {r['time']:.0f} s | |")
            continue
        lines.append(
            f"| {r['scheme']} | {100 * r['keff_vs_tpfa1']:+.2f} % | [{r['p_min']:.3g}, "
            f"{r['p_max']:.3g}] | {r['iterations']} | {r['time']:.0f} s | "
            f"{r['time'] / t1['time']:.1f} |"
        )
    return "\n".join(lines)


def run_full(path: str, schemes: list[str]) -> dict[str, Any]:
    """The 3D model: TPFA_1 with AMG and the chosen schemes (p range, k_eff against TPFA_1)."""
    case = get_case("spe10", path=path, layer=None)
    t0 = time.perf_counter()
    ref = case.reference(solver="amg", tol=1e-9)
    out: dict[str, Any] = {
        "case": case.label,
        "tpfa_1": {
            "time": time.perf_counter() - t0,
            "iterations": ref.info.get("iterations"),
            "keff": _keff(case, -ref.boundary_flux("x-")),
        },
        "runs": [],
    }
    if schemes:
        problem = case.problem(case.cloud(cells=False))
        face = problem.cloud.fields["face"]
        for scheme in schemes:
            record: dict[str, Any] = {"scheme": scheme}
            t0 = time.perf_counter()
            try:
                solution = anisph.solve(problem, scheme=scheme, neumann_rows=_rows(scheme, None))
            except (SolverError, ValueError) as exc:
                record["error"] = f"{type(exc).__name__}: {exc}"[:300]
            else:
                try:
                    inflow = -solution.boundary_flux(face == 0)
                except ValueError:
                    inflow = float("nan")
                record.update(
                    keff=_keff(case, inflow),
                    keff_vs_tpfa1=_keff(case, inflow) / out["tpfa_1"]["keff"] - 1.0,
                    p_min=float(solution.pressure.min()),
                    p_max=float(solution.pressure.max()),
                    iterations=solution.info.get("iterations"),
                )
            record["time"] = time.perf_counter() - t0
            out["runs"].append(record)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--spe10", default=os.environ.get("ANISPH_SPE10", str(DEFAULT_SPE10)))
    parser.add_argument("--layers", type=int, nargs="+", default=[1, 50, 85])
    parser.add_argument("--jitter", type=float, nargs="+", default=[0.0, 0.3])
    parser.add_argument("--schemes", nargs="+", default=list(DEFAULT_SCHEMES))
    parser.add_argument("--refine", type=int, default=4)
    parser.add_argument("--neumann-rows", default=None)
    parser.add_argument("--full", action="store_true", help="add the 3D model")
    parser.add_argument("--full-schemes", nargs="*", default=[])
    parser.add_argument("--output", default=str(DEFAULT_OUTPUT))
    args = parser.parse_args(argv)
    if not Path(args.spe10).is_file():
        parser.error(f"--spe10: {args.spe10} is not a file")
    layers = []
    for layer in args.layers:
        case = get_case("spe10", path=args.spe10, layer=layer)
        result = run_layer(case, args.jitter, args.schemes, args.refine, args.neumann_rows)
        layers.append(result)
        print(table(result), "\n", flush=True)
    full = run_full(args.spe10, args.full_schemes) if args.full else None
    if full is not None:
        print(full_table(full), flush=True)
    write_results(Path(args.output), environment(), layers, full=full)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
