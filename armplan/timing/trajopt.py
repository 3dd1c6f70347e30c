"""Free-path trajectory optimization with CasADi/IPOPT: the joint path is not fixed.

Point-to-point from rest to rest, between two configurations or (at either end) a hand pose,
minimum time (``objective="time"``) or minimum effort at a given duration (``"effort"``),
under position, velocity, acceleration, jerk and torque limits.

Transcription: direct multiple shooting on N equal intervals of length h (a variable for
minimum time, fixed for minimum effort). The state at each node is (q, qd, qdd), the control
is a constant jerk per interval and the integration is exact (q is a cubic per interval), so:

* jerk holds exactly (``|j_k| <= j``, a bound on the controls);
* acceleration is linear per interval, so it holds exactly from the node constraints;
* velocity and position are quadratic/cubic per interval and torque is nonlinear: they are
  constrained at every node and interval midpoint, and the result is resampled and checked at
  1 kHz (:mod:`armplan.timing.check`); where a limit is exceeded between those points the
  limit is tightened locally (only at the points around the excess, never loosened) and the
  problem re-solved, warm-started from the previous solution.

Torque is ``tau = M qdd + V + G + F`` from :mod:`armplan.timing.casadi_dynamics` (a CasADi
RNEA of the same model Pinocchio uses, friction included). The IPOPT solver is built once per
(robot, chain, N, objective, end kinds) and cached; the problem data are parameters.

The reference is the fixed-path result on the straight joint path q0 -> q1 (the
jerk-limited :func:`~armplan.timing.optimize_path_timing` by default, or toppra without
jerk), which also warm-starts the solve; ``report.extras["gain"]`` reports the gain over it: the
duration ratio for minimum time, the effort ratio at equal duration for minimum effort.
Effort is ``E = integral of sum_j (tau_j / tau_max_j)^2 dt`` (s).

Clearance (``clearance=``, a :class:`~armplan.collision.smooth.SmoothClearance`): the checked
pairs whose coal clearance along the warm start (or a solution) comes within ``activation`` m
get the smooth rows of :mod:`armplan.collision.smooth` at every node and midpoint, each kept
above the pair's margin plus :data:`CLEAR_BUFFER`. The rows are lower bounds of coal's
clearance, so a node that keeps them keeps the margin in coal's terms; between the nodes the
solution is resampled at 1 kHz and checked with coal: a pair that came near is added (the NLP
rebuilt), and where a pair dips below its margin the rows at that interval's two nodes are
raised by 1.5x the dip (never lowered) and the problem re-solved, as for the limits. Rows at
the nodes only (not the midpoints, where velocity and torque are also constrained): on
``around_post`` the midpoints took the move's CPU time from 6.35 to 7.57 s for a 1 kHz
minimum of 10.98 instead of 10.92 mm (margin 10 mm, no re-solve either way). With a clearance the
reference and the warm start are the collision-free ``reference_path`` (the path stage's move)
instead of the straight joint path.
"""

from __future__ import annotations

import logging
import math
import time
import weakref
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from armplan.model.dynamics import Dynamics
from armplan.model.moving import MovingJoints
from armplan.errors import InfeasibleError, InputError
from armplan.path.jointpath import JointPath
from armplan.model.kinematics import fk, fk_casadi
from armplan.model.robot import Chain, Robot
from armplan.timing.casadi_dynamics import rnea_function
from armplan.timing.check import CHECK_TOL, RneaBatch, Samples, limit_report
from armplan.timing.limits import KINDS, TimingLimits
from armplan.timing.trajectory import TimingReport, Trajectory, sample_steps

log = logging.getLogger(__name__)

OBJECTIVES = ("time", "effort")
IPOPT_OPTIONS = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                 "ipopt.tol": 1e-7, "ipopt.acceptable_tol": 1e-5, "ipopt.max_iter": 500,
                 "ipopt.mu_strategy": "adaptive", "ipopt.linear_solver": "mumps",
                 "ipopt.warm_start_init_point": "yes"}
JERK_REG = 1e-2
"""Weight of the jerk regularization ``h sum (j / j_max)^2 / n`` (s): keeps the controls
from chattering where the objective is flat. Measured on the bench's free-path rows (jerk
50 rad/s^3, half torque, N = 30): 1e-4 / 1e-3 / 1e-2 / 3e-2 gave the same minimum time
(0.9924x the fixed path) and effort ratios 0.4042 / 0.4043 / 0.4053 / 0.4082 in 9.9 / 8.4 /
3.2 / 2.6 s (207 / 173 / 64 / 49 IPOPT iterations)."""
SHRINK_MARGIN = 2e-4
"""A tightened limit is set this much (relative) below the value that was exceeded."""
ACTIVATION_M = 0.05
"""Pairs whose coal clearance along the warm start (or a solution) comes within this (m) get
clearance rows; the others are only checked at 1 kHz (and added if they come near)."""
CLEAR_BUFFER = 1e-3
"""The rows keep the margin plus this (m) at the nodes, room for the dip of the clearance
between them (a dip below the margin at 1 kHz raises the rows there further)."""
RAISE_MARGIN = 2e-4
"""A raised clearance row is set this much (m) above 1.5x the dip that was found."""


