"""Bouchon's (2006) sufficient condition for monotonicity: a core M-matrix plus a perturbation,
||A_pert||_inf < C m(A_core).

:func:`split` and :func:`scheme_split` give the core and the perturbation (for Lukyanov-Vuik and
Schwaiger, the normalised Brookshaw sum they share is the core); :func:`bouchon_margin` evaluates
the condition, with the diameter M of the core's graph from :func:`graph_diameter`.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.csgraph import connected_components, shortest_path

from ... import operators
from ...core.cloud import DEFAULT_ETA, ParticleCloud
from ...core.kernels import Kernel
from ...core.sph import Geometry
from ...core.tensors import TensorField
from .matrices import entries, identity_rows, offdiagonal, square_csr

EXACT_DIAMETER_MAX = 2500
"""Largest graph for which :func:`bouchon_margin` computes the diameter exactly (one BFS per node:
n BFS of O(nnz) each); larger graphs get double-sweep bounds."""

SPLIT_SCHEMES: tuple[str, ...] = ("lukyanov-vuik", "schwaiger")
"""Schemes :func:`scheme_split` knows: both have the normalised Brookshaw sum as their spherical
core."""


class SchemeSplit(NamedTuple):
    """A = A_core + A_pert for a scheme's system matrix."""

    matrix: sp.csr_matrix
    core: sp.csr_matrix
    perturbation: sp.csr_matrix


def split(A: Any, A_core: Any) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """Core/perturbation split: A_pert = A - A_core, returned as (A_core, A_pert) in CSR.

    A_pert is the entrywise floating-point difference, so A_core + A_pert reproduces A to one
    rounding per entry (exactly where a_ij and core_ij are within a factor 2, Sterbenz).
    """
    a = square_csr(A, "A")
    core = square_csr(A_core, "A_core")
    if core.shape != a.shape:
        raise ValueError(f"A_core must have the shape of A {a.shape}, got {core.shape}")
    pert = sp.csr_matrix(a - core)
    pert.eliminate_zeros()
    return core, pert


def scheme_split(
    scheme: str,
    cloud: ParticleCloud | Geometry,
    mobility: Any,
    eta: float = DEFAULT_ETA,
    kernel: str | Kernel = "cubic",
    boundary_rows: bool = True,
    **options: Any,
) -> SchemeSplit:
    """A = -L_scheme split into A_core = -kappa_I sum_J V_J c_IJ F_IJ (p_J - p_I) (an M-matrix) and
    A_pert.

    The core is the *normalised* spherical Brookshaw sum, i.e. Schwaiger with
    ``normalised_only=True`` and the scheme's own pair mean c_IJ (harmonic by default) of m = tr M /
    d: exactly the pair-sum part that Lukyanov-Vuik and Schwaiger share, so A_pert holds only what
    breaks the sign pattern — the first-moment term -2 m_I kappa_I N_I . <grad p>_I and, for
    Lukyanov-Vuik, the deviatoric two-step part D blockdiag(M^D) G. (Plain Brookshaw without kappa_I
    = d / tr Gamma_I would also be an M-matrix, but would leave (kappa_I - 1) x Brookshaw, a
    sign-definite part, in A_pert.)

    Parameters
    ----------
    scheme : "lukyanov-vuik" or "schwaiger"
    cloud : ParticleCloud or a ready Geometry (then ``eta`` and ``kernel`` are taken from it)
    mobility : anything :meth:`~anisph.core.tensors.TensorField.coerce` accepts
    eta : h / dx (the support radius is 2h)
    kernel : "cubic", "wendland" or a Kernel
    boundary_rows : bool
        Replace the rows of boundary particles by identity rows (Dirichlet) in A and A_core, so that
        A_core is a nonsingular M-matrix on a connected cloud; False keeps the raw operator rows.
    **options : passed to the scheme (``mean``, ``normalised_only``); ``mean`` also sets the
        core's mean.

    Returns
    -------
    SchemeSplit
        (matrix A, core A_core, perturbation A_pert = A - A_core), all CSR (N, N).
    """
    if scheme not in SPLIT_SCHEMES:
        raise ValueError(
            f"scheme {scheme!r} has no spherical Brookshaw core here; choose one of "
            f"{', '.join(SPLIT_SCHEMES)}"
        )
    geometry = cloud if isinstance(cloud, Geometry) else Geometry(cloud, eta, kernel)
    field = TensorField.coerce(mobility)
    mean = options.get("mean", "harmonic")
    L = operators.assemble(scheme, geometry, field, **options)
    L_core = operators.assemble("schwaiger", geometry, field, mean=mean, normalised_only=True)
    A = square_csr(-L, "A")
    A_core = square_csr(-L_core, "A_core")
    if boundary_rows:
        A = identity_rows(A, geometry.cloud.boundary)
        A_core = identity_rows(A_core, geometry.cloud.boundary)
    core, pert = split(A, A_core)
    return SchemeSplit(matrix=A, core=core, perturbation=pert)


def _undirected_pattern(
    rows: NDArray[np.int64], cols: NDArray[np.integer], n: int
) -> sp.csr_matrix:
    g = sp.csr_matrix((np.ones(len(rows), dtype=np.int8), (rows, cols)), shape=(n, n))
    return sp.csr_matrix(((g + g.T) > 0).astype(np.int8))


def _eccentricities(graph: sp.csr_matrix, sources: NDArray[np.int64]) -> NDArray[np.float64]:
    out = np.empty(len(sources))
    chunk = 256
    for s in range(0, len(sources), chunk):
        d = shortest_path(graph, directed=False, unweighted=True, indices=sources[s : s + chunk])
        out[s : s + chunk] = d.max(axis=1)
    return out


