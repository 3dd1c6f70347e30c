"""PyBullet contacts counted during the simulation (armplan.sim.contacts): the C and the
Python stepping loops count the same contacts at every step, a swing through the torso is
caught (the pair, and the time within 30 ms of coal's first penetration), nothing is counted
at home, and obstacles (a box, a half-space) and a held object are checked as coal checks
them."""

from __future__ import annotations

import numpy as np
import pytest

from armplan.collision import CollisionModel
from armplan.model.shapes import WORLD, Shape

pytest.importorskip("pybullet")

DT = 1e-3


def _pose(x, y, z) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def _swing(robot, T: float = 1.0):
    """The right arm swung across the chest (the upper arm into the torso), smoothstep in T s."""
    from armplan.timing.trajectory import Trajectory

    chain = robot.chain("right")
    t = np.arange(0.0, T + DT / 2, DT)
    u = t / T
    s, sd, sdd = 3 * u**2 - 2 * u**3, (6 * u - 6 * u**2) / T, (6 - 12 * u) / T**2
    q1 = np.zeros(len(chain.joint_names))
    q1[chain.joint_names.index("right_shoulder_a")] = 0.5
    q1[chain.joint_names.index("right_shoulder_b")] = -0.8
    return Trajectory(chain="right", joint_names=tuple(chain.joint_names), t=t,
                      q=s[:, None] * q1, qd=sd[:, None] * q1, qdd=sdd[:, None] * q1, tau=None,
                      s=None, method="test")


def _spec(robot, cm, held=()):
    from armplan.model.urdf import robot_urdf
    from armplan.sim.contacts import ContactSpec

    links = {h.link: 0.0 for h in held}
    return ContactSpec(robot_urdf=robot_urdf(robot, geometry=True, payload_links=links,
                                             held=list(held)),
                       cm=cm, q_start=np.zeros(robot.nq))


def test_a_swing_through_the_torso_is_counted_during_the_simulation(robot):
    from armplan.sim.config import SimConfig
    from armplan.sim.loops import c_loop_available
    from armplan.sim.simulate import simulate

    cm = CollisionModel(robot)
    traj = _swing(robot)
    spec = _spec(robot, cm)
    reports = {}
    c_built = c_loop_available(contacts=True)  # a stale build steps in Python instead
    for fast in ((True, False) if c_built else (False,)):
        rep = simulate(traj, robot, config=SimConfig(fast_loop=fast,
                                                     controllers=("computed_torque",)),
                       contacts=spec)
        r = rep.primary
        assert r.stepper == ("c" if fast else "python")
        reports[r.stepper] = r
    for r in reports.values():
        c = r.contacts
        assert c.stepper == r.stepper and c.every == 1 and c.samples == r.steps
        assert c.first is not None and "right_upper_arm" in c.first[0] and "torso" in c.first[0]
        assert c.failures and "pybullet" in c.failures[0]
        # coal on the simulated states: the first penetration within 30 ms of PyBullet's
        names = robot.joint_names
        Q = np.zeros((r.steps, robot.nq))
        for j, n in enumerate(r.arrays.joint_names):
            Q[:, names.index(n)] = r.arrays.q[:, j]
        D = cm.clearance(Q, workers=1)
        first = r.arrays.t[np.flatnonzero(D.min(axis=1) < 0)[0]]
        assert abs(c.first[1] - first) < 0.03
    if len(reports) == 2:  # the C loop's contact world counts what the Python one counts
        a, b = reports["c"].contacts.as_dict(), reports["python"].contacts.as_dict()
        a.pop("stepper"), b.pop("stepper")
        assert a == b


def test_nothing_is_counted_at_home(robot):
    from armplan.sim.contacts import query_contacts

    cm = CollisionModel(robot)
    rep = query_contacts(_spec(robot, cm), robot.joint_names, np.zeros((20, robot.nq)), DT)
    assert rep.samples == 20 and rep.contact_samples == 0 and rep.failures == []


def test_every_k_steps_checks_one_step_in_k(robot):
    import dataclasses

    from armplan.sim.contacts import query_contacts

    cm = CollisionModel(robot)
    traj = _swing(robot)
    every = query_contacts(_spec(robot, cm), traj.joint_names, traj.q, DT)
    third = query_contacts(dataclasses.replace(_spec(robot, cm), every=3), traj.joint_names,
                           traj.q, DT)
    N = traj.q.shape[0]
    assert every.samples == N and third.samples == -(-N // 3) and third.every == 3
    assert abs(3 * third.contact_samples - every.contact_samples) <= 3
    assert third.as_dict()["checked"].endswith("every 3 step(s) of 0.001 s")


def test_obstacles_and_a_held_object_are_checked(robot):
    """A box the forearm sweeps through, a table top (half-space) above the hand's start,
    and a rod in the right hand against an obstacle: PyBullet counts a contact exactly where
    coal finds the pair penetrating by more than 1 mm (and none where it is over 1 mm clear)."""
    from armplan.sim.contacts import query_contacts

    names = robot.joint_names
    t = np.linspace(0.0, 1.0, 201)
    q1 = np.zeros(robot.nq)
    q1[names.index("right_shoulder_a")] = -1.2   # the arm raised forward
    Q = t[:, None] * q1
    cm0 = CollisionModel(robot)
    hand = cm0.shape_poses(Q[-1])["right_hand"][:3, 3]
    box = Shape(name="box", kind="box", link=WORLD, size=(0.1, 0.1, 0.1),
                placement=_pose(*hand))
    table = Shape(name="table", kind="halfspace", link=WORLD, size=(),
                  placement=_pose(0, 0, 1.6))
    rod = Shape(name="rod", kind="capsule", link="right_hand", size=(0.02, 0.3),
                placement=_pose(0, 0, 0.05))
    for obstacles, held in (([box], ()), ([table], ()), ([box], (rod,))):
        cm = CollisionModel(robot, obstacles=obstacles, held=held)
        rep = query_contacts(_spec(robot, cm, held), names, Q, DT)
        D = cm.clearance(Q, workers=1)
        env = [k for k, p in enumerate(cm.pairs) if p.kind in ("environment", "held")]
        deep = D[:, env].min(axis=1) < -1e-3
        clear = D.min(axis=1) > 1e-3
        per = rep.per_pair
        assert deep.any(), (obstacles, held)
        assert rep.contact_samples >= deep.sum() and rep.contact_samples <= (~clear).sum()
        assert any(o.name in k for k in per for o in obstacles)
        if held:
            assert any("rod" in k and "box" in k for k in per)
