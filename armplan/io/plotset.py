"""The plots of an output folder, made from the files in it (so ``armplan plot DIR`` and
``armplan plan`` draw exactly the same thing).

Reads ``trajectory.csv``, ``summary.json`` and, when present, ``sim.csv``; writes
``plots/*.png``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable

import numpy as np

from armplan.errors import InputError
from armplan.io import plots
from armplan.io.export import atomic_dir, check_destination
from armplan.io.tables import read_csv_columns
from armplan.io.yamlio import read_text
from armplan.model.bones import bone_segments
from armplan.model.robot import load_robot

MAX_FRAMES = 24
"""Most stick-figure frames drawn (the bone figure widens with each: 24 frames take about 10 s
more than the default 8 on a loaded 2-core machine; 200 did not finish in 120 s)."""

MAX_SUMMARY_BYTES = 20_000_000
"""Largest summary.json read (the reach example's is 15 kB)."""


def check_frames(frames: int, source: str = "<command line>", path: str = "--frames") -> int:
    """``frames`` if it is a whole number in [2, MAX_FRAMES], else a one-line InputError."""
    if isinstance(frames, bool) or not isinstance(frames, int) or not 2 <= frames <= MAX_FRAMES:
        raise InputError(f"expected a whole number of frames from 2 to {MAX_FRAMES}, got "
                         f"{frames!r}", source=source, path=path)
    return frames


def _bad(path: Path, what: str) -> InputError:
    return InputError(what, source=str(path))


def _number(x, path: Path, key: str) -> float:
    """A JSON number (null: no limit, NaN) or a one-line InputError naming the key."""
    if x is None:
        return float("nan")
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise _bad(path, f"{key}: expected a number, got {type(x).__name__} {x!r:.40}")
    return float(x)


def _names(x, path: Path, key: str, allow_empty: bool = False) -> list[str]:
    if not isinstance(x, list) or not all(isinstance(n, str) for n in x) or \
            (not x and not allow_empty):
        raise _bad(path, f"{key}: expected a list of names, got {type(x).__name__} {x!r:.60}")
    return x


def read_summary(path: Path) -> dict:
    """summary.json as written by ``armplan plan``, checked for what the plots read (joints,
    limits of each, hands; optional waypoints, path, fixed joints): a one-line InputError
    naming the file and the key otherwise."""
    text = read_text(path, max_bytes=MAX_SUMMARY_BYTES)
    if not text.strip():
        raise _bad(path, "empty file (expected armplan plan's JSON summary)")
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON: {exc.msg} (column {exc.colno})", source=str(path),
                         line=exc.lineno) from None
    except RecursionError:
        raise _bad(path, "not valid JSON: nested too deeply") from None
    if not isinstance(doc, dict):
        raise _bad(path, f"expected a JSON object (armplan plan's summary), got "
                         f"{type(doc).__name__}")
    for key in ("joints", "limits", "hands"):
        if key not in doc:
            raise _bad(path, f"missing key '{key}' (not a summary written by armplan plan?)")
    joints = _names(doc["joints"], path, "joints")
    if len(set(joints)) != len(joints):
        raise _bad(path, "joints: a joint is named twice")
    _names(doc["hands"], path, "hands", allow_empty=True)
    lim = doc["limits"]
    if not isinstance(lim, dict):
        raise _bad(path, f"limits: expected an object, got {type(lim).__name__}")
    for j in joints:
        if not isinstance(lim.get(j), dict):
            raise _bad(path, f"limits.{j}: missing (every joint needs its limits)")
        for k in ("lower", "upper", "velocity", "acceleration", "effort"):
            if k not in lim[j]:
                raise _bad(path, f"limits.{j}.{k}: missing")
            _number(lim[j][k], path, f"limits.{j}.{k}")
    for key in ("waypoints", "path", "fixed_joints", "simulation"):
        if key in doc and not isinstance(doc[key], dict):
            raise _bad(path, f"{key}: expected an object, got {type(doc[key]).__name__}")
    for h, w in doc.get("waypoints", {}).items():
        try:
            arr = np.array(w, dtype=float)
        except (TypeError, ValueError):
            arr = np.zeros((0,))
        if arr.ndim != 2 or arr.shape[1] != 3 or not np.all(np.isfinite(arr)):
            raise _bad(path, f"waypoints.{h}: expected a list of [x, y, z] positions")
    for k in ("max_position_deviation_m", "tolerance_position_m"):
        if k in doc.get("path", {}):
            _number(doc["path"][k], path, f"path.{k}")
    for j, v in doc.get("fixed_joints", {}).items():
        _number(v, path, f"fixed_joints.{j}")
    for k in ("robot", "robot_file"):
        if doc.get(k) is not None and not isinstance(doc[k], str):
            raise _bad(path, f"{k}: expected a name or a file path")
    return doc


