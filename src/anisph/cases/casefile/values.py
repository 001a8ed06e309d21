"""The data values of a case file: numbers, expressions and case references.

A data value is a number, an expression string (:mod:`anisph.io.expressions`) checked against the
cloud's dimension, or a case reference ``{ case = "name", <options> }`` that supplies one of the
named case's fields (its source, pressure, boundary data, flux or mobility). The [case] table at
the top is a case reference too (:func:`top_case`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...core.cloud import ParticleCloud
from ...io.expressions import Expression, parse, parse_condition
from ..base import Case
from ..registry import get_case
from .schema import WELL, Reader, describe


def expression(
    r: Reader,
    text: str,
    where: str,
    cloud: ParticleCloud,
    names: tuple[str, ...] = (),
    condition: bool = False,
) -> Expression:
    """The parsed expression ``text`` (a condition with ``condition``), using only the coordinates
    of ``cloud``'s dimension and the extra ``names``; ValueError naming ``where`` otherwise."""
    try:
        expr = (parse_condition if condition else parse)(text, names)
    except ValueError as exc:
        raise r.error(where, str(exc)) from None
    used = sorted(expr.coordinates - set("xyz"[: cloud.dim]))
    if used:
        raise r.error(
            where,
            f"expression {text!r} uses {', '.join(used)}, but the cloud is {cloud.dim}-dimensional",
        )
    return expr


def keyed(r: Reader, where: str, func: Callable[..., Any]) -> Callable[..., Any]:
    """``func`` with its ValueErrors prefixed by the file and key (it runs later, inside
    Problem)."""

    def call(*args: Any) -> Any:
        try:
            return func(*args)
        except ValueError as exc:
            raise r.error(where, str(exc)) from None

    return call


def data_value(
    r: Reader, table: Mapping[str, Any], key: str, table_name: str, cloud: ParticleCloud, role: str
) -> Any:
    """The scalar data value ``table[key]``: a float, an expression callable, or the ``role`` of a
    referenced case.

    ``role`` is what the value stands for: "source", "pressure", "dirichlet" (callables of the
    points), "neumann" (a callable of the points and the outward normals, whose expression may use
    nx, ny, nz; a case gives u . n) or "mobility" (a case gives its TensorField).
    """
    value = table[key]
    where = f"{table_name} {key}"
    if isinstance(value, bool):
        raise r.error(
            where,
            f"must be a number, an expression or {{ case = ... }}, got {describe(value)}",
            TypeError,
        )
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, str):
        expr = expression(
            r, value, where, cloud, ("nx", "ny", "nz")[: cloud.dim] if role == "neumann" else ()
        )
        if role == "neumann":
            return keyed(
                r,
                where,
                lambda pts, nrm: expr(
                    pts, **{f"n{a}": nrm[:, k] for k, a in enumerate("xyz"[: cloud.dim])}
                ),
            )
        return keyed(r, where, expr)
    if isinstance(value, dict):
        case = table_case(r, value, where, cloud)
        if role == "neumann":
            return lambda pts, nrm: np.einsum("nd,nd->n", case.flux(pts), nrm)
        if role == "mobility":
            return case.mobility
        return {"source": case.source, "pressure": case.pressure, "dirichlet": case.dirichlet}[role]
    raise r.error(
        where,
        f"must be a number, an expression or {{ case = ... }}, got {describe(value)}",
        TypeError,
    )


def component(
    r: Reader, value: Any, where: str, cloud: ParticleCloud
) -> Callable[[NDArray[np.float64]], NDArray[np.float64]]:
    """One entry of a vector or tensor value (a number or an expression) as a callable of the
    points."""
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise r.error(where, f"must be a number or an expression, got {describe(value)}", TypeError)
    if isinstance(value, str):
        return expression(r, value, where, cloud)
    number = float(value)
    return lambda pts: np.full(pts.shape[0], number)


def case_reference(r: Reader, spec: Mapping[str, Any], where: str) -> Case:
    """The case ``get_case(spec["case"], **options)`` of a table { case = "name", <options> }
    (lists become tuples)."""
    options = {k: (tuple(v) if isinstance(v, list) else v) for k, v in spec.items() if k != "case"}
    name = spec["case"]
    if not isinstance(name, str):
        raise r.error(
            f"{where} case", f"must be a case name (a string), got {describe(name)}", TypeError
        )
    try:
        return get_case(name, **options)
    except (ValueError, TypeError) as exc:
        raise r.error(where, str(exc), type(exc)) from None


