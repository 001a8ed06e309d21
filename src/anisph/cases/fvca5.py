"""FVCA5 benchmark test 1 (Herbin & Hubert 2008), METHOD §7: mild anisotropy on the unit square.

K = [[1.5, 0.5], [0.5, 1.5]], Dirichlet data from the exact solution:

- test 1.1: u = 16 x(1-x) y(1-y) (homogeneous Dirichlet data);
- test 1.2: u = sin((1-x)(1-y)) + (1-x)^3 (1-y)^2.

(The benchmark calls the pressure u; here it is p, and u is the flux -K grad p.)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .base import Array, ConstantTensorCase, bubble, fvca_solution

K_TEST1 = ((1.5, 0.5), (0.5, 1.5))


@dataclass(frozen=True)
class _FVCA5Test1(ConstantTensorCase):
    """FVCA5 test 1 on the unit square: K = [[1.5, 0.5], [0.5, 1.5]], Dirichlet data from p."""

    dim: ClassVar[int] = 2

    @property
    def tensor_label(self) -> str:
        return "K"

    def constant_tensor(self) -> Array:
        return np.array(K_TEST1)


@dataclass(frozen=True)
class FVCA5Test11(_FVCA5Test1):
    """FVCA5 test 1.1: p = 16 x(1-x) y(1-y), K = [[1.5, 0.5], [0.5, 1.5]]."""

    name: ClassVar[str] = "fvca5-1.1"

    def exact(self, points: Array) -> tuple[Array, Array, Array]:
        return bubble(points)


@dataclass(frozen=True)
class FVCA5Test12(_FVCA5Test1):
    """FVCA5 test 1.2: p = sin((1-x)(1-y)) + (1-x)^3 (1-y)^2, K = [[1.5, 0.5], [0.5, 1.5]]."""

    name: ClassVar[str] = "fvca5-1.2"

    def exact(self, points: Array) -> tuple[Array, Array, Array]:
        return fvca_solution(points)
