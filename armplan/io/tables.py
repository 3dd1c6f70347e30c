"""Reading numeric CSV tables (joint configurations, Cartesian targets, trajectories).

Errors name the file, the line and the column; NaN, inf and non-numbers are refused.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from armplan.errors import InputError
from armplan.io.yamlio import read_text


def read_csv_columns(path: str | Path, required: list[str], optional: list[str] | None = None,
                     max_bytes: int = 200_000_000) -> dict[str, np.ndarray]:
    """Read a CSV with a header row; return the required (and present optional) columns.

    Lines starting with ``#`` are comments. Column names are matched after stripping spaces
    and any unit suffix in brackets (``t [s]`` -> ``t``).
    """
    src = str(path)
    text = read_text(path, max_bytes=max_bytes)
    fast = _fast_columns(text, required, optional or [])
    if fast is not None:
        return fast
    try:
        rows = [(i + 1, r) for i, r in enumerate(csv.reader(io.StringIO(text, newline="")))
                if r and not r[0].lstrip().startswith("#")]
    except csv.Error as exc:
        raise InputError(f"malformed CSV: {exc}", source=src) from None
    if not rows:
        raise InputError("empty CSV: expected a header row", source=src)
    hline, header = rows[0]
    names = [h.split("[")[0].strip() for h in header]
    missing = [c for c in required if c not in names]
    if missing:
        shown = ", ".join(repr(n) if not n.isprintable() else n for n in names)
        raise InputError(f"missing column(s) {', '.join(missing)}; header has {shown}",
                         source=src, line=hline)
    want = list(required) + [c for c in (optional or []) if c in names]
    idx = {c: names.index(c) for c in want}
    data = {c: [] for c in want}
    for line, r in rows[1:]:
        if len(r) != len(names):
            raise InputError(f"expected {len(names)} fields, got {len(r)}", source=src, line=line)
        for c, j in idx.items():
            try:
                v = float(r[j])
            except ValueError:
                raise InputError(f"'{r[j]}' is not a number", source=src, line=line,
                                 path=c) from None
            if not math.isfinite(v):
                raise InputError(f"'{r[j]}' is not a finite number", source=src, line=line,
                                 path=c)
            data[c].append(v)
    if not data[want[0]]:
        raise InputError("no data rows after the header", source=src)
    return {c: np.array(v) for c, v in data.items()}


def _fast_columns(text: str, required: list[str], optional: list[str]
                  ) -> dict[str, np.ndarray] | None:
    """:func:`read_csv_columns` for a plain numeric table (no comment or quote after the
    header, every row complete, every wanted value finite) with numpy's C parser; None for
    anything else, which the exact reader then reads or refuses with its message (a 77,000-row
    trajectory: 0.3 s instead of 5 s)."""
    start = 0
    while True:  # the header: the first line that is neither empty nor a comment
        end = text.find("\n", start)
        line = text[start:] if end < 0 else text[start:end]
        if line.strip() and not line.lstrip().startswith("#"):
            break
        if end < 0:
            return None
        start = end + 1
    body = "" if end < 0 else text[end + 1:]
    if not body.strip() or "#" in body or '"' in body:
        return None
    names = [h.split("[")[0].strip() for h in next(csv.reader([line]))]
    want = list(required) + [c for c in optional if c in names]
    if any(c not in names for c in required):
        return None
    try:
        arr = np.loadtxt(io.StringIO(body), delimiter=",", ndmin=2, dtype=float)
    except ValueError:
        return None
    if arr.shape[0] == 0 or arr.shape[1] != len(names):
        return None
    cols = {c: arr[:, names.index(c)].copy() for c in want}
    if not all(np.all(np.isfinite(v)) for v in cols.values()):
        return None
    return cols


def csv_header(path: str | Path, max_bytes: int = 1_000_000) -> list[str]:
    """The column names (unit suffixes stripped) of a CSV's header, the first line that is
    neither empty nor a comment, read from at most ``max_bytes`` of the file; [] if none."""
    text = read_text_head(path, max_bytes)
    for row in csv.reader(text.splitlines()):
        if row and not row[0].lstrip().startswith("#"):
            return [h.split("[")[0].strip() for h in row]
    return []


def read_text_head(path: str | Path, max_bytes: int) -> str:
    """The first ``max_bytes`` of a UTF-8 file (cut at its last full line; BOM dropped)."""
    p = Path(path)
    if not p.exists():
        raise InputError("file not found", source=str(path))
    if p.is_dir():
        raise InputError("is a directory, expected a file", source=str(path))
    with open(p, "rb") as fh:
        data = fh.read(max_bytes)
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    if len(data) == max_bytes and b"\n" in data:
        data = data[:data.rfind(b"\n") + 1]
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise InputError(f"not valid UTF-8 text (byte {exc.start})", source=str(path),
                         line=line) from None


def read_joint_csv(path: str | Path, joint_names: list[str]) -> np.ndarray:
    """Configurations (N, n) from a CSV whose header names the joints."""
    cols = read_csv_columns(path, joint_names)
    return np.column_stack([cols[n] for n in joint_names])
