"""The hand frame drawn on the bone model: what each axis of each hand's frame means on the body.

One PNG, one 3-D panel per configuration: the bones (:func:`armplan.model.bones.bone_segments`)
and, at each hand (the tool frame at the fingertips), its x axis (red, the thumb side), y axis
(green) and z axis (blue, the fingers), each 0.15 m long, and the palm normal (dashed black).
matplotlib with the Agg backend, imported on call.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from armplan.model.bones import bone_segments
from armplan.model.kinematics import fk
from armplan.model.robot import Robot

AXIS_LENGTH = 0.15
"""m: drawn length of each hand axis."""

Z_FLOOR = 0.5
"""m: lowest height drawn (the waist post below it is cut)."""


def hand_frames(robot: Robot, q_full: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per hand chain (``right``, ``left``) its tool frame (R (3, 3), p (3,) m, base frame) at
    the full configuration ``q_full`` (robot.joint_names order, rad)."""
    out = {}
    for side in ("right", "left"):
        if side in robot.chain_names:
            ch = robot.chain(side)
            T = fk(ch, np.asarray(q_full, float)[list(ch.joint_index)])
            out[side] = (T[:3, :3], T[:3, 3])
    return out


def plot_hand_frames(path: Path, robot: Robot, poses: list[tuple[str, np.ndarray]]) -> Path:
    """Write ``path`` (PNG): for each (title, q_full (nq,) rad) in ``poses`` a 3-D panel of
    the bones with both hands' frames and palm normals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from armplan.ik.axis import hand_axis

    fig = plt.figure(figsize=(5.2 * len(poses), 5.6), dpi=110)
    for k, (title, q) in enumerate(poses):
        ax = fig.add_subplot(1, len(poses), k + 1, projection="3d")
        bones = bone_segments(robot, np.asarray(q, float)[None])[0].copy()
        bones[..., 2] = np.maximum(bones[..., 2], Z_FLOOR)   # the waist post, cut at Z_FLOOR
        for s in bones:
            ax.plot(s[:, 0], s[:, 1], s[:, 2], "-o", color="0.45", lw=2.4, ms=2.5)
        for side, (R, p) in hand_frames(robot, q).items():
            ch = robot.chain(side)
            for col, colour, label in ((0, "C3", "x thumb"), (1, "C2", "y"),
                                       (2, "C0", "z fingers")):
                v = R[:, col] * AXIS_LENGTH
                ax.quiver(*p, *v, color=colour, lw=2.0, arrow_length_ratio=0.18)
                ax.text(*(p + 1.12 * v), label, color=colour, fontsize=7)
            n = R @ hand_axis(ch, "palm") * AXIS_LENGTH * 0.8
            ax.plot(*np.stack([p, p + n]).T, "--", color="k", lw=1.8)
            ax.text(*(p + 1.1 * n), "palm", color="k", fontsize=7)
            ax.text(*(p + np.array([0.0, 0.0, -0.07])), f"{side} hand", color="0.3",
                    fontsize=7, ha="center")
        ax.set_xlim(-0.35, 0.65)
        ax.set_ylim(-0.5, 0.5)
        ax.set_zlim(Z_FLOOR, 1.55)
        ax.set_box_aspect((1, 1, 1.1))
        ax.set_xlabel("x forward [m]", fontsize=7)
        ax.set_ylabel("y left [m]", fontsize=7)
        ax.set_zlabel("z up [m]", fontsize=7)
        ax.tick_params(labelsize=6)
        ax.view_init(elev=16, azim=-35)
        ax.set_title(title, fontsize=9)
    fig.suptitle("hand frames (tool frame at the fingertips): x red (thumb side), y green, "
                 "z blue (fingers), dashed: palm normal", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)
