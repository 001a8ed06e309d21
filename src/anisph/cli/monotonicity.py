"""``anisph monotonicity``: M-matrix certificate and discrete maximum principle of a scheme on a DMP
case, or a sweep.

One case (``--case fvca5-3|wells --scheme S``):
:func:`anisph.analysis.monotonicity.analyse.analyse_case` solves it, certifies the system matrix,
checks the bounds of the Dirichlet data and, for Lukyanov-Vuik and Schwaiger, evaluates Bouchon's
sufficient condition; writes OUT/monotonicity_<case>_<scheme>.png (the scheme that ran). Sweep
(``--sweep``): anisotropy ratio x angle x scheme on a case's data
(:func:`anisph.analysis.sweep.sweep`); writes OUT/sweep.json and one heat map
OUT/sweep_<scheme>.png per scheme.

An option left out is left to the library: the defaults of
:class:`~anisph.system.options.Discretisation`, :class:`~anisph.system.options.SolverOptions`,
``analyse_case`` and ``sweep``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

from ..analysis import monotonicity as mono
from ..analysis import sweep as sweeping
from ..cases import bounded_cases
from ..core.progress import Reporter
from ..io.plotting import plot_violations, sweep_heatmap
from ..operators import SCHEMES
from ..operators.base import NEUMANN_ROWS
from ..operators.positive import reduction
from ..system.options import Discretisation, SolverOptions, eta_text
from ._common import (
    UsageError,
    add_discretisation_arguments,
    add_output_arguments,
    add_solver_arguments,
    arguments,
    check_scheme,
    finite,
    library_default,
    progress_printer,
    solver_options,
    to_json,
)

CASES = bounded_cases()
DEFAULT_OUT = "anisph-results"

EPILOG = f"""\
Cases (unit square, lattice with dx = 1/n, g = 0; a monotone scheme keeps u within the data's
bounds):
  fvca5-3  FVCA5 test 3: K = R(40 deg) diag(1, 1e-3) R^T, piecewise-linear Dirichlet data in [0, 1]
  wells    u = 0 and u = 1 on two small interior discs, no flow on the faces,
           K = R(67.5 deg) diag(1, 1e-3) R^T

Reported: umin, umax, violations (particles outside [0, 1] beyond a relative {mono.DMP_TOL:g}), the
wrong-sign share of the system matrix A and its M-matrix verdict with the reason (weakly chained
diagonal dominance, exact), Bouchon's sufficient condition as log10 of its margin for lukyanov-vuik
and schwaiger on fvca5-3 (margin < 1 proves monotonicity; theory section 8), and for mfdm the rows
without a positive consistent stencil (NNLS fallback), without third moments (first order), with
boundary points or flux columns, and the Neumann rows' fallback. The scheme reported is the one
that ran; with --scheme auto (the default) the report also names the choice and its reason.

The sweep solves the case (default fvca5-3) with K = R(angle) diag(1, 1/ratio) R^T instead of its
own tensor and writes OUT/sweep.json (one entry per scheme x ratio x angle) and a heat map
OUT/sweep_<scheme>.png per scheme.

examples:
  anisph monotonicity --case fvca5-3 --scheme lukyanov-vuik
  anisph monotonicity --case fvca5-3 --scheme mfdm --n 64 --json > mfdm.json
  anisph monotonicity --case wells --scheme brookshaw -o results/ -q
  anisph monotonicity --sweep
  anisph monotonicity --sweep --schemes brookshaw,lukyanov-vuik --ratios 1,100,1e4 --n 24
  anisph monotonicity --sweep --case wells -o results/wells-sweep
