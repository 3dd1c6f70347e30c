"""Inverse dynamics as CasADi expressions: a recursive Newton-Euler from the DH description.

The pin wheel has no ``pinocchio.casadi``, so torque constraints inside a CasADi
optimization need their own RNEA. This one is built from the same data the URDF (and so
Pinocchio) is built from (:mod:`armplan.model.urdf`): every DH row is a body whose frame is the DH
frame ``parent RotX(alpha) TransX(a) TransZ(d) RotZ(theta + q)``, its ``link`` inertia
(mass, com, inertia about the com, in the row's frame); a segment's tool link is fixed to its
last row by ``segment.tool``; the root segment hangs from ``robot.mount``; gravity is
-9.81 m/s^2 along z of the robot base frame.

The selected joints (a chain's, or all) move; every other joint is held at 0, as
:class:`~armplan.model.dynamics.Dynamics` does. Everything rigidly attached to a moving body at
those zeros (fixed rows, tool links, whole branches such as the other arm on the waist) is
folded into that body's inertia once, numerically, so the expression only has one body per
moving joint. Bodies upstream of the first moving joint do not affect its torques.

Friction is the model's ``F(qd) = fv qd + fc tanh(qd / eps)`` (:meth:`Dynamics.friction`).
``tau = M(q) qdd + V(q, qd) + G(q) + F(qd)`` in N m, q, qd, qdd in rad, rad/s, rad/s^2.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from armplan.errors import ArgumentError
from armplan.model.moving import MovingJoints
from armplan.model.robot import Chain, DHRow, Inertial, Robot
from armplan.model.urdf import row_origin, scaled

GRAVITY = 9.81
"""Gravity magnitude, m/s^2, along -z of the robot base frame (as :class:`Dynamics`)."""


@dataclass(frozen=True, eq=False)
class Body:
    """One moving body of the RNEA: joint about z of its own frame.

    parent: index of the parent moving body (-1: the fixed root); R (3, 3), p (3,): the
    body's frame at joint value 0 in the parent body's frame (root: robot base frame);
    mass kg, com (3,) m, inertia (3, 3) kg m^2 about the com, all in the body frame (the
    composite of everything rigidly attached); fv, fc, eps: friction parameters.
    """

    name: str
    parent: int
    R: np.ndarray
    p: np.ndarray
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    fv: float
    fc: float
    eps: float


def _combine(parts: list[tuple[float, np.ndarray, np.ndarray]]
             ) -> tuple[float, np.ndarray, np.ndarray]:
    """Composite (mass, com, inertia about com) of rigid parts given in one frame."""
    m = sum(p[0] for p in parts)
    if m <= 0:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    c = sum(p[0] * p[1] for p in parts) / m
    inertia = np.zeros((3, 3))
    for mi, ci, Ii in parts:
        r = ci - c
        inertia += Ii + mi * (np.dot(r, r) * np.eye(3) - np.outer(r, r))
    return m, c, inertia


def tree_bodies(robot: Robot, chain: Chain | None, *,
                mass_scale: dict[str, float] | None = None,
                payload: dict[str, float] | None = None) -> tuple[Body, ...]:
    """The moving bodies of ``chain`` (None: all robot joints) in joint order, each with the
    composite inertia of everything rigidly attached to it with the other joints at 0.
    ``mass_scale`` and ``payload`` as in :func:`armplan.model.urdf.robot_urdf`."""
    mass_scale = mass_scale or {}
    payload = payload or {}
    rows = robot.joint_rows if chain is None else chain.joint_rows
    moving = [r.name for r in rows]
    index = {nm: i for i, nm in enumerate(moving)}
    parts: list[list] = [[] for _ in moving]
    parent = [-1] * len(moving)
    T0 = [None] * len(moving)  # frame at q = 0 in the parent body's frame
    # Walk the tree: each node carries (carrier index or -1, transform carrier -> node).
    last: dict[str, tuple[int, np.ndarray]] = {}
    for seg in robot.segments:
        car, T = last[seg.parent] if seg.parent else (-1, robot.mount.copy())
        for row in seg.rows:
            T = T @ row_origin(row)
            if row.name in index:
                k = index[row.name]
                parent[k], T0[k] = car, T
                car, T = k, np.eye(4)
            link = scaled(row.link, mass_scale.get(row.name, 1.0))
            _add(parts, car, T, link)
        if seg.tool is not None:
            tl = scaled(seg.tool_link, mass_scale.get(seg.tool_name, 1.0),
                        payload.get(seg.tool_name, 0.0))
            _add(parts, car, T @ seg.tool, tl)
        last[seg.name] = (car, T)
    bodies = []
    for k, row in enumerate(rows):
        if T0[k] is None:
            raise ArgumentError(f"joint {row.name} not found in the robot tree")
        m, c, inertia = _combine(parts[k])
        bodies.append(Body(row.name, parent[k], T0[k][:3, :3].copy(), T0[k][:3, 3].copy(),
                           m, c, inertia, row.friction.viscous, row.friction.coulomb,
                           row.friction.smoothing))
    return tuple(bodies)


def _add(parts: list[list], car: int, T: np.ndarray, link: Inertial | None) -> None:
    if car < 0 or link is None or link.mass <= 0:
        return
    R = T[:3, :3]
    parts[car].append((float(link.mass), R @ np.asarray(link.com, float) + T[:3, 3],
                       R @ link.inertia_matrix @ R.T))


def rnea_expr(bodies: tuple[Body, ...], q, qd, qdd, *, friction: bool = True):
    """tau (n,) as a CasADi expression of q, qd, qdd (SX or MX columns of length n)."""
    n = len(bodies)
    z = ca.DM([0.0, 0.0, 1.0])
    w, dw, a, R_, p_ = [None] * n, [None] * n, [None] * n, [None] * n, [None] * n
    a_root = ca.DM([0.0, 0.0, GRAVITY])  # base acceleration -g: gravity as an inertial force
    for i, b in enumerate(bodies):
        c, s = ca.cos(q[i]), ca.sin(q[i])
        Rz = ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))
        R = ca.mtimes(ca.DM(b.R), Rz)  # body frame in parent frame
        Rt = R.T
        p = ca.DM(b.p)
        if b.parent < 0:
            wp, dwp, ap = ca.DM.zeros(3), ca.DM.zeros(3), a_root
        else:
            wp, dwp, ap = w[b.parent], dw[b.parent], a[b.parent]
        wi_p = ca.mtimes(Rt, wp)
        w[i] = wi_p + z * qd[i]
        dw[i] = ca.mtimes(Rt, dwp) + ca.cross(wi_p, z * qd[i]) + z * qdd[i]
        a[i] = ca.mtimes(Rt, ap + ca.cross(dwp, p) + ca.cross(wp, ca.cross(wp, p)))
        R_[i], p_[i] = R, p
    f = [None] * n
    nm = [None] * n
    for i, b in enumerate(bodies):
        cm = ca.DM(b.com)
        I = ca.DM(b.inertia)
        ac = a[i] + ca.cross(dw[i], cm) + ca.cross(w[i], ca.cross(w[i], cm))
        F = b.mass * ac
        f[i] = F
        nm[i] = ca.mtimes(I, dw[i]) + ca.cross(w[i], ca.mtimes(I, w[i])) + ca.cross(cm, F)
    tau = [None] * n
    for i in reversed(range(n)):
        tau[i] = nm[i][2]
        pi = bodies[i].parent
        if pi >= 0:
            fp = ca.mtimes(R_[i], f[i])
            f[pi] = f[pi] + fp
            nm[pi] = nm[pi] + ca.mtimes(R_[i], nm[i]) + ca.cross(p_[i], fp)
    out = ca.vertcat(*tau)
    if friction:
        fv = ca.DM([b.fv for b in bodies])
        fc = ca.DM([b.fc for b in bodies])
        eps = ca.DM([b.eps for b in bodies])
        out = out + fv * qd + fc * ca.tanh(qd / eps)
    return out


def rnea_function(moving: MovingJoints, friction: bool = True) -> ca.Function:
    """``casadi.Function('rnea', [q, qd, qdd], [tau])`` of the ``moving`` joints (one chain or
    both hands), built once per (robot, chain, friction); matches
    ``Dynamics.from_robot(moving.robot)``."""
    return _rnea_function(moving.robot, moving.chain, friction)


@lru_cache(maxsize=32)
def _rnea_function(robot: Robot, chain: Chain | None, friction: bool) -> ca.Function:
    bodies = tree_bodies(robot, chain)
    n = len(bodies)
    q, qd, qdd = (ca.SX.sym(k, n) for k in ("q", "qd", "qdd"))
    name = "rnea_" + ("all" if chain is None else chain.name)
    return ca.Function(name, [q, qd, qdd], [rnea_expr(bodies, q, qd, qdd, friction=friction)],
                       ["q", "qd", "qdd"], ["tau"])


def friction_function(rows: tuple[DHRow, ...]) -> ca.Function:
    """``F(qd)`` of the given joint rows as a CasADi function, N m."""
    n = len(rows)
    qd = ca.SX.sym("qd", n)
    fv = ca.DM([r.friction.viscous for r in rows])
    fc = ca.DM([r.friction.coulomb for r in rows])
    eps = ca.DM([r.friction.smoothing for r in rows])
    return ca.Function("friction", [qd], [fv * qd + fc * ca.tanh(qd / eps)])
