"""End to end: every example problem through ``armplan plan``, outputs, determinism,
atomicity under failure and interruption."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from armplan_cli.main import main
from armplan.timing.methods import DEFAULT_METHOD, TIMING_METHODS

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "problems"

EXPECTED = {  # problem -> exit code
    "reach": 0, "wave": 0, "circle": 0, "pick_place": 0, "heavy_payload": 0, "both_arms": 0,
    "joint_moves": 0, "square_blend": 0, "wipe_table": 0, "pour_left": 0,
    "cross_body": 0, "over_box": 0, "shelf_pick": 0, "two_hand_grasp": 0,
    "fail_through_obstacle": 1,
    "fail_unreachable": 1, "fail_torque": 1, "fail_collision": 1,
    "around_post": 0,
}
SLOW_EXAMPLES = {"around_post"}  # timing.method optimal: NLP builds of ~3-8 s CPU
LIMIT_TOL = 1e-3  # every trajectory is checked at 1 kHz against limit x (1 + 1e-3)
AXIS_CHECKS = {  # problem -> (hand, first waypoint [m], hand-frame axis, its direction, tol deg)
    "wipe_table": ("right_hand", [0.40, -0.10, 1.00], [0, -1, 0], [0, 0, -1], 1.0),  # palm down
    "pour_left": ("left_hand", [0.45, 0.32, 1.05], [0, 0, 1], [1, 0, 0], 0.5),  # fingers fwd
}


def test_every_example_is_covered():
    assert {p.stem for p in PROBLEMS.glob("*.yaml")} == set(EXPECTED)


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow)
                                  if n in SLOW_EXAMPLES else n for n in sorted(EXPECTED)])
def test_example_problem(name, tmp_path, capsys):
    out = tmp_path / name
    code = main(["plan", str(PROBLEMS / f"{name}.yaml"), "-o", str(out), "--json", "--quiet"])
    captured = capsys.readouterr()
    assert code == EXPECTED[name], captured.err
    if code != 0:
        assert not out.exists()
        assert captured.out == ""
        lines = captured.err.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in captured.err
        assert "problems/" in lines[0] or "limit" in lines[0]
        return
    summary = json.loads(captured.out)
    assert summary == json.loads((out / "summary.json").read_text())
    assert summary["passed"] and summary["failures"] == []
    names = {"trajectory.csv", "sim.csv", "summary.json", "robot.urdf", "plots"}
    assert names <= {p.name for p in out.iterdir()}
    assert {"q.png", "qd.png", "qdd.png", "tau.png", "hand_path.png", "tracking.png",
            "bones.png"} <= {p.name for p in (out / "plots").iterdir()}
    for kind in ("velocity", "acceleration", "effort"):
        assert summary["max_limit_ratio"][kind] <= 1 + LIMIT_TOL
    timing = summary["timing"]  # what the method enforces, from the registry, holds
    named = timing["chosen_by"] == "problem file"
    method = TIMING_METHODS[DEFAULT_METHOD] if not named else next(
        m for m in TIMING_METHODS.values() if m.produces == timing["method"])
    assert timing["enforces"] == list(method.enforces)
    for kind in method.enforces:
        assert summary["max_limit_ratio"][{"torque": "effort"}.get(kind, kind)] <= 1 + LIMIT_TOL
    if not named:  # the default: jerk-limited on the path (reach)
        assert timing["method"] == "casadi-path" and "jerk" in timing["enforces"]
    col = summary["collision"]  # every example keeps the clearance margin at every sample
    assert col["min_clearance_m"] >= col["margin_m"] and col["below_margin"] == []
    assert col["guaranteed_min_between_samples_m"] > 0
    # and PyBullet finds no contact at any step of the simulation (checked during it)
    sim_steps = summary["simulation"]["results"]["computed_torque"]["steps"]
    contacts = col["pybullet_contacts"]
    assert contacts["every_steps"] == 1 and contacts["samples"] == sim_steps
    assert contacts["contact_samples"] == 0 and contacts["first_pair"] is None
    path = summary["path"]
    assert path["max_position_deviation_m"] <= path["tolerance_position_m"]
    assert path["max_orientation_deviation_rad"] <= path["tolerance_orientation_rad"]
    if "tolerance_roll_rad" in path:  # per-axis tolerances: the roll reported apart
        assert 0.0 <= path["max_roll_deviation_rad"] <= path["tolerance_roll_rad"]
    header = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert header[0] == "t [s]"
    for j in summary["joints"]:
        assert f"{j}.q [rad]" in header and f"{j}.tau [N m]" in header
    data = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    assert np.all(np.isfinite(data)) and np.all(np.diff(data[:, 0]) > 0)
    if name in AXIS_CHECKS:
        _check_hand_axis(name, header, data, summary)
    if name == "around_post":  # the free-path move kept clearance rows for the post
        cl = summary["timing"]["moves"][0]["clearance"]
        assert {"right_hand--post", "right_forearm--post"} <= set(cl["active_pairs"])
        assert cl["min_clearance_m"] >= col["margin_m"]
    assert abs(np.diff(data[:, 0]).mean() - 1e-3) < 1e-9
    sim = summary["simulation"]["results"]["computed_torque"]
    assert sim["passed"] and sim["hand_error_max_mm"] < 1.0
    # 'armplan simulate' on the written CSV with the problem file reports the same tracking
    # (the CSV's 17 digits vs the in-memory trajectory: ~1e-6 relative)
    assert main(["simulate", str(out / "trajectory.csv"), "--problem",
                 str(PROBLEMS / f"{name}.yaml"), "--json"]) == 0
    again = json.loads(capsys.readouterr().out)["results"]["computed_torque"]
    assert again["hand_error_max_mm"] == pytest.approx(sim["hand_error_max_mm"], rel=1e-3)


def test_same_problem_and_seed_give_identical_csv(tmp_path):
    for k in ("a", "b"):
        assert main(["plan", str(PROBLEMS / "reach.yaml"), "-o", str(tmp_path / k),
                     "--quiet"]) == 0
    a = (tmp_path / "a" / "trajectory.csv").read_bytes()
    assert a == (tmp_path / "b" / "trajectory.csv").read_bytes()
    assert (tmp_path / "a" / "sim.csv").read_bytes() == (tmp_path / "b" / "sim.csv").read_bytes()


def test_failed_run_leaves_existing_output_untouched(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("old result")
    assert main(["plan", str(PROBLEMS / "fail_unreachable.yaml"), "-o", str(out),
                 "--quiet"]) == 1
    assert [p.name for p in tmp_path.iterdir()] == ["out"]
    assert [p.name for p in out.iterdir()] == ["keep.txt"]


def _sigint_default() -> None:
    """In the child before exec: Ctrl-C's default disposition, so that Python installs its
    handler even when the test run itself started with SIGINT ignored (a background job of a
    non-interactive shell), which the child would inherit and then exit 0, not interrupted."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start(out: Path, problem: Path = PROBLEMS / "circle.yaml") -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "armplan_cli.main", "plan",
                             str(problem), "-o", str(out)], preexec_fn=_sigint_default,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for(proc: subprocess.Popen, text: str, timeout: float = 60.0) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        line = proc.stderr.readline()
        if text in line:
            return
        if not line and proc.poll() is not None:
            raise AssertionError("the run ended before " + text)
    raise AssertionError("timeout waiting for " + text)


