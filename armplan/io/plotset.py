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


class PlotFolder:
    """The files of an output folder that the plots read, each read and checked once, when
    first needed (a one-line InputError names the file and what is wrong).

    It pickles as its path and frame count only: handed to a plot worker process, the worker
    reads the files itself (the caller does not spend its time reading them back)."""

    def __init__(self, out: Path, frames: int) -> None:
        self.out = Path(out)
        self.frames = check_frames(frames)
        self._cache: dict[str, object] = {}

    def __getstate__(self) -> dict:
        return {"out": self.out, "frames": self.frames}

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["out"], state["frames"])

    def _once(self, key: str, make: Callable[[], object]):
        if key not in self._cache:
            self._cache[key] = make()
        return self._cache[key]

    @property
    def summary(self) -> dict:
        return self._once("summary", lambda: read_summary(self.out / "summary.json"))

    @property
    def joints(self) -> list[str]:
        return self.summary["joints"]

    @property
    def hands(self) -> list[str]:
        return self.summary["hands"]

    @property
    def table(self) -> dict[str, np.ndarray]:
        """trajectory.csv's columns: t, per joint q, qd, qdd, tau, per hand x, y, z."""
        need = ["t"] + [f"{j}.{q}" for j in self.joints for q in ("q", "qd", "qdd", "tau")] + \
            [f"{h}.{a}" for h in self.hands for a in "xyz"]
        return self._once("table", lambda: _columns(self.out / "trajectory.csv", need))

    @property
    def robot(self):
        """The summary's robot, checked to have every joint the summary names."""
        def load():
            robot = robot_of_summary(self.summary, self.out)
            for j in list(self.joints) + list(self.summary.get("fixed_joints", {})):
                if j not in robot.joint_names:
                    raise _bad(self.out / "summary.json",
                               f"joint '{j}' is not a joint of robot '{robot.name}' (a summary "
                               "of another robot?)")
            return robot
        return self._once("robot", load)

    @property
    def sim(self) -> dict[str, np.ndarray] | None:
        """sim.csv's columns (t, per joint e and tau, the hands), None without sim.csv."""
        def load():
            if not (self.out / "sim.csv").exists():
                return None
            joints, hands = self.joints, self.hands
            return _columns(self.out / "sim.csv",
                            ["t"] + [f"{j}.{q}" for j in joints for q in ("e", "tau")],
                            [f"{p}.{a}" for h in hands for p in (h, f"{h}_d") for a in "xyz"] +
                            [f"{p}.{a}" for p in ("hand", "hand_d") for a in "xyz"])
        return self._once("sim", load)

    @property
    def collision(self):
        """The summary's CollisionModel, None without a collision section."""
        def load():
            # heavy: pinocchio and coal (the collision package)
            from armplan.collision.outline import summary_model

            return summary_model(self.summary, self.robot)
        return self._once("collision", load)

    def check(self) -> None:
        """Read and check every file now (what the figures read, before any is drawn)."""
        self.table, self.robot, self.sim  # noqa: B018 - read for their checks

    def full_q(self, idx: np.ndarray | None = None) -> np.ndarray:
        """(len(idx), nq) configurations of the whole robot at the samples ``idx`` (all when
        None): the trajectory's joints, the fixed ones at their values."""
        robot, tab = self.robot, self.table
        names = robot.joint_names
        n = tab["t"].shape[0] if idx is None else len(idx)
        Q = np.zeros((n, robot.nq))
        for j in self.joints:
            Q[:, names.index(j)] = tab[f"{j}.q"] if idx is None else tab[f"{j}.q"][idx]
        for j, v in self.summary.get("fixed_joints", {}).items():
            Q[:, names.index(j)] = float(v)
        return Q

    def hand_xyz(self) -> dict[str, np.ndarray]:
        tab = self.table
        return {h: np.column_stack([tab[f"{h}.{a}"] for a in "xyz"]) for h in self.hands}


JOINT_FIGURES = (("q", "rad", "lower", "upper"), ("qd", "rad/s", "velocity", None),
                 ("qdd", "rad/s^2", "acceleration", None), ("tau", "N m", "effort", None))
"""The joint figures: quantity, unit, and the limit keys of summary.json (lower and upper, or
the symmetric bound)."""

JOINT_JOBS = (("q", "qd", "qdd", "tau"),)
"""The joint figures as one job: one figure built and updated from quantity to quantity
(~0.15 s less CPU than two jobs of two; the other worker draws the other figures meanwhile)."""


def draw_joints(folder: PlotFolder, pdir: Path, quantities: tuple[str, ...]) -> list[Path]:
    """q, qd, qdd and/or tau against their limits (``quantities``, in this order)."""
    tab, lim, joints = folder.table, folder.summary["limits"], folder.joints
    out = folder.out
    figures = []
    for qty, unit, lo_key, hi_key in JOINT_FIGURES:
        if qty not in quantities:
            continue
        vals = np.column_stack([tab[f"{j}.{qty}"] for j in joints])
        num = lambda j, k: _number(lim[j][k], out, k)  # noqa: E731 (checked already)
        if hi_key:
            lo = np.array([num(j, lo_key) for j in joints])
            hi = np.array([num(j, hi_key) for j in joints])
        else:
            hi = np.array([num(j, lo_key) for j in joints])
            lo = -hi
        figures.append((pdir / f"{qty}.png", tab["t"], vals, joints, qty, unit, lo, hi))
    return plots.plot_joint_quantities(figures)


