"""Time parametrization: every method respects every limit at 1 kHz, boundary conditions
hold, infeasible problems raise an explained InfeasibleError."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from armplan.model.dynamics import Dynamics
from armplan.errors import InfeasibleError
from armplan.path.jointpath import JointPath
from armplan.model.moving import MovingJoints
from armplan.model.robot import default_robot
from armplan.timing import TimingLimits, check_trajectory, toppra_parametrize
from armplan.timing.check import CHECK_TOL
from armplan.timing.optimize import optimize_path_timing
from armplan.timing.ruckig_ import ruckig_point_to_point, ruckig_waypoints

LIMIT_TOL = CHECK_TOL  # relative excess allowed at the 1 kHz check
BC_TOL = 1e-9  # rad, boundary positions
SEEDS = (0, 1, 2)


@pytest.fixture(scope="module")
def setup():
    robot = default_robot()
    return robot, robot.chain("right"), Dynamics.from_robot(robot)


def _path(chain, seed, k=6):
    rng = np.random.default_rng(seed)
    Q = rng.uniform(chain.lower, chain.upper, (k, chain.n))
    return Q, JointPath(chain.name, tuple(chain.joint_names), np.arange(float(k)), Q,
                        bc_type="clamped")


def _assert_limits(traj, dyn, chain, lim, kinds):
    rep = check_trajectory(traj, dyn, MovingJoints.of(dyn.robot, chain),
                           lim)  # independent recheck at the output's 1 kHz
    for k in kinds:
        assert rep.max(k) <= 1 + LIMIT_TOL, (k, rep.max(k), rep.worst[k])
    assert traj.tau.shape == traj.q.shape
    tau7 = dyn.inverse_dynamics(chain, traj.q[7], traj.qd[7], traj.qdd[7])
    np.testing.assert_allclose(traj.tau[7], tau7, atol=1e-9)


@pytest.mark.parametrize("seed", SEEDS)
def test_toppra_limits_and_bc(setup, seed):
    robot, chain, dyn = setup
    Q, jp = _path(chain, seed)
    lim = TimingLimits.from_chain(chain).scaled(effort=0.4)  # make torque bind
    tr = toppra_parametrize(jp, MovingJoints.of(dyn.robot, chain), dyn, lim, n_grid=100)
    _assert_limits(tr, dyn, chain, lim, ("velocity", "acceleration", "effort"))
    assert tr.dt == pytest.approx(1e-3)
    np.testing.assert_allclose(tr.q[0], Q[0], atol=BC_TOL)
    np.testing.assert_allclose(tr.q[-1], Q[-1], atol=BC_TOL)
    assert np.abs(tr.qd[0]).max() < 1e-9 and np.abs(tr.qd[-1]).max() < 1e-9
    assert tr.report.limit_ratios.max("effort") > 0.9  # torque really binds
    for key in ("grid_size", "grid_kind", "solve_time", "gap", "scaling", "limit_ratios"):
        assert key in tr.report.as_dict()


@pytest.mark.parametrize("seed", range(16))
def test_toppra_converges_on_seeded_paths(setup, seed):
    """The nominal limits on 16 seeded paths (seed 6 once failed: velocity clipping made an
    acceleration excess that shrinking the acceleration limit never removed)."""
    robot, chain, dyn = setup
    _, jp = _path(chain, seed)
    lim = TimingLimits.from_chain(chain)
    tr = toppra_parametrize(jp, MovingJoints.of(dyn.robot, chain), dyn, lim, n_grid=100, gap=False)
    _assert_limits(tr, dyn, chain, lim, ("velocity", "acceleration", "effort"))


def test_toppra_nonzero_end_velocities(setup):
    robot, chain, dyn = setup
    Q, jp = _path(chain, 3)
    jp2 = JointPath(chain.name, tuple(chain.joint_names), jp.s, Q, bc_type="not-a-knot")
    tr = toppra_parametrize(jp2, MovingJoints.of(dyn.robot, chain), dyn, n_grid=100, sd_start=0.05,
                            sd_end=0.08,
                            gap=False)
    lam = tr.report.extras["time_scale"]
    np.testing.assert_allclose(tr.qd[0], jp2(0.0, 1) * 0.05 * lam, atol=1e-9)
    np.testing.assert_allclose(tr.qd[-1], jp2(jp2.s[-1], 1) * 0.08 * lam, atol=1e-9)
    _assert_limits(tr, dyn, chain, TimingLimits.from_chain(chain),
                   ("velocity", "acceleration", "effort"))


def test_toppra_end_refined_grid_beats_uniform(setup):
    robot, chain, dyn = setup
    _, jp = _path(chain, 0)
    ends = toppra_parametrize(jp, MovingJoints.of(dyn.robot, chain), dyn, n_grid=100, gap=False)
    uni = toppra_parametrize(jp, MovingJoints.of(dyn.robot, chain), dyn, n_grid=100,
                             grid_kind="uniform", gap=False)
    assert ends.duration < uni.duration


def test_toppra_static_infeasible_explained(setup):
    robot, chain, dyn = setup
    _, jp = _path(chain, 0)
    lim = TimingLimits.from_chain(chain).scaled(effort=0.05)
    with pytest.raises(InfeasibleError, match=r"torque limit .* cannot hold the arm at s = .*"
                                             r"needs .* N m"):
        toppra_parametrize(jp, MovingJoints.of(dyn.robot, chain), dyn, lim)


def test_toppra_start_velocity_infeasible_explained(setup):
    robot, chain, dyn = setup
    Q, jp = _path(chain, 0)
    jp2 = JointPath(chain.name, tuple(chain.joint_names), jp.s, Q, bc_type="not-a-knot")
    with pytest.raises(InfeasibleError, match=r"velocity limit .* start path velocity"):
        toppra_parametrize(jp2, MovingJoints.of(dyn.robot, chain), dyn, sd_start=50.0)


@pytest.mark.parametrize("seed", SEEDS[:2])
def test_ruckig_waypoints_limits(setup, seed):
    robot, chain, dyn = setup
    Q, _ = _path(chain, seed)
    lim = TimingLimits.from_chain(chain).scaled(effort=0.4)
    tr = ruckig_waypoints(MovingJoints.of(dyn.robot, chain), dyn, Q, limits=lim)
    _assert_limits(tr, dyn, chain, lim, ("velocity", "acceleration", "jerk", "effort"))
    np.testing.assert_allclose(tr.q[0], Q[0], atol=1e-9)
    np.testing.assert_allclose(tr.q[-1], Q[-1], atol=1e-8)
    assert np.abs(tr.qd[-1]).max() < 1e-8
    # each intermediate waypoint is passed
    for q in Q[1:-1]:
        assert np.min(np.linalg.norm(tr.q - q, axis=1)) < 0.02


def test_ruckig_torque_scaling_reported(setup):
    robot, chain, dyn = setup
    Q, _ = _path(chain, 0)
    lim = TimingLimits.from_chain(chain).scaled(effort=0.32)
    tr = ruckig_waypoints(MovingJoints.of(dyn.robot, chain), dyn, Q, limits=lim)
    _assert_limits(tr, dyn, chain, lim, ("velocity", "acceleration", "jerk", "effort"))
    assert tr.report.extras["torque_retries"] >= 1
    assert tr.report.scaling.factors["acceleration"] < 1


def test_ruckig_point_to_point_states(setup):
    robot, chain, dyn = setup
    Q, _ = _path(chain, 4)
    v0 = 0.3 * chain.velocity * np.sign(Q[1] - Q[0])
    tr = ruckig_point_to_point(MovingJoints.of(dyn.robot, chain), dyn, Q[0], Q[1], qd0=v0)
    np.testing.assert_allclose(tr.qd[0], v0, atol=1e-9)
    np.testing.assert_allclose(tr.q[-1], Q[1], atol=1e-8)
    _assert_limits(tr, dyn, chain, TimingLimits.from_chain(chain), ("velocity", "acceleration",
                                                                    "jerk", "effort"))


def test_ruckig_infeasible_explained(setup):
    robot, chain, dyn = setup
    Q, _ = _path(chain, 0)
    with pytest.raises(InfeasibleError, match="torque limit .* cannot hold the arm"):
        ruckig_waypoints(MovingJoints.of(dyn.robot, chain), dyn, Q,
                         limits=TimingLimits.from_chain(chain).scaled(effort=0.05))


def test_casadi_path_jerk_torque(setup):
    robot, chain, dyn = setup
    Q, jp = _path(chain, 0)
    lim = replace(TimingLimits.from_chain(chain), jerk=np.full(chain.n, 50.0))
    tr = optimize_path_timing(jp, MovingJoints.of(dyn.robot, chain), dyn, lim, n_grid=60)
    _assert_limits(tr, dyn, chain, lim, ("velocity", "acceleration", "jerk", "effort"))
    np.testing.assert_allclose(tr.q[0], Q[0], atol=BC_TOL)
    np.testing.assert_allclose(tr.q[-1], Q[-1], atol=1e-7)
    # the path is kept: every sample lies on q(s)
    np.testing.assert_allclose(tr.q, jp(tr.s), atol=1e-12)
    assert 1.0 <= tr.report.extras["duration_ratio_to_toppra"] < 1.15


def test_toppra_gap_estimate_is_honest(setup):
    """The reported gap matches the gap to a much finer solve, and the velocity-clipped output
    stays within 0.7 % of that optimum at 100 grid points."""
    from armplan.timing.check import RneaBatch
    from armplan.timing.toppra_ import make_grid, path_data, solve_profile
    robot, chain, dyn = setup
    _, jp = _path(chain, 0)
    lim = TimingLimits.from_chain(chain)
    tr = toppra_parametrize(jp, MovingJoints.of(dyn.robot, chain), dyn, lim, n_grid=100)
    ref = solve_profile(path_data(jp, make_grid(jp, 8000), dyn, MovingJoints.of(dyn.robot, chain)),
                        lim,
                        RneaBatch(dyn, MovingJoints.of(dyn.robot, chain))).duration
    true_gap = tr.duration / ref - 1
    assert abs(tr.report.extras["gap"]["gap"] - true_gap) < 1e-3
    assert 0 < true_gap < 7e-3


def test_toppra_gap_estimate_many_knots(setup):
    """On a 60-knot path (like the path stage's Cartesian paths) the default grid has a point
    at every knot and >= 2 intervals per spline interval, and the reported gap (which must be
    against the nominal limits, not the ones shrunk to hold the output between grid points)
    matches the gap to a fine-grid solve."""
    from armplan.timing.check import RneaBatch
    from armplan.timing.toppra_ import make_grid, path_data, solve_profile
    robot, chain, dyn = setup
    rng = np.random.default_rng(5)
    K = 60
    s = np.linspace(0.0, 1.0, K + 1)
    mid, amp = 0.5 * (chain.lower + chain.upper), 0.25 * (chain.upper - chain.lower)
    ph = rng.uniform(0, 2 * np.pi, (3, chain.n))
    Q = mid + amp * sum(np.sin(2 * np.pi * (k + 1) * s[:, None] + ph[k]) / (k + 1)
                        for k in range(3)) / 1.8
    jp = JointPath(chain.name, tuple(chain.joint_names), s, Q, bc_type="clamped")
    lim = TimingLimits.from_chain(chain)
    tr = toppra_parametrize(jp, MovingJoints.of(dyn.robot, chain), dyn, lim, n_grid=100,
                            grid_kind="ends")
    g = make_grid(jp, 100, knots=True)
    assert len(g) - 1 == tr.report.extras["grid_size"] >= 2 * K
    assert np.all(np.diff(g) > 0) and np.all(np.isin(s, g))
    assert np.diff(np.searchsorted(g, s)).min() >= 2
    ref = solve_profile(path_data(jp, make_grid(jp, 8000), dyn, MovingJoints.of(dyn.robot, chain)),
                        lim,
                        RneaBatch(dyn, MovingJoints.of(dyn.robot, chain))).duration
    true_gap = tr.duration / ref - 1
    GAP_TOL = 5e-3  # the 8000-point solve is itself ~0.1 % above the converged optimum
    gap = tr.report.extras["gap"]
    assert abs(gap["gap"] - true_gap) < GAP_TOL, (gap, true_gap)
    assert true_gap < 0.05
    _assert_limits(tr, dyn, chain, lim, ("velocity", "acceleration", "effort"))


def test_time_domain_reference_agrees_with_path_timing(setup):
    """The time-domain formulation (equal time steps, no s grid) and the s-grid CasADi path
    timing are independent discretizations of the same jerk-limited problem: on a short
    path they land within 2 % of each other (measured 1.5 %), neither is faster than the
    jerk-free toppra optimum, and the reference holds every limit to 0.5 % at 1 kHz
    (measured 0.18 %) with the path kept and rest at both ends."""
    from armplan.timing.timedomain import time_domain_timing
    robot, chain, dyn = setup
    rng = np.random.default_rng(3)
    Q = 0.5 * rng.uniform(chain.lower, chain.upper, (3, chain.n))
    jp = JointPath(chain.name, tuple(chain.joint_names), np.arange(3.0), Q, bc_type="clamped")
    lim = replace(TimingLimits.from_chain(chain), jerk=np.full(chain.n, 50.0))
    tp = toppra_parametrize(jp, MovingJoints.of(dyn.robot, chain), dyn,
                            TimingLimits.from_chain(chain), n_grid=100)
    tr = optimize_path_timing(jp, MovingJoints.of(dyn.robot, chain), dyn, lim, n_grid=60)
    td = time_domain_timing(jp, MovingJoints.of(dyn.robot, chain), dyn, lim, tr, n_steps=30)
    T = td.report.extras["optimal_duration"]
    assert T >= tp.duration * (1 - 1e-3)
    assert abs(T / tr.duration - 1) < 0.02, (T, tr.duration)
    rep = check_trajectory(td, dyn, MovingJoints.of(dyn.robot, chain), lim)
    for k in ("velocity", "acceleration", "jerk", "effort"):
        assert rep.max(k) <= 1.005, (k, rep.max(k), rep.worst[k])
    np.testing.assert_allclose(td.q, jp(td.s), atol=1e-12)
    np.testing.assert_allclose(td.q[0], Q[0], atol=BC_TOL)
    np.testing.assert_allclose(td.q[-1], Q[-1], atol=1e-7)
    np.testing.assert_allclose(td.qd[[0, -1]], 0.0, atol=1e-9)


def test_time_domain_jerk_envelopes_bound_q3(setup):
    """The continuous envelopes of q''' used by the time-domain reference's jerk rows lie on
    or beyond q''' everywhere (to rounding), equal it away from the knots, and are
    continuous across the knots where q''' jumps."""
    import casadi as ca
    from armplan.timing.timedomain import d3_envelope
    robot, chain, dyn = setup
    rng = np.random.default_rng(5)
    Q = rng.uniform(chain.lower, chain.upper, (9, chain.n))
    jp = JointPath(chain.name, tuple(chain.joint_names), np.arange(9.0), Q, bc_type="clamped")
    lo, hi = d3_envelope(jp)
    s = ca.SX.sym("s")
    f = ca.Function("f", [s], [ca.horzcat(lo(s), hi(s))])
    ss = np.linspace(0.0, 8.0, 4001)
    ev = np.array([np.asarray(f(v)) for v in ss])  # (M, n, 2)
    d3 = jp(ss, 3)
    scale = np.abs(d3).max()
    assert (ev[:, :, 0] - d3).max() <= 1e-12 * scale
    assert (d3 - ev[:, :, 1]).max() <= 1e-12 * scale
    mid = np.abs(ss - np.round(ss)) > 0.3  # beyond the ramps (a quarter piece)
    np.testing.assert_allclose(ev[mid, :, 0], d3[mid], atol=1e-9 * scale)
    np.testing.assert_allclose(ev[mid, :, 1], d3[mid], atol=1e-9 * scale)
    k = np.array([np.asarray(f(v)) for v in (3.0 - 1e-9, 3.0 + 1e-9)])
    assert np.abs(k[1] - k[0]).max() < 1e-5 * scale


@pytest.mark.slow  # about 30 s CPU
def test_time_domain_reference_converges_on_blended_cartesian_path(setup):
    """The bench's blended Cartesian path (67 knots) at K = 100: IPOPT ended at
    Maximum_Iterations_Exceeded there before the envelopes and the feasible start; now it
    converges (measured 29 iterations, T 3.0113 s against 2.859 s for the s-grid timing at
    N = 100, jerk 1.4 % over between the points at 1 kHz)."""
    from armplan_cli.bench_timing import CARTESIAN_BLEND, JERK_TARGET, cartesian_path
    from armplan.timing.timedomain import time_domain_timing
    robot, chain, dyn = setup
    bp = cartesian_path(chain, CARTESIAN_BLEND)
    lim = replace(TimingLimits.from_chain(chain), jerk=np.full(chain.n, JERK_TARGET))
    tr = optimize_path_timing(bp, MovingJoints.of(dyn.robot, chain), dyn, lim, n_grid=100)
    td = time_domain_timing(bp, MovingJoints.of(dyn.robot, chain), dyn, lim, tr, n_steps=100)
    T = td.report.extras["optimal_duration"]
    assert 0.97 * tr.duration < T < 1.15 * tr.duration, (T, tr.duration)
    assert td.report.extras["ipopt_iterations"] < 200
    for k in ("velocity", "acceleration", "jerk", "effort"):
        assert td.report.limit_ratios.max(k) <= 1.02, td.report.limit_ratios.maxima


@pytest.mark.parametrize("chain_name", ["right", None])
def test_batch_rnea_equals_one_rnea_per_sample(chain_name):
    """The 1 kHz check's batch inverse dynamics (Pinocchio's rneaInParallel on one thread)
    gives, bit for bit, what one RNEA per sample gives (Dynamics.inverse_dynamics)."""
    from armplan.timing.check import RneaBatch
    robot = default_robot()
    dyn = Dynamics.from_robot(robot)
    chain = robot.chain(chain_name) if chain_name else None
    rb = RneaBatch(dyn, MovingJoints.of(robot, chain))
    n = len(rb.idx)
    rng = np.random.default_rng(7)
    q, qd, qdd = (rng.uniform(-2.0, 2.0, (50, n)) for _ in range(3))
    tau = rb.tau(q, qd, qdd)
    ref = np.array([dyn.inverse_dynamics(chain, *row) for row in zip(q, qd, qdd)])
    assert tau.shape == (50, n) and tau.flags["C_CONTIGUOUS"]
    assert np.array_equal(tau, ref)
    assert np.array_equal(rb.tau(q[3], qd[3], qdd[3]), ref[3:4])
