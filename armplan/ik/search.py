"""The 7-DOF pose search over the free joint waist_w2 (batch, numpy): every waist root and arm
branch at each w2 of a grid, the feasible candidate nearest the seed per target
(:func:`pose_search`, :func:`pose_search_feasible`), on the stages of :mod:`armplan.ik.kernel`.

Angles rad (q unless a name says DH angle theta), lengths m, poses in the robot base frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from armplan.ik.analytic import ChainModel, SINGULAR_EPS
from armplan.ik.kernel import (Consts, MISS_TOL, TINY, XP_NUMPY, consts, into_arm_frame0, mv,
                               pose_targets, stage_elbow, stage_shoulder, stage_waist, viol_score)


@dataclass
class PoseSearch:
    """Best candidate per target of a 7-DOF pose search (leading shape (N,)).

    ``cs`` (N, 7, 2) cos/sin of the DH angles; ``feasible`` exact and inside the limits;
    ``cost`` chordal seed distance sum(1 - cos(theta - theta_seed)) (inf if infeasible);
    ``score`` violation score (0 if feasible); ``w2`` (N,) q of waist_w2; ``branch`` (N, 3)
    signs (sigma_w1, b_sh, b_el); ``r_waist`` (N,) m^2 waist-stage radius (singular near 0).
    """

    cs: np.ndarray
    feasible: np.ndarray
    cost: np.ndarray
    score: np.ndarray
    w2: np.ndarray
    branch: np.ndarray
    r_waist: np.ndarray


def apply_branch(cs: np.ndarray, b_sh, b_el) -> np.ndarray:
    """The arm branch (b_sh, b_el) from the (+1, +1) one, on cos/sin pairs (..., 7, 2) of the
    7-DOF chain (or (..., 5, 2) of the arm with ``off=0``): flipping sin theta_2 maps
    (theta_1, theta_2, theta_3) to (theta_1 + pi, -theta_2, theta_3 + pi); flipping sin theta_4
    maps (theta_3, theta_4, theta_5) to (theta_3 + pi, -theta_4, theta_5 + pi)."""
    out = cs.copy()
    j = cs.shape[-2] - 5
    b_sh = np.asarray(b_sh, dtype=float)[..., None]
    b_el = np.asarray(b_el, dtype=float)[..., None]
    out[..., j, :] *= b_sh
    out[..., j + 1, 1] *= b_sh[..., 0]
    out[..., j + 2, :] *= b_sh * b_el
    out[..., j + 3, 1] *= b_el[..., 0]
    out[..., j + 4, :] *= b_el
    return out


BRANCH_SIGNS = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]])  # (b_sh, b_el)


def _arm_feasible_cost(k: Consts, j0: int, pairs, seed_cs, ok_w):
    """Like :func:`_arm_variants` without the violation measure: the seed cost (4, ...) where
    the branch is inside the limits (and ``ok_w``), +inf elsewhere; boolean tests only."""
    okp, okm, kp, km = [], [], [], []
    for i, (c, s) in enumerate(pairs):
        a, b, chw, slack = k.lim[j0 + i]
        sa, sb = seed_cs[i]
        lim = chw - slack
        if i in (1, 3):  # only sin flips
            ca, sb_ = c * a, s * b
            cs_, ss_ = c * sa, s * sb
            okp.append(ca + sb_ >= lim)
            okm.append(ca - sb_ >= lim)
            kp.append(cs_ + ss_)
            km.append(cs_ - ss_)
        else:  # both flip
            d = c * a + s * b
            e = c * sa + s * sb
            okp.append(d >= lim)
            okm.append(-d >= lim)
            kp.append(e)
            km.append(-e)
    sh_ok = {1: okp[0] & okp[1] & ok_w, -1: okm[0] & okm[1] & ok_w}
    el_ok = {1: okp[3] & okp[4], -1: okm[3] & okm[4]}
    sh_k = {1: kp[0] + kp[1], -1: km[0] + km[1]}
    el_k = {1: kp[3] + kp[4], -1: km[3] + km[4]}
    out = []
    for b_sh, b_el in BRANCH_SIGNS:
        same = b_sh * b_el > 0
        ok = sh_ok[b_sh] & el_ok[b_el] & (okp[2] if same else okm[2])
        cst = 5.0 - (sh_k[b_sh] + el_k[b_el] + (kp[2] if same else km[2]))
        out.append(np.where(ok, cst, np.inf))
    return np.stack(out, 0)


def _arm_variants(k: Consts, j0: int, pairs, seed_cs):
    """Violation and seed cost (4, ...) of the four arm branches (order of ``BRANCH_SIGNS``)
    from the (+1, +1) pairs ``pairs`` [(c, s)] of the arm joints (chain indices j0..j0+4);
    seed_cs[i] = (cos, sin) arrays broadcastable to the pairs."""
    mx = np.maximum
    vp, vm, kp, km = [], [], [], []  # per joint: value for the unflipped / flipped variant
    for i, (c, s) in enumerate(pairs):
        a, b, chw, slack = k.lim[j0 + i]
        sa, sb = seed_cs[i]
        lim = chw - slack
        if i in (1, 3):  # only sin flips
            ca, sb_ = c * a, s * b
            cs_, ss_ = c * sa, s * sb
            vp.append(mx(lim - (ca + sb_), 0.0))
            vm.append(mx(lim - (ca - sb_), 0.0))
            kp.append(1.0 - (cs_ + ss_))
            km.append(1.0 - (cs_ - ss_))
        else:  # both flip
            d = c * a + s * b
            e = c * sa + s * sb
            vp.append(mx(lim - d, 0.0))
            vm.append(mx(lim + d, 0.0))
            kp.append(1.0 - e)
            km.append(1.0 + e)
    out_v, out_c = [], []
    sh_v = {1: vp[0] + vp[1], -1: vm[0] + vm[1]}
    el_v = {1: vp[3] + vp[4], -1: vm[3] + vm[4]}
    sh_k = {1: kp[0] + kp[1], -1: km[0] + km[1]}
    el_k = {1: kp[3] + kp[4], -1: km[3] + km[4]}
    for b_sh, b_el in BRANCH_SIGNS:
        mid_v = vp[2] if b_sh * b_el > 0 else vm[2]
        mid_k = kp[2] if b_sh * b_el > 0 else km[2]
        out_v.append(sh_v[b_sh] + mid_v + el_v[b_el])
        out_c.append(sh_k[b_sh] + mid_k + el_k[b_el])
    return np.stack(out_v, 0), np.stack(out_c, 0)


def pose_base(model: ChainModel, R: np.ndarray, p: np.ndarray, seed_q: np.ndarray,
               cw2: np.ndarray, sw2: np.ndarray, sigma, want_viol: bool = True):
    """Waist roots and the (+1, +1) arm branch; the target axis N is the last one of every
    array (contiguous broadcasting): per-target inputs are (N,), cw2/sw2 (..., N).
    Returns pairs, violation and cost (4, ..., N) and r_waist; without ``want_viol`` the
    violation is None and the cost is +inf for candidates outside the limits."""
    k = consts(model)
    xp = XP_NUMPY
    R9 = [np.ascontiguousarray(R[:, i, j]) for i in range(3) for j in range(3)]
    p3 = [np.ascontiguousarray(p[:, i]) for i in range(3)]
    g, x5, z5 = pose_targets(k, R9, p3)
    th_seed = (seed_q + model.offset).T
    sc, ss = np.cos(th_seed), np.sin(th_seed)
    seed_cs = [(sc[j], ss[j]) for j in range(7)]
    c1w, s1w, miss, r, e, xa, za = stage_waist(xp, k, g, x5, z5, cw2, sw2, sigma, seed_cs[0])
    c1, s1, c2, s2, _, mx, mz = stage_shoulder(xp, k, e, xa, za, 1.0, seed_cs[2])
    c3, s3, c4, s4, c5, s5, _ = stage_elbow(xp, k, mx, mz, 1.0, seed_cs[4])
    pairs = [(c1w, s1w), (cw2, sw2), (c1, s1), (c2, s2), (c3, s3), (c4, s4), (c5, s5)]
    kw = (2.0 - (c1w * seed_cs[0][0] + s1w * seed_cs[0][1])
          - (cw2 * seed_cs[1][0] + sw2 * seed_cs[1][1]))
    if not want_viol:
        a0, b0, ch0, sl0 = k.lim[0]
        a1, b1, ch1, sl1 = k.lim[1]
        ok_w = ((c1w * a0 + s1w * b0 >= ch0 - sl0) & (cw2 * a1 + sw2 * b1 >= ch1 - sl1)
                & (miss <= MISS_TOL))
        return pairs, None, kw + _arm_feasible_cost(k, 2, pairs[2:], seed_cs[2:], ok_w), r
    vw = (viol_score(xp, k, 0, c1w, s1w) + viol_score(xp, k, 1, cw2, sw2)
          + (miss > MISS_TOL) * (1.0 + miss))
    va, ka = _arm_variants(k, 2, pairs[2:], seed_cs[2:])
    return pairs, vw + va, kw + ka, r


def pose_search(model: ChainModel, R: np.ndarray, p: np.ndarray, seed_q: np.ndarray,
                w2_grid: np.ndarray, ordered: bool = True, want_score: bool = True
                ) -> PoseSearch:
    """Evaluate every branch at every free value ``w2_grid`` (N, G) (q of waist_w2, rad) for
    hand poses R (N, 3, 3), p (N, 3) (robot base frame) and pick, per target, a feasible
    candidate, else the least-violating one. ``ordered``: the columns are in order of
    preference, the first with a feasible candidate wins and at it the candidate nearest
    ``seed_q`` (N, 7) (chordal distance; the rule :func:`pose_scalar` follows); otherwise the
    nearest over the whole grid. Without ``want_score`` the violation of infeasible targets
    is not measured (``score`` is +inf and their ``cs`` arbitrary): cheaper."""
    N, G = w2_grid.shape
    tw2 = (w2_grid.T + model.offset[1])[:, None, :]  # (G, 1, N)
    cw2, sw2 = np.cos(tw2), np.sin(tw2)
    sigma = np.array([1.0, -1.0])[:, None]  # (2, 1)
    pairs, viol, cost, r = pose_base(model, R, p, seed_q, cw2, sw2, sigma, want_score)
    if ordered:  # the chordal cost is below 14: a rank step of 100 dominates it
        cost = cost + 100.0 * np.arange(G)[None, :, None, None]
    cost = cost.reshape(-1, N)  # (4 * G * 2, N)
    if want_score:
        viol = viol.reshape(-1, N)
        cost = np.where(viol <= 0.0, cost, np.inf)
    best_f = np.argmin(cost, axis=0)
    rows = np.arange(N)
    any_f = np.isfinite(cost[best_f, rows])
    idx = best_f
    if want_score and not np.all(any_f):
        idx = np.where(any_f, best_f, np.argmin(viol, axis=0))
    bi, rest = np.divmod(idx, 2 * G)
    gi, si = np.divmod(rest, 2)
    cs = np.empty((N, 7, 2))
    for j, (c, s) in enumerate(pairs):
        cs[:, j, 0] = np.broadcast_to(c, (G, 2, N))[gi, si, rows]
        cs[:, j, 1] = np.broadcast_to(s, (G, 2, N))[gi, si, rows]
    bs = BRANCH_SIGNS[bi]
    cs = apply_branch(cs, bs[:, 0], bs[:, 1])
    branch = np.column_stack([sigma[si, 0], bs])
    score = viol[idx, rows] if want_score else np.where(any_f, 0.0, np.inf)
    return PoseSearch(cs=cs, feasible=any_f, cost=cost[idx, rows], score=score,
                      w2=w2_grid[rows, gi], branch=branch,
                      r_waist=np.broadcast_to(r, (G, 2, N))[gi, si, rows])


@lru_cache(maxsize=64)
def lim_arm(k: Consts) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(cos, sin of the limit mids, cos(half range) - slack) of the five arm joints, (5, 1)."""
    lim = k.lim[2:7]
    return (np.array([[v[0]] for v in lim]), np.array([[v[1]] for v in lim]),
            np.array([[v[2] - v[3]] for v in lim]))


