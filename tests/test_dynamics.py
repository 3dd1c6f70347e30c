"""Pinocchio dynamics against PyBullet's, on the same URDF, and against itself.

PyBullet's calculateMassMatrix / calculateInverseDynamics take Python lists (numpy arrays
crashed the process) and count only movable joints, in PyBullet's joint-index order, which
includes fixed joints; states are mapped by joint name.
"""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from armplan.sim.control import JointModel
from armplan.model.dynamics import Dynamics
from armplan.sim.world import PyBulletWorld, compact_urdf

AGREE = 1e-8          # Pinocchio vs PyBullet, kg m^2 and N m
SELF = 1e-9           # identities inside Pinocchio
N_STATES = 15




def _random_state(rng, robot, n=None):
    lo = np.array([r.limits.lower for r in robot.joint_rows])
    hi = np.array([r.limits.upper for r in robot.joint_rows])
    q = rng.uniform(lo, hi)
    return q, rng.uniform(-2, 2, q.shape), rng.uniform(-10, 10, q.shape)


def _pb_check(urdf: str, names: tuple[str, ...], mass, rnea, rng, robot, to_model):
    """Worst M and ID differences between PyBullet on ``urdf`` and the given functions."""
    w = PyBulletWorld(urdf, names)
    try:
        pos = {j: i for i, j in enumerate(w.movable)}
        dof = [pos[j] for j in w.joint_index]  # model joint i -> PyBullet dof index
        nd = len(w.movable)
        assert nd == len(names)
        worst_m = worst_id = 0.0
        for _ in range(N_STATES):
            q, v, a = (to_model(x) for x in _random_state(rng, robot))
            qb, vb, ab = np.zeros(nd), np.zeros(nd), np.zeros(nd)
            qb[dof], vb[dof], ab[dof] = q, v, a
            Mb = np.array(p.calculateMassMatrix(w.body, qb.tolist(), physicsClientId=w.cid))
            tb = np.array(p.calculateInverseDynamics(w.body, qb.tolist(), vb.tolist(),
                                                     ab.tolist(), physicsClientId=w.cid))
            worst_m = max(worst_m, np.max(np.abs(Mb[np.ix_(dof, dof)] - mass(q))))
            worst_id = max(worst_id, np.max(np.abs(tb[dof] - rnea(q, v, a))))
        return worst_m, worst_id
    finally:
        w.close()


def test_pybullet_agrees_on_armplan_urdf(robot, dyn):
    """The URDF from armplan.model.urdf (fixed joints included) in PyBullet vs Pinocchio."""
    rng = np.random.default_rng(1)
    names = tuple(robot.joint_names)
    wm, wi = _pb_check(dyn.urdf, names, lambda q: dyn.mass_matrix(None, q),
                       lambda q, v, a: dyn.inverse_dynamics(None, q, v, a, with_friction=False),
                       rng, robot, lambda x: x)
    assert wm < AGREE and wi < AGREE, (wm, wi)


@pytest.mark.parametrize("variant", ["nominal", "mismatch", "locked"])
def test_pybullet_agrees_on_compact_urdf(robot, variant):
    """The one-link-per-joint body the simulation loads, for the plant variants it uses."""
    rng = np.random.default_rng(2)
    if variant == "mismatch":
        d = Dynamics.from_robot(robot, mass_scale={"right_wrist_a": 1.2, "right_hand": 1.3},
                                payload={"right_hand": 0.7})
    else:
        d = Dynamics.from_robot(robot)
    chain = robot.chain("right")
    locked = ({j: 0.3 for j in robot.joint_names if j not in chain.joint_names}
              if variant == "locked" else {})
    jm = JointModel.from_dynamics(d, locked)
    order = [robot.joint_names.index(j) for j in jm.joint_names]
    wm, wi = _pb_check(compact_urdf(jm, robot), jm.joint_names, jm.mass_matrix, jm.rnea,
                       rng, robot, lambda x: x[order])
    assert wm < AGREE and wi < AGREE, (wm, wi)


