"""Heterogeneous media with exact solutions: a layered medium, a disc inclusion and a smooth
full-tensor field.

"layered": isotropic m(x) constant in layers x_{k-1} <= x < x_k (default interfaces 1/4, 3/4,
mobilities 1, 10, 2 — a contrast of 10), and p = p0 - q Phi(x) + c y + e y^2 + a Psi(x) with
Phi(x) = int_0^x ds / m(s) and Psi(x) = int_0^x s ds / m(s). Then p is continuous, the flux
u = -m grad p = (q - a x, -m(x) (c + 2 e y)) has a continuous normal component u_x across every
interface (its tangential component jumps, as it physically should) and g = -a - 2 e m(x). By
default e = a = 0: p is piecewise linear and g = 0. A particle on an interface belongs to the layer
on its right. The default interfaces lie on the lattice points of every level n divisible by 4, so
that the interface sits at the same place relative to the particles at every level: kernel-sum
schemes then converge at
first order in pressure (the jump lies inside the support), and the flux, whose tangential part
jumps, at about h^(1/2) in L2. Interfaces between lattice points give rates that oscillate with the
interface's offset from level to level.

"inclusion": a disc |r - c| < R of mobility m_in in a background m_out, isotropic, with
p = |r - c|^2 / m(r) + (R^2 (1 / m_in - 1 / m_out) outside): p is continuous, the flux
u = -2 (r - c) is continuous (its normal component across the circle too) and g = -4. A curved
jump with a pressure curved along it; a particle on the circle belongs to the background.

"smooth-heterogeneous": M(x, y) = [[2 + y sin(pi x), x y / 2], [x y / 2, 1 + x^2]] (SPD on the unit
square: M_xx >= 2, M_yy >= 1, |M_xy| <= 1/2), p = sin(pi x) sin(pi y) and
g = -(M : H + (div M) . grad p) with (div M)_a = sum_b d_b M_ab, i.e.
(div M)_x = pi y cos(pi x) + x / 2, (div M)_y = y / 2. It exercises the (div M) . grad p term that a
scheme approximating M : grad grad p alone misses (theory §5.4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .base import Array, Case, as_points, sin_product


@dataclass(frozen=True)
class LayeredCase(Case):
    """Layers in x with piecewise-constant isotropic mobility and an exact piecewise-linear
    pressure.

    Parameters
    ----------
    interfaces : increasing x positions inside (0, 1) of the layer interfaces
    mobilities : one positive m per layer (len(interfaces) + 1)
    q : the x-flux, continuous across the layers
    c : the y-slope of p
    p0 : p at x = 0, y = 0
    e : the coefficient of y^2 in p (source -2 e m(x))
    a : the coefficient of Psi(x) in p (source -a)
    """

    interfaces: tuple[float, ...] = (0.25, 0.75)
    mobilities: tuple[float, ...] = (1.0, 10.0, 2.0)
    q: float = 1.0
    c: float = 0.5
    p0: float = 1.0
    e: float = 0.0
    a: float = 0.0

    name: ClassVar[str] = "layered"
    dim: ClassVar[int] = 2

    def __post_init__(self) -> None:
        x = np.asarray(self.interfaces, dtype=np.float64)
        m = np.asarray(self.mobilities, dtype=np.float64)
        if x.ndim != 1 or not ((x > 0) & (x < 1)).all() or (np.diff(x) <= 0).any():
            raise ValueError(
                f"interfaces must be increasing positions inside (0, 1), got {self.interfaces}"
            )
        if m.shape != (x.size + 1,):
            raise ValueError(
                f"mobilities must give {x.size + 1} values (one per layer), got {self.mobilities}"
            )
        if not (np.isfinite(m).all() and (m > 0).all()):
            raise ValueError(f"mobilities must be positive and finite, got {self.mobilities}")

    @property
    def tensor_label(self) -> str:
        return "layered m(x)"

    def _layer(self, x: Array) -> Array:
        return np.searchsorted(np.asarray(self.interfaces), x, side="right")

    def scalar_mobility(self, points: Array) -> Array:
        """m at the points, (N,)."""
        pts = as_points(points, self.dim)
        return np.asarray(self.mobilities)[self._layer(pts[:, 0])]

    def _integrals(self, x: Array) -> tuple[Array, Array]:
        """Phi(x) = int_0^x ds / m(s) and Psi(x) = int_0^x s ds / m(s)."""
        edges = np.concatenate([[0.0], self.interfaces])
        inv_m = 1.0 / np.asarray(self.mobilities)
        ends = np.concatenate([edges, [1.0]])
        phi_start = np.concatenate([[0.0], np.cumsum(np.diff(ends) * inv_m)])
        psi_start = np.concatenate([[0.0], np.cumsum(np.diff(ends**2) * inv_m / 2)])
        k = self._layer(x)
        phi = phi_start[k] + (x - edges[k]) * inv_m[k]
        psi = psi_start[k] + (x**2 - edges[k] ** 2) * inv_m[k] / 2
        return phi, psi

    def pressure(self, points: Array) -> Array:
        pts = as_points(points, self.dim)
        phi, psi = self._integrals(pts[:, 0])
        y = pts[:, 1]
        return self.p0 - self.q * phi + self.c * y + self.e * y**2 + self.a * psi

    def gradient(self, points: Array) -> Array:
        pts = as_points(points, self.dim)
        x, y = pts[:, 0], pts[:, 1]
        return np.stack(
            [(self.a * x - self.q) / self.scalar_mobility(pts), self.c + 2 * self.e * y], axis=1
        )

    def mobility_values(self, points: Array) -> Array:
        return self.scalar_mobility(points)[:, None, None] * np.eye(2)[None]

    def source(self, points: Array) -> Array:
        pts = as_points(points, self.dim)
        return -self.a - 2 * self.e * self.scalar_mobility(pts)


@dataclass(frozen=True)
class InclusionCase(Case):
    """A disc of mobility ``inside`` in a background ``outside``: p = |r - c|^2 / m(r) + const
    outside, u = -2 (r - c), g = -4 (module docstring).

    Parameters
    ----------
    centre : the disc's centre
    radius : its radius; the disc lies inside the unit square
    inside, outside : the two positive mobilities
    """

    centre: tuple[float, float] = (0.5, 0.5)
    radius: float = 0.3
    inside: float = 10.0
    outside: float = 1.0

    name: ClassVar[str] = "inclusion"
    dim: ClassVar[int] = 2

    def __post_init__(self) -> None:
        c = np.asarray(self.centre, dtype=np.float64)
        if c.shape != (2,) or not np.isfinite(c).all():
            raise ValueError(f"centre must be two finite numbers, got {self.centre}")
        r = float(self.radius)
        if not (r > 0 and (c - r > 0).all() and (c + r < 1).all()):
            raise ValueError(
                f"radius must be positive with the disc inside the unit square, got {self.radius} "
                f"at {self.centre}"
            )
        for label, m in (("inside", self.inside), ("outside", self.outside)):
            if not (math.isfinite(m) and m > 0):
                raise ValueError(f"{label} must be a positive finite mobility, got {m}")

    @property
    def tensor_label(self) -> str:
        return f"disc m {self.inside:g} in {self.outside:g}"

    def _squared(self, points: Array) -> Array:
        return np.sum((as_points(points, self.dim) - np.asarray(self.centre)) ** 2, axis=1)

    def scalar_mobility(self, points: Array) -> Array:
        """m at the points, (N,)."""
        return np.where(self._squared(points) < self.radius**2, self.inside, self.outside)

    def pressure(self, points: Array) -> Array:
        r2 = self._squared(points)
        shift = self.radius**2 * (1.0 / self.inside - 1.0 / self.outside)
        return np.where(r2 < self.radius**2, r2 / self.inside, r2 / self.outside + shift)

    def gradient(self, points: Array) -> Array:
        pts = as_points(points, self.dim)
        return 2.0 * (pts - np.asarray(self.centre)) / self.scalar_mobility(pts)[:, None]

    def mobility_values(self, points: Array) -> Array:
        return self.scalar_mobility(points)[:, None, None] * np.eye(2)[None]

    def source(self, points: Array) -> Array:
        return np.full(as_points(points, self.dim).shape[0], -4.0)


@dataclass(frozen=True)
class SmoothHeterogeneousCase(Case):
    """A smooth full-tensor field M(x, y) with p = sin(pi x) sin(pi y); g includes (div M) . grad
    p."""

    name: ClassVar[str] = "smooth-heterogeneous"
    dim: ClassVar[int] = 2

    @property
    def tensor_label(self) -> str:
        return "M(x,y)"

    def pressure(self, points: Array) -> Array:
        return sin_product(as_points(points, self.dim))[0]

    def gradient(self, points: Array) -> Array:
        return sin_product(as_points(points, self.dim))[1]

    def mobility_values(self, points: Array) -> Array:
        pts = as_points(points, self.dim)
        x, y = pts[:, 0], pts[:, 1]
        out = np.empty((len(pts), 2, 2))
        out[:, 0, 0] = 2.0 + y * np.sin(math.pi * x)
        out[:, 1, 1] = 1.0 + x**2
        out[:, 0, 1] = out[:, 1, 0] = 0.5 * x * y
        return out

    def tensor_divergence(self, points: Array) -> Array:
        """(div M)_a = sum_b d_b M_ab, (N, 2)."""
        pts = as_points(points, self.dim)
        x, y = pts[:, 0], pts[:, 1]
        return np.stack([math.pi * y * np.cos(math.pi * x) + 0.5 * x, 0.5 * y], axis=1)

    def source(self, points: Array) -> Array:
        pts = as_points(points, self.dim)
        _, grad, hess = sin_product(pts)
        m = self.mobility_values(pts)
        return -(
            np.einsum("nab,nab->n", m, hess)
            + np.einsum("na,na->n", self.tensor_divergence(pts), grad)
        )
