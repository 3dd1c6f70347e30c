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
    """The right hand sent from home in a straight line to the left side of the chest: the
    forearm would cross the torso. The planner avoids what the rest of the arm can (the
    elbow, the waist), but the hand's own line from home passes the pelvis closer than the
    margin: refused (exit 1) naming the pair and where, nothing written."""
    p = _write(tmp_path, "name: across\nchain: right\nwaypoints:\n"
                         "  - position: [0.22, 0.10, 1.15]\n"
                         "simulation: {enabled: false}\noutput: {plots: false}\n")
    out = tmp_path / "out"
    code = main(["plan", str(p), "-o", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 1
    assert "waypoints[0]: the line segment from the start" in err
    assert "pelvis--right_hand" in err and "margin" in err
    assert not out.exists()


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


def test_a_hand_target_inside_a_box_is_refused_with_its_line(tmp_path, capsys):
    p = _write(tmp_path, "name: boxed\nchain: right\nobstacles:\n"
                         "  - {name: crate, type: box, size: [0.2, 0.2, 0.2], xyz: [0.45, -0.2, 1.0]}\n"
                         "waypoints:\n  - position: [0.40, -0.25, 1.30]\n"
                         "  - position: [0.45, -0.21, 1.02]\n")
    assert main(["validate", str(p)]) == 1
    err = capsys.readouterr().err
    assert "p.yaml:7 waypoints[1]" in err and "inside obstacle 'crate'" in err
    assert main(["plan", str(p), "-o", str(tmp_path / "out"), "--quiet"]) == 1
    assert not (tmp_path / "out").exists()


def test_an_obstacle_in_the_way_fails_armplan_check(robot, tmp_path, capsys):
    """A joint move of the arm forward through a thin wall (the planner would route around it;
    a trajectory from elsewhere is checked): exit 3 naming the wall, with the wall's own
    margin applied to its pairs."""
    prob = _write(tmp_path, "name: wall\nchain: right\nobstacles:\n"
                            "  - {name: wall, type: box, size: [0.02, 0.6, 0.6], "
                            "xyz: [0.25, -0.25, 1.0], margin: 0.03}\n"
                            "waypoints:\n  - position: [0.40, -0.25, 1.05]\n")
    csv = tmp_path / "through.csv"
    _csv(csv, robot, np.zeros(7), [0, 0, -0.1, -1.4, 0, 0, 0], T=1.5)  # arm up to the front
    assert main(["check", str(csv), "--problem", str(prob), "--json"]) == 3
    r = json.loads(capsys.readouterr().out)
    bad = [b for b in r["collision"]["below_margin"] if "wall" in b["pair"]]
    assert bad and all(b["margin_m"] == 0.03 for b in bad)
    assert any("--wall" in f for f in r["failures"])


def test_a_held_object_is_checked_against_the_body(robot, tmp_path, capsys):
    """A 0.8 m rod held across the hand: at home it lies through the base column. The plan is
    refused before planning (the start collides); armplan check of a trajectory that stays
    at home fails naming the held object's pair."""
    prob = _write(tmp_path, "name: rod\nchain: right\n"
                            "waypoints:\n  - position: [0.40, -0.25, 1.05]\n"
                            "held_object: {name: rod, type: capsule, radius: 0.02, "
                            "from: [0, -0.4, 0.03], to: [0, 0.4, 0.03]}\n"
                            "simulation: {enabled: false}\noutput: {plots: false}\n")
    assert main(["plan", str(prob), "-o", str(tmp_path / "b"), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "start configuration collides: rod--base" in err and "mm deep" in err
    csv = tmp_path / "home.csv"
    _csv(csv, robot, np.zeros(7), np.zeros(7), T=0.1)
    assert main(["check", str(csv), "--problem", str(prob), "--json"]) == 3
    r = json.loads(capsys.readouterr().out)
    assert [b["pair"] for b in r["collision"]["below_margin"]] == ["rod--base"]
    assert r["collision"]["below_margin"][0]["kind"] == "held"


_KINDS = ["box", "sphere", "capsule", "cylinder", "halfspace", "cone", 3, None]
_KEYS = ["name", "type", "size", "radius", "length", "from", "to", "normal", "xyz", "rpy_deg",
         "margin", "colour"]


def _values():
    from hypothesis import strategies as st

    num = st.one_of(st.floats(-20, 20, allow_nan=False), st.integers(-5, 5),
                    st.sampled_from([0.0, -1.0, 1e-9, 1e9]))
    return st.one_of(num, st.lists(num, min_size=0, max_size=4), st.text(max_size=5),
                     st.none(), st.booleans(), st.sampled_from(_KINDS))


def test_random_obstacle_lists_give_a_problem_or_a_clean_error():
    """Any obstacles value (random kinds, keys, numbers, nesting) either loads and builds a
    collision model with the waypoint checks, or raises an armplan error (never anything
    else)."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    from armplan.collision.validate import collision_model, refuse_colliding_waypoints
    from armplan.errors import ArmplanError
    from armplan.problem.build import parse_problem

    shape = st.dictionaries(st.sampled_from(_KEYS), _values(), max_size=7)
    good = st.fixed_dictionaries({
        "name": st.sampled_from(["a", "b", "c", "torso_left"]),
        "type": st.sampled_from(_KINDS[:5]),
        "radius": st.floats(0.001, 0.5), "size": st.lists(st.floats(0.01, 1.0), min_size=3,
                                                          max_size=3),
        "xyz": st.lists(st.floats(-1.5, 1.5), min_size=3, max_size=3)})
    obstacles = st.one_of(st.lists(st.one_of(shape, good), max_size=4), _values())

    @settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck))
    @given(obstacles)
    def check(obs):
        doc = {"name": "h", "chain": "right", "obstacles": obs,
               "waypoints": [{"position": [0.40, -0.25, 1.05]}]}
        try:
            pb = parse_problem(doc, None, "<h>")
            refuse_colliding_waypoints(pb, collision_model(pb))
        except ArmplanError as exc:
            assert "\n" not in str(exc).strip() and "Traceback" not in str(exc)

    check()


def _csv(path, robot, q0, q1, T=1.0):
    """A smooth rest-to-rest joint move of the 'right' chain as armplan's trajectory CSV."""
    chain = robot.chain("right")
    t = np.arange(0, T + 5e-4, 1e-3)
    u = t / T
    s, sd, sdd = 10 * u**3 - 15 * u**4 + 6 * u**5, (30 * u**2 - 60 * u**3 + 30 * u**4) / T, \
        (60 * u - 180 * u**2 + 120 * u**3) / T**2
    dq = np.asarray(q1) - np.asarray(q0)
    cols = ["t [s]"]
    data = [t]
    for j, n in enumerate(chain.joint_names):
        cols += [f"{n}.q [rad]", f"{n}.qd [rad/s]", f"{n}.qdd [rad/s^2]", f"{n}.tau [N m]"]
        data += [q0[j] + s * dq[j], sd * dq[j], sdd * dq[j], 0 * t]
    np.savetxt(path, np.column_stack(data), delimiter=",", header=",".join(cols), comments="",
               fmt="%.17g")


def test_a_trajectory_through_the_torso_fails_armplan_check(robot, tmp_path, capsys):
    prob = _write(tmp_path, "name: c\nchain: right\nwaypoints:\n  - position: [0.40, -0.25, 1.05]\n")
    q0 = np.zeros(7)
    clear = tmp_path / "clear.csv"
    _csv(clear, robot, q0, [0, 0, -0.3, -0.6, 0, -0.5, 0], T=1.5)  # arm out and forward
    assert main(["check", str(clear), "--problem", str(prob)]) == 0
    assert "PASS" in capsys.readouterr().out
    bad = tmp_path / "through.csv"
    _csv(bad, robot, q0, [0, 0, 0.5, -0.8, 0, 0, 0], T=1.5)  # arm swung across the chest
    assert main(["check", str(bad), "--problem", str(prob), "--json"]) == 3
    r = json.loads(capsys.readouterr().out)
    assert not r["passed"] and r["collision"]["min_clearance_m"] < 0
    assert any("torso" in f and "right" in f for f in r["failures"])


def test_a_simulation_through_the_torso_fails_on_its_contacts(robot, tmp_path, capsys):
    """armplan simulate with the problem counts PyBullet contacts during the simulation: the arm
    swung across the chest fails (exit 3) naming the pair; the arm out and forward has none."""
    pytest.importorskip("pybullet")
    prob = _write(tmp_path, "name: c\nchain: right\nwaypoints:\n  - position: [0.40, -0.25, 1.05]\n")
    q0 = np.zeros(7)
    clear, bad = tmp_path / "clear.csv", tmp_path / "through.csv"
    _csv(clear, robot, q0, [0, 0, -0.3, -0.6, 0, -0.5, 0], T=1.5)
    _csv(bad, robot, q0, [0, 0, 0.5, -0.8, 0, 0, 0], T=1.5)
    assert main(["simulate", str(clear), "--problem", str(prob), "--json"]) == 0
    c = json.loads(capsys.readouterr().out)["results"]["computed_torque"]["contacts"]
    assert c["samples"] > 1000 and c["contact_samples"] == 0 and c["every_steps"] == 1
    assert main(["simulate", str(bad), "--problem", str(prob), "--json"]) == 3
    r = json.loads(capsys.readouterr().out)
    c = r["results"]["computed_torque"]["contacts"]
    assert c["contact_samples"] > 0 and "right_upper_arm" in c["first_pair"]
    assert any(f.startswith("pybullet:") and "torso" in f for f in r["failures"])
