"""Numerical IK fallback: a weighted, bounded least-squares pose fit.

    min_q  w_p^2 |p(q) - p*|^2 + w_r^2 |R(q) - R*|_F^2 / 2 + w_s^2 |q - q_seed|^2
    s.t.   lower <= q <= upper

``p(q), R(q)`` the tool pose in the robot base frame (m, rotation); ``|R - R*|_F^2 / 2 =
2 (1 - cos angle) + ...`` is zero exactly at the target orientation. The least-squares form
(rather than pose equality constraints) solves unreachable targets too: it returns the closest
pose (see PITFALLS: it also solved more targets than a min-norm equality formulation).

Three solvers of the same problem:

* :func:`casadi_lm`: a projected Levenberg-Marquardt whose step (FK, Jacobian by CasADi's AD,
  a written-out Cholesky, the accept/reject test) is one expanded SX function, LM_STEPS steps
  unrolled per call, built once per chain (target, seed, weights and tolerances are inputs).
  One call costs ~0.3 ms here, most of it CasADi's fixed per-call cost from Python (~80 us)
  and its SX virtual machine; no NLP solver set-up. This is stage 1 of :func:`solve_numeric`:
  the seed first (solves ~60 % of random targets from mid-range in ~1 ms), then the restarts
  one at a time, a start abandoned as soon as its fit stops shrinking.
* :func:`ipopt_solve`: the same least squares as a CasADi NLP solved by IPOPT (exact
  Hessian, adaptive mu), built once per chain and iteration bound and cached, joint limits
  as bounds. Stage 2, when no LM start converged. Measured here: IPOPT's own cost is ~0.4 ms per solve plus
  ~0.25-0.8 ms per iteration (MUMPS and IPOPT's bookkeeping; the function evaluations are
  ~1 ms of a 15 ms solve), and from mid-range it needs 20-50 iterations, so it cannot be the
  first stage of a 2 ms median.
* :func:`lm_solve`: the LM on armplan's numpy FK and geometric Jacobian, vectorized over
  targets *and* starts: the batch fallback (:func:`armplan.ik.api.solve_ik_batch`) runs all
  its targets' starts through it at once.

:func:`solve_numeric` chains them. Unreachable targets end with the closest pose found
(``pos_err``/``rot_err`` say by how much), never an exception.

The budgets are counts of work, not wall time: LM_CALL_BUDGET calls of the LM function and
IPOPT_ITER_BUDGET IPOPT iterations per solve. The same target and seed therefore give the same
answer on an idle and on a loaded machine (a wall-clock budget made the answer depend on the
load). Each bound was sized from the wall times measured here: ~0.3 ms per LM call, ~0.4 ms
plus 0.25-0.8 ms per iteration per IPOPT solve, so a solve that spends both budgets takes
about 30 + 20 ms on an idle machine (the 50 ms the wall-clock budget allowed before).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from armplan.model.kinematics import chain_fold, fk_casadi
from armplan.model.robot import Chain

log = logging.getLogger(__name__)

MAX_ITER = 60
"""IPOPT iterations per solve (one start, one pass)."""

LM_CALL_BUDGET = 100
"""Calls of the CasADi LM function (LM_STEPS steps of one start each) per numerical solve,
over all starts: at most ~30 ms here; a start is abandoned after LM_CALLS calls or when
stuck, so the seed and at least 12 restarts always run."""

IPOPT_ITER_BUDGET = 40
"""IPOPT iterations per numerical solve, over its starts and polishing passes."""

N_RESTARTS = 30
"""Deterministic restarts after the seed (fixed pseudo-random in-limit configurations)."""

POSTURE_WEIGHT = 1e-3
"""Default weight w_s (1/rad) of the posture term toward the seed, in the first pass."""


@dataclass
class NumericResult:
    """Outcome of :func:`solve_numeric`: q (n,) rad, residuals pos_err (m) and rot_err (rad),
    iterations (IPOPT iterations summed over starts), starts tried, time_s (s)."""

    q: np.ndarray
    pos_err: float
    rot_err: float
    iterations: int
    starts: int
    time_s: float


@dataclass(frozen=True, eq=False)
class _Solver:
    solve: object          # casadi nlpsol
    fk: object             # casadi Function q -> (p, R)
    n: int
    lower: np.ndarray
    upper: np.ndarray
    restarts: np.ndarray   # (N_RESTARTS, n)


@lru_cache(maxsize=32)
def chain_solver(chain: Chain, max_iter: int = MAX_ITER) -> _Solver:
    """Build (once per chain and iteration bound) the parametric NLP and its IPOPT solver."""
    import casadi as ca  # heavy: CasADi, built once per chain

    n = chain.n
    q = ca.SX.sym("q", n)
    # Parameters: p* (3), R* (9, row-major), seed (n), weights (w_p, w_r, w_s).
    P = ca.SX.sym("P", 12 + n + 3)
    T = fk_casadi(chain, q)
    p, R = T[:3, 3], T[:3, :3]
    pt = P[0:3]
    Rt = ca.reshape(P[3:12], 3, 3).T  # row-major -> matrix
    seed = P[12:12 + n]
    wp, wr, ws = P[12 + n], P[13 + n], P[14 + n]
    ep = p - pt
    eR = ca.vec(R - Rt)
    f = wp ** 2 * ca.dot(ep, ep) + 0.5 * wr ** 2 * ca.dot(eR, eR) \
        + ws ** 2 * ca.dot(q - seed, q - seed)
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
            "ipopt.max_iter": max_iter, "ipopt.tol": 1e-14, "ipopt.acceptable_tol": 1e-12,
            "ipopt.acceptable_iter": 3,
            "ipopt.hessian_approximation": "exact", "ipopt.mu_strategy": "adaptive",
            "ipopt.bound_relax_factor": 0.0, "ipopt.honor_original_bounds": "yes",
            "error_on_fail": False}
    solve = ca.nlpsol(f"ik_{chain.name}", "ipopt", {"x": q, "p": P, "f": f}, opts)
    fkf = ca.Function("fk", [q], [p, R])
    return _Solver(solve, fkf, n, chain.lower.copy(), chain.upper.copy(),
                   _solver_restarts(chain))


LM_STEPS = 10
"""Levenberg-Marquardt steps unrolled into one call of the CasADi step function."""

LM_CALLS = 8
"""Calls (of LM_STEPS steps) per start before it is abandoned."""

LM_STUCK_RATIO, LM_STUCK_FIT = 0.95, 1e-4
"""A start whose fit (w_p pos_err + w_r rot_err) is above LM_STUCK_FIT and shrank by less
than the factor LM_STUCK_RATIO over the last call is abandoned (a local minimum)."""

LM_GROUP = 1
"""Restarts run together (one mapped CasADi call) after the seed's start failed."""


