"""A timed joint trajectory: what the timing stage hands to simulation and export."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Uniformly sampled joint trajectory.

    t: (N,) s, starting at 0, step ``dt``; q, qd, qdd: (N, n) in rad, rad/s, rad/s^2;
    tau: (N, n) N m from the model's inverse dynamics (with friction), or None;
    s: (N,) path parameter at each sample when the trajectory follows a JointPath, else None.
    ``method`` names what produced it ("toppra", "ruckig", "casadi", ...); ``info`` carries the
    method's report (grid, solve time, scaling, limit ratios).
    """

    chain: str
    joint_names: tuple[str, ...]
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray | None = None
    s: np.ndarray | None = None
    method: str = ""
    info: dict = field(default_factory=dict)

    @property
    def duration(self) -> float:
        """Duration in s."""
        return float(self.t[-1] - self.t[0])

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0]) if self.t.shape[0] > 1 else 0.0

    @property
    def n(self) -> int:
        return self.q.shape[1]
