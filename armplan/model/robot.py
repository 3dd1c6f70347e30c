"""Robot description: chains of Craig's modified DH rows, limits, inertias, friction.

A robot is a tree of *segments* (the waist, each shoulder, each arm). Each segment is a list
of DH rows ``(a_{i-1}, alpha_{i-1}, d_i, theta_i)``; joint rows add the joint value to
``theta`` (the constant offset), fixed rows do not. A *chain* is a path of segments from the
base; the segments before its first one are taken at their zero configuration and folded
into the chain's ``base`` transform.

All lengths are in m, angles in rad (the YAML file says ``_deg`` where it uses degrees),
poses are 4x4 homogeneous transforms in the robot base frame (x forward, y left, z up).
"""

from __future__ import annotations

import difflib
import re
import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from armplan.errors import InputError, RobotModelError
from armplan.io.doccache import load_yaml_cached
from armplan.io.yamlio import LineMap, load_yaml_file, load_yaml_text
from armplan.model.shapes import AllowedPair, RobotGeometry, read_shape

BUNDLED = ("humanoid",)
"""Names of the robots shipped with armplan."""
DATA_DIR = Path(__file__).resolve().parent.parent / "data"
"""Where the bundled robot files are (``armplan/data``; read as files, without
importlib.resources, whose import costs ~15 ms of every light command)."""


@dataclass(frozen=True)
class Limits:
    """Per-joint limits: position (rad), velocity (rad/s), acceleration (rad/s^2),
    jerk (rad/s^3), effort (N m)."""

    lower: float
    upper: float
    velocity: float
    acceleration: float
    jerk: float
    effort: float


@dataclass(frozen=True)
class Friction:
    """Joint friction: ``tau_f = viscous * qd + coulomb * tanh(qd / smoothing)``.

    viscous in N m s/rad, coulomb in N m, smoothing (velocity scale) in rad/s.
    """

    viscous: float = 0.0
    coulomb: float = 0.0
    smoothing: float = 0.01


@dataclass(frozen=True)
class Inertial:
    """Rigid-body inertia of a link, in that link's frame.

    mass in kg, com (3,) in m, inertia (3, 3) in kg m^2 about the centre of mass.
    """

    mass: float
    com: tuple[float, float, float]
    inertia: tuple[tuple[float, float, float], ...]
    source: str = ""

    @property
    def inertia_matrix(self) -> np.ndarray:
        return np.array(self.inertia, dtype=float)


@dataclass(frozen=True)
class DHRow:
    """One row of a modified DH table: ``T = RotX(alpha) TransX(a) RotZ(theta + q) TransZ(d)``.

    a, d in m; alpha, theta in rad (theta is the constant offset of a joint row).
    """

    name: str
    a: float
    alpha: float
    d: float
    theta: float
    joint: bool
    limits: Limits | None = None
    friction: Friction = field(default_factory=Friction)
    link: Inertial | None = None


@dataclass(frozen=True, eq=False)
class Segment:
    """A piece of the kinematic tree: rows applied after the parent segment's last frame."""

    name: str
    parent: str | None
    rows: tuple[DHRow, ...]
    tool: np.ndarray | None = None  # (4, 4) last frame -> tool frame
    tool_name: str | None = None
    tool_link: Inertial | None = None


