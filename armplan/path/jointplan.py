"""Collision-free joint-space moves: OMPL's sampling planner, then armplan's shortcutting and
smoothing, every result proved clear by conservative advancement.

The environment enters through two things only, so that this module knows no geometry:

* ``clearance(Q)``: Q (M, n) rad -> (M,) m, the smallest signed distance over every checked
  pair of shapes at each configuration (negative = penetration), e.g. from
  :class:`armplan.collision` (coal through Pinocchio); or (M, P), every pair's;
* ``lipschitz`` (n,) m/rad: a bound on how fast that clearance can change with each joint,
  ``|c(q + dq) - c(q)| <= sum_i lipschitz_i |dq_i|`` (or (P, n), one bound per pair). Twice
  the largest distance from joint i's axis to any point of a shape it moves bounds it (both
  shapes of a pair may move; :func:`lipschitz_from_reach`);
  :class:`armplan.path.clearance.PlanClearance` gives tighter ones per pair.

**Why nothing passes between checks** (conservative advancement). Along a straight move
``q(t) = qa + t (qb - qa)``, any point of any shape moves at most ``D = sum_i lipschitz_i
|qb_i - qa_i|`` metres per unit t. At a checked t with clearance c >= margin the clearance
stays >= margin up to ``t + (c - margin) / D``; the next check is placed there. A move is
clear when the checks reach its end; it is refused when a check falls below
``margin + min_gap`` (the steps would shrink to nothing). The same holds along a cubic
piece of a spline with ``D`` from the largest |dq_i/ds| on the piece (exact: the extremes of a
quadratic). So every accepted path keeps the margin everywhere, not only at the checks, and
the number of checks adapts to the clearance (few in open space).

**Pipeline** (:func:`plan_joint_move`): the straight move first (kept if clear); else OMPL
(RRTConnect by default, ``ompl`` wheel, seeded through ``ompl.util.RNG.setSeed``) in
coordinates ``x = lipschitz * q`` (m, so the planner's metric is the motion of the body), its
states required to clear ``margin + state_slack``; every edge of its path is then proved clear
as above (an edge that is not is re-planned, at a finer resolution); armplan shortcuts the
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
from typing import Callable

import numpy as np

from armplan.errors import PlanningError

log = logging.getLogger(__name__)

ClearanceFn = Callable[[np.ndarray], np.ndarray]
"""Q (M, n) rad -> (M,) m: the smallest signed distance over the checked pairs."""

PLANNERS = ("RRTConnect", "RRT", "RRTstar", "AORRTC")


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
    planner: str = "RRTConnect"
    resolution: float = 0.02
    shortcuts: int = 12
    shortcut_batch: int = 4
    smooth: bool = True
    max_step: float | np.ndarray = 0.035
    max_checks: int = 20000
    ahead: int = 4

    def __post_init__(self) -> None:
        if self.planner not in PLANNERS:
            raise ValueError(f"planner must be one of {PLANNERS}, got {self.planner!r}")
        for k in ("margin", "state_slack", "curve_slack", "min_gap"):
            if not (math.isfinite(getattr(self, k)) and getattr(self, k) >= 0):
                raise ValueError(f"{k} must be >= 0")
        for k in ("time_budget", "resolution"):
            if not (math.isfinite(getattr(self, k)) and getattr(self, k) > 0):
                raise ValueError(f"{k} must be > 0")
        if int(self.ahead) < 1 or int(self.shortcuts) < 0:
            raise ValueError("ahead must be >= 1 and shortcuts >= 0")
        st = np.asarray(self.max_step, dtype=float)
        if not np.all(np.isfinite(st) & (st > 0)):
            raise ValueError("max_step must be > 0")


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


# --------------------------------------------------------------------------- proofs


class _OutOfTime(Exception):
    """The move's time budget ran out (raised between clearance evaluations)."""


