"""The YAML problem file's schema (pydantic, the edge): :class:`ProblemFile` and its parts.

Two layers (this module is the first; the second is :mod:`armplan.problem.types`, built by
:mod:`armplan.problem.build`, errors worded by :mod:`armplan.problem.messages`):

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

import math
import types
import typing
from typing import Annotated, Any, Literal, Union

from pydantic import (AfterValidator, BaseModel, BeforeValidator, ConfigDict, Discriminator,
                      Field, Tag)
from pydantic_core import PydanticCustomError, PydanticUndefined

from armplan.sim.bounds import (DELAY_MAX_STEPS, DT_MAX, DT_MIN, FRICTION_SCALE_MAX, PAYLOAD_MAX,
                                SETTLE_MAX)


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


NAME_PATTERN = r"^[^\W_][\w.-]{0,63}$"
"""A problem name, also a folder name: a letter or digit of any script first, then up to 63
letters, digits, marks, ``_``, ``-``, ``.`` (``\\w`` is Unicode-aware): no path separator, no
``..`` component, nothing a shell or a file system treats specially."""
NAME_CHARS = r"^[^\W_][\w.-]*$"
NAME_MAX_CHARS = 64
""":data:`NAME_PATTERN` as the model checks it: these characters, at most NAME_MAX_CHARS of
them (the same names; the JSON Schema shows NAME_PATTERN). Rust's regex, pydantic's, builds
the bounded repetition ``{0,63}`` of the Unicode class ``\\w`` as 63 copies of it: ~30 ms of
CPU in every process that validates a problem, the unbounded one 0.7 ms."""


def _publish_name_pattern(schema: dict[str, Any]) -> None:
    """The name's JSON Schema: :data:`NAME_PATTERN` in place of NAME_CHARS + maxLength."""
    for alt in schema.get("anyOf", [schema]):
        if alt.get("pattern") == NAME_CHARS:
            alt["pattern"] = NAME_PATTERN
            alt.pop("maxLength", None)


NAME_MAX_BYTES = 255
"""Longest file name (bytes, UTF-8) on the common file systems (ext4, APFS, NTFS)."""


def _name_bytes(v: str | None) -> str | None:
    if v is not None and len(v.encode("utf-8")) > NAME_MAX_BYTES:
        raise PydanticCustomError("name_bytes", "expected a name of at most {m} bytes in UTF-8 "
                                  "(it names a folder), got {got}",
                                  {"m": NAME_MAX_BYTES, "got": len(v.encode("utf-8"))})
    return v


def _vec(n: int) -> Any:
    def check(v: Any) -> Any:
        if not isinstance(v, (list, tuple)):
            raise PydanticCustomError("vector", "expected {n} numbers, got {got}",
                                      {"n": n, "got": describe(v)})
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

    # defer_build: a model's validator is built on its first use, ProblemFile's with every
    # part it holds in one go (the parts' own validators are not needed to check a file); the
    # defaults below are made with model_construct(), which needs no validator
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, frozen=True,
                              defer_build=True)


class ToleranceSpec(_Strict):
    """How close the hand must pass a waypoint or follow the path."""

    position: float = _fld(0.001, "Allowed distance of the hand from the target.", "m", gt=0.0)
    orientation_deg: float = _fld(0.5, "Allowed rotation angle between the hand's and the "
                                  "target's orientation; for an axis target (`fingers`, `palm`, "
                                  "`thumb`) or with `roll_deg`, the angle between that axis and "
                                  "its target direction.", "deg", gt=0.0, le=180.0)
    roll_deg: float | None = _fld(None, "Allowed rotation about the fingers axis (the forearm) "
                                  "for a full orientation (`quat`, `rpy_deg`): `orientation_deg` "
                                  "then bounds the fingers' direction only, and the two are "
                                  "reported apart. Omitted: `orientation_deg` bounds the whole "
                                  "rotation. Not with an axis target (the rotation about its "
                                  "axis is free).", "deg", gt=0.0, le=180.0)


AXIS_TARGET_KEYS = ("fingers", "palm", "thumb")
"""Orientation keys that point one axis of the hand frame (armplan.ik.axis.AXIS_NAMES)."""