"""


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``monotonicity`` and its options."""
    p = subparsers.add_parser(
        "monotonicity",
        help="M-matrix certificate and discrete maximum principle of a scheme (fvca5-3, wells) or "
        "a sweep",
        description="Monotonicity of a scheme: M-matrix certificate of the system, discrete "
        "maximum principle, "
        "Bouchon's margin; or a sweep over anisotropy ratio x angle x scheme.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--case", default=None, help=f"the case: {', '.join(CASES)} (default {mono.DEFAULT_CASE})"
    )
    p.add_argument(
        "--scheme",
        default=None,
        help=f"scheme ({', '.join(SCHEMES)} or auto; default "
        f"{library_default(Discretisation, 'scheme')})",
    )
    p.add_argument(
        "--sweep",
        action="store_true",
        help="sweep anisotropy ratio x angle x scheme instead of one case",
    )
    p.add_argument(
        "--schemes",
        default=None,
        help=f"with --sweep: comma-separated schemes (default {','.join(sweeping.SWEEP_SCHEMES)})",
    )
    ratios = ",".join(f"{r:g}" for r in sweeping.SWEEP_RATIOS)
    angles = ",".join(f"{a:g}" for a in sweeping.SWEEP_ANGLES)
    p.add_argument(
        "--ratios",
        default=None,
        help=f"with --sweep: comma-separated anisotropy ratios >= 1 (default {ratios})",
    )
    p.add_argument(
        "--angles",
        default=None,
        help=f"with --sweep: comma-separated angles in degrees (default {angles})",
    )
    p.add_argument(
        "--n",
        type=int,
        default=None,
        help=f"lattice intervals per axis, dx = 1/n (default {mono.DEFAULT_N}; {sweeping.SWEEP_N} "
        "with --sweep)",
    )
    add_discretisation_arguments(p, gradients=False)
    add_solver_arguments(p, tol=False)
    p.add_argument(
        "--max-radius",
        type=float,
        default=None,
        help="mfdm: largest stencil radius in units of dx (default: per row "
        f"max({reduction.DEFAULT_MAX_RADIUS:g}, {reduction.WIDTH_FACTOR:g} w), w the width of the "
        "tensor's lattice stencil)",
    )
    p.add_argument(
        "--neumann-rows",
        default=None,
        choices=NEUMANN_ROWS,
        help="Neumann rows of the wells case: quadratic, sph or positive (monotone); default the "
        "scheme's gradient",
    )
    p.add_argument(
        "--dense-check",
        action="store_true",
        help=f"also test A^-1 >= 0 from a dense inverse (at most {mono.DENSE_CHECK_MAX} particles)",
    )
    add_output_arguments(p, DEFAULT_OUT)
    p.set_defaults(handler=run)
    return p


def parse_numbers(text: str, option: str) -> list[float]:
    """Comma-separated finite numbers ("1,10,1e3"); UsageError naming ``option`` otherwise."""
    parts = [part.strip() for part in str(text).split(",")]
    try:
        values = [float(part) for part in parts]
    except ValueError:
        raise UsageError(
            f"{option} must be comma-separated numbers such as 1,10,100, got {text!r}"
        ) from None
    if not all(math.isfinite(v) for v in values):
        raise UsageError(f"{option} must be finite numbers, got {text!r}")
    if len(set(values)) != len(values):
        raise UsageError(f"{option} has repeated values: {text!r}")
    return values


def parse_schemes(text: str) -> list[str]:
    """Comma-separated scheme names, each known; UsageError otherwise."""
    names = [part.strip() for part in str(text).split(",")]
    if not all(names):
        raise UsageError(
            f"--schemes must be comma-separated scheme names such as brookshaw,mfdm, got {text!r}"
        )
    if len(set(names)) != len(names):
        raise UsageError(f"--schemes has repeated names: {text!r}")
    for name in names:
        if name not in SCHEMES:
            raise UsageError(f"--schemes: {name!r} is unknown; known schemes: {', '.join(SCHEMES)}")
    return names


def _check_case(case: str | None) -> str | None:
    if case is not None and case not in CASES:
        raise UsageError(f"--case {case!r} is unknown; known cases: {', '.join(CASES)}")
    return case


def _check_n(n: int | None) -> int | None:
    if n is not None and n < mono.MIN_N:
        raise UsageError(f"--n must be an integer >= {mono.MIN_N}, got {n}")
    return n


def _given(args: argparse.Namespace, *names: str) -> dict[str, Any]:
    """The options among ``names`` that were given (not None), by their library name."""
    return {name: getattr(args, name) for name in names if getattr(args, name) is not None}


def _discretisation(args: argparse.Namespace, **changes: Any) -> Discretisation | None:
    """The Discretisation of the options given, None when none was (the library's default)."""
    fields = {**_given(args, "eta", "kernel", "neumann_rows"), **changes}
    if args.scheme is not None:
        fields["scheme"] = check_scheme(args.scheme)
    if not fields:
        return None
    with arguments():
        return Discretisation(**fields)


