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

The objective is ``sum 2 d_i / (c_i + c_{i+1})``. It is solved by
:mod:`armplan.timing.pathipm` (a banded interior-point solver with nothing to build; see
:data:`SOLVERS`), IPOPT as the fallback: IPOPT is built once per (grid size, dof) and
reused; the path data and the limits at every point are parameters. In the first
END_INTERVALS intervals at each end velocity, acceleration and jerk are also constrained at
1/4 and 3/4 of the interval. It is warm-started from toppra on the same grid. The result is
rebuilt exactly (b quadratic per interval) and checked at 1 kHz; where a limit is exceeded
between points (velocity, acceleration and jerk by up to ~0.4 / 0.3 / 0.6 %), that limit is
shrunk only at the points of the offending intervals (never raised) and the same solver
re-solves from the previous primal-dual solution. The default grid has every spline
knot as a grid point (see :func:`optimize_path_timing`).

Measured alternatives: margins of that size on every limit in the first solve avoided the
re-solve but made every duration 0.25 % longer (seeded paths 0-5 and 15 at N = 100: 0-1
re-solves in 0.42-0.81 s, against 1 re-solve in 0.64-0.76 s and 0.2-0.35 % shorter
without); a second IPOPT instance with warm-start options for the re-solves took 11.0 s on
the wave problem (366 intervals, 3 re-solves, its build ~2.3 s) against 9.1 s without.

Measured on the bench path (seed 0, jerk 50 rad/s^3, N = 100): 1.0614x the jerk-free
optimum in 0.67 s (1 re-solve, 26 IPOPT iterations from the jerk-scaled toppra start).
The same solve gives 1.0548x at 400 points and 1.0538x at 1000: the jerk-limited optimum
of this path lies near 1.053x, so the gap at N = 100 is ~0.8 %. Grids refined more
strongly near the ends, uniform grids and grids equidistributing the time of a coarser
solve were all worse (seeds 0-5).

Free-path trajectory optimization is in :mod:`armplan.timing.trajopt`.
"""

from __future__ import annotations

import logging
import time
from functools import lru_cache

import casadi as ca
import numpy as np

from armplan.model.dynamics import Dynamics
from armplan.model.moving import MovingJoints
from armplan.errors import InfeasibleError, InternalError
from armplan.path.jointpath import JointPath
from armplan.timing.check import CHECK_DT, CHECK_TOL, RneaBatch
from armplan.timing.limits import KINDS, LimitScaling, TimingLimits
from armplan.timing.pathipm import PathIPM
from armplan.timing.pathrows import end_subpoints, point_functions
from armplan.timing.toppra_ import make_grid, path_data, profile_output, solve_profile
from armplan.timing.trajectory import TimingReport, Trajectory

log = logging.getLogger(__name__)

IPOPT_OPTIONS = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                 "ipopt.tol": 1e-5, "ipopt.acceptable_tol": 1e-4, "ipopt.max_iter": 300,
                 "ipopt.mu_strategy": "adaptive", "ipopt.linear_solver": "mumps",
                 "ipopt.warm_start_init_point": "yes",
                 "ipopt.mumps_pivot_order": 0, "ipopt.min_refinement_steps": 0}
# mumps_pivot_order 0 (AMD) and min_refinement_steps 0 (refine only when the residual asks
# for it): the same iterates and durations on the bench's six seeded paths, IPOPT time
# 0.38-0.66 s instead of 0.50-0.85 s at N = 100 (most of it was MUMPS back-solves)
WARM_SCALE = True
"""Start IPOPT from the toppra profile slowed down to the jerk limit (see the solve)."""
SUB_KNOTS, SUB_PER_STEP, SUB_MAX = 16, 8, 4096
"""Knots that set the time of each s in the rebuild (the profile between them has constant
path acceleration, the velocities come from the exact b): at least SUB_KNOTS per grid
interval and SUB_PER_STEP per output step, at most SUB_MAX per interval. With 16 per interval
alone the positions q(t) of the 1 kHz samples lagged the exact time law enough that their
third differences read up to 2.31x the jerk limit (pick_place; wave 1.90x, joint_moves 2.28x,
the seeded bench path at 60 intervals 3.96x) while the jerk of the samples' qdd held; with
knots shorter than 1/8 of a step the two agree (the seeded path 0.99982 against 0.99983;
durations unchanged)."""
SHRINK_MARGIN = 6e-4
"""A locally shrunk limit is set this much (relative) below the value found at 1 kHz."""


# --------------------------------------------------------------------------- fixed path

CONVERGED_IPOPT_OPTIONS = {"ipopt.tol": 1e-10, "ipopt.acceptable_tol": 1e-10,
                           "ipopt.acceptable_iter": 0, "ipopt.max_iter": 3000}
"""IPOPT run to convergence: the reference the solvers are judged against (solver name
``ipopt-converged``, never in the default order). On pick_place's first NLP (323 intervals)
the default IPOPT options stop at 3.97628 s, 3.7e-4 above the converged 3.97475 s (pathipm
3.97480, 1.1e-5 above); the re-solves after the 1 kHz check then shrink other points and
IPOPT's timing ends at 4.022 s against 4.013 s for both pathipm and the converged IPOPT."""

