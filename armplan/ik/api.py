"""One IK entry point for every chain: closed form first, numerical fallback second.

``solve_ik`` solves one target, ``solve_ik_batch`` N targets (vectorized over the targets in
the closed-form path). Targets are tool poses in the robot base frame: position (3,) m and,
optionally, rotation (3, 3) (position only when absent). Results carry their own residuals
(FK of the returned q against the target), so a result can always be checked.

What the closed form does per chain (see :mod:`armplan.ik.analytic`):

* ``waist`` (2): eq 2 for a pose (the position follows); for a position the height fixes w2.
* ``right_arm``/``left_arm`` (5): a pose is reachable only on the set |p - L z5 - s| = d3, so
  a full pose imposes 5 of 6 components: ``priority="position"`` keeps the hand point and
  turns the hand by the smallest angle (``given_up`` says how much), ``"orientation"`` keeps
  the orientation and moves the hand point. A position leaves the swivel free: it is chosen
  for limits and closeness to the seed.
* ``right``/``left`` (7): a pose has one free joint, waist_w2, each value solved in closed
  form (2 waist_w1 roots x 4 arm branches). Search order: the seed's w2 and both limits, then
  grids of 6, 24, 96 and 480 cell centres (nearest the seed's w2 first), each only for the
  targets still unsolved, then a zoom that finds isolated feasible points (joints at their
  limits). The grid stages compute the waist roots for every (w2, target) and the arm only
  for the roots that are exact and inside the waist limits (and whose shoulder joints fit one
  sign); the 480-cell stage also scores the least violating exact root of each target it
  does not solve, where the zoom starts (the dense search, which ranks inexact roots too,
  only for targets without any exact root). The first w2 in this order with
  a solution inside the limits wins, and at it the solution nearest the seed. With a seed,
  w2 is then moved toward it on that branch: Newton steps on the chordal seed distance along
  the self-motion (finite-difference derivative of the closed form), and where they do not
  converge within _NEWTON_NEAR of the seed (or stop on an edge of the feasible set) a zoom
  of w2 over the branch instead. A single unseeded or seeded call runs the same rule on
  Python floats (fast), the batch on numpy. A position keeps the waist at the seed's and uses the arm's swivel, then tries other
  waist postures (those that put the hand point within the arm's reach first).

Success means: residuals within ``pos_tol`` (m) and ``rot_tol`` (rad) and q inside the joint
limits. For a 5-DOF full pose, success is judged on the component kept (``given_up`` reports
the other). Unreachable targets end with the closest pose found, ``success=False`` and a
``reason`` such as ``"unreachable by 0.123 m / 4.5 deg"``; nothing here raises for a
well-formed target.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from armplan.errors import InputError
from armplan.ik.analytic import (ChainModel, NotApplicable, SINGULAR_FLAG, arm_fk5, arm_frame5_all,
                                 chain_model, limit_violation, waist_frames, waist_ik,
                                 wrap_to_limits)
from armplan.ik.armpoint import (arm_base, arm_wrist_ik, nearest_hand, rotation_between,
                                 swivel_circle, swivel_q)
from armplan.ik.numeric import lm_solve, restarts, solve_numeric
from armplan.ik.pose7 import chain_pose_ik, cs_to_q, pose_branch, pose_search_scored
from armplan.ik.scalar import cs_to_q_scalar, fk_scalar, pose_scalar
from armplan.ik.search import BRANCH_SIGNS, pose_prep, pose_search_feasible, prep_take
from armplan.model.kinematics import fk_rp, rotation_angle
from armplan.model.robot import Chain

PRIORITIES = ("position", "orientation")



@dataclass
class IKResult:
    """The answer to one IK request.

    q (n,) rad, chain joint order; success (bool, see the module docstring); method
    ``"analytic"`` or ``"numeric"``; pos_err (m) and rot_err (rad): FK(q) against the target
    (rot_err 0 for a position-only target); within_limits; iterations (numerical iterations,
    or closed-form candidates evaluated); time_s (s); reason ("" on success); solutions: all
    closed-form solutions inside the limits when asked (``all_solutions=True``; for a 7-DOF
    chain those at the chosen free value); singular: flags among "waist", "shoulder",
    "elbow"; given_up: what a 5-DOF full-pose solve sacrificed and by how much ("" if
    nothing); free_parameter: the free value used (waist_w2 q in rad for a 7-DOF pose, the
    swivel angle in rad for an arm position target), else None.
    """

    q: np.ndarray
    success: bool
    method: str
    pos_err: float
    rot_err: float
    within_limits: bool
    iterations: int
    time_s: float
    reason: str = ""
    solutions: list[np.ndarray] = field(default_factory=list)
    singular: list[str] = field(default_factory=list)
    given_up: str = ""
    free_parameter: float | None = None


@dataclass
class IKBatchResult:
    """Answers to N IK requests: q (N, n) rad, success (N,), method (N,) str ("analytic" /
    "numeric"), pos_err (N,) m, rot_err (N,) rad, within_limits (N,), reason (N,) str,
    free_parameter (N,) (NaN where none), iterations (N,), time_s (s, whole batch)."""

    q: np.ndarray
    success: np.ndarray
    method: np.ndarray
    pos_err: np.ndarray
    rot_err: np.ndarray
    within_limits: np.ndarray
    reason: np.ndarray
    free_parameter: np.ndarray
    iterations: np.ndarray
    time_s: float

    def __len__(self) -> int:
        return int(self.q.shape[0])


# --------------------------------------------------------------------------- input checks

def _check_positions(P, what: str) -> np.ndarray:
    try:
        P = np.asarray(P, dtype=float)
    except (TypeError, ValueError):
        raise InputError("expected numbers", path=what) from None
    if P.ndim != 2 or P.shape[1] != 3:
        raise InputError(f"expected shape (N, 3) m, got {P.shape}", path=what)
    if not np.all(np.isfinite(P)):
        raise InputError("values must be finite numbers", path=what)
    return P


def _check_rotations(R, N: int, what: str) -> np.ndarray:
    try:
        R = np.asarray(R, dtype=float)
    except (TypeError, ValueError):
        raise InputError("expected numbers", path=what) from None
    if R.shape != (N, 3, 3):
        raise InputError(f"expected shape ({N}, 3, 3), got {R.shape}", path=what)
    if not np.all(np.isfinite(R)):
        raise InputError("values must be finite numbers", path=what)
    # |R^T R - I| (max entry) and det R, written out on the nine entries (batched 3x3
    # matmul, einsum and np.linalg.det are slow for small matrices).
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = np.ascontiguousarray(R.reshape(N, 9).T)
    err = np.abs(r0 * r0 + r3 * r3 + r6 * r6 - 1.0)
    for e in (r1 * r1 + r4 * r4 + r7 * r7 - 1.0, r2 * r2 + r5 * r5 + r8 * r8 - 1.0,
              r0 * r1 + r3 * r4 + r6 * r7, r0 * r2 + r3 * r5 + r6 * r8,
              r1 * r2 + r4 * r5 + r7 * r8):
        np.maximum(err, np.abs(e), out=err)
    det = r0 * (r4 * r8 - r5 * r7) - r1 * (r3 * r8 - r5 * r6) + r2 * (r3 * r7 - r4 * r6)
    bad = (err > 1e-6) | (det < 0)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise InputError(f"not a rotation matrix (|R^T R - I| = {err[i]:.2g}, det = "
                         f"{det[i]:.3g}) at target {i}", path=what)
    # Snap to the nearest rotation (SVD) so tiny input noise is not counted as error.
    noisy = err > 1e-13
    if np.any(noisy):
        R = R.copy()
        U, _, Vt = np.linalg.svd(R[noisy])
        R[noisy] = U @ Vt
    return R


def _check_seeds(chain: Chain, S, N: int, what: str) -> np.ndarray:
    try:
        S = np.asarray(S, dtype=float)
    except (TypeError, ValueError):
        raise InputError("expected numbers", path=what) from None
    if S.ndim == 1:
        S = np.broadcast_to(S, (N, S.shape[0]))
    if S.shape != (N, chain.n):
        raise InputError(f"chain '{chain.name}' has {chain.n} joints "
                         f"({', '.join(chain.joint_names)}); seeds have shape {S.shape}",
                         path=what)
    if not np.all(np.isfinite(S)):
        raise InputError("values must be finite numbers", path=what)
    return np.array(S)


def _weights(weights) -> tuple[float, float, float] | None:
    if weights is None:
        return None
    if isinstance(weights, Mapping):
        unknown = set(weights) - {"position", "orientation", "posture"}
        if unknown:
            raise InputError(f"unknown weight(s) {', '.join(sorted(unknown))}; expected "
                             "position, orientation, posture", path="weights")
        w = (weights.get("position", 1.0), weights.get("orientation", 1.0),
             weights.get("posture", 1e-4))
    elif isinstance(weights, Sequence) and len(weights) in (2, 3):
        w = tuple(weights) + ((1e-4,) if len(weights) == 2 else ())
    else:
        raise InputError("expected a mapping {position, orientation, posture} or 2-3 numbers",
                         path="weights")
    try:
        w = tuple(float(x) for x in w)
    except (TypeError, ValueError):
        raise InputError("weights must be numbers", path="weights") from None
    if not all(math.isfinite(x) and x >= 0 for x in w) or w[0] + w[1] == 0:
        raise InputError("weights must be finite, non-negative, position + orientation > 0",
                         path="weights")
    return w  # type: ignore[return-value]


# --------------------------------------------------------------------------- residuals

def _residuals(chain: Chain, Q: np.ndarray, P: np.ndarray, R: np.ndarray | None):
    Rq, pq = fk_rp(chain, Q)
    pe = np.linalg.norm(pq - P, axis=1)
    re = rotation_angle(Rq, R) if R is not None else np.zeros(len(P))
    return pe, re, Rq, pq


def _lin(cols, coef):
    """sum_k cols[k] * coef[k] for constant coefficients (zeros skipped, units not multiplied)."""
    acc = None
    for v, c in zip(cols, coef):
        if c == 0.0:
            continue
        t = v if c == 1.0 else (-v if c == -1.0 else v * c)
        acc = t if acc is None else acc + t
    return acc if acc is not None else 0.0 * cols[0]


@lru_cache(maxsize=64)
def _fk_cols(chain: Chain) -> tuple:
    """The DH fold of :func:`armplan.model.kinematics.fk_rp` as Python floats (noise cleaned)."""
    from armplan.model.kinematics import _plan

    def f(x):
        x = float(x)
        for v in (0.0, 1.0, -1.0):
            if abs(x - v) < 1e-15:
                return v
        return x

    return tuple((tuple(tuple(f(a[i, j]) for i in range(3)) for j in range(3)),
                  tuple(f(a[i, 3]) for i in range(3))) for a in _plan(chain).A)


def _errors(chain: Chain, Q: np.ndarray, P: np.ndarray, R: np.ndarray | None):
    """Position and rotation error (m, rad) of FK(Q) (N, n) against the targets: the DH fold
    of fk_rp on the rotation's columns as (3, N) arrays (constant factors with zero or unit
    entries skipped), then |p - P| and the angle of Rq^T R. Agrees with :func:`_residuals`
    to rounding (~1e-16)."""
    A = _fk_cols(chain)
    c, s = np.cos(Q.T), np.sin(Q.T)
    (m0, t0) = A[0]
    cols = [np.array(m0[j])[:, None] for j in range(3)]  # cols[j][i] = R[i, j]
    p = np.array(t0)[:, None]
    for i in range(Q.shape[1]):
        ci, si = c[i], s[i]
        x = cols[0] * ci + cols[1] * si
        y = cols[1] * ci - cols[0] * si
        cols = [x, y, cols[2]]
        M, t = A[i + 1]
        p = p + _lin(cols, t)
        cols = [_lin(cols, M[j]) for j in range(3)]
    d = p - P.T
    pe = np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    if R is None:
        return pe, np.zeros(P.shape[0])
    Rt = np.ascontiguousarray(R.transpose(2, 1, 0))  # Rt[j][i] = R[i, j] per target

    def dot(a, b):
        return cols[a][0] * Rt[b][0] + cols[a][1] * Rt[b][1] + cols[a][2] * Rt[b][2]

    tr = dot(0, 0) + dot(1, 1) + dot(2, 2)
    v0 = dot(2, 1) - dot(1, 2)
    v1 = dot(0, 2) - dot(2, 0)
    v2 = dot(1, 0) - dot(0, 1)
    return pe, np.arctan2(np.sqrt(v0 * v0 + v1 * v1 + v2 * v2), tr - 1.0)


def _reason(pe: float, re: float, inside: bool, has_rot: bool) -> str:
    if not inside:
        return "closest pose found is outside the joint limits"
    return f"unreachable by {pe:.3g} m" + (f" / {math.degrees(re):.3g} deg" if has_rot else "")


# --------------------------------------------------------------------------- 7-DOF pose

_ZOOM_K = 15
"""Points per level of the zoom search over the free joint."""

_ZOOM_LEVELS_VIOLATION = 13
"""Zoom levels when looking for a feasible w2: each divides the step by 7, so 13 levels
resolve an isolated feasible point (joints at their limits) to ~1e-12 rad."""


def _zoom1d(f, center: np.ndarray, half: np.ndarray, lo: float = -math.inf,
            hi: float = math.inf, levels: int = 3, group: int = 0) -> np.ndarray:
    """Vectorized 1-D zoom search over M rows: ``f(x (A, K), rows (A,)) -> key (A, K)``
    evaluates the active rows; a grid of _ZOOM_K points over [center - half, center + half]
    (clipped to [lo, hi]), then again around the best point with the grid step as the new
    half-width. With ``group`` > 0, rows come in groups of that size (one target's branches)
    and a group stops as soon as one of its rows reaches key 0. Returns the best x (M,)."""
    M = center.shape[0]
    u = np.linspace(-1.0, 1.0, _ZOOM_K)
    c, h = center.copy(), half.copy()
    act = np.arange(M)
    for _ in range(levels):
        x = np.clip(c[act, None] + h[act, None] * u, lo, hi)
        key = f(x, act)
        i = np.argmin(key, axis=1)
        r = np.arange(act.size)
        c[act] = x[r, i]
        h[act] *= 2.0 / (_ZOOM_K - 1)
        if group:
            hit = np.zeros(M // group, bool)
            hit[act[key[r, i] <= 0.0] // group] = True
            act = act[~hit[act // group]]
            if act.size == 0:
                break
    return c


def _zoom(m: ChainModel, R, P, S, B, center, half, lo: float, hi: float, what: str,
          levels: int = 3, group: int = 0, prep=None):
    """Zoom search of waist_w2 on branch B (M, 3) per row: ``what`` = "violation" (reach the
    feasible set; rows in groups of ``group`` per target stop together) or "cost" (seed
    distance among feasible points). Returns (w2, cs, feasible, cost, violation, r_waist)
    at the best point of each row. ``prep``: :func:`armplan.ik.search.pose_prep` of the
    rows (then R, P, S are not used)."""
    K = _ZOOM_K
    if prep is None:
        prep = pose_prep(m, R, P, S)

    M = center.shape[0]
    # The evaluation at each row's latest best point (_zoom1d's argmin of the same keys), kept
    # so that the result needs no second evaluation (pose_branch is row-wise: same bits).
    keep = [np.empty((M, 7, 2)), np.zeros(M, bool), np.empty(M), np.empty(M), np.empty(M)]

    def key(x, rows):
        rr = np.repeat(rows, K)
        out = pose_branch(m, None, None, None, x.ravel(), B[rr], prep[:, rr])
        f, k, v = out[1], out[2], out[3]
        kk = (np.where(f, k, 1e6 + v) if what == "cost" else v).reshape(x.shape)
        sel = np.arange(rows.size) * K + np.argmin(kk, axis=1)
        for buf, val in zip(keep, out):
            buf[rows] = val[sel]
        return kk

    c = _zoom1d(key, center, half, lo, hi, levels, group if what == "violation" else 0)
    return (c, *keep)


_W2_STAGES = (6, 24, 96, 480, "zoom")
"""After the seed's w2 and the two limits: grids of cell centres over waist_w2 (each for the
targets still unsolved), then the zoom for isolated feasible points."""


_W2_GRID_SCORED = 480
"""The grid whose least violating w2 starts the zoom."""



def _centres(lo: float, hi: float, G: int) -> np.ndarray:
    """The centres of G equal cells of [lo, hi] (never the ends, rarely the seed's 0)."""
    return lo + (np.arange(G) + 0.5) * (hi - lo) / G


def _pose7(m: ChainModel, R: np.ndarray, P: np.ndarray, seeds: np.ndarray, seeded: bool):
    """7-DOF pose search; returns (q (N, 7), feasible (N,), w2 (N,), r_waist (N,), evals)."""
    N = P.shape[0]
    lo, hi = m.lower[1], m.upper[1]
    w2s = np.clip(seeds[:, 1], lo, hi)
    # The seed's w2 and the limits first: the limits of a range this narrow (60 deg) are
    # often inside the feasible set, and a target reached with w2 at a limit may have no other
    # w2 (measure zero for a grid of cell centres).
    gridA = np.column_stack([w2s, np.full(N, lo), np.full(N, hi)])
    # Unseeded calls (or one seed for all): the same seed cos/sin and the same grids for all.
    same = not seeded or bool(np.all(seeds == seeds[:1]))
    prep = pose_prep(m, R, P, seeds, same_seed=same)
    ps = pose_search_feasible(m, R, P, seeds, gridA, prep, same_grid=same,
                                 same_seed=same)
    cs, feas, w2, score, rw = ps.cs, ps.feasible.copy(), ps.w2, ps.score, ps.r_waist
    branch = ps.branch
    spacing = np.full(N, 0.5 * (hi - lo))
    evals = np.full(N, gridA.shape[1] * 8)
    B8 = np.array([(sg, bs, be) for sg in (1.0, -1.0) for bs, be in BRANCH_SIGNS])
    # Coarse to fine: grids over w2, then (for narrow feasible sets) a zoom around the least
    # violating w2 on every branch; each stage only for the targets still unsolved.
    scored = False
    for stage in _W2_STAGES:
        todo = np.flatnonzero(~feas)
        if todo.size == 0:
            break
        if stage != "zoom":
            G = int(stage)
            cen = _centres(lo, hi, G)
            grid = cen[np.argsort(np.abs(cen[None, :] - w2s[todo, None]), axis=1)]
            if G == _W2_GRID_SCORED:
                # The compacted search that also measures, for the targets it does not solve,
                # the violation of the least violating exact waist root (the zoom's start);
                # where no root of any column is exact, the dense search (which ranks the
                # inexact roots too) for those targets.
                s2 = pose_search_feasible(m, R, P, seeds, grid, prep_take(prep, todo),
                                             same_grid=same, same_seed=same, score=True)
                lost = np.flatnonzero(~s2.feasible & ~np.isfinite(s2.score))
                if lost.size:
                    s3 = pose_search_scored(m, grid[lost], prep_take(prep, todo[lost]))
                    for name in ("cs", "score", "w2", "branch", "r_waist"):
                        getattr(s2, name)[lost] = getattr(s3, name)
                sc_ = ~s2.feasible
                u = todo[sc_]
                cs[u], w2[u], score[u] = s2.cs[sc_], s2.w2[sc_], s2.score[sc_]
                rw[u], branch[u] = s2.r_waist[sc_], s2.branch[sc_]
                spacing[u] = (hi - lo) / G
                scored = True
            else:
                s2 = pose_search_feasible(m, R, P, seeds, grid, prep_take(prep, todo),
                                             same_grid=same, same_seed=same)
            better = s2.feasible
            t = todo[better]
            cs[t], feas[t], w2[t], score[t] = s2.cs[better], s2.feasible[better], \
                s2.w2[better], s2.score[better]
            rw[t], branch[t] = s2.r_waist[better], s2.branch[better]
            spacing[t] = (hi - lo) / G
            evals[todo] += G * 8
            continue
        # The zoom starts at the least violating w2 of the 480-cell grid (the grid stages
        # above only look for feasible points: the violation is measured here, for the few
        # targets left).
        if not scored:
            cen = _centres(lo, hi, _W2_GRID_SCORED)
            grid = cen[np.argsort(np.abs(cen[None, :] - w2s[todo, None]), axis=1)]
            s2 = pose_search_scored(m, grid, prep_take(prep, todo))
            cs[todo], w2[todo], score[todo] = s2.cs, s2.w2, s2.score
            rw[todo], branch[todo] = s2.r_waist, s2.branch
            spacing[todo] = (hi - lo) / _W2_GRID_SCORED
        M = todo.size
        rep = np.repeat(todo, 8)
        x, c2, f2, k2, s2v, r2 = _zoom(m, None, None, None, np.tile(B8, (M, 1)),
                                       w2[rep], 2.0 * spacing[rep], lo, hi, "violation",
                                       levels=_ZOOM_LEVELS_VIOLATION, group=8,
                                       prep=prep_take(prep, rep))
        key = np.where(f2, k2, 1e6 + s2v).reshape(M, 8)
        j = np.argmin(key, axis=1)
        sel = np.arange(M) * 8 + j
        better = f2[sel] | (s2v[sel] < score[todo])
        t = todo[better]
        sb = sel[better]
        cs[t], feas[t], w2[t], score[t], rw[t] = c2[sb], f2[sb], x[sb], s2v[sb], r2[sb]
        branch[t] = np.tile(B8, (M, 1))[sb]
        evals[todo] += 3 * _ZOOM_K * 8
    if seeded:
        # Refine w2 toward the seed on the chosen branch: Newton steps, and where they do
        # not converge near the seed, the zoom.
        idx = np.flatnonzero(feas)
        if idx.size:
            pi_ = prep_take(prep, idx)
            k_old = pose_branch(m, None, None, None, w2[idx], branch[idx], pi_)[2]
            c_n, w_n, r_n, k_n, ok_n, ev = _newton_w2_batch(
                m, R[idx], P[idx], seeds[idx], branch[idx], cs[idx], w2[idx], rw[idx],
                k_old, spacing[idx], lo, hi, prep=pi_)
            evals[idx] += ev
            t = idx[ok_n]
            cs[t], w2[t], rw[t] = c_n[ok_n], w_n[ok_n], r_n[ok_n]
            z = ~ok_n
            idx, k_old = idx[z], k_old[z]
        if idx.size:
            x, c2, f2, k2, _, r2 = _zoom(m, None, None, None, branch[idx], w2[idx],
                                         spacing[idx], lo, hi, "cost",
                                         prep=prep_take(prep, idx))
            better = f2 & (k2 < k_old)
            t = idx[better]
            cs[t], w2[t], rw[t] = c2[better], x[better], r2[better]
            evals[idx] += 3 * _ZOOM_K * 8
    q, inside = cs_to_q(m, cs)
    return q, feas & inside, w2, rw, evals


# --------------------------------------------------------------------------- arm helpers

def _select(Q: np.ndarray, ok: np.ndarray, seeds: np.ndarray, m: ChainModel,
            extra_cost: np.ndarray | None = None):
    """Pick per target (axis 0) the candidate (axis 1) inside the limits nearest the seed;
    else the least violating. Q (N, K, n), ok (N, K) extra validity."""
    Qw, inside = wrap_to_limits(Q, m.lower, m.upper)
    good = inside & ok
    d = np.sum((Qw - seeds[:, None]) ** 2, -1)
    if extra_cost is not None:
        d = d + extra_cost
    viol = limit_violation(Qw, m.lower, m.upper) + np.where(ok, 0.0, 1e3)
    key = np.where(good, d, 1e9 + viol)
    i = np.argmin(key, axis=1)
    rows = np.arange(Q.shape[0])
    return Qw[rows, i], good[rows, i], i


def _arm_position(m: ChainModel, P: np.ndarray, seeds: np.ndarray, seeded: bool,
                  waist_q: np.ndarray | None):
    """Hand-point targets P (N, 3) on the arm (waist fixed at waist_q (N, 2) for 7-DOF).
    Returns (q (N, n), feasible (N,), swivel (N,), miss (N,))."""
    N = P.shape[0]
    RF, pF = arm_base(m, waist_q)
    RF = np.broadcast_to(RF, (N, 3, 3))
    pF = np.broadcast_to(pF, (N, 3))
    h = np.einsum("nji,nj->ni", RF, P - pF)
    G = 36
    phi = np.broadcast_to(np.linspace(-math.pi, math.pi, G, endpoint=False), (N, G)).copy()
    if seeded:
        phi = np.column_stack([_seed_swivel(m, seeds, waist_q, h), phi])
    Q, miss = swivel_q(m, h, phi, seeds, waist_q)  # (N, G, 4, n)
    K = phi.shape[1] * 4
    q, good, i = _select(Q.reshape(N, K, -1), np.ones((N, K), bool), seeds, m)
    sw = phi[np.arange(N), i // 4]
    if seeded:
        idx = np.flatnonzero(good)
        if idx.size:
            bi = i[idx] % 4
            spacing = 2 * math.pi / G

            def cost(x, rows=None):
                sub = idx if rows is None else idx[rows]
                bb = bi if rows is None else bi[rows]
                Qx, _ = swivel_q(m, h[sub], x, seeds[sub],
                                     None if waist_q is None else waist_q[sub])
                Qx = Qx[np.arange(sub.size)[:, None], np.arange(x.shape[1]), bb[:, None]]
                Qw, ins = wrap_to_limits(Qx, m.lower, m.upper)
                return np.where(ins, np.sum((Qw - seeds[sub][:, None]) ** 2, -1), 1e6)

            x = _zoom1d(cost, sw[idx], np.full(idx.size, spacing))
            kx, k0 = cost(x[:, None])[:, 0], cost(sw[idx][:, None])[:, 0]
            better = kx < k0
            if np.any(better):
                t = idx[better]
                Qx, _ = swivel_q(m, h[t], x[better][:, None], seeds[t],
                                     None if waist_q is None else waist_q[t])
                q[t] = wrap_to_limits(Qx[np.arange(t.size), 0, bi[better]], m.lower,
                                         m.upper)[0]
                sw[t] = x[better]
    return q, good, sw, miss


def _seed_swivel(m: ChainModel, seeds: np.ndarray, waist_q, h: np.ndarray) -> np.ndarray:
    """The swivel angle of the seed's elbow on each target's circle (rad)."""
    j = m.arm_start
    th = seeds[:, j:j + 5] + m.offset[j:j + 5]
    _, e = arm_fk5(th, m.d3)
    c, r, u, v, _ = swivel_circle(m, h)
    d = e - c
    return np.arctan2(np.sum(d * v, -1), np.sum(d * u, -1))


def _arm_pose(m: ChainModel, R: np.ndarray, P: np.ndarray, seeds: np.ndarray,
              priority: str):
    """5-DOF arm, full hand pose. Returns (q (N, 5), feasible (N,), solutions (N, 4, 5),
    sol_ok (N, 4), swivel (N,)); what was given up is read from the residuals."""
    N = P.shape[0]
    F = m.A[0]
    R5 = np.einsum("ji,njk->nik", F[:3, :3], R) @ m.R_tool.T
    hF = (P - F[:3, 3]) @ F[:3, :3]
    z5 = R5[:, :, 2]
    e = hF - m.L * z5
    ne = np.linalg.norm(e, axis=1)
    st = seeds + m.offset
    swivel = np.full(N, np.nan)
    if priority == "orientation":
        _, e_seed = arm_fk5(st, m.d3)
        dirn = np.where((ne > 1e-12)[:, None], e / np.maximum(ne, 1e-300)[:, None],
                        e_seed / m.d3)
        e_t = m.d3 * dirn
        th, _, _ = arm_frame5_all(R5, e_t, st)
        Q = th - m.offset
        ok = np.ones((N, 4), bool)
        q, good, _ = _select(Q, ok, seeds, m)
    else:
        # Elbow on the swivel circle of the hand point; the closest hand rotation whose z axis
        # is the forearm's: R5 = Rot(z5* -> z5(phi)) R5*, angle = angle(z5*, z5(phi)).
        c, r, u, v, miss = swivel_circle(m, hF)
        G = 72
        phi0 = np.arctan2(-np.sum(v * z5, -1), -np.sum(u * z5, -1))  # max z5 . z5*
        phi = np.column_stack([phi0, phi0[:, None] + np.linspace(-math.pi, math.pi, G,
                                                                  endpoint=False)[1:]])
        cp, sp = np.cos(phi)[..., None], np.sin(phi)[..., None]
        el = c[:, None] + r[:, None, None] * (cp * u[:, None] + sp * v[:, None])
        hh = hF if np.all(miss == 0) else nearest_hand(m, hF, c)
        zz = hh[:, None] - el
        zz /= np.maximum(np.linalg.norm(zz, axis=-1, keepdims=True), 1e-300)
        Rm = rotation_between(np.broadcast_to(z5[:, None], zz.shape), zz)
        R5c = Rm @ R5[:, None]
        ang = np.arctan2(np.linalg.norm(np.cross(zz, z5[:, None]), axis=-1),
                         np.sum(zz * z5[:, None], -1))
        th, _, _ = arm_frame5_all(R5c, el, np.broadcast_to(st[:, None], el.shape[:2] + (5,)))
        Q = (th - m.offset).reshape(N, -1, 5)
        ok = np.ones(Q.shape[:2], bool)
        angK = np.repeat(ang, 4, axis=1)
        # Orientation error first, then the seed distance: among the candidates inside the
        # limits, keep those within 1e-12 rad of the smallest error.
        _, ins = wrap_to_limits(Q, m.lower, m.upper)
        best = np.min(np.where(ins, angK, np.inf), axis=1, keepdims=True)
        extra = np.where(angK <= best + 1e-12, 0.0, 1e6 * (1.0 + angK))
        q, good, i = _select(Q, ok, seeds, m, extra_cost=extra)
        swivel = phi[np.arange(N), i // 4]
        th = th[:, 0]
    sols = wrap_to_limits(th - m.offset, m.lower, m.upper)
    return q, good, sols[0], sols[1], swivel


# --------------------------------------------------------------------------- dispatch

def _analytic(chain: Chain, m: ChainModel, P: np.ndarray, R: np.ndarray | None,
              seeds: np.ndarray, seeded: bool, priority: str) -> dict:
    """Closed-form solve of N targets; returns q, feasible (closed-form believes it met the
    target within the limits), free, evals, flags, solutions per target."""
    N = P.shape[0]
    out = {"free": np.full(N, np.nan), "solutions": None, "r_waist": None,
           "evals": np.zeros(N, int)}
    if m.kind == "waist_arm" and R is not None:
        q, feas, w2, rw, ev = _pose7(m, R, P, seeds, seeded)
        out.update(q=q, feasible=feas, free=w2, r_waist=rw, evals=ev)
    elif m.kind == "waist_arm":
        wq = np.clip(seeds[:, :2], m.lower[:2], m.upper[:2])
        q, good, sw, miss = _arm_position(m, P, seeds, seeded, wq)
        good = good & (miss <= 0)
        todo = np.flatnonzero(~good)
        if todo.size:
            # Other waist postures from a 5 x 5 grid: those that put the hand point inside
            # the arm's reach shell, nearest the seed's waist first, a few at a time.
            g1 = np.linspace(m.lower[0], m.upper[0], 5)
            g2 = np.linspace(m.lower[1], m.upper[1], 5)
            W = np.array([(a, b) for a in g1 for b in g2])
            _, S = waist_frames(m, W + m.offset[:2])  # shoulder points (25, 3)
            D = np.linalg.norm(P[todo, None, :] - S[None], axis=-1)
            reach = (D >= abs(m.d3 - m.L) + 1e-9) & (D <= m.d3 + m.L - 1e-9)
            dw = np.sum((W[None] - seeds[todo, None, :2]) ** 2, -1)
            order = np.argsort(np.where(reach, dw, np.inf), axis=1)
            for chunk in (slice(0, 3), slice(3, 25)):
                rem = np.flatnonzero(~good[todo])
                if rem.size == 0:
                    break
                idx = todo[rem]
                cols = order[rem, chunk]
                ok_c = reach[rem[:, None], cols]
                M, K = cols.shape
                Pt = np.repeat(P[idx], K, axis=0)
                St = np.repeat(seeds[idx], K, axis=0)
                Wt = W[cols.ravel()]
                q2, g2_, sw2, miss2 = _arm_position(m, Pt, St, False, Wt)
                g2_ = g2_ & (miss2 <= 0) & ok_c.ravel()
                d = np.where(g2_, np.sum((q2 - St) ** 2, -1), np.inf).reshape(M, K)
                k = np.argmin(d, axis=1)
                hit = np.isfinite(d[np.arange(M), k])
                sel = np.arange(M) * K + k
                q[idx[hit]] = q2[sel[hit]]
                sw[idx[hit]] = sw2[sel[hit]]
                good[idx[hit]] = True
                out["evals"][idx] += K * 36 * 4
        out.update(q=q, feasible=good, free=sw)
        out["evals"] += 36 * 4
    elif m.kind == "arm" and R is not None:
        q, good, sols, sol_ok, sw = _arm_pose(m, R, P, seeds, priority)
        out.update(q=q, feasible=good, solutions=(sols, sol_ok), free=sw)
        out["evals"] += 4 if priority == "orientation" else 72 * 4
    elif m.kind == "arm":
        q, good, sw, miss = _arm_position(m, P, seeds, seeded, None)
        out.update(q=q, feasible=good & (miss <= 0), free=sw)
        out["evals"] += 36 * 4
    else:  # waist
        q = np.zeros((N, 2))
        feas = np.zeros(N, bool)
        flags = []
        for i in range(N):
            T = None
            if R is not None:
                T = np.eye(4)
                T[:3, :3], T[:3, 3] = R[i], P[i]
            sols, fl = waist_ik(chain, T=T, position=None if R is not None else P[i],
                                   seed=seeds[i])
            Qs = np.array(sols)
            qs, good, _ = _select(Qs[None], np.ones((1, len(sols)), bool), seeds[i:i + 1], m)
            q[i], feas[i] = qs[0], good[0]
            flags.append(fl)
        out.update(q=q, feasible=feas, waist_flags=flags)
        out["evals"] += 2
    return out


def _flags(m: ChainModel, q: np.ndarray, r_waist: float | None, extra=()) -> list[str]:
    flags = set(extra)
    if m.kind in ("arm", "waist_arm"):
        j = m.arm_start
        th = q[j:j + 5] + m.offset[j:j + 5]
        if abs(math.sin(th[1])) < SINGULAR_FLAG:
            flags.add("shoulder")
        if abs(math.sin(th[3])) < SINGULAR_FLAG:
            flags.add("elbow")
    if r_waist is not None and np.isfinite(r_waist) and r_waist < 1e-9:
        flags.add("waist")
    return sorted(flags)


def _solve(chain: Chain, P: np.ndarray, R: np.ndarray | None, seeds: np.ndarray,
           seeded: bool, priority: str, pos_tol: float, rot_tol: float,
           numeric_fallback: bool, weights):
    """Shared core of solve_ik and solve_ik_batch."""
    N = P.shape[0]
    w = _weights(weights)
    method = np.array(["analytic"] * N, dtype=object)
    iters = np.zeros(N, int)
    try:
        m = chain_model(chain)
    except NotApplicable:
        m = None
    res: dict = {}
    if m is not None and w is None:
        res = _analytic(chain, m, P, R, seeds, seeded, priority)
        q = res["q"]
        iters = res["evals"]
    else:
        q = np.clip(seeds, chain.lower, chain.upper)
        method[:] = "numeric"
    pe, re = _errors(chain, q, P, R)
    inside = chain.within_limits(q)
    five_pose = m is not None and m.kind == "arm" and R is not None and w is None
    if five_pose:  # judged on the component kept
        ok = inside & ((pe <= pos_tol) if priority == "position" else (re <= rot_tol))
    else:
        ok = inside & (pe <= pos_tol) & ((re <= rot_tol) if R is not None else True)
    if m is None or w is not None:
        ok[:] = False
    need = np.flatnonzero(~ok)
    if (numeric_fallback or w is not None) and need.size:
        wts = w if w is not None else (1.0, 1.0, 1e-4)
        if five_pose:
            wts = (1.0, 1e-3, 1e-4) if priority == "position" else (1e-3, 1.0, 1e-4)
        qn, pen, ren, itn = _numeric_many(chain, P[need], None if R is None else R[need],
                                          seeds[need], q[need], wts, pos_tol, rot_tol)
        insn = chain.within_limits(qn)
        if five_pose:
            okn = insn & ((pen <= pos_tol) if priority == "position" else (ren <= rot_tol))
        else:
            okn = insn & (pen <= pos_tol) & ((ren <= rot_tol) if R is not None else True)
        # Keep the numeric answer where it succeeds, or where it is closer than the analytic
        # one (or where no analytic answer exists).
        cur = wts[0] * pe[need] + (wts[1] * re[need] if R is not None else 0.0)
        new = wts[0] * pen + (wts[1] * ren if R is not None else 0.0)
        ins_a = inside[need]
        take = okn | (method[need] == "numeric") | (~ok[need] & (
            (insn & ~ins_a) | ((insn == ins_a) & (new < cur - 1e-12))))
        t = need[take]
        q[t], pe[t], re[t], inside[t], ok[t] = qn[take], pen[take], ren[take], insn[take], \
            okn[take]
        method[t] = "numeric"
        iters[t] = itn[take]
    reasons = np.array([""] * N, dtype=object)
    for i in np.flatnonzero(~ok):
        reasons[i] = _reason(float(pe[i]), float(re[i]), bool(inside[i]), R is not None)
    return dict(q=q, ok=ok, method=method, pe=pe, re=re, inside=inside, iters=iters,
                reasons=reasons, model=m, res=res)


_FEW_NUMERIC = 4
"""Targets up to which the numerical fallback runs per target (CasADi) rather than batched."""

_IPOPT_NEAR_M = 0.02
_IPOPT_NEAR_RAD = 0.05


def _numeric_many(chain: Chain, P, R, seeds, q_an, wts, pos_tol, rot_tol):
    """Numerical fallback for M targets: up to _FEW_NUMERIC targets one at a time through
    :func:`solve_numeric` (CasADi LM from the seed and the closed form's answer, then the
    restarts, then IPOPT); more in one vectorized numpy LM over targets x starts, then
    :func:`solve_numeric` per target for what LM left unsolved near the target."""
    M, n = seeds.shape
    if M <= _FEW_NUMERIC:
        q = np.empty((M, n))
        pe_b, re_b, iters = np.empty(M), np.zeros(M), np.zeros(M, int)
        for k in range(M):
            r = solve_numeric(chain, P[k], None if R is None else R[k], seeds[k],
                              weights=wts, pos_tol=pos_tol, rot_tol=rot_tol,
                              extra_starts=[q_an[k]])
            q[k], pe_b[k], re_b[k], iters[k] = r.q, r.pos_err, r.rot_err, r.iterations
        return q, pe_b, re_b, iters
    base = restarts(chain)
    starts = np.concatenate([seeds[:, None], q_an[:, None],
                             np.broadcast_to(base, (M,) + base.shape)], 1)  # (M, S, n)
    S = starts.shape[1]
    Q, pe, re, it = lm_solve(chain, np.repeat(P, S, 0), None if R is None else np.repeat(R, S, 0),
                             starts.reshape(-1, n), np.repeat(seeds, S, 0), weights=wts,
                             pos_tol=pos_tol, rot_tol=rot_tol,
                             groups=np.repeat(np.arange(M), S))
    Q, pe, re = Q.reshape(M, S, n), pe.reshape(M, S), re.reshape(M, S)
    conv = (pe <= pos_tol) & ((re <= rot_tol) if R is not None else True)
    key = np.where(conv, np.sum((Q - seeds[:, None]) ** 2, -1),
                   1e6 + wts[0] * pe + (wts[1] * re if R is not None else 0.0))
    i = np.argmin(key, axis=1)
    rows = np.arange(M)
    q, pe_b, re_b = Q[rows, i], pe[rows, i], re[rows, i]
    iters = np.full(M, it)
    # IPOPT where LM stalled near the target; far misses are unreachable targets, for which
    # the LM result (the best of all starts) already is the closest pose.
    near = (pe_b <= _IPOPT_NEAR_M) & ((re_b <= _IPOPT_NEAR_RAD) if R is not None else True)
    for k in np.flatnonzero(~conv[rows, i] & near):
        r = solve_numeric(chain, P[k], None if R is None else R[k], seeds[k],
                          weights=wts, pos_tol=pos_tol, rot_tol=rot_tol,
                          extra_starts=[q[k], q_an[k]])
        if wts[0] * r.pos_err + wts[1] * r.rot_err < wts[0] * pe_b[k] + wts[1] * re_b[k]:
            q[k], pe_b[k], re_b[k] = r.q, r.pos_err, r.rot_err
        iters[k] += r.iterations
    return q, pe_b, re_b if R is not None else np.zeros(M), iters


# --------------------------------------------------------------------------- public API

def solve_ik(chain: Chain, position, rotation=None, seed=None, *, all_solutions: bool = False,
             priority: str = "position", pos_tol: float = 1e-6, rot_tol: float = 1e-6,
             numeric_fallback: bool = True, weights=None) -> IKResult:
    """Inverse kinematics of ``chain`` for one tool target.

    position (3,) m and rotation (3, 3) (or None: position only) of the tool frame in the
    robot base frame; seed (n,) rad, the configuration to stay near (default: home, q = 0,
    clipped into the limits). ``priority`` ("position" or "orientation") decides what a 5-DOF
    arm keeps of a full pose. ``pos_tol`` m, ``rot_tol`` rad: success tolerances.
    ``numeric_fallback``: try the numerical solver when the closed form has no solution
    inside the limits. ``weights``: ``{"position": 1/m, "orientation": 1, "posture": 1/rad}``
    (or 2-3 numbers): solve the weighted least squares numerically instead of the closed form.
    Never raises for a well-formed target (InputError for malformed input).
    """
    t0 = time.perf_counter()
    if rotation is not None and weights is None and priority in PRIORITIES:
        fast = _fast_pose7(chain, position, rotation, seed, all_solutions, pos_tol, rot_tol,
                           t0)
        if fast is not None:
            return fast
    if priority not in PRIORITIES:
        raise InputError(f"priority must be one of {', '.join(PRIORITIES)}, got '{priority}'",
                         path="priority")
    P = _check_positions(np.asarray(position, dtype=float).reshape(1, -1)
                         if np.size(position) == 3 else position, "position")
    R = None if rotation is None else _check_rotations(np.asarray(rotation, dtype=float)
                                                        .reshape(1, 3, 3)
                                                        if np.size(rotation) == 9 else rotation,
                                                        1, "rotation")
    seeded = seed is not None
    seeds = _check_seeds(chain, seed if seeded else np.clip(np.zeros(chain.n), chain.lower,
                                                             chain.upper), 1, "seed")
    out = _solve(chain, P, R, seeds, seeded, priority, pos_tol, rot_tol, numeric_fallback,
                 weights)
    q = out["q"][0]
    m, res = out["model"], out["res"]
    sols: list[np.ndarray] = []
    free = None
    flags_extra: list[str] = []
    given = ""
    rw = None
    if res:
        f = res["free"][0]
        free = None if not np.isfinite(f) or out["method"][0] != "analytic" else float(f)
        if res.get("r_waist") is not None:
            rw = float(res["r_waist"][0])
        if res.get("waist_flags"):
            flags_extra = res["waist_flags"][0]
        if all_solutions:
            sols = _all_solutions(chain, m, res, P, R, seeds, q)
    if m is not None and m.kind == "arm" and R is not None and weights is None:
        # What a 5-DOF full-pose solve gave up: the residual of the component not kept.
        pe, re = float(out["pe"][0]), float(out["re"][0])
        if priority == "position" and re > rot_tol:
            given = f"orientation by {math.degrees(re):.3g} deg (position kept)"
        elif priority == "orientation" and pe > pos_tol:
            given = f"position by {pe:.3g} m (orientation kept)"
    flags = _flags(m, q, rw, flags_extra) if m is not None else []
    return IKResult(q=q, success=bool(out["ok"][0]), method=str(out["method"][0]),
                    pos_err=float(out["pe"][0]), rot_err=float(out["re"][0]),
                    within_limits=bool(out["inside"][0]), iterations=int(out["iters"][0]),
                    time_s=time.perf_counter() - t0, reason=str(out["reasons"][0]),
                    solutions=sols, singular=flags, given_up=given, free_parameter=free)


@lru_cache(maxsize=64)
def _fast_setup(chain: Chain):
    """Per-chain constants of the scalar 7-DOF path: the model (or None), the home seed and
    the w2 stages (seed's w2 and the limits, then cell centres nearest the seed first)."""
    try:
        m = chain_model(chain)
    except NotApplicable:
        return None
    if m.kind != "waist_arm":
        return None
    seed = np.clip(np.zeros(chain.n), chain.lower, chain.upper)
    lo, hi = float(m.lower[1]), float(m.upper[1])
    stages = [[float(seed[1]), lo, hi]]
    for G in _W2_STAGES[:2]:
        cen = _centres(lo, hi, int(G))
        stages.append(cen[np.argsort(np.abs(cen - seed[1]))].tolist())
    th = seed + m.offset
    j = m.arm_start
    return m, seed, seed.tolist(), stages, (np.cos(th).tolist(), np.sin(th).tolist()), j


_NEWTON_H = 1e-6
"""rad: the step in waist_w2 of the finite difference that gives the self-motion direction."""

_NEWTON_BISECT = 6
"""Bisections of a Newton step that leaves the feasible set."""

_NEWTON_ITERS = 5
"""Newton steps of waist_w2 toward the seed (seeded 7-DOF poses) at most."""

_NEWTON_CONV = 1e-3
"""rad: a Newton step of waist_w2 this small ends the iteration as converged (Newton's error
after it is of order its square, below the zoom's resolution of ~1.5e-3 rad)."""

_NEWTON_DROP = 1e-7
"""...and lowered the chordal cost by at most this much (a small step with a large drop is
a steep valley, e.g. near a singular arm, where the iteration goes on)."""

_NEWTON_TOL = 1e-9
"""rad: a Newton step this small is not taken (already at the minimum)."""

_NEWTON_NEAR = 0.05
"""Chordal cost sum(1 - cos(theta - theta_seed)) below which a converged Newton result is
taken without the zoom's scan of the whole branch (about 0.12 rad per joint, RMS)."""


def _newton_dir(cs0, cs1, sc, ss, h: float):
    """Gradient and Gauss-Newton curvature of the chordal seed cost sum(1 - cos(theta -
    theta_seed)) along the self-motion, from the closed-form solutions cs0 at w2 and cs1 at
    w2 + h on one branch (7 (cos, sin) pairs each; sc, ss the seed's)."""
    g = hh = 0.0
    for (c0, s0), (c1, s1), a, b in zip(cs0, cs1, sc, ss):
        v = math.atan2(s1 * c0 - c1 * s0, c1 * c0 + s1 * s0) / h
        g += (s0 * a - c0 * b) * v      # sin(theta - theta_seed) * dtheta/dw2
        hh += (c0 * a + s0 * b) * v * v  # cos(theta - theta_seed) * (dtheta/dw2)^2
    return g, hh


def _newton_w2_scalar(m, Rl, pl, seed_l, seed_cs, branch, cs, w2, r_waist, cost, lo, hi,
                      max_step):
    """Newton steps of waist_w2 on one branch toward the seed: the minimum of the chordal
    cost along the self-motion (derivative by a finite difference of the closed form,
    Gauss-Newton curvature). A step is kept only if the closed form at the new w2 is exact,
    inside the limits and nearer the seed; a step that leaves the feasible set is bisected
    _NEWTON_BISECT times toward it (the optimum is then on the set's edge). Returns (cs, w2,
    r_waist, cost, converged (and within _NEWTON_NEAR of the seed), evals)."""
    sc, ss = seed_cs
    evals = 0
    conv = False
    for _ in range(_NEWTON_ITERS):
        h = _NEWTON_H if w2 + _NEWTON_H <= hi else -_NEWTON_H
        r1 = pose_scalar(m, Rl, pl, seed_l, [[w2 + h]], seed_cs, branch)
        evals += 1
        if r1 is None:
            h = -h
            r1 = pose_scalar(m, Rl, pl, seed_l, [[w2 + h]], seed_cs, branch)
            evals += 1
            if r1 is None:
                break
        g, hh = _newton_dir(cs, r1[0], sc, ss, h)
        if not hh > 0.0:
            break
        d = max(-max_step, min(max_step, -g / hh))
        x = min(max(w2 + d, lo), hi)
        if abs(x - w2) <= _NEWTON_TOL:
            conv = True
            break
        r2 = pose_scalar(m, Rl, pl, seed_l, [[x]], seed_cs, branch)
        evals += 1
        if r2 is None:
            # The step left the feasible set: bisect [w2, x] for its edge.
            a, b, best = w2, x, None
            for _b in range(_NEWTON_BISECT):
                mid = 0.5 * (a + b)
                rm = pose_scalar(m, Rl, pl, seed_l, [[mid]], seed_cs, branch)
                evals += 1
                if rm is None:
                    b = mid
                else:
                    a, best = mid, rm
            if best is None or not best[5] <= cost:
                break
            # On an edge of the feasible set (to within |d| / 2^_NEWTON_BISECT): the set may
            # go on beyond a gap, so this is not taken as converged (the zoom decides).
            cs, w2, r_waist, cost = best[0], a, best[3], best[5]
            break
        if not r2[5] <= cost:
            break
        conv = abs(x - w2) <= _NEWTON_CONV and cost - r2[5] <= _NEWTON_DROP
        cs, w2, r_waist, cost = r2[0], x, r2[3], r2[5]
        if conv:
            break
    return cs, w2, r_waist, cost, conv and cost <= _NEWTON_NEAR, evals * 8


def _newton_w2_batch(m, R, P, S, branch, cs, w2, rw, cost, max_step, lo, hi, prep=None):
    """:func:`_newton_w2_scalar` for N targets at once (numpy, the same steps and tests).
    Returns (cs, w2, r_waist, cost, converged near the seed, evals) per target."""
    cs, w2, rw, cost = cs.copy(), w2.copy(), rw.copy(), cost.copy()
    N = w2.shape[0]
    th = S + m.offset
    sc, ss = np.cos(th), np.sin(th)
    act = np.ones(N, bool)
    conv = np.zeros(N, bool)
    evals = np.zeros(N, int)
    if prep is None:
        prep = pose_prep(m, R, P, S)

    def ev(rows, x):
        evals[rows] += 8
        c, f, k, _, r = pose_branch(m, None, None, None, x, branch[rows], prep[:, rows])
        return c, f, k, r

    for _ in range(_NEWTON_ITERS):
        a = np.flatnonzero(act)
        if a.size == 0:
            break
        h = np.where(w2[a] + _NEWTON_H <= hi, _NEWTON_H, -_NEWTON_H)
        c1, f1, _, _ = ev(a, w2[a] + h)
        if not f1.all():
            b = ~f1
            h[b] = -h[b]
            c1b, f1b, _, _ = ev(a[b], w2[a[b]] + h[b])
            c1[b], f1[b] = c1b, f1b
        c0 = cs[a]
        v = np.arctan2(c1[..., 1] * c0[..., 0] - c1[..., 0] * c0[..., 1],
                       c1[..., 0] * c0[..., 0] + c1[..., 1] * c0[..., 1]) / h[:, None]
        g = np.sum((c0[..., 1] * sc[a] - c0[..., 0] * ss[a]) * v, 1)
        hh = np.sum((c0[..., 0] * sc[a] + c0[..., 1] * ss[a]) * v * v, 1)
        good = f1 & (hh > 0.0)
        act[a[~good]] = False
        a, g, hh = a[good], g[good], hh[good]
        d = np.clip(-g / hh, -max_step[a], max_step[a])
        x = np.clip(w2[a] + d, lo, hi)
        still = np.abs(x - w2[a]) <= _NEWTON_TOL
        conv[a[still]] = True
        act[a[still]] = False
        a, x = a[~still], x[~still]
        if a.size == 0:
            continue
        c2, f2, k2, r2 = ev(a, x)
        # Steps that left the feasible set: bisect [w2, x] for its edge.
        out = np.flatnonzero(~f2)
        if out.size:
            o = a[out]
            lo_b, hi_b = w2[o].copy(), x[out].copy()
            bc, bk, br = cs[o].copy(), np.full(o.size, np.inf), rw[o].copy()
            for _b in range(_NEWTON_BISECT):
                mid = 0.5 * (lo_b + hi_b)
                cm, fm, km, rm = ev(o, mid)
                lo_b = np.where(fm, mid, lo_b)
                hi_b = np.where(fm, hi_b, mid)
                bc[fm], bk[fm], br[fm] = cm[fm], km[fm], rm[fm]
            take = bk <= cost[o]
            t = o[take]
            cs[t], w2[t], rw[t], cost[t] = bc[take], lo_b[take], br[take], bk[take]
            act[o] = False
        ins = np.flatnonzero(f2)
        if ins.size:
            i_ = a[ins]
            down = k2[ins] <= cost[i_]
            act[i_[~down]] = False
            t = i_[down]
            xs = x[ins][down]
            small = (np.abs(xs - w2[t]) <= _NEWTON_CONV) & \
                (cost[t] - k2[ins][down] <= _NEWTON_DROP)
            cs[t], w2[t], rw[t], cost[t] = c2[ins][down], xs, r2[ins][down], k2[ins][down]
            conv[t[small]] = True
            act[t[small]] = False
    return cs, w2, rw, cost, conv & (cost <= _NEWTON_NEAR), evals


def _fast_pose7(chain: Chain, position, rotation, seed_in, all_solutions: bool,
                pos_tol: float, rot_tol: float, t0: float) -> IKResult | None:
    """A single 7-DOF pose on Python floats (:func:`armplan.ik.scalar.pose_scalar`), with
    the batch's search rule (seeded: then the batch's Newton steps, or zoom, of waist_w2
    toward the seed on the branch found). None when the general path must decide (malformed input, no
    closed-form solution in the first stages, a miss of the tolerances)."""
    setup = _fast_setup(chain)
    if setup is None:
        return None
    m, seed, seed_l, stages, seed_cs, j = setup
    if seed_in is not None:
        try:
            sq = np.asarray(seed_in, dtype=float)
        except (TypeError, ValueError):
            return None
        if sq.shape != (chain.n,) or not np.isfinite(sq).all():
            return None
        seed = sq
        seed_l = sq.tolist()
        th = sq + m.offset
        seed_cs = (np.cos(th).tolist(), np.sin(th).tolist())
        lo, hi = float(m.lower[1]), float(m.upper[1])
        w2s = min(max(seed_l[1], lo), hi)
        stages = [[w2s, lo, hi]]  # the grids after it only when needed (below)
    try:
        p = np.asarray(position, dtype=float)
        R = np.asarray(rotation, dtype=float)
    except (TypeError, ValueError):
        return None
    if p.shape != (3,) or R.shape != (3, 3):
        return None
    Rl = R.ravel().tolist()
    pl = p.tolist()
    if not all(map(math.isfinite, Rl + pl)):
        return None
    a0, a1, a2, b0, b1, b2, c0, c1, c2 = Rl
    # Orthonormal with det +1 (else the general path checks, snaps or refuses it).
    if max(abs(a0 * a0 + b0 * b0 + c0 * c0 - 1), abs(a1 * a1 + b1 * b1 + c1 * c1 - 1),
           abs(a2 * a2 + b2 * b2 + c2 * c2 - 1), abs(a0 * a1 + b0 * b1 + c0 * c1),
           abs(a0 * a2 + b0 * b2 + c0 * c2), abs(a1 * a2 + b1 * b2 + c1 * c2)) > 1e-13 or \
            a0 * (b1 * c2 - b2 * c1) - a1 * (b0 * c2 - b2 * c0) + a2 * (b0 * c1 - b1 * c0) < 0:
        return None
    found = pose_scalar(m, Rl, pl, seed_l, stages, seed_cs)
    if found is None and len(stages) == 1:
        w2s = stages[0][0]
        lo, hi = float(m.lower[1]), float(m.upper[1])
        for G in _W2_STAGES[:2]:
            cen = _centres(lo, hi, int(G))
            stages.append(cen[np.argsort(np.abs(cen - w2s))].tolist())
        found = pose_scalar(m, Rl, pl, seed_l, stages[1:], seed_cs)
        if found is not None:
            found = (*found[:4], found[4] + 3 * 8, found[5])
    if found is None:
        return None
    cs, w2, branch, r_waist, evals, cost = found
    done = False
    if seed_in is not None:
        stage = next(i for i, st_ in enumerate(stages) if w2 in st_)
        half = 0.5 * (m.upper[1] - m.lower[1]) if stage == 0 else \
            (m.upper[1] - m.lower[1]) / float(_W2_STAGES[stage - 1])
        nt = _newton_w2_scalar(m, Rl, pl, seed_l, seed_cs, branch, cs, w2, r_waist, cost,
                               float(m.lower[1]), float(m.upper[1]), half)
        evals += nt[5]
        if nt[4]:  # converged near the seed: the zoom is not needed
            cs, w2, r_waist, cost = nt[:4]
            done = True
    if seed_in is not None and not done:
        half = 0.5 * (m.upper[1] - m.lower[1]) if stage == 0 else \
            (m.upper[1] - m.lower[1]) / float(_W2_STAGES[stage - 1])
        lo, hi = float(m.lower[1]), float(m.upper[1])

        def f(x):
            r = pose_scalar(m, Rl, pl, seed_l, [[x]], seed_cs, branch)
            return (math.inf, None) if r is None else (r[5], r)

        # The batch's zoom (see _zoom1d), point for point.
        u = np.linspace(-1.0, 1.0, _ZOOM_K).tolist()
        zc, zh = w2, half
        best_r = None
        for _ in range(3):
            xs = [min(max(zc + zh * t, lo), hi) for t in u]
            keys = [f(x) for x in xs]
            ib = min(range(len(xs)), key=lambda k: keys[k][0])
            zc, zh = xs[ib], zh * (2.0 / (_ZOOM_K - 1))
            best_r = keys[ib]
        evals += 3 * _ZOOM_K * 8
        if best_r is not None and best_r[1] is not None and best_r[0] < cost:
            cs, w2, _, r_waist, _, cost = best_r[1]
    q, inside = cs_to_q_scalar(m, cs)
    Rq, pq = fk_scalar(chain, q)
    pe = math.sqrt((pq[0] - p[0]) ** 2 + (pq[1] - p[1]) ** 2 + (pq[2] - p[2]) ** 2)
    # Angle of Rq^T R.
    g0, g1, g2, g3, g4, g5, g6, g7, g8 = Rq
    d00 = g0 * a0 + g3 * b0 + g6 * c0
    d11 = g1 * a1 + g4 * b1 + g7 * c1
    d22 = g2 * a2 + g5 * b2 + g8 * c2
    d01 = g0 * a1 + g3 * b1 + g6 * c1
    d10 = g1 * a0 + g4 * b0 + g7 * c0
    d02 = g0 * a2 + g3 * b2 + g6 * c2
    d20 = g2 * a0 + g5 * b0 + g8 * c0
    d12 = g1 * a2 + g4 * b2 + g7 * c2
    d21 = g2 * a1 + g5 * b1 + g8 * c1
    vee = math.sqrt((d21 - d12) ** 2 + (d02 - d20) ** 2 + (d10 - d01) ** 2)
    re = math.atan2(0.5 * vee, 0.5 * (d00 + d11 + d22 - 1.0))
    if not (inside and pe <= pos_tol and re <= rot_tol):
        return None
    qa = np.array(q)
    sols = []
    if all_solutions:
        sols = _all_solutions(chain, m, {"free": np.array([w2])}, p[None], R[None],
                              seed[None], qa)
    flags = []
    if r_waist < 1e-9:
        flags.append("waist")
    # |sin theta_2|, |sin theta_4| of the arm (the pairs in cs are unit).
    if abs(cs[j + 3][1]) < SINGULAR_FLAG:
        flags.append("elbow")
    if abs(cs[j + 1][1]) < SINGULAR_FLAG:
        flags.append("shoulder")
    return IKResult(q=qa, success=True, method="analytic", pos_err=pe, rot_err=re,
                    within_limits=True, iterations=evals, time_s=time.perf_counter() - t0,
                    solutions=sols, singular=sorted(flags), free_parameter=w2)




def _all_solutions(chain, m, res, P, R, seeds, q) -> list[np.ndarray]:
    """Closed-form solutions inside the limits at the free value used (deduplicated)."""
    cands = []
    if m.kind == "waist_arm" and R is not None:
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R[0], P[0]
        Q, exact, inside = chain_pose_ik(chain, T, res["free"][0], seeds[0])
        cands = [Q[i] for i in range(8) if exact[i] and inside[i]]
    elif m.kind == "arm" and R is not None:
        sols, ok = res["solutions"]
        cands = [sols[0, i] for i in range(4) if ok[0, i]]
    elif m.kind in ("arm", "waist_arm") and np.isfinite(res["free"][0]):
        Q, miss, inside = arm_wrist_ik(chain, P[0], res["free"][0], seed=seeds[0],
                                          waist_q=q[:2] if m.kind == "waist_arm" else None)
        cands = [Q[0, i] for i in range(4) if inside[0, i]] if miss == 0 else []
    elif m.kind == "waist":
        T = None
        if R is not None:
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = R[0], P[0]
        sols, _ = waist_ik(chain, T=T, position=None if R is not None else P[0],
                              seed=seeds[0])
        cands = [s for s in sols if chain.within_limits(s)]
    out: list[np.ndarray] = []
    for c in cands:
        pe, re, _, _ = _residuals(chain, c[None], P, R)
        if pe[0] > 1e-6 or re[0] > 1e-6:
            continue
        if all(np.max(np.abs(c - o)) > 1e-9 for o in out):
            out.append(c)
    return out


def solve_ik_batch(chain: Chain, positions, rotations=None, seeds=None, *,
                   priority: str = "position", pos_tol: float = 1e-6, rot_tol: float = 1e-6,
                   numeric_fallback: bool = True, weights=None,
                   all_solutions: bool = False) -> IKBatchResult:
    """Inverse kinematics of ``chain`` for N tool targets at once (vectorized over targets).

    positions (N, 3) m, rotations (N, 3, 3) or None (position only), seeds (N, n) or (n,)
    rad or None (home); other arguments as :func:`solve_ik` (``all_solutions`` is accepted
    for a common signature and ignored: ask :func:`solve_ik` for the solution sets).
    """
    t0 = time.perf_counter()
    if priority not in PRIORITIES:
        raise InputError(f"priority must be one of {', '.join(PRIORITIES)}, got '{priority}'",
                         path="priority")
    P = _check_positions(positions, "positions")
    N = P.shape[0]
    R = None if rotations is None else _check_rotations(rotations, N, "rotations")
    seeded = seeds is not None
    S = _check_seeds(chain, seeds if seeded else np.clip(np.zeros(chain.n), chain.lower,
                                                          chain.upper), N, "seeds")
    if N == 0:
        z = np.zeros(0)
        return IKBatchResult(np.zeros((0, chain.n)), z.astype(bool), z.astype(object), z, z,
                             z.astype(bool), z.astype(object), z, z.astype(int), 0.0)
    out = _solve(chain, P, R, S, seeded, priority, pos_tol, rot_tol, numeric_fallback,
                 weights)
    res = out["res"]
    free = res["free"] if res else np.full(N, np.nan)
    meth, reas = out["method"], out["reasons"]
    # str arrays (object -> str conversion is slow: build them directly when uniform).
    num = meth == "numeric"
    method = np.where(num, "numeric", "analytic") if num.any() else np.full(N, "analytic")
    bad = np.flatnonzero(~out["ok"])
    reason = reas.astype(str) if bad.size else np.full(N, "")
    return IKBatchResult(q=out["q"], success=out["ok"], method=method,
                         pos_err=out["pe"], rot_err=out["re"], within_limits=out["inside"],
                         reason=reason, free_parameter=np.asarray(free),
                         iterations=np.asarray(out["iters"]),
                         time_s=time.perf_counter() - t0)