@lru_cache(maxsize=32)
def _lm_function(chain: Chain):
    """(Once per chain.) A CasADi SX function of LM_STEPS projected Levenberg-Marquardt steps
    on the least squares of :func:`chain_solver` (the same objective), expanded to a flat SX graph
    so one call costs tens of microseconds, not an NLP solve.

    Inputs: q (n,) rad, lam (LM damping), P (12 + n + 5,): p* (3), R* (9, row-major), seed (n),
    w_p, w_r, w_s, pos_tol (m), rot_tol (rad). Outputs: q, lam, pos_err (m), rot_err (rad).
    Residuals: w_p (p - p*) and w_r vec(R - R*) / sqrt(2); the posture term w_s (q - seed) is
    dropped within 100x the tolerances (no bias at the solution); rot_err = 2 asin(|R - R*|_F
    / 2 sqrt 2). Joints are clamped to the limits and a joint held at a limit by the gradient
    is frozen for the step."""
    import casadi as ca  # heavy: CasADi, built once per chain

    n = chain.n
    q = ca.SX.sym("q", n)
    lam = ca.SX.sym("lam")
    P = ca.SX.sym("P", 12 + n + 5)
    pt = P[0:3]
    Rt = ca.reshape(P[3:12], 3, 3).T
    seed = P[12:12 + n]
    wp, wr, ws, ptol, rtol = P[12 + n], P[13 + n], P[14 + n], P[15 + n], P[16 + n]
    lo, hi = ca.DM(chain.lower), ca.DM(chain.upper)
    r2 = math.sqrt(2.0)

    def resid(x):
        T = fk_casadi(chain, x)
        p, R = T[:3, 3], T[:3, :3]
        dR = ca.vec(R - Rt)
        pe = ca.norm_2(p - pt)
        re = 2.0 * ca.asin(ca.fmin(ca.norm_2(dR) / (2.0 * r2), 1.0))
        return ca.vertcat(wp * (p - pt), wr * dR / r2), pe, re

    r, pe, re = resid(q)
    J = ca.jacobian(r, q)
    near = ca.logic_and(pe <= 100 * ptol, re <= 100 * rtol)
    wsv = ca.if_else(near, 0.0, ws)
    g = ca.mtimes(J.T, r) + wsv ** 2 * (q - seed)
    frozen = ca.logic_or(ca.logic_and(q <= lo + 1e-12, g > 0),
                         ca.logic_and(q >= hi - 1e-12, g < 0))
    free = 1 - frozen
    Jf = J * ca.repmat(free.T, J.shape[0], 1)
    # H = Jf^T Jf + w_s^2 I, damped: H + lam (diag H + 1e-9); symmetric, positive definite:
    # a Cholesky written out (a quarter of the operations of CasADi's symbolic QR).
    H = [[None] * n for _ in range(n)]
    for i in range(n):
        for j in range(i, n):
            H[i][j] = H[j][i] = ca.dot(Jf[:, i], Jf[:, j])
    for i in range(n):
        H[i][i] = (H[i][i] + wsv ** 2) * (1.0 + lam) + lam * 1e-9
    qn = ca.fmin(ca.fmax(q - _chol_solve(H, free * g, n) * free, lo), hi)
    rn, pen, ren = resid(qn)
    acc = ca.sumsqr(rn) + wsv ** 2 * ca.sumsqr(qn - seed) < \
        ca.sumsqr(r) + wsv ** 2 * ca.sumsqr(q - seed)
    step = ca.Function("lm_step", [q, lam, P],
                       [ca.if_else(acc, qn, q),
                        ca.if_else(acc, ca.fmax(lam * 0.2, 1e-9), ca.fmin(lam * 10.0, 1e6)),
                        ca.if_else(acc, pen, pe), ca.if_else(acc, ren, re)])
    qs, ls, Ps = ca.SX.sym("q", n), ca.SX.sym("lam"), ca.SX.sym("P", P.shape[0])
    x, lx, pex, rex = qs, ls, None, None
    for _ in range(LM_STEPS):
        x, lx, pex, rex = step(x, lx, Ps)
    # One output (a call costs ~80 us of CasADi overhead per call and per output here).
    return ca.Function(f"lm_{chain.name}", [qs, ls, Ps], [ca.vertcat(x, lx, pex, rex)])


