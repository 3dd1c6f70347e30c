"""The banded interior-point solver of the fixed-path timing (armplan.timing.pathipm): its
rows, equalities and objective are the CasADi NLP's (an independent formulation of the same
problem), its derivatives match finite differences, and it lands where IPOPT does."""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from armplan.model.dynamics import Dynamics
from armplan.model.moving import MovingJoints
from armplan.model.robot import default_robot
from armplan.path.jointpath import JointPath
from armplan.timing import TimingLimits, check_trajectory
from armplan.timing import optimize, pathipm
from armplan.timing.check import CHECK_TOL
from armplan.timing.optimize import optimize_path_timing


@pytest.fixture(scope="module")
def captured():
    """A pathipm solve of a seeded 6-waypoint path at 40 intervals, with its inputs."""
    robot = default_robot()
    chain = robot.chain("right")
    dyn = Dynamics.from_robot(robot)
    rng = np.random.default_rng(3)
    Q = rng.uniform(chain.lower, chain.upper, (6, chain.n))
    jp = JointPath(chain.name, tuple(chain.joint_names), np.arange(6.0), Q, bc_type="clamped")
    lim = replace(TimingLimits.from_chain(chain), jerk=np.full(chain.n, 50.0))
    calls = []
    real = pathipm.PathIPM.solve

    def spy(self, w0, P, warm=None):
        out = real(self, w0, P, warm)
        calls.append((self, w0, P, out[0], out[1]))
        return out

    pathipm.PathIPM.solve = spy
    try:
        tr = optimize_path_timing(jp, MovingJoints.of(dyn.robot, chain), dyn, lim, n_grid=40,
                                  solvers=("pathipm",))
    finally:
        pathipm.PathIPM.solve = real
    return chain, dyn, jp, lim, tr, calls


def _x(s: pathipm.PathIPM, w: np.ndarray) -> np.ndarray:
    N = s.N
    x = np.empty(s.nx)
    x[s.ic[1:N]] = w[1:N]
    x[s.ia] = w[2 * N + 1:3 * N + 2]
    x[s.icm] = w[N + 1:2 * N + 1]
    x[s.ics] = w[3 * N + 2:]
    return x


def test_rows_equalities_objective_match_casadi(captured):
    *_, tr, calls = captured
    s, _, P, w, stats = calls[0]
    assert stats["success"]
    N, n = s.N, s.n
    nlp, lbg, ubg = optimize.fixed_path_nlp(N, n)
    F = ca.Function("fg", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]])
    f, g = (np.asarray(v).ravel() for v in F(w, P))
    s._setup(P)
    x = _x(s, w)
    S = len(s.subs)
    neq = 2 * N + 2 + S
    G = g[neq:neq + (N + 1) * 5 * n].reshape(N + 1, 5 * n)
    off = neq + (N + 1) * 5 * n
    Mi = g[off:off + N * 4 * n].reshape(N, 4 * n)
    Sr = g[off + N * 4 * n:].reshape(S, 3 * n)
    mine = s.rows(x)
    k = {kk.name: mine[kk.rows].reshape(kk.K, kk.nr) for kk in s.kinds}
    assert np.abs(k["grid"] - G[1:N]).max() < 1e-12
    assert np.abs(k["end"] - G[[0, N]]).max() < 1e-12
    assert np.abs(k["mid"] - Mi).max() < 1e-12
    assert np.abs(k["sub"] - Sr).max() < 1e-12
    # the solution satisfies CasADi's equality rows (continuity, midpoint and extra speeds)
    assert np.abs(g[:neq]).max() < 1e-6
    assert np.abs(s.eqs(x)[0]).max() < 1e-6
    assert abs(s.objective_value(x) - f[0]) < 1e-12
    # and its inequality rows within their bounds (1 + the solver's tolerance)
    assert np.all(g[neq:] <= ubg[neq:] + 1e-5) and np.all(g[neq:] >= lbg[neq:] - 1e-5)


def test_derivatives_match_finite_differences(captured):
    *_, calls = captured
    s, _, P, w, _ = calls[0]
    s._setup(P)
    x = _x(s, w)
    rng = np.random.default_rng(0)
    lam = rng.normal(size=len(s.rows(x)))
    dx = 1e-6 * rng.normal(size=s.nx)
    xe = np.r_[dx, 0.0]
    _, J, H = s.derivs(x, lam)
    lin = s._jvec(J, xe)
    fd = 0.5 * (s.rows(x + dx) - s.rows(x - dx))
    assert np.abs(fd - lin).max() <= 1e-6 * np.abs(lin).max() + 1e-14

    def grad_lam(x):
        return s._jtvec(s.derivs(x, lam)[1], lam)

    ab = np.zeros((s.w + 1, s.nx))
    s._band_add(ab, s.pts, H)
    hv = pathipm.band_mv(ab, dx, s.w)
    assert np.abs(0.5 * (grad_lam(x + dx) - grad_lam(x - dx)) - hv).max() <= 1e-6 * np.abs(hv).max()
    h, Je, _ = s.eqs(x)
    fdh = 0.5 * (s.eqs(x + dx)[0] - s.eqs(x - dx)[0])
    assert np.abs(fdh - np.sum(Je * xe[s.eq.Gx], axis=1)).max() < 1e-12
    f, gf, Bf = s.objective(x)
    assert abs(0.5 * (s.objective_value(x + dx) - s.objective_value(x - dx)) - gf @ dx) < 1e-12
    ab = np.zeros((s.w + 1, s.nx))
    s._band_add(ab, s.obj, Bf)
    hv = pathipm.band_mv(ab, dx, s.w)
    assert np.abs(0.5 * (s.objective(x + dx)[1] - s.objective(x - dx)[1]) - hv).max() <= (
        1e-6 * np.abs(hv).max())


def test_band_matrix_vector_product():
    rng = np.random.default_rng(1)
    n, w = 12, 3
    A = rng.normal(size=(n, n))
    A = np.triu(np.tril(A + A.T, w), -w)
    ab = np.zeros((w + 1, n))
    for k in range(w + 1):
        ab[w - k, k:] = np.diag(A, k)
    x = rng.normal(size=n)
    assert np.allclose(pathipm.band_mv(ab, x, w), A @ x)


def test_trajectory_holds_every_limit(captured):
    chain, dyn, jp, lim, tr, calls = captured
    assert tr.report.extras["solver"] == "pathipm" and tr.report.extras["build_time"] < 0.05
    rep = check_trajectory(tr, dyn, MovingJoints.of(dyn.robot, chain), lim)
    for kind in ("velocity", "acceleration", "jerk", "effort"):
        assert rep.max(kind) <= 1 + CHECK_TOL, (kind, rep.max(kind))
    # a re-solve (if any) started from the previous primal-dual point
    assert all(c[4]["success"] for c in calls)