def test_sigint_leaves_no_output(tmp_path):
    # circle at a twentieth of the speed: the simulation of its ~35 s motion runs for seconds, so
    # the interrupt lands while it works at any load (at full speed it could land after the
    # outputs were committed, and the run rightly ended 0 with them)
    slow = tmp_path / "slow" / "circle.yaml"
    slow.parent.mkdir()
    slow.write_text((PROBLEMS / "circle.yaml").read_text()
                    + "limits: {velocity_scale: 0.05, acceleration_scale: 0.0025}\n")
    out = tmp_path / "circle"
    proc = _start(out, slow)
    _wait_for(proc, "simulation:")
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert "rms joint error" not in err  # the simulation stopped at the interrupt, not after
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["slow"]  # no partial folder either


def test_kill_leaves_nothing_that_looks_complete(tmp_path):
    out = tmp_path / "circle"
    proc = _start(out)
    _wait_for(proc, "plots:")  # while the outputs are being written
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=60)
    assert not out.exists()
    for p in tmp_path.iterdir():  # only a hidden, explicitly partial build folder may remain
        assert p.name.startswith(".circle.partial-")


def _plan_doc(doc: dict):
    from armplan.pipeline import plan_problem
    from armplan.problem.build import parse_problem
    return plan_problem(parse_problem(doc))


