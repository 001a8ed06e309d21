"""What the commands share: argument checks (exit code 2), progress on stderr, JSON on stdout.

Exit codes of every command: 0 done, 1 the data or the numerics failed (a library ValueError,
TypeError, FileNotFoundError or SolverError: the message says what), 2 a bad argument (argparse's
own errors and :class:`UsageError`), 130 interrupted.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import sys
import time
from collections.abc import Callable, Iterator
from typing import Any, TextIO

import numpy as np

from ..analysis.convergence import DEFAULT_VOLUMES
from ..cases import exact_cases
from ..core.cloud import DEFAULT_ETA
from ..core.kernels import KERNELS
from ..core.progress import Reporter, Task
from ..core.sph import GRADIENTS
from ..operators import AUTO, SCHEMES, get_scheme
from ..operators.base import FLUXES
from ..system.options import Discretisation, SolverOptions
from ..system.solvers import SOLVERS


class UsageError(Exception):
    """A bad command-line argument: reported in one line, exit code 2."""


@contextlib.contextmanager
def arguments(option: str | None = None) -> Iterator[None]:
    """Inside: a ValueError or TypeError of a library check on argument values is a UsageError
    (named ``option``)."""
    try:
        yield
    except (ValueError, TypeError) as exc:
        raise UsageError(f"{option}: {exc}" if option else str(exc)) from None


def check_scheme(name: str, option: str = "--scheme") -> str:
    """``name`` if it is a scheme or "auto"; UsageError listing the known ones otherwise."""
    if name != AUTO and name not in SCHEMES:
        raise UsageError(
            f"{option} {name!r} is unknown; known schemes: {', '.join(SCHEMES)} (or {AUTO!r})"
        )
    return name


def library_default(cls: type, name: str) -> Any:
    """The default of field ``name`` of the dataclass ``cls`` (:class:`Discretisation`,
    :class:`SolverOptions`): the one source the commands quote in their help. Their options
    default to None, so that the library resolves what is not given."""
    return {f.name: f.default for f in dataclasses.fields(cls)}[name]


def scheme_etas() -> str:
    """The schemes' own etas (``capabilities.default_eta``), e.g. "full-moment 1.3, others 2"."""
    own = {s: get_scheme(s).capabilities.default_eta for s in SCHEMES}
    special = [f"{s} {eta:g}" for s, eta in own.items() if eta != DEFAULT_ETA]
    return ", ".join([*special, f"others {DEFAULT_ETA:g}"])


def add_discretisation_arguments(parser: argparse.ArgumentParser, gradients: bool = True) -> None:
    """--eta, --kernel and, with ``gradients``, --flux and --gradient: a Discretisation's fields
    (each None unless given: the library's default applies)."""
    parser.add_argument(
        "--eta",
        type=float,
        default=None,
        help=f"h / dx; the support radius is 2h (default: the scheme's own, {scheme_etas()})",
    )
    parser.add_argument(
        "--kernel",
        default=None,
        help=f"kernel: {', '.join(KERNELS)} (default {library_default(Discretisation, 'kernel')})",
    )
    if gradients:
        parser.add_argument(
            "--flux",
            default=None,
            help=f"flux reconstruction, one of {', '.join(FLUXES)}: -M <grad p> with that "
            "gradient, or the scheme's pair fluxes (default: the scheme's own, pairs for "
            "voronoi, quadratic for the others)",
        )
        parser.add_argument(
            "--gradient",
            default=None,
            choices=GRADIENTS,
            help="<grad p> in the scheme's correction terms: quadratic (least squares) or sph "
            "(the corrected SPH gradient of Lukyanov and Vuik) "
            f"(default {library_default(Discretisation, 'gradient')})",
        )


def add_solver_arguments(
    parser: argparse.ArgumentParser,
    solver: bool = True,
    tol: bool = True,
    defaults: SolverOptions | None = None,
) -> None:
    """--solver (with ``solver``) and --tol: fields of SolverOptions, None unless given; the help
    quotes ``defaults``, the options the library function of the command uses when none are
    given (default: SolverOptions())."""
    defaults = SolverOptions() if defaults is None else defaults
    if solver:
        parser.add_argument(
            "--solver",
            default=None,
            help=f"linear solver: {', '.join(SOLVERS)} (default {defaults.solver})",
        )
    if tol:
        parser.add_argument(
            "--tol",
            type=float,
            default=None,
            help=f"relative residual every solve must reach (default {defaults.tol:g})",
        )


def add_case_arguments(parser: argparse.ArgumentParser) -> None:
    """--case (a manufactured case, default seed), --tensor and --solution: the case of a study."""
    parser.add_argument(
        "--case", default="seed", help=f"case name ({', '.join(exact_cases())}; default seed)"
    )
    parser.add_argument(
        "--tensor",
        default=None,
        help="the case's tensor option, e.g. D or N for seed (default: the case's own)",
    )
    parser.add_argument(
        "--solution", default=None, help="the seed case's pressure: p1 (sin sin, default) or p2"
    )


