"""The problem file's JSON Schema and reference table as shipped text (``armplan schema``).

Generating them from the pydantic models (:mod:`armplan.problem.schema`,
:mod:`armplan.problem.reference`) builds every model first: ~0.3 s of CPU, most of what
``armplan schema`` took. The package carries both texts (``problem.schema.json``,
``reference.md``, written by :func:`write_cache`, i.e. ``python -m armplan.problem.cached``);
``tests/test_problem.py`` compares them with the live models, so they cannot go stale
unnoticed. They are used only while ``schema_cache.key`` matches :func:`cache_key` (a hash of
the sources the texts are generated from; another pydantic version that words the schema
differently is caught by that test, not here): after an edit of the
schema that was not followed by ``python -m armplan.problem.cached``, or where a file is
missing, the texts are generated (slower, never stale).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

HERE = Path(__file__).resolve().parent
SCHEMA_FILE = HERE / "problem.schema.json"
REFERENCE_FILE = HERE / "reference.md"
KEY_FILE = HERE / "schema_cache.key"
SOURCES = (HERE / "schema.py", HERE / "reference.py", HERE.parent / "sim" / "bounds.py")
"""What the texts are generated from (schema.py imports its bounds from sim/bounds.py)."""


def cache_key() -> str:
    """sha256 of the SOURCES' bytes."""
    h = hashlib.sha256()
    for p in SOURCES:
        h.update(p.read_bytes())
    return h.hexdigest()


def live_schema_text() -> str:
    """The JSON Schema as ``armplan schema`` prints it, generated from the models."""
    from armplan.problem.schema import problem_json_schema  # heavy: pydantic's models

    return json.dumps(problem_json_schema(), indent=2) + "\n"


def live_reference_text() -> str:
    """The reference table as ``armplan schema --markdown`` prints it, from the models."""
    from armplan.problem.reference import reference_markdown  # heavy: pydantic's models

    return reference_markdown()


def _cached(path: Path, live) -> str:
    try:
        if KEY_FILE.read_text(encoding="utf-8").strip() == cache_key():
            return path.read_text(encoding="utf-8")
    except OSError:
        pass
    return live()


def schema_text() -> str:
    """The JSON Schema text (shipped; generated if the file is missing)."""
    return _cached(SCHEMA_FILE, live_schema_text)


def reference_text() -> str:
    """The Markdown reference table (shipped; generated if the file is missing)."""
    return _cached(REFERENCE_FILE, live_reference_text)


def write_cache() -> list[Path]:
    """Regenerate the shipped texts and their key from the models; returns their paths."""
    SCHEMA_FILE.write_text(live_schema_text(), encoding="utf-8")
    REFERENCE_FILE.write_text(live_reference_text(), encoding="utf-8")
    KEY_FILE.write_text(cache_key() + "\n", encoding="utf-8")
    return [SCHEMA_FILE, REFERENCE_FILE, KEY_FILE]


if __name__ == "__main__":
    import sys

    for p in write_cache():
        sys.stdout.write(f"wrote {p}\n")
