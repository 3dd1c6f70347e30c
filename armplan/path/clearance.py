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
* ``pair_lipschitz`` (P, n) and ``lipschitz`` (n,, their maximum over the pairs) m/rad: for
  each pair and planned joint, the most the pair's distance can change per radian of it. A joint that moves both shapes of a pair does not change their
  distance; one that moves one shape changes it at most by that shape's reach from the joint's
  axis: the chain of joint offsets from the joint to the shape's body (triangle inequality,
  valid in every configuration; the first offset, fixed in the joint's own frame, counts only
  across its axis) plus the shape's offset and bounding radius; for a shape on the joint's own
  body, the farthest its points are from the axis (a capsule along the axis: its radius).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np


CLEARANCE_PREFERENCE_CAP = 0.05
"""m above the margin: IK solutions with at least this much clearance count as equally clear,
and the nearest to the seed among them wins (more clearance than that buys nothing a planner
needs, while a far solution costs a long move or a branch flip)."""


def rank_solutions(Q: np.ndarray, clearance: np.ndarray, seed: np.ndarray | None,
                   margin: float) -> np.ndarray:
    """Order (K,) of IK solutions Q (K, n) rad: first those that keep ``margin`` (m), then the
    largest clearance (capped at margin + :data:`CLEARANCE_PREFERENCE_CAP`), then the
    nearest to ``seed`` (largest joint difference, rad; none: the order given)."""
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    c = np.asarray(clearance, dtype=float).reshape(-1)
    keeps = c >= margin
    capped = np.minimum(c - margin, CLEARANCE_PREFERENCE_CAP)
    near = (np.zeros(Q.shape[0]) if seed is None
            else np.max(np.abs(Q - np.asarray(seed, dtype=float)[None, :]), axis=1))
    return np.lexsort((near, -capped, ~keeps))