_SAVED: dict[tuple[str, int, int], ca.Function] = {}
"""Solvers loaded from files by :func:`load_saved_solver`, used before any build."""


@lru_cache(maxsize=16)
def _fixed_path_solver(N: int, n: int, converged: bool = False):
    """IPOPT solver of the fixed-path problem for N intervals and n joints (built once per
    (N, n) from the NLP of :func:`fixed_path_nlp`, expanded to SX; ``converged``: with
    :data:`CONVERGED_IPOPT_OPTIONS`). Returns (solver, lbg, ubg)."""
    nlp, lbg, ubg = fixed_path_nlp(N, n)
    name = "ipopt-converged" if converged else "ipopt"
    opts = {**IPOPT_OPTIONS, **(CONVERGED_IPOPT_OPTIONS if converged else {}), "expand": True}
    solver = _SAVED.get((name, N, n)) or ca.nlpsol("fixed_path", "ipopt", nlp, opts)
    return solver, lbg, ubg


def save_solver(name: str, N: int, n: int, file: str) -> None:
    """Write the built CasADi solver ``name`` (``ipopt`` or ``fatrop``) for N intervals and n
    joints to ``file`` (:meth:`casadi.Function.save`), for :func:`load_saved_solver`."""
    solver = (_fixed_path_solver(N, n) if name == "ipopt" else _staged_solver(N, n))[0]
    solver.save(file)


def load_saved_solver(name: str, N: int, n: int, file: str) -> None:
    """Load a solver written by :func:`save_solver`; later timings of N intervals and n joints
    by ``name`` use it instead of building one (the NLP's bounds are rebuilt, cheaply)."""
    _SAVED[(name, N, n)] = ca.Function.load(file)
    _fixed_path_solver.cache_clear()
    _staged_solver.cache_clear()


def clear_solvers() -> None:
    """Forget every fixed-path solver built or loaded in this process (and their NLPs), so
    that the next timing builds afresh, as a new process would (the benchmark's first calls)."""
    _SAVED.clear()
    for f in (_fixed_path_solver, _staged_solver, fixed_path_nlp, _staged_nlp):
        f.cache_clear()


