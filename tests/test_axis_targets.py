"""Axis targets (one hand axis along a direction, the rotation about it free) and per-axis
orientation tolerances: the hand frame's named axes, the 5-D closed forms, their reach
answers, the numerical fallback, and the differential-IK rows."""

from __future__ import annotations

import math

import numpy as np
import pytest

from armplan.ik.axis import axis_kind, axis_reach, hand_axis, solve_axis_ik
from armplan.model.kinematics import fk, jacobian
from armplan.model.robot import default_robot
from armplan.path.diffik import DiffIK, HandTarget, axis_error, evaluate
from armplan.path.geometry import swing_twist_angles

ROUND_TRIP_TOL = 1e-9
"""m and rad: closed-form round trips FK(IK(target)) on the constrained components."""


@pytest.fixture(scope="module")
def robot():
    return default_robot()


def _rot(axis, ang):
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(ang) * K + (1 - math.cos(ang)) * (K @ K)


def test_hand_axes_at_home_point_where_documented(robot):
    # At home (arms hanging, thumbs forward) the fingers point down, the thumbs forward and
    # the palms toward the body: right palm +y (left of the right arm), left palm -y.
    for chain, palm_world in (("right", [0, 1, 0]), ("left", [0, -1, 0]),
                              ("right_arm", [0, 1, 0]), ("left_arm", [0, -1, 0])):
        ch = robot.chain(chain)
        R = fk(ch, np.zeros(ch.n))[:3, :3]
        np.testing.assert_allclose(R @ hand_axis(ch, "fingers"), [0, 0, -1], atol=1e-12)
        np.testing.assert_allclose(R @ hand_axis(ch, "thumb"), [1, 0, 0], atol=1e-12)
        np.testing.assert_allclose(R @ hand_axis(ch, "palm"), palm_world, atol=1e-12)
        # The hand frame itself: x forward, y to the robot's right, z down (both hands).
        np.testing.assert_allclose(R, np.diag([1.0, -1.0, -1.0]), atol=1e-12)
        assert axis_kind(ch, hand_axis(ch, "fingers")) == "along"
        assert axis_kind(ch, hand_axis(ch, "palm")) == "across"


@pytest.mark.parametrize("chain,name", [("right_arm", "palm"), ("left_arm", "thumb"),
                                        ("right", "palm"), ("left", "fingers"),
                                        ("right", "fingers"), ("left", "palm")])
def test_axis_ik_round_trips_in_closed_form(robot, chain, name):
    ch = robot.chain(chain)
    a = hand_axis(ch, name)
    rng = np.random.default_rng(7)
    solved = 0
    for _ in range(40):
        q0 = rng.uniform(ch.lower, ch.upper)
        T = fk(ch, q0)
        d = T[:3, :3] @ a
        r = solve_axis_ik(ch, T[:3, 3], name, d, numeric_fallback=False)
        if not r.success:
            continue
        solved += 1
        T1 = fk(ch, r.q)
        assert np.linalg.norm(T1[:3, 3] - T[:3, 3]) < ROUND_TRIP_TOL
        assert np.linalg.norm(T1[:3, :3] @ a - d) < ROUND_TRIP_TOL
        assert ch.within_limits(r.q)
        assert r.method == "analytic"
    assert solved >= 38  # the rest need the fallback (joint limits), tested below