def _chol_solve(H: list, b, n: int):
    """x = H^-1 b for a symmetric positive definite H (n x n nested lists of SX) by a
    Cholesky factorization written out (pivots floored at 1e-30 against rounding)."""
    import casadi as ca  # heavy: CasADi, built once per chain

    L = [[None] * n for _ in range(n)]
    for j in range(n):
        d = H[j][j]
        for k in range(j):
            d = d - L[j][k] * L[j][k]
        L[j][j] = ca.sqrt(ca.fmax(d, 1e-30))
        for i in range(j + 1, n):
            v = H[i][j]
            for k in range(j):
                v = v - L[i][k] * L[j][k]
            L[i][j] = v / L[j][j]
    y = []
    for i in range(n):
        v = b[i]
        for k in range(i):
            v = v - L[i][k] * y[k]
        y.append(v / L[i][i])
    x = [None] * n
    for i in reversed(range(n)):
        v = y[i]
        for k in range(i + 1, n):
            v = v - L[k][i] * x[k]
        x[i] = v / L[i][i]
    return ca.vertcat(*x)


@lru_cache(maxsize=64)
def _lm_map(chain: Chain, k: int):
    """:func:`_lm_function` mapped over k starts (columns)."""
    return _lm_function(chain).map(k)


def casadi_lm(chain: Chain, position: np.ndarray, rotation: np.ndarray | None,
              starts: np.ndarray, seed: np.ndarray, *,
              weights: tuple[float, float, float] = (1.0, 1.0, 1e-4), pos_tol: float = 1e-6,
              rot_tol: float = 1e-6, calls: int = LM_CALL_BUDGET
              ) -> tuple[np.ndarray, float, float, int, int, bool]:
    """Projected LM (:func:`_lm_function`) from ``starts`` (S, n) rad: the first start alone,
    then the others LM_GROUP at a time, until one meets the tolerances or ``calls`` calls of
    the LM function (one start each; a mapped call of k starts counts k) are spent. Returns
    (q, pos_err m, rot_err rad, steps, starts tried, converged): the converged start nearest
    the seed, else the best fit. Deterministic: no clock is read."""
    p = np.asarray(position, dtype=float).reshape(3)
    wp, wr, ws = weights
    if rotation is None:
        Rpar, wr, rtol = np.eye(3), 0.0, 1e300
    else:
        Rpar, rtol = np.asarray(rotation, dtype=float).reshape(3, 3), rot_tol
    par = np.concatenate([p, Rpar.ravel(), seed, [wp, wr, ws, pos_tol, rtol]])
    lo, hi = chain.lower, chain.upper
    starts = np.clip(np.atleast_2d(np.asarray(starts, dtype=float)), lo, hi)
    best = (math.inf, starts[0], math.inf, math.inf)
    steps, tried, i, used = 0, 0, 0, 0
    S, n = starts.shape
    # The first start runs one call at least, even with no budget, so an answer always
    # carries the residuals of a real fit (never the initial inf).
    while i < S and (i == 0 or used < calls):
        k = 1 if i == 0 else min(LM_GROUP, S - i)
        X = starts[i:i + k].T.copy()
        L = np.full((1, k), 1e-3)
        Pk = np.repeat(par[:, None], k, 1)
        f = _lm_function(chain) if k == 1 else _lm_map(chain, k)
        tried += k
        prev = np.full(k, np.inf)
        for c in range(LM_CALLS):
            out = f(X, L, Pk).full()
            used += k
            X, L, pe, re = out[:n], out[n:n + 1], out[n + 1], out[n + 2]
            steps += LM_STEPS * k
            ok = (pe <= pos_tol) & (re <= rtol)
            if ok.any():
                d = np.where(ok, np.sum((X.T - seed) ** 2, 1), np.inf)
                j = int(np.argmin(d))
                x, pj, rj = X[:, j].copy(), float(pe[j]), float(re[j])
                if pj > 1e-3 * pos_tol or (rotation is not None and rj > 1e-3 * rot_tol):
                    # Just inside the tolerances: one more call (Gauss-Newton converges
                    # quadratically here) so the answer does not sit on the edge.
                    o = _lm_function(chain)(x[:, None], L[:, j:j + 1], par[:, None]).full()
                    steps += LM_STEPS
                    if o[n + 1, 0] <= pj and (rotation is None or o[n + 2, 0] <= rj):
                        x, pj, rj = o[:n, 0].copy(), float(o[n + 1, 0]), float(o[n + 2, 0])
                return x, pj, rj if rotation is not None else 0.0, steps, tried, True
            # A start is stuck when its damping saturated, or when its fit improved by less
            # than a factor LM_STUCK_RATIO over the last call while still LM_STUCK_FIT away.
            fit = wp * pe + (wr * re if rotation is not None else 0.0)
            stuck = (L.reshape(-1) >= 1e6) | ((c >= 1) & (fit > LM_STUCK_FIT)
                                              & (fit > LM_STUCK_RATIO * prev))
            prev = fit
            if stuck.all() or used >= calls:
                break
        score = wp * pe + (wr * re if rotation is not None else 0.0)
        j = int(np.argmin(score))
        if score[j] < best[0]:
            best = (float(score[j]), X[:, j].copy(), float(pe[j]),
                    float(re[j]) if rotation is not None else 0.0)
        i += k
    return best[1], best[2], best[3], steps, tried, False


