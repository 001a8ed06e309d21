"""How far a row reaches: the width of the ghost layer each rank needs, in units of the spacing dx.

A rank builds the rows of its own particles with the serial code on its particles and ghosts;
a row is the serial one when every particle it depends on is there. Row I depends on

- the particles the scheme's row reaches (:meth:`anisph.operators.base.Scheme.reach`): within 2h
  (h = eta dx) for the kernel sums and gradients, 4h for the two-step products, the largest
  candidate radius for positive stencils, the points that decide a Voronoi cell (for ntpfa,
  whose face fluxes read both cells' cones, those of the neighbours' cells too);
- for positive Neumann rows, the largest candidate radius of positive stencils (at least
  :data:`anisph.system.neumann.POSITIVE_MAX_RADIUS`; by default the largest of
  :func:`anisph.operators.positive.default_max_radius` over the medium, which grows with its
  anisotropy);
- within 2h (h = 2 dx, the cubic kernel) of I for Shepard volumes computed on the ranks.

The halo is the largest of the reaches that apply.
"""

from __future__ import annotations

from ..core.kernels import Kernel, get_kernel
from ..operators import get_scheme
from ..operators.base import Reach
from ..operators.positive import DEFAULT_MAX_RADIUS
from ..system.neumann import POSITIVE_MAX_RADIUS
from ..system.options import Discretisation


def kernel_reach(eta: float, kernel: str | Kernel, dim: int) -> float:
    """2h / dx = support x eta: the radius of the pairs of a kernel at h = eta dx, in units of
    dx."""
    return float(get_kernel(kernel, dim).support) * float(eta)


def scheme_reach(
    disc: Discretisation,
    dim: int,
    neumann: bool,
    anisotropy: float = 1.0,
    positive_radius: float = DEFAULT_MAX_RADIUS,
) -> float:
    """The ghost layer (in dx) the rows of ``disc``'s scheme (resolved, not "auto") need, with its
    flux and, where the problem has Neumann particles (``neumann``), its Neumann rows;
    ``anisotropy``: cond(Mbar) of the medium; ``positive_radius``: the largest default candidate
    radius of positive stencils over the medium."""
    scheme = get_scheme(disc.scheme)
    pairs = kernel_reach(disc.eta_in_effect, disc.kernel, dim)
    options = disc.scheme_options
    reach = Reach(
        pairs=pairs, anisotropy=anisotropy, positive_radius=positive_radius, flux=disc.flux_method
    )
    width = max(scheme.reach(options, reach), pairs)
    if neumann and disc.rows == "positive":
        radius = scheme.candidate_radius(options)
        cap = positive_radius if radius is None else float(radius)
        width = max(width, POSITIVE_MAX_RADIUS, cap, pairs)
    return width
