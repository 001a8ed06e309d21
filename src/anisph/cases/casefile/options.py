"""The [scheme] and [solver] tables: a :class:`~anisph.system.options.Discretisation` and
:class:`~anisph.system.options.SolverOptions`.

A key left out takes the dataclass's default; the values are checked here so that the message
names the table and key, then once more by the dataclasses themselves.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ...core.kernels import KERNELS
from ...core.sph import GRADIENTS
from ...operators import AUTO, SCHEMES
from ...operators.base import FLUXES, NEUMANN_ROWS
from ...system.options import Discretisation, SolverOptions
from ...system.solvers import KRYLOV, SOLVERS
from .schema import Reader, describe

SOLVE_KEYWORDS = (
    "scheme",
    "eta",
    "kernel",
    "solver",
    "tol",
    "maxiter",
    "flux",
    "gradient",
    "neumann_rows",
    "krylov",
    "geometry",
    "neumann_tol",
    "progress",
)
"""Keywords of :func:`anisph.solve` that are not scheme options: refused in [scheme.options]
(they belong in [scheme] or [solver])."""


def solve_options(
    r: Reader, scheme: Mapping[str, Any], solver: Mapping[str, Any]
) -> tuple[Discretisation, SolverOptions]:
    """The discretisation of the [scheme] table and the solver options of the [solver] table.

    [scheme] name is one of ``anisph.SCHEMES`` or "auto" (chosen when the problem is solved,
    :func:`anisph.operators.auto.choose`).
    """
    name = r.string(scheme, "name", "[scheme]")
    if name is not None and name != AUTO and name not in SCHEMES:
        raise r.error(
            "[scheme] name",
            f"scheme {name!r} is unknown; known schemes: {', '.join(SCHEMES)} (or {AUTO!r})",
        )
    eta = r.number(scheme, "eta", "[scheme]")
    if eta is not None and eta <= 0:
        raise r.error("[scheme] eta", f"must be positive, got {eta}")
    extra = scheme.get("options", {})
    if not isinstance(extra, dict):
        raise r.error(
            "[scheme] options",
            f"must be a table of scheme options, got {describe(extra)}",
            TypeError,
        )
    for key, value in extra.items():
        if key in SOLVE_KEYWORDS:
            raise r.error(
                "[scheme.options]",
                f"{key!r} is not a scheme option; set it in [scheme] or [solver]",
            )
        if isinstance(value, (dict, list)):
            raise r.error(
                f"[scheme.options] {key}",
                f"must be a number, string or boolean, got {describe(value)}",
                TypeError,
            )
    keywords = {
        "scheme": name,
        "eta": eta,
        "kernel": r.string(scheme, "kernel", "[scheme]", tuple(KERNELS)),
        "flux": r.string(scheme, "flux", "[scheme]", FLUXES),
        "gradient": r.string(scheme, "gradient", "[scheme]", GRADIENTS),
        "neumann_rows": r.string(scheme, "neumann_rows", "[scheme]", NEUMANN_ROWS),
    }
    try:
        disc = Discretisation(**{k: v for k, v in keywords.items() if v is not None}, options=extra)
    except ValueError as exc:
        raise r.error("[scheme.options]", str(exc)) from None
    tol = r.number(solver, "tol", "[solver]")
    if tol is not None and not (0 < tol < 1):
        raise r.error("[solver] tol", f"must lie in (0, 1), got {tol}")
    neumann_tol = r.number(solver, "neumann_tol", "[solver]")
    if neumann_tol is not None and neumann_tol <= 0:
        raise r.error("[solver] neumann_tol", f"must be positive, got {neumann_tol}")
    given = {
        "solver": r.string(solver, "name", "[solver]", SOLVERS),
        "tol": tol,
        "maxiter": r.integer(solver, "maxiter", "[solver]", minimum=1),
        "krylov": r.string(solver, "krylov", "[solver]", KRYLOV),
        "neumann_tol": neumann_tol,
    }
    return disc, SolverOptions(**{k: v for k, v in given.items() if v is not None})
