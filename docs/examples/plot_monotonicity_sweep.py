"""
Monotonicity under anisotropy
=============================

FVCA5 test 3 has piecewise-linear Dirichlet data in [0, 1] and no source, so the exact solution
stays in [0, 1]; a scheme whose system matrix is an M-matrix keeps the discrete solution there too.
The sweep solves it with K = R(angle) diag(1, 1/ratio) R^T for every scheme, anisotropy ratio and
angle, certifies each system matrix and measures how far the solution leaves [0, 1].
"""

# %%
# A small sweep: three schemes, three ratios, two angles on a 17 x 17 lattice.
from anisph.analysis.sweep import sweep
from anisph.io.plotting import sweep_heatmap

result = sweep(
    ("brookshaw", "lukyanov-vuik", "full-moment"),
    ratios=(1.0, 100.0, 1e3),
    angles=(0.0, 30.0),
    n=16,
)
for s, scheme in enumerate(result.schemes):
    print(
        f"{scheme:14} M-matrix everywhere: {bool(result.is_m_matrix[s].all())}, "
        f"largest overshoot {result.overshoot[s].max():.2e}"
    )

# %%
# Brookshaw (monotone, inconsistent for full tensors) against the Lukyanov-Vuik scheme
# (consistent, with wrong-sign entries): the share of positive off-diagonals and the overshoot per
# ratio and angle.
brookshaw = sweep_heatmap(result, "brookshaw")
lukyanov_vuik = sweep_heatmap(result, "lukyanov-vuik")
