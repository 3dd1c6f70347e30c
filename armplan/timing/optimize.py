"""CasADi/IPOPT optimization of trajectories with jerk and torque limits.

Fixed path (:func:`optimize_path_timing`): the joint path q(s) is kept, so the hand follows
the commanded Cartesian path exactly; only the path velocity profile is optimized. On the
grid s_i the variables are sd_i = c_i >= 0 and the path acceleration a_i = sdd (linear in s
between grid points), so ``b = sd^2`` is piecewise quadratic and C1:
``b_{i+1} = b_i + (a_i + a_{i+1}) d_i``. At every grid point and interval midpoint:

* velocity ``|q' c| <= v``; acceleration ``|q'' b + q' a| <= a_max``;
* jerk ``|c (q''' b + 3 q'' a + q' a')| <= j`` with ``a' = (a_{i+1} - a_i) / d_i``
  (the time derivative of ``qdd = q'' b + q' a``), on both sides of each grid point;
* torque ``|M q' a + (M q'' + C q') b + G + F(q' c)| <= tau`` with the model's friction
  written exactly (smooth in c); M q', M q'' + C q' and G come from Pinocchio.

The objective is ``sum 2 d_i / (c_i + c_{i+1})``. IPOPT is built once per (grid size,
dof) and reused; the path data are parameters. It is warm-started from toppra on the same
grid. The result is rebuilt exactly (b quadratic per interval) and checked at 1 kHz.

Free-path trajectory optimization is not implemented yet.
"""

from __future__ import annotations

import logging
import math
import time
from functools import lru_cache

import casadi as ca
import numpy as np

from armplan.dynamics import Dynamics
from armplan.errors import InfeasibleError, InputError
from armplan.jointpath import JointPath
from armplan.robot import Chain, Robot, dh_transform
from armplan.timing.check import CHECK_DT, RneaBatch, _times, limit_report, sample_profile
from armplan.timing.limits import KINDS, TimingLimits
from armplan.timing.toppra_ import make_grid, path_data, solve_profile
from armplan.trajectory import Trajectory

log = logging.getLogger(__name__)

IPOPT_OPTIONS = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                 "ipopt.tol": 1e-7, "ipopt.acceptable_tol": 1e-5, "ipopt.max_iter": 300,
                 "ipopt.mu_strategy": "adaptive", "ipopt.linear_solver": "mumps"}


# --------------------------------------------------------------------------- fixed path

