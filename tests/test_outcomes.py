"""Outcomes as data: IK failures and what a 5-DOF solve gave up, and the checks a planned motion
failed, are records whose messages are built from their fields (no solver runs here)."""

import math
import typing

import pytest

from armplan.failures import Failure, limit_failures, messages
from armplan.ik.request import GivenUp, IKFailure, IKResult


def test_ik_failure_messages_come_from_the_fields():
    assert IKFailure("unreachable", 0.1234, math.radians(4.5)).message == \
        "unreachable by 0.123 m / 4.5 deg"
    assert IKFailure("unreachable", 0.5).message == "unreachable by 0.5 m"  # position only
    assert IKFailure("outside_limits", 0.0, 0.0).message == \
        "closest pose found is outside the joint limits"
    assert IKFailure("axis_unreachable", 0.0, math.radians(12.0)).message == \
        "unreachable: at this position the axis comes at best 12 deg from the direction"
    assert GivenUp("orientation", math.radians(3.0)).message == \
        "orientation by 3 deg (position kept)"
    assert GivenUp("position", 0.02).message == "position by 0.02 m (orientation kept)"


def test_ik_result_reason_and_given_up_are_the_records_messages():
    r = IKResult(q=[0.0], success=False, method="analytic", pos_err=0.3, rot_err=0.0,
                 within_limits=True, iterations=1, time_s=0.0,
                 failure=IKFailure("unreachable", 0.3))
    assert r.reason == "unreachable by 0.3 m" and r.given_up == ""
    ok = IKResult(q=[0.0], success=True, method="analytic", pos_err=0.0, rot_err=0.2,
                  within_limits=True, iterations=1, time_s=0.0,
                  gave_up=GivenUp("orientation", 0.2))
    assert ok.reason == "" and ok.given_up.startswith("orientation by 11.5 deg")


def test_plan_failure_messages_come_from_the_fields():
    f = Failure("path_deviation", "ruckig", 0.0123, 0.001)
    assert f.unit == "m" and f.message == (
        "ruckig leaves the commanded path by up to 12.300 mm (tolerance 1 mm); use "
        "timing.method toppra or casadi to keep the path")
    p = Failure("position_limit", "right_elbow", 2.5e-3, time_s=1.2345)
    assert p.unit == "rad" and str(p) == \
        "right_elbow leaves its position limits by 0.0025 rad at t = 1.234 s"
    c = Failure("collision", "right_hand~torso", -0.0042, 0.01, time_s=0.5,
                detail={"first_time_s": 0.4, "last_time_s": 0.6,
                        "nearest_waypoint": "waypoints[1] (x.yaml:9)"})
    assert c.message == ("collision: right_hand~torso 4.2 mm deep at t = 0.500 s (below the "
                         "10 mm margin from 0.400 to 0.600 s), nearest waypoint "
                         "waypoints[1] (x.yaml:9)")
    assert Failure("collision_more", value=2).message == \
        "collision: 2 more pair(s) below the margin"
    t = Failure("tracking", "computed_torque", detail={"text": "the simulation diverged"})
    assert t.message == "the simulation diverged"


@pytest.mark.parametrize("ratio, failed", ((0.99, False), (1.0, False), (1.0001, True)))
def test_limit_failures_keep_the_ratio_and_the_tolerance(ratio, failed):
    ratios = {"velocity": ratio, "acceleration": 0.5, "jerk": 7.0, "effort": 0.2}
    out = limit_failures(ratios, ("velocity", "acceleration", "effort"), 1.0)
    assert [f.subject for f in out] == (["velocity"] if failed else [])
    if failed:
        assert out[0].value == ratio and out[0].limit == 1.0 and out[0].unit == "ratio"
        assert messages(out) == [f"velocity reaches {ratio:.4f} x its limit (tolerance 1.0)"]


def test_batch_ik_outcomes_are_codes_and_shortfalls(robot):
    """solve_ik_batch's outcomes as arrays: IKCode per target and the shortfalls (m, rad) the
    messages are built from (a reachable target, two out of reach; position-only and pose)."""
    import numpy as np

    from armplan.ik import solve_ik_batch
    from armplan.ik.request import IKCode

    chain = robot.chain("right_arm")
    P = [[0.35, -0.30, 1.10], [2.0, -0.3, 1.2], [0.0, 0.0, 3.0]]
    b = solve_ik_batch(chain, P, None, numeric_fallback=False)
    assert b.failure.dtype == np.int8
    assert list(b.failure) == [IKCode.SOLVED, IKCode.UNREACHABLE, IKCode.UNREACHABLE]
    assert b.shortfall_m[0] == 0.0 and np.all(b.shortfall_m[1:] == b.pos_err[1:])
    assert b.shortfall_m[1] > 0.5 and np.all(np.isnan(b.shortfall_rad[1:]))  # position only
    assert b.failure_at(0) is None and b.failure_at(1) == IKFailure("unreachable",
                                                                    b.pos_err[1])
    assert list(b.reason) == ["", f"unreachable by {b.pos_err[1]:.3g} m",
                              f"unreachable by {b.pos_err[2]:.3g} m"]
    pose = solve_ik_batch(robot.chain("right"), P[1:2], np.eye(3)[None], numeric_fallback=False)
    inside = bool(pose.within_limits[0])
    assert pose.failure[0] == (IKCode.UNREACHABLE if inside else IKCode.OUTSIDE_LIMITS)
    assert pose.shortfall_m[0] == pose.pos_err[0] and pose.shortfall_rad[0] == pose.rot_err[0]
    assert pose.reason[0] == pose.failure_at(0).message
    codes = typing.get_args(typing.get_type_hints(IKFailure)["code"])
    assert [c.failure_code for c in IKCode] == ["", *codes]