@dataclass(frozen=True, eq=False)
class _ClearRows:
    """The clearance rows of the active pairs: fn(q (n,)) -> g (R,) m; owner (R,) pair index."""

    fn: ca.Function
    owner: np.ndarray


# --------------------------------------------------------------------------- solver

@dataclass(frozen=True, eq=False)
class _Solver:
    fn: ca.Function
    lbg: np.ndarray
    ubg: np.ndarray
    n: int
    N: int
    nw: int


def _end_expr(chain: Chain, q, kind: str, target):
    """Constraints putting the end configuration q at the target: (equalities, trace or
    None). "q": (n,) joint values; "pose": position (3) and the vee of the skew part of
    R_target^T R(q) (3), with its trace to be kept >= 1 (rotation error below 90 deg)."""
    if kind == "q":
        return q - target, None
    T = fk_casadi(chain, q)
    Rt = ca.reshape(target[3:], 3, 3)  # column-major
    E = ca.mtimes(Rt.T, T[:3, :3])
    # the skew part also vanishes at a half turn: the trace (1 + 2 cos angle) must stay >= 1
    return (ca.vertcat(T[:3, 3] - target[:3],
                       0.5 * ca.vertcat(E[2, 1] - E[1, 2], E[0, 2] - E[2, 0],
                                        E[1, 0] - E[0, 1])),
            ca.trace(E))


@lru_cache(maxsize=16)
def _build(robot: Robot, chain: Chain, N: int, objective: str, start: str, end: str,
           clear: _ClearRows | None = None) -> _Solver:
    """The multiple-shooting NLP for one (robot, chain, N, objective, end kinds, clearance
    rows), built once.

    w = [h, X_0..X_N (3n each: q, qd, qdd), J_0..J_{N-1} (n each)].
    p = [q0 or start pose (n or 12), q1 or end pose (n or 12), v, a, tau (n each),
         fvel, ftau (M x n each, M = 2N+1 points, column-major by joint: local factors),
         qlo, qhi (n each, the position bounds already tightened), jm (n: the jerk limits,
         which only scale the regularization; the bounds on J are in lbx/ubx),
         creq (R x (N+1), column-major: the clearance each row keeps at each node, m)].
    """
    n = chain.n
    M = 2 * N + 1
    h = ca.SX.sym("h")
    X = ca.SX.sym("X", 3 * n, N + 1)
    J = ca.SX.sym("J", n, N)
    ns, ne = (n if k == "q" else 12 for k in (start, end))
    p0, p1 = ca.SX.sym("p0", ns), ca.SX.sym("p1", ne)
    v, a, tm = (ca.SX.sym(k, n) for k in ("v", "a", "tm"))
    fvel, ftau = ca.SX.sym("fvel", M, n), ca.SX.sym("ftau", M, n)
    qlo, qhi = ca.SX.sym("qlo", n), ca.SX.sym("qhi", n)
    jm = ca.SX.sym("jm", n)
    R = 0 if clear is None else len(clear.owner)
    creq = ca.SX.sym("creq", R, N + 1)
    P = ca.vertcat(p0, p1, v, a, tm, ca.vec(fvel), ca.vec(ftau), qlo, qhi, jm, ca.vec(creq))
    rnea = rnea_function(MovingJoints.of(robot, chain))
    g, lb, ub = [], [], []

    def add(e, lo, hi):
        g.append(e)
        k = e.shape[0]
        lb.append(np.full(k, lo))
        ub.append(np.full(k, hi))

    def step(x, j, t):
        q, qd, qdd = x[:n], x[n:2 * n], x[2 * n:]
        return ca.vertcat(q + qd * t + qdd * t ** 2 / 2 + j * t ** 3 / 6,
                          qd + qdd * t + j * t ** 2 / 2, qdd + j * t)

    # points: nodes (even index 2k) and midpoints (2k+1)
    pts = []
    for k in range(N):
        add(X[:, k + 1] - step(X[:, k], J[:, k], h), 0.0, 0.0)
        pts += [X[:, k], step(X[:, k], J[:, k], h / 2)]
    pts.append(X[:, N])
    Xp = ca.horzcat(*pts)  # (3n, M)
    Q, QD, QDD = Xp[:n, :], Xp[n:2 * n, :], Xp[2 * n:, :]
    TAU = rnea.map(M)(Q, QD, QDD)  # (n, M)
    for i in range(M):
        add((QD[:, i] / v) / fvel[i, :].T, -1.0, 1.0)
        add((TAU[:, i] / tm) / ftau[i, :].T, -1.0, 1.0)
        add(Q[:, i] - qlo, 0.0, ca.inf)
        add(qhi - Q[:, i], 0.0, ca.inf)
    for k in range(N + 1):
        add(X[2 * n:, k] / a, -1.0, 1.0)
    if R:
        add(ca.vec(clear.fn.map(N + 1)(X[:n, :]) - creq), 0.0, ca.inf)
    for qe, kind, target in ((X[:n, 0], start, p0), (X[:n, N], end, p1)):
        eq, tr = _end_expr(chain, qe, kind, target)
        add(eq, 0.0, 0.0)
        if tr is not None:
            add(tr, 1.0, ca.inf)
    add(X[n:, 0], 0.0, 0.0)
    add(X[n:, N], 0.0, 0.0)
    # objective; the regularization takes the jerk relative to its limit (in rad/s^3 it
    # outweighed the duration: a 0.448 s move came out at 0.530 s)
    reg = JERK_REG * h * ca.sumsqr(J / ca.repmat(jm, 1, N)) / n
    if objective == "time":
        f = N * h + reg
    else:
        e = ca.sum2(ca.sum1((TAU / ca.repmat(tm, 1, M)) ** 2) * ca.DM(_simpson(N)).T)
        f = h * e + reg
    w = ca.vertcat(h, ca.vec(X), ca.vec(J))
    fn = ca.nlpsol(f"trajopt_{chain.name}_{N}_{objective}", "ipopt",
                   {"x": w, "p": P, "f": f, "g": ca.vertcat(*g)}, IPOPT_OPTIONS)
    return _Solver(fn, np.concatenate(lb), np.concatenate(ub), n, N, int(w.shape[0]))