def pose_prep(model: ChainModel, R: np.ndarray, p: np.ndarray, seed_q: np.ndarray,
              same_seed: bool = False):
    """Per-target inputs of :func:`pose_search_feasible`, computed once for several calls: one
    (24, N) array, rows 0-2 the elbow point g, 3-5 x5, 6-8 z5 (all in the w1 frame), 9 |g|^2
    (summed as the waist stage sums it), 10-16 and 17-23 cos and sin of the seed's DH angles.
    ``prep_take(prep, idx)`` selects targets. ``same_seed``: every row of seed_q is the same
    (its cos/sin are computed once)."""
    k = consts(model)
    N = p.shape[0]
    R9 = np.ascontiguousarray(R.reshape(N, 9).T)  # rows: R[:, i, j], contiguous
    p3 = np.ascontiguousarray(p.T)
    g, x5, z5 = pose_targets(k, R9, p3)
    out = np.empty((24, N))
    for i in range(3):
        out[i], out[3 + i], out[6 + i] = g[i], x5[i], z5[i]
    out[9] = out[0] * out[0] + out[1] * out[1] + out[2] * out[2]
    if same_seed:  # one seed for all targets: its cos/sin once
        th = (seed_q[0] + model.offset)[:, None]
        out[10:17], out[17:24] = np.cos(th), np.sin(th)
    else:
        th_seed = (seed_q + model.offset).T
        np.cos(th_seed, out=out[10:17])
        np.sin(th_seed, out=out[17:24])
    return out


