"""The [exact] table: the exact pressure and flux, for the errors of a solution."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from ...core.cloud import ParticleCloud
from ..base import Case
from .schema import EXACT, Reader, describe
from .values import component, data_value, keyed, table_case


def exact_solution(
    r: Reader, doc: Mapping[str, Any], case: Case | None, cloud: ParticleCloud
) -> tuple[Any, Any]:
    """(exact pressure, exact flux) from the [exact] table (checked on ``cloud``), else the
    [case]'s when it has an exact solution, else (None, None).

    The pressure is a data value (:func:`~anisph.cases.casefile.values.data_value`); the flux u =
    -M grad p is a list of one number or expression per axis, or a case reference (its u).
    """
    table = r.table(doc, "exact", EXACT)
    if table is not None:
        pressure = (
            data_value(r, table, "pressure", "[exact]", cloud, "pressure")
            if "pressure" in table
            else None
        )
        return pressure, (_exact_flux(r, table, cloud) if "flux" in table else None)
    if case is not None and case.exact:
        return case.pressure, case.flux
    return None, None


def _exact_flux(r: Reader, table: Mapping[str, Any], cloud: ParticleCloud) -> Callable[..., Any]:
    value = table["flux"]
    where = "[exact] flux"
    if isinstance(value, dict):
        return table_case(r, value, where, cloud).flux
    if not isinstance(value, list) or len(value) != cloud.dim:
        raise r.error(
            where,
            f"must be a list of {cloud.dim} numbers or expressions (one per axis), got "
            f"{describe(value)}",
            TypeError,
        )
    parts = [component(r, v, f"{where}[{k}]", cloud) for k, v in enumerate(value)]
    return keyed(r, where, lambda pts: np.stack([p(pts) for p in parts], axis=1))
