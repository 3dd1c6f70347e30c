"""Forward kinematics and geometric Jacobians of a :class:`~armplan.model.robot.Chain`.

Three independent evaluators of the same DH description:

* :func:`fk` - numpy, vectorized over a batch of configurations (the fast path);
* :func:`fk_casadi` - a CasADi expression, for the optimizers (the pin wheel has no
  ``pinocchio.casadi``, so it is built from the DH rows directly);
* Pinocchio, through the generated URDF (:mod:`armplan.model.dynamics`), used as the reference.

Poses are 4x4 homogeneous transforms of the tool frame in the robot base frame; q in rad.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from armplan.errors import ArgumentError
from armplan.model.robot import Chain, dh_transform, rot_x, trans


@dataclass(frozen=True)
class ChainFold:
    """A chain folded into constants: ``T(q) = A_0 Rz(q_1) A_1 Rz(q_2) ... Rz(q_n) A_n``
    (``A`` (n + 1, 4, 4), lengths m; the tool is in ``A_n``)."""

    A: np.ndarray  # (n + 1, 4, 4)


@lru_cache(maxsize=64)
def chain_fold(chain: Chain) -> ChainFold:
    """The constants of ``chain``'s DH fold (cached per chain; the evaluators here and the IK's
    scalar and batch kernels share it)."""
    mats = []
    cur = chain.base.copy()
    for row in chain.rows:
        if row.joint:
            # RotX(alpha) TransX(a) RotZ(theta0) [RotZ(q)] TransZ(d): TransZ commutes with RotZ.
            cur = cur @ rot_x(row.alpha) @ trans(row.a, 0, 0) @ _rz(row.theta) @ trans(0, 0, row.d)
            mats.append(cur)
            cur = np.eye(4)
        else:
            cur = cur @ dh_transform(row)
    mats.append(cur @ chain.tool)
    return ChainFold(A=np.array(mats))


def folded_constants(chain: Chain) -> np.ndarray:
    """The chain as constants ``A`` (n + 1, 4, 4): ``T(q) = A_0 Rz(q_1) A_1 ... Rz(q_n) A_n``.

    Joint frame i (as :func:`fk_frames` returns it) is ``A_0 Rz(q_1) ... A_(i-1) Rz(q_i)``;
    translations in m. What the viewer's page evaluates (armplan.io.viewer).
    """
    return chain_fold(chain).A.copy()


def _rz(t: float) -> np.ndarray:
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _apply(R: np.ndarray, p: np.ndarray, A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, p) <- (R, p) * A for a batch (N, 3, 3), (N, 3) and a constant 4x4 A."""
    p = p + R @ A[:3, 3]
    R = R @ A[:3, :3]
    return R, p