def prep_take(prep, idx: np.ndarray):
    """The targets ``idx`` of a :func:`pose_prep` result."""
    return prep[:, idx]


def pose_search_feasible(model: ChainModel, R: np.ndarray, p: np.ndarray, seed_q: np.ndarray,
                         w2_grid: np.ndarray, prep=None, same_grid: bool | None = None,
                         same_seed: bool | None = None, score: bool = False) -> PoseSearch:
    """:func:`pose_search` with ``ordered=True, want_score=False`` (the same answer, bit for
    bit), cheaper: the waist circle/sphere test for every (target, free value), the waist
    roots only where it meets (and w2 is inside its limits), the arm stages only for the roots
    that are also inside the waist_w1 limits (flat, compacted arrays in target-major order, so
    that each target's first feasible column is found without a sort; the same arithmetic as
    :func:`pose_search`, operation for operation). Infeasible targets get ``feasible=False``,
    score and cost +inf and an arbitrary (finite) ``cs``. ``prep``: the :func:`pose_prep` of
    exactly these targets, when already computed (R, p, seed_q unused). ``same_grid`` /
    ``same_seed``: the caller knows that every row of the grid / every seed is the same
    (None: tested here). ``score``: for targets without a feasible candidate, also the least
    violating candidate among the exact waist roots (``score`` its violation, as
    :func:`pose_search` measures it, and its cs, w2, branch, r_waist; +inf and arbitrary where
    no waist root of any column is exact) - the zoom's start, cheaper than the dense search
    (which also ranks the inexact roots)."""
    k = consts(model)
    N, G = w2_grid.shape
    P = pose_prep(model, R, p, seed_q) if prep is None else prep
    s2c, R1, t1 = k.s2, k.R1, k.t1
    # Per free value (shared by all targets when every row of the grid is the same).
    if same_grid is None:
        same_grid = bool(np.all(w2_grid == w2_grid[:1]))
    shared = N > 1 and same_grid
    wg = w2_grid[:1] if shared else w2_grid
    tw2 = wg + model.offset[1]
    cw2, sw2 = np.cos(tw2), np.sin(tw2)
    a0 = cw2 * s2c[0] - sw2 * s2c[1]
    a1 = sw2 * s2c[0] + cw2 * s2c[1]
    swx, swy, swz = mv(R1, t1, a0, a1, s2c[2] + 0.0 * a0)
    la, lb, lch, lsl = k.lim[1]
    ok_w2 = cw2 * la + sw2 * lb >= lch - lsl
    gx, gy, gz, g2 = P[0][:, None], P[1][:, None], P[2][:, None], P[9][:, None]
    A = gx * swx + gy * swy
    B = gy * swx - gx * swy
    K = 0.5 * ((((g2 + swx * swx) + swy * swy) + swz * swz) - k.d3 * k.d3) - gz * swz
    r = np.sqrt(A * A + B * B)
    aK = np.abs(K)
    sing = r < 1e-12
    ok = aK - r <= MISS_TOL
    if sing.any():
        ok = np.where(sing, aK <= MISS_TOL, ok)
    ok &= ok_w2
    pf = np.flatnonzero(ok)  # (target, column) pairs, target-major
    pt, pg = np.divmod(pf, G)
    A, B, K, r = A.ravel()[pf], B.ravel()[pf], K.ravel()[pf], r.ravel()[pf]
    if shared:
        cwp, swp = cw2[0, pg], sw2[0, pg]
    else:
        cwp, swp = cw2.ravel()[pf], sw2.ravel()[pf]
    # Both roots: (pair, root) with root 0 sigma = +1, as in waist_roots.
    rr = np.maximum(r, TINY)
    x = np.minimum(np.maximum(K / rr, -1.0), 1.0)
    sq = np.sqrt(np.maximum(1.0 - x * x, 0.0))
    Ax, Bx, Bs, As = A * x, B * x, B * sq, A * sq
    c1w = np.empty((pf.size, 2))
    s1w = np.empty((pf.size, 2))
    np.divide(Ax - Bs, rr, out=c1w[:, 0])
    np.divide(Ax + Bs, rr, out=c1w[:, 1])
    np.divide(Bx + As, rr, out=s1w[:, 0])
    np.divide(Bx - As, rr, out=s1w[:, 1])
    sp = r < 1e-12
    if sp.any():
        c1w[sp] = P[10, pt[sp], None]
        s1w[sp] = P[17, pt[sp], None]
    a_, b_, ch_, sl_ = k.lim[0]
    dw1 = c1w * a_ + s1w * b_
    okc = (dw1 >= ch_ - sl_).ravel()
    if score:  # every exact root is a candidate (the waist_w1 limits join the violation)
        cf = np.arange(okc.size)
        vw1 = np.maximum(ch_ - sl_ - dw1, 0.0).ravel()
    else:
        cf = np.flatnonzero(okc)  # candidates (target, column, root), in that order
    cp = cf >> 1
    F = cf.size
    ti = pt[cp]
    c1f, s1f = c1w.ravel()[cf], s1w.ravel()[cf]
    cwf, swf = cwp[cp], swp[cp]
    # The seed's cos/sin rows: one column when all targets share the seed (unseeded calls).
    if same_seed is None:
        same_seed = N == 1 or bool(np.all(P[10:24] == P[10:24, :1]))
    if same_seed:
        V = P[:9, ti]
        Z = P[10:24, :1]  # (14, 1)
    else:
        V = P[:, ti]  # (24, F)
        Z = V[10:24]
    # Into arm frame 0 (waist_to_arm), the point g and the axes x5, z5 stacked: rows 0-2 of
    # each component block.
    Ex, Ey, Ez = into_arm_frame0(V, c1f, s1f, cwf, swf, t1, R1, s2c, k.R2)
    # Shoulder (stage_shoulder, b_sh = +1).
    ex, ey, ez = Ex[0], Ey[0], Ez[0]
    rho = np.sqrt(ex * ex + ey * ey)
    nrm = np.maximum(np.sqrt(rho * rho + ez * ez), TINY)
    rr = np.maximum(rho, TINY)
    C = np.empty((5, F))
    S = np.empty((5, F))
    np.divide(-ex, rr, out=C[0])
    np.divide(-ey, rr, out=S[0])
    sg = rho <= SINGULAR_EPS * nrm
    if sg.any():
        C[0, sg], S[0, sg] = np.broadcast_to(Z[2], (F,))[sg], np.broadcast_to(Z[9], (F,))[sg]
    np.divide(ez, nrm, out=C[1])
    np.divide(rho, nrm, out=S[1])
    # The shoulder joints' limits (both signs of sin theta_2, as _arm_feasible_cost tests them
    # below): candidates that fit neither have no feasible branch and are dropped here.
    la, lb, lim = lim_arm(k)
    d0 = C[0] * la[0] + S[0] * lb[0]
    ca1, sb1 = C[1] * la[1], S[1] * lb[1]
    keep = ((d0 >= lim[0]) & (ca1 + sb1 >= lim[1])) | ((-d0 >= lim[0]) & (ca1 - sb1 >= lim[1]))
    Ex, Ey, Ez = Ex[1:], Ey[1:], Ez[1:]  # x5, z5 (the elbow point is done with)
    if not score and np.count_nonzero(keep) < 0.6 * F:  # (else compacting costs more)
        sel = np.flatnonzero(keep)
        F = sel.size
        C2, S2 = np.empty((5, F)), np.empty((5, F))
        C2[:2], S2[:2] = C[:2, sel], S[:2, sel]
        C, S = C2, S2
        Ex, Ey, Ez = Ex[:, sel], Ey[:, sel], Ez[:, sel]
        c1f, s1f, cwf, swf = c1f[sel], s1f[sel], cwf[sel], swf[sel]
        cf, cp, ti = cf[sel], cp[sel], ti[sel]
        if Z.shape[1] != 1:
            Z = Z[:, sel]
    c1, s1, c2, s2 = C[0], S[0], C[1], S[1]
    vx, vy, vz = Ex, Ey, Ez
    xx = c1 * vx + s1 * vy
    yy = -s1 * vx + c1 * vy
    m0 = c2 * xx + s2 * vz
    m2 = -s2 * xx + c2 * vz
    # Elbow (stage_elbow, b_el = +1): columns x (row 0) and z (row 1) of M.
    mz0, mz1, mz2 = m0[1], yy[1], m2[1]
    r4 = np.sqrt(mz0 * mz0 + mz1 * mz1)
    rr = np.maximum(r4, TINY)
    np.divide(-mz0, rr, out=C[2])
    np.divide(-mz1, rr, out=S[2])
    se = r4 <= SINGULAR_EPS
    if se.any():
        C[2, se], S[2, se] = np.broadcast_to(Z[4], (F,))[se], np.broadcast_to(Z[11], (F,))[se]
    C[3], S[3] = mz2, r4
    c3, s3, c4, s4 = C[2], S[2], C[3], S[3]
    y0 = c3 * m0[0] + s3 * yy[0]
    y1 = -s3 * m0[0] + c3 * yy[0]
    n11 = c4 * y0 + s4 * m2[0]
    n5 = np.maximum(np.sqrt(n11 * n11 + y1 * y1), TINY)
    np.divide(n11, n5, out=C[4])
    np.divide(y1, n5, out=S[4])
    # Limits and seed cost of the arm joints (_arm_feasible_cost), five joints at once.
    SA, SB = Z[2:7], Z[9:14]
    Pd = C * la + S * lb
    Md = np.empty_like(Pd)
    np.negative(Pd[0::2], out=Md[0::2])  # joints 1, 3, 5 flip both cos and sin
    Md[1::2] = C[1::2] * la[1::2] - S[1::2] * lb[1::2]  # joints 2, 4 only the sin
    okp = Pd >= lim
    okm = Md >= lim
    KP = C * SA + S * SB
    KM = np.empty_like(KP)
    np.negative(KP[0::2], out=KM[0::2])
    KM[1::2] = C[1::2] * SA[1::2] - S[1::2] * SB[1::2]
    sh_ok = (okp[0] & okp[1], okm[0] & okm[1])
    el_ok = (okp[3] & okp[4], okm[3] & okm[4])
    sh_k = (KP[0] + KP[1], KM[0] + KM[1])
    el_k = (KP[3] + KP[4], KM[3] + KM[4])
    kw = (2.0 - (c1f * Z[0] + s1f * Z[7])) - (cwf * Z[1] + swf * Z[8])
    rank = 100.0 * pg[cp]
    key = np.empty((4, F))
    if score:
        vp = np.maximum(lim - Pd, 0.0)
        vm = np.maximum(lim - Md, 0.0)
        vio = np.empty((4, F))
    for b, (ish, iel) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
        same = ish == iel
        okb = sh_ok[ish] & el_ok[iel] & (okp[2] if same else okm[2])
        if score:
            okb &= okc
            vs = (vp[0] + vp[1], vm[0] + vm[1])
            ve = (vp[3] + vp[4], vm[3] + vm[4])
            vio[b] = vw1 + ((vs[ish] + (vp[2] if same else vm[2])) + ve[iel])
        cst = 5.0 - (sh_k[ish] + el_k[iel] + (KP[2] if same else KM[2]))
        kb = (kw + np.where(okb, cst, np.inf)) + rank
        key[b] = kb
    # Per candidate the best branch (first on ties), then per target the first column with a
    # feasible candidate (the rank keeps columns apart) and there the better root.
    m01 = np.minimum(key[0], key[1])
    kmin = np.minimum(m01, np.minimum(key[2], key[3]))
    # The first branch at the minimum (argmin's rule), without a strided argmin.
    bi = np.where(key[2] == kmin, 2, 3)
    bi[key[1] == kmin] = 1
    bi[key[0] == kmin] = 0
    fin = np.flatnonzero(kmin < np.inf)
    tf = ti[fin]
    first = np.ones(fin.size, bool)
    first[1:] = tf[1:] != tf[:-1]
    pos = np.flatnonzero(first)
    win = fin[pos]
    # The other root of the same pair, when also feasible, wins if its key is lower, or equal
    # with a lower branch index (pose_search's order: branch, column, root).
    nx = pos + 1
    has = nx < fin.size
    alt = np.where(has, fin[np.minimum(nx, fin.size - 1)], 0)
    two = has & (cp[alt] == cp[win])
    if two.any():
        a_, w_ = alt[two], win[two]
        better = (kmin[a_] < kmin[w_]) | ((kmin[a_] == kmin[w_]) & (bi[a_] < bi[w_]))
        w_[better] = a_[better]
        win[two] = w_
    tw = ti[win]
    bw = bi[win]
    feas = np.zeros(N, bool)
    feas[tw] = True
    sco = np.where(feas, 0.0, np.inf)
    if score and F:
        # Targets without a feasible candidate: the least violating one (first on ties).
        vb = np.argmin(vio, axis=0)
        vmin = vio[vb, np.arange(F)]
        bad = ~feas[ti]
        cb = np.flatnonzero(bad)
        if cb.size:
            tb = ti[cb]
            starts = np.flatnonzero(np.r_[True, tb[1:] != tb[:-1]])
            tmin = np.minimum.reduceat(vmin[cb], starts)
            seg = np.repeat(np.arange(starts.size), np.diff(np.r_[starts, cb.size]))
            hit = np.flatnonzero(vmin[cb] == tmin[seg])
            hs = seg[hit]
            firsth = np.r_[True, hs[1:] != hs[:-1]]
            wv = cb[hit[firsth]]
            win = np.concatenate([win, wv])
            bw = np.concatenate([bw, vb[wv]])
            tw = ti[win]
            sco[ti[wv]] = vmin[wv]
    # The winners' pairs with their branch applied (apply_branch's sign flips, written out):
    # sin theta_2 flips (theta_1, theta_2, theta_3) -> (theta_1 + pi, -theta_2, theta_3 + pi),
    # sin theta_4 flips (theta_3, theta_4, theta_5) -> (theta_3 + pi, -theta_4, theta_5 + pi).
    bs = BRANCH_SIGNS[bw]
    bsh, bel = bs[:, 0], bs[:, 1]
    Cw, Sw = C[:, win], S[:, win]
    Cw[0] *= bsh
    Sw[0] *= bsh
    Sw[1] *= bsh
    f3 = bsh * bel
    Cw[2] *= f3
    Sw[2] *= f3
    Sw[3] *= bel
    Cw[4] *= bel
    Sw[4] *= bel
    cs = np.zeros((N, 7, 2))  # infeasible targets: arbitrary (finite), theta = 0
    cs[:, :, 0] = 1.0
    csw = np.empty((7, 2, win.size))
    csw[0, 0], csw[0, 1] = c1f[win], s1f[win]
    csw[1, 0], csw[1, 1] = cwf[win], swf[win]
    csw[2:, 0], csw[2:, 1] = Cw, Sw
    cs[tw] = csw.transpose(2, 0, 1)
    bra = np.ones((N, 3))
    bra[tw, 0] = np.where(cf[win] & 1, -1.0, 1.0)
    bra[tw, 1:] = bs
    w2 = w2_grid[:, 0].copy()
    w2[tw] = w2_grid[tw, pg[cp[win]]]
    cst = np.full(N, np.inf)
    cst[tw] = kmin[win]
    rw = np.zeros(N)
    rw[tw] = r[cp[win]]
    return PoseSearch(cs=cs, feasible=feas, cost=cst, score=sco, w2=w2, branch=bra,
                      r_waist=rw)
