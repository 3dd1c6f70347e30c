"""Time-optimal parametrization of a fixed joint path with toppra (TOPP-RA).

Constraints, on the path ``q(s)`` with ``x = sd^2`` and ``u = sdd``:

* velocity   ``|q'_j| sd <= v_j``                  (a bound on x at each grid point);
* acceleration ``|q'_j u + q''_j x| <= a_j``;
* torque     ``|a_j(s) u + b_j(s) x + c_j(s) + F_j(q'_j sd)| <= tau_j`` with
  ``a = M q'``, ``b = M q'' + C(q, q') q'``, ``c = G`` from Pinocchio's RNEA and the model's
  friction ``F(qd) = fv qd + fc tanh(qd / eps)``.

Friction depends on ``sd = sqrt(x)``, which the linear form of TOPP-RA cannot hold. Its
magnitude ``|F_j|`` is a concave increasing function of x (viscous ~ sqrt(x), Coulomb
tanh(sqrt(x))), and its sign is that of ``q'_j``, so it is bounded *rigorously* by two lines
in x: above by the tangent at a point x0, below by the chord over [0, X] (X = the velocity
bound at that s). ``friction="tangent"`` (default, one solve) takes the tangent at X, which is
never looser than the constant worst case and exact where the velocity limit binds;
``"iterate"`` re-solves once with tangents at the first solution's x (tight where the
solution is; two solves). ``"bound"`` uses the constant worst case ``fc + fv v_j``
(conservative); ``"toppra"`` is toppra's own dry-friction model (``fc + fv v_j`` times
sign(q'_j) added to c in both directions: not guaranteed, kept to compare with toppra alone).

All constraints use the Interpolation discretization (Collocation overshoots torque near a
clamped start, see PITFALLS). The output is rebuilt exactly from the grid's (s, sd) profile
(constant path acceleration per interval, as ``ParametrizeConstAccel``), sampled, and checked
at 1 kHz. Between grid points the output is held under the velocity bound exactly
(:func:`velocity_clipped`); if a limit is still exceeded by more than 1e-3 between grid
points, that limit is shrunk by the excess at the grid points of the offending intervals
only and the problem re-solved (``report.scaling``).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np

from armplan.timing.lazy_pyplot import matplotlib_deferred

with matplotlib_deferred():  # toppra imports matplotlib.pyplot; armplan does not plot here
    import toppra
    import toppra.algorithm
    from toppra.constraint import ConstraintType, DiscretizationType, LinearConstraint

from armplan.model.dynamics import Dynamics
from armplan.model.moving import MovingJoints
from armplan.errors import InfeasibleError, InputError
from armplan.path.jointpath import JointPath
from armplan.model.robot import Chain
from armplan.timing.check import (CHECK_DT, CHECK_TOL, RneaBatch, limit_report,
                                  profile_times, sample_profile, sample_times)
from armplan.timing.grid import (ADAPTIVE_FACTOR, ENDS_BLEND, GRID_KINDS, split_grid,  # noqa: F401
                                 adaptive_grid, make_grid, min_grid_intervals)
from armplan.timing.limits import LimitScaling, TimingLimits
from armplan.timing.trajectory import TimingReport, Trajectory, sample_steps

log = logging.getLogger(__name__)
toppra.setup_logging("WARNING") if hasattr(toppra, "setup_logging") else None

FRICTION_MODES = ("tangent", "iterate", "bound", "toppra")
MID_ROWS = False
"""Also impose the limits at interval midpoints. Off: on a 6-waypoint path it cost 0.7 % of
duration at 100 points; local shrinking where the 1 kHz check finds an excess costs less."""
CLIP_VELOCITY = True
"""Hold the output under the velocity bound between grid points (:func:`velocity_clipped`)
instead of shrinking the velocity limit at the grid points. The bound X(s) = (v / q')^2 is
mostly convex in s, so the chord of a constant-acceleration piece exceeds it inside the
interval: shrinking cost 0.5-0.7 % of duration at 100 points on the bench paths."""
CLIP_SUB = 8
"""Knots per grid interval of the clipped output (they set the time of each s)."""


# --------------------------------------------------------------------------- path data

@dataclass(frozen=True, eq=False)
class PathData:
    """Path and dynamics terms at the grid points *and* the interval midpoints, s (2N+1,)
    (even indices: the grid): q, dq = q', ddq = q'' (2N+1, n) rad;
    ``ta = M q'``, ``tb = M q'' + C(q, q') q'``, ``tc = G`` (2N+1, n) in N m (no friction)."""

    s: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    ta: np.ndarray
    tb: np.ndarray
    tc: np.ndarray

    @property
    def grid(self) -> np.ndarray:
        """The grid (N+1,)."""
        return self.s[0::2]

    def subset(self, idx: np.ndarray) -> "PathData":
        return PathData(*(getattr(self, f)[idx] for f in
                          ("s", "q", "dq", "ddq", "ta", "tb", "tc")))


