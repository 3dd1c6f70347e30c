"""The robot as a chain of bones (the paper's Fig. 8): line segments from the kinematics."""

from __future__ import annotations

import numpy as np

from armplan.model.kinematics import fk_frames
from armplan.model.robot import Robot


def bone_names(robot: Robot) -> list[str]:
    """Names of the bones :func:`bone_segments` returns, in its order."""
    names = ["waist_post"]
    sides = [s for s in ("right", "left") if s in robot.chain_names]
    for side in sides:
        names += [f"{side}_upper_arm", f"{side}_forearm"]
    if len(sides) == 2:
        names += ["shoulders", "torso"]
    return names


def bone_segments(robot: Robot, q_full: np.ndarray) -> np.ndarray:
    """Bones of the humanoid for configurations of all robot joints.

    q_full: (F, nq) rad in ``robot.joint_names`` order. Returns (F, S, 2, 3) segments in m in
    the robot base frame: waist post, torso, shoulder line, and per arm upper arm and
    forearm + hand (named by :func:`bone_names`). Chains named ``right``/``left`` are used when
    present.
    """
    q_full = np.atleast_2d(np.asarray(q_full, dtype=float))
    F = q_full.shape[0]
    segs = []
    waist_point = np.broadcast_to(robot.mount[:3, 3], (F, 3))
    floor = waist_point * np.array([1.0, 1.0, 0.0])
    segs.append((floor, waist_point))
    shoulders = []
    for side in ("right", "left"):
        if side not in robot.chain_names:
            continue
        chain = robot.chain(side)
        R, p = fk_frames(chain, q_full[:, list(chain.joint_index)])
        # frames: ... shoulder joints share the shoulder point, elbow joints the elbow point.
        arm = [i for i, r in enumerate(chain.joint_rows) if not r.name.startswith("waist")]
        shoulder = p[:, arm[0]]
        elbow = p[:, arm[3]] if len(arm) >= 4 else p[:, arm[-1]]
        hand = p[:, -1]
        shoulders.append(shoulder)
        segs.append((shoulder, elbow))
        segs.append((elbow, hand))
    if len(shoulders) == 2:
        segs.append((shoulders[0], shoulders[1]))
        mid = (shoulders[0] + shoulders[1]) / 2
        segs.append((waist_point, mid))
    out = np.stack([np.stack([a, b], axis=1) for a, b in segs], axis=1)
    return out