@lru_cache(maxsize=16)
def _fixed_path_solver(N: int, n: int):
    """IPOPT solver of the fixed-path problem for N intervals and n joints (built once).

    Parameters P (column): d (N), then per point kind (2N+1 points, grid and midpoints):
    dq, ddq, dddq, ta, tb, tc (each (2N+1) x n, column-major by joint), then limits v, a, j,
    tau (n each), friction fv, fc, eps (n each), sd_start, sd_end.
    """
    M = 2 * N + 1
    c = ca.SX.sym("c", N + 1)
    cm = ca.SX.sym("cm", N)
    a = ca.SX.sym("a", N + 1)
    d = ca.SX.sym("d", N)
    mats = {k: ca.SX.sym(k, M, n) for k in ("dq", "ddq", "dddq", "dddqL", "ta", "tb", "tc")}
    v, am, jm, tm, fv, fc, eps = (ca.SX.sym(k, n) for k in
                                  ("v", "am", "jm", "tm", "fv", "fc", "eps"))
    sd0, sd1 = ca.SX.sym("sd0"), ca.SX.sym("sd1")
    P = ca.vertcat(d, *[ca.vec(mats[k]) for k in ("dq", "ddq", "dddq", "dddqL", "ta", "tb",
                                                   "tc")],
                   v, am, jm, tm, fv, fc, eps, sd0, sd1)
    b = c ** 2
    g, lbg, ubg = [], [], []

    def add(expr, lo, hi):
        g.append(expr)
        lbg.append(lo)
        ubg.append(hi)

    # continuity of b and the midpoint values
    for i in range(N):
        add(b[i + 1] - b[i] - (a[i] + a[i + 1]) * d[i], 0.0, 0.0)
        bmid = b[i] + a[i] * d[i] + (a[i + 1] - a[i]) * d[i] / 4.0
        add(cm[i] ** 2 - bmid, 0.0, 0.0)
    add(c[0] - sd0, 0.0, 0.0)
    add(c[N] - sd1, 0.0, 0.0)
    inf = ca.inf

    def point(k, ck, bk, ak, slopes):
        # slopes: [(a', "dddqL" or "dddq")]: the third path derivative is one-sided at knots
        dq, ddq = mats["dq"][k, :].T, mats["ddq"][k, :].T
        qd = dq * ck
        add(qd / v, -1.0, 1.0)
        add((ddq * bk + dq * ak) / am, -1.0, 1.0)
        fr = fv * qd + fc * ca.tanh(qd / eps)
        add((mats["ta"][k, :].T * ak + mats["tb"][k, :].T * bk + mats["tc"][k, :].T + fr) / tm,
            -1.0, 1.0)
        for sl, side in slopes:
            dddq = mats[side][k, :].T
            add(ck * (dddq * bk + 3 * ddq * ak + dq * sl) / jm, -1.0, 1.0)

    slope = [(a[i + 1] - a[i]) / d[i] for i in range(N)]
    for i in range(N + 1):
        sl = ([(slope[i - 1], "dddqL")] if i > 0 else []) + \
            ([(slope[i], "dddq")] if i < N else [])
        point(2 * i, c[i], b[i], a[i], sl)
        if i < N:
            bmid = b[i] + a[i] * d[i] + (a[i + 1] - a[i]) * d[i] / 4.0
            point(2 * i + 1, cm[i], bmid, 0.5 * (a[i] + a[i + 1]), [(slope[i], "dddq")])
    J = ca.sum1(2 * d / (c[:-1] + c[1:] + 1e-9))
    w = ca.vertcat(c, cm, a)
    G = ca.vertcat(*g)
    lbg = np.concatenate([np.full(e.shape[0], lo) for e, lo in zip(g, lbg)])
    ubg = np.concatenate([np.full(e.shape[0], hi) for e, hi in zip(g, ubg)])
    solver = ca.nlpsol("fixed_path", "ipopt", {"x": w, "p": P, "f": J, "g": G}, IPOPT_OPTIONS)
    return solver, lbg, ubg


def _b_exact(s_grid: np.ndarray, c: np.ndarray, a: np.ndarray):
    """Closure s (M,) -> (sd, sdd) of the piecewise-quadratic b profile."""
    b = c ** 2

    def f(s: np.ndarray):
        i = np.clip(np.searchsorted(s_grid, s, side="right") - 1, 0, len(s_grid) - 2)
        d = s_grid[i + 1] - s_grid[i]
        sg = s - s_grid[i]
        ai, a1 = a[i], a[i + 1]
        bb = b[i] + 2 * ai * sg + (a1 - ai) * sg ** 2 / d
        return np.sqrt(np.maximum(bb, 0.0)), ai + (a1 - ai) * sg / d

    return f


