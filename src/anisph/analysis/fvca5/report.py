"""The report's rows and their presentation: one :class:`Fvca5Row` per solve, the kept
pressures (:class:`Fvca5Field`) and :class:`Fvca5Report` with its JSON (``to_dict``) and
Markdown (``markdown``, a table per test; ``summary_markdown``, one table)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...system.options import eta_text
from .benchmark import BOUNDS

EXACT_COLUMNS = (
    "nunkw",
    "nnmat",
    "sumflux",
    "erl2",
    "ratiol2",
    "ocvl2",
    "ergrad",
    "ratiograd",
    "ocvgradl2",
    "erflx0",
    "erflx1",
    "erfly0",
    "erfly1",
    "umin",
    "umax",
)
BOUNDED_COLUMNS = (
    "nunkw",
    "nnmat",
    "sumflux",
    "umin",
    "umax",
    "violations",
    "flux0",
    "flux1",
    "fluy0",
    "fluy1",
    "ener1",
    "ener2",
    "eren",
)
COLUMNS: dict[str, tuple[str, ...]] = {
    "1.1": EXACT_COLUMNS,
    "1.2": EXACT_COLUMNS,
    "2": EXACT_COLUMNS,
    "3": BOUNDED_COLUMNS,
    "4": BOUNDED_COLUMNS,
    "5": EXACT_COLUMNS,
    "8": (
        "nunkw",
        "nnmat",
        "sumf",
        "sumflux",
        "umin",
        "umax",
        "violations",
        "ener1",
        "ener2",
        "eren",
    ),
    "9": (
        "nunkw",
        "nnmat",
        "sumflux",
        "umin",
        "umax",
        "violations",
        "flux_well0",
        "flux_well1",
        "ener1",
        "ener2",
        "eren",
    ),
}
"""The Markdown table's quantities of each test (the JSON rows have every measured one)."""

TITLES = {
    "1.1": "Test 1.1: mild anisotropy, u = 16 x(1-x) y(1-y)",
    "1.2": "Test 1.2: mild anisotropy, u = sin((1-x)(1-y)) + (1-x)^3 (1-y)^2",
    "2": "Test 2: numerical locking, K = diag(1, delta), pure Neumann",
    "3": "Test 3: oblique flow, K = R(40 deg) diag(1, 1e-3) R^T, 0 <= u <= 1",
    "4": "Test 4: vertical fault, 0 <= u <= 1",
    "5": "Test 5: heterogeneous rotating anisotropy (eigenvalues 1, 1e-3), u = sin(pi x) sin(pi y)",
    "8": "Test 8: perturbed parallelograms (affine image on the unit square), u >= 0",
    "9": "Test 9: anisotropy and wells, K = R(67.5 deg) diag(1, 1e-3) R^T, 0 <= u <= 1",
}
"""The title of each test's Markdown table."""


@dataclass
class Fvca5Row:
    """One solve: a test (and variant) on one cloud with one scheme, and what was measured.

    ``status`` is "ok" or the name of the exception the solve raised (``error`` its message);
    ``values`` holds the quantities of :mod:`~anisph.analysis.fvca5.quantities` (None where
    undefined).
    """

    test: str
    variant: str
    family: str
    cloud: str
    level: int
    scheme: str
    particles: int
    status: str = "ok"
    error: str | None = None
    warnings: list[str] = field(default_factory=list)
    seconds: float = 0.0
    values: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The row's fields and its values in one flat JSON-ready dict (non-finite as None)."""
        out = {k: v for k, v in dataclasses.asdict(self).items() if k != "values"}
        out.update({k: _finite(v) for k, v in self.values.items()})
        return out


@dataclass
class Fvca5Field:
    """The pressure of one solve, kept for plots: the finest cloud of a bounded test's family
    (``violations``: indices of the unknowns outside the bounds; ``umin``, ``umax``: over the
    unknowns)."""

    test: str
    variant: str
    family: str
    cloud: str
    scheme: str
    points: NDArray[np.float64]
    pressure: NDArray[np.float64]
    violations: NDArray[np.int64]
    lower: float
    upper: float | None
    umin: float
    umax: float


