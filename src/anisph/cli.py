"""Command-line interface: ``anisph run | converge | solve | monotonicity``."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from . import __version__


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="anisph",
        description="Meshless (SPH) discretisation of -div(M grad p) for anisotropic, heterogeneous media.",
    )
    parser.add_argument("--version", action="version", version=f"anisph {__version__}")
    parser.add_subparsers(dest="command", metavar="COMMAND")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    return 0
