"""Residuals of an IK answer: position (m) and rotation (rad) error of FK(q) against the targets,
through :func:`armplan.model.kinematics.fk_rp` (:func:`fk_residuals`) or a column-wise DH fold
on the targets as arrays (:func:`fast_residuals`, the same to rounding), and the one-line
outcomes of the failures as codes and shortfalls (:func:`failure_codes`).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from armplan.model.kinematics import chain_fold, fk_rp, rotation_angle
from armplan.ik.request import IKCode
from armplan.model.robot import Chain


# --------------------------------------------------------------------------- residuals

def fk_residuals(chain: Chain, Q: np.ndarray, P: np.ndarray, R: np.ndarray | None):
    Rq, pq = fk_rp(chain, Q)
    pe = np.linalg.norm(pq - P, axis=1)
    re = rotation_angle(Rq, R) if R is not None else np.zeros(len(P))
    return pe, re, Rq, pq


def _lin(cols, coef):
    """sum_k cols[k] * coef[k] for constant coefficients (zeros skipped, units not multiplied)."""
    acc = None
    for v, c in zip(cols, coef):
        if c == 0.0:
            continue
        t = v if c == 1.0 else (-v if c == -1.0 else v * c)
        acc = t if acc is None else acc + t
    return acc if acc is not None else 0.0 * cols[0]


@lru_cache(maxsize=64)
def _fk_cols(chain: Chain) -> tuple:
    """The DH fold of :func:`armplan.model.kinematics.fk_rp` as Python floats (noise cleaned)."""
    def f(x):
        x = float(x)
        for v in (0.0, 1.0, -1.0):
            if abs(x - v) < 1e-15:
                return v
        return x

    return tuple((tuple(tuple(f(a[i, j]) for i in range(3)) for j in range(3)),
                  tuple(f(a[i, 3]) for i in range(3))) for a in chain_fold(chain).A)


def fast_residuals(chain: Chain, Q: np.ndarray, P: np.ndarray, R: np.ndarray | None):
    """Position and rotation error (m, rad) of FK(Q) (N, n) against the targets: the DH fold
    of fk_rp on the rotation's columns as (3, N) arrays (constant factors with zero or unit
    entries skipped), then |p - P| and the angle of Rq^T R. Agrees with :func:`fk_residuals`
    to rounding (~1e-16)."""
    A = _fk_cols(chain)
    c, s = np.cos(Q.T), np.sin(Q.T)
    (m0, t0) = A[0]
    cols = [np.array(m0[j])[:, None] for j in range(3)]  # cols[j][i] = R[i, j]
    p = np.array(t0)[:, None]
    for i in range(Q.shape[1]):
        ci, si = c[i], s[i]
        x = cols[0] * ci + cols[1] * si
        y = cols[1] * ci - cols[0] * si
        cols = [x, y, cols[2]]
        M, t = A[i + 1]
        p = p + _lin(cols, t)
        cols = [_lin(cols, M[j]) for j in range(3)]
    d = p - P.T
    pe = np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    if R is None:
        return pe, np.zeros(P.shape[0])
    Rt = np.ascontiguousarray(R.transpose(2, 1, 0))  # Rt[j][i] = R[i, j] per target

    def dot(a, b):
        return cols[a][0] * Rt[b][0] + cols[a][1] * Rt[b][1] + cols[a][2] * Rt[b][2]

    tr = dot(0, 0) + dot(1, 1) + dot(2, 2)
    v0 = dot(2, 1) - dot(1, 2)
    v1 = dot(0, 2) - dot(2, 0)
    v2 = dot(1, 0) - dot(0, 1)
    return pe, np.arctan2(np.sqrt(v0 * v0 + v1 * v1 + v2 * v2), tr - 1.0)


def failure_codes(ok: np.ndarray, inside: np.ndarray, pe: np.ndarray, re: np.ndarray,
                  has_rot: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The outcomes of N closest poses as data: (failure (N,) int8 :class:`IKCode` values,
    shortfall_m (N,) m, shortfall_rad (N,) rad). A target not solved (``ok`` False) is
    UNREACHABLE if its closest pose is ``inside`` the joint limits, else OUTSIDE_LIMITS; its
    shortfalls are the misses ``pe`` m and ``re`` rad (NaN without a rotation target); a solved
    one has SOLVED and 0."""
    ok = np.asarray(ok, dtype=bool)
    code = np.where(ok, IKCode.SOLVED, np.where(inside, IKCode.UNREACHABLE,
                                                IKCode.OUTSIDE_LIMITS)).astype(np.int8)
    short_m = np.where(ok, 0.0, pe).astype(float)
    short_rad = np.where(ok, 0.0, re if has_rot else np.nan).astype(float)
    return code, short_m, short_rad
