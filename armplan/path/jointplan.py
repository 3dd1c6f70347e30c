"""Collision-free joint-space moves: OMPL's sampling planner, then armplan's shortcutting and
smoothing, every result proved clear by conservative advancement.

The environment enters as in :mod:`armplan.path.proofs` (which proves every motion clear by
conservative advancement): ``clearance`` and its ``lipschitz`` bound.

**Pipeline** (:func:`plan_joint_move`): the straight move first (kept if clear); else OMPL
(RRTConnect by default, ``ompl`` wheel, seeded through ``ompl.util.RNG.setSeed``) in
coordinates ``x = lipschitz * q`` (m, so the planner's metric is the motion of the body), its
states required to clear ``margin + state_slack``; every edge of its path is then proved clear
(:func:`armplan.path.proofs.segments_clear`) (an edge that is not is re-planned, at a finer resolution); armplan shortcuts the
polyline (greedy vertex reduction, then seeded random shortcuts) and smooths it into a clamped
cubic B-spline whose control polygon hugs the corners (each corner's cut shrunk until the
curve is proved clear of ``margin + curve_slack``); the result is sampled into knots no more
than ``max_step`` apart for :class:`armplan.path.jointpath.JointPath`.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Callable, Literal, get_args

import numpy as np

from armplan.errors import ArgumentError, PlanningError
from armplan.path.proofs import (ClearanceFn, CountedClearance, OutOfTime, lip_matrix,
                                 ppoly_clear, segments_clear)

log = logging.getLogger(__name__)

Planner = Literal["RRTConnect", "RRT", "RRTstar", "AORRTC"]
PLANNERS = get_args(Planner)


@dataclass(frozen=True)
class MoveOptions:
    """How a joint move is planned.

    margin (m): clearance every point of the path keeps. state_slack (m): extra clearance the
    sampling planner asks of its states (its own motion check is discrete; the proof of each
    edge comes after). curve_slack (m): extra clearance asked of the smoothed curve, so that
    the interpolating spline of the knots sampled from it (within ~1e-5 rad) keeps the margin.
    min_gap (m): a check closer than this to the margin refuses a move. time_budget (s): for
    the whole move, planning and smoothing. seed: OMPL's and the shortcuts' random numbers.
    planner: one of :data:`PLANNERS`. resolution (m, in the planner's coordinates): spacing of
    OMPL's discrete motion checks. shortcuts: random shortcut attempts, proved
    ``shortcut_batch`` at a time. smooth: build the
    B-spline (False: the shortcut polyline, corners included). max_step (rad): largest joint
    change between output knots (a number or (n,) per joint). max_checks: bound on clearance
    evaluations per proof. ahead: points each round of a proof checks per motion (speculation,
    :func:`_advance`: fewer rounds for more evaluations).
    """

    margin: float = 0.01
    state_slack: float = 0.005
    curve_slack: float = 0.001
    min_gap: float = 1e-4
    time_budget: float = 2.0
    seed: int = 0
    planner: Planner = "RRTConnect"
    resolution: float = 0.02
    shortcuts: int = 12
    shortcut_batch: int = 4
    smooth: bool = True
    max_step: float | np.ndarray = 0.035
    max_checks: int = 20000
    ahead: int = 4

    def __post_init__(self) -> None:
        if self.planner not in PLANNERS:
            raise ArgumentError(f"planner must be one of {PLANNERS}, got {self.planner!r}")
        for k in ("margin", "state_slack", "curve_slack", "min_gap"):
            if not (math.isfinite(getattr(self, k)) and getattr(self, k) >= 0):
                raise ArgumentError(f"{k} must be >= 0")
        for k in ("time_budget", "resolution"):
            if not (math.isfinite(getattr(self, k)) and getattr(self, k) > 0):
                raise ArgumentError(f"{k} must be > 0")
        if int(self.ahead) < 1 or int(self.shortcuts) < 0:
            raise ArgumentError("ahead must be >= 1 and shortcuts >= 0")
        st = np.asarray(self.max_step, dtype=float)
        if not np.all(np.isfinite(st) & (st > 0)):
            raise ArgumentError("max_step must be > 0")


@dataclass(frozen=True)
class JointMove:
    """A collision-free joint move.

    q (K, n) rad: knots from start to goal (at most ``max_step`` apart), the path the timing
    stage gets. vertices (V, n): the shortcut polyline; raw (R, n): the sampling planner's
    path (empty when the straight move was clear). straight: no planning was needed.
    min_clearance (m): the smallest clearance at the knots ``q`` (every point between them
    keeps ``margin`` too: proved; this is the closest approach at the knots).
    times in s: plan (OMPL), proof of its edges, shortcut, smooth, total. checks: clearance
    evaluations. length_rad: Euclidean joint-space length of the final path; raw_length_rad
    of the planner's.
    """

    q: np.ndarray
    vertices: np.ndarray
    raw: np.ndarray
    straight: bool
    min_clearance: float
    plan_s: float
    prove_s: float
    shortcut_s: float
    smooth_s: float
    total_s: float
    checks: int
    length_rad: float
    raw_length_rad: float
    planner: str
    info: dict = field(default_factory=dict)


def path_length(Q: np.ndarray) -> float:
    """Euclidean joint-space length (rad) of the polyline Q (K, n)."""
    Q = np.asarray(Q, dtype=float)
    return float(np.sum(np.linalg.norm(np.diff(Q, axis=0), axis=1))) if len(Q) > 1 else 0.0


def lipschitz_from_reach(reach: np.ndarray, both_move: bool = True) -> np.ndarray:
    """Lipschitz bound (n,) m/rad of a clearance from each joint's reach (n,) m: the largest
    distance from the joint's axis to any point of a shape it moves. A pair's distance changes
    at most by the motion of both shapes: ``2 reach`` when both may move (self pairs), ``reach``
    when one of them is fixed (obstacles)."""
    r = np.asarray(reach, dtype=float)
    return (2.0 if both_move else 1.0) * r


# --------------------------------------------------------------------------- OMPL


def ompl_plan(q_start: np.ndarray, q_goal: np.ndarray, lower: np.ndarray, upper: np.ndarray,
              valid: Callable[[np.ndarray], bool], scale: np.ndarray, *, seconds: float,
              seed: int, planner: str = "RRTConnect", resolution: float = 0.02,
              simplify: bool = False) -> np.ndarray | None:
    """One OMPL query in coordinates ``x = scale * q`` (``scale`` (n,) m/rad).

    ``valid(q)`` (n,) rad -> bool is the state validity test (a plain Python callable, as the
    ``ompl`` 2.0 wheel takes it). OMPL's discrete motion check spaces its states at most
    ``resolution`` apart in x. ``simplify``: OMPL's own ``simplifySolution`` (its shortcutting
    and B-spline smoothing), for comparison with armplan's. Returns the path (R, n) rad, or
    None when no exact solution was found within ``seconds``."""
    from ompl import base as ob  # heavy: OMPL, only for a joint move that collides
    from ompl import geometric as og
    from ompl import util as ou

    # Reseeding after the first query makes OMPL log an error that determinism is lost; it is
    # not (the planners made afterwards draw from the reseeded generator: tested), so it is
    # silenced for this call.
    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    ou.RNG.setSeed(int(seed) % (2 ** 31 - 1) + 1)  # before the planner exists
    ou.setLogLevel(ou.LogLevel.LOG_WARN)
    n = int(np.asarray(q_start).shape[0])
    scale = np.asarray(scale, dtype=float)
    space = ob.RealVectorStateSpace(n)
    b = ob.RealVectorBounds(n)
    lo, hi = scale * np.asarray(lower, float), scale * np.asarray(upper, float)
    for i in range(n):
        b.setLow(i, float(lo[i]))
        b.setHigh(i, float(hi[i]))
    space.setBounds(b)
    ss = og.SimpleSetup(space)
    inv = 1.0 / scale
    rng_n = range(n)

    def check(s) -> bool:
        return bool(valid(np.fromiter((s[i] for i in rng_n), float, n) * inv))

    ss.setStateValidityChecker(check)
    si = ss.getSpaceInformation()
    extent = float(np.linalg.norm(hi - lo))
    si.setStateValidityCheckingResolution(min(1.0, resolution / max(extent, 1e-12)))
    ss.setPlanner(getattr(og, planner)(si))
    st, go = space.allocState(), space.allocState()
    xs, xg = scale * np.asarray(q_start, float), scale * np.asarray(q_goal, float)
    for i in rng_n:
        st[i] = float(xs[i])
        go[i] = float(xg[i])
    ss.setStartAndGoalStates(st, go)
    solved = ss.solve(float(max(seconds, 1e-3)))
    if not solved or not ss.haveExactSolutionPath():
        return None
    if simplify:
        ss.simplifySolution(float(max(seconds, 1e-3)))
    path = ss.getSolutionPath()
    X = np.array([[path.getState(k)[i] for i in rng_n] for k in range(path.getStateCount())])
    return X * inv[None, :]


# --------------------------------------------------------------------------- smoothing


def shortcut(V: np.ndarray, clear: Callable[[np.ndarray, np.ndarray], np.ndarray],
             rng: np.random.Generator, attempts: int, batch: int = 8,
             deadline: float = math.inf) -> np.ndarray:
    """Shorten a clear polyline V (K, n): greedy vertex reduction (from each kept vertex, the
    farthest vertex it sees in a straight clear line), then ``attempts`` random shortcuts
    between two points on the polyline (in batches; of each batch the candidate with the
    largest gain that is proved clear is taken). ``clear(QA, QB)`` -> (M,) bool proves
    straight moves; the candidates of a batch (and of a vertex) are proved in one call (their
    clearance evaluations batched). No random shortcut is started after ``deadline``
    (``time.perf_counter()`` s)."""
    V = np.asarray(V, dtype=float)
    out = [V[0]]
    i = 0
    while i < len(V) - 1:
        j = i + 1
        cand = np.arange(len(V) - 1, i + 1, -1)      # farthest first, all proved at once
        if cand.size:
            ok = np.asarray(clear(np.repeat(V[i][None], cand.size, axis=0), V[cand]), bool)
            if ok.any():
                j = int(cand[np.argmax(ok)])
        out.append(V[j])
        i = j
    P = np.array(out)
    done = 0
    while done < attempts and len(P) > 2 and time.perf_counter() < deadline:
        seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        L = cum[-1]
        m = min(batch, attempts - done)
        done += m
        a, b = np.sort(rng.uniform(0.0, L, size=(2, m)), axis=0)
        ia = np.clip(np.searchsorted(cum, a, side="right") - 1, 0, len(seg) - 1)
        ib = np.clip(np.searchsorted(cum, b, side="right") - 1, 0, len(seg) - 1)
        keep = ib > ia  # only across a vertex does a shortcut gain anything
        if not keep.any():
            continue
        a, b, ia, ib = a[keep], b[keep], ia[keep], ib[keep]
        fa = (a - cum[ia]) / np.maximum(seg[ia], 1e-300)
        fb = (b - cum[ib]) / np.maximum(seg[ib], 1e-300)
        QA = P[ia] + fa[:, None] * (P[ia + 1] - P[ia])
        QB = P[ib] + fb[:, None] * (P[ib + 1] - P[ib])
        gain = (b - a) - np.linalg.norm(QB - QA, axis=1)
        order = np.argsort(-gain)
        order = order[gain[order] > 1e-9]
        if not order.size:
            continue
        ok = np.asarray(clear(QA[order], QB[order]), dtype=bool)   # the batch at once
        if not ok.any():
            continue
        k = int(order[np.argmax(ok)])                  # the largest gain proved clear
        P = np.vstack([P[:ia[k] + 1], QA[k][None], QB[k][None], P[ib[k] + 1:]])
        # drop repeated points (a shortcut starting or ending on a vertex)
        d = np.linalg.norm(np.diff(P, axis=0), axis=1)
        P = np.vstack([P[:1], P[1:][d > 1e-12]])
    return P


def corner_spline(V: np.ndarray, cut: np.ndarray):
    """The clamped cubic B-spline whose control polygon is the polyline V (K, n) with each
    interior corner k replaced by (A_k, V_k, B_k), A_k and B_k a fraction ``cut[k]`` (<= 0.5)
    of the adjacent edges away from V_k. Pieces whose control points lie on one edge are on
    that edge; each corner is rounded inside the hull of its neighbouring control points, the
    closer to the corner the smaller its cut. Returns a scipy BSpline over x in [0, 1]."""
    from scipy.interpolate import BSpline  # heavy: scipy.interpolate

    K = V.shape[0]
    if K == 2:
        C = np.vstack([V[0], V[0] + (V[1] - V[0]) / 3, V[0] + 2 * (V[1] - V[0]) / 3, V[1]])
    else:
        pts = [V[0]]
        for k in range(1, K - 1):
            f = float(cut[k])
            pts += [V[k] + f * (V[k - 1] - V[k]), V[k], V[k] + f * (V[k + 1] - V[k])]
        pts.append(V[-1])
        C = np.array(pts)
    m = C.shape[0]
    inner = np.linspace(0.0, 1.0, m - 2)[1:-1]
    t = np.concatenate([[0.0] * 4, inner, [1.0] * 4])
    return BSpline(t, C, 3)


def smooth(V: np.ndarray, prove: Callable[[object], tuple[np.ndarray, np.ndarray]],
           *, rounds: int = 6) -> tuple[object | None, np.ndarray]:
    """Round the corners of the clear polyline V with :func:`corner_spline`: every cut starts
    at 0.5 and the cuts of the corners next to a piece that cannot be proved clear are halved,
    up to ``rounds`` times. ``prove(ppoly)`` -> (clear per piece, min clearance per piece).
    Returns (the BSpline, or None if some corner could not be rounded, and the cuts)."""
    K = V.shape[0]
    cut = np.full(K, 0.5)
    proved: set[bytes] = set()   # pieces already proved clear (unchanged corners keep theirs)
    for _ in range(rounds + 1):
        bs = corner_spline(V, cut)
        x, c = bspline_pieces(bs)
        keys = [np.concatenate([x[i:i + 2], c[:, i, :].ravel()]).tobytes()
                for i in range(c.shape[1])]
        todo = np.array([k not in proved for k in keys])
        ok = np.ones(c.shape[1], dtype=bool)
        if todo.any():
            # a proof uses only each piece's width and local coefficients, so the pieces still
            # to prove are laid end to end as one piecewise polynomial
            sub = np.flatnonzero(todo)
            xs = np.concatenate([[0.0], np.cumsum(np.diff(x)[sub])])
            ok_sub = np.asarray(prove((xs, c[:, sub, :]))[0], dtype=bool)
            ok[sub] = ok_sub
            proved.update(k for k, good in zip(np.array(keys, dtype=object)[sub], ok_sub)
                          if good)
        if ok.all():
            return bs, cut
        # Control point j influences the pieces j-3..j of the distinct pieces; the corner k
        # owns control points 3k-2..3k (A_k, V_k, B_k).
        bad_pieces = np.flatnonzero(~ok)
        for p in bad_pieces:
            for k in range(1, K - 1):
                lo_ctrl, hi_ctrl = 3 * k - 2, 3 * k
                if lo_ctrl - 3 <= p <= hi_ctrl + 3 - 3:
                    cut[k] *= 0.5
    return None, cut


def bspline_pieces(bs) -> tuple[np.ndarray, np.ndarray]:
    """Breaks (P+1,) and coefficients (4, P, n) (scipy's PPoly layout) of the non-empty
    pieces of a cubic BSpline with (m, n) coefficients, from its derivatives at the start of
    each piece (a BSpline evaluates a knot with the piece on its right)."""
    x = np.unique(bs.t)
    x0 = x[:-1]
    c = np.stack([bs(x0, 3) / 6.0, bs(x0, 2) / 2.0, bs(x0, 1), bs(x0)])
    return x, c


def sample_curve(bs, max_step) -> np.ndarray:
    """Knots (K, n) along the BSpline ``bs`` over [0, 1], no joint changing more than
    ``max_step`` rad (a number, or (n,) per joint) between consecutive ones: each piece gets
    enough samples for its fastest joint (its largest change over 1/32 of the piece, times 2)."""
    x = np.unique(bs.t)
    xs = [x[:1]]
    for a, b in zip(x[:-1], x[1:]):
        fine = np.linspace(a, b, 33)
        Q = bs(fine)
        dmax = float(np.max(np.max(np.abs(np.diff(Q, axis=0)), axis=0) / max_step)) * 32
        m = max(1, math.ceil(2.0 * dmax))
        xs.append(np.linspace(a, b, m + 1)[1:])
    xs = np.concatenate(xs)
    Q = bs(xs)
    Q[0], Q[-1] = bs(0.0), bs(1.0)
    return Q


def densify(V: np.ndarray, max_step) -> np.ndarray:
    """Knots (K, n) on the polyline V with every joint changing at most ``max_step`` rad (a
    number, or (n,) per joint) between consecutive ones (V's vertices kept)."""
    out = [V[:1]]
    for a, b in zip(V[:-1], V[1:]):
        m = max(1, math.ceil(float(np.max(np.abs(b - a) / max_step)) - 1e-9))
        out.append(a + (np.arange(1, m + 1) / m)[:, None] * (b - a))
    return np.vstack(out)


# --------------------------------------------------------------------------- the move


def plan_joint_move(q_start: np.ndarray, q_goal: np.ndarray, lower: np.ndarray,
                    upper: np.ndarray, clearance: ClearanceFn, lipschitz: np.ndarray,
                    options: MoveOptions | None = None, *, name: str = "the joint move",
                    describe: Callable[[np.ndarray], str] | None = None,
                    is_clear: Callable[[np.ndarray, float], bool] | None = None,
                    exact: ClearanceFn | None = None) -> JointMove:
    """A joint path from ``q_start`` to ``q_goal`` (n,) rad within [lower, upper] whose
    every point keeps ``options.margin`` of clearance (module docstring).

    ``name`` is how errors call the move (e.g. "waypoint 2 (joint move from waypoint 1)");
    ``describe(q)`` names the closest pair at q for them. ``clearance`` may return lower
    bounds of the clearance (the proofs need no more; e.g.
    :meth:`armplan.path.clearance.PlanClearance.pairwise_bound`); ``exact`` (default
    ``clearance``) gives the clearance reported at the knots. ``is_clear(q, threshold)`` ->
    bool: whether the clearance at q (n,) is at least ``threshold`` m, the sampling planner's
    state validity test (default: from ``clearance``).

    Raises PlanningError (exit 1) when the start or the goal itself is closer than the
    margin, or when no path was found and proved within ``options.time_budget`` s: the budget
    bounds everything (planning, proofs, shortcuts, smoothing), to within one batched
    clearance evaluation."""
    o = options or MoveOptions()
    t_start = time.perf_counter()
    deadline = t_start + o.time_budget
    f = CountedClearance(clearance, deadline)
    try:
        return _plan_move(q_start, q_goal, lower, upper, f, lipschitz, o, name, describe,
                          is_clear, exact if exact is not None else clearance, t_start)
    except OutOfTime:
        raise PlanningError(
            f"{name}: no path keeping the margin {1e3 * o.margin:.1f} mm was planned and "
            f"proved clear within the time budget {o.time_budget:g} s (it ran out {f.stage}, "
            f"after {f.calls} clearance checks). Options: add a waypoint that leads around "
            "the obstacle, move the waypoint, or give the move more time") from None


def _plan_move(q_start, q_goal, lower, upper, f: CountedClearance, lipschitz, o: MoveOptions,
               name: str, describe, is_clear, exact: ClearanceFn,
               t_start: float) -> JointMove:
    """:func:`plan_joint_move` with its counter ``f`` (which raises :class:`OutOfTime` when
    the budget is spent)."""
    deadline = f.deadline
    qa = np.asarray(q_start, dtype=float).ravel()
    qb = np.asarray(q_goal, dtype=float).ravel()
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    lip = np.asarray(lipschitz, dtype=float)
    if not np.all(lip >= 0) or not np.all(lip_matrix(lip).max(axis=0) > 0):
        raise ArgumentError("lipschitz must be >= 0 and positive for every joint")
    ends = np.asarray(exact(np.vstack([qa, qb])), dtype=float)
    ends = ends.min(axis=1) if ends.ndim == 2 else ends
    for q, c, what in ((qa, ends[0], "starts"), (qb, ends[1], "ends")):
        if c < o.margin + o.min_gap:
            pair = f" ({describe(q)})" if describe is not None else ""
            raise PlanningError(
                f"{name} {what} at a configuration with clearance {1e3 * c:.1f} mm, below the "
                f"margin {1e3 * o.margin:.1f} mm{pair}: no collision-free move can start or end "
                "there; move that waypoint or choose another solution")

    # The polyline keeps margin + curve_slack, so that the smoothed curve (asked the same) can
    # always be brought close enough to it, and the knots' spline keeps the margin.
    m_poly = o.margin + o.curve_slack

    def clear(QA: np.ndarray, QB: np.ndarray) -> np.ndarray:
        return segments_clear(QA, QB, f, lip, m_poly, min_gap=o.min_gap,
                              max_checks=o.max_checks, ahead=o.ahead)[0]

    if is_clear is None:
        def valid(q: np.ndarray, thr: float) -> bool:
            return bool(np.min(f(q[None, :])) >= thr)
    else:
        def valid(q: np.ndarray, thr: float) -> bool:
            f.calls += 1
            return bool(is_clear(q, thr))

    times = {"plan": 0.0, "prove": 0.0, "shortcut": 0.0, "smooth": 0.0}
    checks = {"plan": 0, "shortcut": 0, "smooth": 0}
    if bool(segments_clear(qa[None], qb[None], f, lip, o.margin, min_gap=o.min_gap,
                           max_checks=o.max_checks, ahead=o.ahead)[0][0]):
        V = np.vstack([qa, qb])
        raw = np.zeros((0, qa.shape[0]))
        straight = True
    else:
        straight = False
        f.stage = f"while {o.planner} planned and its path's edges were proved"
        # the planner's states must clear margin + state_slack, or as much as the ends do
        thr = min(o.margin + o.state_slack, float(ends[0]), float(ends[1]))
        raw = _plan_proved(qa, qb, lower, upper, f, lip, o, deadline, clear, times, name, thr,
                           valid)
        t1 = time.perf_counter()
        checks["plan"] = f.calls
        f.stage = "while the path was shortcut"
        rng = np.random.default_rng(o.seed)
        V = shortcut(raw, clear, rng, o.shortcuts, batch=o.shortcut_batch, deadline=deadline)
        times["shortcut"] = time.perf_counter() - t1
        checks["shortcut"] = f.calls - checks["plan"]
    t2 = time.perf_counter()
    c0 = f.calls
    f.stage = "while the path was smoothed"
    if o.smooth and len(V) > 2:
        def prove(pieces):
            return ppoly_clear(pieces[0], pieces[1], f, lip, o.margin + o.curve_slack,
                               min_gap=o.min_gap, max_checks=o.max_checks, ahead=o.ahead)
        bs, cuts = smooth(V, prove)
        Q = sample_curve(bs, o.max_step) if bs is not None else densify(V, o.max_step)
        smoothed = bs is not None
    else:
        Q = densify(V, o.max_step)
        smoothed = len(V) <= 2
    times["smooth"] = time.perf_counter() - t2
    checks["smooth"] = f.calls - c0
    if time.perf_counter() > deadline:
        raise OutOfTime
    c_knots = float(np.min(exact(Q)))
    total = time.perf_counter() - t_start
    return JointMove(q=Q, vertices=V, raw=raw, straight=straight, min_clearance=c_knots,
                     plan_s=times["plan"], prove_s=times["prove"],
                     shortcut_s=times["shortcut"], smooth_s=times["smooth"], total_s=total,
                     checks=f.calls, length_rad=path_length(Q), raw_length_rad=path_length(raw),
                     planner=o.planner, info={"smoothed": smoothed, "checks": checks})


def _plan_proved(qa: np.ndarray, qb: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                 f: CountedClearance, lip: np.ndarray, o: MoveOptions, deadline: float,
                 clear: Callable[[np.ndarray, np.ndarray], np.ndarray], times: dict,
                 name: str, thr: float, valid_at: Callable[[np.ndarray, float], bool],
                 depth: int = 0) -> np.ndarray:
    """OMPL's path from qa to qb (its states clear of ``thr`` m) with every edge proved clear;
    an edge that is not is re-planned between its ends with half the resolution (at most 4
    levels deep)."""

    def valid(q: np.ndarray) -> bool:
        # after the deadline every state is refused (an exception cannot cross OMPL's C++)
        return time.perf_counter() <= deadline and valid_at(q, thr)

    left = deadline - time.perf_counter()
    t0 = time.perf_counter()
    raw = None
    if left > 0:
        raw = ompl_plan(qa, qb, lower, upper, valid, lip_matrix(lip).max(axis=0), seconds=left,
                        seed=o.seed + depth,
                        planner=o.planner, resolution=o.resolution / 2 ** depth)
    times["plan"] += time.perf_counter() - t0
    if raw is None:
        raise PlanningError(
            f"{name}: the straight joint move collides and {o.planner} found no path keeping "
            f"the margin {1e3 * o.margin:.1f} mm within the time budget {o.time_budget:g} s "
            f"({f.calls} clearance checks). Options: add a waypoint that leads around the "
            "obstacle, move the waypoint, or give the move more time")
    raw[0], raw[-1] = qa, qb
    t1 = time.perf_counter()
    ok = clear(raw[:-1], raw[1:])
    times["prove"] += time.perf_counter() - t1
    if ok.all() or depth >= 4:
        if not ok.all():
            raise PlanningError(f"{name}: the planned path could not be proved clear of the "
                                f"margin {1e3 * o.margin:.1f} mm (+ {1e3 * o.curve_slack:g} mm "
                                "for the smoothing) between its states")
        return raw
    out = [raw[:1]]
    for j in range(len(raw) - 1):
        if ok[j]:
            out.append(raw[j + 1:j + 2])
        else:
            sub = _plan_proved(raw[j], raw[j + 1], lower, upper, f, lip, o, deadline, clear,
                               times, name, thr, valid_at, depth + 1)
            out.append(sub[1:])
    return np.vstack(out)


__all__ = ["MoveOptions", "JointMove", "plan_joint_move", "segments_clear", "ppoly_clear",
           "ompl_plan", "shortcut", "corner_spline", "bspline_pieces", "smooth", "sample_curve", "densify",
           "lipschitz_from_reach", "path_length", "PLANNERS"]
