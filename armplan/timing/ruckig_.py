"""Jerk-limited state-to-state moves with ruckig (offline, community version).

Every move is computed locally: the pip version of ruckig can only compute intermediate
waypoints through its cloud service, which armplan never calls. Waypoints are therefore
joined segment by segment, each a state-to-state ruckig move with a non-zero target velocity
(and zero target acceleration) at the intermediate waypoint, phase-synchronized where the
states allow it (rest to rest: a straight line in joint space).

ruckig knows nothing about torque. After a move is computed it is sampled at 1 kHz and its
torque (Pinocchio RNEA with friction) checked; where a joint exceeds its torque limit, the
acceleration and jerk limits (and for the waypoints, the intermediate velocities) are scaled
down and the move recomputed until it holds (``report.scaling``).
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np
from ruckig import InputParameter, Result, Ruckig, Synchronization
from ruckig import Trajectory as RTrajectory

from armplan.model.dynamics import Dynamics
from armplan.errors import InfeasibleError, InputError
from armplan.model.moving import BOTH, MovingJoints
from armplan.model.robot import Chain
from armplan.timing.check import CHECK_DT, RneaBatch, Samples, limit_report
from armplan.timing.limits import LimitScaling, TimingLimits
from armplan.timing.trajectory import TimingReport, Trajectory, sample_steps

log = logging.getLogger(__name__)

SHRINK = 0.9
"""Factor applied to the acceleration limit (jerk by its 1.5 power) per torque retry."""
MAX_RETRIES = 40


def _segment(q0, v0, a0, q1, v1, a1, lim: TimingLimits) -> RTrajectory | None:
    n = len(q0)
    inp = InputParameter(n)
    inp.current_position, inp.current_velocity, inp.current_acceleration = \
        list(q0), list(v0), list(a0)
    inp.target_position, inp.target_velocity, inp.target_acceleration = \
        list(q1), list(v1), list(a1)
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = list(lim.v), list(lim.a), list(lim.j)
    # Phase: where the states allow it (e.g. rest to rest) every joint follows one profile,
    # so the move is a straight line in joint space; otherwise ruckig falls back to Time
    inp.synchronization = Synchronization.Phase
    tr = RTrajectory(n)
    res = Ruckig(n).calculate(inp, tr)
    if res not in (Result.Working, Result.Finished):
        return None
    return tr


def _sample(segs: list[RTrajectory], dt: float) -> Samples:
    """Sample consecutive ruckig segments at a fixed step dt (s); the last sample is the end
    of the last segment, the total duration rounded up to a whole number of steps by holding
    the final state (zero velocity and acceleration at a stop)."""
    ends = np.cumsum([s.duration for s in segs])
    T = float(ends[-1])
    steps = sample_steps(T, dt)
    t = np.arange(steps + 1) * dt
    n = segs[0].degrees_of_freedom
    q, qd, qdd = (np.empty((len(t), n)) for _ in range(3))
    starts = np.concatenate([[0.0], ends[:-1]])
    for k, tk in enumerate(t):
        i = min(int(np.searchsorted(ends, tk, side="left")), len(segs) - 1)
        p, v, a = segs[i].at_time(min(tk - starts[i], segs[i].duration))
        q[k], qd[k], qdd[k] = p, v, a
    return Samples(t, q, qd, qdd, None)


def _solve(states: list[tuple[np.ndarray, np.ndarray, np.ndarray]], chain: Chain | None,
           dyn: Dynamics, limits: TimingLimits, dt: float, method: str,
           chain_name: str) -> Trajectory:
    """Join state-to-state segments through ``states`` [(q, qd, qdd)], scale limits until the
    torque holds, and return the checked Trajectory."""
    t0 = time.perf_counter()
    rb = RneaBatch(dyn, MovingJoints.of(dyn.robot, chain))
    for q, _, _ in states:
        g = rb.tau(q, np.zeros_like(q), np.zeros_like(q), friction=False)[0]
        j = int(np.argmax(np.abs(g) / limits.tau))
        if abs(g[j]) > limits.tau[j]:
            raise InfeasibleError(
                f"{limits.joint_names[j]} torque limit {limits.tau[j]:.4g} N m cannot hold the "
                f"arm at waypoint q = {np.round(q, 4).tolist()} (needs {abs(g[j]):.4g} N m)")
    lim = limits
    vel_scale = 1.0
    for attempt in range(MAX_RETRIES + 1):
        segs = []
        for (q0, v0, a0), (q1, v1, a1) in zip(states[:-1], states[1:]):
            seg = _segment(q0, v0 * (vel_scale if a0 is not None else 1), a0, q1, v1 * vel_scale,
                           a1, lim)
            if seg is None:
                raise InfeasibleError(
                    "ruckig found no jerk-limited move between the states (target velocity "
                    "beyond the velocity limit, or unreachable with these limits)")
            segs.append(seg)
        smp = _sample(segs, CHECK_DT)
        tau = rb.tau(smp.q, smp.qd, smp.qdd)
        report = limit_report(smp, tau, limits)
        if report.ok(("effort",)):
            break
        lim = lim.scaled(acceleration=SHRINK, jerk=SHRINK ** 1.5)
        vel_scale *= SHRINK ** 0.5
    else:
        raise InfeasibleError(
            f"{report.worst['effort'][0]} torque limit cannot be met by ruckig moves even with "
            f"limits scaled to {lim.scales()} (needs {report.max('effort'):.3g}x its limit)")
    if abs(dt - CHECK_DT) > 1e-12:
        smp = _sample(segs, dt)
        tau = rb.tau(smp.q, smp.qd, smp.qdd)
    info = {"segments": len(segs), "solve_time": time.perf_counter() - t0,
            "torque_retries": attempt, "scaling": LimitScaling.of(lim),
            "intermediate_velocity_scale": vel_scale,
            "duration_exact": float(sum(s.duration for s in segs)),
            "segment_ends_s": [float(x) for x in np.cumsum([s.duration for s in segs])],
            "limit_ratios": report}
    names = tuple(limits.joint_names)
    return Trajectory(chain_name, names, smp.t, smp.q, smp.qd, smp.qdd, tau, None, method,
                      TimingReport.of(**info))


def _names(chain: Chain | None, dyn: Dynamics) -> str:
    return BOTH if chain is None else chain.name  # all robot joints: "both", as JointPath


def ruckig_point_to_point(moving: MovingJoints, dyn: Dynamics, q0, q1, *, qd0=None, qd1=None,
                          qdd0=None, qdd1=None, limits: TimingLimits | None = None,
                          dt: float = 1e-3) -> Trajectory:
    """Jerk-limited move from state (q0, qd0, qdd0) to (q1, qd1, qdd1): (n,) arrays in rad,
    rad/s, rad/s^2 (velocities and accelerations default to 0). Torque is checked afterwards
    and the limits scaled until it holds. Returns a Trajectory (method "ruckig")."""
    chain = moving.chain  # the solver's own: the one chain, or None for every robot joint
    limits = limits or TimingLimits.of(moving)
    n = limits.n
    z = np.zeros(n)
    st = []
    for q, v, a, nm in ((q0, qd0, qdd0, "start"), (q1, qd1, qdd1, "target")):
        q = np.asarray(q, dtype=float).ravel()
        v = z if v is None else np.asarray(v, dtype=float).ravel()
        a = z if a is None else np.asarray(a, dtype=float).ravel()
        if q.shape != (n,) or v.shape != (n,) or a.shape != (n,):
            raise InputError(f"{nm} state must have {n} values per quantity", path=nm)
        j = int(np.argmax(np.abs(v) / limits.v))
        if abs(v[j]) > limits.v[j]:
            raise InfeasibleError(f"{limits.joint_names[j]} velocity limit {limits.v[j]:.4g} "
                                  f"rad/s is below the {nm} velocity {abs(v[j]):.4g} rad/s")
        st.append((q, v, a))
    return _solve(st, chain, dyn, limits, dt, "ruckig", _names(chain, dyn))


def waypoint_velocities(Q: np.ndarray, limits: TimingLimits, share: float = 0.5) -> np.ndarray:
    """Heuristic intermediate velocities (K, n), rad/s, for waypoints Q (K, n): per joint the
    mean slope of the two adjacent segments (each timed by its slowest joint at ``share`` of
    the velocity limits), 0 where the joint reverses; 0 at both ends."""
    Q = np.asarray(Q, dtype=float)
    d = np.diff(Q, axis=0)
    Tseg = np.max(np.abs(d) / (share * limits.v), axis=1) + 1e-9
    slope = d / Tseg[:, None]
    V = np.zeros_like(Q)
    same = np.sign(slope[:-1]) * np.sign(slope[1:]) > 0
    V[1:-1] = np.where(same, 0.5 * (slope[:-1] + slope[1:]), 0.0)
    return np.clip(V, -share * limits.v, share * limits.v)


def ruckig_waypoints(moving: MovingJoints, dyn: Dynamics, Q, *, velocities=None,
                     limits: TimingLimits | None = None, dt: float = 1e-3) -> Trajectory:
    """Jerk-limited motion through waypoints Q (K, n) rad, at rest at both ends, passing the
    intermediate waypoints with ``velocities`` (K, n) rad/s (default
    :func:`waypoint_velocities`) and zero acceleration. Built from K - 1 state-to-state
    segments; torque checked and limits (and intermediate velocities) scaled until it holds."""
    chain = moving.chain  # the solver's own: the one chain, or None for every robot joint
    limits = limits or TimingLimits.of(moving)
    Q = np.asarray(Q, dtype=float)
    if Q.ndim != 2 or Q.shape[1] != limits.n or Q.shape[0] < 2:
        raise InputError(f"waypoints must be (K >= 2, {limits.n})", path="waypoints")
    V = waypoint_velocities(Q, limits) if velocities is None else np.asarray(velocities, float)
    if V.shape != Q.shape:
        raise InputError(f"velocities must have the waypoints' shape {Q.shape}", path="velocities")
    z = np.zeros(limits.n)
    st = [(Q[k], V[k], z) for k in range(Q.shape[0])]
    st[0] = (Q[0], z, z)
    st[-1] = (Q[-1], z, z)
    return _solve(st, chain, dyn, limits, dt, "ruckig", _names(chain, dyn))
