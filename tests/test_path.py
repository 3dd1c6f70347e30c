"""Tests of the path stage: geometry, the differential-IK QP, and Cartesian waypoints to q(s).

Every deviation check resamples the returned JointPath itself (never trusting only the
report, and never only at the knots) and measures the hand against the commanded segment.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from armplan.path.diffik import DiffIK, HandTarget, evaluate, rotation_error
from armplan.errors import InputError, PlanningError, UnreachableError
from armplan.path.geometry import LineSegment, arc_about, arc_through, deviation, slerp
from armplan.model.kinematics import fk, fk_frames, fk_rp, rotation_angle
from armplan.path.follow import plan_path
from armplan.model.moving import BOTH, MovingJoints
from armplan.path.options import PathOptions, Waypoint
from armplan.model.robot import rpy_matrix

TOL_POS = 1e-3          # m, the default tolerance
TOL_ROT = math.radians(0.5)
CHECK_SAMPLES = 3000    # independent resampling of the final spline
EXACT = 1e-9            # geometry identities



def _resampled_deviation(chain, jp, segments, cols=None):
    """Max position (m) and orientation (rad) deviation of the hand from the union of the
    commanded ``segments`` (each sample is compared with the nearest segment), on a uniform
    resampling of the spline independent of the planner's own."""
    s = np.linspace(0.0, jp.s[-1], CHECK_SAMPLES)
    Q = jp(s)
    if cols is not None:
        Q = Q[:, cols]
    R, p = fk_rp(chain, Q)
    best_p = np.full(s.shape, np.inf)
    best_r = np.zeros(s.shape)
    for seg in segments:
        dp, dr = deviation(seg, p, R if seg.has_rotation else None)
        better = dp < best_p
        best_p = np.where(better, dp, best_p)
        best_r = np.where(better, dr, best_r)
    return float(best_p.max()), float(best_r.max()), Q


def _assert_clean(jp, bound):
    """No NaN, no knot step above the bound, no jump on a fine resampling."""
    assert np.all(np.isfinite(jp.q))
    assert np.abs(np.diff(jp.q, axis=0)).max() <= bound + 1e-9
    Q = jp(np.linspace(0.0, jp.s[-1], CHECK_SAMPLES))
    assert np.all(np.isfinite(Q))
    assert np.abs(np.diff(Q, axis=0)).max() <= bound
    assert jp.report.max_joint_step_rad <= bound
    assert jp.report.max_knot_step_rad <= bound + 1e-9


# --------------------------------------------------------------------------- geometry

def test_slerp_ends_and_midpoint():
    R0 = rpy_matrix(0.1, -0.2, 0.3)
    R1 = rpy_matrix(-0.4, 0.5, 1.2)
    Rs = slerp(R0, R1, np.array([0.0, 0.5, 1.0]))
    assert np.abs(Rs[0] - R0).max() < EXACT and np.abs(Rs[2] - R1).max() < EXACT
    total = float(rotation_angle(R0, R1))
    assert abs(float(rotation_angle(R0, Rs[1])) - total / 2) < 1e-9
    assert abs(float(rotation_angle(Rs[1], R1)) - total / 2) < 1e-9


def test_arc_through_three_points_and_projection():
    a, b, c = np.array([0.4, -0.1, 1.1]), np.array([0.4, -0.2, 1.2]), np.array([0.4, -0.3, 1.1])
    arc = arc_through(a, b, c)
    assert abs(arc.radius - 0.1) < EXACT
    assert np.abs(arc.positions(np.array([0.0]))[0] - a).max() < EXACT
    assert np.abs(arc.end - c).max() < EXACT
    assert np.abs(arc.positions(arc.project(b[None, :]))[0] - b).max() < EXACT
    # Points off the curve: distance to the circle; beyond the ends: to the nearest end.
    dp, _ = deviation(arc, np.array([[0.4, -0.2, 1.25], [0.4, -0.2, 1.0]]))
    assert abs(dp[0] - 0.05) < EXACT
    assert abs(dp[1] - math.hypot(0.1, 0.1)) < EXACT


def test_arc_about_axis_and_line_projection():
    arc = arc_about([0.5, 0.0, 1.0], [0.4, 0.0, 1.0], [0, 0, 1], math.pi / 2)
    assert np.abs(arc.end - [0.4, 0.1, 1.0]).max() < EXACT
    line = LineSegment([0, 0, 0], [1, 0, 0])
    assert np.allclose(line.project(np.array([[0.3, 1, 0], [-1, 0, 0], [2, 0, 0]])), [0.3, 0, 1])
    with pytest.raises(InputError, match="collinear"):
        arc_through([0, 0, 0], [0.5, 0, 0], [1, 0, 0])