class OrientationSpec(_Strict):
    """Hand orientation in the robot base frame: give exactly one of ``quat``, ``rpy_deg``
    (full orientation) or ``fingers``, ``palm``, ``thumb`` (an axis target)."""

    quat: Vec4 | None = _fld(None, "Unit quaternion [w, x, y, z] of the hand frame.",
                             examples=[[1.0, 0.0, 0.0, 0.0]])
    rpy_deg: Vec3 | None = _fld(None, "Roll, pitch, yaw [r, p, y] with R = Rz(y) Ry(p) Rx(r) "
                                "(URDF convention). 'Fingers forward, palm down' is [90, 0, 90] "
                                "for the right hand, [-90, 0, -90] for the left.", "deg")
    fingers: Vec3 | None = _fld(None, "Axis target: the fingers (hand z, wrist to fingertips) "
                                "along this direction [dx, dy, dz] (normalized), the rotation "
                                "about them free. The 7-joint chains meet it; a 5-joint arm only "
                                "where the elbow, at the forearm's length behind the hand, is "
                                "the upper arm's length from the shoulder.",
                                examples=[[1.0, 0.0, 0.0]])
    palm: Vec3 | None = _fld(None, "Axis target: the palm normal (out of the palm: hand -y for "
                             "the right hand, +y for the left; toward the body at home) along "
                             "this direction (normalized), the rotation about it free. Every "
                             "arm chain meets it where the forearm can lie across it.",
                             examples=[[0.0, 0.0, -1.0]])
    thumb: Vec3 | None = _fld(None, "Axis target: the thumb side (hand x, forward at home) along "
                              "this direction (normalized), the rotation about it free; as "
                              "`palm`.", examples=[[0.0, 0.0, 1.0]])


class WaypointSpec(_Strict):
    """One target of the hand and how to get there from the previous one."""

    position: Vec3 | None = _fld(None, "Hand (tool frame) position [x, y, z] in the robot base "
                                 "frame (x forward, y left, z up). Required except for a "
                                 "`center` arc, where it defaults to the arc's end.", "m",
                                 examples=[[0.35, -0.25, 1.0]])
    orientation: OrientationSpec | None = _fld(
        None, "Hand orientation target, of the hand frame (at home: x forward on the thumb "
        "side, y to the robot's right, z down to the fingertips; `armplan robot hand`); "
        "omitted = position only. `quat`/`rpy_deg` need a 7-joint chain (`right`, `left`); "
        "an axis target (`fingers`, `palm`, `thumb`) leaves the rotation about that axis free.")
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


WAYPOINT_TAGS = {"__hands__", "__list__"}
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
        "casadi", "`casadi` (the default) jerk-limited optimization on the fixed path: the "
        "hand keeps the commanded lines and arcs and every declared limit holds (velocity, "
        "acceleration, jerk, torque; summary.json's `timing.enforces` lists them); `toppra` "
        "time-optimal with velocity, acceleration and torque limits (no jerk limit); "
        "`ruckig` jerk-limited joint-space moves between the segment ends (leaves the path "
        "between them); `optimal` trajectory optimization with the joint path free (CasADi, "
        "rest to rest between consecutive waypoints; every segment must be `joint`; "
        "warm-started from the path stage's collision-free moves and keeping the margin with "
        "smooth clearance constraints, see [Collision model and "
        "clearance](#collision-model-and-clearance)).")
    grid_points: int = _fld(100, "Grid intervals of the path parameterization; toppra uses at "
                            "least 2 per interval of the path's spline for its first solve "
                            "and twice as many, placed adaptively and each split to make "
                            "about 1000 in all, for the result.",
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

    tolerance: ToleranceSpec = _fld(ToleranceSpec.model_construct(), "Allowed deviation of "
                                    "the hand from the Cartesian path (and default waypoint "
                                    "tolerance).")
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
    joint_move_budget_s: float = _fld(5.0, "Time budget of each collision-free joint move "
                                      "(a `segment: joint` whose straight move would not keep "
                                      "`collision.margin`): planning, the proofs that every "
                                      "point keeps the margin, shortcuts and smoothing. When it "
                                      "runs out the plan fails (exit 1) naming the waypoint.",
                                      "s", gt=0.0, le=600.0)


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
                             "planner.", "kg", ge=0.0, le=PAYLOAD_MAX)
    mass_scale: dict[str, Positive] = _fld({}, "Link (row or tool name) -> factor on its mass "
                                           "and inertia.", examples=[{"right_elbow_a": 1.2}])
    extra_friction: float = _fld(0.0, "Fractional increase of every joint's viscous and "
                                 "Coulomb friction (0.2 = 20 % more).", ge=0.0,
                                 le=FRICTION_SCALE_MAX - 1.0)
    sensor_noise_rad: float = _fld(0.0, "Standard deviation of the joint angle measurement "
                                   "noise.", "rad", ge=0.0)
    delay_steps: int = _fld(0, "Measurement delay in simulation steps.", ge=0,
                            le=DELAY_MAX_STEPS)


