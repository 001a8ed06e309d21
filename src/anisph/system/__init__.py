"""From an operator to a solution: the problem, its boundary rows, the linear solve, the flux.

:mod:`~anisph.system.problem`
    :class:`Problem`: mobility, source, Dirichlet and Neumann data on a cloud
:mod:`~anisph.system.options`
    :class:`Discretisation` and :class:`SolverOptions`, what travels through every solve
:mod:`~anisph.system.neumann`
    Neumann flux rows (quadratic, SPH or positive stencils)
:mod:`~anisph.system.boundary`
    the system around an operator: assembled (:func:`~anisph.system.boundary.system`) or applied
    (:class:`~anisph.system.boundary.SystemOperator`)
:mod:`~anisph.system.solvers`
    SuperLU and AMG-preconditioned Krylov, the true residual checked
:mod:`~anisph.system.flux`
    u = -M grad p at every particle
:mod:`~anisph.system.fields`
    a known field (array or callable of the points) evaluated and checked
:mod:`~anisph.system.selection`
    the particles a boundary flux sums over (a name, a mask, indices, a callable)
:mod:`~anisph.system.solution`
    :class:`Solution`
:mod:`~anisph.system.driver`
    :func:`~anisph.system.driver.solve`, the one driver from a problem to a solution
"""
