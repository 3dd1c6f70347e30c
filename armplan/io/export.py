"""Writing outputs atomically: build aside, then rename into place.

A failed or interrupted run never leaves a half-written file or folder that looks whole.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from armplan.errors import ArgumentError, InputError


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _normal_mode(existing: Path | None, folder: bool) -> int:
    """The mode a plain ``open``/``mkdir`` would give (0666/0777 less the umask), or the mode
    of the file or folder being replaced (temporary files are created 0600/0700)."""
    if existing is not None:
        try:
            return existing.stat().st_mode & 0o7777
        except OSError:
            pass
    return (0o777 if folder else 0o666) & ~_umask()


def _cannot(path: Path, option: str, exc: OSError) -> InputError:
    return InputError(f"cannot write '{path}': {exc.strerror or exc}", source="<command line>",
                      path=option)


def check_destination(path: str | Path, *, folder: bool = False, option: str = "-o") -> Path:
    """Check, before any work, that ``path`` can be written; return the path to write.

    A file destination must not be an existing folder; a folder destination must not be an
    existing file; the nearest existing parent must be a folder in which a file can be created
    (tried with a probe file, so permissions, read-only file systems and root all answer
    truthfully). A symbolic link is followed: the file or folder it points to is replaced and
    the link stays (as the shell's ``>`` does). ``option`` names the command-line option in the
    one-line :class:`InputError`.
    """
    p = Path(path)
    if p.is_symlink():
        p = Path(os.path.realpath(p))
    if folder and p.exists() and not p.is_dir():
        raise InputError(f"'{path}' is an existing file, expected a folder",
                         source="<command line>", path=option)
    if not folder and p.is_dir():
        raise InputError(f"'{path}' is an existing folder, expected a file name",
                         source="<command line>", path=option)
    parent = p.parent
    while not parent.exists():
        if parent.is_symlink():  # a dangling link among the parents
            raise InputError(f"'{parent}' is a broken symbolic link", source="<command line>",
                             path=option)
        parent = parent.parent
    if not parent.is_dir():
        raise InputError(f"'{parent}' is a file, so '{path}' cannot be created in it",
                         source="<command line>", path=option)
    try:
        fd, probe = tempfile.mkstemp(prefix=".armplan-probe-", dir=parent)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise InputError(f"cannot write in folder '{parent}' ({exc.strerror or exc})",
                         source="<command line>", path=option) from None
    return p


def write_text_atomic(path: str | Path, text: str, option: str = "-o") -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename.

    The file gets the normal mode (0666 less the umask, or the mode of the file it replaces);
    a symbolic link is followed (its target is replaced, the link stays); an existing special
    file (``/dev/null``, a FIFO) is written in place, never replaced. Failures are one-line
    :class:`InputError` naming ``option``.
    """
    p = check_destination(path, option=option)
    if p.exists() and not p.is_file():
        try:
            with open(p, "w", encoding="utf-8", newline="\n") as f:
                f.write(text)
        except OSError as exc:
            raise _cannot(p, option, exc) from None
        return
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
    except OSError as exc:
        raise _cannot(p, option, exc) from None
    try:
        os.chmod(tmp, _normal_mode(p if p.exists() else None, folder=False))
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
        os.replace(tmp, p)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise _cannot(p, option, exc) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


@contextmanager
def atomic_dir(path: str | Path, option: str = "-o") -> Iterator[Path]:
    """Yield a temporary folder beside ``path``; on success replace ``path`` with it.

    On any exception (including KeyboardInterrupt) the temporary folder is removed and an
    existing ``path`` is left untouched. The folder gets the normal mode (0777 less the umask,
    or the replaced folder's); a symbolic link to a folder is followed.
    """
    final = check_destination(path, folder=True, option=option)
    try:
        final.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.partial-", dir=final.parent))
        os.chmod(tmp, _normal_mode(final if final.exists() else None, folder=True))
    except OSError as exc:
        raise _cannot(final, option, exc) from None
    try:
        yield tmp
        if final.exists():
            old = final.parent / f".{final.name}.old-{os.getpid()}"
            os.replace(final, old)
            os.replace(tmp, final)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


# ------------------------------------------------------------------ CSV and JSON

import functools  # noqa: E402
import hashlib  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
from importlib import metadata  # noqa: E402

import numpy as np  # noqa: E402

FLOAT_FORMAT = "%.10g"
"""Number format of every CSV armplan writes: 10 significant digits, locale-free."""


def format_table(header: list[str], columns: list[np.ndarray]) -> str:
    """A CSV text with ``header`` and equally long numeric ``columns`` (deterministic)."""
    data = np.column_stack([np.asarray(c, dtype=float) for c in columns])
    if not np.all(np.isfinite(data)):
        raise ArgumentError("refusing to write NaN or inf to a CSV")
    lines = [",".join(header)]
    fmt = ",".join([FLOAT_FORMAT] * data.shape[1])
    lines.extend(fmt % tuple(row) for row in data)
    return "\n".join(lines) + "\n"


def trajectory_table(traj, hands: dict[str, tuple[np.ndarray, np.ndarray]]) -> str:
    """``trajectory.csv``: t, then per joint q, qd, qdd, tau, then per hand x, y, z, quaternion.

    hands maps a tool-frame name to (positions (N, 3) m, quaternions (N, 4) w, x, y, z), in the
    robot base frame.
    """
    header = ["t [s]"]
    cols = [traj.t]
    tau = traj.tau if traj.tau is not None else np.zeros_like(traj.q)
    for j, name in enumerate(traj.joint_names):
        header += [f"{name}.q [rad]", f"{name}.qd [rad/s]", f"{name}.qdd [rad/s^2]",
                   f"{name}.tau [N m]"]
        cols += [traj.q[:, j], traj.qd[:, j], traj.qdd[:, j], tau[:, j]]
    for hand, (xyz, quat) in hands.items():
        header += [f"{hand}.{a} [m]" for a in "xyz"] + [f"{hand}.q{a}" for a in "wxyz"]
        cols += [xyz[:, 0], xyz[:, 1], xyz[:, 2], quat[:, 0], quat[:, 1], quat[:, 2],
                 quat[:, 3]]
    return format_table(header, cols)


def jsonable(x):
    """Plain JSON types from numpy arrays, numpy scalars and dataclass-like dicts."""
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (np.integer, int)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    return x


def dumps(obj) -> str:
    return json.dumps(jsonable(obj), indent=2, sort_keys=False) + "\n"


def file_sha256(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def versions() -> dict[str, str]:
    """Versions of armplan and its dependencies, for the summary (looked up once per process:
    each lookup searches the installed packages, ~40 ms for the twelve)."""
    return dict(_versions())


@functools.lru_cache(maxsize=1)
def _versions() -> dict[str, str]:
    out = {}
    for dist in ("armplan", "numpy", "scipy", "casadi", "toppra", "ruckig", "pin", "osqp",
                 "pybullet", "pydantic", "ruamel.yaml", "matplotlib"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out
