"""The problem file: its schema (schema, pydantic), the typed SI-unit problem (types), the
build from one to the other (build: load_problem, parse_problem), error messages in the
file's words (messages) and the README reference table (reference)."""

from armplan.problem.build import load_problem, parse_problem
from armplan.problem.types import Problem

__all__ = ["Problem", "load_problem", "parse_problem"]
