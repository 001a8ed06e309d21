"""The documentation's promises: every theory citation of a docstring resolves, the README points
to the docs."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
THEORY = ROOT / "docs" / "theory.rst"
SECTION = re.compile(r"§(\d+(?:\.\d+)?)")


def _labels() -> set[str]:
    return set(re.findall(r"^\.\. _theory-([\d.]+):", THEORY.read_text(encoding="utf-8"), re.M))


def test_the_theory_chapter_has_every_section_of_the_specification():
    # §1-10 are the specification's; §11 (reservoir grids), §12 (voronoi), §13 (field models),
    # §14 (ntpfa) and §15 (domains, clipped cells, variable smoothing) the package's own, and
    # §5.6 (the high-order scheme).
    assert _labels() == (
        {str(k) for k in range(1, 16)}
        | {f"5.{k}" for k in range(1, 7)}
        | {f"12.{k}" for k in range(1, 6)}
        | {f"14.{k}" for k in range(1, 4)}
        | {f"15.{k}" for k in range(1, 4)}
    )


def test_every_section_cited_in_the_package_exists():
    labels = _labels()
    missing = []
    for path in sorted((ROOT / "src" / "anisph").rglob("*.py")):
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            for section in SECTION.findall(line):
                if section not in labels:
                    missing.append(f"{path.relative_to(ROOT)}:{number}: §{section}")
    assert missing == []


def test_no_docstring_points_to_a_file_outside_the_repository():
    offenders = [
        str(p.relative_to(ROOT))
        for p in (ROOT / "src").rglob("*.py")
        if "METHOD" in p.read_text(encoding="utf-8")
    ]
    assert offenders == []


def test_the_readme_links_to_the_documentation():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "docs/" in readme and "sphinx-build" in readme
