"""The problem file's collision keys, built into SI shapes: ``obstacles`` (named shapes in the
robot base frame), ``held_object`` (a shape in each planned hand's tool frame) and
``collision.margin``. The file models are in :mod:`armplan.problem.schema`; the shapes are
:class:`armplan.model.shapes.Shape` (what :class:`armplan.collision.CollisionModel` takes)."""

from __future__ import annotations

from typing import Any, Callable

from armplan.model.robot import Robot
from armplan.model.shapes import WORLD, Shape, read_shape
from armplan.problem.types import CollisionOptions

MAX_OBSTACLES = 200
"""At most this many obstacles in a problem (bounded work: each is checked at every sample)."""


def _readers(fail: Callable[[str, str], Exception]):
    """number/vector readers over an already schema-checked mapping (types are right; this
    only applies the defaults and the sign rules read_shape asks for)."""

    def number(d: dict, key: str, path: str, default: Any = ..., positive=False, nonneg=False):
        if key not in d:
            if default is ...:
                return _missing(fail, path, key)
            return default
        v = float(d[key])
        if positive and not v > 0:
            raise fail(f"{path}.{key}", f"expected a positive number, got {v:g}")
        if nonneg and v < 0:
            raise fail(f"{path}.{key}", f"expected a non-negative number, got {v:g}")
        return v

    def vector(d: dict, key: str, path: str, n: int, default: Any = ...):
        if key not in d:
            if default is ...:
                return _missing(fail, path, key)
            return list(default)
        return [float(x) for x in d[key]]

    return number, vector


def _missing(fail, path: str, key: str):
    raise fail(f"{path}.{key}", "missing required key")


def _dump(spec) -> dict:
    return spec.model_dump(by_alias=True, exclude_unset=True)


def build_collision(spec, robot: Robot, hands: list[str],
                    fail: Callable[[str, str], Exception]) -> CollisionOptions:
    """CollisionOptions from the ProblemFile ``spec`` for the planned ``hands`` (tool frames).

    ``fail(key_path, message)`` makes the InputError (file, line, key path)."""
    number, vector = _readers(fail)
    robot_names = {s.name for s in robot.geometry.shapes}
    if len(spec.obstacles) > MAX_OBSTACLES:
        raise fail("obstacles", f"expected at most {MAX_OBSTACLES} obstacles, got "
                   f"{len(spec.obstacles)}")
    obstacles: list[Shape] = []
    for i, o in enumerate(spec.obstacles):
        path = f"obstacles[{i}]"
        s = read_shape(_dump(o), path, fail=fail, number=number, vector=vector, link=WORLD,
                       allow_margin=True)
        if s.name in robot_names:
            raise fail(f"{path}.name", f"'{s.name}' is one of the robot's own shapes "
                       f"({', '.join(sorted(robot_names))}); give the obstacle another name")
        if any(x.name == s.name for x in obstacles):
            raise fail(f"{path}.name", f"duplicate obstacle name '{s.name}'")
        obstacles.append(s)
    held: list[Shape] = []
    if spec.held_object is not None:
        d = _dump(spec.held_object)
        d.setdefault("name", "held_object")
        base = d["name"]
        if base in robot_names or any(o.name == base for o in obstacles) or any(
                f"{base}_{h}" in robot_names for h in hands):
            raise fail("held_object.name", f"'{base}' is already the name of a shape; give "
                       "the held object another name")
        for h in hands:
            dh = dict(d, name=base if len(hands) == 1 else f"{base}_{h}")
            held.append(read_shape(dh, "held_object", fail=fail, number=number, vector=vector,
                                   link=h))
        if held[0].kind == "halfspace":
            raise fail("held_object.type", "a held object cannot be a half-space")
    return CollisionOptions(margin=spec.collision.margin, obstacles=tuple(obstacles),
                            held=tuple(held))
