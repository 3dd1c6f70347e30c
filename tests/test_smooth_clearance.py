"""The smooth clearance rows of armplan.collision.smooth against coal, and the free-path
optimization (timing.method optimal) keeping them: seeded random configurations of the right
chain (waist + arm) in a scene with every obstacle kind and a held object; the rows' Jacobians
against Pinocchio's witness-point Jacobians; a move whose straight joint path goes through a
ball, solved with and without the rows and checked with coal at 1 kHz."""

from __future__ import annotations

import numpy as np
import pytest

from armplan.collision.smooth import COVER_EXCESS, SQRT_EPS, SmoothClearance
from armplan.collision.validate import collision_model
from armplan.errors import InputError
from armplan.model.moving import MovingJoints
from armplan.problem.build import parse_problem

SCENE = {"name": "smooth", "chain": "right", "start": {"right_shoulder_a": -20},
         "obstacles": [
             {"name": "ball", "type": "sphere", "radius": 0.05, "xyz": [0.33, -0.25, 1.00]},
             {"name": "post", "type": "capsule", "radius": 0.03, "from": [0.45, -0.2, 0.8],
              "to": [0.45, -0.2, 1.25]},
             {"name": "crate", "type": "box", "size": [0.3, 0.2, 0.2], "xyz": [0.35, -0.35, 0.95],
              "rpy_deg": [10, 20, 30]},
             {"name": "can", "type": "cylinder", "radius": 0.06, "length": 0.3,
              "xyz": [0.3, -0.4, 1.1], "rpy_deg": [30, 0, 10]},
             {"name": "table", "type": "halfspace", "normal": [0.1, 0, 1], "xyz": [0, 0, 0.8]}],
         "held_object": {"type": "sphere", "radius": 0.04, "xyz": [0, 0, 0.05]},
         "waypoints": [{"position": [0.40, -0.25, 1.05], "segment": "joint"}]}
CONFIGS = 1000
EXACT_TOL = 1e-6  # m: the exact rows (SQRT_EPS inside the roots, coal's GJK at 1e-10)


def _smooth(doc, chain="right"):
    pb = parse_problem(doc)
    cm = collision_model(pb)
    ch = pb.robot.chain(chain)
    q_full = np.array([pb.start.get(n, 0.0) for n in pb.robot.joint_names])
    return SmoothClearance(cm, ch.joint_names, q_full), ch


@pytest.fixture(scope="module")
def scene():
    sc, ch = _smooth(SCENE)
    Q = np.random.default_rng(0).uniform(ch.lower, ch.upper, (CONFIGS, ch.n))
    return sc, ch, Q, sc.smooth(Q), sc.coal(Q)


def _covered(sc, k) -> bool:
    """Capsule (not sphere) against box or cylinder: the sphere-covered pairs."""
    kinds = {s.name: s.kind for s in sc.cm.shapes}
    p = sc.cm.pairs[k]
    ka, kb = kinds[p.a], kinds[p.b]
    return {ka, kb} & {"box", "cylinder"} != set() and "capsule" in (ka, kb)


def test_smooth_clearance_agrees_with_coal(scene):
    sc, ch, Q, S, C = scene
    assert S.shape == C.shape == (CONFIGS, len(sc.cm.pairs))
    D = S - C
    apart = C >= 0
    cov = np.array([_covered(sc, k) for k in range(C.shape[1])])
    # never above coal (a lower bound up to the root's eps): where apart, and when coal
    # reports a penetration the rows never report clearance
    assert np.all(D[apart] <= SQRT_EPS + 1e-9)
    assert np.all(S[~apart] <= SQRT_EPS)
    # within 1 mm below it: exactly for segment/sphere/half-space pairs, by the cover's
    # excess for capsules against boxes and cylinders
    assert np.all(np.abs(D[:, ~cov][apart[:, ~cov]]) <= EXACT_TOL)
    assert np.all(D[:, cov][apart[:, cov]] >= -COVER_EXCESS - 1e-9)
    # the comparison is not empty near the margin: many configurations of every kind within
    # 5 cm, and contacts of both kinds
    near = (C >= 0) & (C <= 0.05)
    assert near[:, cov].sum() >= 100 and near[:, ~cov].sum() >= 1000
    assert (~apart[:, cov]).sum() >= 50 and (~apart[:, ~cov]).sum() >= 1000
    kinds = {s.kind for s in sc.cm.obstacles} | {s.kind for s in sc.cm.held}
    assert kinds == {"sphere", "capsule", "box", "cylinder", "halfspace"}