def clear_builds() -> None:
    """Forget the free-path NLPs built in this process, so that the next one is built afresh
    (the benchmark times fresh builds)."""
    _build.cache_clear()


def _simpson(N: int) -> np.ndarray:
    """Simpson weights (M,) over nodes and midpoints, per unit interval length."""
    wts = np.zeros(2 * N + 1)
    wts[0:-1:2] += 1 / 6
    wts[1::2] += 4 / 6
    wts[2::2] += 1 / 6
    return wts


# --------------------------------------------------------------------------- sampling

def _sample(X: np.ndarray, Jc: np.ndarray, h: float, n: int, dt: float
            ) -> tuple[Samples, float, np.ndarray]:
    """Piecewise-cubic samples at a step dt; time scaled by lam <= 1 so that the duration is
    a whole number of steps (slower: velocity x lam, acceleration x lam^2, jerk x lam^3).
    Returns (samples, lam, interval index of each sample (K,))."""
    N = Jc.shape[1]
    T = N * h
    steps = sample_steps(T, dt)
    lam = T / (steps * dt)
    t = np.arange(steps + 1) * dt
    tp = np.minimum(t * lam, T)
    k = np.clip((tp / h).astype(int), 0, N - 1)
    r = (tp - k * h)[:, None]
    q0, qd0, qdd0, j = X[:n, k].T, X[n:2 * n, k].T, X[2 * n:, k].T, Jc[:, k].T
    q = q0 + qd0 * r + qdd0 * r ** 2 / 2 + j * r ** 3 / 6
    qd = qd0 + qdd0 * r + j * r ** 2 / 2
    qdd = qdd0 + j * r
    return Samples(t, q, qd * lam, qdd * lam ** 2, None), lam, k


def effort(tau: np.ndarray, limits: TimingLimits, dt: float) -> float:
    """``integral sum_j (tau_j / tau_max_j)^2 dt`` (trapezoid) of samples tau (K, n) at dt, s."""
    e = np.sum((tau / limits.tau) ** 2, axis=1)
    return float(dt * (e.sum() - 0.5 * (e[0] + e[-1])))


def _scaled_effort(traj: Trajectory, rb: RneaBatch, limits: TimingLimits, T: float) -> float:
    """Effort of ``traj`` slowed uniformly to duration T (>= its own): q(t lam), lam = T0/T."""
    lam = traj.duration / T
    tau = rb.tau(traj.q, traj.qd * lam, traj.qdd * lam ** 2)
    return effort(tau, limits, traj.dt / lam)


# --------------------------------------------------------------------------- clearance

_ROWS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()
"""SmoothClearance -> {pair set: _ClearRows}: the same set gives the same rows object."""


