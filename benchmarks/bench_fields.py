"""Benchmark of real field models (issue 25): Eclipse decks read, solved and checked against TPFA.

Rows:

- the shipped SPE9 decks (``spe9``: SPE9_CP.DATA on COORD/ZCORN; ``spe9-cartesian``: SPE9.DATA on
  DX/DY/DZ/TOPS) and the small faulted test deck ``tests/io/eclipse/data/FAULT.DATA``, each with
  its wells held at fixed pressures and as Peaceman wells (the ``deck`` case: injectors at 1,
  producers at 0);
- a synthetic corner-point deck of SPE10 model 2's permeability (``--spe10``) on a geometry this
  script writes (:func:`write_synthetic`: inclined pillars, dipping layers, a vertical fault with
  MULTFLT, SPE10's five-spot of wells held at fixed pressures), 1.122 M cells unless ``--cells``
  asks for fewer; ``--synthetic-repeats`` solve/reference pairs (default 1).

Figures per row:

- ``read``: :func:`anisph.read_grid` of the deck from scratch (the case's cache bypassed), median
  of ``--repeats``, split into its stages (text, keywords, pillars to corners, hexahedra,
  connections, wells) by timing the functions :func:`~anisph.io.eclipse.build.build` calls;
- active cells, wells, connections and the non-neighbour connections among them;
- ``solve``: ``case.cloud()``, ``case.problem(cloud)`` and ``anisph.solve(problem)`` at every
  default (the scheme "auto" takes voronoi on the grid's cells), median of ``--repeats``, with the
  solve's own ``info["timings"]``;
- ``reference``: ``case.reference()`` (TPFA with Eclipse's transmissibilities) end to end, in the
  same process, interleaved with the solves; the ratio solve / reference;
- ``p error``: sqrt(sum (p - p_ref)^2 / sum p_ref^2) over the free cells (not held by a fixed
  well), p the particle pressures (one per active cell) and p_ref the reference's;
- ``share error``: the producers' shares s_w = -q_w / Q of the injected rate Q (anisph's rates and
  the reference's each over their own Q), ||s - s_ref|| / ||s_ref||;
- ``p range`` (the maximum principle asks for [0, 1]) and the injected rate Q of both in rb/day
  per cP (FIELD: the solve's rates times the grid's Darcy constant).

The synthetic deck runs in a worker process (its peak RSS its own): ``ru_maxrss`` after each
stage and the peak of the resident set sampled every 10 ms during each stage. The targets of the
issue are printed beside the figures: read < 2 s (SPE9), p error <= 1e-2, share error <= 2e-2,
p in [0, 1], synthetic solve / reference <= 2. Writes ``benchmarks/results/fields.json``. Usage::

    python -m benchmarks fields --quick              # SPE9 and FAULT only
    python -m benchmarks fields --cells 3e5          # the synthetic deck on every 2nd column
    python -m benchmarks fields --workdir /tmp/fields  # keep the synthetic deck there
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import importlib
import json
import math
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import anisph
from anisph.cases import get_case
from anisph.cases.deck import DECKS
from anisph.io import reservoir
from benchmarks.bench_core import environment, write_results

build_module = importlib.import_module("anisph.io.eclipse.build")

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SPE10 = ROOT.parent / "shared" / "data" / "spe10" / "spe_perm.dat.gz"
DEFAULT_OUTPUT = ROOT / "benchmarks" / "results" / "fields.json"
FAULT_DECK = ROOT / "tests" / "io" / "eclipse" / "data" / "FAULT.DATA"
SHIPPED = ("spe9", "spe9-cartesian")
WELL_MODELS = ("fixed", "peaceman")

TARGETS = {"read_s": 2.0, "p_error": 1e-2, "share_error": 2e-2, "ratio": 2.0}
"""The issue's bounds: read time of SPE9, pressure and share errors against the reference, the
synthetic deck's solve time over the reference's."""

SPE10_SHAPE = (60, 220, 85)
SPE10_CELL = (20.0, 10.0, 2.0)
TOP = 12000.0
"""Depth of the synthetic deck's top at its shallowest pillar, ft."""
DIP = 300.0
"""Depth added over the synthetic deck: 0 at the origin, DIP at the far corner, ft."""
LEAN = 0.02
"""The pillars' lean: x moves by LEAN ft per ft of depth."""
THROW = 3.0
"""The fault's throw, ft: the cells beyond it are this much deeper (1.5 SPE10 layers)."""
MULTFLT = 0.1

