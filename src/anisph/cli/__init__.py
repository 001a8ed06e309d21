"""Command-line interface: ``anisph run | converge | solve | monotonicity``.

Each command is a module of this package with ``add_parser(subparsers)`` (its arguments, help and
examples) and ``run(args) -> int``. The library never prints; commands render what it returns, with
progress on stderr and results on stdout or in files. Bad arguments end with exit code 2 and one
line on stderr, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from .. import __version__
from ..exceptions import SolverError

COMMANDS = ("run", "converge", "solve", "monotonicity")


class UsageError(Exception):
    """A bad command-line argument: reported in one line, exit code 2."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="anisph",
        description="Meshless (SPH) discretisation of -div(M grad p) for anisotropic, heterogeneous media.",
        epilog="Run 'anisph COMMAND --help' for the options and examples of a command.",
    )
    parser.add_argument("--version", action="version", version=f"anisph {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"{__name__}.{name}").add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``anisph`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args.handler(args))
    except UsageError as exc:
        print(f"anisph {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except (ValueError, TypeError, FileNotFoundError) as exc:
        print(f"anisph {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except SolverError as exc:
        print(f"anisph {args.command}: solver error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("anisph: interrupted", file=sys.stderr)
        return 130
