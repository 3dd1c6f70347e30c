"""A geometric joint path q(s): what the path stage hands to the timing stage.

``s`` is a monotone path parameter (dimensionless, from 0 at the first waypoint); the path is
a C2 cubic spline through the knots ``(s_k, q_k)``. q in rad, dq/ds in rad, d2q/ds2 in rad.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy.interpolate import CubicSpline


@dataclass(frozen=True, eq=False)
class JointPath:
    """q(s) through knots; ``chain`` names the robot chain (or "both" for the 12-joint case).

    s: (K,) strictly increasing, s[0] == 0. q: (K, n) rad. ``bc_type`` is scipy's
    CubicSpline boundary condition ("not-a-knot", "clamped" for zero slope, "natural").
    ``joint_names`` (n,) name the columns; ``info`` carries the path report.
    """

    chain: str
    joint_names: tuple[str, ...]
    s: np.ndarray
    q: np.ndarray
    bc_type: str = "not-a-knot"
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        s = np.asarray(self.s, dtype=float)
        q = np.asarray(self.q, dtype=float)
        if s.ndim != 1 or q.ndim != 2 or q.shape[0] != s.shape[0]:
            raise ValueError("JointPath: s must be (K,) and q (K, n)")
        if s.shape[0] < 2 or np.any(np.diff(s) <= 0):
            raise ValueError("JointPath: s must be strictly increasing with at least 2 knots")
        if q.shape[1] != len(self.joint_names):
            raise ValueError("JointPath: q columns must match joint_names")
        object.__setattr__(self, "s", s)
        object.__setattr__(self, "q", q)

    @cached_property
    def spline(self) -> CubicSpline:
        bc = self.bc_type if self.s.shape[0] > 2 or self.bc_type != "not-a-knot" else "clamped"
        return CubicSpline(self.s, self.q, axis=0, bc_type=bc)

    @property
    def duration_s(self) -> float:
        """Length of the path parameter interval."""
        return float(self.s[-1] - self.s[0])

    @property
    def n(self) -> int:
        return self.q.shape[1]

    def __call__(self, s: np.ndarray | float, order: int = 0) -> np.ndarray:
        """q(s) (order 0), dq/ds (1) or d2q/ds2 (2); s scalar or (M,)."""
        return self.spline(np.asarray(s, dtype=float), order)
