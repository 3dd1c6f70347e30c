"""What the path stage is given: a hand waypoint (:class:`Waypoint`: position m and rotation in the
robot base frame, the segment ``kind`` leading to it) and the stage's settings
(:class:`PathOptions`: tolerances m and rad, joint step bound rad, metric, resampling).
:mod:`armplan.problem` builds these from the problem file, so a waypoint carries its file,
line and key path for the stage's messages.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal, Sequence

import numpy as np

from armplan.errors import InputError
from armplan.model.kinematics import matrix_from_quat
from armplan.model.robot import rpy_matrix


Kind = Literal["line", "joint", "arc", "curve"]


# --------------------------------------------------------------------------- public types

@dataclass(frozen=True)
class Tolerance:
    """position in m, orientation in rad (the problem file's ``tolerance`` block); roll (rad)
    or None: the rotation about the fingers axis allowed apart from the fingers' direction
    (then bounded by ``orientation``)."""

    position: float
    orientation: float
    roll: float | None = None


def axis_angle(n: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix about the unit axis ``n`` by ``angle`` rad (Rodrigues)."""
    K = np.array([[0, -n[2], n[1]], [n[2], 0, -n[0]], [-n[1], n[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * (K @ K)


@dataclass(frozen=True, eq=False)
class Arc:
    """A circular arc from ``start`` turning ``angle`` rad right-handed about the axis through
    ``center`` along the unit ``normal``; ``radius`` in m. ``via`` (3,) or None: the point
    the file gave instead of center/normal/angle (kept for reports)."""

    start: np.ndarray
    center: np.ndarray
    normal: np.ndarray
    angle: float
    radius: float
    via: np.ndarray | None = None

    def point(self, u: np.ndarray | float) -> np.ndarray:
        """Points (M, 3) at fractions ``u`` (M,) in [0, 1] of the arc, or (3,) for a scalar."""
        u_arr = np.atleast_1d(np.asarray(u, dtype=float))
        pts = np.array([self.center + axis_angle(self.normal, self.angle * x) @
                        (self.start - self.center) for x in u_arr])
        return pts if np.ndim(u) else pts[0]


@dataclass
class Waypoint:
    """A target of the hand, in the robot base frame (x forward, y left, z up).

    position: (3,) m. rotation: the hand (tool frame) orientation, as a (3, 3) matrix, a
    quaternion (4,) (w, x, y, z), or roll-pitch-yaw (3,) rad (R = Rz(yaw) Ry(pitch) Rx(roll));
    None commands position only. tol_pos (m) and tol_rot (rad): tolerances of this waypoint
    and of the segment leading to it (None: the PathOptions values).
    kind: how the hand gets here from the previous waypoint: "line" (straight, orientation by
    slerp), "arc" (circular: ``centre`` (3,) m, ``normal`` (3,) and ``angle`` rad about it,
    or a ``via`` point (3,) m), "joint" (a free joint-space move), "curve" (a Bezier curve
    with the interior control points ``ctrl`` (K, 3) m). ``name``: what reports call it
    (default "waypoint <index>"; blended corners name their extra points).

    Axis target: ``axis`` (``fingers``, ``palm`` or ``thumb``, :mod:`armplan.ik.axis`) along
    ``direction`` (3,) (base frame, normalized here), the rotation about it free; then
    ``rotation`` is None and ``tol_rot`` bounds that axis' angle. ``tol_roll`` (rad, with a
    ``rotation``): the rotation about the fingers allowed apart from their direction (None:
    ``PathOptions.tol_roll``; both None: ``tol_rot`` bounds the whole rotation).

    Where it came from, set by :mod:`armplan.problem` (empty for a waypoint made in code):
    ``index`` in the file's list, ``source`` (file), ``line``, ``path`` (its key path, e.g.
    ``waypoints[2]`` or ``waypoints.left[0]``); error messages name them. ``blend``: the
    corner blend distance here in m (None: ``PathOptions.blend``); ``arc``: the resolved
    :class:`Arc` of an ``arc`` segment (start, centre, radius; the file's ``via`` kept).
    """

    position: Sequence[float] | np.ndarray
    rotation: Sequence[Any] | np.ndarray | None = None
    tol_pos: float | None = None
    tol_rot: float | None = None
    kind: Kind = "line"
    centre: Sequence[float] | np.ndarray | None = None
    normal: Sequence[float] | np.ndarray | None = None
    angle: float | None = None
    via: Sequence[float] | np.ndarray | None = None
    name: str | None = None
    ctrl: Sequence[Sequence[float]] | np.ndarray | None = None
    axis: str | None = None
    direction: Sequence[float] | np.ndarray | None = None
    tol_roll: float | None = None
    index: int | None = None
    source: str = ""
    line: int | None = None
    path: str = ""
    blend: float | None = None
    arc: Arc | None = None

    @property
    def segment(self) -> str:
        """The problem file's name of ``kind`` (``waypoints[i].segment``)."""
        return self.kind

    @property
    def tolerance(self) -> Tolerance:
        """``tol_pos``, ``tol_rot`` and ``tol_roll`` as the problem file groups them (m, rad)."""
        return Tolerance(self.tol_pos, self.tol_rot, self.tol_roll)

    @property
    def where(self) -> str:
        """``file:line key.path`` of this waypoint, for error messages."""
        loc = self.source + (f":{self.line}" if self.line else "")
        return f"{loc} {self.path}".strip()

    @property
    def pose(self) -> np.ndarray:
        """(4, 4) target pose; identity rotation when only the position is given."""
        T = np.eye(4)
        if self.rotation is not None:
            T[:3, :3] = self.rotation
        T[:3, 3] = self.position
        return T

    def key(self, k: int, hand: str | None = None) -> str:
        """This waypoint's key path in the problem file (``waypoints[k]``, or
        ``waypoints.<hand>[k]`` for one of both hands) when it was not read from a file."""
        if self.path:
            return self.path
        i = self.index if self.index is not None else k
        return f"waypoints.{hand}[{i}]" if hand else f"waypoints[{i}]"

    def __post_init__(self) -> None:
        p = np.asarray(self.position, dtype=float).ravel()
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise InputError("waypoint position must be 3 finite numbers (m)", path="position")
        self.position = p
        if self.rotation is not None:
            self.rotation = _parse_rotation(self.rotation)
        if self.kind not in ("line", "joint", "arc", "curve"):
            raise InputError(f"waypoint kind must be 'line', 'joint', 'arc' or 'curve', got "
                             f"'{self.kind}'", path="kind")
        if self.kind == "curve" and self.ctrl is None:
            raise InputError("a curve needs its interior Bezier control points (ctrl)",
                             path="ctrl")
        for name in ("tol_pos", "tol_rot", "tol_roll"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise InputError(f"{name} must be a positive number, got {v}", path=name)
        if self.axis is not None:
            if self.axis not in ("fingers", "palm", "thumb"):
                raise InputError(f"axis must be 'fingers', 'palm' or 'thumb', got '{self.axis}'",
                                 path="axis")
            if self.rotation is not None:
                raise InputError("give a rotation or an axis target, not both", path="axis")
            d = np.asarray(self.direction, dtype=float).ravel() \
                if self.direction is not None else np.zeros(0)
            if d.shape != (3,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) < 1e-9:
                raise InputError("an axis target needs a non-zero direction (3 numbers)",
                                 path="direction")
            self.direction = d / np.linalg.norm(d)
        if self.kind == "arc":
            by_axis = self.centre is not None and self.normal is not None and self.angle is not None
            if by_axis == (self.via is not None):
                raise InputError("an arc needs either centre, normal and angle, or a via point",
                                 path="kind")


def _parse_rotation(r: Any) -> np.ndarray:
    R = np.asarray(r, dtype=float)
    if R.shape == (3, 3):
        out = R
    elif R.shape == (4,):
        if not np.linalg.norm(R) > 1e-9:
            raise InputError("quaternion must be non-zero", path="rotation")
        out = matrix_from_quat(R)
    elif R.shape == (3,):
        out = rpy_matrix(*R)
    else:
        raise InputError("rotation must be a 3x3 matrix, a quaternion (w, x, y, z) or "
                         "roll-pitch-yaw (rad)", path="rotation")
    if not np.all(np.isfinite(out)) or np.abs(out.T @ out - np.eye(3)).max() > 1e-6 \
            or np.linalg.det(out) < 0:
        raise InputError("rotation matrix is not a proper rotation", path="rotation")
    return out


@dataclass
class PathOptions:
    """Options of the path stage. Lengths in m, angles in rad.

    tol_pos, tol_rot: default tolerances of the hand's deviation from the commanded segments.
    tol_roll: default rotation about the fingers allowed apart from their direction where a
        rotation is commanded (None: ``tol_rot`` bounds the whole rotation).
    max_joint_step: largest joint change (rad) between consecutive knots; each joint's bound is
        this times its velocity limit over the fastest joint's (the geometric form of the
        velocity limits; the timing stage applies the limits in rad/s).
    singularity: "cross" follows a path near a shoulder (sin th2 = 0) or elbow (sin th4 = 0)
        singularity with the damped QP; "refuse" raises PlanningError when |sin th2| or
        |sin th4| of an arm drops below ``singularity_threshold`` along the path.
    posture: (nq,) rad, the null-space posture target (None: the path's start configuration);
        posture_weights (nq,) (per-joint factors of the gain, default 1), posture_gain
        (fraction of the posture error removed per sample of ``max_sample_length``).
    joint_weights: (nq,) > 0, the joint-space metric of the QP: the cost of moving each joint,
        used by the damping, the posture and its null-space projector, so that redundancy is
        resolved by the cheap joints. None: 1 for the arm joints and ``torso_weight`` for the
        joints that carry an arm (the waist: it moves the torso and both arms, and its long
        lever would otherwise make it the cheapest joint in the Euclidean minimum-norm step;
        100 makes a waist radian cost as much as 10 arm radians).
    damping: Levenberg-Marquardt damping of the QP (rad^-2, in units of normalised error).
    limit_margin: kept from the joint position limits (rad).
    max_sample_length: longest hand travel (m) between knots of a Cartesian segment.
    resample: fine samples per knot interval for the report; max_refine: rounds of knot
        insertion after the spline check.
    joint_length_scale: rho of the path parameter (m/rad), see the module docstring.
    blend: the default corner blend distance (m) of the waypoints (0: exact corners), applied
        by :mod:`armplan.path.blend` before the path is followed.
    use_ik_module: use ``armplan.ik.solve_ik`` for waypoint IK (else the QP iterated from seeds).
    ik_restarts: random seeds tried by the built-in waypoint IK; seed: their RNG seed.
    move_budget_s: time budget (s) of each collision-free joint move (planning, proofs,
        shortcuts, smoothing; ``path.joint_move_budget_s``).
    """

    tol_pos: float = 1e-3
    tol_rot: float = math.radians(0.5)
    tol_roll: float | None = None
    max_joint_step: float = 0.05
    singularity: Literal["cross", "refuse"] = "cross"
    singularity_threshold: float = 0.05
    posture: np.ndarray | None = None
    posture_weights: np.ndarray | None = None
    joint_weights: np.ndarray | None = None
    torso_weight: float = 100.0
    posture_gain: float = 0.05
    damping: float = 1e-2
    limit_margin: float = 1e-4
    max_sample_length: float = 0.02
    min_sample_length: float = 1e-6
    resample: int = 8
    max_refine: int = 6
    joint_length_scale: float = 0.1
    use_ik_module: bool = True
    ik_restarts: int = 8
    seed: int = 0
    blend: float = 0.0
    move_budget_s: float = 5.0

    @property
    def tolerance(self) -> Tolerance:
        """``tol_pos``, ``tol_rot`` and ``tol_roll`` as the problem file groups them
        (``path.tolerance``)."""
        return Tolerance(self.tol_pos, self.tol_rot, self.tol_roll)

    def __post_init__(self) -> None:
        if self.singularity not in ("cross", "refuse"):
            raise InputError(f"singularity must be 'cross' or 'refuse', got '{self.singularity}'",
                             path="singularity")
        for name in ("tol_pos", "tol_rot", "max_joint_step", "max_sample_length",
                     "min_sample_length", "joint_length_scale", "torso_weight", "move_budget_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"{name} must be a positive number, got {v}", path=name)
        if self.resample < 2:
            raise InputError("resample must be at least 2", path="resample")
