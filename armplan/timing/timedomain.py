"""A second, independent formulation of the jerk-limited fixed-path timing: in time.

:func:`~armplan.timing.optimize.optimize_path_timing` discretizes the path parameter s and
makes the path acceleration piecewise linear in s. This module discretizes *time*: K equal
steps h = T / K, state (s, sd, sdd) at each node, path jerk ``u = s'''`` constant over each
step (so s(t) is an exact piecewise cubic, integrated in closed form), and minimizes T. The
joint quantities at a node are ``qd = q' sd``, ``qdd = q'' sd^2 + q' sdd``,
``jerk = q''' sd^3 + 3 q'' sd sdd + q' u`` and ``tau = RNEA(q, qd, qdd) + F(qd)``, with q(s)
and its derivatives the path's own cubic spline written as CasADi piecewise polynomials.

It is a reference, not a production method: it shares no discretization with the s-grid
formulation (only the path, the limits and the dynamics model), so where both land on the
same duration that duration is a property of the path, not of either grid. It is much
slower (IPOPT on 4K + 1 variables, every limit at the start, midpoint and end of each
step) and is used by ``armplan bench timing``. The result is sampled at 1 kHz and checked
like every other trajectory; what exceeds a limit between the constrained points is
reported, not hidden; ``info["optimal_duration"]`` is IPOPT's T before sampling.

Measured on the bench path (seed 0, jerk 50 rad/s^3, jerk-free optimum 5.7953 s):
K = 100 / 200 / 400 steps gave 1.0655x / 1.0592x / 1.0562x (IPOPT 14 / 25 / 57 s; at
1 kHz jerk within 0.1 %, acceleration up to 0.3 / 0.8 / 0.55 % over between the points,
so if anything these durations are optimistic), where the s-grid formulation gives
1.0614x / 1.0551x / 1.0538x at N = 100 / 400 / 1000 with every limit held: both converge
from above to about 1.054x. ``"expand": True`` (SX evaluation) was slower overall: 18 s
to build and 11.5 s IPOPT at K = 200.
"""

from __future__ import annotations

import math
import time

import casadi as ca
import numpy as np

from armplan.model.dynamics import Dynamics
from armplan.errors import InfeasibleError
from armplan.path.jointpath import JointPath
from armplan.model.robot import Chain
from armplan.timing.casadi_dynamics import rnea_function
from armplan.timing.check import CHECK_DT, RneaBatch, Samples, limit_report
from armplan.timing.limits import TimingLimits
from armplan.timing.trajectory import Trajectory, sample_steps

IPOPT_OPTIONS = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                 "ipopt.tol": 1e-7, "ipopt.acceptable_tol": 1e-5, "ipopt.max_iter": 1000,
                 "ipopt.mu_strategy": "adaptive", "ipopt.linear_solver": "mumps"}


END_STEPS = 3
"""Steps at each end that are also constrained at END_FRACTIONS: near a clamped end the path
parameter goes as t^3 and the jerk peaks inside the step (4.2 % over at 1 kHz with the
start, midpoint and end alone, for every K tried; 3.2 % with the quarter points added)."""
END_FRACTIONS = (0.125, 0.25, 0.375, 0.625, 0.75, 0.875)


def _spline_expr(path: JointPath, s):
    """q, q', q'', q''' (n each) of the path's cubic spline at the CasADi scalar ``s``
    (piecewise polynomials: the piece is chosen by ``pw_const`` on the breakpoints)."""
    sp = path.spline
    x, c = sp.x, sp.c  # c: (4, pieces, n), highest power first, in (s - x_i)
    brk = list(x[1:-1])
    ds = s - ca.pw_const(s, brk, list(x[:-1]))
    coef = [[ca.pw_const(s, brk, list(c[k, :, j])) for j in range(path.n)] for k in range(4)]
    c3, c2, c1, c0 = (ca.vertcat(*coef[k]) for k in range(4))
    q = ((c3 * ds + c2) * ds + c1) * ds + c0
    d1 = (3 * c3 * ds + 2 * c2) * ds + c1
    d2 = 6 * c3 * ds + 2 * c2
    d3 = 6 * c3
    return q, d1, d2, d3