class SimulationSpec(_Strict):
    """Closed-loop simulation of the planned trajectory."""

    enabled: bool = _fld(True, "Simulate the controller tracking the trajectory.")
    dt: float = _fld(0.001, "Integration step.", "s", ge=DT_MIN, le=DT_MAX)
    duration_pad: float = _fld(0.5, "Time simulated after the trajectory ends (settling).", "s",
                               ge=0.0, le=SETTLE_MAX)
    mismatch: MismatchSpec = _fld(MismatchSpec.model_construct(), "Plant/model mismatch.")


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
    viewer: bool = _fld(True, "Write viewer.html, the motion in 3-D in one offline page.")
    frames: int = _fld(8, "Number of stick-figure frames over the motion (at most 24; "
                       "fewer than 2 draw 2).", ge=0, le=24)


ShapeType = Literal["box", "sphere", "capsule", "cylinder", "halfspace"]
Length = Annotated[float, Field(gt=0.0, le=MAX_POSITION_M)]


class ShapeSpec(_Strict):
    """A collision shape: a `box` (`size`), `sphere` (`radius`), `capsule` or `cylinder`
    (`radius` and `length` along the pose's z axis, or the axis end points `from` and `to`),
    or a `halfspace` (the solid behind a plane: `normal` pointing out of it, `xyz` a point
    on it; a table top or a wall). Placed by `xyz` and `rpy_deg`."""

    model_config = ConfigDict(populate_by_name=False)

    type: ShapeType = _fld(..., "Kind of shape.")
    size: Annotated[list[Length], _vec(3), Field(min_length=3, max_length=3)] | None = _fld(
        None, "Box: full edge lengths [x, y, z] along the pose's axes.", "m")
    radius: Length | None = _fld(None, "Sphere, capsule, cylinder: radius.", "m")
    length: Annotated[float, Field(ge=0.0, le=MAX_POSITION_M)] | None = _fld(
        None, "Capsule (straight part between the caps' centres), cylinder: length along "
        "the pose's z axis.", "m")
    from_: Vec3 | None = _fld(None, "Capsule, cylinder: one end of the axis (instead of "
                              "`length` and a pose).", "m", alias="from")
    to: Vec3 | None = _fld(None, "Capsule, cylinder: the other end of the axis.", "m")
    normal: Vec3 | None = _fld(None, "Half-space: outward normal of its surface (default "
                               "[0, 0, 1]: the solid is below `xyz`).")
    xyz: Vec3 | None = _fld(None, "Position of the shape's centre (half-space: a point on its "
                            "surface). Default [0, 0, 0].", "m")
    rpy_deg: Vec3 | None = _fld(None, "Orientation, roll, pitch, yaw with R = Rz(y) Ry(p) "
                                "Rx(r). Default [0, 0, 0].", "deg")