def test_rotation_about_the_axis_is_free(robot):
    # Fingers on the 7-DOF chain: the wrist roll stays at the seed's, whatever it is, and
    # the target is met each time; the hands differ only by a rotation about the fingers.
    ch = robot.chain("left")
    a = hand_axis(ch, "fingers")
    p, d = np.array([0.42, 0.2, 1.0]), np.array([1.0, 0.0, -0.3])
    d = d / np.linalg.norm(d)
    rolls, Rs = [], []
    for roll in (-1.5, 0.0, 1.2):
        seed = np.zeros(ch.n)
        seed[-1] = roll
        r = solve_axis_ik(ch, p, "fingers", d, seed=seed)
        assert r.success and r.method == "analytic"
        assert r.q[-1] == pytest.approx(roll, abs=1e-12)
        T = fk(ch, r.q)
        assert np.linalg.norm(T[:3, 3] - p) < ROUND_TRIP_TOL
        assert np.linalg.norm(T[:3, :3] @ a - d) < ROUND_TRIP_TOL
        rolls.append(roll)
        Rs.append(T[:3, :3])
    # Relative rotation between solutions is about the fingers axis only.
    for Rk in Rs[1:]:
        Rrel = Rs[0].T @ Rk
        np.testing.assert_allclose(Rrel @ a, a, atol=1e-9)
    assert math.degrees(math.acos(np.clip((np.trace(Rs[0].T @ Rs[2]) - 1) / 2, -1, 1))) \
        == pytest.approx(math.degrees(2.7), abs=1e-6)


def test_fingers_on_the_5dof_arm_is_refused_with_the_nearest_direction(robot):
    ch = robot.chain("right_arm")
    p = np.array([0.35, -0.25, 1.1])
    d = np.array([1.0, 0.0, 0.0])
    r = solve_axis_ik(ch, p, "fingers", d, numeric_fallback=False)
    assert not r.success
    reach = axis_reach(ch, p, hand_axis(ch, "fingers"), d)
    assert not reach.reachable and reach.position_miss == 0
    # The nearest direction is reachable (closed form, to 1e-9) ...
    r2 = solve_axis_ik(ch, p, "fingers", reach.direction, numeric_fallback=False)
    assert r2.pos_err < ROUND_TRIP_TOL and r2.rot_err < ROUND_TRIP_TOL
    # ... and no reachable direction is nearer: the forearm directions the arm reaches at p
    # (position-only solutions over the swivel circle), sampled densely.
    from armplan.ik.armpoint import arm_wrist_ik
    Q, miss, _ = arm_wrist_ik(ch, p, np.linspace(-math.pi, math.pi, 3601))
    assert miss == 0
    z = np.array([fk(ch, q)[:3, 2] for q in Q[:, 0]])
    best = float(np.min(np.arccos(np.clip(z @ d, -1, 1))))
    assert reach.angle == pytest.approx(best, abs=1e-5)
    assert reach.angle <= best + 1e-12


def test_palm_out_of_reach_on_the_5dof_arm_gives_the_nearest_direction(robot):
    # A hand point straight out at full reach: the forearm is fixed along the arm, so the
    # palm can only face directions across it; asking it to face along the arm is refused.
    ch = robot.chain("right_arm")
    R0, p0 = fk(ch, np.zeros(5))[:3, :3], fk(ch, np.zeros(5))[:3, 3]
    shoulder = p0 + np.array([0, 0, 0.32643 + 0.44577])
    p = shoulder + np.array([0.77, 0.0, 0.0]) * 0.999
    d = np.array([1.0, 0.0, 0.2])
    d /= np.linalg.norm(d)
    r = solve_axis_ik(ch, p, "palm", d, numeric_fallback=False)
    assert not r.success
    reach = axis_reach(ch, p, hand_axis(ch, "palm"), d)
    assert not reach.reachable
    # The nearest direction is met (joint limits aside: this one bends elbow_b past its
    # 5 deg limit) to 1e-7 rad: it is where the two swivel roots meet (a tangency), where
    # rounding costs sqrt(eps).
    r2 = solve_axis_ik(ch, p, "palm", reach.direction, numeric_fallback=False)
    assert r2.pos_err < ROUND_TRIP_TOL and r2.rot_err < 1e-7
    assert 0 < reach.angle < math.radians(90)


