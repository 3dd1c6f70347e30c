"""The 7-DOF closed form for targets the feasible search leaves: the violation-scored search
(:func:`pose_search_scored`), one branch at given w2 (:func:`pose_branch`), cos/sin pairs to
q (:func:`cs_to_q`) and all eight solutions at a given waist_w2 (:func:`chain_pose_ik`).

Angles rad, lengths m, poses in the robot base frame.
"""

from __future__ import annotations

import numpy as np

from armplan.ik.analytic import (ChainModel, LIMIT_TOL, NotApplicable, SINGULAR_EPS, TWO_PI,
                                 chain_model, wrap_to_limits)
from armplan.ik.kernel import (MISS_TOL, TINY, XP_NUMPY, consts, into_arm_frame0, mv, pose_targets,
                               stage_waist)
from armplan.ik.search import BRANCH_SIGNS, PoseSearch, apply_branch, lim_arm, pose_base, pose_prep
from armplan.model.robot import Chain


def pose_search_scored(model: ChainModel, w2_grid: np.ndarray, prep, full: bool = False):
    """:func:`pose_search` (ordered, with the violation score) for the targets of ``prep`` (a
    :func:`pose_prep` result, (24, N)) over ``w2_grid`` (N, G): the same arithmetic and the
    same choice, bit for bit, with the arm joints stacked (fewer, larger array operations;
    meant for few targets, every candidate is evaluated). ``full``: also return every
    candidate's violation, (8, G, N) with branch index ``si * 4 + b`` (sigma_w1 = +1, -1;
    b in BRANCH_SIGNS order)."""
    k = consts(model)
    N, G = w2_grid.shape
    V = prep[:, None, None, :]  # (24, 1, 1, N)
    tw2 = (w2_grid.T + model.offset[1])[:, None, :]  # (G, 1, N)
    cw2, sw2 = np.cos(tw2), np.sin(tw2)
    sigma = np.array([1.0, -1.0])[:, None]  # (2, 1)
    s2c, R1, t1 = k.s2, k.R1, k.t1
    a0 = cw2 * s2c[0] - sw2 * s2c[1]
    a1 = sw2 * s2c[0] + cw2 * s2c[1]
    swx, swy, swz = mv(R1, t1, a0, a1, s2c[2] + 0.0 * a0)
    gx, gy, gz = V[0, 0], V[1, 0], V[2, 0]  # (1, N)
    A = gx * swx + gy * swy
    B = gy * swx - gx * swy
    K = 0.5 * ((((V[9, 0] + swx * swx) + swy * swy) + swz * swz) - k.d3 * k.d3) - gz * swz
    r = np.sqrt(A * A + B * B)  # (G, 1, N)
    rr = np.maximum(r, TINY)
    x = np.minimum(np.maximum(K / rr, -1.0), 1.0)
    sq = np.sqrt(np.maximum(1.0 - x * x, 0.0))
    sing = r < 1e-12
    c1w = (A * x - sigma * B * sq) / rr  # (G, 2, N)
    s1w = (B * x + sigma * A * sq) / rr
    aK = np.abs(K)
    miss = np.maximum(aK - r, 0.0)
    if sing.any():
        c1w = np.where(sing, V[10, 0], c1w)
        s1w = np.where(sing, V[17, 0], s1w)
        miss = np.where(sing, aK, miss)
    l0, l1 = k.lim[0], k.lim[1]
    vw = (np.maximum(l0[2] - l0[3] - (c1w * l0[0] + s1w * l0[1]), 0.0)
          + np.maximum(l1[2] - l1[3] - (cw2 * l1[0] + sw2 * l1[1]), 0.0)
          + (miss > MISS_TOL) * (1.0 + miss))
    X = c1w.shape
    Ex, Ey, Ez = into_arm_frame0(V, c1w, s1w, cw2, sw2, t1, R1, s2c, k.R2)
    ex, ey, ez = Ex[0], Ey[0], Ez[0]
    rho = np.sqrt(ex * ex + ey * ey)
    nrm = np.maximum(np.sqrt(rho * rho + ez * ez), TINY)
    rr = np.maximum(rho, TINY)
    C = np.empty((5,) + X)
    S = np.empty((5,) + X)
    np.divide(-ex, rr, out=C[0])
    np.divide(-ey, rr, out=S[0])
    sg = rho <= SINGULAR_EPS * nrm
    if sg.any():
        C[0] = np.where(sg, V[12, 0], C[0])
        S[0] = np.where(sg, V[19, 0], S[0])
    np.divide(ez, nrm, out=C[1])
    np.divide(rho, nrm, out=S[1])
    c1, s1, c2, s2 = C[0], S[0], C[1], S[1]
    vx, vy, vz = Ex[1:], Ey[1:], Ez[1:]
    xx = c1 * vx + s1 * vy
    yy = -s1 * vx + c1 * vy
    m0 = c2 * xx + s2 * vz
    m2 = -s2 * xx + c2 * vz
    mz0, mz1, mz2 = m0[1], yy[1], m2[1]
    r4 = np.sqrt(mz0 * mz0 + mz1 * mz1)
    rr = np.maximum(r4, TINY)
    np.divide(-mz0, rr, out=C[2])
    np.divide(-mz1, rr, out=S[2])
    se = r4 <= SINGULAR_EPS
    if se.any():
        C[2] = np.where(se, V[14, 0], C[2])
        S[2] = np.where(se, V[21, 0], S[2])
    C[3], S[3] = mz2, r4
    c3, s3, c4, s4 = C[2], S[2], C[3], S[3]
    y0 = c3 * m0[0] + s3 * yy[0]
    y1 = -s3 * m0[0] + c3 * yy[0]
    n11 = c4 * y0 + s4 * m2[0]
    n5 = np.maximum(np.sqrt(n11 * n11 + y1 * y1), TINY)
    np.divide(n11, n5, out=C[4])
    np.divide(y1, n5, out=S[4])
    # _arm_variants, the five joints stacked.
    la, lb, lim = (a[..., None, None] for a in lim_arm(k))  # (5, 1, 1, 1)
    SA, SB = V[12:17], V[19:24]
    Pd = C * la + S * lb
    Md = C * la - S * lb
    KP = C * SA + S * SB
    KM = C * SA - S * SB
    vp = np.maximum(lim - Pd, 0.0)
    vm = np.maximum(lim - Md, 0.0)
    vm[0::2] = np.maximum(lim[0::2] + Pd[0::2], 0.0)
    kp = 1.0 - KP
    km = 1.0 - KM
    km[0::2] = 1.0 + KP[0::2]
    sh_v, el_v = (vp[0] + vp[1], vm[0] + vm[1]), (vp[3] + vp[4], vm[3] + vm[4])
    sh_k, el_k = (kp[0] + kp[1], km[0] + km[1]), (kp[3] + kp[4], km[3] + km[4])
    kw = (2.0 - (c1w * V[10, 0] + s1w * V[17, 0])) - (cw2 * V[11, 0] + sw2 * V[18, 0])
    rank = 100.0 * np.arange(G)[:, None, None]
    viol = np.empty((4,) + X)
    cost = np.empty((4,) + X)
    for b, (ish, iel) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
        same = ish == iel
        viol[b] = vw + ((sh_v[ish] + (vp[2] if same else vm[2])) + el_v[iel])
        cost[b] = (kw + ((sh_k[ish] + (kp[2] if same else km[2])) + el_k[iel])) + rank
    viol_full = np.moveaxis(viol, 2, 0).reshape(8, G, N) if full else None
    cost = cost.reshape(-1, N)
    viol = viol.reshape(-1, N)
    cost = np.where(viol <= 0.0, cost, np.inf)
    best_f = np.argmin(cost, axis=0)
    rows = np.arange(N)
    any_f = np.isfinite(cost[best_f, rows])
    idx = best_f
    if not np.all(any_f):
        idx = np.where(any_f, best_f, np.argmin(viol, axis=0))
    bi, rest = np.divmod(idx, 2 * G)
    gi, si = np.divmod(rest, 2)
    cs = np.empty((N, 7, 2))
    cs[:, 0, 0], cs[:, 0, 1] = c1w[gi, si, rows], s1w[gi, si, rows]
    cs[:, 1, 0], cs[:, 1, 1] = cw2[gi, 0, rows], sw2[gi, 0, rows]
    cs[:, 2:, 0] = C[:, gi, si, rows].T
    cs[:, 2:, 1] = S[:, gi, si, rows].T
    bs = BRANCH_SIGNS[bi]
    cs = apply_branch(cs, bs[:, 0], bs[:, 1])
    ps = PoseSearch(cs=cs, feasible=any_f, cost=cost[idx, rows], score=viol[idx, rows],
                    w2=w2_grid[rows, gi], branch=np.column_stack([sigma[si, 0], bs]),
                    r_waist=r[gi, 0, rows])
    return (ps, viol_full) if full else ps