# The functions of read_grid and build whose times are the read's stages, by the module that
# calls them.
READ_STAGES = {
    reservoir: {"read_text": "text", "read_deck": "keywords"},
    build_module: {
        "pillar_corners": "corners",
        "block_centred": "corners",
        "hexahedra": "hexahedra",
        "connections": "connections",
        "_wells": "wells",
    },
}


@contextlib.contextmanager
def stage_timer() -> Iterator[dict[str, float]]:
    """Time the stages of :func:`anisph.read_grid` (:data:`READ_STAGES`) while in the block: the
    functions are wrapped where their callers look them up and restored on exit."""
    times: dict[str, float] = {}
    saved = []

    def wrap(fn, label):  # type: ignore[no-untyped-def]
        def timed(*args, **kwargs):  # type: ignore[no-untyped-def]
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                times[label] = times.get(label, 0.0) + time.perf_counter() - t0

        return timed

    for module, names in READ_STAGES.items():
        for name, label in names.items():
            fn = getattr(module, name)
            saved.append((module, name, fn))
            setattr(module, name, wrap(fn, label))
    try:
        yield times
    finally:
        for module, name, fn in saved:
            setattr(module, name, fn)


def timed_read(path: Path) -> tuple[Any, float, dict[str, float]]:
    """``anisph.read_grid(path)``: the grid, its wall time and its stages (the rest of build,
    "other": the deck's multipliers, pore volumes, the grid's arrays)."""
    gc.collect()
    with stage_timer() as stages, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        grid = anisph.read_grid(path)
        elapsed = time.perf_counter() - t0
    stages = dict(stages)
    stages["other"] = elapsed - sum(stages.values())
    return grid, elapsed, stages


class RssSampler:
    """The peak resident set of this process during each stage, sampled every ``interval``
    seconds from /proc/self/statm by a daemon thread (a peak shorter than the interval, or inside
    a call that holds the GIL, can be missed: :func:`maxrss_mb` after the stage bounds it)."""

    def __init__(self, interval: float = 0.01) -> None:
        self.interval = interval
        self.page = os.sysconf("SC_PAGE_SIZE")
        self.available = Path("/proc/self/statm").is_file()
        self.peak = 0.0
        self.peaks: dict[str, float] = {}
        self._stop = threading.Event()
        if self.available:
            threading.Thread(target=self._run, daemon=True).start()

    def current_mb(self) -> float:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * self.page / 2**20

    def _run(self) -> None:
        while not self._stop.wait(self.interval):
            self.peak = max(self.peak, self.current_mb())

    @contextlib.contextmanager
    def stage(self, name: str) -> Iterator[None]:
        if not self.available:
            yield
            return
        self.peak = self.current_mb()
        try:
            yield
        finally:
            self.peaks[name] = max(self.peaks.get(name, 0.0), self.peak, self.current_mb())


def maxrss_mb() -> float:
    # ru_maxrss is in KiB on Linux, bytes on macOS.
    scale = 1.0 if sys.platform == "darwin" else 1024.0
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * scale / 2**20


