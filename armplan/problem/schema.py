"""The YAML problem file: schema, validation and the typed, SI-unit :class:`Problem`.

Two layers:

* :class:`ProblemFile` (pydantic v2) is what a user writes: units as the keys say
  (``_deg``, ``_mm``, ``_kg``), every key documented with its unit and default. It drives the
  JSON Schema (``armplan schema``) and the README reference table (:func:`reference_markdown`).
* :class:`Problem` (frozen dataclasses) is what the library stages receive: SI units only
  (m, rad, s, kg, N m), numpy arrays, rotations as 3x3 matrices, the robot loaded, defaults
  resolved. Nothing downstream sees YAML or degrees.

Every error names the file, the line, the key path and what was expected
(``problems/wave.yaml:14 waypoints[2].position: expected 3 numbers, got 2``): pydantic's
``ValidationError`` is translated into :class:`~armplan.errors.InputError` through the
:class:`~armplan.io.yamlio.LineMap`. Well-formed problems that can obviously not be planned
(a waypoint beyond any reach) raise :class:`~armplan.errors.UnreachableError` (exit code 1).

Waypoint semantics: the motion starts at the ``start`` configuration (home zeros by default)
and visits every waypoint in order, so a plan needs at least one waypoint; a waypoint that
repeats the previous one (or, for the first, the hand's start pose) is refused, except a
``center`` arc, which may end where it began (a full circle).
"""

from __future__ import annotations

import difflib
import math
import re
import types
import typing
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import numpy as np
from pydantic import (BaseModel, BeforeValidator, ConfigDict, Discriminator, Field, Tag,
                      ValidationError)
from pydantic.fields import FieldInfo
from pydantic_core import PydanticCustomError, PydanticUndefined

from armplan.errors import InputError, UnreachableError
from armplan.model.robot import BUNDLED, Chain, Robot, default_robot, load_robot, rpy_matrix
from armplan.io.yamlio import LineMap, load_yaml_file

__all__ = [
    "ProblemFile", "Problem", "HandTargets", "Waypoint", "Arc", "Tolerance", "LimitOptions",
    "JointLimitOverride", "ChainLimits", "TimingOptions", "PathOptions", "ControllerOptions",
    "SimulationOptions", "Mismatch", "PassFail", "OutputOptions", "load_problem",
    "parse_problem", "problem_json_schema", "reference_markdown", "key_path", "quat_matrix",
]

# ----------------------------------------------------------------------------- constants

SAME_POINT_M = 1e-6
"""Two positions closer than this (m) are the same point (duplicate waypoints)."""
SAME_ANGLE_RAD = 1e-6
"""Two orientations closer than this (rad) are the same orientation."""
ARC_END_TOL_M = 1e-3
"""A ``center`` arc's given ``position`` must lie this close (m) to where the arc ends."""
QUAT_NORM_TOL = 0.01
"""A quaternion whose norm differs from 1 by more than this is refused (likely a typo)."""
MAX_POSITION_M = 10.0
"""A coordinate beyond this (m) looks like millimetres."""
MAX_VELOCITY_RAD_S = 50.0
"""A joint velocity limit above this (rad/s) looks like deg/s."""
MAX_ACCELERATION_RAD_S2 = 2000.0
"""A joint acceleration limit above this (rad/s^2) looks like deg/s^2."""
MAX_JERK_RAD_S3 = 50000.0
"""A joint jerk limit above this (rad/s^3) looks like deg/s^3."""
MAX_ANGLE_RAD = 2 * math.pi + 0.01
"""An angle in rad beyond a full turn looks like degrees."""
MAX_SMALL_ANGLE_RAD = 0.5
"""Noise or error angles in rad above this (about 29 deg) look like degrees."""
MAX_TOLERANCE_M = 0.1
"""A position tolerance above this (m) looks like millimetres."""
REACH_GRID_STEP_M = 0.01
"""Resolution (m) of the grid over the body joints (waist) used by the reach bound."""

# ----------------------------------------------------------------------------- schema helpers


def _fld(default: Any = PydanticUndefined, desc: str = "", unit: str | None = None,
         **kw: Any) -> Any:
    """A pydantic Field whose description ends with the unit (also stored as ``x-unit``)."""
    text = desc + (f" Unit: {unit}." if unit else "")
    extra = {"x-unit": unit} if unit else None
    return Field(default, description=text, json_schema_extra=extra, **kw)


def _vec(n: int) -> Any:
    def check(v: Any) -> Any:
        if not isinstance(v, (list, tuple)):
            raise PydanticCustomError("vector", "expected {n} numbers, got {got}",
                                      {"n": n, "got": _describe(v)})
        if len(v) != n:
            raise PydanticCustomError("vector", "expected {n} numbers, got {got}",
                                      {"n": n, "got": len(v)})
        return v
    return BeforeValidator(check)


Vec3 = Annotated[list[float], _vec(3), Field(min_length=3, max_length=3)]
Vec4 = Annotated[list[float], _vec(4), Field(min_length=4, max_length=4)]
Scale = Annotated[float, Field(gt=0.0, le=1.0)]
Positive = Annotated[float, Field(gt=0.0)]


class _Strict(BaseModel):
    """Base of the file models: unknown keys refused, no type coercion, no NaN or inf."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, frozen=True)


class ToleranceSpec(_Strict):
    """How close the hand must pass a waypoint or follow the path."""

    position: float = _fld(0.001, "Allowed distance of the hand from the target.", "m", gt=0.0)
    orientation_deg: float = _fld(0.5, "Allowed rotation angle between the hand's and the "
                                  "target's orientation.", "deg", gt=0.0, le=180.0)


class OrientationSpec(_Strict):
    """Hand orientation in the robot base frame: give exactly one of ``quat`` or ``rpy_deg``."""

    quat: Vec4 | None = _fld(None, "Unit quaternion [w, x, y, z] of the hand frame.",
                             examples=[[1.0, 0.0, 0.0, 0.0]])
    rpy_deg: Vec3 | None = _fld(None, "Roll, pitch, yaw [r, p, y] with R = Rz(y) Ry(p) Rx(r) "
                                "(URDF convention).", "deg")


class WaypointSpec(_Strict):
    """One target of the hand and how to get there from the previous one."""

    position: Vec3 | None = _fld(None, "Hand (tool frame) position [x, y, z] in the robot base "
                                 "frame (x forward, y left, z up). Required except for a "
                                 "`center` arc, where it defaults to the arc's end.", "m",
                                 examples=[[0.35, -0.25, 1.0]])
    orientation: OrientationSpec | None = _fld(
        None, "Hand orientation target; omitted = position only. Needs a chain of at least 6 "
        "joints (`right`, `left`).")
    segment: Literal["line", "joint", "arc"] = _fld(
        "line", "How to reach this waypoint from the previous one: `line` straight in "
        "Cartesian space, `joint` interpolated in joint space (path not constrained), `arc` a "
        "circular arc (give `center` + `normal` + `angle_deg`, or `via`).")
    center: Vec3 | None = _fld(None, "Arc: a point on the arc's axis.", "m")
    normal: Vec3 | None = _fld(None, "Arc: direction of the arc's axis (normalized; the arc "
                               "turns right-handed about it).")
    angle_deg: float | None = _fld(None, "Arc: angle swept about the axis from the previous "
                                   "waypoint; 360 draws a full circle.", "deg")
    via: Vec3 | None = _fld(None, "Arc: a point the arc passes through between the previous "
                            "waypoint and this one.", "m")
    tolerance: ToleranceSpec | None = _fld(None, "Tolerance at this waypoint; default "
                                           "`path.tolerance`.")
    blend: float | None = _fld(None, "Corner blend at this waypoint; default `path.blend`.",
                               "m", ge=0.0, le=0.5)


class BothHandsWaypoints(_Strict):
    """For ``hands: both``: one list per hand, of equal length, visited in lockstep."""

    right: list[WaypointSpec] = _fld(..., "Waypoints of the right hand (chain `right`).")
    left: list[WaypointSpec] = _fld(..., "Waypoints of the left hand (chain `left`).")


def _waypoints_tag(v: Any) -> str:
    return "__hands__" if isinstance(v, dict) else "__list__"


_TAGS = {"__hands__", "__list__"}
WaypointsField = Annotated[
    Union[Annotated[list[WaypointSpec], Tag("__list__")],
          Annotated[BothHandsWaypoints, Tag("__hands__")]],
    Discriminator(_waypoints_tag)]


class JointLimitOverrideSpec(_Strict):
    """Absolute limits of one joint, in SI; each may only tighten the robot's own limit and
    replaces it (the scale factors are not applied on top)."""

    lower: float | None = _fld(None, "Lower position limit.", "rad")
    upper: float | None = _fld(None, "Upper position limit.", "rad")
    velocity: float | None = _fld(None, "Velocity limit.", "rad/s", gt=0.0)
    acceleration: float | None = _fld(None, "Acceleration limit.", "rad/s^2", gt=0.0)
    jerk: float | None = _fld(None, "Jerk limit.", "rad/s^3", gt=0.0)
    effort: float | None = _fld(None, "Torque limit.", "N m", gt=0.0)


class LimitsSpec(_Strict):
    """Scale factors on the robot's limits and per-joint overrides."""

    velocity_scale: Scale = _fld(1.0, "Factor in (0, 1] on every joint velocity limit.")
    acceleration_scale: Scale = _fld(1.0, "Factor in (0, 1] on every acceleration limit.")
    jerk_scale: Scale = _fld(1.0, "Factor in (0, 1] on every jerk limit.")
    torque_scale: Scale = _fld(1.0, "Factor in (0, 1] on every torque (effort) limit.")
    joints: dict[str, JointLimitOverrideSpec] = _fld(
        {}, "Per-joint absolute overrides, joint name -> limits (SI).",
        examples=[{"right_elbow_a": {"velocity": 2.0}}])


