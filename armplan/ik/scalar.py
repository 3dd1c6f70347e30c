"""The 7-DOF closed form and the chains' FK on Python floats, for single solves (numpy's per-call
cost would dominate one target): :func:`pose_scalar` (the same answers as
:func:`armplan.ik.search.pose_search`, checked by the tests), :func:`cs_to_q_scalar`,
:func:`fk_scalar`.

Angles rad, lengths m, poses in the robot base frame.
"""

from __future__ import annotations

import math
from functools import lru_cache

from armplan.ik.analytic import ChainModel, LIMIT_TOL, SINGULAR_EPS, TWO_PI
from armplan.ik.kernel import MISS_TOL, TINY, consts
from armplan.model.kinematics import chain_fold
from armplan.model.robot import Chain


def pose_scalar(model: ChainModel, R: list, p: list, seed_q: list, stages: list[list[float]],
                seed_cs: tuple[list, list] | None = None, only: tuple | None = None):
    """One 7-DOF pose target on Python floats: the same closed form as :func:`pose_search`
    written out scalar (numpy's per-call cost would dominate a single solve).

    R: row-major 9 floats, p: 3 floats (tool pose, robot base frame, m); seed_q: 7 floats
    (rad); ``stages``: lists of waist_w2 values (q, rad), tried in order; the first w2 with a
    feasible candidate wins and, at it, the candidate nearest the seed (chordal distance).
    Returns (cs: 7 (cos, sin) pairs of DH angles, w2, (sigma, b_sh, b_el), r_waist, candidates
    evaluated, chordal cost) or None when no candidate of any stage is exact and inside the
    limits. ``seed_cs``: (cos, sin) lists of the seed's DH angles, when already known;
    ``only``: a branch (sigma, b_sh, b_el) to restrict the search to.
    """
    k = consts(model)
    cos, sin, sqrt = math.cos, math.sin, math.sqrt
    Rt, L, d3 = k.Rt, k.L, k.d3
    # Frame 5 x and z axes, elbow point, all in the w1 frame (A_0^-1).
    r0, r1, r2, r3, r4_, r5, r6, r7, r8 = R
    x5 = (r0 * Rt[0] + r1 * Rt[1] + r2 * Rt[2], r3 * Rt[0] + r4_ * Rt[1] + r5 * Rt[2],
          r6 * Rt[0] + r7 * Rt[1] + r8 * Rt[2])
    z5 = (r0 * Rt[6] + r1 * Rt[7] + r2 * Rt[8], r3 * Rt[6] + r4_ * Rt[7] + r5 * Rt[8],
          r6 * Rt[6] + r7 * Rt[7] + r8 * Rt[8])
    A0, t0 = k.A0R, k.A0t
    e = (p[0] - L * z5[0] - t0[0], p[1] - L * z5[1] - t0[1], p[2] - L * z5[2] - t0[2])

    def mtv(M, v):
        return (M[0] * v[0] + M[3] * v[1] + M[6] * v[2], M[1] * v[0] + M[4] * v[1] + M[7] * v[2],
                M[2] * v[0] + M[5] * v[1] + M[8] * v[2])

    gx, gy, gz = mtv(A0, e)
    xx, xy, xz = mtv(A0, x5)
    zx, zy, zz = mtv(A0, z5)
    g2 = gx * gx + gy * gy + gz * gz
    if seed_cs is None:
        th = [seed_q[j] + k.off[j] for j in range(7)]
        sc = [cos(t) for t in th]
        ss = [sin(t) for t in th]
    else:
        sc, ss = seed_cs
    lim = k.lim
    R1, t1, R2, s2 = k.R1, k.t1, k.R2, k.s2
    q0, q1, q2, q3, q4, q5, q6, q7, q8 = R1
    u0, u1, u2, u3, u4, u5, u6, u7, u8 = R2
    off1 = k.off[1]
    best = None
    best_cost = math.inf
    evals = 0
    for stage in stages:
        for w2 in stage:
            tw = w2 + off1
            cw, sw = cos(tw), sin(tw)
            a_, b_, chw, sl = lim[1]
            if cw * a_ + sw * b_ < chw - sl:
                continue
            cost_w2 = 1.0 - (cw * sc[1] + sw * ss[1])
            a0 = cw * s2[0] - sw * s2[1]
            a1 = sw * s2[0] + cw * s2[1]
            swx = t1[0] + R1[0] * a0 + R1[1] * a1 + R1[2] * s2[2]
            swy = t1[1] + R1[3] * a0 + R1[4] * a1 + R1[5] * s2[2]
            swz = t1[2] + R1[6] * a0 + R1[7] * a1 + R1[8] * s2[2]
            A = gx * swx + gy * swy
            B = gy * swx - gx * swy
            K = 0.5 * (g2 + swx * swx + swy * swy + swz * swz - d3 * d3) - gz * swz
            r = sqrt(A * A + B * B)
            evals += 8
            if r < 1e-12:
                roots = ((sc[0], ss[0]),)
                if abs(K) > MISS_TOL:
                    continue
            else:
                if abs(K) - r > MISS_TOL:
                    continue
                x = max(-1.0, min(1.0, K / r))
                sq = sqrt(max(1.0 - x * x, 0.0))
                roots = (((A * x - B * sq) / r, (B * x + A * sq) / r),
                         ((A * x + B * sq) / r, (B * x - A * sq) / r))
            for ri, (c1w, s1w) in enumerate(roots):
                if only is not None and (ri == 0) != (only[0] > 0):
                    continue
                a_, b_, chw, sl = lim[0]
                if c1w * a_ + s1w * b_ < chw - sl:
                    continue
                cost_w = cost_w2 + 1.0 - (c1w * sc[0] + s1w * ss[0])
                # Into arm frame 0: Rz(-w1), A_1^-1, Rz(-w2), A_2^-1 (written out: this loop
                # is the cost of a single solve).
                ux = c1w * gx + s1w * gy - t1[0]
                uy = -s1w * gx + c1w * gy - t1[1]
                uz = gz - t1[2]
                lx = q0 * ux + q3 * uy + q6 * uz
                ly = q1 * ux + q4 * uy + q7 * uz
                lz = q2 * ux + q5 * uy + q8 * uz
                mx_ = cw * lx + sw * ly - s2[0]
                my_ = -sw * lx + cw * ly - s2[1]
                mz_ = lz - s2[2]
                ex = u0 * mx_ + u3 * my_ + u6 * mz_
                ey = u1 * mx_ + u4 * my_ + u7 * mz_
                ez = u2 * mx_ + u5 * my_ + u8 * mz_
                rho = sqrt(ex * ex + ey * ey)
                nrm = sqrt(rho * rho + ez * ez)
                if rho <= SINGULAR_EPS * nrm:
                    c1, s1 = sc[2], ss[2]
                else:
                    c1, s1 = -ex / rho, -ey / rho
                c2, s2_ = ez / nrm, rho / nrm
                # The shoulder joints first: if neither sign of sin theta_2 fits, stop here.
                l2, l3 = lim[2], lim[3]
                d2 = c1 * l2[0] + s1 * l2[1]
                d3a, d3b = c2 * l3[0], s2_ * l3[1]
                m2, m3 = l2[2] - l2[3], l3[2] - l3[3]
                ok_sh = (d2 >= m2 and d3a + d3b >= m3, -d2 >= m2 and d3a - d3b >= m3)
                if not (ok_sh[0] or ok_sh[1]):
                    continue
                ux = c1w * xx + s1w * xy
                uy = -s1w * xx + c1w * xy
                lx = q0 * ux + q3 * uy + q6 * xz
                ly = q1 * ux + q4 * uy + q7 * xz
                lz = q2 * ux + q5 * uy + q8 * xz
                mx_, my_ = cw * lx + sw * ly, -sw * lx + cw * ly
                Xx = u0 * mx_ + u3 * my_ + u6 * lz
                Xy = u1 * mx_ + u4 * my_ + u7 * lz
                Xz = u2 * mx_ + u5 * my_ + u8 * lz
                ux = c1w * zx + s1w * zy
                uy = -s1w * zx + c1w * zy
                lx = q0 * ux + q3 * uy + q6 * zz
                ly = q1 * ux + q4 * uy + q7 * zz
                lz = q2 * ux + q5 * uy + q8 * zz
                mx_, my_ = cw * lx + sw * ly, -sw * lx + cw * ly
                Zx = u0 * mx_ + u3 * my_ + u6 * lz
                Zy = u1 * mx_ + u4 * my_ + u7 * lz
                Zz = u2 * mx_ + u5 * my_ + u8 * lz
                # M columns x, z: Ry(th2) Rz(-th1) v.
                px_ = c1 * Xx + s1 * Xy
                mx0, mx1, mx2 = c2 * px_ + s2_ * Xz, -s1 * Xx + c1 * Xy, -s2_ * px_ + c2 * Xz
                pz_ = c1 * Zx + s1 * Zy
                mz0, mz1, mz2 = c2 * pz_ + s2_ * Zz, -s1 * Zx + c1 * Zy, -s2_ * pz_ + c2 * Zz
                r4 = sqrt(mz0 * mz0 + mz1 * mz1)
                if r4 <= SINGULAR_EPS:
                    c3, s3 = sc[4], ss[4]
                else:
                    c3, s3 = -mz0 / r4, -mz1 / r4
                c4, s4 = mz2, r4
                y0 = c3 * mx0 + s3 * mx1
                y1 = -s3 * mx0 + c3 * mx1
                n11 = c4 * y0 + s4 * mx2
                n5 = max(sqrt(n11 * n11 + y1 * y1), TINY)
                c5, s5 = n11 / n5, y1 / n5
                # Limits and seed cost of the five arm joints for both signs of each flip
                # (see apply_branch), then the four branches from those.
                l4, l5, l6 = lim[4:7]
                d4 = c3 * l4[0] + s3 * l4[1]
                d5a, d5b = c4 * l5[0], s4 * l5[1]
                d6 = c5 * l6[0] + s5 * l6[1]
                m4, m5, m6 = l4[2] - l4[3], l5[2] - l5[3], l6[2] - l6[3]
                ok_mid = (d4 >= m4, -d4 >= m4)
                ok_el = (d5a + d5b >= m5 and d6 >= m6, d5a - d5b >= m5 and -d6 >= m6)
                if not (ok_sh[0] or ok_sh[1]) or not (ok_el[0] or ok_el[1]):
                    continue
                k2 = c1 * sc[2] + s1 * ss[2]
                k3a, k3b = c2 * sc[3], s2_ * ss[3]
                k4 = c3 * sc[4] + s3 * ss[4]
                k5a, k5b = c4 * sc[5], s4 * ss[5]
                k6 = c5 * sc[6] + s5 * ss[6]
                cost_sh = (-k2 - k3a - k3b, k2 - k3a + k3b)
                cost_el = (-k5a - k5b - k6, -k5a + k5b + k6)
                for bi in range(2):
                    if not ok_sh[bi] or (only is not None and (bi == 0) != (only[1] > 0)):
                        continue
                    for ei in range(2):
                        mid = bi ^ ei  # theta_3 flips when exactly one of the two flips
                        if not ok_el[ei] or not ok_mid[mid]:
                            continue
                        if only is not None and (ei == 0) != (only[2] > 0):
                            continue
                        cost = cost_w + 5.0 + cost_sh[bi] + cost_el[ei] + (k4 if mid else -k4)
                        if cost < best_cost:
                            best_cost = cost
                            b_sh, b_el = (1.0, -1.0)[bi], (1.0, -1.0)[ei]
                            f3 = b_sh * b_el
                            pr = ((b_sh * c1, b_sh * s1), (c2, b_sh * s2_), (f3 * c3, f3 * s3),
                                  (c4, b_el * s4), (b_el * c5, b_el * s5))
                            best = ([(c1w, s1w), (cw, sw), *pr], w2,
                                    (1.0 if ri == 0 else -1.0, b_sh, b_el), r)
            if best is not None:
                return (*best, evals, best_cost)
    return None