def solve_default(case: Any) -> tuple[Any, dict[str, float]]:
    """cloud, problem and ``anisph.solve`` at every default: the solution and the three times."""
    gc.collect()
    t0 = time.perf_counter()
    cloud = case.cloud()
    t1 = time.perf_counter()
    problem = case.problem(cloud)
    t2 = time.perf_counter()
    solution = anisph.solve(problem)
    t3 = time.perf_counter()
    return solution, {"cloud": t1 - t0, "problem": t2 - t1, "solve": t3 - t2, "total": t3 - t0}


def timed_reference(case: Any) -> tuple[Any, float]:
    gc.collect()
    t0 = time.perf_counter()
    ref = case.reference()
    return ref, time.perf_counter() - t0


def outcome(solution: Any) -> dict[str, Any]:
    """What :func:`compare` needs of a solution (so that the solution itself can go)."""
    return {
        "pressure": solution.pressure,
        "cell": solution.problem.cloud.fields["cell"],
        "free": ~solution.problem.dirichlet_mask,
        "well_rates": dict(solution.well_rates),
    }


def compare(case: Any, solved: dict[str, Any], ref: Any) -> dict[str, Any]:
    """The agreement of a solution (its :func:`outcome`) with the reference (module docstring):
    p error over the free cells, producers' share error, p range, injected rates in rb/day/cP."""
    grid = case.grid()
    p = solved["pressure"]
    p_ref = ref.pressure[solved["cell"]]
    free = solved["free"]
    rates, ref_rates = solved["well_rates"], ref.well_rates
    injectors = [k for k in rates if grid.wells[k].kind == "injector"]
    producers = [k for k in rates if k not in injectors]
    q = sum(rates[k] for k in injectors)
    q_ref = sum(ref_rates[k] for k in injectors)
    shares = -np.array([rates[k] for k in producers]) / q
    shares_ref = -np.array([ref_rates[k] for k in producers]) / q_ref
    return {
        "p_error": float(np.linalg.norm(p[free] - p_ref[free]) / np.linalg.norm(p_ref[free])),
        "share_error": float(np.linalg.norm(shares - shares_ref) / np.linalg.norm(shares_ref)),
        "p_min": float(p.min()),
        "p_max": float(p.max()),
        "injected": q * case.darcy,
        "injected_ref": q_ref,
        "producers": len(producers),
        "free_cells": int(free.sum()),
    }


def grid_facts(grid: Any) -> dict[str, Any]:
    c = grid.connections
    return {
        "cells": grid.n_active,
        "shape": list(grid.shape),
        "wells": len(grid.wells),
        "connections": c.n,
        "nnc": int(c.nnc.sum()),
        "geometry": grid.info.get("geometry"),
    }


def median_stages(runs: list[dict[str, float]]) -> dict[str, float]:
    return {k: statistics.median(r[k] for r in runs) for k in runs[0]}


def run_deck(path: str, label: str, repeats: int) -> dict[str, Any]:
    """Every figure of one deck: the read (median of ``repeats`` fresh reads), then per well
    model the solves and references (each the median of ``repeats``, interleaved)."""
    deck_path = DECKS[path] if path in DECKS else Path(path)
    reads, read_stages = [], []
    for _ in range(repeats):
        grid, elapsed, stages = timed_read(deck_path)
        reads.append(elapsed)
        read_stages.append(stages)
    out: dict[str, Any] = {
        "deck": label,
        "path": str(deck_path),
        **grid_facts(grid),
        "read_s": statistics.median(reads),
        "read_runs": reads,
        "read_stages": median_stages(read_stages),
        "models": [],
    }
    del grid
    for wells in WELL_MODELS:
        case = get_case("deck", path=path, wells=wells)
        case.grid()  # the case's own read, kept in its cache: not part of the solve's time
        solves, timings, refs, ref_info = [], [], [], []
        for _ in range(repeats):
            solution, times = solve_default(case)
            solves.append(times)
            timings.append(dict(solution.info.get("timings", {})))
            ref, t_ref = timed_reference(case)
            refs.append(t_ref)
            ref_info.append({k: ref.info[k] for k in ("assembly_time", "solve_time")})
        record = {
            "wells": wells,
            "scheme": solution.info["scheme"],
            "solver": solution.info.get("solver"),
            "ref_solver": ref.info.get("solver"),
            "solve_s": statistics.median(t["total"] for t in solves),
            "solve_stages": median_stages(solves),
            "solve_timings": median_stages(timings),
            "reference_s": statistics.median(refs),
            "reference_stages": median_stages(ref_info),
            **compare(case, outcome(solution), ref),
        }
        record["ratio"] = record["solve_s"] / record["reference_s"]
        out["models"].append(record)
    return out