def _residual(s: _Solver, q: np.ndarray, p: np.ndarray, R: np.ndarray | None
              ) -> tuple[float, float]:
    pq, Rq = s.fk(q)
    pq = np.asarray(pq).ravel()
    Rq = np.asarray(Rq)
    pe = float(np.linalg.norm(pq - p))
    if R is None:
        return pe, 0.0
    Rd = Rq.T @ R
    c = max(-1.0, min(1.0, 0.5 * (np.trace(Rd) - 1.0)))
    v = np.array([Rd[2, 1] - Rd[1, 2], Rd[0, 2] - Rd[2, 0], Rd[1, 0] - Rd[0, 1]])
    return pe, float(math.atan2(0.5 * np.linalg.norm(v), c))


def _frames(chain: Chain, Q: np.ndarray):
    """Joint axes z (M, n, 3), tool rotation (M, 3, 3) and origins (M, n + 1, 3) (joint frames,
    then the tool), robot base frame, for configurations Q (M, n): a lean copy of
    :func:`armplan.model.kinematics.fk_rp` that also keeps the joint frames."""
    A3, At = _plan_parts(chain)
    M, n = Q.shape
    c, s = np.cos(Q), np.sin(Q)
    R = np.broadcast_to(A3[0], (M, 3, 3)).copy()
    p = np.broadcast_to(At[0], (M, 3)).copy()
    z = np.empty((M, n, 3))
    o = np.empty((M, n + 1, 3))
    for i in range(n):
        ci, si = c[:, i, None], s[:, i, None]
        x = R[:, :, 0] * ci + R[:, :, 1] * si
        y = R[:, :, 1] * ci - R[:, :, 0] * si
        R[:, :, 0] = x
        R[:, :, 1] = y
        z[:, i] = R[:, :, 2]
        o[:, i] = p
        Rf = R.reshape(-1, 3)  # one (3M, 3) x (3, 3) product instead of M small ones
        p = p + (Rf @ At[i + 1]).reshape(M, 3)
        R = (Rf @ A3[i + 1]).reshape(M, 3, 3)
    o[:, n] = p
    return (z, R), o


