"""A parsed-YAML cache for the bundled robot files, keyed by their content.

Parsing the bundled humanoid (8 kB of YAML, line numbers kept) with ruamel.yaml takes ~60 ms of
CPU, a quarter of a light command such as ``armplan robot show``. The parsed document and its
line map are plain JSON, so the first run stores them under the user's cache folder
(``$XDG_CACHE_HOME/armplan``, default ``~/.cache/armplan``) named by the SHA-256 of the text;
every later run reads that file instead (~1 ms). A changed text has another hash, so a stale
entry is never read; an entry that cannot be read or written is ignored (the text is parsed as
before), and one is written only if it reads back equal to the parse.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
from pathlib import Path
from typing import Any

from armplan.io.yamlio import LineMap, load_yaml_text

FORMAT = 1
"""Version of the entry layout (part of the key: a new layout never reads an old entry)."""


def cache_dir() -> Path:
    """The folder of the entries: ``$XDG_CACHE_HOME/armplan`` or ``~/.cache/armplan``."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "armplan"


def _key(text: str, source: str) -> str:
    h = hashlib.sha256(f"{FORMAT}\0{source}\0".encode() + text.encode("utf-8"))
    return h.hexdigest()[:32]


def load_yaml_cached(text: str, source: str) -> tuple[Any, LineMap]:
    """:func:`armplan.io.yamlio.load_yaml_text` of ``text`` (``source`` names it in errors),
    from the cache when an entry for exactly this text exists."""
    path = cache_dir() / f"yaml-{_key(text, source)}.json"
    try:
        entry = json.loads(path.read_text(encoding="utf-8"))
        return entry["doc"], LineMap(dict(entry["lines"]))
    except (OSError, ValueError, KeyError, TypeError):
        pass
    doc, lines = load_yaml_text(text, source)
    _store(path, doc, lines)
    return doc, lines


def _store(path: Path, doc: Any, lines: LineMap) -> None:
    """Write the entry atomically if it reads back equal (JSON keeps it exactly)."""
    try:
        data = json.dumps({"doc": doc, "lines": lines.lines})
        back = json.loads(data)
        if back["doc"] != doc or back["lines"] != lines.lines:
            return
        path.parent.mkdir(parents=True, exist_ok=True)
        import tempfile  # heavy for a light command (random, shutil: ~5 ms), and only here

        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".yaml-", suffix=".tmp")
    except (OSError, TypeError, ValueError):
        return
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(data)
        os.replace(tmp, path)
    except OSError:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