def path_data(path: JointPath, grid: np.ndarray, dyn: Dynamics, moving: MovingJoints,
              mids: bool | None = None) -> PathData:
    """Evaluate the path of the ``moving`` joints and the torque coefficients at the grid
    points and midpoints (3 RNEA each, batched: :class:`RneaBatch`). grid: (N+1,) strictly
    increasing."""
    grid = np.asarray(grid, dtype=float)
    full = np.empty(2 * len(grid) - 1)
    full[0::2] = grid
    full[1::2] = 0.5 * (grid[:-1] + grid[1:])
    q, dq, ddq = path(full), path(full, 1), path(full, 2)
    rb = RneaBatch(dyn, moving)
    ta, tb, tc = (np.empty_like(q) for _ in range(3))
    mids = MID_ROWS if mids is None else mids
    at = slice(None, None, 1 if mids else 2)
    zero = np.zeros_like(q[at])
    g = rb.tau(q[at], zero, zero, friction=False)
    ta[at] = rb.tau(q[at], zero, dq[at], friction=False) - g
    tb[at] = rb.tau(q[at], dq[at], ddq[at], friction=False) - g
    tc[at] = g
    if not mids:  # midpoint terms unused by the solve: average instead of RNEA
        for arr in (ta, tb, tc):
            arr[1::2] = 0.5 * (arr[0:-1:2] + arr[2::2])
    return PathData(full, q, dq, ddq, ta, tb, tc)


# --------------------------------------------------------------------------- constraint

def _friction_abs(p: np.ndarray, x: np.ndarray, fv, fc, eps) -> tuple[np.ndarray, np.ndarray]:
    """|F|(x) and d|F|/dx for |q'| = p (N, n) at x = sd^2 (N, 1 or n); x > 0."""
    sd = np.sqrt(x)
    z = p * sd / eps
    val = fv * p * sd + fc * np.tanh(z)
    dval_dsd = fv * p + fc * (p / eps) / np.cosh(np.minimum(z, 300.0)) ** 2
    return val, dval_dsd / (2.0 * sd)


def _xmax(pd: PathData, vlim: np.ndarray) -> np.ndarray:
    """Largest x = sd^2 the velocity limits allow at each grid point (N+1,)."""
    p = np.abs(pd.dq)
    with np.errstate(divide="ignore", over="ignore"):
        r = np.where(p > 1e-12, vlim / np.maximum(p, 1e-300), np.inf)
    return np.minimum(np.min(r, axis=1) ** 2, 1e12)