def optimize_path_timing(path: JointPath, chain: Chain | None, dyn: Dynamics,
                         limits: TimingLimits | None = None, *, n_grid: int = 100,
                         grid_kind: str = "ends", sd_start: float = 0.0, sd_end: float = 0.0,
                         dt: float = 1e-3, max_refits: int = 3, sub: int = 16) -> Trajectory:
    """Jerk- and torque-limited, path-preserving timing of ``path`` (CasADi + IPOPT).

    Same path and grid conventions as :func:`~armplan.timing.toppra_parametrize` (which
    provides the warm start and the jerk-free optimum reported as ``info["toppra_duration"]``).
    If the 1 kHz check finds a limit exceeded by more than 1e-3 between grid points, that
    limit is shrunk by the excess and the problem re-solved (``info["scaling"]``).
    Returns a Trajectory (method "casadi-path"); raises InfeasibleError.
    """
    t0 = time.perf_counter()
    limits = limits or TimingLimits.of(chain, dyn.robot)
    grid = make_grid(path, n_grid, grid_kind)
    rb = RneaBatch(dyn, chain)
    pd = path_data(path, grid, dyn, chain, mids=True)
    warm = solve_profile(pd, limits, rb, friction="tangent", sd_start=sd_start, sd_end=sd_end,
                         names=limits.joint_names)
    t_warm = time.perf_counter() - t0
    N, n = n_grid, path.n
    solver, lbg, ubg = _fixed_path_solver(N, n)
    d = np.diff(grid)
    dddq = path(pd.s, 3)  # right-sided at the knots (scipy evaluates the next piece)
    span = float(grid[-1] - grid[0])
    dddqL = path(np.maximum(pd.s - 1e-9 * span, grid[0]), 3)  # left-sided
    x = warm.x
    u = np.diff(x) / (2 * d)
    a0 = np.concatenate([[u[0]], 0.5 * (u[:-1] + u[1:]), [u[-1]]])
    c0 = np.sqrt(np.maximum(x, 0))
    cm0 = np.sqrt(np.maximum(0.5 * (x[:-1] + x[1:]), 0))
    w0 = np.concatenate([c0, cm0, a0])
    lbw = np.concatenate([np.zeros(2 * N + 1), np.full(N + 1, -np.inf)])
    ubw = np.full(3 * N + 2, np.inf)
    lim = limits
    for attempt in range(max_refits + 1):
        P = np.concatenate([d] + [m.T.ravel() for m in (pd.dq, pd.ddq, dddq, dddqL, pd.ta,
                                                           pd.tb, pd.tc)]
                           + [lim.v, lim.a, lim.j, lim.tau, rb.fv, rb.fc, rb.eps,
                              [sd_start, sd_end]])
        ts = time.perf_counter()
        sol = solver(x0=w0, p=P, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg)
        t_ipopt = time.perf_counter() - ts
        stats = solver.stats()
        if not stats["success"]:
            raise InfeasibleError(f"the jerk- and torque-limited timing found no solution "
                                  f"({stats['return_status']}); the jerk limit may be too low "
                                  "for the path's boundary velocities")
        w = np.asarray(sol["x"]).ravel()
        c, a = np.maximum(w[:N + 1], 0.0), w[2 * N + 1:]
        exact = _b_exact(grid, c, a)
        # dense knots for the time of each s
        sub_s = np.concatenate([np.linspace(grid[i], grid[i + 1], sub, endpoint=False)
                                for i in range(N)] + [grid[-1:]])
        sdk, _ = exact(sub_s)
        sdk[-1] = c[-1]
        bk = sdk ** 2
        from armplan.timing.toppra_ import _output
        traj, report, lam = _output(path, sub_s, bk, exact, chain, dyn, limits, rb, dt,
                                    "casadi-path")
        log.info("casadi path attempt %d: T=%.4f ratios %s worst %s", attempt, traj.duration,
                 {k: round(report.max(k), 5) for k in KINDS}, report.worst)
        if report.ok(KINDS):
            break
        shrink = {k: (1 - 2e-4) / report.max(k) for k in KINDS if report.max(k) > 1 + 1e-3}
        lim = lim.scaled(**shrink)
        w0 = w
    else:
        raise InfeasibleError(f"casadi path timing: limits exceeded after {max_refits} "
                              f"re-solves: {report.as_dict()['max']}")
    info = {"grid_size": N, "grid_kind": grid_kind, "solve_time": time.perf_counter() - t0,
            "ipopt_time": t_ipopt, "ipopt_iterations": int(stats["iter_count"]),
            "warm_start_time": t_warm, "toppra_duration": warm.duration,
            "duration_ratio_to_toppra": traj.duration / warm.duration,
            "scaling": lim.scales(), "refits": attempt, "time_scale": lam,
            "limit_ratios": report.as_dict()}
    return Trajectory(traj.chain, traj.joint_names, traj.t, traj.q, traj.qd, traj.qdd,
                      traj.tau, traj.s, "casadi-path", info)
