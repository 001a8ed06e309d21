"""The series mean of voronoi's transmissibilities (theory §12.1): k_IJ = 1 / int ds / k(s)
along each pair, integrated where the mobility is a function of position (a jump located by
bisection) and the harmonic mean of the two ends where it is given per particle.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ...core.tensors import TensorField
from .cells import CHUNK

JUMP = 0.1
"""An interval whose ends' directional mobilities differ by more than this fraction holds a jump:
it is split where the jump lies (bisection) instead of integrated by the trapezoid rule."""


BISECTIONS = 30
"""Bisection steps that locate a jump inside an interval (to 2^-30 of its length)."""


def series_mobility(
    mobility: TensorField,
    tensors: NDArray[np.float64],
    pts: NDArray[np.float64],
    a: NDArray[np.int64],
    b: NDArray[np.int64],
    metric: NDArray[np.float64],
    unit: NDArray[np.float64],
    samples: int,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """k_IJ = 1 / int_0^1 ds / k(s), k(s) = e^T M~(r_I + s r_IJ) e (module docstring), where the
    pair's jump lies (fraction s from I, NaN without one) and whether it has several.

    Per-particle data: the harmonic mean of the ends (no located jumps). A function: ``samples``
    intervals, each integrated by the trapezoid rule on 1 / k where k varies by less than JUMP
    between its ends, and where it jumps, split at the jump, located by bisection to
    2^-BISECTIONS of the interval (exact for piecewise-constant media).
    """
    # e^T S M S e = (S e)^T M (S e): M itself is evaluated, never M~.
    se = unit @ metric
    if not mobility.is_function:
        ka = np.einsum("pa,pab,pb->p", se, tensors[a], se)
        kb = np.einsum("pa,pab,pb->p", se, tensors[b], se)
        return 2.0 * ka * kb / (ka + kb), np.full(len(a), np.nan), np.zeros(len(a), dtype=bool)
    nodes = np.linspace(0.0, 1.0, samples + 1)
    out = np.empty(len(a))
    where = np.full(len(a), np.nan)
    several = np.zeros(len(a), dtype=bool)
    step = max(1, CHUNK // (samples + 1))
    for start in range(0, len(a), step):
        sl = slice(start, start + step)
        ra, gap, dirs = pts[a[sl]], pts[b[sl]] - pts[a[sl]], se[sl]

        def k_at(
            s: NDArray[np.float64],
            which: NDArray[np.int64],
            ra: NDArray[np.float64] = ra,
            gap: NDArray[np.float64] = gap,
            dirs: NDArray[np.float64] = dirs,
        ) -> NDArray[np.float64]:
            m = mobility.evaluate(ra[which] + s[:, None] * gap[which])
            return np.einsum("pa,pab,pb->p", dirs[which], m, dirs[which])

        count = len(ra)
        pair = np.repeat(np.arange(count), samples + 1)
        k = k_at(np.tile(nodes, count), pair).reshape(count, samples + 1)
        left, right = k[:, :-1], k[:, 1:]
        width = 1.0 / samples
        resistance = 0.5 * width * (1.0 / left + 1.0 / right)
        jump = np.abs(right - left) > JUMP * np.minimum(left, right)
        if jump.any():
            p_idx, q_idx = np.nonzero(jump)
            lo, hi = nodes[q_idx].copy(), nodes[q_idx + 1].copy()
            k_lo, k_hi = left[p_idx, q_idx], right[p_idx, q_idx]
            for _ in range(BISECTIONS):
                mid = 0.5 * (lo + hi)
                k_mid = k_at(mid, p_idx)
                toward_lo = np.abs(k_mid - k_lo) <= np.abs(k_mid - k_hi)
                lo = np.where(toward_lo, mid, lo)
                hi = np.where(toward_lo, hi, mid)
            cut = 0.5 * (lo + hi)
            resistance[p_idx, q_idx] = (cut - nodes[q_idx]) / k_lo + (nodes[q_idx + 1] - cut) / k_hi
            found = np.bincount(p_idx, minlength=count)
            where[start + p_idx] = cut
            several[sl] = found > 1
        out[sl] = 1.0 / resistance.sum(axis=1)
    return out, where, several
