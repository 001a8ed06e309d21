"""The [mobility] table: a tensor value, a field of the cloud, and boxes of their own mobility."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...core.cloud import ParticleCloud
from ...core.tensors import TensorField
from .schema import LAYER, Reader, describe
from .values import component, data_value

BOX_TOLERANCE = 1e-9
"""Mobility boxes are closed and grown by this fraction of dx, so that a lattice particle computed
as lower + k dx lands inside a box face it should lie on despite rounding (0.6000000000000001)."""


def mobility_from_table(r: Reader, table: Mapping[str, Any], cloud: ParticleCloud) -> TensorField:
    """The mobility of the [mobility] table on ``cloud``: one tensor value (value | tensor |
    angle + eigenvalues | rotation + eigenvalues) or a ``field`` of the cloud, overridden inside
    the boxes of [[mobility.layers]] (later boxes win; closed, grown by :data:`BOX_TOLERANCE`
    dx)."""
    layers = table.get("layers")
    base = {k: v for k, v in table.items() if k != "layers"}
    field_name = r.string(table, "field", "[mobility]")
    if field_name is not None:
        if len(base) > 1:
            raise r.error(
                "[mobility]",
                f"field cannot be combined with {', '.join(k for k in base if k != 'field')}",
            )
        background = field_tensor(r, field_name, cloud)
    else:
        background = _tensor(r, base, "[mobility]", cloud)
    if layers is None:
        return background
    if not isinstance(layers, list) or not all(isinstance(t, dict) for t in layers):
        raise r.error(
            "[mobility] layers", "must be an array of tables ([[mobility.layers]])", TypeError
        )
    values = np.array(_evaluate(r, background, cloud, "[mobility]"))
    d = cloud.dim
    for k, layer in enumerate(layers):
        where = f"[[mobility.layers]] {k + 1}"
        r.keys(layer, LAYER, where)
        lower = r.numbers(layer, "lower", where, length=d)
        upper = r.numbers(layer, "upper", where, length=d)
        if lower is None or upper is None:
            raise r.error(where, "needs lower and upper (the box's corners)")
        if not all(lo <= hi for lo, hi in zip(lower, upper)):
            raise r.error(where, f"lower must not exceed upper, got {lower} and {upper}")
        spec = {key: v for key, v in layer.items() if key not in ("lower", "upper")}
        slack = BOX_TOLERANCE * cloud.spacing
        inside = (
            (cloud.points >= np.array(lower) - slack) & (cloud.points <= np.array(upper) + slack)
        ).all(axis=1)
        tensor = _evaluate(r, _tensor(r, spec, where, cloud), cloud, where)
        values[inside] = tensor[inside]
    return TensorField.per_particle(values)


def _evaluate(
    r: Reader, field: TensorField, cloud: ParticleCloud, where: str
) -> NDArray[np.float64]:
    try:
        return field.evaluate(cloud.points)
    except ValueError as exc:
        raise r.error(where, str(exc)) from None


def field_tensor(
    r: Reader, name: str, cloud: ParticleCloud, where: str = "[mobility] field"
) -> TensorField:
    """The per-particle field ``name`` of ``cloud`` as a mobility: shape (N,), (N, d, d) or
    (N, d*d) (rows of the tensor); ValueError naming ``where`` otherwise."""
    fields = cloud.fields
    if name not in fields:
        raise r.error(
            where, f"the cloud has no field {name!r}; its fields: {', '.join(fields) or 'none'}"
        )
    values = np.asarray(fields[name], dtype=np.float64)
    n, d = cloud.n, cloud.dim
    if values.shape == (n, d * d) and d > 1:
        values = values.reshape(n, d, d)
    if values.shape not in ((n,), (n, d, d)):
        raise r.error(
            where,
            f"field {name!r} must have shape ({n},), ({n}, {d}, {d}) or ({n}, {d * d}), got "
            f"{values.shape}",
        )
    try:
        return TensorField.per_particle(values)
    except ValueError as exc:
        raise r.error(where, str(exc)) from None


def _tensor(r: Reader, spec: Mapping[str, Any], where: str, cloud: ParticleCloud) -> TensorField:
    """One of value | tensor | angle + eigenvalues | rotation + eigenvalues."""
    d = cloud.dim
    kinds = [k for k in ("value", "tensor") if k in spec]
    rotated = [k for k in ("angle", "eigenvalues", "rotation") if k in spec]
    if len(kinds) + (1 if rotated else 0) != 1:
        given = ", ".join(kinds + rotated) or "none"
        raise r.error(
            where,
            "needs exactly one of value, tensor, or eigenvalues (with angle in 2D, rotation in "
            f"3D); got {given}",
        )
    try:
        if "value" in spec:
            value = data_value(r, spec, "value", where, cloud, "mobility")
            if isinstance(value, TensorField):
                return value
            if callable(value):
                return TensorField.per_particle(value(cloud.points))
            if value <= 0:
                raise r.error(f"{where} value", f"must be positive, got {value}")
            return TensorField.constant(value)
        if "tensor" in spec:
            rows = spec["tensor"]
            if (
                not isinstance(rows, list)
                or len(rows) != d
                or any(not isinstance(row, list) or len(row) != d for row in rows)
            ):
                raise r.error(
                    f"{where} tensor",
                    f"must be a {d} x {d} list of lists (numbers or expressions), got "
                    f"{describe(rows)}",
                    TypeError,
                )
            if all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for row in rows for v in row
            ):
                return TensorField.constant(np.array(rows, dtype=np.float64))
            parts = [
                [
                    component(r, v, f"{where} tensor[{a}][{b}]", cloud)(cloud.points)
                    for b, v in enumerate(row)
                ]
                for a, row in enumerate(rows)
            ]
            return TensorField.per_particle(np.array(parts).transpose(2, 0, 1))
        eigenvalues = r.numbers(spec, "eigenvalues", where, length=d)
        if eigenvalues is None:
            raise r.error(where, "angle / rotation needs eigenvalues")
        if "rotation" in spec:
            if "angle" in spec:
                raise r.error(where, "give angle (2D) or rotation (a d x d matrix), not both")
            rotation = spec["rotation"]
            if (
                not isinstance(rotation, list)
                or len(rotation) != d
                or any(not isinstance(row, list) or len(row) != d for row in rotation)
            ):
                raise r.error(
                    f"{where} rotation", f"must be a {d} x {d} list of lists of numbers", TypeError
                )
            return TensorField.rotated(
                eigenvalues=eigenvalues, rotation=np.array(rotation, dtype=np.float64)
            )
        angle = r.number(spec, "angle", where)
        if angle is not None and d != 2:
            raise r.error(
                f"{where} angle",
                f"describes a 2D rotation; the cloud is {d}D (use rotation = [[...]])",
            )
        return TensorField.rotated(angle=angle, eigenvalues=eigenvalues)
    except (ValueError, TypeError) as exc:
        if str(exc).startswith(str(r.path)):
            raise
        raise type(exc)(f"{r.path}: {where}: {exc}") from None
