"""Proving, without coal or Pinocchio, that a problem's waypoints pass
:func:`armplan.collision.validate.refuse_colliding_waypoints` (what ``armplan validate``
asks before anything is planned).

Importing coal and Pinocchio and building the :class:`~armplan.collision.CollisionModel`
take ~0.1 s of CPU, a fifth of ``armplan validate`` (issue 17). For a problem with no
obstacle and no held object, on a robot whose checked pairs are capsules, spheres and
half-spaces (the bundled humanoid), the checks reduce to closed forms at one configuration:

* the start configuration keeps every checked pair of the robot's own shapes at least the
  margin apart (capsule and sphere distances are segment and point distances less the radii;
  a half-space's is the height of the nearest point above its surface);
* each waypoint's fingertip point lies outside every shape that is not on its own arm, at the
  start (the refusal needs the point inside a body in every sampled configuration, the start
  among them);
* with both hands, the two hands' waypoints are at least the margin apart.

:func:`waypoints_clear` returns True only when every one of these holds with
:data:`SLACK_M` to spare (the same closed forms in coal, and this module's FK against
Pinocchio's, agree to ~1e-15 m); otherwise False, and the caller runs coal's checks, which
give the verdict and the message. So the answer is coal's whenever a check could fail. The
pairs, the joints that move each shape and the shapes' poses are those of the collision
model, by the robot's DH tree (``tests/test_collision.py`` compares them).
"""

from __future__ import annotations

import numpy as np

from armplan.model.robot import Robot, dh_transform

SLACK_M = 1e-6
"""A distance this much (m) beyond what a check asks counts as proved."""

BASE_LINK = "base_link"
"""The robot's fixed root frame (the robot base frame; armplan.model.urdf.BASE_LINK)."""

_KINDS = {"capsule", "sphere", "halfspace"}
"""Shape kinds with closed-form distances here; any other in a checked pair: coal decides."""


def link_frames(robot: Robot, q: np.ndarray) -> tuple[dict[str, np.ndarray],
                                                       dict[str, tuple[int, ...]]]:
    """The pose (4, 4) in the robot base frame of every link and tool frame at ``q`` (nq,)
    (rad, robot.joint_names order), and the robot joints (indices into robot.joint_names)
    that move each, from the root outwards (the last one moves its body): the URDF's frames
    (:func:`armplan.model.urdf.robot_urdf`)."""
    index = {n: i for i, n in enumerate(robot.joint_names)}
    frames = {BASE_LINK: np.eye(4)}
    moving: dict[str, tuple[int, ...]] = {BASE_LINK: ()}
    end: dict[str, tuple[np.ndarray, tuple[int, ...]]] = {}
    for seg in robot.segments:  # parents first, as the URDF is written
        T, joints = end[seg.parent] if seg.parent else (robot.mount, ())
        for row in seg.rows:
            if row.joint:
                T = T @ dh_transform(row, float(q[index[row.name]]))
                joints = joints + (index[row.name],)
            else:
                T = T @ dh_transform(row)
            frames[f"{row.name}_link"] = T
            moving[f"{row.name}_link"] = joints
        end[seg.name] = (T, joints)
        if seg.tool is not None and seg.tool_name:
            frames[seg.tool_name] = T @ seg.tool
            moving[seg.tool_name] = joints
    return frames, moving


def checked_self_pairs(robot: Robot, moving: dict[str, tuple[int, ...]]) -> list[tuple]:
    """The robot's own checked pairs (shape a, shape b): shapes on different bodies (moved
    last by different joints), less the robot file's allowed pairs (as CollisionModel)."""
    def body(s) -> int:
        joints = moving[s.link]
        return joints[-1] if joints else -1

    allowed = robot.geometry.allowed_set
    rs = robot.geometry.shapes
    return [(a, b) for i, a in enumerate(rs) for b in rs[i + 1:]
            if body(a) != body(b) and frozenset((a.name, b.name)) not in allowed]


