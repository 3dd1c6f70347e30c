"""Function-local imports in the library only where the import is heavy or optional, and each
says which: a comment naming the reason (heavy / optional / cycle / worker) on the import's
line, on the line above it, or above the contiguous group of imports it belongs to. Anything
else is imported at the top of the module (docs/DEVELOPING.md, "Imports")."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "armplan"
REASON = re.compile(r"#.*\b(heavy|optional|cycle|worker)\b", re.IGNORECASE)


def _local_imports(path: Path):
    src = path.read_text(encoding="utf-8")
    lines = src.splitlines()
    for fn in ast.walk(ast.parse(src)):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            for node in ast.walk(fn):
                if isinstance(node, (ast.Import, ast.ImportFrom)):
                    yield node.lineno, lines


def _covered(lineno: int, lines: list[str]) -> bool:
    i = lineno - 1
    end = lines[i]
    if REASON.search(end):
        return True
    j = i - 1
    while j >= 0:  # up through the contiguous imports (and their continuation lines)
        s = lines[j].strip()
        if REASON.search(s):
            return True
        if s.startswith(("import ", "from ")) or (s and not s.startswith("#") and
                                                   lines[j].startswith(" " * 8) and
                                                   s.endswith((",", ")"))):
            j -= 1
            continue
        return s.startswith("#") and bool(REASON.search(s))
    return False


def test_every_function_local_import_says_why():
    missing = [f"{p.relative_to(ROOT.parent)}:{n}: {lines[n - 1].strip()}"
               for p in sorted(ROOT.rglob("*.py")) for n, lines in _local_imports(p)
               if not _covered(n, lines)]
    assert not missing, ("function-local imports without a reason (heavy/optional/cycle/"
                         "worker) in a comment; import them at the top instead:\n"
                         + "\n".join(missing))