def pose_branch(model: ChainModel, R: np.ndarray, p: np.ndarray, seed_q: np.ndarray,
                w2: np.ndarray, branch: np.ndarray, prep=None):
    """One branch ``branch`` (N, 3) = (sigma_w1, b_sh, b_el) at free values ``w2`` (N,) (q,
    rad) per target: (cs (N, 7, 2), feasible (N,), cost (N,), score (N,), r_waist (N,)) as in
    :func:`pose_search` (the same arithmetic, written for one branch per row with the arm
    joints stacked). ``prep``: the :func:`pose_prep` of these rows (R, p, seed_q unused)."""
    k = consts(model)
    N = w2.shape[0]
    V = pose_prep(model, R, p, seed_q) if prep is None else prep
    tw2 = w2 + model.offset[1]
    cw2, sw2 = np.cos(tw2), np.sin(tw2)
    sigma = branch[:, 0]
    s2c, R1, t1 = k.s2, k.R1, k.t1
    a0 = cw2 * s2c[0] - sw2 * s2c[1]
    a1 = sw2 * s2c[0] + cw2 * s2c[1]
    swx, swy, swz = mv(R1, t1, a0, a1, s2c[2] + 0.0 * a0)
    gx, gy, gz = V[0], V[1], V[2]
    A = gx * swx + gy * swy
    B = gy * swx - gx * swy
    K = 0.5 * ((((V[9] + swx * swx) + swy * swy) + swz * swz) - k.d3 * k.d3) - gz * swz
    r = np.sqrt(A * A + B * B)
    rr = np.maximum(r, TINY)
    x = np.minimum(np.maximum(K / rr, -1.0), 1.0)
    sq = np.sqrt(np.maximum(1.0 - x * x, 0.0))
    sing = r < 1e-12
    c1w = (A * x - sigma * B * sq) / rr
    s1w = (B * x + sigma * A * sq) / rr
    aK = np.abs(K)
    miss = np.maximum(aK - r, 0.0)
    if sing.any():
        c1w = np.where(sing, V[10], c1w)
        s1w = np.where(sing, V[17], s1w)
        miss = np.where(sing, aK, miss)
    l0, l1 = k.lim[0], k.lim[1]
    vw = (np.maximum(l0[2] - l0[3] - (c1w * l0[0] + s1w * l0[1]), 0.0)
          + np.maximum(l1[2] - l1[3] - (cw2 * l1[0] + sw2 * l1[1]), 0.0)
          + (miss > MISS_TOL) * (1.0 + miss))
    Ex, Ey, Ez = into_arm_frame0(V, c1w, s1w, cw2, sw2, t1, R1, s2c, k.R2)
    ex, ey, ez = Ex[0], Ey[0], Ez[0]
    rho = np.sqrt(ex * ex + ey * ey)
    nrm = np.maximum(np.sqrt(rho * rho + ez * ez), TINY)
    rr = np.maximum(rho, TINY)
    C = np.empty((5, N))
    S = np.empty((5, N))
    np.divide(-ex, rr, out=C[0])
    np.divide(-ey, rr, out=S[0])
    sg = rho <= SINGULAR_EPS * nrm
    if sg.any():
        C[0, sg], S[0, sg] = V[12, sg], V[19, sg]
    np.divide(ez, nrm, out=C[1])
    np.divide(rho, nrm, out=S[1])
    c1, s1, c2, s2 = C[0], S[0], C[1], S[1]
    vx, vy, vz = Ex[1:], Ey[1:], Ez[1:]
    xx = c1 * vx + s1 * vy
    yy = -s1 * vx + c1 * vy
    m0 = c2 * xx + s2 * vz
    m2 = -s2 * xx + c2 * vz
    mz0, mz1, mz2 = m0[1], yy[1], m2[1]
    r4 = np.sqrt(mz0 * mz0 + mz1 * mz1)
    rr = np.maximum(r4, TINY)
    np.divide(-mz0, rr, out=C[2])
    np.divide(-mz1, rr, out=S[2])
    se = r4 <= SINGULAR_EPS
    if se.any():
        C[2, se], S[2, se] = V[14, se], V[21, se]
    C[3], S[3] = mz2, r4
    c3, s3, c4, s4 = C[2], S[2], C[3], S[3]
    y0 = c3 * m0[0] + s3 * yy[0]
    y1 = -s3 * m0[0] + c3 * yy[0]
    n11 = c4 * y0 + s4 * m2[0]
    n5 = np.maximum(np.sqrt(n11 * n11 + y1 * y1), TINY)
    np.divide(n11, n5, out=C[4])
    np.divide(y1, n5, out=S[4])
    # Violation and seed cost of the arm joints for this row's branch (_arm_variants).
    la, lb, lim = lim_arm(k)
    SA, SB = V[12:17], V[19:24]
    Pd = C * la + S * lb
    Md = C * la - S * lb
    KP = C * SA + S * SB
    KM = C * SA - S * SB
    vp = np.maximum(lim - Pd, 0.0)
    vm = np.maximum(lim - Md, 0.0)
    vm[0::2] = np.maximum(lim[0::2] + Pd[0::2], 0.0)
    kp = 1.0 - KP
    km = 1.0 - KM
    km[0::2] = 1.0 + KP[0::2]
    bsh, bel = branch[:, 1], branch[:, 2]
    sgn = np.stack([bsh, bsh, bsh * bel, bel, bel]) > 0  # (5, N): the unflipped variant
    va = np.where(sgn, vp, vm)
    ka = np.where(sgn, kp, km)
    viol = vw + (((va[0] + va[1]) + va[2]) + (va[3] + va[4]))
    kw = (2.0 - (c1w * V[10] + s1w * V[17])) - (cw2 * V[11] + sw2 * V[18])
    cost = kw + (((ka[0] + ka[1]) + ka[2]) + (ka[3] + ka[4]))
    # The branch's sign flips (apply_branch).
    f3 = bsh * bel
    C[0] *= bsh
    S[0] *= bsh
    S[1] *= bsh
    C[2] *= f3
    S[2] *= f3
    S[3] *= bel
    C[4] *= bel
    S[4] *= bel
    cs = np.empty((N, 7, 2))
    cs[:, 0, 0], cs[:, 0, 1] = c1w, s1w
    cs[:, 1, 0], cs[:, 1, 1] = cw2, sw2
    cs[:, 2:, 0], cs[:, 2:, 1] = C.T, S.T
    feas = viol <= 0.0
    return cs, feas, np.where(feas, cost, np.inf), viol, r


