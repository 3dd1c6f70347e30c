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


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


@contextmanager
def atomic_dir(path: str | Path) -> Iterator[Path]:
    """Yield a temporary folder beside ``path``; on success replace ``path`` with it.

    On any exception (including KeyboardInterrupt) the temporary folder is removed and an
    existing ``path`` is left untouched.
    """
    final = Path(path)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.partial-", dir=final.parent))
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
        raise ValueError("refusing to write NaN or inf to a CSV")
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
    """Versions of armplan and its dependencies, for the summary."""
    out = {}
    for dist in ("armplan", "numpy", "scipy", "casadi", "toppra", "ruckig", "pin", "osqp",
                 "pybullet", "pydantic", "ruamel.yaml", "matplotlib"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out