def test_rotation_error_is_the_rotation_vector():
    R = rpy_matrix(0.2, -0.1, 0.4)
    for ang in (1e-9, 0.3, math.pi - 1e-6):
        axis = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
        K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        Rd = np.eye(3) + math.sin(ang) * K + (1 - math.cos(ang)) * K @ K
        v = rotation_error(Rd @ R, R)
        assert np.abs(v - ang * axis).max() < 1e-6


def test_diffik_respects_limits_and_converges(robot):
    ch = robot.chain("right")
    ik = DiffIK(ch.lower, ch.upper, 0.2)
    q0 = np.array([0.0, 0.0, 0.0, -0.6, 0.0, -1.4, 0.0])
    qt = q0 + np.array([0.1, 0.05, -0.2, 0.2, 0.3, 0.3, 0.4])
    T = fk(ch, qt)
    tgt = HandTarget(ch, np.arange(7), T[:3, 3], T[:3, :3], TOL_POS, TOL_ROT)
    r = ik.converge(q0, [tgt], max_iter=100, posture_iters=0)
    assert r.converged and r.pos_err < 0.02 * TOL_POS and r.rot_err < 0.02 * TOL_ROT
    # A target beyond the waist limit: the step stays inside the limits.
    far = HandTarget(ch, np.arange(7), np.array([0.0, 0.6, 1.2]), None, TOL_POS, TOL_ROT)
    r = ik.converge(q0, [far], max_iter=50, posture_iters=0)
    assert np.all(r.q >= ch.lower - 1e-12) and np.all(r.q <= ch.upper + 1e-12)


# --------------------------------------------------------------------------- lines and circles

@pytest.mark.parametrize("chain_name", ["right_arm", "right"])
def test_line_20cm_position_only(robot, chain_name):
    ch = robot.chain(chain_name)
    a, b = np.array([0.35, -0.30, 1.10]), np.array([0.35, -0.10, 1.10])
    jp = plan_path(MovingJoints(robot, ch.name), [[Waypoint(a), Waypoint(b)]])
    dp, _, _ = _resampled_deviation(ch, jp, [LineSegment(a, b)])
    assert dp <= TOL_POS
    assert jp.report.max_position_deviation_m <= TOL_POS
    _assert_clean(jp, PathOptions().max_joint_step)
    assert np.linalg.norm(fk(ch, jp.q[0])[:3, 3] - a) <= TOL_POS
    assert np.linalg.norm(fk(ch, jp.q[-1])[:3, 3] - b) <= TOL_POS
    assert jp.joint_names == tuple(ch.joint_names)
    assert jp.report.solve_time_s > 0


def test_lines_full_pose_7dof_with_slerp(robot):
    ch = robot.chain("right")
    q0 = np.array([0.0, 0.0, 0.0, -0.6, 0.0, -1.4, 0.0])
    T = [fk(ch, q0 + d) for d in (np.zeros(7), [0.1, 0.05, -0.3, 0.2, 0.3, 0.3, 0.4],
                                  [0.2, 0.1, -0.3, 0.4, 0.1, 0.6, -0.4])]
    wps = [Waypoint(t[:3, 3], t[:3, :3]) for t in T]
    jp = plan_path(MovingJoints(robot, ch.name), [wps], q_start=q0)
    segs = [LineSegment(T[i][:3, 3], T[i + 1][:3, 3], T[i][:3, :3], T[i + 1][:3, :3])
            for i in range(2)]
    dp, dr, _ = _resampled_deviation(ch, jp, segs)
    assert dp <= TOL_POS and dr <= TOL_ROT
    assert jp.report.max_orientation_deviation_rad <= TOL_ROT
    _assert_clean(jp, PathOptions().max_joint_step)
    Te = fk(ch, jp.q[-1])
    assert float(rotation_angle(Te[:3, :3], T[2][:3, :3])) <= TOL_ROT


@pytest.mark.parametrize("chain_name", ["right_arm", "right"])
def test_full_circle_10cm(robot, chain_name):
    ch = robot.chain(chain_name)
    c = np.array([0.40, -0.20, 1.15])
    p0 = c + [0.0, 0.10, 0.0]
    wps = [Waypoint(p0), Waypoint(p0, kind="arc", centre=c, normal=[1, 0, 0], angle=2 * math.pi)]
    jp = plan_path(MovingJoints(robot, ch.name), [wps])
    arc = arc_about(p0, c, [1, 0, 0], 2 * math.pi)
    dp, _, _ = _resampled_deviation(ch, jp, [arc])
    assert dp <= TOL_POS
    _assert_clean(jp, PathOptions().max_joint_step)


