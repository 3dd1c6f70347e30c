"""Checking a trajectory CSV (``trajectory.csv`` as ``armplan plan`` writes it) before use.

Columns: ``t [s]``, then per joint ``<joint>.q [rad]``, ``<joint>.qd [rad/s]``,
``<joint>.qdd [rad/s^2]``, ``<joint>.tau [N m]`` (other columns, such as the hand pose, are
ignored). Time must be strictly increasing. Errors name the file, the line and the column.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from armplan.errors import InputError
from armplan.io.tables import read_csv_columns

QUANTITIES = ("q", "qd", "qdd", "tau")
"""Per-joint columns of a trajectory CSV: rad, rad/s, rad/s^2, N m."""


def trajectory_columns(joint_names: list[str] | tuple[str, ...]) -> list[str]:
    """Required column names (without units): ``t`` then ``<joint>.<quantity>``."""
    return ["t"] + [f"{j}.{k}" for j in joint_names for k in QUANTITIES]


def check_trajectory_csv(path: str | Path,
                         joint_names: list[str] | tuple[str, ...]) -> dict[str, np.ndarray]:
    """Read and check a trajectory CSV; return its columns (t (N,) s; q, qd, qdd, tau (N, n)).

    Raises :class:`InputError` (file, line, column) for missing columns, non-numbers, NaN or
    inf, fewer than two samples, or time that does not strictly increase.
    """
    src = str(path)
    try:
        cols = read_csv_columns(path, trajectory_columns(joint_names))
    except csv.Error as exc:  # e.g. a bare carriage return inside a field
        raise InputError(f"malformed CSV: {exc}", source=src) from None
    except InputError as exc:
        if "\n" not in exc.message and "\r" not in exc.message:
            raise
        # a quoted cell may hold a line break: keep the message on one line
        one_line = exc.message.replace("\r", "\\r").replace("\n", "\\n")
        raise InputError(one_line, source=exc.source, line=exc.line, path=exc.path) from None
    t = cols["t"]
    if t.shape[0] < 2:
        raise InputError(f"expected at least 2 samples, got {t.shape[0]}", source=src, path="t")
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        raise InputError(f"time must strictly increase: sample {k + 1} has t = {t[k]:.6g} s "
                         f"after t = {t[k - 1]:.6g} s", source=src,
                         line=_data_line(path, k), path="t")
    out = {"t": t}
    for q in QUANTITIES:
        out[q] = np.column_stack([cols[f"{j}.{q}"] for j in joint_names])
    return out


def _data_line(path: str | Path, k: int) -> int | None:
    """1-based file line of data row ``k`` (0-based, after the header; comments skipped)."""
    seen = -1
    with open(path, encoding="utf-8") as fh:
        for i, line in enumerate(fh, start=1):
            if not line.strip() or line.lstrip().startswith("#"):
                continue
            if seen == k:
                return i
            seen += 1
    return None
