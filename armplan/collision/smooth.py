"""Smooth clearance of the checked pairs as CasADi expressions, for trajectory optimization.

coal gives distances as numbers; an NLP needs them as expressions of the joints. This module
writes, for the pairs of a :class:`~armplan.collision.model.CollisionModel`, clearance rows
``g_i(q)`` (m) of one chain's joints (the robot's other joints held at given values) such
that the pair's smooth clearance ``min_i g_i(q)`` is never more than ``SQRT_EPS`` above coal's
signed distance (it is a lower bound, up to that) and, where coal's distance is >= 0, at most
:data:`COVER_EXCESS` below it. A row constraint ``g_i >= margin`` therefore implies coal's
clearance >= margin - ``SQRT_EPS`` at that configuration.

Forward kinematics: the pose of every shape is ``oMi[joint] @ placement`` built from the same
Pinocchio model coal uses (its joint placements and revolute axes), as SX expressions (the pin
wheel has no ``pinocchio.casadi``); configurations in chain order, rad.

Rows by pair of primitives (a sphere is a capsule of length 0):

* capsule/sphere - capsule/sphere: one row, the segment-segment distance (Ericson's clamped
  closest points) minus both radii: exact (equal to coal's to ~1e-9 m, penetration too).
* capsule/sphere - half-space: one row per segment end, ``n . (p - p0) - r``: exact.
* capsule/sphere - box or cylinder: the capsule is covered by spheres on its axis, spaced so
  that their radius ``r' = sqrt(r^2 + (spacing/2)^2)`` is at most ``r + COVER_EXCESS``; one row
  per sphere, the signed distance of its centre to the box/cylinder minus ``r'``. The union of
  the spheres holds the capsule, so this never exceeds coal's distance; it is at most
  ``r' - r <= COVER_EXCESS`` below it when the shapes are apart (a sphere: exact).
* box - half-space: one row per corner; cylinder - half-space: the lowest rim point: exact.
* box/cylinder - box/cylinder (a held box against a box obstacle): no rows here; the
  optimization refuses such a pair when it comes near (InputError naming ``timing.method``).

All rows are piecewise smooth (C1 where the closest features do not switch); square roots get
``SQRT_EPS`` inside (``sqrt(x + eps^2)``), which raises a distance by at most ``SQRT_EPS``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import casadi as ca
import numpy as np

from armplan.collision.model import CollisionModel
from armplan.errors import InputError

COVER_EXCESS = 1e-3
"""How far (m) the sphere cover of a capsule reaches beyond the capsule (capsule-box rows)."""
SQRT_EPS = 1e-6
"""Regularization (m) inside the square roots: a smooth distance exceeds the exact one by at
most this."""

_AXES = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2}


@dataclass(frozen=True)
class _Prim:
    """A shape as the smooth rows see it: kind seg|box|cyl|half; ``T`` (4, 4) SX or DM pose
    in the robot base frame; r radius (seg, cyl), hl half length along local z (seg, cyl),
    h half extents (box)."""

    kind: str
    T: object
    r: float = 0.0
    hl: float = 0.0
    h: tuple = (0.0, 0.0, 0.0)


def _rot(axis: int, q):
    c, s = ca.cos(q), ca.sin(q)
    R = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R[i][i], R[i][j], R[j][i], R[j][j] = c, -s, s, c
    M = ca.SX.eye(4)
    for a in range(3):
        for b in range(3):
            M[a, b] = R[a][b]
    return M


def _clamp01(x):
    return ca.fmin(ca.fmax(x, 0.0), 1.0)


def _norm(v):
    return ca.sqrt(ca.sumsqr(v) + SQRT_EPS ** 2)


def _seg_ends(p: _Prim):
    a = ca.mtimes(p.T, ca.DM([0.0, 0.0, -p.hl, 1.0]))[:3]
    b = ca.mtimes(p.T, ca.DM([0.0, 0.0, p.hl, 1.0]))[:3]
    return a, b


def seg_seg_distance(p1, q1, p2, q2, len1: float, len2: float):
    """Distance between segments [p1, q1] and [p2, q2] (SX 3-vectors) of constant lengths
    len1, len2 (m; 0 = a point), Ericson's closest points with clamping."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    if len1 <= 0 and len2 <= 0:
        return _norm(r)
    a, e = len1 ** 2, len2 ** 2
    f = ca.dot(d2, r)
    if len1 <= 0:
        t = _clamp01(f / e)
        return _norm(p1 - (p2 + d2 * t))
    c = ca.dot(d1, r)
    if len2 <= 0:
        s = _clamp01(-c / a)
        return _norm(p1 + d1 * s - p2)
    b = ca.dot(d1, d2)
    denom = a * e - b * b
    tiny = 1e-12 * a * e
    s0 = ca.if_else(denom > tiny, _clamp01((b * f - c * e) / ca.fmax(denom, tiny)), 0.0)
    tn = (b * s0 + f) / e
    s = ca.if_else(tn < 0, _clamp01(-c / a), ca.if_else(tn > 1, _clamp01((b - c) / a), s0))
    t = _clamp01(tn)
    return _norm(p1 + d1 * s - (p2 + d2 * t))


