"""Clearance in the planning pipeline: the collision model of a problem, the check of its
planned trajectory (failures named by pair, time, depth and nearest waypoint), and the
refusal of waypoints that put the hand inside an obstacle or the body before planning."""

from __future__ import annotations

import coal
import numpy as np

from armplan.collision.check import ClearanceReport, check_clearance
from armplan.collision.model import DEFAULT_MARGIN_M, CollisionModel, coal_geometry
from armplan.errors import PlanningError
from armplan.failures import Failure
from armplan.model.urdf import robot_urdf
from armplan.sim.contacts import ContactSpec


def problem_collision(problem):
    """(margin m, obstacles, held shapes) of a problem; defaults when it says nothing."""
    opts = getattr(problem, "collision", None)
    if opts is None:
        return DEFAULT_MARGIN_M, (), ()
    return opts.margin, tuple(opts.obstacles), tuple(opts.held)


def collision_model(problem) -> CollisionModel:
    """The problem's collision model (robot shapes, obstacles, held object), built once."""
    margin, obstacles, held = problem_collision(problem)
    return CollisionModel(problem.robot, obstacles=obstacles, held=held, margin=margin)


def full_samples(problem, traj) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q, qd, qdd (N, nq) of the whole robot (robot.joint_names order) along ``traj``: its
    joints as sampled, the others held at the problem's start values."""
    names = problem.robot.joint_names
    N = traj.t.shape[0]
    Q = np.zeros((N, len(names)))
    QD = np.zeros_like(Q)
    QDD = np.zeros_like(Q)
    tn = list(traj.joint_names)
    for i, n in enumerate(names):
        if n in tn:
            j = tn.index(n)
            Q[:, i], QD[:, i], QDD[:, i] = traj.q[:, j], traj.qd[:, j], traj.qdd[:, j]
        else:
            Q[:, i] = problem.start.get(n, 0.0)
    return Q, QD, QDD


def waypoint_times(path, traj) -> list[float]:
    """Time (s) at which ``traj`` reaches the end of each path segment (each waypoint), or []
    when the trajectory carries neither the path parameter nor segment end times."""
    ends = traj.report.segment_ends_s
    if ends is not None:
        return [float(x) for x in ends]
    if path is None:
        return []
    seg = np.asarray(path.knot_segment)
    if traj.s is None or seg.shape[0] != path.s.shape[0]:
        return []
    out = []
    for w in np.unique(seg):
        s_end = path.s[int(np.flatnonzero(seg == w)[-1])]
        k = min(int(np.searchsorted(traj.s, s_end - 1e-12)), traj.t.shape[0] - 1)
        out.append(float(traj.t[k]))
    return out


def nearest_waypoint(problem, times: list[float], t: float) -> str:
    """``waypoints[i] (file:line)`` reached nearest in time to t, or ``the start``."""
    wps = problem.targets[0].waypoints
    if not times:
        return ""
    cand = [(abs(t), "the start")] + [
        (abs(t - tw), wps[i].where if i < len(wps) else f"waypoint {i}")
        for i, tw in enumerate(times)]
    return min(cand)[1]


def clearance_failures(report: ClearanceReport, problem, path, traj) -> list[Failure]:
    """One ``collision`` failure per pair that went below its margin (deepest first, at most
    3 spelled out, then ``collision_more``), and ``collision_between_samples`` if a contact
    could hide between samples."""
    out = []
    times = waypoint_times(path, traj)
    for b in report.below[:3]:
        out.append(Failure("collision", b["pair"], float(b["distance_m"]), float(b["margin_m"]),
                           time_s=float(b["time_s"]),
                           detail={"first_time_s": b["first_time_s"],
                                   "last_time_s": b["last_time_s"],
                                   "nearest_waypoint": nearest_waypoint(problem, times,
                                                                        b["time_s"])}))
    if len(report.below) > 3:
        out.append(Failure("collision_more", value=len(report.below) - 3))
    if not report.below and report.guaranteed_min_m < 0:
        out.append(Failure("collision_between_samples",
                           value=report.max_motion_between_samples_m))
    return out


