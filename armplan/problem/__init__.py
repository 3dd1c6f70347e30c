"""The problem file: its schema (schema, pydantic), the typed SI-unit problem (types), the
build from one to the other (build: load_problem, parse_problem), error messages in the
file's words (messages), the README reference table (reference) and the shipped schema texts
(cached).

The names below are imported on first use (PEP 562), so that importing a light submodule
(``armplan.problem.cached`` for ``armplan schema``) does not build the pydantic models."""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["Problem", "load_problem", "parse_problem"]

_HOME = {"Problem": "armplan.problem.types", "load_problem": "armplan.problem.build",
         "parse_problem": "armplan.problem.build"}


def __getattr__(name: str) -> Any:
    if name in _HOME:
        return getattr(importlib.import_module(_HOME[name]), name)
    raise AttributeError(f"module 'armplan.problem' has no attribute {name!r}")
