"""The plots of an output folder, made from the files in it (so ``armplan plot DIR`` and
``armplan plan`` draw exactly the same thing).

Reads ``trajectory.csv``, ``summary.json`` and, when present, ``sim.csv``; writes
``plots/*.png``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from armplan.errors import InputError
from armplan.io.tables import read_csv_columns


def _read_table(path: Path) -> dict[str, np.ndarray]:
    import csv

    with open(path, encoding="utf-8") as f:
        header = next(csv.reader(f))
    names = [h.split("[")[0].strip() for h in header]
    return read_csv_columns(path, names)


def make_plots(out_dir: str | Path, frames: int = 8) -> list[Path]:
    """Draw every plot of the output folder ``out_dir`` into ``out_dir/plots``."""
    from armplan.io import plots
    from armplan.model.bones import bone_segments
    from armplan.model.robot import load_robot

    out = Path(out_dir)
    if not (out / "trajectory.csv").exists() or not (out / "summary.json").exists():
        raise InputError("not an armplan output folder (needs trajectory.csv and summary.json)",
                         source=str(out))
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    tab = _read_table(out / "trajectory.csv")
    joints = summary["joints"]
    lim = summary["limits"]
    t = tab["t"]
    pdir = out / "plots"
    pdir.mkdir(exist_ok=True)
    made = []
    spec = [("q", "rad", "lower", "upper"), ("qd", "rad/s", "velocity", None),
            ("qdd", "rad/s^2", "acceleration", None), ("tau", "N m", "effort", None)]
    for qty, unit, lo_key, hi_key in spec:
        vals = np.column_stack([tab[f"{j}.{qty}"] for j in joints])
        if hi_key:
            lo = np.array([lim[j][lo_key] for j in joints])
            hi = np.array([lim[j][hi_key] for j in joints])
        else:
            hi = np.array([lim[j][lo_key] for j in joints])
            lo = -hi
        made.append(plots.plot_joint_quantity(pdir / f"{qty}.png", t, vals, joints, qty, unit,
                                              lo, hi))
    hands = {h: np.column_stack([tab[f"{h}.{a}"] for a in "xyz"]) for h in summary["hands"]}
    waypoints = {h: np.array(w) for h, w in summary.get("waypoints", {}).items()}
    path = summary.get("path", {})
    made.append(plots.plot_hand_path(pdir / "hand_path.png", hands, waypoints, t,
                                     float(path.get("max_position_deviation_m", 0.0)),
                                     float(path.get("tolerance_position_m", 1e-3))))
    robot = load_robot(summary.get("robot_file") or summary.get("robot") or None)
    idx = np.linspace(0, len(t) - 1, max(frames, 2)).round().astype(int)
    q_full = np.zeros((len(idx), robot.nq))
    names = robot.joint_names
    for j in joints:
        q_full[:, names.index(j)] = tab[f"{j}.q"][idx]
    for j, v in summary.get("fixed_joints", {}).items():
        q_full[:, names.index(j)] = v
    made.append(plots.plot_bone_frames(pdir / "bones.png", bone_segments(robot, q_full), t[idx],
                                       hands))
    if (out / "sim.csv").exists():
        made.extend(_sim_plots(out, pdir, summary, joints))
    return made


def _sim_plots(out: Path, pdir: Path, summary: dict, joints: list[str]) -> list[Path]:
    from armplan.io import plots

    sim = _read_table(out / "sim.csv")
    t = sim["t"]
    e = np.column_stack([sim[f"{j}.e"] for j in joints])
    tau = np.column_stack([sim[f"{j}.tau"] for j in joints])
    effort = np.array([summary["limits"][j]["effort"] for j in joints])
    hand_err = {}
    for h in summary["hands"]:
        # sim.csv names the hand of a single chain "hand" (desired: "hand_d").
        for pre, pre_d in ((h, f"{h}_d"), ("hand", "hand_d")):
            if f"{pre}.x" in sim and f"{pre_d}.x" in sim:
                d = np.column_stack([sim[f"{pre}.{a}"] - sim[f"{pre_d}.{a}"] for a in "xyz"])
                hand_err[h] = 1e3 * np.linalg.norm(d, axis=1)
                break
    sim_s = summary.get("simulation", {})
    first = next(iter(sim_s.get("results", {})), "")
    title = (f"tracking in PyBullet: {first}, plant vs model: "
             f"{sim_s.get('mismatch_text', 'see summary.json')}")
    return [plots.plot_tracking(pdir / "tracking.png", t, e, joints, hand_err, tau, effort,
                                title)]