def _build(path: JointPath, rnea: ca.Function, K: int):
    """NLP over w = (T, s (K+1), sd (K+1), sdd (K+1), u (K)); parameters: the limits
    v, a, j, tau (n each). The limit rows of one point are one SX function, mapped over the
    3K step starts, midpoints and ends (MX), so the build stays cheap."""
    n = path.n
    sk, vk, ak, uk, hk = (ca.SX.sym(k) for k in ("s", "sd", "sdd", "u", "h"))
    lv, la, lj, lt = (ca.SX.sym(k, n) for k in ("v", "a", "j", "t"))
    q, d1, d2, _ = _spline_expr(path, sk)
    qd = d1 * vk
    qdd = d2 * vk ** 2 + d1 * ak
    # q''' jumps at the spline knots, which the nodes do not sit on: each point takes the
    # q''' of the pieces half a step of s behind and ahead of it, so a knot crossed within
    # a step is seen by the points on both sides
    eps = vk * hk / 2
    jerk = [(_spline_expr(path, sk + e)[3] * vk ** 3 + 3 * d2 * vk * ak + d1 * uk) / lj
            for e in (-eps, eps)]
    rows = ca.vertcat(qd / lv, qdd / la, *jerk, rnea(q, qd, qdd) / lt)
    point = ca.Function("point", [sk, vk, ak, uk, hk, ca.vertcat(lv, la, lj, lt)], [rows])
    T = ca.MX.sym("T")
    s, sd, sdd = (ca.MX.sym(k, K + 1) for k in ("s", "sd", "sdd"))
    u = ca.MX.sym("u", K)
    lim = ca.MX.sym("lim", 4 * n)
    h = T / K
    s0, v0, a0 = s[:K], sd[:K], sdd[:K]
    # exact integration of the triple integrator over one step, and the step midpoints
    dyn_rows = ca.vertcat(s[1:] - (s0 + v0 * h + a0 * h ** 2 / 2 + u * h ** 3 / 6),
                          sd[1:] - (v0 + a0 * h + u * h ** 2 / 2),
                          sdd[1:] - (a0 + u * h))
    def inside(idx, f):
        # state at the fraction f of the steps idx
        hf = f * h
        i = list(idx)
        s_, v_, a_, u_ = s[i], sd[i], sdd[i], u[i]
        return (s_ + v_ * hf + a_ * hf ** 2 / 2 + u_ * hf ** 3 / 6,
                v_ + a_ * hf + u_ * hf ** 2 / 2, a_ + u_ * hf, u_)

    # points: each step's start, midpoint and end, all with the step's own jerk u (the
    # joint jerk jumps with u at the nodes, so each node is checked with both sides' u);
    # near the clamped ends (s ~ t^3) also at END_FRACTIONS of END_STEPS steps
    pts = [(s0, v0, a0, u), inside(range(K), 0.5), (s[1:], sd[1:], sdd[1:], u)]
    ends = sorted(set(range(min(END_STEPS, K))) | set(range(max(0, K - END_STEPS), K)))
    pts += [inside(ends, f) for f in END_FRACTIONS]
    npt = 3 * K + len(END_FRACTIONS) * len(ends)
    ps, pv, pa, pu = (ca.vertcat(*[p[k] for p in pts]) for k in range(4))
    lim_rows = point.map(npt)(ps.T, pv.T, pa.T, pu.T, ca.repmat(h, 1, npt),
                              ca.repmat(lim, 1, npt))
    g = ca.vertcat(dyn_rows, s[1:] - s0, ca.vec(lim_rows))
    m = 5 * n * npt
    lbg = np.concatenate([np.zeros(3 * K), np.zeros(K), np.full(m, -1.0)])
    ubg = np.concatenate([np.zeros(3 * K), np.full(K, np.inf), np.ones(m)])
    w = ca.vertcat(T, s, sd, sdd, u)
    nlp = {"x": w, "p": lim, "f": T, "g": g}
    return ca.nlpsol("time_domain", "ipopt", nlp, IPOPT_OPTIONS), lbg, ubg


def _warm(traj: Trajectory, K: int) -> np.ndarray:
    """(T, s, sd, sdd, u) at K equal steps from a trajectory that carries s."""
    T = traj.duration
    t = np.linspace(0.0, T, K + 1)
    s = np.interp(t, traj.t, traj.s)
    sd_f = np.gradient(traj.s, traj.t)
    sd = np.maximum(np.interp(t, traj.t, sd_f), 0.0)
    sdd = np.interp(t, traj.t, np.gradient(sd_f, traj.t))
    u = np.diff(sdd) / (T / K)
    return np.concatenate([[T], s, sd, sdd, u])


