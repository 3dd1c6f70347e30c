"""The limits of a trajectory handed to the simulation from outside (a CSV), checked as
``armplan plan`` checks its own: joint positions, |qd|, |qdd| and |tau| (tau recomputed by the
controller model's inverse dynamics with friction) against each joint's limits.

Checked at the trajectory's own samples (a CSV need not be uniform); ``armplan plan`` checks
its trajectories at 1 kHz, which is the sample period it writes by default.
"""

from __future__ import annotations

import math

import numpy as np

from armplan.model.dynamics import Dynamics
from armplan.model.moving import MovingJoints
from armplan.timing.trajectory import Trajectory

POSITION_TOL = 1e-6
"""rad beyond a position limit still accepted (the plan's own check: 1e-6 rad)."""


def limit_failures(traj: Trajectory, dyn: Dynamics, limits: dict[str, dict[str, float]],
                   max_ratio: float) -> list[str]:
    """Failure messages (empty if none) of ``traj`` against ``limits`` (joint name ->
    lower, upper rad; velocity rad/s, acceleration rad/s^2, effort N m), a ratio to a rate
    limit above ``max_ratio`` failing (the problem's tolerances.max_limit_ratio)."""
    from armplan.timing.check import RneaBatch  # heavy: scipy (armplan.timing.check)

    names = list(traj.joint_names)
    get = lambda k: np.array([limits[n][k] for n in names], dtype=float)  # noqa: E731
    out = []
    q = np.asarray(traj.q, dtype=float)
    ex = np.maximum(q - get("upper"), get("lower") - q)
    k, j = np.unravel_index(int(np.argmax(ex)), ex.shape)
    if ex[k, j] > POSITION_TOL:
        side = "upper" if q[k, j] > limits[names[j]]["upper"] else "lower"
        out.append(f"the trajectory's {names[j]} passes its {side} position limit "
                   f"{math.degrees(limits[names[j]][side]):.4g} deg by "
                   f"{math.degrees(ex[k, j]):.4g} deg (t = {traj.t[k]:.3f} s)")
    tau = RneaBatch(dyn, MovingJoints(dyn.robot, traj.chain)).tau(q, traj.qd, traj.qdd)
    for what, arr, key, unit in (("velocity", traj.qd, "velocity", "rad/s"),
                                 ("acceleration", traj.qdd, "acceleration", "rad/s^2"),
                                 ("torque", tau, "effort", "N m")):
        ratio = np.abs(np.asarray(arr, dtype=float)) / get(key)
        k, j = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
        if ratio[k, j] > max_ratio:
            out.append(f"the trajectory's {names[j]} {what} reaches {ratio[k, j]:.4g} x its "
                       f"limit {limits[names[j]][key]:g} {unit} (t = {traj.t[k]:.3f} s; "
                       f"tolerance {max_ratio:g})")
    return out
