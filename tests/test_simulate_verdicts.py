"""``armplan simulate`` never calls a bad run a PASS (issue 20): the input trajectory is checked
against the limits, the simulated joints against their position limits, default tolerances
apply without a problem file, joints the chain does not cover are refused, degenerate and huge
durations are refused with the bound, and the settings follow the problem schema's rules."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pytest

from armplan.io.export import trajectory_table
from armplan.model.dynamics import Dynamics
from armplan.model.robot import default_robot
from armplan.sim.bounds import MAX_STEPS
from armplan.sim.motions import quintic_trajectory
from armplan_cli.main import main

ROOT = Path(__file__).resolve().parents[1]
ROBOT = default_robot()
Q0 = np.zeros(7)
Q1 = np.array([0.2, 0.1, -0.6, -0.3, 0.2, -1.0, 0.3])  # rad, inside every limit of 'right'
FAST = ["--controllers", "computed_torque", "--settle", "0.1"]


def _run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def quintic():
    dyn = Dynamics.from_robot(ROBOT)
    return quintic_trajectory(dyn, ROBOT.chain("right"), Q0, Q1, 0.8)


def _csv(traj, path: Path, edit=None, t=None) -> Path:
    q, qd, qdd = traj.q.copy(), traj.qd.copy(), traj.qdd.copy()
    if edit:
        edit(q, qd, qdd)
    tt = traj.t if t is None else t
    from dataclasses import replace
    path.write_text(trajectory_table(replace(traj, t=tt, q=q, qd=qd, qdd=qdd), {}))
    return path


def test_a_good_trajectory_passes(quintic, tmp_path):
    rc, out, err = _run(["simulate", str(_csv(quintic, tmp_path / "ok.csv")), *FAST])
    assert rc == 0, err
    assert "verdict: PASS" in out


def test_out_of_limit_input_fails(quintic, tmp_path):
    """right_elbow_b raised by 3 rad (limit 5 deg): a FAIL, exit 3, naming the joint."""
    j = list(quintic.joint_names).index("right_elbow_b")

    def raise_elbow(q, qd, qdd):
        q[:, j] += 3.0

    f = _csv(quintic, tmp_path / "raised.csv", raise_elbow)
    rc, out, err = _run(["simulate", str(f), "--problem", str(ROOT / "problems" / "reach.yaml"),
                         *FAST])
    assert rc == 3, err
    assert "verdict: FAIL" in out and "PASS" not in out
    assert "the trajectory's right_elbow_b passes its upper position limit 5 deg" in err


def test_input_over_the_velocity_limit_fails(quintic, tmp_path):
    def fast(q, qd, qdd):
        qd[:, 0] *= 100.0

    rc, out, err = _run(["simulate", str(_csv(quintic, tmp_path / "fast.csv", fast)), *FAST])
    assert rc == 3
    assert "the trajectory's waist_w1 velocity reaches" in err


def test_simulated_state_beyond_the_position_limits_fails(quintic, tmp_path):
    """100 kg unknown in the hand: the waist falls past its limit; that is a FAIL even with
    tolerances loose enough for the tracking error."""
    f = _csv(quintic, tmp_path / "ok.csv")
    rc, out, err = _run(["simulate", str(f), "--payload", "100", "--tol-rms", "100",
                         "--tol-hand-mm", "1e6", *FAST])
    assert rc == 3, out
    assert "the simulated waist_w2 passes its position limit 30 deg" in err


def test_no_problem_uses_the_default_tolerances(quintic, tmp_path):
    """--dt 0.05 tracks badly: judged by the schema's defaults (10 mm), never 'PASS (no
    tolerances given)'."""
    f = _csv(quintic, tmp_path / "ok.csv")
    rc, out, err = _run(["simulate", str(f), "--dt", "0.05", *FAST, "--json"])
    assert rc == 3
    doc = json.loads(out)
    assert doc["verdict"] == "FAIL" and doc["tolerances"]["hand_error_mm"] == 10.0


