"""A geometric joint path q(s): what the path stage hands to the timing stage.

``s`` is a monotone path parameter (dimensionless, from 0 at the first waypoint); the path is
a C2 cubic spline through the knots ``(s_k, q_k)``. q in rad, dq/ds in rad, d2q/ds2 in rad.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any, Literal, Mapping

import numpy as np
from scipy.interpolate import CubicSpline

from armplan.errors import ArgumentError
from armplan.path.figures import (AvoidanceFigures, BlendFigures, BranchChange, HandFigures,
                                  PathPoint, SegmentFigures)


@dataclass(frozen=True)
class PathReport:
    """What the path stage measured on the final spline (resampled finely between the knots).

    Deviations of the hand from the commanded line, arc or orientation: m and rad (the
    largest over every hand and sample, ``at_max_deviation`` says where: s, segment, kind,
    fraction). Joint steps in rad (``max_joint_step_rad`` between fine samples, bounded by
    ``joint_step_bound_rad``; ``max_knot_step_rad`` between knots). ``min_limit_distance_rad``:
    closest approach to a joint limit. ``hands``: per hand (right/left) the chain, the smallest
    manipulabilities and singularity sines and where they occur; ``branch_changes``: where an
    arm crossed a shoulder/elbow singularity. ``ik_method``: per waypoint, how its IK was
    solved. ``segments``: per segment (one per waypoint) its kind and deviations.
    ``avoidance``: the clearance proof when the path avoided the collision model
    (margin m, pairs, minimum clearance m, joint moves), else None. ``max_roll_deviation_rad``:
    the roll about the fingers, reported apart, when a tolerance names it. ``blends``: the
    corners blended before the path was planned (m, deg; set by the pipeline).
    ``deviation_measured_on``: set when the deviation was re-measured on the timed trajectory
    (ruckig leaves the spline). Nested entries are the records of :mod:`armplan.path.figures`
    (PathPoint, HandFigures, BranchChange, SegmentFigures, AvoidanceFigures, BlendFigures);
    :meth:`as_dict` gives the report as summary.json's ``path`` block reads it.
    """

    parameter: str
    chain: str
    knots: int
    fine_samples: int
    refinements: int
    max_position_deviation_m: float
    max_orientation_deviation_rad: float
    at_max_deviation: PathPoint
    max_deviation_ratio: float
    max_joint_step_rad: float
    max_joint_step_joint: str
    max_knot_step_rad: float
    joint_step_bound_rad: float
    min_limit_distance_rad: float
    min_limit_distance_joint: str
    singularity_option: Literal["cross", "refuse"]
    hands: Mapping[str, HandFigures]
    branch_changes: tuple[BranchChange, ...]
    ik_method: tuple[str, ...]
    segments: tuple[SegmentFigures, ...]
    qp_solves: int
    orientation_targets: tuple[str, ...]
    avoidance: AvoidanceFigures | None = None
    max_roll_deviation_rad: float | None = None
    solve_time_s: float = 0.0
    blends: tuple[BlendFigures, ...] = ()
    deviation_measured_on: str | None = None

    _OPTIONAL = ("avoidance", "max_roll_deviation_rad", "deviation_measured_on")

    def as_dict(self) -> dict[str, Any]:
        """The report as JSON-ready data (tuples as lists, records through their
        ``as_dict``; the optional entries only when set)."""
        out: dict[str, Any] = {}
        for k in self.__dataclass_fields__:
            v = getattr(self, k)
            if k in self._OPTIONAL and v is None:
                continue
            if k == "hands":
                v = {h: f.as_dict() for h, f in v.items()}
            elif isinstance(v, tuple):
                v = [x.as_dict() if hasattr(x, "as_dict") else x for x in v]
            elif hasattr(v, "as_dict"):
                v = v.as_dict()
            out[k] = v
        return out


@dataclass(frozen=True, eq=False)
class JointPath:
    """q(s) through knots; ``chain`` names the robot chain (or "both" for the 12-joint case).

    s: (K,) strictly increasing, s[0] == 0. q: (K, n) rad. ``bc_type`` is scipy's
    CubicSpline boundary condition ("not-a-knot", "clamped" for zero slope, "natural").
    ``joint_names`` (n,) name the columns. ``knot_segment``, ``knot_u``: per knot, the
    waypoint index of the segment it lies on and its fraction along that segment (empty for a
    path built directly from knots: then the timing methods that move between segment ends
    use every knot). ``report`` is the path stage's :class:`PathReport` (None when built
    directly).
    """

    chain: str
    joint_names: tuple[str, ...]
    s: np.ndarray
    q: np.ndarray
    bc_type: Literal["not-a-knot", "clamped", "natural"] = "not-a-knot"
    knot_segment: tuple[int, ...] = ()
    knot_u: tuple[float, ...] = ()
    report: PathReport | None = None

    def __post_init__(self) -> None:
        s = np.asarray(self.s, dtype=float)
        q = np.asarray(self.q, dtype=float)
        if s.ndim != 1 or q.ndim != 2 or q.shape[0] != s.shape[0]:
            raise ArgumentError("JointPath: s must be (K,) and q (K, n)")
        if s.shape[0] < 2 or np.any(np.diff(s) <= 0):
            raise ArgumentError("JointPath: s must be strictly increasing with at least 2 knots")
        if q.shape[1] != len(self.joint_names):
            raise ArgumentError("JointPath: q columns must match joint_names")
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
