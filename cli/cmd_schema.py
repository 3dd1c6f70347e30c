"""``armplan schema [--markdown]``: the problem file's JSON Schema (or reference table)."""

from __future__ import annotations

import argparse
import sys

EXAMPLES = """examples:
  armplan schema > problem.schema.json      for editor completion, e.g. in VS Code:
      "yaml.schemas": {"problem.schema.json": "problems/*.yaml"}
  armplan schema --markdown                 the key / type / unit / default reference table"""


def add_parser(sub) -> None:
    p = sub.add_parser(
        "schema", help="print the JSON Schema of problem files (for editor completion)",
        description="Print the JSON Schema of armplan problem files, generated from the "
                    "same definitions that validate them; every key carries its unit and "
                    "default in its description.",
        epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--markdown", action="store_true",
                   help="print the reference table (Markdown) instead of the JSON Schema")
    p.set_defaults(func=run)


def run(args) -> int:
    # the shipped texts (armplan.problem.cached, tested against the live models): building
    # the pydantic models to print them took ~0.3 s of CPU
    from armplan.problem.cached import reference_text, schema_text

    sys.stdout.write(reference_text() if args.markdown else schema_text())
    return 0