class _Clear:
    """The clearance rows of one move: which pairs are active, what each row keeps at each
    point, and the 1 kHz coal check that adds pairs and raises rows (module docstring)."""

    def __init__(self, sc, activation: float, q_warm: np.ndarray, pairs=()) -> None:
        self.sc = sc
        self.activation = float(activation)
        self.margins = np.asarray(sc.cm.margins, dtype=float)
        c = sc.coal(q_warm)
        # pairs whose relative pose the chain cannot change keep their (checked) clearance
        self.fixed = {k for k in range(c.shape[1]) if not sc.varies(k)}
        near = {int(k) for k in np.flatnonzero(c.min(axis=0) < self.activation)}
        self.active = sorted((near | {int(k) for k in pairs}) - self.fixed)
        self.extra: dict[int, np.ndarray] = {}  # pair -> (N+1,) m raised above margin + buffer
        self.raised = 0
        self.added: list[int] = []
        self.min_clearance = float(c.min()) if c.size else math.inf
        self.min_pair = int(np.argmin(c.min(axis=0))) if c.size else -1
        self.warm_min = self.min_clearance
        self._make_rows()

    def _make_rows(self) -> None:
        # one rows object per pair set (and so one NLP build, cached by _build)
        cache = _ROWS.setdefault(self.sc, {})
        key = tuple(self.active)
        if key not in cache:
            fn, owner = self.sc.function(self.active)
            cache[key] = _ClearRows(fn, owner) if len(owner) else None
        self.rows = cache[key]

    def required(self, M: int) -> np.ndarray:
        """(R, M) the clearance (m) each row must keep at each of the M = N + 1 nodes."""
        if self.rows is None:
            return np.zeros((0, M))
        own = self.rows.owner
        base = self.margins[own][:, None] + CLEAR_BUFFER
        ext = np.array([self.extra.get(int(k), np.zeros(M)) for k in own]).reshape(len(own), M)
        return base + ext

    def update(self, q: np.ndarray, kint: np.ndarray, N: int) -> tuple[bool, bool]:
        """Check the 1 kHz samples q (K, n) of a solution (kint: interval of each sample):
        add pairs that came within the activation distance, raise the rows of every interval
        where an active pair went below its margin. Returns (clear, rows rebuilt)."""
        c = self.sc.coal(q)
        if not c.size:
            return True, False
        self.min_clearance = float(c.min())
        self.min_pair = int(np.argmin(c.min(axis=0)))
        near = [int(k) for k in np.flatnonzero(c.min(axis=0) < self.activation)
                if int(k) not in self.active and int(k) not in self.fixed]
        short = self.margins[None, :] - c  # > 0: below the margin
        free = [k for k in range(c.shape[1]) if k not in self.fixed]
        ok = bool(np.all(short[:, free] <= 0.0))
        for k in self.active:
            if np.all(short[:, k] <= 0.0) or k in self.fixed:
                continue
            r = np.full(N, -np.inf)
            np.maximum.at(r, kint, short[:, k])
            ext = self.extra.setdefault(k, np.zeros(N + 1))
            for i in np.flatnonzero(r > 0):
                ext[i:i + 2] += 1.5 * r[i] + RAISE_MARGIN
            self.raised += 1
        if near:
            self.active = sorted(self.active + near)
            self.added += near
            self._make_rows()
        return ok, bool(near)

    def worst_text(self) -> str:
        p = self.sc.cm.pairs[self.min_pair]
        return (f"{p.name} keeps only {1e3 * self.min_clearance:.1f} mm (margin "
                f"{1e3 * p.margin:.0f} mm)")

    def report(self) -> dict:
        """For ``report.extras["clearance"]``: the active pairs, row count, raises, coal's
        minimum."""
        names = self.sc.cm.pair_names
        return {"activation_m": self.activation, "buffer_m": CLEAR_BUFFER,
                "active_pairs": [names[k] for k in self.active],
                "added_pairs": [names[k] for k in self.added],
                "rows_per_point": 0 if self.rows is None else int(len(self.rows.owner)),
                "raises": self.raised, "warm_start_min_m": self.warm_min,
                "min_clearance_m": self.min_clearance,
                "min_pair": names[self.min_pair] if self.min_pair >= 0 else ""}


# --------------------------------------------------------------------------- ends