@lru_cache(maxsize=64)
def _plan_parts(chain: Chain) -> tuple[list[np.ndarray], list[np.ndarray]]:
    A = chain_fold(chain).A
    return ([np.ascontiguousarray(a[:3, :3]) for a in A],
            [np.ascontiguousarray(a[:3, 3]) for a in A])


def _rotvec(Rerr: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) (rad) of rotation matrices (..., 3, 3)."""
    v = np.stack([Rerr[..., 2, 1] - Rerr[..., 1, 2], Rerr[..., 0, 2] - Rerr[..., 2, 0],
                  Rerr[..., 1, 0] - Rerr[..., 0, 1]], -1)
    sn = 0.5 * np.linalg.norm(v, axis=-1)
    cs = 0.5 * (np.trace(Rerr, axis1=-2, axis2=-1) - 1.0)
    ang = np.arctan2(sn, cs)
    scale = np.where(sn > 1e-12, ang / np.maximum(sn, 1e-300), 1.0) * 0.5
    out = v * scale[..., None]
    # Near pi the skew part vanishes: take the axis from the symmetric part.
    near_pi = (cs < -0.999) & (sn < 1e-6)
    if np.any(near_pi):
        B = 0.5 * (Rerr[near_pi] + np.swapaxes(Rerr[near_pi], -1, -2)) + np.eye(3)
        col = np.argmax(np.linalg.norm(B, axis=-2), axis=-1)
        ax = B[np.arange(B.shape[0]), :, col]
        ax = ax / np.maximum(np.linalg.norm(ax, axis=-1, keepdims=True), 1e-300)
        out[near_pi] = ax * ang[near_pi, None]
    return out


def lm_solve(chain: Chain, P: np.ndarray, R: np.ndarray | None, Q0: np.ndarray,
             seed: np.ndarray, *, weights: tuple[float, float, float] = (1.0, 1.0, 1e-4),
             max_iter: int = 40, pos_tol: float = 1e-6, rot_tol: float = 1e-6,
             groups: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Projected Levenberg-Marquardt, vectorized over M problems.

    P (M, 3) m and R (M, 3, 3) or None: tool targets in the robot base frame; Q0 (M, n) starts
    and seed (M, n) posture references, rad. weights (w_p [1/m], w_r, w_s [1/rad]); the
    posture term is dropped once a problem is within 100x its tolerances so it leaves no
    residual. Joints are clamped to the limits; a joint held at a limit by the step is frozen
    for that step (an active set). ``groups`` (M,) int: problems with the same id are starts
    of one target; a group stops as soon as one of its members converges. Returns (Q (M, n), pos_err (M,) m, rot_err (M,) rad,
    iterations).
    """
    wp, wr, ws = weights
    if R is None:
        wr = 0.0
    lo, hi = chain.lower, chain.upper
    Q = np.clip(np.array(Q0, dtype=float), lo, hi)
    M, n = Q.shape
    lam = np.full(M, 1e-3)
    eye = np.eye(n)

    def residual(Qx):
        (zs_, Rs), ps = _frames(chain, Qx)
        ep = P - ps[:, -1]
        er = _rotvec(R @ np.swapaxes(Rs, -1, -2)) if R is not None else np.zeros((M, 3))
        return (zs_, Rs), ps, ep, er

    (zs, _), ps, ep, er = residual(Q)
    pe, re = np.linalg.norm(ep, axis=1), np.linalg.norm(er, axis=1)
    it = 0
    gid = np.arange(M) if groups is None else np.asarray(groups)
    for it in range(1, max_iter + 1):
        conv = (pe <= pos_tol) & ((re <= rot_tol) | (wr == 0.0))
        done = (np.bincount(gid, conv, minlength=gid.max() + 1) > 0)[gid]
        if np.all(done):
            it -= 1
            break
        near = (pe <= 100 * pos_tol) & ((re <= 100 * rot_tol) | (wr == 0.0))
        wsv = np.where(near, 0.0, ws)
        z = zs
        r = ps[:, -1:, :] - ps[:, :-1, :]
        Jv = np.cross(z, r).transpose(0, 2, 1)  # (M, 3, n)
        Jw = z.transpose(0, 2, 1)
        J = np.concatenate([wp * Jv, wr * Jw], axis=1)
        e = np.concatenate([wp * ep, wr * er], axis=1)
        post = wsv[:, None] * (seed - Q)
        # Freeze joints at a limit whose unconstrained gradient step pushes outward.
        g = np.einsum("mki,mk->mi", J, e) + wsv[:, None] * post
        free = ~(((Q <= lo + 1e-12) & (g < 0)) | ((Q >= hi - 1e-12) & (g > 0)))
        Jf = J * free[:, None, :]
        H = np.einsum("mki,mkj->mij", Jf, Jf) + (wsv ** 2)[:, None, None] * eye
        H = H + lam[:, None, None] * (np.einsum("mii->mi", H)[:, :, None] * eye + 1e-9 * eye)
        gf = np.einsum("mki,mk->mi", Jf, e) + (wsv ** 2)[:, None] * (seed - Q)
        dq = np.linalg.solve(H, gf[..., None])[..., 0] * free
        Qn = np.clip(Q + dq, lo, hi)
        (zn, _), pn, epn, ern = residual(Qn)
        f_old = (wp * pe) ** 2 + (wr * re) ** 2 + np.sum(post ** 2, 1)
        f_new = (wp * np.linalg.norm(epn, axis=1)) ** 2 + (wr * np.linalg.norm(ern, axis=1)) ** 2 \
            + np.sum((wsv[:, None] * (seed - Qn)) ** 2, 1)
        acc = (f_new < f_old) & ~done
        Q = np.where(acc[:, None], Qn, Q)
        zs = np.where(acc[:, None, None], zn, zs)
        ps = np.where(acc[:, None, None], pn, ps)
        ep = np.where(acc[:, None], epn, ep)
        er = np.where(acc[:, None], ern, er)
        pe, re = np.linalg.norm(ep, axis=1), np.linalg.norm(er, axis=1)
        lam = np.where(acc, np.maximum(lam * 0.2, 1e-9), np.minimum(lam * 10.0, 1e6))
    return Q, pe, re, it