def draw_hand_path(folder: PlotFolder, pdir: Path) -> Path:
    """The 3-D hand path with the waypoints, and the hand speed."""
    waypoints = {h: np.array(w, dtype=float)
                 for h, w in folder.summary.get("waypoints", {}).items()}
    path = folder.summary.get("path", {})
    return plots.plot_hand_path(pdir / "hand_path.png", folder.hand_xyz(), waypoints,
                                folder.table["t"],
                                float(path.get("max_position_deviation_m", 0.0)),
                                float(path.get("tolerance_position_m", 1e-3)))


def draw_bones(folder: PlotFolder, pdir: Path) -> Path:
    """The bone frames (with the collision shapes' outlines when the summary has them)."""
    # heavy: pinocchio and coal (the collision package)
    from armplan.collision.outline import frame_outlines

    t = folder.table["t"]
    idx = np.linspace(0, len(t) - 1, folder.frames).round().astype(int)
    q_full = folder.full_q(idx)
    cm = folder.collision
    return plots.plot_bone_frames(pdir / "bones.png", bone_segments(folder.robot, q_full),
                                  t[idx], folder.hand_xyz(),
                                  frame_outlines(cm, q_full) if cm else None)


def draw_clearance(folder: PlotFolder, pdir: Path) -> Path | None:
    """The smallest clearance over time; None (no figure) without a collision model."""
    # heavy: pinocchio and coal (the collision package)
    from armplan.collision.outline import clearance_series

    cm = folder.collision
    if cm is None:
        return None
    return plots.plot_clearance(pdir / "clearance.png", folder.table["t"],
                                clearance_series(cm, folder.full_q()), cm.margin)


def draw_tracking(folder: PlotFolder, pdir: Path) -> Path | None:
    """The tracking errors and torques of sim.csv; None (no figure) without sim.csv."""
    if folder.sim is None:
        return None
    fn, args = _sim_plot(folder.sim, pdir, folder.summary, folder.joints)
    return fn(*args)


TRAJECTORY_JOBS: tuple[tuple[Callable[..., object], tuple], ...] = (
    *((draw_joints, (q,)) for q in JOINT_JOBS), (draw_bones, ()), (draw_hand_path, ()),
    (draw_clearance, ()))
"""The figures drawn from trajectory.csv and summary.json alone (function, extra arguments),
the most expensive first; :data:`SIM_JOBS` need sim.csv too."""

ORDER = ("q", "qd", "qdd", "tau", "hand_path", "bones", "clearance", "tracking")
"""The order of the figures' paths as :func:`make_plots` returns them."""

SIM_JOBS: tuple[tuple[Callable[..., object], tuple], ...] = ((draw_tracking, ()),)


def prepare_figures(executor, joints: int, frames: int) -> None:
    """Have ``executor``'s workers build the skeletons of the figures of a plan of ``joints``
    moving joints and ``frames`` bone frames (clamped to [2, MAX_FRAMES]) while the planner
    works (:meth:`armplan.io.plotpool.WarmPool.prepare`; nothing for an executor without
    it). The figures drawn later are the same either way."""
    prepare = getattr(executor, "prepare", None)
    if prepare is not None:
        prepare(plots.build_skeletons, int(joints), min(max(int(frames), 2), MAX_FRAMES))


class PendingPlots:
    """Figures handed to an executor (or drawn at once without one); :meth:`wait` gives their
    paths in the order the jobs were given."""

    def __init__(self) -> None:
        self._made: list = []

    def submit(self, folder: PlotFolder, pdir: Path, jobs, executor=None) -> "PendingPlots":
        for fn, extra in jobs:
            if executor is None:
                self._made.append(fn(folder, pdir, *extra))
            else:
                self._made.append(executor.submit(fn, folder, pdir, *extra))
        return self

    def wait(self) -> list[Path]:
        made = [m.result() if hasattr(m, "result") else m for m in self._made]
        flat = [p for m in made if m is not None for p in (m if isinstance(m, list) else [m])]
        return sorted(flat, key=lambda p: ORDER.index(p.stem))


def make_plots(out_dir: str | Path, frames: int = 8, executor=None) -> list[Path]:
    """Draw every plot of the output folder ``out_dir`` into ``out_dir/plots``.

    The files are checked first (a one-line InputError names the file and what is wrong), the
    plots are drawn into a folder beside ``plots/`` and renamed into place at the end: a
    failure or an interrupt leaves the old ``plots/`` (or none), never a partial one.
    ``executor`` (a :class:`concurrent.futures.Executor`, e.g. from
    :func:`armplan.io.plotpool.plot_pool`): each figure is a task for its workers, the most
    expensive first, and the workers read the files themselves; None: one after the other in
    this process. The same files (and the same list, in the same order) either way.
    """
    out = Path(out_dir)
    frames = check_frames(frames)
    check_folder(out)
    folder = PlotFolder(out, frames)
    if executor is None:
        folder.check()
    else:
        folder.summary  # noqa: B018 - the workers read the rest (and report what is wrong)
    check_destination(out / "plots", folder=True, option="DIR")
    with atomic_dir(out / "plots", option="DIR") as pdir:
        made = PendingPlots().submit(folder, pdir, TRAJECTORY_JOBS + SIM_JOBS,
                                     executor).wait()
    return [out / "plots" / p.name for p in made]


def check_folder(out: Path) -> None:
    """A one-line InputError unless ``out`` is an armplan output folder."""
    if not out.is_dir():
        raise InputError("not a folder" if out.exists() else "folder not found",
                         source=str(out))
    if not (out / "trajectory.csv").exists() or not (out / "summary.json").exists():
        raise InputError("not an armplan output folder (needs trajectory.csv and summary.json)",
                         source=str(out))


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
