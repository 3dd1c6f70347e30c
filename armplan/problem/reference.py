"""The README's reference table of the problem file (:func:`reference_markdown`), generated from
the pydantic schema (:mod:`armplan.problem.schema`): every key with its type, unit and default.
"""

from __future__ import annotations

import typing
from typing import Annotated, Any, Literal

from pydantic import BaseModel
from pydantic.fields import FieldInfo

from armplan.problem.schema import (BothHandsWaypoints, ProblemFile, WaypointSpec, is_model,
                                    unwrap_annotation)


# ----------------------------------------------------------------------------- reference table


def _type_name(t: Any) -> str:
    alts = unwrap_annotation(t)
    names = []
    for a in alts:
        origin = typing.get_origin(a)
        if a is float:
            names.append("number")
        elif a is int:
            names.append("integer")
        elif a is bool:
            names.append("boolean")
        elif a is str:
            names.append("string")
        elif origin is Literal:
            names.append(" \\| ".join(f"`{x}`" for x in typing.get_args(a)))
        elif origin is list:
            inner = typing.get_args(a)[0]
            n = _vec_len(t)
            names.append(f"[{n} numbers]" if n and unwrap_annotation(inner) == [float] else
                         f"list of {_type_name(inner)}")
        elif origin is dict:
            names.append(f"mapping name -> {_type_name(typing.get_args(a)[1])}")
        elif is_model(a):
            names.append("mapping")
    return " or ".join(dict.fromkeys(names))


def _vec_len(t: Any) -> int | None:
    for alt in [t] + list(typing.get_args(t)):
        if typing.get_origin(alt) is Annotated:
            for meta in typing.get_args(alt)[1:]:
                n = getattr(meta, "metadata", None)
                for m in n or []:
                    if getattr(m, "min_length", None):
                        return m.min_length
            if typing.get_args(alt)[0] is not alt:
                n = _vec_len(typing.get_args(alt)[0])
                if n:
                    return n
    return None


def _default_text(info: FieldInfo) -> str:
    if info.is_required():
        return "required"
    d = info.default
    if d is None:
        return "-"
    if isinstance(d, BaseModel):
        return ""
    if isinstance(d, bool):
        return f"`{str(d).lower()}`"
    if isinstance(d, dict):
        return "`{}`"
    return f"`{d}`"


def _rows(model: type[BaseModel], prefix: str, out: list[tuple[str, ...]]) -> None:
    for name, info in model.model_fields.items():
        key = f"{prefix}{info.alias or name}"  # the key as written (obstacles[].from)
        extra = info.json_schema_extra if isinstance(info.json_schema_extra, dict) else {}
        unit = str(extra.get("x-unit") or "")
        desc = (info.description or "").split(" Unit: ")[0]
        if model is ProblemFile and name == "waypoints":
            out.append((f"`{key}`", "list of waypoints, or mapping {right, left}", unit,
                        _default_text(info), desc))
            _rows(WaypointSpec, f"{key}[].", out)
            for hand in ("right", "left"):
                out.append((f"`{key}.{hand}`", "list of waypoints (as `waypoints[]`)", "",
                            "required", BothHandsWaypoints.model_fields[hand].description or ""))
            continue
        out.append((f"`{key}`", _type_name(info.annotation), unit, _default_text(info), desc))
        for alt in unwrap_annotation(info.annotation):
            if is_model(alt):
                _rows(alt, f"{key}.", out)
            elif typing.get_origin(alt) is list:
                for inner in unwrap_annotation(typing.get_args(alt)[0]):
                    if is_model(inner):
                        _rows(inner, f"{key}[].", out)
            elif typing.get_origin(alt) is dict:
                for inner in unwrap_annotation(typing.get_args(alt)[1]):
                    if is_model(inner):
                        _rows(inner, f"{key}.<name>.", out)


def reference_markdown() -> str:
    """The problem-file reference: a Markdown table of key, type, unit, default, description."""
    rows: list[tuple[str, ...]] = []
    _rows(ProblemFile, "", rows)
    seen, uniq = set(), []
    for r in rows:
        if r[0] not in seen:
            seen.add(r[0])
            uniq.append(r)
    head = ("Key", "Type", "Unit", "Default", "Description")
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for r in uniq:
        lines.append("| " + " | ".join(c.replace("|", "\\|") if i != 1 else c
                                        for i, c in enumerate(r)) + " |")
    return "\n".join(lines) + "\n"
