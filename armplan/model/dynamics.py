"""Rigid-body dynamics with Pinocchio, from the same description as the kinematics.

``tau = M(q) qdd + V(q, qd) + G(q) + F(qd)`` (paper eq 23) for the whole robot or a chain.
q, qd, qdd in rad, rad/s, rad/s^2; tau in N m. The Pinocchio model is built once per robot
(and per mismatch variant) and reused; never per call.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pinocchio as pin

from armplan.model.robot import Chain, Robot
from armplan.model.urdf import robot_urdf


@dataclass(eq=False)
class Dynamics:
    """Pinocchio model and data of a robot (optionally with a mass mismatch)."""

    robot: Robot
    urdf: str
    model: pin.Model

    @classmethod
    def from_robot(cls, robot: Robot, *, mass_scale: dict[str, float] | None = None,
                   payload: dict[str, float] | None = None) -> "Dynamics":
        urdf = robot_urdf(robot, mass_scale=mass_scale, payload=payload)
        model = pin.buildModelFromXML(urdf)
        model.gravity.linear = np.array([0.0, 0.0, -9.81])
        return cls(robot=robot, urdf=urdf, model=model)

    @cached_property
    def data(self) -> pin.Data:
        return self.model.createData()

    @cached_property
    def q_index(self) -> np.ndarray:
        """For each robot joint (Robot.joint_names order) its index in Pinocchio's q."""
        idx = []
        for name in self.robot.joint_names:
            jid = self.model.getJointId(name)
            idx.append(self.model.joints[jid].idx_q)
        return np.array(idx, dtype=int)

    def full_q(self, chain: Chain | None, q: np.ndarray) -> np.ndarray:
        """Pinocchio configuration with the chain's joints set to q and the others at 0."""
        qf = np.zeros(self.model.nq)
        if chain is None:
            qf[self.q_index] = q
        else:
            qf[self.q_index[list(chain.joint_index)]] = q
        return qf

    def indices(self, chain: Chain | None) -> np.ndarray:
        """Pinocchio's q indices of ``chain``'s joints (None: every robot joint)."""
        return self.q_index if chain is None else self.q_index[list(chain.joint_index)]

    def frame_pose(self, chain: Chain, q: np.ndarray) -> np.ndarray:
        """Tool pose (4, 4) of the chain in the robot base frame, computed by Pinocchio."""
        fid = self.model.getFrameId(chain.tool_name)
        qf = self.full_q(chain, q)
        pin.framesForwardKinematics(self.model, self.data, qf)
        return self.data.oMf[fid].homogeneous.copy()

    def friction(self, chain: Chain | None, qd: np.ndarray) -> np.ndarray:
        """F(qd): viscous + Coulomb, the Coulomb part smoothed by tanh(qd / smoothing)."""
        rows = self.robot.joint_rows if chain is None else chain.joint_rows
        fv = np.array([r.friction.viscous for r in rows])
        fc = np.array([r.friction.coulomb for r in rows])
        eps = np.array([r.friction.smoothing for r in rows])
        qd = np.asarray(qd, dtype=float)
        return fv * qd + fc * np.tanh(qd / eps)

    def inverse_dynamics(self, chain: Chain | None, q, qd, qdd, *, with_friction: bool = True
                         ) -> np.ndarray:
        """tau = M qdd + V + G (+ F) for the chain's joints, others held at zero."""
        idx = self.indices(chain)
        qf = self.full_q(chain, q)
        vf = np.zeros(self.model.nv)
        af = np.zeros(self.model.nv)
        vf[idx] = qd
        af[idx] = qdd
        tau = pin.rnea(self.model, self.data, qf, vf, af)[idx]
        if with_friction:
            tau = tau + self.friction(chain, qd)
        return tau

    def mass_matrix(self, chain: Chain | None, q) -> np.ndarray:
        """M(q) of the chain's joints (n, n), kg m^2."""
        idx = self.indices(chain)
        M = pin.crba(self.model, self.data, self.full_q(chain, q))
        M = np.triu(M) + np.triu(M, 1).T
        return M[np.ix_(idx, idx)]

    def gravity(self, chain: Chain | None, q) -> np.ndarray:
        """G(q), N m."""
        idx = self.indices(chain)
        return pin.computeGeneralizedGravity(self.model, self.data, self.full_q(chain, q))[idx]

    def nonlinear(self, chain: Chain | None, q, qd) -> np.ndarray:
        """V(q, qd) + G(q) (Coriolis, centrifugal and gravity), N m."""
        idx = self.indices(chain)
        vf = np.zeros(self.model.nv)
        vf[idx] = qd
        return pin.nonLinearEffects(self.model, self.data, self.full_q(chain, q), vf)[idx]

    def forward_dynamics(self, chain: Chain | None, q, qd, tau) -> np.ndarray:
        """qdd = M^-1 (tau - V - G - F)."""
        M = self.mass_matrix(chain, q)
        h = self.nonlinear(chain, q, qd) + self.friction(chain, qd)
        return np.linalg.solve(M, np.asarray(tau) - h)