def time_domain_timing(path: JointPath, chain: Chain | None, dyn: Dynamics,
                       limits: TimingLimits, warm: Trajectory, *, n_steps: int = 400,
                       dt: float = CHECK_DT) -> Trajectory:
    """Minimum-time, jerk- and torque-limited timing of ``path`` from rest to rest, in time
    (see the module docstring), warm-started from ``warm`` (a trajectory of the same path
    that carries s, e.g. :func:`~armplan.timing.optimize.optimize_path_timing`'s).

    Returns a Trajectory (method "time-domain") sampled at ``dt``; ``info["limit_ratios"]``
    is its 1 kHz check (not enforced afterwards: this is a reference). Raises
    InfeasibleError if IPOPT does not converge.
    """
    t0 = time.perf_counter()
    K = n_steps
    rnea = rnea_function(dyn.robot, chain)
    solver, lbg, ubg = _build(path, rnea, K)
    t_build = time.perf_counter() - t0
    S0, S1 = float(path.s[0]), float(path.s[-1])
    lbw = np.concatenate([[1e-3], np.full(K + 1, S0), np.zeros(K + 1),
                          np.full(2 * K + 1, -np.inf)])
    ubw = np.concatenate([[np.inf], np.full(K + 1, S1), np.full(K + 1, np.inf),
                          np.full(2 * K + 1, np.inf)])
    for i, v in ((1, S0), (K + 1, S1), (K + 2, 0.0), (2 * K + 2, 0.0)):  # ends: at rest
        lbw[i] = ubw[i] = v
    P = np.concatenate([limits.effective(k) for k in ("velocity", "acceleration", "jerk",
                                                       "effort")])
    ts = time.perf_counter()
    sol = solver(x0=_warm(warm, K), p=P, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg)
    t_ipopt = time.perf_counter() - ts
    st = solver.stats()
    if not st["success"]:
        raise InfeasibleError(f"time-domain timing: IPOPT {st['return_status']}")
    w = np.asarray(sol["x"]).ravel()
    T = float(w[0])
    s, sd, sdd, u = (w[1:K + 2], w[K + 2:2 * K + 3], w[2 * K + 3:3 * K + 4], w[3 * K + 4:])
    traj = _sample(path, chain, dyn, T, s, sd, sdd, u, dt)
    report = limit_report(Samples(traj.t, traj.q, traj.qd, traj.qdd, traj.s), traj.tau,
                          limits, dt)
    info = {"n_steps": K, "solve_time": time.perf_counter() - t0, "build_time": t_build,
            "ipopt_time": t_ipopt, "ipopt_iterations": int(st["iter_count"]),
            "optimal_duration": T, "limit_ratios": report.as_dict()}
    return Trajectory(traj.chain, traj.joint_names, traj.t, traj.q, traj.qd, traj.qdd,
                      traj.tau, traj.s, "time-domain", info)


def _sample(path: JointPath, chain: Chain | None, dyn: Dynamics, T: float, s, sd, sdd, u,
            dt: float) -> Trajectory:
    """The piecewise-cubic s(t) sampled at dt (the last sample at T rounded up to a whole
    step, the profile held there), q and its derivatives from the path, tau by RNEA."""
    K = len(u)
    h = T / K
    steps = sample_steps(T, dt)
    t = np.arange(steps + 1) * dt
    k = np.clip((t // h).astype(int), 0, K - 1)
    tau_ = np.clip(t - k * h, 0.0, h)
    ss = np.clip(s[k] + sd[k] * tau_ + sdd[k] * tau_ ** 2 / 2 + u[k] * tau_ ** 3 / 6,
                 path.s[0], path.s[-1])
    v = np.maximum(sd[k] + sdd[k] * tau_ + u[k] * tau_ ** 2 / 2, 0.0)
    a = sdd[k] + u[k] * tau_
    d1, d2 = path(ss, 1), path(ss, 2)
    q, qd, qdd = path(ss), d1 * v[:, None], d2 * (v ** 2)[:, None] + d1 * a[:, None]
    tau = RneaBatch(dyn, chain).tau(q, qd, qdd)
    return Trajectory(path.chain, tuple(path.joint_names), t, q, qd, qdd, tau, ss,
                      "time-domain", {})


__all__ = ["time_domain_timing"]