def test_ruckig_joint_moves_pass_end_to_end():
    """timing.method ruckig on joint-space segments: jerk-limited, every limit held at 1 kHz,
    the waypoints' configurations passed, the plan passes (the hand follows no line)."""
    doc = {"name": "ruckig_joint", "chain": "right_arm", "seed": 1,
           "waypoints": [{"position": [0.40, -0.25, 1.05], "segment": "joint"},
                         {"position": [0.30, -0.35, 1.20], "segment": "joint"},
                         {"position": [0.35, -0.20, 1.10], "segment": "joint"}],
           "timing": {"method": "ruckig"},
           "start": {"right_shoulder_a": -20.0}}  # from home the elbow enters the chest
    res = _plan_doc(doc)
    assert res.passed, res.failures
    assert res.traj.method == "ruckig"
    for k in ("velocity", "acceleration", "jerk", "effort"):
        assert res.limit_ratios[k] <= 1 + LIMIT_TOL, k
    np.testing.assert_allclose(res.traj.qd[[0, -1]], 0.0, atol=1e-9)
    for p in [w["position"] for w in doc["waypoints"]]:  # every waypoint is passed
        assert np.min(np.linalg.norm(next(iter(res.hands.values()))[0] - p, axis=1)) < 1e-3


def test_ruckig_on_cartesian_path_fails_with_advice_and_stays_fast():
    """On Cartesian segments (here both hands, 12 joints) ruckig moves in joint space between
    the waypoints' configurations: the plan is made quickly (not slower than 3x toppra's
    duration; passing every knot took 7-89 s on the examples), the deviation is measured and
    the failure says what to use instead."""
    doc = {"name": "ruckig_both", "hands": "both", "seed": 6,
           "waypoints": {"right": [{"position": [0.35, -0.25, 1.05]},
                                   {"position": [0.38, -0.08, 1.20]}],
                         "left": [{"position": [0.35, 0.25, 1.05]},
                                  {"position": [0.38, 0.08, 1.20]}]},
           "timing": {"method": "ruckig"}, "simulation": {"enabled": False},
           "start": {"right_shoulder_a": -20.0, "left_shoulder_a": 20.0}}  # as both_arms
    res = _plan_doc(doc)
    assert res.traj.chain == "both" and res.traj.n == 12
    assert not res.passed
    dev = [f for f in res.failures if f.code == "path_deviation"]
    assert len(dev) == 1 and dev[0].subject == "ruckig", res.failures
    assert dev[0].value == res.path.report.max_position_deviation_m > dev[0].limit
    assert dev[0].limit == res.problem.path.tol_pos and dev[0].unit == "m"
    assert "toppra or casadi" in dev[0].message
    toppra = _plan_doc({**doc, "timing": {"method": "toppra"}})
    assert toppra.passed, toppra.failures
    assert res.traj.duration < 3.0 * toppra.traj.duration
    for k in ("velocity", "acceleration", "jerk", "effort"):
        assert res.limit_ratios[k] <= 1 + LIMIT_TOL, k


def test_position_limit_excess_names_joint_and_time():
    from armplan.pipeline import position_limit_excess
    from armplan.timing.trajectory import Trajectory
    t = np.arange(3) * 1e-3
    q = np.array([[0.0, 0.1], [0.0, 0.6], [0.0, 0.2]])
    z = np.zeros_like(q)
    tr = Trajectory("x", ("a", "b"), t, q, z, z)
    table = {"a": {"lower": -1.0, "upper": 1.0}, "b": {"lower": -0.5, "upper": 0.5}}
    f = position_limit_excess(tr, table)
    assert f.code == "position_limit" and f.subject == "b" and f.unit == "rad"
    assert f.value == pytest.approx(0.1) and f.time_s == pytest.approx(1e-3)
    assert f.message.startswith("b leaves its position limits by 0.1 rad")
    assert "t = 0.001 s" in f.message
    assert position_limit_excess(tr, {**table, "b": {"lower": -1.0, "upper": 1.0}}) is None


