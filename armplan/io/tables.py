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
from armplan.io.numtext import parse_table
from armplan.io.yamlio import read_text


UNITS: dict[str, dict[str, float]] = {
    "s": {"s": 1.0, "ms": 1e-3},
    "m": {"m": 1.0, "mm": 1e-3, "cm": 1e-2},
    "rad": {"rad": 1.0, "deg": math.pi / 180},
    "rad/s": {"rad/s": 1.0, "deg/s": math.pi / 180},
    "rad/s^2": {"rad/s^2": 1.0, "rad/s2": 1.0, "deg/s^2": math.pi / 180,
                "deg/s2": math.pi / 180},
    "N m": {"N m": 1.0, "Nm": 1.0, "N*m": 1.0, "N.m": 1.0},
    "": {"": 1.0, "-": 1.0, "1": 1.0},
}
"""Per SI unit of a column, the unit suffixes accepted in its header (``x [mm]``) and their
factor to SI (a column without a suffix is in SI); any other suffix on that column is
refused."""


def column_unit(name: str) -> str | None:
    """The SI unit of an armplan column by its name (``t`` s; ``x``, ``hand.x`` m; ``<joint>.q``,
    ``.q_d``, ``.e`` rad; ``.qd`` rad/s; ``.qdd`` rad/s^2; ``.tau`` N m; quaternion parts
    dimensionless), None for a name armplan does not know (its suffix is not checked)."""
    last = name.rsplit(".", 1)[-1]
    if name == "t":
        return "s"
    if last in ("x", "y", "z"):
        return "m"
    if last in ("qw", "qx", "qy", "qz"):
        return ""
    if "." in name:
        return {"q": "rad", "q_d": "rad", "e": "rad", "qd": "rad/s", "qdd": "rad/s^2",
                "tau": "N m", "x_d": "m", "y_d": "m", "z_d": "m"}.get(last)
    return None


def _split_header(header: list[str]) -> tuple[list[str], list[str]]:
    """(names, unit suffixes) of header cells ``name [unit]`` (suffix "" when none)."""
    names, units = [], []
    for h in header:
        name, _, rest = h.partition("[")
        names.append(name.strip())
        units.append(rest.rsplit("]", 1)[0].strip() if rest else "")
    return names, units


def _check_header(header: list[str], want: list[str], units: dict[str, str], src: str,
                  line: int | None) -> dict[str, float]:
    """Refuse duplicate column names and unit suffixes that do not fit a wanted column's unit;
    return each wanted column's factor to SI."""
    names, suffixes = _split_header(header)
    seen: dict[str, int] = {}
    for k, n in enumerate(names):
        if n in seen:
            raise InputError(f"column '{n}' appears twice (columns {seen[n] + 1} and {k + 1}); "
                             "which one is meant is ambiguous", source=src, line=line)
        seen[n] = k
    factors = {}
    for c in want:
        if c not in seen:
            continue
        suffix = suffixes[seen[c]]
        si = units.get(c, column_unit(c))
        if si is None:
            factors[c] = 1.0
            continue
        accepted = {"": 1.0, **UNITS[si]}  # no suffix: SI
        if suffix not in accepted:
            shown = ", ".join(f"[{u}]" for u in accepted if u) or "no unit"
            raise InputError(f"column '{header[seen[c]].strip()}': unit '{suffix}' is not "
                             f"one armplan reads for {c} (expected {shown})", source=src,
                             line=line)
        factors[c] = accepted[suffix]
    return factors


def _header_line(text: str) -> tuple[int, list[str]] | None:
    """(1-based line, cells) of the first line that is neither empty nor a comment."""
    # the lines up to the header only (splitting all of a 5,000-row file took ~3 ms)
    for i, line in enumerate(_leading_lines(text)):
        if line.strip() and not line.lstrip().startswith("#"):
            try:
                return i + 1, next(csv.reader([line]))
            except (csv.Error, StopIteration):
                return None
    return None


def _leading_lines(text: str):
    """The lines of ``text`` one at a time, as ``str.splitlines`` gives them (every line
    break it knows), without splitting the rest of the text once the caller stops."""
    start, n = 0, len(text)
    while start < n:
        end = text.find("\n", start)
        chunk = text[start:] if end < 0 else text[start:end + 1]
        parts = chunk.splitlines()  # other line breaks (\r, \x0b, ...) inside the chunk
        yield from parts if parts else [""]
        if end < 0:
            return
        start = end + 1


def read_csv_columns(path: str | Path, required: list[str], optional: list[str] | None = None,
                     max_bytes: int = 200_000_000, units: dict[str, str] | None = None
                     ) -> dict[str, np.ndarray]:
    """Read a CSV with a header row; return the required (and present optional) columns in SI.

    Lines starting with ``#`` are comments; a UTF-8 byte-order mark is accepted. Column names
    are matched after stripping spaces and any unit suffix in brackets (``t [s]`` -> ``t``).
    A column named twice is refused. A wanted column's suffix must be one of its SI unit's
    accepted forms (:data:`UNITS`; the unit comes from ``units`` or :func:`column_unit`) and
    is converted (``x [mm]`` -> m, ``waist_w1 [deg]`` -> rad); any other is refused.
    """
    src = str(path)
    text = read_text(path, max_bytes=max_bytes)
    found = _header_line(text)
    factors: dict[str, float] = {}
    if found is not None:
        factors = _check_header(found[1], list(required) + list(optional or []), units or {},
                                src, found[0])
    cols = _read_columns(text, src, required, optional)
    return {c: (v * factors[c] if factors.get(c, 1.0) != 1.0 else v) for c, v in cols.items()}


def _read_columns(text: str, src: str, required: list[str], optional: list[str] | None
                  ) -> dict[str, np.ndarray]:
    fast = fast_columns(text, required, optional or [])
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


def fast_columns(text: str, required: list[str], optional: list[str]
                  ) -> dict[str, np.ndarray] | None:
    """:func:`read_csv_columns` for a plain numeric table (no comment or quote after the
    header, every row complete, every wanted value finite) with a C parser (strtod through
    :func:`armplan.io.numtext.parse_table`, else numpy's loadtxt); None for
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
    if not body or body.isspace() or "#" in body or '"' in body:  # (not body.strip())
        return None
    names = [h.split("[")[0].strip() for h in next(csv.reader([line]))]
    want = list(required) + [c for c in optional if c in names]
    if any(c not in names for c in required):
        return None
    # A plain body: strtod from C (the same values; ~3x faster); else numpy's loadtxt.
    arr = parse_table(body, len(names))
    if arr is None:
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
    cols = read_csv_columns(path, joint_names, units={n: "rad" for n in joint_names})
    return np.column_stack([cols[n] for n in joint_names])
