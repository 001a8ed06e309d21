"""Manufactured cases with exact solutions, by name: ``get_case("seed", tensor="N")``.

| name | domain | mobility | exact pressure |
|---|---|---|---|
| ``seed`` | unit square | "D" = diag(2, 1) or "N" = [[1.5, .5], [.5, 1.5]] | "p1" sin sin, "p2" FVCA-type |
| ``seed-3d`` | unit cube | "D" = diag(3, 2, 1) or "N" (rotated) | sin sin sin |
| ``fvca5-1.1`` | unit square | K = [[1.5, .5], [.5, 1.5]] | 16 x(1-x) y(1-y) |
| ``fvca5-1.2`` | unit square | K | sin((1-x)(1-y)) + (1-x)^3 (1-y)^2 |
| ``layered`` | unit square | isotropic, piecewise constant in x | piecewise linear |
| ``smooth-heterogeneous`` | unit square | smooth full M(x, y) | sin sin |

Each case gives ``pressure``, ``flux`` (u = -M grad p), ``source`` (g = -div(M grad p)), ``mobility``
and ``problem(cloud)``; the options of a case are its dataclass fields.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from .base import Case, ConstantTensorCase
from .fvca5 import FVCA5Test11, FVCA5Test12
from .layered import LayeredCase, SmoothHeterogeneousCase
from .seed import Seed3DCase, SeedCase

CASES: dict[str, type[Case]] = {
    cls.name: cls
    for cls in (SeedCase, Seed3DCase, FVCA5Test11, FVCA5Test12, LayeredCase, SmoothHeterogeneousCase)
}
"""Case classes by registry name."""


def get_case(name: str, **options: Any) -> Case:
    """The case ``name`` built with ``options`` (its dataclass fields, e.g. ``tensor="D"``).

    Unknown names and options raise ValueError listing the known ones.
    """
    if not isinstance(name, str) or name not in CASES:
        raise ValueError(f"case {name!r} is unknown; known cases: {', '.join(CASES)}")
    cls = CASES[name]
    fields = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(options) - set(fields))
    if unknown:
        known = ", ".join(fields) if fields else "none"
        raise ValueError(f"case {name!r} has no option {', '.join(unknown)}; its options: {known}")
    return cls(**options)


__all__ = ["CASES", "Case", "ConstantTensorCase", "get_case"]