class _PathConstraint(LinearConstraint):
    """Acceleration + torque rows (Interpolation discretization) and the velocity x bound,
    from precomputed :class:`PathData`."""

    def __init__(self, pd: PathData, limits: TimingLimits, rb: RneaBatch, friction: str,
                 x0: np.ndarray | None, local: dict[str, np.ndarray] | None = None) -> None:
        super().__init__()
        self.constraint_type = ConstraintType.CanonicalLinear
        self.discretization_type = DiscretizationType.Interpolation
        self.identical = True
        self.pd, self.limits, self.rb, self.friction, self.x0 = pd, limits, rb, friction, x0
        self.local = local or {}

    def get_dof(self) -> int:
        return self.pd.q.shape[1]

    def rows(self) -> tuple[np.ndarray, ...]:
        """Collocation rows ``a u + b x + c <= g`` at each grid point: (N+1, m) each, g (m,)."""
        pd, lim, rb = self.pd, self.limits, self.rb
        sig = np.sign(pd.dq)
        pos, neg = (sig > 0).astype(float), (sig < 0).astype(float)
        one = np.ones_like(pd.dq)
        fv_, fa_, ft_ = (self.local.get(k, one) for k in ("velocity", "acceleration", "effort"))
        X = _xmax(pd, lim.v * fv_)[:, None]
        b_up, b_lo = pd.tb.copy(), pd.tb.copy()
        c_up, c_lo = pd.tc.copy(), pd.tc.copy()
        if self.friction == "toppra":
            fs = rb.fc + rb.fv * lim.v
            c_up += fs * sig
            c_lo += fs * sig
        elif self.friction == "bound":
            fs = rb.fc + rb.fv * lim.v
            c_up += fs * pos
            c_lo -= fs * neg
        else:  # tangent above, chord below
            p = np.abs(pd.dq)
            Xc = np.minimum(X, 1e8)
            FX, _ = _friction_abs(p, Xc, rb.fv, rb.fc, rb.eps)
            kc = FX / Xc
            if self.x0 is None:  # tangent at the velocity bound
                x0 = Xc
            else:  # tangent at the previous solution
                x0 = np.clip(self.x0, 1e-6 * Xc[:, 0] + 1e-12, Xc[:, 0])[:, None]
            F0, k = _friction_abs(p, x0, rb.fv, rb.fc, rb.eps)
            icpt = F0 - k * x0
            # tau_up = tau + f_max, tau_lo = tau + f_min with f = sign(q') |F|
            b_up += pos * k - neg * kc
            c_up += pos * icpt
            b_lo += pos * kc - neg * k
            c_lo -= neg * icpt
        # local factors shrink a limit at single points: row / f <= g  <=>  row <= f g
        a = np.concatenate([pd.dq / fa_, -pd.dq / fa_, pd.ta / ft_, -pd.ta / ft_], axis=1)
        b = np.concatenate([pd.ddq / fa_, -pd.ddq / fa_, b_up / ft_, -b_lo / ft_], axis=1)
        c = np.concatenate([0 * one, 0 * one, c_up / ft_, -c_lo / ft_], axis=1)
        g = np.concatenate([lim.a, lim.a, lim.tau, lim.tau])
        return a, b, c, g, X[:, 0]

    def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
        """Rows of each stage i at s_i (u, x), at the interval's midpoint (u, x + d u) and at
        s_{i+1} (u, x + 2 d u): the limits hold at three points of every interval. The
        velocity bound is a row too at the midpoint (x + d u <= X_mid)."""
        a, b, c, g, X = self.rows()  # on grid and midpoints: 2N + 1 points
        ag, bg, cg, Xg = a[0::2], b[0::2], c[0::2], X[0::2]
        if not MID_ROWS:
            d = np.diff(gridpoints)[:, None]
            a2 = np.vstack([ag[1:] + 2 * d * bg[1:], ag[-1:]])
            A = np.hstack([ag, a2])
            B = np.hstack([bg, np.vstack([bg[1:], bg[-1:]])])
            C = np.hstack([cg, np.vstack([cg[1:], cg[-1:]])])
            G = np.concatenate([g, g])
            return A, B, C, np.eye(len(G)), G, None, np.c_[np.zeros_like(Xg), Xg]
        am, bm, cm, Xm = a[1::2], b[1::2], c[1::2], X[1::2]
        d = np.diff(gridpoints)[:, None]
        a_mid = np.vstack([am + d * bm, ag[-1:]])
        b_mid = np.vstack([bm, bg[-1:]])
        c_mid = np.vstack([cm, cg[-1:]])
        a_nxt = np.vstack([ag[1:] + 2 * d * bg[1:], ag[-1:]])
        b_nxt = np.vstack([bg[1:], bg[-1:]])
        c_nxt = np.vstack([cg[1:], cg[-1:]])
        Xmid = np.append(Xm, Xg[-1])
        dd = np.append(d[:, 0], 0.0)
        # velocity at the midpoint, normalized: (x + d u) / X_mid <= 1
        av, bv = (dd / Xmid)[:, None], (1.0 / Xmid)[:, None]
        A = np.hstack([ag, a_mid, a_nxt, av])
        B = np.hstack([bg, b_mid, b_nxt, bv])
        C = np.hstack([cg, c_mid, c_nxt, np.zeros_like(av)])
        G = np.concatenate([g, g, g, [1.0]])
        F = np.eye(len(G))
        xbound = np.c_[np.zeros_like(Xg), Xg]
        return A, B, C, F, G, None, xbound


class _GridPath(toppra.interpolator.AbstractGeometricPath):
    """Minimal toppra path: only its interval and dof are read (the constraint carries the
    path data)."""

    def __init__(self, s0: float, s1: float, dof: int) -> None:
        self._interval = np.array([s0, s1])
        self._dof = dof

    def __call__(self, ss, order=0):
        raise NotImplementedError("the armplan constraint precomputes the path data")

    @property
    def dof(self) -> int:
        return self._dof

    @property
    def path_interval(self) -> np.ndarray:
        return self._interval


# --------------------------------------------------------------------------- solve

@dataclass(frozen=True, eq=False)
class Profile:
    """A path velocity profile on a grid: s (N+1,), x = sd^2 (N+1,) 1/s^2, duration in s."""

    s: np.ndarray
    x: np.ndarray
    duration: float
    info: dict = field(default_factory=dict)


