"""A field given as an array or as a callable of the points (a problem's exact pressure or
flux), evaluated at the particles and checked."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray


def field_values(
    spec: ArrayLike | Callable[..., ArrayLike],
    points: NDArray[np.float64],
    shape: tuple[int, ...],
    name: str,
) -> NDArray[np.float64]:
    """``spec`` (an array, or a callable of the points (N, d)) as a finite float64 array of
    ``shape``.

    Raises
    ------
    ValueError
        Naming ``name``: another shape, or a value that is not finite.
    """
    v = np.asarray(spec(points) if callable(spec) else spec, dtype=np.float64)
    if v.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {v.shape}")
    if not np.isfinite(v).all():
        raise ValueError(f"{name} must be finite")
    return v
