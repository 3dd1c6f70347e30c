"""The jerk-limited path timing's NLP solvers: fatrop (stage-wise) and IPOPT give the same
duration, and a solver that is missing or fails hands the problem to the next one."""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from armplan.errors import InfeasibleError
from armplan.model.dynamics import Dynamics
from armplan.model.moving import MovingJoints
from armplan.model.robot import default_robot
from armplan.path.jointpath import JointPath
from armplan.timing import TimingLimits, check_trajectory
from armplan.timing import optimize
from armplan.timing.check import CHECK_TOL
from armplan.timing.optimize import optimize_path_timing

needs_fatrop = pytest.mark.skipif(not ca.has_nlpsol("fatrop"),
                                  reason="this CasADi build has no fatrop plugin")


@pytest.fixture(scope="module")
def case():
    robot = default_robot()
    chain = robot.chain("right")
    dyn = Dynamics.from_robot(robot)
    rng = np.random.default_rng(0)
    Q = rng.uniform(chain.lower, chain.upper, (6, chain.n))
    jp = JointPath(chain.name, tuple(chain.joint_names), np.arange(6.0), Q, bc_type="clamped")
    lim = replace(TimingLimits.from_chain(chain), jerk=np.full(chain.n, 50.0))
    return chain, dyn, jp, lim


def _holds(tr, dyn, chain, lim):
    rep = check_trajectory(tr, dyn, MovingJoints.of(dyn.robot, chain), lim)
    for k in ("velocity", "acceleration", "jerk", "effort"):
        assert rep.max(k) <= 1 + CHECK_TOL, (k, rep.max(k))


@needs_fatrop
def test_fatrop_and_ipopt_agree(case):
    chain, dyn, jp, lim = case
    fa = optimize_path_timing(jp, MovingJoints.of(dyn.robot, chain), dyn, lim, n_grid=60,
                              solvers=("fatrop",))
    ip = optimize_path_timing(jp, MovingJoints.of(dyn.robot, chain), dyn, lim, n_grid=60,
                              solvers=("ipopt",))
    assert fa.report.extras["solver"] == "fatrop" and ip.report.extras["solver"] == "ipopt"
    assert abs(fa.duration / ip.duration - 1) < 1e-3
    _holds(fa, dyn, chain, lim)
    _holds(ip, dyn, chain, lim)


def test_pathipm_and_ipopt_agree(case):
    """The banded interior-point solver and IPOPT on the same NLP: the same duration."""
    chain, dyn, jp, lim = case
    pi = optimize_path_timing(jp, MovingJoints.of(dyn.robot, chain), dyn, lim, n_grid=60,
                              solvers=("pathipm",))
    ip = optimize_path_timing(jp, MovingJoints.of(dyn.robot, chain), dyn, lim, n_grid=60,
                              solvers=("ipopt",))
    assert pi.report.extras["solver"] == "pathipm" and ip.report.extras["solver"] == "ipopt"
    assert abs(pi.duration / ip.duration - 1) < 1e-3
    _holds(pi, dyn, chain, lim)
    assert optimize.SOLVERS[0] == "pathipm" and "ipopt" in optimize.SOLVERS


def test_pathipm_equals_the_converged_ipopt(case):
    """The reference is IPOPT run to convergence (tol 1e-10): pathipm's duration within 0.1 %
    of it, and the positions of the 1 kHz samples keep the jerk limit by their own third
    differences (the rebuild's time law, not only the samples' qdd)."""
    chain, dyn, jp, lim = case
    pi = optimize_path_timing(jp, MovingJoints.of(dyn.robot, chain), dyn, lim, n_grid=60,
                              solvers=("pathipm",))
    ref = optimize_path_timing(jp, MovingJoints.of(dyn.robot, chain), dyn, lim, n_grid=60,
                               solvers=("ipopt-converged",))
    assert ref.report.extras["solver"] == "ipopt-converged"
    assert abs(pi.duration / ref.duration - 1) < 1e-3
    q = pi.q[:-1]  # the last step is shorter than 1 ms
    assert np.allclose(np.diff(pi.t[:-1]), 1e-3)
    jerk = np.diff(q, 3, axis=0) / 1e-3 ** 3
    assert np.max(np.abs(jerk) / lim.effective("jerk")) <= 1 + CHECK_TOL


