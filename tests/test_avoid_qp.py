"""Collision constraints in the differential-IK QP (armplan.path.diffik.Clearances): a
velocity-damper row keeps a clearance from shrinking below its margin while the hand follows
its line, the redundancy doing the avoiding. Here the "clearance" is the elbow's height above
a plane (its gradient by central differences of the FK), so the test needs no collision
model; the same rows carry coal's pair distances in the planner."""

from __future__ import annotations

import numpy as np

from armplan.model.kinematics import fk_frames
from armplan.path.diffik import Clearances, DiffIK, HandTarget

LINEARIZATION = 1e-4   # m: a damped linearized constraint may dip below by second-order terms
HAND_TOL = 1e-3        # m


def _elbow(chain, q):
    return fk_frames(chain, np.atleast_2d(q))[1][:, 4]


def _follow(chain, clearances):
    step = 0.035 * chain.velocity / chain.velocity.max()
    ik = DiffIK(chain.lower, chain.upper, step, joint_weights=np.array([4, 4, 1, 1, 1, 1, 1.0]),
                clearances=clearances)
    cols = np.arange(chain.n)
    pa, pb = np.array([0.45, -0.35, 1.05]), np.array([0.40, 0.10, 1.00])
    q = ik.converge(np.array([0, 0, 0, -0.6, 0, -1.4, 0.0]),
                    [HandTarget(chain, cols, pa, None, HAND_TOL, 1e-2)], None, max_iter=200,
                    posture_iters=0).q
    z, err = [], []
    for u in np.linspace(0, 1, 41)[1:]:
        r = ik.converge(q, [HandTarget(chain, cols, pa + u * (pb - pa), None, HAND_TOL, 1e-2)],
                        q.copy(), max_iter=12)
        q = r.q
        z.append(_elbow(chain, q)[0, 2])
        err.append(r.pos_err)
    return np.array(z), np.array(err)


def test_velocity_damper_keeps_the_elbow_above_a_plane(robot):
    chain = robot.chain("right")
    z_free, err_free = _follow(chain, None)
    z_min = float(z_free.min()) + 0.05        # the free path dips 5 cm below this plane

    def rows(q):
        h = 1e-6
        e = _elbow(chain, q)[0, 2]
        g = np.array([(_elbow(chain, q + h * d)[0, 2] - _elbow(chain, q - h * d)[0, 2]) / (2 * h)
                      for d in np.eye(chain.n)])
        return np.array([e - z_min]), g[None, :]

    z, err = _follow(chain, Clearances(rows, 1, influence=0.05, gain=0.3))
    assert z_free.min() < z_min - 0.04                      # not vacuous
    assert z.min() >= z_min - LINEARIZATION                 # the plane is kept
    assert err.max() <= 0.02 * HAND_TOL and err_free.max() <= 0.02 * HAND_TOL  # hand on path
