"""Collision avoidance in the path stage (armplan.path.avoid through plan_path): every result
is resampled densely and its clearance computed by the collision model itself (coal through
Pinocchio), independently of the planner's own proofs."""

from __future__ import annotations

import numpy as np
import pytest

from armplan.collision import CollisionModel
from armplan.errors import PlanningError
from armplan.model.shapes import Shape
from armplan.path.follow import PathOptions, Waypoint, plan_path
from armplan.model.moving import BOTH, MovingJoints

MARGIN = 0.01
DENSE = 4000
TOL_POS = 1e-3


def _ball(name, xyz, r):
    T = np.eye(4)
    T[:3, 3] = xyz
    return Shape(name, "sphere", "world", (r,), T)


def _box(name, xyz, size):
    T = np.eye(4)
    T[:3, 3] = xyz
    return Shape(name, "box", "world", tuple(size), T)


def _min_clearance(cm, robot, jp):
    Q = jp(np.linspace(0.0, jp.s[-1], DENSE))
    full = np.zeros((Q.shape[0], robot.nq))
    full[:, [robot.joint_names.index(n) for n in jp.joint_names]] = Q
    c = cm.clearance(full) - cm.margins[None, :]
    k = int(np.argmin(c.min(axis=0)))
    return float(c.min()) + MARGIN, cm.pair_names[k]


@pytest.fixture(scope="module")
def body(robot):
    return CollisionModel(robot, margin=MARGIN)


CROSS = [Waypoint(position=np.array([0.35, -0.25, 1.05]), kind="joint"),
         Waypoint(position=np.array([0.30, 0.12, 1.15]))]   # to the left side of the chest


def test_cross_body_reach_goes_through_the_torso_without_avoidance(robot, body):
    jp = plan_path(MovingJoints(robot, "right"), [CROSS], q_start=np.zeros(7))
    c, pair = _min_clearance(body, robot, jp)
    assert c < -0.05 and "torso" in pair            # the forearm inside the torso


@pytest.mark.slow  # the example problems plan the same end to end
def test_cross_body_reach_is_planned_clear_of_the_torso(robot, body):
    jp = plan_path(MovingJoints(robot, "right"), [CROSS], q_start=np.zeros(7), collision=body)
    c, _ = _min_clearance(body, robot, jp)
    assert c >= MARGIN
    assert jp.report.max_position_deviation_m <= TOL_POS
    av = jp.report.avoidance
    assert av.min_clearance_m >= MARGIN and av.margin_m == MARGIN


@pytest.mark.slow  # the example problems plan the same end to end
def test_hand_line_through_an_obstacle_is_refused_with_where_and_the_pair(robot):
    cm = CollisionModel(robot, obstacles=[_ball("ball", [0.33, -0.05, 1.10], 0.05)],
                        margin=MARGIN)
    with pytest.raises(PlanningError, match=r"waypoints\[1\]: the line segment from "
                                            r"`waypoints\[0\]` \(at fraction .*hand at .*ball"
                                            r".*`waypoints\[1\].segment: joint`"):
        plan_path(MovingJoints(robot, "right"), [CROSS], q_start=np.zeros(7), collision=cm)


def test_joint_move_is_planned_around_a_box_and_is_deterministic(robot):
    chain = robot.chain("right")
    # a box between the hanging arm and a point in front: the straight joint move hits it
    cm = CollisionModel(robot, obstacles=[_box("box", [0.25, -0.25, 0.75], [0.08, 0.16, 0.06])],
                        margin=MARGIN)
    wps = [Waypoint(position=np.array([0.45, -0.25, 0.95]), kind="joint")]
    straight = plan_path(MovingJoints(robot, chain.name), [wps], q_start=np.zeros(7))
    assert _min_clearance(cm, robot, straight)[0] < 0            # the straight move hits it
    a = plan_path(MovingJoints(robot, chain.name), [wps], q_start=np.zeros(7), collision=cm,
                  options=PathOptions(seed=3))
    mv = a.report.avoidance.joint_moves[0]
    assert not mv.straight and mv.planner == "RRTConnect"
    c, _ = _min_clearance(cm, robot, a)
    assert c >= MARGIN
    b = plan_path(MovingJoints(robot, chain.name), [wps], q_start=np.zeros(7), collision=cm,
                  options=PathOptions(seed=3))
    assert np.array_equal(a.q, b.q)


