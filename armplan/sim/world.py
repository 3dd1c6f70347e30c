"""The PyBullet plant: the compact one-link-per-joint URDF written from the Pinocchio model
(:func:`compact_urdf`), PyBullet's import (:func:`import_pybullet`) and the DIRECT-mode world
with its motors off and damping zeroed (:class:`PyBulletWorld`, :func:`pybullet_world`).
Gravity 9.81 m/s^2 along -z of the robot base frame.
"""

from __future__ import annotations

import os
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import numpy as np

from armplan.errors import InputError
from armplan.model.robot import Robot
from armplan.model.urdf import matrix_to_rpy
from armplan.sim.control import JointModel


GRAVITY = 9.81
"""m/s^2, along -z of the robot base frame (as the Pinocchio model)."""


# --------------------------------------------------------------------------- plant

_AXES = {"JointModelRX": "1 0 0", "JointModelRY": "0 1 0", "JointModelRZ": "0 0 1"}


def _f(x: float) -> str:
    return format(float(x) + 0.0, ".17g")


def compact_urdf(jm: JointModel, robot: Robot, limits: bool = True) -> str:
    """A URDF with one link per joint of ``jm.model`` (Pinocchio has merged the fixed links
    and any locked joints into their parents), 17 significant digits, no joint damping or
    friction (the simulation applies friction as torque). Joint limits from ``robot``;
    ``limits=False`` writes ``continuous`` joints (velocity and effort only), which PyBullet
    steps without joint-limit constraints (see :func:`simulate`)."""
    model = jm.model
    rows = {r.name: r for r in robot.joint_rows}
    out = ['<?xml version="1.0"?>', f'<robot name="{robot.name}_compact">',
           '  <link name="base_link"><inertial><origin xyz="0 0 0" rpy="0 0 0"/>'
           '<mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>'
           '</inertial></link>']
    for i in range(1, model.njoints):
        name = model.names[i]
        kind = model.joints[i].shortname()
        if kind not in _AXES:
            raise InputError(f"joint '{name}' is a {kind}; the simulation supports revolute "
                             "joints about a frame axis")
        inert = model.inertias[i]
        c = inert.lever
        I = inert.inertia
        parent = "base_link" if model.parents[i] == 0 else f"{model.names[model.parents[i]]}_body"
        M = model.jointPlacements[i]
        r, p, y = matrix_to_rpy(M.rotation)
        x = M.translation
        lim = rows[name].limits
        out.append(f'  <link name="{name}_body"><inertial><origin xyz="{_f(c[0])} {_f(c[1])} '
                   f'{_f(c[2])}" rpy="0 0 0"/><mass value="{_f(inert.mass)}"/>'
                   f'<inertia ixx="{_f(I[0, 0])}" ixy="{_f(I[0, 1])}" ixz="{_f(I[0, 2])}" '
                   f'iyy="{_f(I[1, 1])}" iyz="{_f(I[1, 2])}" izz="{_f(I[2, 2])}"/>'
                   '</inertial></link>')
        bounds = f'lower="{_f(lim.lower)}" upper="{_f(lim.upper)}" ' if limits else ""
        out.append(f'  <joint name="{name}" type="{"revolute" if limits else "continuous"}">'
                   f'<parent link="{parent}"/>'
                   f'<child link="{name}_body"/><origin xyz="{_f(x[0])} {_f(x[1])} {_f(x[2])}"'
                   f' rpy="{_f(r)} {_f(p)} {_f(y)}"/><axis xyz="{_AXES[kind]}"/>'
                   f'<limit {bounds}velocity="{_f(lim.velocity)}" effort="{_f(lim.effort)}"/>'
                   '<dynamics damping="0" friction="0"/></joint>')
    out.append("</robot>\n")
    return "\n".join(out)


def import_pybullet():
    """``import pybullet``, without the build banner it writes to stderr (fd 2) on import."""
    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            import pybullet  # heavy: pybullet; its banner silenced
    finally:
        os.dup2(saved, 2)
        os.close(saved)
    return pybullet


class PyBulletWorld:
    """A PyBullet DIRECT client holding one fixed-base body, set up as the module describes.

    ``joint_index`` are PyBullet joint indices of ``joint_names`` (the order of every state
    and torque vector here); PyBullet's indices count fixed joints too.
    """

    def __init__(self, urdf: str, joint_names: tuple[str, ...], dt: float = 1e-3) -> None:
        p = import_pybullet()

        self.p = p
        self.dt = dt
        self.urdf = urdf
        self.cid = p.connect(p.DIRECT)
        try:
            with tempfile.TemporaryDirectory(prefix="armplan-urdf-") as tmp:
                path = Path(tmp) / "robot.urdf"
                path.write_text(urdf, encoding="utf-8")
                self.body = p.loadURDF(str(path), useFixedBase=True,
                                       flags=p.URDF_USE_INERTIA_FROM_FILE,
                                       physicsClientId=self.cid)
            p.setGravity(0.0, 0.0, -GRAVITY, physicsClientId=self.cid)
            p.setTimeStep(dt, physicsClientId=self.cid)
            nj = p.getNumJoints(self.body, physicsClientId=self.cid)
            by_name = {}
            self.movable: list[int] = []
            for j in range(nj):
                info = p.getJointInfo(self.body, j, physicsClientId=self.cid)
                by_name[info[1].decode()] = j
                if info[2] != p.JOINT_FIXED:
                    self.movable.append(j)
            missing = [n for n in joint_names if n not in by_name]
            if missing:
                raise InputError(f"joint(s) {', '.join(missing)} not in the URDF")
            self.joint_names = tuple(joint_names)
            self.joint_index = [by_name[n] for n in joint_names]
            for j in range(-1, nj):
                p.changeDynamics(self.body, j, linearDamping=0.0, angularDamping=0.0,
                                 jointDamping=0.0, physicsClientId=self.cid)
            p.setJointMotorControlArray(self.body, self.movable, p.VELOCITY_CONTROL,
                                        forces=[0.0] * len(self.movable),
                                        physicsClientId=self.cid)
        except BaseException:
            p.disconnect(physicsClientId=self.cid)
            raise

    def reset(self, q: np.ndarray, qd: np.ndarray) -> None:
        """Set the joints (``joint_names`` order) to q (rad) and qd (rad/s)."""
        for j, a, v in zip(self.joint_index, q, qd):
            self.p.resetJointState(self.body, j, float(a), float(v), physicsClientId=self.cid)

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """q (rad), qd (rad/s) in ``joint_names`` order."""
        st = self.p.getJointStates(self.body, self.joint_index, physicsClientId=self.cid)
        return np.array([s[0] for s in st]), np.array([s[1] for s in st])

    def close(self) -> None:
        if self.cid is not None and self.p.isConnected(self.cid):
            self.p.disconnect(physicsClientId=self.cid)
        self.cid = None


@contextmanager
def pybullet_world(urdf: str, joint_names, dt: float = 1e-3) -> Iterator[PyBulletWorld]:
    """A :class:`PyBulletWorld`, disconnected on exit."""
    w = PyBulletWorld(urdf, tuple(joint_names), dt)
    try:
        yield w
    finally:
        w.close()
