"""The arm's hand point with its free elbow (the swivel): the circle of elbow points for a hand
point (:func:`swivel_circle`), the arm at a given swivel angle (:func:`arm_wrist_ik`), and the
hand rotation helpers the position-priority solve uses.

Angles rad, lengths m; hand points in arm frame 0 or the robot base frame as each docstring says.
"""

from __future__ import annotations

import math

import numpy as np

from armplan.ik.analytic import (ChainModel, NotApplicable, SINGULAR_EPS, chain_model,
                                 waist_frames, wrap_to_limits)
from armplan.ik.kernel import XP_NUMPY, consts, stage_shoulder
from armplan.ik.search import BRANCH_SIGNS
from armplan.model.robot import Chain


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


def arm_point_theta(model: ChainModel, e: np.ndarray, z5: np.ndarray, seed_theta: np.ndarray
                     ) -> np.ndarray:
    """Arm DH angles (..., 4, 5) (branches in ``BRANCH_SIGNS`` order) for elbow points e
    (..., 3) and forearm axes z5 (..., 3) in arm frame 0; theta_5 = the seed's (it does not
    move the hand point)."""
    xp = XP_NUMPY
    k = consts(model)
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
    for b, (b_sh, b_el) in enumerate(BRANCH_SIGNS):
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
    Q, miss = swivel_q(m, h[None], phi[None], seed[None], wq)
    Qw, inside = wrap_to_limits(Q[0], m.lower, m.upper)
    return Qw, float(miss[0]), inside


def swivel_q(m: ChainModel, h: np.ndarray, phi: np.ndarray, seed_q: np.ndarray,
              waist_q: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """q (N, G, 4, n) (not wrapped) for hand points h (N, 3) in arm frame 0 and swivels phi
    (N, G); the waist (7-DOF) at waist_q (N, 2)."""
    c, r, u, v, miss = swivel_circle(m, h)
    cp, sp = np.cos(phi)[..., None], np.sin(phi)[..., None]
    e = c[:, None] + r[:, None, None] * (cp * u[:, None] + sp * v[:, None])
    hh = h[:, None] if np.all(miss == 0) else nearest_hand(m, h, c)[:, None]
    z5 = hh - e
    z5 = z5 / np.maximum(np.linalg.norm(z5, axis=-1, keepdims=True), 1e-300)
    j = m.arm_start
    th = arm_point_theta(m, e, z5, (seed_q[:, j:j + 5] + m.offset[j:j + 5])[:, None])
    q = th - m.offset[j:j + 5]
    if m.kind == "waist_arm":
        wq = np.broadcast_to(np.asarray(waist_q, float).reshape(-1, 1, 1, 2), q.shape[:-1] + (2,))
        q = np.concatenate([wq, q], -1)
    return q, miss


def nearest_hand(m: ChainModel, h: np.ndarray, centre: np.ndarray) -> np.ndarray:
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
