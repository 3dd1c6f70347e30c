"""From Cartesian waypoints of the hand(s) to a continuous joint path q(s).

Entry point: :func:`plan_path`, for the joints that move
(:class:`armplan.model.moving.MovingJoints`: one chain, e.g. ``right`` (7 joints with the
waist) or ``right_arm`` (5), or both hands, 12 joints in ``robot.joint_names`` order, one
shared waist). It returns a :class:`armplan.path.jointpath.JointPath` whose ``report`` is a
:class:`armplan.path.jointpath.PathReport`.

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
from armplan.model.moving import MovingJoints
from armplan.path.assemble import assemble_path
from armplan.path.avoid import Avoidance, hands_apart
from armplan.path.hands import PathProblem, make_hand, side_of
from armplan.path.jointpath import JointPath
from armplan.path.options import PathOptions, Waypoint


# --------------------------------------------------------------------------- entry point

def plan_path(moving: MovingJoints, waypoints: Sequence[Sequence[Waypoint]],
              q_start: np.ndarray | None = None, options: PathOptions | None = None,
              collision=None, q_full: np.ndarray | None = None) -> JointPath:
    """Plan a continuous joint path of the ``moving`` joints through Cartesian ``waypoints``
    of their tools: one list per hand, in ``moving.chains`` order (one chain, e.g. ``right``
    (7 joints with the waist) or ``right_arm`` (5); or both hands, 12 joints in
    ``robot.joint_names`` order, one shared waist).

    With both hands the two lists must have the same length and the same ``kind`` at each
    index; segment k of both hands is followed with one common parameter (they start and end
    together), and the report's ``hands`` has an entry per hand ("right", "left").

    q_start: (n,) rad over ``moving.joint_names``, the configuration the path starts from
    (then ``waypoints[h][0].kind`` says how to get from its hand pose to waypoint 0); None
    starts at an IK solution of waypoint 0. Returns a JointPath over ``moving.joint_names``
    (its ``chain`` is ``moving.name``); its ``report`` (a PathReport) is computed on the fine
    resampling of the final spline: ``max_position_deviation_m``,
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
    IK solutions are chosen by clearance, the QP keeps every checked pair above its margin
    (with both hands the arms also avoid each other), joint moves that collide are planned
    around (OMPL), and every piece of the final spline is proved to keep the margin;
    ``report.avoidance`` says so. Two hands commanded closer together than its margin at a
    waypoint are refused (PlanningError naming the waypoint and both targets).

    Raises UnreachableError (a waypoint out of reach: which, by how much), PlanningError (a
    segment that cannot be followed without a discontinuity: where, why, and the options; a
    hand path through an obstacle: where, the pair; a joint move with no collision-free path
    in its time budget), InputError (malformed waypoints or options, or not one list of
    waypoints per moving hand).
    """
    o = options or PathOptions()
    chains = moving.chains
    lists = [list(w) for w in waypoints]
    if len(lists) != len(chains):
        raise InputError(f"expected one waypoint list per moving hand ({len(chains)}: "
                         f"{', '.join(c.name for c in chains)}), got {len(lists)}",
                         path="waypoints")
    if len(lists) == 2 and len(lists[0]) != len(lists[1]):
        raise InputError(f"right and left hands need the same number of waypoints (got "
                         f"{len(lists[0])} and {len(lists[1])})", path="waypoints")
    qs = None if q_start is None else moving.parse_q(q_start, "q_start")
    col = {j: i for i, j in enumerate(moving.joint_names)}
    hands = [make_hand(side_of(c), c, np.array([col[j] for j in c.joint_names]), wps)
             for c, wps in zip(chains, lists)]
    if collision is not None and len(lists) == 2:
        hands_apart(lists[0], lists[1], float(collision.margin))
    prob = PathProblem(name=moving.name, joint_names=moving.joint_names, lower=moving.lower,
                       upper=moving.upper, velocity=moving.velocity, hands=hands, options=o,
                       avoid=_avoidance(collision, moving.joint_names, q_full, o))
    return assemble_path(prob, qs)


def _avoidance(collision, joint_names, q_full, o: PathOptions):
    if collision is None:
        return None

    qf = np.zeros(collision.robot.nq) if q_full is None else np.asarray(q_full, dtype=float)
    return Avoidance.build(collision, joint_names, qf, seed=o.seed, budget_s=o.move_budget_s)


__all__ = ["plan_path"]