def restarts(chain: Chain) -> np.ndarray:
    """The deterministic restart configurations (N_RESTARTS, n) of the chain, rad."""
    return _solver_restarts(chain)


@lru_cache(maxsize=32)
def _solver_restarts(chain: Chain) -> np.ndarray:
    rng = np.random.default_rng(12345)  # fixed: restarts are deterministic
    lo, hi = chain.lower, chain.upper
    return np.vstack([0.5 * (lo + hi), rng.uniform(lo, hi, (N_RESTARTS - 1, chain.n))])


def ipopt_solve(chain: Chain, position: np.ndarray, rotation: np.ndarray | None,
                starts: list[np.ndarray], seed: np.ndarray, *,
                weights: tuple[float, float, float] = (1.0, 1.0, POSTURE_WEIGHT),
                pos_tol: float = 1e-6, rot_tol: float = 1e-6,
                iterations: int = IPOPT_ITER_BUDGET) -> NumericResult:
    """CasADi/IPOPT least squares from each of ``starts`` in turn until one meets the
    tolerances or ``iterations`` IPOPT iterations (over all solves) are spent; a second pass
    without the posture term polishes each result. Returns the best pose found.
    Deterministic: the bound is a count of iterations, not wall time."""
    t0 = time.perf_counter()
    s = chain_solver(chain)
    p = np.asarray(position, dtype=float).reshape(3)
    R = None if rotation is None else np.asarray(rotation, dtype=float).reshape(3, 3)
    wp, wr, ws = weights
    if R is None:
        wr = 0.0
    Rpar = np.eye(3) if R is None else R
    best_q, best_key, iters, tried = np.clip(seed, s.lower, s.upper), (math.inf,), 0, 0
    for x0 in starts:
        if iters >= iterations:
            break
        tried += 1
        par = np.concatenate([p, Rpar.ravel(), seed, [wp, wr, ws]])
        solve = _bounded(chain, iterations - iters)
        sol = solve(x0=np.clip(x0, s.lower, s.upper), p=par, lbx=s.lower, ubx=s.upper)
        iters += max(1, int(solve.stats().get("iter_count", 0)))
        q = np.clip(np.asarray(sol["x"]).ravel(), s.lower, s.upper)
        if ws > 0 and iterations - iters >= _ITER_STEP:
            par[-1] = 0.0
            solve = _bounded(chain, iterations - iters)
            sol = solve(x0=q, p=par, lbx=s.lower, ubx=s.upper)
            iters += max(1, int(solve.stats().get("iter_count", 0)))
            q2 = np.clip(np.asarray(sol["x"]).ravel(), s.lower, s.upper)
            if _score(s, q2, p, R, wp, wr) <= _score(s, q, p, R, wp, wr):
                q = q2
        pe, re = _residual(s, q, p, R)
        key = (wp * pe + (wr * re if R is not None else 0.0),)
        if key < best_key:
            best_q, best_key = q, key
        if pe <= pos_tol and (R is None or re <= rot_tol):
            break
    pe, re = _residual(s, best_q, p, R)
    return NumericResult(q=best_q, pos_err=pe, rot_err=re, iterations=iters, starts=tried,
                         time_s=time.perf_counter() - t0)


