"""The [boundary] table: Dirichlet and Neumann data, the conditions that place them, or the
Dirichlet sides of a grid's cloud."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ...core.cloud import ParticleCloud
from ...io.grids import SIDES, side_conditions
from .schema import Reader, describe
from .values import data_value, expression


def boundary_from_table(
    r: Reader, table: Mapping[str, Any], cloud: ParticleCloud
) -> dict[str, Any]:
    """The keyword arguments of :class:`~anisph.system.problem.Problem` that the [boundary] table
    gives: ``dirichlet`` and ``neumann`` data, the masks ``dirichlet_on`` and ``neumann_on`` of
    its conditions (each must select some boundary particle), or those of ``dirichlet_sides`` on
    a grid's cloud."""
    if "dirichlet_sides" in table:
        return _side_boundary(r, table, cloud)
    out: dict[str, Any] = {}
    for key in ("dirichlet", "neumann"):
        if key in table:
            out[key] = data_value(r, table, key, "[boundary]", cloud, key)
    for key in ("dirichlet_on", "neumann_on"):
        text = r.string(table, key, "[boundary]")
        if text is not None:
            expr = expression(r, text, f"[boundary] {key}", cloud, condition=True)
            try:
                mask = expr(cloud.points) & cloud.boundary
            except ValueError as exc:
                raise r.error(f"[boundary] {key}", str(exc)) from None
            if not mask.any():
                raise r.error(
                    f"[boundary] {key}", f"the condition {text!r} selects no boundary particle"
                )
            out[key] = mask
    return out


def side_values(r: Reader, table: Mapping[str, Any], cloud: ParticleCloud) -> dict[str, float]:
    """The pressures of [boundary] dirichlet_sides = { "x-" = 1.0, ... }, checked: no other
    Dirichlet or Neumann keys beside it, a table of the grid's sides and numbers, a cloud whose
    particles carry the field 'face' (``cloud``: the whole cloud, or a rank's sample of it)."""
    where = "[boundary] dirichlet_sides"
    clash = [k for k in ("dirichlet", "dirichlet_on", "neumann_on") if k in table]
    if clash:
        raise r.error(
            "[boundary]",
            f"dirichlet_sides cannot be combined with {', '.join(clash)} (it sets the Dirichlet "
            "particles and their values; every other face particle is Neumann, with neumann = "
            "... or q = 0)",
        )
    spec = table["dirichlet_sides"]
    if not isinstance(spec, dict) or not spec:
        raise r.error(
            where,
            f'must be a table of sides and pressures, e.g. {{ "x-" = 1.0, "x+" = 0.0 }}, got '
            f"{describe(spec)}",
            TypeError if not isinstance(spec, dict) else ValueError,
        )
    if "face" not in cloud.fields:
        raise r.error(
            where,
            "needs a cloud from a grid ([cloud] grid = ...): its particles carry the field 'face'",
        )
    known = SIDES[: 2 * cloud.dim]
    values: dict[str, float] = {}
    for side in spec:
        if side not in known:
            raise r.error(
                where,
                f"{side!r} is not a side of the {cloud.dim}D grid; its sides: {', '.join(known)}",
            )
        value = r.number(spec, side, where)
        assert value is not None
        values[side] = float(value)
    return values


def _side_boundary(r: Reader, table: Mapping[str, Any], cloud: ParticleCloud) -> dict[str, Any]:
    """[boundary] dirichlet_sides = { "x-" = 1.0, ... } on a grid's cloud: those sides' face
    particles Dirichlet, every other face particle Neumann (``neumann``, default q_N = 0)."""
    where = "[boundary] dirichlet_sides"
    values = side_values(r, table, cloud)
    try:
        out = side_conditions(cloud, values)
    except ValueError as exc:
        raise r.error(where, f"{exc}; see [cloud] faces") from None
    if "neumann" in table:
        if "neumann_on" not in out:
            raise r.error(
                "[boundary] neumann", "no face particle is left for it (every side is Dirichlet)"
            )
        out["neumann"] = data_value(r, table, "neumann", "[boundary]", cloud, "neumann")
    return out
