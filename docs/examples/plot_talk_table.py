"""
The Lukyanov-Vuik convergence table
===================================

The seed problem p = sin(pi x) sin(pi y) on the unit square with Dirichlet data, tensors
D = diag(2, 1) and N = [[1.5, .5], [.5, 1.5]], on the uniform lattice and on clouds jittered by
0.1 dx (weak) and 0.3 dx (high), with the Lukyanov-Vuik scheme at eta = 2: the errors at levels
n = 20, 40, 80 ((n + 1)^2 particles, dx = 1/n) fitted as e = C h^alpha with h = dx. This is what
``anisph run`` computes; the rates of the Lukyanov-Vuik talk (A. Lukyanov and K. Vuik, "Meshless
Discretization of Generalized Laplace Operator For Anisotropic Heterogeneous Media", 2015) stand
beside anisph's.
"""

# %%
# The table: one convergence study per tensor and distribution, both tensors on the same clouds.
from anisph.analysis.convergence import talk_table
from anisph.io.plotting import plot_convergence

table = talk_table(levels=(20, 40, 80))
print(f"{'tensor':6} {'cloud':8} {'alpha_p':>8} {'talk':>6} {'alpha_u':>8} {'talk':>6}")
for row in table.rows:
    talk = row["talk"]
    print(
        f"{row['tensor']:6} {row['distribution']:8} {row['alpha_p']:8.3f} {talk['alpha_p']:6.3f} "
        f"{row['alpha_u']:8.3f} {talk['alpha_u']:6.3f}"
    )

# %%
# Errors against h for both tensors; the legend holds the fitted rates.
figure = plot_convergence(table)