_ITER_STEP = 10
"""IPOPT iteration bounds are rounded down to multiples of this (one solver per bound)."""


@lru_cache(maxsize=32)
def _ipopt_solvers(chain: Chain) -> int:
    """Build every iteration bound's IPOPT solver of the chain (once: ~15 ms each, 6 bounds)."""
    steps = MAX_ITER // _ITER_STEP
    for k in range(1, steps + 1):
        _bounded(chain, k * _ITER_STEP)
    return steps


def warm_up(chain: Chain) -> None:
    """Build the chain's CasADi LM function and IPOPT solvers now (each once per process;
    otherwise the first numerical solve that needs them builds them)."""
    _lm_function(chain)
    _ipopt_solvers(chain)


def _bounded(chain: Chain, left: int):
    """The chain's IPOPT solver whose max_iter is ``left`` iterations rounded down to a
    multiple of _ITER_STEP (at least one step; at most MAX_ITER)."""
    steps = MAX_ITER // _ITER_STEP
    k = max(1, min(left // _ITER_STEP, steps))
    # (The full bound under the plain key: the cache tells chain_solver(chain) from
    # chain_solver(chain, MAX_ITER).)
    return (chain_solver(chain) if k == steps else chain_solver(chain, k * _ITER_STEP)).solve


def _score(s: _Solver, q, p, R, wp, wr) -> float:
    pe, re = _residual(s, q, p, R)
    return wp * pe + wr * re


def solve_numeric(chain: Chain, position: np.ndarray, rotation: np.ndarray | None = None,
                  seed: np.ndarray | None = None, *,
                  weights: tuple[float, float, float] | None = None,
                  pos_tol: float = 1e-6, rot_tol: float = 1e-6,
                  extra_starts: list[np.ndarray] | None = None,
                  lm_calls: int = LM_CALL_BUDGET, ipopt_iterations: int = IPOPT_ITER_BUDGET,
                  use_ipopt: bool = True) -> NumericResult:
    """Numerical IK of ``chain`` for a tool position (3,) m and optional rotation (3, 3) in the
    robot base frame, near ``seed`` (n,) rad (default: mid-range), within the joint limits.

    ``weights`` = (w_p [1/m], w_r, w_s [1/rad]), default (1, 1, 1e-4). Stage 1
    (:func:`casadi_lm`): CasADi Levenberg-Marquardt from the seed, then ``extra_starts`` and
    the deterministic restarts one at a time, until one meets the tolerances or ``lm_calls``
    calls are spent. Stage 2 (if none did and ``use_ipopt``): IPOPT from the best LM result
    and the seed, ``ipopt_iterations`` iterations in all. Never raises on an unreachable
    target: the closest pose found is returned with its residuals. The same inputs give the
    same answer whatever the machine's load (the budgets count work, not time).
    """
    _lm_function(chain)  # built once per chain, outside the time budget
    t0 = time.perf_counter()
    p = np.asarray(position, dtype=float).reshape(3)
    R = None if rotation is None else np.asarray(rotation, dtype=float).reshape(3, 3)
    w = weights if weights is not None else (1.0, 1.0, 1e-4)
    lo, hi = chain.lower, chain.upper
    seed = 0.5 * (lo + hi) if seed is None else np.clip(np.asarray(seed, dtype=float), lo, hi)
    starts = np.vstack([seed] + [np.asarray(x, dtype=float) for x in (extra_starts or [])]
                       + [restarts(chain)[1:]])
    q, pe, re, it, S, ok = casadi_lm(chain, p, R, starts, seed, weights=w, pos_tol=pos_tol,
                                     rot_tol=rot_tol, calls=lm_calls)
    res = NumericResult(q=q, pos_err=pe, rot_err=re, iterations=it, starts=S,
                        time_s=time.perf_counter() - t0)
    if ok or not use_ipopt or ipopt_iterations <= 0:
        return res
    tb = time.perf_counter()
    _ipopt_solvers(chain)  # built once per chain, outside the time budget
    t0 += time.perf_counter() - tb
    res.time_s = time.perf_counter() - t0
    ip = ipopt_solve(chain, p, R, [q, seed], seed, weights=(w[0], w[1], POSTURE_WEIGHT),
                     pos_tol=pos_tol, rot_tol=rot_tol, iterations=ipopt_iterations)
    if w[0] * ip.pos_err + w[1] * ip.rot_err < w[0] * res.pos_err + w[1] * res.rot_err:
        res = ip
    res.iterations += it
    res.time_s = time.perf_counter() - t0
    return res