def check_planned(problem, path, traj, cm: CollisionModel | None = None
                  ) -> tuple[ClearanceReport, list[Failure]]:
    """The clearance report of a planned trajectory and its failures."""
    cm = cm or collision_model(problem)
    Q, QD, QDD = full_samples(problem, traj)
    report = check_clearance(cm, traj.t, Q, QD, QDD)
    return report, clearance_failures(report, problem, path, traj)


WAIST_SAMPLES = 256
"""Configurations of the planned joints that move a body shape, sampled (seeded, uniform in
the limits) when deciding whether a waypoint lies inside it whatever the plan does."""


def _point_distances(point: np.ndarray, shape, poses: np.ndarray) -> np.ndarray:
    """Signed distance (m) from a point to ``shape`` at each pose (K, 4, 4), by coal."""
    geo = coal_geometry(shape)
    dot = coal.Sphere(1e-12)
    req = coal.DistanceRequest()
    Tp = coal.Transform3s(np.eye(3), np.asarray(point, dtype=float))
    out = np.empty(poses.shape[0])
    for k, T in enumerate(poses):
        res = coal.DistanceResult()
        out[k] = coal.distance(geo, coal.Transform3s(T[:3, :3], T[:3, 3]), dot, Tp, req, res)
    return out


def refuse_colliding_waypoints(problem, cm: CollisionModel) -> None:
    """Raise PlanningError (exit 1) for a waypoint whose fingertip point is inside an obstacle
    or closer to it than the obstacle's margin, inside a part of the robot's body that no
    planned joint can move away (or inside it for every sampled configuration of the planned
    joints that move it), or, with both hands, closer to the other hand's waypoint than the
    margin (the hands' shapes end at the fingertips, so their distance is at most that)."""
    robot = problem.robot
    q0 = np.array([problem.start.get(n, 0.0) for n in robot.joint_names])
    planned = sorted({i for t in problem.targets for i in robot.chain(t.chain).joint_index})
    rng = np.random.default_rng(0)
    lo = np.array([r.limits.lower for r in robot.joint_rows])
    hi = np.array([r.limits.upper for r in robot.joint_rows])
    poses_cache: dict[str, np.ndarray] = {}
    samples: dict[tuple[int, ...], np.ndarray] = {}
    sample_poses: dict[tuple[int, ...], list[dict[str, np.ndarray]]] = {}  # all shapes, once

    def poses(shape) -> np.ndarray:
        """The shape's poses at the start and at sampled values of the planned joints that
        move it (the same samples for every shape of a body)."""
        if shape.name not in poses_cache:
            moving = tuple(j for j in cm.moving_joints[shape.name] if j in planned)
            if moving not in samples:
                Q = np.tile(q0, (WAIST_SAMPLES if moving else 1, 1))
                if moving:
                    m = list(moving)
                    Q[1:, m] = rng.uniform(lo[m], hi[m], (Q.shape[0] - 1, len(m)))
                samples[moving] = Q
            if moving not in sample_poses:  # every shape's pose at each sample, computed once
                sample_poses[moving] = [cm.shape_poses(q) for q in samples[moving]]
            poses_cache[shape.name] = np.stack([d[shape.name] for d in sample_poses[moving]])
        return poses_cache[shape.name]

    if cm.pairs:
        c0 = cm.clearance(q0)
        k = int(np.argmin(c0 - cm.margins))
        if c0[k] < cm.margins[k]:
            d = c0[k]
            how = (f"{1e3 * -d:.1f} mm deep" if d < 0 else
                   f"{1e3 * d:.1f} mm apart, closer than the {1e3 * cm.margins[k]:g} mm margin")
            raise PlanningError(f"{problem.source}: the start configuration collides: "
                                f"{cm.pairs[k].name} {how} (change 'start', the obstacles or "
                                "the held object)")
    for target in problem.targets:
        chain = robot.chain(target.chain)
        # this hand's own arm: the joints of the chain's last segment (the arm)
        arm = {r.name for r in robot.segment_by_name[robot.chain_segments[target.chain][-1]].rows}
        own = {i for i, n in zip(chain.joint_index, chain.joint_names) if n in arm}
        for w in target.waypoints:
            p = np.asarray(w.position, dtype=float)
            for o in cm.obstacles:
                d = float(_point_distances(p, o, o.placement[None])[0])
                m = cm.margin if o.margin is None else o.margin
                if d < m:
                    how = (f"inside obstacle '{o.name}' ({1e3 * -d:.1f} mm deep)" if d < 0 else
                           f"{1e3 * d:.1f} mm from obstacle '{o.name}', closer than its "
                           f"{1e3 * m:g} mm margin")
                    raise PlanningError(f"{w.where}: the waypoint ({p[0]:.3f}, {p[1]:.3f}, "
                                        f"{p[2]:.3f}) m puts the fingertips {how}")
            bodies: dict[int, list] = {}
            for s in cm.robot_shapes:
                if not set(cm.moving_joints[s.name]) & own:  # not this hand's own arm
                    bodies.setdefault(cm._joint[s.name], []).append(s)
            for shapes in bodies.values():
                d = np.stack([_point_distances(p, s, poses(s)) for s in shapes])
                inside = d.min(axis=0)
                if np.all(inside < 0):
                    s = shapes[int(np.argmin(d[:, 0]))]
                    mv = [robot.joint_names[j] for j in cm.moving_joints[s.name] if j in planned]
                    moved = (f"; inside the body in all {d.shape[1]} sampled configurations of "
                             f"{', '.join(mv)}") if mv else ""
                    raise PlanningError(f"{w.where}: the waypoint ({p[0]:.3f}, {p[1]:.3f}, "
                                        f"{p[2]:.3f}) m is inside the robot's {s.name} "
                                        f"({1e3 * -d[:, 0].min():.1f} mm deep at the start"
                                        f"{moved})")
    if problem.both_hands:
        right, left = problem.targets
        hands = [robot.chain(t.chain).tool_name for t in problem.targets]
        shapes = [[s.name for s in cm.robot_shapes if s.link == h] for h in hands]
        checked = {frozenset((p.a, p.b)) for p in cm.pairs}
        if any(frozenset((a, b)) in checked for a in shapes[0] for b in shapes[1]):
            for wr, wl in zip(right.waypoints, left.waypoints):
                gap = float(np.linalg.norm(np.asarray(wr.position) - np.asarray(wl.position)))
                if gap < cm.margin:
                    raise PlanningError(
                        f"{wr.where}: the right and left hands' waypoints are {1e3 * gap:.1f} mm "
                        f"apart, closer than the {1e3 * cm.margin:g} mm margin: the hands "
                        "would collide (their shapes end at the fingertips)")


def problem_urdf(problem) -> str:
    """The robot as simulated, with its collision shapes (``<visual>``/``<collision>``) and,
    when the problem holds a payload or an object, a fixed payload link at each planned hand
    carrying the payload's mass and the held object's shape."""
    _, _, held = problem_collision(problem)
    tools = [problem.robot.chain(t.chain).tool_name for t in problem.targets]
    links = {h: float(problem.payload.get(h, 0.0)) for h in tools
             if problem.payload.get(h, 0.0) > 0 or any(s.link == h for s in held)}
    return robot_urdf(problem.robot, geometry=True, payload_links=links, held=held)


def contact_spec(problem, cm: CollisionModel):
    """What the simulation checks for contacts (:class:`armplan.sim.contacts.ContactSpec`):
    the robot as simulated with its shapes (:func:`problem_urdf`), the checked pairs of
    ``cm``, the joints not planned at the problem's start, every simulation step."""
    names = problem.robot.joint_names
    q0 = np.array([problem.start.get(n, 0.0) for n in names], dtype=float)
    return ContactSpec(robot_urdf=problem_urdf(problem), cm=cm, q_start=q0, every=1)
