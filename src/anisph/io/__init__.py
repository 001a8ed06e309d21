"""Files and figures: clouds and solutions in and out, FVCA5 meshes, case-file expressions, plots.

:mod:`~anisph.io.points`
    :func:`write` (VTU, CSV, NPZ) and :func:`read_cloud` (CSV, NPZ, VTU/VTP/VTK, FVCA5 meshes)
:mod:`~anisph.io.fvca5`
    the FVCA5 benchmark meshes (``.typ1``) as particle clouds
:mod:`~anisph.io.grids`
    Cartesian reservoir grids (:class:`CartesianGrid`) and their particle clouds
:mod:`~anisph.io.reservoir`
    :func:`~anisph.io.reservoir.read_grid`: SPE10's ``spe_perm.dat`` and Eclipse decks
:mod:`~anisph.io.eclipse`
    Eclipse decks: the keywords, their meaning, the grid built from them (and OPM's reader)
:mod:`~anisph.io.cornerpoint`
    corner-point grids (:class:`~anisph.io.cornerpoint.CornerPointGrid`): cells, connections,
    transmissibilities, wells
:mod:`~anisph.io.cells`
    a deck's results per cell (VTU hexahedra, CSV) and its wells' rates
:mod:`~anisph.io.expressions`
    the whitelisted expression language of case files
:mod:`~anisph.io.plotting`
    figures with matplotlib's Agg backend (solutions, violations, sweeps, convergence)

The names of :mod:`~anisph.io.points` are here too (``anisph.io.write``: the first release's
module).
"""

from .points import READ_FORMATS, WRITE_FORMATS, point_data, read_cloud, write

__all__ = ["READ_FORMATS", "WRITE_FORMATS", "point_data", "read_cloud", "write"]