class TimingSpec(_Strict):
    """Time parameterization of the geometric path."""

    method: Literal["toppra", "ruckig", "casadi", "optimal"] = _fld(
        "toppra", "`toppra` time-optimal with velocity, acceleration and torque limits; "
        "`ruckig` jerk-limited; `casadi` jerk-limited optimization on the fixed path; "
        "`optimal` trajectory optimization with the joint path free (CasADi, rest to rest "
        "between consecutive waypoints; every segment must be `joint`).")
    grid_points: int = _fld(100, "Grid intervals of the path parameterization; toppra uses at "
                            "least 2 per interval of the path's spline.",
                            ge=2, le=100_000)
    start_velocity: float = _fld(0.0, "Path speed ds/dt at the start (s is the path "
                                 "parameter of armplan.path.jointpath.JointPath); 0 = at rest.",
                                 "1/s", ge=0.0)
    end_velocity: float = _fld(0.0, "Path speed ds/dt at the end; 0 = at rest.", "1/s", ge=0.0)
    objective: Literal["time", "effort"] = _fld(
        "time", "`optimal` only: `time` minimum duration; `effort` minimum integral of "
        "sum (tau / tau_max)^2 at the duration of the jerk-limited fixed-path timing.")
    intervals: int = _fld(30, "`optimal` only: multiple-shooting intervals per move.",
                          ge=4, le=400)


class PathSpec(_Strict):
    """Building the joint path from the waypoints."""

    tolerance: ToleranceSpec = _fld(ToleranceSpec(), "Allowed deviation of the hand from the "
                                    "Cartesian path (and default waypoint tolerance).")
    singularity: Literal["cross", "refuse"] = _fld(
        "cross", "At a singular configuration: `cross` it with a damped solution, `refuse` "
        "fail the plan.")
    max_joint_step_deg: float = _fld(2.0, "Largest joint change between consecutive path "
                                     "samples.", "deg", gt=0.0, le=90.0)
    blend: float = _fld(0.0, "Corner blend between two `line` segments: the hand leaves the "
                        "line this far before the waypoint and rejoins the next this far "
                        "after it, on a curve with the lines' tangent and curvature where it "
                        "meets them (a quintic Bezier; at most 45 % of either line), so it "
                        "need not stop there; it then passes the waypoint at a distance "
                        "reported as `path.blends[].corner_cut_m`. 0: the corner is passed "
                        "exactly.", "m", ge=0.0, le=0.5)


class ControllerSpec(_Strict):
    """The tracking controller; give `kp` + `kv`, or `natural_frequency` + `damping_ratio`
    (computed torque only: kp = wn^2, kv = 2 zeta wn)."""

    kind: Literal["computed_torque", "pd_gravity"] = _fld(
        "computed_torque", "`computed_torque` (feedback linearization) or `pd_gravity` (PD with "
        "gravity compensation).")
    kp: float | None = _fld(None, "Proportional gain; default 400 (computed_torque) or 100 "
                            "(pd_gravity).", "1/s^2 (computed_torque) or N m/rad (pd_gravity)",
                            gt=0.0)
    kv: float | None = _fld(None, "Derivative gain; default 40 (computed_torque) or 10 "
                            "(pd_gravity).", "1/s (computed_torque) or N m s/rad (pd_gravity)",
                            gt=0.0)
    natural_frequency: float | None = _fld(None, "Closed-loop natural frequency wn (computed "
                                           "torque); default 20.", "rad/s", gt=0.0)
    damping_ratio: float | None = _fld(None, "Closed-loop damping ratio zeta (computed torque); "
                                       "default 1 (critical).", gt=0.0)
    integral: float = _fld(0.0, "Integral gain.", "1/s^3 (computed_torque) or N m/(rad s) "
                           "(pd_gravity)", ge=0.0)


class MismatchSpec(_Strict):
    """How the simulated plant differs from the planner's model."""

    payload_kg: float = _fld(0.0, "Extra point mass at each planned hand, unknown to the "
                             "planner.", "kg", ge=0.0, le=100.0)
    mass_scale: dict[str, Positive] = _fld({}, "Link (row or tool name) -> factor on its mass "
                                           "and inertia.", examples=[{"right_elbow_a": 1.2}])
    extra_friction: float = _fld(0.0, "Fractional increase of every joint's viscous and "
                                 "Coulomb friction (0.2 = 20 % more).", ge=0.0, le=100.0)
    sensor_noise_rad: float = _fld(0.0, "Standard deviation of the joint angle measurement "
                                   "noise.", "rad", ge=0.0)
    delay_steps: int = _fld(0, "Measurement delay in simulation steps.", ge=0, le=1000)


class SimulationSpec(_Strict):
    """Closed-loop simulation of the planned trajectory."""

    enabled: bool = _fld(True, "Simulate the controller tracking the trajectory.")
    dt: float = _fld(0.001, "Integration step.", "s", gt=0.0, le=0.05)
    duration_pad: float = _fld(0.5, "Time simulated after the trajectory ends (settling).", "s",
                               ge=0.0, le=60.0)
    mismatch: MismatchSpec = _fld(MismatchSpec(), "Plant/model mismatch.")


class PassFailSpec(_Strict):
    """Pass/fail tolerances of the validation (exit code 3 when one fails)."""

    rms_joint_error_rad: float = _fld(0.01, "Largest RMS joint tracking error.", "rad", gt=0.0)
    max_hand_error_mm: float = _fld(10.0, "Largest hand position tracking error.", "mm", gt=0.0)
    max_limit_ratio: float = _fld(1.01, "Largest ratio of |qd|, |qdd|, |jerk| or |tau| to its "
                                  "(scaled) limit; 1 = exactly at the limit.", gt=0.0, le=10.0)


class OutputSpec(_Strict):
    """What `armplan plan` writes."""

    sample_period: float = _fld(0.001, "Sample period of trajectory.csv.", "s", gt=0.0, le=0.1)
    plots: bool = _fld(True, "Write the plots/ folder.")
    frames: int = _fld(8, "Number of stick-figure frames over the motion.", ge=0, le=1000)


