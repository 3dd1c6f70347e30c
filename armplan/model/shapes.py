"""Collision shapes as data: what a shape is, where it sits, and how a YAML mapping says so.

A :class:`Shape` is one primitive fixed to a frame of the robot (a URDF link or tool frame
name, ``base_link`` for the fixed parts) or to the world (obstacles, ``link = "world"``, which
is the robot base frame). It carries no geometry library object: :mod:`armplan.collision`
builds the coal shapes from it, the plots and the 3-D viewer draw it from the same fields.

Conventions (all lengths in m, all poses 4x4 homogeneous):

* ``placement`` is the shape's pose in its link frame.
* ``size`` by kind: ``box`` (x, y, z) full edge lengths, centred on the placement origin;
  ``sphere`` (radius,); ``capsule`` (radius, length) with ``length`` the straight part along
  the local z axis between the two cap centres (the total length is ``length + 2 radius``),
  centred; ``cylinder`` (radius, length) along local z, centred; ``halfspace`` () the solid
  ``z <= 0`` of the placement frame (its z axis is the outward normal of the surface).

YAML form (robot file ``collision.shapes`` and problem file ``obstacles`` share it)::

    {name: torso, type: box, size: [0.53, 0.32, 0.25], xyz: [0.265, 0, 0], rpy_deg: [0, 0, 0]}
    {name: right_forearm, type: capsule, radius: 0.035, from: [0, 0, 0], to: [0, 0, 0.256]}
    {name: ball, type: sphere, radius: 0.05, xyz: [0.4, 0, 1.0]}
    {name: table, type: halfspace, normal: [0, 0, 1], xyz: [0, 0, 0.75]}

A capsule or cylinder is given either by ``length`` and a pose (axis = local z), or by the
end points ``from`` and ``to`` of its axis segment (a capsule's caps reach ``radius`` beyond
them; a cylinder's flat ends are at them). A half-space takes ``normal`` (outward, need not
be unit) and a point ``xyz`` on its surface.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Literal, get_args

import numpy as np
import difflib

from armplan.errors import ArgumentError

ShapeKind = Literal["box", "sphere", "capsule", "cylinder", "halfspace"]
KINDS = get_args(ShapeKind)
"""Shape kinds armplan knows (all of them coal primitives and PyBullet shapes)."""

WORLD = "world"
"""The link name of shapes fixed in the robot base frame (obstacles)."""


@dataclass(frozen=True, eq=False)
class Shape:
    """One collision primitive. See the module docstring for ``size`` and ``placement``.

    ``margin``: the clearance (m) this shape asks of everything checked against it, or None
    for the problem's default (obstacles may override it). ``source``: where the size came
    from (anthropometry, design value), for the robot's own shapes.
    """

    name: str
    kind: ShapeKind
    link: str
    size: tuple[float, ...]
    placement: np.ndarray = field(default_factory=lambda: np.eye(4))
    margin: float | None = None
    source: str = ""

    @property
    def radius(self) -> float:
        """Radius (m) of a sphere, capsule or cylinder; 0 for a box or half-space."""
        return self.size[0] if self.kind in ("sphere", "capsule", "cylinder") else 0.0

    @property
    def length(self) -> float:
        """Straight length (m) along local z of a capsule or cylinder; 0 otherwise."""
        return self.size[1] if self.kind in ("capsule", "cylinder") else 0.0

    @property
    def bounding_radius(self) -> float:
        """Radius (m) of a sphere about the placement origin that holds the whole shape
        (infinite for a half-space)."""
        if self.kind == "box":
            return 0.5 * math.sqrt(sum(s * s for s in self.size))
        if self.kind == "sphere":
            return self.size[0]
        if self.kind == "capsule":
            return self.size[0] + 0.5 * self.size[1]
        if self.kind == "cylinder":
            return math.hypot(self.size[0], 0.5 * self.size[1])
        return math.inf

    def as_dict(self) -> dict[str, Any]:
        """Plain data for JSON (a viewer reads this): name, type, link, size, placement."""
        return {"name": self.name, "type": self.kind, "link": self.link,
                "size": list(self.size), "placement": self.placement.tolist(),
                "margin": self.margin, "source": self.source}


def moved(shape: Shape, T: np.ndarray, link: str) -> Shape:
    """The same shape re-attached to ``link`` with placement ``T @ shape.placement``."""
    return Shape(shape.name, shape.kind, link, shape.size, T @ shape.placement, shape.margin,
                 shape.source)


def _frame_z_to(axis: np.ndarray) -> np.ndarray:
    """A rotation (3, 3) whose z column is the unit vector ``axis``."""
    z = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


Fail = Callable[[str, str], Exception]
"""``fail(key_path, message)`` -> the exception to raise (it names file and line)."""
Number = Callable[..., float]
Vector = Callable[..., list]


SHAPE_KEYS = {"name", "type", "size", "radius", "length", "from", "to", "normal", "xyz",
              "rpy_deg", "margin", "source", "link"}


def read_shape(d: Any, path: str, *, fail: Fail, number: Number, vector: Vector,
               link: str, allow_margin: bool = False, rpy_matrix=None) -> Shape:
    """Parse one shape mapping (see the module docstring).

    ``number(d, key, path, default=..., positive=False)`` and ``vector(d, key, path, n,
    default=...)`` read typed values and raise ``fail`` errors; ``link`` is the frame the
    shape is attached to unless the mapping names one (robot file only).
    """
    if not isinstance(d, dict):
        raise fail(path, "expected a mapping with keys name, type and the shape's size")
    for k in d:
        if k not in SHAPE_KEYS or (k == "margin" and not allow_margin):
            close = difflib.get_close_matches(str(k), sorted(SHAPE_KEYS), n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise fail(f"{path}.{k}", f"unknown key{hint}")
    name = d.get("name")
    if not isinstance(name, str) or not name:
        raise fail(f"{path}.name", "expected a shape name (text)")
    kind = d.get("type")
    if kind not in KINDS:
        raise fail(f"{path}.type", f"expected one of {', '.join(KINDS)}, got {kind!r}")
    if "link" in d:
        if not isinstance(d["link"], str):
            raise fail(f"{path}.link", "expected a link name")
        link = d["link"]
    if rpy_matrix is None:
        from armplan.model.robot import rpy_matrix  # cycle: armplan.model.robot imports this module
    T = np.eye(4)
    has_ends = "from" in d or "to" in d
    if has_ends and kind not in ("capsule", "cylinder"):
        raise fail(f"{path}.{'from' if 'from' in d else 'to'}",
                   f"'from'/'to' end points are for capsules and cylinders, not a {kind}")
    if has_ends and ("xyz" in d or "rpy_deg" in d or "length" in d):
        k = next(k for k in ("xyz", "rpy_deg", "length") if k in d)
        raise fail(f"{path}.{k}", "give either 'from' and 'to' or a pose and 'length', not both")
    if not has_ends:
        xyz = vector(d, "xyz", path, 3, [0.0, 0.0, 0.0])
        rpy = vector(d, "rpy_deg", path, 3, [0.0, 0.0, 0.0])
        T[:3, :3] = rpy_matrix(*np.radians(rpy))
        T[:3, 3] = xyz
    allowed = {"box": {"size"}, "sphere": {"radius"}, "capsule": {"radius", "length"},
               "cylinder": {"radius", "length"}, "halfspace": {"normal"}}[kind]
    for k in ("size", "radius", "length", "normal"):
        if k in d and k not in allowed:
            raise fail(f"{path}.{k}", f"a {kind} has no '{k}' (it takes "
                       f"{', '.join(sorted(allowed)) or 'only a pose'})")
    if kind == "box":
        size = tuple(vector(d, "size", path, 3))
        for i, s in enumerate(size):
            if not s > 0:
                raise fail(f"{path}.size[{i}]", f"expected a positive length, got {s}")
    elif kind == "sphere":
        size = (number(d, "radius", path, positive=True),)
    elif kind in ("capsule", "cylinder"):
        r = number(d, "radius", path, positive=True)
        if has_ends:
            a = np.array(vector(d, "from", path, 3))
            b = np.array(vector(d, "to", path, 3))
            L = float(np.linalg.norm(b - a))
            if kind == "cylinder" and L <= 0:
                raise fail(f"{path}.to", "a cylinder's 'to' must differ from its 'from'")
            if L > 0:
                T[:3, :3] = _frame_z_to(b - a)
            T[:3, 3] = 0.5 * (a + b)
        else:
            L = number(d, "length", path, 0.0 if kind == "capsule" else ..., nonneg=True)
            if kind == "cylinder" and L <= 0:
                raise fail(f"{path}.length", f"expected a positive length, got {L}")
        size = (r, L)
    else:
        n = np.array(vector(d, "normal", path, 3, [0.0, 0.0, 1.0]))
        if not np.linalg.norm(n) > 1e-9:
            raise fail(f"{path}.normal", "expected a non-zero normal vector")
        T[:3, :3] = _frame_z_to(n)
        size = ()
    margin = None
    if "margin" in d:
        margin = number(d, "margin", path, nonneg=True)
    source = d.get("source", "")
    return Shape(name=name, kind=kind, link=link, size=tuple(float(s) for s in size),
                 placement=T, margin=margin, source=str(source))


@dataclass(frozen=True)
class AllowedPair:
    """A pair of the robot's shapes that is not checked, and why: ``adjacent`` (on the same
    body, or bodies joined by a joint), ``always`` (in contact in every sampled
    configuration), ``never`` (never within reach in any sampled configuration)."""

    a: str
    b: str
    reason: Literal["adjacent", "always", "never"]


@dataclass(frozen=True, eq=False)
class RobotGeometry:
    """The robot file's ``collision`` section: shapes and the allowed (unchecked) pairs.

    ``generated_by``: the command that produced ``allowed`` and its sampling figures.
    """

    shapes: tuple[Shape, ...] = ()
    allowed: tuple[AllowedPair, ...] = ()
    generated_by: str = ""
    source: str = ""

    def shape(self, name: str) -> Shape:
        for s in self.shapes:
            if s.name == name:
                return s
        raise ArgumentError(f"no shape named '{name}'")

    @property
    def allowed_set(self) -> set[frozenset[str]]:
        return {frozenset((p.a, p.b)) for p in self.allowed}
