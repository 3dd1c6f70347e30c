"""Forward kinematics three ways (numpy, CasADi, Pinocchio) and the geometric Jacobian.

Every chain of the bundled humanoid is checked on seeded random configurations that cover the
whole circle of every joint (not only the limits), so no branch of the trigonometry is missed.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from armplan.model.dynamics import Dynamics
from armplan.model.kinematics import (fk, fk_casadi, fk_casadi_function, fk_frames, fk_rp, jacobian,
                                manipulability, matrix_from_quat, quat_from_matrix,
                                rotation_angle)

CHAINS = ("waist", "right_arm", "left_arm", "right", "left")
N_AGREE = 1000          # configurations per chain for the three-way agreement
N_JAC = 200             # configurations per chain for the Jacobian checks
TOL_AGREE = 1e-12       # the bound on FK agreement (entries of the 4x4, m and -)
TOL_JAC_PIN = 1e-12     # analytic Jacobian vs Pinocchio's (same quantity, different code)
FD_STEP = 1e-6          # central-difference step, rad
TOL_JAC_FD = 1e-8       # central differences: O(h^2) truncation + O(eps/h) rounding




def random_q(chain, n: int, seed: int) -> np.ndarray:
    """Seeded configurations over the full circle of every joint, (n, chain.n) rad."""
    return np.random.default_rng(seed).uniform(-np.pi, np.pi, (n, chain.n))


def pin_jacobian(dyn: Dynamics, chain, q: np.ndarray) -> np.ndarray:
    """Pinocchio's 6 x n Jacobian of the tool frame, LOCAL_WORLD_ALIGNED, [linear; angular]."""
    fid = dyn.model.getFrameId(chain.tool_name)
    J = pin.computeFrameJacobian(dyn.model, dyn.data, dyn.full_q(chain, q), fid,
                                 pin.LOCAL_WORLD_ALIGNED)
    return J[:, dyn.q_index[list(chain.joint_index)]]


def _vee_log(R: np.ndarray) -> np.ndarray:
    """Rotation vector of R (3, 3) (small angles are all we need here)."""
    return pin.log3(R)


def fd_jacobian(chain, q: np.ndarray, h: float = FD_STEP) -> np.ndarray:
    """Central differences of the tool pose: d p / d q and the angular rate from R(q +- h)."""
    J = np.zeros((6, chain.n))
    for j in range(chain.n):
        dq = np.zeros(chain.n)
        dq[j] = h
        Tp, Tm = fk(chain, q + dq), fk(chain, q - dq)
        J[:3, j] = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
        # omega expressed in the base frame: R(q+h) = exp([w h]) R(q) to first order.
        J[3:, j] = _vee_log(Tp[:3, :3] @ Tm[:3, :3].T) / (2 * h)
    return J


# --------------------------------------------------------------------------- agreement

@pytest.mark.parametrize("name", CHAINS)
def test_three_fk_evaluators_agree(robot, dyn, name):
    """numpy batch FK, the compiled CasADi function and Pinocchio agree to 1e-12."""
    chain = robot.chain(name)
    Q = random_q(chain, N_AGREE, seed=100 + CHAINS.index(name))
    T_np = fk(chain, Q)
    f = fk_casadi_function(chain)
    T_ca = np.array(f.map(N_AGREE)(Q.T)).reshape(4, N_AGREE, 4).transpose(1, 0, 2)
    # map() stacks the 4x4 outputs horizontally: (4, 4 N) -> (N, 4, 4).
    T_pin = np.array([dyn.frame_pose(chain, q) for q in Q])
    assert T_np.shape == (N_AGREE, 4, 4)
    err_ca = np.abs(T_np - T_ca).max()
    err_pin = np.abs(T_np - T_pin).max()
    assert err_ca < TOL_AGREE, f"numpy vs CasADi: {err_ca:.3g}"
    assert err_pin < TOL_AGREE, f"numpy vs Pinocchio: {err_pin:.3g}"
    # One CasADi evaluation outside map() as well, so the reshaping above is not what agrees.
    assert np.abs(np.array(f(Q[0])) - T_np[0]).max() < TOL_AGREE


def test_casadi_expression_matches_numpy_on_sx_and_mx(robot):
    import casadi as ca

    chain = robot.chain("right")
    q0 = random_q(chain, 1, seed=7)[0]
    for sym in (ca.SX.sym("q", chain.n), ca.MX.sym("q", chain.n)):
        f = ca.Function("f", [sym], [fk_casadi(chain, sym)])
        assert np.abs(np.array(f(q0)) - fk(chain, q0)).max() < TOL_AGREE


