"""The stencil cache: rows whose quantised scaled candidates and right-hand side coincide share
one LP (a lattice with a constant tensor has a few dozen distinct neighbourhoods).

Values are rounded to multiples of :data:`QUANTUM` (of dx for the offsets, of the right-hand side)
and hashed with :func:`anisph.core.hashing.splitmix64`; a row's key combines the order-independent
sum of its candidates' hashes (salted with their kind), their count and the hash of its
right-hand side. Keys are looked up exactly (a direct-address table, sorted search when crowded);
the stage solver (:mod:`~anisph.operators.positive.batches`) verifies every row that takes a
cached stencil.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ...core.hashing import splitmix64
from .candidates import _Candidates

QUANTUM = 1e-9
"""Quantisation of scaled offsets and right-hand sides for the stencil cache (units of dx and of
the right-hand side)."""

BLOCK = 1 << 22
"""Candidate pairs per block of the vectorised cache work (hashing, mapping): bounds its memory."""

_AXIS = np.array(
    [0x8CB92BA72F3D8DD7, 0xD6E8FEB86659FD93, 0xA0761D6478BD642F, 0xE7037ED1A0B428DB],
    dtype=np.uint64,
)


def _hash_rows(values: NDArray[np.float64], scale: float) -> NDArray[np.uint64]:
    """One uint64 per row of ``values`` (P, k), from the values rounded to multiples of
    ``scale``."""
    out = np.empty(len(values), dtype=np.uint64)
    axis = np.resize(_AXIS, values.shape[1])
    for a in range(0, len(values), BLOCK):
        q = np.rint(values[a : a + BLOCK] * (1.0 / scale)).astype(np.int64).view(np.uint64)
        q *= axis
        out[a : a + BLOCK] = splitmix64(q.sum(axis=1, dtype=np.uint64))
    return out


class _KeyTable:
    """Exact lookup of uint64 keys: a direct-address table on the low bits, sorted search if
    crowded."""

    def __init__(self, keys: NDArray[np.uint64]) -> None:
        self.keys = keys
        bits = max(8, int(np.ceil(np.log2(max(len(keys), 1)))) + 3)
        self.slots: NDArray[np.int64] | None = None
        while bits <= 22:
            mask = np.uint64((1 << bits) - 1)
            slot = (keys & mask).astype(np.int64)
            if len(np.unique(slot)) == len(keys):
                self.mask = mask
                self.slots = np.full(1 << bits, -1, dtype=np.int64)
                self.slots[slot] = np.arange(len(keys))
                break
            bits += 1
        if self.slots is None:
            self.order = np.argsort(keys)
            self.sorted = keys[self.order]

    def find(self, queries: NDArray[np.uint64]) -> NDArray[np.int64]:
        """Position of each query in ``keys``, -1 where absent."""
        if len(self.keys) == 0:
            return np.full(len(queries), -1, dtype=np.int64)
        if self.slots is not None:
            at = self.slots[(queries & self.mask).astype(np.int64)]
            ok = at >= 0
            ok[ok] = self.keys[at[ok]] == queries[ok]
            return np.where(ok, at, -1)
        pos = np.minimum(np.searchsorted(self.sorted, queries), len(self.sorted) - 1)
        return np.where(self.sorted[pos] == queries, self.order[pos], -1)


def _slot_hash(cands: _Candidates, dx: float) -> NDArray[np.uint64]:
    """One uint64 per candidate: its quantised scaled offset, salted with its kind."""
    h = _hash_rows(cands.x, dx * QUANTUM)
    if cands.kind is not None:
        h = h ^ splitmix64(cands.kind.astype(np.uint64) + np.uint64(7))
    return h
