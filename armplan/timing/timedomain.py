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
reported, not hidden; ``report.extras["optimal_duration"]`` is IPOPT's T before sampling.

Measured on the bench path (seed 0, jerk 50 rad/s^3, jerk-free optimum 5.7953 s):
K = 100 / 200 / 400 steps gave 1.0655x / 1.0592x / 1.0562x (IPOPT 14 / 25 / 57 s; at
1 kHz jerk within 0.1 %, acceleration up to 0.3 / 0.8 / 0.55 % over between the points,
so if anything these durations are optimistic), where the s-grid formulation gives
1.0614x / 1.0551x / 1.0538x at N = 100 / 400 / 1000 with every limit held: both converge
from above to about 1.054x. ``"expand": True`` (SX evaluation) was slower overall: 18 s
to build and 11.5 s IPOPT at K = 200.

Two things make it converge on paths with many knots (the blended Cartesian bench path,
67 knots, K = 100, ended at Maximum_Iterations_Exceeded after 1000 iterations): the q'''
term of the jerk rows is bounded by continuous envelopes of q''' (:func:`d3_envelope`)
instead of q''' itself, whose jumps at the knots made the rows jump as the points moved;
and IPOPT starts from a feasible point (:func:`_warm` integrates exactly,
:func:`_feasible_start` slows it down until every row holds). Measured at load 9-12 on 2
cores, blended path K = 100: 29 iterations, 26 s CPU, T = 3.0113 s (jerk 1.4 % over at
1 kHz between the points); the jumps with the feasible start alone: not converged after
127 s CPU. The envelopes cost some duration: default path K = 200, 6.1711 s against
6.1380 s before (+0.5 %).
"""

from __future__ import annotations

import math
import time

import casadi as ca
import numpy as np

from armplan.model.dynamics import Dynamics
from armplan.model.moving import MovingJoints
from armplan.errors import InfeasibleError
from armplan.path.jointpath import JointPath
from armplan.model.robot import Chain
from armplan.timing.casadi_dynamics import rnea_function
from armplan.timing.check import CHECK_DT, RneaBatch, Samples, limit_report
from armplan.timing.limits import TimingLimits
from armplan.timing.trajectory import TimingReport, Trajectory, sample_steps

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


D3_RAMP = 0.25
"""Half-width of the ramps of the q''' envelopes at each interior knot, as a share of the
shorter of the two pieces that meet there (:func:`d3_envelope`)."""


def d3_envelope(path: JointPath, ramp: float | None = None):
    """(lo, hi): continuous piecewise-linear functions of s (CasADi, n each) with
    lo <= q'''(s) <= hi on the whole path. q''' of a cubic piece is constant; the envelopes
    equal it except within ``ramp`` (default D3_RAMP) times the shorter neighbouring piece
    on either side of each interior knot, where they ramp to the max / min of the two
    pieces' q''' at the knot (each ramp lies on or beyond the piece it covers). ramp 0:
    q''' itself (piecewise constant, both)."""
    ramp = D3_RAMP if ramp is None else ramp
    sp = path.spline
    x = np.asarray(sp.x, dtype=float)
    d3 = 6.0 * sp.c[0]  # (pieces, n)
    if ramp <= 0:
        def pc(s_):
            return ca.vertcat(*[ca.pw_const(s_, list(x[1:-1]), [float(v) for v in d3[:, j]])
                                for j in range(path.n)])
        return pc, pc
    L = np.diff(x)
    w = ramp * np.minimum(L[:-1], L[1:])  # at the interior knots
    xs, hi, lo = [x[0]], [d3[0]], [d3[0]]
    for i in range(1, len(x) - 1):
        xs += [x[i] - w[i - 1], x[i], x[i] + w[i - 1]]
        hi += [d3[i - 1], np.maximum(d3[i - 1], d3[i]), d3[i]]
        lo += [d3[i - 1], np.minimum(d3[i - 1], d3[i]), d3[i]]
    xs.append(x[-1])
    hi.append(d3[-1])
    lo.append(d3[-1])
    xs = [float(v) for v in xs]

    def env(vals):
        cols = [[float(v[j]) for v in vals] for j in range(path.n)]
        return lambda s_: ca.vertcat(*[ca.pw_lin(s_, xs, c) for c in cols])
    return env(lo), env(hi)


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
    # q''' jumps at the spline knots, which the nodes do not sit on: each point bounds the
    # q''' term by the continuous envelopes of q''' (d3_envelope) half a step of s behind
    # and ahead of it, so a knot crossed within a step is seen by the points on both sides.
    # (q''' itself, piecewise constant, made these rows jump wherever a point crossed a knot:
    # on the blended bench path, 67 knots, IPOPT backtracked, restored and ended at
    # Maximum_Iterations_Exceeded after 1000 iterations.)
    eps = vk * hk / 2
    lo, hi = d3_envelope(path)
    S0, S1 = float(path.s[0]), float(path.s[-1])
    rest = 3 * d2 * vk * ak + d1 * uk
    jerk = []
    for e in (-eps, eps):
        se = ca.fmin(ca.fmax(sk + e, S0), S1)
        jerk += [(hi(se) * vk ** 3 + rest) / lj, (lo(se) * vk ** 3 + rest) / lj]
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
    # per point: v, a, then the jerk rows (upper envelope <= 1, lower >= -1) behind and
    # ahead, then tau (n rows each)
    one, inf = np.ones(n), np.full(n, np.inf)
    lo_pt = np.concatenate([-one, -one, -inf, -one, -inf, -one, -one])
    hi_pt = np.concatenate([one, one, one, inf, one, inf, one])
    lbg = np.concatenate([np.zeros(3 * K), np.zeros(K), np.tile(lo_pt, npt)])
    ubg = np.concatenate([np.zeros(3 * K), np.full(K, np.inf), np.tile(hi_pt, npt)])
    w = ca.vertcat(T, s, sd, sdd, u)
    nlp = {"x": w, "p": lim, "f": T, "g": g}
    return ca.nlpsol("time_domain", "ipopt", nlp, IPOPT_OPTIONS), lbg, ubg