class _Counter:
    """Counts clearance evaluations and enforces the time budget's deadline: an evaluation
    asked for after ``deadline`` (``time.perf_counter()`` s) raises :class:`_OutOfTime`, so
    that the proofs, too, stop within the budget (plus at most one batch's evaluation)."""

    def __init__(self, clearance: ClearanceFn, deadline: float, subset=None):
        self.f = clearance
        self.calls = 0
        self.deadline = deadline
        self.min_seen = math.inf
        self.stage = "while the straight move was proved"   # what the error says ran out of time
        self._subset = subset if subset is not None else getattr(clearance, "subset", None)
        if self._subset is None:
            self.subset = None
        self._stepper = getattr(clearance, "stepper", None)
        if self._stepper is None:
            self.stepper = None

    def stepper(self, pairs: np.ndarray) -> Callable[[np.ndarray], list]:
        """The clearance's ``stepper`` (see :func:`_advance`), counted and held to the
        deadline."""
        f = self._stepper(pairs)
        deadline = self.deadline

        def g(q: np.ndarray) -> list:
            if time.perf_counter() > deadline:
                raise _OutOfTime
            self.calls += 1
            return f(q)
        return g

    def subset(self, Q: np.ndarray, pairs: np.ndarray) -> np.ndarray:
        """(M, len(pairs)) the clearance of the pairs ``pairs`` only."""
        if time.perf_counter() > self.deadline:
            raise _OutOfTime
        self.calls += int(Q.shape[0])
        return self._subset(Q, pairs)

    def __call__(self, Q: np.ndarray) -> np.ndarray:
        if time.perf_counter() > self.deadline:
            raise _OutOfTime
        self.calls += int(Q.shape[0])
        c = np.asarray(self.f(Q), dtype=float)
        if c.size:
            self.min_seen = min(self.min_seen, float(c.min()))
        return c


def _excess_and_bound(clearance: ClearanceFn, Q: np.ndarray, margin: float
                      ) -> np.ndarray:
    """(M, P) clearance above the margin at Q (M, n): P = 1 for a clearance that returns the
    minimum over the pairs (M,), P pairs for one that returns every pair (M, P)."""
    c = np.asarray(clearance(Q), dtype=float)
    return (c.reshape(-1, 1) if c.ndim == 1 else c) - margin


def _lip_matrix(lipschitz: np.ndarray) -> np.ndarray:
    """(P, n): one row per pair (or a single row for a bound of the minimum)."""
    L = np.asarray(lipschitz, dtype=float)
    return L[None, :] if L.ndim == 1 else L