def _rotz_cols(R: np.ndarray, c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """R * RotZ(q) for a batch, with c = cos q, s = sin q of shape (N,)."""
    out = np.empty_like(R)
    c = c[:, None]
    s = s[:, None]
    out[:, :, 0] = c * R[:, :, 0] + s * R[:, :, 1]
    out[:, :, 1] = c * R[:, :, 1] - s * R[:, :, 0]
    out[:, :, 2] = R[:, :, 2]
    return out


def fk_frames(chain: Chain, q: np.ndarray, frames: int | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
    """Joint frames and tool frame for a batch.

    q: (N, n) or (n,) rad. Returns ``R`` (N, n + 1, 3, 3) and ``p`` (N, n + 1, 3): the frame of
    each joint (its z axis is the joint axis, its origin on the axis) and, last, the tool frame,
    all in the robot base frame. ``frames=k`` (1 <= k <= n + 1) computes the first k frames
    only (R (N, k, 3, 3), p (N, k, 3); the same numbers as the first k of all n + 1): frame i
    depends on q[:, :i + 1] only, so a bound over the body joints need not carry the arm.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    N, n = q.shape
    if n != chain.n:
        raise ArgumentError(f"chain {chain.name} has {chain.n} joints, q has {n} columns")
    k = n + 1 if frames is None else int(frames)
    if not 1 <= k <= n + 1:
        raise ArgumentError(f"frames must be 1 to {n + 1} for chain {chain.name}, got {frames}")
    A = chain_fold(chain).A
    R = np.broadcast_to(np.eye(3), (N, 3, 3)).copy()
    p = np.zeros((N, 3))
    Rs = np.empty((N, k, 3, 3))
    ps = np.empty((N, k, 3))
    c, s = np.cos(q[:, :k]), np.sin(q[:, :k])
    for i in range(min(n, k)):
        R, p = _apply(R, p, A[i])
        R = _rotz_cols(R, c[:, i], s[:, i])
        Rs[:, i], ps[:, i] = R, p
    if k == n + 1:
        R, p = _apply(R, p, A[n])
        Rs[:, n], ps[:, n] = R, p
    return Rs, ps


def fk(chain: Chain, q: np.ndarray) -> np.ndarray:
    """Tool pose(s) in the robot base frame: (4, 4) for q of shape (n,), (N, 4, 4) for (N, n)."""
    q = np.asarray(q, dtype=float)
    single = q.ndim == 1
    R, p = fk_rp(chain, np.atleast_2d(q))
    T = np.zeros((R.shape[0], 4, 4))
    T[:, :3, :3] = R
    T[:, :3, 3] = p
    T[:, 3, 3] = 1.0
    return T[0] if single else T


def fk_rp(chain: Chain, q: np.ndarray, chunk: int = 4096) -> tuple[np.ndarray, np.ndarray]:
    """Tool rotation (N, 3, 3) and position (N, 3) for q (N, n); the fastest FK entry point.

    Works through the batch in cache-sized chunks of ``chunk`` configurations.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    N, n = q.shape
    if n != chain.n:
        raise ArgumentError(f"chain {chain.name} has {chain.n} joints, q has {n} columns")
    A = chain_fold(chain).A
    A3 = [np.ascontiguousarray(a[:3, :3]) for a in A]
    At = [np.ascontiguousarray(a[:3, 3]) for a in A]
    R_out = np.empty((N, 3, 3))
    p_out = np.empty((N, 3))
    for s0 in range(0, N, chunk):
        qc = q[s0:s0 + chunk]
        m = qc.shape[0]
        c, s = np.cos(qc), np.sin(qc)
        R = np.broadcast_to(A3[0], (m, 3, 3)).copy()
        p = np.broadcast_to(At[0], (m, 3)).copy()
        for i in range(n):
            ci, si = c[:, i, None], s[:, i, None]
            x = R[:, :, 0] * ci + R[:, :, 1] * si
            y = R[:, :, 1] * ci - R[:, :, 0] * si
            R[:, :, 0] = x
            R[:, :, 1] = y
            Rf = R.reshape(-1, 3)
            p += (Rf @ At[i + 1]).reshape(m, 3)
            R = (Rf @ A3[i + 1]).reshape(m, 3, 3)
        R_out[s0:s0 + m] = R
        p_out[s0:s0 + m] = p
    return R_out, p_out


def jacobian(chain: Chain, q: np.ndarray) -> np.ndarray:
    """Geometric Jacobian of the tool frame in the robot base frame.

    Rows 0-2 linear velocity of the tool origin (m/s per rad/s), rows 3-5 angular velocity
    (rad/s per rad/s). Shape (6, n) for q (n,), (N, 6, n) for (N, n).
    """
    q = np.asarray(q, dtype=float)
    single = q.ndim == 1
    R, p = fk_frames(chain, np.atleast_2d(q))
    z = R[:, :-1, :, 2]  # (N, n, 3)
    r = p[:, -1:, :] - p[:, :-1, :]
    J = np.concatenate([np.cross(z, r), z], axis=2).transpose(0, 2, 1)
    return J[0] if single else J


def manipulability(J: np.ndarray) -> np.ndarray:
    """Yoshikawa's measure sqrt(det(J J^T)) of the positional (3 x n) or full Jacobian."""
    JJ = J @ np.swapaxes(J, -1, -2)
    return np.sqrt(np.maximum(np.linalg.det(JJ), 0.0))


# ----------------------------------------------------------------------- CasADi

def fk_casadi(chain: Chain, q):
    """Tool pose as a CasADi 4x4 expression of ``q`` (an SX/MX column of length n)."""
    import casadi as ca  # heavy: CasADi, only for the symbolic FK

    A = chain_fold(chain).A
    T = ca.DM(A[0])
    for i in range(chain.n):
        c, s = ca.cos(q[i]), ca.sin(q[i])
        Rz = ca.vertcat(ca.horzcat(c, -s, 0, 0), ca.horzcat(s, c, 0, 0),
                        ca.horzcat(0, 0, 1, 0), ca.horzcat(0, 0, 0, 1))
        T = ca.mtimes(ca.mtimes(T, Rz), ca.DM(A[i + 1]))
    return T


@lru_cache(maxsize=64)
def fk_casadi_function(chain: Chain):
    """A compiled-once ``casadi.Function('fk', [q], [T])`` for the chain."""
    import casadi as ca  # heavy: CasADi, only for the symbolic FK

    q = ca.SX.sym("q", chain.n)
    return ca.Function(f"fk_{chain.name}", [q], [fk_casadi(chain, q)], ["q"], ["T"])


# ----------------------------------------------------------------------- rotations

def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternion(s) (w, x, y, z), w >= 0, from rotation matrices (..., 3, 3)."""
    R = np.asarray(R, dtype=float)
    shape = R.shape[:-2]
    R = R.reshape(-1, 3, 3)
    tr = np.trace(R, axis1=1, axis2=2)
    K = np.empty((R.shape[0], 4, 4))
    # Bar-Itzhack: the eigenvector of the symmetric K for the largest eigenvalue.
    K[:, 0, 0] = tr
    K[:, 0, 1] = K[:, 1, 0] = R[:, 2, 1] - R[:, 1, 2]
    K[:, 0, 2] = K[:, 2, 0] = R[:, 0, 2] - R[:, 2, 0]
    K[:, 0, 3] = K[:, 3, 0] = R[:, 1, 0] - R[:, 0, 1]
    K[:, 1, 1] = 2 * R[:, 0, 0] - tr
    K[:, 2, 2] = 2 * R[:, 1, 1] - tr
    K[:, 3, 3] = 2 * R[:, 2, 2] - tr
    K[:, 1, 2] = K[:, 2, 1] = R[:, 0, 1] + R[:, 1, 0]
    K[:, 1, 3] = K[:, 3, 1] = R[:, 0, 2] + R[:, 2, 0]
    K[:, 2, 3] = K[:, 3, 2] = R[:, 1, 2] + R[:, 2, 1]
    w, v = np.linalg.eigh(K / 3.0)
    qv = v[:, :, -1]
    qv = qv * np.where(qv[:, :1] < 0, -1.0, 1.0)
    return qv.reshape(*shape, 4)


def matrix_from_quat(quat: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) from quaternions (..., 4) given as (w, x, y, z)."""
    qv = np.asarray(quat, dtype=float)
    qv = qv / np.linalg.norm(qv, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(qv, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def rotation_angle(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    """Angle (rad) of the rotation between Ra and Rb (..., 3, 3), robust near 0 and pi."""
    Rd = np.swapaxes(Ra, -1, -2) @ Rb
    tr = np.trace(Rd, axis1=-2, axis2=-1)
    vee = np.stack([Rd[..., 2, 1] - Rd[..., 1, 2], Rd[..., 0, 2] - Rd[..., 2, 0],
                    Rd[..., 1, 0] - Rd[..., 0, 1]], -1)
    return np.arctan2(np.linalg.norm(vee, axis=-1), tr - 1.0)
