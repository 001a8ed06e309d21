"""Hashing of integer arrays: the splitmix64 mixer (Steele, Lea and Flood 2014, in Vigna's
reference form), element-wise on uint64 arrays.

It turns keys that differ in a few bits (quantised offsets, indices) into well-spread 64-bit
words: the stencil cache of :mod:`anisph.operators.positive` hashes candidate rows with it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

GOLDEN_GAMMA = np.uint64(0x9E3779B97F4A7C15)
"""gamma = 2^64 / golden ratio, the increment of the splitmix64 generator's state."""
_MUL1 = np.uint64(0xBF58476D1CE4E5B9)
_MUL2 = np.uint64(0x94D049BB133111EB)


def splitmix64(z: NDArray[np.uint64]) -> NDArray[np.uint64]:
    """The splitmix64 output for the state ``z``, element-wise, in arithmetic modulo 2^64:

        x = z + gamma,   gamma = 0x9E3779B97F4A7C15 (2^64 over the golden ratio),
        x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9,
        x = (x ^ (x >> 27)) * 0x94D049BB133111EB,
        splitmix64(z) = x ^ (x >> 31).

    The k-th output (k = 1, 2, ...) of the splitmix64 generator seeded with s is
    splitmix64(s + (k - 1) gamma).

    Parameters
    ----------
    z : uint64 array (any shape), or a uint64 scalar

    Returns
    -------
    uint64 array of the shape of ``z``; ``z`` is not modified.
    """
    z = np.asarray(z)
    if z.dtype != np.uint64:
        raise TypeError(f"z must be a uint64 array, got dtype {z.dtype}")
    # Wrapping is the arithmetic of the mixer; numpy warns of it for scalars only.
    with np.errstate(over="ignore"):
        x = z + GOLDEN_GAMMA
        x ^= x >> np.uint64(30)
        x *= _MUL1
        x ^= x >> np.uint64(27)
        x *= _MUL2
        x ^= x >> np.uint64(31)
    return x