def _solver_options(args: argparse.Namespace) -> SolverOptions | None:
    """The SolverOptions of the options given, None when none was (the library's default: the
    sweep has its own)."""
    given = solver_options(args)
    return SolverOptions(**given) if given else None


def format_case(report: dict[str, Any]) -> str:
    """The plain-text report of :func:`~anisph.analysis.monotonicity.analyse.analyse_case`."""
    lines = [
        f"{report['case']}, {report['scheme']}: n = {report['n']} ({report['particles']} "
        "particles), "
        f"eta {report['eta']:g}, kernel {report['kernel']}, solver {report['solver']}",
        f"  u in [{report['umin']:.6g}, {report['umax']:.6g}] (data in [{report['lower']:g}, "
        f"{report['upper']:g}]): "
        f"{report['violations']} violation(s) beyond {report['dmp_tol']:g}, "
        f"undershoot {report['undershoot']:.3g}, overshoot {report['overshoot']:.3g}",
        f"  system matrix: {report['wrong_sign_count']} of {report['offdiagonal_count']} "
        "off-diagonals positive "
        f"(wrong-sign fraction {report['wrong_sign_fraction']:.4f}, relative mass "
        f"{report['wrong_sign_mass_relative']:.3g})",
        f"  M-matrix: {'yes' if report['is_m_matrix'] else 'no'} - {report['reason']}",
    ]
    if "auto" in report:
        lines.insert(1, f"  scheme auto: {report['auto']['scheme']} ({report['auto']['reason']})")
    b = report["bouchon"]
    if b is not None:
        lines.append(
            f"  Bouchon sufficient condition: log10 margin = {b['log10_margin']:.4g} "
            f"({'satisfied' if b['satisfied'] else 'not satisfied'}; ||A_pert||_inf = "
            f"{b['pert_norm_inf']:.3g}, "
            f"eta = {b['eta']:.3g}, diameter M = {b['diameter']:g}, log10 C = {b['log10_C']:.4g})"
        )
    elif "bouchon_note" in report:
        lines.append(f"  Bouchon sufficient condition: {report['bouchon_note']}")
    m = report["mfdm"]
    if m is not None:
        lines.append(
            f"  mfdm (stencil width {m['width']:.3g} dx, radii up to {m['max_radius']:.3g} dx): "
            f"{m['fallback']} of {m['stencils']} rows fell back to NNLS "
            f"(largest moment residual {m['fallback_residual']:.3g}), {m['third_moment_dropped']} "
            f"without third moments (first order), {m['boundary_point_rows']} with boundary "
            f"points, {m['flux_rows']} with flux columns; {m['lps']} LPs"
        )
        if m["neumann_rows"] is not None:
            lines.append(
                f"  Neumann rows {m['neumann_rows']}: {m['neumann_fallback']} fell back to NNLS"
            )
    return "\n".join(lines)


def format_sweep(result: sweeping.SweepResult) -> str:
    """Plain-text tables of a sweep: per scheme, ratio x angle -> wrong-sign share / overshoot
    (violations)."""
    eta = eta_text(result.eta)
    lines = [
        f"sweep: {result.case}, K = R(angle) diag(1, 1/ratio) R^T, n = {result.n} "
        f"({result.particles} particles), eta {eta}, {result.total_seconds:.1f} s",
        "cells: wrong-sign share of A / overshoot max(umax - 1, -umin, 0) (violations)",
    ]
    width = 24
    for s, scheme in enumerate(result.schemes):
        lines.append(f"{scheme} ({result.seconds[s].sum():.1f} s)")
        lines.append(
            f"  {'ratio':>8} " + "".join(f"{f'{a:g} deg':>{width}}" for a in result.angles)
        )
        for r, ratio in enumerate(result.ratios):
            cells = []
            for a in range(len(result.angles)):
                text = (
                    f"{result.wrong_sign_fraction[s, r, a]:.3f} / {result.overshoot[s, r, a]:.1e} "
                    f"({result.violations[s, r, a]})"
                )
                if result.fallback[s, r, a]:
                    text += "*"
                cells.append(f"{text:>{width}}")
            lines.append(f"  {ratio:>8g} " + "".join(cells))
    if result.fallback.any():
        lines.append(
            "* mfdm rows without a positive consistent stencil (NNLS fallback); counts in "
            "sweep.json"
        )
    return "\n".join(lines)