def _number_text(values: NDArray[np.float64], fmt: str, per_line: int = 8) -> str:
    """The numbers of an array keyword: ``N*value`` when all are equal, else ``per_line`` to a
    line."""
    values = np.asarray(values, dtype=float).ravel()
    if values.size and np.all(values == values[0]):
        return f"{values.size}*{fmt % values[0]}\n"
    chunks = []
    line = " ".join([fmt] * per_line) + "\n"
    step = per_line * 2**17
    for start in range(0, values.size, step):
        part = values[start : start + step]
        full = part.size // per_line * per_line
        chunks.append((line * (full // per_line)) % tuple(part[:full].tolist()))
        if full < part.size:
            chunks.append(" ".join([fmt] * (part.size - full)) % tuple(part[full:]) + "\n")
    return "".join(chunks)


def synthetic_geometry(
    shape: tuple[int, int, int], cell: tuple[float, float, float]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """COORD and ZCORN of the synthetic grid.

    Pillar (I, J) (0-based, at x = I dx, y = J dy) is the line x(z) = I dx + LEAN (z - TOP),
    y = J dy; the top of layer k + t (t = 0, 1) of cell (i, j, k) at pillar (I, J) is
    z = TOP + d(I, J) + (k + t) dz + THROW [i >= nx / 2], with the dip
    d = DIP (x / (2 Lx) + (1 - cos(pi y / Ly)) / 4), x, y the pillar's and Lx, Ly the extents.
    """
    nx, ny, nz = shape
    dx, dy, dz = cell
    xp = dx * np.arange(nx + 1)
    yp = dy * np.arange(ny + 1)
    x, y = np.meshgrid(xp, yp)  # (ny + 1, nx + 1): i fastest, as COORD lists the pillars
    dip = DIP * (0.5 * x / xp[-1] + 0.25 * (1.0 - np.cos(np.pi * y / yp[-1])))
    z_top, z_bottom = TOP - 10.0, TOP + DIP + nz * dz + THROW + 10.0
    coord = np.stack(
        [
            x + LEAN * (z_top - TOP),
            y,
            np.full_like(x, z_top),
            x + LEAN * (z_bottom - TOP),
            y,
            np.full_like(x, z_bottom),
        ],
        axis=-1,
    )
    corner_i = (np.arange(nx)[:, None] + (0, 1)).ravel()
    corner_j = (np.arange(ny)[:, None] + (0, 1)).ravel()
    corner_k = (np.arange(nz)[:, None] + (0, 1)).ravel()
    throw = np.repeat(THROW * (np.arange(nx) >= nx // 2), 2)
    zcorn = (
        TOP
        + dip[np.ix_(corner_j, corner_i)][None, :, :]
        + dz * corner_k[:, None, None]
        + throw[None, None, :]
    )
    return coord.ravel(), zcorn.ravel()


def synthetic_wells(shape: tuple[int, int, int]) -> dict[str, tuple[int, int]]:
    """SPE10's five-spot: an injector in the central column, a producer in each corner column
    (1-based i, j; every layer completed)."""
    nx, ny, _ = shape
    return {
        "INJ": ((nx + 1) // 2, (ny + 1) // 2),
        "P1": (1, 1),
        "P2": (nx, 1),
        "P3": (1, ny),
        "P4": (nx, ny),
    }


def write_synthetic(perm: NDArray[np.float64], stride: int, path: Path) -> dict[str, Any]:
    """Write the synthetic corner-point deck to ``path``: SPE10's permeability (``perm`` (n, 3),
    kx, ky, kz, SPE10's order) on every ``stride``-th column in i and j, cells of ``stride`` 20 x
    ``stride`` 10 x 2 ft (the same extent), :func:`synthetic_geometry`, PORO 0.2, the fault
    between i = nx / 2 and nx / 2 + 1 with MULTFLT, :func:`synthetic_wells`."""
    nx0, ny0, nz0 = SPE10_SHAPE
    k = perm.reshape(nz0, ny0, nx0, 3)[:, ::stride, ::stride]
    nz, ny, nx = k.shape[:3]
    shape = (nx, ny, nz)
    cell = (SPE10_CELL[0] * stride, SPE10_CELL[1] * stride, SPE10_CELL[2])
    coord, zcorn = synthetic_geometry(shape, cell)
    n = nx * ny * nz
    wells = synthetic_wells(shape)
    fault = nx // 2
    with open(path, "w") as f:
        f.write(
            f"-- Synthetic corner-point deck (benchmarks/bench_fields.py): SPE10 model 2's\n"
            f"-- permeability, columns at stride {stride}; inclined pillars, dipping layers,\n"
            f"-- a fault at i = {fault}|{fault + 1} thrown {THROW} ft, MULTFLT {MULTFLT}.\n"
            f"RUNSPEC\nTITLE\nSYNTHETIC SPE10 CORNER POINT\n\nDIMENS\n{nx} {ny} {nz} /\n\n"
            "OIL\nWATER\n\nFIELD\n\nSTART\n1 'JAN' 2020 /\n\n"
            f"GRID\n\nSPECGRID\n{nx} {ny} {nz} 1 F /\n\n"
        )
        f.write("COORD\n" + _number_text(coord, "%.4f", 6) + "/\n\n")
        f.write("ZCORN\n" + _number_text(zcorn, "%.4f") + "/\n\n")
        for column, key in enumerate(("PERMX", "PERMY", "PERMZ")):
            f.write(f"{key}\n" + _number_text(k[..., column], "%.10g") + "/\n\n")
        f.write("PORO\n" + _number_text(np.full(n, 0.2), "%g") + "/\n\n")
        f.write(f"FAULTS\n'F1' {fault} {fault} 1 {ny} 1 {nz} 'X' /\n/\n\n")
        f.write(f"MULTFLT\n'F1' {MULTFLT} /\n/\n\nSCHEDULE\n\nWELSPECS\n")
        for name, (i, j) in wells.items():
            phase = "WATER" if name == "INJ" else "OIL"
            f.write(f"'{name}' 'G' {i} {j} 1* '{phase}' /\n")
        f.write("/\n\nCOMPDAT\n")
        for name, (i, j) in wells.items():
            f.write(f"'{name}' {i} {j} 1 {nz} 'OPEN' 1* 1* 1.0 /\n")
        f.write("/\n\nWCONINJE\n'INJ' 'WATER' 'OPEN' 'BHP' 2* 10000.0 /\n/\n\nWCONPROD\n")
        for name in wells:
            if name != "INJ":
                f.write(f"'{name}' 'OPEN' 'BHP' 5* 4000.0 /\n")
        f.write("/\n\nTSTEP\n1 /\n\nEND\n")
    size = path.stat().st_size
    return {"shape": list(shape), "cell_size": list(cell), "stride": stride, "bytes": size}


def stride_for(cells: float) -> int:
    """The column stride in i and j whose synthetic grid is nearest ``cells`` cells (>= 1)."""
    n = math.prod(SPE10_SHAPE)
    return max(1, round(math.sqrt(n / cells)))


def run_synthetic(spec: dict[str, Any]) -> dict[str, Any]:
    """The synthetic deck, in this process: write it, read it (``read_grid``, then the case's
    own read), then ``spec["repeats"]`` interleaved default solves and references."""
    sampler = RssSampler()
    out: dict[str, Any] = {"deck": "synthetic", "rss_mb": {}}
    t0 = time.perf_counter()
    perm = anisph.read_grid(spec["spe10"]).permeability
    out["spe10_read_s"] = time.perf_counter() - t0
    folder = Path(spec["workdir"])
    path = folder / f"SYNTHETIC_{spec['stride']}.DATA"
    t0 = time.perf_counter()
    out.update(write_synthetic(perm, spec["stride"], path))
    out["write_s"] = time.perf_counter() - t0
    del perm
    gc.collect()
    out["rss_mb"]["before_read"] = maxrss_mb()
    with sampler.stage("read"):
        grid, elapsed, stages = timed_read(path)
    out["rss_mb"]["after_read"] = maxrss_mb()
    out.update(grid_facts(grid))
    out["path"] = str(path)
    del grid
    case = get_case("deck", path=str(path), wells="fixed")
    # The case's own read (its cache), timed as a second sample of the read.
    with sampler.stage("read"), stage_timer() as case_stages, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        case.grid()
        case_read = time.perf_counter() - t0
    case_stages = dict(case_stages)
    case_stages["other"] = case_read - sum(case_stages.values())
    out["read_runs"] = [elapsed, case_read]
    out["read_s"] = statistics.median(out["read_runs"])
    out["read_stages"] = median_stages([stages, case_stages])
    solves, timings, refs, ref_info = [], [], [], []
    for _ in range(spec["repeats"]):
        with sampler.stage("solve"):
            solution, times = solve_default(case)
        out["rss_mb"]["after_solve"] = maxrss_mb()
        solves.append(times)
        timings.append(dict(solution.info.get("timings", {})))
        info = {
            k: solution.info.get(k)
            for k in ("scheme", "solver", "iterations", "nnz", "setup_time", "solve_time")
        }
        solved = outcome(solution)
        del solution
        gc.collect()
        with sampler.stage("reference"):
            ref, t_ref = timed_reference(case)
        out["rss_mb"]["after_reference"] = maxrss_mb()
        refs.append(t_ref)
        ref_info.append({k: ref.info[k] for k in ("assembly_time", "solve_time")})
        ref_facts = {k: ref.info.get(k) for k in ("solver", "iterations")}
        if len(refs) < spec["repeats"]:
            del ref
            gc.collect()
    out.update(
        info,
        ref_solver=ref_facts["solver"],
        ref_iterations=ref_facts["iterations"],
        solve_s=statistics.median(t["total"] for t in solves),
        solve_runs=[t["total"] for t in solves],
        solve_stages=median_stages(solves),
        solve_timings=median_stages(timings),
        reference_s=statistics.median(refs),
        reference_runs=refs,
        reference_stages=median_stages(ref_info),
        **compare(case, solved, ref),
    )
    out["ratio"] = out["solve_s"] / out["reference_s"]
    out["rss_mb"]["stage_peaks"] = sampler.peaks
    out["rss_mb"]["max"] = maxrss_mb()
    return out


def run_worker(spec: dict[str, Any]) -> dict[str, Any]:
    """Run :func:`run_synthetic` in a fresh process; its last stdout line is JSON."""
    proc = subprocess.run(
        [sys.executable, "-m", "benchmarks.bench_fields", "--worker", json.dumps(spec)],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    if proc.returncode != 0:
        raise RuntimeError(f"worker {spec} failed:\n{proc.stderr}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _yes(ok: bool) -> str:
    return "yes" if ok else "no"


def _meets(r: dict[str, Any]) -> bool:
    return (
        r["p_error"] <= TARGETS["p_error"]
        and r["share_error"] <= TARGETS["share_error"]
        and r["p_min"] >= -1e-12
        and r["p_max"] <= 1 + 1e-12
    )


def _stages(stages: dict[str, float]) -> str:
    return ", ".join(f"{k} {v:.3g}" for k, v in stages.items())


def deck_table(rows: list[dict[str, Any]]) -> str:
    """A Markdown table of the decks, then each deck's stages."""
    lines = [
        f"| deck | cells | wells | connections (NNC) | read s (< {TARGETS['read_s']:g}) | wells "
        f"| solve s | reference s | solve / ref | p error (<= {TARGETS['p_error']:g}) | "
        f"share error (<= {TARGETS['share_error']:g}) | p range (in [0, 1]) | Q rb/day/cP "
        "anisph / ref | targets |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for d in rows:
        for m in d["models"]:
            lines.append(
                f"| {d['deck']} | {d['cells']} | {d['wells']} | {d['connections']} ({d['nnc']}) "
                f"| {d['read_s']:.3f} | {m['wells']} | {m['solve_s']:.3f} | "
                f"{m['reference_s']:.3f} | {m['ratio']:.2f} | {m['p_error']:.2e} | "
                f"{m['share_error']:.2e} | [{m['p_min']:.3g}, {m['p_max']:.3g}] | "
                f"{m['injected']:.6g} / {m['injected_ref']:.6g} | "
                f"{_yes(_meets(m) and d['read_s'] < TARGETS['read_s'])} |"
            )
    lines.append("")
    for d in rows:
        lines.append(f"- {d['deck']}: read {_stages(d['read_stages'])}")
        for m in d["models"]:
            lines.append(
                f"  - {m['wells']}: {m['scheme']}/{m['solver']} {_stages(m['solve_stages'])}; "
                f"solve info {_stages(m['solve_timings'])}; reference ({m['ref_solver']}) "
                f"{_stages(m['reference_stages'])}"
            )
    return "\n".join(lines)


def synthetic_table(r: dict[str, Any]) -> str:
    """A Markdown table of the synthetic deck, its stages and memory."""
    rss = r["rss_mb"]
    peaks = rss.get("stage_peaks", {})
    read_ratio = (r["read_s"] + r["solve_s"]) / (r["read_s"] + r["reference_s"])
    lines = [
        f"### synthetic corner-point deck {r['shape'][0]} x {r['shape'][1]} x {r['shape'][2]} "
        f"(cells {r['cell_size'][0]:g} x {r['cell_size'][1]:g} x {r['cell_size'][2]:g} ft, "
        f"{r['bytes'] / 2**20:.0f} MB deck, written in {r['write_s']:.1f} s)",
        "",
        "| cells | connections (NNC) | read s | solve s | reference s | solve / ref "
        f"(<= {TARGETS['ratio']:g}) | (read + solve) / (read + ref) | p error | share error | "
        "p range | Q rb/day/cP anisph / ref | peak RSS MB read / solve / ref |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
        f"| {r['cells']} | {r['connections']} ({r['nnc']}) | {r['read_s']:.1f} | "
        f"{r['solve_s']:.1f} | {r['reference_s']:.1f} | {r['ratio']:.2f} "
        f"({_yes(r['ratio'] <= TARGETS['ratio'])}) | {read_ratio:.2f} | {r['p_error']:.2e} | "
        f"{r['share_error']:.2e} | [{r['p_min']:.3g}, {r['p_max']:.3g}] | "
        f"{r['injected']:.6g} / {r['injected_ref']:.6g} | "
        f"{peaks.get('read', float('nan')):.0f} / {peaks.get('solve', float('nan')):.0f} / "
        f"{peaks.get('reference', float('nan')):.0f} |",
        "",
        f"- read runs {', '.join(f'{t:.1f}' for t in r['read_runs'])} s: "
        f"{_stages(r['read_stages'])}",
        f"- solve ({r['scheme']}, {r['solver']}, {r['iterations']} iterations, nnz {r['nnz']}, "
        f"solver setup {r['setup_time']:.1f} s, iterations {r['solve_time']:.1f} s) "
        f"runs {', '.join(f'{t:.1f}' for t in r['solve_runs'])} s: {_stages(r['solve_stages'])}; "
        f"solve info {_stages(r['solve_timings'])} (outside them: the scheme's choice and "
        f"set-up, {r['solve_stages']['solve'] - r['solve_timings']['total']:.1f} s)",
        f"- reference ({r['ref_solver']}, {r['ref_iterations']} iterations) runs "
        f"{', '.join(f'{t:.1f}' for t in r['reference_runs'])} s: "
        f"{_stages(r['reference_stages'])}",
        f"- ru_maxrss MB: after read {rss['after_read']:.0f}, after solve "
        f"{rss['after_solve']:.0f}, after reference {rss['after_reference']:.0f}, at the end "
        f"{rss['max']:.0f}",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--spe10", default=os.environ.get("ANISPH_SPE10", str(DEFAULT_SPE10)))
    parser.add_argument("--quick", action="store_true", help="skip the synthetic deck")
    parser.add_argument(
        "--cells",
        type=float,
        default=float(math.prod(SPE10_SHAPE)),
        help="synthetic deck size: every s-th column in i and j, s the nearest (default: all)",
    )
    parser.add_argument("--repeats", type=int, default=3, help="runs per figure, median (>= 1)")
    parser.add_argument(
        "--synthetic-repeats", type=int, default=1, help="solve/reference pairs, synthetic deck"
    )
    parser.add_argument("--workdir", help="folder for the synthetic deck (default: a temp folder)")
    parser.add_argument("--output", default=str(DEFAULT_OUTPUT))
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        print(json.dumps(run_synthetic(json.loads(args.worker))))
        return 0
    if args.repeats < 1 or args.synthetic_repeats < 1:
        parser.error("--repeats and --synthetic-repeats must be at least 1")
    if args.cells <= 0:
        parser.error(f"--cells must be positive, got {args.cells:g}")

    decks = [(name, name) for name in SHIPPED]
    if FAULT_DECK.is_file():
        decks.append((str(FAULT_DECK), "FAULT.DATA"))
    else:
        print(f"skipped FAULT.DATA: {FAULT_DECK} is absent", flush=True)
    rows = []
    for path, label in decks:
        rows.append(run_deck(path, label, args.repeats))
        print(f"done {label}", file=sys.stderr, flush=True)
    print(f"### decks (median of {args.repeats})\n\n{deck_table(rows)}\n", flush=True)

    synthetic: dict[str, Any] | None = None
    skipped = None
    if args.quick:
        skipped = "--quick"
    elif not Path(args.spe10).is_file():
        skipped = f"SPE10 absent: {args.spe10} is not a file (--spe10 or $ANISPH_SPE10)"
    if skipped is None:
        spec = {
            "spe10": args.spe10,
            "stride": stride_for(args.cells),
            "repeats": args.synthetic_repeats,
        }
        t0 = time.perf_counter()
        if args.workdir:
            Path(args.workdir).mkdir(parents=True, exist_ok=True)
            synthetic = run_worker({**spec, "workdir": args.workdir})
        else:
            with tempfile.TemporaryDirectory(prefix="anisph-fields-") as folder:
                synthetic = run_worker({**spec, "workdir": folder})
        synthetic["wall_s"] = time.perf_counter() - t0
        print(synthetic_table(synthetic), flush=True)
        print(f"\nsynthetic worker wall time {synthetic['wall_s']:.0f} s", flush=True)
    else:
        print(f"skipped the synthetic deck: {skipped}", flush=True)
    meta = {
        **environment(),
        "reference": "case.reference(): TPFA with Eclipse's transmissibilities, same process",
        "targets": TARGETS,
        "repeats": args.repeats,
    }
    write_results(Path(args.output), meta, rows, synthetic=synthetic, synthetic_skipped=skipped)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