def _warm(path: JointPath, traj: Trajectory, K: int) -> np.ndarray:
    """(T, s, sd, sdd, u) at K equal steps of T = ``traj.duration``, consistent with the
    NLP's exact integration: the triple integrator from rest at s0 whose nodes are nearest
    (least squares, each of s, sd, sdd scaled by its peak, plus a small weight on u) to
    ``traj``'s own s(t), sd(t), sdd(t) at the nodes, subject to ending at rest at s1. Node
    values interpolated from the samples alone do not integrate to one another (the first
    IPOPT iterate then violated the dynamics and limit rows by up to 1.8 and IPOPT wandered
    off to 2x the duration on the blended bench path: Maximum_Iterations_Exceeded)."""
    T = traj.duration
    h = T / K
    t = np.linspace(0.0, T, K + 1)
    s_ref = np.interp(t, traj.t, traj.s)
    # sd and sdd of the samples from their own qd and qdd (qd = q' sd, qdd = q'' sd^2 +
    # q' sdd, least squares over the joints): differences of s(t) twice are noise at the
    # ends, where the last sample is held
    d1, d2 = path(traj.s, 1), path(traj.s, 2)
    nn = np.einsum("ij,ij->i", d1, d1)
    ok = nn > 1e-12 * max(float(nn.max()), 1e-300)
    sd_f = np.gradient(traj.s, traj.t)
    sd_f[ok] = np.einsum("ij,ij->i", d1, traj.qd)[ok] / nn[ok]
    sdd_f = np.gradient(sd_f, traj.t)
    acc = traj.qdd - d2 * (sd_f ** 2)[:, None]
    sdd_f[ok] = np.einsum("ij,ij->i", d1, acc)[ok] / nn[ok]
    sd_ref = np.maximum(np.interp(t, traj.t, sd_f), 0.0)
    sdd_ref = np.interp(t, traj.t, sdd_f)
    # states x_k = (s, sd, sdd) as affine maps of z = (sdd_0, u_0..u_{K-1})
    A = np.array([[1.0, h, h * h / 2], [0.0, 1.0, h], [0.0, 0.0, 1.0]])
    B = np.array([h ** 3 / 6, h * h / 2, h])
    n = K + 1
    M = np.zeros((K + 1, 3, n))  # d x_k / d z
    c = np.zeros((K + 1, 3))  # x_k at z = 0
    c[0] = (traj.s[0], 0.0, 0.0)
    M[0, 2, 0] = 1.0
    for k in range(K):
        M[k + 1] = A @ M[k]
        M[k + 1, :, k + 1] += B
        c[k + 1] = A @ c[k]
    scale = [max(float(np.ptp(s_ref)), 1e-9), max(float(np.abs(sd_ref).max()), 1e-9),
             max(float(np.abs(sdd_ref).max()), 1e-9)]
    rows, rhs = [], []
    for j, ref in enumerate((s_ref, sd_ref, sdd_ref)):
        rows.append(M[:, j, :] / scale[j])
        rhs.append((ref - c[:, j]) / scale[j])
    # the path jerk of each step: the change of the reference sdd over it
    u_ref = np.diff(sdd_ref) / h
    u_scale = max(float(np.abs(u_ref).max()), 1e-9)
    rows.append(np.eye(n)[1:] / u_scale)
    rhs.append(u_ref / u_scale)
    Aq, bq = np.vstack(rows), np.concatenate(rhs)
    E = np.vstack([M[K, 0], M[K, 1]])  # end at rest at s1
    e = np.array([traj.s[-1] - c[K, 0], -c[K, 1]])
    kkt = np.block([[Aq.T @ Aq, E.T], [E, np.zeros((2, 2))]])
    z = np.linalg.solve(kkt, np.concatenate([Aq.T @ bq, e]))[:n]
    x = c + np.einsum("kjn,n->kj", M, z)
    return np.concatenate([[T], x[:, 0], x[:, 1], x[:, 2], z[1:]])


