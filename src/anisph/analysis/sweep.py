"""The anisotropy sweep: wrong-sign share and maximum-principle overshoot per scheme x anisotropy
ratio x angle.

Each cell solves a maximum-principle case (FVCA5 test 3 or the wells, :mod:`anisph.cases`) with
K = R(angle) diag(1, 1/ratio) R^T, certifies the system matrix
(:func:`anisph.analysis.monotonicity.certificate`) and checks the solution against the data's
bounds (:func:`anisph.analysis.monotonicity.dmp`).
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..cases import get_case
from ..cases.base import anisotropic_tensor
from ..core.cloud import lattice
from ..core.exceptions import AnisphWarning
from ..core.kernels import Kernel
from ..core.progress import Reporter, reporter
from ..core.tensors import TensorField
from ..operators import check_name
from ..system.driver import solve
from ..system.options import Discretisation, SolverOptions, merged, shared_geometries
from .monotonicity import DMP_TOL, certificate, dmp

SWEEP_SCHEMES: tuple[str, ...] = ("brookshaw", "schwaiger", "lukyanov-vuik", "full-moment", "mfdm")
"""Schemes of the default :func:`sweep`."""

SWEEP_RATIOS: tuple[float, ...] = (1.0, 10.0, 100.0, 1e3, 1e4)
"""Default anisotropy ratios lambda_1 / lambda_2 of :func:`sweep`."""

SWEEP_ANGLES: tuple[float, ...] = (0.0, 15.0, 22.5, 30.0, 45.0)
"""Default principal angles of :func:`sweep`, degrees."""

SWEEP_N = 32
"""Default lattice of :func:`sweep`: dx = 1 / SWEEP_N, (SWEEP_N + 1)^2 particles."""

SWEEP_CASES: tuple[str, ...] = ("fvca5-3", "wells")
"""Maximum-principle cases of :func:`sweep` (both take ``angle`` and ``eigenvalues``): FVCA5 test
3's Dirichlet data, or the two wells with no-flow faces."""

SWEEP_SCHEME_OPTIONS: dict[str, dict[str, Any]] = {"mfdm": {"max_radius": 8.0}}
"""Default scheme options of :func:`sweep`. MFDM: candidate radius capped at 8 dx (the width of
FVCA5 test 3's lattice stencil is 7.8 dx), so that the sweep stays cheap up to anisotropy 1e4,
where mfdm's own rule (:func:`anisph.operators.positive.default_max_radius`, growing like the square
root of the anisotropy) would search the whole cloud; rows without a positive consistent stencil
within the cap fall back to NNLS stencils, and the sweep counts them."""


def anisotropic_mobility(ratio: float, angle: float) -> TensorField:
    """K = R(angle) diag(1, 1/ratio) R(angle)^T = (1/ratio) I + (1 - 1/ratio) e e^T, e = (cos angle,
    sin angle).

    The second form is used because it is exactly the identity at ratio 1 for every angle (a product
    with R leaves rounding-level off-diagonals that flip entry signs of the corrected schemes), and
    exactly diagonal at angle 0.

    Parameters
    ----------
    ratio : float >= 1
        Anisotropy ratio lambda_1 / lambda_2 (lambda_1 = 1).
    angle : float
        Angle of the principal direction to the x axis, degrees.
    """
    ratio = float(ratio)
    if not (math.isfinite(ratio) and ratio >= 1.0):
        raise ValueError(f"ratio must be finite and >= 1, got {ratio}")
    return TensorField.constant(anisotropic_tensor(angle, (1.0, 1.0 / ratio)))


_SWEEP_FIELDS = (
    "wrong_sign_fraction",
    "wrong_sign_mass_relative",
    "is_m_matrix",
    "umin",
    "umax",
    "violations",
    "overshoot",
    "fallback",
    "third_moment_dropped",
    "seconds",
)