class ProblemFile(_Strict):
    """An armplan problem: which hand(s) go where, under which limits, checked how."""

    model_config = ConfigDict(title="armplan problem file")

    name: str | None = _fld(None, "Problem name, also the output folder `results/<name>/`; "
                            "default the file name without extension.",
                            pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
    robot: str = _fld("humanoid", "A bundled robot name, or a robot YAML file path relative to "
                      "the problem file.")
    chain: str | None = _fld(None, "Chain that moves: `right`, `left` (waist + arm, 7 joints), "
                             "`right_arm`, `left_arm` (arm only, 5 joints). Default `right`; "
                             "not with `hands`.", examples=["right", "left", "right_arm",
                                                            "left_arm"])
    hands: Literal["both"] | None = _fld(None, "`both`: move both hands (chains `right` and "
                                         "`left`, sharing the waist); `waypoints` is then "
                                         "`{right: [...], left: [...]}`.")
    start: dict[str, float] = _fld({}, "Initial configuration, joint name -> angle; joints not "
                                   "named are at 0 (home: torso upright, arms hanging).", "deg",
                                   examples=[{"right_elbow_b": -30.0}])
    waypoints: WaypointsField = _fld(..., "Targets visited in order after the start "
                                     "configuration (at least one).")
    payload_kg: float = _fld(0.0, "Point mass held at each planned hand (tool frame origin), "
                             "known to the planner.", "kg", ge=0.0, le=100.0)
    limits: LimitsSpec = _fld(LimitsSpec(), "Scale factors and overrides on the robot's limits.")
    timing: TimingSpec = _fld(TimingSpec(), "Time parameterization.")
    path: PathSpec = _fld(PathSpec(), "Path building.")
    controller: ControllerSpec = _fld(ControllerSpec(), "Tracking controller.")
    simulation: SimulationSpec = _fld(SimulationSpec(), "Simulation.")
    tolerances: PassFailSpec = _fld(PassFailSpec(), "Pass/fail tolerances.")
    output: OutputSpec = _fld(OutputSpec(), "Outputs.")
    seed: int = _fld(0, "Seed of every random choice (noise, IK restarts).", ge=0,
                     le=2**63 - 1)


# ----------------------------------------------------------------------------- typed problem


@dataclass(frozen=True)
class Tolerance:
    """position in m, orientation in rad."""

    position: float
    orientation: float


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
        pts = np.array([self.center + _axis_angle(self.normal, self.angle * x) @
                        (self.start - self.center) for x in u_arr])
        return pts if np.ndim(u) else pts[0]


@dataclass(frozen=True, eq=False)
class Waypoint:
    """A hand target in SI units.

    position (3,) m in the robot base frame; rotation (3, 3) or None (position only);
    segment ``line`` | ``joint`` | ``arc`` (then ``arc`` is set); tolerance in m and rad.
    ``source``, ``line``, ``path`` locate it in the problem file (``where`` for messages).
    ``blend``: the corner blend distance here in m (None: ``PathOptions.blend``).
    """

    index: int
    position: np.ndarray
    rotation: np.ndarray | None
    segment: str
    tolerance: Tolerance
    arc: Arc | None = None
    source: str = ""
    line: int | None = None
    path: str = ""
    blend: float | None = None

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


@dataclass(frozen=True, eq=False)
class HandTargets:
    """The waypoints of one hand and the chain that moves it."""

    chain: str
    waypoints: tuple[Waypoint, ...]


@dataclass(frozen=True)
class JointLimitOverride:
    """Absolute per-joint limits (None = keep the robot's, scaled): lower/upper rad, velocity
    rad/s, acceleration rad/s^2, jerk rad/s^3, effort N m."""

    lower: float | None = None
    upper: float | None = None
    velocity: float | None = None
    acceleration: float | None = None
    jerk: float | None = None
    effort: float | None = None


@dataclass(frozen=True, eq=False)
class ChainLimits:
    """Effective limits of a chain's joints, each (n,): lower/upper rad, velocity rad/s,
    acceleration rad/s^2, jerk rad/s^3, effort N m."""

    joint_names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    effort: np.ndarray


@dataclass(frozen=True)
class LimitOptions:
    """Dimensionless scale factors in (0, 1] and absolute per-joint overrides (SI)."""

    velocity_scale: float = 1.0
    acceleration_scale: float = 1.0
    jerk_scale: float = 1.0
    torque_scale: float = 1.0
    joints: dict[str, JointLimitOverride] = field(default_factory=dict)

    def apply(self, chain: Chain) -> ChainLimits:
        """The chain's limits with the scales applied, then the overrides substituted."""
        out = {"lower": chain.lower.copy(), "upper": chain.upper.copy(),
               "velocity": chain.velocity * self.velocity_scale,
               "acceleration": chain.acceleration * self.acceleration_scale,
               "jerk": chain.jerk * self.jerk_scale, "effort": chain.effort * self.torque_scale}
        for i, name in enumerate(chain.joint_names):
            ov = self.joints.get(name)
            if ov is None:
                continue
            for key, arr in out.items():
                v = getattr(ov, key)
                if v is not None:
                    arr[i] = v
        return ChainLimits(joint_names=tuple(chain.joint_names), **out)


@dataclass(frozen=True)
class TimingOptions:
    """method toppra|ruckig|casadi|optimal; grid_points; start/end path speed ds/dt in 1/s;
    objective time|effort and intervals (per move) of ``optimal``."""

    method: str = "toppra"
    grid_points: int = 100
    start_velocity: float = 0.0
    end_velocity: float = 0.0
    objective: str = "time"
    intervals: int = 30


@dataclass(frozen=True)
class PathOptions:
    """tolerance (m, rad); singularity cross|refuse; max_joint_step in rad; blend in m (the
    default corner blend distance, 0: exact corners)."""

    tolerance: Tolerance = Tolerance(0.001, math.radians(0.5))
    singularity: str = "cross"
    max_joint_step: float = math.radians(2.0)
    blend: float = 0.0


@dataclass(frozen=True)
class ControllerOptions:
    """kind computed_torque|pd_gravity with resolved gains: kp (1/s^2 or N m/rad), kv (1/s or
    N m s/rad), integral (1/s^3 or N m/(rad s)); natural_frequency rad/s and damping_ratio
    when the gains came from them, else None."""

    kind: str = "computed_torque"
    kp: float = 400.0
    kv: float = 40.0
    integral: float = 0.0
    natural_frequency: float | None = 20.0
    damping_ratio: float | None = 1.0


@dataclass(frozen=True)
class Mismatch:
    """payload: tool name -> extra kg unknown to the planner; mass_scale: link -> factor;
    extra_friction: fractional friction increase; sensor_noise: rad (std);
    delay_steps: simulation steps."""

    payload: dict[str, float] = field(default_factory=dict)
    mass_scale: dict[str, float] = field(default_factory=dict)
    extra_friction: float = 0.0
    sensor_noise: float = 0.0
    delay_steps: int = 0


@dataclass(frozen=True)
class SimulationOptions:
    """enabled; dt s; duration_pad s; mismatch."""

    enabled: bool = True
    dt: float = 0.001
    duration_pad: float = 0.5
    mismatch: Mismatch = field(default_factory=Mismatch)


@dataclass(frozen=True)
class PassFail:
    """rms_joint_error rad; max_hand_error m (the file says mm); max_limit_ratio."""

    rms_joint_error: float = 0.01
    max_hand_error: float = 0.010
    max_limit_ratio: float = 1.01


@dataclass(frozen=True)
class OutputOptions:
    """sample_period s; plots; frames (count)."""

    sample_period: float = 0.001
    plots: bool = True
    frames: int = 8


@dataclass(frozen=True, eq=False)
class Problem:
    """A validated problem in SI units.

    ``targets`` holds one :class:`HandTargets` per moving hand (two for ``hands: both``, right
    first). ``joint_names`` are the moving joints in robot tree order; ``start`` maps every one
    of them to its initial angle (rad). ``payload`` maps each planned hand's tool frame to the
    point mass (kg) the planner's model carries (for ``Dynamics.from_robot(payload=...)``).
    """

    name: str
    source: str
    robot_spec: str
    robot: Robot
    targets: tuple[HandTargets, ...]
    joint_names: tuple[str, ...]
    start: dict[str, float]
    payload: dict[str, float]
    limits: LimitOptions
    timing: TimingOptions
    path: PathOptions
    controller: ControllerOptions
    simulation: SimulationOptions
    tolerances: PassFail
    output: OutputOptions
    seed: int
    spec: ProblemFile | None = None

    @property
    def both_hands(self) -> bool:
        return len(self.targets) == 2

    @property
    def chain(self) -> str:
        """The moving chain's name, or ``"both"``."""
        return "both" if self.both_hands else self.targets[0].chain

    @property
    def waypoints(self) -> tuple[Waypoint, ...]:
        """The waypoints of a single-hand problem (for ``hands: both`` use ``targets``)."""
        if self.both_hands:
            raise ValueError("a hands: both problem has one waypoint list per hand; use targets")
        return self.targets[0].waypoints

    def start_q(self, chain: str | Chain) -> np.ndarray:
        """Initial configuration (n,) rad of ``chain`` (a name or a Chain)."""
        c = self.robot.chain(chain) if isinstance(chain, str) else chain
        return np.array([self.start.get(n, 0.0) for n in c.joint_names], dtype=float)

    def chain_limits(self, chain: str | Chain) -> ChainLimits:
        """Effective limits of ``chain`` after the scale factors and overrides."""
        c = self.robot.chain(chain) if isinstance(chain, str) else chain
        return self.limits.apply(c)


# ----------------------------------------------------------------------------- entry points


def load_problem(path: str | Path) -> Problem:
    """Read, validate and convert a problem file (InputError / UnreachableError on failure)."""
    doc, lines = load_yaml_file(path)
    return parse_problem(doc, lines, str(path))


def parse_problem(doc: Any, lines: LineMap | None = None, source: str = "<problem>") -> Problem:
    """Validate a parsed YAML document (``doc``, ``lines`` from :mod:`armplan.io.yamlio`)."""
    lines = lines or LineMap()
    if not isinstance(doc, dict):
        raise InputError(f"expected a mapping of problem keys (name, robot, chain, waypoints, "
                         f"...), got {_describe(doc)}", source=source, line=1)
    try:
        spec = ProblemFile.model_validate(doc)
    except ValidationError as exc:
        raise _translate(exc, lines, source) from None
    return _Builder(spec, lines, source).build()


def problem_json_schema() -> dict[str, Any]:
    """JSON Schema (draft 2020-12) of the problem file, for editor completion."""
    schema = ProblemFile.model_json_schema()
    return {"$schema": "https://json-schema.org/draft/2020-12/schema",
            "$id": "https://armplan.invalid/problem.schema.json", **schema}


# ----------------------------------------------------------------------------- error translation


def _describe(v: Any) -> str:
    """A short, one-line description of a YAML value for error messages."""
    if v is None:
        return "null"
    if isinstance(v, bool):
        return f"boolean {str(v).lower()}"
    if isinstance(v, (int, float)):
        return f"number {_num(v)}"
    if isinstance(v, str):
        return f"string {_short(v)}"
    if isinstance(v, (list, tuple)):
        return f"a list of {len(v)}"
    if isinstance(v, dict):
        return "a mapping"
    return type(v).__name__


def _short(s: str, n: int = 40) -> str:
    s = s.replace("\n", "\\n").replace("\r", "\\r")
    return repr(s if len(s) <= n else s[:n] + "...")


def _num(v: Any) -> str:
    if isinstance(v, float):
        return format(v, ".6g")
    return str(v)


def _unwrap(t: Any) -> list[Any]:
    """The alternatives of an annotation, without Annotated/Optional wrappers."""
    origin = typing.get_origin(t)
    if origin is Annotated:
        return _unwrap(typing.get_args(t)[0])
    if origin in (Union, types.UnionType):
        out = []
        for a in typing.get_args(t):
            if a is not type(None):
                out.extend(_unwrap(a))
        return out
    return [t]


def _is_model(t: Any) -> bool:
    return isinstance(t, type) and issubclass(t, BaseModel)


def _walk(loc: tuple) -> tuple[Any, FieldInfo | None]:
    """Annotation and FieldInfo reached by following ``loc`` (tags removed) from the root."""
    t: Any = ProblemFile
    info = None
    for part in loc:
        nxt = None
        for alt in _unwrap(t):
            if _is_model(alt) and isinstance(part, str) and part in alt.model_fields:
                info = alt.model_fields[part]
                nxt = info.annotation
            elif typing.get_origin(alt) is list and isinstance(part, int):
                nxt = typing.get_args(alt)[0]
            elif typing.get_origin(alt) is dict and isinstance(part, str):
                nxt = typing.get_args(alt)[1]
            if nxt is not None:
                break
        if nxt is None:
            return None, None
        t = nxt
    return t, info


def _keys_at(loc: tuple) -> list[str]:
    t, _ = _walk(loc)
    for alt in _unwrap(t) if t is not None else []:
        if _is_model(alt):
            return list(alt.model_fields)
    return []


def _unit_at(loc: tuple) -> str:
    _, info = _walk(loc)
    extra = info.json_schema_extra if info is not None else None
    if isinstance(extra, dict) and extra.get("x-unit") and " or " not in extra["x-unit"]:
        return f" {extra['x-unit']}"
    return ""


def _did_you_mean(word: str, options: list[str]) -> str:
    close = difflib.get_close_matches(word, options, n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def key_path(loc: tuple) -> str:
    """``('waypoints', 2, 'position')`` -> ``waypoints[2].position``."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out


def _message(err: dict, loc: tuple) -> str:
    t = err["type"]
    ctx = err.get("ctx") or {}
    inp = err.get("input")
    unit = _unit_at(loc)
    if t == "missing":
        return "missing required key"
    if t == "extra_forbidden":
        key = str(loc[-1]) if loc else "?"
        return f"unknown key {_short(key)}{_did_you_mean(key, _keys_at(loc[:-1]))}"
    if t == "finite_number":
        return f"expected a finite number, got {_num(inp)}"
    if t in ("float_type", "float_parsing"):
        return f"expected a number, got {_describe(inp)}"
    if t in ("int_type", "int_parsing", "int_from_float"):
        return f"expected an integer, got {_describe(inp)}"
    if t in ("bool_type", "bool_parsing"):
        return f"expected true or false, got {_describe(inp)}"
    if t in ("string_type", "string_sub_type"):
        return f"expected a string, got {_describe(inp)}"
    if t == "literal_error":
        allowed = [a.strip().strip("'") for a in str(ctx.get("expected", "")).replace(
            " or ", ",").split(",") if a.strip()]
        hint = _did_you_mean(str(inp), allowed) if isinstance(inp, str) else ""
        return (f"expected one of {', '.join(repr(a) for a in allowed)}, got "
                f"{_describe(inp)}{hint}")
    if t == "list_type":
        return f"expected a list, got {_describe(inp)}"
    if t in ("model_type", "dict_type", "model_attributes_type"):
        return f"expected a mapping, got {_describe(inp)}"
    bounds = {"greater_than": (">", "gt"), "greater_than_equal": (">=", "ge"),
              "less_than": ("<", "lt"), "less_than_equal": ("<=", "le")}
    if t in bounds:
        op, k = bounds[t]
        return f"expected a number {op} {_num(ctx.get(k))}{unit}, got {_num(inp)}{unit}"
    if t in ("too_short", "too_long"):
        return (f"expected {'at least ' if t == 'too_short' else 'at most '}"
                f"{ctx.get('min_length', ctx.get('max_length'))} items, got "
                f"{ctx.get('actual_length')}")
    if t == "string_pattern_mismatch":
        return (f"expected a name of letters, digits, '_', '-', '.' (at most 64, not starting "
                f"with a symbol), got {_describe(inp)}")
    if t == "vector":
        return str(err["msg"])
    return str(err.get("msg", "invalid value")).replace("\n", " ")


def _translate(exc: ValidationError, lines: LineMap, source: str) -> InputError:
    """The first (by line) pydantic error as an InputError naming file, line and key path."""
    found = []
    for err in exc.errors():
        loc = tuple(p for p in err["loc"] if p not in _TAGS)
        path = key_path(loc)
        line = lines.line(path) if path else None
        # a misspelt key also makes the right one "missing": report the unknown key first
        found.append((err["type"] == "missing", line or 1, path, _message(err, loc)))
    found.sort(key=lambda f: (f[0], f[1]))
    _, line, path, msg = found[0]
    more = len(found) - 1
    if more:
        msg += f" (and {more} more error{'s' if more > 1 else ''})"
    return InputError(msg, source=source, line=line, path=path or None)


# ----------------------------------------------------------------------------- geometry helpers


def _axis_angle(n: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix about the unit axis ``n`` by ``angle`` rad (Rodrigues)."""
    K = np.array([[0, -n[2], n[1]], [n[2], 0, -n[0]], [-n[1], n[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * (K @ K)


def quat_matrix(quat: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion (w, x, y, z)."""
    w, x, y, z = quat / np.linalg.norm(quat)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _rot_angle(Ra: np.ndarray, Rb: np.ndarray) -> float:
    Rd = Ra.T @ Rb
    vee = np.array([Rd[2, 1] - Rd[1, 2], Rd[0, 2] - Rd[2, 0], Rd[1, 0] - Rd[0, 1]])
    return float(math.atan2(np.linalg.norm(vee), np.trace(Rd) - 1.0))


_RAD_LANDMARKS = {"pi/6": math.pi / 6, "pi/4": math.pi / 4, "pi/3": math.pi / 3,
                  "pi/2": math.pi / 2, "2pi/3": 2 * math.pi / 3, "3pi/4": 3 * math.pi / 4,
                  "pi": math.pi, "2pi": 2 * math.pi}


def _looks_like_radians(v: float) -> str | None:
    """Name of the multiple of pi that a degree value ``v`` is suspiciously close to."""
    if v == int(v):
        return None
    for name, x in _RAD_LANDMARKS.items():
        if abs(abs(v) - x) < 0.005:
            return ("-" if v < 0 else "") + name
    return None


def _fmt_vec(v: np.ndarray) -> str:
    return "(" + ", ".join(f"{round(float(x), 3) + 0.0:.3f}" for x in v) + ")"


@dataclass(frozen=True, eq=False)
class _Reach:
    """Cheap outer bound of a chain's workspace: the arm (the chain's last segment with
    joints) reaches at most ``arm_length`` m from its root, the root moving over ``roots``
    (G, 3) as the body joints (the waist) sweep their limits; ``margin`` m bounds the grid's
    resolution error, so the bound never refuses a reachable point."""

    roots: np.ndarray
    arm_length: float
    margin: float
    root_joint: str
    moving_body: bool

    def excess(self, p: np.ndarray) -> tuple[float, float]:
        """(distance beyond reach, distance from the nearest root), m; excess <= 0 = maybe ok."""
        d = float(np.min(np.linalg.norm(self.roots - p, axis=1)))
        return d - self.margin - self.arm_length, d


def _row_length(row: Any) -> float:
    return math.hypot(row.a, row.d)


@lru_cache(maxsize=16)
def _reach(robot: Robot, chain_name: str) -> _Reach:
    """The reach bound of ``robot.chain(chain_name)`` (cached: robots are immutable)."""
    from armplan.model.kinematics import fk_frames

    chain = robot.chain(chain_name)
    segs = [robot.segment_by_name[s] for s in robot.chain_segments[chain.name]]
    with_joints = [i for i, s in enumerate(segs) if any(r.joint for r in s.rows)]
    arm_i = with_joints[-1]
    body_rows = [r for s in segs[:arm_i] for r in s.rows]
    arm_rows = [r for s in segs[arm_i:] for r in s.rows]  # with any fixed rows after it
    n_body = sum(r.joint for r in body_rows)
    if n_body > 3:  # too many body joints for a grid: the whole chain is the "arm"
        arm_rows, body_rows, n_body = list(chain.rows), [], 0
    first_arm = next(i for i, r in enumerate(arm_rows) if r.joint)
    tool = np.linalg.norm(chain.tool[:3, 3])
    arm_length = sum(_row_length(r) for r in arm_rows[first_arm + 1:]) + float(tool)
    # body rows before the arm root, with the arm's fixed rows before its first joint
    lead = body_rows + arm_rows[:first_arm + 1]
    axes = [k for k, r in enumerate(lead) if r.joint][:-1]  # the arm's first joint: no effect
    grids, margin = [], 0.0
    for j, k in enumerate(axes):
        lo, hi = chain.lower[j], chain.upper[j]
        lever = sum(_row_length(r) for r in lead[k + 1:])
        n = int(min(200, max(2, math.ceil((hi - lo) * lever / REACH_GRID_STEP_M) + 1)))
        grids.append(np.linspace(lo, hi, n))
        margin += lever * (hi - lo) / (n - 1) / 2
    Q = np.zeros((1, chain.n))
    if grids:
        mesh = np.meshgrid(*grids, indexing="ij")
        Q = np.zeros((mesh[0].size, chain.n))
        for j, g in enumerate(mesh):
            Q[:, j] = g.ravel()
    _, p = fk_frames(chain, Q)
    roots = p[:, n_body]
    return _Reach(roots=roots, arm_length=arm_length, margin=margin,
                  root_joint=chain.joint_names[n_body], moving_body=n_body > 0)


# ----------------------------------------------------------------------------- builder


class _Builder:
    """Semantic checks and conversion of a schema-valid :class:`ProblemFile` to a Problem."""

    def __init__(self, spec: ProblemFile, lines: LineMap, source: str) -> None:
        self.spec = spec
        self.lines = lines
        self.source = source

    # -- errors
    def _check_optimal(self, lists) -> None:
        """timing.method optimal frees the joint path: no segment may command a hand path,
        and a serial chain is needed (not both hands)."""
        s = self.spec
        if s.timing.method != "optimal":
            return
        if len(lists) > 1:
            raise self.fail("timing.method", "'optimal' (free joint path) plans one chain; "
                            "for hands: both use toppra, ruckig or casadi")
        for w in lists[0][1]:
            if w.segment != "joint":
                raise self.fail(f"{w.path}.segment", f"timing.method 'optimal' leaves the "
                                f"joint path free, so every segment must be 'joint', got "
                                f"'{w.segment}' (or use toppra or casadi to follow it)")

    def fail(self, path: str, message: str) -> InputError:
        return InputError(message, source=self.source, line=self.lines.line(path) or 1,
                          path=path or None)

    def unreachable(self, path: str, message: str) -> UnreachableError:
        line = self.lines.line(path) or 1
        return UnreachableError(f"{self.source}:{line} {path}: {message}")

    # -- robot
    def _robot(self) -> Robot:
        spec = self.spec.robot
        if spec == "humanoid":
            return default_robot()  # loaded once per process
        if spec in BUNDLED:
            return load_robot(spec)
        p = Path(spec)
        if not p.is_absolute() and self.source and not self.source.startswith("<"):
            p = Path(self.source).parent / p
        if not p.is_file():
            raise self.fail("robot", f"unknown robot {_short(spec)}"
                            f"{_did_you_mean(spec, list(BUNDLED))}: not a bundled robot "
                            f"({', '.join(BUNDLED)}) nor a robot file (looked for {p})")
        try:
            return load_robot(p)
        except InputError as exc:
            line = self.lines.line("robot") or 1
            if exc.source is None:
                raise type(exc)(exc.message, source=self.source, line=line,
                                path=exc.path or "robot") from None
            # the error is in the robot file: say which problem file named it
            raise type(exc)(f"{exc.message} (robot file named at {self.source}:{line} robot)",
                            source=exc.source, line=exc.line, path=exc.path) from None

    def _chains(self, robot: Robot) -> list[tuple[str, str]]:
        """[(chain name, key path of its waypoint list)]."""
        s = self.spec
        both = isinstance(s.waypoints, BothHandsWaypoints)
        if s.hands == "both":
            if s.chain is not None:
                raise self.fail("chain", "give either 'chain' or 'hands: both', not both")
            if not both:
                raise self.fail("waypoints", "with 'hands: both', expected a mapping "
                                "{right: [...], left: [...]}, got a list")
            names = [("right", "waypoints.right"), ("left", "waypoints.left")]
        else:
            if both:
                raise self.fail("waypoints", "a {right, left} mapping of waypoints needs "
                                "'hands: both'; for one hand give a list")
            names = [(s.chain or "right", "waypoints")]
        for name, _ in names:
            if name not in robot.chain_names:
                key = "chain" if s.hands is None else "hands"
                raise self.fail(key, f"unknown chain {_short(name)}"
                                f"{_did_you_mean(name, robot.chain_names)}; robot "
                                f"'{robot.name}' has: {', '.join(robot.chain_names)}")
        return names

    # -- start and limits
    def _joint(self, name: str, path: str, moving: list[str], robot: Robot) -> None:
        if name in moving:
            return
        if name in robot.joint_names:
            raise self.fail(path, f"joint {_short(name)} does not move in this problem; the "
                            f"moving joints are: {', '.join(moving)}")
        raise self.fail(path, f"unknown joint {_short(name)}{_did_you_mean(name, moving)}; "
                        f"the moving joints are: {', '.join(moving)}")

    def _start(self, robot: Robot, moving: list[str]) -> dict[str, float]:
        rows = {r.name: r for r in robot.joint_rows}
        out = {n: 0.0 for n in moving}
        for name, deg in self.spec.start.items():
            path = f"start.{name}"
            self._joint(name, path, moving, robot)
            hint = _looks_like_radians(deg)
            if hint:
                raise self.fail(path, f"{_num(deg)} looks like radians ({hint}); start angles "
                                "are in degrees")
            q = math.radians(deg)
            lim = rows[name].limits
            if not lim.lower - 1e-9 <= q <= lim.upper + 1e-9:
                raise self.fail(path, f"{_num(deg)} deg is outside the joint's limits "
                                f"[{math.degrees(lim.lower):.6g}, {math.degrees(lim.upper):.6g}]"
                                " deg")
            out[name] = q
        return out

    def _limits(self, robot: Robot, moving: list[str]) -> LimitOptions:
        L = self.spec.limits
        rows = {r.name: r for r in robot.joint_rows}
        joints = {}
        checks = {"velocity": (MAX_VELOCITY_RAD_S, "deg/s; expected rad/s"),
                  "acceleration": (MAX_ACCELERATION_RAD_S2, "deg/s^2; expected rad/s^2"),
                  "jerk": (MAX_JERK_RAD_S3, "deg/s^3; expected rad/s^3")}
        units = {"velocity": "rad/s", "acceleration": "rad/s^2", "jerk": "rad/s^3",
                 "effort": "N m", "lower": "rad", "upper": "rad"}
        for name, ov in L.joints.items():
            base = f"limits.joints.{name}"
            self._joint(name, base, moving, robot)
            lim = rows[name].limits
            for key in ("lower", "upper"):
                v = getattr(ov, key)
                if v is not None and abs(v) > MAX_ANGLE_RAD:
                    raise self.fail(f"{base}.{key}", f"{_num(v)} looks like degrees; "
                                    "expected rad")
            for key, (big, what) in checks.items():
                v = getattr(ov, key)
                if v is not None and v > big:
                    raise self.fail(f"{base}.{key}", f"{_num(v)} looks like {what}")
            for key in ("velocity", "acceleration", "jerk", "effort"):
                v = getattr(ov, key)
                if v is not None and v > getattr(lim, key) * (1 + 1e-12):
                    raise self.fail(f"{base}.{key}", f"{_num(v)} {units[key]} exceeds the "
                                    f"robot's limit {getattr(lim, key):.6g} {units[key]}; an "
                                    "override may only tighten a limit")
            lo = ov.lower if ov.lower is not None else lim.lower
            hi = ov.upper if ov.upper is not None else lim.upper
            if ov.lower is not None and ov.lower < lim.lower - 1e-12:
                raise self.fail(f"{base}.lower", f"{_num(ov.lower)} rad is below the robot's "
                                f"limit {lim.lower:.6g} rad; an override may only tighten a "
                                "limit")
            if ov.upper is not None and ov.upper > lim.upper + 1e-12:
                raise self.fail(f"{base}.upper", f"{_num(ov.upper)} rad is above the robot's "
                                f"limit {lim.upper:.6g} rad; an override may only tighten a "
                                "limit")
            if not lo < hi:
                key = "lower" if ov.lower is not None else "upper"
                raise self.fail(f"{base}.{key}", f"lower limit {lo:.6g} rad must be below "
                                f"upper limit {hi:.6g} rad")
            joints[name] = JointLimitOverride(**ov.model_dump())
        return LimitOptions(L.velocity_scale, L.acceleration_scale, L.jerk_scale,
                            L.torque_scale, joints)

    # -- waypoints
    def _tolerance(self, t: ToleranceSpec, path: str) -> Tolerance:
        if t.position > MAX_TOLERANCE_M:
            raise self.fail(f"{path}.position", f"{_num(t.position)} m looks like millimetres; "
                            "expected m")
        return Tolerance(t.position, math.radians(t.orientation_deg))

    def _rotation(self, o: OrientationSpec, path: str, chain: Chain) -> np.ndarray:
        if (o.quat is None) == (o.rpy_deg is None):
            raise self.fail(path, "expected exactly one of 'quat' [w, x, y, z] or 'rpy_deg' "
                            "[roll, pitch, yaw]")
        if chain.n < 6:
            raise self.fail(path, f"chain '{chain.name}' has {chain.n} joints: a hand "
                            "orientation is reachable only on a 5-D subset of poses; use a "
                            "7-joint chain ('right' or 'left') or drop the orientation")
        if o.quat is not None:
            q = np.array(o.quat, dtype=float)
            norm = float(np.linalg.norm(q))
            if abs(norm - 1.0) > QUAT_NORM_TOL:
                raise self.fail(f"{path}.quat", f"expected a unit quaternion [w, x, y, z], got "
                                f"norm {norm:.4g}")
            return quat_matrix(q)
        for i, v in enumerate(o.rpy_deg):
            hint = _looks_like_radians(v)
            if hint:
                raise self.fail(f"{path}.rpy_deg[{i}]", f"{_num(v)} looks like radians "
                                f"({hint}); rpy_deg is in degrees")
        return rpy_matrix(*np.radians(o.rpy_deg))

    def _arc(self, w: WaypointSpec, path: str, prev: np.ndarray) -> tuple[Arc, np.ndarray]:
        has_c = [w.center is not None, w.normal is not None, w.angle_deg is not None]
        if w.via is not None and any(has_c):
            raise self.fail(path, "an arc takes either 'via' or 'center' + 'normal' + "
                            "'angle_deg', not both")
        if w.via is not None:
            if w.position is None:
                raise self.fail(f"{path}.position", "missing required key (an arc through "
                                "'via' needs its end position)")
            p1, pv = np.array(w.position), np.array(w.via)
            n = np.cross(pv - prev, p1 - prev)
            if np.linalg.norm(n) < 1e-9 * max(1.0, np.linalg.norm(p1 - prev) ** 2) or \
                    min(np.linalg.norm(pv - prev), np.linalg.norm(pv - p1)) < SAME_POINT_M:
                raise self.fail(f"{path}.via", "the via point is in line with (or on) the arc's "
                                "ends, so no arc passes through them; use segment: line")
            a, b = pv - prev, p1 - prev
            # circumcenter of (prev, pv, p1)
            axb = np.cross(a, b)
            c = prev + (np.dot(a, a) * np.cross(b, axb) + np.dot(b, b) * np.cross(axb, a)) / (
                2 * np.dot(axb, axb))
            nrm = axb / np.linalg.norm(axb)
            angle = _signed_angle(prev - c, p1 - c, nrm)
            return Arc(prev.copy(), c, nrm, angle, float(np.linalg.norm(prev - c)), pv), p1
        if not all(has_c):
            missing = [k for k, h in zip(("center", "normal", "angle_deg"), has_c) if not h]
            raise self.fail(path, "an arc needs 'via', or 'center' + 'normal' + 'angle_deg' "
                            f"(missing {', '.join(repr(m) for m in missing)})")
        c, n = np.array(w.center), np.array(w.normal)
        if np.linalg.norm(n) < 1e-9:
            raise self.fail(f"{path}.normal", "expected a non-zero direction")
        n = n / np.linalg.norm(n)
        if w.angle_deg == 0 or abs(w.angle_deg) > 360:
            raise self.fail(f"{path}.angle_deg", f"expected a non-zero angle within [-360, 360] "
                            f"deg, got {_num(w.angle_deg)}")
        hint = _looks_like_radians(w.angle_deg)
        if hint:
            raise self.fail(f"{path}.angle_deg", f"{_num(w.angle_deg)} looks like radians "
                            f"({hint}); angle_deg is in degrees")
        r_vec = (prev - c) - np.dot(prev - c, n) * n
        radius = float(np.linalg.norm(r_vec))
        if radius < SAME_POINT_M:
            raise self.fail(f"{path}.center", "the previous waypoint lies on the arc's axis "
                            "(radius 0)")
        arc = Arc(prev.copy(), c, n, math.radians(w.angle_deg), radius)
        end = arc.point(1.0)
        if w.position is not None:
            off = float(np.linalg.norm(np.array(w.position) - end))
            if off > ARC_END_TOL_M:
                raise self.fail(f"{path}.position", f"the arc ends at {_fmt_vec(end)}, "
                                f"{off:.4g} m from this position; give the arc's end point or "
                                "leave position out")
        return arc, end

    def _waypoints(self, specs: list[WaypointSpec], base: str, chain: Chain,
                   start_pose: np.ndarray, default_tol: Tolerance) -> list[Waypoint]:
        if not specs:
            raise self.fail(base, "expected at least one waypoint (the motion starts at "
                            "'start' and visits every waypoint)")
        out: list[Waypoint] = []
        prev_p, prev_R = start_pose[:3, 3].copy(), start_pose[:3, :3].copy()
        for i, w in enumerate(specs):
            path = f"{base}[{i}]"
            for key in ("center", "normal", "angle_deg", "via"):
                if getattr(w, key) is not None and w.segment != "arc":
                    raise self.fail(f"{path}.{key}", f"'{key}' belongs to an arc; add "
                                    "'segment: arc' or remove it")
            arc = None
            if w.segment == "arc":
                arc, pos = self._arc(w, path, prev_p)
            else:
                if w.position is None:
                    raise self.fail(f"{path}.position", "missing required key")
                pos = np.array(w.position, dtype=float)
            for k, x in enumerate(pos):
                if abs(x) > MAX_POSITION_M:
                    raise self.fail(f"{path}.position[{k}]", f"{_num(float(x))} m looks like "
                                    "millimetres; expected m")
            R = self._rotation(w.orientation, f"{path}.orientation", chain) \
                if w.orientation is not None else None
            tol = self._tolerance(w.tolerance, f"{path}.tolerance") \
                if w.tolerance is not None else default_tol
            out.append(Waypoint(index=i, position=pos, rotation=R, segment=w.segment,
                                tolerance=tol, arc=arc, source=self.source,
                                line=self.lines.line(path), path=path, blend=w.blend))
            prev_p = pos
            prev_R = R if R is not None else prev_R
        return out

    def _still(self, wps: list[Waypoint], i: int, start_pose: np.ndarray) -> bool:
        """True when waypoint i repeats the previous target (or the start pose for i = 0)."""
        w = wps[i]
        if w.arc is not None:
            return False
        if i == 0:
            p0, R0 = start_pose[:3, 3], start_pose[:3, :3]
            if np.linalg.norm(w.position - p0) > SAME_POINT_M:
                return False
        else:
            if np.linalg.norm(w.position - wps[i - 1].position) > SAME_POINT_M:
                return False
            R0 = wps[i - 1].rotation
            if w.rotation is not None and R0 is None:
                return False  # the orientation at a position-only waypoint is free (IK's)
        return w.rotation is None or _rot_angle(R0, w.rotation) <= SAME_ANGLE_RAD

    def _check_duplicates(self, lists: list[tuple[str, list[Waypoint], np.ndarray]]) -> None:
        n = len(lists[0][1])
        for i in range(n):
            if all(self._still(wps, i, sp) for _, wps, sp in lists):
                path = lists[0][1][i].path
                if i == 0:
                    what = "is where the hand is at the start" if len(lists) == 1 else \
                        "leaves both hands where they start"
                    raise self.fail(path, f"{what}: nothing to move to; remove it or change "
                                    "'start'")
                what = "duplicates the previous waypoint" if len(lists) == 1 else \
                    f"leaves both hands where waypoint {i - 1} put them"
                raise self.fail(path, f"{what} (same position and orientation); remove it")

    def _check_reach(self, robot: Robot, chain: Chain, wps: list[Waypoint]) -> None:
        reach = _reach(robot, chain.name)
        for w in wps:
            pts = [w.position] if w.arc is None else list(w.arc.point(np.linspace(0, 1, 73)))
            worst = max((reach.excess(p) + (p,) for p in pts), key=lambda e: e[0])
            if worst[0] > w.tolerance.position:  # the hand need only pass within tolerance
                out, dist, p = worst
                what = "an arc point" if w.arc is not None else "the waypoint"
                where = ("wherever the waist puts it" if reach.moving_body else
                         f"at {_fmt_vec(reach.roots[0])} m")
                raise self.unreachable(
                    f"{w.path}.position", f"{what} {_fmt_vec(p)} m is out of reach of chain "
                    f"'{chain.name}' by {out:.3f} m: it is at least {dist:.3f} m from the arm's "
                    f"root (joint {reach.root_joint}) {where}, and the arm reaches "
                    f"{reach.arm_length:.3f} m")

    # -- the rest
    def _controller(self) -> ControllerOptions:
        c = self.spec.controller
        gains = c.kp is not None or c.kv is not None
        modal = c.natural_frequency is not None or c.damping_ratio is not None
        if gains and modal:
            key = "natural_frequency" if c.natural_frequency is not None else "damping_ratio"
            raise self.fail(f"controller.{key}", "give either 'kp' + 'kv' or "
                            "'natural_frequency' + 'damping_ratio', not both")
        if modal and c.kind != "computed_torque":
            key = "natural_frequency" if c.natural_frequency is not None else "damping_ratio"
            raise self.fail(f"controller.{key}", "natural_frequency and damping_ratio set the "
                            "gains of computed_torque only; give 'kp' and 'kv' for pd_gravity")
        if gains and (c.kp is None or c.kv is None):
            key = "kv" if c.kv is None else "kp"
            raise self.fail(f"controller.{'kp' if c.kp is not None else 'kv'}",
                            f"'kp' and 'kv' go together: missing '{key}'")
        if gains:
            return ControllerOptions(c.kind, c.kp, c.kv, c.integral, None, None)
        if c.kind == "pd_gravity":
            return ControllerOptions(c.kind, 100.0, 10.0, c.integral, None, None)
        wn = c.natural_frequency if c.natural_frequency is not None else 20.0
        zeta = c.damping_ratio if c.damping_ratio is not None else 1.0
        return ControllerOptions(c.kind, wn * wn, 2 * zeta * wn, c.integral, wn, zeta)

    def _simulation(self, robot: Robot, hands: list[str]) -> SimulationOptions:
        s = self.spec.simulation
        m = s.mismatch
        links = [row.name for seg in robot.segments for row in seg.rows] + [
            seg.tool_name for seg in robot.segments if seg.tool is not None and seg.tool_name]
        for name in m.mass_scale:
            if name not in links:
                raise self.fail(f"simulation.mismatch.mass_scale.{name}", f"unknown link "
                                f"{_short(name)}{_did_you_mean(name, links)}")
        if m.sensor_noise_rad > MAX_SMALL_ANGLE_RAD:
            raise self.fail("simulation.mismatch.sensor_noise_rad", f"{_num(m.sensor_noise_rad)}"
                            " looks like degrees; expected rad")
        mm = Mismatch({h: m.payload_kg for h in hands} if m.payload_kg else {},
                      dict(m.mass_scale), m.extra_friction, m.sensor_noise_rad, m.delay_steps)
        return SimulationOptions(s.enabled, s.dt, s.duration_pad, mm)

    def _pass_fail(self) -> PassFail:
        t = self.spec.tolerances
        if t.rms_joint_error_rad > MAX_SMALL_ANGLE_RAD:
            raise self.fail("tolerances.rms_joint_error_rad", f"{_num(t.rms_joint_error_rad)} "
                            "looks like degrees; expected rad")
        if t.max_hand_error_mm < 0.05:
            raise self.fail("tolerances.max_hand_error_mm", f"{_num(t.max_hand_error_mm)} mm "
                            "looks like metres; expected mm")
        return PassFail(t.rms_joint_error_rad, t.max_hand_error_mm / 1000.0, t.max_limit_ratio)

    def build(self) -> Problem:
        from armplan.model.kinematics import fk

        s = self.spec
        robot = self._robot()
        chains = self._chains(robot)
        moving_set = {n for c, _ in chains for n in robot.chain(c).joint_names}
        moving = [n for n in robot.joint_names if n in moving_set]
        start = self._start(robot, moving)
        limits = self._limits(robot, moving)
        path_opts = PathOptions(self._tolerance(s.path.tolerance, "path.tolerance"),
                                s.path.singularity, math.radians(s.path.max_joint_step_deg),
                                s.path.blend)
        if isinstance(s.waypoints, BothHandsWaypoints):
            specs = [s.waypoints.right, s.waypoints.left]
            if len(specs[0]) != len(specs[1]):
                n = len(specs[0])
                raise self.fail("waypoints.left", f"expected {n} waypoint{'s' if n != 1 else ''}"
                                f" like waypoints.right (the hands move in lockstep), got "
                                f"{len(specs[1])}")
            for i, (wr, wl) in enumerate(zip(*specs)):
                if wr.segment != wl.segment:
                    raise self.fail(f"waypoints.left[{i}].segment", f"expected '{wr.segment}' "
                                    f"like waypoints.right[{i}] (the hands share one path "
                                    f"parameter), got '{wl.segment}'")
        else:
            specs = [s.waypoints]
        lists = []
        for (cname, base), sp in zip(chains, specs):
            chain = robot.chain(cname)
            start_pose = fk(chain, np.array([start[n] for n in chain.joint_names]))
            wps = self._waypoints(sp, base, chain, start_pose, path_opts.tolerance)
            lists.append((cname, wps, start_pose))
        self._check_duplicates([(c, w, p) for c, w, p in lists])
        self._check_optimal(lists)
        for cname, wps, _ in lists:
            self._check_reach(robot, robot.chain(cname), wps)
        hands = [robot.chain(c).tool_name for c, _ in chains]
        o = s.output
        name = s.name or _safe_name(Path(self.source).stem if not self.source.startswith("<")
                                    else "problem")
        return Problem(
            name=name, source=self.source, robot_spec=s.robot, robot=robot,
            targets=tuple(HandTargets(c, tuple(w)) for c, w, _ in lists),
            joint_names=tuple(moving), start=start,
            payload={h: s.payload_kg for h in hands} if s.payload_kg else {},
            limits=limits,
            timing=TimingOptions(s.timing.method, s.timing.grid_points,
                                 s.timing.start_velocity, s.timing.end_velocity,
                                 s.timing.objective, s.timing.intervals),
            path=path_opts, controller=self._controller(),
            simulation=self._simulation(robot, hands), tolerances=self._pass_fail(),
            output=OutputOptions(o.sample_period, o.plots, o.frames), seed=s.seed, spec=s)


def _safe_name(stem: str) -> str:
    """A file stem made safe as a folder name (the ``name`` pattern): other characters -> _."""
    out = re.sub(r"[^A-Za-z0-9_.-]", "_", stem)[:64]
    return out if out and out[0].isalnum() else f"p{out}"[:64]


def _signed_angle(a: np.ndarray, b: np.ndarray, n: np.ndarray) -> float:
    """Angle in [0, 2 pi) turning ``a`` into ``b`` right-handed about unit ``n``."""
    ang = math.atan2(float(np.dot(np.cross(a, b), n)), float(np.dot(a, b)))
    return ang if ang > 0 else ang + 2 * math.pi


# ----------------------------------------------------------------------------- reference table


def _type_name(t: Any) -> str:
    alts = _unwrap(t)
    names = []
    for a in alts:
        origin = typing.get_origin(a)
        if a is float:
            names.append("number")
        elif a is int:
            names.append("integer")
        elif a is bool:
            names.append("boolean")
        elif a is str:
            names.append("string")
        elif origin is Literal:
            names.append(" \\| ".join(f"`{x}`" for x in typing.get_args(a)))
        elif origin is list:
            inner = typing.get_args(a)[0]
            n = _vec_len(t)
            names.append(f"[{n} numbers]" if n and _unwrap(inner) == [float] else
                         f"list of {_type_name(inner)}")
        elif origin is dict:
            names.append(f"mapping name -> {_type_name(typing.get_args(a)[1])}")
        elif _is_model(a):
            names.append("mapping")
    return " or ".join(dict.fromkeys(names))


def _vec_len(t: Any) -> int | None:
    for alt in [t] + list(typing.get_args(t)):
        if typing.get_origin(alt) is Annotated:
            for meta in typing.get_args(alt)[1:]:
                n = getattr(meta, "metadata", None)
                for m in n or []:
                    if getattr(m, "min_length", None):
                        return m.min_length
            if typing.get_args(alt)[0] is not alt:
                n = _vec_len(typing.get_args(alt)[0])
                if n:
                    return n
    return None


def _default_text(info: FieldInfo) -> str:
    if info.is_required():
        return "required"
    d = info.default
    if d is None:
        return "-"
    if isinstance(d, BaseModel):
        return ""
    if isinstance(d, bool):
        return f"`{str(d).lower()}`"
    if isinstance(d, dict):
        return "`{}`"
    return f"`{d}`"


def _rows(model: type[BaseModel], prefix: str, out: list[tuple[str, ...]]) -> None:
    for name, info in model.model_fields.items():
        key = f"{prefix}{name}"
        extra = info.json_schema_extra if isinstance(info.json_schema_extra, dict) else {}
        unit = str(extra.get("x-unit") or "")
        desc = (info.description or "").split(" Unit: ")[0]
        if model is ProblemFile and name == "waypoints":
            out.append((f"`{key}`", "list of waypoints, or mapping {right, left}", unit,
                        _default_text(info), desc))
            _rows(WaypointSpec, f"{key}[].", out)
            for hand in ("right", "left"):
                out.append((f"`{key}.{hand}`", "list of waypoints (as `waypoints[]`)", "",
                            "required", BothHandsWaypoints.model_fields[hand].description or ""))
            continue
        out.append((f"`{key}`", _type_name(info.annotation), unit, _default_text(info), desc))
        for alt in _unwrap(info.annotation):
            if _is_model(alt):
                _rows(alt, f"{key}.", out)
            elif typing.get_origin(alt) is list:
                for inner in _unwrap(typing.get_args(alt)[0]):
                    if _is_model(inner):
                        _rows(inner, f"{key}[].", out)
            elif typing.get_origin(alt) is dict:
                for inner in _unwrap(typing.get_args(alt)[1]):
                    if _is_model(inner):
                        _rows(inner, f"{key}.<name>.", out)


def reference_markdown() -> str:
    """The problem-file reference: a Markdown table of key, type, unit, default, description."""
    rows: list[tuple[str, ...]] = []
    _rows(ProblemFile, "", rows)
    seen, uniq = set(), []
    for r in rows:
        if r[0] not in seen:
            seen.add(r[0])
            uniq.append(r)
    head = ("Key", "Type", "Unit", "Default", "Description")
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for r in uniq:
        lines.append("| " + " | ".join(c.replace("|", "\\|") if i != 1 else c
                                        for i, c in enumerate(r)) + " |")
    return "\n".join(lines) + "\n"