def _end(chain: Chain, x, what: str) -> tuple[str, np.ndarray]:
    x = np.asarray(x, dtype=float)
    if x.shape == (chain.n,):
        if not np.all(np.isfinite(x)):
            raise InputError(f"{what} must be finite", path=what)
        if not np.all(chain.within_limits(x)):
            j = int(np.argmin(chain.within_limits(x)))
            raise InputError(f"{what}: {chain.joint_names[j]} = {x[j]:.4g} rad is outside "
                             f"[{chain.lower[j]:.4g}, {chain.upper[j]:.4g}]", path=what)
        return "q", x
    if x.shape == (4, 4):
        return "pose", x
    raise InputError(f"{what} must be a configuration ({chain.n},) or a hand pose (4, 4), "
                     f"got shape {x.shape}", path=what)


def _ik(chain: Chain, T: np.ndarray, seed: np.ndarray) -> np.ndarray:
    """A configuration within the limits reaching hand pose T, nearest ``seed`` (IPOPT)."""
    sol = _ik_solver(chain)
    target = np.concatenate([T[:3, 3], T[:3, :3].T.ravel()])  # column-major R
    mid = 0.5 * (chain.lower + chain.upper)
    for s0 in (seed, mid, 0.5 * (seed + mid)):
        r = sol(x0=s0, p=np.concatenate([target, seed]), lbx=chain.lower, ubx=chain.upper,
                lbg=np.r_[np.zeros(6), 1.0], ubg=np.r_[np.zeros(6), np.inf])
        q = np.asarray(r["x"]).ravel()
        if sol.stats()["success"]:
            return q
    raise InfeasibleError("the hand pose has no configuration within the joint limits near "
                          "the other end (IK for the warm start failed)")


@lru_cache(maxsize=8)
def _ik_solver(chain: Chain) -> ca.Function:
    q = ca.SX.sym("q", chain.n)
    p = ca.SX.sym("p", 12 + chain.n)
    eq, tr = _end_expr(chain, q, "pose", p[:12])
    return ca.nlpsol(f"ik_{chain.name}", "ipopt",
                     {"x": q, "p": p, "f": ca.sumsqr(q - p[12:]), "g": ca.vertcat(eq, tr)},
                     IPOPT_OPTIONS)


# --------------------------------------------------------------------------- main

def straight_path(chain: Chain, q0: np.ndarray, q1: np.ndarray) -> JointPath:
    """The straight joint path q0 -> q1 (zero path slope at both ends), s in [0, 1]."""
    return JointPath(chain.name, tuple(chain.joint_names), np.array([0.0, 1.0]),
                     np.vstack([q0, q1]), bc_type="clamped")


