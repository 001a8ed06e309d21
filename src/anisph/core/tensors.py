"""Mobility (permeability / viscosity, conductivity) tensor fields M(r), symmetric positive
definite.

A :class:`TensorField` is evaluated on points to an (N, d, d) array and validated there: finite,
symmetric (relative 1e-12), positive definite, of the points' dimension. A scalar m or an (N,) array
means the isotropic field m I; a (d, d) array a constant tensor; an (N, d, d) array a per-particle
field; a callable f(points) -> (N, d, d) (or (N,)) anything else.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .blocks import pair_blocks

SYMMETRY_RTOL = 1e-12


class TensorField:
    """A symmetric positive definite tensor field; build it with the class methods or
    :meth:`coerce`."""

    __slots__ = ("_value", "_func", "_isotropic")

    def __init__(
        self, value: Any = None, func: Callable[[NDArray[np.float64]], ArrayLike] | None = None
    ) -> None:
        if (value is None) == (func is None):
            raise TypeError(
                "TensorField needs exactly one of value= or func=; use TensorField.coerce()"
            )
        if value is not None:
            arr = np.array(value, dtype=np.float64)
            if arr.ndim not in (0, 1, 2, 3):
                raise ValueError(
                    "mobility must be a scalar, (N,), (d, d) or (N, d, d) array, got shape "
                    f"{arr.shape}"
                )
            if arr.ndim == 2 and arr.shape[0] != arr.shape[1]:
                raise ValueError(f"mobility (d, d) must be square, got shape {arr.shape}")
            if arr.ndim == 3 and arr.shape[1] != arr.shape[2]:
                raise ValueError(
                    f"mobility (N, d, d) must have square blocks, got shape {arr.shape}"
                )
            if arr.ndim in (2, 3):
                _validate(arr if arr.ndim == 3 else arr[None], "mobility")
            elif not (np.isfinite(arr).all() and (arr > 0).all()):
                k = int(np.argmax(~(np.isfinite(np.atleast_1d(arr)) & (np.atleast_1d(arr) > 0))))
                raise ValueError(
                    f"mobility: a scalar mobility must be positive and finite; particle {k} has "
                    f"{np.atleast_1d(arr)[k]}"
                )
            arr.flags.writeable = False
            self._value = arr
            self._func = None
            self._isotropic = arr.ndim in (0, 1)
        else:
            if not callable(func):
                raise TypeError(f"func must be callable, got {type(func).__name__}")
            self._value = None
            self._func = func
            self._isotropic = False

    def __repr__(self) -> str:
        if self._func is not None:
            return f"TensorField(func={getattr(self._func, '__name__', self._func)!r})"
        return f"TensorField(shape={self._value.shape})"

    # ---- constructors -------------------------------------------------------------------------

    @classmethod
    def constant(cls, tensor: ArrayLike) -> TensorField:
        """The constant field M(r) = tensor ((d, d) array, or a scalar m for m I)."""
        arr = np.asarray(tensor, dtype=np.float64)
        if arr.ndim not in (0, 2):
            raise ValueError(f"tensor must be a scalar or a (d, d) array, got shape {arr.shape}")
        return cls(value=arr)

    @classmethod
    def rotated(
        cls,
        angle: float | None = None,
        eigenvalues: ArrayLike = (1.0, 1.0),
        rotation: ArrayLike | None = None,
    ) -> TensorField:
        """Constant M = R diag(eigenvalues) R^T; 2D: R = rotation by ``angle`` degrees; 3D:
        ``rotation`` (3, 3).

        In 2D the first eigenvector is (cos angle, sin angle).
        """
        lam = np.asarray(eigenvalues, dtype=np.float64)
        if lam.ndim != 1 or lam.size not in (1, 2, 3):
            raise ValueError(
                f"eigenvalues must be a sequence of 1 to 3 values, got {eigenvalues!r}"
            )
        if not (np.isfinite(lam).all() and (lam > 0).all()):
            raise ValueError(f"eigenvalues must be positive and finite, got {lam.tolist()}")
        d = lam.size
        if rotation is not None:
            if angle is not None:
                raise TypeError("give either angle= (2D) or rotation= (a (d, d) matrix), not both")
            rot = np.asarray(rotation, dtype=np.float64)
            if rot.shape != (d, d):
                raise ValueError(
                    f"rotation must be ({d}, {d}) for {d} eigenvalues, got shape {rot.shape}"
                )
            if not np.allclose(rot @ rot.T, np.eye(d), atol=1e-10):
                raise ValueError("rotation must be an orthogonal matrix")
        elif d == 2:
            t = math.radians(float(angle or 0.0))
            rot = np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])
        elif angle is not None and float(angle) != 0.0:
            raise ValueError(f"angle= describes a 2D rotation; for {d} eigenvalues pass rotation=")
        else:
            rot = np.eye(d)
        tensor = rot @ np.diag(lam) @ rot.T
        return cls(value=0.5 * (tensor + tensor.T))

    @classmethod
    def per_particle(cls, values: ArrayLike) -> TensorField:
        """A field given at every particle: (N, d, d) tensors or (N,) scalars."""
        arr = np.asarray(values, dtype=np.float64)
        if arr.ndim not in (1, 3):
            raise ValueError(f"values must be (N,) or (N, d, d), got shape {arr.shape}")
        return cls(value=arr)

    @classmethod
    def from_callable(cls, func: Callable[[NDArray[np.float64]], ArrayLike]) -> TensorField:
        """A field f(points (N, d)) -> (N, d, d) tensors or (N,) scalars, validated at
        evaluation."""
        return cls(func=func)

    @classmethod
    def coerce(cls, mobility: Any) -> TensorField:
        """Anything accepted as a mobility: TensorField, scalar, (N,), (d, d), (N, d, d), or a
        callable."""
        if isinstance(mobility, TensorField):
            return mobility
        if callable(mobility):
            return cls(func=mobility)
        if mobility is None:
            raise TypeError(
                "mobility is required (a scalar, an array, a TensorField or a callable)"
            )
        try:
            return cls(value=mobility)
        except (TypeError, ValueError) as exc:
            if isinstance(exc, ValueError):
                raise
            raise TypeError(
                f"mobility: cannot interpret {type(mobility).__name__} as a tensor field"
            ) from None

    def in_frame(self, scale: ArrayLike) -> TensorField:
        """The field in the frame r' = S^-1 r, S = diag(scale): M'(r') = S^-1 M(S r') S^-1.

        With it -div(M grad p) = g becomes -div'(M' grad' p) = g exactly (theory §11).
        """
        s = np.asarray(scale, dtype=np.float64)
        inv = 1.0 / s
        outer = inv[:, None] * inv[None, :]
        if self._func is not None:
            field = self

            def func(points: NDArray[np.float64]) -> NDArray[np.float64]:
                return field.evaluate(np.asarray(points) * s) * outer

            return TensorField(func=func)
        value = self._value
        d = s.shape[0]
        if value.ndim == 0:
            return TensorField(value=float(value) * np.diag(inv * inv))
        if value.ndim == 1:
            return TensorField(value=value[:, None, None] * np.diag(inv * inv)[None])
        if value.shape[-1] != d:
            raise ValueError(f"scale has {d} entries, the mobility is {value.shape[-1]}D")
        return TensorField(value=value * outer)

    # ---- evaluation ---------------------------------------------------------------------------

    @property
    def is_isotropic(self) -> bool:
        """True when the field is known to be m I (a scalar or (N,) array)."""
        return self._isotropic

    @property
    def is_function(self) -> bool:
        """True when the field is a function of position (it can be evaluated anywhere, not only
        at the particles)."""
        return self._func is not None

    @property
    def is_constant(self) -> bool:
        return self._value is not None and self._value.ndim in (0, 2)

    def evaluate(self, points: ArrayLike) -> NDArray[np.float64]:
        """M at each point: (N, d, d), validated (finite, symmetric, positive definite)."""
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2:
            raise ValueError(f"points must be (N, d), got shape {pts.shape}")
        n, d = pts.shape
        if self._func is not None:
            raw = np.asarray(self._func(pts), dtype=np.float64)
            if raw.ndim == 0:
                raw = np.full(n, float(raw))
        else:
            raw = self._value
        if raw.ndim == 0:
            out = np.broadcast_to(float(raw) * np.eye(d), (n, d, d))
            return out
        if raw.ndim == 1:
            if raw.shape[0] != n:
                raise ValueError(f"mobility has {raw.shape[0]} values for {n} particles")
            if not (np.isfinite(raw).all() and (raw > 0).all()):
                k = int(np.argmax(~(np.isfinite(raw) & (raw > 0))))
                raise ValueError(
                    f"mobility: particle {k} at {pts[k].tolist()} has non-positive or non-finite m "
                    f"= {raw[k]}"
                )
            return raw[:, None, None] * np.eye(d)[None]
        if raw.ndim == 2:
            if raw.shape != (d, d):
                raise ValueError(
                    f"mobility is {raw.shape[0]}x{raw.shape[1]}, the points are {d}-dimensional"
                )
            return np.broadcast_to(raw, (n, d, d))
        if raw.shape != (n, d, d):
            raise ValueError(f"mobility must have shape ({n}, {d}, {d}), got {raw.shape}")
        if self._func is not None:
            _validate(raw, "mobility", pts)
        return raw

    def scalar(self, points: ArrayLike) -> NDArray[np.float64]:
        """The spherical coefficient m = tr M / d at each point, (N,)."""
        m = self.evaluate(points)
        return np.trace(m, axis1=1, axis2=2) / m.shape[1]

    def split(self, points: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Spherical/deviatoric split M = m I + M^D with m = tr M / d, tr M^D = 0: returns (m
        (N,), M^D (N, d, d))."""
        m_full = self.evaluate(points)
        n, d = m_full.shape[0], m_full.shape[1]
        if self.is_constant:
            # One tensor broadcast to every particle: split it once (read-only views, as
            # evaluate's).
            t = m_full[0]
            m0 = np.trace(t) / d
            return np.full(n, m0), np.broadcast_to(t - m0 * np.eye(d), (n, d, d))
        m = np.trace(m_full, axis1=1, axis2=2) / d
        dev = m_full - m[:, None, None] * np.eye(d)[None]
        return m, dev