def _diagnose(pd: PathData, con: _PathConstraint, names: tuple[str, ...], sd_start: float,
              sd_end: float, K: np.ndarray | None) -> InfeasibleError:
    """Explain why toppra found no parametrization: the first grid point whose single-stage
    constraint set is empty and, of its joints and limits, the one that binds."""
    from scipy.optimize import linprog  # heavy: scipy.optimize, only to explain an infeasible path

    a, b, c, g, X = con.rows()
    n = pd.q.shape[1]
    lim = con.limits
    for kind, sd, i in (("start", sd_start, 0), ("end", sd_end, len(pd.s) - 1)):
        if sd ** 2 > X[i] * (1 + 1e-9):
            j = int(np.argmax(np.abs(pd.dq[i])))
            return InfeasibleError(
                f"{names[j]} velocity limit {lim.v[j]:.4g} rad/s cannot hold the {kind} path "
                f"velocity {sd:.4g} 1/s at s = {pd.s[i]:.4g} (needs {abs(pd.dq[i, j]) * sd:.4g} "
                "rad/s)")
    order = range(len(pd.s))
    if K is not None:
        bad = np.where(np.isnan(K).any(axis=1) | (K[:, 1] < K[:, 0] - 1e-9))[0]
        if len(bad):
            first = 2 * int(bad.max())
            order = [first] + [i for i in order if i != first]
    for i in order:
        A = np.c_[a[i], b[i]]
        res = linprog(np.zeros(2), A_ub=A, b_ub=np.tile(g, 1) - c[i],
                      bounds=[(None, None), (0, X[i])], method="highs")
        if res.status == 0:
            continue
        # Find the joint/kind whose rows alone (with the x bound) are infeasible, or whose
        # smallest achievable |value| is the largest relative to its limit.
        best = None
        for blk in range(2):  # 0: acceleration rows, 1: torque rows
            for j in range(n):
                r_up, r_lo = 2 * blk * n + j, (2 * blk + 1) * n + j
                # min t s.t. row_up <= t, row_lo <= t  (value in [-t, t])
                A2 = np.array([[a[i, r_up], b[i, r_up], -1.0], [a[i, r_lo], b[i, r_lo], -1.0]])
                res2 = linprog([0, 0, 1], A_ub=A2, b_ub=-np.array([c[i, r_up], c[i, r_lo]]),
                               bounds=[(None, None), (0, X[i]), (None, None)], method="highs")
                need = float(res2.x[2]) if res2.status == 0 else math.inf
                limit = g[r_up]
                if best is None or need / limit > best[0]:
                    best = (need / limit, blk, j, need, limit)
        _, blk, j, need, limit = best
        what = "acceleration" if blk == 0 else "torque"
        unit = "rad/s^2" if blk == 0 else "N m"
        verb = "cannot hold the arm" if (blk == 1 and pd.s[i] in (pd.s[0], pd.s[-1])) \
            else "cannot be met"
        return InfeasibleError(
            f"{names[j]} {what} limit {limit:.4g} {unit} {verb} at s = {pd.s[i]:.4g} "
            f"(needs {need:.4g} {unit})")
    return InfeasibleError("no time parametrization satisfies the limits (toppra found the "
                           "path uncontrollable, but no single grid point is infeasible: "
                           "the limits cannot be met together along the path)")


def check_static(pd: PathData, limits: TimingLimits, names: tuple[str, ...]) -> None:
    """Raise InfeasibleError if some joint cannot hold the arm still on the path:
    |G_j(q(s))| > tau_j (friction is zero at rest)."""
    ratio = np.abs(pd.tc) / limits.tau
    i, j = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
    if ratio[i, j] > 1.0:
        raise InfeasibleError(
            f"{names[j]} torque limit {limits.tau[j]:.4g} N m cannot hold the arm at "
            f"s = {pd.s[i]:.4g} (needs {abs(pd.tc[i, j]):.4g} N m)")


def solve_profile(pd: PathData, limits: TimingLimits, rb: RneaBatch, *, friction: str = "tangent",
                  sd_start: float = 0.0, sd_end: float = 0.0,
                  names: tuple[str, ...] | None = None,
                  local: dict[str, np.ndarray] | None = None) -> Profile:
    """Time-optimal x = sd^2 on the grid of ``pd`` (one or two TOPP-RA solves).

    Raises InfeasibleError (with the binding limit and where) if there is none.
    """
    if friction not in FRICTION_MODES:
        raise InputError(f"unknown friction mode '{friction}' (known: "
                         f"{', '.join(FRICTION_MODES)})", path="friction")
    names = names or tuple(f"joint {j}" for j in range(pd.q.shape[1]))
    check_static(pd, limits, names)
    passes = ["tangent", "iterate"] if friction == "iterate" else [friction]
    x0 = None
    gp = _GridPath(float(pd.s[0]), float(pd.s[-1]), pd.q.shape[1])
    solves = 0
    for mode in passes:
        con = _PathConstraint(pd, limits, rb, mode, x0, local)
        inst = toppra.algorithm.TOPPRA([con], gp, gridpoints=pd.grid, solver_wrapper="seidel")
        sdd, sd, _, K = inst.compute_parameterization(sd_start, sd_end, return_data=True)
        solves += 1
        if sd is None:
            raise _diagnose(pd, con, names, sd_start, sd_end, K)
        xg = np.asarray(sd, dtype=float) ** 2
        x0 = np.empty(len(pd.s))
        x0[0::2] = xg
        x0[1::2] = 0.5 * (xg[:-1] + xg[1:])  # x is linear in s on each interval
    x = xg
    dur = float(profile_times(pd.grid, x)[-1])
    return Profile(pd.grid, x, dur, {"solves": solves})


