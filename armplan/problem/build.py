"""From the validated file to the typed problem: :func:`load_problem` / :func:`parse_problem`
(YAML document -> :class:`~armplan.problem.schema.ProblemFile` ->
:class:`~armplan.problem.types.Problem`) and the checks pydantic cannot make (units that look
wrong, duplicate waypoints, a waypoint beyond any reach: :class:`~armplan.errors.UnreachableError`,
exit code 1). Every error names the file, the line and the key path.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from functools import cached_property, lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from armplan.errors import InputError, UnreachableError
from armplan.io.yamlio import LineMap, load_yaml_file
from armplan.model.kinematics import fk, fk_frames
from armplan.model.robot import BUNDLED, Chain, Robot, default_robot, load_robot, rpy_matrix
from armplan.problem.schema import (ARC_END_TOL_M, AXIS_TARGET_KEYS, BothHandsWaypoints,
                                    MAX_ACCELERATION_RAD_S2, MAX_ANGLE_RAD, MAX_JERK_RAD_S3,
                                    MAX_POSITION_M, MAX_SMALL_ANGLE_RAD, MAX_TOLERANCE_M,
                                    MAX_VELOCITY_RAD_S, NAME_MAX_BYTES, OrientationSpec,
                                    ProblemFile,
                                    QUAT_NORM_TOL, REACH_GRID_STEP_M, SAME_ANGLE_RAD,
                                    SAME_POINT_M, ToleranceSpec, WaypointSpec, describe,
                                    num_text, short_repr)
from armplan.problem.messages import did_you_mean, translate_error
from armplan.path.options import Arc, PathOptions, Tolerance, Waypoint
from armplan.problem.obstacles import build_collision
from armplan.problem.types import (ControllerOptions, HandTargets, JointLimitOverride,
                                   LimitOptions, OutputOptions, PassFail, Problem,
                                   SimulationOptions)
from armplan.sim.controllers import CONTROLLERS
from armplan.sim.mismatch import Mismatch
from armplan.timing.methods import TIMING_METHODS, TimingOptions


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
                         f"...), got {describe(doc)}", source=source, line=1)
    try:
        spec = ProblemFile.model_validate(doc)
    except ValidationError as exc:
        raise translate_error(exc, lines, source) from None
    return _Builder(spec, lines, source).build()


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


GRID_JOINTS = {"toppra": 60_000, "casadi": 2_400}
"""Largest timing.grid_points x moving joints per method: toppra 5,000 points for 12 joints
(its LPs grow linearly), casadi 200 for 12 (its NLP grows with both; the default 100 points
take seconds)."""


REACH_COARSE_STEP = 8
"""Every this many grid values per body joint form the coarse grid of :class:`_Reach`."""
REACH_SLACK_M = 1e-9
"""A point the coarse grid puts this much (m) inside the bound needs no full grid (rounding)."""


@dataclass(frozen=True, eq=False)
class _Reach:
    """Cheap outer bound of a chain's workspace: the arm (the chain's last segment with
    joints) reaches at most ``arm_length`` m from its root, the root moving over ``roots``
    (G, 3) as the body joints (the waist) sweep their limits on the grid ``Q`` (G, n); ``margin``
    m bounds the grid's resolution error, so the bound never refuses a reachable point.

    The full grid's roots are computed only for a point the coarse grid (every
    :data:`REACH_COARSE_STEP`-th value of each body joint, a subset of the grid's rows) does
    not already put within reach: a distance to some root bounds the distance to the nearest
    one from above, so :meth:`within` never passes a point :meth:`excess` would refuse."""

    chain: Chain
    Q: np.ndarray
    coarse: np.ndarray  # indices of the coarse grid's rows in Q
    n_body: int
    arm_length: float
    margin: float
    root_joint: str
    moving_body: bool

    def _roots(self, Q: np.ndarray) -> np.ndarray:
        return fk_frames(self.chain, Q, frames=self.n_body + 1)[1][:, self.n_body]

    @cached_property
    def roots(self) -> np.ndarray:
        """The arm root's position (G, 3) at every grid configuration, m, base frame."""
        return self._roots(self.Q)

    @cached_property
    def _coarse_roots(self) -> np.ndarray:
        return self._roots(self.Q[self.coarse])

    def within(self, p: np.ndarray, tolerance: float) -> bool:
        """True when ``p`` lies within the bound plus ``tolerance`` (m) by the coarse grid
        alone (False: ask :meth:`excess`, which may still find it within)."""
        d = float(np.min(np.linalg.norm(self._coarse_roots - p, axis=1)))
        return d - self.margin - self.arm_length <= tolerance - REACH_SLACK_M

    def excess(self, p: np.ndarray) -> tuple[float, float]:
        """(distance beyond reach, distance from the nearest root), m; excess <= 0 = maybe ok."""
        d = float(np.min(np.linalg.norm(self.roots - p, axis=1)))
        return d - self.margin - self.arm_length, d


