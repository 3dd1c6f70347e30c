"""armplan's own exceptions.

Every error a user can provoke is one of these; the command-line layer maps each class
to an exit code (see :data:`EXIT_CODES`) and prints its one-line message, never a
traceback.
"""

from __future__ import annotations


class ArmplanError(Exception):
    """Base class of every error armplan raises on purpose.

    Where the input it concerns is known, the error says where, in the problem file's words:
    ``source`` is the file (or "<command line>"), ``line`` the 1-based line when known,
    ``path`` the key path inside the document (``waypoints[2].position``); ``str(error)`` is
    then ``file:line key.path: message``.
    """

    exit_code = 2

    def __init__(self, message: str = "", *, source: str | None = None,
                 line: int | None = None, path: str | None = None) -> None:
        self.message = message
        self.source = source
        self.line = line
        self.path = path
        super().__init__(self.__str__())

    def __str__(self) -> str:
        where = ""
        if self.source:
            where = self.source + (f":{self.line}" if self.line else "")
        if self.path:
            where = f"{where} {self.path}" if where else self.path
        return f"{where}: {self.message}" if where else self.message


class InputError(ArmplanError):
    """Bad input: a malformed file, a wrong field, an unknown name (exit code 2)."""

    exit_code = 2


class RobotModelError(InputError):
    """A robot description that is malformed or inconsistent (exit code 2)."""


class PlanningError(ArmplanError):
    """A well-formed problem that cannot be planned: unreachable, infeasible (exit code 1)."""

    exit_code = 1


class UnreachableError(PlanningError):
    """A Cartesian target out of reach; the message says which and by how much."""


class InfeasibleError(PlanningError):
    """A timing or dynamics limit that no trajectory on the path can satisfy."""


class ArgumentError(InputError, ValueError):
    """A library function given an argument it cannot take (a wrong shape, a value out of
    range, an unknown name): the caller's mistake, not a problem file's (those are InputError
    with the file's key path). Also a ValueError, so code that catches that keeps working;
    exit code 2 should it reach the command line."""


class InternalError(ArmplanError, RuntimeError):
    """Something armplan relies on failed where no input is to blame (a solver plugin
    missing from the installed CasADi, a worker process gone). Also a RuntimeError; exit
    code 1."""

    exit_code = 1


class ValidationFailed(ArmplanError):
    """The plan was made but failed the problem file's validation tolerances (exit code 3)."""

    exit_code = 3


EXIT_CODES = {
    0: "success",
    1: "planning failed (unreachable waypoint, infeasible limits, discontinuous path)",
    2: "bad input (malformed file, wrong field, unknown name)",
    3: "validation failed its tolerances (the plan was made but tracking or limits failed)",
}
