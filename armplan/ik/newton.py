"""Moving waist_w2 toward the seed along a 7-DOF chain's self-motion: Newton steps on the chordal
seed distance (finite-difference derivative of the closed form), on Python floats for one
target (:func:`newton_w2_scalar`) and on numpy for a batch (:func:`newton_w2_batch`).
Angles rad.
"""

from __future__ import annotations

import math

import numpy as np

from armplan.ik.pose7 import pose_branch
from armplan.ik.scalar import pose_scalar
from armplan.ik.search import pose_prep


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


def newton_w2_scalar(m, Rl, pl, seed_l, seed_cs, branch, cs, w2, r_waist, cost, lo, hi,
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


def newton_w2_batch(m, R, P, S, branch, cs, w2, rw, cost, max_step, lo, hi, prep=None):
    """:func:`newton_w2_scalar` for N targets at once (numpy, the same steps and tests).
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