def _advance(point: Callable[[np.ndarray, np.ndarray], np.ndarray], D: np.ndarray,
             h: np.ndarray, clearance: ClearanceFn, margin: float, min_gap: float,
             max_checks: int, probe: int, ahead: int,
             point1: Callable[[int, float], np.ndarray] | None = None
             ) -> tuple[np.ndarray, np.ndarray]:
    """Conservative advancement of M motions at once: ``point(idx, u)`` the configurations
    (len(idx), n) of motions ``idx`` at parameters u in [0, h[idx]], D (M, P) their speed bounds
    per pair (m per unit u). Returns (clear (M,), smallest checked clearance (M,) m).

    First every pair is evaluated at both ends and ``probe`` evenly spaced interior points of
    every motion, in one call: a motion that collides fails at once, and a pair whose
    checked points' reaches (clearance above the margin over its speed bound, both ways)
    cover the whole motion is proved clear on it. Only the other pairs are advanced, and
    evaluated (``clearance.subset(Q, pairs)`` -> (M, len(pairs)), where the clearance has it;
    else every pair). Where the clearance has ``stepper(pairs)`` (-> ``f(q)``: the clearance
    of those pairs at one configuration q (n,), a list) and ``point1(i, u)`` gives motion i's
    configuration at u, each motion is then advanced alone, one check per step, in plain
    Python (a step costs a few microseconds beside coal's; numpy's per-call cost is what
    small batches pay).

    Speculation: each round checks ``ahead`` points per motion, spaced by its last step (its
    own clearance's reach); the points are accepted in order while each lies within the reach
    proved by the one before it (a point beyond it, and those after, are dropped), so a round
    advances several steps in open space for one batched clearance call."""
    M = D.shape[0]
    ok = np.ones(M, dtype=bool)
    cmin = np.full(M, np.inf)
    if M == 0:
        return ok, cmin
    J = max(int(probe), 0) + 2
    up = (np.arange(J) / (J - 1))[None, :] * h[:, None]                  # (M, J)
    ii = np.repeat(np.arange(M), J)
    ep = _excess_and_bound(clearance, point(ii, up.ravel()), margin)
    P = ep.shape[1]
    ep = ep.reshape(M, J, P)
    emin = ep.min(axis=(1, 2))
    cmin = emin + margin
    ok &= emin >= min_gap
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = np.where(D[:, None, :] > 0, np.maximum(ep, 0.0) / D[:, None, :], np.inf)
    gaps = np.diff(up, axis=1)[:, :, None]                               # (M, J-1, 1)
    need = ~np.all(rho[:, :-1] + rho[:, 1:] >= gaps, axis=1)              # (M, P)
    # the advancement starts from the first point's reach over the pairs still to prove
    u = np.minimum(np.where(need, rho[:, 0], np.inf).min(axis=1), h)
    last = u.copy()           # last step taken
    active = ok & need.any(axis=1) & (u < h)
    stepper = getattr(clearance, "stepper", None)
    if stepper is not None and point1 is not None and P > 1:
        for i in np.flatnonzero(active).tolist():
            cols = np.flatnonzero(need[i])
            f = stepper(cols)
            d = D[i, cols].tolist()       # all > 0: a pair that cannot move is proved above
            ui, hi, seen, n_chk = float(u[i]), float(h[i]), float(cmin[i]), 0
            while ui < hi:
                vals = f(point1(i, ui))
                n_chk += 1
                e = min(vals) - margin
                seen = min(seen, e + margin)
                if e < min_gap or n_chk > max_checks:
                    ok[i] = False
                    break
                ui += min((v - margin) / dk for v, dk in zip(vals, d))
            cmin[i] = seen
        return ok, cmin
    subset = getattr(clearance, "subset", None)
    count = np.zeros(M, dtype=int)
    key = None
    while active.any():
        idx = np.flatnonzero(active)
        if key is None or key.shape != idx.shape or not np.array_equal(key, idx):
            # what the round needs of the motions still going (kept while they are the same)
            key = idx
            cols = np.flatnonzero(need[idx].any(axis=0))
            needc = need[idx][:, cols][:, None, :]                        # (m, 1, c)
            Dc = D[idx][:, cols][:, None, :]
            with np.errstate(divide="ignore"):
                invD = np.where(needc & (Dc > 0), 1.0 / Dc, 0.0)          # 0: no step bound
            rows = np.arange(len(idx))
            sub = subset is not None and P > 1 and cols.size < P
        k = np.where(last[idx] > 0, ahead, 1)
        K = int(k.max())
        j = np.arange(K)[None, :]
        U = np.minimum(u[idx, None] + j * last[idx, None], h[idx, None])   # (m, K)
        use = j < k[:, None]
        Qk = point(np.repeat(idx, K), U.ravel())
        if sub:
            e = np.asarray(subset(Qk, cols), dtype=float) - margin
        else:
            e = _excess_and_bound(clearance, Qk, margin)[:, cols]
        e = e.reshape(len(idx), K, cols.size)
        emin = np.where(needc, e, np.inf).min(axis=2)                     # (m, K)
        with np.errstate(invalid="ignore"):
            sc = e * invD
        step = np.where(invD > 0, sc, np.inf).min(axis=2)
        reach = U + step                                                  # (m, K)
        # point j is usable if every point before it is, it is within the reach proved by
        # point j-1, and it keeps the gap
        within = np.ones_like(use)
        within[:, 1:] = U[:, 1:] <= reach[:, :-1]
        good = np.cumprod(use & within & (emin >= min_gap), axis=1).astype(bool)
        n_good = good.sum(axis=1)
        # a point that was in reach but fails the gap refuses the motion
        first_bad = np.where(n_good < K, n_good, K - 1)
        failed = (n_good < k) & use[rows, first_bad] & within[rows, first_bad] & \
            (emin[rows, first_bad] < min_gap) | (n_good == 0)
        last_good = np.maximum(n_good - 1, 0)
        seen = np.where(good, emin, np.inf).min(axis=1)
        cmin[idx] = np.minimum(cmin[idx], seen + margin)
        count[idx] += np.maximum(n_good, 1)
        new_u = reach[rows, last_good]
        last[idx] = np.where(n_good > 0, step[rows, last_good], last[idx])
        ok[idx[failed]] = False
        end = new_u >= h[idx]
        over = (count[idx] >= max_checks) & ~end & ~failed
        ok[idx[over]] = False
        u[idx] = np.minimum(new_u, h[idx])
        active[idx[failed | end | over]] = False
    return ok, cmin