@pytest.mark.parametrize("name", CHAINS)
def test_fk_batch_single_and_frames_consistent(robot, name):
    chain = robot.chain(name)
    Q = random_q(chain, 50, seed=3)
    T = fk(chain, Q)
    for i in (0, 17, 49):
        assert np.abs(fk(chain, Q[i]) - T[i]).max() < 1e-15
    R, p = fk_rp(chain, Q, chunk=7)  # odd chunk size: the chunk boundaries must not matter
    assert np.abs(R - T[:, :3, :3]).max() < 1e-15 and np.abs(p - T[:, :3, 3]).max() < 1e-15
    Rs, ps = fk_frames(chain, Q)
    assert Rs.shape == (50, chain.n + 1, 3, 3) and ps.shape == (50, chain.n + 1, 3)
    assert np.abs(Rs[:, -1] - T[:, :3, :3]).max() < 1e-14
    assert np.abs(ps[:, -1] - T[:, :3, 3]).max() < 1e-14
    for k in range(1, chain.n + 2):  # the first k frames alone: the same numbers, bit for bit
        Rk, pk = fk_frames(chain, Q, frames=k)
        assert Rk.shape == (50, k, 3, 3) and np.array_equal(Rk, Rs[:, :k])
        assert np.array_equal(pk, ps[:, :k])
    # Rotations stay orthonormal with determinant +1.
    RtR = np.swapaxes(R, 1, 2) @ R
    assert np.abs(RtR - np.eye(3)).max() < 1e-14
    assert np.abs(np.linalg.det(R) - 1).max() < 1e-14
    assert np.all(T[:, 3] == np.array([0, 0, 0, 1.0]))


def test_fk_rejects_wrong_number_of_columns(robot):
    chain = robot.chain("right")
    with pytest.raises(ValueError, match="7 joints"):
        fk(chain, np.zeros(5))
    with pytest.raises(ValueError):
        fk_frames(chain, np.zeros((3, 6)))
    for k in (0, chain.n + 2):
        with pytest.raises(ValueError, match="frames must be 1 to 8"):
            fk_frames(chain, np.zeros((3, 7)), frames=k)


# --------------------------------------------------------------------------- Jacobian

@pytest.mark.parametrize("name", CHAINS)
def test_jacobian_matches_central_differences(robot, name):
    chain = robot.chain(name)
    Q = random_q(chain, N_JAC // 4, seed=200 + CHAINS.index(name))
    worst = 0.0
    for q in Q:
        J = jacobian(chain, q)
        assert J.shape == (6, chain.n)
        worst = max(worst, np.abs(J - fd_jacobian(chain, q)).max())
    assert worst < TOL_JAC_FD, f"max |J - J_fd| = {worst:.3g}"


@pytest.mark.parametrize("name", CHAINS)
def test_jacobian_matches_pinocchio(robot, dyn, name):
    chain = robot.chain(name)
    Q = random_q(chain, N_JAC, seed=300 + CHAINS.index(name))
    JB = jacobian(chain, Q)
    assert JB.shape == (N_JAC, 6, chain.n)
    worst = max(np.abs(JB[i] - pin_jacobian(dyn, chain, q)).max() for i, q in enumerate(Q))
    assert worst < TOL_JAC_PIN, f"max |J - J_pin| = {worst:.3g}"
    # batch and single agree
    assert np.abs(jacobian(chain, Q[5]) - JB[5]).max() < 1e-15


def test_jacobian_linear_part_matches_casadi_derivative(robot):
    import casadi as ca

    chain = robot.chain("left")
    q = ca.SX.sym("q", chain.n)
    T = fk_casadi(chain, q)
    f = ca.Function("Jp", [q], [ca.jacobian(T[:3, 3], q)])
    for q0 in random_q(chain, 20, seed=11):
        assert np.abs(np.array(f(q0)) - jacobian(chain, q0)[:3]).max() < TOL_JAC_PIN


def test_manipulability_zero_at_straight_elbow_singularity(robot):
    """Home is the straight-arm singularity (sin theta4 = 0): the positional Jacobian of the
    5-DOF arm loses rank there; a bent elbow restores it."""
    chain = robot.chain("right_arm")
    J0 = jacobian(chain, np.zeros(5))
    assert np.linalg.matrix_rank(J0[:3], tol=1e-9) == 2
    assert manipulability(J0[:3]) < 1e-9
    bent = np.array([0.0, -0.3, 0.0, -1.2, 0.0])
    assert manipulability(jacobian(chain, bent)[:3]) > 1e-3


# --------------------------------------------------------------------------- rotations

def test_quaternion_round_trip_and_sign(robot):
    chain = robot.chain("right")
    R, _ = fk_rp(chain, random_q(chain, 500, seed=5))
    qv = quat_from_matrix(R)
    assert qv.shape == (500, 4)
    assert np.all(qv[:, 0] >= 0)
    assert np.abs(np.linalg.norm(qv, axis=1) - 1).max() < 1e-14
    assert np.abs(matrix_from_quat(qv) - R).max() < 1e-14
    # rotations by pi (w = 0) are the hard case for trace-based formulas
    Rpi = np.diag([1.0, -1.0, -1.0])
    assert np.abs(matrix_from_quat(quat_from_matrix(Rpi)) - Rpi).max() < 1e-15
    assert np.abs(rotation_angle(np.eye(3), Rpi) - np.pi) < 1e-15
    assert np.abs(rotation_angle(R, R)).max() < 1e-7