def _columns(path: Path, names: list[str], optional: list[str] | None = None
             ) -> dict[str, np.ndarray]:
    """The named columns of a CSV the summary describes; a one-line InputError naming the file
    (missing columns are said to come from a summary of another plan)."""
    try:
        cols = read_csv_columns(path, names, optional)
    except InputError as exc:
        if exc.message.startswith("missing column(s)"):
            missing = exc.message.split(";")[0][len("missing column(s) "):].split(", ")
            missing = ", ".join(missing[:4]) + (f" and {len(missing) - 4} more"
                                                if len(missing) > 4 else "")
            raise InputError(f"missing column(s) {missing} that summary.json names (a summary "
                             "of another plan?)", source=exc.source, line=exc.line) from None
        raise
    if cols[names[0]].shape[0] < 2:
        raise _bad(path, "expected at least 2 samples")
    return cols


def robot_of_summary(summary: dict, out: Path):
    """The summary's robot: a robot file is resolved against the output folder (where
    ``armplan plan`` writes it relative to), then as given; else the bundled name."""
    f = summary.get("robot_file")
    if f:
        p = Path(f)
        if not p.is_absolute() and (out / p).exists():
            p = out / p
        return load_robot(str(p))
    return load_robot(summary.get("robot") or None)


def make_plots(out_dir: str | Path, frames: int = 8, executor=None) -> list[Path]:
    """Draw every plot of the output folder ``out_dir`` into ``out_dir/plots``.

    The files are checked first (a one-line InputError names the file and what is wrong), the
    plots are drawn into a folder beside ``plots/`` and renamed into place at the end: a
    failure or an interrupt leaves the old ``plots/`` (or none), never a partial one.
    ``executor`` (a :class:`concurrent.futures.Executor`, e.g. from
    :func:`armplan.io.plotpool.plot_pool`): each figure is a task for its workers, the most
    expensive first; None: one after the other in this process. The same files (and the same
    list, in the same order) either way.
    """
    frames = check_frames(frames)
    out = Path(out_dir)
    if not out.is_dir():
        raise InputError("not a folder" if out.exists() else "folder not found",
                         source=str(out))
    if not (out / "trajectory.csv").exists() or not (out / "summary.json").exists():
        raise InputError("not an armplan output folder (needs trajectory.csv and summary.json)",
                         source=str(out))
    summary = read_summary(out / "summary.json")
    joints, lim, hands_ = summary["joints"], summary["limits"], summary["hands"]
    need = ["t"] + [f"{j}.{q}" for j in joints for q in ("q", "qd", "qdd", "tau")] + \
        [f"{h}.{a}" for h in hands_ for a in "xyz"]
    tab = _columns(out / "trajectory.csv", need)
    robot = robot_of_summary(summary, out)
    names = robot.joint_names
    for j in list(joints) + list(summary.get("fixed_joints", {})):
        if j not in names:
            raise _bad(out / "summary.json", f"joint '{j}' is not a joint of robot "
                                             f"'{robot.name}' (a summary of another robot?)")
    sim = None
    if (out / "sim.csv").exists():
        sim = _columns(out / "sim.csv", ["t"] + [f"{j}.{q}" for j in joints for q in ("e", "tau")],
                       [f"{p}.{a}" for h in hands_ for p in (h, f"{h}_d") for a in "xyz"] +
                       [f"{p}.{a}" for p in ("hand", "hand_d") for a in "xyz"])
    check_destination(out / "plots", folder=True, option="DIR")
    t = tab["t"]
    jobs: list[tuple[Callable[..., Path | list[Path]], tuple]] = []  # (function, arguments)
    spec = [("q", "rad", "lower", "upper"), ("qd", "rad/s", "velocity", None),
            ("qdd", "rad/s^2", "acceleration", None), ("tau", "N m", "effort", None)]
    with atomic_dir(out / "plots", option="DIR") as pdir:
        hands = {h: np.column_stack([tab[f"{h}.{a}"] for a in "xyz"]) for h in hands_}
        joint_figs: list[tuple] = []  # q, qd, qdd, tau: one job, one figure updated
        for qty, unit, lo_key, hi_key in spec:
            vals = np.column_stack([tab[f"{j}.{qty}"] for j in joints])
            num = lambda j, k: _number(lim[j][k], out, k)  # noqa: E731 (checked already)
            if hi_key:
                lo = np.array([num(j, lo_key) for j in joints])
                hi = np.array([num(j, hi_key) for j in joints])
            else:
                hi = np.array([num(j, lo_key) for j in joints])
                lo = -hi
            joint_figs.append((pdir / f"{qty}.png", t, vals, joints, qty, unit, lo, hi))
        jobs.append((plots.plot_joint_quantities, (joint_figs,)))
        waypoints = {h: np.array(w, dtype=float)
                     for h, w in summary.get("waypoints", {}).items()}
        path = summary.get("path", {})
        jobs.append((plots.plot_hand_path, (pdir / "hand_path.png", hands, waypoints, t,
                                            float(path.get("max_position_deviation_m", 0.0)),
                                            float(path.get("tolerance_position_m", 1e-3)))))
        idx = np.linspace(0, len(t) - 1, frames).round().astype(int)
        q_full = np.zeros((len(idx), robot.nq))
        for j in joints:
            q_full[:, names.index(j)] = tab[f"{j}.q"][idx]
        for j, v in summary.get("fixed_joints", {}).items():
            q_full[:, names.index(j)] = float(v)
        # heavy: pinocchio and coal (the collision package)
        # heavy: pinocchio and coal (the collision package)
        # heavy: pinocchio and coal (the collision package)
        from armplan.collision.outline import (clearance_series, frame_outlines,
                                               summary_model)

        cm = summary_model(summary, robot)
        jobs.append((plots.plot_bone_frames, (pdir / "bones.png", bone_segments(robot, q_full),
                                              t[idx], hands,
                                              frame_outlines(cm, q_full) if cm else None)))
        if cm is not None:
            q_all = np.zeros((len(t), robot.nq))
            for j in joints:
                q_all[:, names.index(j)] = tab[f"{j}.q"]
            for j, v in summary.get("fixed_joints", {}).items():
                q_all[:, names.index(j)] = float(v)
            jobs.append((plots.plot_clearance, (pdir / "clearance.png", t,
                                                clearance_series(cm, q_all), cm.margin)))
        if sim is not None:
            jobs.append(_sim_plot(sim, pdir, summary, joints))
        if executor is None:
            made = [fn(*args) for fn, args in jobs]
        else:  # the joint figures and the bone frames (the most expensive) first
            first = (plots.plot_joint_quantities, plots.plot_bone_frames)
            order = sorted(range(len(jobs)), key=lambda i: jobs[i][0] not in first)
            futures = {i: executor.submit(jobs[i][0], *jobs[i][1]) for i in order}
            made = [futures[i].result() for i in range(len(jobs))]
    flat = [p for m in made for p in (m if isinstance(m, list) else [m])]  # the usual order
    return [out / "plots" / p.name for p in flat]