GAP_FINE_POINTS = 500
"""The gap to the converged optimum is estimated from solves on the run's grid with every
interval split into m and into 2m equal parts, m = ceil(GAP_FINE_POINTS / N) (m = 1: the
run's own solve), extrapolated to zero step (:func:`_gap_estimate`)."""


REFINE_POINTS = 1000
"""The adaptive grid's intervals are split so that the final solve has about this many
(:func:`refine_factor`). The grid solve converges to first order in the step (each
interval's constant path acceleration must meet the limits at both of its ends, so on a
constrained arc it lags by about half its change over the interval), and a better placed
grid of 300 points did not close that (measured on the bench's Cartesian path, converged
optimum ~1.3065 s: the adaptive grid at 264 / 300 intervals 2.98 / 2.37 % above it after
the 1 kHz check; placed from the 4000-point solution itself 1.42 %; the Collocation rows
(grid point only) 8.2-14.2 % and midpoint rows 6.2-8.6 % once the 1 kHz check had shrunk
the limits they broke by up to 40 % between the points, though their grid solves were
0.06 % above it). The 264-point grid split 2x / 4x: 1.42 / 0.73 %, the final solve then
cost 0.14 / 0.19 s CPU with its re-solve, against 0.41 s for the 264-point run with its
gap estimate (load 12)."""


def refine_factor(n: int) -> int:
    """Parts each of the adaptive grid's ``n`` intervals is split into for the final solve:
    ceil(REFINE_POINTS / n), at least 1."""
    return max(1, int(math.ceil(REFINE_POINTS / max(n, 1))))


def _gap_estimate(pd: PathData, prof: Profile, raw_duration: float, limits: TimingLimits,
                  rb: RneaBatch, friction: str, sd_start: float, sd_end: float,
                  path: JointPath, dyn: Dynamics, chain: Chain | None,
                  duration: float) -> dict:
    """Gap of the returned ``duration`` (s, checked at 1 kHz, what the user gets) to the
    converged optimum: ``gap = duration / T_conv - 1``.

    ``limits`` must be the *nominal* limits (not the ones the run's solve was given after
    shrinking them globally or locally): the optimum is the one under the user's limits.
    T_conv is extrapolated from grid solves on the run's grid refined m and 2m times
    (m = ceil(GAP_FINE_POINTS / N), m = 1 reuses ``raw_duration``, the run's first solve
    under the nominal limits): the grid solve converges to the optimum from above, to first
    order in the step (the Interpolation rows are imposed at ``x + 2 d u``), so
    ``T_conv = 2 T_2m - T_m`` (Richardson); if the two are not in that order, T_2m.
    Measured on the bench's Cartesian path (67 knots): 2 T_1056 - T_528 = 1.3060 s,
    2 T_4224 - T_2112 = 1.3068 s, while T_1056 alone is 1.3179 s and the 4000-point end-refined
    grid 1.3128 s. ``discretization``: the run's grid solve against T_conv (before the output
    was made to hold the limits between grid points)."""
    g = pd.grid
    N = len(g) - 1
    m = max(1, int(math.ceil(GAP_FINE_POINTS / N)))
    Ts = []
    try:
        for mm in (m, 2 * m):
            if mm == 1:
                Ts.append(raw_duration)
                continue
            Ts.append(solve_profile(path_data(path, split_grid(g, mm), dyn,
                                              MovingJoints.of(dyn.robot, chain)), limits, rb,
                                    friction=friction, sd_start=sd_start,
                                    sd_end=sd_end).duration)
    except InfeasibleError:
        return {"method": "refined grid", "gap": None}
    T1, T2 = Ts
    T = 2.0 * T2 - T1 if T1 >= T2 else T2
    return {"method": f"extrapolated from solves on the grid refined {m}x and {2 * m}x "
                      f"({m * N} and {2 * m * N} intervals)",
            "converged_estimate": T, "refined_durations": (T1, T2),
            "gap": duration / T - 1.0, "discretization": raw_duration / T - 1.0,
            "duration_raw": raw_duration}


@dataclass(eq=False)
class _CheckedRun:
    """One :func:`checked_solve`: the last solve, its 1 kHz output and report, the limits
    and local shrink factors it was solved with, and whether every limit held."""

    ok: bool
    prof: Profile
    traj: Trajectory
    report: object
    time_scale: float
    limits: TimingLimits
    local: dict[str, np.ndarray]
    refits: int
    raw_duration: float
    solved_at: float
    """time.perf_counter() right after the last solve."""