def _feasible_start(w0: np.ndarray, K: int, solver, P: np.ndarray, lbg: np.ndarray,
                    ubg: np.ndarray, rounds: int = 30) -> tuple[np.ndarray, float]:
    """The start ``w0`` slowed down uniformly in time (T -> lam T, sd / lam, sdd / lam^2,
    u / lam^3: the same path profile, exactly integrated again) until it meets every limit
    row, so IPOPT starts feasible. K equal time steps cannot follow the s-grid warm start's
    profile exactly: on the blended bench path at K = 100 its nodes exceeded the jerk rows
    2.2x. Returns (start, lam)."""
    g = solver.get_function("nlp_g")
    T, rest = w0[0], w0[1:]
    s, sd, sdd, u = rest[:K + 1], rest[K + 1:2 * K + 2], rest[2 * K + 2:3 * K + 3], rest[3 * K + 3:]
    lam = 1.0
    for _ in range(rounds):
        w = np.concatenate([[lam * T], s, sd / lam, sdd / lam ** 2, u / lam ** 3])
        gv = np.asarray(g(w, P)).ravel()
        lim = slice(4 * K, None)
        over = np.max(np.maximum(gv[lim] / np.where(np.isfinite(ubg[lim]), ubg[lim], np.inf),
                                 gv[lim] / np.where(np.isfinite(lbg[lim]), lbg[lim], np.inf)))
        if not over > 1.0:
            return w, lam
        lam *= 1.01 * float(over) ** (1.0 / 3.0)
    return w, lam


def time_domain_timing(path: JointPath, moving: MovingJoints, dyn: Dynamics,
                       limits: TimingLimits, warm: Trajectory, *, n_steps: int = 400,
                       dt: float = CHECK_DT) -> Trajectory:
    """Minimum-time, jerk- and torque-limited timing of ``path`` from rest to rest, in time
    (see the module docstring), warm-started from ``warm`` (a trajectory of the same path
    that carries s, e.g. :func:`~armplan.timing.optimize.optimize_path_timing`'s).

    Returns a Trajectory (method "time-domain") sampled at ``dt``; ``report.limit_ratios``
    is its 1 kHz check (not enforced afterwards: this is a reference). Raises
    InfeasibleError if IPOPT does not converge.
    """
    chain = moving.chain  # the solver's own: the one chain, or None for every robot joint
    t0 = time.perf_counter()
    K = n_steps
    rnea = rnea_function(moving)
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
    w0, slow = _feasible_start(_warm(path, warm, K), K, solver, P, lbg, ubg)
    ts = time.perf_counter()
    sol = solver(x0=w0, p=P, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg)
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
            "optimal_duration": T, "limit_ratios": report,
            "warm_slowdown": slow}
    return Trajectory(traj.chain, traj.joint_names, traj.t, traj.q, traj.qd, traj.qdd,
                      traj.tau, traj.s, "time-domain", TimingReport.of(**info))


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
    tau = RneaBatch(dyn, MovingJoints.of(dyn.robot, chain)).tau(q, qd, qdd)
    return Trajectory(path.chain, tuple(path.joint_names), t, q, qd, qdd, tau, ss,
                      "time-domain", TimingReport())


__all__ = ["time_domain_timing"]
