"""Differential inverse kinematics as a quadratic program solved by OSQP.

One step solves, for the joint displacement ``dq`` (nq,) rad::

    min  sum_t || J_t dq - e_t ||^2_{W_t}                 hand tasks, errors weighted by 1/tol^2
         + lambda || dq - dq_post ||^2_M                  damping (Levenberg-Marquardt style),
                                                          about the null-space posture step
    s.t. max(k (lower + margin - q), -step) <= dq <= min(k (upper - margin - q), step)

``J_t`` (3 or 6, nq) is a hand's geometric Jacobian in the robot base frame (rows linear m/rad,
then angular rad/rad), ``e_t`` the pose error (m, and rotation vector rad, base frame). For an
axis target (one hand axis along a direction, the rotation about it free) the angular rows are
the two across the hand's current axis (5 rows): the QP constrains only that axis. With
per-axis tolerances the angular rows are expressed across and along the axis and weighted by
their own tolerances.

``M = diag(joint_weights)`` is the joint-space metric: the cost of moving each joint (1 for
an arm joint, more for a heavy one such as the waist). Without it the damped least-squares
step is the Euclidean minimum-norm one, ``J^T (J J^T)^-1 e``, which moves each joint in
proportion to its lever on the hand, so the waist (the longest lever) would take the largest
share of every redundant motion. With ``M`` the step is the M-weighted minimum-norm one,
``M^-1 J^T (J M^-1 J^T)^-1 e``, which puts the motion on the cheap (arm) joints first.

``dq_post = N_M (min(gain posture_w, 1) (q_ref - q) + gain push)`` is the posture step, with
``N_M = I - M^-1 J_w^T (J_w M^-1 J_w^T + mu I)^-1 J_w`` the (slightly damped) M-weighted
null-space projector of the weighted task Jacobian ``J_w`` (``N_M v`` is the motion closest
to ``v`` in the metric M that leaves the hands still): it moves only what the hands leave free
(elbow swivel, waist), and, because it is M-weighted, it brings a heavy joint back by moving
the light ones to keep the hands still. Since ``J_w dq_post ~ 0``, the minimiser is
``dq = dq_post + (J^T W J + lambda M)^-1 J^T W (e - J dq_post)``: the posture step is taken
in full whatever the damping (rather than being diluted by it), and the task correction is
the damped M-weighted least-squares step. ``push`` (rad) is the depth of a joint inside a
band near its limits. ``k`` is a velocity damper gain: a joint closes at most that fraction of
its distance to a limit per step. The step bound ``step`` (nq,) rad is the geometric form of
the joint velocity limit: the planner gives each joint a bound proportional to its velocity
limit.

Collision avoidance (optional, :class:`Clearances`): for every checked pair of shapes whose
clearance ``d`` (m) is below an influence distance, the linearized clearance after the step
must not shrink faster than a velocity damper allows (Faverjon and Tournassoud)::

    d + g . dq >= d - gain (d - margin)      i.e.   g . dq >= -gain (d - margin)

``g`` (nq,) m/rad is the clearance's gradient, ``normal . (J_b - J_a)`` from the witness
points' Jacobians (Pinocchio). A pair at the margin can no longer approach; one inside it is
pushed out by ``gain`` of its depth per step. The redundancy (elbow swivel, waist) then moves
the arm away while the hand keeps its path; a hand path that itself enters an obstacle makes
the hand task lose against the constraint, which the path stage reports.

The OSQP problem is set up once per :class:`DiffIK` (the sparsity of P is dense upper
triangular, A is the identity, stacked on a dense block of one row per checked pair when
there are clearances) and only ``P``, ``q``, ``A``, ``l``, ``u`` are updated per step.
OSQP's result is then refined exactly on its active set with a small dense solve, which makes
consecutive steps consistent to ~1e-12 rad (smooth joint paths) at OSQP's speed.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
import scipy.sparse as sp

from armplan.errors import ArgumentError
from armplan.model.kinematics import fk_rp, jacobian
from armplan.path.geometry import swing_twist_angles
from armplan.model.robot import Chain

log = logging.getLogger(__name__)

_OSQP_SOLVED = (1, 2)  # OSQP status_val: solved, solved inaccurate


@dataclass(frozen=True)
class HandTarget:
    """A pose target for one chain's tool frame inside a larger configuration vector.

    ``columns`` (chain.n,) are the indices of the chain's joints in the solver's q; position
    (3,) m and rotation (3, 3) or None (position only) in the robot base frame; tolerances in
    m and rad set the task weights (1 / tol^2) and the convergence test.
    """

    chain: Chain
    columns: np.ndarray
    position: np.ndarray
    rotation: np.ndarray | None
    tol_pos: float
    tol_rot: float
    axis: np.ndarray | None = None
    direction: np.ndarray | None = None
    tol_roll: float | None = None

    @property
    def kind(self) -> str:
        """``"position"``, ``"axis"`` (``axis`` (3,) of the tool frame along ``direction``
        (3,), base frame; the rotation about it free: 2 rows), or ``"pose"`` (with ``axis``
        and ``tol_roll`` (rad): the swing of that axis bounded by ``tol_rot``, the rotation
        about it by ``tol_roll``)."""
        if self.rotation is not None:
            return "pose"
        return "axis" if self.direction is not None else "position"


@dataclass(frozen=True)
class TaskEval:
    """A target evaluated at a configuration: error e (k,), Jacobian J (k, nq), weights w (k,),
    position error (m) and rotation error (rad, 0 if position only)."""

    e: np.ndarray
    J: np.ndarray
    w: np.ndarray
    pos_err: float
    rot_err: float
    roll_err: float = 0.0

    def ratio(self, t: "HandTarget") -> float:
        """The largest error as a fraction of its tolerance."""
        r = max(self.pos_err / t.tol_pos, self.rot_err / t.tol_rot)
        if t.tol_roll is not None and t.rotation is not None and t.axis is not None:
            r = max(r, self.roll_err / t.tol_roll)
        return r


@dataclass(frozen=True)
class Clearances:
    """Collision constraints of the QP (see the module docstring).

    ``rows(q)`` (nq,) rad -> (d (P,) m, G (P, nq) m/rad): every checked pair's clearance
    *above its own margin* (0 = at the margin) and its gradient, for the solver's q; P is fixed.
    ``influence`` (m above the margin): pairs farther than this get no constraint row.
    ``gain`` in (0, 1]: the fraction of the remaining clearance a step may close.
    ``names`` (P,) name the pairs (for reports).
    """

    rows: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
    count: int
    influence: float = 0.05
    gain: float = 0.3
    names: tuple[str, ...] = ()


def rotation_error(R_target: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) rad in the base frame taking ``R`` to ``R_target``
    (``log(R_target R^T)``), robust near 0 and pi."""
    Rd = R_target @ R.T
    v = 0.5 * np.array([Rd[2, 1] - Rd[1, 2], Rd[0, 2] - Rd[2, 0], Rd[1, 0] - Rd[0, 1]])
    s = float(np.linalg.norm(v))
    c = 0.5 * (float(np.trace(Rd)) - 1.0)
    ang = math.atan2(s, c)
    if s > 1e-7:
        return v * (ang / s)
    if c > 0:
        return v  # small angle: v ~ axis * angle
    # Near pi: axis from the symmetric part.
    B = 0.5 * (Rd + np.eye(3))
    i = int(np.argmax(np.diag(B)))
    axis = B[:, i] / math.sqrt(max(B[i, i], 1e-300))
    return axis * ang


