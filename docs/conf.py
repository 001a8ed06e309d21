"""Sphinx configuration of the anisph documentation (built by .ci/run with warnings as errors)."""

from __future__ import annotations

import importlib
import inspect
import re
import sys
import typing
from importlib.metadata import version as _version
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))  # gallery_figures, the examples' image scraper

project = "anisph"
author = "anisph developers"
copyright = "2026, anisph developers"
release = _version("anisph")
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.doctest",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "numpydoc",
    "sphinx_gallery.gen_gallery",
]

root_doc = "index"
nitpicky = True  # every cross-reference must resolve: a stale role fails the build
# Without intersphinx (the build runs offline) the types of other libraries in signatures and
# numpydoc's type vocabulary have no target; anisph's own names must all resolve.
nitpick_ignore_regex = [
    (
        "py:(class|obj|data|mod)",
        r"(numpy|scipy|matplotlib|collections|typing|os|pathlib|argparse|contextlib|ast|abc|"
        r"types|io|tomllib|mpi4py|petsc4py)(\..+)?",
    ),
    ("py:(class|obj)", r"(np|sp|npt)\..+"),  # the aliases the annotations import them as
    ("py:(class|obj)", r"NDArray|ArrayLike|optional|default.*|array_like|callable|.*\(.*\)"),
    ("py:(class|obj)", r"(int|float|str|bool|bytes|tuple|list|dict|set|type|object)(\[.*)?"),
    # A type alias in a signature autodoc renders unevaluated (tpfa's return names a class of a
    # module that imports two_point: a TYPE_CHECKING import).
    ("py:class", r"DirichletValue"),
]
exclude_patterns = ["_build", "examples/README.txt", "sg_execution_times.rst"]
html_theme = "alabaster"
html_theme_options = {
    "description": "Meshless discretisation of -div(M grad p)",
    "page_width": "1100px",
}
html_static_path: list[str] = []

autodoc_member_order = "bysource"
autodoc_default_options = {"members": True, "show-inheritance": True}
numpydoc_show_class_members = False
numpydoc_xref_param_type = False


sphinx_gallery_conf = {
    "examples_dirs": "examples",
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/plot_",
    "image_scrapers": ("gallery_figures.scrape",),
    "download_all_examples": False,
    "remove_config_comments": True,
    "abort_on_example_error": True,
    "only_warn_on_example_error": False,
    "reset_modules": (),
    # The timing page would be rewritten by every build, leaving the checkout dirty.
    "write_computation_times": False,
}

# Docstrings are plain text with ASCII math: |x| is an absolute value, not an RST substitution.
# Escape | outside literal blocks and ``literals`` so that the text reads as written.
_LITERAL = re.compile(r"(``.*?``)")


def _escape_bars(lines: list[str]) -> None:
    literal_indent = None
    for k, line in enumerate(lines):
        indent = len(line) - len(line.lstrip())
        if literal_indent is not None:
            if line.strip() and indent <= literal_indent:
                literal_indent = None
            else:
                continue
        if line.rstrip().endswith("::"):
            literal_indent = indent
        parts = _LITERAL.split(line)
        lines[k] = "".join(
            part if part.startswith("``") else part.replace("|", "\\|") for part in parts
        )


# Docstrings cite the theory chapter as "theory §5.3" (or "§5.3"): make each citation a link.
_SECTION = re.compile(r"(?:[Tt]heory )?§(\d+(?:\.\d+)?)")
_LABELS = set(
    re.findall(r"^\.\. _theory-([\d.]+):", (Path(__file__).parent / "theory.rst").read_text(), re.M)
)


def _link_theory(lines: list[str], name: str) -> None:
    def link(match: re.Match) -> str:
        section = match.group(1)
        if section not in _LABELS:
            raise ValueError(
                f"{name}: the docstring cites theory §{section}, which docs/theory.rst does "
                "not have"
            )
        return f":ref:`theory §{section} <theory-{section}>`"

    for k, line in enumerate(lines):
        lines[k] = _SECTION.sub(link, line)


def _render(app, what, name, obj, options, lines):
    _escape_bars(lines)
    _link_theory(lines, name)


def _skip_foreign(app, what, name, obj, skip, options):
    """Members imported from other libraries (scipy's cKDTree, ...) are not anisph's to document,
    nor builtin methods an anisph class overrides without a docstring (FrozenOptions' refusals):
    the builtin's inherited docstring would describe what they do not do."""
    if inspect.isclass(obj) or inspect.isroutine(obj):
        module = getattr(obj, "__module__", None) or ""
        if not module.startswith("anisph"):
            return True
        if inspect.isroutine(obj) and obj.__doc__ is None and hasattr(dict, name):
            return True
    return None


_MISSING = object()