@dataclass(frozen=True, eq=False)
class SweepResult:
    """Monotonicity of each scheme x anisotropy ratio x angle on a DMP problem (FVCA5 test 3 or the
    wells).

    Every array has shape (len(schemes), len(ratios), len(angles)).

    Attributes
    ----------
    case : str
        "fvca5-3" or "wells" (:data:`SWEEP_CASES`).
    schemes, ratios, angles : tuples
        The axes (angles in degrees).
    n : int
        Lattice intervals per axis (dx = 1 / n, (n + 1)^2 particles).
    particles : int
    eta : float or None
        The schemes' h / dx, None where they differ (each scheme's own).
    kernel : str
    dmp_tol : float
        Tolerance of the violation count (:func:`dmp`).
    scheme_options : dict
        Options passed to each scheme.
    wrong_sign_fraction, wrong_sign_mass_relative : float arrays
        Of the system matrix A (:func:`certificate`).
    is_m_matrix : bool array
    umin, umax : float arrays
        Extremes of p over the checked particles (fvca5-3: the interior ones; wells: every particle
        outside the wells); the data lie in [0, 1].
    violations : int array
        Checked particles outside [0, 1] beyond ``dmp_tol``.
    overshoot : float array
        max(umax - 1, -umin, 0).
    fallback, third_moment_dropped : int arrays
        MFDM rows without a positive consistent stencil (NNLS, consistency relaxed) and rows
        without third moments (first order); 0 for the other schemes.
    seconds : float array
        Solve (assembly included) and certificate time of each cell.
    total_seconds : float
    """

    case: str
    schemes: tuple[str, ...]
    ratios: tuple[float, ...]
    angles: tuple[float, ...]
    n: int
    particles: int
    eta: float | None
    kernel: str
    dmp_tol: float
    scheme_options: dict[str, dict[str, Any]]
    wrong_sign_fraction: NDArray[np.float64]
    wrong_sign_mass_relative: NDArray[np.float64]
    is_m_matrix: NDArray[np.bool_]
    umin: NDArray[np.float64]
    umax: NDArray[np.float64]
    violations: NDArray[np.int64]
    overshoot: NDArray[np.float64]
    fallback: NDArray[np.int64]
    third_moment_dropped: NDArray[np.int64]
    seconds: NDArray[np.float64]
    total_seconds: float

    def scheme_index(self, scheme: str) -> int:
        """Position of ``scheme`` on the first axis (ValueError if it was not swept)."""
        if scheme not in self.schemes:
            raise ValueError(f"scheme {scheme!r} is not in this sweep ({', '.join(self.schemes)})")
        return self.schemes.index(scheme)

    def rows(self) -> list[dict[str, Any]]:
        """One JSON-ready dict per cell: scheme, ratio, angle and every per-cell field."""
        out = []
        for s, scheme in enumerate(self.schemes):
            for r, ratio in enumerate(self.ratios):
                for a, angle in enumerate(self.angles):
                    row: dict[str, Any] = {"scheme": scheme, "ratio": ratio, "angle": angle}
                    for name in _SWEEP_FIELDS:
                        row[name] = getattr(self, name)[s, r, a].item()
                    out.append(row)
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the settings and :meth:`rows` under ``"cells"``."""
        return {
            "case": self.case,
            "schemes": list(self.schemes),
            "ratios": list(self.ratios),
            "angles": list(self.angles),
            "n": self.n,
            "particles": self.particles,
            "eta": self.eta,
            "kernel": self.kernel,
            "dmp_tol": self.dmp_tol,
            "scheme_options": self.scheme_options,
            "total_seconds": self.total_seconds,
            "cells": self.rows(),
        }


def _axis(values: Any, name: str) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a sequence of numbers, got {values!r}") from None
    if not out:
        raise ValueError(f"{name} must not be empty")
    if len(set(out)) != len(out):
        raise ValueError(f"{name} has repeated values: {list(out)}")
    return out


def sweep(
    schemes: Any = SWEEP_SCHEMES,
    ratios: Any = SWEEP_RATIOS,
    angles: Any = SWEEP_ANGLES,
    n: int = SWEEP_N,
    eta: float | None = None,
    kernel: str | Kernel | None = None,
    progress: Callable[[str], Any] | Reporter | None = None,
    *,
    solver: str | None = None,
    scheme_options: dict[str, dict[str, Any]] | None = None,
    dmp_tol: float = DMP_TOL,
    case: str = "fvca5-3",
    gradient: str | None = None,
    discretisation: Discretisation | None = None,
    solver_options: SolverOptions | None = None,
) -> SweepResult:
    """Wrong-sign share of A and DMP overshoot max(umax - 1, -umin, 0) per scheme x ratio x angle, K
    = R diag(1, 1/ratio) R^T.

    The problem is a maximum-principle case of :mod:`anisph.cases` with K of
    :func:`anisotropic_mobility` instead of its own: FVCA5 test 3 (``case="fvca5-3"``: unit square,
    g = 0, its piecewise-linear Dirichlet data in [0, 1]) or the two wells in the no-flow square
    (``case="wells"``), on an (n + 1) x (n + 1) lattice; every particle that is not a Dirichlet
    particle is checked. One :class:`Geometry` serves every cell (one pair search). MFDM rows that
    fall back to NNLS stencils are counted in ``fallback`` (their AnisphWarning is not repeated per
    cell).

    Parameters
    ----------
    schemes : sequence of scheme names (default :data:`SWEEP_SCHEMES`)
    ratios : sequence of anisotropy ratios >= 1 (default :data:`SWEEP_RATIOS`)
    angles : sequence of angles in degrees (default :data:`SWEEP_ANGLES`)
    n : lattice intervals per axis, >= 4
    eta, kernel, gradient : smoothing length h / dx, kernel and the schemes' <grad p>
        (by default those of ``discretisation``, or of
        :class:`~anisph.system.options.Discretisation`)
    progress : a callable receiving one line per cell, or a Reporter (also a task over the cells)
    solver : linear solver of :func:`anisph.solve` (default "direct": exact up to rounding)
    scheme_options : {scheme: options}; replaces :data:`SWEEP_SCHEME_OPTIONS` where given
    dmp_tol : tolerance of the violation count (see :func:`anisph.analysis.monotonicity.dmp`)
    case : one of :data:`SWEEP_CASES`
    discretisation : the template of every cell's discretisation (its scheme and options are
        replaced by each swept scheme's)
    solver_options : how every cell is solved (default: direct)

    Returns
    -------
    SweepResult
    """
    if isinstance(schemes, str):
        schemes = (schemes,)
    names = tuple(schemes)
    if not names:
        raise ValueError("schemes must not be empty")
    for name in names:
        check_name(name)
    if len(set(names)) != len(names):
        raise ValueError(f"schemes has repeated names: {list(names)}")
    ratio_axis = _axis(ratios, "ratios")
    angle_axis = _axis(angles, "angles")
    for ratio in ratio_axis:
        if not (math.isfinite(ratio) and ratio >= 1.0):
            raise ValueError(f"ratios must be finite and >= 1, got {ratio}")
    for angle in angle_axis:
        if not math.isfinite(angle):
            raise ValueError(f"angles must be finite, got {angle}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 4:
        raise ValueError(f"n must be an integer >= 4, got {n!r}")
    options = {key: dict(value) for key, value in SWEEP_SCHEME_OPTIONS.items()}
    if scheme_options is not None:
        if not isinstance(scheme_options, dict):
            raise TypeError(
                f"scheme_options must be a dict {{scheme: options}}, got "
                f"{type(scheme_options).__name__}"
            )
        for key, value in scheme_options.items():
            check_name(key)
            options[key] = dict(value)
    if case not in SWEEP_CASES:
        raise ValueError(f"case {case!r} is unknown; choose one of {', '.join(SWEEP_CASES)}")
    template = merged(
        Discretisation, discretisation, "discretisation", eta=eta, kernel=kernel, gradient=gradient
    )
    solving = merged(
        SolverOptions,
        solver_options or SolverOptions(solver="direct"),
        "solver_options",
        solver=solver,
    )
    cells = [
        dataclasses.replace(template, scheme=scheme, options=options.get(scheme, {}))
        for scheme in names
    ]
    say = reporter(progress)

    t_start = time.perf_counter()
    cloud = lattice((int(n) + 1, int(n) + 1))
    geometries = shared_geometries(cloud, cells)
    shape = (len(names), len(ratio_axis), len(angle_axis))
    values: dict[str, NDArray[Any]] = {
        name: np.zeros(
            shape,
            dtype=bool
            if name == "is_m_matrix"
            else np.int64
            if name in ("violations", "fallback", "third_moment_dropped")
            else np.float64,
        )
        for name in _SWEEP_FIELDS
    }
    with say.task("sweep", total=values["seconds"].size, unit="cell") as task:
        for r, ratio in enumerate(ratio_axis):
            for a, angle in enumerate(angle_axis):
                problem = get_case(case, angle=angle, eigenvalues=(1.0, 1.0 / ratio)).problem(cloud)
                check_mask = ~problem.dirichlet_mask
                for s, scheme in enumerate(names):
                    t0 = time.perf_counter()
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore", AnisphWarning)
                        solution = solve(
                            problem,
                            geometry=geometries.get(cells[s].eta_in_effect),
                            discretisation=cells[s],
                            solver_options=solving,
                        )
                    cert = certificate(solution.matrix, worst=0)
                    check = dmp(solution, 0.0, 1.0, mask=check_mask, tol=dmp_tol)
                    mfdm_info = solution.info.get("mfdm", {})
                    cell = {
                        "wrong_sign_fraction": cert.wrong_sign_fraction,
                        "wrong_sign_mass_relative": cert.wrong_sign_mass_relative,
                        "is_m_matrix": cert.is_m_matrix,
                        "umin": check.umin,
                        "umax": check.umax,
                        "violations": check.count,
                        "overshoot": max(check.umax - 1.0, -check.umin, 0.0),
                        "fallback": len(mfdm_info.get("fallback", ())),
                        "third_moment_dropped": len(mfdm_info.get("third_moment_dropped", ())),
                        "seconds": time.perf_counter() - t0,
                    }
                    for name, value in cell.items():
                        values[name][s, r, a] = value
                    flag = f", mfdm fallback {cell['fallback']} row(s)" if cell["fallback"] else ""
                    say(
                        f"ratio {ratio:g}, angle {angle:g}, {scheme}: wrong-sign "
                        f"{cell['wrong_sign_fraction']:.3f}, "
                        f"u in [{check.umin:.4g}, {check.umax:.4g}], {check.count} "
                        f"violation(s){flag} "
                        f"({cell['seconds']:.2f} s)"
                    )
                    task.advance()
    for arr in values.values():
        arr.flags.writeable = False
    return SweepResult(
        case=case,
        schemes=names,
        ratios=ratio_axis,
        angles=angle_axis,
        n=int(n),
        particles=cloud.n,
        eta=next(iter(geometries)) if len(geometries) == 1 else None,
        kernel=template.kernel_name,
        dmp_tol=float(dmp_tol),
        scheme_options={key: value for key, value in options.items() if key in names},
        total_seconds=time.perf_counter() - t_start,
        **values,
    )
