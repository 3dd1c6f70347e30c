"""toppra's adaptive grid on a Cartesian path of the path stage: the gap to the converged
optimum at <= 300 grid points, against the knot grid of the same first size, and an honest
gap estimate."""

from __future__ import annotations

import numpy as np
import pytest

from armplan.model.dynamics import Dynamics
from armplan.model.moving import MovingJoints
from armplan.model.robot import default_robot
from armplan.timing import TimingLimits, check_trajectory, toppra_parametrize
from armplan.timing.check import CHECK_TOL, RneaBatch
from armplan.timing.grid import make_grid
from armplan.timing.grid import split_grid
from armplan.timing.toppra_ import path_data, solve_profile

WAYPOINTS = ((0.40, -0.25, 1.05), (0.45, -0.15, 1.15), (0.35, -0.10, 1.25),
             (0.30, -0.25, 1.20), (0.40, -0.35, 1.10), (0.45, -0.25, 1.00))
"""The bench's Cartesian path (cli/bench_timing.py CARTESIAN_WAYPOINTS): straight lines with
exact corners, where the optimum nearly stops."""


@pytest.fixture(scope="module")
def cart():
    from armplan.ik import solve_ik
    from armplan.path.follow import Waypoint, plan_path
    robot = default_robot()
    chain = robot.chain("right")
    dyn = Dynamics.from_robot(robot)
    path = plan_path(MovingJoints(robot, chain.name), [[Waypoint(p) for p in WAYPOINTS]],
                     q_start=solve_ik(chain, WAYPOINTS[0]).q)
    lim = TimingLimits.from_chain(chain)
    # converged optimum: Richardson extrapolation of the knot grid refined 8x and 16x
    # (first-order convergence from above; 2 T_2m - T_m)
    rb = RneaBatch(dyn, MovingJoints.of(dyn.robot, chain))
    g = make_grid(path, 100, knots=True)
    T1, T2 = (solve_profile(path_data(path, split_grid(g, m), dyn,
                                      MovingJoints.of(dyn.robot, chain)), lim, rb).duration
              for m in (8, 16))
    return chain, dyn, path, lim, 2 * T2 - T1


def test_adaptive_grid_gap_on_cartesian_path(cart):
    """At 100 requested points the adaptive grid is placed with 264 intervals (<= 300) and
    split 4x for the final solve (REFINE_POINTS): the result lands within 1 % of the
    converged optimum (measured 0.73 %), where the placed grid alone is > 2 % above it
    (measured 2.98 %) and the knot grid (159 intervals) > 15 %; the reported gap is within
    0.5 % of the true one and every limit holds at 1 kHz."""
    chain, dyn, path, lim, T_conv = cart
    assert 1.30 < T_conv < 1.315  # measured 1.3065-1.3072 s by three extrapolations
    tr = toppra_parametrize(path, MovingJoints.of(dyn.robot, chain), dyn, lim, n_grid=100)
    placed = toppra_parametrize(path, MovingJoints.of(dyn.robot, chain), dyn, lim, n_grid=100,
                                refine=1, gap=False)
    ends = toppra_parametrize(path, MovingJoints.of(dyn.robot, chain), dyn, lim, n_grid=100,
                              grid_kind="ends", gap=False)
    assert tr.report.extras["grid_kind"] == "adaptive, refined 4x"
    assert tr.report.extras["placed_grid_size"] <= 300
    assert tr.report.extras["grid_size"] == 4 * tr.report.extras["placed_grid_size"]
    px = placed.report.extras
    assert px["grid_kind"] == "adaptive" and px["grid_size"] <= 300
    gap = tr.duration / T_conv - 1
    assert 0 < gap < 0.01, gap
    assert placed.duration / T_conv - 1 > 0.02
    assert ends.duration / T_conv - 1 > 0.15
    assert abs(tr.report.extras["gap"]["gap"] - gap) < 5e-3, (tr.report.extras["gap"], gap)
    rep = check_trajectory(tr, dyn, MovingJoints.of(dyn.robot, chain), lim)
    for k in ("velocity", "acceleration", "effort"):
        assert rep.max(k) <= 1 + CHECK_TOL, (k, rep.max(k))


def test_adaptive_grid_has_every_knot(cart):
    from armplan.timing.grid import adaptive_grid
    chain, dyn, path, lim, _ = cart
    g1 = make_grid(path, 100, knots=True)
    prof = solve_profile(path_data(path, g1, dyn, MovingJoints.of(dyn.robot, chain)), lim,
                         RneaBatch(dyn,
                                                                         MovingJoints.of(dyn.robot,
                                                                                         chain)))
    g = adaptive_grid(path, prof.s, prof.x, 264)
    assert np.all(np.diff(g) > 0) and g[0] == path.s[0] and g[-1] == path.s[-1]
    assert np.all(np.isin(path.s, g))
    assert len(g) - 1 <= 264 + len(path.s)
    # denser where the profile is slow (the corners) than where it is fast
    h = np.diff(g)
    sd = np.sqrt(np.maximum(np.interp(0.5 * (g[:-1] + g[1:]), prof.s, prof.x), 0))
    assert np.median(h[sd < np.percentile(sd, 20)]) < 0.5 * np.median(h[sd > np.percentile(sd, 80)])


def test_refined_grid_falls_back_to_the_placed_grid(cart, monkeypatch):
    """If the re-solves on the refined grid do not hold the limits at 1 kHz, the result is
    the placed adaptive grid's (and says so), not an error."""
    import armplan.timing.toppra_ as tp
    chain, dyn, path, lim, _ = cart
    orig = tp.checked_solve
    seen = []

    def failing_on_fine(path_, pd, *a, **k):
        run = orig(path_, pd, *a, **k)
        seen.append(len(pd.grid) - 1)
        if seen[-1] == seen[0]:  # the first grid tried (the refined one), clipped or not
            run.ok = False
        return run

    monkeypatch.setattr(tp, "checked_solve", failing_on_fine)
    tr = toppra_parametrize(path, MovingJoints.of(dyn.robot, chain), dyn, lim, n_grid=100,
                            gap=False)
    assert tr.report.extras["grid_kind"] == "adaptive (refined grid failed)"
    assert tr.report.extras["grid_size"] == tr.report.extras["placed_grid_size"] <= 300
    assert seen[0] == 4 * tr.report.extras["placed_grid_size"]
    rep = check_trajectory(tr, dyn, MovingJoints.of(dyn.robot, chain), lim)
    for k in ("velocity", "acceleration", "effort"):
        assert rep.max(k) <= 1 + CHECK_TOL, (k, rep.max(k))