def _validate(t: NDArray[np.float64], name: str, points: NDArray[np.float64] | None = None) -> None:
    def where(k: int) -> str:
        return f"particle {k}" + (f" at {points[k].tolist()}" if points is not None else "")

    finite = np.isfinite(t).all(axis=(1, 2))
    if not finite.all():
        raise ValueError(f"{name}: {where(int(np.argmin(finite)))} has a non-finite tensor")
    scale = np.abs(t).max(axis=(1, 2))
    asym = np.abs(t - np.swapaxes(t, 1, 2)).max(axis=(1, 2))
    bad = asym > SYMMETRY_RTOL * np.maximum(scale, np.finfo(float).tiny)
    if bad.any():
        k = int(np.argmax(bad))
        raise ValueError(f"{name}: {where(k)} has a tensor that is not symmetric: {t[k].tolist()}")
    lam_min = np.linalg.eigvalsh(t)[:, 0]
    bad = ~(lam_min > 0)
    if bad.any():
        k = int(np.argmax(bad))
        raise ValueError(
            f"{name}: {where(k)} has a tensor that is not positive definite "
            f"(smallest eigenvalue {lam_min[k]:.3g}): {t[k].tolist()}"
        )


MEANS = ("harmonic", "arithmetic")
"""The pair means of :func:`pair_coefficient`."""


