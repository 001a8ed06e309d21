"""``anisph irregularity``: errors, fitted rates and the smallest singular value of every scheme
against the jitter amplitude, over seeds (:mod:`anisph.analysis.irregularity`); writes
OUT/irregularity.json and OUT/irregularity.png."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from .. import __version__
from ..analysis import irregularity as irr
from ..analysis.convergence import check_levels, check_volumes
from ..io.plotting import plot_irregularity
from ..operators import SCHEMES
from ..system.options import eta_text
from ._common import (
    UsageError,
    add_case_arguments,
    add_discretisation_arguments,
    add_output_arguments,
    add_solver_arguments,
    add_volumes_argument,
    arguments,
    discretisation,
    parse_levels,
    progress_printer,
    solver_options,
    to_json,
)
from .converge import resolve_case
from .monotonicity import parse_numbers, parse_schemes

DEFAULT_OUT = "anisph-results/irregularity"
_AMPLITUDES = ",".join(f"{a:g}" for a in irr.AMPLITUDES)
_SEEDS = ",".join(map(str, irr.SEEDS))
_LEVELS = ",".join(map(str, irr.LEVELS))

EPILOG = """\
Each level n is the lattice of n+1 particles per axis (dx = 1/n) whose interior particles moved
by U(-a, a) dx per axis, with the volumes of their Voronoi cells (--volumes shepard: Shepard
volumes); a = 0 is the lattice with its exact volumes, solved once. Per scheme, amplitude and
seed: e_p, e_u per level, the rates alpha of e = C h^alpha fitted over the levels (h = dx), and
sigma_min of the system restricted to the non-Dirichlet particles on the levels of at most
--stability-max particles, also relative to the lattice's. The table and the figure give the
median and the min..max over the seeds. A scheme that fails on a cloud is counted and its
message kept in the JSON ("failures"); the study goes on. Writes OUT/irregularity.json
(settings, every run, the summary) and OUT/irregularity.png.

examples:
  anisph irregularity
  anisph irregularity --schemes full-moment,voronoi --amplitudes 0,0.1,0.2,0.3,0.4 --seeds 0,1,2
  anisph irregularity --case seed --tensor D --levels 16,32,64 -o /tmp/irr -q
  anisph irregularity --amplitudes 0,0.3 --seeds 0,1 --levels 8,16,32 --json > irr.json
  anisph irregularity --levels 20,40,80 --seeds 0,1,2 --stability-max 0   # finer, much slower