def _row_length(row: Any) -> float:
    return math.hypot(row.a, row.d)


@lru_cache(maxsize=16)
def _reach(robot: Robot, chain_name: str) -> _Reach:
    """The reach bound of ``robot.chain(chain_name)`` (cached: robots are immutable)."""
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
    coarse = np.zeros(1, dtype=int)
    if grids:
        mesh = np.meshgrid(*grids, indexing="ij")
        Q = np.zeros((mesh[0].size, chain.n))
        for j, g in enumerate(mesh):
            Q[:, j] = g.ravel()
        index = np.arange(Q.shape[0]).reshape(mesh[0].shape)
        coarse = index[tuple(slice(None, None, REACH_COARSE_STEP) for _ in grids)].ravel()
    return _Reach(chain=chain, Q=Q, coarse=coarse, n_body=n_body, arm_length=arm_length,
                  margin=margin, root_joint=chain.joint_names[n_body], moving_body=n_body > 0)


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
        if not TIMING_METHODS[s.timing.method].joint_segments_only:
            return
        if len(lists) > 1:
            raise self.fail("timing.method", "'optimal' (free joint path) plans one chain; "
                            "for hands: both use toppra, ruckig or casadi")
        for w in lists[0][1]:
            if w.segment != "joint":
                raise self.fail(f"{w.path}.segment", f"timing.method 'optimal' leaves the "
                                f"joint path free, so every segment must be 'joint', got "
                                f"'{w.segment}' (or use toppra or casadi to follow it)")

    def _check_sizes(self, n_joints: int) -> None:
        """Grid sizes whose product with the joints makes problems too large to solve in
        bounded time and memory (issue 17: 100,000 grid points ran over 90 s for toppra and
        casadi alike): timing.grid_points x joints at most GRID_JOINTS[method]."""
        t = self.spec.timing
        cap = GRID_JOINTS.get(t.method)
        if cap is not None and t.grid_points * n_joints > cap:
            dflt = ("" if "method" in t.model_fields_set else
                    f"; {t.method} is the default timing method, timing.method: toppra "
                    f"takes up to {GRID_JOINTS['toppra'] // n_joints}")
            raise self.fail("timing.grid_points", f"{t.grid_points} grid points x {n_joints} "
                            f"joints is more than {t.method} solves in bounded time "
                            f"({cap}: at most {cap // n_joints} grid points for {n_joints} "
                            f"joints{dflt})")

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
            raise self.fail("robot", f"unknown robot {short_repr(spec)}"
                            f"{did_you_mean(spec, list(BUNDLED))}: not a bundled robot "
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
                raise self.fail(key, f"unknown chain {short_repr(name)}"
                                f"{did_you_mean(name, robot.chain_names)}; robot "
                                f"'{robot.name}' has: {', '.join(robot.chain_names)}")
        return names

    # -- start and limits
    def _joint(self, name: str, path: str, moving: list[str], robot: Robot) -> None:
        if name in moving:
            return
        if name in robot.joint_names:
            raise self.fail(path, f"joint {short_repr(name)} does not move in this problem; the "
                            f"moving joints are: {', '.join(moving)}")
        raise self.fail(path, f"unknown joint {short_repr(name)}{did_you_mean(name, moving)}; "
                        f"the moving joints are: {', '.join(moving)}")

    def _start(self, robot: Robot, moving: list[str]) -> dict[str, float]:
        rows = {r.name: r for r in robot.joint_rows}
        out = {n: 0.0 for n in moving}
        for name, deg in self.spec.start.items():
            path = f"start.{name}"
            self._joint(name, path, moving, robot)
            hint = _looks_like_radians(deg)
            if hint:
                raise self.fail(path, f"{num_text(deg)} looks like radians ({hint}); start angles "
                                "are in degrees")
            q = math.radians(deg)
            lim = rows[name].limits
            if not lim.lower - 1e-9 <= q <= lim.upper + 1e-9:
                raise self.fail(path, f"{num_text(deg)} deg is outside the joint's limits "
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
                    raise self.fail(f"{base}.{key}", f"{num_text(v)} looks like degrees; "
                                    "expected rad")
            for key, (big, what) in checks.items():
                v = getattr(ov, key)
                if v is not None and v > big:
                    raise self.fail(f"{base}.{key}", f"{num_text(v)} looks like {what}")
            for key in ("velocity", "acceleration", "jerk", "effort"):
                v = getattr(ov, key)
                if v is not None and v > getattr(lim, key) * (1 + 1e-12):
                    raise self.fail(f"{base}.{key}", f"{num_text(v)} {units[key]} exceeds the "
                                    f"robot's limit {getattr(lim, key):.6g} {units[key]}; an "
                                    "override may only tighten a limit")
            lo = ov.lower if ov.lower is not None else lim.lower
            hi = ov.upper if ov.upper is not None else lim.upper
            if ov.lower is not None and ov.lower < lim.lower - 1e-12:
                raise self.fail(f"{base}.lower", f"{num_text(ov.lower)} rad is below the robot's "
                                f"limit {lim.lower:.6g} rad; an override may only tighten a "
                                "limit")
            if ov.upper is not None and ov.upper > lim.upper + 1e-12:
                raise self.fail(f"{base}.upper", f"{num_text(ov.upper)} rad is above the robot's "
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
            raise self.fail(f"{path}.position", f"{num_text(t.position)} m looks like millimetres; "
                            "expected m")
        return Tolerance(t.position, math.radians(t.orientation_deg),
                         None if t.roll_deg is None else math.radians(t.roll_deg))

    def _axis_target(self, o: OrientationSpec, path: str) -> tuple[str, np.ndarray] | None:
        """(axis name, unit direction) of an axis target, or None for a full orientation."""
        given = [k for k in ("quat", "rpy_deg") + AXIS_TARGET_KEYS if getattr(o, k) is not None]
        if len(given) != 1:
            raise self.fail(path, "expected exactly one of 'quat' [w, x, y, z], 'rpy_deg' "
                            "[roll, pitch, yaw] or an axis target 'fingers', 'palm', 'thumb' "
                            "[dx, dy, dz]" + (f" (got {', '.join(given)})" if given else ""))
        key = given[0]
        if key not in AXIS_TARGET_KEYS:
            return None
        d = np.array(getattr(o, key), dtype=float)
        n = float(np.linalg.norm(d))
        if n < 1e-9:
            raise self.fail(f"{path}.{key}", "expected a direction [dx, dy, dz], got the zero "
                            "vector")
        return key, d / n

    def _rotation(self, o: OrientationSpec, path: str, chain: Chain) -> np.ndarray:
        if chain.n < 6:
            raise self.fail(path, f"chain '{chain.name}' has {chain.n} joints: a hand "
                            "orientation is reachable only on a 5-D subset of poses; use a "
                            "7-joint chain ('right' or 'left'), an axis target ('palm' or "
                            "'thumb' [dx, dy, dz]: that axis only, the rotation about it free) "
                            "or drop the orientation")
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
                raise self.fail(f"{path}.rpy_deg[{i}]", f"{num_text(v)} looks like radians "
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
                            f"deg, got {num_text(w.angle_deg)}")
        hint = _looks_like_radians(w.angle_deg)
        if hint:
            raise self.fail(f"{path}.angle_deg", f"{num_text(w.angle_deg)} looks like radians "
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
                    raise self.fail(f"{path}.position[{k}]", f"{num_text(float(x))} m looks like "
                                    "millimetres; expected m")
            ax = None if w.orientation is None else \
                self._axis_target(w.orientation, f"{path}.orientation")
            R = self._rotation(w.orientation, f"{path}.orientation", chain) \
                if w.orientation is not None and ax is None else None
            tol = self._tolerance(w.tolerance, f"{path}.tolerance") \
                if w.tolerance is not None else default_tol
            if ax is not None and w.tolerance is not None and w.tolerance.roll_deg is not None:
                raise self.fail(f"{path}.tolerance.roll_deg", f"the rotation about the {ax[0]} "
                                "axis is free with an axis target; roll_deg applies to a full "
                                "orientation (quat or rpy_deg)")
            kw = {}
            if arc is not None:
                if arc.via is not None:
                    kw["via"] = arc.via
                else:
                    kw.update(centre=arc.center, normal=arc.normal, angle=arc.angle)
            out.append(Waypoint(position=pos, rotation=R, tol_pos=tol.position,
                                tol_rot=tol.orientation, tol_roll=tol.roll, kind=w.segment,
                                axis=None if ax is None else ax[0],
                                direction=None if ax is None else ax[1], arc=arc, index=i,
                                source=self.source, line=self.lines.line(path), path=path,
                                blend=w.blend, **kw))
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
            if w.axis is not None:
                prev = wps[i - 1]
                return prev.axis == w.axis and \
                    float(np.dot(prev.direction, w.direction)) >= math.cos(SAME_ANGLE_RAD)
        if w.axis is not None:
            return False  # the start's axis directions are not compared here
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
            if all(reach.within(p, w.tolerance.position) for p in pts):
                continue  # (the full grid's roots are computed only when a point needs them)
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
        kind = CONTROLLERS[c.kind]
        if modal and not kind.modal_gains:
            key = "natural_frequency" if c.natural_frequency is not None else "damping_ratio"
            modal_ones = ", ".join(k for k, v in CONTROLLERS.items() if v.modal_gains)
            raise self.fail(f"controller.{key}", "natural_frequency and damping_ratio set the "
                            f"gains of {modal_ones} only; give 'kp' and 'kv' for {c.kind}")
        if gains and (c.kp is None or c.kv is None):
            key = "kv" if c.kv is None else "kp"
            raise self.fail(f"controller.{'kp' if c.kp is not None else 'kv'}",
                            f"'kp' and 'kv' go together: missing '{key}'")
        if gains:
            return ControllerOptions(c.kind, c.kp, c.kv, c.integral, None, None)
        kp, kv = kind.default_gains
        if not kind.modal_gains:
            return ControllerOptions(c.kind, kp, kv, c.integral, None, None)
        wn = c.natural_frequency if c.natural_frequency is not None else math.sqrt(kp)
        zeta = c.damping_ratio if c.damping_ratio is not None else kv / (2.0 * math.sqrt(kp))
        return ControllerOptions(c.kind, wn * wn, 2 * zeta * wn, c.integral, wn, zeta)

    def _simulation(self, robot: Robot, hands: list[str]) -> SimulationOptions:
        s = self.spec.simulation
        m = s.mismatch
        links = [row.name for seg in robot.segments for row in seg.rows] + [
            seg.tool_name for seg in robot.segments if seg.tool is not None and seg.tool_name]
        for name in m.mass_scale:
            if name not in links:
                raise self.fail(f"simulation.mismatch.mass_scale.{name}", f"unknown link "
                                f"{short_repr(name)}{did_you_mean(name, links)}")
        if m.sensor_noise_rad > MAX_SMALL_ANGLE_RAD:
            raise self.fail("simulation.mismatch.sensor_noise_rad", f"{num_text(m.sensor_noise_rad)}"
                            " looks like degrees; expected rad")
        # payload_kg at each planned hand; the noise is seeded by the problem's seed
        mm = Mismatch(payload=float(m.payload_kg), mass_scale=dict(m.mass_scale),
                      friction_scale=1.0 + float(m.extra_friction), noise_q=m.sensor_noise_rad,
                      delay_steps=m.delay_steps, seed=self.spec.seed)
        return SimulationOptions(s.enabled, s.dt, s.duration_pad, mm)

    def _pass_fail(self) -> PassFail:
        t = self.spec.tolerances
        if t.rms_joint_error_rad > MAX_SMALL_ANGLE_RAD:
            raise self.fail("tolerances.rms_joint_error_rad", f"{num_text(t.rms_joint_error_rad)} "
                            "looks like degrees; expected rad")
        if t.max_hand_error_mm < 0.05:
            raise self.fail("tolerances.max_hand_error_mm", f"{num_text(t.max_hand_error_mm)} mm "
                            "looks like metres; expected mm")
        return PassFail(t.rms_joint_error_rad, t.max_hand_error_mm / 1000.0, t.max_limit_ratio)

    def build(self) -> Problem:
        s = self.spec
        robot = self._robot()
        chains = self._chains(robot)
        moving_set = {n for c, _ in chains for n in robot.chain(c).joint_names}
        moving = [n for n in robot.joint_names if n in moving_set]
        start = self._start(robot, moving)
        limits = self._limits(robot, moving)
        tol = self._tolerance(s.path.tolerance, "path.tolerance")
        path_opts = PathOptions(tol_pos=tol.position, tol_rot=tol.orientation,
                                max_joint_step=math.radians(s.path.max_joint_step_deg),
                                tol_roll=tol.roll, singularity=s.path.singularity, seed=s.seed,
                                blend=s.path.blend, move_budget_s=s.path.joint_move_budget_s)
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
        self._check_sizes(len({j for c, _ in chains for j in robot.chain(c).joint_names}))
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
                                 s.timing.objective, s.timing.intervals,
                                 named="method" in s.timing.model_fields_set),
            path=path_opts, controller=self._controller(),
            simulation=self._simulation(robot, hands), tolerances=self._pass_fail(),
            output=OutputOptions(o.sample_period, o.plots, o.frames, o.viewer), seed=s.seed,
            spec=s, collision=build_collision(s, robot, hands, self.fail))


def _safe_name(stem: str) -> str:
    """A file stem made safe as a folder name (the ``name`` pattern): other characters -> _."""
    out = re.sub(r"[^\w.-]", "_", stem)[:64]
    out = out if out and out[0].isalnum() else f"p{out}"[:64]
    while len(out.encode("utf-8")) > NAME_MAX_BYTES:
        out = out[:-1]
    return out


def _signed_angle(a: np.ndarray, b: np.ndarray, n: np.ndarray) -> float:
    """Angle in [0, 2 pi) turning ``a`` into ``b`` right-handed about unit ``n``."""
    ang = math.atan2(float(np.dot(np.cross(a, b), n)), float(np.dot(a, b)))
    return ang if ang > 0 else ang + 2 * math.pi
