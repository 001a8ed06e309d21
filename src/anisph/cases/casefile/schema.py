"""The keys each table of a case file allows, and the typed reader that checks them.

Every message of :class:`Reader` starts with the case file's name and the table and key it
concerns ("case.toml: [scheme] eta: must be positive, got -1.0"), so that an error in a file of
many tables points at its line.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

TOP = (
    "name",
    "description",
    "case",
    "cloud",
    "mobility",
    "source",
    "boundary",
    "exact",
    "scheme",
    "solver",
    "wells",
)
"""The keys of the top level: the tables and the file's name and description."""

WELL = ("name", "cells", "kind", "pressure", "diameter", "skin", "direction")
"""The keys of one [[wells]] table (a deck case's own well)."""

CLOUD_SOURCES: dict[str, tuple[str, ...]] = {
    "generator": (
        "generator",
        "shape",
        "lower",
        "upper",
        "ghost_layers",
        "amplitude",
        "seed",
        "volumes",
    ),
    "file": ("file", "boundary_volumes", "volumes"),
    "fvca5": ("fvca5", "boundary_volumes", "volumes"),
    "grid": ("grid", "shape", "cell_size", "select", "jitter", "seed", "faces", "volumes"),
}
"""The keys of [cloud] for each source (the first key names the source)."""

CLOUD = tuple(dict.fromkeys(key for keys in CLOUD_SOURCES.values() for key in keys))
"""The keys of [cloud], every source's together."""

TENSOR_KEYS = ("value", "tensor", "angle", "eigenvalues", "rotation")
"""The keys that give a mobility tensor (in [mobility] and each of its layers)."""

MOBILITY = TENSOR_KEYS + ("field", "layers")
"""The keys of [mobility]."""

LAYER = TENSOR_KEYS + ("lower", "upper")
"""The keys of one [[mobility.layers]] box."""

SOURCE = ("value",)
"""The keys of [source]."""

BOUNDARY = ("dirichlet", "neumann", "dirichlet_on", "neumann_on", "dirichlet_sides")
"""The keys of [boundary]."""

EXACT = ("pressure", "flux")
"""The keys of [exact]."""

SCHEME = ("name", "eta", "kernel", "flux", "gradient", "neumann_rows", "options")
"""The keys of [scheme]: the fields of :class:`~anisph.system.options.Discretisation`."""

SOLVER = ("name", "tol", "maxiter", "krylov", "neumann_tol")
"""The keys of [solver]: fields of :class:`~anisph.system.options.SolverOptions`."""


def read_toml(path: Path) -> dict[str, Any]:
    """The TOML document of the case file ``path``.

    Raises
    ------
    FileNotFoundError
        No file at ``path``.
    ValueError
        The file is not UTF-8 text or not valid TOML (the message names the file).
    """
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such case file")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: invalid TOML: {exc}") from None
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a UTF-8 text file") from None


def describe(value: Any) -> str:
    """What a TOML value is, for a message: "a string ('x')", "a table", "an integer (3)"."""
    names = {
        bool: "a boolean",
        int: "an integer",
        float: "a number",
        str: "a string",
        list: "a list",
        dict: "a table",
    }
    return names.get(type(value), type(value).__name__) + (
        f" ({value!r})" if not isinstance(value, (dict, list)) else ""
    )


def _at(where: str, key: str) -> str:
    return f"{where} {key}" if where else key


class Reader:
    """Typed access to the tables of one case file; every message starts with the file name.

    Each getter returns None for a missing key and raises TypeError (wrong type) or ValueError
    (wrong value) naming ``where`` (the table, e.g. "[cloud]") and the key.

    Parameters
    ----------
    path : the case file (relative paths inside it are taken from its folder)
    """

    def __init__(self, path: Path) -> None:
        self.path = path

    def error(self, where: str, message: str, kind: type[Exception] = ValueError) -> Exception:
        """An exception of type ``kind`` whose message is "<path>: <where>: <message>"."""
        return kind(f"{self.path}: {where}: {message}" if where else f"{self.path}: {message}")

    def table(
        self, doc: Mapping[str, Any], key: str, allowed: tuple[str, ...]
    ) -> dict[str, Any] | None:
        """The table ``doc[key]`` with its keys checked against ``allowed``; None if absent."""
        if key not in doc:
            return None
        value = doc[key]
        if not isinstance(value, dict):
            raise self.error(f"[{key}]", f"must be a table, got {describe(value)}", TypeError)
        self.keys(value, allowed, f"[{key}]")
        return value

    def keys(self, table: Mapping[str, Any], allowed: tuple[str, ...], where: str) -> None:
        """ValueError naming the first key of ``table`` that is not in ``allowed``."""
        for key in table:
            if key not in allowed:
                raise self.error(
                    "", f"unknown key {key!r} in {where}; allowed keys: {', '.join(allowed)}"
                )

    def string(
        self, table: Mapping[str, Any], key: str, where: str, choices: tuple[str, ...] | None = None
    ) -> str | None:
        """``table[key]``, a string (one of ``choices`` when given)."""
        if key not in table:
            return None
        value = table[key]
        if not isinstance(value, str):
            raise self.error(_at(where, key), f"must be a string, got {describe(value)}", TypeError)
        if choices is not None and value not in choices:
            raise self.error(_at(where, key), f"must be one of {', '.join(choices)}, got {value!r}")
        return value

    def number(self, table: Mapping[str, Any], key: str, where: str) -> float | None:
        """``table[key]``, a finite number (an integer or a float, not a boolean), as a float."""
        if key not in table:
            return None
        value = table[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(_at(where, key), f"must be a number, got {describe(value)}", TypeError)
        if not np.isfinite(value):
            raise self.error(_at(where, key), f"must be finite, got {value}")
        return float(value)

    def integer(
        self, table: Mapping[str, Any], key: str, where: str, minimum: int | None = None
    ) -> int | None:
        """``table[key]``, an integer (>= ``minimum`` when given)."""
        if key not in table:
            return None
        value = table[key]
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(
                _at(where, key), f"must be an integer, got {describe(value)}", TypeError
            )
        if minimum is not None and value < minimum:
            raise self.error(_at(where, key), f"must be >= {minimum}, got {value}")
        return value

    def numbers(
        self,
        table: Mapping[str, Any],
        key: str,
        where: str,
        length: int | None = None,
        integer: bool = False,
    ) -> list[Any] | None:
        """``table[key]``, a list of numbers (of integers with ``integer``; ``length`` entries when
        given)."""
        if key not in table:
            return None
        value = table[key]
        what = "integers" if integer else "numbers"
        ok = (int,) if integer else (int, float)
        if not isinstance(value, list) or any(
            isinstance(v, bool) or not isinstance(v, ok) for v in value
        ):
            raise self.error(
                _at(where, key), f"must be a list of {what}, got {describe(value)}", TypeError
            )
        if length is not None and len(value) != length:
            raise self.error(_at(where, key), f"must have {length} entries, got {len(value)}")
        return list(value)