def test_oblique_axis_uses_the_numeric_fallback(robot):
    ch = robot.chain("right")
    a = np.array([1.0, 0.0, 1.0]) / math.sqrt(2)
    q0 = np.array([0.2, 0.1, -0.6, -0.3, 0.4, -1.2, 0.3])
    T = fk(ch, q0)
    r = solve_axis_ik(ch, T[:3, 3], a, T[:3, :3] @ a)
    assert r.success and r.method == "numeric"
    T1 = fk(ch, r.q)
    assert np.linalg.norm(T1[:3, 3] - T[:3, 3]) < 1e-9
    assert np.linalg.norm(T1[:3, :3] @ a - T[:3, :3] @ a) < 1e-9


def test_swing_twist_against_a_constructed_rotation():
    rng = np.random.default_rng(3)
    a = np.array([0.0, 0.0, 1.0])
    for _ in range(50):
        R = _rot(rng.normal(size=3), rng.uniform(0, math.pi))
        swing, twist = rng.uniform(0, 3.0), rng.uniform(0, 3.0)
        k = np.cross(R @ a, rng.normal(size=3))          # a world axis across the hand axis
        Rt = _rot(k, swing) @ R @ _rot(a, twist)
        s, t = (float(x[0]) for x in swing_twist_angles(Rt[None], R[None], a))
        assert s == pytest.approx(swing, abs=1e-9)
        assert t == pytest.approx(twist, abs=1e-9)


def test_diffik_axis_target_constrains_only_that_axis(robot):
    ch = robot.chain("right")
    a = hand_axis(ch, "palm")
    q0 = np.array([0.1, 0.0, -0.7, -0.2, 0.3, -1.3, 0.2])
    T0 = fk(ch, q0)
    p = T0[:3, 3] + np.array([0.02, 0.01, -0.01])
    d = np.array([0.0, 0.0, -1.0])
    tgt = HandTarget(ch, np.arange(7), p, None, 1e-3, math.radians(0.5), axis=a, direction=d)
    ev = evaluate(tgt, q0, 7)
    assert ev.J.shape == (5, 7)
    # The angular rows annihilate a rotation about the hand axis: moving along the
    # Jacobian's null direction of a pure twist leaves the 2 rows' error unchanged.
    Jw = jacobian(ch, q0)[3:]
    aw = T0[:3, :3] @ a
    twist_only = np.linalg.lstsq(Jw, aw, rcond=None)[0]
    np.testing.assert_allclose(ev.J[3:] @ twist_only, 0.0, atol=1e-12)
    ik = DiffIK(ch.lower, ch.upper, np.full(7, 0.05))
    res = ik.converge(q0, [tgt], accuracy=1e-3, max_iter=200)
    assert res.converged
    T = fk(ch, res.q)
    assert np.linalg.norm(T[:3, 3] - p) < 1e-6
    assert axis_error(T[:3, :3] @ a, d)[1] < math.radians(0.5) * 1e-3


def test_per_axis_tolerance_rows_and_report(robot):
    ch = robot.chain("right")
    a = hand_axis(ch, "fingers")
    q0 = np.array([0.1, 0.0, -0.7, -0.2, 0.3, -1.3, 0.2])
    T0 = fk(ch, q0)
    # Target: the same fingers direction, 10 deg about it and 0.2 deg across it.
    k = np.cross(T0[:3, :3] @ a, [0.0, 0.0, 1.0])
    Rt = _rot(k, math.radians(0.2)) @ T0[:3, :3] @ _rot(a, math.radians(10))
    tgt = HandTarget(ch, np.arange(7), T0[:3, 3], Rt, 1e-3, math.radians(0.5), axis=a,
                     tol_roll=math.radians(15))
    ev = evaluate(tgt, q0, 7)
    assert math.degrees(ev.rot_err) == pytest.approx(0.2, abs=1e-9)
    assert math.degrees(ev.roll_err) == pytest.approx(10.0, abs=1e-9)
    # Within both per-axis tolerances (0.2 / 0.5, 10 / 15), though the total angle (10 deg)
    # is 20x the 0.5 deg a single tolerance would allow.
    assert ev.ratio(tgt) == pytest.approx(10 / 15, abs=1e-9)
    plain = HandTarget(ch, np.arange(7), T0[:3, 3], Rt, 1e-3, math.radians(0.5))
    assert evaluate(plain, q0, 7).ratio(plain) > 19


