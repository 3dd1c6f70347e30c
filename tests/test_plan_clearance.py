"""armplan.path.clearance.PlanClearance: the collision model seen from the planned joints.
Checked against the collision model itself (same distances for the kept pairs, the dropped
pairs constant), central differences (gradient rows) and random steps (the Lipschitz bound
per pair is never exceeded)."""

from __future__ import annotations

import numpy as np
import pytest

from armplan.collision import CollisionModel
from armplan.model.shapes import Shape
from armplan.path.clearance import PlanClearance, rank_solutions

GRAD_TOL = 1e-6       # m/rad, central differences with h = 1e-6 on smooth capsule distances


@pytest.fixture(scope="module")
def scene(robot):
    T = np.eye(4)
    T[:3, 3] = [0.45, -0.3, 1.0]
    ball = Shape("ball", "sphere", "world", (0.06,), T)
    T2 = np.eye(4)
    T2[:3, 3] = [0.35, 0.1, 0.9]
    box = Shape("box", "box", "world", (0.1, 0.2, 0.05), T2)
    cm = CollisionModel(robot, obstacles=[ball, box], margin=0.01)
    chain = robot.chain("right")
    return cm, chain, PlanClearance(cm, chain.joint_names, np.zeros(robot.nq))


def test_kept_pairs_match_the_model_and_dropped_ones_never_change(scene, robot):
    cm, chain, pc = scene
    rng = np.random.default_rng(0)
    Q = rng.uniform(chain.lower, chain.upper, (50, chain.n))
    full = cm.clearance(pc.full(Q))
    names = cm.pair_names
    kept = [names.index(n) for n in pc.names]
    assert np.allclose(pc.distances(Q), full[:, kept], atol=1e-12, rtol=0)
    dropped = [i for i in range(len(names)) if i not in kept]
    assert dropped and np.ptp(full[:, dropped], axis=0).max() < 1e-12
    assert np.allclose(pc(Q), 0.01 + (full[:, kept] - cm.margins[kept]).min(axis=1))


def test_gradient_rows_match_central_differences(scene):
    cm, chain, pc = scene
    rng = np.random.default_rng(1)
    n_checked = 0
    for q in rng.uniform(chain.lower, chain.upper, (15, chain.n)):
        e, G = pc.rows(q)
        h = 1e-6
        F = np.array([(pc.excess(q + h * d)[0] - pc.excess(q - h * d)[0]) / (2 * h)
                      for d in np.eye(chain.n)]).T
        ok = e > 1e-3            # separated pairs: smooth distance (inside, EPA's normal)
        assert np.abs(G[ok] - F[ok]).max() < GRAD_TOL
        n_checked += int(ok.sum())
    assert n_checked > 100


def test_lipschitz_bound_holds_per_pair(scene, robot):
    cm, chain, pc = scene
    rng = np.random.default_rng(2)
    Q = rng.uniform(chain.lower, chain.upper, (400, chain.n))
    dQ = rng.normal(0.0, 0.02, Q.shape)
    dd = np.abs(pc.distances(Q + dQ) - pc.distances(Q))
    bound = np.abs(dQ) @ pc.pair_lipschitz.T
    assert np.all(dd <= bound + 1e-12)
    assert np.all(pc.lipschitz >= pc.pair_lipschitz.max(axis=0))
    assert (dd / np.maximum(bound, 1e-12)).max() > 0.2          # not uselessly loose
    # one joint at a time (the first offset counts only across a joint's axis; a shape on
    # the joint's own body by its farthest point from the axis): each joint's bound holds
    for i in range(chain.n):
        dq = np.zeros_like(Q)
        dq[:, i] = rng.uniform(-0.05, 0.05, len(Q))
        dd = np.abs(pc.distances(Q + dq) - pc.distances(Q))
        bound = np.abs(dq[:, i])[:, None] * pc.pair_lipschitz[None, :, i]
        assert np.all(dd <= bound + 1e-12), i
    # the wrist spins the forearm and hand capsules about their own axes: their radius
    k = pc.names.index("right_hand--ball")
    assert pc.pair_lipschitz[k, -1] == pytest.approx(robot.geometry.shape("right_hand").size[0])


def test_rank_solutions_prefers_margin_then_clearance_then_nearness():
    Q = np.array([[0.0], [0.1], [0.2], [1.0]])
    c = np.array([0.005, 0.02, 0.2, 0.3])     # m; margin 0.01, cap 0.05 above it
    order = rank_solutions(Q, c, np.array([0.0]), 0.01)
    # 0.2 and 0.3 are both "clear enough" (capped): the nearer (0.2 rad) first; 0.005 last
    assert list(order) == [2, 3, 1, 0]


def test_the_fast_proof_clearance_proves_what_the_plain_one_does_and_soundly(scene):
    """``proof_clearance`` (pairs switched off once proved, one configuration a step in plain
    Python) proves the same straight moves and spline pieces as ``pairwise`` (every pair,
    batched); ``subset``/``stepper`` give coal's distances of the pairs asked; what is proved
    keeps the margin at 2,000 points of every move; ``is_clear`` agrees with the clearance."""
    from armplan.path.jointplan import ppoly_clear, segments_clear

    cm, chain, pc = scene
    rng = np.random.default_rng(5)
    Q = rng.uniform(chain.lower, chain.upper, (40, chain.n))
    cols = np.array([0, 3, len(pc.pairs) - 1])
    assert np.array_equal(pc.pairwise_subset(Q[:5], cols), pc.pairwise(Q[:5])[:, cols])
    f = pc.proof_clearance.stepper(cols)
    assert np.array_equal(np.array([f(q) for q in Q[:5]]), pc.pairwise(Q[:5])[:, cols])
    assert np.allclose(pc.distances(Q[:5]), cm.clearance(pc.full(Q[:5]))[:, [
        cm.pair_names.index(n) for n in pc.names]], atol=1e-12)   # all pairs on again
    assert [pc.is_clear(q, 0.02) for q in Q] == list(pc(Q) >= 0.02)
    QA = Q[pc(Q) >= 0.02]
    QB = QA[::-1] + rng.normal(0.0, 0.3, QA.shape)
    QB = np.clip(QB, chain.lower, chain.upper)
    a = segments_clear(QA, QB, pc.pairwise, pc.pair_lipschitz, 0.01)
    b = segments_clear(QA, QB, pc.proof_clearance, pc.pair_lipschitz, 0.01)
    assert np.array_equal(a[0], b[0]) and 0 < b[0].sum() < len(QA)
    t = np.linspace(0.0, 1.0, 2000)[:, None]
    for k in np.flatnonzero(b[0]):
        assert pc(QA[k] + t * (QB[k] - QA[k])).min() >= 0.01 - 1e-12
    # a cubic piece per move (a bulge across it): the same answers both ways
    breaks = np.arange(len(QA) + 1, dtype=float)
    c = np.zeros((4, len(QA), chain.n))
    c[1] = -0.3 * rng.normal(size=(len(QA), chain.n))
    c[2] = QB - QA - c[1]
    c[3] = QA
    pa = ppoly_clear(breaks, c, pc.pairwise, pc.pair_lipschitz, 0.01)
    pb = ppoly_clear(breaks, c, pc.proof_clearance, pc.pair_lipschitz, 0.01)
    assert np.array_equal(pa[0], pb[0]) and pb[0].any()