def test_no_plots_flag_skips_plots(tmp_path, capsys):
    out = tmp_path / "np"
    assert main(["plan", str(PROBLEMS / "joint_moves.yaml"), "-o", str(out), "--no-plots",
                 "--json", "--quiet"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert not (out / "plots").exists()
    assert summary["outputs"] == ["robot.urdf", "sim.csv", "summary.json", "trajectory.csv",
                                  "viewer.html"]


OPTIMAL = {"name": "optimal_moves", "chain": "right", "seed": 3,
           "waypoints": [{"position": [0.40, -0.25, 1.05], "segment": "joint"},
                         {"position": [0.30, -0.35, 1.20], "segment": "joint"}],
           "timing": {"method": "optimal"}, "simulation": {"enabled": False}}


@pytest.mark.parametrize("objective", ["time", "effort"])
def test_optimal_free_path_end_to_end(objective):
    """timing.method optimal: one free-path CasADi move per segment, rest to rest; minimum
    time is no slower than the jerk-limited straight joint path (measured 0.989-0.993x),
    minimum effort takes less effort at that path's duration (measured 0.87-0.96x); every
    limit holds at 1 kHz and the waypoints' configurations are reached."""
    doc = {**OPTIMAL, "timing": {"method": "optimal", "objective": objective}}
    res = _plan_doc(doc)
    assert res.passed, res.failures
    moves = res.traj.report.extras["moves"]
    assert len(moves) == 2
    for m in moves:
        key = "duration_ratio" if objective == "time" else "effort_ratio"
        assert m["gain"][key] <= 1.0 + 1e-3, m["gain"]
    for k in ("velocity", "acceleration", "jerk", "effort"):
        assert res.limit_ratios[k] <= 1 + LIMIT_TOL, k
    np.testing.assert_allclose(res.traj.q[-1], res.path.q[-1], atol=1e-6)
    np.testing.assert_allclose(res.traj.qd[[0, -1]], 0.0, atol=1e-6)
    assert np.all(np.diff(res.traj.t) > 0)


def test_optimal_refuses_a_commanded_hand_path():
    from armplan.errors import InputError
    from armplan.problem.build import parse_problem
    bad = {**OPTIMAL, "waypoints": [OPTIMAL["waypoints"][0], {"position": [0.30, -0.35, 1.20]}]}
    with pytest.raises(InputError, match="every segment must be 'joint'"):
        parse_problem(bad)


def _check_hand_axis(name, header, data, summary):
    """At 1 kHz on trajectory.csv, from the first waypoint on: the hand stays at the height of
    the strokes (wipe) or at its point (pour) within the position tolerance, and the
    constrained axis (palm normal, fingers) within its tolerance of the commanded direction:
    an independent check of the axis target and of the per-axis report."""
    from armplan.model.kinematics import matrix_from_quat
    hand, p0, axis, direction, tol_deg = AXIS_CHECKS[name]
    col = {h: i for i, h in enumerate(header)}
    P = data[:, [col[f"{hand}.{c} [m]"] for c in "xyz"]]
    Qt = data[:, [col[f"{hand}.q{c}"] for c in "wxyz"]]
    start = int(np.argmax(np.linalg.norm(P - p0, axis=1) <= 1e-3))
    assert start > 0
    a = matrix_from_quat(Qt[start:]) @ np.array(axis, float)
    ang = np.degrees(np.arccos(np.clip(a @ np.array(direction, float), -1.0, 1.0)))
    assert ang.max() <= tol_deg
    if name == "wipe_table":
        assert np.abs(P[start:, 2] - 1.0).max() <= 1e-3
        assert summary["path"]["orientation_targets"] == ["palm axis"]
    else:
        assert np.linalg.norm(P[start:] - p0, axis=1).max() <= 1e-3
        assert "max_roll_deviation_rad" in summary["path"]
