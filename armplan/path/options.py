"""What the path stage is given: a hand waypoint (:class:`Waypoint`: position m and rotation in the
robot base frame, the segment ``kind`` leading to it) and the stage's settings
(:class:`PathOptions`: tolerances m and rad, joint step bound rad, metric, resampling).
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
    with the interior control points ``ctrl`` (K, 3) m). ``name``: what messages call it
    (default "waypoint <index>"; blended corners name their extra points).

    Axis target: ``axis`` (``fingers``, ``palm`` or ``thumb``, :mod:`armplan.ik.axis`) along
    ``direction`` (3,) (base frame, normalized here), the rotation about it free; then
    ``rotation`` is None and ``tol_rot`` bounds that axis' angle. ``tol_roll`` (rad, with a
    ``rotation``): the rotation about the fingers allowed apart from their direction (None:
    ``PathOptions.tol_roll``; both None: ``tol_rot`` bounds the whole rotation).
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
    use_ik_module: use ``armplan.ik.solve_ik`` for waypoint IK (else the QP iterated from seeds).
    ik_restarts: random seeds tried by the built-in waypoint IK; seed: their RNG seed.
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

    def __post_init__(self) -> None:
        if self.singularity not in ("cross", "refuse"):
            raise InputError(f"singularity must be 'cross' or 'refuse', got '{self.singularity}'",
                             path="singularity")
        for name in ("tol_pos", "tol_rot", "max_joint_step", "max_sample_length",
                     "min_sample_length", "joint_length_scale", "torso_weight"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"{name} must be a positive number, got {v}", path=name)
        if self.resample < 2:
            raise InputError("resample must be at least 2", path="resample")