def test_segment_deviation_parts_for_axis_tracks_and_roll_axes():
    from armplan.path.geometry import (AxisTrack, LineSegment, deviation_parts, with_axis,
                                       with_roll_axis)
    rng = np.random.default_rng(5)
    a = np.array([0.0, -1.0, 0.0])
    d0, d1 = np.array([0.0, 0.0, -1.0]), np.array([1.0, 0.0, 0.0])
    seg = with_axis(LineSegment([0.3, -0.2, 1.0], [0.5, -0.2, 1.0]), AxisTrack(a, d0, d1))
    assert seg.rotation_change == pytest.approx(math.pi / 2, abs=1e-12)
    u = np.linspace(0, 1, 11)
    dirs = seg.axis_track.directions(u)
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(dirs[5], np.array([1.0, 0.0, -1.0]) / math.sqrt(2), atol=1e-14)
    # Hands whose axis is off the commanded direction by known angles, twisted at random.
    P = seg.positions(u)
    Rs = []
    off = np.radians(np.linspace(0, 3, 11))
    for k in range(11):
        k_ax = np.cross(dirs[k], rng.normal(size=3))
        Rbase = _rot(np.cross(a, dirs[k]), math.acos(np.clip(a @ dirs[k], -1, 1)))
        Rs.append(_rot(k_ax, off[k]) @ Rbase @ _rot(a, rng.uniform(-3, 3)))
    dp, dr, dt = deviation_parts(seg, P, np.array(Rs))
    np.testing.assert_allclose(dp, 0.0, atol=1e-12)
    np.testing.assert_allclose(dr, off, atol=1e-9)
    np.testing.assert_allclose(dt, 0.0)
    # A rotation segment with a roll axis: swing and twist against a constructed error.
    R0 = _rot([0.2, 0.5, -0.3], 1.1)
    seg2 = with_roll_axis(LineSegment([0.3, -0.2, 1.0], [0.3, -0.2, 1.0], R0, R0),
                          np.array([0.0, 0.0, 1.0]))
    sw, tw = math.radians(0.3), math.radians(12.0)
    k_ax = np.cross(R0[:, 2], [1.0, 0.0, 0.0])
    Rh = _rot(k_ax, sw) @ R0 @ _rot([0, 0, 1], tw)
    dp, dr, dt = deviation_parts(seg2, np.array([[0.3, -0.2, 1.0]]), Rh[None], np.array([0.5]))
    assert dr[0] == pytest.approx(sw, abs=1e-9) and dt[0] == pytest.approx(tw, abs=1e-9)
    s2, t2 = swing_twist_angles(R0[None], Rh[None], np.array([0.0, 0.0, 1.0]))
    assert s2[0] == pytest.approx(sw, abs=1e-9) and t2[0] == pytest.approx(tw, abs=1e-9)


def test_worked_example_and_rotation_from_axes(robot):
    from armplan.io.handframe import hand_frame_table
    from armplan.ik.axis import rotation_from_axes
    from armplan.model.robot import rpy_matrix
    table = hand_frame_table(robot)
    ex = table["example"]["hands"]
    assert ex["right"]["rpy_deg"] == [90.0, 0.0, 90.0]
    assert ex["left"]["rpy_deg"] == [-90.0, 0.0, -90.0]
    for side in ("right", "left"):
        ch = robot.chain(side)
        R = rpy_matrix(*np.radians(ex[side]["rpy_deg"]))
        np.testing.assert_allclose(R, rotation_from_axes(ch, fingers=[1, 0, 0], palm=[0, 0, -1]),
                                   atol=1e-12)
        np.testing.assert_allclose(R @ hand_axis(ch, "fingers"), [1, 0, 0], atol=1e-12)
        np.testing.assert_allclose(R @ hand_axis(ch, "palm"), [0, 0, -1], atol=1e-12)
    # The thumbs then point toward the body's mid-plane (left for the right hand).
    assert table["hands"]["right"]["axes"]["palm"]["at_home"].startswith("to the robot's left")