def test_joints_the_chain_does_not_cover_are_refused(quintic, tmp_path):
    f = _csv(quintic, tmp_path / "ok.csv")
    rc, out, err = _run(["simulate", str(f), "--chain", "right_arm", *FAST])
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert "joint(s) waist_w1, waist_w2 move in the trajectory but chain 'right_arm'" in err


def test_still_joints_outside_the_chain_are_held_where_the_csv_has_them(tmp_path):
    """An arm-only move with the waist parked at 0.3 rad: simulated as right_arm, the waist
    held at 0.3 (the hand matches the trajectory's)."""
    dyn = Dynamics.from_robot(ROBOT)
    arm = quintic_trajectory(dyn, ROBOT.chain("right_arm"), Q0[2:], Q1[2:], 0.8)
    full = quintic_trajectory(dyn, ROBOT.chain("right"), np.r_[0.3, 0.0, Q0[2:]],
                              np.r_[0.3, 0.0, Q1[2:]], 0.8)
    f = _csv(full, tmp_path / "parked.csv")
    rc, out, err = _run(["simulate", str(f), "--chain", "right_arm", *FAST, "--json"])
    assert rc == 0, err
    r = json.loads(out)["results"]["computed_torque"]
    assert r["hand_error_max_mm"] < 1.0
    assert arm.joint_names == tuple(r["joint_names"])


@pytest.mark.parametrize("case,needle", [
    ("short", "the trajectory lasts 1e-09 s, less than one simulation step"),
    ("long", f"more than the {MAX_STEPS} of one simulation"),
])
def test_degenerate_and_huge_durations_are_refused(quintic, tmp_path, case, needle):
    if case == "short":
        t = np.array([0.0, 1e-9])
        from dataclasses import replace
        traj = replace(quintic, t=t, q=quintic.q[:2], qd=quintic.qd[:2], qdd=quintic.qdd[:2],
                       tau=quintic.tau[:2])
        f = _csv(traj, tmp_path / "short.csv")
    else:
        f = _csv(quintic, tmp_path / "long.csv", t=quintic.t * 1e5)
    rc, out, err = _run(["simulate", str(f), *FAST])
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert needle in err and f"{f.name} t:" in err


@pytest.mark.parametrize("argv,needle", [
    (["--settle", "1e9"], "--settle: settle must be within [0, 60] s"),
    (["--tol-rms", "-1"], "--tol-rms: expected a tolerance > 0"),
    (["--controllers", ","], "--controllers: expected at least one controller"),
    (["--omega", "0"], "--omega: expected a number > 0"),
    (["--delay", "100000"], "--delay: expected a whole number of steps from 0 to 1000"),
    (["--payload", "1e6"], "--payload: expected at most 100 kg"),
])
def test_settings_are_refused_in_the_flags_words(quintic, tmp_path, argv, needle):
    f = _csv(quintic, tmp_path / "ok.csv")
    rc, out, err = _run(["simulate", str(f), *argv])
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert f"<command line> {needle}" in err


def test_one_rule_for_the_time_step_in_validate_and_simulate(quintic, tmp_path):
    """simulation.dt 1e-6: validate and simulate --problem refuse it alike, naming the file,
    the line and the key."""
    p = tmp_path / "dt.yaml"
    p.write_text((ROOT / "problems" / "reach.yaml").read_text() + "simulation:\n  dt: 1.0e-6\n")
    msgs = []
    for argv in (["validate", str(p)],
                 ["simulate", str(_csv(quintic, tmp_path / "ok.csv")), "--problem", str(p)]):
        rc, out, err = _run(argv)
        assert rc == 2, err
        msgs.append(err.split("error: ", 1)[1])
    assert msgs[0] == msgs[1]
    line = len((ROOT / "problems" / "reach.yaml").read_text().splitlines()) + 2
    assert msgs[0].startswith(f"{p}:{line} simulation.dt: expected a number >= 1e-05 s")