def _run_sweep(args: argparse.Namespace, out: Path, say: Reporter) -> int:
    if args.scheme is not None:
        raise UsageError("--scheme is for one case; the sweep takes --schemes")
    if args.dense_check:
        raise UsageError("--dense-check is for one case, not the sweep")
    given: dict[str, Any] = {}
    if args.schemes is not None:
        given["schemes"] = parse_schemes(args.schemes)
    if args.ratios is not None:
        given["ratios"] = parse_numbers(args.ratios, "--ratios")
        if min(given["ratios"]) < 1.0:
            raise UsageError(
                "--ratios must be >= 1 (lambda_1 / lambda_2 with lambda_1 = 1), got "
                f"{args.ratios!r}"
            )
    if args.angles is not None:
        given["angles"] = parse_numbers(args.angles, "--angles")
    if _check_n(args.n) is not None:
        given["n"] = args.n
    case = _check_case(args.case)
    if case is not None:
        if case not in sweeping.SWEEP_CASES:
            raise UsageError(
                f"--case {case!r} cannot be swept; the sweep takes "
                f"{', '.join(sweeping.SWEEP_CASES)}"
            )
        given["case"] = case
    if args.max_radius is not None:
        given["scheme_options"] = {"mfdm": {"max_radius": args.max_radius}}
    result = sweeping.sweep(
        progress=say,
        discretisation=_discretisation(args),
        solver_options=_solver_options(args),
        **given,
    )
    out.mkdir(parents=True, exist_ok=True)
    files = []
    for scheme in result.schemes:
        png = out / f"sweep_{scheme}.png"
        sweep_heatmap(result, scheme, png)
        files.append(str(png))
    json_path = out / "sweep.json"
    files.append(str(json_path))
    data = finite({**result.to_dict(), "files": files})
    text = to_json(data)
    json_path.write_text(text + "\n", encoding="utf-8")
    say(f"wrote {', '.join(files)}")
    if args.json:
        print(text)
    else:
        print(format_sweep(result))
        print(f"wrote {json_path} and {len(result.schemes)} heat map(s) in {out}")
    sys.stdout.flush()
    return 0


def run(args: argparse.Namespace) -> int:
    """One case or the sweep; returns the exit code."""
    say = progress_printer(args.quiet)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {str(out)!r} exists and is not a directory")
    if args.sweep:
        return _run_sweep(args, out, say)
    for option in ("schemes", "ratios", "angles"):
        if getattr(args, option) is not None:
            raise UsageError(f"--{option} needs --sweep (one case takes --scheme)")
    given: dict[str, Any] = {}
    if _check_case(args.case) is not None:
        given["case"] = args.case
    if _check_n(args.n) is not None:
        given["n"] = args.n
    if args.dense_check:
        n = given.get("n", mono.DEFAULT_N)
        particles = mono.case_cloud(n).n
        if particles > mono.DENSE_CHECK_MAX:
            raise UsageError(
                f"--dense-check needs at most {mono.DENSE_CHECK_MAX} particles, --n {n} gives "
                f"{particles}"
            )
    mfdm_options = args.scheme == "mfdm" and args.max_radius is not None
    disc = _discretisation(
        args, **({"options": {"max_radius": args.max_radius}} if mfdm_options else {})
    )
    report, solution, check = mono.analyse_case(
        **given,
        discretisation=disc,
        solver_options=_solver_options(args),
        dense_check=args.dense_check,
        progress=say,
    )
    case, scheme, n = report["case"], report["scheme"], report["n"]
    out.mkdir(parents=True, exist_ok=True)
    png = out / f"monotonicity_{case}_{scheme}.png"
    t0 = time.perf_counter()
    plot_violations(solution, check, png, title=f"{case}, {scheme}, n = {n}")
    report["timings"]["plot"] = time.perf_counter() - t0
    report["files"] = [str(png)]
    say(f"wrote {png}")
    if args.json:
        print(to_json(finite(report)))
    else:
        print(format_case(report))
        print(f"wrote {png}")
    sys.stdout.flush()
    return 0
