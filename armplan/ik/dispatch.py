"""Per chain kind, the closed form for a batch of targets and the numerical fallback where it does
not solve (:func:`solve_batch`); the solution flags (singular, waist, ...) of an answer
(:func:`solution_flags`); all closed-form solutions at the free value used
(:func:`closed_form_solutions`).
"""

from __future__ import annotations

import math

import numpy as np

from armplan.ik.analytic import (ChainModel, NotApplicable, SINGULAR_FLAG, chain_model,
                                 waist_frames, waist_ik)
from armplan.ik.armpoint import arm_wrist_ik
from armplan.ik.armsolve import arm_pose, arm_position, select_nearest
from armplan.ik.freejoint import pose7_batch
from armplan.ik.numeric import lm_solve, restarts, solve_numeric
from armplan.ik.pose7 import chain_pose_ik
from armplan.ik.request import parse_weights
from armplan.ik.residuals import failure_codes, fast_residuals, fk_residuals
from armplan.model.robot import Chain


# --------------------------------------------------------------------------- dispatch

def _analytic(chain: Chain, m: ChainModel, P: np.ndarray, R: np.ndarray | None,
              seeds: np.ndarray, seeded: bool, priority: str) -> dict:
    """Closed-form solve of N targets; returns q, feasible (closed-form believes it met the
    target within the limits), free, evals, flags, solutions per target."""
    N = P.shape[0]
    out = {"free": np.full(N, np.nan), "solutions": None, "r_waist": None,
           "evals": np.zeros(N, int)}
    if m.kind == "waist_arm" and R is not None:
        q, feas, w2, rw, ev = pose7_batch(m, R, P, seeds, seeded)
        out.update(q=q, feasible=feas, free=w2, r_waist=rw, evals=ev)
    elif m.kind == "waist_arm":
        wq = np.clip(seeds[:, :2], m.lower[:2], m.upper[:2])
        q, good, sw, miss = arm_position(m, P, seeds, seeded, wq)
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
                q2, g2_, sw2, miss2 = arm_position(m, Pt, St, False, Wt)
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
        q, good, sols, sol_ok, sw = arm_pose(m, R, P, seeds, priority)
        out.update(q=q, feasible=good, solutions=(sols, sol_ok), free=sw)
        out["evals"] += 4 if priority == "orientation" else 72 * 4
    elif m.kind == "arm":
        q, good, sw, miss = arm_position(m, P, seeds, seeded, None)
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
            qs, good, _ = select_nearest(Qs[None], np.ones((1, len(sols)), bool),
                                         seeds[i:i + 1], m)
            q[i], feas[i] = qs[0], good[0]
            flags.append(fl)
        out.update(q=q, feasible=feas, waist_flags=flags)
        out["evals"] += 2
    return out


def solution_flags(m: ChainModel, q: np.ndarray, r_waist: float | None, extra=()) -> list[str]:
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


def solve_batch(chain: Chain, P: np.ndarray, R: np.ndarray | None, seeds: np.ndarray,
           seeded: bool, priority: str, pos_tol: float, rot_tol: float,
           numeric_fallback: bool, weights):
    """Shared core of solve_ik and solve_ik_batch."""
    N = P.shape[0]
    w = parse_weights(weights)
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
    pe, re = fast_residuals(chain, q, P, R)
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
    failure, short_m, short_rad = failure_codes(ok, inside, pe, re, R is not None)
    return dict(q=q, ok=ok, method=method, pe=pe, re=re, inside=inside, iters=iters,
                failure=failure, short_m=short_m, short_rad=short_rad, model=m, res=res)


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


def closed_form_solutions(chain, m, res, P, R, seeds, q) -> list[np.ndarray]:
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
        pe, re, _, _ = fk_residuals(chain, c[None], P, R)
        if pe[0] > 1e-6 or re[0] > 1e-6:
            continue
        if all(np.max(np.abs(c - o)) > 1e-9 for o in out):
            out.append(c)
    return out