@dataclass
class Fvca5Report:
    """The benchmark report: one :class:`Fvca5Row` per solve, fitted orders per family, the
    skipped families, and the finest pressures of the bounded tests (``fields``, for plots)."""

    rows: list[Fvca5Row]
    rates: list[dict[str, Any]]
    skipped: list[dict[str, str]]
    settings: dict[str, Any]
    seconds: float
    fields: list[Fvca5Field] = field(default_factory=list, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict: ``benchmark``, ``settings``, ``rows``, ``rates``, ``skipped``,
        ``seconds`` (non-finite numbers as None)."""
        return {
            "benchmark": "FVCA5 (Herbin & Hubert 2008)",
            "settings": self.settings,
            "rows": [row.to_dict() for row in self.rows],
            "rates": [{k: _finite(v) for k, v in r.items()} for r in self.rates],
            "skipped": self.skipped,
            "seconds": self.seconds,
        }

    def markdown(self) -> str:
        """Every test's table (rows: family, cloud, scheme), the failed solves' messages below
        each."""
        parts = [
            "# FVCA5 benchmark",
            "",
            _settings_line(self.settings, self.seconds),
            "",
            "Definitions of the quantities: `anisph.analysis.fvca5.quantities`. A row whose "
            "status is not `ok` failed; its message is below the table.",
        ]
        for test in self.settings["tests"]:
            for variant in _variants(self.rows, test):
                parts += ["", self._test_table(test, variant)]
        return "\n".join(parts) + "\n"

    def summary_markdown(self) -> str:
        """One table: a row per test (variant) and family, a column per scheme; the cell is erl2 on
        the finest level with the family's fitted order (tests with an exact solution) or [umin,
        umax] on the finest level, a star marking violations of the bounds."""
        schemes = self.settings["schemes"]
        lines = [
            "| test | cloud | " + " | ".join(schemes) + " |",
            "|---|---|" + "---|" * len(schemes),
        ]
        failures: dict[str, int] = {}
        for test in self.settings["tests"]:
            for variant in _variants(self.rows, test):
                for family in self.settings["clouds"]:
                    rows = [
                        r
                        for r in self.rows
                        if r.test == test and r.variant == variant and r.family == family
                    ]
                    if not rows:
                        continue
                    finest = max(r.level for r in rows)
                    finest_cloud = next(r.cloud for r in rows if r.level == finest)
                    cells = []
                    for scheme in schemes:
                        row = next(
                            (r for r in rows if r.scheme == scheme and r.level == finest), None
                        )
                        cells.append(
                            self._summary_cell(test, variant, family, scheme, row, failures)
                        )
                    label = f"{test} {variant}".strip()
                    lines.append(
                        f"| {label} | {family} {finest_cloud} | " + " | ".join(cells) + " |"
                    )
        lines.append("")
        lines.append(
            "Exact solution: erl2 on the finest cloud (fitted order of erl2 over the family, h ~ "
            "nunkw^-1/2). Otherwise [umin, umax] on the finest cloud; * = outside the bounds "
            "(tests 3, 4, 9: [0, 1]; test 8: u >= 0)."
        )
        for kind, count in sorted(failures.items()):
            lines.append(f"{kind}: {count} solve(s) of these cells failed (messages in fvca5.md).")
        return "\n".join(lines) + "\n"

    def _summary_cell(
        self,
        test: str,
        variant: str,
        family: str,
        scheme: str,
        row: Fvca5Row | None,
        failures: dict[str, int],
    ) -> str:
        if row is None:
            return ""
        if row.status != "ok":
            failures[row.status] = failures.get(row.status, 0) + 1
            return row.status
        v = row.values
        if test in BOUNDS:
            star = "*" if v.get("violations") else ""
            return f"[{_fmt(v['umin'])}, {_fmt(v['umax'])}]{star}"
        rate = next(
            (
                r["l2"]
                for r in self.rates
                if (r["test"], r["variant"], r["family"], r["scheme"])
                == (test, variant, family, scheme)
            ),
            None,
        )
        order = "" if rate is None or not math.isfinite(rate) else f" ({rate:.2f})"
        return f"{_fmt(v['erl2'])}{order}"

    def _test_table(self, test: str, variant: str) -> str:
        columns = COLUMNS[test]
        title = TITLES[test] + (f", {variant}" if variant else "")
        lines = [
            f"## {title}",
            "",
            "| cloud | N | scheme | status | " + " | ".join(columns) + " |",
            "|---|---|---|---|" + "---|" * len(columns),
        ]
        notes = []
        for family in self.settings["clouds"]:
            rows = [
                r for r in self.rows if (r.test, r.variant, r.family) == (test, variant, family)
            ]
            rows.sort(key=lambda r: (self.settings["schemes"].index(r.scheme), r.level))
            for r in rows:
                status = r.status
                if r.status != "ok":
                    notes.append(f"{r.scheme}, {r.family} {r.cloud}: {r.status}: {r.error}")
                    status = f"{r.status} [{len(notes)}]"
                cells = [_fmt(r.values.get(c)) if r.status == "ok" else "" for c in columns]
                mark = "" if r.values.get("conservative", True) else " †"
                lines.append(
                    f"| {family} {r.cloud} | {r.particles} | {r.scheme}{mark} | {status} | "
                    + " | ".join(cells)
                    + " |"
                )
        lines.append("")
        lines.append(
            "† not conservative: its outflows Q_I at boundary particles are residuals of its own "
            "rows, not fluxes, so its side fluxes, sumflux and ener2 are no fluxes or energies "
            "(sumflux ~ -sumf)."
        )
        for s in self.skipped:
            if s["test"] == test:
                lines.append("")
                lines.append(f"Family {s['family']}: not run ({s['reason']}).")
        if notes:
            lines.append("")
            lines += [f"[{k}] {note}" for k, note in enumerate(notes, start=1)]
        return "\n".join(lines)


def _variants(rows: list[Fvca5Row], test: str) -> list[str]:
    return list(dict.fromkeys(r.variant for r in rows if r.test == test))


def _settings_line(settings: dict[str, Any], seconds: float) -> str:
    sizes = ", ".join(map(str, settings["sizes"]))
    return (
        f"Schemes {', '.join(settings['schemes'])}; eta {eta_text(settings['eta'])}, kernel "
        f"{settings['kernel']}, solver {settings['solver']} (tol {settings['tol']:g}); lattice "
        f"sizes n = {sizes} (jitter {settings['jitter']:g}, seed {settings['seed']}); "
        f"{seconds:.0f} s."
    )


def _finite(value: Any) -> Any:
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def _fmt(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, (bool, np.bool_)):
        return str(bool(value))
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    v = float(value)
    if not math.isfinite(v):
        return "-"
    if v == 0.0:
        return "0"
    if 1e-2 <= abs(v) < 1e4:
        return f"{v:.4g}"
    return f"{v:.2e}"