def cs_to_q_scalar(model: ChainModel, cs: list) -> tuple[list[float], bool]:
    """q (n floats) from cos/sin pairs of DH angles, wrapped into the limits by 2 pi where
    possible; and whether all lie inside the limits (with LIMIT_TOL)."""
    k = consts(model)
    out = []
    inside = True
    for j, (c, s) in enumerate(cs):
        lo, hi = k.lo[j], k.hi[j]
        q = math.atan2(s, c) - k.off[j]
        w = lo + math.fmod(q - lo + LIMIT_TOL, TWO_PI)
        if w < lo - LIMIT_TOL:
            w += TWO_PI
        w -= LIMIT_TOL
        if w > hi + LIMIT_TOL and lo - (w - TWO_PI) < w - hi:
            w -= TWO_PI
        inside = inside and lo - LIMIT_TOL <= w <= hi + LIMIT_TOL
        out.append(w)
    return out, inside


@lru_cache(maxsize=64)
def _fk_consts(chain: Chain) -> tuple:
    A = chain_fold(chain).A
    return tuple((tuple(a[:3, :3].ravel().tolist()), tuple(a[:3, 3].tolist())) for a in A)


def fk_scalar(chain: Chain, q: list[float]) -> tuple[tuple, tuple]:
    """Tool rotation (row-major 9 floats) and position (3 floats, m) on Python floats: the same
    fold of the DH rows as :func:`armplan.model.kinematics.fk_rp`, for one configuration."""
    A = _fk_consts(chain)
    (r00, r01, r02, r10, r11, r12, r20, r21, r22), (px, py, pz) = A[0]
    cos, sin = math.cos, math.sin
    for i, qi in enumerate(q):
        c, s = cos(qi), sin(qi)
        r00, r01 = r00 * c + r01 * s, r01 * c - r00 * s
        r10, r11 = r10 * c + r11 * s, r11 * c - r10 * s
        r20, r21 = r20 * c + r21 * s, r21 * c - r20 * s
        (m00, m01, m02, m10, m11, m12, m20, m21, m22), (tx, ty, tz) = A[i + 1]
        px += r00 * tx + r01 * ty + r02 * tz
        py += r10 * tx + r11 * ty + r12 * tz
        pz += r20 * tx + r21 * ty + r22 * tz
        r00, r01, r02 = (r00 * m00 + r01 * m10 + r02 * m20, r00 * m01 + r01 * m11 + r02 * m21,
                         r00 * m02 + r01 * m12 + r02 * m22)
        r10, r11, r12 = (r10 * m00 + r11 * m10 + r12 * m20, r10 * m01 + r11 * m11 + r12 * m21,
                         r10 * m02 + r11 * m12 + r12 * m22)
        r20, r21, r22 = (r20 * m00 + r21 * m10 + r22 * m20, r20 * m01 + r21 * m11 + r22 * m21,
                         r20 * m02 + r21 * m12 + r22 * m22)
    return (r00, r01, r02, r10, r11, r12, r20, r21, r22), (px, py, pz)
