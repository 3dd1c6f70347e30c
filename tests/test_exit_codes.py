"""The README's exit-code table lists every command (issue 20: the table true for every
command); the codes themselves are pinned by the tests of each command."""

from __future__ import annotations

import re
from pathlib import Path

from armplan_cli.main import COMMANDS

ROOT = Path(__file__).resolve().parents[1]


def test_every_command_is_in_the_readme_exit_code_table():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    start = text.index("## Exit codes")
    section = text[start:text.index("\n## ", start + 1)]
    listed = set(re.findall(r"^\| `(\w+)` \|", section, flags=re.M))
    assert listed == set(COMMANDS), (sorted(listed), COMMANDS)
