"""armplan.collision.startclear: the coal-free proof that a problem's waypoints pass
refuse_colliding_waypoints must hold only where coal's checks pass, and use the collision
model's pairs, bodies and poses."""

from __future__ import annotations

import coal
import numpy as np
import pytest

from armplan.collision import CollisionModel, coal_geometry
from armplan.collision.startclear import (AXIS_STEP_M, checked_self_pairs, link_frames,
                                          point_distance, shape_distance, waypoints_clear)
from armplan.collision.validate import collision_model, refuse_colliding_waypoints
from armplan.errors import ArmplanError, PlanningError
from armplan.model.shapes import Shape
from armplan.problem import parse_problem

CLOSED_FORM_TOL_M = 1e-9
"""The closed forms against coal's distances (capsules, spheres, half-spaces)."""


def _random_q(robot, rng) -> np.ndarray:
    lo = np.array([r.limits.lower for r in robot.joint_rows])
    hi = np.array([r.limits.upper for r in robot.joint_rows])
    return rng.uniform(lo, hi)


def test_frames_pairs_and_bodies_are_the_collision_models(robot):
    cm = CollisionModel(robot)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = _random_q(robot, rng)
        frames, moving = link_frames(robot, q)
        poses = cm.shape_poses(q)
        for s in robot.geometry.shapes:
            assert np.abs(frames[s.link] @ s.placement - poses[s.name]).max() < 1e-12
    assert {s.name: tuple(sorted(moving[s.link])) for s in robot.geometry.shapes} == {
        s.name: cm.moving_joints[s.name] for s in robot.geometry.shapes}
    mine = [frozenset((a.name, b.name)) for a, b in checked_self_pairs(robot, moving)]
    assert len(mine) == len(set(mine)) == len(cm.pairs)
    assert set(mine) == {frozenset((p.a, p.b)) for p in cm.pairs}


def _shape(kind: str, rng, i: int) -> Shape:
    size = {"capsule": (rng.uniform(0.01, 0.1), rng.choice([0.0, rng.uniform(0.0, 0.4)])),
            "sphere": (rng.uniform(0.01, 0.1),), "halfspace": ()}[kind]
    return Shape(f"s{i}", kind, "base_link", tuple(float(x) for x in size))


def _pose(rng, parallel_to: np.ndarray | None = None) -> np.ndarray:
    A = rng.normal(size=(3, 3))
    R, _ = np.linalg.qr(A)
    R *= np.sign(np.linalg.det(R))
    if parallel_to is not None:
        R = parallel_to[:3, :3]
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = rng.uniform(-0.3, 0.3, 3)
    return T


def _coal(a: Shape, Ta, b: Shape, Tb) -> float:
    req = coal.DistanceRequest()
    req.gjk_tolerance = req.epa_tolerance = 1e-10  # as the collision model asks (boxes: GJK)
    return coal.distance(coal_geometry(a), coal.Transform3s(Ta[:3, :3], Ta[:3, 3]),
                         coal_geometry(b), coal.Transform3s(Tb[:3, :3], Tb[:3, 3]),
                         req, coal.DistanceResult())


@pytest.mark.parametrize("kinds", [("capsule", "capsule"), ("capsule", "sphere"),
                                   ("sphere", "sphere"), ("halfspace", "capsule"),
                                   ("sphere", "halfspace")])
def test_closed_forms_equal_coal(kinds):
    """Random poses, overlapping or not, parallel capsules and zero-length ones included."""
    rng = np.random.default_rng(11)
    for k in range(300):
        a, b = _shape(kinds[0], rng, 0), _shape(kinds[1], rng, 1)
        Ta = _pose(rng)
        Tb = _pose(rng, parallel_to=Ta if k % 5 == 0 else None)
        d = shape_distance(a, Ta, b, Tb)
        assert d == pytest.approx(_coal(a, Ta, b, Tb), abs=CLOSED_FORM_TOL_M)
        p = rng.uniform(-0.4, 0.4, 3)
        dot = Shape("dot", "sphere", "base_link", (1e-12,))
        Tp = np.eye(4)
        Tp[:3, 3] = p
        assert point_distance(p, a, Ta) == pytest.approx(_coal(a, Ta, dot, Tp),
                                                          abs=CLOSED_FORM_TOL_M)