def table_case(r: Reader, value: Mapping[str, Any], where: str, cloud: ParticleCloud) -> Case:
    """The case of a table value { case = "name", <options> }, checked against the cloud's
    dimension."""
    if "case" not in value:
        raise r.error(where, 'a table value must be a case reference { case = "name", <options> }')
    case = case_reference(r, value, where)
    if case.dim != cloud.dim:
        raise r.error(where, f"case {case.name!r} is {case.dim}D, the cloud is {cloud.dim}D")
    return case


def top_case(r: Reader, doc: Mapping[str, Any]) -> Case | None:
    """The case of the top-level [case] table (or ``case = "name"``), None without one."""
    if "case" not in doc:
        return None
    table = doc["case"]
    if isinstance(table, str):
        table = {"name": table}
    if not isinstance(table, dict):
        raise r.error(
            "[case]",
            "must be a case name or a table with the case's name and options, got "
            f"{describe(table)}",
            TypeError,
        )
    if "name" not in table:
        raise r.error("[case]", "needs a name (one of the cases of anisph.cases)")
    spec = {("case" if k == "name" else k): v for k, v in table.items()}
    return case_reference(r, spec, "[case]")


def own_files(r: Reader, case: Case) -> Case:
    """``case`` with its ``path`` option (a deck, an SPE10 file) taken relative to the case
    file's folder, as the [cloud] files are; a shipped deck's name stays a name."""
    given = getattr(case, "path", None)
    if given is None or Path(str(given)).is_absolute():
        return case
    target = r.path.parent / str(given)
    if target.is_file():
        return dataclasses.replace(case, path=str(target))  # type: ignore[type-var]
    if str(given) in getattr(case, "shipped", ()):
        return case
    raise r.error("[case] path", f"{given}: no such file next to the case file ({target})")


def own_wells(r: Reader, doc: Mapping[str, Any], case: Case) -> Case:
    """``case`` (a deck case) with the wells of the file's [[wells]] tables added: each a name,
    ``cells`` ([[i, j, k], ...], 1-based), and optionally kind, pressure, diameter, skin,
    direction (:class:`~anisph.cases.deck.DeckCase` ``own_wells``)."""
    if "wells" not in doc:
        return case
    tables = doc["wells"]
    if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
        raise r.error("[[wells]]", f"must be an array of tables, got {describe(tables)}", TypeError)
    wells: dict[str, dict[str, Any]] = {}
    for k, table in enumerate(tables):
        where = f"[[wells]] {k + 1}"
        r.keys(table, WELL, where)
        name = r.string(table, "name", where)
        if name is None:
            raise r.error(where, "needs a name")
        if name in wells:
            raise r.error(where, f"two wells are named {name!r}")
        cells = table.get("cells")
        if not (
            isinstance(cells, list)
            and cells
            and all(
                isinstance(c, list)
                and len(c) == 3
                and all(isinstance(v, int) and not isinstance(v, bool) for v in c)
                for c in cells
            )
        ):
            raise r.error(
                f"{where} cells", f"must be a list of [i, j, k] (1-based), got {describe(cells)}"
            )
        spec: dict[str, Any] = {"cells": cells}
        kind = r.string(table, "kind", where, ("injector", "producer"))
        direction = r.string(table, "direction", where, ("X", "Y", "Z"))
        for key, value in (
            ("kind", kind),
            ("direction", direction),
            ("pressure", r.number(table, "pressure", where)),
            ("diameter", r.number(table, "diameter", where)),
            ("skin", r.number(table, "skin", where)),
        ):
            if value is not None:
                spec[key] = value
        wells[name] = spec
    given = dict(getattr(case, "own_wells", {}))
    both = sorted(set(given) & set(wells))
    if both:
        raise r.error("[[wells]]", f"{', '.join(both)} also in the [case] table's own_wells")
    return dataclasses.replace(case, own_wells={**given, **wells})  # type: ignore[type-var]