def _perp_basis(a: np.ndarray) -> np.ndarray:
    """Two unit vectors (2, 3) perpendicular to the unit vector a and to each other."""
    t = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(a, t)
    u /= np.linalg.norm(u)
    return np.stack([u, np.cross(a, u)])


def axis_error(a_world: np.ndarray, direction: np.ndarray) -> tuple[np.ndarray, float]:
    """Rotation vector (3,) rad (base frame) of the smallest rotation taking the unit vector
    ``a_world`` onto ``direction``, and its angle (rad)."""
    c = np.cross(a_world, direction)
    s = float(np.linalg.norm(c))
    ang = math.atan2(s, float(a_world @ direction))
    if s > 1e-12:
        return c * (ang / s), ang
    if ang < 1.0:
        return c, ang
    return _perp_basis(a_world)[0] * ang, ang   # opposite: a half turn about any normal


def evaluate(target: HandTarget, q: np.ndarray, nq: int) -> TaskEval:
    """Pose error and weighted Jacobian of ``target`` at the full configuration ``q`` (nq,)."""
    qc = q[target.columns]
    R, p = fk_rp(target.chain, qc[None, :])
    Jc = jacobian(target.chain, qc)
    ep = target.position - p[0]
    roll_err = 0.0
    if target.kind == "position":
        e, Jr = ep, Jc[:3]
        w = np.full(3, 1.0 / target.tol_pos ** 2)
        rot_err = 0.0
    elif target.kind == "axis":
        # Only the axis' direction: the two rotation rows across it (about it is free).
        aw = R[0] @ target.axis
        er, rot_err = axis_error(aw, target.direction)
        B = _perp_basis(aw)
        e = np.concatenate([ep, B @ er])
        Jr = np.vstack([Jc[:3], B @ Jc[3:]])
        w = np.concatenate([np.full(3, 1.0 / target.tol_pos ** 2),
                            np.full(2, 1.0 / target.tol_rot ** 2)])
    elif target.axis is not None and target.tol_roll is not None:
        # Per-axis tolerances: rows across the axis weighted by tol_rot, about it by tol_roll.
        er = rotation_error(target.rotation, R[0])
        aw = R[0] @ target.axis
        B = np.vstack([_perp_basis(aw), aw])
        e = np.concatenate([ep, B @ er])
        Jr = np.vstack([Jc[:3], B @ Jc[3:]])
        w = np.concatenate([np.full(3, 1.0 / target.tol_pos ** 2),
                            np.full(2, 1.0 / target.tol_rot ** 2),
                            [1.0 / target.tol_roll ** 2]])
        sw, tw = swing_twist_angles(target.rotation[None], R, target.axis)
        rot_err, roll_err = float(sw[0]), float(tw[0])
    else:
        er = rotation_error(target.rotation, R[0])
        e, Jr = np.concatenate([ep, er]), Jc
        w = np.concatenate([np.full(3, 1.0 / target.tol_pos ** 2),
                            np.full(3, 1.0 / target.tol_rot ** 2)])
        rot_err = float(np.linalg.norm(er))
    J = np.zeros((e.shape[0], nq))
    J[:, target.columns] = Jr
    return TaskEval(e=e, J=J, w=w, pos_err=float(np.linalg.norm(ep)), rot_err=rot_err,
                    roll_err=roll_err)


