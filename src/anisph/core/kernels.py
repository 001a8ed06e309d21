"""Radial smoothing kernels W(r, h) with compact support 2h.

Every kernel here is parameterised by the smoothing length ``h`` (never by the support
radius): the support is ``2 h`` for all of them, ``z = r / h``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .blocks import BLOCK, pair_blocks

SUPPORT = 2.0
"""Support radius in units of h, shared by every kernel (W = 0 for r >= 2h)."""


class Kernel(ABC):
    """A normalised radial kernel in ``dim`` dimensions, support radius ``2 h``.

    Subclasses give the shape ``f(z)`` and its derivative; ``W(r, h) = sigma_d / h^d f(r/h)``.
    """

    name: str = ""
    support: float = SUPPORT

    def __init__(self, dim: int) -> None:
        if not isinstance(dim, (int, np.integer)) or isinstance(dim, bool):
            raise TypeError(f"dim must be an int in 1..3, got {dim!r}")
        if dim not in (1, 2, 3):
            raise ValueError(f"dim must be 1, 2 or 3, got {dim}")
        self.dim = int(dim)
        self.sigma = self._sigma(self.dim)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.dim})"

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and other.dim == self.dim  # type: ignore[attr-defined]

    def __hash__(self) -> int:
        return hash((type(self).__name__, self.dim))

    @staticmethod
    @abstractmethod
    def _sigma(dim: int) -> float: ...

    @abstractmethod
    def _shape(self, z: NDArray[np.float64]) -> NDArray[np.float64]: ...

    @abstractmethod
    def _shape_dz(self, z: NDArray[np.float64]) -> NDArray[np.float64]: ...

    @abstractmethod
    def _shape_dz_over_z(self, z: NDArray[np.float64]) -> NDArray[np.float64]: ...

    def value(self, r: ArrayLike, h: float | ArrayLike) -> NDArray[np.float64]:
        """Kernel value: W(r, h) = sigma_d / h^d f(r / h), zero for r >= 2h (``h`` a number, or
        one per entry of ``r``: a pair's own smoothing length)."""
        h = _check_h(h)
        return _evaluate(self._shape, r, h, self.sigma / h**self.dim)

    def dwdr(self, r: ArrayLike, h: float | ArrayLike) -> NDArray[np.float64]:
        """Radial derivative: dW/dr = sigma_d / h^(d+1) f'(r / h) (<= 0)."""
        h = _check_h(h)
        return _evaluate(self._shape_dz, r, h, self.sigma / h ** (self.dim + 1))

    def gradient_factor(self, r: ArrayLike, h: float | ArrayLike) -> NDArray[np.float64]:
        """Pair factor F(r) = -W'(r) / r >= 0, finite at r -> 0, so that grad_I W_IJ = F x_IJ."""
        h = _check_h(h)
        return _evaluate(self._shape_dz_over_z, r, h, -self.sigma / h ** (self.dim + 2))


def _evaluate(
    shape: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    r: ArrayLike,
    h: float | NDArray[np.float64],
    scale: float | NDArray[np.float64],
) -> NDArray[np.float64]:
    """scale * shape(r / h); a long 1-D r block by block (block temporaries are recycled,
    pair-list-sized ones cost fresh pages). ``h`` and ``scale`` are numbers or arrays shaped
    like ``r``."""
    r = np.asarray(r, dtype=np.float64)
    if isinstance(h, np.ndarray) and h.shape != r.shape:
        raise ValueError(f"h must be a number or have the shape of r {r.shape}, got {h.shape}")
    if r.ndim != 1 or r.size <= BLOCK:
        return scale * shape(r / h)
    out = np.empty_like(r)
    per_entry = isinstance(h, np.ndarray)
    for blk in pair_blocks(r.size):
        hb = h[blk] if per_entry else h
        sb = scale[blk] if per_entry else scale
        np.multiply(shape(r[blk] / hb), sb, out=out[blk])
    return out


def _check_h(h: float | ArrayLike) -> float | NDArray[np.float64]:
    if np.ndim(h) == 0:
        value = float(h)  # type: ignore[arg-type]
        if not (value > 0.0 and math.isfinite(value)):
            raise ValueError(f"h (smoothing length) must be positive and finite, got {value}")
        return value
    arr = np.asarray(h, dtype=np.float64)
    if not (np.isfinite(arr).all() and (arr > 0.0).all()):
        raise ValueError("h (smoothing length) must be positive and finite everywhere")
    return arr


# The shape functions below are the only place the kernel formulas are written: the Kernel classes
# apply them to numpy arrays, the compiled pair kernels (anisph.core.compiled) compile them for
# scalars. Both kinds of argument take the same operations: np.maximum and a select by products
# with comparisons (exact: the discarded branch is finite, its divisor is max(z, 1)).


def cubic_value(z: Any) -> Any:
    """f(z) = (2 - z)_+^3 / 4 - (1 - z)_+^3: 1 - 1.5 z^2 + 0.75 z^3 for z < 1, 0.25 (2 - z)^3 for
    1 <= z < 2."""
    outer = np.maximum(2.0 - z, 0.0)
    inner = np.maximum(1.0 - z, 0.0)
    return 0.25 * (outer * outer * outer) - inner * inner * inner


def cubic_dz_over_z(z: Any) -> Any:
    """f'(z) / z of the cubic spline: -3 + 2.25 z for z < 1, -0.75 (2 - z)^2 / z for 1 <= z < 2,
    finite at z = 0."""
    outer = np.maximum(2.0 - z, 0.0)
    return (z < 1.0) * (2.25 * z - 3.0) + (z >= 1.0) * (-0.75 * outer * outer / np.maximum(z, 1.0))


def wendland_value(z: Any, dim: int) -> Any:
    """f(z) of Wendland C2 with support 2: (1 - z/2)_+^4 (2 z + 1) in 2D/3D, (1 - z/2)_+^3 (1.5 z
    + 1) in 1D."""
    q = np.maximum(1.0 - 0.5 * z, 0.0)
    if dim == 1:
        return q * q * q * (1.5 * z + 1.0)
    return q * q * q * q * (2.0 * z + 1.0)


def wendland_dz_over_z(z: Any, dim: int) -> Any:
    """f'(z) / z of Wendland C2: -5 (1 - z/2)_+^3 in 2D/3D, -3 (1 - z/2)_+^2 in 1D."""
    q = np.maximum(1.0 - 0.5 * z, 0.0)
    if dim == 1:
        return -3.0 * q * q
    return -5.0 * q * q * q


class CubicSpline(Kernel):
    """Cubic B-spline (talk eq. 4): f = 1 - 1.5 z^2 + 0.75 z^3 (z < 1), 0.25 (2 - z)^3 (1 <= z < 2).

    sigma_1 = 2/3 (the talk's 3/2 is the reciprocal, a typo), sigma_2 = 10/(7 pi), sigma_3 = 1/pi.
    """

    name = "cubic"

    @staticmethod
    def _sigma(dim: int) -> float:
        return {1: 2.0 / 3.0, 2: 10.0 / (7.0 * math.pi), 3: 1.0 / math.pi}[dim]

    def _shape(self, z: NDArray[np.float64]) -> NDArray[np.float64]:
        return cubic_value(z)

    def _shape_dz(self, z: NDArray[np.float64]) -> NDArray[np.float64]:
        return z * cubic_dz_over_z(z)

    def _shape_dz_over_z(self, z: NDArray[np.float64]) -> NDArray[np.float64]:
        return cubic_dz_over_z(z)


class WendlandC2(Kernel):
    """Wendland C2 with support 2h: 2D/3D f = (1 - z/2)^4 (2z + 1); 1D f = (1 - z/2)^3 (1.5 z + 1).

    sigma_1 = 5/8, sigma_2 = 7/(4 pi), sigma_3 = 21/(16 pi).
    """

    name = "wendland"

    @staticmethod
    def _sigma(dim: int) -> float:
        return {1: 5.0 / 8.0, 2: 7.0 / (4.0 * math.pi), 3: 21.0 / (16.0 * math.pi)}[dim]

    def _shape(self, z: NDArray[np.float64]) -> NDArray[np.float64]:
        return wendland_value(z, self.dim)

    def _shape_dz(self, z: NDArray[np.float64]) -> NDArray[np.float64]:
        return z * wendland_dz_over_z(z, self.dim)

    def _shape_dz_over_z(self, z: NDArray[np.float64]) -> NDArray[np.float64]:
        return wendland_dz_over_z(z, self.dim)


KERNELS: dict[str, type[Kernel]] = {"cubic": CubicSpline, "wendland": WendlandC2}

DEFAULT_KERNEL = "cubic"
"""The kernel of every driver unless one is named."""


def get_kernel(kernel: str | Kernel, dim: int) -> Kernel:
    """Resolve a kernel name ("cubic", "wendland") or instance for dimension ``dim``."""
    if isinstance(kernel, Kernel):
        if kernel.dim != dim:
            raise ValueError(f"kernel is for dimension {kernel.dim}, the cloud has dimension {dim}")
        return kernel
    if not isinstance(kernel, str):
        raise TypeError(f"kernel must be a name or a Kernel, got {type(kernel).__name__}")
    try:
        return KERNELS[kernel](dim)
    except KeyError:
        raise ValueError(
            f"kernel {kernel!r} is unknown; known kernels: {', '.join(KERNELS)}"
        ) from None