def graph_diameter(A: Any, *, exact_max: int = EXACT_DIAMETER_MAX) -> tuple[float, float]:
    """Bounds (lower, upper) on the diameter of the undirected graph of A's off-diagonal pattern.

    Exact (lower == upper) for n <= ``exact_max`` (one BFS per node). Larger graphs: a double sweep
    — BFS from node 0 to its farthest node u, BFS from u — gives lower = ecc(u) and upper = 2
    min(ecc(0), ecc(u)). A disconnected graph has diameter inf.
    """
    csr = square_csr(A, "A")
    n = csr.shape[0]
    r_off, c_off, _ = offdiagonal(csr)
    graph = _undirected_pattern(r_off, c_off, n)
    if n == 1:
        return 0.0, 0.0
    ncomp, _ = connected_components(graph, directed=False)
    if ncomp > 1:
        return math.inf, math.inf
    if n <= exact_max:
        diam = float(_eccentricities(graph, np.arange(n, dtype=np.int64)).max())
        return diam, diam
    d0 = shortest_path(graph, directed=False, unweighted=True, indices=[0])[0]
    u = int(np.argmax(d0))
    du = shortest_path(graph, directed=False, unweighted=True, indices=[u])[0]
    lower = float(du.max())
    return lower, 2.0 * min(float(d0.max()), lower)


def bouchon_margin(
    A_core: Any, A_pert: Any, *, exact_max: int = EXACT_DIAMETER_MAX
) -> dict[str, Any]:
    """Bouchon's (2006) sufficient condition, our reading: margin = ||A_pert||_inf / (C m(A_core)),
    C = 1 / (eta^M M e).

    If A_core is an irreducibly diagonally dominant M-matrix and margin < 1, then A_core + A_pert is
    monotone, (A_core + A_pert)^{-1} >> 0. The talk's transcript is garbled on eta and M; **this
    reading is ours** (theory §8):

    - m(A_core) = min_i |a_ii|;
    - eta = max over nonzero off-diagonal a_ij of |a_ii| / |a_ij| (rows without off-diagonals
      skipped);
    - M = the diameter of A_core's graph, taken undirected (pattern of A_core + A_core^T) so that
      Dirichlet identity rows, which have no outgoing edge, do not make every distance infinite.

    C underflows for any realistic M, so it is computed in log space: log10 C = -(M log10 eta +
    log10 M + log10 e). For n > ``exact_max`` M is only bounded (double sweep, see
    :func:`graph_diameter`) and the margin is evaluated with the lower bound, so it is a lower bound
    of the margin: a reported margin >= 1 is conclusive. Note that identity Dirichlet rows make
    m(A_core) = 1 while interior diagonals are O(1/dx^2): the condition is evaluated as stated, not
    rescaled.

    Returns
    -------
    dict
        ``pert_norm_inf``, ``core_min_diagonal``, ``eta``, ``diameter`` (the M used),
        ``diameter_bounds``, ``diameter_exact``, ``log10_C``, ``C`` (0.0 on underflow),
        ``log10_margin``, ``margin`` (inf on overflow), ``satisfied`` (margin < 1),
        ``core_irreducible`` (Bouchon's hypothesis: the directed graph of A_core is strongly
        connected; False with Dirichlet identity rows).
    """
    core = square_csr(A_core, "A_core")
    pert = square_csr(A_pert, "A_pert")
    if pert.shape != core.shape:
        raise ValueError(f"A_pert must have the shape of A_core {core.shape}, got {pert.shape}")
    n = core.shape[0]
    pert_norm = float(np.bincount(entries(pert)[0], weights=np.abs(pert.data), minlength=n).max())
    diag = core.diagonal()
    if not (np.abs(diag) > 0).all():
        k = int(np.argmin(np.abs(diag) > 0))
        raise ValueError(
            f"A_core has a zero diagonal entry at row {k}: the condition needs m(A_core) > 0"
        )
    m_core = float(np.abs(diag).min())
    r_off, c_off, v_off = offdiagonal(core)
    if len(v_off) == 0:
        raise ValueError(
            "A_core has no off-diagonal entries: eta and the graph diameter M are undefined"
        )
    eta = float((np.abs(diag[r_off]) / np.abs(v_off)).max())
    lower, upper = graph_diameter(core, exact_max=exact_max)
    diam = lower
    ncomp, _ = connected_components(
        sp.csr_matrix((np.ones(len(r_off), dtype=np.int8), (r_off, c_off)), shape=(n, n)),
        directed=True,
        connection="strong",
    )
    if math.isinf(diam):
        log10_c = -math.inf
    else:
        log10_c = -(diam * math.log10(eta) + math.log10(diam) + math.log10(math.e))
    if pert_norm == 0.0:
        log10_margin = -math.inf
    elif math.isinf(log10_c):
        log10_margin = math.inf
    else:
        log10_margin = math.log10(pert_norm) - log10_c - math.log10(m_core)
    return {
        "pert_norm_inf": pert_norm,
        "core_min_diagonal": m_core,
        "eta": eta,
        "diameter": diam,
        "diameter_bounds": (lower, upper),
        "diameter_exact": lower == upper,
        "log10_C": log10_c,
        "C": 10.0**log10_c if log10_c > -330 else 0.0,
        "log10_margin": log10_margin,
        "margin": 10.0**log10_margin if log10_margin < 308 else math.inf,
        "satisfied": log10_margin < 0.0,
        "core_irreducible": ncomp == 1,
    }