@lru_cache(maxsize=16)
def fixed_path_nlp(N: int, n: int):
    """The fixed-path NLP for N intervals and n joints: ({x, p, f, g}, lbg, ubg).

    Parameters P (column): d (N), then per point (M = 2N+1 points, grid and midpoints):
    dq, ddq, dddq (right-sided), dddqL (left-sided), ta, tb, tc (each M x n, column-major by
    joint), then the limits v, a, j, tau per point (each M x n: nominal times the local
    shrink factors), friction fv, fc, eps (n each), sd_start, sd_end, then at the S extra
    points of :func:`~armplan.timing.pathrows.end_subpoints`: dq, ddq, dddq and the limits v, a, j (each S x n).
    Variables: c (N+1), cm (N), a (N+1), cs (S: sd at the extra points).

    The rows of each kind of point are one SX function mapped over the points (MX), which
    the solver expands to SX: 0.02 s to state at N = 100 where a Python loop over the
    points took 0.54 s (first call 1.99 -> 1.49 s on the bench path); the solves take the
    same time and iterates as before.
    """
    M = 2 * N + 1
    subs = end_subpoints(N)
    S = len(subs)
    grid_f, mid_f, sub_f = point_functions(n)
    w = ca.MX.sym("w", 3 * N + 2 + S)
    c, cm, a, cs = w[:N + 1], w[N + 1:2 * N + 1], w[2 * N + 1:3 * N + 2], w[3 * N + 2:]
    P = ca.MX.sym("p", N + 11 * M * n + 3 * n + 2 + 6 * S * n)
    pos = [0]

    def take(size: int, rows: int = 0):
        x = P[pos[0]:pos[0] + size]
        pos[0] += size
        return ca.reshape(x, rows, size // rows).T if rows else x  # rows: (n, rows)

    d = take(N)
    mats = {k: take(M * n, M) for k in ("dq", "ddq", "dddq", "dddqL", "ta", "tb", "tc",
                                         "v", "am", "jm", "tm")}
    fric = [ca.repmat(take(n), 1, N + 1) for _ in range(3)]
    sd0, sd1 = take(1), take(1)
    smat = {k: take(S * n, S) for k in ("dq", "ddq", "dddq", "v", "am", "jm")}
    b = c ** 2
    slope = (a[1:] - a[:-1]) / d
    bmid = b[:-1] + a[:-1] * d + (a[1:] - a[:-1]) * d / 4.0
    gi, mi = list(range(0, M, 2)), list(range(1, M, 2))
    zero = ca.MX.zeros(1, 1)
    # no interval left of the first point nor right of the last: those jerk rows are free
    G = grid_f.map(N + 1)(c.T, b.T, a.T, ca.vertcat(zero, slope).T, ca.vertcat(slope, zero).T,
                          *[mats[k][:, gi] for k in ("dq", "ddq", "dddq", "dddqL", "ta", "tb",
                                                     "tc", "v", "am", "jm", "tm")], *fric)
    Mi = mid_f.map(N)(cm.T, bmid.T, (0.5 * (a[:-1] + a[1:])).T, slope.T,
                      *[mats[k][:, mi] for k in ("dq", "ddq", "dddq", "ta", "tb", "tc", "v",
                                                 "am", "jm", "tm")],
                      *[f[:, :N] for f in fric])
    si = [i for i, _ in subs]
    sf = np.array([f for _, f in subs])
    a_i, a_n, d_i = a[si], a[[i + 1 for i in si]], d[si]
    sg = sf * d_i
    bs = b[si] + 2 * a_i * sg + (a_n - a_i) * sg ** 2 / d_i
    Sr = sub_f.map(S)(cs.T, bs.T, (a_i + sf * (a_n - a_i)).T, slope[si].T,
                      *[smat[k] for k in ("dq", "ddq", "dddq", "v", "am", "jm")])
    g = ca.vertcat(b[1:] - b[:-1] - (a[:-1] + a[1:]) * d,  # b continuous, b' = 2 a
                   cm ** 2 - bmid, c[0] - sd0, c[N] - sd1, cs ** 2 - bs,
                   ca.vec(G), ca.vec(Mi), ca.vec(Sr))
    lo_g, hi_g = -np.ones((N + 1, 5 * n)), np.ones((N + 1, 5 * n))
    lo_g[0, 3 * n:4 * n], hi_g[0, 3 * n:4 * n] = -np.inf, np.inf
    lo_g[N, 4 * n:], hi_g[N, 4 * n:] = -np.inf, np.inf
    neq = 2 * N + 2 + S
    lbg = np.concatenate([np.zeros(neq), lo_g.ravel(), -np.ones(4 * n * N + 3 * n * S)])
    ubg = np.concatenate([np.zeros(neq), hi_g.ravel(), np.ones(4 * n * N + 3 * n * S)])
    J = ca.sum1(2 * d / (c[:-1] + c[1:] + 1e-9))
    return {"x": w, "p": P, "f": J, "g": g}, lbg, ubg


SOLVERS = ("pathipm", "ipopt", "fatrop")
"""NLP solvers (``ipopt-converged``, IPOPT at :data:`CONVERGED_IPOPT_OPTIONS`, is the
reference of the benchmark and the tests, selectable but not in this order) of the fixed-path timing, tried in this order (the next one if a solver is
missing from the CasADi build, fails to build, or does not converge). ``pathipm``
(:mod:`armplan.timing.pathipm`): a banded interior-point solver of the same NLP with nothing
to build; on the bench's Cartesian path (159 intervals, one re-solve) 22 iterations, 161 ms
CPU per whole timing call against IPOPT's 30 iterations in 1583 ms and fatrop's 37 in 516 ms
(``armplan bench timing --quick``, load 3.6-4),
and no solver build against IPOPT's ~1-2 s CPU per grid size and process; the same durations
on the 16 seeded bench paths (one differs by 1 ms), the Cartesian paths and the bundled
examples. IPOPT is the fallback. fatrop (on the stage-wise form, :func:`_staged_nlp`) solves
the same problem to the same durations faster than IPOPT once built, but its build is slower
and it has no dual warm start (each re-solve after the 1 kHz check costs a full solve)."""
FATROP_OPTIONS = {"print_level": 0, "tol": 1e-5, "max_iter": 300}
"""fatrop has no dual warm start: a re-solve starts from the previous primal solution only.
A second instance for re-solves with mu_init 1e-4 (or 1e-2) and bound_push/frac 1e-6 took
the same iterations on seeded paths 0, 1 and the bench's Cartesian path (40 vs 41, 67 vs 75,
35 vs 37), so there is none."""


class _Staged:
    """Index maps of the stage-wise variable vector of :func:`_staged_nlp` (stage k: state
    (c_k, a_k, e_{k-1}), then for k < N the controls (e_k, cm_k, c_{k+1}, the sd of the extra
    points of interval k)) to and from the (c, cm, a, cs) layout of :func:`fixed_path_nlp`."""

    def __init__(self, N: int, subs: list[tuple[int, float]]) -> None:
        per = {}
        for j, (i, _) in enumerate(subs):
            per.setdefault(i, []).append(j)
        self.c, self.a, self.eL = (np.zeros(N + 1, dtype=int) for _ in range(3))
        self.e, self.cm, self.cn = (np.zeros(N, dtype=int) for _ in range(3))
        self.cs = np.zeros(len(subs), dtype=int)
        pos = 0
        for k in range(N + 1):
            self.c[k], self.a[k], self.eL[k] = pos, pos + 1, pos + 2
            pos += 3
            if k < N:
                self.e[k], self.cm[k], self.cn[k] = pos, pos + 1, pos + 2
                pos += 3
                for j in per.get(k, []):
                    self.cs[j] = pos
                    pos += 1
        self.size, self.N = pos, N

    def pack(self, w: np.ndarray, d: np.ndarray) -> np.ndarray:
        N = self.N
        c, cm, a, cs = w[:N + 1], w[N + 1:2 * N + 1], w[2 * N + 1:3 * N + 2], w[3 * N + 2:]
        z = np.zeros(self.size)
        e = np.diff(a) / d
        z[self.c], z[self.a], z[self.cm], z[self.cn], z[self.cs] = c, a, cm, c[1:], cs
        z[self.e], z[self.eL[1:]] = e, e
        return z

    def unpack(self, z: np.ndarray) -> np.ndarray:
        return np.concatenate([z[self.c], z[self.cm], z[self.a], z[self.cs]])


@lru_cache(maxsize=16)
def _staged_nlp(N: int, n: int):
    """The NLP of :func:`fixed_path_nlp` (same parameters P, same rows, same objective)
    written stage by stage for a structure-exploiting OCP solver (fatrop): stage k (grid
    point k) has the state (c_k, a_k, e_{k-1}) with e the path-acceleration slope, and the
    controls (e_k, cm_k, c_{k+1}, sd at the extra points of interval k); its dynamics are
    ``c_{k+1} = cn_k, a_{k+1} = a_k + e_k d_k, e_k = e_k``, and its constraints are the rows
    of grid point k, of the midpoint of interval k and of its extra points, and the
    equalities ``cn^2 = c^2 + (2 a + e d) d`` (b continuous), ``cm^2 = b_mid``,
    ``cs^2 = b_sub``. Returns ({x, p, f, g}, lbg, ubg, lbw, ubw, :class:`_Staged`)."""
    M = 2 * N + 1
    subs = end_subpoints(N)
    S = len(subs)
    grid_f, mid_f, sub_f = point_functions(n)
    P = ca.MX.sym("p", N + 11 * M * n + 3 * n + 2 + 6 * S * n)
    pos = [0]

    def take(size: int, rows: int = 0):
        x = P[pos[0]:pos[0] + size]
        pos[0] += size
        return ca.reshape(x, rows, size // rows).T if rows else x

    d = take(N)
    mats = {k: take(M * n, M) for k in ("dq", "ddq", "dddq", "dddqL", "ta", "tb", "tc",
                                         "v", "am", "jm", "tm")}
    fric = [take(n) for _ in range(3)]
    sd0, sd1 = take(1), take(1)
    smat = {k: take(S * n, S) for k in ("dq", "ddq", "dddq", "v", "am", "jm")}
    lay = _Staged(N, subs)
    per: dict[int, list[tuple[int, float]]] = {}
    for j, (i, f) in enumerate(subs):
        per.setdefault(i, []).append((j, f))
    X = [ca.MX.sym(f"x{k}", 3) for k in range(N + 1)]
    U = [ca.MX.sym(f"u{k}", 3 + len(per.get(k, []))) for k in range(N)]
    w, g, lbg, ubg, lbw, ubw = [], [], [], [], [], []
    J = 0
    zero = ca.MX.zeros(1, 1)
    gnames = ("dq", "ddq", "dddq", "dddqL", "ta", "tb", "tc", "v", "am", "jm", "tm")
    mnames = ("dq", "ddq", "dddq", "ta", "tb", "tc", "v", "am", "jm", "tm")
    for k in range(N + 1):
        c, a, eL = X[k][0], X[k][1], X[k][2]
        w.append(X[k])
        lbw += [0.0, -np.inf, -np.inf if k > 0 else 0.0]  # e_{-1} does not exist: fixed
        ubw += [np.inf, np.inf, np.inf if k > 0 else 0.0]
        rows, lo, hi = [], [], []
        lo_g, hi_g = -np.ones(5 * n), np.ones(5 * n)
        if k == 0:  # no interval left of the first point nor right of the last
            lo_g[3 * n:4 * n], hi_g[3 * n:4 * n] = -np.inf, np.inf
        if k == N:
            lo_g[4 * n:], hi_g[4 * n:] = -np.inf, np.inf
        slR = U[k][0] if k < N else zero
        rows.append(grid_f(c, c ** 2, a, eL if k > 0 else zero, slR,
                           *[mats[q][:, 2 * k] for q in gnames], *fric))
        lo.append(lo_g)
        hi.append(hi_g)
        if k < N:
            u = U[k]
            e, cm, cn = u[0], u[1], u[2]
            w.append(u)
            lbw += [-np.inf, 0.0, 0.0] + [0.0] * (u.numel() - 3)
            ubw += [np.inf] * u.numel()
            dk = d[k]
            bmid = c ** 2 + a * dk + e * dk ** 2 / 4.0
            eqs = [cn ** 2 - c ** 2 - (2 * a + e * dk) * dk, cm ** 2 - bmid]
            rows.append(mid_f(cm, bmid, a + e * dk / 2.0, e,
                              *[mats[q][:, 2 * k + 1] for q in mnames], *fric))
            lo.append(-np.ones(4 * n))
            hi.append(np.ones(4 * n))
            for m, (j, f) in enumerate(per.get(k, [])):
                cs = u[3 + m]
                bs = c ** 2 + 2 * a * f * dk + e * (f * dk) ** 2
                eqs.append(cs ** 2 - bs)
                rows.append(sub_f(cs, bs, a + f * e * dk, e,
                                  *[smat[q][:, j] for q in ("dq", "ddq", "dddq", "v", "am",
                                                            "jm")]))
                lo.append(-np.ones(3 * n))
                hi.append(np.ones(3 * n))
            if k == 0:
                eqs.append(c - sd0)
            J = J + 2 * dk / (c + cn + 1e-9)
            g.append(ca.vertcat(X[k + 1][0] - cn, X[k + 1][1] - (a + e * dk), X[k + 1][2] - e))
            lbg.append(np.zeros(3))
            ubg.append(np.zeros(3))
        else:
            eqs = [c - sd1]
        g += [ca.vertcat(*eqs)] + rows
        lbg += [np.zeros(len(eqs))] + lo
        ubg += [np.zeros(len(eqs))] + hi
    nlp = {"x": ca.vertcat(*w), "p": P, "f": J, "g": ca.vertcat(*g)}
    return (nlp, np.concatenate(lbg), np.concatenate(ubg), np.array(lbw), np.array(ubw), lay)


@lru_cache(maxsize=16)
def _staged_solver(N: int, n: int):
    """fatrop on :func:`_staged_nlp` (structure detected from the stage ordering), built
    once per (N, n). Returns (solver, lbg, ubg, lbw, ubw, layout)."""
    nlp, lbg, ubg, lbw, ubw, lay = _staged_nlp(N, n)
    solver = _SAVED.get(("fatrop", N, n)) or ca.nlpsol(
        "fixed_path_staged", "fatrop", nlp,
        {"expand": True, "print_time": False, "structure_detection": "auto",
         "equality": [bool(v) for v in (lbg == ubg)], "fatrop": dict(FATROP_OPTIONS)})
    return solver, lbg, ubg, lbw, ubw, lay


@lru_cache(maxsize=16)
def _pathipm(N: int, n: int) -> PathIPM:
    return PathIPM(N, n, end_subpoints(N))


class SolverBackend:
    """One NLP solver of the fixed-path problem behind one interface: ``solve(w0, P, lbw,
    ubw, warm)`` in the (c, cm, a, cs) layout of :func:`fixed_path_nlp`; returns (w, stats,
    warm state for the next re-solve)."""

    def __init__(self, name: str, N: int, n: int, d: np.ndarray) -> None:
        self.name, self.d = name, d
        if name == "pathipm":
            self.solver = _pathipm(N, n)
            return
        if not ca.has_nlpsol(name.split("-")[0]):
            raise InternalError(f"CasADi has no '{name}' plugin")
        if name == "fatrop":
            self.solver, self.lbg, self.ubg, self.lbz, self.ubz, self.lay = _staged_solver(N, n)
        elif name in ("ipopt", "ipopt-converged"):
            self.solver, self.lbg, self.ubg = _fixed_path_solver(N, n, name != "ipopt")
        else:
            raise InternalError(f"unknown fixed-path solver '{name}' (known: {SOLVERS})")

    def solve(self, w0: np.ndarray, P: np.ndarray, lbw: np.ndarray, ubw: np.ndarray,
              warm: dict | None):
        if self.name == "pathipm":
            return self.solver.solve(w0, P, warm)
        if self.name == "fatrop":
            z0 = self.lay.pack(w0, self.d) if warm is None else warm["x0"]
            sol = self.solver(x0=z0, p=P, lbx=self.lbz, ubx=self.ubz, lbg=self.lbg,
                              ubg=self.ubg)
            z = np.asarray(sol["x"]).ravel()
            return self.lay.unpack(z), self.solver.stats(), {"x0": z}
        kw = {} if warm is None else warm
        sol = self.solver(x0=w0, p=P, lbx=lbw, ubx=ubw, lbg=self.lbg, ubg=self.ubg, **kw)
        return (np.asarray(sol["x"]).ravel(), self.solver.stats(),
                {"lam_x0": np.asarray(sol["lam_x"]).ravel(),
                 "lam_g0": np.asarray(sol["lam_g"]).ravel()})


def _per_interval(traj: Trajectory, grid: np.ndarray, limits: TimingLimits
                  ) -> dict[str, np.ndarray]:
    """Largest ratio to each limit per grid interval and joint, (N, n) per kind, from a
    trajectory sampled at 1 kHz that carries s (jerk: differences of qdd, given to the
    interval of the later sample)."""
    k = np.clip(np.searchsorted(grid, traj.s, side="right") - 1, 0, len(grid) - 2)
    jerk = np.vstack([np.zeros((1, traj.n)), np.diff(traj.qdd, axis=0) / traj.dt])
    # the maximum over each run of samples in one interval (s grows along the samples: one
    # run per interval), then over the runs of each interval
    first = np.flatnonzero(np.r_[True, k[1:] != k[:-1]])
    out = {}
    for kind, val in (("velocity", traj.qd), ("acceleration", traj.qdd), ("jerk", jerk),
                      ("effort", traj.tau)):
        r = np.zeros((len(grid) - 1, traj.n))
        np.maximum.at(r, k[first], np.maximum.reduceat(np.abs(val) / limits.effective(kind),
                                                       first, axis=0))
        out[kind] = r
    return out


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


class _SolverFailed(Exception):
    """One NLP solver did not converge (the next one in ``solvers`` is tried)."""


def _refit_loop(backend: "SolverBackend", path: JointPath, grid: np.ndarray, pd, chain, dyn,
                limits: TimingLimits, rb: RneaBatch, dt: float, max_refits: int, sub: int,
                w0: np.ndarray, lbw: np.ndarray, ubw: np.ndarray, base: np.ndarray, sdat,
                si: np.ndarray, M: int, n: int, sd_start: float, sd_end: float):
    """Solve, rebuild and check at 1 kHz, shrink the exceeded limits locally and re-solve
    (see the module docstring). Returns (traj, report, time scale, re-solves, shrink
    factors, solver time, iterations, time of the rebuild and 1 kHz checks); raises
    _SolverFailed."""
    N = len(grid) - 1
    fac = {k: np.ones((M, n)) for k in KINDS}  # the local shrink factors (never raised)
    warm = None
    t_nlp, iters, t_check = 0.0, 0, 0.0
    for attempt in range(max_refits + 1):
        P = np.concatenate([base] + [(fac[k] * limits.effective(k)).T.ravel() for k in KINDS]
                           + [rb.fv, rb.fc, rb.eps, [sd_start, sd_end]]
                           + [m.T.ravel() for m in sdat]
                           # the extra points take the factors of their interval's midpoint
                           + [(fac[k][2 * si + 1] * limits.effective(k)).T.ravel()
                              for k in ("velocity", "acceleration", "jerk")])
        ts = time.perf_counter()
        w, stats, nxt = backend.solve(w0, P, lbw, ubw, warm)
        t_nlp += time.perf_counter() - ts
        iters += int(stats.get("iter_count", 0))
        log.debug("%s attempt %d: %d iterations, %.3f s", backend.name, attempt,
                  stats.get("iter_count", 0), time.perf_counter() - ts)
        if not stats["success"]:
            raise _SolverFailed(str(stats.get("return_status", "failed")))
        tc = time.perf_counter()
        c, a = np.maximum(w[:N + 1], 0.0), w[2 * N + 1:3 * N + 2]
        exact = _b_exact(grid, c, a)
        # dense knots for the time of each s: at least ``sub`` per interval and at least
        # SUB_PER_STEP per output step (interval time 2 d / (c_i + c_{i+1})), spaced evenly
        # (start + k * (stop - start) / m, numpy's linspace arithmetic)
        ti = 2 * np.diff(grid) / np.maximum(c[:-1] + c[1:], 1e-12)
        m = np.clip(np.ceil(SUB_PER_STEP * ti / min(dt, CHECK_DT)), sub, SUB_MAX).astype(int)
        iv = np.repeat(np.arange(N), m)
        kk = np.arange(int(m.sum())) - np.repeat(np.cumsum(m) - m, m)
        sub_s = np.concatenate([grid[iv] + kk * (np.diff(grid)[iv] / m[iv]), grid[-1:]])
        sdk, _ = exact(sub_s)
        sdk[-1] = c[-1]
        bk = sdk ** 2
        traj, report, lam = profile_output(path, sub_s, bk, exact, chain, dyn, limits, rb, dt,
                                           "casadi-path")
        log.info("casadi path attempt %d: T=%.4f ratios %s worst %s", attempt, traj.duration,
                 {k: round(report.max(k), 5) for k in KINDS}, report.worst)
        t_check += time.perf_counter() - tc
        if report.ok(KINDS):
            break
        # Shrink each exceeded limit only at the points (grid, midpoint, grid) of the
        # intervals where the 1 kHz check found it exceeded.
        per = _per_interval(traj if abs(dt - CHECK_DT) < 1e-12 else
                            profile_output(path, sub_s, bk, exact, chain, dyn, limits, rb,
                                           CHECK_DT)[0], grid, limits)
        if attempt >= max_refits // 2:
            # The local shrinking has not converged (the excess moves between re-solves):
            # shrink each exceeded kind everywhere by its excess, which always converges.
            for k in KINDS:
                if report.max(k) > 1.0 + 0.2 * CHECK_TOL:
                    fac[k] *= (1.0 - SHRINK_MARGIN) / report.max(k)
            w0, warm = w, nxt
            continue
        for k in KINDS:
            r = per[k]
            # from the third attempt on, the neighbouring intervals too (the excess moves)
            wide = 2 if attempt >= 2 else 0
            for i, j in zip(*np.nonzero(r > 1.0 + 0.2 * CHECK_TOL)):
                f = (1.0 - SHRINK_MARGIN) / r[i, j]
                fac[k][max(0, 2 * i - wide):2 * i + 3 + wide, j] *= f
        w0, warm = w, nxt
    else:
        raise _SolverFailed(f"limits exceeded after {max_refits} local re-solves: "
                            f"{report.as_dict()['max']}")
    return traj, report, lam, attempt, fac, t_nlp, iters, t_check


def optimize_path_timing(path: JointPath, moving: MovingJoints, dyn: Dynamics,
                         limits: TimingLimits | None = None, *, n_grid: int = 100,
                         grid_kind: str = "ends", grid: np.ndarray | None = None,
                         sd_start: float = 0.0, sd_end: float = 0.0,
                         dt: float = 1e-3, max_refits: int = 6, sub: int = SUB_KNOTS,
                         solvers: tuple[str, ...] = SOLVERS) -> Trajectory:
    """Jerk- and torque-limited, path-preserving timing of ``path`` (CasADi: fatrop, IPOPT).

    Same path and grid conventions as :func:`~armplan.timing.toppra_parametrize` (which
    provides the warm start and the jerk-free optimum reported as
    ``report.extras["toppra_duration"]``).
    If the 1 kHz check finds a limit exceeded by more than 1e-3 between grid points, that
    limit is shrunk by the excess and the problem re-solved (``report.scaling``).
    ``solvers``: NLP solvers tried in order (:data:`SOLVERS`); one that is missing, fails to
    build or does not converge hands the problem to the next (``report.extras["solver"]`` says
    which one solved it, ``report.extras["solver_failures"]`` why the earlier ones did not).
    Returns a Trajectory (method "casadi-path"); raises InfeasibleError.
    """
    chain = moving.chain  # the solver's own: the one chain, or None for every robot joint
    t0 = time.perf_counter()
    limits = limits or TimingLimits.of(moving)
    if grid is None:
        # every spline knot on the grid (q''' jumps there) and >= 2 intervals per spline
        # interval, as for toppra: on the bench's Cartesian path (67 knots) 100 end-refined
        # points gave 3.872 s with 3 re-solves (jerk shrunk to 0.58 locally), the knot grid
        # (159 intervals) 3.544 s with 1
        grid = make_grid(path, n_grid, grid_kind, knots=True)
        n_grid = len(grid) - 1
    else:
        grid = np.asarray(grid, dtype=float)
        n_grid, grid_kind = len(grid) - 1, "given"
    rb = RneaBatch(dyn, moving)
    pd = path_data(path, grid, dyn, moving, mids=True)
    warm = solve_profile(pd, limits, rb, friction="tangent", sd_start=sd_start, sd_end=sd_end,
                         names=limits.joint_names)
    t_warm = time.perf_counter() - t0
    N, n = n_grid, path.n
    d = np.diff(grid)
    dddq = path(pd.s, 3)  # right-sided at the knots (scipy evaluates the next piece)
    span = float(grid[-1] - grid[0])
    dddqL = path(np.maximum(pd.s - 1e-9 * span, grid[0]), 3)  # left-sided
    x = warm.x
    u = np.diff(x) / (2 * d)
    a0 = np.concatenate([[u[0]], 0.5 * (u[:-1] + u[1:]), [u[-1]]])
    if WARM_SCALE and sd_start == 0.0 and sd_end == 0.0:
        # toppra's profile is far over the jerk limit: slow it down uniformly (b and a times
        # lam^2, jerk times lam^3) until its jerk at the grid points fits, which gives IPOPT
        # a nearly feasible start (bench: 17 instead of 21 iterations, and 20 instead of 71
        # on the Cartesian path). Not with non-zero boundary velocities, which it would change.
        sl = np.diff(a0) / d
        g2 = np.arange(0, 2 * N + 1, 2)
        cg = np.sqrt(np.maximum(x, 0))[:, None]
        qd1, qd2 = pd.dq[g2], pd.ddq[g2]
        jr = cg[:-1] * (dddq[g2][:-1] * x[:-1, None] + 3 * qd2[:-1] * a0[:-1, None]
                        + qd1[:-1] * sl[:, None])  # right of each grid point
        jl = cg[1:] * (dddqL[g2][1:] * x[1:, None] + 3 * qd2[1:] * a0[1:, None]
                       + qd1[1:] * sl[:, None])  # left of each grid point
        ratio = float(np.max(np.abs(np.vstack([jr, jl])) / limits.effective("jerk")))
        if ratio > 1.0:
            lam2 = ratio ** (-2.0 / 3.0)
            x, a0 = x * lam2, a0 * lam2
    c0 = np.sqrt(np.maximum(x, 0))
    cm0 = np.sqrt(np.maximum(0.5 * (x[:-1] + x[1:]), 0))
    subs = end_subpoints(N)
    si = np.array([i for i, _ in subs], dtype=int)
    sf = np.array([f for _, f in subs])
    s_sub = grid[si] + sf * d[si]
    cs0 = np.sqrt(np.maximum(np.interp(s_sub, grid, x), 0))
    sdat = [path(s_sub, k).reshape(len(subs), n) for k in (1, 2, 3)]
    w0 = np.concatenate([c0, cm0, a0, cs0])
    lbw = np.concatenate([np.zeros(2 * N + 1), np.full(N + 1, -np.inf), np.zeros(len(subs))])
    ubw = np.full(3 * N + 2 + len(subs), np.inf)
    M = 2 * N + 1
    base = np.concatenate([d] + [m.T.ravel() for m in (pd.dq, pd.ddq, dddq, dddqL, pd.ta,
                                                        pd.tb, pd.tc)])
    failures: dict[str, str] = {}
    t_build = 0.0
    for name in solvers:
        tb = time.perf_counter()
        try:
            backend = SolverBackend(name, N, n, d)
        except RuntimeError as exc:  # plugin missing or the build failed
            failures[name] = str(exc).strip().splitlines()[-1][:200]
            log.info("casadi path timing: solver %s unavailable: %s", name, failures[name])
            continue
        finally:
            t_build += time.perf_counter() - tb
        try:
            traj, report, lam, attempt, fac, t_nlp, iters, t_check = _refit_loop(
                backend, path, grid, pd, chain, dyn, limits, rb, dt, max_refits, sub, w0,
                lbw, ubw, base, sdat, si, M, n, sd_start, sd_end)
            break
        except _SolverFailed as exc:
            failures[name] = str(exc)
            log.info("casadi path timing: %s did not converge (%s)", name, exc)
    else:
        if not failures or all("exceeded after" not in v for v in failures.values()):
            raise InfeasibleError(f"the jerk- and torque-limited timing found no solution "
                                  f"({'; '.join(f'{k}: {v}' for k, v in failures.items())}); "
                                  "the jerk limit may be too low for the path's boundary "
                                  "velocities")
        raise InfeasibleError(f"casadi path timing: {'; '.join(failures.values())}")
    info = {"grid_size": N, "grid_kind": grid_kind, "solve_time": time.perf_counter() - t0,
            "solver": backend.name, "solver_failures": failures,
            "nlp_time": t_nlp, "nlp_iterations": iters, "build_time": t_build,
            "check_time": t_check,
            "warm_start_time": t_warm, "toppra_duration": warm.duration,
            "duration_ratio_to_toppra": traj.duration / warm.duration,
            "scaling": LimitScaling.of(limits, {k: v for k, v in fac.items() if (v < 1).any()}),
            "refits": attempt, "time_scale": lam, "limit_ratios": report}
    return Trajectory(traj.chain, traj.joint_names, traj.t, traj.q, traj.qd, traj.qdd,
                      traj.tau, traj.s, "casadi-path", TimingReport.of(**info))
