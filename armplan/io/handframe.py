"""The hand frame in words and numbers: each hand's named axes at home and a worked example.

Computed from the robot's own kinematics (forward kinematics at home and
:func:`armplan.ik.axis.hand_axis`), so the table describes whatever robot file is loaded.
"""

from __future__ import annotations

import math

import numpy as np

from armplan.ik import solve_ik
from armplan.ik.axis import hand_axis, rotation_from_axes
from armplan.model.bones import bone_segments
from armplan.model.kinematics import fk, quat_from_matrix
from armplan.model.robot import Robot

_WORDS = {(1, 0, 0): "forward", (-1, 0, 0): "backward", (0, 1, 0): "to the robot's left",
          (0, -1, 0): "to the robot's right", (0, 0, 1): "up", (0, 0, -1): "down"}

EXAMPLE = {"fingers": [1.0, 0.0, 0.0], "palm": [0.0, 0.0, -1.0]}
"""The worked example: fingers forward, palm down (base-frame directions)."""

EXAMPLE_POINT = {"right": (0.4458, -0.2273, 1.1092), "left": (0.4458, 0.2273, 1.1092)}
"""m: where the figure puts each hand for the example (the elbow straight under the shoulder,
the forearm horizontal: the 5-DOF arm reaches that pose exactly)."""


def _axis_label(a: np.ndarray) -> str:
    i = int(np.argmax(np.abs(a)))
    return ("+" if a[i] > 0 else "-") + "xyz"[i]


def _words(v: np.ndarray) -> str:
    key = tuple(int(round(x)) for x in v)
    return _WORDS.get(key, "(" + ", ".join(f"{x:.3f}" for x in v) + ")")


def _rpy_deg(R: np.ndarray) -> list[float]:
    """URDF roll, pitch, yaw (R = Rz(y) Ry(p) Rx(r)) in degrees, rounded to 1e-6."""
    p = math.asin(max(-1.0, min(1.0, -R[2, 0])))
    r = math.atan2(R[2, 1], R[2, 2])
    y = math.atan2(R[1, 0], R[0, 0])
    return [round(math.degrees(x), 6) + 0.0 for x in (r, p, y)]


def hand_frame_table(robot: Robot) -> dict:
    """Per hand chain (``right``, ``left``): the named axes (fingers, thumb, palm, and y) in
    the hand frame and where each points at home; and the worked example's rpy and
    quaternion per hand."""
    hands, example = {}, {}
    for side in ("right", "left"):
        if side not in robot.chain_names:
            continue
        ch = robot.chain(side)
        R0 = fk(ch, np.zeros(ch.n))[:3, :3]
        axes = {}
        for name in ("fingers", "thumb", "palm"):
            a = hand_axis(ch, name)
            axes[name] = {"in_hand_frame": _axis_label(a), "at_home": _words(R0 @ a)
                          + (" (toward the body)" if name == "palm" else "")}
        axes["y"] = {"in_hand_frame": "+y", "at_home": _words(R0[:, 1])}
        hands[side] = {"tool_frame": ch.tool_name, "axes": axes}
        R = rotation_from_axes(ch, **EXAMPLE)
        q = quat_from_matrix(R)
        q = q if q[0] >= 0 else -q
        example[side] = {"rpy_deg": _rpy_deg(R),
                         "quat": [round(float(x), 6) + 0.0 for x in q],
                         "matrix": np.round(R, 12).tolist()}
    return {"hands": hands, "example": {"what": "fingers forward, palm down",
                                        "directions": EXAMPLE, "hands": example}}


def hand_frame_panels(robot: Robot, poses: list[tuple[str, np.ndarray]]) -> list[dict]:
    """The data :func:`armplan.io.plots.plot_hand_frames` draws: per (title, q_full (nq,)
    rad) the bones and each hand's frame and palm normal (base frame)."""
    panels = []
    for title, q in poses:
        q = np.asarray(q, dtype=float)
        hands = {}
        for side in ("right", "left"):
            if side in robot.chain_names:
                ch = robot.chain(side)
                T = fk(ch, q[list(ch.joint_index)])
                hands[side] = {"R": T[:3, :3], "p": T[:3, 3],
                               "palm": T[:3, :3] @ hand_axis(ch, "palm")}
        panels.append({"title": title, "bones": bone_segments(robot, q[None])[0],
                       "hands": hands})
    return panels


def example_poses(robot: Robot) -> list[tuple[str, np.ndarray]]:
    """(title, q_full) for the figure: home, and each arm (5-DOF, waist at 0) holding the
    worked example's orientation at :data:`EXAMPLE_POINT` (closed form, orientation kept)."""
    q = np.zeros(robot.nq)
    for side in ("right", "left"):
        name = f"{side}_arm"
        if name not in robot.chain_names:
            continue
        ch = robot.chain(name)
        r = solve_ik(ch, EXAMPLE_POINT[side], rotation_from_axes(ch, **EXAMPLE),
                     priority="orientation")
        q[list(ch.joint_index)] = r.q
    return [("home (q = 0)", np.zeros(robot.nq)), ("fingers forward, palm down", q)]