def segments_clear(QA: np.ndarray, QB: np.ndarray, clearance: ClearanceFn,
                   lipschitz: np.ndarray, margin: float, *, min_gap: float = 1e-4,
                   max_checks: int = 20000, probe: int = 6,
                   ahead: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Prove straight joint moves QA[j] -> QB[j] (M, n) rad clear of ``margin`` (m) everywhere
    by conservative advancement (module docstring), all moves at once (batched clearance
    calls). ``clearance`` gives the minimum over the pairs (M,) with ``lipschitz`` (n,), or
    every pair (M, P) with per-pair bounds (P, n): then each step is the smallest over the
    pairs of (clearance above the margin) / (that pair's speed bound), longer than the global
    bound allows wherever the pairs that can move fast are far. Returns (clear (M,) bool,
    smallest checked clearance (M,) m). A move whose proof would need more than
    ``max_checks`` checks is reported not clear. ``probe`` evenly spaced points of every move
    are checked first, in one call: a move that collides is then refused without its proof
    creeping up to the obstacle; ``ahead``: points checked per round (see :func:`_advance`)."""
    QA = np.atleast_2d(np.asarray(QA, dtype=float))
    QB = np.atleast_2d(np.asarray(QB, dtype=float))
    dQ = QB - QA
    D = np.abs(dQ) @ _lip_matrix(lipschitz).T  # (M, P) m per unit t

    def point(i: np.ndarray, t: np.ndarray) -> np.ndarray:
        return QA[i] + t[:, None] * dQ[i]

    def point1(i: int, t: float) -> np.ndarray:
        return QA[i] + t * dQ[i]

    return _advance(point, D, np.ones(QA.shape[0]), clearance, margin, min_gap, max_checks,
                    probe, ahead, point1)


def ppoly_clear(breaks: np.ndarray, coeffs: np.ndarray, clearance: ClearanceFn,
                lipschitz: np.ndarray, margin: float, *, min_gap: float = 1e-4,
                max_checks: int = 20000, probe: int = 4,
                ahead: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Prove every piece of a cubic piecewise polynomial q(x) clear of ``margin`` (m)
    (``clearance`` and ``lipschitz`` as in :func:`segments_clear`).

    breaks (P+1,), coeffs (4, P, n) in scipy's PPoly layout (``q = sum_k c[k] (x - x_i)^(3-k)``
    on piece i). On each piece the speed bound is ``D = sum_j lipschitz_j max |dq_j/dx|`` (the
    extremes of a quadratic: its ends and its vertex), and checks advance by
    ``(c - margin) / D``. Returns (clear (P,) bool, smallest checked clearance (P,) m)."""
    x = np.asarray(breaks, dtype=float)
    c = np.asarray(coeffs, dtype=float)
    h = np.diff(x)
    a3, a2, a1 = c[0], c[1], c[2]  # (P, n): derivative 3 a3 u^2 + 2 a2 u + a1, u in [0, h]
    d0 = np.abs(a1)
    d1 = np.abs(3 * a3 * h[:, None] ** 2 + 2 * a2 * h[:, None] + a1)
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.where(a3 != 0, -a2 / (3 * a3), -1.0)
    inside = (uv > 0) & (uv < h[:, None])
    dv = np.where(inside, np.abs(3 * a3 * uv ** 2 + 2 * a2 * uv + a1), 0.0)
    V = np.maximum(np.maximum(d0, d1), dv)  # (pieces, n) rad per unit x
    D = V @ _lip_matrix(lipschitz).T          # (pieces, pairs) m per unit x

    def point(i: np.ndarray, u: np.ndarray) -> np.ndarray:
        uu = u[:, None]
        return ((c[0, i] * uu + c[1, i]) * uu + c[2, i]) * uu + c[3, i]

    ct = np.ascontiguousarray(np.moveaxis(c, 1, 0))     # (P, 4, n)

    def point1(i: int, u: float) -> np.ndarray:
        k = ct[i]
        return ((k[0] * u + k[1]) * u + k[2]) * u + k[3]

    return _advance(point, D, h, clearance, margin, min_gap, max_checks, probe, ahead, point1)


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
    from ompl import base as ob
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
    from scipy.interpolate import BSpline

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
    f = _Counter(clearance, deadline)
    try:
        return _plan_move(q_start, q_goal, lower, upper, f, lipschitz, o, name, describe,
                          is_clear, exact if exact is not None else clearance, t_start)
    except _OutOfTime:
        raise PlanningError(
            f"{name}: no path keeping the margin {1e3 * o.margin:.1f} mm was planned and "
            f"proved clear within the time budget {o.time_budget:g} s (it ran out {f.stage}, "
            f"after {f.calls} clearance checks). Options: add a waypoint that leads around "
            "the obstacle, move the waypoint, or give the move more time") from None


def _plan_move(q_start, q_goal, lower, upper, f: _Counter, lipschitz, o: MoveOptions,
               name: str, describe, is_clear, exact: ClearanceFn,
               t_start: float) -> JointMove:
    """:func:`plan_joint_move` with its counter ``f`` (which raises :class:`_OutOfTime` when
    the budget is spent)."""
    deadline = f.deadline
    qa = np.asarray(q_start, dtype=float).ravel()
    qb = np.asarray(q_goal, dtype=float).ravel()
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    lip = np.asarray(lipschitz, dtype=float)
    if not np.all(lip >= 0) or not np.all(_lip_matrix(lip).max(axis=0) > 0):
        raise ValueError("lipschitz must be >= 0 and positive for every joint")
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
        raise _OutOfTime
    c_knots = float(np.min(exact(Q)))
    total = time.perf_counter() - t_start
    return JointMove(q=Q, vertices=V, raw=raw, straight=straight, min_clearance=c_knots,
                     plan_s=times["plan"], prove_s=times["prove"],
                     shortcut_s=times["shortcut"], smooth_s=times["smooth"], total_s=total,
                     checks=f.calls, length_rad=path_length(Q), raw_length_rad=path_length(raw),
                     planner=o.planner, info={"smoothed": smoothed, "checks": checks})


def _plan_proved(qa: np.ndarray, qb: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                 f: _Counter, lip: np.ndarray, o: MoveOptions, deadline: float,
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
        raw = ompl_plan(qa, qb, lower, upper, valid, _lip_matrix(lip).max(axis=0), seconds=left,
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