def test_cli_ik_axis_targets(capsys):
    import json
    from armplan_cli.main import main
    code = main(["ik", "--chain", "right_arm", "--position", "0.45,-0.25,1.2", "--palm",
                 "0,0,-1", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["success"] and out["method"] == "analytic"
    ch = default_robot().chain("right_arm")
    T = fk(ch, np.array(out["q"]))
    assert np.linalg.norm(T[:3, 3] - [0.45, -0.25, 1.2]) < ROUND_TRIP_TOL
    assert np.linalg.norm(T[:3, :3] @ hand_axis(ch, "palm") - [0, 0, -1]) < ROUND_TRIP_TOL
    # Out of reach (the elbow cannot come down to the hand's height): exit 1, and the
    # nearest reachable direction, which the arm meets at this position.
    code = main(["ik", "--chain", "right_arm", "--position", "0.45,-0.25,1.0", "--palm",
                 "0,0,-1", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 1 and not out["success"]
    near = np.array(out["axis"]["nearest_reachable_direction"])
    assert math.degrees(out["axis"]["nearest_angle"]) == pytest.approx(14.2, abs=0.05)
    r = solve_axis_ik(ch, [0.45, -0.25, 1.0], "palm", near, numeric_fallback=False)
    assert r.pos_err < ROUND_TRIP_TOL and r.rot_err < 1e-7
    assert out["rot_err"] == pytest.approx(out["axis"]["nearest_angle"], abs=1e-7)


def test_cli_robot_hand_prints_the_axes_and_draws_the_figure(tmp_path, capsys):
    from armplan_cli.main import main
    png = tmp_path / "hand.png"
    assert main(["robot", "hand", "-o", str(png)]) == 0
    out = capsys.readouterr().out
    assert "fingers  = +z" in out and "rpy_deg [90.0, 0.0, 90.0]" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_path_follows_a_palm_axis_line_with_the_rotation_about_it_free(robot):
    # A 5-DOF arm can hold the palm flat (an axis target) where a 6-D pose would be out of
    # reach: a 20 cm stroke at constant height, the palm normal within 0.5 deg of straight
    # down on the fine resampling of the final spline, the hand free to turn about it.
    from armplan.path.follow import Waypoint, plan_path
    from armplan.model.moving import MovingJoints
    from armplan.model.kinematics import fk_rp
    ch = robot.chain("right_arm")
    wps = [Waypoint([0.40, -0.15, 1.20], axis="palm", direction=[0, 0, -1], kind="joint"),
           Waypoint([0.40, -0.35, 1.20], axis="palm", direction=[0, 0, -1])]
    path = plan_path(MovingJoints(robot, ch.name), [wps])
    report = path.report
    assert report.max_position_deviation_m <= 1e-3
    assert report.max_orientation_deviation_rad <= math.radians(0.5)
    assert report.orientation_targets == ("palm axis",)
    s = np.linspace(0, 1, 401)
    R, p = fk_rp(ch, path(s))
    palm = R @ hand_axis(ch, "palm")
    seg = np.asarray(path.knot_segment)
    assert np.degrees(np.arccos(np.clip(-palm[:, 2], -1, 1))).max() < 0.5 + 1e-9
    # The rotation about the palm normal is not held: the thumb's heading changes.
    thumb = R @ hand_axis(ch, "thumb")
    heading = np.degrees(np.arctan2(thumb[:, 1], thumb[:, 0]))
    assert np.ptp(heading) > 1.0
    assert seg.shape[0] == path.q.shape[0]


def test_path_reports_the_roll_about_the_fingers_apart(robot):
    # A rotation-only segment (the hand stays put, turns 60 deg about the fingers) with a roll
    # tolerance: the swing and the twist are reported apart, each within its tolerance.
    from armplan.ik.axis import rotation_from_axes
    from armplan.path.follow import PathOptions, Waypoint, plan_path
    from armplan.model.moving import MovingJoints
    ch = robot.chain("left")
    R0 = rotation_from_axes(ch, fingers=[1, 0, 0], palm=[0, -1, 0])
    R1 = _rot([1, 0, 0], math.radians(-60)) @ R0
    p = [0.40, 0.20, 1.05]
    wps = [Waypoint(p, rotation=R0, kind="joint"), Waypoint(p, rotation=R1)]
    path = plan_path(MovingJoints(robot, ch.name), [wps],
                     options=PathOptions(tol_roll=math.radians(2.0)))
    report = path.report
    assert report.max_roll_deviation_rad is not None
    assert report.max_orientation_deviation_rad <= math.radians(0.5)
    assert report.max_roll_deviation_rad <= math.radians(2.0)
    assert report.segments[-1].orientation == "rotation, roll apart"
    assert report.max_position_deviation_m <= 1e-3


def test_refused_axis_target_only_where_the_closed_form_is_complete(robot):
    from armplan.ik.axis import refused_axis_target
    arm, full = robot.chain("right_arm"), robot.chain("right")
    p = [0.45, -0.25, 1.0]
    assert "fingers" in refused_axis_target(arm, p, "fingers", [1, 0, 0])
    assert "palm" in refused_axis_target(arm, p, "palm", [0, 0, -1])
    assert refused_axis_target(arm, [0.45, -0.25, 1.2], "palm", [0, 0, -1]) == ""
    # The 7-DOF chains are left to the planner (their waist search is not complete here).
    assert refused_axis_target(full, p, "fingers", [1, 0, 0]) == ""
    assert solve_axis_ik(full, p, "fingers", [1, 0, 0]).success


def test_both_hands_axis_targets(robot):
    # Both palms down, 1.2 m high, each hand on its own line: the QP's axis rows per hand.
    from armplan.path.follow import plan_path
    from armplan.model.moving import BOTH, MovingJoints
    from armplan.path.options import Waypoint
    down = [0, 0, -1]
    wr = [Waypoint([0.40, -0.20, 1.2], axis="palm", direction=down, kind="joint"),
          Waypoint([0.45, -0.30, 1.2], axis="palm", direction=down)]
    wl = [Waypoint([0.40, 0.20, 1.2], axis="palm", direction=down, kind="joint"),
          Waypoint([0.45, 0.30, 1.2], axis="palm", direction=down)]
    report = plan_path(MovingJoints(robot, BOTH), [wr, wl]).report
    assert report.max_position_deviation_m <= 1e-3
    assert report.max_orientation_deviation_rad <= math.radians(0.5)
    assert report.orientation_targets == ("palm axis",)


def test_numeric_fit_reports_finite_residuals_when_its_budget_is_spent(robot):
    # With no LM calls left in the budget, the first start still runs one call, so an
    # unreachable target is reported by a real residual (it printed "inf m").
    from armplan.ik.numeric import casadi_lm
    from armplan.model.robot import rpy_matrix
    ch = robot.chain("right")
    R = rpy_matrix(math.radians(1.5707963), 0.0, math.radians(1.5707963))
    q, pe, re, steps, tried, ok = casadi_lm(ch, np.array([0.45, -0.25, 1.05]), R,
                                            np.zeros((3, 7)), np.zeros(7), calls=0)
    assert math.isfinite(pe) and math.isfinite(re) and tried >= 1