def checked_solve(path: JointPath, pd: PathData, limits: TimingLimits, rb: RneaBatch,
                  chain: Chain | None, dyn: Dynamics, friction: str, sd_start: float,
                  sd_end: float, dt: float, max_refits: int, clip: bool) -> _CheckedRun:
    """Solve, sample at 1 kHz, and where a limit is exceeded between grid points shrink it
    (locally, then after max_refits // 2 re-solves globally) and solve again, up to
    ``max_refits`` times. ``clip``: hold the velocity bound between grid points by clipping
    the output (:func:`velocity_clipped`) instead of shrinking the velocity limit."""
    kinds = ("velocity", "acceleration", "effort")
    local: dict[str, np.ndarray] = {}
    solve_limits = limits  # what toppra is given; the report is always against ``limits``
    raw_duration = math.nan
    for attempt in range(max_refits + 1):
        prof = solve_profile(pd, solve_limits, rb, friction=friction, sd_start=sd_start,
                             sd_end=sd_end, names=limits.joint_names, local=local)
        solved_at = time.perf_counter()
        if attempt == 0:
            raw_duration = prof.duration
        if clip:
            knots, bk, exact = velocity_clipped(path, prof.s, prof.x, limits.v)
        else:
            knots, bk, exact = prof.s, prof.x, None
        traj, report, lam, per = profile_output(path, knots, bk, exact, chain, dyn, limits, rb,
                                                dt, return_per_interval=True, per_grid=prof.s)
        run = _CheckedRun(False, prof, traj, report, lam, solve_limits, local, attempt,
                          raw_duration, solved_at)
        if report.ok(kinds) or friction == "toppra":
            run.ok = True
            return run
        if attempt >= max_refits // 2:
            # Local shrinking has not converged (the binding point moves between re-solves):
            # shrink the exceeded limit kinds globally by their excess instead, which is
            # conservative but always converges. Reported in report.scaling["global"].
            excess = {k: (1.0 - 2e-4) / report.max(k) for k in kinds
                      if report.max(k) > 1.0 + 0.2 * CHECK_TOL}
            solve_limits = solve_limits.scaled(**excess)
            log.info("toppra: limits exceeded between grid points after %d local re-solves; "
                     "scaling %s globally", attempt, excess)
            continue
        # Shrink the exceeded limits only at the ends of the intervals where they were exceeded.
        log.info("toppra: limits exceeded between grid points %s; shrinking locally",
                 {k: report.max(k) for k in kinds})
        for k in kinds:
            r = per[k]  # (N, n) max ratio per interval
            f = np.ones((len(prof.s), r.shape[1]))
            over = np.where(r > 1.0 + 0.2 * CHECK_TOL, (1.0 - 2e-4) / np.maximum(r, 1e-12), 1.0)
            f[:-1] = np.minimum(f[:-1], over)
            f[1:] = np.minimum(f[1:], over)
            if np.all(f == 1.0):
                continue
            full = np.empty((len(pd.s), r.shape[1]))
            full[0::2] = f
            full[1::2] = np.minimum(f[:-1], f[1:])
            local[k] = local.get(k, np.ones_like(full)) * full
    return run


