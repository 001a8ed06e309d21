"""The particles and what every scheme is built from: kernels, clouds, neighbour pairs, CSR
assembly, SPH sums.

:mod:`~anisph.core.kernels`
    cubic spline and Wendland C2, support 2h, parameterised by h only
:mod:`~anisph.core.cloud`
    the immutable :class:`ParticleCloud`; lattice, jitter, smooth map; Shepard and Voronoi volumes
:mod:`~anisph.core.domains`, :mod:`~anisph.core.fill`
    domains by their signed distance (box, polygon, closed surface, implicit) and the clouds
    that fill them
:mod:`~anisph.core.neighbours`
    the ordered pair list (r_IJ < 2h, or 2 h_IJ with variable supports) in CSR order
:mod:`~anisph.core.smoothing`
    one smoothing length for the cloud or one per particle from its local spacing
:mod:`~anisph.core.assembly`
    CSR matrices straight from the pair list; identity (Dirichlet) rows
:mod:`~anisph.core.tensors`
    :class:`TensorField` (SPD-validated), spherical/deviatoric split, pair means
:mod:`~anisph.core.sph`
    :class:`Geometry`: kernel sums, moments, corrected SPH and least-squares gradients
:mod:`~anisph.core.fits`
    least-squares polynomial fits of any degree on the pairs (the high-order scheme's rows)
:mod:`~anisph.core.compiled`
    the numba kernels of the hot paths (the numpy code beside each caller is the reference)
:mod:`~anisph.core.blocks`, :mod:`~anisph.core.progress`, :mod:`~anisph.core.exceptions`
    blocked pair loops, progress reporting, errors and warnings
"""
