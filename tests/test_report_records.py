"""The nested entries of the stages' reports are records (armplan.path.figures, the 1 kHz
LimitReport), and their as_dict() is summary.json's shape: the same keys in the same order."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from armplan.model.moving import MovingJoints
from armplan.path.blend import Blend
from armplan.path.figures import (AvoidanceFigures, BlendFigures, HandFigures, JointMoveFigures,
                                  PathPoint, SegmentFigures)
from armplan.path.follow import plan_path
from armplan.path.options import Waypoint
from armplan.timing.check import LimitReport


def test_path_report_entries_are_records(robot):
    a, b = np.array([0.35, -0.30, 1.10]), np.array([0.35, -0.20, 1.10])
    r = plan_path(MovingJoints(robot, "right_arm"), [[Waypoint(a), Waypoint(b)]]).report
    assert isinstance(r.at_max_deviation, PathPoint) and r.at_max_deviation.kind == "line"
    assert r.at_max_deviation.segment == 1 and 0.0 <= r.at_max_deviation.fraction <= 1.0
    h = r.hands["right"]
    assert isinstance(h, HandFigures) and h.chain == "right_arm"
    assert isinstance(h.at_min_shoulder, PathPoint) and isinstance(h.at_min_elbow, PathPoint)
    assert h.min_singularity_distance == min(h.min_abs_sin_th2, h.min_abs_sin_th4)
    assert set(h.branch_at_start) == {"shoulder", "elbow"}
    assert all(isinstance(s, SegmentFigures) for s in r.segments)
    assert [(s.waypoint, s.kind) for s in r.segments] == [(1, "line")]  # one per segment
    assert r.segments[0].max_position_deviation_m == r.max_position_deviation_m
    d = r.as_dict()
    assert list(d["hands"]["right"]) == [
        "chain", "min_manipulability_position", "min_manipulability_full",
        "at_min_manipulability", "min_abs_sin_th2", "at_min_shoulder", "min_abs_sin_th4",
        "at_min_elbow", "branch_at_start", "min_singularity_distance"]
    assert d["at_max_deviation"] == {"s": r.at_max_deviation.s, "segment": 1, "kind": "line",
                                     "fraction": r.at_max_deviation.fraction}
    assert list(d["segments"][0]) == ["waypoint", "kind", "from", "max_position_deviation_m",
                                      "max_orientation_deviation_rad", "orientation", "knots"]
    assert d["segments"][0]["from"] == r.segments[0].start
    json.dumps(d)  # JSON-ready all the way down


def test_avoidance_and_blend_records_give_the_summary_shape():
    at = PathPoint(s=0.5, segment=1, kind="joint", fraction=0.25)
    mv = JointMoveFigures(move="waypoints[1]", straight=False, planner="RRTConnect",
                          planning_s=0.01, clearance_checks=10, raw_states=5, vertices=3,
                          length_rad=1.0, raw_length_rad=1.5, min_clearance_m=0.02,
                          smoothed=True)
    av = AvoidanceFigures(margin_m=0.01, pairs_checked=47, min_clearance_m=0.015,
                          at_min_clearance=at, pair="right_hand~torso", proof="p",
                          joint_moves=(mv,))
    d = av.as_dict()
    assert list(d) == ["margin_m", "pairs_checked", "min_clearance_m", "at_min_clearance",
                       "proof", "joint_moves"]
    assert d["at_min_clearance"] == {**at.as_dict(), "pair": "right_hand~torso"}
    assert d["joint_moves"][0]["planner"] == "RRTConnect" and d["joint_moves"][0]["vertices"] == 3
    bl = Blend(waypoint=2, distance=0.05, radius=0.02, corner_cut=0.01, turn=math.pi / 2)
    one, left = BlendFigures.of(bl), BlendFigures.of(bl, "left")
    assert one.turn_deg == pytest.approx(90.0) and one.corner_cut_m == 0.01
    assert list(one.as_dict()) == ["waypoint", "distance_m", "radius_m", "corner_cut_m",
                                   "turn_deg"]
    assert list(left.as_dict())[0] == "hand" and left.as_dict()["hand"] == "left"


def test_plan_result_keeps_the_limit_report_typed():
    from armplan.pipeline import plan_problem
    from armplan.problem.build import parse_problem

    doc = {"name": "lr", "chain": "right_arm", "seed": 1,
           "waypoints": [{"position": [0.40, -0.25, 1.05], "segment": "joint"},
                         {"position": [0.35, -0.20, 1.10], "segment": "joint"}],
           "simulation": {"enabled": False}, "start": {"right_shoulder_a": -20.0}}
    res = plan_problem(parse_problem(doc))
    lr = res.limit_report
    assert isinstance(lr, LimitReport) and lr.joint_names == res.traj.joint_names
    assert {k: lr.max(k) for k in res.limit_ratios} == res.limit_ratios
    assert res.summary["limit_report"] == lr.as_dict()
    joint, t, ratio = lr.worst["velocity"]
    assert joint in lr.joint_names and 0.0 <= t <= res.traj.duration
    assert ratio == lr.max("velocity")


def test_timing_report_keeps_the_limit_report_and_the_scaling_typed():
    from armplan.timing.limits import LimitScaling, LocalScaling, TimingLimits
    from armplan.timing.trajectory import TimingReport

    names = ("a", "b")
    lr = LimitReport(names, {"velocity": np.array([0.5, 0.9]), "effort": np.array([1.0, 0.2])},
                     {"velocity": ("b", 0.25, 0.9), "effort": ("a", 1.5, 1.0)}, 1e-3)
    assert lr.maxima == {"velocity": 0.9, "effort": 1.0}
    lim = TimingLimits(names, np.ones(2), np.ones(2), np.ones(2), np.ones(2)).scaled(
        acceleration=0.5)
    local = {"effort": np.array([[1.0, 0.8], [1.0, 1.0], [0.6, 1.0]])}
    sc = LimitScaling.of(lim, local)
    assert sc.factors["acceleration"] == 0.5 and sc.local == {"effort": LocalScaling(0.6, 2)}
    rep = TimingReport.of(grid_size=10, scaling=sc, limit_ratios=lr, solve_time=0.1)
    assert rep.limit_ratios is lr and rep.scaling is sc and rep.extras == {"grid_size": 10}
    d = rep.as_dict()
    assert list(d) == ["grid_size", "scaling", "limit_ratios", "solve_time"]
    assert d["limit_ratios"] == lr.as_dict() and d["limit_ratios"]["max"] == lr.maxima
    assert d["scaling"] == {"global": lim.scales(),
                            "local": {"effort": {"min_local_factor": 0.6, "points": 2}}}
    assert LimitScaling.of(lim).as_dict() == lim.scales()  # ruckig's: the factors alone
    up = rep.updated(refits=2)
    assert up.limit_ratios is lr and up.scaling is sc and list(up.as_dict())[-1] == "refits"
