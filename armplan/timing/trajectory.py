"""A timed joint trajectory: what the timing stage hands to simulation and export."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from armplan.errors import InputError

MAX_SAMPLES = 200_000
"""Most samples of a trajectory armplan samples, checks or writes (200 s at the default 1 ms;
trajectory.csv is about 300 bytes a row): a tiny output.sample_period over a long motion made
1.5 GB and ran over 90 s before."""


def sample_steps(T: float, dt: float, what: str = "output.sample_period") -> int:
    """Steps of ``dt`` s covering ``T`` s (at least 1); a one-line InputError naming ``what``
    when that makes more than :data:`MAX_SAMPLES` samples."""
    steps = max(1, int(math.ceil(T / dt - 1e-9))) if math.isfinite(T / dt) else -1
    if steps < 0 or steps + 1 > MAX_SAMPLES:
        n = f"{T / dt + 1:.3g}" if math.isfinite(T / dt) else "too many"
        raise InputError(f"the motion lasts {T:.6g} s: sampled every {dt:g} s that is {n} "
                         f"samples, more than the {MAX_SAMPLES} armplan samples and checks "
                         "(a longer sample period, or faster limits)", path=what)
    return steps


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