@pytest.mark.parametrize("solid", ["box", "cylinder"])
@pytest.mark.parametrize("other", ["capsule", "sphere"])
def test_solid_bounds_hold_against_coal(solid, other):
    """A box or a cylinder against a capsule or sphere: a lower bound of coal's distance within
    AXIS_STEP_M / 2 of it where they do not overlap, never positive where they do; a point's
    distance to either is exact."""
    rng = np.random.default_rng(13)
    near = 0
    for k in range(300):
        size = ((rng.uniform(0.02, 0.5, 3)) if solid == "box" else
                (rng.uniform(0.02, 0.2), rng.uniform(0.02, 0.5)))
        a = Shape("o", solid, "world", tuple(float(x) for x in size))
        b = _shape(other, rng, 1)
        Ta, Tb = _pose(rng), _pose(rng)
        bound, exact = shape_distance(a, Ta, b, Tb), _coal(a, Ta, b, Tb)
        assert bound == shape_distance(b, Tb, a, Ta)
        if exact > 0:
            assert exact - AXIS_STEP_M / 2 - CLOSED_FORM_TOL_M <= bound
            assert bound <= exact + CLOSED_FORM_TOL_M
            near += exact < 0.05
        else:  # overlapping: never a positive distance
            assert bound <= CLOSED_FORM_TOL_M
        p = rng.uniform(-0.5, 0.5, 3)
        dot = Shape("dot", "sphere", "world", (1e-12,))
        Tp = np.eye(4)
        Tp[:3, 3] = p
        assert point_distance(p, a, Ta) == pytest.approx(_coal(a, Ta, dot, Tp), abs=1e-8)
    assert near >= 10


def _verdicts(problem) -> tuple[bool, bool]:
    """(proved without coal, passes coal's checks)."""
    proved = waypoints_clear(problem)
    try:
        refuse_colliding_waypoints(problem, collision_model(problem))
        return proved, True
    except PlanningError:
        return proved, False


def test_proved_only_where_coal_passes():
    """Random starts (some with an arm in the torso) and waypoints around and inside the
    body, one hand and both: every problem proved clear passes coal's checks, and both
    verdicts occur."""
    rng = np.random.default_rng(5)
    seen = {(True, True): 0, (False, True): 0, (False, False): 0}
    for k in range(240):
        start = {"right_shoulder_a": float(rng.uniform(-40, 10)),
                 "right_elbow_b": float(rng.uniform(-90, 0)),
                 "left_shoulder_a": float(rng.uniform(-10, 40)),
                 "waist_w1": float(rng.uniform(-20, 20))}
        wp = lambda: {"position": rng.uniform([-0.1, -0.5, 0.7], [0.5, 0.5, 1.6]).tolist()}
        obstacles = [
            {"name": f"o{i}", "type": str(rng.choice(["box", "cylinder", "sphere", "capsule"])),
             "xyz": rng.uniform([0.1, -0.5, 0.6], [0.7, 0.5, 1.5]).tolist(),
             "rpy_deg": rng.uniform(-90, 90, 3).tolist(),
             "size": rng.uniform(0.02, 0.3, 3).tolist(),
             "radius": float(rng.uniform(0.02, 0.1)), "length": float(rng.uniform(0.0, 0.3))}
            for i in range(int(rng.integers(0, 3)))]
        for o in obstacles:  # each kind's own keys
            for key in {"box": ("radius", "length"), "sphere": ("size", "length", "rpy_deg"),
                        "capsule": ("size",), "cylinder": ("size",)}[o["type"]]:
                o.pop(key)
        if k % 4 == 3:
            doc = {"hands": "both", "start": start,
                   "waypoints": {"right": [wp()], "left": [wp()]}}
            if rng.random() < 0.5:
                doc["waypoints"]["left"] = [dict(doc["waypoints"]["right"][0])]
        else:
            side = "right" if k % 2 else "left"
            doc = {"chain": side, "waypoints": [wp(), wp()],
                   "start": {n: v for n, v in start.items() if not n.startswith(
                       "left" if side == "right" else "right")}}
        if obstacles:
            doc["obstacles"] = obstacles
        try:
            problem = parse_problem(doc, None, f"<random {k}>")
        except ArmplanError:
            continue
        v = _verdicts(problem)
        assert v != (True, False), f"proved clear but coal refuses: {doc}"
        seen[v] += 1
    assert all(n >= 5 for n in seen.values()), seen


def test_held_objects_go_to_coal():
    base = {"waypoints": [{"position": [0.4, -0.25, 1.05]}],
            "obstacles": [{"name": "ball", "type": "sphere", "radius": 0.05,
                           "xyz": [0.8, 0.0, 1.0]}]}
    assert waypoints_clear(parse_problem(base, None, "<t>"))
    held = {**base, "held_object": {"type": "sphere", "radius": 0.03}}
    assert not waypoints_clear(parse_problem(held, None, "<t>"))
