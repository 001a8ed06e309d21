"""Ghost particles: every particle of another rank within a given reach of this rank's particles.

The reach (:func:`anisph.parallel.reach.scheme_reach`) is how far a row's entries depend on other
particles: 2h for the kernel sums, 4h for the two-step products, the stencil radius of mfdm.
Each rank's ghosts are the other ranks' particles inside the bounding box of its own particles
grown by the reach on every side (a box, so that a part of a lattice with its ghosts is again a
lattice); the boxes are exchanged with one ``allgather``, the particles with one ``Alltoallv``.
A :class:`Halo` remembers who sends what, so that values on the owned particles (a pressure)
reach the ghosts again with one exchange.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .exchange import exchange


@dataclass(frozen=True, eq=False)
class Halo:
    """Who sends which owned particles to whom.

    Attributes
    ----------
    send : positions of the owned particles sent, grouped by destination rank
    send_counts, recv_counts : (size,) how many go to / come from each rank
    width : (d,) the reach the ghosts cover along each axis
    """

    send: NDArray[np.int64]
    send_counts: NDArray[np.int64]
    recv_counts: NDArray[np.int64]
    width: NDArray[np.float64]

    @property
    def n_ghosts(self) -> int:
        return int(self.recv_counts.sum())

    def ghosts(self, comm: Any, arrays: Mapping[str, NDArray[Any]]) -> dict[str, NDArray[Any]]:
        """The ghosts' rows of per-owned-particle ``arrays``, in the order of the halo."""
        received, _ = exchange(comm, arrays, self.send, self.send_counts)
        return received


def build(comm: Any, points: NDArray[np.float64], width: NDArray[np.float64]) -> Halo:
    """The halo of this rank's particles ``points`` (n, d): the particles of every other rank in
    their bounding box grown by ``width`` (d,) on each side."""
    size, rank = comm.Get_size(), comm.Get_rank()
    n, d = points.shape
    width = np.broadcast_to(np.asarray(width, dtype=np.float64), (d,)).copy()
    if n:
        box = np.stack([points.min(axis=0) - width, points.max(axis=0) + width])
    else:
        box = np.stack([np.full(d, np.inf), np.full(d, -np.inf)])
    boxes = comm.allgather(box)
    parts, counts = [], np.zeros(size, dtype=np.int64)
    for other, (low, high) in enumerate(boxes):
        if other == rank or not n:
            continue
        inside = np.flatnonzero(((points >= low) & (points <= high)).all(axis=1))
        parts.append(inside)
        counts[other] = len(inside)
    send = np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)
    recv = np.asarray(comm.alltoall([int(c) for c in counts]), dtype=np.int64)
    return Halo(send=send.astype(np.int64), send_counts=counts, recv_counts=recv, width=width)
