"""Contacts in PyBullet during the simulation: a contact world beside the plant, queried at
every simulation step with the plant's state at that step.

The plant (:mod:`armplan.sim.world`) is the compact one-link-per-joint body without shapes,
so that the dynamics are the model's; the contacts are found in a second DIRECT world (the
*contact world*) holding the robot with its collision geometry (``robot_urdf(geometry=True)``,
with the payload link and the held object), and the obstacles as the links of one static body
(:func:`scene_urdf`). Self-collision is on, and every link pair is filtered explicitly: on
where the link pair holds a checked shape pair of the collision model, off otherwise (the
robot file's allowed pairs, pairs on one body). At each step ``k`` of the stepping loop, the
simulated joints of the contact world are set to the plant's q_k (the other joints stay at the
start), Bullet's collision detection runs and a contact is a point with a negative contact
distance (penetration) between a checked link pair. The Python loops call
:meth:`ContactWorld.check`; the C loop (``_fastsim.c``) does the same calls through PyBullet's
C API on its own copy of the same world (:meth:`ContactWorld.c_args`), and reports the same
figures (tested).

How often: every step (``every = 1``, 1 ms by default), so the states checked are the states
simulated; ``every = k`` checks one step in k (reported as such).
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from armplan.model.shapes import Shape
from armplan.model.urdf_shapes import geometry_xml
from armplan.sim.world import import_pybullet


@dataclass
class ContactReport:
    """``samples``: simulation steps checked (one every ``every`` steps of ``dt`` s);
    ``contact_samples``: of those, steps with at least one contact; ``per_pair``: link pair
    (shape names) -> steps in contact; ``first``: (pair, t s) of the first contact or None;
    ``deepest_m``: the most negative contact distance (m); ``stepper``: the loop that checked
    (``python`` or ``c``)."""

    samples: int
    contact_samples: int = 0
    per_pair: dict[str, int] = field(default_factory=dict)
    first: tuple[str, float] | None = None
    deepest_m: float = 0.0
    every: int = 1
    dt: float = 1e-3
    stepper: Literal["python", "c"] = "python"

    def as_dict(self) -> dict:
        return {"engine": "pybullet", "checked": "during the simulation, the plant's state "
                f"every {self.every} step(s) of {self.dt:g} s",
                "stepper": self.stepper, "every_steps": self.every,
                "samples": self.samples,
                "contact_samples": self.contact_samples, "per_pair": self.per_pair,
                "first_pair": self.first[0] if self.first else None,
                "first_time_s": self.first[1] if self.first else None,
                "deepest_m": self.deepest_m}

    @property
    def failures(self) -> list[str]:
        if not self.first:
            return []
        return [f"pybullet: {self.contact_samples} of {self.samples} simulated steps in "
                f"contact, first {self.first[0]} at t = {self.first[1]:.3f} s (deepest "
                f"{1e3 * -self.deepest_m:.1f} mm)"]


def collision_shape(pb, cid: int, s: Shape) -> int:
    """A PyBullet collision shape of the same kind and size as ``s`` (a half-space: a plane
    with normal +z), in the shape's own frame."""
    if s.kind == "box":
        return pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[x / 2 for x in s.size],
                                       physicsClientId=cid)
    if s.kind == "sphere":
        return pb.createCollisionShape(pb.GEOM_SPHERE, radius=s.radius, physicsClientId=cid)
    if s.kind == "capsule":
        return pb.createCollisionShape(pb.GEOM_CAPSULE, radius=s.radius, height=s.length,
                                       physicsClientId=cid)
    if s.kind == "cylinder":
        return pb.createCollisionShape(pb.GEOM_CYLINDER, radius=s.radius, height=s.length,
                                       physicsClientId=cid)
    return pb.createCollisionShape(pb.GEOM_PLANE, planeNormal=[0, 0, 1], physicsClientId=cid)


HALFSPACE_BOX_M = (200.0, 200.0, 100.0)
"""A half-space obstacle in the scene URDF: a box this large (m) under its plane (URDF has no
half-space; within 50 m of the robot the two are the same solid)."""


def scene_urdf(obstacles: list[Shape] | tuple[Shape, ...]) -> str:
    """The obstacles as the links of one fixed URDF body (link name = obstacle name, each on a
    fixed joint at the base frame; no mass), standard URDF geometry (capsules as a cylinder
    and two spheres, half-spaces as :data:`HALFSPACE_BOX_M` boxes)."""
    zero = ('<inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0"/>'
            '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>')
    out = ['<?xml version="1.0"?>', '<robot name="armplan_obstacles">',
           f'  <link name="armplan_scene_base">{zero}</link>']
    for i, o in enumerate(obstacles):
        if o.kind == "halfspace":
            T = o.placement @ np.array([[1, 0, 0, 0], [0, 1, 0, 0],
                                        [0, 0, 1, -HALFSPACE_BOX_M[2] / 2], [0, 0, 0, 1.0]])
            o = Shape(name=o.name, kind="box", link=o.link, size=HALFSPACE_BOX_M, placement=T)
        out.append(f'  <link name="obstacle_{i}">{zero}{geometry_xml([o])}</link>')
        out.append(f'  <joint name="obstacle_{i}_joint" type="fixed">'
                   '<parent link="armplan_scene_base"/>'
                   f'<child link="obstacle_{i}"/><origin xyz="0 0 0" rpy="0 0 0"/></joint>')
    out.append("</robot>\n")
    return "\n".join(out)


