"""Error messages in the problem file's words: pydantic's ``ValidationError`` translated into
:class:`~armplan.errors.InputError` with file, line (through :class:`~armplan.io.yamlio.LineMap`),
key path (``waypoints[2].position``, :func:`key_path`) and what was expected.
"""

from __future__ import annotations

import difflib
import typing
from typing import Any

from pydantic import ValidationError
from pydantic.fields import FieldInfo

from armplan.errors import InputError
from armplan.io.yamlio import LineMap
from armplan.problem.schema import (ProblemFile, WAYPOINT_TAGS, describe, is_model, num_text,
                                    short_repr, unwrap_annotation)


def _walk(loc: tuple) -> tuple[Any, FieldInfo | None]:
    """Annotation and FieldInfo reached by following ``loc`` (tags removed) from the root."""
    t: Any = ProblemFile
    info = None
    for part in loc:
        nxt = None
        for alt in unwrap_annotation(t):
            fields = ({(f.alias or n): f for n, f in alt.model_fields.items()}
                      if is_model(alt) else {})
            if isinstance(part, str) and part in fields:
                info = fields[part]
                nxt = info.annotation
            elif typing.get_origin(alt) is list and isinstance(part, int):
                nxt = typing.get_args(alt)[0]
            elif typing.get_origin(alt) is dict and isinstance(part, str):
                nxt = typing.get_args(alt)[1]
            if nxt is not None:
                break
        if nxt is None:
            return None, None
        t = nxt
    return t, info


def _keys_at(loc: tuple) -> list[str]:
    t, _ = _walk(loc)
    for alt in unwrap_annotation(t) if t is not None else []:
        if is_model(alt):
            return [f.alias or n for n, f in alt.model_fields.items()]
    return []


def _unit_at(loc: tuple) -> str:
    _, info = _walk(loc)
    extra = info.json_schema_extra if info is not None else None
    if isinstance(extra, dict) and extra.get("x-unit") and " or " not in extra["x-unit"]:
        return f" {extra['x-unit']}"
    return ""


def did_you_mean(word: str, options: list[str]) -> str:
    close = difflib.get_close_matches(word, options, n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def key_path(loc: tuple) -> str:
    """``('waypoints', 2, 'position')`` -> ``waypoints[2].position``."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out


def _message(err: dict, loc: tuple) -> str:
    t = err["type"]
    ctx = err.get("ctx") or {}
    inp = err.get("input")
    unit = _unit_at(loc)
    if t == "missing":
        return "missing required key"
    if t == "extra_forbidden":
        key = str(loc[-1]) if loc else "?"
        return f"unknown key {short_repr(key)}{did_you_mean(key, _keys_at(loc[:-1]))}"
    if t == "finite_number":
        return f"expected a finite number, got {num_text(inp)}"
    if t in ("float_type", "float_parsing"):
        return f"expected a number, got {describe(inp)}"
    if t in ("int_type", "int_parsing", "int_from_float"):
        return f"expected an integer, got {describe(inp)}"
    if t in ("bool_type", "bool_parsing"):
        return f"expected true or false, got {describe(inp)}"
    if t in ("string_type", "string_sub_type"):
        return f"expected a string, got {describe(inp)}"
    if t == "literal_error":
        allowed = [a.strip().strip("'") for a in str(ctx.get("expected", "")).replace(
            " or ", ",").split(",") if a.strip()]
        hint = did_you_mean(str(inp), allowed) if isinstance(inp, str) else ""
        return (f"expected one of {', '.join(repr(a) for a in allowed)}, got "
                f"{describe(inp)}{hint}")
    if t == "list_type":
        return f"expected a list, got {describe(inp)}"
    if t in ("model_type", "dict_type", "model_attributes_type"):
        return f"expected a mapping, got {describe(inp)}"
    bounds = {"greater_than": (">", "gt"), "greater_than_equal": (">=", "ge"),
              "less_than": ("<", "lt"), "less_than_equal": ("<=", "le")}
    if t in bounds:
        op, k = bounds[t]
        return f"expected a number {op} {num_text(ctx.get(k))}{unit}, got {num_text(inp)}{unit}"
    if t in ("too_short", "too_long"):
        return (f"expected {'at least ' if t == 'too_short' else 'at most '}"
                f"{ctx.get('min_length', ctx.get('max_length'))} items, got "
                f"{ctx.get('actual_length')}")
    if t in ("string_pattern_mismatch", "string_too_long"):  # (only names have either)
        return (f"expected a name of letters (any script), digits, '_', '-', '.' (at most 64, "
                f"not starting with a symbol), got {describe(inp)}")
    if t == "vector":
        return str(err["msg"])
    return str(err.get("msg", "invalid value")).replace("\n", " ")


def translate_error(exc: ValidationError, lines: LineMap, source: str) -> InputError:
    """The first (by line) pydantic error as an InputError naming file, line and key path."""
    found = []
    for err in exc.errors():
        loc = tuple(p for p in err["loc"] if p not in WAYPOINT_TAGS)
        path = key_path(loc)
        line = lines.line(path) if path else None
        # a misspelt key also makes the right one "missing": report the unknown key first
        found.append((err["type"] == "missing", line or 1, path, _message(err, loc)))
    found.sort(key=lambda f: (f[0], f[1]))
    _, line, path, msg = found[0]
    more = len(found) - 1
    if more:
        msg += f" (and {more} more error{'s' if more > 1 else ''})"
    return InputError(msg, source=source, line=line, path=path or None)
