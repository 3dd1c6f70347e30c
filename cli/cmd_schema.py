"""``armplan schema [--markdown]``: the problem file's JSON Schema (or reference table)."""

from __future__ import annotations

import argparse
import json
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
    from armplan.problem.reference import reference_markdown
    from armplan.problem.schema import problem_json_schema

    if args.markdown:
        sys.stdout.write(reference_markdown())
    else:
        json.dump(problem_json_schema(), sys.stdout, indent=2)
        sys.stdout.write("\n")
    return 0