def test_arc_via_point_with_tighter_tolerance(robot):
    ch = robot.chain("right")
    a, v, b = [0.35, -0.30, 1.05], [0.42, -0.20, 1.15], [0.35, -0.10, 1.05]
    tol = 2e-4
    jp = plan_path(MovingJoints(robot, ch.name),
                   [[Waypoint(a), Waypoint(b, kind="arc", via=v, tol_pos=tol)]])
    dp, _, _ = _resampled_deviation(ch, jp, [arc_through(a, v, b)])
    assert dp <= tol


def test_smaller_joint_step_bound_is_held(robot):
    ch = robot.chain("right_arm")
    bound = 0.01
    jp = plan_path(MovingJoints(robot, ch.name),
                   [[Waypoint([0.35, -0.30, 1.10]), Waypoint([0.30, -0.05, 1.25])]],
                   options=PathOptions(max_joint_step=bound))
    _assert_clean(jp, bound)


def test_joint_move_then_line(robot):
    ch = robot.chain("right_arm")
    wps = [Waypoint([0.35, -0.3, 1.1]), Waypoint([0.3, -0.1, 1.3], kind="joint"),
           Waypoint([0.45, -0.1, 1.3])]
    jp = plan_path(MovingJoints(robot, ch.name), [wps])
    _assert_clean(jp, PathOptions().max_joint_step)
    Q = jp(np.linspace(0, 1, CHECK_SAMPLES))
    assert np.all(Q >= ch.lower - 1e-9) and np.all(Q <= ch.upper + 1e-9)
    assert jp.report.segments[0].kind == "joint"
    assert "joint move" in jp.report.ik_method[1]
    # The joint move is free, so only the last segment is measured: from where it starts.
    s_line = jp.s[jp.knot_segment.index(2) - 1]
    s = np.linspace(s_line, 1.0, 500)
    R, p = fk_rp(ch, jp(s))
    dpl, _ = deviation(LineSegment([0.3, -0.1, 1.3], [0.45, -0.1, 1.3]), p)
    assert dpl.max() <= TOL_POS


# --------------------------------------------------------------------------- singularities

def _arc_about_joint(ch, qa, j, dq):
    """Waypoints of the arc the hand (pose) follows when only joint j moves by dq: exactly
    reachable by the 5-DOF arm, through whatever singularity q_j crosses."""
    Rf, pf = fk_frames(ch, qa)
    z, o = Rf[0, j, :, 2], pf[0, j]
    Ta = fk(ch, qa)
    qb = qa.copy()
    qb[j] += dq
    Tb = fk(ch, qb)
    c = o + ((Ta[:3, 3] - o) @ z) * z
    wps = [Waypoint(Ta[:3, 3], Ta[:3, :3]),
           Waypoint(Tb[:3, 3], Tb[:3, :3], kind="arc", centre=c, normal=z, angle=dq)]
    return wps, arc_about(Ta[:3, 3], c, z, dq, Ta[:3, :3], Tb[:3, :3]), qb


SINGULAR_CASES = {
    # arm pointing straight forward (q2 = -pi/2) crossed by swinging shoulder_b
    "shoulder": (np.array([0.0, -math.pi / 2 - 0.4, 0.3, -1.0, 0.2]), 1, 0.8, "min_abs_sin_th2"),
    # straight arm (q4 = 0) crossed by unbending the elbow to +2.9 deg
    "elbow": (np.array([0.0, -0.8, 0.3, -0.4, 0.2]), 3, 0.45, "min_abs_sin_th4"),
}


@pytest.mark.parametrize("which", sorted(SINGULAR_CASES))
def test_singularity_crossed_smoothly(robot, which):
    ch = robot.chain("right_arm")
    qa, j, dq, key = SINGULAR_CASES[which]
    wps, arc, qb = _arc_about_joint(ch, qa, j, dq)
    jp = plan_path(MovingJoints(robot, ch.name), [wps], q_start=qa,
                   options=PathOptions(singularity="cross"))
    dp, dr, _ = _resampled_deviation(ch, jp, [arc])
    assert dp <= TOL_POS and dr <= TOL_ROT
    _assert_clean(jp, PathOptions().max_joint_step)
    assert getattr(jp.report.hands["right"], key) < 0.01          # it really went through
    assert any(c.singularity == which for c in jp.report.branch_changes)
    assert np.abs(jp.q[-1] - qb).max() < 1e-3              # and on the expected branch


