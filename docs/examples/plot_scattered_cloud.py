"""
A solve on a scattered cloud, written to VTU
============================================

Particles need no mesh: here the interior of the unit square is filled with uniformly random
points (the boundary keeps the particles of a lattice's faces, with their outward normals), and
the volumes are Shepard volumes V_I = 1 / sum_J W_IJ computed from the cloud itself. The problem is
the seed problem with the full tensor N; the solution goes to a VTU file that ParaView opens.
"""

# %%
# The cloud: lattice faces plus random interior points.
import tempfile
from pathlib import Path

import meshio
import numpy as np

import anisph
from anisph.io.plotting import plot_solution

edge = anisph.lattice((41, 41))
rng = np.random.default_rng(0)
inner = rng.uniform(0.01, 0.99, size=(39 * 39, 2))
points = np.vstack([edge.points[edge.boundary], inner])
boundary = np.arange(len(points)) < int(edge.boundary.sum())
normals = np.vstack([edge.normals[edge.boundary], np.zeros_like(inner)])
cloud = anisph.ParticleCloud(points, boundary=boundary, spacing=edge.spacing, normals=normals)
print(cloud)

# %%
# Solve with every default (scheme "auto": full-moment for this smooth tensor; eta = 2, the
# quadratic-exact gradient) and measure.
case = anisph.cases.get_case("seed", tensor="N")
solution = anisph.solve(case.problem(cloud))
print(solution)
print({key: f"{value:.2e}" for key, value in anisph.errors(solution).items()})

# %%
# Pressure, flux and the errors in one VTU file: point data named as in ParaView's lists.
folder = Path(tempfile.mkdtemp())
path = anisph.write(solution, folder / "scattered.vtu")
print(sorted(meshio.read(path).point_data))

# %%
# The pressure with flux arrows.
figure = plot_solution(solution, title="seed problem, tensor N, random interior points")