def _sim_plot(sim: dict[str, np.ndarray], pdir: Path, summary: dict, joints: list[str]
              ) -> tuple[Callable[..., Path], tuple]:
    t = sim["t"]
    e = np.column_stack([sim[f"{j}.e"] for j in joints])
    tau = np.column_stack([sim[f"{j}.tau"] for j in joints])
    effort = np.array([_number(summary["limits"][j]["effort"], pdir, "effort")
                       for j in joints])
    hand_err = {}
    for h in summary["hands"]:
        # sim.csv names the hand of a single chain "hand" (desired: "hand_d").
        for pre, pre_d in ((h, f"{h}_d"), ("hand", "hand_d")):
            if f"{pre}.x" in sim and f"{pre_d}.x" in sim:
                d = np.column_stack([sim[f"{pre}.{a}"] - sim[f"{pre_d}.{a}"] for a in "xyz"])
                hand_err[h] = 1e3 * np.linalg.norm(d, axis=1)
                break
    sim_s = summary.get("simulation", {})
    results = sim_s.get("results", {})
    first = next(iter(results), "") if isinstance(results, dict) else ""
    title = (f"tracking in PyBullet: {first}, plant vs model: "
             f"{sim_s.get('mismatch_text', 'see summary.json')}")
    return plots.plot_tracking, (pdir / "tracking.png", t, e, joints, hand_err, tau, effort,
                                 title)
