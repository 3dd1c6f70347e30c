"""The batch clearance routine (armplan.collision.batch): the two-process split gives the
numbers of one process, a helper that dies is replaced by this process, the minimum-only
query matches the full one, and PlanClearance's queries match the collision model's."""

from __future__ import annotations

import dataclasses
import os
import signal
import sys

import numpy as np
import pytest

from armplan.collision import CollisionModel, batch
from armplan.collision.pairs import sample_configurations

linux_fork = pytest.mark.skipif(not (sys.platform.startswith("linux") and hasattr(os, "fork")),
                                reason="the helper process is forked on Linux only")


@pytest.fixture(scope="module")
def Q(robot):
    # more than two of the helper's blocks, and an odd count (uneven halves)
    return sample_configurations(robot, 2 * 2 * batch.CHUNK + 7, 5)


@linux_fork
def test_two_processes_give_the_numbers_of_one(robot, Q):
    cm = CollisionModel(robot)
    one = cm.clearance(Q, workers=1)
    two = cm.clearance(Q, workers=2)
    assert cm._helper is not None and cm._helper.alive
    assert np.array_equal(one, two)
    pid = cm._helper.pid
    cm._helper.close()
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, os.WNOHANG)  # reaped: no zombie left


@linux_fork
def test_a_dead_helper_is_replaced_by_this_process(robot, Q):
    cm = CollisionModel(robot)
    ref = cm.clearance(Q[:batch.SPLIT_MIN], workers=1)
    cm.clearance(Q[:batch.SPLIT_MIN], workers=2)
    os.kill(cm._helper.pid, signal.SIGKILL)
    os.waitpid(cm._helper.pid, 0)
    got = cm.clearance(Q[:batch.SPLIT_MIN], workers=2)
    assert np.array_equal(got, ref)
    assert not cm._helper.alive  # and it stays off: one process from now on
    assert np.array_equal(cm.clearance(Q[:batch.SPLIT_MIN], workers=2), ref)


def test_workers_default_honours_the_environment(monkeypatch):
    monkeypatch.delenv("ARMPLAN_COLLISION_WORKERS", raising=False)
    assert batch.workers_default() == 1
    monkeypatch.setenv("ARMPLAN_COLLISION_WORKERS", "1")
    assert batch.workers_default() == 1
    monkeypatch.setenv("ARMPLAN_COLLISION_WORKERS", "2")
    assert batch.workers_default() == (2 if batch.two_cores() else 1)


def test_the_view_of_coals_results_reads_what_the_attributes_say(robot, Q):
    """The numpy view of coal's result vector is found (pin 4.1 / coal 3 here) and gives
    bit for bit what reading each pair's min_distance gives, with obstacles too."""
    from armplan.model.shapes import WORLD, Shape

    box = Shape(name="box", kind="box", link=WORLD, size=(0.3, 0.3, 0.3),
                placement=np.array([[1, 0, 0, 0.45], [0, 1, 0, -0.3], [0, 0, 1, 1.0],
                                    [0, 0, 0, 1.0]]))
    for obstacles in ((), (box,)):
        fast, slow = CollisionModel(robot, obstacles=obstacles), CollisionModel(robot,
                                                                               obstacles=obstacles)
        slow._view = None  # no view: the attributes, one by one
        a = fast.clearance(Q[:300], workers=1)
        assert fast._view is not None and fast._view.shape == (len(fast.pairs),)
        b = slow.clearance(Q[:300], workers=1)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)  # GJK's warm start (box pairs)
        if not obstacles:
            assert np.array_equal(a, b)


def test_smallest_is_the_minimum_of_every_pair(robot, Q):
    cm = CollisionModel(robot)
    D = cm.clearance(Q[:500], workers=1)
    idx, d = cm.smallest(Q[:500])
    assert np.array_equal(d, D.min(axis=1))
    assert np.array_equal(D[np.arange(500), idx], d)


def test_plan_clearance_uses_the_same_numbers(robot, Q):
    from armplan.model.shapes import WORLD, Shape
    from armplan.path.clearance import PlanClearance

    box = Shape(name="box", kind="box", link=WORLD, size=(0.3, 0.3, 0.3),
                placement=np.array([[1, 0, 0, 0.45], [0, 1, 0, -0.3], [0, 0, 1, 1.0],
                                    [0, 0, 0, 1.0]]))
    for margins in (None, 0.03):  # one margin for all pairs (argmin path), and an override
        obst = [box] if margins is None else [dataclasses.replace(box, margin=margins)]
        cm = CollisionModel(robot, obstacles=obst)
        chain = robot.chain("right")
        pc = PlanClearance(cm, chain.joint_names, np.zeros(robot.nq))
        Qc = Q[:400, pc.cols]
        full = pc.model.clearance(pc.full(Qc), workers=1)
        # box-capsule distances go through GJK, whose answer depends on the previous query
        # by ~1e-16 m (capsule and sphere pairs are closed forms: exact)
        np.testing.assert_allclose(pc.distances(Qc), full, rtol=0, atol=1e-12)
        want = pc.margin + (full - pc.pair_margins).min(axis=1)
        assert pc._uniform == (margins is None)
        np.testing.assert_allclose(pc(Qc), want, rtol=0, atol=1e-12)
        one = np.concatenate([pc(q[None]) for q in Qc[:50]])  # one state per call
        np.testing.assert_allclose(one, want[:50], rtol=0, atol=1e-12)