def _local(T, x):
    """x (3,) in the frame of pose T."""
    R, o = T[:3, :3], T[:3, 3]
    return ca.mtimes(R.T, x - o)


def _sdf_box(p, h):
    qv = ca.fabs(p) - ca.DM(h)
    outside = ca.sqrt(ca.sumsqr(ca.fmax(qv, 0.0)) + SQRT_EPS ** 2)
    inside = ca.fmin(ca.fmax(ca.fmax(qv[0], qv[1]), qv[2]), 0.0)
    return outside + inside


def _sdf_cyl(p, r, hl):
    dr = ca.sqrt(p[0] ** 2 + p[1] ** 2 + SQRT_EPS ** 2) - r
    dz = ca.fabs(p[2]) - hl
    outside = ca.sqrt(ca.fmax(dr, 0.0) ** 2 + ca.fmax(dz, 0.0) ** 2 + SQRT_EPS ** 2)
    return outside + ca.fmin(ca.fmax(dr, dz), 0.0)


def cover(radius: float, length: float) -> tuple[np.ndarray, float]:
    """Sphere centres along a capsule's axis, as fractions in [0, 1] of its length, and their
    common radius r' <= radius + COVER_EXCESS; their union holds the capsule."""
    if length <= 0:
        return np.array([0.5]), radius
    gap = 2.0 * math.sqrt((radius + COVER_EXCESS) ** 2 - radius ** 2)
    m = max(2, math.ceil(length / gap) + 1)
    spacing = length / (m - 1)
    return np.linspace(0.0, 1.0, m), math.sqrt(radius ** 2 + (spacing / 2) ** 2)