@pytest.mark.parametrize("which", sorted(SINGULAR_CASES))
def test_singularity_refused_with_explanation(robot, which):
    ch = robot.chain("right_arm")
    qa, j, dq, _ = SINGULAR_CASES[which]
    wps, _, _ = _arc_about_joint(ch, qa, j, dq)
    with pytest.raises(PlanningError) as exc:
        plan_path(MovingJoints(robot, ch.name), [wps], q_start=qa,
                  options=PathOptions(singularity="refuse"))
    msg = str(exc.value)
    assert msg.startswith("waypoints[1]: ") and f"{which} singularity" in msg and "fraction" in msg
    assert "`path.singularity: cross`" in msg and "`waypoints[1].segment: joint`" in msg
    assert ("right_shoulder_b" if which == "shoulder" else "right_elbow_b") in msg


# --------------------------------------------------------------------------- failures explained

def test_unreachable_waypoint_names_index_and_distance(robot):
    ch = robot.chain("right_arm")
    shoulder = fk(robot.chain("waist"), np.zeros(2))[:3, 3]
    reach = 0.32643 + 0.44577
    far = shoulder + np.array([reach + 0.1, 0.0, 0.0])
    with pytest.raises(UnreachableError) as exc:
        plan_path(MovingJoints(robot, ch.name),
                  [[Waypoint([0.35, -0.3, 1.1]), Waypoint([0.35, -0.1, 1.1]), Waypoint(far)]])
    msg = str(exc.value)
    assert msg.startswith("waypoints[2]: the waypoint at (")
    got = float(msg.split("out of reach by ")[1].split(" m")[0])
    assert abs(got - 0.1) < 2e-3


def test_5dof_pose_line_explains_the_discontinuity(robot):
    ch = robot.chain("right_arm")
    qa = np.array([0.0, -0.6, 0.0, -1.4, 0.0])
    Ta, Tb = fk(ch, qa), fk(ch, qa + [0.5, -0.4, 0.8, 0.5, 0.6])
    wps = [Waypoint(Ta[:3, 3], Ta[:3, :3]), Waypoint(Tb[:3, 3], Tb[:3, :3])]
    with pytest.raises(PlanningError) as exc:
        plan_path(MovingJoints(robot, ch.name), [wps], q_start=qa)
    msg = str(exc.value)
    assert msg.startswith("waypoints[1]: ") and "fraction" in msg and "joint" in msg
    assert "relax the orientation" in msg and "`waypoints[1].segment: joint`" in msg
    # The advice works: a joint-space move to the same pose is planned.
    wps[1] = Waypoint(Tb[:3, 3], Tb[:3, :3], kind="joint")
    jp = plan_path(MovingJoints(robot, ch.name), [wps], q_start=qa)
    assert float(rotation_angle(fk(ch, jp.q[-1])[:3, :3], Tb[:3, :3])) <= TOL_ROT


def test_bad_input_is_input_error(robot):
    with pytest.raises(InputError):
        Waypoint([0.3, 0.1])
    with pytest.raises(InputError):
        Waypoint([0.3, 0.1, 1.0], kind="arc")
    with pytest.raises(InputError):
        Waypoint([0.3, 0.1, 1.0], kind="spline")
    with pytest.raises(InputError):
        PathOptions(singularity="avoid")
    with pytest.raises(InputError):
        plan_path(MovingJoints(robot, "right_arm"), [[Waypoint([0.35, -0.3, 1.1])]],
                  q_start=[0.0] * 3)
    # Quaternion and roll-pitch-yaw forms of a rotation.
    w = Waypoint([0.3, -0.2, 1.1], rotation=[1.0, 0.0, 0.0, 0.0])
    assert np.allclose(w.rotation, np.eye(3))
    w = Waypoint([0.3, -0.2, 1.1], rotation=[0.0, 0.0, math.pi / 2])
    assert np.allclose(w.rotation @ [1, 0, 0], [0, 1, 0])


# --------------------------------------------------------------------------- property test

BOX = dict(x=(0.28, 0.45), y=(-0.40, -0.05), z=(0.95, 1.35))  # inside the right hand's reach