def _segment(shape, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """End points (3,), (3,) of a capsule's axis segment, or a sphere's centre twice."""
    P = T @ shape.placement
    half = 0.5 * shape.length if shape.kind == "capsule" else 0.0
    return P[:3, 3] - half * P[:3, 2], P[:3, 3] + half * P[:3, 2]


def _segment_distance(p0, p1, q0, q1) -> float:
    """Shortest distance (m) between the segments p0-p1 and q0-q1 (either may be a point)."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e, f = float(d1 @ d1), float(d2 @ d2), float(d2 @ r)
    eps = 1e-18
    if a <= eps and e <= eps:
        s = t = 0.0
    elif a <= eps:
        s, t = 0.0, min(max(f / e, 0.0), 1.0)
    else:
        c = float(d1 @ r)
        if e <= eps:
            s, t = min(max(-c / a, 0.0), 1.0), 0.0
        else:
            b = float(d1 @ d2)
            den = a * e - b * b
            s = min(max((b * f - c * e) / den, 0.0), 1.0) if den > eps * a * e else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                s, t = min(max(-c / a, 0.0), 1.0), 0.0
            elif t > 1.0:
                s, t = min(max((b - c) / a, 0.0), 1.0), 1.0
    return float(np.linalg.norm((p0 + s * d1) - (q0 + t * d2)))


def _height(shape, T: np.ndarray, points) -> float:
    """Smallest height (m) of ``points`` above a half-space's surface (negative: inside)."""
    P = T @ shape.placement
    return min(float(P[:3, 2] @ (x - P[:3, 3])) for x in points)


def shape_distance(a, Ta: np.ndarray, b, Tb: np.ndarray) -> float | None:
    """Signed distance (m) of two shapes posed by their link frames Ta, Tb (4, 4), for
    capsules, spheres and (one) half-space; None for any other kind or two half-spaces."""
    if a.kind not in _KINDS or b.kind not in _KINDS or a.kind == b.kind == "halfspace":
        return None
    if b.kind == "halfspace":
        a, Ta, b, Tb = b, Tb, a, Ta
    ends = _segment(b, Tb)
    if a.kind == "halfspace":
        return _height(a, Ta, ends) - b.radius
    return _segment_distance(*_segment(a, Ta), *ends) - a.radius - b.radius


def point_distance(point: np.ndarray, shape, T: np.ndarray) -> float | None:
    """Signed distance (m) from a point to a capsule, sphere or half-space posed by its link
    frame T (4, 4); None for another kind."""
    if shape.kind not in _KINDS:
        return None
    if shape.kind == "halfspace":
        return _height(shape, T, [point])
    return _segment_distance(*_segment(shape, T), point, point) - shape.radius


def waypoints_clear(problem) -> bool:
    """True when the problem provably passes refuse_colliding_waypoints (see the module
    docstring): no obstacle, no held object, every check a closed form with SLACK_M to
    spare. False: not proved here (coal decides)."""
    opts = getattr(problem, "collision", None)
    if opts is None or opts.obstacles or opts.held:
        return False
    robot = problem.robot
    q0 = np.array([problem.start.get(n, 0.0) for n in robot.joint_names])
    frames, moving = link_frames(robot, q0)
    if any(s.link not in frames for s in robot.geometry.shapes):
        return False
    need = opts.margin + SLACK_M
    for a, b in checked_self_pairs(robot, moving):
        d = shape_distance(a, frames[a.link], b, frames[b.link])
        if d is None or not d >= need:
            return False
    for target in problem.targets:
        chain = robot.chain(target.chain)
        arm = {r.name for r in robot.segment_by_name[robot.chain_segments[target.chain][-1]].rows}
        own = {i for i, n in zip(chain.joint_index, chain.joint_names) if n in arm}
        others = [s for s in robot.geometry.shapes if not set(moving[s.link]) & own]
        for w in target.waypoints:
            p = np.asarray(w.position, dtype=float)
            for s in others:
                d = point_distance(p, s, frames[s.link])
                if d is None or not d >= SLACK_M:
                    return False
    if problem.both_hands:
        right, left = problem.targets
        for wr, wl in zip(right.waypoints, left.waypoints):
            gap = float(np.linalg.norm(np.asarray(wr.position) - np.asarray(wl.position)))
            if not gap >= opts.margin + SLACK_M:
                return False
    return True