def pair_coefficient(
    m: NDArray[np.float64], i: NDArray[np.integer], j: NDArray[np.integer], mean: str = "harmonic"
) -> NDArray[np.float64]:
    """Pair mobility c_IJ = 2 x (mean of m_I, m_J): arithmetic m_I + m_J, harmonic 4 m_I m_J / (m_I
    + m_J).

    The factor 2 makes both reduce to 2m for constant m (theory §5.1; the talk's M_eff carries it).
    """
    if mean not in MEANS:
        raise ValueError(f"mean must be 'harmonic' or 'arithmetic', got {mean!r}")
    out = np.empty(len(i))
    # Block by block: block-sized temporaries are recycled, pair-list-sized ones cost fresh pages.
    for blk in pair_blocks(len(i)):
        mi = m[i[blk]]
        mj = m[j[blk]]
        if mean == "harmonic":
            np.divide(4.0 * mi * mj, mi + mj, out=out[blk])
        else:
            np.add(mi, mj, out=out[blk])
    return out


def pair_tensor_products(
    tensors: NDArray[np.float64], i: NDArray[np.integer], weights: NDArray[np.float64]
) -> NDArray[np.float64]:
    """T_I w_IJ for each pair: tensors (N, m, d) (or one constant (m, d)), rows i (P,), weights
    (P, d) -> (P, m)."""
    t = np.asarray(tensors, dtype=np.float64)
    d = weights.shape[1]
    rows = t.shape[-2]
    out = np.empty((len(weights), rows))
    # Block by block and column by column: no (P, d, d) gather, and numpy's batched matmul of
    # small blocks is several times slower than these fused multiply-adds.
    for blk in pair_blocks(len(weights)):
        wb = weights[blk]
        tb = t if t.ndim == 2 else t[i[blk]]
        for a in range(rows):
            acc = tb[..., a, 0] * wb[:, 0]
            for b in range(1, d):
                acc += tb[..., a, b] * wb[:, b]
            out[blk, a] = acc
    return out