def cs_to_q(model: ChainModel, cs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Joint values q (..., n) from cos/sin pairs of DH angles (..., n, 2), wrapped into the
    limits; returns (q, inside)."""
    theta = np.arctan2(cs[..., 1], cs[..., 0])
    return _wrap_near(theta - model.offset, model.lower, model.upper)


def _wrap_near(q: np.ndarray, lower: np.ndarray, upper: np.ndarray, tol: float = LIMIT_TOL):
    """:func:`wrap_to_limits` for angles less than two turns from the range: np.mod by one
    conditional turn (the same values: fmod is exact there and numpy's sign fix-up adds one
    turn), ~3x faster; falls back to np.mod otherwise."""
    x = q - lower + tol
    lo_, hi_ = x.min(initial=0.0), x.max(initial=0.0)
    if not (lo_ >= -TWO_PI and hi_ < 2.0 * TWO_PI):
        return wrap_to_limits(q, lower, upper, tol)
    r = np.where(x < 0.0, x + TWO_PI, x)
    if hi_ >= TWO_PI:
        r = np.where(x >= TWO_PI, x - TWO_PI, r)
    w = lower + r - tol
    over = w - upper
    alt = w - TWO_PI
    use_alt = (over > tol) & ((lower - alt) < over)
    w = np.where(use_alt, alt, w)
    inside = np.all((w >= lower - tol) & (w <= upper + tol), axis=-1)
    return w, inside


def chain_pose_ik(chain: Chain, T: np.ndarray, free_value: float | np.ndarray,
                  seed: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All closed-form solutions of a 7-DOF chain (waist + arm) for a hand pose and a fixed
    value of its free joint, ``waist_w2``.

    For a fixed w2 the shoulder moves on a horizontal circle as w1 turns; the elbow point
    ``e = p - L z5`` (fixed by the pose) must lie at d3 from it: ``A cos w1 + B sin w1 = K``,
    two roots; then the arm's four frame-5 branches. T (4, 4) or (N, 4, 4): tool pose in the
    robot base frame; ``free_value`` q of waist_w2 (rad), scalar or (N,); ``seed`` (7,) rad
    settles singular joint pairs (and w1 when the elbow is on the w1 axis). Returns ``Q``
    (N, 8, 7) rad wrapped into the limits where possible (order: w1 root +/-, then branches
    (b_sh, b_el) = (+,+), (+,-), (-,+), (-,-)), ``exact`` (N, 8) (the circle meets the
    sphere: the pose is reached), ``inside`` (N, 8) within the limits; (8, 7), (8,), (8,)
    for a single T.
    """
    m = chain_model(chain)
    if m.kind != "waist_arm":
        raise NotApplicable("chain_pose_ik needs a 7-DOF waist + arm chain")
    T = np.asarray(T, dtype=float)
    single = T.ndim == 2
    T = T.reshape(-1, 4, 4)
    N = T.shape[0]
    w2 = np.broadcast_to(np.asarray(free_value, dtype=float), (N,))
    seed_q = np.broadcast_to(np.zeros(7) if seed is None else np.asarray(seed, float), (N, 7))
    tw2 = w2 + m.offset[1]
    cw2, sw2 = np.cos(tw2), np.sin(tw2)
    sigma = np.array([1.0, -1.0])[:, None]
    pairs, _, _, _ = pose_base(m, T[:, :3, :3], T[:, :3, 3], seed_q, cw2, sw2, sigma)
    cs = np.empty((2, N, 7, 2))
    for j, (c, s) in enumerate(pairs):
        cs[:, :, j, 0] = np.broadcast_to(c, (2, N))
        cs[:, :, j, 1] = np.broadcast_to(s, (2, N))
    allcs = np.stack([apply_branch(cs, b[0], b[1]) for b in BRANCH_SIGNS], 1)  # (2, 4, N, 7, 2)
    Q, inside = cs_to_q(m, allcs)
    Q = Q.transpose(2, 0, 1, 3).reshape(N, 8, 7)
    inside = inside.transpose(2, 0, 1).reshape(N, 8)
    k = consts(m)
    # Exactness: recompute the waist-stage miss (viol also counts limits).
    R9 = [T[:, i, j] for i in range(3) for j in range(3)]
    g, x5, z5 = pose_targets(k, R9, [T[:, i, 3] for i in range(3)])
    _, _, miss, _, _, _, _ = stage_waist(XP_NUMPY, k, g, x5, z5, cw2, sw2, sigma,
                                         (np.ones(N), np.zeros(N)))
    exact = np.repeat((np.broadcast_to(miss, (2, N)) <= MISS_TOL).T, 4, axis=1)
    if single:
        return Q[0], exact[0], inside[0]
    return Q, exact, inside
