"""Reference solvers the SPH results are judged against, on the inputs a reservoir engineer has.

:mod:`~anisph.reference.two_point`
    two-point flux finite volumes (TPFA) on Cartesian cell grids
    (:class:`anisph.io.grids.CartesianGrid`): the field's standard for K-orthogonal grids, its face
    fluxes, well rates and the effective permeability of a block
:mod:`~anisph.reference.cells`
    TPFA on the active cells of a corner-point grid
    (:class:`anisph.io.cornerpoint.grid.CornerPointGrid`) with Eclipse's transmissibilities, closed
    by its wells at fixed pressure or through Peaceman's well indices

Its names are here: ``anisph.reference.tpfa(grid, ...)`` (either kind of grid),
``anisph.reference.tpfa_cells(grid, ...)``, ``anisph.reference.effective_permeability(grid, axis)``,
``anisph.reference.TPFASolution``, ``anisph.reference.CellTPFASolution``.
"""

from .cells import CellTPFASolution, tpfa_cells
from .two_point import TPFASolution, effective_permeability, tpfa

__all__ = ["CellTPFASolution", "TPFASolution", "effective_permeability", "tpfa", "tpfa_cells"]