def toppra_parametrize(path: JointPath, moving: MovingJoints, dyn: Dynamics,
                       limits: TimingLimits | None = None, *, n_grid: int = 100,
                       grid_kind: str = "adaptive", grid: np.ndarray | None = None,
                       sd_start: float = 0.0, sd_end: float = 0.0, friction: str = "tangent",
                       dt: float = 1e-3, gap: bool = True, max_refits: int = 4,
                       refine: int | None = None) -> Trajectory:
    """Time-optimal trajectory on ``path`` under velocity, acceleration and torque limits.

    path: JointPath over ``moving.joint_names`` (n columns; one chain or both hands).
    n_grid: grid intervals; grid_kind "adaptive" (default), "ends" (refined near both ends)
    or "uniform"; ``grid`` (N+1,) overrides both. sd_start, sd_end: path velocities ds/dt at
    the ends, 1/s (>= 0). friction: see module docstring. dt: output step, s. gap: estimate
    the gap to the converged optimum (two more solves on the grid refined to ~500 and ~1000
    intervals under the nominal limits, see :func:`_gap_estimate`). The "ends" and "uniform"
    grids have a point at every spline knot and at least 2 intervals per spline interval
    (``n_grid`` is raised to that if smaller). "adaptive": a first solve on that "ends" grid,
    then the solve on ADAPTIVE_FACTOR times as many intervals (``n_grid`` raised to 2 per
    spline interval) placed by
    :func:`~armplan.timing.grid.adaptive_grid`, every interval of which is then split into
    ``refine`` equal parts for the final solve (None: :func:`refine_factor`, so about
    REFINE_POINTS intervals; if the re-solves on a grid do not hold the limits, the next
    coarser one is used: the placed grid, then the first). ``report.extras["grid_size"]`` is the
    grid of the returned solve, ``report.extras["placed_grid_size"]`` the adaptive grid before
    the split.

    Returns a Trajectory (method "toppra") whose ``report`` holds the grid, solve time, gap,
    the 1 kHz limit report and the scaling applied; raises InfeasibleError if no
    parametrization exists.
    """
    chain = moving.chain  # the solver's own: the one chain, or None for every robot joint
    t0 = time.perf_counter()
    limits = limits or TimingLimits.of(moving)
    _check_inputs(path, limits, sd_start, sd_end)
    rb = RneaBatch(dyn, moving)
    grids: list[tuple[np.ndarray, PathData | None]] = []
    kinds: list[str] = []
    placed = None
    if grid is not None:
        grids.append((np.asarray(grid, dtype=float), None))
        kinds.append("given")
    elif grid_kind == "adaptive":
        g1 = make_grid(path, n_grid, "ends", knots=True)
        pd1 = path_data(path, g1, dyn, moving)
        first = solve_profile(pd1, limits, rb, friction=friction, sd_start=sd_start,
                              sd_end=sd_end, names=limits.joint_names)
        n2 = ADAPTIVE_FACTOR * max(n_grid, min_grid_intervals(path))
        placed = adaptive_grid(path, first.s, first.x, n2)
        m = refine_factor(len(placed) - 1) if refine is None else max(1, int(refine))
        if m > 1:
            grids.append((split_grid(placed, m), None))
            kinds.append(f"adaptive, refined {m}x")
        grids.append((placed, None))
        kinds.append("adaptive" if m == 1 else "adaptive (refined grid failed)")
        grids.append((g1, pd1))
        kinds.append("ends (adaptive grid failed)")
    else:
        grids.append((make_grid(path, n_grid, grid_kind, knots=True), None))
        kinds.append(grid_kind)
    for gi, (g, pd) in enumerate(grids):
        pd = pd if pd is not None else path_data(path, g, dyn, moving)
        t_data = time.perf_counter() - t0
        # With velocity clipping first; if its re-solves do not converge (clipping can make
        # an acceleration excess that no shrinking of the acceleration limit removes: seeded
        # bench path 6 at 100 points), again without it (velocity shrunk locally instead).
        clip_modes = (True, False) if CLIP_VELOCITY else (False,)
        for clip in clip_modes:
            run = checked_solve(path, pd, limits, rb, chain, dyn, friction, sd_start, sd_end,
                                dt, max_refits, clip)
            if run.ok:
                break
            if clip is not clip_modes[-1]:
                log.info("toppra: re-solves with velocity clipping did not converge; "
                         "again without clipping")
        if run.ok:
            break
        if gi < len(grids) - 1:
            log.info("toppra: re-solves on the grid of %d intervals did not converge; "
                     "again on a coarser grid", len(g) - 1)
    else:
        raise InfeasibleError(f"toppra: limits still exceeded after {max_refits} local "
                              f"re-solves: {run.report.as_dict()['max']}")
    kind_used = kinds[gi]
    traj = run.traj
    info = {"grid_size": len(g) - 1, "grid_kind": kind_used,
            "placed_grid_size": None if placed is None else len(placed) - 1,
            "friction": friction, "solve_time": run.solved_at - t0,
            "data_time": t_data, "duration_profile": run.prof.duration,
            "time_scale": run.time_scale,
            "scaling": LimitScaling.of(run.limits, run.local), "refits": run.refits,
            "velocity_clipping": clip, "sd_start": sd_start, "sd_end": sd_end,
            "limit_ratios": run.report}
    if gap:
        tg = time.perf_counter()
        info["gap"] = _gap_estimate(pd, run.prof, run.raw_duration, limits, rb, friction,
                                    sd_start, sd_end, path, dyn, chain, traj.duration)
        info["gap"]["time"] = time.perf_counter() - tg
    info["total_time"] = time.perf_counter() - t0
    return _with_info(traj, info)


def _with_info(traj: Trajectory, info: dict) -> Trajectory:
    return Trajectory(traj.chain, traj.joint_names, traj.t, traj.q, traj.qd, traj.qdd,
                      traj.tau, traj.s, traj.method, traj.report.updated(**info))