def _point():
    return st.tuples(*(st.floats(*BOX[k], allow_nan=False) for k in "xyz")).map(np.array)


@settings(max_examples=15, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(a=_point(), b=_point(), c=_point(), kinds=st.sampled_from(["line-line", "line-arc"]))
def test_random_segment_pairs(robot, a, b, c, kinds):
    ch = robot.chain("right_arm")
    if min(np.linalg.norm(b - a), np.linalg.norm(c - b)) < 1e-3:
        return  # degenerate pair: nothing to follow
    segs = [LineSegment(a, b)]
    wps = [Waypoint(a), Waypoint(b)]
    if kinds == "line-arc":
        via = 0.5 * (b + c) + np.array([0.03, 0.0, 0.0])
        if np.linalg.norm(np.cross(c - b, [1.0, 0.0, 0.0])) < 1e-3:
            return  # b, via, c on one line along x: no arc through them
        segs.append(arc_through(b, via, c))
        wps.append(Waypoint(c, kind="arc", via=via))
    else:
        segs.append(LineSegment(b, c))
        wps.append(Waypoint(c))
    jp = plan_path(MovingJoints(robot, ch.name), [wps])
    dp, _, _ = _resampled_deviation(ch, jp, segs)
    assert dp <= TOL_POS
    _assert_clean(jp, PathOptions().max_joint_step)


# --------------------------------------------------------------------------- both arms

def test_both_arms_shared_waist(robot):
    rw = [Waypoint([0.35, -0.25, 1.10]), Waypoint([0.35, -0.05, 1.10])]
    lw = [Waypoint([0.35, 0.25, 1.10]), Waypoint([0.35, 0.05, 1.20])]
    jp = plan_path(MovingJoints(robot, BOTH), [rw, lw])
    assert jp.q.shape[1] == 12 and jp.joint_names == tuple(robot.joint_names)
    for side, wps in (("right", rw), ("left", lw)):
        ch = robot.chain(side)
        dp, _, _ = _resampled_deviation(ch, jp, [LineSegment(wps[0].position, wps[1].position)],
                                        cols=list(ch.joint_index))
        assert dp <= TOL_POS, side
        assert jp.report.hands[side].chain == side
    _assert_clean(jp, PathOptions().max_joint_step)
    waist = jp(np.linspace(0, 1, CHECK_SAMPLES))[:, :2]
    assert np.abs(np.diff(waist, axis=0)).max() < 1e-3  # continuous (and shared by construction)


def test_both_arms_waist_must_move(robot):
    """Both hands far to the right: only a waist turn reaches, shared by the two arms."""
    ch_r = robot.chain("right")
    q = np.zeros(12)
    q[:2] = [-0.5, 0.2]
    r = robot.chain("right").joint_index
    left = robot.chain("left").joint_index
    q[list(r[2:])] = [0.0, -0.8, 0.2, -1.2, 0.0]
    q[list(left[2:])] = [0.0, -0.8, -0.2, -1.2, 0.0]
    pr = fk(ch_r, q[list(r)])[:3, 3]
    pl = fk(robot.chain("left"), q[list(left)])[:3, 3]
    rw = [Waypoint(pr), Waypoint(pr + [0.0, 0.1, 0.05])]
    lw = [Waypoint(pl), Waypoint(pl + [0.0, 0.1, 0.05])]
    jp = plan_path(MovingJoints(robot, BOTH), [rw, lw], q_start=q)
    for side, wps in (("right", rw), ("left", lw)):
        ch = robot.chain(side)
        dp, _, _ = _resampled_deviation(ch, jp, [LineSegment(wps[0].position, wps[1].position)],
                                        cols=list(ch.joint_index))
        assert dp <= TOL_POS, side
    _assert_clean(jp, PathOptions().max_joint_step)


def test_both_arms_unequal_lists_rejected(robot):
    with pytest.raises(InputError):
        plan_path(MovingJoints(robot, BOTH), [[Waypoint([0.35, -0.25, 1.1])], []])


# --------------------------------------------------------------------------- redundancy

WAIST_BOUND = math.radians(10.0)   # the waist of `right` on a line the arm alone can follow


def test_diffik_posture_step_is_taken_in_the_null_space_whatever_the_damping(robot):
    """With the hand on its target and a large damping, one step moves the waist back by
    (nearly) the posture gain times its error, the arm keeping the hand still (M-weighted null
    space: the waist is expensive, the arm compensates), not by a damped fraction of it."""
    ch = robot.chain("right")
    q = np.array([0.1, -0.3, 0.0, -0.6, 0.1, -1.4, 0.0])
    p = fk(ch, q)[:3, 3]
    metric = np.array([100.0, 100.0, 1, 1, 1, 1, 1])
    ik = DiffIK(ch.lower, ch.upper, 0.2, damping=10.0, joint_weights=metric, posture_gain=0.2)
    ev = evaluate(HandTarget(ch, np.arange(7), p, None, TOL_POS, TOL_ROT), q, 7)
    q_ref = q.copy()
    q_ref[:2] = 0.0
    dq = ik.step_to(q, [ev], q_ref).dq
    np.testing.assert_allclose(dq[:2], -0.2 * q[:2], rtol=0.1)
    assert np.linalg.norm(fk(ch, q + dq)[:3, 3] - p) < 0.05 * np.abs(dq).max()  # 1st order


@pytest.mark.parametrize("target", [[0.40, -0.25, 1.05], [0.40, -0.15, 1.25]])
def test_waist_stays_near_its_start_on_a_line_from_home(robot, target):
    """problems/reach.yaml and circle.yaml: a line from home (arm hanging, elbow singularity)
    to a point in front of the chest that the arm alone reaches. The heavy waist moves only
    while the straight arm cannot lift the hand, stays within WAIST_BOUND of its start and
    comes back towards it; it used to end on its -30 deg limit (uniform metric: its long
    lever made it the cheapest joint)."""
    ch = robot.chain("right")
    q0 = np.zeros(7)
    p0 = fk(ch, q0)[:3, 3]
    wps = [Waypoint(target)]
    jp = plan_path(MovingJoints(robot, ch.name), [wps], q_start=q0, options=PathOptions(seed=1))
    dp, _, Q = _resampled_deviation(ch, jp, [LineSegment(p0, target)])
    assert dp <= TOL_POS
    assert np.linalg.norm(fk(ch, jp.q[-1])[:3, 3] - target) <= TOL_POS
    _assert_clean(jp, PathOptions().max_joint_step)
    waist = np.abs(Q[:, :2] - q0[:2])
    assert waist.max() <= WAIST_BOUND
    assert np.abs(jp.q[-1, :2]).max() <= 0.5 * waist.max()        # returns towards its start
    # The metric is what keeps it there: a uniform one sends the waist much further.
    flat = plan_path(MovingJoints(robot, ch.name), [wps], q_start=q0,
                     options=PathOptions(seed=1, joint_weights=np.ones(7)))
    assert np.abs(flat.q[:, :2]).max() > 2 * waist.max()


# --------------------------------------------------------------------------- IK module hook

def test_uses_armplan_ik_when_present(robot, monkeypatch):
    """plan_path takes waypoint IK from armplan.ik.solve_ik (faked here with the documented
    IKResult fields), nearest solution to the seed, and says so; where solve_ik raises an
    armplan error (a chain without a closed form), the QP IK takes over and says why."""
    import types

    import armplan.path.planner as ikmod
    from armplan.ik.analytic import NotApplicable

    ch = robot.chain("right_arm")
    q_true = np.array([0.1, -0.7, 0.2, -1.3, 0.3])
    far = q_true + np.array([0.0, 0.0, 0.0, 0.0, 2.0])  # another solution (q5 is free)
    target = fk(ch, q_true)[:3, 3]
    calls = []

    def fake_solve_ik(chain, position, rotation=None, seed=None, all_solutions=False):
        calls.append(seed)
        return types.SimpleNamespace(q=far, success=True, pos_err=0.0, rot_err=0.0,
                                     within_limits=True, reason="", solutions=[far, q_true],
                                     singular=False)

    monkeypatch.setattr(ikmod, "solve_ik", fake_solve_ik, raising=False)
    jp = plan_path(MovingJoints(robot, ch.name),
                   [[Waypoint(target), Waypoint(target + [0.0, 0.05, 0.0])]])
    assert calls and "armplan.ik.solve_ik" in jp.report.ik_method[0]
    assert np.linalg.norm(fk(ch, jp.q[0])[:3, 3] - target) <= TOL_POS

    def broken(*args, **kwargs):
        raise NotApplicable("no closed form for this chain")

    monkeypatch.setattr(ikmod, "solve_ik", broken, raising=False)
    jp = plan_path(MovingJoints(robot, ch.name),
                   [[Waypoint(target), Waypoint(target + [0.0, 0.05, 0.0])]])
    assert "solve_ik raised NotApplicable" in jp.report.ik_method[0]
