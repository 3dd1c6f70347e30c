"""Test motions for the simulation benches and tests: a quintic joint move
(:func:`quintic_trajectory`) and the fastest one within a torque ratio (:func:`fastest_quintic`).
Units: rad, s.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from armplan.errors import InfeasibleError, InputError
from armplan.model.dynamics import Dynamics
from armplan.model.robot import Chain
from armplan.timing.trajectory import TimingReport, Trajectory


# --------------------------------------------------------------------------- test motions

def quintic_trajectory(dyn: Dynamics, chain: Chain, q0, q1, duration: float,
                       dt: float = 1e-3) -> Trajectory:
    """A minimum-jerk (quintic, rest to rest) joint move q0 -> q1 (rad) in ``duration`` s,
    sampled every ``dt`` s, with tau from ``dyn``'s inverse dynamics (friction included).

    A stand-in for the timing stage's output when testing and benchmarking the simulation.
    """
    q0 = chain.parse_q(q0, "q0")
    q1 = chain.parse_q(q1, "q1")
    if not (math.isfinite(duration) and duration > 0):
        raise InputError(f"duration must be > 0 s, got {duration!r}")
    N = int(round(duration / dt)) + 1
    t = np.arange(N) * dt
    T = t[-1]
    s = (t / T)[:, None]
    dq = (q1 - q0)[None, :]
    q = q0 + dq * (10 * s**3 - 15 * s**4 + 6 * s**5)
    qd = dq * (30 * s**2 - 60 * s**3 + 30 * s**4) / T
    qdd = dq * (60 * s - 180 * s**2 + 120 * s**3) / T**2
    tau = np.array([dyn.inverse_dynamics(chain, a, b, c) for a, b, c in zip(q, qd, qdd)])
    return Trajectory(chain=chain.name, joint_names=tuple(chain.joint_names), t=t, q=q, qd=qd,
                      qdd=qdd, tau=tau, method="quintic",
                      report=TimingReport.of(duration=float(T), q0=q0, q1=q1))


def _quintic_peak_ratio(dyn: Dynamics, chain: Chain, q0, q1, T: float, m: int = 201
                        ) -> float:
    s = np.linspace(0.0, 1.0, m)[:, None]
    dq = (q1 - q0)[None, :]
    q = q0 + dq * (10 * s**3 - 15 * s**4 + 6 * s**5)
    qd = dq * (30 * s**2 - 60 * s**3 + 30 * s**4) / T
    qdd = dq * (60 * s - 180 * s**2 + 120 * s**3) / T**2
    tau = np.array([dyn.inverse_dynamics(chain, a, b, c) for a, b, c in zip(q, qd, qdd)])
    return float(np.max(np.abs(tau) / chain.effort))


def fastest_quintic(dyn: Dynamics, chain: Chain, q0, q1, *, torque_ratio: float = 1.0,
                    limit_scale: float = 1.0, dt: float = 1e-3) -> Trajectory:
    """The fastest quintic move q0 -> q1 (rad) within the chain's velocity and acceleration
    limits (times ``limit_scale``) and with peak |tau| / effort at most ``torque_ratio``,
    sampled every ``dt`` s. ``report.extras["binding"]`` names the limit that sets the duration
    ("torque", "velocity" or "acceleration"); ``report.extras["torque_ratio"]`` is the peak
    ratio.

    The torque bound is found by bisection on the duration (to 1e-4 relative);
    InfeasibleError if even a slow move needs more torque (gravity alone).
    """
    q0 = chain.parse_q(q0, "q0")
    q1 = chain.parse_q(q1, "q1")
    dq = np.abs(q1 - q0)
    if not np.any(dq > 0):
        raise InputError("q0 and q1 are the same configuration")
    # quintic peaks: |qd| = 15/8 |dq| / T, |qdd| = 10 / sqrt(3) |dq| / T^2
    t_vel = float(np.max(15.0 / 8.0 * dq / (limit_scale * chain.velocity)))
    t_acc = float(np.max(np.sqrt(10.0 / math.sqrt(3.0) * dq / (limit_scale * chain.acceleration))))
    lo, hi = 0.01, 0.5
    while _quintic_peak_ratio(dyn, chain, q0, q1, hi) > torque_ratio:
        hi *= 2.0
        if hi > 200.0:
            raise InfeasibleError(f"no quintic move within {torque_ratio:g} of the torque limits "
                                  "(gravity alone exceeds them)")
    while hi - lo > 1e-4 * hi:
        mid = 0.5 * (lo + hi)
        if _quintic_peak_ratio(dyn, chain, q0, q1, mid) > torque_ratio:
            lo = mid
        else:
            hi = mid
    bounds = {"torque": hi, "velocity": t_vel, "acceleration": t_acc}
    binding = max(bounds, key=bounds.get)
    T = math.ceil(bounds[binding] / dt - 1e-9) * dt
    tr = quintic_trajectory(dyn, chain, q0, q1, T, dt)
    return replace(tr, report=tr.report.updated(
        binding=binding, bounds=bounds, torque_ratio=float(np.max(np.abs(tr.tau) / chain.effort))))
