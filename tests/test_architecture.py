"""The layering rules of docs/DEVELOPING.md, checked by parsing imports."""

from __future__ import annotations

import ast
import builtins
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


MAX_MODULE_LINES = 800


def test_no_module_above_800_lines():
    big = {str(p.relative_to(ROOT)): n for p in _library_files()
           if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES}
    assert big == {}


# Private modules a package may import by name: the optional C extensions (the stepping loop,
# the CSV number reader).
PRIVATE_MODULES_ALLOWED = {"armplan.sim._fastsim", "armplan.io._numtext"}


def _names_attribute(func: ast.expr) -> bool:
    """A call that takes (object, attribute name, ...): getattr, setattr, delattr, or a
    fixture's setattr/delattr (pytest's monkeypatch)."""
    if isinstance(func, ast.Name):
        return func.id in ("getattr", "setattr", "delattr", "hasattr")
    return isinstance(func, ast.Attribute) and func.attr in ("setattr", "delattr")


def _private_uses(path: Path) -> list[str]:
    """Private names (a leading underscore) of another armplan module that ``path`` uses:
    ``from armplan.x import _y``, and ``m._y`` on a module bound by ``import armplan.x as m``
    or ``from armplan import x as m``."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out, modules = [], {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("armplan"):
            for a in node.names:
                full = f"{node.module}.{a.name}"
                if a.name.startswith("_") and not a.name.startswith("__") \
                        and full not in PRIVATE_MODULES_ALLOWED:
                    out.append(f"{node.lineno}: {full}")
                else:
                    modules[a.asname or a.name] = full
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("armplan") and a.asname:
                    modules[a.asname] = a.name
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) \
                and node.value.id in modules and node.attr.startswith("_") \
                and not node.attr.startswith("__"):
            out.append(f"{node.lineno}: {modules[node.value.id]}.{node.attr}")
        # the same names given as strings: getattr(m, "_y"), setattr(m, "_y", v),
        # monkeypatch.setattr(m, "_y", v)
        if isinstance(node, ast.Call) and _names_attribute(node.func) and len(node.args) >= 2:
            m, name = node.args[0], node.args[1]
            if isinstance(m, ast.Name) and m.id in modules and isinstance(name, ast.Constant) \
                    and isinstance(name.value, str) and name.value.startswith("_") \
                    and not name.value.startswith("__"):
                out.append(f"{node.lineno}: {modules[m.id]}.{name.value}")
    return out


def test_no_module_uses_another_modules_private_names():
    """Neither the library, the command line (its benches included) nor the tests reach into
    another module's private names (a test may use its own module's private helpers)."""
    files = _library_files() + sorted((ROOT / "cli").glob("*.py")) \
        + sorted((ROOT / "tests").glob("*.py"))
    bad = {str(p.relative_to(ROOT)): u for p in files if (u := _private_uses(p))}
    assert bad == {}


def test_the_private_name_check_can_fail(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("from armplan.model.kinematics import _rz\nimport armplan.sim.loops as sim\n"
                 "sim._clip_ufunc()\nfrom armplan.sim import _fastsim\n"
                 "monkeypatch.setattr(sim, '_step', None)\ngetattr(sim, '_k')\n"
                 "monkeypatch.setattr(sim, 'step', None)\n")
    assert sorted(_private_uses(f)) == ["1: armplan.model.kinematics._rz",
                                        "3: armplan.sim.loops._clip_ufunc",
                                        "5: armplan.sim.loops._step",
                                        "6: armplan.sim.loops._k"]


def test_no_importlib_self_import():
    """The stages import each other with import statements (at the top, or inside a function
    for heavy optional packages), never through importlib.import_module with a fallback that
    hides a broken import; only a package's own __init__ may load its members lazily (and a
    third-party module may be loaded by name, as timing.lazy_pyplot does for pyplot)."""
    bad = []
    for p in _library_files():
        if p.name == "__init__.py":
            continue
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call) and getattr(node.func, "attr", None) == "import_module" \
                    and not (node.args and isinstance(node.args[0], (ast.Constant, ast.Name))
                             and not str(getattr(node.args[0], "value", "")).startswith("armplan")
                             and p.parent.name != "path"):
                bad.append(f"{p.relative_to(ROOT)}:{node.lineno}")
    assert bad == []


# Raised on purpose and caught where they are raised, or the interface of a dependency.
BUILTIN_RAISES_ALLOWED = {("timing/toppra_.py", "NotImplementedError")}  # toppra's Constraint


def test_library_raises_only_armplan_errors():
    """Every exception a library function raises on purpose derives from ArmplanError (an
    argument the function cannot take: ArgumentError, also a ValueError), and so does every
    exception class the library defines (module-private ones caught where they are raised
    aside)."""
    builtin = {n for n, v in vars(builtins).items()
               if isinstance(v, type) and issubclass(v, BaseException)}
    bad = []
    for path in _library_files():
        rel = str(path.relative_to(ROOT / "armplan"))
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.Raise) and node.exc is not None:
                f = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
                name = getattr(f, "id", None)
                if name in builtin and name != "AttributeError" \
                        and (rel, name) not in BUILTIN_RAISES_ALLOWED:  # __getattr__'s protocol
                    bad.append(f"{rel}:{node.lineno}: raise {name}")
            if isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
                bases = {getattr(b, "id", getattr(b, "attr", "")) for b in node.bases}
                if bases and bases <= builtin and rel != "errors.py":  # no armplan base
                    bad.append(f"{rel}:{node.lineno}: class {node.name}({', '.join(bases)})")
    assert bad == []
