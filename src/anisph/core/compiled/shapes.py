"""The built-in kernel shapes, compiled: W and F of a pair evaluated from the points.

The formulas are those of :mod:`anisph.core.kernels` (written once there, compiled here for
scalars); the pair kernels of :mod:`~anisph.core.compiled.shepard` and
:mod:`~anisph.core.compiled.geometry` evaluate them by code (:data:`KERNEL_CODES`), so that neither
offsets nor kernel values are stored.
"""

from __future__ import annotations

import numpy as np

from .. import kernels
from . import runtime

KERNEL_CODES = {"cubic": 0, "wendland": 1}
"""The kernels of :mod:`anisph.core.kernels` that the compiled pair kernels evaluate themselves (by
name)."""


def kernel_code(kernel: kernels.Kernel) -> int | None:
    """The code of ``kernel`` in :data:`KERNEL_CODES` where the compiled kernels can evaluate it,
    else None.

    None where the compiled kernels are off or the kernel is not one of :mod:`anisph.core.kernels`'
    own (a user subclass, even of the same name, runs on the numpy path).
    """
    code = KERNEL_CODES.get(kernel.name)
    if not runtime.enabled() or code is None or type(kernel) is not kernels.KERNELS[kernel.name]:
        return None
    return code


_cubic_value = runtime.jit_helper(kernels.cubic_value)
_cubic_dz_over_z = runtime.jit_helper(kernels.cubic_dz_over_z)
_wendland_value = runtime.jit_helper(kernels.wendland_value)
_wendland_dz_over_z = runtime.jit_helper(kernels.wendland_dz_over_z)


@runtime.jit_helper
def _shape(z, code, dim):  # pragma: no cover - compiled
    """(f(z), f'(z) / z) of the kernel ``code``: the formulas of anisph.core.kernels, compiled."""
    if code == 0:
        return _cubic_value(z), _cubic_dz_over_z(z)
    return _wendland_value(z, dim), _wendland_dz_over_z(z, dim)


@runtime.jit_helper
def _offset(pts, i, b, x):  # pragma: no cover - compiled
    r2 = 0.0
    for k in range(pts.shape[1]):
        x[k] = pts[b, k] - pts[i, k]
        r2 += x[k] * x[k]
    return np.sqrt(r2)


@runtime.jit_helper
def _pair_length(lengths, i, b, h, sw, sf, dim):  # pragma: no cover - compiled
    """(h_IJ, sw_IJ, sf_IJ): h, sw = sigma / h^d and sf = -sigma / h^(d + 2) themselves, or, with
    variable ``lengths``, at h_IJ = (h_I + h_J) / 2."""
    if lengths.shape[0] == 0:
        return h, sw, sf
    hp = 0.5 * (lengths[i] + lengths[b])
    ratio = h / hp
    scale = ratio**dim
    return hp, sw * scale, sf * scale * ratio * ratio


@runtime.jit_helper
def _monomials(x, h, phi, dim):  # pragma: no cover - compiled
    for a in range(dim):
        phi[a] = x[a] / h
    m = dim
    for a in range(dim):
        for b in range(a, dim):
            phi[m] = phi[a] * phi[b]
            m += 1