def _check_inputs(path: JointPath, limits: TimingLimits, sd_start: float, sd_end: float) -> None:
    if path.n != limits.n:
        raise InputError(f"path has {path.n} joints, limits {limits.n}", path="path")
    if tuple(path.joint_names) != tuple(limits.joint_names):
        raise InputError(f"path joints {list(path.joint_names)} do not match the chain's "
                         f"{list(limits.joint_names)}", path="path")
    for nm, v in (("sd_start", sd_start), ("sd_end", sd_end)):
        if not (math.isfinite(v) and v >= 0):
            raise InputError(f"{nm} must be a finite path velocity >= 0 (1/s), got {v}",
                             path=nm)


def velocity_clipped(path: JointPath, grid: np.ndarray, x: np.ndarray, vlim: np.ndarray,
                     sub: int = CLIP_SUB):
    """The grid profile (constant path acceleration per interval) held under the velocity
    bound between grid points: ``x(s) = min(x_lin(s), X(s))`` with
    ``X(s) = min_j (v_j / |q'_j(s)|)^2``. Where the bound is followed, ``sdd = X'(s) / 2``
    (the binding joint then moves at exactly its velocity limit, qdd_j = 0).

    Returns (knots (K,), b = x at the knots (K,), exact: s (M,) -> (sd, sdd)) for
    :func:`~armplan.timing.check.sample_profile`; knots are ``sub`` per grid interval.
    """
    grid = np.asarray(grid, dtype=float)
    x = np.asarray(x, dtype=float)
    d = np.diff(grid)
    u = np.diff(x) / (2.0 * d)

    def exact(ss: np.ndarray):
        ss = np.asarray(ss, dtype=float)
        i = np.clip(np.searchsorted(grid, ss, side="right") - 1, 0, len(grid) - 2)
        xl = np.maximum(x[i] + 2.0 * u[i] * (ss - grid[i]), 0.0)
        dq, ddq = path(ss, 1), path(ss, 2)
        p = np.abs(dq)
        with np.errstate(divide="ignore", invalid="ignore"):
            Xj = np.where(p > 1e-12, (vlim / np.maximum(p, 1e-12)) ** 2, np.inf)
        j = np.argmin(Xj, axis=1)
        r = np.arange(len(ss))
        Xs = Xj[r, j]
        clip = Xs < xl
        xx = np.where(clip, Xs, xl)
        with np.errstate(divide="ignore", invalid="ignore"):
            dX2 = -(vlim[j] ** 2) * ddq[r, j] / dq[r, j] ** 3  # X'(s) / 2
        sdd = np.where(clip, np.nan_to_num(dX2), u[i])
        return np.sqrt(xx), sdd

    knots = np.concatenate([np.linspace(grid[k], grid[k + 1], sub, endpoint=False)
                            for k in range(len(grid) - 1)] + [grid[-1:]])
    sd, _ = exact(knots)
    sd[0], sd[-1] = math.sqrt(max(x[0], 0.0)), math.sqrt(max(x[-1], 0.0))
    return knots, sd ** 2, exact


def profile_output(path: JointPath, s: np.ndarray, x: np.ndarray, exact,
                   chain: Chain | None, dyn: Dynamics, limits: TimingLimits, rb: RneaBatch,
                   dt: float, method: str = "toppra", return_per_interval: bool = False,
                   per_grid: np.ndarray | None = None):
    """Sample the profile at dt (time-scaled by lam <= 1 so the duration is a whole number of
    steps), compute tau, and check the same profile at 1 kHz against the nominal limits.
    ``per_grid``: the intervals of the per-interval ratios (default the knots s)."""
    T = float(profile_times(s, x)[-1])
    steps = sample_steps(T, dt)
    lam = T / (steps * dt)
    t = np.arange(steps + 1) * dt
    smp = sample_profile(path, s, x, t, exact, lam)
    tau = rb.tau(smp.q, smp.qd, smp.qdd)
    if abs(dt - CHECK_DT) < 1e-12:
        sc, tc_ = smp, tau
    else:
        tcheck = sample_times(steps * dt, CHECK_DT)
        sc = sample_profile(path, s, x, tcheck, exact, lam)
        tc_ = rb.tau(sc.q, sc.qd, sc.qdd)
    report = limit_report(sc, tc_, limits)
    traj = Trajectory(path.chain, tuple(path.joint_names), t, smp.q, smp.qd, smp.qdd, tau,
                      smp.s, method, TimingReport())
    if not return_per_interval:
        return traj, report, lam
    pg = s if per_grid is None else per_grid
    k = np.clip(np.searchsorted(pg, sc.s, side="right") - 1, 0, len(pg) - 2)
    per = {}
    for kind, val, lim_ in (("velocity", sc.qd, limits.v), ("acceleration", sc.qdd, limits.a),
                            ("effort", tc_, limits.tau)):
        r = np.zeros((len(pg) - 1, val.shape[1]))
        np.maximum.at(r, k, np.abs(val) / lim_)
        per[kind] = r
    return traj, report, lam, per