@dataclass(frozen=True)
class StepResult:
    """One QP step: dq (nq,) rad, the joints whose bound is active (bool (nq,)), and whether
    the bound there is a position limit (True) rather than the step bound."""

    dq: np.ndarray
    active: np.ndarray
    at_position_limit: np.ndarray
    status: str
    min_clearance: float = float("inf")   # m above the margin, before the step (pairs checked)
    blocking_pair: int = -1               # index of the pair whose constraint is active, or -1


@dataclass(frozen=True)
class ConvergeResult:
    """Result of iterating steps towards fixed targets: q (nq,) rad, worst position error (m)
    and rotation error (rad) over the targets (each also as a fraction of its tolerance in
    ``ratio``), iterations used, the joints last held at a position limit, and the joints
    whose step bound (not a position limit) was active on any iteration: there the QP moved
    other joints instead, as the bounded joint could not move far enough in one step."""

    q: np.ndarray
    pos_err: float
    rot_err: float
    ratio: float
    iterations: int
    converged: bool
    at_position_limit: np.ndarray
    at_step_bound: np.ndarray | None = None  # bool (nq,): step bound active on any iteration
    blocked_by: int = -1        # the last clearance pair whose constraint was active on a step
    min_clearance: float = float("inf")  # m above the margin, smallest seen on the steps