def test_rows_gradient_matches_pinocchio_witness_jacobians(scene):
    """d(clearance)/dq of the exact rows (CasADi AD through the symbolic FK) against coal's
    witness normal times Pinocchio's point Jacobians (CollisionModel.distance_jacobian)."""
    import casadi as ca

    sc, ch, Q, S, C = scene
    cov = np.array([_covered(sc, k) for k in range(C.shape[1])])
    pairs = [k for k in range(C.shape[1]) if not cov[k] and sc.varies(k)]
    fn, owner = sc.function(pairs)
    jac = ca.Function("j", [sc.q], [ca.jacobian(fn(sc.q), sc.q)])
    one = [k for k in pairs if len(sc.pair_rows(k)) == 1]  # the row is the distance
    row = {k: int(np.flatnonzero(owner == k)[0]) for k in one}
    checked = 0
    for q in Q[:40]:
        d, G = sc.cm.distance_jacobian(sc.full(q[None])[0])
        J = np.asarray(jac(q))
        for k in one:
            if d[k] > 2e-3:
                np.testing.assert_allclose(J[row[k]], G[k, sc.cols], atol=1e-6)
                checked += 1
    assert checked >= 500


def test_box_held_near_box_obstacle_is_refused():
    doc = {**SCENE, "held_object": {"type": "box", "size": [0.05, 0.05, 0.05]}}
    sc, _ = _smooth(doc)
    names = sc.cm.pair_names
    with pytest.raises(InputError, match="no smooth clearance for a box-box pair"):
        sc.pair_rows(names.index("held_object--crate"))


def test_optimal_move_keeps_the_margin_where_the_unconstrained_one_cuts_through():
    """A minimum-time move of the right arm (5 joints, the waist at 0) whose straight joint
    path puts the hand 19 mm into a ball: without clearance rows the optimum passes inside the
    ball (as every free-path move did before), with them coal's clearance at 1 kHz keeps the
    margin. Warm-started from the straight path itself (colliding)."""
    from armplan.model.dynamics import Dynamics
    from armplan.model.kinematics import fk
    from armplan.timing import TimingLimits
    from armplan.timing.trajopt import optimize_free

    q0 = np.radians([-17, -3.9, -2.65, -70, 0])
    q1 = q0 + np.array([0.0, 0.0, -0.6, 0.0, 0.0])  # the hand swings in, 0.24 m
    doc = {"name": "t", "chain": "right_arm", "waypoints": SCENE["waypoints"]}
    ch = parse_problem(doc).robot.chain("right_arm")
    ball = fk(ch, 0.5 * (q0 + q1))[:3, 3] + [0.0, 0.0, -0.02]  # 2 cm below the hand's way
    doc["obstacles"] = [{"name": "ball", "type": "sphere", "radius": 0.03, "xyz": ball.tolist()}]
    sc, _ = _smooth(doc, "right_arm")
    dyn = Dynamics.from_robot(sc.cm.robot)
    lim = TimingLimits.of(MovingJoints.of(dyn.robot, ch))
    free = optimize_free(ch, dyn, q0, q1, limits=lim, n_intervals=8)
    assert sc.coal(free.q).min() < -0.01  # through the ball (measured -18.7 mm)
    tr = optimize_free(ch, dyn, q0, q1, limits=lim, n_intervals=8, clearance=sc)
    c = sc.coal(tr.q)
    assert c.min() >= sc.cm.margin, c.min()
    info = tr.report.extras["clearance"]
    assert "right_hand--ball" in info["active_pairs"] and info["warm_start_min_m"] < 0
    assert info["min_clearance_m"] == pytest.approx(c.min())
    np.testing.assert_allclose(tr.q[[0, -1]], [q0, q1], atol=1e-6)
    assert tr.duration <= 1.05 * free.duration  # measured: the same 0.470 s