def rot_x(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def rot_z(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def trans(x: float, y: float, z: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) (URDF convention), angles in rad."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def pose(xyz, rpy=(0.0, 0.0, 0.0)) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rpy_matrix(*rpy)
    T[:3, 3] = xyz
    return T


def dh_transform(row: DHRow, q: float = 0.0) -> np.ndarray:
    """Craig's modified DH transform of one row at joint value ``q`` (ignored if fixed)."""
    theta = row.theta + (q if row.joint else 0.0)
    return rot_x(row.alpha) @ trans(row.a, 0, 0) @ rot_z(theta) @ trans(0, 0, row.d)


@dataclass(frozen=True, eq=False)
class Chain:
    """A serial chain of the robot, from ``base`` (4x4, robot base frame -> frame in which the
    first row is applied) through ``rows`` to ``tool`` (4x4, last frame -> tool frame)."""

    name: str
    base: np.ndarray
    rows: tuple[DHRow, ...]
    tool: np.ndarray
    tool_name: str
    joint_index: tuple[int, ...]  # index of each chain joint in Robot.joint_names

    @cached_property
    def joint_rows(self) -> tuple[DHRow, ...]:
        return tuple(r for r in self.rows if r.joint)

    @property
    def joint_names(self) -> list[str]:
        return [r.name for r in self.joint_rows]

    @property
    def n(self) -> int:
        return len(self.joint_rows)

    def _limit(self, attr: str) -> np.ndarray:
        return np.array([getattr(r.limits, attr) for r in self.joint_rows], dtype=float)

    @cached_property
    def lower(self) -> np.ndarray:
        """Lower position limits (n,), rad."""
        return self._limit("lower")

    @cached_property
    def upper(self) -> np.ndarray:
        """Upper position limits (n,), rad."""
        return self._limit("upper")

    @cached_property
    def velocity(self) -> np.ndarray:
        return self._limit("velocity")

    @cached_property
    def acceleration(self) -> np.ndarray:
        return self._limit("acceleration")

    @cached_property
    def jerk(self) -> np.ndarray:
        return self._limit("jerk")

    @cached_property
    def effort(self) -> np.ndarray:
        return self._limit("effort")

    def within_limits(self, q: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        """True where ``q`` (..., n) lies inside the position limits (with ``tol`` rad)."""
        q = np.asarray(q, dtype=float)
        return np.all((q >= self.lower - tol) & (q <= self.upper + tol), axis=-1)

    def parse_q(self, values: list[float] | np.ndarray, what: str = "q") -> np.ndarray:
        """Check a configuration's length; raise InputError naming the joints expected."""
        q = np.asarray(values, dtype=float).ravel()
        if q.shape[0] != self.n:
            raise InputError(
                f"chain '{self.name}' has {self.n} joints ({', '.join(self.joint_names)}), "
                f"got {q.shape[0]} values", path=what)
        if not np.all(np.isfinite(q)):
            raise InputError("values must be finite numbers", path=what)
        return q


@dataclass(frozen=True, eq=False)
class Robot:
    """The whole robot: its segments (tree order), named chains, and actuated joints."""

    name: str
    mount: np.ndarray  # (4, 4) robot base frame -> frame 0 of the root segment
    segments: tuple[Segment, ...]
    chain_segments: dict[str, tuple[str, ...]]
    parameters: dict[str, tuple[float, str]]
    source: str
    geometry: RobotGeometry = field(default_factory=RobotGeometry)
    """Collision shapes and allowed pairs (the robot file's ``collision`` section)."""

    @cached_property
    def link_names(self) -> list[str]:
        """Every URDF link / frame name shapes can be attached to (``base_link`` is fixed)."""
        out = ["base_link"]
        for s in self.segments:
            out += [f"{r.name}_link" for r in s.rows]
            if s.tool_name:
                out.append(s.tool_name)
        return out

    @cached_property
    def segment_by_name(self) -> dict[str, Segment]:
        return {s.name: s for s in self.segments}

    @cached_property
    def joint_rows(self) -> tuple[DHRow, ...]:
        """Actuated joints of the whole robot, in tree (URDF file) order.

        Pinocchio orders its joints differently (the left arm before the right); map with
        :attr:`armplan.model.dynamics.Dynamics.q_index`, never by position."""
        return tuple(r for s in self.segments for r in s.rows if r.joint)

    @property
    def joint_names(self) -> list[str]:
        return [r.name for r in self.joint_rows]

    @property
    def nq(self) -> int:
        return len(self.joint_rows)

    @property
    def chain_names(self) -> list[str]:
        return list(self.chain_segments)

    def chain(self, name: str) -> Chain:
        """The chain called ``name``; an unknown name raises InputError with the closest match."""
        try:
            return self._chains[name]
        except KeyError:
            close = difflib.get_close_matches(name, self.chain_names, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise InputError(f"unknown chain '{name}'{hint}; robot '{self.name}' has: "
                             f"{', '.join(self.chain_names)}", path="chain") from None

    @cached_property
    def _chains(self) -> dict[str, Chain]:
        return {n: self._build_chain(n, segs) for n, segs in self.chain_segments.items()}

    def segment_path(self, name: str) -> list[Segment]:
        """Segments from the root to ``name`` inclusive."""
        path = []
        seg: Segment | None = self.segment_by_name[name]
        while seg is not None:
            path.append(seg)
            seg = self.segment_by_name[seg.parent] if seg.parent else None
        return path[::-1]

    def _build_chain(self, name: str, seg_names: tuple[str, ...]) -> Chain:
        first = self.segment_by_name[seg_names[0]]
        base = self.mount.copy()
        for seg in self.segment_path(first.name)[:-1]:
            for row in seg.rows:
                base = base @ dh_transform(row, 0.0)
        rows = tuple(r for s in seg_names for r in self.segment_by_name[s].rows)
        last = self.segment_by_name[seg_names[-1]]
        tool = last.tool if last.tool is not None else np.eye(4)
        tool_name = last.tool_name or f"{rows[-1].name}_link"  # the URDF link of the last row
        index = {n: i for i, n in enumerate(self.joint_names)}
        return Chain(name=name, base=base, rows=rows, tool=tool, tool_name=tool_name,
                     joint_index=tuple(index[r.name] for r in rows if r.joint))


# --------------------------------------------------------------------------- loading

_NAME = re.compile(r"[^\W\d_][\w-]{0,63}")
"""Names in a robot file (robot, segments, rows, sides, tools): see ``_Reader.name``."""

class _Reader:
    """Typed access to a parsed YAML document, raising errors that name file, line and key."""

    def __init__(self, source: str, lines: LineMap, params: dict[str, float]):
        self.source = source
        self.lines = lines
        self.params = params

    def fail(self, path: str, message: str) -> RobotModelError:
        return RobotModelError(message, source=self.source, line=self.lines.line(path), path=path)

    def get(self, d: dict, key: str, path: str, default: Any = ..., kind: type | None = None):
        if not isinstance(d, dict):
            raise self.fail(path, "expected a mapping")
        if key not in d:
            if default is ...:
                raise self.fail(_sub(path, key), "missing required key")
            return default
        v = d[key]
        if kind is not None and not isinstance(v, kind):
            raise self.fail(_sub(path, key), f"expected {kind.__name__}, got {type(v).__name__}")
        return v

    def name(self, d: dict, key: str, path: str, default: Any = ...) -> Any:
        """A name that becomes a URDF attribute, a CSV column and part of file names:
        Unicode letters, digits, '_' and '-', starting with a letter, at most 64 characters."""
        v = self.get(d, key, path, default)
        if v is None or v is default and default is not ...:
            return v
        if not isinstance(v, str):
            raise self.fail(_sub(path, key), f"expected a name, got {type(v).__name__}")
        if not _NAME.fullmatch(v):
            raise self.fail(_sub(path, key), f"expected a name of letters, digits, '_' or '-' "
                            f"starting with a letter (at most 64; it becomes a URDF, CSV and "
                            f"file name), got {v!r:.80}")
        return v

    def number(self, d: dict, key: str, path: str, default: Any = ..., positive=False,
               nonneg=False) -> float:
        v = self.get(d, key, path, default)
        p = _sub(path, key)
        if isinstance(v, str):
            sign = -1.0 if v.startswith("-") else 1.0
            name = v.lstrip("-+").strip()
            if name not in self.params:
                close = difflib.get_close_matches(name, list(self.params), n=1)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                raise self.fail(p, f"unknown parameter '{name}'{hint}")
            v = sign * self.params[name]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.fail(p, f"expected a number, got {type(v).__name__}")
        v = float(v)
        if not math.isfinite(v):
            raise self.fail(p, f"expected a finite number, got {v}")
        if positive and v <= 0:
            raise self.fail(p, f"expected a positive number, got {v}")
        if nonneg and v < 0:
            raise self.fail(p, f"expected a non-negative number, got {v}")
        return v

    def vector(self, d: dict, key: str, path: str, n: int, default: Any = ...) -> list[float]:
        v = self.get(d, key, path, default)
        p = _sub(path, key)
        if not isinstance(v, list) or len(v) != n:
            got = f"{len(v)}" if isinstance(v, list) else type(v).__name__
            raise self.fail(p, f"expected {n} numbers, got {got}")
        return [self.number({i: x for i, x in enumerate(v)}, i, p) for i in range(n)]

    def check_keys(self, d: dict, allowed: set[str], path: str) -> None:
        for k in d:
            if k not in allowed:
                close = difflib.get_close_matches(str(k), sorted(allowed), n=1)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                raise self.fail(_sub(path, k), f"unknown key{hint}")


def _sub(path: str, key: Any) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else str(key)


def _read_inertial(r: _Reader, d: dict, path: str) -> Inertial:
    r.check_keys(d, {"mass", "com", "inertia", "source"}, path)
    mass = r.number(d, "mass", path, nonneg=True)
    com = tuple(r.vector(d, "com", path, 3))
    ixx, iyy, izz, ixy, ixz, iyz = r.vector(d, "inertia", path, 6)
    inertia = ((ixx, ixy, ixz), (ixy, iyy, iyz), (ixz, iyz, izz))
    eig = np.linalg.eigvalsh(np.array(inertia))
    if mass > 0 and (eig.min() < -1e-12 or eig[0] + eig[1] < eig[2] - 1e-9):
        raise r.fail(_sub(path, "inertia"), "inertia is not physically valid (must be positive "
                     "semi-definite and satisfy the triangle inequality)")
    return Inertial(mass=mass, com=com, inertia=inertia, source=str(d.get("source", "")))


def _read_limits(r: _Reader, d: dict, path: str) -> Limits:
    r.check_keys(d, {"lower_deg", "upper_deg", "lower", "upper", "velocity", "acceleration",
                     "jerk", "effort"}, path)
    if "lower_deg" in d or "upper_deg" in d:
        lo = math.radians(r.number(d, "lower_deg", path))
        hi = math.radians(r.number(d, "upper_deg", path))
    else:
        lo = r.number(d, "lower", path)
        hi = r.number(d, "upper", path)
    if not lo < hi:
        raise r.fail(path, f"lower limit {lo:.6g} rad must be below upper limit {hi:.6g} rad")
    vals = {k: r.number(d, k, path, positive=True)
            for k in ("velocity", "acceleration", "jerk", "effort")}
    return Limits(lower=lo, upper=hi, **vals)


_ROW_KEYS = {"name", "a", "alpha_deg", "alpha", "d", "theta_deg", "theta", "joint", "limits",
             "friction", "link"}


def _read_row(r: _Reader, d: dict, path: str, prefix: str, mirror: set[str]) -> DHRow:
    if not isinstance(d, dict):
        raise r.fail(path, "expected a mapping with keys name, a, alpha_deg, d, theta_deg, joint")
    r.check_keys(d, _ROW_KEYS, path)
    base_name = r.name(d, "name", path)
    a = r.number(d, "a", path)
    d_ = r.number(d, "d", path)
    alpha = (math.radians(r.number(d, "alpha_deg", path)) if "alpha" not in d
             else r.number(d, "alpha", path))
    theta = (math.radians(r.number(d, "theta_deg", path, 0.0)) if "theta" not in d
             else r.number(d, "theta", path))
    kind = r.get(d, "joint", path, kind=str)
    if kind not in ("revolute", "fixed"):
        raise r.fail(_sub(path, "joint"), f"expected 'revolute' or 'fixed', got '{kind}'")
    joint = kind == "revolute"
    limits = friction = None
    if joint:
        limits = _read_limits(r, r.get(d, "limits", path, kind=dict), _sub(path, "limits"))
        if base_name in mirror:
            limits = Limits(-limits.upper, -limits.lower, limits.velocity, limits.acceleration,
                            limits.jerk, limits.effort)
        fd = r.get(d, "friction", path, {}, kind=dict)
        r.check_keys(fd, {"viscous", "coulomb", "smoothing"}, _sub(path, "friction"))
        fp = _sub(path, "friction")
        friction = Friction(viscous=r.number(fd, "viscous", fp, 0.0, nonneg=True),
                            coulomb=r.number(fd, "coulomb", fp, 0.0, nonneg=True),
                            smoothing=r.number(fd, "smoothing", fp, 0.01, positive=True))
    elif "limits" in d:
        raise r.fail(_sub(path, "limits"), "a fixed row has no limits")
    link = None
    if "link" in d:
        link = _read_inertial(r, r.get(d, "link", path, kind=dict), _sub(path, "link"))
    return DHRow(name=f"{prefix}{base_name}", a=a, alpha=alpha, d=d_, theta=theta, joint=joint,
                 limits=limits, friction=friction or Friction(), link=link)


def parse_robot(doc: Any, lines: LineMap, source: str) -> Robot:
    """Build a :class:`Robot` from a parsed robot YAML document."""
    r0 = _Reader(source, lines, {})
    if not isinstance(doc, dict):
        raise r0.fail("", "a robot file must be a mapping with keys name, segments, chains")
    r0.check_keys(doc, {"name", "parameters", "mount", "segments", "chains", "collision"}, "")
    params: dict[str, tuple[float, str]] = {}
    for k, v in (r0.get(doc, "parameters", "", {}, kind=dict)).items():
        p = f"parameters.{k}"
        if isinstance(v, dict):
            params[k] = (r0.number(v, "value", p), str(v.get("source", "")))
        else:
            params[k] = (r0.number({k: v}, k, "parameters"), "")
    r = _Reader(source, lines, {k: v for k, (v, _) in params.items()})
    name = r.name(doc, "name", "")
    md = r.get(doc, "mount", "", {"xyz": [0, 0, 0], "rpy_deg": [0, 0, 0]}, kind=dict)
    r.check_keys(md, {"xyz", "rpy_deg"}, "mount")
    mount = pose(r.vector(md, "xyz", "mount", 3),
                 np.radians(r.vector(md, "rpy_deg", "mount", 3, [0, 0, 0])))
    segs_doc = r.get(doc, "segments", "", kind=list)
    if not segs_doc:
        raise r.fail("segments", "expected at least one segment")
    segments: list[Segment] = []
    names: set[str] = set()
    row_names: set[str] = set()
    for i, sd in enumerate(segs_doc):
        p = f"segments[{i}]"
        if not isinstance(sd, dict):
            raise r.fail(p, "expected a mapping")
        r.check_keys(sd, {"name", "parent", "side", "rows", "tool", "mirror_limits"}, p)
        sname = r.name(sd, "name", p)
        if sname in names:
            raise r.fail(_sub(p, "name"), f"duplicate segment name '{sname}'")
        parent = sd.get("parent")
        if parent is not None and not isinstance(parent, str):
            raise r.fail(_sub(p, "parent"), f"expected a segment name, got {type(parent).__name__}")
        if parent is not None and parent not in names:
            raise r.fail(_sub(p, "parent"), f"parent segment '{parent}' is not defined before "
                         f"'{sname}' (known: {', '.join(sorted(names)) or 'none'})")
        side = r.name(sd, "side", p, None)
        prefix = f"{side}_" if side else ""
        mirror_doc = r.get(sd, "mirror_limits", p, [], kind=list)
        mirror = set()
        for k, m in enumerate(mirror_doc):
            if not isinstance(m, str):
                raise r.fail(f"{p}.mirror_limits[{k}]", "expected a row name")
            mirror.add(m)
        rows_doc = r.get(sd, "rows", p, kind=list)
        if not rows_doc:
            raise r.fail(_sub(p, "rows"), "expected at least one DH row")
        rows = []
        for j, rd in enumerate(rows_doc):
            row = _read_row(r, rd, f"{p}.rows[{j}]", prefix, mirror)
            if row.name in row_names:
                raise r.fail(f"{p}.rows[{j}].name", f"duplicate row name '{row.name}'")
            row_names.add(row.name)
            rows.append(row)
        base_names = {rd.get("name") for rd in rows_doc}
        for k, m in enumerate(mirror_doc):
            if m not in base_names:
                raise r.fail(f"{p}.mirror_limits[{k}]", f"no row named '{m}' in segment "
                             f"'{sname}'")
        tool = tool_name = tool_link = None
        if "tool" in sd:
            td = r.get(sd, "tool", p, kind=dict)
            tp = _sub(p, "tool")
            r.check_keys(td, {"name", "xyz", "rpy_deg", "link"}, tp)
            tool = pose(r.vector(td, "xyz", tp, 3), np.radians(r.vector(td, "rpy_deg", tp, 3,
                                                                         [0, 0, 0])))
            tool_name = r.name(td, "name", tp, f"{sname}_tool")
            if "link" in td:
                tool_link = _read_inertial(r, r.get(td, "link", tp, kind=dict), _sub(tp, "link"))
        names.add(sname)
        segments.append(Segment(sname, parent, tuple(rows), tool, tool_name, tool_link))
    chains_doc = r.get(doc, "chains", "", kind=dict)
    by_name = {s.name: s for s in segments}
    chain_segments: dict[str, tuple[str, ...]] = {}
    for cname, segs in chains_doc.items():
        p = f"chains.{cname}"
        if not isinstance(segs, list) or not segs:
            raise r.fail(p, "expected a list of segment names")
        for k, sname in enumerate(segs):
            if not isinstance(sname, str):
                raise r.fail(f"{p}[{k}]", f"expected a segment name, got {type(sname).__name__}")
            if sname not in by_name:
                close = difflib.get_close_matches(str(sname), list(by_name), n=1)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                raise r.fail(f"{p}[{k}]", f"unknown segment '{sname}'{hint}")
            if k > 0 and by_name[sname].parent != segs[k - 1]:
                raise r.fail(f"{p}[{k}]", f"segment '{sname}' is not a child of '{segs[k - 1]}'")
        if not any(row.joint for s in segs for row in by_name[s].rows):
            raise r.fail(p, "a chain needs at least one revolute joint")
        chain_segments[cname] = tuple(segs)
    robot = Robot(name=name, mount=mount, segments=tuple(segments),
                  chain_segments=chain_segments, parameters=params, source=source)
    _check_masses(robot, r)
    if "collision" in doc:
        object.__setattr__(robot, "geometry", _read_geometry(r, doc["collision"], robot))
    return robot


def _read_geometry(r: _Reader, d: Any, robot: Robot) -> RobotGeometry:
    """The ``collision`` section: ``shapes`` (each with a ``link``) and ``allowed_pairs``
    (``generated_by`` and ``pairs: [[shape, shape, reason], ...]``)."""
    p = "collision"
    if not isinstance(d, dict):
        raise r.fail(p, "expected a mapping with keys shapes, allowed_pairs")
    r.check_keys(d, {"source", "shapes", "allowed_pairs"}, p)
    shapes = []
    links = set(robot.link_names)
    for i, sd in enumerate(r.get(d, "shapes", p, [], kind=list)):
        sp = f"{p}.shapes[{i}]"
        if not isinstance(sd, dict) or "link" not in sd:
            raise r.fail(sp, "expected a mapping with a 'link' (the frame the shape moves with)")
        s = read_shape(sd, sp, fail=r.fail, number=r.number, vector=r.vector, link="",
                       rpy_matrix=rpy_matrix)
        if s.link not in links:
            close = difflib.get_close_matches(s.link, sorted(links), n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise r.fail(f"{sp}.link", f"unknown link '{s.link}'{hint}")
        if any(o.name == s.name for o in shapes):
            raise r.fail(f"{sp}.name", f"duplicate shape name '{s.name}'")
        shapes.append(s)
    names = {s.name for s in shapes}
    ad = r.get(d, "allowed_pairs", p, {}, kind=dict)
    ap = f"{p}.allowed_pairs"
    r.check_keys(ad, {"generated_by", "pairs"}, ap)
    allowed = []
    for k, e in enumerate(r.get(ad, "pairs", ap, [], kind=list)):
        ep = f"{ap}.pairs[{k}]"
        if not (isinstance(e, list) and len(e) == 3 and all(isinstance(x, str) for x in e)):
            raise r.fail(ep, "expected [shape, shape, reason]")
        for j, n in enumerate(e[:2]):
            if n not in names:
                raise r.fail(f"{ep}[{j}]", f"unknown shape '{n}'")
        if e[2] not in ("adjacent", "always", "never"):
            raise r.fail(f"{ep}[2]", f"expected adjacent, always or never, got '{e[2]}'")
        allowed.append(AllowedPair(e[0], e[1], e[2]))
    return RobotGeometry(shapes=tuple(shapes), allowed=tuple(allowed),
                         generated_by=str(ad.get("generated_by", "")),
                         source=str(d.get("source", "")))


def _check_masses(robot: Robot, r: _Reader) -> None:
    """Refuse massless links after a joint: they make M(q) singular (see PITFALLS)."""
    for si, seg in enumerate(robot.segments):
        for j, row in enumerate(seg.rows):
            if row.joint and (row.link is None or row.link.mass <= 0):
                # A following fixed row with mass (or the tool) can carry it.
                rest = seg.rows[j + 1:]
                carried = any(not x.joint and x.link and x.link.mass > 0 for x in
                              rest[: next((k for k, x in enumerate(rest) if x.joint), len(rest))])
                if not carried and not (j == len(seg.rows) - 1 and seg.tool_link):
                    raise r.fail(f"segments[{si}].rows[{j}].link",
                                 f"joint '{row.name}' moves a link without mass; give it a "
                                 "housing mass and inertia (a massless link makes M(q) singular)")


def load_robot(spec: str | Path | None = None) -> Robot:
    """Load a bundled robot by name (default ``humanoid``) or a robot YAML file by path."""
    if spec is None or str(spec) in BUNDLED:
        name = str(spec or "humanoid")

        text = (DATA_DIR / f"{name}.yaml").read_text(encoding="utf-8")
        doc, lines = load_yaml_cached(text, f"<bundled {name}>")  # parsed once per content
        return parse_robot(doc, lines, name)
    p = Path(spec)
    if not p.exists():
        close = difflib.get_close_matches(str(spec), list(BUNDLED), n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise InputError(f"unknown robot '{spec}': not a bundled robot ({', '.join(BUNDLED)}) "
                         f"nor an existing file{hint}", path="robot")
    doc, lines = load_yaml_file(p)
    return parse_robot(doc, lines, str(p))


_DEFAULT: Robot | None = None


def default_robot() -> Robot:
    """The bundled humanoid, loaded once per process."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = load_robot()
    return _DEFAULT