@pytest.mark.slow
def test_pick_place_pathipm_equals_the_converged_ipopt():
    """pick_place, where IPOPT at its default tolerance ends 9 ms (0.22 %) longer: pathipm
    and IPOPT run to convergence give the same duration within 0.1 %, every limit held."""
    from pathlib import Path

    from armplan.collision.validate import collision_model
    from armplan.model.moving import MovingJoints
    from armplan.pipeline import run_path, timing_limits
    from armplan.problem.build import load_problem
    pr = load_problem(Path(__file__).resolve().parents[1] / "problems" / "pick_place.yaml")
    path = run_path(pr, collision_model(pr))
    dyn = Dynamics.from_robot(pr.robot, payload=pr.payload or None)
    chain = MovingJoints(pr.robot, path.chain).chain
    lim, _ = timing_limits(pr, path.joint_names)
    pi, ref = (optimize_path_timing(path, MovingJoints.of(dyn.robot, chain), dyn, lim,
                                    n_grid=pr.timing.grid_points,
                                    solvers=(s,)) for s in ("pathipm", "ipopt-converged"))
    assert abs(pi.duration / ref.duration - 1) < 1e-3, (pi.duration, ref.duration)
    _holds(pi, dyn, chain, lim)
    jerk = np.diff(pi.q[:-1], 3, axis=0) / 1e-3 ** 3
    assert np.max(np.abs(jerk) / lim.effective("jerk")) <= 1 + CHECK_TOL


def test_pathipm_failing_falls_back_to_ipopt(case, monkeypatch):
    """pathipm that does not converge: IPOPT (the fallback) takes over and says why."""
    chain, dyn, jp, lim = case
    real = optimize.SolverBackend.solve

    def failing(self, *args):
        w, stats, nxt = real(self, *args)
        if self.name == "pathipm":
            stats = {**stats, "success": False, "return_status": "made to fail"}
        return w, stats, nxt

    monkeypatch.setattr(optimize.SolverBackend, "solve", failing)
    tr = optimize_path_timing(jp, MovingJoints.of(dyn.robot, chain), dyn, lim, n_grid=60)
    assert tr.report.extras["solver"] == "ipopt"
    assert "made to fail" in tr.report.extras["solver_failures"]["pathipm"]
    _holds(tr, dyn, chain, lim)


def test_pathipm_leaves_a_far_infeasible_start_to_ipopt(case):
    """A path that starts moving: toppra's start is not slowed to the jerk limit and lies far
    outside it; pathipm says so at once and IPOPT solves the problem."""
    chain, dyn, jp, lim = case
    tr = optimize_path_timing(jp, MovingJoints.of(dyn.robot, chain), dyn, lim, n_grid=60,
                              sd_start=0.05)
    assert tr.report.extras["solver"] == "ipopt"
    assert "outside the limits" in tr.report.extras["solver_failures"]["pathipm"]
    _holds(tr, dyn, chain, lim)


def test_missing_solver_falls_back(case):
    chain, dyn, jp, lim = case
    tr = optimize_path_timing(jp, MovingJoints.of(dyn.robot, chain), dyn, lim, n_grid=60,
                              solvers=("no_such_solver",
                                                                         "ipopt"))
    assert tr.report.extras["solver"] == "ipopt"
    assert "no_such_solver" in tr.report.extras["solver_failures"]
    _holds(tr, dyn, chain, lim)
    # where the time went: the parts are measured and fit inside the whole
    inf = tr.report.as_dict()
    parts = [inf[k] for k in ("build_time", "warm_start_time", "nlp_time", "check_time")]
    assert all(p >= 0 for p in parts) and inf["nlp_time"] > 0 and inf["check_time"] > 0
    assert sum(parts) <= inf["solve_time"] * (1 + 1e-9)


@needs_fatrop
def test_failing_solver_falls_back(case, monkeypatch):
    """A first solver that does not converge: IPOPT takes over and says why."""
    chain, dyn, jp, lim = case
    real = optimize.SolverBackend.solve

    def failing(self, *args):
        w, stats, nxt = real(self, *args)
        if self.name == "fatrop":
            stats = {**stats, "success": False, "return_status": "made to fail"}
        return w, stats, nxt

    monkeypatch.setattr(optimize.SolverBackend, "solve", failing)
    tr = optimize_path_timing(jp, MovingJoints.of(dyn.robot, chain), dyn, lim, n_grid=60,
                              solvers=("fatrop", "ipopt"))
    assert tr.report.extras["solver"] == "ipopt"
    assert "made to fail" in tr.report.extras["solver_failures"]["fatrop"]
    _holds(tr, dyn, chain, lim)


def test_all_solvers_failing_is_infeasible(case, monkeypatch):
    chain, dyn, jp, lim = case
    real = optimize.SolverBackend.solve

    def failing(self, *args):
        w, stats, nxt = real(self, *args)
        return w, {**stats, "success": False, "return_status": "made to fail"}, nxt

    monkeypatch.setattr(optimize.SolverBackend, "solve", failing)
    with pytest.raises(InfeasibleError, match="made to fail"):
        optimize_path_timing(jp, MovingJoints.of(dyn.robot, chain), dyn, lim, n_grid=60,
                             solvers=("ipopt",))
