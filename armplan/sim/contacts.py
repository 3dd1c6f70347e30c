"""Contacts in PyBullet along a simulated motion: the robot loaded from its URDF with its
collision geometry (and the payload link with the held object), the obstacles as static
bodies, self-collision on with every link pair that holds no checked shape pair filtered
out (the robot file's allowed pairs), and the tracked joint states replayed sample by sample
(``resetJointState``, ``performCollisionDetection``, ``getContactPoints``). A contact is a
point with a negative contact distance (penetration) between a checked pair of links."""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass, field

import numpy as np


@dataclass
class ContactReport:
    """``samples``: samples replayed; ``contact_samples``: samples with at least one contact;
    ``per_pair``: link pair (shape names) -> samples in contact; ``first``: (pair, t s) of the
    first contact or None; ``deepest_m``: the most negative contact distance (m)."""

    samples: int
    contact_samples: int = 0
    per_pair: dict[str, int] = field(default_factory=dict)
    first: tuple[str, float] | None = None
    deepest_m: float = 0.0

    def as_dict(self) -> dict:
        return {"engine": "pybullet", "samples": self.samples,
                "contact_samples": self.contact_samples, "per_pair": self.per_pair,
                "first_pair": self.first[0] if self.first else None,
                "first_time_s": self.first[1] if self.first else None,
                "deepest_m": self.deepest_m}

    @property
    def failures(self) -> list[str]:
        if not self.first:
            return []
        return [f"pybullet: {self.contact_samples} of {self.samples} simulated samples in "
                f"contact, first {self.first[0]} at t = {self.first[1]:.3f} s (deepest "
                f"{1e3 * -self.deepest_m:.1f} mm)"]


def _obstacle_body(pb, cid, s) -> int:
    from scipy.spatial.transform import Rotation

    T = s.placement
    if s.kind == "box":
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[x / 2 for x in s.size],
                                      physicsClientId=cid)
    elif s.kind == "sphere":
        col = pb.createCollisionShape(pb.GEOM_SPHERE, radius=s.radius, physicsClientId=cid)
    elif s.kind == "capsule":
        col = pb.createCollisionShape(pb.GEOM_CAPSULE, radius=s.radius, height=s.length,
                                      physicsClientId=cid)
    elif s.kind == "cylinder":
        col = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=s.radius, height=s.length,
                                      physicsClientId=cid)
    else:
        col = pb.createCollisionShape(pb.GEOM_PLANE, planeNormal=[0, 0, 1], physicsClientId=cid)
    q = Rotation.from_matrix(T[:3, :3]).as_quat()
    return pb.createMultiBody(baseMass=0, baseCollisionShapeIndex=col,
                              basePosition=list(T[:3, 3]), baseOrientation=list(q),
                              physicsClientId=cid)


def replay_contacts(cm, urdf: str, t: np.ndarray, Q: np.ndarray) -> ContactReport:
    """Contacts of the checked pairs of ``cm`` (a CollisionModel) in PyBullet at the full-robot
    configurations ``Q`` (N, nq, robot.joint_names order) and times ``t`` (N,) s. ``urdf``:
    the robot with geometry (and payload links), from ``robot_urdf(geometry=True, ...)``."""
    import pybullet as pb

    robot = cm.robot
    cid = pb.connect(pb.DIRECT)
    fd, path = tempfile.mkstemp(suffix=".urdf")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(urdf)
        body = pb.loadURDF(path, useFixedBase=True, flags=pb.URDF_USE_SELF_COLLISION,
                           physicsClientId=cid)
    finally:
        os.unlink(path)
    link_index = {"base_link": -1}
    joint_index = {}
    for i in range(pb.getNumJoints(body, physicsClientId=cid)):
        info = pb.getJointInfo(body, i, physicsClientId=cid)
        link_index[info[12].decode()] = i
        joint_index[info[1].decode()] = i
    # link of every shape (held objects sit on the payload link of their tool)
    shape_link = {}
    for s in cm.robot_shapes:
        shape_link[s.name] = link_index[s.link]
    for s in cm.held:
        shape_link[s.name] = link_index.get(f"{s.link}_payload", link_index[s.link])
    obstacles = {o.name: _obstacle_body(pb, cid, o) for o in cm.obstacles}
    # a contact is reported per link pair: name it by the shapes on each link
    on_link: dict[int, list[str]] = {}
    for n, li in shape_link.items():
        on_link.setdefault(li, []).append(n)
    group = {li: "+".join(names) for li, names in on_link.items()}
    checked: dict[tuple, str] = {}
    for p in cm.pairs:
        la = shape_link[p.a]
        if p.b in obstacles:
            checked[(la, p.b)] = f"{group[la]}--{p.b}"
        else:
            lb = shape_link[p.b]
            key = tuple(sorted((la, lb)))
            checked[key] = "--".join(group[x] for x in key)
    links = sorted(set(link_index.values()))
    for i, a in enumerate(links):
        for b in links[i + 1:]:
            if (a, b) not in checked:
                pb.setCollisionFilterPair(body, body, a, b, 0, physicsClientId=cid)
    for o, ob in obstacles.items():
        for a in links:
            pb.setCollisionFilterPair(body, ob, a, -1, int((a, o) in checked),
                                      physicsClientId=cid)
    rep = ContactReport(samples=int(Q.shape[0]))
    jidx = [joint_index[n] for n in robot.joint_names]
    ob_name = {v: k for k, v in obstacles.items()}
    try:
        for k in range(Q.shape[0]):
            for j, v in zip(jidx, Q[k]):
                pb.resetJointState(body, j, float(v), physicsClientId=cid)
            pb.performCollisionDetection(physicsClientId=cid)
            hit = set()
            for c in pb.getContactPoints(bodyA=body, physicsClientId=cid):
                if c[8] >= 0.0:
                    continue
                if c[2] == body:
                    key = tuple(sorted((c[3], c[4])))
                    name = checked.get(key)
                else:
                    name = checked.get((c[3], ob_name.get(c[2])))
                if name is None:
                    continue
                if name not in hit:
                    rep.per_pair[name] = rep.per_pair.get(name, 0) + 1
                hit.add(name)
                rep.deepest_m = min(rep.deepest_m, float(c[8]))
                if rep.first is None:
                    rep.first = (name, float(t[k]))
            rep.contact_samples += bool(hit)
    finally:
        pb.disconnect(cid)
    return rep
