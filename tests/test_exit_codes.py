"""The README's exit-code table lists every command (issue 20: the table true for every
command); the codes themselves are pinned by the tests of each command."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from armplan_cli.main import COMMANDS

ROOT = Path(__file__).resolve().parents[1]


def test_every_command_is_in_the_readme_exit_code_table():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    start = text.index("## Exit codes")
    section = text[start:text.index("\n## ", start + 1)]
    listed = set(re.findall(r"^\| `(\w+)` \|", section, flags=re.M))
    assert listed == set(COMMANDS), (sorted(listed), COMMANDS)


def test_a_late_interrupt_exits_130_and_is_blocked_from_then_on(monkeypatch):
    """The console script: a KeyboardInterrupt that escapes main (a Ctrl-C after the command
    finished) exits 130, not by SIGINT with a traceback, and later Ctrl-Cs are blocked."""
    import signal

    import armplan_cli.main as cli

    def interrupted():
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "main", interrupted)
    before = signal.pthread_sigmask(signal.SIG_BLOCK, [])
    try:
        with pytest.raises(SystemExit) as exc:
            cli.run()
        assert exc.value.code == 130
        assert signal.SIGINT in signal.pthread_sigmask(signal.SIG_BLOCK, [])
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)
