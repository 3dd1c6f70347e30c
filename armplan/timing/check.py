"""Sampling of timed profiles and the 1 kHz limit check every armplan trajectory passes.

A trajectory that follows a :class:`~armplan.path.jointpath.JointPath` is described by its path
velocity profile: knots ``s_k`` with ``b_k = sd_k^2`` and, on each piece, constant path
acceleration ``u_k = (b_{k+1} - b_k) / (2 (s_{k+1} - s_k))`` (the exact shape of toppra's
grid solution). :func:`sample_profile` turns that into samples at a fixed time step;
:func:`limit_report` measures, per joint, the largest ratio of |qd|, |qdd|, |jerk| and |tau|
to its limit (jerk by differencing qdd over one step, i.e. the mean jerk over each 1 ms).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import pinocchio as pin

from armplan.errors import ArgumentError
from armplan.model.dynamics import Dynamics
from armplan.model.moving import MovingJoints
from armplan.path.jointpath import JointPath
from armplan.timing.limits import KINDS, TimingLimits
from armplan.timing.trajectory import sample_steps

CHECK_DT = 1e-3
"""Time step of the limit check, s (1 kHz)."""

CHECK_TOL = 1e-3
"""Allowed relative excess over a limit at the 1 kHz check."""


@dataclass(frozen=True, eq=False)
class Samples:
    """Joint samples: t (N,) s; q, qd, qdd (N, n) rad, rad/s, rad/s^2; s (N,) or None."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    s: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class LimitReport:
    """Largest |value| / limit per joint and kind over a sampled trajectory.

    ratios: kind -> (n,) array; worst: kind -> (joint name, t in s, ratio) of the maximum.
    """

    joint_names: tuple[str, ...]
    ratios: dict[str, np.ndarray]
    worst: dict[str, tuple[str, float, float]]
    dt: float

    @property
    def maxima(self) -> dict[str, float]:
        """Largest ratio of each kind over all joints (summary.json's ``max``)."""
        return {k: self.max(k) for k in self.ratios}

    def max(self, kind: str) -> float:
        """Largest ratio of ``kind`` over all joints."""
        return float(np.max(self.ratios[kind]))

    def ok(self, kinds: tuple[str, ...] = KINDS, tol: float = CHECK_TOL) -> bool:
        """True if every ratio of the given kinds is at most 1 + tol."""
        return all(self.max(k) <= 1.0 + tol for k in kinds)

    def as_dict(self) -> dict:
        return {"dt": self.dt,
                "max": {k: self.max(k) for k in self.ratios},
                "per_joint": {k: [float(x) for x in v] for k, v in self.ratios.items()},
                "worst": {k: {"joint": w[0], "t": w[1], "ratio": w[2]}
                          for k, w in self.worst.items()}}


class RneaBatch:
    """Inverse dynamics of many samples with Pinocchio's RNEA, without per-call allocation.

    ``tau(q, qd, qdd, friction=True)``: q, qd, qdd (N, n) -> tau (N, n) in N m; the ``moving``
    joints move, all other robot joints are held at 0 (as in :class:`Dynamics`).
    """

    def __init__(self, dyn: Dynamics, moving: MovingJoints) -> None:
        chain = moving.chain  # None: every robot joint
        self.dyn = dyn
        self.chain = chain
        self.idx = dyn.indices(chain)
        self.data = dyn.model.createData()
        self.pool = pin.ModelPool(dyn.model, 1)  # one model and data for the batch RNEA
        rows = dyn.robot.joint_rows if chain is None else chain.joint_rows
        self.fv = np.array([r.friction.viscous for r in rows])
        self.fc = np.array([r.friction.coulomb for r in rows])
        self.eps = np.array([r.friction.smoothing for r in rows])

    def friction(self, qd: np.ndarray) -> np.ndarray:
        """F(qd) (..., n), N m: viscous + tanh-smoothed Coulomb."""
        return self.fv * qd + self.fc * np.tanh(qd / self.eps)

    def tau(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
            friction: bool = True) -> np.ndarray:
        q = np.atleast_2d(q)
        qd = np.atleast_2d(qd)
        qdd = np.atleast_2d(qdd)
        model, idx = self.dyn.model, self.idx
        K = q.shape[0]
        # the full-robot rows assembled at once (the other joints at 0; each sample one
        # column of a column-major matrix), then Pinocchio's batch RNEA on one thread: 2.4
        # instead of 4.2 us per sample for 7 joints of the 12 (a Python loop of pin.rnea;
        # the same values, bit for bit)
        qf, vf, af = (np.zeros((dim, K), order="F") for dim in (model.nq, model.nv, model.nv))
        qf[idx], vf[idx], af[idx] = q.T, qd.T, qdd.T
        full = np.empty((model.nv, K), order="F")
        pin.rneaInParallel(1, self.pool, qf, vf, af, full)
        out = np.ascontiguousarray(full.T[:, idx])
        if friction:
            out += self.friction(qd)
        return out


