"""Corner-point grids (Eclipse decks): the records, the geometry, the transmissibilities, the wells.

:mod:`~anisph.io.cornerpoint.grid`
    :class:`CornerPointGrid`, :class:`Connections`, :class:`Well` and the grid's cloud
:mod:`~anisph.io.cornerpoint.geometry`
    hexahedra from pillars and depths: corners, exact centroids and volumes, the cells' axes
:mod:`~anisph.io.cornerpoint.faces`
    the connections: neighbour faces and the non-matching faces across faults
:mod:`~anisph.io.cornerpoint.transmissibility`
    Eclipse's two-point transmissibilities of the connections
:mod:`~anisph.io.cornerpoint.wells`
    Peaceman's well indices of a well's connections
"""

from .grid import DARCY, Connections, CornerPointGrid, Well

__all__ = ["DARCY", "Connections", "CornerPointGrid", "Well"]