def add_volumes_argument(parser: argparse.ArgumentParser) -> None:
    """--volumes of the distorted clouds of a study (checked by ``check_volumes`` in the run)."""
    parser.add_argument(
        "--volumes",
        default=DEFAULT_VOLUMES,
        help=f"volumes of the distorted clouds: voronoi (their cells) or shepard (the talk's) "
        f"(default {DEFAULT_VOLUMES})",
    )


def add_output_arguments(
    parser: argparse.ArgumentParser,
    out: str,
    json_help: str = "print one JSON object on stdout (progress still on stderr)",
) -> None:
    """-o/--out DIR (default ``out``), --json and -q/--quiet: what every report command takes."""
    parser.add_argument(
        "-o",
        "--out",
        default=out,
        metavar="DIR",
        help=f"output folder, created if needed (default {out})",
    )
    parser.add_argument("--json", action="store_true", help=json_help)
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")


def discretisation(args: argparse.Namespace, scheme: str, **changes: Any) -> Discretisation:
    """The Discretisation of the parsed arguments (:func:`add_discretisation_arguments`)."""
    fields = {
        key: getattr(args, key)
        for key in ("eta", "kernel", "flux", "gradient", "neumann_rows")
        if getattr(args, key, None) is not None
    }
    with arguments():
        return Discretisation(scheme=check_scheme(scheme), **fields, **changes)


def solver_options(args: argparse.Namespace) -> dict[str, Any]:
    """The solver options given on the command line (those :func:`add_solver_arguments` added),
    as keywords of the library functions: the ones not given are left to them."""
    given = {
        key: getattr(args, key) for key in ("solver", "tol") if getattr(args, key, None) is not None
    }
    with arguments():
        SolverOptions(**given)
    return given


def parse_levels(text: str) -> list[int]:
    """Comma-separated refinement levels ("20,40,80") as integers; UsageError with the expected
    form otherwise."""
    parts = [part.strip() for part in str(text).split(",")]
    try:
        levels = [int(part) for part in parts]
    except ValueError:
        raise UsageError(
            f"--levels must be comma-separated integers such as 20,40,80, got {text!r}"
        ) from None
    if len(levels) < 2:
        raise UsageError(f"--levels needs at least 2 levels for a rate, got {text!r}")
    return levels


class _Bar(Task):
    """A tqdm bar on stderr: rate and time left."""

    def __init__(
        self,
        description: str,
        total: float,
        unit: str,
        stream: TextIO,
        on_close: Callable[[], None],
    ) -> None:
        super().__init__(description, total, unit)
        from tqdm import tqdm

        self._on_close = on_close
        integral = float(total).is_integer()
        self._bar = tqdm(
            total=total if integral else round(total, 2),
            desc=description,
            unit=unit or "it",
            file=stream,
            leave=False,
            dynamic_ncols=True,
            unit_scale=integral and total >= 1e4,
            bar_format=None
            if integral
            else "{l_bar}{bar}| {n:.1f}/{total:.1f} {unit} [{elapsed}<{remaining}]",
        )

    def set(self, done: float) -> None:
        before = self.done
        super().set(done)
        step = self.done - before
        if step:
            self._bar.update(int(step) if step.is_integer() else step)

    def close(self) -> None:
        if self._on_close is not None:
            self._bar.close()
            self._on_close()
            self._on_close = None


class TerminalReporter(Reporter):
    """Progress on stderr: timestamped stage lines, and bars for tasks when stderr is a terminal.

    ``quiet`` silences both; off a terminal (a pipe, a log file, CI) tasks draw nothing and only
    the stage lines appear.
    """

    def __init__(self, quiet: bool = False, stream: TextIO | None = None) -> None:
        super().__init__()
        self.quiet = quiet
        self.stream = sys.stderr if stream is None else stream
        self.start = time.perf_counter()
        self.bars = not quiet and bool(getattr(self.stream, "isatty", lambda: False)())
        self._open = 0

    def __call__(self, message: str) -> None:
        if self.quiet:
            return
        line = f"[{time.perf_counter() - self.start:7.1f} s] {message}"
        if self._open:
            from tqdm import tqdm

            tqdm.write(line, file=self.stream)
        else:
            print(line, file=self.stream, flush=True)

    def task(self, description: str, total: float, unit: str = "") -> Task:
        if not self.bars or not (total > 0 and math.isfinite(total)):
            return Task(description, total, unit)
        self._open += 1
        return _Bar(description, total, unit, self.stream, self._closed)

    def _closed(self) -> None:
        self._open -= 1


def progress_printer(quiet: bool = False) -> TerminalReporter:
    """The commands' reporter: stage lines on stderr (silent when ``quiet``), bars on a terminal."""
    return TerminalReporter(quiet)


def _default(obj: Any) -> Any:
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.bool_):
        return bool(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def finite(obj: Any) -> Any:
    """``obj`` with non-finite floats replaced by None, so that the JSON is strict."""
    if isinstance(obj, dict):
        return {key: finite(value) for key, value in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite(value) for value in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def to_json(obj: Any) -> str:
    """JSON text of ``obj`` with numpy scalars and arrays converted."""
    return json.dumps(obj, indent=2, default=_default)