def optimize_free(chain: Chain, dyn: Dynamics, q0, q1, *, objective: str = "time",
                  duration: float | None = None, n_intervals: int = 30,
                  limits: TimingLimits | None = None, warm: Trajectory | None = None,
                  dt: float = 1e-3, reference: str = "casadi-path", max_refits: int = 6,
                  reference_path: JointPath | None = None, clearance=None,
                  activation: float = ACTIVATION_M, clear_pairs=()) -> Trajectory:
    """Rest-to-rest trajectory from q0 to q1 with the joint path free (CasADi + IPOPT).

    chain: a serial chain (n joints). q0, q1: configurations (n,) rad or hand poses (4, 4)
    in the robot base frame (a pose end leaves the end configuration free). objective:
    "time" (minimum duration) or "effort" (minimum ``E``, module docstring) at ``duration``
    s (default: the reference's duration). n_intervals: shooting intervals N. limits:
    velocity, acceleration, jerk, torque (default the chain's). warm: a Trajectory from q0
    to q1 to start from (default the reference). dt: output step, s. reference:
    "casadi-path" (jerk-limited fixed path, the fair comparison) or "toppra" (jerk-free).
    reference_path: the fixed path timed for the reference and the warm start (default the
    straight joint path q0 -> q1; its ends must be q0 and q1). clearance: a
    :class:`~armplan.collision.smooth.SmoothClearance` of the chain (None: no clearance
    constraints), with ``activation`` (m) as in the module docstring; ``clear_pairs``
    (indices into its pairs) get rows whatever the warm start.

    Returns a Trajectory (method "casadi-free") whose ``report`` holds the gain over the
    reference, the 1 kHz limit report, the local tightening applied and solve times.
    Raises InfeasibleError if IPOPT finds no solution or the limits cannot be met at 1 kHz.
    """
    from armplan.timing.optimize import optimize_path_timing  # heavy: toppra (the reference)
    from armplan.timing.toppra_ import toppra_parametrize

    t0 = time.perf_counter()
    if objective not in OBJECTIVES:
        raise InputError(f"unknown objective '{objective}' (known: {', '.join(OBJECTIVES)})",
                         path="objective")
    if reference not in ("casadi-path", "toppra"):
        raise InputError(f"unknown reference '{reference}' (known: casadi-path, toppra)",
                         path="reference")
    if chain is None:
        raise InputError("free-path optimization needs a serial chain", path="chain")
    if n_intervals < 2:
        raise InputError(f"n_intervals must be at least 2, got {n_intervals}",
                         path="n_intervals")
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise InputError(f"duration must be a positive number of seconds, got {duration}",
                         path="duration")
    limits = limits or TimingLimits.from_chain(chain)
    n, N = chain.n, int(n_intervals)
    start, x0 = _end(chain, q0, "q0")
    end, x1 = _end(chain, q1, "q1")
    qa = x0 if start == "q" else None
    qb = x1 if end == "q" else None
    if qa is None and qb is None:
        qa = _ik(chain, x0, 0.5 * (chain.lower + chain.upper))
    if qa is None:
        qa = _ik(chain, x0, qb)
    if qb is None:
        qb = _ik(chain, x1, qa)
    rb = RneaBatch(dyn, MovingJoints.of(dyn.robot, chain))
    # reference: the fixed straight joint path
    jp = straight_path(chain, qa, qb) if reference_path is None else reference_path
    tr0 = time.perf_counter()
    if reference == "toppra":
        ref = toppra_parametrize(jp, MovingJoints.of(dyn.robot, chain), dyn, limits, n_grid=100,
                                 gap=False, dt=dt)
    else:
        ref = optimize_path_timing(jp, MovingJoints.of(dyn.robot, chain), dyn, limits, n_grid=50,
                                   dt=dt)
    t_ref = time.perf_counter() - tr0
    warm = warm or ref
    T = duration if objective == "effort" else None
    if T is None and objective == "effort":
        T = ref.duration
    # warm start: the warm trajectory resampled on N equal intervals (stretched to T)
    Tw = warm.duration
    tn = np.linspace(0.0, Tw, N + 1)
    lam_w = 1.0 if T is None else Tw / T
    Xw = np.vstack([np.array([np.interp(tn, warm.t, warm.q[:, j]) for j in range(n)]),
                    lam_w * np.array([np.interp(tn, warm.t, warm.qd[:, j]) for j in range(n)]),
                    lam_w ** 2 * np.array([np.interp(tn, warm.t, warm.qdd[:, j])
                                           for j in range(n)])])
    h0 = (Tw if T is None else T) / N
    Jw = np.clip(np.diff(Xw[2 * n:], axis=1) / h0, -limits.j[:, None], limits.j[:, None])
    M = 2 * N + 1
    cl = None if clearance is None else _Clear(clearance, activation, warm.q, clear_pairs)
    ts = time.perf_counter()
    solver = _build(dyn.robot, chain, N, objective, start, end,
                    None if cl is None else cl.rows)
    t_build = time.perf_counter() - ts
    fvel, ftau = np.ones((M, n)), np.ones((M, n))
    qmargin = np.zeros(n)

    def endp(kind, x):
        return x if kind == "q" else np.concatenate([x[:3, 3], x[:3, :3].T.ravel()])

    # bounds on w: h, X (q free, qd, qdd by constraints), J by the jerk limit
    hmin, hmax = (1e-4, 1e3) if T is None else (T / N, T / N)
    lbw = np.concatenate([[hmin], np.full(3 * n * (N + 1), -np.inf),
                          np.tile(-limits.j, N)])
    ubw = np.concatenate([[hmax], np.full(3 * n * (N + 1), np.inf), np.tile(limits.j, N)])
    w0 = np.concatenate([[h0], Xw.T.ravel(), Jw.T.ravel()])
    t_ipopt, iters = 0.0, 0
    mult = None  # multipliers of the previous solve (warm start of a re-solve)
    tightened = {"velocity": 0, "effort": 0, "position": 0}
    for attempt in range(max_refits + 1):
        P = np.concatenate([endp(start, x0), endp(end, x1), limits.v, limits.a, limits.tau,
                            fvel.T.ravel(), ftau.T.ravel(),
                            chain.lower + qmargin, chain.upper - qmargin, limits.j,
                            [] if cl is None else cl.required(N + 1).T.ravel()])
        ti = time.perf_counter()
        kw = {} if mult is None else {"lam_x0": mult[0], "lam_g0": mult[1]}
        sol = solver.fn(x0=w0, p=P, lbx=lbw, ubx=ubw, lbg=solver.lbg, ubg=solver.ubg, **kw)
        t_ipopt += time.perf_counter() - ti
        st = solver.fn.stats()
        iters += int(st["iter_count"])
        if not st["success"]:
            raise InfeasibleError(
                f"free-path trajectory optimization found no solution ({st['return_status']})"
                + (f"; the duration {T:.4g} s may be too short" if T is not None else ""))
        w = np.asarray(sol["x"]).ravel()
        h = float(w[0])
        X = w[1:1 + 3 * n * (N + 1)].reshape(N + 1, 3 * n).T
        Jc = w[1 + 3 * n * (N + 1):].reshape(N, n).T
        smp, lam, kint = _sample(X, Jc, h, n, dt)
        tau = rb.tau(smp.q, smp.qd, smp.qdd)
        report = limit_report(smp, tau, limits)
        lo_x = np.maximum(chain.lower - smp.q, smp.q - chain.upper).max(axis=0)  # (n,) rad
        ok_pos = bool(np.all(lo_x <= 1e-9))
        ok_clear = True
        if cl is not None:
            ok_clear, rebuilt = cl.update(smp.q, kint, N)
            if rebuilt:
                ts = time.perf_counter()
                solver = _build(dyn.robot, chain, N, objective, start, end, cl.rows)
                t_build += time.perf_counter() - ts
        if report.ok(KINDS) and ok_pos and ok_clear:
            break
        # tighten locally: the points (node, mid, node) of every interval with an excess,
        # once per interval and joint, by its largest excess
        for kind, val, lim_, fac in (("velocity", smp.qd, limits.v, fvel),
                                     ("effort", tau, limits.tau, ftau)):
            r = np.zeros((N, n))
            np.maximum.at(r, kint, np.abs(val) / lim_)
            bad = r > 1.0 + 0.2 * CHECK_TOL
            if not bad.any():
                continue
            tightened[kind] += 1
            for k, j in zip(*np.nonzero(bad)):
                fac[2 * k:2 * k + 3, j] *= (1.0 - SHRINK_MARGIN) / r[k, j]
        if not ok_pos:
            tightened["position"] += 1
            qmargin = qmargin + np.maximum(lo_x, 0.0) * 1.5 + 1e-9
        w0 = w
        mult = None if cl is not None and rebuilt else (
            np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel())
    else:
        if cl is not None and not ok_clear:
            raise InfeasibleError(
                f"free-path optimization: {cl.worst_text()} at 1 kHz after {max_refits} local "
                "raises of the clearance rows")
        raise InfeasibleError(f"free-path optimization: limits still exceeded at 1 kHz after "
                              f"{max_refits} local tightenings: {report.as_dict()['max']}")
    traj_tau = tau
    E = effort(traj_tau, limits, dt)
    info = {"objective": objective, "n_intervals": N, "reference": reference,
            "start": start, "end": end, "build_time": t_build, "ipopt_time": t_ipopt,
            "ipopt_iterations": iters, "reference_time": t_ref, "refits": attempt,
            "tightened": tightened, "min_local_factor": {"velocity": float(fvel.min()),
                                                         "effort": float(ftau.min())},
            "time_scale": lam, "effort": E, "limit_ratios": report,
            "q_start": smp.q[0].tolist(), "q_end": smp.q[-1].tolist()}
    if cl is not None:
        info["clearance"] = cl.report()
    Tout = float(smp.t[-1])
    if objective == "time":
        info["gain"] = {"reference_duration": ref.duration, "duration": Tout,
                        "duration_ratio": Tout / ref.duration,
                        "time_saved": ref.duration - Tout}
    else:
        Eref = _scaled_effort(ref, rb, limits, Tout) if Tout >= ref.duration - 1e-12 else None
        info["gain"] = {"reference_duration": ref.duration, "duration": Tout,
                        "reference_effort": Eref, "effort": E,
                        "effort_ratio": None if Eref is None else E / Eref}
    for kind, x in (("start", x0), ("end", x1)):
        if (start if kind == "start" else end) == "pose":
            Tq = fk(chain, smp.q[0] if kind == "start" else smp.q[-1])
            Rerr = Tq[:3, :3].T @ x[:3, :3]
            info[f"{kind}_pose_error"] = {
                "position": float(np.linalg.norm(Tq[:3, 3] - x[:3, 3])),
                "angle": float(np.arccos(np.clip((np.trace(Rerr) - 1) / 2, -1, 1)))}
    info["total_time"] = time.perf_counter() - t0
    return Trajectory(chain.name, tuple(chain.joint_names), smp.t, smp.q, smp.qd, smp.qdd,
                      traj_tau, None, "casadi-free", TimingReport.of(**info))