class DiffIK:
    """Differential-IK QP for a configuration of ``nq`` joints, set up once.

    lower, upper (nq,) rad: position limits; step (nq,) rad: bound on |dq| per step;
    damping: lambda_0 in rad^-2 (in units of the normalised task error, 1 = one tolerance);
    joint_weights (nq,) > 0: the joint-space metric M (dimensionless cost of moving each
    joint, default 1), used by the damping, the posture and its null-space projector;
    posture_weights (nq,) >= 0: how strongly each joint is pulled towards q_ref (default 1);
    posture_gain (dimensionless, fraction of q_ref - q removed per step, at most 1),
    limit_margin (rad) kept from the position limits; limit_zone (rad): band inside the limits
    where the posture pushes joints back (weight ``push`` = depth in the band, rad);
    limit_gain in (0, 1]: fraction of the remaining distance to a limit a joint may cover in
    one step (a velocity damper: limits are approached smoothly).
    """

    def __init__(self, lower: np.ndarray, upper: np.ndarray, step: np.ndarray, *,
                 damping: float = 1e-2, joint_weights: np.ndarray | None = None,
                 posture_weights: np.ndarray | None = None, posture_gain: float = 0.05,
                 limit_margin: float = 1e-4, limit_zone: float = 0.1,
                 limit_gain: float = 0.5, clearances: Clearances | None = None) -> None:
        import osqp  # heavy: osqp, built once per planner

        self.nq = int(np.asarray(lower).shape[0])
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.step = np.broadcast_to(np.asarray(step, dtype=float), (self.nq,)).copy()
        self.damping = float(damping)
        self.joint_weights = (np.ones(self.nq) if joint_weights is None else
                              np.broadcast_to(np.asarray(joint_weights, dtype=float),
                                              (self.nq,)).copy())
        if not np.all(np.isfinite(self.joint_weights) & (self.joint_weights > 0)):
            raise ArgumentError("joint_weights must be positive and finite")
        self.posture_weights = (np.ones(self.nq) if posture_weights is None else
                                np.broadcast_to(np.asarray(posture_weights, dtype=float),
                                                (self.nq,)).copy())
        self.posture_gain = float(posture_gain)
        self.limit_margin = float(limit_margin)
        self.limit_zone = float(limit_zone)
        self.limit_gain = float(limit_gain)
        n = self.nq
        self._triu = np.triu_indices(n)
        # Column-major order of the upper triangle, as CSC stores it.
        order = np.lexsort((self._triu[0], self._triu[1]))
        self._rows, self._cols = self._triu[0][order], self._triu[1][order]
        P0 = sp.csc_matrix((np.ones(len(self._rows)), (self._rows, self._cols)), shape=(n, n))
        self.clearances = clearances
        npair = 0 if clearances is None else int(clearances.count)
        self._npair = npair
        # A = [I; G]: G dense (every entry structural, so A's values can be updated in place).
        ri = np.concatenate([np.arange(n), n + np.repeat(np.arange(npair), n)])
        ci = np.concatenate([np.arange(n), np.tile(np.arange(n), npair)])
        A = sp.csc_matrix((np.ones(ri.shape[0]), (ri, ci)), shape=(n + npair, n))
        # CSC value order: column by column, rows ascending -> (row, col) of each stored value
        A.sort_indices()
        self._A_rows = A.indices.copy()
        self._A_cols = np.repeat(np.arange(n), np.diff(A.indptr))
        self._solver = osqp.OSQP()
        self._solver.setup(P=P0, q=np.zeros(n), A=A, l=-np.ones(n + npair),
                           u=np.ones(n + npair),
                           verbose=False, eps_abs=1e-9, eps_rel=1e-9, polishing=False,
                           warm_starting=True, max_iter=4000)
        self.solves = 0

    def step_to(self, q: np.ndarray, tasks: list[TaskEval], q_ref: np.ndarray | None = None,
                step_scale: float = 1.0, posture_scale: float = 1.0) -> StepResult:
        """One QP step from ``q`` (nq,) rad towards the tasks; posture towards ``q_ref``
        (nq,) rad if given, its gain times ``posture_scale``. ``step_scale`` multiplies the
        step bound. Within ``limit_zone`` rad of a position limit the posture target is pushed
        away from the limit (in proportion to how deep in the zone the joint is)."""
        n = self.nq
        H = np.zeros((n, n))
        g = np.zeros(n)
        err2 = 0.0
        Jw_rows = []
        for t in tasks:
            sw = np.sqrt(t.w)
            Jw = t.J * sw[:, None]
            ew = t.e * sw
            H += Jw.T @ Jw
            g -= Jw.T @ ew
            err2 += float(ew @ ew)
            Jw_rows.append(Jw)
        lam = self.damping * (1.0 + min(err2, 1e6))
        m = self.joint_weights
        H += lam * np.diag(m)
        if q_ref is not None and self.posture_gain > 0:
            Jw = np.vstack(Jw_rows) if Jw_rows else np.zeros((0, n))
            # Damped M-weighted null-space projector of the weighted task Jacobian.
            JMi = Jw / m[None, :]                                    # J_w M^-1
            A = JMi @ Jw.T
            mu = 1e-6 * max(float(np.trace(A)), 1.0)
            N = np.eye(n) - JMi.T @ np.linalg.solve(A + mu * np.eye(Jw.shape[0]), Jw)
            push = (np.maximum(self.lower + self.limit_zone - q, 0.0)
                    - np.maximum(q - (self.upper - self.limit_zone), 0.0))
            gain = min(self.posture_gain * posture_scale, 1.0)
            gain_j = np.clip(gain * self.posture_weights, 0.0, 1.0)   # per joint, <= 1
            dq_post = N @ (gain_j * (q_ref - q) + gain * push)
            g -= lam * m * dq_post
        step = self.step * step_scale
        # Velocity damper: a joint may close only a fraction ``limit_gain`` of its distance to
        # the (margin-shrunk) limit per step, so it approaches a limit smoothly, never with a kink.
        lo_pos = self.limit_gain * (self.lower + self.limit_margin - q)
        hi_pos = self.limit_gain * (self.upper - self.limit_margin - q)
        lo = np.maximum(lo_pos, -step)
        hi = np.minimum(hi_pos, step)
        # A configuration already beyond a limit may only move back towards it.
        lo = np.minimum(lo, np.maximum(hi, -step))
        hi = np.maximum(hi, lo)
        scale = max(float(np.max(np.diag(H))), 1e-12)
        Hs, gs = H / scale, g / scale
        upd = dict(Px=Hs[self._rows, self._cols], q=gs)
        cmin, near, G, lo_c = float("inf"), np.zeros(0, dtype=int), None, None
        if self._npair:
            cl = self.clearances
            d, G = cl.rows(q)
            d = np.asarray(d, dtype=float)
            G = np.asarray(G, dtype=float)
            cmin = float(d.min()) if d.size else cmin
            near = np.flatnonzero(d < cl.influence)
            Gn = np.zeros_like(G)
            Gn[near] = G[near]
            # Row scale: each row normalized by its gradient's norm (a unit-free inequality).
            gn = np.maximum(np.linalg.norm(Gn, axis=1), 1e-12)
            lo_c = np.full(self._npair, -1e30)
            lo_c[near] = -cl.gain * d[near] / gn[near]
            Gs = Gn / gn[:, None]
            full = np.vstack([np.eye(n), Gs])
            upd["Ax"] = full[self._A_rows, self._A_cols]
            upd["l"] = np.concatenate([lo, lo_c])
            upd["u"] = np.concatenate([hi, np.full(self._npair, 1e30)])
            G, lo_c = Gs, lo_c
        else:
            upd["l"], upd["u"] = lo, hi
        self._solver.update(**upd)
        res = self._solver.solve(raise_error=False)
        self.solves += 1
        status = str(res.info.status)
        if res.info.status_val in _OSQP_SOLVED and res.x is not None and np.all(np.isfinite(res.x)):
            x = np.clip(np.asarray(res.x, dtype=float), lo, hi)
        else:
            log.debug("OSQP status %s; falling back to the clipped unconstrained step", status)
            x = np.clip(np.linalg.solve(H, -g), lo, hi)
        blocking = -1
        if near.size:
            slack = G[near] @ x - lo_c[near]
            if float(slack.min()) <= 1e-7:
                blocking = int(near[int(np.argmin(slack))])
        if blocking < 0:   # the exact refinement knows only the bounds
            x = self._refine(Hs, gs, lo, hi, x)
        tol = 1e-9
        at_lo = x <= lo + tol
        at_hi = x >= hi - tol
        active = at_lo | at_hi
        at_pos = (at_lo & (lo_pos > -step)) | (at_hi & (hi_pos < step))
        return StepResult(dq=x, active=active, at_position_limit=at_pos, status=status,
                          min_clearance=cmin, blocking_pair=blocking)

    @staticmethod
    def _refine(H: np.ndarray, g: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                x: np.ndarray) -> np.ndarray:
        """Solve the QP exactly on the active set read from OSQP's ``x``; keep ``x`` if the
        refined point is not optimal on that set (infeasible or wrong multiplier signs)."""
        tol = 1e-7 * max(1.0, float(np.max(hi - lo)))
        at_lo = x <= lo + tol
        at_hi = (x >= hi - tol) & ~at_lo
        fixed = at_lo | at_hi
        free = ~fixed
        y = np.where(at_lo, lo, np.where(at_hi, hi, x))
        if free.any():
            rhs = -(g[free] + H[np.ix_(free, fixed)] @ y[fixed])
            y[free] = np.linalg.solve(H[np.ix_(free, free)], rhs)
        grad = H @ y + g
        feasible = np.all(y[free] >= lo[free] - 1e-12) and np.all(y[free] <= hi[free] + 1e-12)
        kkt = np.all(grad[at_lo] >= -1e-8) and np.all(grad[at_hi] <= 1e-8)
        return np.clip(y, lo, hi) if feasible and kkt else x

    def converge(self, q: np.ndarray, targets: list[HandTarget], q_ref: np.ndarray | None = None,
                 *, accuracy: float = 0.02, max_iter: int = 30, step_scale: float = 1.0,
                 posture_iters: int = 1, posture_scale: float = 1.0) -> ConvergeResult:
        """Iterate QP steps from ``q`` until every target is within ``accuracy`` times its
        tolerances (or ``max_iter`` steps). The posture acts on the first ``posture_iters``."""
        q = np.asarray(q, dtype=float).copy()
        at_pos = np.zeros(self.nq, dtype=bool)
        at_step = np.zeros(self.nq, dtype=bool)
        blocked, cmin = -1, float("inf")
        it = 0
        for it in range(max_iter + 1):
            evals = [evaluate(t, q, self.nq) for t in targets]
            ratio = max(ev.ratio(t) for ev, t in zip(evals, targets))
            inside = bool(np.all(q >= self.lower) and np.all(q <= self.upper))
            if (ratio <= accuracy and inside and it >= posture_iters) or it == max_iter:
                break
            res = self.step_to(q, evals, q_ref if it < posture_iters else None, step_scale,
                               posture_scale)
            q = q + res.dq
            at_pos = res.at_position_limit
            at_step |= res.active & ~res.at_position_limit
            if res.blocking_pair >= 0:
                blocked = res.blocking_pair
            cmin = min(cmin, res.min_clearance)
        return ConvergeResult(q=q, pos_err=max(ev.pos_err for ev in evals),
                              rot_err=max(ev.rot_err for ev in evals), ratio=ratio,
                              iterations=it, converged=bool(ratio <= accuracy and inside),
                              at_position_limit=at_pos, at_step_bound=at_step,
                              blocked_by=blocked, min_clearance=cmin)

    def away_from_limits(self, q: np.ndarray, targets: list[HandTarget], *, iters: int = 30,
                         accuracy: float = 0.02) -> np.ndarray:
        """Move ``q`` (nq,) rad in the targets' null space out of the ``limit_zone`` band of
        the position limits, keeping the targets within ``accuracy`` of their tolerances.
        Returns the improved configuration (``q`` itself if nothing could be gained)."""
        q = np.asarray(q, dtype=float).copy()
        best = q.copy()
        for _ in range(iters):
            depth = np.maximum(self.lower + self.limit_zone - q, 0.0) + \
                np.maximum(q - (self.upper - self.limit_zone), 0.0)
            if not np.any(depth > 1e-6):
                break
            evals = [evaluate(t, q, self.nq) for t in targets]
            q = q + self.step_to(q, evals, q, posture_scale=1.0 / max(self.posture_gain, 1e-9)
                                 ).dq
            r = self.converge(q, targets, None, accuracy=accuracy, max_iter=10, posture_iters=0)
            if not r.converged:
                break
            q = r.q
            best = q.copy()
        return best
