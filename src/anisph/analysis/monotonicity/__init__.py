"""Monotonicity of assembled systems: M-matrix certificate, Bouchon margin, discrete maximum
principle.

Theory §8. A is a *Z-matrix* when every off-diagonal is <= 0, a *nonsingular M-matrix* when it is a
Z-matrix with A^{-1} >= 0, and *monotone* when A^{-1} >= 0 (no sign condition on the entries).
One module per job:

- :mod:`~anisph.analysis.monotonicity.mmatrix`: ``certificate`` reports the sign pattern, diagonal
  dominance and, for weakly diagonally dominant Z-matrices, decides the M-matrix property exactly
  by the weakly-chained-diagonal-dominance test (Azimzadeh, Math. Comp. 88, 2019), in time linear
  in nnz(A).
- :mod:`~anisph.analysis.monotonicity.bouchon`: ``split``, ``scheme_split`` and
  ``bouchon_margin`` evaluate Bouchon's (2006) sufficient condition ||A_pert||_inf < C m(A_core)
  for a core M-matrix plus a perturbation.
- :mod:`~anisph.analysis.monotonicity.maximum_principle`: ``dmp`` checks a discrete solution
  against the bounds of its Dirichlet data.
- :mod:`~anisph.analysis.monotonicity.analyse`: ``analyse_case`` does all three for a
  maximum-principle case on a lattice (what ``anisph monotonicity`` reports).
- :mod:`~anisph.analysis.monotonicity.matrices`: the canonical CSR copy they share, and
  ``identity_rows``.

Their public names are importable from this package (``anisph.monotonicity.certificate``). The
maximum-principle problems themselves are cases (``fvca5-3``, ``wells``: :mod:`anisph.cases`); the
anisotropy sweep is :mod:`anisph.analysis.sweep`.
"""

from __future__ import annotations

from .analyse import DEFAULT_CASE, DEFAULT_N, MIN_N, CaseAnalysis, analyse_case, case_cloud
from .bouchon import (
    EXACT_DIAMETER_MAX,
    SPLIT_SCHEMES,
    SchemeSplit,
    bouchon_margin,
    graph_diameter,
    scheme_split,
    split,
)
from .matrices import identity_rows
from .maximum_principle import DMP_TOL, DMPReport, dmp
from .mmatrix import (
    DENSE_CHECK_MAX,
    DOMINANCE_RTOL,
    INVERSE_RTOL,
    MonotonicityReport,
    certificate,
)

__all__ = [
    "DEFAULT_CASE",
    "DEFAULT_N",
    "DENSE_CHECK_MAX",
    "DMP_TOL",
    "DOMINANCE_RTOL",
    "EXACT_DIAMETER_MAX",
    "INVERSE_RTOL",
    "MIN_N",
    "SPLIT_SCHEMES",
    "CaseAnalysis",
    "DMPReport",
    "MonotonicityReport",
    "SchemeSplit",
    "analyse_case",
    "bouchon_margin",
    "case_cloud",
    "certificate",
    "dmp",
    "graph_diameter",
    "identity_rows",
    "scheme_split",
    "split",
]
