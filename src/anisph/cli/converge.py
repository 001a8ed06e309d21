"""``anisph converge``: one convergence study (case, tensor, distribution, scheme) over
refinement levels."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from typing import Any

from ..analysis.convergence import (
    DISTRIBUTIONS,
    ConvergenceResult,
    check_distribution,
    check_levels,
    check_volumes,
    convergence_study,
)
from ..cases import CASES, Case, exact_cases, get_case
from ..operators import DEFAULT_SCHEME, SCHEMES
from ._common import (
    UsageError,
    add_case_arguments,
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

EPILOG = """\
Level n is the lattice of n+1 particles per axis (dx = 1/n), distorted by the distribution:
uniform (lattice), weak (jitter 0.1), high (jitter 0.3), smooth (smooth map 0.06); the
distorted clouds carry the volumes of their Voronoi cells (--volumes shepard: Shepard volumes).
Rates: least squares on log e = log C + alpha log h with h = dx.

examples:
  anisph converge --case seed --tensor N --distribution high --levels 20,40,80
  anisph converge --case seed --tensor D --distribution weak --scheme full-moment --json > s.json
  anisph converge --case fvca5-1.2 --distribution smooth --levels 10,20,40,80 --eta 1.3
  anisph converge --case layered --scheme brookshaw --levels 20,40,80 --tol 1e-8 -q
"""


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``converge`` and its options."""
    p = subparsers.add_parser(
        "converge",
        help="errors and fitted rates of one scheme on one case over refinement levels",
        description="Convergence study: errors e_p, e_u per level and the fitted C, alpha for "
        "pressure and flux.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_case_arguments(p)
    p.add_argument(
        "--distribution",
        default="uniform",
        help=f"particle distribution ({', '.join(DISTRIBUTIONS)}; default uniform)",
    )
    p.add_argument(
        "--scheme",
        default=DEFAULT_SCHEME,
        help=f"scheme ({', '.join(SCHEMES)}; default {DEFAULT_SCHEME})",
    )
    p.add_argument(
        "--levels",
        default="20,40,80",
        help="comma-separated levels n, at least 2 (default 20,40,80)",
    )
    add_discretisation_arguments(p)
    add_solver_arguments(p)
    add_volumes_argument(p)
    p.add_argument(
        "--seed", type=int, default=0, help="jitter seed, the same at every level (default 0)"
    )
    p.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object on stdout (progress still on stderr)",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(handler=run)
    return p


def resolve_case(name: str, tensor: str | None, solution: str | None = None) -> Case:
    """The case ``name`` with the command-line options that were given (UsageError for an option
    it lacks)."""
    if name not in CASES:
        raise UsageError(f"--case {name!r} is unknown; known cases: {', '.join(exact_cases())}")
    if not CASES[name].exact:
        raise UsageError(
            f"--case {name!r} has no exact solution; a convergence study needs one of "
            f"{', '.join(exact_cases())}"
        )
    options = {
        key: value
        for key, value in (("tensor", tensor), ("solution", solution))
        if value is not None
    }
    fields = {f.name for f in dataclasses.fields(CASES[name])}
    for key in options:
        if key not in fields:
            raise UsageError(
                f"--{key} is not an option of case {name!r} (its mobility is fixed: "
                f"{get_case(name).tensor_label})"
            )
    with arguments():
        return get_case(name, **options)


def format_study(result: ConvergenceResult) -> str:
    """A plain-text table of a study: per-level errors, successive rates and the fits."""
    lines = [
        f"{result.case} (tensor {result.tensor}), {result.distribution}, {result.scheme}, "
        f"eta {result.eta:g}, kernel {result.kernel}, seed {result.seed}, gradient "
        f"{result.gradient}, flux {result.flux}, volumes {result.volumes}",
        f"{'n':>5} {'N':>8} {'h':>9} {'e_p':>10} {'rate':>6} {'e_u':>10} {'rate':>6} {'time s':>7}",
    ]
    for k, row in enumerate(result.errors):
        rp = f"{result.successive_rates['p'][k - 1]:6.2f}" if k else " " * 6
        ru = f"{result.successive_rates['u'][k - 1]:6.2f}" if k else " " * 6
        lines.append(
            f"{row.n:>5} {row.N:>8} {row.h:9.3e} {row.e_p:10.3e} {rp} {row.e_u:10.3e} {ru} "
            f"{row.timings['total']:7.2f}"
        )
    lines.append(
        f"fit e = C h^alpha (h = dx): alpha_p = {result.rates['p']:.3f}, C_p = "
        f"{result.C['p']:.3g}; "
        f"alpha_u = {result.rates['u']:.3f}, C_u = {result.C['u']:.3g}"
    )
    lines.append(
        f"with h = support radius 2 eta dx: C_p = {result.C_support['p']:.3g}, C_u = "
        f"{result.C_support['u']:.3g}"
    )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Run the study; print a table, or one JSON object with ``--json``."""
    with arguments("--levels"):
        levels = check_levels(parse_levels(args.levels))
    case = resolve_case(args.case, args.tensor, args.solution)
    with arguments("--distribution"):
        check_distribution(args.distribution)
    with arguments("--volumes"):
        check_volumes(args.volumes)
    disc = discretisation(args, args.scheme)
    result = convergence_study(
        case,
        distribution=args.distribution,
        levels=levels,
        seed=args.seed,
        progress=progress_printer(args.quiet),
        discretisation=disc,
        **solver_options(args),
        volumes=args.volumes,
    )
    if args.json:
        print(to_json(result.to_dict()))
    else:
        print(format_study(result))
    sys.stdout.flush()
    return 0
