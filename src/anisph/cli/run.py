"""``anisph run``: the talk's convergence table (tensors D, N x uniform, weak, high) with its
numbers beside ours."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from .. import __version__
from ..analysis.convergence import (
    DEFAULT_TABLE_LEVELS,
    GOAL_HIGH,
    TALK_SCHEME,
    TalkTable,
    check_levels,
    check_volumes,
    talk_table,
)
from ..io.plotting import plot_convergence
from ._common import (
    UsageError,
    add_discretisation_arguments,
    add_solver_arguments,
    add_volumes_argument,
    arguments,
    discretisation,
    parse_levels,
    progress_printer,
    solver_options,
    to_json,
)

DEFAULT_OUT = "anisph-results"
_DEFAULT_LEVELS = ",".join(str(n) for n in DEFAULT_TABLE_LEVELS)

EPILOG = f"""\
The seed problem p = sin(pi x) sin(pi y) on the unit square, Dirichlet data, tensors
D = diag(2, 1) and N = [[1.5, .5], [.5, 1.5]], on the uniform lattice, jitter 0.1 (weak) and
jitter 0.3 (high); level n = (n+1)^2 particles, dx = 1/n. The jittered clouds carry the volumes
of their Voronoi cells (--volumes shepard: the talk's Shepard volumes). Fits e = C h^alpha with
h = dx (C with h = the support radius 2 eta dx is in the JSON). Writes OUT/convergence.json and
OUT/convergence.png. The documentation's "Measured results" shows the default levels' table,
the refinement 20,40,80,160 of theory section 9 and its run time.

examples:
  anisph run
  anisph run --levels 20,40,80 --out /tmp/table -q
  anisph run --scheme full-moment --levels {_DEFAULT_LEVELS}
  anisph run --levels 20,40,80,160 --volumes shepard
"""


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``run`` and its options."""
    p = subparsers.add_parser(
        "run",
        help="reproduce the talk's convergence table; writes OUT/convergence.json and .png",
        description="The talk's convergence table for tensors D and N on uniform, weakly and "
        "highly distorted clouds.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--levels",
        default=_DEFAULT_LEVELS,
        help=f"comma-separated levels n, at least 2 (default {_DEFAULT_LEVELS})",
    )
    p.add_argument(
        "-o", "--out", default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})"
    )
    p.add_argument(
        "--scheme",
        default=TALK_SCHEME,
        help=f"scheme, or auto (default {TALK_SCHEME}, the scheme of Lukyanov and Vuik's table)",
    )
    add_discretisation_arguments(p)
    add_solver_arguments(p, solver=False)
    add_volumes_argument(p)
    p.add_argument("--seed", type=int, default=0, help="jitter seed (default 0)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(handler=run)
    return p


def format_table(table: TalkTable) -> str:
    """The table as text: ours and the talk's C_p, alpha_p, C_u, alpha_u per tensor and
    distribution."""
    head = (
        f"{'tensor':<6} {'distribution':<12} | {'C_p':>7} {'alpha_p':>7} {'C_u':>7} "
        f"{'alpha_u':>7} | "
        f"{'talk C_p':>8} {'alpha_p':>7} {'C_u':>7} {'alpha_u':>7} | {'C_p(2h)':>7} "
        f"{'last a_p':>8} {'a_u':>5}"
    )
    lines = [head, "-" * len(head)]
    for row in table.rows:
        t = row["talk"]
        lines.append(
            f"{row['tensor']:<6} {row['distribution']:<12} | {row['C_p']:7.3f} "
            f"{row['alpha_p']:7.3f} "
            f"{row['C_u']:7.3f} {row['alpha_u']:7.3f} | {t['C_p']:8.3f} {t['alpha_p']:7.3f} "
            f"{t['C_u']:7.3f} "
            f"{t['alpha_u']:7.3f} | {row['C_p_support']:7.3f} {row['alpha_p_last']:8.2f} "
            f"{row['alpha_u_last']:5.2f}"
        )
    s = table.settings
    lines.append(
        f"{s['scheme']}, levels {','.join(map(str, s['levels']))}, eta {s['eta']:g}, kernel "
        f"{s['kernel']}, "
        f"seed {s['seed']}, gradient {s['gradient']}, flux {s['flux']}, volumes {s['volumes']}; "
        "h = dx (C_p(2h): h = "
        "support radius 2 eta dx); "
        "last: rates between the two finest levels"
    )
    high = [r for r in table.rows if r["distribution"] == "high"]
    verdict = ", ".join(
        f"{r['tensor']}: alpha_p {r['alpha_p']:.3f} "
        f"{'>=' if r['alpha_p'] >= GOAL_HIGH['alpha_p'] else '<'} "
        f"{GOAL_HIGH['alpha_p']}, alpha_u {r['alpha_u']:.3f} "
        f"{'>=' if r['alpha_u'] >= GOAL_HIGH['alpha_u'] else '<'} "
        f"{GOAL_HIGH['alpha_u']}"
        for r in high
    )
    lines.append(f"goal on high distortion: {verdict}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Compute the table, print it, write the JSON and the plot."""
    with arguments("--levels"):
        levels = check_levels(parse_levels(args.levels))
    with arguments("--volumes"):
        check_volumes(args.volumes)
    disc = discretisation(args, args.scheme)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {str(out)!r} exists and is not a folder")
    say = progress_printer(args.quiet)
    start = time.perf_counter()
    table = talk_table(
        levels=levels,
        seed=args.seed,
        progress=say,
        discretisation=disc,
        **solver_options(args),
        volumes=args.volumes,
    )
    wall = time.perf_counter() - start
    out.mkdir(parents=True, exist_ok=True)
    data = table.to_dict()
    data["wall_time_s"] = wall
    data["anisph_version"] = __version__
    json_path = out / "convergence.json"
    json_path.write_text(to_json(data) + "\n")
    png_path = out / "convergence.png"
    plot_convergence(table, png_path)
    print(format_table(table))
    print(f"wrote {json_path} and {png_path} ({wall:.1f} s)")
    return 0
