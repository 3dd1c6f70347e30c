"""From Cartesian waypoints of the hand(s) to a continuous joint path q(s).

Entry points: :func:`plan_path` (one chain, e.g. ``right`` (7 joints with the waist) or
``right_arm`` (5)) and :func:`plan_path_both` (both hands, 12 joints in ``robot.joint_names``
order, one shared waist). Both return a :class:`armplan.path.jointpath.JointPath` whose
``report`` is a :class:`armplan.path.jointpath.PathReport` (see :func:`plan_path`).

How a path is made
------------------
1. Every waypoint is checked for reach first (IK: ``armplan.ik.solve_ik`` when that module is
   present, else the differential IK of :mod:`armplan.path.diffik` iterated from seeds); an
   unreachable one raises :class:`~armplan.errors.UnreachableError` naming it and by how much.
2. Each segment (``kind`` of the waypoint it leads to) is followed:

   * ``"line"``: straight line, orientation by slerp; ``"arc"``: circular arc (centre, normal
     and angle, or a via point), orientation by slerp; ``"curve"``: a Bezier curve through
     ``ctrl`` (the corner blends of :mod:`armplan.path.blend`). Followed by the differential-IK QP
     (OSQP), each sample seeded by the previous one: no branch can change except by moving
     continuously through a singularity. Samples are placed adaptively: a step is accepted
     only if the IK converges, no joint moves more than its step bound (and no QP iteration
     had to hold a joint at its step bound and move others in its place, unless samples are
     already 64 times shorter than the longest), and the hand, with the joints interpolated
     linearly between the two samples, stays within half the tolerance of the commanded
     segment. Redundancy (the waist, the elbow swivel) is resolved in the metric
     ``PathOptions.joint_weights`` (the waist is expensive), with a null-space posture step
     towards ``PathOptions.posture`` on every sample.
   * ``"joint"``: a free joint-space move (straight line in q) to an IK solution of the
     waypoint near the current configuration.
3. The knots become a C2 cubic spline over the path parameter ``s`` (see below), which is then
   resampled finely (``PathOptions.resample`` points per knot interval); intervals where the
   spline leaves the tolerance or the joint limits get a knot inserted, up to
   ``PathOptions.max_refine`` rounds. The report is computed on that fine resampling.

Path parameter
--------------
``s`` is the cumulative length ``sum sqrt(|dp|^2 + (rho |dq|)^2)`` over the knots, with ``dp``
the hand displacement (m, summed over hands) and ``dq`` the joint displacement (rad, 2-norm),
``rho = PathOptions.joint_length_scale`` (m/rad), normalised to [0, 1]. It is the hand's
Cartesian arc length wherever the hand moves, and stays strictly increasing where it barely
does (joint-space moves, turning in place, singularity crossings).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from armplan.errors import InputError
from armplan.model.moving import BOTH
from armplan.model.robot import Chain, Robot
from armplan.path.assemble import assemble_path
from armplan.path.avoid import Avoidance, hands_apart
from armplan.path.hands import PathProblem, make_hand, side_of
from armplan.path.jointpath import JointPath
from armplan.path.options import PathOptions, Waypoint


# --------------------------------------------------------------------------- entry points

def plan_path(chain: Chain, waypoints: Sequence[Waypoint], q_start: np.ndarray | None = None,
              options: PathOptions | None = None, collision=None,
              q_full: np.ndarray | None = None) -> JointPath:
    """Plan a continuous joint path of ``chain`` through Cartesian ``waypoints`` of its tool.

    q_start: (n,) rad, the configuration the path starts from (then ``waypoints[0].kind`` says
    how to get from its hand pose to waypoint 0); None starts at an IK solution of waypoint 0.
    Returns a JointPath over ``chain.joint_names``; its ``report`` (a PathReport) is computed on
    the fine resampling of the final spline: ``max_position_deviation_m``,
    ``max_orientation_deviation_rad`` (from the commanded segments; joint moves excluded),
    ``at_max_deviation`` (segment, fraction), ``max_joint_step_rad`` (between fine samples),
    ``max_knot_step_rad`` (between knots, bounded by ``joint_step_bound_rad``),
    ``min_limit_distance_rad`` (and joint), per hand ``min_manipulability_position`` /
    ``_full``, ``min_abs_sin_th2`` / ``_th4`` (distance to the shoulder and elbow
    singularities), ``branch_at_start`` (signs of sin th2, sin th4), ``branch_changes``
    (singularities crossed), ``ik_method`` per waypoint, ``segments`` (per segment figures),
    ``solve_time_s``, ``parameter`` (what s is).

    ``collision``: an :class:`armplan.collision.CollisionModel` to avoid (None: no collision
    avoidance), with the robot's other joints at ``q_full`` (robot.nq,) rad (default home):
    IK solutions are chosen by clearance, the QP keeps every checked pair above its margin,
    joint moves that collide are planned around (OMPL), and every piece of the final spline is
    proved to keep the margin; ``report.avoidance`` says so.

    Raises UnreachableError (a waypoint out of reach: which, by how much), PlanningError (a
    segment that cannot be followed without a discontinuity: where, why, and the options; a
    hand path through an obstacle: where, the pair; a joint move with no collision-free path
    in its time budget), InputError (malformed waypoints or options).
    """
    o = options or PathOptions()
    qs = None if q_start is None else chain.parse_q(q_start, "q_start")
    prob = PathProblem(name=chain.name, joint_names=tuple(chain.joint_names), lower=chain.lower,
                    upper=chain.upper, velocity=chain.velocity,
                    hands=[make_hand(side_of(chain), chain, np.arange(chain.n), waypoints)],
                    options=o, avoid=_avoidance(collision, chain.joint_names, q_full, o))
    return assemble_path(prob, qs)


def _avoidance(collision, joint_names, q_full, o: PathOptions):
    if collision is None:
        return None

    qf = np.zeros(collision.robot.nq) if q_full is None else np.asarray(q_full, dtype=float)
    return Avoidance.build(collision, joint_names, qf, seed=o.seed, budget_s=o.move_budget_s)


def plan_path_both(robot: Robot, right_waypoints: Sequence[Waypoint],
                   left_waypoints: Sequence[Waypoint], q_start: np.ndarray | None = None,
                   options: PathOptions | None = None, collision=None) -> JointPath:
    """Plan both hands at once: 12 joints in ``robot.joint_names`` order, one shared waist.

    The two lists must have the same length and the same ``kind`` at each index; segment k
    of both hands is followed with one common parameter (they start and end together).
    q_start: (12,) rad or None. The JointPath's chain is "both"; the report's ``hands`` has
    an entry per hand ("right", "left"). ``collision`` as :func:`plan_path` (the arms then also
    avoid each other); two hands commanded closer together than its margin at a waypoint are
    refused (PlanningError naming the waypoint and both targets). Errors as :func:`plan_path`.
    """
    o = options or PathOptions()
    if len(right_waypoints) != len(left_waypoints):
        raise InputError(f"right and left hands need the same number of waypoints (got "
                         f"{len(right_waypoints)} and {len(left_waypoints)})", path="waypoints")
    rows = robot.joint_rows
    lower = np.array([r.limits.lower for r in rows])
    upper = np.array([r.limits.upper for r in rows])
    vel = np.array([r.limits.velocity for r in rows])
    qs = None
    if q_start is not None:
        qs = np.asarray(q_start, dtype=float).ravel()
        if qs.shape != (robot.nq,) or not np.all(np.isfinite(qs)):
            raise InputError(f"q_start must have {robot.nq} finite values "
                             f"({', '.join(robot.joint_names)})", path="q_start")
    hands = []
    for side, wps in (("right", right_waypoints), ("left", left_waypoints)):
        ch = robot.chain(side)
        hands.append(make_hand(side, ch, np.array(ch.joint_index), wps))
    if collision is not None:
        hands_apart(list(right_waypoints), list(left_waypoints), float(collision.margin))
    prob = PathProblem(name=BOTH, joint_names=tuple(robot.joint_names), lower=lower, upper=upper,
                    velocity=vel, hands=hands, options=o,
                    avoid=_avoidance(collision, robot.joint_names, None, o))
    return assemble_path(prob, qs)


__all__ = ["plan_path", "plan_path_both"]
