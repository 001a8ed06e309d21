"""Helpers shared by the CLI commands: progress on stderr, JSON on stdout."""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np


def progress_printer(quiet: bool = False) -> Callable[[str], None]:
    """A progress callback writing timestamped lines to stderr (silent when ``quiet``)."""
    start = time.perf_counter()

    def say(message: str) -> None:
        if not quiet:
            print(f"[{time.perf_counter() - start:7.1f} s] {message}", file=sys.stderr, flush=True)

    return say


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


def to_json(obj: Any) -> str:
    """JSON text of ``obj`` with numpy scalars and arrays converted."""
    return json.dumps(obj, indent=2, default=_default)


def parse_levels(text: str) -> list[int]:
    """Comma-separated refinement levels ("20,40,80") as integers; ValueError with the expected form otherwise."""
    parts = [part.strip() for part in str(text).split(",")]
    try:
        levels = [int(part) for part in parts]
    except ValueError:
        raise ValueError(f"--levels must be comma-separated integers such as 20,40,80, got {text!r}") from None
    if len(levels) < 2:
        raise ValueError(f"--levels needs at least 2 levels for a rate, got {text!r}")
    return levels