def _rows(A: _Prim, B: _Prim, what: str) -> list:
    """The clearance rows (SX scalars, m) of one pair of primitives."""
    order = {"seg": 0, "half": 1, "box": 2, "cyl": 2}
    if order[A.kind] > order[B.kind]:
        A, B = B, A
    if A.kind == "seg" and B.kind == "seg":
        a1, b1 = _seg_ends(A)
        a2, b2 = _seg_ends(B)
        return [seg_seg_distance(a1, b1, a2, b2, 2 * A.hl, 2 * B.hl) - A.r - B.r]
    if B.kind == "half":
        n, p0 = B.T[:3, 2], B.T[:3, 3]
        if A.kind == "seg":
            ends = _seg_ends(A) if A.hl > 0 else (A.T[:3, 3],)
            return [ca.dot(n, e - p0) - A.r for e in ends]
        if A.kind == "half":
            raise InputError(f"{what}: two half-spaces", path="timing.method")
    if A.kind == "half" and B.kind in ("box", "cyl"):
        n, p0 = A.T[:3, 2], A.T[:3, 3]
        if B.kind == "box":
            return [ca.dot(n, ca.mtimes(B.T, ca.DM([sx * B.h[0], sy * B.h[1], sz * B.h[2],
                                                      1.0]))[:3] - p0)
                    for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
        nl = ca.mtimes(B.T[:3, :3].T, n)
        return [ca.dot(n, B.T[:3, 3] - p0) - B.hl * ca.fabs(nl[2])
                - B.r * ca.sqrt(nl[0] ** 2 + nl[1] ** 2 + SQRT_EPS ** 2)]
    if A.kind == "seg":
        a, b = _seg_ends(A)
        fr, rc = cover(A.r, 2 * A.hl)
        rows = []
        for u in fr:
            x = _local(B.T, a + (b - a) * float(u))
            sd = _sdf_box(x, B.h) if B.kind == "box" else _sdf_cyl(x, B.r, B.hl)
            rows.append(sd - rc)
        return rows
    raise InputError(f"{what}: no smooth clearance for a {A.kind}-{B.kind} pair (a held "
                        "box or cylinder near a box or cylinder obstacle); use a sphere or "
                        "capsule held object, or another timing method", path="timing.method")


class SmoothClearance:
    """Clearance rows of a collision model's pairs for one chain, the other joints held.

    ``cm``: the collision model; ``joint_names``: the chain's joints (the order of q);
    ``q_full``: (robot.nq,) rad, the values of every other joint (robot.joint_names order).
    """

    def __init__(self, cm: CollisionModel, joint_names: Sequence[str], q_full: np.ndarray):
        self.cm = cm
        self.joint_names = tuple(joint_names)
        names = list(cm.robot.joint_names)
        self.cols = np.array([names.index(j) for j in self.joint_names])
        self.q_full = np.asarray(q_full, dtype=float).copy()
        self.n = len(self.joint_names)
        self.q = ca.SX.sym("q", self.n)
        model = cm.model
        chain_of_pin = {int(cm.q_index[i]): k for k, i in enumerate(self.cols)}
        full_of_pin = {int(cm.q_index[i]): i for i in range(len(names))}
        oMi = [ca.SX.eye(4)]
        for j in range(1, model.njoints):
            short = model.joints[j].shortname()
            if short not in _AXES:
                raise InputError(f"joint {model.names[j]} ({short}) is not a revolute joint "
                                 "about a frame axis", path="timing.method")
            iq = model.joints[j].idx_q
            qj = self.q[chain_of_pin[iq]] if iq in chain_of_pin else self.q_full[full_of_pin[iq]]
            M = ca.DM(model.jointPlacements[j].homogeneous)
            oMi.append(ca.mtimes(ca.mtimes(oMi[model.parents[j]], M), _rot(_AXES[short], qj)))
        self._prims = {}
        for go, s in zip(cm.geom_model.geometryObjects, cm.shapes):
            T = ca.mtimes(oMi[go.parentJoint], ca.DM(go.placement.homogeneous))
            if s.kind in ("sphere", "capsule"):
                p = _Prim("seg", T, r=s.size[0], hl=0.0 if s.kind == "sphere" else s.size[1] / 2)
            elif s.kind == "box":
                p = _Prim("box", T, h=tuple(0.5 * np.asarray(s.size, float)))
            elif s.kind == "cylinder":
                p = _Prim("cyl", T, r=s.size[0], hl=s.size[1] / 2)
            else:
                p = _Prim("half", T)
            self._prims[s.name] = p
        self._cache: dict = {}

    @property
    def pairs(self):
        return self.cm.pairs

    def varies(self, k: int) -> bool:
        """Whether pair k's clearance depends on the chain's joints (False: both shapes are
        moved by the same chain joints, or by none, so their relative pose is fixed)."""
        p = self.cm.pairs[k]
        mj = self.cm.moving_joints
        mine = set(int(c) for c in self.cols)
        return (set(mj[p.a]) & mine) != (set(mj[p.b]) & mine)

    def pair_rows(self, k: int) -> list:
        """The SX rows of pair k (m), functions of :attr:`q`."""
        if k not in self._cache:
            p = self.cm.pairs[k]
            self._cache[k] = _rows(self._prims[p.a], self._prims[p.b], p.name)
        return self._cache[k]

    def function(self, pairs: Sequence[int]) -> tuple[ca.Function, np.ndarray]:
        """``casadi.Function(q (n,) -> g (R,))`` of the rows of ``pairs`` (indices into
        ``cm.pairs``) and the pair index of each row (R,)."""
        rows, owner = [], []
        for k in pairs:
            r = self.pair_rows(int(k))
            rows += r
            owner += [int(k)] * len(r)
        g = ca.vertcat(*rows) if rows else ca.SX(0, 1)
        return ca.Function("clearance_rows", [self.q], [g]), np.array(owner, dtype=int)

    def full(self, Q: np.ndarray) -> np.ndarray:
        """Robot configurations (K, nq) for chain configurations Q (K, n)."""
        Q = np.atleast_2d(Q)
        F = np.tile(self.q_full, (Q.shape[0], 1))
        F[:, self.cols] = Q
        return F

    def coal(self, Q: np.ndarray) -> np.ndarray:
        """coal's clearance (K, P) of every pair at chain configurations Q (K, n)."""
        return np.atleast_2d(self.cm.clearance(self.full(Q)))

    def smooth(self, Q: np.ndarray, pairs: Sequence[int] | None = None) -> np.ndarray:
        """The smooth clearance (K, len(pairs)) = min over each pair's rows (all pairs by
        default) at chain configurations Q (K, n): what the tests compare with :meth:`coal`."""
        pairs = list(range(len(self.cm.pairs))) if pairs is None else list(pairs)
        fn, owner = self.function(pairs)
        Q = np.atleast_2d(Q)
        G = np.asarray(fn.map(Q.shape[0])(Q.T))  # (R, K)
        return np.column_stack([G[owner == k].min(axis=0) for k in pairs])