"""


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``irregularity`` and its options."""
    p = subparsers.add_parser(
        "irregularity",
        help="errors, rates and stability of every scheme against the jitter amplitude; writes "
        "OUT/irregularity.json and .png",
        description="How particle irregularity affects accuracy, convergence and stability: "
        "e_p, e_u, fitted rates and sigma_min of each scheme against the jitter amplitude, "
        "median and spread over seeds.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_case_arguments(p)
    p.add_argument(
        "--schemes",
        default=",".join(SCHEMES),
        help=f"comma-separated schemes (default {','.join(SCHEMES)})",
    )
    p.add_argument(
        "--amplitudes",
        default=_AMPLITUDES,
        help=f"comma-separated jitter amplitudes in [0, 0.5), units of dx, including 0 (default "
        f"{_AMPLITUDES})",
    )
    p.add_argument(
        "--seeds", default=_SEEDS, help=f"comma-separated jitter seeds >= 0 (default {_SEEDS})"
    )
    p.add_argument(
        "--levels",
        default=_LEVELS,
        help=f"comma-separated levels n, at least {irr.MIN_LEVELS} (default {_LEVELS})",
    )
    p.add_argument(
        "--stability-max",
        type=int,
        default=irr.STABILITY_MAX,
        help="sigma_min on the levels of at most this many particles; 0: none (default "
        f"{irr.STABILITY_MAX})",
    )
    add_volumes_argument(p)
    add_discretisation_arguments(p)
    add_solver_arguments(p, defaults=irr.SOLVER_OPTIONS)
    add_output_arguments(
        p,
        DEFAULT_OUT,
        "print one JSON object on stdout instead of the table (the files are written too)",
    )
    p.set_defaults(handler=run)
    return p


def parse_seeds(text: str) -> list[int]:
    """Comma-separated integer seeds ("0,1,2"); UsageError with the expected form otherwise."""
    parts = [part.strip() for part in str(text).split(",")]
    try:
        return [int(part) for part in parts]
    except ValueError:
        raise UsageError(
            f"--seeds must be comma-separated integers such as 0,1,2, got {text!r}"
        ) from None


def _cell(s: irr.Spread, fmt: str) -> str:
    if s.median is None:
        return "failed"
    if s.count == 1 or s.min == s.max:
        return format(s.median, fmt)
    return f"{s.median:{fmt}} [{s.min:{fmt}}, {s.max:{fmt}}]"


def format_study(result: irr.IrregularityResult) -> str:
    """Plain text: per scheme, one line per amplitude with e_p and e_u on the finest level, the
    rates and sigma_rel on the finest stability level (median [min, max] over the seeds)."""
    fine = result.levels[-1]
    stab = result.stability_levels[-1] if result.stability_levels else None
    head = (
        f"{'amplitude':>9} | {f'e_p (n={fine})':<30} | {'alpha_p':<20} | "
        f"{f'e_u (n={fine})':<30} | {'alpha_u':<20} | "
        + (f"{f'sigma_rel (n={stab})':<20}" if stab is not None else "")
        + " | failed"
    )
    eta = eta_text(result.eta)
    lines = [
        f"{result.case} (tensor {result.tensor}), levels {','.join(map(str, result.levels))}, "
        f"seeds {','.join(map(str, result.seeds))}, eta {eta}, kernel {result.kernel}, "
        f"volumes {result.volumes}, solver {result.solver}; median [min, max] over the seeds",
    ]
    for scheme in result.schemes:
        lines += ["", scheme, head]
        for a in result.amplitudes:
            row = result.summary_of(scheme, a)
            sigma = _cell(row.sigma_rel[-1], ".3g") if stab is not None else ""
            lines.append(
                f"{a:9.2f} | {_cell(row.e_p[-1], '.2e'):<30} | {_cell(row.alpha_p, '.2f'):<20} | "
                f"{_cell(row.e_u[-1], '.2e'):<30} | {_cell(row.alpha_u, '.2f'):<20} | "
                f"{sigma:<20} | {row.failed}/{row.runs}"
            )
        if stab is not None:
            ref = result.summary_of(scheme, 0.0).sigma_min[-1].median
            lines.append(
                f"lattice sigma_min (n={stab}): " + ("failed" if ref is None else f"{ref:.3g}")
            )
    lines.append("")
    lines.append(f"{result.seconds:.1f} s")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Run the study; write the JSON and the figure; print the table, or the JSON with
    ``--json``."""
    with arguments("--levels"):
        levels = check_levels(parse_levels(args.levels))
        if len(levels) < irr.MIN_LEVELS:
            raise ValueError(f"at least {irr.MIN_LEVELS} levels for a fitted rate, got {levels}")
    with arguments("--amplitudes"):
        amplitudes = irr.check_amplitudes(parse_numbers(args.amplitudes, "--amplitudes"))
    with arguments("--seeds"):
        seeds = irr.check_seeds(parse_seeds(args.seeds))
    schemes = parse_schemes(args.schemes)
    if args.stability_max < 0:
        raise UsageError(f"--stability-max must be >= 0, got {args.stability_max}")
    with arguments("--volumes"):
        check_volumes(args.volumes)
    case = resolve_case(args.case, args.tensor, args.solution)
    disc = discretisation(args, schemes[0])
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {str(out)!r} exists and is not a folder")
    result = irr.irregularity_study(
        case,
        schemes,
        amplitudes,
        seeds,
        levels,
        stability_max=args.stability_max,
        volumes=args.volumes,
        progress=progress_printer(args.quiet),
        discretisation=disc,
        **solver_options(args),
    )
    out.mkdir(parents=True, exist_ok=True)
    data = result.to_dict()
    data["anisph_version"] = __version__
    json_path = out / "irregularity.json"
    png_path = out / "irregularity.png"
    data["files"] = {"json": str(json_path), "figure": str(png_path)}
    json_path.write_text(to_json(data) + "\n")
    plot_irregularity(result, png_path)
    if args.json:
        print(to_json(data))
    else:
        print(format_study(result))
        print(f"wrote {json_path} and {png_path}")
    sys.stdout.flush()
    return 0