@dataclass
class ContactSpec:
    """What the simulation checks for contacts: ``robot_urdf`` the robot with its geometry
    (and payload links), ``cm`` the collision model whose checked pairs are the contacts
    counted (its robot, held object and obstacles), ``q_start`` every robot joint's value
    (rad, robot.joint_names order) for the joints the simulation does not move, ``every``
    the steps between two checks."""

    robot_urdf: str
    cm: object
    q_start: np.ndarray
    every: int = 1


def _load(pb, cid: int, text: str, flags: int) -> int:
    fd, path = tempfile.mkstemp(suffix=".urdf")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        return pb.loadURDF(path, useFixedBase=True, flags=flags, physicsClientId=cid)
    finally:
        os.unlink(path)


class ContactWorld:
    """The contact world of the module docstring for ``spec`` (a :class:`ContactSpec`), the
    simulated joints ``joint_names`` (the order of the plant's state) set by :meth:`check`."""

    def __init__(self, spec: ContactSpec, joint_names, dt: float) -> None:
        pb = import_pybullet()
        self.pb, self.spec, self.dt = pb, spec, float(dt)
        self.every = max(int(spec.every), 1)
        cm = spec.cm
        robot = cm.robot
        self.robot_text = spec.robot_urdf
        self.scene_text = scene_urdf(cm.obstacles) if cm.obstacles else ""
        self.flags = int(pb.URDF_USE_SELF_COLLISION)
        self.cid = pb.connect(pb.DIRECT)
        try:
            self._build(cm, robot, joint_names)
        except BaseException:
            pb.disconnect(physicsClientId=self.cid)
            raise
        self.reset()

    def _build(self, cm, robot, joint_names) -> None:
        pb, cid = self.pb, self.cid
        self.body = _load(pb, cid, self.robot_text, self.flags)
        self.scene = _load(pb, cid, self.scene_text, 0) if self.scene_text else -1
        link_index = {"base_link": -1}
        joint_index = {}
        for i in range(pb.getNumJoints(self.body, physicsClientId=cid)):
            info = pb.getJointInfo(self.body, i, physicsClientId=cid)
            link_index[info[12].decode()] = i
            joint_index[info[1].decode()] = i
        scene_link = {}
        if self.scene >= 0:
            for i in range(pb.getNumJoints(self.scene, physicsClientId=cid)):
                info = pb.getJointInfo(self.scene, i, physicsClientId=cid)
                scene_link[cm.obstacles[int(info[12].decode().split("_")[1])].name] = i
        shape_link = {s.name: link_index[s.link] for s in cm.robot_shapes}
        for s in cm.held:
            shape_link[s.name] = link_index.get(f"{s.link}_payload", link_index[s.link])
        on_link: dict[int, list[str]] = {}
        for n, li in shape_link.items():
            on_link.setdefault(li, []).append(n)
        group = {li: "+".join(names) for li, names in on_link.items()}
        self.labels: list[str] = []
        checked: dict[tuple, int] = {}

        def pid(key, label):
            if key not in checked:
                checked[key] = len(self.labels)
                self.labels.append(label)

        for p in cm.pairs:
            la = shape_link[p.a]
            if p.b in scene_link:
                pid(("scene", la, scene_link[p.b]), f"{group[la]}--{p.b}")
            else:
                key = tuple(sorted((la, shape_link[p.b])))
                pid(("self",) + key, "--".join(group[x] for x in key))
        self.checked = checked
        links = sorted(set(link_index.values()))
        L = len(links)  # links -1 .. L-2
        S = len(scene_link)
        self.self_table = np.full((L, L), -1, dtype=np.intc)
        self.scene_table = np.full((L, max(S, 1)), -1, dtype=np.intc)
        for i, a in enumerate(links):
            for b in links[i + 1:]:
                k = checked.get(("self", a, b), -1)
                self.self_table[a + 1, b + 1] = self.self_table[b + 1, a + 1] = k
                pb.setCollisionFilterPair(self.body, self.body, a, b, int(k >= 0),
                                          physicsClientId=cid)
            for s in range(S):
                k = checked.get(("scene", a, s), -1)
                self.scene_table[a + 1, s] = k
                pb.setCollisionFilterPair(self.body, self.scene, a, s, int(k >= 0),
                                          physicsClientId=cid)
            if self.scene >= 0:
                pb.setCollisionFilterPair(self.body, self.scene, a, -1, 0, physicsClientId=cid)
        # the simulated joints, and the others at the start
        self.sim_index = np.array([joint_index[n] for n in joint_names], dtype=np.intc)
        others = [(joint_index[n], float(v)) for n, v in zip(robot.joint_names,
                                                            self.spec.q_start)
                  if n not in set(joint_names)]
        self.fixed_index = np.array([j for j, _ in others], dtype=np.intc)
        self.fixed_q = np.array([v for _, v in others], dtype=float)
        for j, v in others:
            pb.resetJointState(self.body, j, v, physicsClientId=cid)

    def reset(self) -> None:
        """Forget what was counted (a run started again)."""
        self.report = ContactReport(samples=0, every=self.every, dt=self.dt)

    # ------------------------------------------------------------------ the Python loops

    def check(self, k: int, q) -> None:
        """At step ``k`` (time ``k dt``), with the simulated joints at ``q`` (rad): count the
        contacts of the checked pairs (every :attr:`every` steps; other steps return)."""
        if k % self.every:
            return
        pb, cid, body = self.pb, self.cid, self.body
        for j, v in zip(self.sim_index.tolist(), q):
            pb.resetJointState(body, j, float(v), physicsClientId=cid)
        pb.performCollisionDetection(physicsClientId=cid)
        rep = self.report
        rep.samples += 1
        hit = set()
        for c in pb.getContactPoints(bodyA=body, physicsClientId=cid):
            if c[8] >= 0.0:
                continue
            key = self._key(c[1], c[2], c[3], c[4])
            i = self.checked.get(key) if key else None
            if i is None:
                continue
            name = self.labels[i]
            if name not in hit:
                rep.per_pair[name] = rep.per_pair.get(name, 0) + 1
            hit.add(name)
            rep.deepest_m = min(rep.deepest_m, float(c[8]))
            if rep.first is None:
                rep.first = (name, k * self.dt)
        rep.contact_samples += bool(hit)

    def _key(self, ba: int, bb: int, la: int, lb: int):
        if ba == self.body and bb == self.body:
            return ("self",) + tuple(sorted((la, lb)))
        if ba == self.body and bb == self.scene:
            return ("scene", la, lb)
        if bb == self.body and ba == self.scene:
            return ("scene", lb, la)
        return None

    # ------------------------------------------------------------------ the C loop

    def c_args(self, robot_path: str, scene_path: str) -> tuple:
        """The contact world for ``_fastsim.track`` (the URDF texts written to the paths given):
        (robot_path, scene_path or "", robot flags, every, sim joint indices, fixed joint
        indices, their q, self table (L*L), scene table (L*S), L, S, pair count)."""
        with open(robot_path, "w", encoding="utf-8") as fh:
            fh.write(self.robot_text)
        if self.scene_text:
            with open(scene_path, "w", encoding="utf-8") as fh:
                fh.write(self.scene_text)
        L = self.self_table.shape[0]
        S = self.scene_table.shape[1] if self.scene >= 0 else 0
        return (robot_path, scene_path if self.scene_text else "", self.flags, self.every,
                np.ascontiguousarray(self.sim_index), np.ascontiguousarray(self.fixed_index),
                np.ascontiguousarray(self.fixed_q),
                np.ascontiguousarray(self.self_table.reshape(-1)),
                np.ascontiguousarray(self.scene_table.reshape(-1)), L, S, len(self.labels))

    def take_c(self, steps: int, counts: np.ndarray, stats: np.ndarray,
               deepest: float) -> ContactReport:
        """The report from the C loop's figures: ``counts`` (pairs,) steps in contact per
        pair, ``stats`` = (steps checked, steps in contact, first step or -1, its pair)."""
        rep = ContactReport(samples=int(stats[0]), contact_samples=int(stats[1]),
                            every=self.every, dt=self.dt, stepper="c",
                            deepest_m=float(min(deepest, 0.0)))
        rep.per_pair = {self.labels[i]: int(c) for i, c in enumerate(counts) if c}
        if stats[2] >= 0:
            rep.first = (self.labels[int(stats[3])], int(stats[2]) * self.dt)
        self.report = rep
        return rep

    def close(self) -> None:
        if self.cid is not None and self.pb.isConnected(self.cid):
            self.pb.disconnect(physicsClientId=self.cid)
        self.cid = None


def query_contacts(spec: ContactSpec, joint_names, Q: np.ndarray, dt: float
                   ) -> ContactReport:
    """The contact world's figures at the configurations Q (N, len(joint_names)) rad taken as
    the steps of a simulation of step ``dt`` s (for tests and trajectories from elsewhere)."""
    cw = ContactWorld(spec, joint_names, dt)
    try:
        for k, q in enumerate(Q):
            cw.check(k, q)
        return cw.report
    finally:
        cw.close()
