"""The layering rules of docs/DEVELOPING.md, checked by parsing imports."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
    return out


def _library_files():
    return sorted((ROOT / "armplan").rglob("*.py"))


def test_library_never_imports_cli():
    bad = [str(p.relative_to(ROOT)) for p in _library_files()
           if any(m.split(".")[0] in ("armplan_cli", "cli") for m in _imports(p))]
    assert bad == []


def test_only_plots_imports_matplotlib():
    bad = [str(p.relative_to(ROOT)) for p in _library_files()
           if p.name != "plots.py" and any(m.startswith("matplotlib") for m in _imports(p))]
    assert bad == []


def test_only_yamlio_parses_yaml():
    bad = [str(p.relative_to(ROOT)) for p in _library_files()
           if p.name != "yamlio.py" and any(m.split(".")[0] in ("ruamel", "yaml")
                                            for m in _imports(p))]
    assert bad == []


def test_library_does_not_print():
    bad = []
    for p in _library_files():
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "print":
                bad.append(f"{p.relative_to(ROOT)}:{node.lineno}")
    assert bad == []


def test_every_subpackage_is_installed():
    """pyproject.toml lists the packages explicitly (the CLI lives in cli/ as armplan_cli): a new
    subpackage missing from that list would work in a checkout and vanish from a wheel."""
    import tomllib

    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "armplan").rglob("__init__.py")}
    assert found - listed == set()