def test_locked_model_is_the_sub_block(robot, dyn):
    """Welding joints at q_l gives M, V+G of the free joints as the full model there."""
    rng = np.random.default_rng(3)
    chain = robot.chain("right")
    q, v, a = _random_state(rng, robot)
    locked = {j: float(q[i]) for i, j in enumerate(robot.joint_names)
              if j not in chain.joint_names}
    jm = JointModel.from_dynamics(dyn, locked)
    assert jm.joint_names == tuple(chain.joint_names)
    idx = list(chain.joint_index)
    vf = np.zeros_like(v)
    vf[idx] = v[idx]
    af = np.zeros_like(a)
    af[idx] = a[idx]
    full = dyn.inverse_dynamics(None, q, vf, af, with_friction=False)[idx]
    assert np.allclose(jm.rnea(q[idx], v[idx], a[idx]), full, atol=SELF)
    assert np.allclose(jm.mass_matrix(q[idx]), dyn.mass_matrix(None, q)[np.ix_(idx, idx)],
                       atol=SELF)


def test_rnea_is_mass_matrix_times_acceleration_plus_nonlinear(robot, dyn):
    """alpha tau' + beta evaluated by one RNEA pass equals M tau' + V + G (eq 24-25)."""
    rng = np.random.default_rng(4)
    jm = JointModel.from_dynamics(dyn)
    for _ in range(5):
        q, v, a = _random_state(rng, robot)
        assert np.allclose(jm.rnea(q, v, a), jm.mass_matrix(q) @ a + jm.nonlinear(q, v),
                           atol=SELF)
        assert np.allclose(jm.nonlinear(q, np.zeros_like(v)), jm.gravity(q), atol=SELF)


def test_forward_inverse_roundtrip_with_friction(robot, dyn):
    rng = np.random.default_rng(5)
    chain = robot.chain("right")
    for _ in range(5):
        q = rng.uniform(chain.lower, chain.upper)
        v = rng.uniform(-2, 2, chain.n)
        a = rng.uniform(-10, 10, chain.n)
        tau = dyn.inverse_dynamics(chain, q, v, a)
        assert np.allclose(dyn.forward_dynamics(chain, q, v, tau), a, atol=1e-7)


def test_friction_is_odd_smooth_and_bounded(robot, dyn):
    chain = robot.chain("right")
    v = np.linspace(-1, 1, 7)[:, None] * np.ones(chain.n)
    f = np.array([dyn.friction(chain, x) for x in v])
    assert np.allclose(f, -f[::-1], atol=1e-15)
    fv = np.array([r.friction.viscous for r in chain.joint_rows])
    fc = np.array([r.friction.coulomb for r in chain.joint_rows])
    assert np.all(np.abs(dyn.friction(chain, 1e3 * np.ones(chain.n)) - (1e3 * fv + fc)) < 1e-9)
    assert np.all(dyn.friction(chain, np.zeros(chain.n)) == 0)


def test_pybullet_step_is_pinocchio_forward_dynamics(robot, dyn):
    """One PyBullet step from a random state, no torque: v1 = v0 + dt ABA(q0, v0, 0) and
    q1 = q0 + dt v1 (semi-implicit Euler), i.e. damping off and gravity as in Pinocchio."""
    import pinocchio as pin

    rng = np.random.default_rng(6)
    jm = JointModel.from_dynamics(dyn)
    w = PyBulletWorld(compact_urdf(jm, robot), jm.joint_names, dt=1e-3)
    try:
        order = [robot.joint_names.index(j) for j in jm.joint_names]
        q0, v0, _ = (x[order] for x in _random_state(rng, robot))
        q0 = np.clip(q0, jm.lower + 0.1, jm.upper - 0.1)   # away from the joint stops
        w.reset(q0, v0)
        p.setJointMotorControlArray(w.body, w.joint_index, p.TORQUE_CONTROL,
                                    forces=[0.0] * jm.n, physicsClientId=w.cid)
        p.stepSimulation(physicsClientId=w.cid)
        q1, v1 = w.state()
        acc = pin.aba(jm.model, jm.data, q0, v0, np.zeros(jm.n))
        assert np.allclose(v1, v0 + 1e-3 * acc, atol=1e-9)
        assert np.allclose(q1, q0 + 1e-3 * v1, atol=1e-12)
    finally:
        w.close()
