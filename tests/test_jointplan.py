"""Tests of armplan.path.jointplan: the conservative-advancement proofs against dense sampling,
and the planned joint moves (OMPL + shortcuts + smoothing) in a joint-space world whose
clearance is known in closed form (balls and a hollow shell in q; Lipschitz constant 1 per
joint, as |d||q - c||| <= ||dq||_2 <= ||dq||_1)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from armplan.errors import PlanningError
from armplan.path import jointplan as jp

pytest.importorskip("ompl")

N = 7
LIP = np.ones(N)
LO, HI = -3.0 * np.ones(N), 3.0 * np.ones(N)
DENSE = 20000     # samples of the independent dense check
SOUND = 1e-12     # m: a proved-clear move never dips below the margin by more than rounding


def balls(centres, radii):
    C = np.atleast_2d(np.asarray(centres, float))
    R = np.asarray(radii, float)

    def clearance(Q):
        Q = np.atleast_2d(Q)
        return np.min(np.linalg.norm(Q[:, None, :] - C[None], axis=2) - R[None], axis=1)
    return clearance


def ends(x0=-2.0, x1=2.0):
    qa, qb = np.zeros(N), np.zeros(N)
    qa[0], qb[0] = x0, x1
    return qa, qb


def dense_min_segment(f, qa, qb):
    t = np.linspace(0.0, 1.0, DENSE)[:, None]
    return float(f(qa + t * (qb - qa)).min())


def test_segment_proof_is_sound_and_not_blind():
    rng = np.random.default_rng(0)
    f = balls(rng.uniform(-0.5, 0.5, (5, N)), rng.uniform(0.5, 1.0, 5))
    margin = 0.05
    QA = rng.uniform(-2.5, 2.5, (60, N))
    QB = -QA + rng.uniform(-1.5, 1.5, (60, N))      # through the middle, where the balls are
    ok, cmin = jp.segments_clear(QA, QB, f, LIP, margin, min_gap=1e-3)
    truth = np.array([dense_min_segment(f, a, b) for a, b in zip(QA, QB)])
    assert ok.any() and (~ok).any()                        # the sample has both kinds
    assert np.all(truth[ok] >= margin - SOUND)             # sound: proved => clear
    assert np.all(~ok[truth < margin])                     # colliding moves are never passed
    # refused only when the dense minimum comes within min_gap of the margin
    assert np.all(truth[~ok] < margin + 1e-3 + 1e-9)


def test_spline_proof_is_sound():
    rng = np.random.default_rng(1)
    f = balls(rng.uniform(-0.5, 0.5, (4, N)), rng.uniform(0.5, 1.0, 4))
    margin = 0.02
    seen = set()
    for k in range(8):
        pts = rng.uniform(-2.5, 2.5, (5, N))
        pts[2] *= 0.05                        # the middle point in the middle
        cs = CubicSpline(np.linspace(0, 1, 5), pts)
        ok, _ = jp.ppoly_clear(cs.x, cs.c, f, LIP, margin)
        for i in range(4):
            x = np.linspace(cs.x[i], cs.x[i + 1], 4000)
            m = float(f(cs(x)).min())
            seen.add(bool(ok[i]))
            if ok[i]:
                assert m >= margin - SOUND
            if m < margin:
                assert not ok[i]
    assert seen == {True, False}


def test_free_straight_move_is_kept_without_planning():
    f = balls([[0, 2.5] + [0] * (N - 2)], [0.2])
    qa, qb = ends()
    mv = jp.plan_joint_move(qa, qb, LO, HI, f, LIP, jp.MoveOptions())
    assert mv.straight and mv.raw.shape[0] == 0
    assert np.allclose(mv.q[0], qa) and np.allclose(mv.q[-1], qb)
    assert np.abs(np.diff(mv.q, axis=0)).max() <= 0.035 + 1e-12


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_move_around_a_ball_is_clear_smooth_and_shorter(seed):
    f = balls([np.zeros(N)], [1.0])
    qa, qb = ends()
    o = jp.MoveOptions(margin=0.05, seed=seed)
    mv = jp.plan_joint_move(qa, qb, LO, HI, f, LIP, o)
    assert not mv.straight and mv.info["smoothed"]
    assert np.array_equal(mv.q[0], qa) and np.allclose(mv.q[-1], qb, atol=1e-12)
    assert np.abs(np.diff(mv.q, axis=0)).max() <= o.max_step + 1e-12
    assert mv.length_rad < mv.raw_length_rad          # shortcutting shortened the path
    assert mv.length_rad < 1.25 * np.pi * 2.0         # within 25 % of the half great circle
    # the spline the timing stage will build through the knots (chord parametrization)
    s = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(mv.q, axis=0), axis=1))])
    cs = CubicSpline(s, mv.q)
    assert float(f(cs(np.linspace(0, s[-1], DENSE))).min()) >= o.margin
    assert mv.min_clearance >= o.margin


def test_same_seed_same_path_even_after_other_queries():
    f = balls([np.zeros(N)], [1.0])
    qa, qb = ends()
    a = jp.plan_joint_move(qa, qb, LO, HI, f, LIP, jp.MoveOptions(seed=7))
    jp.plan_joint_move(qa, qb, LO, HI, f, LIP, jp.MoveOptions(seed=8))
    b = jp.plan_joint_move(qa, qb, LO, HI, f, LIP, jp.MoveOptions(seed=7))
    assert np.array_equal(a.raw, b.raw) and np.array_equal(a.q, b.q)


def test_start_in_collision_is_refused_naming_the_move():
    f = balls([np.zeros(N)], [1.0])
    qa, qb = ends(-0.5, 2.0)
    with pytest.raises(PlanningError, match=r"waypoint 3 .*starts .*clearance .*below the margin"):
        jp.plan_joint_move(qa, qb, LO, HI, f, LIP, name="waypoint 3 (joint move)",
                           describe=lambda q: "pair hand--ball")


def test_enclosed_goal_fails_within_the_time_budget():
    def shell(Q):   # the goal sits inside a closed shell of radius 1, thickness 0.2
        r = np.linalg.norm(np.atleast_2d(Q), axis=1)
        return np.abs(r - 1.0) - 0.1
    qa, qb = ends(-2.0, 0.0)
    o = jp.MoveOptions(time_budget=0.3)
    import time
    t0 = time.perf_counter()
    # which stage the budget runs out in depends on the machine's load: OMPL's search (the
    # straight move collides and no path was found) or before it (none planned and proved)
    with pytest.raises(PlanningError, match=r"waypoint 2: (the straight joint move collides|"
                                            r"no path keeping the margin) .*time budget 0.3 s"):
        jp.plan_joint_move(qa, qb, LO, HI, shell, LIP, o, name="waypoint 2")
    assert time.perf_counter() - t0 < 0.3 + 0.5


def test_ompl_alone_returns_its_raw_path():
    f = balls([np.zeros(N)], [1.0])
    qa, qb = ends()
    raw = jp.ompl_plan(qa, qb, LO, HI, lambda q: bool(f(q)[0] >= 0.06), LIP, seconds=1.0,
                       seed=0)
    assert raw is not None and np.allclose(raw[0], qa) and np.allclose(raw[-1], qb)
    assert np.all(f(raw) >= 0.06)


def test_the_budget_bounds_the_proofs_and_smoothing_too():
    """A clearance that is slow to evaluate (10 ms a batch): OMPL finds its path at once, but
    proving, shortcutting and smoothing it would take far longer than the budget. The move is
    refused within the budget (+ one evaluation and the error's making), naming it."""
    import time

    fast = balls([np.zeros(N)], [1.0])
    calls = []

    def slow(Q):
        calls.append(len(Q))
        time.sleep(0.010)
        return fast(Q)

    qa, qb = ends()
    o = jp.MoveOptions(margin=0.05, time_budget=0.25, seed=1)
    t0 = time.perf_counter()
    with pytest.raises(PlanningError, match=r"waypoint 4 \(joint move from waypoint 3\): no "
                                            r"path keeping the margin 50.0 mm .* proved clear "
                                            r"within the time budget 0.25 s \(it ran out while"):
        jp.plan_joint_move(qa, qb, LO, HI, slow, LIP, o,
                           name="waypoint 4 (joint move from waypoint 3)",
                           is_clear=lambda q, thr: bool(fast(q[None])[0] >= thr))
    elapsed = time.perf_counter() - t0
    assert elapsed < 0.25 + 0.1, elapsed
    # the same move with the budget to finish is planned, proved and smoothed (it needs more
    # than the 0.25 s above)
    t0 = time.perf_counter()
    mv = jp.plan_joint_move(qa, qb, LO, HI, slow, LIP, jp.MoveOptions(margin=0.05, seed=1,
                                                                      time_budget=60.0),
                            is_clear=lambda q, thr: bool(fast(q[None])[0] >= thr))
    assert time.perf_counter() - t0 > 0.25 and mv.info["smoothed"]


def test_pair_subsets_give_the_same_proofs():
    """A clearance with a ``subset`` (only the pairs still to prove are evaluated after the
    first points) proves the same moves as the one evaluating every pair."""
    C = np.array([[0.0] * N, [0.5] + [1.2] + [0.0] * (N - 2), [-1.0] * N])
    R = np.array([1.9, 0.6, 0.9])

    def pairs(Q):
        Q = np.atleast_2d(Q)
        return np.linalg.norm(Q[:, None, :] - C[None], axis=2) - R[None]

    class WithSubset:
        evaluated = 0

        def __call__(self, Q):
            self.evaluated += np.atleast_2d(Q).shape[0] * len(R)
            return pairs(Q)

        def subset(self, Q, cols):
            self.evaluated += np.atleast_2d(Q).shape[0] * len(cols)
            return pairs(Q)[:, cols]

    rng = np.random.default_rng(3)
    QA, QB = rng.uniform(-2.5, 2.5, (2, 60, N))
    L = np.ones((len(R), N))
    ws = WithSubset()
    full = []
    a = jp.segments_clear(QA, QB, lambda Q: full.append(len(Q) * len(R)) or pairs(Q), L, 0.02)
    b = jp.segments_clear(QA, QB, ws, L, 0.02)
    assert np.array_equal(a[0], b[0]) and 10 < a[0].sum() < 50
    assert ws.evaluated < 0.8 * sum(full)       # fewer pair evaluations for the same proofs
    for k in np.flatnonzero(b[0]):   # and what it proves is clear (dense check)
        assert dense_min_segment(lambda Q: pairs(Q).min(axis=1), QA[k], QB[k]) >= 0.02 - SOUND
