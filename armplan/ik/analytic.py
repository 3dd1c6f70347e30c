"""Closed-form inverse kinematics of the humanoid's chains (corrected from the paper's eq 2, 11-15).

Notation. Every chain is folded into constants ``T(theta) = A_0 Rz(theta_1) A_1 ... Rz(theta_n)
A_n`` where ``theta_i = q_i + offset_i`` is the DH joint angle of Table I/II (``offset_i`` the
row's ``theta_deg``) and ``A_n`` includes the tool. Angles are rad, lengths m, poses are in the
robot base frame (x forward, y left, z up) unless a docstring says otherwise.

The Table II arm, in its own frame 0 ("arm frame", origin at the shoulder point), is

    R_5 = Rz(theta_1) Ry(-theta_2) Rz(theta_3) Ry(-theta_4) Rz(theta_5),
    e   = d3 Rz(theta_1) Ry(-theta_2) z = d3 (-c1 s2, -s1 s2, c2)     (eq 8-10, the elbow),

because ``RotX(90) Rz(t) RotX(-90) = Ry(-t)``. Frames 3, 4 and 5 share their origin ``e``.
Hence (the corrected eq 11-15, all four branches ``b_sh = sign(sin theta_2)``,
``b_el = sign(sin theta_4)``):

    theta_2 = atan2(b_sh sqrt(ex^2 + ey^2), ez)
    theta_1 = atan2(-b_sh ey, -b_sh ex)          (the paper's atan2(py, px) is theta_1 + pi
                                                  whenever sin theta_2 > 0)
    M = Ry(theta_2) Rz(-theta_1) R_5 = Rz(theta_3) Ry(-theta_4) Rz(theta_5)
    theta_4 = atan2(b_el sqrt(M13^2 + M23^2), M33)
    theta_3 = atan2(-b_el M23, -b_el M13)
    theta_5 = atan2(N21, N11),  N = Ry(theta_4) Rz(-theta_3) M   (exact for any theta_3)

Singularities: ``sin theta_2 = 0`` (elbow on the joint-1 axis, only theta_1 +/- theta_3 is
determined: theta_1 keeps its seed value) and ``sin theta_4 = 0`` (straight or folded arm, only
theta_3 +/- theta_5 is determined: theta_3 keeps its seed value). Both give an exact solution
and a flag, never NaN.

The hand (tool) point lies on z5 at ``L`` (0.44577 m) from the elbow, so theta_5 does not move
it, and a hand position leaves the elbow free on a circle (the swivel, see
:func:`arm_wrist_ik`). A 5-DOF arm reaches a hand pose (R, p) only if ``|e| = d3`` with
``e = p - L z_hand``: position priority keeps ``p`` and turns the hand, orientation priority
keeps ``R`` and moves the hand to the nearest point where ``|e| = d3``.

The 7-DOF chains (waist w1, w2 + arm) have one free parameter. armplan frees ``waist_w2`` (the
lateral bend): its range is narrow (+/-30 deg), so a few values cover it, and for a fixed w2
the shoulder moves on a horizontal circle as w1 turns; the elbow point (fixed by the hand
pose) must lie at ``d3`` from it, ``A cos(theta_w1) + B sin(theta_w1) = K``: up to two w1,
then the arm's four branches (:func:`chain_pose_ik`, 8 solutions). (Freeing w1 instead, as
ERRATA.md sketches, is the same circle/sphere construction with the roles swapped.) The
waist's own singularity is the elbow on the w1 axis (A = B = 0): w1 is then free and keeps
the seed's value ("waist" flag). The search over w2 for joint limits and seed distance
lives in :mod:`armplan.ik.api`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace
from functools import lru_cache

import numpy as np

from armplan.model.robot import Chain, dh_transform, rot_x, trans

TWO_PI = 2.0 * math.pi

SINGULAR_EPS = 1e-12
"""|sin| (dimensionless) below which a joint pair is treated as exactly singular and the seed
decides the first joint of the pair."""

SINGULAR_FLAG = 1e-6
"""|sin theta| (dimensionless) below which a solution is flagged near-singular."""

LIMIT_TOL = 1e-9
"""rad: slack on joint limits, the same as :meth:`Chain.within_limits`."""

_STRUCT_TOL = 1e-9


class NotApplicable(Exception):
    """The chain does not have the structure the closed forms assume (internal: the caller
    falls back to the numerical solver)."""


# --------------------------------------------------------------------------- chain structure

@dataclass(frozen=True, eq=False)
class ChainModel:
    """A chain split into the parts the closed forms use.

    ``kind`` is ``"arm"`` (5 joints), ``"waist"`` (2) or ``"waist_arm"`` (7).
    ``A`` (n + 1, 4, 4): ``T = A_0 Rz(theta_1) A_1 ... Rz(theta_n) A_n`` (tool included).
    ``offset`` (n,) rad: ``theta = q + offset``. ``lower``/``upper`` (n,) rad, limits on q.
    Arm constants: ``d3`` (m, shoulder to elbow), ``L`` (m, elbow to the tool point along z5),
    ``R_tool`` (3, 3), frame 5 -> tool frame. ``arm_start`` index of the arm's joint 1.
    ``swivel_ref`` (3,): the direction, in arm frame 0, that swivel angle 0 points the elbow
    to (straight down in the robot base frame at the waist's zero configuration).
    """

    kind: str
    A: np.ndarray
    offset: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    arm_start: int
    d3: float
    L: float
    R_tool: np.ndarray
    swivel_ref: np.ndarray

    @property
    def n(self) -> int:
        return self.offset.shape[0]


def _fold(chain: Chain) -> tuple[np.ndarray, np.ndarray]:
    """Constants ``A`` (n + 1, 4, 4) and offsets (n,) of ``T = A_0 Rz(th_1) A_1 ... A_n``."""
    mats, offs = [], []
    cur = chain.base.copy()
    for row in chain.rows:
        if row.joint:
            mats.append(cur @ rot_x(row.alpha) @ trans(row.a, 0, 0))
            offs.append(row.theta)
            cur = trans(0, 0, row.d)
        else:
            cur = cur @ dh_transform(row)
    mats.append(cur @ chain.tool)
    return np.array(mats), np.array(offs)


def _close(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.max(np.abs(a - b)) < _STRUCT_TOL)


@lru_cache(maxsize=64)
def chain_model(chain: Chain) -> ChainModel:
    """The closed-form structure of ``chain``; raises :class:`NotApplicable` if it has none.

    Recognised: the Table II arm (5 joints: alphas 0, 90, -90, 90, -90 deg, all a = 0, only
    d3 non-zero, a tool translated along z5), the Table I waist (2 joints, alpha_w2 = 90 deg)
    and waist + arm (7 joints).
    """
    A, off = _fold(chain)
    n = len(off)
    lo, hi = chain.lower.copy(), chain.upper.copy()
    if n == 2:
        if not _close(A[1][:3, :3], rot_x(math.pi / 2)[:3, :3]):
            raise NotApplicable("waist: expected alpha_w2 = 90 deg")
        return ChainModel("waist", A, off, lo, hi, -1, 0.0, 0.0, np.eye(3), np.zeros(3))
    if n == 5:
        kind, j = "arm", 0
    elif n == 7:
        kind, j = "waist_arm", 2
        if abs(A[1][2, 2]) > 1 - 1e-9:
            raise NotApplicable("waist: the w1 and w2 axes are parallel")
    else:
        raise NotApplicable(f"no closed form for a {n}-joint chain")
    r90, rm90 = rot_x(math.pi / 2), rot_x(-math.pi / 2)
    d3 = float(A[j + 3][2, 3])
    if not (_close(A[j + 1], r90) and _close(A[j + 2], rm90)
            and _close(A[j + 3], trans(0, 0, d3) @ r90) and _close(A[j + 4], rm90)):
        raise NotApplicable("arm: not the Table II structure")
    tool = A[j + 5]
    if abs(tool[0, 3]) > _STRUCT_TOL or abs(tool[1, 3]) > _STRUCT_TOL or d3 <= 0:
        raise NotApplicable("arm: the tool point is not on the forearm axis z5")
    L = float(tool[2, 3])
    # Swivel reference: base-frame "down" expressed in arm frame 0 at the waist's zero.
    F0 = A[0]
    for i in range(j):
        F0 = F0 @ _rz4(off[i]) @ A[i + 1]
    ref = F0[:3, :3].T @ np.array([0.0, 0.0, -1.0])
    return ChainModel(kind, A, off, lo, hi, j, d3, L, tool[:3, :3].copy(), ref)


def _rz4(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def supports(chain: Chain) -> bool:
    """True if the chain has closed-form IK (see :func:`chain_model`)."""
    try:
        chain_model(chain)
    except NotApplicable:
        return False
    return True


# --------------------------------------------------------------------------- angle helpers

def wrap_to_limits(q: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                   tol: float = LIMIT_TOL) -> tuple[np.ndarray, np.ndarray]:
    """Shift each angle of ``q`` (..., n) by a multiple of 2 pi into [lower, upper] when possible.

    Returns ``(q_wrapped, inside)``: where no multiple fits, the representative nearest to
    the range is returned and ``inside`` (...) is False.
    """
    q = np.asarray(q, dtype=float)
    w = lower + np.mod(q - lower + tol, TWO_PI) - tol  # in [lower - tol, lower + 2 pi - tol)
    over = w - upper  # > tol: outside; compare with the representative one turn lower
    alt = w - TWO_PI
    use_alt = (over > tol) & ((lower - alt) < over)
    w = np.where(use_alt, alt, w)
    inside = np.all((w >= lower - tol) & (w <= upper + tol), axis=-1)
    return w, inside


def limit_violation(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Sum over joints of the distance (rad) outside [lower, upper]; (...,) for q (..., n)."""
    return np.sum(np.maximum(lower - q, 0.0) + np.maximum(q - upper, 0.0), axis=-1)


# --------------------------------------------------------------------------- the arm, frame 5

def arm_frame5_ik(R5: np.ndarray, e: np.ndarray, b_sh, b_el, seed_theta: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Corrected eq 11-15: Table II arm angles for a frame-5 pose, one branch, vectorized.

    R5 (..., 3, 3) and e (..., 3) (m): frame 5 in arm frame 0 (``e`` is the elbow point, frames
    3-5 share their origin); ``b_sh`` = sign of sin theta_2, ``b_el`` = sign of sin theta_4
    (+1/-1, broadcastable to ``...``); ``seed_theta`` (..., 5) DH angles used at singularities.
    Returns DH angles ``theta`` (..., 5) rad (not wrapped), and boolean flags ``shoulder`` and
    ``elbow`` (...) for near-singular solutions. If ``|e| != d3`` the elbow direction is kept.
    """
    ex, ey, ez = e[..., 0], e[..., 1], e[..., 2]
    rho = np.hypot(ex, ey)
    nrm = np.hypot(rho, ez)
    b_sh = np.asarray(b_sh, dtype=float)
    b_el = np.asarray(b_el, dtype=float)
    sing_sh = rho <= SINGULAR_EPS * np.maximum(nrm, 1e-300)
    th1 = np.where(sing_sh, seed_theta[..., 0], np.arctan2(-b_sh * ey, -b_sh * ex))
    th2 = np.arctan2(b_sh * rho, ez)
    c1, s1, c2, s2 = np.cos(th1), np.sin(th1), np.cos(th2), np.sin(th2)
    # X = Rz(-th1) R5, M = Ry(th2) X (only columns 0 and 2 and row 2 needed).
    X0 = c1[..., None] * R5[..., 0, :] + s1[..., None] * R5[..., 1, :]
    X1 = -s1[..., None] * R5[..., 0, :] + c1[..., None] * R5[..., 1, :]
    X2 = R5[..., 2, :]
    M0 = c2[..., None] * X0 + s2[..., None] * X2
    M1 = X1
    M2 = -s2[..., None] * X0 + c2[..., None] * X2
    m13, m23, m33 = M0[..., 2], M1[..., 2], M2[..., 2]
    r4 = np.hypot(m13, m23)
    sing_el = r4 <= SINGULAR_EPS
    th4 = np.arctan2(b_el * r4, m33)
    th3 = np.where(sing_el, seed_theta[..., 2], np.arctan2(-b_el * m23, -b_el * m13))
    c3, s3, c4, s4 = np.cos(th3), np.sin(th3), np.cos(th4), np.sin(th4)
    # N = Ry(th4) Rz(-th3) M = Rz(th5): first column.
    y0 = c3 * M0[..., 0] + s3 * M1[..., 0]
    y1 = -s3 * M0[..., 0] + c3 * M1[..., 0]
    n11 = c4 * y0 + s4 * M2[..., 0]
    th5 = np.arctan2(y1, n11)
    theta = np.stack([th1, th2, th3, th4, th5], axis=-1)
    flag_sh = np.abs(np.sin(th2)) < SINGULAR_FLAG
    flag_el = np.abs(np.sin(th4)) < SINGULAR_FLAG
    return theta, flag_sh, flag_el


def arm_fk5(theta: np.ndarray, d3: float) -> tuple[np.ndarray, np.ndarray]:
    """Table II forward kinematics in arm frame 0: frame-5 rotation (..., 3, 3) and origin
    (the elbow point, ..., 3, m) for DH angles ``theta`` (..., 5) rad."""
    theta = np.asarray(theta, dtype=float)
    R = np.broadcast_to(np.eye(3), theta.shape[:-1] + (3, 3)).copy()
    for i, ax in enumerate("zyzyz"):
        R = R @ (_rz3(theta[..., i]) if ax == "z" else _ry3(-theta[..., i]))
    P = _rz3(theta[..., 0]) @ _ry3(-theta[..., 1])
    return R, d3 * P[..., :, 2]


def _rz3(t: np.ndarray) -> np.ndarray:
    c, s = np.cos(t), np.sin(t)
    z, o = np.zeros_like(c), np.ones_like(c)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1),
                     np.stack([z, z, o], -1)], -2)


def _ry3(t: np.ndarray) -> np.ndarray:
    c, s = np.cos(t), np.sin(t)
    z, o = np.zeros_like(c), np.ones_like(c)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1),
                     np.stack([-s, z, c], -1)], -2)


ARM_BRANCHES = ((1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0))
"""The four arm branches as (sign sin theta_2, sign sin theta_4)."""


def arm_frame5_all(R5: np.ndarray, e: np.ndarray, seed_theta: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All four branches of :func:`arm_frame5_ik`: theta (..., 4, 5), flags (..., 4)."""
    b_sh = np.array([b[0] for b in ARM_BRANCHES])
    b_el = np.array([b[1] for b in ARM_BRANCHES])
    return arm_frame5_ik(R5[..., None, :, :], e[..., None, :], b_sh, b_el,
                         seed_theta[..., None, :])


# --------------------------------------------------------------------------- frames

def _inv(T: np.ndarray) -> np.ndarray:
    Ti = np.eye(4)
    Ti[:3, :3] = T[:3, :3].T
    Ti[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return Ti


def waist_frames(model: ChainModel, th_w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Arm frame 0 in the robot base frame for waist DH angles ``th_w`` (..., 2): R (..., 3, 3),
    p (..., 3) m."""
    A = model.A
    R = A[0][:3, :3] @ _rz3(th_w[..., 0]) @ A[1][:3, :3]
    p = A[0][:3, 3] + (A[0][:3, :3] @ _rz3(th_w[..., 0]) @ A[1][:3, 3])
    R2 = R @ _rz3(th_w[..., 1])
    p = p + R2 @ A[2][:3, 3]
    return R2 @ A[2][:3, :3], p


# --------------------------------------------------------------------------- waist (eq 2)

def waist_ik(chain: Chain, T: np.ndarray | None = None, position: np.ndarray | None = None,
             seed: np.ndarray | None = None) -> tuple[list[np.ndarray], list[str]]:
    """Closed-form IK of the 2-DOF waist chain (Table I, eq 2).

    With ``T`` (4, 4), the pose of the chain's last frame (frame a) in the robot base frame:
    eq 2, ``theta_w2 = atan2(r31, r32)``, ``theta_w1 = atan2(r13, -r23)`` on the rotation
    seen from frame 0 (unique, no singularity; the position follows and is checked by the
    caller). With only ``position`` (3,) m: the height fixes theta_w2 (two roots), the
    bearing fixes theta_w1; singular ("waist" flag, w1 from the seed) when the point lies on
    the w1 axis. Returns (list of q (2,) rad, wrapped into the limits where possible, flags).
    """
    m = chain_model(chain)
    if m.kind != "waist":
        raise NotApplicable("not a waist chain")
    seed_th = (np.zeros(2) if seed is None else np.asarray(seed, float)) + m.offset
    A0i = _inv(m.A[0])
    flags: list[str] = []
    if T is not None:
        # R0 = Rz(w1) RotX(90) Rz(w2) (frame 0 -> frame a, tool rotation removed).
        R0 = A0i[:3, :3] @ np.asarray(T, float)[:3, :3] @ m.A[2][:3, :3].T
        th2 = math.atan2(R0[2, 0], R0[2, 1])
        th1 = math.atan2(R0[0, 2], -R0[1, 2])
        sols = [np.array([th1, th2])]
    else:
        pl = A0i[:3, :3] @ np.asarray(position, float) + A0i[:3, 3]
        # p_local = Rz(w1) (t1 + R1 Rz(w2) t2); z: t1z + R1[2] . Rz(w2) t2 = pz.
        t1, R1, t2 = m.A[1][:3, 3], m.A[1][:3, :3], m.A[2][:3, 3]
        a = R1[2, 0] * t2[0] + R1[2, 1] * t2[1]
        b = -R1[2, 0] * t2[1] + R1[2, 1] * t2[0]
        k = pl[2] - t1[2] - R1[2, 2] * t2[2]
        roots = _acos_sin_roots(a, b, k)
        sols = []
        for th2 in roots:
            v = t1 + R1 @ (_rz3(np.array(th2)) @ t2)
            rv, rp = math.hypot(v[0], v[1]), math.hypot(pl[0], pl[1])
            if rv < SINGULAR_FLAG or rp < SINGULAR_FLAG:
                flags.append("waist")
                th1 = float(seed_th[0])
            else:
                th1 = math.atan2(pl[1], pl[0]) - math.atan2(v[1], v[0])
            sols.append(np.array([th1, th2]))
    out = [wrap_to_limits(s - m.offset, m.lower, m.upper)[0] for s in sols]
    return out, sorted(set(flags))


def _acos_sin_roots(a: float, b: float, k: float) -> list[float]:
    """Solutions t of ``a cos t + b sin t = k``; the closest one when there is none."""
    r = math.hypot(a, b)
    if r < 1e-300:
        return [0.0]
    base = math.atan2(b, a)
    x = max(-1.0, min(1.0, k / r))
    d = math.acos(x)
    return [base + d, base - d] if d > 0 else [base]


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

_TINY = 1e-300


@dataclass(frozen=True, eq=False)
class _Consts:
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
def _consts(model: ChainModel) -> _Consts:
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
    return _Consts(f(A[0][:3, :3]), f(A[0][:3, 3]), f(A[1][:3, :3]), f(A[1][:3, 3]),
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


def _into_arm_frame0(V, c1, s1, cw, sw, t1, R1: tuple, s2c, R2: tuple):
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


def _mv(R: tuple, t: tuple, x, y, z):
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


def _viol(xp, k: _Consts, j: int, c, s):
    """A monotone measure (0 inside) of how far angle j lies outside its limits."""
    a, b, chw, slack = k.lim[j]
    return xp.maximum(chw - slack - (c * a + s * b), 0.0)


def pose_targets(k: _Consts, R, p, xp=XP_NUMPY):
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


def stage_waist(xp, k: _Consts, g, x5, z5, cw2, sw2, sigma, seed_cs1):
    """Waist stage for a fixed theta_w2 (cos cw2, sin sw2): the two theta_w1 roots (``sigma`` =
    +1/-1) where the shoulder lies at d3 from the elbow. Returns (c1w, s1w, miss (m^2, 0 when
    exact), r (m^2; 0 when the elbow is on the w1 axis: w1 is free, the seed decides), elbow,
    x5 and z5 in arm frame 0)."""
    c1w, s1w, miss, r = waist_roots(xp, k, g, cw2, sw2, sigma, seed_cs1)
    return (c1w, s1w, miss, r, *waist_to_arm(k, c1w, s1w, cw2, sw2, g, x5, z5))


def waist_roots(xp, k: _Consts, g, cw2, sw2, sigma, seed_cs1):
    """The theta_w1 roots of :func:`stage_waist`: (c1w, s1w, miss, r)."""
    s2, R1, t1 = k.s2, k.R1, k.t1
    a0 = cw2 * s2[0] - sw2 * s2[1]
    a1 = sw2 * s2[0] + cw2 * s2[1]
    swx, swy, swz = _mv(R1, t1, a0, a1, s2[2] + 0.0 * a0)
    gx, gy, gz = g
    A = gx * swx + gy * swy
    B = gy * swx - gx * swy
    K = 0.5 * (gx * gx + gy * gy + gz * gz + swx * swx + swy * swy + swz * swz
               - k.d3 * k.d3) - gz * swz
    r = xp.hypot(A, B)
    rr = xp.maximum(r, _TINY)
    x = xp.minimum(xp.maximum(K / rr, -1.0), 1.0)
    sq = xp.sqrt(xp.maximum(1.0 - x * x, 0.0))
    sing = r < 1e-12
    c1w = xp.where(sing, seed_cs1[0], (A * x - sigma * B * sq) / rr)
    s1w = xp.where(sing, seed_cs1[1], (B * x + sigma * A * sq) / rr)
    miss = xp.maximum(xp.fabs(K) - r, 0.0)
    miss = xp.where(sing, xp.fabs(K), miss)
    return c1w, s1w, miss, r


def waist_to_arm(k: _Consts, c1w, s1w, cw2, sw2, g, x5, z5):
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


def stage_shoulder(xp, k: _Consts, e, x5, z5, b_sh, seed_cs):
    """Arm joints 1, 2 (branch ``b_sh`` = sign sin theta_2) from the elbow ``e`` in arm frame 0,
    and the columns x, z of M = Ry(theta_2) Rz(-theta_1) R_5. ``seed_cs`` = (cos, sin) of the
    seed theta_1, used on the joint-1 axis."""
    ex, ey, ez = e
    rho = xp.hypot(ex, ey)
    nrm = xp.maximum(xp.hypot(rho, ez), _TINY)
    sing = rho <= SINGULAR_EPS * nrm
    rr = xp.maximum(rho, _TINY)
    c1 = xp.where(sing, seed_cs[0], -b_sh * ex / rr)
    s1 = xp.where(sing, seed_cs[1], -b_sh * ey / rr)
    c2 = ez / nrm
    s2 = b_sh * rho / nrm

    def m_col(v):
        x = c1 * v[0] + s1 * v[1]
        y = -s1 * v[0] + c1 * v[1]
        return (c2 * x + s2 * v[2], y, -s2 * x + c2 * v[2])

    return c1, s1, c2, s2, sing, m_col(x5), m_col(z5)


def stage_elbow(xp, k: _Consts, mx, mz, b_el, seed_cs):
    """Arm joints 3, 4, 5 (branch ``b_el`` = sign sin theta_4) from the columns of M;
    ``seed_cs`` = (cos, sin) of the seed theta_3, used when the arm is straight or folded."""
    r4 = xp.hypot(mz[0], mz[1])
    sing = r4 <= SINGULAR_EPS
    rr = xp.maximum(r4, _TINY)
    c4 = mz[2]
    s4 = b_el * r4
    c3 = xp.where(sing, seed_cs[0], -b_el * mz[0] / rr)
    s3 = xp.where(sing, seed_cs[1], -b_el * mz[1] / rr)
    y0 = c3 * mx[0] + s3 * mx[1]
    y1 = -s3 * mx[0] + c3 * mx[1]
    n11 = c4 * y0 + s4 * mx[2]
    n5 = xp.maximum(xp.hypot(n11, y1), _TINY)
    return c3, s3, c4, s4, n11 / n5, y1 / n5, sing


MISS_TOL = 1e-14
"""m^2: slack on the circle/sphere intersection of the waist stage (exact up to rounding)."""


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


_BRANCH_SIGNS = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]])  # (b_sh, b_el)


def _arm_feasible_cost(k: _Consts, j0: int, pairs, seed_cs, ok_w):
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
    for b_sh, b_el in _BRANCH_SIGNS:
        same = b_sh * b_el > 0
        ok = sh_ok[b_sh] & el_ok[b_el] & (okp[2] if same else okm[2])
        cst = 5.0 - (sh_k[b_sh] + el_k[b_el] + (kp[2] if same else km[2]))
        out.append(np.where(ok, cst, np.inf))
    return np.stack(out, 0)


def _arm_variants(k: _Consts, j0: int, pairs, seed_cs):
    """Violation and seed cost (4, ...) of the four arm branches (order of ``_BRANCH_SIGNS``)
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
    for b_sh, b_el in _BRANCH_SIGNS:
        mid_v = vp[2] if b_sh * b_el > 0 else vm[2]
        mid_k = kp[2] if b_sh * b_el > 0 else km[2]
        out_v.append(sh_v[b_sh] + mid_v + el_v[b_el])
        out_c.append(sh_k[b_sh] + mid_k + el_k[b_el])
    return np.stack(out_v, 0), np.stack(out_c, 0)


def _pose_base(model: ChainModel, R: np.ndarray, p: np.ndarray, seed_q: np.ndarray,
               cw2: np.ndarray, sw2: np.ndarray, sigma, want_viol: bool = True):
    """Waist roots and the (+1, +1) arm branch; the target axis N is the last one of every
    array (contiguous broadcasting): per-target inputs are (N,), cw2/sw2 (..., N).
    Returns pairs, violation and cost (4, ..., N) and r_waist; without ``want_viol`` the
    violation is None and the cost is +inf for candidates outside the limits."""
    k = _consts(model)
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
    vw = (_viol(xp, k, 0, c1w, s1w) + _viol(xp, k, 1, cw2, sw2)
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
    pairs, viol, cost, r = _pose_base(model, R, p, seed_q, cw2, sw2, sigma, want_score)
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
    bs = _BRANCH_SIGNS[bi]
    cs = apply_branch(cs, bs[:, 0], bs[:, 1])
    branch = np.column_stack([sigma[si, 0], bs])
    score = viol[idx, rows] if want_score else np.where(any_f, 0.0, np.inf)
    return PoseSearch(cs=cs, feasible=any_f, cost=cost[idx, rows], score=score,
                      w2=w2_grid[rows, gi], branch=branch,
                      r_waist=np.broadcast_to(r, (G, 2, N))[gi, si, rows])


@lru_cache(maxsize=64)
def _lim_arm(k: _Consts) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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
    k = _consts(model)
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
    k = _consts(model)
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
    swx, swy, swz = _mv(R1, t1, a0, a1, s2c[2] + 0.0 * a0)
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
    rr = np.maximum(r, _TINY)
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
    Ex, Ey, Ez = _into_arm_frame0(V, c1f, s1f, cwf, swf, t1, R1, s2c, k.R2)
    # Shoulder (stage_shoulder, b_sh = +1).
    ex, ey, ez = Ex[0], Ey[0], Ez[0]
    rho = np.sqrt(ex * ex + ey * ey)
    nrm = np.maximum(np.sqrt(rho * rho + ez * ez), _TINY)
    rr = np.maximum(rho, _TINY)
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
    la, lb, lim = _lim_arm(k)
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
    rr = np.maximum(r4, _TINY)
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
    n5 = np.maximum(np.sqrt(n11 * n11 + y1 * y1), _TINY)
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
    bs = _BRANCH_SIGNS[bw]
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


def pose_search_scored(model: ChainModel, w2_grid: np.ndarray, prep) -> PoseSearch:
    """:func:`pose_search` (ordered, with the violation score) for the targets of ``prep`` (a
    :func:`pose_prep` result, (24, N)) over ``w2_grid`` (N, G): the same arithmetic and the
    same choice, bit for bit, with the arm joints stacked (fewer, larger array operations;
    meant for few targets, every candidate is evaluated)."""
    k = _consts(model)
    N, G = w2_grid.shape
    V = prep[:, None, None, :]  # (24, 1, 1, N)
    tw2 = (w2_grid.T + model.offset[1])[:, None, :]  # (G, 1, N)
    cw2, sw2 = np.cos(tw2), np.sin(tw2)
    sigma = np.array([1.0, -1.0])[:, None]  # (2, 1)
    s2c, R1, t1 = k.s2, k.R1, k.t1
    a0 = cw2 * s2c[0] - sw2 * s2c[1]
    a1 = sw2 * s2c[0] + cw2 * s2c[1]
    swx, swy, swz = _mv(R1, t1, a0, a1, s2c[2] + 0.0 * a0)
    gx, gy, gz = V[0, 0], V[1, 0], V[2, 0]  # (1, N)
    A = gx * swx + gy * swy
    B = gy * swx - gx * swy
    K = 0.5 * ((((V[9, 0] + swx * swx) + swy * swy) + swz * swz) - k.d3 * k.d3) - gz * swz
    r = np.sqrt(A * A + B * B)  # (G, 1, N)
    rr = np.maximum(r, _TINY)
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
    Ex, Ey, Ez = _into_arm_frame0(V, c1w, s1w, cw2, sw2, t1, R1, s2c, k.R2)
    ex, ey, ez = Ex[0], Ey[0], Ez[0]
    rho = np.sqrt(ex * ex + ey * ey)
    nrm = np.maximum(np.sqrt(rho * rho + ez * ez), _TINY)
    rr = np.maximum(rho, _TINY)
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
    rr = np.maximum(r4, _TINY)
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
    n5 = np.maximum(np.sqrt(n11 * n11 + y1 * y1), _TINY)
    np.divide(n11, n5, out=C[4])
    np.divide(y1, n5, out=S[4])
    # _arm_variants, the five joints stacked.
    la, lb, lim = (a[..., None, None] for a in _lim_arm(k))  # (5, 1, 1, 1)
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
    bs = _BRANCH_SIGNS[bi]
    cs = apply_branch(cs, bs[:, 0], bs[:, 1])
    return PoseSearch(cs=cs, feasible=any_f, cost=cost[idx, rows], score=viol[idx, rows],
                      w2=w2_grid[rows, gi], branch=np.column_stack([sigma[si, 0], bs]),
                      r_waist=r[gi, 0, rows])


def pose_branch(model: ChainModel, R: np.ndarray, p: np.ndarray, seed_q: np.ndarray,
                w2: np.ndarray, branch: np.ndarray, prep=None):
    """One branch ``branch`` (N, 3) = (sigma_w1, b_sh, b_el) at free values ``w2`` (N,) (q,
    rad) per target: (cs (N, 7, 2), feasible (N,), cost (N,), score (N,), r_waist (N,)) as in
    :func:`pose_search` (the same arithmetic, written for one branch per row with the arm
    joints stacked). ``prep``: the :func:`pose_prep` of these rows (R, p, seed_q unused)."""
    k = _consts(model)
    N = w2.shape[0]
    V = pose_prep(model, R, p, seed_q) if prep is None else prep
    tw2 = w2 + model.offset[1]
    cw2, sw2 = np.cos(tw2), np.sin(tw2)
    sigma = branch[:, 0]
    s2c, R1, t1 = k.s2, k.R1, k.t1
    a0 = cw2 * s2c[0] - sw2 * s2c[1]
    a1 = sw2 * s2c[0] + cw2 * s2c[1]
    swx, swy, swz = _mv(R1, t1, a0, a1, s2c[2] + 0.0 * a0)
    gx, gy, gz = V[0], V[1], V[2]
    A = gx * swx + gy * swy
    B = gy * swx - gx * swy
    K = 0.5 * ((((V[9] + swx * swx) + swy * swy) + swz * swz) - k.d3 * k.d3) - gz * swz
    r = np.sqrt(A * A + B * B)
    rr = np.maximum(r, _TINY)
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
    Ex, Ey, Ez = _into_arm_frame0(V, c1w, s1w, cw2, sw2, t1, R1, s2c, k.R2)
    ex, ey, ez = Ex[0], Ey[0], Ez[0]
    rho = np.sqrt(ex * ex + ey * ey)
    nrm = np.maximum(np.sqrt(rho * rho + ez * ez), _TINY)
    rr = np.maximum(rho, _TINY)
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
    rr = np.maximum(r4, _TINY)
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
    n5 = np.maximum(np.sqrt(n11 * n11 + y1 * y1), _TINY)
    np.divide(n11, n5, out=C[4])
    np.divide(y1, n5, out=S[4])
    # Violation and seed cost of the arm joints for this row's branch (_arm_variants).
    la, lb, lim = _lim_arm(k)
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
    pairs, _, _, _ = _pose_base(m, T[:, :3, :3], T[:, :3, 3], seed_q, cw2, sw2, sigma)
    cs = np.empty((2, N, 7, 2))
    for j, (c, s) in enumerate(pairs):
        cs[:, :, j, 0] = np.broadcast_to(c, (2, N))
        cs[:, :, j, 1] = np.broadcast_to(s, (2, N))
    allcs = np.stack([apply_branch(cs, b[0], b[1]) for b in _BRANCH_SIGNS], 1)  # (2, 4, N, 7, 2)
    Q, inside = cs_to_q(m, allcs)
    Q = Q.transpose(2, 0, 1, 3).reshape(N, 8, 7)
    inside = inside.transpose(2, 0, 1).reshape(N, 8)
    k = _consts(m)
    # Exactness: recompute the waist-stage miss (viol also counts limits).
    R9 = [T[:, i, j] for i in range(3) for j in range(3)]
    g, x5, z5 = pose_targets(k, R9, [T[:, i, 3] for i in range(3)])
    _, _, miss, _, _, _, _ = stage_waist(XP_NUMPY, k, g, x5, z5, cw2, sw2, sigma,
                                         (np.ones(N), np.zeros(N)))
    exact = np.repeat((np.broadcast_to(miss, (2, N)) <= MISS_TOL).T, 4, axis=1)
    if single:
        return Q[0], exact[0], inside[0]
    return Q, exact, inside


# --------------------------------------------------------------------------- arm + hand point

def arm_base(model: ChainModel, waist_q: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray]:
    """Arm frame 0 in the robot base frame: R (N, 3, 3), p (N, 3) m; for a 7-DOF chain at
    waist q ``waist_q`` (N, 2) rad, for an arm chain its fixed base (N = 1)."""
    if model.kind == "arm":
        return model.A[0][None, :3, :3], model.A[0][None, :3, 3]
    wq = np.atleast_2d(np.asarray(waist_q, dtype=float))
    return waist_frames(model, wq + model.offset[:2])


def swivel_circle(model: ChainModel, h: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The circle of elbow points for hand points ``h`` (N, 3) in arm frame 0 (m).

    The elbow e satisfies |e| = d3 and |h - e| = L. Returns centre (N, 3), radius (N,), the
    in-plane unit vectors u, v (N, 3) (swivel angle phi puts the elbow at
    ``centre + radius (cos phi u + sin phi v)``; phi = 0 is the elbow nearest
    ``model.swivel_ref``, straight down at the waist's zero) and ``miss`` (N,) m, how far h is
    outside the reachable shell (0 if reachable; then the nearest hand point is used).
    """
    d3, L = model.d3, model.L
    D = np.linalg.norm(h, axis=-1)
    ref = model.swivel_ref
    hh = np.where(D[:, None] > 1e-12, h / np.maximum(D, 1e-300)[:, None], -ref)
    Dc = np.clip(D, abs(d3 - L), d3 + L)
    miss = np.abs(D - Dc)
    a = (d3 * d3 - L * L + Dc * Dc) / (2 * Dc)
    r = np.sqrt(np.maximum(d3 * d3 - a * a, 0.0))
    u = ref - (hh @ ref)[:, None] * hh
    nu = np.linalg.norm(u, axis=-1)
    alt = np.cross(hh, np.array([1.0, 0.0, 0.0]))
    alt2 = np.cross(hh, np.array([0.0, 1.0, 0.0]))
    alt = np.where((np.linalg.norm(alt, axis=-1) > 1e-6)[:, None], alt, alt2)
    u = np.where((nu > 1e-9)[:, None], u / np.maximum(nu, 1e-300)[:, None],
                 alt / np.linalg.norm(alt, axis=-1, keepdims=True))
    v = np.cross(hh, u)
    return a[:, None] * hh, r, u, v, miss


def _arm_point_theta(model: ChainModel, e: np.ndarray, z5: np.ndarray, seed_theta: np.ndarray
                     ) -> np.ndarray:
    """Arm DH angles (..., 4, 5) (branches in ``_BRANCH_SIGNS`` order) for elbow points e
    (..., 3) and forearm axes z5 (..., 3) in arm frame 0; theta_5 = the seed's (it does not
    move the hand point)."""
    xp = XP_NUMPY
    k = _consts(model)
    ex = tuple(e[..., i] for i in range(3))
    zz = tuple(z5[..., i] for i in range(3))
    st = np.broadcast_to(seed_theta, e.shape[:-1] + (5,))
    out = np.empty(e.shape[:-1] + (4, 5))
    c1, s1, c2, s2, _, _, mz = stage_shoulder(xp, k, ex, zz, zz, 1.0,
                                              (np.cos(st[..., 0]), np.sin(st[..., 0])))
    r4 = np.sqrt(mz[0] ** 2 + mz[1] ** 2)
    sing = r4 <= SINGULAR_EPS
    th1 = np.arctan2(s1, c1)
    th2 = np.arctan2(s2, c2)
    th4 = np.arctan2(r4, mz[2])
    th3 = np.where(sing, st[..., 2], np.arctan2(-mz[1], -mz[0]))
    base = np.stack([th1, th2, th3, th4, st[..., 4]], -1)
    for b, (b_sh, b_el) in enumerate(_BRANCH_SIGNS):
        t = base.copy()
        if b_sh < 0:
            t[..., 0] += math.pi
            t[..., 1] *= -1
            t[..., 2] += math.pi
        if b_el < 0:
            t[..., 2] += math.pi
            t[..., 3] *= -1
        out[..., b, :] = t
    return out


def arm_wrist_ik(chain: Chain, position: np.ndarray, swivel: float | np.ndarray,
                 seed: np.ndarray | None = None, waist_q: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closed-form IK of the arm for a hand (tool) point and a given elbow swivel angle.

    ``position`` (3,) m, the tool point in the robot base frame; ``swivel`` (rad, scalar or
    (G,)): the elbow's angle on its circle about the shoulder-hand line, 0 = the elbow lowest
    at the waist's zero (see :func:`swivel_circle`). ``seed`` (n,) rad gives theta_5 (it
    does not move the hand point) and settles singular pairs. For a 7-DOF chain the waist is
    held at ``waist_q`` (2,) (default: the seed's, else 0). Returns ``Q`` (G, 4, n) rad
    (wrapped into the limits where possible; the four branches as in
    :func:`chain_pose_ik`), ``miss`` (m, 0 if the point is reachable, else the distance to the
    reachable shell and the nearest point is solved) and ``inside`` (G, 4).
    """
    m = chain_model(chain)
    if m.kind not in ("arm", "waist_arm"):
        raise NotApplicable("arm_wrist_ik needs an arm or waist + arm chain")
    seed = np.zeros(m.n) if seed is None else np.asarray(seed, dtype=float)
    wq = None
    if m.kind == "waist_arm":
        wq = seed[:2] if waist_q is None else np.asarray(waist_q, dtype=float)
    RF, pF = arm_base(m, wq)
    h = (np.asarray(position, float) - pF[0]) @ RF[0]
    phi = np.atleast_1d(np.asarray(swivel, dtype=float))
    Q, miss = _swivel_q(m, h[None], phi[None], seed[None], wq)
    Qw, inside = wrap_to_limits(Q[0], m.lower, m.upper)
    return Qw, float(miss[0]), inside


def _swivel_q(m: ChainModel, h: np.ndarray, phi: np.ndarray, seed_q: np.ndarray,
              waist_q: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """q (N, G, 4, n) (not wrapped) for hand points h (N, 3) in arm frame 0 and swivels phi
    (N, G); the waist (7-DOF) at waist_q (N, 2)."""
    c, r, u, v, miss = swivel_circle(m, h)
    cp, sp = np.cos(phi)[..., None], np.sin(phi)[..., None]
    e = c[:, None] + r[:, None, None] * (cp * u[:, None] + sp * v[:, None])
    hh = h[:, None] if np.all(miss == 0) else _nearest_hand(m, h, c)[:, None]
    z5 = hh - e
    z5 = z5 / np.maximum(np.linalg.norm(z5, axis=-1, keepdims=True), 1e-300)
    j = m.arm_start
    th = _arm_point_theta(m, e, z5, (seed_q[:, j:j + 5] + m.offset[j:j + 5])[:, None])
    q = th - m.offset[j:j + 5]
    if m.kind == "waist_arm":
        wq = np.broadcast_to(np.asarray(waist_q, float).reshape(-1, 1, 1, 2), q.shape[:-1] + (2,))
        q = np.concatenate([wq, q], -1)
    return q, miss


def _nearest_hand(m: ChainModel, h: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """The reachable hand point nearest h (N, 3) (on the line through the shoulder)."""
    D = np.linalg.norm(h, axis=-1)
    hh = h / np.maximum(D, 1e-300)[:, None]
    Dc = np.clip(D, abs(m.d3 - m.L), m.d3 + m.L)
    return hh * Dc[:, None]


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotations (..., 3, 3) taking unit vectors a to b (..., 3)."""
    v = np.cross(a, b)
    c = np.sum(a * b, -1)
    K = np.zeros(a.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    K[..., 1, 0], K[..., 2, 0], K[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    f = np.where(c > -1 + 1e-12, 1.0 / np.maximum(1.0 + c, 1e-300), 0.0)
    R = np.eye(3) + K + (K @ K) * f[..., None, None]
    # Opposite vectors: a half turn about any axis perpendicular to a.
    opp = c <= -1 + 1e-12
    if np.any(opp):
        ax = np.cross(a[opp], np.array([1.0, 0.0, 0.0]))
        bad = np.linalg.norm(ax, axis=-1) < 1e-6
        ax[bad] = np.cross(a[opp][bad], np.array([0.0, 1.0, 0.0]))
        ax /= np.linalg.norm(ax, axis=-1, keepdims=True)
        R[opp] = 2 * ax[..., :, None] * ax[..., None, :] - np.eye(3)
    return R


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
    k = _consts(model)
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
                n5 = max(sqrt(n11 * n11 + y1 * y1), _TINY)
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
    k = _consts(model)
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
    from armplan.model.kinematics import _plan

    A = _plan(chain).A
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