def sample_times(T: float, dt: float) -> np.ndarray:
    """Sample times 0, dt, ..., and T itself as the last sample (s)."""
    sample_steps(T, dt, "the motion's duration")  # bounded before anything is allocated
    k = int(np.floor(T / dt + 1e-9))
    t = np.arange(k + 1) * dt
    if T - t[-1] > 1e-9 * max(1.0, T):
        t = np.append(t, T)
    else:
        t[-1] = T
    return t


def profile_times(s: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Time at each knot (K,) s of a constant-acceleration-per-piece profile (s, b = sd^2)."""
    sd = np.sqrt(np.maximum(b, 0.0))
    h = np.diff(s)
    den = sd[:-1] + sd[1:]
    if np.any(den <= 0):
        raise ArgumentError("profile: path velocity is zero on both ends of a piece")
    return np.concatenate([[0.0], np.cumsum(2.0 * h / den)])


def sample_profile(path: JointPath, s: np.ndarray, b: np.ndarray, t: np.ndarray,
                   exact: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None,
                   time_scale: float = 1.0) -> Samples:
    """Samples at times ``t`` (M,) s of the profile through knots s (K,), b = sd^2 (K,) 1/s^2.

    Between knots the path acceleration is constant (toppra's exact output). ``exact`` maps
    s (M,) -> (sd, sdd) when the knots only approximate a smoother profile (the knots then set
    the time of each s, ``exact`` the velocities). ``time_scale`` (<= 1) slows the whole
    profile: t_out = t_profile / time_scale.
    """
    tk = profile_times(s, b)
    tp = np.clip(np.asarray(t, dtype=float) * time_scale, 0.0, tk[-1])
    k = np.clip(np.searchsorted(tk, tp, side="right") - 1, 0, len(s) - 2)
    sd0 = np.sqrt(np.maximum(b[k], 0.0))
    u = (b[k + 1] - b[k]) / (2.0 * (s[k + 1] - s[k]))
    tau = tp - tk[k]
    ss = np.clip(s[k] + sd0 * tau + 0.5 * u * tau ** 2, s[k], s[k + 1])
    if exact is None:
        sd = np.maximum(sd0 + u * tau, 0.0)
        sdd = u
    else:
        sd, sdd = exact(ss)
    sd = sd * time_scale
    sdd = sdd * time_scale ** 2
    dq, ddq = path(ss, 1), path(ss, 2)
    return Samples(t=np.asarray(t, dtype=float), q=path(ss), qd=dq * sd[:, None],
                   qdd=ddq * (sd ** 2)[:, None] + dq * sdd[:, None], s=ss)


def limit_report(samples: Samples, tau: np.ndarray, limits: TimingLimits,
                 dt: float = CHECK_DT) -> LimitReport:
    """Per-joint max ratios of |qd|, |qdd|, |jerk| (difference of qdd over each step) and
    |tau| to the effective limits of ``limits`` (pass the caller's limits, not a copy a
    method shrank internally). tau: (N, n) N m."""
    t = samples.t
    vals = {"velocity": np.abs(samples.qd), "acceleration": np.abs(samples.qdd),
            "effort": np.abs(tau)}
    if len(t) > 1:
        vals["jerk"] = np.abs(np.diff(samples.qdd, axis=0) / np.diff(t)[:, None])
    else:
        vals["jerk"] = np.zeros_like(samples.qdd)
    nominal = {k: limits.effective(k) for k in KINDS}
    ratios, worst = {}, {}
    for kind in KINDS:
        r = vals[kind] / nominal[kind]
        ratios[kind] = r.max(axis=0)
        i, j = np.unravel_index(int(np.argmax(r)), r.shape)
        worst[kind] = (limits.joint_names[j], float(t[min(i, len(t) - 1)]), float(r[i, j]))
    return LimitReport(tuple(limits.joint_names), ratios, worst, dt)


def check_trajectory(traj, dyn: Dynamics, moving: MovingJoints,
                     limits: TimingLimits | None = None) -> LimitReport:
    """Limit report of a sampled :class:`~armplan.timing.trajectory.Trajectory` at its own step
    (recomputing tau by inverse dynamics) of the ``moving`` joints. Use a trajectory sampled
    at 1 kHz."""
    chain = moving.chain  # the solver's own: the one chain, or None for every robot joint
    if limits is None:
        limits = TimingLimits.of(moving)
    rb = RneaBatch(dyn, moving)
    smp = Samples(traj.t, traj.q, traj.qd, traj.qdd, traj.s)
    return limit_report(smp, rb.tau(traj.q, traj.qd, traj.qdd), limits, traj.dt)