class ObstacleSpec(ShapeSpec):
    """An obstacle, fixed in the robot base frame (x forward, y left, z up, on the floor)."""

    name: str = _fld(..., "Name (used in messages), unique.",
                     pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
    margin: Annotated[float, Field(ge=0.0, le=1.0)] | None = _fld(
        None, "Clearance the robot must keep from this obstacle; default `collision.margin`.",
        "m")


class HeldObjectSpec(ShapeSpec):
    """The shape of an object held in each planned hand, posed in the hand (tool) frame
    (origin at the fingertips, z along the fingers); its mass is `payload_kg`."""

    name: str = _fld("held_object", "Name (used in messages).",
                     pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")


class CollisionSpec(_Strict):
    """Clearance checking of the planned motion."""

    margin: float = _fld(0.01, "Clearance every checked pair of shapes must keep at every "
                         "1 kHz sample (the robot's own parts, obstacles, the held object).",
                         "m", ge=0.0, le=0.5)


class ProblemFile(_Strict):
    """An armplan problem: which hand(s) go where, under which limits, checked how."""

    model_config = ConfigDict(title="armplan problem file")

    name: Annotated[str | None, AfterValidator(_name_bytes)] = Field(
        None, description="Problem name, also the output folder `results/<name>/`; default the "
        "file name without extension. Letters of any script, digits, `_`, `-`, `.`.",
        pattern=NAME_CHARS, max_length=NAME_MAX_CHARS, json_schema_extra=_publish_name_pattern)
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
    obstacles: list[ObstacleSpec] = _fld([], "Named obstacles in the robot base frame, "
                                         "checked against the moving robot and the held object.")
    held_object: HeldObjectSpec | None = _fld(None, "Shape of the object each planned hand "
                                              "holds, checked against the body and obstacles.")
    collision: CollisionSpec = _fld(CollisionSpec.model_construct(), "Clearance checking.")
    limits: LimitsSpec = _fld(LimitsSpec.model_construct(), "Scale factors and overrides on "
                              "the robot's limits.")
    timing: TimingSpec = _fld(TimingSpec.model_construct(), "Time parameterization.")
    path: PathSpec = _fld(PathSpec.model_construct(), "Path building.")
    controller: ControllerSpec = _fld(ControllerSpec.model_construct(), "Tracking controller.")
    simulation: SimulationSpec = _fld(SimulationSpec.model_construct(), "Simulation.")
    tolerances: PassFailSpec = _fld(PassFailSpec.model_construct(), "Pass/fail tolerances.")
    output: OutputSpec = _fld(OutputSpec.model_construct(), "Outputs.")
    seed: int = _fld(0, "Seed of every random choice (noise, IK restarts).", ge=0,
                     le=2**63 - 1)


def problem_json_schema() -> dict[str, Any]:
    """JSON Schema (draft 2020-12) of the problem file, for editor completion."""
    schema = ProblemFile.model_json_schema()
    return {"$schema": "https://json-schema.org/draft/2020-12/schema",
            "$id": "https://armplan.invalid/problem.schema.json", **schema}


# ----------------------------------------------------------------------------- error translation


def describe(v: Any) -> str:
    """A short, one-line description of a YAML value for error messages."""
    if v is None:
        return "null"
    if isinstance(v, bool):
        return f"boolean {str(v).lower()}"
    if isinstance(v, (int, float)):
        return f"number {num_text(v)}"
    if isinstance(v, str):
        return f"string {short_repr(v)}"
    if isinstance(v, (list, tuple)):
        return f"a list of {len(v)}"
    if isinstance(v, dict):
        return "a mapping"
    return type(v).__name__


def short_repr(s: str, n: int = 40) -> str:
    s = s.replace("\n", "\\n").replace("\r", "\\r")
    return repr(s if len(s) <= n else s[:n] + "...")


def num_text(v: Any) -> str:
    if isinstance(v, float):
        return format(v, ".6g")
    return str(v)


def unwrap_annotation(t: Any) -> list[Any]:
    """The alternatives of an annotation, without Annotated/Optional wrappers."""
    origin = typing.get_origin(t)
    if origin is Annotated:
        return unwrap_annotation(typing.get_args(t)[0])
    if origin in (Union, types.UnionType):
        out = []
        for a in typing.get_args(t):
            if a is not type(None):
                out.extend(unwrap_annotation(a))
        return out
    return [t]


def is_model(t: Any) -> bool:
    return isinstance(t, type) and issubclass(t, BaseModel)
