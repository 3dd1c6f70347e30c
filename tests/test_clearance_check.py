"""Clearance checking of planned trajectories: the between-sample bound, the reach across the
chest and two hands sent to one point (never reported as passing)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from armplan.collision import CollisionModel
from armplan.collision.check import check_clearance, reach_bounds
from armplan.collision.pairs import sample_configurations
from armplan_cli.main import main


def test_reach_bound_holds_for_small_motions(robot):
    """|p(q + dq) - p(q)| <= sum_j |dq_j| R[j, s] for points on every shape's surface (the
    bound behind the between-sample argument), on seeded random configurations."""
    cm = CollisionModel(robot)
    R = reach_bounds(cm)
    rng = np.random.default_rng(5)
    worst = 0.0
    for q in sample_configurations(robot, 30, 2):
        dq = rng.normal(0, 1e-3, robot.nq)
        P0, P1 = cm.shape_poses(q), cm.shape_poses(q + dq)
        for si, s in enumerate(cm.shapes):
            if s.kind == "halfspace":
                continue
            # points on the shape's bounding surface: its axis ends pushed out by the radius
            # points on the shape's bounding sphere (the shape lies inside it)
            c = np.array([0.0, 0.0, 0.0, 1.0])
            pts = np.array([c + np.append(sg * s.bounding_radius * d, 0.0)
                            for d in np.eye(3) for sg in (-1, 1)]).T
            moved = np.linalg.norm((P1[s.name] - P0[s.name]) @ pts, axis=0).max()
            bound = np.abs(dq) @ R[:, si]
            worst = max(worst, moved / bound if bound > 0 else moved)
    assert worst <= 1.0


def test_check_catches_a_collision_and_bounds_the_gaps(robot):
    """A joint move of the right arm across the chest: the clearance goes negative, the
    report names the pair and the time, and the between-sample bound is small at 1 kHz."""
    cm = CollisionModel(robot)
    n = 1001
    t = np.linspace(0, 1.0, n)
    q0 = np.zeros(robot.nq)
    q1 = q0.copy()
    names = robot.joint_names
    q1[names.index("right_shoulder_a")] = 0.5   # adduct the right arm across the body
    q1[names.index("right_shoulder_b")] = -0.8  # and forwards
    s = 3 * (t / t[-1]) ** 2 - 2 * (t / t[-1]) ** 3
    sd = (6 * t - 6 * t ** 2)
    sdd = 6 - 12 * t
    Q = q0 + s[:, None] * (q1 - q0)
    QD = sd[:, None] * (q1 - q0)
    QDD = sdd[:, None] * (q1 - q0)
    rep = check_clearance(cm, t, Q, QD, QDD)
    assert not rep.passed
    assert rep.min_clearance < 0
    assert "right" in rep.min_pair and "torso" in rep.min_pair
    assert rep.below and rep.below[0]["distance_m"] == rep.min_clearance
    assert 0 < rep.bound.max() < 2e-3  # m, well under the 1 cm margin
    d = rep.as_dict()
    assert d["samples_checked"] == n and d["min_pair"] == rep.min_pair


def _write(tmp_path, text: str):
    p = tmp_path / "p.yaml"
    p.write_text(text)
    return p


def test_reach_across_the_chest_is_not_a_pass(tmp_path, capsys):
    """The right hand sent from home to the left side of the chest: the forearm crosses the
    torso. Planned and written, but validation fails (exit 3) naming the torso."""
    p = _write(tmp_path, "name: across\nchain: right\nwaypoints:\n"
                         "  - position: [0.22, 0.10, 1.15]\n"
                         "simulation: {enabled: false}\noutput: {plots: false}\n")
    out = tmp_path / "out"
    code = main(["plan", str(p), "-o", str(out), "--json", "--quiet"])
    summary = json.loads(capsys.readouterr().out)
    assert code == 3
    assert not summary["passed"]
    assert any("collision:" in f and "torso" in f for f in summary["failures"])
    col = summary["collision"]
    assert col["min_clearance_m"] < col["margin_m"]
    assert (out / "trajectory.csv").exists()


def test_two_hands_to_one_point_are_refused(tmp_path, capsys):
    p = _write(tmp_path, "name: meet\nhands: both\nwaypoints:\n  right:\n"
                         "    - position: [0.40, 0.0, 1.10]\n  left:\n"
                         "    - position: [0.40, 0.0, 1.10]\n"
                         "simulation: {enabled: false}\noutput: {plots: false}\n")
    code = main(["plan", str(p), "-o", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 1
    assert "p.yaml:5 waypoints.right[0]" in err and "0.0 mm apart" in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("point,body", [([0.0, 0.0, 1.2], "torso"), ([0.05, -0.10, 0.70], "base")])
def test_a_waypoint_inside_the_body_is_refused(tmp_path, capsys, point, body):
    p = _write(tmp_path, "name: inside\nchain: right\nwaypoints:\n"
                         f"  - position: {point}\n"
                         "simulation: {enabled: false}\noutput: {plots: false}\n")
    code = main(["plan", str(p), "-o", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 1, err
    assert f"p.yaml:4 waypoints[0]" in err and body in err, err