def test_two_hands_at_one_point_are_refused_naming_both(robot, body):
    p = np.array([0.40, 0.0, 1.10])
    with pytest.raises(PlanningError, match=r"waypoints.right\[0\]: the right hand's target "
                                            r"\(0.400, 0.000, 1.100\) and the left hand's target .* "
                                            r"0.0 mm apart, closer than the margin 10 mm"):
        plan_path(MovingJoints(robot, BOTH), [[Waypoint(position=p)],
                                              [Waypoint(position=p.copy())]],
                       q_start=np.zeros(robot.nq), collision=body)


def test_armplan_ik_reports_the_clearance_of_what_it_returns(capsys):
    import json

    from armplan_cli.main import main

    assert main(["ik", "--chain", "right", "--position", "0.35,-0.25,1.0", "--json"]) == 0
    c = json.loads(capsys.readouterr().out)["clearance"]
    assert c["collision_free"] and c["clearance_m"] >= c["margin_m"] == MARGIN
    # a hand target inside the chest: reached kinematically, but nothing keeps the margin
    assert main(["ik", "--chain", "right", "--position", "0.10,0.05,1.0"]) == 0
    out = capsys.readouterr().out
    assert "no collision-free solution" in out and "torso" in out


@pytest.mark.slow  # the example problems plan the same end to end
def test_two_handed_grasp_keeps_the_margin_from_the_box_the_body_and_each_other(robot):
    box = _box("box", [0.45, 0.0, 1.05], [0.14, 0.16, 0.14])
    cm = CollisionModel(robot, obstacles=[box], margin=MARGIN)
    right = [Waypoint(position=np.array([0.42, -0.26, 1.05]), kind="joint"),
             Waypoint(position=np.array([0.45, -0.13, 1.05]))]
    left = [Waypoint(position=np.array([0.42, 0.26, 1.05]), kind="joint"),
            Waypoint(position=np.array([0.45, 0.13, 1.05]))]
    free = plan_path(MovingJoints(robot, BOTH), [right, left], q_start=np.zeros(robot.nq))
    assert _min_clearance(cm, robot, free)[0] < MARGIN       # the forearms come too close
    jp = plan_path(MovingJoints(robot, BOTH), [right, left], q_start=np.zeros(robot.nq),
                   collision=cm)
    c, _ = _min_clearance(cm, robot, jp)
    assert c >= MARGIN and jp.report.max_position_deviation_m <= TOL_POS
    assert any(p.startswith("right_") and "--left_" in p for p in cm.pair_names)  # arm vs arm


def test_a_joint_move_out_of_its_budget_exits_1_naming_its_waypoint_and_line(tmp_path, capsys):
    """`path.joint_move_budget_s` bounds the whole move (here it runs out in the proofs):
    exit 1, the file, the waypoint's line and key, what ran out and the key that gives more."""
    from pathlib import Path

    from armplan_cli.main import main

    src = (Path(__file__).resolve().parents[1] / "problems" / "over_box.yaml").read_text()
    lines = src.splitlines()
    line = 1 + next(i for i, t in enumerate(lines) if t.lstrip().startswith("- position:"))
    prob = tmp_path / "ob.yaml"
    prob.write_text(src + "path: {joint_move_budget_s: 0.001}\n")
    rc = main(["plan", str(prob), "--output", str(tmp_path / "out"), "--no-viewer"])
    err = capsys.readouterr().err
    assert rc == 1
    assert f"{prob}:{line} waypoints[0]: waypoint 0 (joint move from q_start): no path keeping " \
           "the margin 10.0 mm was planned and proved clear within the time budget 0.001 s" in err
    assert "`path.joint_move_budget_s`" in err and not (tmp_path / "out").exists()
