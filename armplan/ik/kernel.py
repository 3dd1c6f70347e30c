"""The batch kernel of the 7-DOF closed form (waist w1, w2 + arm, waist_w2 free): the chain's
Python-float constants (:func:`consts`) and the stage functions (targets -> waist roots ->
shoulder -> elbow) on (cos, sin) pairs, vectorized over free values x waist roots x targets.

Angles rad, lengths m, poses in the robot base frame. The search that drives these stages is
:mod:`armplan.ik.search`; their scalar twin for single solves is :mod:`armplan.ik.scalar`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace
from functools import lru_cache

import numpy as np

from armplan.ik.analytic import ChainModel, LIMIT_TOL, SINGULAR_EPS


# --------------------------------------------------------------------------- 7-DOF kernel
#
# The batch kernel (numpy, vectorized over free values x waist roots x targets, the target
# axis last) and, in :func:`pose_scalar`, its scalar twin for single solves (numpy's per-call
# cost would dominate one target); the tests check that both give the same answers. Angles
# travel as (cos, sin) pairs; limits are tested as cos(q - mid) >= cos(half_range), so no
# atan2 is spent on candidates that are thrown away. The stage functions take the math
# namespace ``xp`` (numpy) explicitly so that they read like the formulas.

def _np_hypot(x, y):
    return np.sqrt(x * x + y * y)  # np.hypot is ~10x slower and the overflow guard is moot


def _np_where(c, a, b):
    return np.where(c, a, b) if np.any(c) else b


XP_NUMPY = SimpleNamespace(sqrt=np.sqrt, atan2=np.arctan2, hypot=_np_hypot, maximum=np.maximum,
                           minimum=np.minimum, where=_np_where, fabs=np.abs)

TINY = 1e-300


@dataclass(frozen=True, eq=False)
class Consts:
    """Python-float constants of a 7-DOF chain model for the kernel."""

    A0R: tuple
    A0t: tuple
    R1: tuple   # A_1 rotation, row-major
    t1: tuple
    R2: tuple   # A_2 rotation (w2 frame -> arm frame 0)
    s2: tuple   # A_2 translation: the shoulder in the w2 frame, m
    d3: float
    L: float
    Rt: tuple   # tool rotation (frame 5 -> tool), row-major
    lim: tuple  # per joint (cos(off + mid), sin(off + mid), cos(half range), slack) on theta
    off: tuple
    lo: tuple = ()
    hi: tuple = ()


@lru_cache(maxsize=64)
def consts(model: ChainModel) -> Consts:
    lim = []
    for j in range(model.n):
        mid = 0.5 * (model.lower[j] + model.upper[j]) + model.offset[j]
        hw = 0.5 * (model.upper[j] - model.lower[j])
        if hw >= math.pi:
            lim.append((1.0, 0.0, -2.0, 0.0))
        else:
            lim.append((math.cos(mid), math.sin(mid), math.cos(hw), math.sin(hw) * LIMIT_TOL))
    def f(a):  # clean rounding noise so that exact zeros and units cost nothing in _mtv
        out = []
        for x in np.ravel(a):
            x = float(x)
            for v in (0.0, 1.0, -1.0):
                if abs(x - v) < 1e-15:
                    x = v
            out.append(x)
        return tuple(out)

    A = model.A
    return Consts(f(A[0][:3, :3]), f(A[0][:3, 3]), f(A[1][:3, :3]), f(A[1][:3, 3]),
                   f(A[2][:3, :3]), f(A[2][:3, 3]), float(model.d3), float(model.L),
                   f(model.R_tool), tuple(lim), tuple(float(x) for x in model.offset),
                   tuple(float(x) for x in model.lower), tuple(float(x) for x in model.upper))


def _mtv(R: tuple, x, y, z):
    """R^T (x, y, z) for a row-major constant 3x3 R (zero and unit entries cost nothing)."""
    v = (x, y, z)
    out = []
    for col in range(3):
        acc = None
        for row in range(3):
            r = R[3 * row + col]
            if r == 0.0:
                continue
            term = v[row] if r == 1.0 else (-v[row] if r == -1.0 else r * v[row])
            acc = term if acc is None else acc + term
        out.append(acc if acc is not None else 0.0 * x)
    return tuple(out)


def into_arm_frame0(V, c1, s1, cw, sw, t1, R1: tuple, s2c, R2: tuple):
    """The point g and the axes x5, z5 (rows 0-2 of each component block of ``V``, robot base
    frame) expressed in arm frame 0 for waist angles given by their cosines and sines
    (c1, s1 of waist_w1; cw, sw of waist_w2), with the chain's constant offsets t1, s2c and
    rotations R1, R2. Returns (Ex, Ey, Ez): rows elbow point, x5, z5."""
    vx, vy, vz = V[0:9:3], V[1:9:3], V[2:9:3]
    ux = c1 * vx + s1 * vy
    uy = -s1 * vx + c1 * vy
    uz = np.broadcast_to(vz, ux.shape)
    if t1[0] != 0.0:
        ux[0] -= t1[0]
    if t1[1] != 0.0:
        uy[0] -= t1[1]
    if t1[2] != 0.0:
        uz = np.array(uz)
        uz[0] -= t1[2]
    lx, ly, lz = _mtv(R1, ux, uy, uz)
    mx = cw * lx + sw * ly
    my = -sw * lx + cw * ly
    if s2c[0] != 0.0:
        mx[0] -= s2c[0]
    if s2c[1] != 0.0:
        my[0] -= s2c[1]
    if s2c[2] != 0.0:
        lz = np.array(lz)
        lz[0] -= s2c[2]
    return _mtv(R2, mx, my, lz)


def mv(R: tuple, t: tuple, x, y, z):
    """R (x, y, z) + t for a row-major constant R and constant t (zeros skipped)."""
    v = (x, y, z)
    out = []
    for row in range(3):
        acc = None
        for col in range(3):
            r = R[3 * row + col]
            if r == 0.0:
                continue
            term = v[col] if r == 1.0 else (-v[col] if r == -1.0 else r * v[col])
            acc = term if acc is None else acc + term
        if acc is None:
            acc = 0.0 * x
        out.append(acc + t[row] if t[row] != 0.0 else acc)
    return tuple(out)


def _sub(x, c: float):
    return x - c if c != 0.0 else x


def viol_score(xp, k: Consts, j: int, c, s):
    """A monotone measure (0 inside) of how far angle j lies outside its limits."""
    a, b, chw, slack = k.lim[j]
    return xp.maximum(chw - slack - (c * a + s * b), 0.0)


def pose_targets(k: Consts, R, p, xp=XP_NUMPY):
    """Elbow point ``g`` and frame-5 x and z axes, all in the w1 frame (after A_0), for a hand
    pose; R is a row-major 9-sequence of arrays/floats, p a 3-sequence (robot base frame, m)."""
    Rt = k.Rt
    # R5 = R Rt^T: column c of R5 = sum_j R[:, j] Rt[c, j].
    x5 = [R[3 * i] * Rt[0] + R[3 * i + 1] * Rt[1] + R[3 * i + 2] * Rt[2] for i in range(3)]
    z5 = [R[3 * i] * Rt[6] + R[3 * i + 1] * Rt[7] + R[3 * i + 2] * Rt[8] for i in range(3)]
    e = [p[i] - k.L * z5[i] for i in range(3)]
    t = k.A0t
    g = _mtv(k.A0R, e[0] - t[0], e[1] - t[1], e[2] - t[2])
    return g, _mtv(k.A0R, *x5), _mtv(k.A0R, *z5)


def stage_waist(xp, k: Consts, g, x5, z5, cw2, sw2, sigma, seed_cs1):
    """Waist stage for a fixed theta_w2 (cos cw2, sin sw2): the two theta_w1 roots (``sigma`` =
    +1/-1) where the shoulder lies at d3 from the elbow. Returns (c1w, s1w, miss (m^2, 0 when
    exact), r (m^2; 0 when the elbow is on the w1 axis: w1 is free, the seed decides), elbow,
    x5 and z5 in arm frame 0)."""
    c1w, s1w, miss, r = waist_roots(xp, k, g, cw2, sw2, sigma, seed_cs1)
    return (c1w, s1w, miss, r, *waist_to_arm(k, c1w, s1w, cw2, sw2, g, x5, z5))


def waist_roots(xp, k: Consts, g, cw2, sw2, sigma, seed_cs1):
    """The theta_w1 roots of :func:`stage_waist`: (c1w, s1w, miss, r)."""
    s2, R1, t1 = k.s2, k.R1, k.t1
    a0 = cw2 * s2[0] - sw2 * s2[1]
    a1 = sw2 * s2[0] + cw2 * s2[1]
    swx, swy, swz = mv(R1, t1, a0, a1, s2[2] + 0.0 * a0)
    gx, gy, gz = g
    A = gx * swx + gy * swy
    B = gy * swx - gx * swy
    K = 0.5 * (gx * gx + gy * gy + gz * gz + swx * swx + swy * swy + swz * swz
               - k.d3 * k.d3) - gz * swz
    r = xp.hypot(A, B)
    rr = xp.maximum(r, TINY)
    x = xp.minimum(xp.maximum(K / rr, -1.0), 1.0)
    sq = xp.sqrt(xp.maximum(1.0 - x * x, 0.0))
    sing = r < 1e-12
    c1w = xp.where(sing, seed_cs1[0], (A * x - sigma * B * sq) / rr)
    s1w = xp.where(sing, seed_cs1[1], (B * x + sigma * A * sq) / rr)
    miss = xp.maximum(xp.fabs(K) - r, 0.0)
    miss = xp.where(sing, xp.fabs(K), miss)
    return c1w, s1w, miss, r


def waist_to_arm(k: Consts, c1w, s1w, cw2, sw2, g, x5, z5):
    """Elbow point g, x5 and z5 (w1 frame) moved into arm frame 0 through the waist angles."""
    s2, R1, t1 = k.s2, k.R1, k.t1

    def to_arm(vx, vy, vz, point):
        # Rz(-w1) v, then A_1^-1, then Rz(-w2), then A_2^-1.
        ux = c1w * vx + s1w * vy
        uy = -s1w * vx + c1w * vy
        if point:
            ux, uy, vz = _sub(ux, t1[0]), _sub(uy, t1[1]), _sub(vz, t1[2])
        lx, ly, lz = _mtv(R1, ux, uy, vz)
        mx = cw2 * lx + sw2 * ly
        my = -sw2 * lx + cw2 * ly
        if point:
            mx, my, lz = _sub(mx, s2[0]), _sub(my, s2[1]), _sub(lz, s2[2])
        return _mtv(k.R2, mx, my, lz)

    return to_arm(*g, True), to_arm(*x5, False), to_arm(*z5, False)


def stage_shoulder(xp, k: Consts, e, x5, z5, b_sh, seed_cs):
    """Arm joints 1, 2 (branch ``b_sh`` = sign sin theta_2) from the elbow ``e`` in arm frame 0,
    and the columns x, z of M = Ry(theta_2) Rz(-theta_1) R_5. ``seed_cs`` = (cos, sin) of the
    seed theta_1, used on the joint-1 axis."""
    ex, ey, ez = e
    rho = xp.hypot(ex, ey)
    nrm = xp.maximum(xp.hypot(rho, ez), TINY)
    sing = rho <= SINGULAR_EPS * nrm
    rr = xp.maximum(rho, TINY)
    c1 = xp.where(sing, seed_cs[0], -b_sh * ex / rr)
    s1 = xp.where(sing, seed_cs[1], -b_sh * ey / rr)
    c2 = ez / nrm
    s2 = b_sh * rho / nrm

    def m_col(v):
        x = c1 * v[0] + s1 * v[1]
        y = -s1 * v[0] + c1 * v[1]
        return (c2 * x + s2 * v[2], y, -s2 * x + c2 * v[2])

    return c1, s1, c2, s2, sing, m_col(x5), m_col(z5)


def stage_elbow(xp, k: Consts, mx, mz, b_el, seed_cs):
    """Arm joints 3, 4, 5 (branch ``b_el`` = sign sin theta_4) from the columns of M;
    ``seed_cs`` = (cos, sin) of the seed theta_3, used when the arm is straight or folded."""
    r4 = xp.hypot(mz[0], mz[1])
    sing = r4 <= SINGULAR_EPS
    rr = xp.maximum(r4, TINY)
    c4 = mz[2]
    s4 = b_el * r4
    c3 = xp.where(sing, seed_cs[0], -b_el * mz[0] / rr)
    s3 = xp.where(sing, seed_cs[1], -b_el * mz[1] / rr)
    y0 = c3 * mx[0] + s3 * mx[1]
    y1 = -s3 * mx[0] + c3 * mx[1]
    n11 = c4 * y0 + s4 * mx[2]
    n5 = xp.maximum(xp.hypot(n11, y1), TINY)
    return c3, s3, c4, s4, n11 / n5, y1 / n5, sing


MISS_TOL = 1e-14
"""m^2: slack on the circle/sphere intersection of the waist stage (exact up to rounding)."""
