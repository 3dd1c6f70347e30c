"""Proving, without coal or Pinocchio, that a problem's waypoints pass
:func:`armplan.collision.validate.refuse_colliding_waypoints` (what ``armplan validate``
asks before anything is planned).

Importing coal and Pinocchio and building the :class:`~armplan.collision.CollisionModel`
take ~0.1 s of CPU, a fifth of ``armplan validate`` (issue 17). For a problem without a held
object, on a robot whose shapes are capsules, spheres and half-spaces (the bundled humanoid),
the checks reduce to closed forms and bounds at one configuration:

* the start configuration keeps every checked pair at least its margin apart: the robot's
  own shapes (capsule and sphere distances are segment and point distances less the radii; a
  half-space's is the height of the nearest point above its surface) and the moving ones
  against each obstacle (a box's or a cylinder's distance to a capsule bounded from below by
  its exact distance to points every :data:`AXIS_STEP_M` along the capsule's axis);
* each waypoint's fingertip point keeps every obstacle's margin (exact point distances) and
  lies outside every shape that is not on its own arm, at the start (the refusal needs the
  point inside a body in every sampled configuration, the start among them);
* with both hands, the two hands' waypoints are at least the margin apart.

:func:`waypoints_clear` returns True only when every one of these holds with
:data:`SLACK_M` to spare; otherwise False, and the caller runs coal's checks, which give the
verdict and the message. So the answer is coal's whenever a check could fail. The pairs,
the joints that move each shape and the shapes' poses are those of the collision model, by
the robot's DH tree (``tests/test_startclear.py`` compares them, and the distances).
"""

from __future__ import annotations

import numpy as np

from armplan.model.robot import Robot, dh_transform

SLACK_M = 1e-5
"""A distance this much (m) beyond what a check asks counts as proved (coal's GJK answers for
a point and a box or cylinder within its default tolerance, 1e-6; the closed forms here and
this module's FK agree with coal's and Pinocchio's to ~1e-15 m)."""
AXIS_STEP_M = 0.002
"""Spacing (m), at most, of the points along a capsule's axis whose exact distances to a box or
a cylinder bound the capsule's from below: the distance to a convex shape changes by at most
the distance moved, so it is at least the smallest sampled one less half a step."""

BASE_LINK = "base_link"
"""The robot's fixed root frame (the robot base frame; armplan.model.urdf.BASE_LINK)."""

_KINDS = {"capsule", "sphere", "halfspace"}
"""Shape kinds with closed-form distances to one another here."""
_SOLIDS = {"box", "cylinder"}
"""Obstacle kinds with exact point distances here (a capsule's is bounded from below)."""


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


def _solid_distances(points: np.ndarray, shape, T: np.ndarray) -> np.ndarray:
    """Exact signed distances (m) from points (K, 3) to a box or a cylinder posed by T."""
    P = T @ shape.placement
    local = (points - P[:3, 3]) @ P[:3, :3]
    if shape.kind == "box":
        q = np.abs(local) - 0.5 * np.asarray(shape.size)
    else:
        q = np.stack([np.hypot(local[:, 0], local[:, 1]) - shape.radius,
                      np.abs(local[:, 2]) - 0.5 * shape.length], axis=1)
    return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)


def shape_distance(a, Ta: np.ndarray, b, Tb: np.ndarray) -> float | None:
    """Signed distance (m) of two shapes posed by their link frames Ta, Tb (4, 4): exact for
    capsules, spheres and (one) half-space; for a box or a cylinder and a capsule or sphere, a
    lower bound within AXIS_STEP_M / 2 of it where they do not overlap, and at most 0 where
    they do (some axis point is then within the radius of the solid). None for other kinds."""
    if b.kind in _SOLIDS:
        a, Ta, b, Tb = b, Tb, a, Ta
    if a.kind in _SOLIDS:
        if b.kind not in ("capsule", "sphere"):
            return None
        p0, p1 = _segment(b, Tb)
        n = max(2, int(np.ceil(np.linalg.norm(p1 - p0) / AXIS_STEP_M)) + 1)
        t = np.linspace(0.0, 1.0, n)[:, None]
        d = _solid_distances(p0 + t * (p1 - p0), a, Ta)
        return float(d.min()) - 0.5 * float(np.linalg.norm(p1 - p0)) / (n - 1) - b.radius
    if a.kind not in _KINDS or b.kind not in _KINDS or a.kind == b.kind == "halfspace":
        return None
    if b.kind == "halfspace":
        a, Ta, b, Tb = b, Tb, a, Ta
    ends = _segment(b, Tb)
    if a.kind == "halfspace":
        return _height(a, Ta, ends) - b.radius
    return _segment_distance(*_segment(a, Ta), *ends) - a.radius - b.radius


def point_distance(point: np.ndarray, shape, T: np.ndarray) -> float | None:
    """Exact signed distance (m) from a point to a shape of any kind posed by its link frame
    T (4, 4)."""
    if shape.kind in _SOLIDS:
        return float(_solid_distances(np.asarray(point, dtype=float)[None], shape, T)[0])
    if shape.kind == "halfspace":
        return _height(shape, T, [point])
    return _segment_distance(*_segment(shape, T), point, point) - shape.radius


def waypoints_clear(problem) -> bool:
    """True when the problem provably passes refuse_colliding_waypoints (see the module
    docstring): no held object, every check a closed form or bound with SLACK_M to spare.
    False: not proved here (coal decides)."""
    opts = getattr(problem, "collision", None)
    if opts is None or opts.held:
        return False
    robot = problem.robot
    q0 = np.array([problem.start.get(n, 0.0) for n in robot.joint_names])
    frames, moving = link_frames(robot, q0)
    if any(s.link not in frames for s in robot.geometry.shapes):
        return False
    world = np.eye(4)
    pairs = [(a, frames[a.link], b, frames[b.link], opts.margin)
             for a, b in checked_self_pairs(robot, moving)]
    for o in opts.obstacles:  # against every robot shape that moves
        m = opts.margin if o.margin is None else o.margin
        pairs += [(s, frames[s.link], o, world, m) for s in robot.geometry.shapes
                  if moving[s.link]]
    for a, Ta, b, Tb, m in pairs:
        d = shape_distance(a, Ta, b, Tb)
        if d is None or not d >= m + SLACK_M:
            return False
    for target in problem.targets:
        chain = robot.chain(target.chain)
        arm = {r.name for r in robot.segment_by_name[robot.chain_segments[target.chain][-1]].rows}
        own = {i for i, n in zip(chain.joint_index, chain.joint_names) if n in arm}
        others = [s for s in robot.geometry.shapes if not set(moving[s.link]) & own]
        for w in target.waypoints:
            p = np.asarray(w.position, dtype=float)
            for o in opts.obstacles:
                m = opts.margin if o.margin is None else o.margin
                if not point_distance(p, o, world) >= m + SLACK_M:
                    return False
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