def _attribute(namespace: object, name: str) -> object:
    """``namespace.name`` as a reference may name it, or ``_MISSING``: a module's own object, a
    real submodule or one of its ``__all__`` (a re-export such as ``anisph.solve``; not an alias
    such as ``anisph.sph``); a class's attribute or annotated field (dataclass fields)."""
    if inspect.ismodule(namespace):
        value = vars(namespace).get(name, _MISSING)
        if inspect.ismodule(value):
            return value if value.__name__ == f"{namespace.__name__}.{name}" else _MISSING
        home = getattr(value, "__module__", None)
        if isinstance(home, str) and (inspect.isclass(value) or inspect.isroutine(value)):
            own = home == namespace.__name__ or name in getattr(namespace, "__all__", ())
            return value if own else _MISSING
        return value
    value = getattr(namespace, name, _MISSING)
    if value is _MISSING and inspect.isclass(namespace):
        # An instance attribute: a field, or an entry of the docstring's Attributes section.
        for klass in namespace.__mro__:
            entry = re.compile(rf"^\s*{re.escape(name)}\s*:", re.M)
            if name in inspect.get_annotations(klass) or entry.search(klass.__doc__ or ""):
                return None
    return value


def _path(obj: object) -> str | None:
    if inspect.ismodule(obj):
        return obj.__name__
    if inspect.isclass(obj) or inspect.isfunction(obj):
        return f"{obj.__module__}.{obj.__qualname__}"
    return None


def _locate(target: str, module: str | None, cls: str | None) -> tuple[str, object] | None:
    """The path and object of ``target`` as Python finds it, or None where it does not exist: a
    dotted ``anisph.`` path through modules, their own names and ``__all__`` (old module paths,
    aliases whose module has another ``__name__``, are not followed), or any name the docstring's
    class or module sees, imported or its own (``TensorField.coerce`` in a module that imports
    TensorField)."""
    parts = target.split(".")
    if parts[0] == "anisph":
        k = len(parts)
        while k > 1 and ".".join(parts[:k]) not in sys.modules:
            k -= 1
        obj = sys.modules[".".join(parts[:k])]
        if obj.__name__ != ".".join(parts[:k]):
            return None
        path, rest = obj.__name__, parts[k:]
    elif module in sys.modules:
        scopes = [(sys.modules[module], module)]
        if cls:
            owner = sys.modules[module]
            for name in cls.split("."):
                owner = getattr(owner, name, None)
            scopes.insert(0, (owner, f"{module}.{cls}"))
        found = [
            (
                _attribute(scope, parts[0])
                if inspect.isclass(scope)
                else getattr(scope, parts[0], _MISSING),
                where,
            )
            for scope, where in scopes
            if scope is not None
        ]
        found = [(value, where) for value, where in found if value is not _MISSING]
        if not found:
            return None
        obj, where = found[0]
        path, rest = _path(obj) or f"{where}.{parts[0]}", parts[1:]
    else:
        return None
    for name in rest:
        obj = _attribute(obj, name)
        if obj is _MISSING:
            return None
        path = _path(obj) or f"{path}.{name}"
    return path, obj


def _documented(path: str, obj: object, documented: dict) -> str | None:
    """Where the existing ``path`` is documented: itself; for data, the one documented module
    that holds the same object under that name (``anisph.SCHEMES``); else the documented class or
    module it belongs to (a dataclass field, a constant or private helper without an entry of
    its own)."""
    if path in documented:
        return path
    name = path.rsplit(".", 1)[-1]
    if _path(obj) is None:
        homes = [
            f"{key}.{name}"
            for key, mod in list(sys.modules.items())
            if key.startswith("anisph")
            and getattr(mod, "__name__", None) == key
            and vars(mod).get(name, _MISSING) is obj
            and f"{key}.{name}" in documented
        ]
        if len(homes) == 1:
            return homes[0]
    parent = path.rsplit(".", 1)[0]
    return parent if parent in documented else None


def _resolve(app, env, node, contnode):
    """Resolve a Python reference to an anisph name that exists to where it is documented (see
    :func:`_locate` and :func:`_documented`); a reference to a name that does not exist stays
    broken and fails the build."""
    if node.get("refdomain") != "py":
        return None
    importlib.import_module("anisph")
    domain = env.get_domain("py")
    target = node["reftarget"]
    found = _locate(target, node.get("py:module"), node.get("py:class"))
    if found is None and not target.startswith("anisph."):
        # A class the module imports for annotations only (TYPE_CHECKING): the one so named.
        first, _, rest = target.partition(".")
        named = [
            key
            for key, entry in domain.objects.items()
            if key.startswith("anisph.")
            and key.rsplit(".", 1)[-1] == first
            and entry.objtype in ("class", "exception")
        ]
        if len(named) == 1:
            found = _locate(f"{named[0]}.{rest}" if rest else named[0], None, None)
    if found is None:
        return None
    if isinstance(found[1], typing.TypeVar):
        return contnode  # a type variable of an annotation: nothing to link to
    path = _documented(*found, domain.objects)
    if path is None or path == target:
        return None
    return domain.resolve_xref(
        env, node["refdoc"], app.builder, node["reftype"], path, node, contnode
    )


def _public_bases(app, name, obj, options, bases):
    """Show a private base class (``_FVCA5Test1``, not documented) as its own bases."""
    k = 0
    while k < len(bases):
        base = bases[k]
        if getattr(base, "__name__", "").startswith("_") and inspect.isclass(base):
            bases[k : k + 1] = [b for b in base.__bases__ if b is not object]
        else:
            k += 1


def setup(app):
    app.connect("autodoc-process-docstring", _render)
    app.connect("autodoc-skip-member", _skip_foreign)
    app.connect("missing-reference", _resolve)
    app.connect("autodoc-process-bases", _public_bases)
