"""The discrete maximum principle: a solution checked against the bounds of its Dirichlet data."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ...core.cloud import ParticleCloud

DMP_TOL = 1e-8
"""Default tolerance of :func:`dmp`, relative to upper - lower: a value below lower - tol (upper -
lower) or above upper + tol (upper - lower) is a violation. 1e-8 is the order of the error that an
iterative solve stopped at a relative residual of 1e-8 to 1e-10 leaves; use tol=0 after a direct
solve to see every violation."""


@dataclass(frozen=True, eq=False)
class DMPReport:
    """Discrete maximum principle check of a solution against [lower, upper].

    Attributes
    ----------
    umin, umax : float
        Extremes over the checked particles.
    lower, upper, tol : float
        The bounds and the relative tolerance (violation: p < lower - tol (upper - lower) or
        p > upper + tol (upper - lower)).
    checked : int
        Number of particles checked.
    indices : (k,) int array
        Violating particles (indices into the full cloud), in increasing order.
    values : (k,) array
        Their values.
    positions : (k, d) array or None
        Their positions (None when no cloud was given).
    """

    umin: float
    umax: float
    lower: float
    upper: float
    tol: float
    checked: int
    indices: NDArray[np.int64]
    values: NDArray[np.float64]
    positions: NDArray[np.float64] | None

    @property
    def count(self) -> int:
        """Number of violating particles."""
        return len(self.indices)

    @property
    def ok(self) -> bool:
        """No violation."""
        return self.count == 0

    @property
    def undershoot(self) -> float:
        """max(lower - umin, 0)."""
        return max(self.lower - self.umin, 0.0)

    @property
    def overshoot(self) -> float:
        """max(umax - upper, 0)."""
        return max(self.umax - self.upper, 0.0)

    def summary(self) -> dict[str, Any]:
        """JSON-ready scalars."""
        return {
            "umin": self.umin,
            "umax": self.umax,
            "lower": self.lower,
            "upper": self.upper,
            "tol": self.tol,
            "checked": self.checked,
            "violations": self.count,
            "undershoot": self.undershoot,
            "overshoot": self.overshoot,
        }


def _pressure_and_cloud(obj: Any) -> tuple[NDArray[np.float64], ParticleCloud | None]:
    if hasattr(obj, "pressure") and hasattr(obj, "cloud"):
        return np.asarray(obj.pressure, dtype=np.float64), obj.cloud
    if isinstance(obj, tuple) and len(obj) == 2 and isinstance(obj[1], ParticleCloud):
        return np.asarray(obj[0], dtype=np.float64), obj[1]
    try:
        return np.asarray(obj, dtype=np.float64), None
    except (TypeError, ValueError):
        raise TypeError(
            "solution_or_pressure must be a Solution (.pressure, .cloud), a (pressure, cloud) pair "
            "or an array, "
            f"got {type(obj).__name__}"
        ) from None


def dmp(
    solution_or_pressure: Any,
    lower: float,
    upper: float,
    *,
    interior_only: bool = True,
    mask: ArrayLike | None = None,
    tol: float = DMP_TOL,
) -> DMPReport:
    """Discrete maximum principle: count particles with p_I < lower - tol (upper - lower) or p_I >
    upper + tol (upper - lower).

    Parameters
    ----------
    solution_or_pressure : Solution, (pressure, cloud) pair, or a plain (N,) array
        Anything with ``.pressure`` and ``.cloud``; a plain array needs ``interior_only=False`` or
        ``mask``.
    lower, upper : float
        Bounds of the Dirichlet data (lower <= upper).
    interior_only : bool
        Check only the cloud's interior particles (``cloud.interior``). Ignored when ``mask`` is
        given.
    mask : (N,) bool array, optional
        The particles to check (e.g. every non-Dirichlet particle of a problem with interior wells).
    tol : float >= 0
        Relative to upper - lower (absolute when upper == lower); see :data:`DMP_TOL`.

    Returns
    -------
    DMPReport
    """
    p, cloud = _pressure_and_cloud(solution_or_pressure)
    if p.ndim != 1:
        raise ValueError(f"pressure must be one value per particle (N,), got shape {p.shape}")
    if cloud is not None and p.shape != (cloud.n,):
        raise ValueError(f"pressure has {p.shape[0]} values for a cloud of {cloud.n} particles")
    if not np.isfinite(p).all():
        raise ValueError(
            f"pressure has non-finite values (first at particle {int(np.argmin(np.isfinite(p)))})"
        )
    lo, hi = float(lower), float(upper)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise ValueError(
            f"lower and upper must be finite with lower <= upper, got {lower}, {upper}"
        )
    tol = float(tol)
    if not (tol >= 0 and math.isfinite(tol)):
        raise ValueError(f"tol must be nonnegative and finite, got {tol}")

    if mask is not None:
        sel = np.asarray(mask)
        if sel.shape != p.shape or sel.dtype != bool:
            raise ValueError(
                f"mask must be a bool array of shape {p.shape}, got {sel.dtype} {sel.shape}"
            )
    elif interior_only:
        if cloud is None:
            raise ValueError(
                "interior_only needs a cloud: pass a Solution or a (pressure, cloud) pair, or "
                "a mask"
            )
        sel = cloud.interior
    else:
        sel = np.ones(p.shape, dtype=bool)
    checked = np.flatnonzero(sel)
    if checked.size == 0:
        raise ValueError("no particle selected to check (empty mask or no interior particle)")

    vals = p[checked]
    slack = tol * (hi - lo if hi > lo else 1.0)
    bad = (vals < lo - slack) | (vals > hi + slack)
    idx = checked[bad]
    idx.flags.writeable = False
    return DMPReport(
        umin=float(vals.min()),
        umax=float(vals.max()),
        lower=lo,
        upper=hi,
        tol=tol,
        checked=int(checked.size),
        indices=idx,
        values=p[idx],
        positions=None if cloud is None else cloud.points[idx],
    )
