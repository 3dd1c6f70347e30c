"""CasADi RNEA against Pinocchio; free-path trajectory optimization: limits at 1 kHz, rest to
rest boundary conditions, hand-pose ends, gain over the fixed straight joint path, errors."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from armplan.model.dynamics import Dynamics
from armplan.errors import InfeasibleError, InputError
from armplan.model.kinematics import fk
from armplan.model.moving import MovingJoints
from armplan.model.robot import default_robot
from armplan.timing import TimingLimits, check_trajectory
from armplan.timing.casadi_dynamics import rnea_function
from armplan.timing.check import CHECK_TOL
from armplan.timing.trajopt import optimize_free

RNEA_TOL = 1e-9     # N m, CasADi RNEA vs Pinocchio
LIMIT_TOL = CHECK_TOL
BC_TOL = 1e-7       # rad, rad/s at the ends (IPOPT constraint tolerance on exact equalities)
POSE_TOL = 1e-7     # m and rad, hand-pose end
JERK = 50.0         # rad/s^3
N_TEST = 12         # shooting intervals in the fast tests


@pytest.fixture(scope="module")
def setup():
    robot = default_robot()
    chain = robot.chain("right")
    lim = replace(TimingLimits.from_chain(chain), jerk=np.full(chain.n, JERK))
    return robot, chain, Dynamics.from_robot(robot), lim


def _ends(chain, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(0.6 * chain.lower, 0.6 * chain.upper, (2, chain.n))


@pytest.mark.parametrize("name", ["right", "left", "waist", "right_arm", None])
def test_casadi_rnea_matches_pinocchio(setup, name):
    robot, _, dyn, _ = setup
    chain = None if name is None else robot.chain(name)
    n = len(robot.joint_rows) if chain is None else chain.n
    f = rnea_function(MovingJoints.of(robot, chain))
    rng = np.random.default_rng(7)
    for _ in range(25):
        q, qd, qdd = rng.uniform(-3, 3, (3, n))
        got = np.asarray(f(q, qd, qdd)).ravel()
        want = dyn.inverse_dynamics(chain, q, qd, qdd)
        np.testing.assert_allclose(got, want, rtol=0, atol=RNEA_TOL)


def test_casadi_rnea_without_friction(setup):
    robot, chain, dyn, _ = setup
    f = rnea_function(MovingJoints.of(robot, chain), friction=False)
    rng = np.random.default_rng(8)
    q, qd, qdd = rng.uniform(-2, 2, (3, chain.n))
    np.testing.assert_allclose(np.asarray(f(q, qd, qdd)).ravel(),
                               dyn.inverse_dynamics(chain, q, qd, qdd, with_friction=False),
                               atol=RNEA_TOL)


def _assert_ok(tr, dyn, chain, lim, q0=None, q1=None):
    rep = check_trajectory(tr, dyn, MovingJoints.of(dyn.robot, chain),
                           lim)  # independent recheck at 1 kHz
    for k in ("velocity", "acceleration", "jerk", "effort"):
        assert rep.max(k) <= 1 + LIMIT_TOL, (k, rep.max(k), rep.worst[k])
    assert np.all(tr.q >= chain.lower - 1e-9) and np.all(tr.q <= chain.upper + 1e-9)
    assert tr.dt == pytest.approx(1e-3)
    for q, qd, target in ((tr.q[0], tr.qd[0], q0), (tr.q[-1], tr.qd[-1], q1)):
        assert np.abs(qd).max() < BC_TOL
        if target is not None:
            np.testing.assert_allclose(q, target, atol=BC_TOL)


@pytest.mark.parametrize("seed", (0, 1))
def test_free_min_time_limits_and_gain(setup, seed):
    robot, chain, dyn, lim = setup
    q0, q1 = _ends(chain, seed)
    tr = optimize_free(chain, dyn, q0, q1, objective="time", limits=lim.scaled(effort=0.5),
                       n_intervals=N_TEST)
    _assert_ok(tr, dyn, chain, lim.scaled(effort=0.5), q0, q1)
    g = tr.report.extras["gain"]
    assert g["duration"] == pytest.approx(tr.duration)
    # the fixed jerk-limited straight path is one feasible free path: not beaten by much
    # less than nothing (the free result is on a coarser time grid, hence 2 %)
    assert g["duration_ratio"] < 1.02
    assert tr.method == "casadi-free" and tr.report.extras["refits"] >= 0


def test_free_solver_is_cached(setup):
    robot, chain, dyn, lim = setup
    q0, q1 = _ends(chain, 2)
    optimize_free(chain, dyn, q0, q1, limits=lim, n_intervals=N_TEST, reference="toppra")
    tr = optimize_free(chain, dyn, q1, q0, limits=lim, n_intervals=N_TEST, reference="toppra")
    assert tr.report.extras["build_time"] < 0.05


def test_free_min_effort_beats_fixed_path(setup):
    robot, chain, dyn, lim = setup
    q0, q1 = _ends(chain, 3)
    lim = lim.scaled(effort=0.5)
    tr = optimize_free(chain, dyn, q0, q1, objective="effort", limits=lim,
                       n_intervals=N_TEST)
    _assert_ok(tr, dyn, chain, lim, q0, q1)
    g = tr.report.extras["gain"]
    assert tr.duration == pytest.approx(g["reference_duration"], abs=2e-3)
    assert g["effort_ratio"] < 1.0  # less effort than the fixed path at the same duration


def test_free_to_hand_pose(setup):
    robot, chain, dyn, lim = setup
    q0, q1 = _ends(chain, 4)
    T1 = fk(chain, q1)
    tr = optimize_free(chain, dyn, q0, T1, limits=lim, n_intervals=N_TEST,
                       reference="toppra")
    _assert_ok(tr, dyn, chain, lim, q0, None)
    err = tr.report.extras["end_pose_error"]
    assert err["position"] < POSE_TOL and err["angle"] < 1e-6
    Tend = fk(chain, tr.q[-1])
    np.testing.assert_allclose(Tend[:3, 3], T1[:3, 3], atol=POSE_TOL)


def test_free_effort_too_short_is_infeasible(setup):
    robot, chain, dyn, lim = setup
    q0, q1 = _ends(chain, 0)
    with pytest.raises(InfeasibleError, match="found no solution"):
        optimize_free(chain, dyn, q0, q1, objective="effort", duration=0.05, limits=lim,
                      n_intervals=N_TEST, reference="toppra")


@pytest.mark.parametrize("kw, match", [
    ({"objective": "speed"}, "unknown objective"),
    ({"n_intervals": 1}, "at least 2"),
    ({"duration": -1.0, "objective": "effort"}, "positive"),
    ({"reference": "drake"}, "unknown reference"),
])
def test_free_input_errors(setup, kw, match):
    robot, chain, dyn, lim = setup
    q0, q1 = _ends(chain, 0)
    with pytest.raises(InputError, match=match):
        optimize_free(chain, dyn, q0, q1, limits=lim, **kw)


def test_free_end_outside_limits_refused(setup):
    robot, chain, dyn, lim = setup
    q0, q1 = _ends(chain, 0)
    q1 = q1.copy()
    q1[2] = chain.upper[2] + 0.1
    with pytest.raises(InputError, match="outside"):
        optimize_free(chain, dyn, q0, q1, limits=lim)
    with pytest.raises(InputError, match="shape"):
        optimize_free(chain, dyn, q0, np.zeros(3), limits=lim)
