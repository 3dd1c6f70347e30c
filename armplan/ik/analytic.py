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
lives in :mod:`armplan.ik.freejoint` and :mod:`armplan.ik.single`.

This module holds the chain model (:func:`chain_model`), the arm's frame-5 closed form
(eq 11-15) and the waist (eq 2). The rest of the closed form: :mod:`armplan.ik.armpoint` (hand
point and swivel), :mod:`armplan.ik.kernel` and :mod:`armplan.ik.search` (the 7-DOF batch
search), :mod:`armplan.ik.pose7` (scored search, one branch, all solutions at a given w2),
:mod:`armplan.ik.scalar` (the scalar twin for single solves).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from armplan.errors import ArmplanError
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


class NotApplicable(ArmplanError):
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
        R = R @ (rz3(theta[..., i]) if ax == "z" else _ry3(-theta[..., i]))
    P = rz3(theta[..., 0]) @ _ry3(-theta[..., 1])
    return R, d3 * P[..., :, 2]


def rz3(t: np.ndarray) -> np.ndarray:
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
    R = A[0][:3, :3] @ rz3(th_w[..., 0]) @ A[1][:3, :3]
    p = A[0][:3, 3] + (A[0][:3, :3] @ rz3(th_w[..., 0]) @ A[1][:3, 3])
    R2 = R @ rz3(th_w[..., 1])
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
            v = t1 + R1 @ (rz3(np.array(th2)) @ t2)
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
