"""Numerical edge cases of ``armplan plan`` (issue 8): waypoints exactly at a singularity or a
joint limit, zero-length and near-duplicate segments, a path of 1000 waypoints.

Each case is either planned correctly (exit 0, finite outputs within tolerance and limits) or
refused with armplan's own one-line message (exit 1 or 2, nothing written), never NaN, never a
traceback. Problem files are written to tmp_path and run in-process through
``armplan_cli.main.main``; simulation and plots are off (this file is about the geometry and
the timing).
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import shutil

import numpy as np
import pytest
from armplan.model.kinematics import fk, quat_from_matrix
from armplan.path.follow import plan_path
from armplan.model.moving import MovingJoints
from armplan.path.options import PathOptions, Waypoint
from armplan.model.robot import default_robot, rpy_matrix
from armplan_cli.main import main

ROBOT = default_robot()
ARM = ROBOT.chain("right_arm")  # 5 joints
FULL = ROBOT.chain("right")  # waist + arm, 7 joints
TOL_POS = 1e-3  # m, the default path tolerance
TOL_ROT = math.radians(0.5)
LIMIT_TOL = 1e-3  # limit ratios are checked at 1 kHz against limit x (1 + 1e-3)
UPPER_ARM, FOREARM = 0.32643, 0.44577  # m, shoulder-elbow and elbow-fingertip lengths
Q_READY = np.array([0.0, 0.0, 0.0, -0.6, 0.0, -1.4, 0.0])  # rad, right: elbow bent, arm forward


def _pos(chain, q) -> list[float]:
    return [float(x) for x in fk(chain, np.asarray(q, dtype=float))[:3, 3]]


def _quat(R) -> list[float]:
    return [float(x) for x in quat_from_matrix(R)]


def _deg(chain, q) -> dict[str, float]:
    return {n: float(math.degrees(v)) for n, v in zip(chain.joint_names, q) if v}


SHOULDER = np.array(_pos(ARM, [0, -math.pi / 2, 0, 0, 0])) - [UPPER_ARM + FOREARM, 0, 0]


def plan(tmp_path, waypoints, chain="right_arm", **extra):
    """Run ``armplan plan`` on a problem; return (exit code, stderr or the one-line error,
    summary, trajectory array). Checks every guarantee of a planned or refused run."""
    doc = {"name": "edge", "chain": chain, "waypoints": waypoints,
           "simulation": {"enabled": False}, "output": {"plots": False}, **extra}
    f = tmp_path / "edge.yaml"
    f.write_text(json.dumps(doc), encoding="utf-8")  # JSON is YAML
    out = tmp_path / "out"
    shutil.rmtree(out, ignore_errors=True)
    err, so = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(so):
        code = main(["plan", str(f), "-o", str(out), "--json", "--quiet"])
    stderr = err.getvalue()
    assert "Traceback" not in stderr
    if code in (1, 2):
        lines = [ln for ln in stderr.splitlines() if ln.startswith("armplan plan: error: ")]
        assert len(lines) == 1, stderr
        assert not out.exists() and so.getvalue() == ""
        return code, lines[0], None, None
    assert code == 0, stderr
    summary = json.loads(so.getvalue())
    data = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    assert np.all(np.isfinite(data)), "NaN or inf in trajectory.csv"
    assert "NaN" not in (out / "summary.json").read_text()
    p = summary["path"]
    assert p["max_position_deviation_m"] <= p["tolerance_position_m"]
    assert p["max_orientation_deviation_rad"] <= p["tolerance_orientation_rad"]
    assert p["min_limit_distance_rad"] >= 0.0, "a joint leaves its position limits"
    for kind in ("velocity", "acceleration", "effort"):
        assert summary["max_limit_ratio"][kind] <= 1 + LIMIT_TOL
    return code, stderr, summary, data


def planned_end(tmp_path, summary, data) -> np.ndarray:
    """Hand positions (N, 3) m along the written trajectory."""
    header = (tmp_path / "out" / "trajectory.csv").read_text().splitlines()[0].split(",")
    hand = summary["hands"][0]
    cols = [i for i, h in enumerate(header) if h.startswith(f"{hand}.") and h[len(hand) + 1] in
            "xyz" and h.endswith("[m]")]
    assert len(cols) == 3, header
    return data[:, cols]


# ----------------------------------------------------------------------------- singularities


def test_waypoint_at_the_shoulder_singularity_is_planned(tmp_path):
    """Upper arm straight forward (q2 = -pi/2, sin th2 = 0), elbow bent; from home, which is
    itself the elbow singularity (sin th4 = 0)."""
    q = [0.0, -math.pi / 2, 0.0, -1.0, 0.0]
    target = _pos(ARM, q)
    code, _, s, data = plan(tmp_path, [{"position": target}])
    assert code == 0
    hands = s["path"]["hands"]["right"]
    assert hands["min_abs_sin_th4"] < 1e-6  # starts at the elbow singularity
    hand = planned_end(tmp_path, s, data)
    assert np.linalg.norm(hand[-1] - target) <= TOL_POS


def test_waypoint_at_full_reach_forward_is_planned(tmp_path):
    """The arm straight forward: both singularities at once, the only IK solution."""
    target = _pos(ARM, [0.0, -math.pi / 2, 0.0, 0.0, 0.0])
    code, _, s, data = plan(tmp_path, [{"position": target}])
    assert code == 0
    assert np.linalg.norm(planned_end(tmp_path, s, data)[-1] - target) <= TOL_POS
    assert s["path"]["hands"]["right"]["min_abs_sin_th4"] < 0.05


def test_returning_to_home_the_elbow_singularity_is_planned(tmp_path):
    home = _pos(ARM, np.zeros(5))  # arm hanging straight: full reach, sin th4 = 0
    code, _, s, data = plan(tmp_path, [{"position": [0.40, -0.25, 1.05]}, {"position": home}])
    assert code == 0
    assert np.linalg.norm(planned_end(tmp_path, s, data)[-1] - home) <= TOL_POS


def test_full_pose_at_the_shoulder_singularity_on_the_7dof_chain(tmp_path):
    """A 6-D pose of a configuration at sin th2 = 0: a straight line from home (the elbow
    singularity) is refused with the cause (a limit or the singularity, depending on the
    follower's path); a joint-space move to it is planned."""
    q = [0.0, 0.0, 0.0, -math.pi / 2, 0.0, -1.0, 0.0]
    T = fk(FULL, np.array(q))
    wp = {"position": _pos(FULL, q), "orientation": {"quat": _quat(T[:3, :3])}}
    code, msg, _, _ = plan(tmp_path, [wp], chain="right")
    assert code in (0, 1)
    if code == 1:
        assert "waypoints[0]: " in msg and "cannot be followed" in msg
        assert "`waypoints[0].segment: joint`" in msg
        assert "limit" in msg or "singularity" in msg
    code, _, s, _ = plan(tmp_path, [{**wp, "segment": "joint"}], chain="right")
    assert code == 0
    assert s["path"]["hands"]["right"]["min_abs_sin_th2"] < 1e-6


def test_singularity_refuse_is_explained(tmp_path):
    target = _pos(ARM, [0.0, -math.pi / 2, 0.0, 0.0, 0.0])
    code, msg, _, _ = plan(tmp_path, [{"position": target}], path={"singularity": "refuse"})
    assert code == 1
    assert "elbow singularity" in msg and "`path.singularity` is refuse" in msg


# ----------------------------------------------------------------------------- joint limits


def _elbow_limit_target(closer: float = 0.0) -> list[float]:
    """A point in front of the shoulder as close as the elbow's lower limit allows: its only
    IK solutions have right_elbow_b exactly on that limit (the upper limit, +5 deg, bends
    less); ``closer`` m nearer than that is out of reach."""
    q4 = float(ARM.lower[3])
    d = math.sqrt(UPPER_ARM ** 2 + FOREARM ** 2 + 2 * UPPER_ARM * FOREARM * math.cos(q4))
    return [float(x) for x in SHOULDER + (d - closer) * np.array([1.0, 0.0, 0.0])]


def test_waypoint_only_reachable_on_a_joint_limit_is_planned(tmp_path):
    start = {"right_shoulder_b": -60.0, "right_elbow_b": -100.0}
    code, _, s, data = plan(tmp_path, [{"position": _elbow_limit_target()}], start=start)
    assert code == 0
    assert s["path"]["min_limit_distance_joint"] == "right_elbow_b"
    assert 0.0 <= s["path"]["min_limit_distance_rad"] < 1e-3
    end = planned_end(tmp_path, s, data)[-1]
    assert np.linalg.norm(end - _elbow_limit_target()) <= TOL_POS
    # as a joint-space move too
    code, _, s, _ = plan(tmp_path, [{"position": _elbow_limit_target(), "segment": "joint"}])
    assert code == 0 and s["path"]["min_limit_distance_rad"] < 1e-3


def test_waypoint_past_a_joint_limit_is_refused(tmp_path):
    code, msg, _, _ = plan(tmp_path, [{"position": _elbow_limit_target(0.005)}])
    assert code == 1
    assert "waypoints[0]: " in msg and "out of reach by 0.005 m" in msg and "joint limits" in msg


def test_line_from_home_into_the_limit_target_is_planned_or_explained(tmp_path):
    """From the home singularity the damped follower runs into the shoulder limits."""
    code, msg, _, _ = plan(tmp_path, [{"position": _elbow_limit_target()}])
    assert code in (0, 1)
    if code == 1:
        assert "cannot be followed" in msg and "limit" in msg
        assert "relax the orientation" not in msg  # no orientation was given


def test_hold_still_path_at_a_joint_limit_stays_inside():
    """Start on right_shoulder_b's upper limit, waypoint 0 within tolerance of the hand: the
    path holds still and must not step 1e-9 rad past the limit."""
    q0 = np.array([0.0, ARM.upper[1], 0.0, -1.0, 0.0])
    p = fk(ARM, q0)[:3, 3] + [1e-5, 0.0, 0.0]
    jp = plan_path(MovingJoints(ROBOT, ARM.name), [[Waypoint(p)]], q_start=q0)
    assert np.all(jp.q >= ARM.lower) and np.all(jp.q <= ARM.upper)
    assert jp.report.min_limit_distance_rad >= 0.0
    assert np.all(np.diff(jp.s) > 0)


# ----------------------------------------------------------------------------- reach boundary


def test_waypoint_within_tolerance_of_full_reach_is_planned(tmp_path):
    """1e-4 m off the home hand sideways is 6.5e-9 m beyond full reach, well inside the 1 mm
    tolerance: the loader used to refuse it ("out of reach by 0.000 m")."""
    home = np.array(_pos(ARM, np.zeros(5)))
    code, _, s, _ = plan(tmp_path, [{"position": [float(x) for x in home + [1e-4, 0, 0]]}])
    assert code == 0


def test_waypoint_beyond_reach_by_more_than_tolerance_is_refused(tmp_path):
    home = np.array(_pos(ARM, np.zeros(5)))
    code, msg, _, _ = plan(tmp_path, [{"position": [float(x) for x in home - [0, 0, 0.002]]}])
    assert code == 1
    assert "waypoints[0].position" in msg and "out of reach of chain 'right_arm' by 0.002 m" in msg


# ----------------------------------------------------------------------------- zero-length


def test_near_duplicate_1e9_is_refused_by_the_loader(tmp_path):
    p = [0.40, -0.25, 1.05]
    code, msg, _, _ = plan(tmp_path, [{"position": p}, {"position": [p[0], p[1], p[2] + 1e-9]}])
    assert code == 2
    assert "waypoints[1]" in msg and "duplicates the previous waypoint" in msg


def test_near_duplicate_1e5_is_planned(tmp_path):
    p = [0.40, -0.25, 1.05]
    code, _, s, _ = plan(tmp_path, [{"position": p}, {"position": [p[0], p[1], p[2] + 1e-5]}])
    assert code == 0
    assert len(s["path"]["ik_method"]) == 2


@pytest.mark.parametrize("offset", [0.0, 1e-12, 1e-9, 1e-6])
def test_library_coincident_waypoints_give_a_valid_path(offset):
    """plan_path has no duplicate check: coincident waypoints still give a finite, strictly
    parametrized path within tolerance."""
    p0 = np.array([0.40, -0.25, 1.05])
    jp = plan_path(MovingJoints(ROBOT, ARM.name), [[Waypoint(p0), Waypoint(p0 + [0, 0, offset])]],
                   q_start=np.zeros(5))
    assert np.all(np.isfinite(jp.q)) and np.all(np.diff(jp.s) > 0)
    assert jp.report.max_position_deviation_m <= TOL_POS
    assert np.linalg.norm(fk(ARM, jp.q[-1])[:3, 3] - p0) <= TOL_POS


@pytest.mark.parametrize("rpy_deg", [(20, 0, 0), (0, 20, 0), (0, 0, 20), (1e-7, 0, 0)])
def test_library_turn_in_place_on_the_7dof_chain(rpy_deg):
    T = fk(FULL, Q_READY)
    R1 = T[:3, :3] @ rpy_matrix(*np.radians(rpy_deg))
    jp = plan_path(MovingJoints(ROBOT, FULL.name),
                   [[Waypoint(T[:3, 3], T[:3, :3]), Waypoint(T[:3, 3], R1)]],
                   q_start=Q_READY, options=PathOptions())
    assert np.all(np.isfinite(jp.q)) and np.all(np.diff(jp.s) > 0)
    assert jp.report.max_position_deviation_m <= TOL_POS
    Te = fk(FULL, jp.q[-1])
    assert np.linalg.norm(Te[:3, 3] - T[:3, 3]) <= TOL_POS


def test_zero_length_segments_that_only_turn_the_hand(tmp_path):
    """7-DOF: two orientation-only segments in a row, from the start pose."""
    T = fk(FULL, Q_READY)
    p = _pos(FULL, Q_READY)
    turn = [{"position": p, "orientation": {"quat": _quat(T[:3, :3] @ rpy_matrix(*r))}}
            for r in ((math.radians(20), 0, 0), (math.radians(20), math.radians(15), 0))]
    code, _, s, data = plan(tmp_path, turn, chain="right", start=_deg(FULL, Q_READY))
    assert code == 0
    hand = planned_end(tmp_path, s, data)
    assert np.max(np.linalg.norm(hand - p, axis=1)) <= TOL_POS
    assert s["duration_s"] > 0.1


def test_orientation_after_a_position_only_waypoint_is_not_a_duplicate(tmp_path):
    """Waypoint 1 only pins the orientation left free at waypoint 0: the loader used to refuse
    it as a duplicate of waypoint 0."""
    T = fk(FULL, Q_READY)
    p = [float(x) for x in T[:3, 3] + [0.03, 0.0, 0.0]]
    wps = [{"position": p}, {"position": p, "orientation": {"quat": _quat(T[:3, :3])}}]
    code, _, s, _ = plan(tmp_path, wps, chain="right", start=_deg(FULL, Q_READY))
    assert code == 0
    # the same orientation given twice is still a duplicate
    wps[0]["orientation"] = wps[1]["orientation"]
    code, msg, _, _ = plan(tmp_path, wps, chain="right", start=_deg(FULL, Q_READY))
    assert code == 2 and "duplicates the previous waypoint" in msg


def test_tiny_turn_from_the_start_is_planned_without_nan(tmp_path):
    """1e-5 rad (above the loader's 1e-6 rad duplicate threshold) from the start pose."""
    T = fk(FULL, Q_READY)
    wp = {"position": _pos(FULL, Q_READY),
          "orientation": {"quat": _quat(T[:3, :3] @ rpy_matrix(1e-5, 0, 0))}}
    code, _, s, _ = plan(tmp_path, [wp], chain="right", start=_deg(FULL, Q_READY))
    assert code == 0 and s["duration_s"] >= 0.0


# ----------------------------------------------------------------------------- many waypoints


def test_a_path_of_1000_waypoints_is_planned_end_to_end(tmp_path):
    """1000 points on a circle of radius 5 cm in front of the chest (0.31 mm apart)."""
    n, c, r = 1000, np.array([0.40, -0.20, 1.15]), 0.05
    t = np.arange(n) / n * 2 * math.pi
    pts = np.column_stack([np.full(n, c[0]), c[1] + r * np.sin(t), c[2] + r * np.cos(t)])
    # the arm starts abducted 20 deg: from home the elbow comes into the chest (collision)
    code, _, s, data = plan(tmp_path, [{"position": [float(x) for x in p]} for p in pts],
                            start={"right_shoulder_a": -20.0})
    assert code == 0
    assert len(s["path"]["ik_method"]) == n and len(s["waypoints"]["right_hand"]) == n
    hand = planned_end(tmp_path, s, data)
    step = float(np.max(np.linalg.norm(np.diff(hand, axis=0), axis=1)))
    # every waypoint is passed within tolerance (up to half a 1 ms sample of hand travel)
    d = np.min(np.linalg.norm(hand[None, :, :] - pts[:, None, :], axis=2), axis=1)
    assert np.max(d) <= TOL_POS + 0.5 * step
