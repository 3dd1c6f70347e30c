"""``armplan``: the command-line entry point.

``build_parser()`` builds the argument parser, ``main(argv) -> int`` runs one command and
returns its exit code (tests call it directly), ``run()`` is the console script. Every
subcommand lives in its own module with ``add_parser(subparsers)`` and ``run(args) -> int``;
heavy imports happen inside the subcommand that needs them.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import logging
import os
import re
import signal
import sys

from armplan.errors import EXIT_CODES, ArmplanError

COMMANDS = ("plan", "validate", "check", "schema", "robot", "fk", "ik", "simulate", "plot", "view",
            "bench")

EPILOG = "exit codes:\n" + "\n".join(f"  {k}  {v}" for k, v in EXIT_CODES.items()) + """

examples:
  armplan robot show                     the humanoid's DH tables, limits and masses
  armplan fk --chain right --q 0,0,-0.5,-0.3,0,-1.2,0
  armplan ik --chain right --position 0.35,-0.25,1.0
  armplan plan problems/reach.yaml       plan, time, simulate and export a problem
"""


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argument parser of every command, or of ``command`` alone (the parser
    :func:`main` builds when the command line starts with a command's name: the other
    command modules are then not imported, ~0.1 s of CPU where Python does not cache their
    bytecode)."""
    parser = _Parser(
        prog="armplan",
        description="Plan, optimize and validate motions for the arms of a humanoid robot "
                    "(S. Parasuraman's waist + two 5-DOF arms, modified DH).",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    from armplan import __version__
    parser.add_argument("--version", action="version", version=f"armplan {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS if command is None else (command,):
        try:
            mod = importlib.import_module(f"armplan_cli.cmd_{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"armplan_cli.cmd_{name}":
                continue  # command not built yet
            raise
        mod.add_parser(sub)
    for p in sub.choices.values():
        _allow_negative_lists(p)
    return parser


def _allow_negative_lists(p: argparse.ArgumentParser) -> None:
    """Let ``--position -0.3,0.1,1`` through: by default argparse takes only a lone negative
    number ("-0.5") as a value, not a comma-separated list that starts with one."""
    if hasattr(p, "_negative_number_matcher"):
        p._negative_number_matcher = re.compile(r"^-\.?\d")
    for action in p._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                _allow_negative_lists(child)


class _Parser(argparse.ArgumentParser):
    """argparse with one-line usage errors ("armplan plot: error: argument --frames: ..."; the
    usage is one ``--help`` away), exit code 2 as for every bad input."""

    def error(self, message: str):  # noqa: D401 - argparse's hook
        print(f"{self.prog}: error: {' '.join(message.split())} (see '{self.prog} --help')",
              file=sys.stderr)
        raise SystemExit(2)


def main(argv: list[str] | None = None) -> int:
    """Run one armplan command; return its exit code (see ``EXIT_CODES``)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv[0] if argv and argv[0] in COMMANDS else None)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2)
        return int(exc.code or 0)
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    # The application decides verbosity: armplan's own progress is printed by the commands;
    # third-party loggers (toppra warns on every infeasible grid point) stay at errors only.
    logging.basicConfig(level=logging.WARNING, format="%(name)s: %(message)s")
    for name in ("toppra", "casadi"):
        logging.getLogger(name).setLevel(logging.ERROR)
    try:
        rc = int(args.func(args) or 0)
        sys.stdout.flush()  # a full disk or a closed pipe is reported here, not at exit
        return rc
    except ArmplanError as exc:
        message = " ".join(str(exc).split())  # always one line
        print(f"armplan {args.command}: error: {message}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"armplan {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `armplan ... | head`: the reader has what it wanted
        _silence_stdout()
        return 0
    except OSError as exc:
        if exc.filename is not None:  # a file the command opened: not stdout's failure
            raise
        _silence_stdout()
        print(f"armplan {args.command}: error: cannot write the output: "
              f"{exc.strerror or exc}", file=sys.stderr)
        return 2


def _silence_stdout() -> None:
    """Point stdout at /dev/null so the interpreter's last flush at exit cannot fail again
    (only for the process's real stdout; tests capture theirs)."""
    try:
        if sys.stdout is sys.__stdout__:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
            os.close(devnull)
    except (OSError, ValueError):
        pass


def run() -> None:
    """The console script: exit with :func:`main`'s code. A Ctrl-C that lands after the
    command has finished (its outputs committed or removed), while the interpreter unwinds,
    would end the process by SIGINT with a traceback; it is blocked from then on."""
    # This process validates armplan's own files: pydantic's plugins (entry points of every
    # installed distribution, scanned at the first model built) have nothing to observe here;
    # a value the user set is kept. Only here, never in main(), which tests call in-process.
    os.environ.setdefault("PYDANTIC_DISABLE_PLUGINS", "__all__")
    try:
        rc = main()
    except KeyboardInterrupt:  # between main's own handler and its return
        rc = 130
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    # The command's files are written and closed: the interpreter's last garbage collections
    # need not walk every object of the solvers and models it loaded (0.15-0.25 s of plan's
    # exit at load 3, 0.02-0.04 s frozen); the objects are freed as before, by reference.
    gc.freeze()
    sys.exit(rc)


if __name__ == "__main__":
    run()
