"""TOML case files: a cloud, a mobility, source and boundary data, scheme and solver options.

A case file (read with ``tomllib``; every key is checked, unknown keys are errors)::

    name = "seed problem, tensor N, jittered lattice"      # optional; also: description

    [case]                     # optional: a manufactured case of anisph.cases and its options
    name = "seed"              # (or case = "seed" at the top); it supplies the defaults of
    tensor = "N"               # [mobility], [source], [boundary] (its boundary data) and [exact]

    [cloud]                    # exactly one of generator / file / fvca5 / grid
    generator = "jitter"       # "lattice" | "jitter" | "smooth_map"
    shape = [41, 41]           # particles per axis, faces included; lower, upper: the box
    amplitude = 0.1            # jitter / smooth_map; seed (jitter, default 0); ghost_layers
    # file = "points.csv"      # .csv .npz .vtu .vtp .vtk .typ1, relative to the case file
    # fvca5 = "mesh1_2"        # a shipped FVCA5 mesh; boundary_volumes = "split" | "shepard"
    # volumes = "shepard"      # recompute Shepard volumes with the [scheme]'s eta and kernel
    # grid = "perm.grdecl"     # a reservoir grid (anisph.read_grid: SPE10 spe_perm.dat[.gz] or
                               # an Eclipse deck), relative to the case file; its cloud has cell
                               # and face particles (CartesianGrid.cloud), the mobility defaults
                               # to its per-cell permeability (field "permeability"). Options:
    # shape = [60, 220, 85]; cell_size = [20.0, 10.0, 2.0]   (SPE layout files of other shapes)
    # select = { k = 50 }      # i / j / k: a cell number (axis dropped) or [first, last], 1-based
    # jitter = 0.2; seed = 0   # cell particles moved by U(-a, a) h inside their cells
    # faces = "all"            # "all" | "none" | ["x-", "x+", ...]: the sides with face particles

    [mobility]                 # one of: value | tensor | angle + eigenvalues
                               #   | rotation + eigenvalues | field
                               # (optional with a [cloud] grid: its permeability by default)
    tensor = [[1.5, 0.5], [0.5, 1.5]]          # entries: numbers or expressions
    # value = 1.0 | "1 + x" | { case = "seed", tensor = "N" }
    # field = "perm"           # a per-particle field of the cloud file: (N,), (N, d, d) or (N, d*d)
    # [[mobility.layers]]      # boxes lower <= r <= upper (closed, +-1e-9 dx), own mobility
    # lower = [0.0, 0.4]       # (value / tensor / angle + eigenvalues / rotation + eigenvalues);
    # upper = [1.0, 0.6]       # later boxes override earlier ones
    # value = 1e-3

    [source]
    value = "3*pi**2*sin(pi*x)*sin(pi*y) - pi**2*cos(pi*x)*cos(pi*y)"

    [boundary]                 # on the cloud's boundary particles
    dirichlet = "sin(pi*x)*sin(pi*y)"
    # neumann = 0.0            # outward flux -(M grad p).n; expressions may use nx, ny, nz
    # dirichlet_on = "x < 1e-9"; neumann_on = "x > 1 - 1e-9"   (conditions, among the
    #                                                           boundary particles)
    # dirichlet_sides = { "x-" = 1.0, "x+" = 0.0 }   # a grid's cloud: p on the face particles of
    #                          # those sides (x-, x+, y-, y+, z-, z+), every other face particle
    #                          # Neumann (neumann = ..., default 0: no flow); not combined with
    #                          # dirichlet, dirichlet_on, neumann_on

    [exact]                    # optional: errors in the summary and error fields in the output
    pressure = "sin(pi*x)*sin(pi*y)"
    flux = ["...", "..."]      # one expression per axis (u = -M grad p)

    [scheme]                   # name (a scheme of anisph.SCHEMES or "auto", the default),
                               # eta, kernel, gradient ("quadratic" | "sph"),
                               # flux ("quadratic" | "sph" | "pairs"), neumann_rows ("quadratic"
                               # | "sph" | "positive" | "conservative"), options = { ... }
    name = "lukyanov-vuik"

    [solver]                   # name ("auto" | "direct" | "amg"), tol, maxiter, krylov, neumann_tol
    tol = 1e-10

A data value is a number, an expression string (:mod:`anisph.io.expressions`: x, y, z, pi, e,
``+ - * / **``, sin cos tan exp log sqrt abs minimum maximum where) or a case reference
``{ case = "name", <options> }`` (source: its g; dirichlet and exact pressure: its p, or the
case's boundary data; neumann: its u.n; exact flux: its u; mobility value: its M). A table given
in the file replaces the [case]'s default for that table.

The modules, one per part of the format:

- :mod:`~anisph.cases.casefile.schema`: the keys each table allows and the typed reader whose
  messages name the file, table and key;
- :mod:`~anisph.cases.casefile.values`: data values (numbers, expressions, case references) and
  the [case] table;
- :mod:`~anisph.cases.casefile.options`: [scheme] and [solver];
- :mod:`~anisph.cases.casefile.clouds`: [cloud];
- :mod:`~anisph.cases.casefile.mobility`: [mobility];
- :mod:`~anisph.cases.casefile.boundary`: [boundary];
- :mod:`~anisph.cases.casefile.exact`: [exact];
- :mod:`~anisph.cases.casefile.loader`: :func:`load_case` and the :class:`CaseFile` it returns.

:mod:`anisph.parallel.casefile` reads the same files with the same readers, building the cloud
part by part.
"""

from __future__ import annotations

from .clouds import GENERATORS
from .loader import CaseFile, load_case
from .mobility import BOX_TOLERANCE

__all__ = ["BOX_TOLERANCE", "GENERATORS", "CaseFile", "load_case"]