class PairClearance:
    """Every pair's clearance ``all(Q)`` (M, P) m, ``subset(Q, pairs)`` (M, len(pairs))
    computing only some of them, and ``stepper(pairs)`` -> ``f(q)``, those pairs' clearance
    at one configuration q (n,) as a list (the proofs of :mod:`armplan.path.jointplan` use
    them)."""

    def __init__(self, all_pairs, subset, stepper=None) -> None:
        self.all = all_pairs
        self.subset = subset
        if stepper is not None:
            self.stepper = stepper

    def __call__(self, Q: np.ndarray) -> np.ndarray:
        return self.all(Q)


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
            from armplan.collision import CollisionModel  # heavy: pinocchio and coal

            self.model = CollisionModel(robot, obstacles=model.obstacles, held=model.held,
                                        margin=model.margin,
                                        pairs=[(p.a, p.b) for p in keep])
        self.pairs = self.model.pairs
        self.names = tuple(p.name for p in self.pairs)
        self.pair_margins = np.array([p.margin for p in self.pairs], dtype=float)
        self._uniform = bool(np.all(self.pair_margins == self.pair_margins[:1]))
        self.pair_lipschitz = self._pair_lipschitz()
        self.lipschitz = np.maximum(self.pair_lipschitz.max(axis=0, initial=0.0), 1e-3)
        m = self.model
        import pinocchio as pin  # heavy: pinocchio

        self._cd = pin.computeDistances
        self._qp = m.pin_configurations(self.q_full[None])[0]
        self._pin_cols = m.q_index[self.cols]
        # Live views of coal's results (the list of the GeometryData's DistanceResult objects
        # is made once; reading the vector anew on every query costs ~5 us per pair).
        self._results = list(m.geom_data.distanceResults)
        self._obj_joint = [int(o.parentJoint) for o in m.geom_model.geometryObjects]
        self._index = {s.name: i for i, s in enumerate(m.shapes)}
        self._pair_joint = [(self._obj_joint[self._index[p.a]], self._obj_joint[self._index[p.b]])
                            for p in self.pairs]
        # The proofs' own Pinocchio data and GeometryData: pairs are switched off in it (coal
        # then skips them) and its collision requests hold is_clear's threshold; the model's
        # tolerances. The model's own GeometryData keeps every pair on.
        from armplan.collision.model import GJK_TOLERANCE  # heavy: pinocchio and coal

        self._data = m.model.createData()
        self._gd = pin.GeometryData(m.geom_model)
        for req in self._gd.distanceRequests:
            req.gjk_tolerance = GJK_TOLERANCE
            req.epa_tolerance = GJK_TOLERANCE
        self._gd_results = list(self._gd.distanceResults)
        self._inactive: set[int] = set()         # pairs switched off in self._gd
        self._token = 0                          # counts the switchings
        self._security = None                    # the threshold its collision requests hold

    # ------------------------------------------------------------------ queries

    def full(self, Q: np.ndarray) -> np.ndarray:
        """Robot configurations (M, robot.nq) from planned ones Q (M, n)."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        out = np.repeat(self.q_full[None, :], Q.shape[0], axis=0)
        out[:, self.cols] = Q
        return out

    def distances(self, Q: np.ndarray) -> np.ndarray:
        """(M, P) m: every kept pair's signed distance (coal through Pinocchio's
        ``computeDistances``: :meth:`CollisionModel.clearance`, the batch routine of
        :mod:`armplan.collision.batch`)."""
        return self.model.clearance(self.full(Q))

    def _distances(self, Q: np.ndarray, pairs: np.ndarray | None) -> np.ndarray:
        """(M, len(pairs)) m, coal's distances of the pairs ``pairs`` (None: all); the other
        pairs are switched off in the GeometryData for the call (coal skips them)."""
        import pinocchio as pin  # heavy: pinocchio

        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        m = self.model
        sel = range(len(self.pairs)) if pairs is None else [int(j) for j in pairs]
        self._activate(None if pairs is None else sel)
        res = self._gd_results
        use = [res[j] for j in sel]
        out = np.empty((Q.shape[0], len(use)))
        qp, cols = self._qp, self._pin_cols
        args = (m.model, self._data, m.geom_model, self._gd, qp)
        for k in range(Q.shape[0]):
            qp[cols] = Q[k]
            pin.computeDistances(*args)
            out[k] = [r.min_distance for r in use]
        return out

    def _activate(self, pairs) -> None:
        """Switch on the pairs ``pairs`` (None: all) and off the others, changing only those
        that differ from the last call."""
        gd = self._gd
        off = set() if pairs is None else set(range(len(self.pairs))).difference(pairs)
        if off == self._inactive:
            return
        for j in self._inactive - off:
            gd.activateCollisionPair(j)
        for j in off - self._inactive:
            gd.deactivateCollisionPair(j)
        self._inactive = off
        self._token += 1

    def pairwise_subset(self, Q: np.ndarray, pairs: np.ndarray) -> np.ndarray:
        """(M, len(pairs)) m: the columns ``pairs`` of :meth:`pairwise`, only those computed."""
        d = self._distances(Q, pairs)
        return self.margin + d - self.pair_margins[np.asarray(pairs, dtype=int)][None, :]

    @property
    def proof_clearance(self) -> "PairClearance":
        """:meth:`pairwise` with :meth:`pairwise_subset` as its ``subset``: what the proofs of
        :mod:`armplan.path.jointplan` take with :attr:`pair_lipschitz`."""
        return PairClearance(self.pairwise, self.pairwise_subset, self.stepper)

    def stepper(self, pairs: np.ndarray):
        """``f(q)``: :meth:`pairwise_subset` of the pairs ``pairs`` at one planned
        configuration q (n,), as a list, with the least Python around coal (the pairs are
        switched on again should another query have changed them in between)."""
        import pinocchio as pin  # heavy: pinocchio

        sel = [int(j) for j in pairs]
        self._activate(sel)
        token = [self._token]
        use = [self._gd_results[j] for j in sel]
        shift = [float(self.margin - self.pair_margins[j]) for j in sel]
        m = self.model
        qp, cols = self._qp, self._pin_cols
        args = (m.model, self._data, m.geom_model, self._gd, qp)
        compute = pin.computeDistances

        def f(q: np.ndarray) -> list:
            if self._token != token[0]:
                self._activate(sel)
                token[0] = self._token
            qp[cols] = q
            compute(*args)
            return [r.min_distance + s for r, s in zip(use, shift)]

        return f

    def is_clear(self, q: np.ndarray, threshold: float) -> bool:
        """Whether ``self(q[None])[0] >= threshold`` (m) at one planned configuration q (n,):
        every pair at least ``threshold - margin`` above its own margin. Coal's collision test
        with that security margin (pinocchio ``computeCollisions``, stopping at the first
        pair below it; the collision requests of the model's GeometryData are set for it):
        the sampling planner's state validity test, its motions are proved afterwards."""
        import pinocchio as pin  # heavy: pinocchio

        if not self.pairs:
            return True
        m = self.model
        self._activate(None)
        if self._security != threshold:
            extra = float(threshold) - self.margin
            for req, pm in zip(self._gd.collisionRequests, self.pair_margins):
                req.security_margin = float(pm + extra)
            self._security = threshold
        self._qp[self._pin_cols] = q
        return not pin.computeCollisions(m.model, self._data, m.geom_model, self._gd,
                                         self._qp, True)

    def excess(self, Q: np.ndarray) -> np.ndarray:
        """(M, P) m: every checked pair's distance above its own margin."""
        if not self.pairs:
            return np.full((np.atleast_2d(Q).shape[0], 0), np.inf)
        return self.distances(Q) - self.pair_margins[None, :]

    def pairwise(self, Q: np.ndarray) -> np.ndarray:
        """(M, P) m: ``margin + (distance - pair margin)`` per pair, for the per-pair proofs of
        :mod:`armplan.path.jointplan` with :attr:`pair_lipschitz`."""
        return self.margin + self.excess(Q)

    def __call__(self, Q: np.ndarray) -> np.ndarray:
        """(M,) m: ``margin + min over pairs of (distance - pair margin)``; inf without pairs.
        With one margin for every pair, only the smallest distance is read per configuration
        (:meth:`CollisionModel.smallest`; the same numbers)."""
        if self.pairs and self._uniform:
            Q = np.asarray(Q, dtype=float)
            if Q.ndim == 2 and Q.shape[0] == 1:  # one state (a sampling planner's check)
                m, qp = self.model, self._qp
                qp[self._pin_cols] = Q[0]
                i = self._cd(m.model, m.data, m.geom_model, m.geom_data, qp)
                d = np.array([m._results[i].min_distance])
            else:
                _, d = self.model.smallest(self.full(Q))
            return self.margin + (d - self.pair_margins[0])
        e = self.excess(Q)
        if e.shape[1] == 0:
            return np.full(e.shape[0], np.inf)
        return self.margin + e.min(axis=1)

    def rows(self, q: np.ndarray, influence: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
        """(d - margin (P,), d(d)/dq (P, n)) at the planned configuration q (n,): each row
        ``normal . (J_b - J_a)`` with J the linear Jacobians of the two witness points (fixed to
        their bodies) from Pinocchio's joint Jacobians. Rows of pairs more than ``influence``
        (m) above their margin are left zero (not computed)."""
        import pinocchio as pin  # heavy: pinocchio

        m = self.model
        qp = np.zeros(m.model.nq)
        qp[m.q_index] = self.full(q)[0]
        pin.computeDistances(m.model, m.data, m.geom_model, m.geom_data, qp)
        res = self._results
        e = np.array([r.min_distance for r in res]) - self.pair_margins
        G = np.zeros((len(res), self.cols.shape[0]))
        near = np.flatnonzero(e < influence)
        if near.size:
            pin.computeJointJacobians(m.model, m.data, qp)
            cache: dict[int, np.ndarray | None] = {0: None}
            pin_cols = m.q_index[self.cols]

            def along(jid: int, p: np.ndarray, n: np.ndarray) -> np.ndarray | float:
                """n . (velocity Jacobian of the body point p) = n . v + (p x n) . w."""
                if jid not in cache:
                    cache[jid] = pin.getJointJacobian(m.model, m.data, jid,
                                                      pin.ReferenceFrame.WORLD)[:, pin_cols]
                J = cache[jid]
                if J is None:
                    return 0.0
                pxn = np.array([p[1] * n[2] - p[2] * n[1], p[2] * n[0] - p[0] * n[2],
                                p[0] * n[1] - p[1] * n[0]])
                return n @ J[:3] + pxn @ J[3:]

            for k in near:
                r = res[k]
                n = np.asarray(r.normal, dtype=float)
                nn = float(np.sqrt(n @ n))
                if nn == 0:
                    continue
                n = n / nn
                ja, jb = self._pair_joint[k]
                G[k] = (along(jb, np.asarray(r.getNearestPoint2()), n)
                        - along(ja, np.asarray(r.getNearestPoint1()), n))
        return e, G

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

    def _pair_lipschitz(self) -> np.ndarray:
        """(P, n) m/rad: per pair and planned joint, the reach from the joint's axis of the
        pair's shape it moves alone (0 when it moves both or neither; module docstring)."""
        m = self.model
        pm = m.model
        robot_pin = {}
        for i, name in enumerate(m.robot.joint_names):
            robot_pin[i] = pm.getJointId(name)
        shape_at = {}     # shape -> (its joint, its placement in that joint's frame, shape)
        for k, obj in enumerate(m.geom_model.geometryObjects):
            shape_at[m.shapes[k].name] = (int(obj.parentJoint), obj.placement, m.shapes[k])

        def norm(t: np.ndarray, across_z: bool) -> float:
            """|t|, or its part across the joint's z axis (what a rotation about z moves)."""
            return float(np.hypot(t[0], t[1]) if across_z else np.linalg.norm(t))

        def across(shape, M) -> float:
            """The farthest any point of ``shape`` (placed at M in its joint's frame) is from
            that joint's z axis: the distance across the axis is convex, so its largest value
            is at a capsule's or cylinder's axis ends (+ radius), a box's corners, a sphere's
            centre (+ radius)."""
            R, t = np.asarray(M.rotation), np.asarray(M.translation)
            if shape.kind in ("capsule", "cylinder"):
                P, rad = t + np.outer([-0.5, 0.5], R[:, 2] * shape.size[1]), shape.size[0]
            elif shape.kind == "box":
                c = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
                P, rad = t + (0.5 * c * np.asarray(shape.size)) @ R.T, 0.0
            else:
                P, rad = t[None], float(shape.bounding_radius)
            return float(np.hypot(P[:, 0], P[:, 1]).max()) + rad

        def reach(joint_pin: int, shape: str) -> float:
            """Distance bound from joint_pin's axis of any point of ``shape``: the offsets
            from the joint to the shape, the first of them (fixed in the joint's frame) only
            across the axis when it is a revolute-z joint (its axial part does not move)."""
            rz = pm.joints[joint_pin].shortname() == "JointModelRZ"
            jid, M, sh = shape_at[shape]
            if jid == joint_pin and rz:
                return across(sh, M)
            r = float(np.linalg.norm(M.translation)) + float(sh.bounding_radius)
            while jid != joint_pin and jid > 0:
                parent = int(pm.parents[jid])
                r += norm(pm.jointPlacements[jid].translation, rz and parent == joint_pin)
                jid = parent
            return r if jid == joint_pin else 0.0

        moving = m.moving_joints
        lip = np.zeros((len(self.pairs), self.cols.shape[0]))
        for k, p in enumerate(self.pairs):
            ma, mb = set(moving[p.a]), set(moving[p.b])
            for i, c in enumerate(self.cols):
                c = int(c)
                if (c in ma) == (c in mb):
                    continue
                lip[k, i] = reach(robot_pin[c], p.a if c in ma else p.b)
        return lip


__all__ = ["PlanClearance", "PairClearance", "rank_solutions", "CLEARANCE_PREFERENCE_CAP"]