COLLINEAR_TOL = 1e-9
"""A path stage's move whose knots are this close (rad) to the chord is the straight move."""
REFERENCE_KNOTS = 41
"""A planned move's spline is resampled at this many points for the reference and warm start
(timing the move's own 263 knots on ``around_post`` took 3x the whole solve)."""


def sub_path(path: JointPath, a: int, b: int) -> JointPath:
    """The knots a..b of ``path`` (one move of the path stage) as a rest-to-rest path over
    [0, 1]: the straight joint path when they lie on the chord, else the clamped spline through
    them, parametrized by chord length (the knots of a planned move are at most the path's
    joint step apart, so the spline stays near the proved one), resampled at
    :data:`REFERENCE_KNOTS` points (the rows, not the warm start, keep the clearance)."""
    Q = path.q[a:b + 1]
    d = Q - Q[0]
    chord = Q[-1] - Q[0]
    L = float(np.linalg.norm(chord))
    off = d - np.outer(d @ chord / max(L * L, 1e-300), chord)
    if L == 0 or float(np.abs(off).max()) <= COLLINEAR_TOL:
        return JointPath(path.chain, path.joint_names, np.array([0.0, 1.0]),
                         np.vstack([Q[0], Q[-1]]), bc_type="clamped")
    seg = np.linalg.norm(np.diff(Q, axis=0), axis=1)
    keep = np.r_[True, seg > 1e-12]
    Q = Q[keep]
    u = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(Q, axis=0), axis=1))]
    jp = JointPath(path.chain, path.joint_names, u / u[-1], Q, bc_type="clamped")
    if Q.shape[0] <= REFERENCE_KNOTS:
        return jp
    v = np.linspace(0.0, 1.0, REFERENCE_KNOTS)
    return JointPath(path.chain, path.joint_names, v, jp(v), bc_type="clamped")


