"""The collision model: shapes from the robot file, coal distances against independent closed
forms, witness points and Jacobians, and the allowed-pair list."""

from __future__ import annotations

import numpy as np
import pytest

from armplan.collision import CollisionModel
from armplan.collision.pairs import allowed_pairs, sample_configurations
from armplan.model.shapes import WORLD, Shape

CLOSED_FORM_TOL_M = 1e-9
"""coal against the numpy closed forms (capsule-capsule, sphere-box)."""
MARGIN_M = 0.01


@pytest.fixture(scope="module")
def cm(robot):
    return CollisionModel(robot)


def _pose(rng) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=int(rng.integers(1 << 31))).as_matrix()
    T[:3, 3] = rng.uniform([0.2, -0.6, 0.6], [0.8, 0.6, 1.6])
    return T


def _segment_distance(p0, p1, q0, q1) -> float:
    """min |P(s) - Q(t)| over s, t in [0, 1]: the interior stationary point of the convex
    quadratic if it lies inside, else the best of the four clamped edges."""
    u, v, w = p1 - p0, q1 - q0, p0 - q0
    a, b, c, d, e = u @ u, u @ v, v @ v, u @ w, v @ w

    def f(s, t):
        return float(np.linalg.norm(w + s * u - t * v))

    cands = []
    den = a * c - b * b
    if den > 1e-14:
        s, t = (b * e - c * d) / den, (a * e - b * d) / den
        if 0 <= s <= 1 and 0 <= t <= 1:
            cands.append(f(s, t))
    for s in (0.0, 1.0):  # t free, s fixed
        t = np.clip((e + s * b) / c, 0, 1) if c > 0 else 0.0
        cands.append(f(s, t))
    for t in (0.0, 1.0):
        s = np.clip((t * b - d) / a, 0, 1) if a > 0 else 0.0
        cands.append(f(s, t))
    return min(cands)


def _axis_ends(T, length):
    z = T[:3, 2] * length / 2
    return T[:3, 3] - z, T[:3, 3] + z


def test_shapes_end_at_the_fingertips(robot):
    """The hand's capsule reaches the tool frame origin and no farther (a reach is checked to
    its end)."""
    for side in ("right", "left"):
        s = robot.geometry.shape(f"{side}_hand")
        assert s.link == f"{side}_hand"
        tip = s.placement[:3, 3] + s.placement[:3, 2] * (s.length / 2) + s.placement[:3, 2] * s.radius
        np.testing.assert_allclose(tip, 0.0, atol=1e-12)


def test_home_keeps_the_margin(robot, cm):
    c = cm.clearance(np.zeros(robot.nq))
    assert c.min() > MARGIN_M, cm.pair_names[int(np.argmin(c))]


def test_capsule_capsule_against_closed_form(robot):
    """A capsule held in the hand against 20 capsule obstacles, 5 hand shapes x 3 arm
    configurations: coal's signed distance equals the segment distance minus both radii."""
    rng = np.random.default_rng(3)
    worst, n = 0.0, 0
    for _ in range(5):
        held = Shape("held", "capsule", "right_hand", (rng.uniform(0.01, 0.08),
                                                       rng.uniform(0.0, 0.3)), _small_pose(rng))
        obst = [Shape(f"o{i}", "capsule", WORLD, (rng.uniform(0.01, 0.2), rng.uniform(0.0, 0.5)),
                      _pose(rng)) for i in range(20)]
        cm = CollisionModel(robot, obstacles=obst, held=[held],
                            pairs=[("held", o.name) for o in obst])
        assert len(cm.pairs) == 20
        for q in sample_configurations(robot, 3, int(rng.integers(1000))):
            d = cm.clearance(q)
            Th = cm.shape_poses(q)["held"]
            for k, o in enumerate(obst):
                ref = _segment_distance(*_axis_ends(Th, held.length),
                                        *_axis_ends(o.placement, o.length))
                ref -= held.radius + o.radius
                worst = max(worst, abs(d[k] - ref))
                n += ref < 0
    assert n > 2  # overlapping cases were exercised
    assert worst < CLOSED_FORM_TOL_M


def _small_pose(rng) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=int(rng.integers(1 << 31))).as_matrix()
    T[:3, 3] = rng.uniform(-0.1, 0.1, 3)
    return T


