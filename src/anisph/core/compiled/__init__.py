"""Compiled (numba) kernels of the hot paths; the numpy/scipy code beside each caller is the
reference.

Unless the environment variable ``ANISPH_NUMBA`` is ``0``
(:func:`~anisph.core.compiled.runtime.enabled`) these steps run here; otherwise the numpy/scipy
code next to each caller runs:

:mod:`~anisph.core.compiled.runtime`
    the switch, the threads of the kernels and how a kernel is compiled and called
:mod:`~anisph.core.compiled.pairs`
    the pair list: symmetrisation of the tree's pairs (:mod:`anisph.core.neighbours`), offsets and
    distances only on request, the index bandwidth
:mod:`~anisph.core.compiled.shapes`
    the built-in kernels' formulas (:mod:`anisph.core.kernels`), compiled, by code
:mod:`~anisph.core.compiled.shepard`
    Shepard volumes from the tree's pairs
:mod:`~anisph.core.compiled.geometry`
    the geometry of the built-in kernels, W and F evaluated pair by pair from the points: moments,
    least-squares normal matrices diagonalised per particle, both gradient weights and the
    spherical coefficients, so that neither offsets nor kernel values are stored
    (:meth:`anisph.core.sph.Geometry.fused_kernel`)
:mod:`~anisph.core.compiled.inverses`
    stacks of small inverses: symmetric (Jacobi) and 2 x 2 / 3 x 3 (adjugate)
:mod:`~anisph.core.compiled.gradients`
    gradient-shaped matrices (G, the flux operator) and the flux itself
:mod:`~anisph.core.compiled.two_step`
    the Lukyanov-Vuik two-step part applied (:class:`anisph.operators.two_step.TwoStepOperator`),
    its 2h part and assembled, without laying out G, D or H
:mod:`~anisph.core.compiled.filtered`
    the AMG filter (:func:`anisph.system.solvers.filtered_matrix`)

Both paths give the same pairs, weights and operators to rounding (tests/core/test_compiled.py,
tests/system/test_matrix_free.py).

The operators' time on these shared 2-core machines is mostly memory: a fresh page costs ~3-5 ns
per byte on first touch, so the kernels exist as much to avoid pair- and matrix-sized
temporaries as for their arithmetic.
"""

from __future__ import annotations

from .geometry import spherical_pairs
from .runtime import ENV, enabled, exclusive_threads, threads
from .two_step import two_step_apply, two_step_compact, two_step_product

__all__ = [
    "ENV",
    "enabled",
    "exclusive_threads",
    "threads",
    "spherical_pairs",
    "two_step_apply",
    "two_step_compact",
    "two_step_product",
]