def optimize_free_moves(moving: MovingJoints, dyn: Dynamics, Q, *, objective: str = "time",
                        n_intervals: int = 30, limits: TimingLimits | None = None,
                        dt: float = 1e-3, path: JointPath | None = None,
                        knots: np.ndarray | None = None, clearance=None) -> Trajectory:
    """:func:`optimize_free` from rest to rest between consecutive configurations Q (K, n)
    rad, joined into one trajectory (each move's first sample dropped after the first move).
    ``report.extras["moves"]`` holds each move's duration (s), its gain over the jerk-limited fixed
    path and its solve time (s). Returns a Trajectory (method "casadi-free").

    clearance: a :class:`~armplan.collision.smooth.SmoothClearance` (None: no clearance
    constraints); then each move is referenced to and warm-started from the part of
    ``path`` between its knots ``knots`` (K,) (indices into path.s with path.q[knots] == Q,
    the collision-free path stage's moves), else from the straight joint path."""
    chain = moving.chain  # the solver's own: the one chain, or None for every robot joint
    Q = np.asarray(Q, dtype=float)
    if Q.ndim != 2 or Q.shape[0] < 2:
        raise InputError("free-path moves need at least 2 configurations (K, n)", path="Q")
    parts, moves = [], []
    refs = [None] * (len(Q) - 1)
    pairs: tuple[int, ...] = ()
    if clearance is not None and path is not None and knots is not None:
        refs = [sub_path(path, int(a), int(b)) for a, b in zip(knots[:-1], knots[1:])]
        # the pairs near any move's path get rows in every move: one NLP build for all
        c = clearance.coal(np.vstack([r(np.linspace(0, 1, 200)) for r in refs]))
        pairs = tuple(int(k) for k in np.flatnonzero(c.min(axis=0) < ACTIVATION_M))
    for k in range(len(Q) - 1):
        ref = refs[k]
        tr = optimize_free(chain, dyn, Q[k], Q[k + 1], objective=objective, limits=limits,
                           n_intervals=n_intervals, dt=dt, reference_path=ref,
                           clearance=clearance, clear_pairs=pairs)
        parts.append(tr)
        moves.append({"to": k + 1, "duration_s": tr.duration, "gain": tr.report.extras["gain"],
                      "solve_time_s": tr.report.extras["total_time"],
                      "reference": "straight joint path" if ref is None else
                      "path stage's collision-free move"})
        if "clearance" in tr.report.extras:
            moves[-1]["clearance"] = tr.report.extras["clearance"]
    t0, out = 0.0, {"t": [], "q": [], "qd": [], "qdd": [], "tau": []}
    for i, tr in enumerate(parts):
        sl = slice(0 if i == 0 else 1, None)
        out["t"].append(tr.t[sl] + t0)
        for key in ("q", "qd", "qdd", "tau"):
            out[key].append(getattr(tr, key)[sl])
        t0 += tr.duration
    cat = {k: np.concatenate(v) for k, v in out.items()}
    info = {"objective": f"minimum {objective}", "moves": moves,
            "intervals": n_intervals,
            "solve_time": float(sum(m["solve_time_s"] for m in moves))}
    return Trajectory(parts[0].chain, parts[0].joint_names, cat["t"], cat["q"], cat["qd"],
                      cat["qdd"], cat["tau"], None, "casadi-free", TimingReport.of(**info))