def test_sphere_box_against_closed_form(robot):
    """Signed distance of a sphere (held) and boxes (obstacles), separated or overlapping,
    with the sphere's centre outside or inside the box."""
    rng = np.random.default_rng(4)
    worst, inside, overlap = 0.0, 0, 0
    for _ in range(4):
        r = rng.uniform(0.02, 0.1)
        held = Shape("ball", "sphere", "right_hand", (r,), _small_pose(rng))
        boxes = [Shape(f"b{i}", "box", WORLD, tuple(rng.uniform(0.05, 0.8, 3)), _pose(rng))
                 for i in range(25)]
        cm = CollisionModel(robot, obstacles=boxes, held=[held],
                            pairs=[("ball", b.name) for b in boxes])
        for q in sample_configurations(robot, 4, int(rng.integers(1000))):
            d = cm.clearance(q)
            centre = np.append(cm.shape_poses(q)["ball"][:3, 3], 1.0)
            for k, b in enumerate(boxes):
                c = (np.linalg.inv(b.placement) @ centre)[:3]
                h = np.array(b.size) / 2
                if np.all(np.abs(c) <= h):
                    ref = -np.min(h - np.abs(c)) - r
                    inside += 1
                else:
                    ref = np.linalg.norm(c - np.clip(c, -h, h)) - r
                overlap += ref < 0
                worst = max(worst, abs(d[k] - ref))
    assert inside > 0 and overlap > inside
    assert worst < CLOSED_FORM_TOL_M


def test_batch_equals_single_and_witness_points(robot, cm):
    Q = sample_configurations(robot, 40, 7)
    D = cm.clearance(Q)
    assert D.shape == (40, len(cm.pairs))
    for k in (0, 13, 39):
        np.testing.assert_array_equal(cm.clearance(Q[k]), D[k])
        for pd in cm.distances(Q[k]):
            gap = np.linalg.norm(pd.point_b - pd.point_a)
            assert abs(gap - abs(pd.distance)) < 1e-9
            if pd.distance > 1e-6:
                np.testing.assert_allclose(pd.normal * gap, pd.point_b - pd.point_a, atol=1e-9)
            assert pd.joint_a == cm.joint_of(pd.pair.a)


def test_distance_jacobian_matches_finite_differences(robot, cm):
    Q = sample_configurations(robot, 400, 11)
    Q = Q[cm.clearance(Q).min(axis=1) > 0.02][:6]
    h = 1e-6
    for q in Q:
        d, G = cm.distance_jacobian(q)
        for j in range(robot.nq):
            e = np.zeros(robot.nq)
            e[j] = h
            fd = (cm.clearance(q + e) - cm.clearance(q - e)) / (2 * h)
            np.testing.assert_allclose(G[:, j], fd, atol=1e-6)


def test_allowed_pairs_are_what_the_command_makes(robot):
    """The committed list is the output of the command named in the file."""
    geo = robot.geometry
    assert "--samples 20000 --seed 0" in geo.generated_by
    study = allowed_pairs(robot, samples=20000, seed=0)
    assert {(p.a, p.b, p.reason) for p in study.allowed} == {(p.a, p.b, p.reason)
                                                             for p in geo.allowed}


def test_no_excluded_pair_comes_within_the_margin(robot):
    """Every allowed pair that is not adjacent stays farther than the margin anywhere in the
    joint limits: 100,000 fresh uniform samples, then a bounded local minimization of the
    pair's distance from its 5 closest samples."""
    from scipy.optimize import minimize

    excluded = [(p.a, p.b) for p in robot.geometry.allowed if p.reason != "adjacent"]
    cm = CollisionModel(robot, include_allowed=True, pairs=excluded)
    assert len(cm.pairs) == len(excluded)
    Q = sample_configurations(robot, 100_000, 12345)
    D = cm.clearance(Q)
    lo = np.array([r.limits.lower for r in robot.joint_rows])
    hi = np.array([r.limits.upper for r in robot.joint_rows])
    for k, p in enumerate(cm.pairs):
        best = float(D[:, k].min())
        for i in np.argsort(D[:, k])[:5]:
            def f(q):
                d, G = cm.distance_jacobian(q)
                return d[k], G[k]
            res = minimize(f, Q[i], jac=True, method="L-BFGS-B", bounds=list(zip(lo, hi)),
                           options={"maxiter": 200})
            best = min(best, float(res.fun))
        assert best > MARGIN_M, (p.name, best)


def test_coal_agrees_with_pybullet_on_random_configurations(robot, cm):
    """The same shapes at the same poses in PyBullet (getClosestPoints): every checked pair's
    distance on 40 seeded random configurations agrees to 1e-6 m where the shapes are apart
    (Bullet's penetration depths come from its own EPA and are compared to 1 mm)."""
    pytest.importorskip("pybullet")
    from armplan_cli.bench_collision import pybullet_clearance

    Q = sample_configurations(robot, 40, 21)
    D = cm.clearance(Q)
    Dp, _ = pybullet_clearance(cm, Q)
    assert not np.isnan(Dp).any()
    apart = D > 0
    assert apart.sum() > 100 and (~apart).sum() > 10
    assert np.abs(Dp - D)[apart].max() < 1e-6
    assert np.abs(Dp - D)[~apart].max() < 1e-3
