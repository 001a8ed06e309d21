"""The tree is the pipeline: every package imports only from the packages before it in the data
flow."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "anisph"
TESTS = ROOT / "tests"

LAYERS = ("core", "operators", "system", "io", "reference", "cases", "analysis", "parallel", "cli")
"""The data flow: a module of LAYERS[k] may import from LAYERS[0..k] only."""

FACADE = ("__init__", "__main__")
"""Top-level modules: the public API re-exports everything, the entry point runs the command
line."""


def _modules() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts)


def _name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(name: str, text: str, is_package: bool = False) -> list[tuple[int, str]]:
    """(line, absolute module) of every anisph import in the source ``text`` of module ``name``,
    function-level ones included."""
    package = name if is_package else name.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            # "from .. import cases" imports the module anisph.cases: judge the deeper name when it
            # is one.
            for alias in node.names:
                deeper = PACKAGE.parent / Path(*f"{target}.{alias.name}".split("."))
                is_module = deeper.with_suffix(".py").exists() or deeper.is_dir()
                out.append((node.lineno, f"{target}.{alias.name}" if is_module else target))
    return [
        (line, module) for line, module in out if module == "anisph" or module.startswith("anisph.")
    ]


def _layer(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in LAYERS else None


def _against_the_flow(name: str, imports: list[tuple[int, str]]) -> list[str]:
    own = _layer(name)
    if own is None:
        return []
    rank = LAYERS.index(own)
    wrong = []
    for line, target in imports:
        layer = _layer(target)
        if layer is None:
            if own != "cli":  # only the command line may use the facade (anisph/__init__)
                wrong.append(f"line {line}: {target}")
        elif LAYERS.index(layer) > rank:
            wrong.append(f"line {line}: {target} ({layer} comes after {own})")
    return wrong


def test_every_module_lives_in_a_layer():
    stray = [
        _name(p)
        for p in _modules()
        if _layer(_name(p)) is None
        and _name(p) != "anisph"
        and _name(p).split(".")[-1] not in FACADE
    ]
    assert stray == [], f"modules outside the layers {LAYERS}: {stray}"


@pytest.mark.parametrize("path", _modules(), ids=_name)
def test_imports_follow_the_flow(path):
    name = _name(path)
    wrong = _against_the_flow(
        name, _imports(name, path.read_text(encoding="utf-8"), path.name == "__init__.py")
    )
    assert wrong == [], f"{name} imports against the flow:\n" + "\n".join(wrong)


def test_the_check_finds_imports_against_the_flow():
    text = (
        "from ..system.driver import solve\nfrom . import kernels\nimport anisph\n\n"
        "def f():\n    from .. import cases\n"
    )
    imports = _imports("anisph.core.probe", text)
    assert [module for _, module in imports] == [
        "anisph.system.driver",
        "anisph.core.kernels",
        "anisph",
        "anisph.cases",
    ]
    wrong = _against_the_flow("anisph.core.probe", imports)
    assert [w.split(":")[0] for w in wrong] == ["line 1", "line 3", "line 6"]
    assert _against_the_flow("anisph.cli.probe", imports) == []


def test_tests_mirror_the_package():
    for layer in LAYERS:
        assert list((TESTS / layer).glob("test_*.py")), f"tests/{layer}/ has no tests"
