"""Reading YAML with line numbers, so errors can point at ``file:line key.path``.

Only this module (and :mod:`armplan.problem.schema`, :mod:`armplan.model.robot` through it) knows YAML.
Documents are returned as plain ``dict``/``list``/scalars plus a :class:`LineMap` from key
paths to 1-based line numbers.
"""

from __future__ import annotations

import functools
import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from armplan.errors import InputError

MAX_BYTES = 131_072
"""Largest YAML document accepted (bytes, 128 KiB); larger ones are refused before parsing
(read at most this many bytes plus one, so ``/dev/zero`` or a FIFO cannot hold a command).
The round-trip parser reads about 30,000 nodes/s on this machine: 128 KiB of the densest YAML
(``[1,1,1,...]``) parses in about 4 s; a realistic problem file of that size holds some 2,500
waypoints."""

MAX_DEPTH = 50
"""Deepest nesting of mappings and sequences accepted (a problem file needs 5)."""

MAX_NODES = 100_000
"""Most nodes a document may hold once its aliases are expanded (refuses YAML whose aliases
expand exponentially, the "billion laughs"; a 2,500-waypoint file holds about 30,000)."""


@dataclass
class LineMap:
    """Key path (``"waypoints[2].position"``) -> 1-based line number."""

    lines: dict[str, int] = field(default_factory=dict)

    def line(self, path: str) -> int | None:
        """Line of ``path`` or of its closest enclosing key that has one."""
        p = path
        while p:
            if p in self.lines:
                return self.lines[p]
            cut = max(p.rfind("."), p.rfind("["))
            if cut <= 0:
                break
            p = p[:cut]
        return self.lines.get(p)


@functools.lru_cache(maxsize=1)
def _containers() -> tuple[type, type]:
    """ruamel.yaml's (CommentedMap, CommentedSeq), imported on first use: a command that
    reads no YAML (the bundled robot comes from its parse cache, armplan.io.doccache) does
    not import ruamel.yaml (~0.03 s of CPU)."""
    from ruamel.yaml.comments import CommentedMap, CommentedSeq  # heavy: ruamel.yaml

    return CommentedMap, CommentedSeq


def _join(prefix: str, key: Any) -> str:
    if isinstance(key, int):
        return f"{prefix}[{key}]"
    return f"{prefix}.{key}" if prefix else str(key)


def _expanded_size(node: Any, memo: dict[int, int], open_: set[int], source: str) -> int:
    """Nodes in ``node`` with every alias expanded, counted once per distinct node (aliases
    share the object they name), so the count costs the document's size, not its expansion.
    Refuses, before anything is expanded, a document over :data:`MAX_NODES` or an alias that
    contains itself."""
    CommentedMap, CommentedSeq = _containers()
    if not isinstance(node, (CommentedMap, CommentedSeq)):
        return 1
    key = id(node)
    if key in memo:
        return memo[key]
    if key in open_:
        raise InputError("an alias refers to a node that contains it (a recursive alias)",
                         source=source, line=_node_line(node))
    open_.add(key)
    children = node.values() if isinstance(node, CommentedMap) else node
    n = 1 + sum(_expanded_size(v, memo, open_, source) for v in children)
    open_.discard(key)
    if n > MAX_NODES:
        raise InputError(f"the document expands to more than {MAX_NODES} nodes (aliases "
                         "expanding exponentially?)", source=source, line=_node_line(node))
    memo[key] = n
    return n


def _node_line(node: Any) -> int | None:
    try:
        return node.lc.line + 1
    except AttributeError:
        return None


def _plain(node: Any, prefix: str, lines: LineMap) -> Any:
    CommentedMap, CommentedSeq = _containers()
    if isinstance(node, CommentedMap):
        out = {}
        for k, v in node.items():
            path = _join(prefix, k)
            try:
                lines.lines[path] = node.lc.key(k)[0] + 1
            except (KeyError, TypeError, AttributeError):
                pass
            out[str(k) if not isinstance(k, str) else k] = _plain(v, path, lines)
        return out
    if isinstance(node, CommentedSeq):
        out_l = []
        for i, v in enumerate(node):
            path = _join(prefix, i)
            try:
                lines.lines[path] = node.lc.item(i)[0] + 1
            except (KeyError, TypeError, AttributeError):
                pass
            out_l.append(_plain(v, path, lines))
        return out_l
    if isinstance(node, bool) or node is None or isinstance(node, str):
        return node if not isinstance(node, str) else str(node)
    if isinstance(node, int):
        return int(node)
    if isinstance(node, float):
        return float(node)
    return node


def load_yaml_text(text: str, source: str) -> tuple[Any, LineMap]:
    """Parse YAML text; raise :class:`InputError` naming ``source`` and the line on failure."""
    if len(text) > MAX_BYTES:
        raise InputError(f"document too large ({len(text)} characters, limit {MAX_BYTES})",
                         source=source)
    from ruamel.yaml import YAML  # heavy: ruamel.yaml, only when a YAML text is parsed
    from ruamel.yaml.composer import MaxDepthExceededError
    from ruamel.yaml.error import MarkedYAMLError, YAMLError

    yaml = YAML(typ="rt")
    yaml.allow_duplicate_keys = False
    yaml.max_depth = MAX_DEPTH
    try:
        doc = yaml.load(io.StringIO(text))
    except MaxDepthExceededError as exc:
        mark = exc.problem_mark or exc.context_mark
        raise InputError(f"nested deeper than {MAX_DEPTH} levels", source=source,
                         line=mark.line + 1 if mark is not None else None) from None
    except MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark is not None else None
        problem = (exc.problem or exc.context or "invalid YAML").strip()
        raise InputError(f"YAML syntax error: {problem}", source=source, line=line) from None
    except RecursionError:  # pragma: no cover - max_depth stops nesting before this
        raise InputError(f"nested deeper than {MAX_DEPTH} levels", source=source) from None
    except YAMLError as exc:  # pragma: no cover - other parser errors
        raise InputError(f"YAML error: {str(exc).splitlines()[0]}", source=source) from None
    _expanded_size(doc, {}, set(), source)
    lines = LineMap()
    return _plain(doc, "", lines), lines


def read_text(path: str | Path, max_bytes: int = MAX_BYTES) -> str:
    """Read a UTF-8 text file, refusing missing, huge or non-UTF-8 files with an InputError.

    At most ``max_bytes + 1`` bytes are read, whatever the file claims to be (``/dev/zero``,
    a FIFO); a leading UTF-8 byte-order mark is dropped."""
    p = Path(path)
    src = str(path)
    if not p.exists():
        raise InputError("file not found", source=src)
    if p.is_dir():
        raise InputError("is a directory, expected a file", source=src)
    size = p.stat().st_size
    if size > max_bytes:
        raise InputError(f"file too large ({size} bytes, limit {max_bytes})", source=src)
    try:
        with open(p, "rb") as fh:
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror or exc}", source=src) from None
    if len(data) > max_bytes:
        raise InputError(f"file too large (more than {max_bytes} bytes)", source=src)
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise InputError(f"not valid UTF-8 text (byte {exc.start})", source=src, line=line) from None


def load_yaml_file(path: str | Path) -> tuple[Any, LineMap]:
    """Read and parse a YAML file with line numbers."""
    return load_yaml_text(read_text(path), str(path))
