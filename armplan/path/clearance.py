"""The collision model seen from a planning problem: clearance as a function of the planned
joints only, its gradient rows for the differential-IK QP, and its Lipschitz bound for the
proofs of :mod:`armplan.path.jointplan`.

A planning problem moves some joints (a 7-joint chain, or the 12 of both hands) and holds the
others at their start values. :class:`PlanClearance` keeps, of the collision model's checked
pairs, only those whose relative pose some planned joint changes (a pair whose two shapes
ride on the same moving joints keeps one distance throughout), builds the collision model of
just those pairs once, and answers:

* ``clearance(Q)`` Q (M, n) rad -> (M,) m: ``margin + min_k (d_k - margin_k)`` (each pair's
  distance above its own margin, shifted by the problem's margin), so ``>= margin`` means every
  pair keeps its margin;
* ``rows(q)`` -> (d_k - margin_k (P,), gradients (P, n)) for :class:`armplan.path.diffik.Clearances`;
* ``lipschitz`` (n,) m/rad: for each planned joint, the most any checked pair's distance can
  change per radian of it. A joint that moves both shapes of a pair does not change their
  distance; one that moves one shape changes it at most by that shape's reach from the joint's
  axis: the chain of joint offsets from the joint to the shape's body (triangle inequality,
  valid in every configuration) plus the shape's offset and bounding radius.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np


class PlanClearance:
    """Clearance of the planned joints ``joint_names`` (n,) with the other robot joints at
    ``q_full`` (robot.nq,) rad (robot.joint_names order), from ``model`` (an
    :class:`armplan.collision.CollisionModel`, whose robot, obstacles, held object and margins
    are kept)."""

    def __init__(self, model, joint_names: Sequence[str], q_full: np.ndarray) -> None:
        robot = model.robot
        self.joint_names = tuple(joint_names)
        self.cols = np.array([robot.joint_names.index(n) for n in self.joint_names], dtype=int)
        self.q_full = np.asarray(q_full, dtype=float).copy()
        self.margin = float(model.margin)
        planned = set(int(c) for c in self.cols)
        moving = model.moving_joints
        keep = [p for p in model.pairs
                if (set(moving[p.a]) ^ set(moving[p.b])) & planned]
        self.full_model = model
        if len(keep) == len(model.pairs):
            self.model = model
        else:
            from armplan.collision import CollisionModel

            self.model = CollisionModel(robot, obstacles=model.obstacles, held=model.held,
                                        margin=model.margin,
                                        pairs=[(p.a, p.b) for p in keep])
        self.pairs = self.model.pairs
        self.names = tuple(p.name for p in self.pairs)
        self.pair_margins = np.array([p.margin for p in self.pairs], dtype=float)
        self.lipschitz = self._lipschitz()

    # ------------------------------------------------------------------ queries

    def full(self, Q: np.ndarray) -> np.ndarray:
        """Robot configurations (M, robot.nq) from planned ones Q (M, n)."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        out = np.repeat(self.q_full[None, :], Q.shape[0], axis=0)
        out[:, self.cols] = Q
        return out

    def excess(self, Q: np.ndarray) -> np.ndarray:
        """(M, P) m: every checked pair's distance above its own margin."""
        if not self.pairs:
            return np.full((np.atleast_2d(Q).shape[0], 0), np.inf)
        return np.atleast_2d(self.model.clearance(self.full(Q))) - self.pair_margins[None, :]

    def __call__(self, Q: np.ndarray) -> np.ndarray:
        """(M,) m: ``margin + min over pairs of (distance - pair margin)``; inf without pairs."""
        e = self.excess(Q)
        if e.shape[1] == 0:
            return np.full(e.shape[0], np.inf)
        return self.margin + e.min(axis=1)

    def rows(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(d - margin (P,), d(d)/dq (P, n)) at the planned configuration q (n,)."""
        d, G = self.model.distance_jacobian(self.full(q)[0])
        return np.asarray(d) - self.pair_margins, np.asarray(G)[:, self.cols]

    def closest(self, q: np.ndarray) -> tuple[str, float]:
        """The pair with the least clearance above its margin at q (n,), and its distance (m)."""
        e = self.excess(q)[0]
        if e.size == 0:
            return "", float("inf")
        k = int(np.argmin(e))
        return self.names[k], float(e[k] + self.pair_margins[k])

    def describe(self, q: np.ndarray) -> str:
        name, d = self.closest(q)
        return f"closest pair {name} at {1e3 * d:.1f} mm" if name else "no checked pair"

    # ------------------------------------------------------------------ the bound

    def _lipschitz(self) -> np.ndarray:
        """(n,) m/rad, see the module docstring (a floor of 1 mm/rad keeps it positive)."""
        m = self.model
        pm = m.model
        robot_pin = {}
        for i, name in enumerate(m.robot.joint_names):
            robot_pin[i] = pm.getJointId(name)
        reach_shape = {}
        for k, obj in enumerate(m.geom_model.geometryObjects):
            s = m.shapes[k]
            reach_shape[s.name] = (int(obj.parentJoint),
                                   float(np.linalg.norm(obj.placement.translation))
                                   + float(s.bounding_radius))

        def reach(joint_pin: int, shape: str) -> float:
            jid, r = reach_shape[shape]
            while jid != joint_pin and jid > 0:
                r += float(np.linalg.norm(pm.jointPlacements[jid].translation))
                jid = int(pm.parents[jid])
            return r if jid == joint_pin else 0.0

        moving = m.moving_joints
        lip = np.full(self.cols.shape[0], 1e-3)
        for p in self.pairs:
            ma, mb = set(moving[p.a]), set(moving[p.b])
            for i, c in enumerate(self.cols):
                c = int(c)
                if (c in ma) == (c in mb):
                    continue
                shape = p.a if c in ma else p.b
                lip[i] = max(lip[i], reach(robot_pin[c], shape))
        return lip


__all__ = ["PlanClearance"]
