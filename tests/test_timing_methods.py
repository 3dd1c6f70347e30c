"""Every registered timing method (armplan.timing.methods.TIMING_METHODS) on one short joint
path, behind the one signature: it returns a trajectory from the path's start to its end that
keeps every limit the method declares (checked again here at 1 kHz), stays on q(s) when it
declares that it follows the path, and passes through the segment ends when it moves between
them. The registry's names are the problem file's ``timing.method`` choices."""

from __future__ import annotations

import typing

import numpy as np
import pytest

from armplan.model.dynamics import Dynamics
from armplan.model.robot import default_robot
from armplan.model.moving import MovingJoints
from armplan.path.jointpath import JointPath
from armplan.problem.schema import TimingSpec
from armplan.timing import TimingLimits, check_trajectory
from armplan.timing.check import CHECK_TOL
from armplan.problem.build import parse_problem
from armplan.timing.methods import (DEFAULT_METHOD, TIMING_METHODS, MethodName, TimingOptions,
                                    method_of, segment_end_configurations)

BC_TOL = 1e-7  # rad, the trajectory's ends against the path's
ON_PATH_TOL = 1e-9  # rad, a path-following trajectory against q(s)


@pytest.fixture(scope="module")
def setup():
    robot = default_robot()
    chain = robot.chain("right_arm")
    dyn = Dynamics.from_robot(robot)
    # three configurations, two joint segments (the knots carry their segment, as plan_path's)
    Q = np.array([[0.0, -0.6, 0.0, -1.4, 0.0], [0.2, -0.8, 0.1, -1.2, 0.1],
                  [0.4, -0.7, 0.3, -1.0, 0.2]])
    s = np.array([0.0, 0.5, 1.0])
    path = JointPath(chain.name, tuple(chain.joint_names), s, Q, bc_type="clamped",
                     knot_segment=(0, 0, 1))
    return chain, dyn, path


def test_registry_names_are_the_problem_files_choices():
    choices = set(typing.get_args(TimingSpec.model_fields["method"].annotation))
    assert set(TIMING_METHODS) == choices == set(typing.get_args(MethodName))
    assert all(m.name == name for name, m in TIMING_METHODS.items())


def test_default_method_is_jerk_limited_on_the_path():
    """A problem file that names no timing.method gets DEFAULT_METHOD (casadi): it keeps the
    path and declares every limit kind; naming a method keeps it (and says so)."""
    m = TIMING_METHODS[DEFAULT_METHOD]
    assert DEFAULT_METHOD == "casadi" and TimingOptions().method == DEFAULT_METHOD
    assert TimingSpec().method == DEFAULT_METHOD
    assert m.follows_path and not m.leaves_cartesian_segments
    assert m.enforces == ("velocity", "acceleration", "jerk", "torque")
    assert TIMING_METHODS["toppra"].enforces == ("velocity", "acceleration", "torque")
    doc = {"name": "d", "chain": "right", "waypoints": [{"position": [0.40, -0.25, 1.05]}]}
    pr = parse_problem(doc)
    assert pr.timing.method == DEFAULT_METHOD and not pr.timing.named
    named = parse_problem({**doc, "timing": {"method": "toppra"}})
    assert named.timing.method == "toppra" and named.timing.named


# The CasADi methods build their solvers first (~10 s each on a loaded 2-core machine): they
# run in the slow pass (CI runs it after the default one); tests/test_timing.py and
# tests/test_trajopt.py time them in the default run.
SLOW_METHODS = {"casadi", "optimal"}


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW_METHODS
                                  else n for n in sorted(TIMING_METHODS)])
def test_every_registered_method_keeps_what_it_declares(setup, name):
    chain, dyn, path = setup
    m = TIMING_METHODS[name]
    lim = TimingLimits.of(MovingJoints.of(dyn.robot, chain))
    traj = m.run(path, MovingJoints(dyn.robot, chain.name), dyn, lim,
                 TimingOptions(method=name, grid_points=16, intervals=6), 1e-3)
    assert traj.duration > 0 and traj.dt == pytest.approx(1e-3)
    assert traj.method == m.produces and method_of(traj.method) is m
    np.testing.assert_allclose(traj.q[0], path.q[0], atol=BC_TOL)
    np.testing.assert_allclose(traj.q[-1], path.q[-1], atol=BC_TOL)
    rep = check_trajectory(traj, dyn, MovingJoints.of(dyn.robot, chain), lim)
    kinds = [{"torque": "effort"}.get(k, k) for k in m.enforces]  # what the method declares
    for k in kinds:
        assert rep.max(k) <= 1 + CHECK_TOL, (name, k, rep.max(k))
    if m.follows_path:
        np.testing.assert_allclose(traj.q, path(traj.s), atol=ON_PATH_TOL)
    else:
        ends = segment_end_configurations(path)
        assert len(ends) == 3
        # every segment end is passed: within one sample step of a sample
        dist = np.min(np.abs(traj.q[None, :, :] - ends[:, None, :]).max(axis=2), axis=1)
        assert np.all(dist <= np.abs(traj.qd).max() * traj.dt + 1e-9), dist
