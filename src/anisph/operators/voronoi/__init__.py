"""Two-point fluxes on the Voronoi cells of the cloud in the metric of M: conservative, monotone,
exact for series flow across jumps (theory §12).

In the frame y = S r, S = Mbar^(-1/2) (det S = 1) with Mbar the log-Euclidean mean of M over the
particles, -div(M grad p) = g reads -div_y(M~ grad_y p) = g with M~ = S M S. The Voronoi cells of
the particles in y, clipped to the domain's box, are an admissible finite-volume mesh: the face
between I and J (area A_IJ, from the Delaunay triangulation's dual; on a tensor-grid cloud the
boxes between the grid lines' mid-points, without triangulation) is orthogonal to y_J - y_I. The
flux through it is

    F_IJ = T_IJ (p_I - p_J),   T_IJ = A_IJ k_IJ / |y_J - y_I|,
    k_IJ = |y_J - y_I| / int_I^J ds / (e^T M~(s) e)      (series mean, e = unit y_J - y_I)

and the operator is (L p)_I = sum_J T_IJ (p_J - p_I) / V_I with V_I the volume of I's clipped cell
(:attr:`~anisph.operators.base.Assembly.volumes`, which :func:`anisph.solve` uses for the boundary
fluxes and the conservative Neumann rows). T_IJ = T_JI >= 0: antisymmetric fluxes (conservative to
round-off) and -L with Dirichlet rows an M-matrix for any medium. The series mean is the exact
transmissibility of flow across layers: integrated along the segment when the mobility is a function
of position (``samples`` intervals, a jump located by bisection), the harmonic mean 2 k_I k_J / (k_I
+ k_J) of the two particles' directional mobilities (a jump assumed midway) when it is given per
particle. Where a cell reaches the box face between boundary particles (in y the boundary particles
of a face are sparse along it at strong anisotropy), that patch of face carries a boundary point: on
a Dirichlet part of the face a two-point flux T (p_I - p_D(r_f)) to the foot r_f of the particle on
the face (along the face's normal in y), on a flux part the prescribed flux q A, q the face's
Neumann data fitted along it (``boundary=``, as :mod:`anisph.operators.mfdm`). The particle flux
(:attr:`~anisph.operators.base.Assembly.pair_flux`) is the least-squares fit of the face fluxes,
one-sided next to jumps.

Consistency: the cell faces are orthogonal to the pair in the frame where M~ = Mbar~ is isotropic,
so the scheme is exact for linear p, and second order in p, wherever M is a scalar multiple of Mbar
(constant tensors of any anisotropy, isotropic media of any contrast, layered media), and on lattice
clouds for tensors diagonal in the lattice axes (cell-centre clouds of reservoir grids: it is then
TPFA). Where the anisotropy of M varies in direction or ratio, the faces are not M-orthogonal and
the flux carries an O(1) error in the non-orthogonal part (the inconsistency of TPFA on
non-K-orthogonal grids); the diagnostic ``voronoi.anisotropy_defect`` measures it. A jump that cuts
a cell obliquely (a jittered cloud across layers) leaves the series transmissibilities first order;
where the mobility is a function of position, the jump fit (``jump_fit=True``,
:mod:`anisph.operators.jump_fit`, theory §12.5) changes the transmissibilities next to the located
jumps, keeping T_IJ = T_JI >= 0, so that the rows are exact for pressures linear on each side of a
planar jump.

Domains: the clipping mirrors the particles across the faces of the cloud's bounding box (as far
from each face as its cells reach: every particle at strong anisotropy), so the boundary particles
must lie on that box (ValueError otherwise), in 2D or 3D.

:mod:`~anisph.operators.voronoi.scheme`
    the options, the contract and the assembly
:mod:`~anisph.operators.voronoi.cells`
    the clipped Voronoi cells: Delaunay of the particles and their mirror images, or lattice boxes
:mod:`~anisph.operators.voronoi.series`
    the series means along the pairs, jumps located by bisection
:mod:`~anisph.operators.voronoi.patches`
    the cells' patches on the box faces and their conditions, boundary areas
:mod:`~anisph.operators.voronoi.fluxes`
    the particle flux fitted from the face fluxes
"""

from __future__ import annotations

from .cells import MIRROR_LAYERS, lattice_cells
from .scheme import DEFAULT_SAMPLES, REACH, SCHEME, Voronoi, VoronoiOptions

__all__ = [
    "DEFAULT_SAMPLES",
    "MIRROR_LAYERS",
    "REACH",
    "SCHEME",
    "Voronoi",
    "VoronoiOptions",
    "lattice_cells",
]
