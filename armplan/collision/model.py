"""The collision model: the robot's shapes, obstacles and a held object as one Pinocchio
``GeometryModel`` of coal primitives, built once, queried for signed distances.

Distances are coal's (through ``pinocchio.computeDistances``): the signed distance of every
checked pair, negative when the shapes overlap (minus the penetration depth), in m. Witness
points are in the robot base frame. Configurations are full robot configurations in
``robot.joint_names`` order (rad), one (nq,) or a batch (N, nq).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Iterable, Sequence

import coal
import numpy as np
import pinocchio as pin

from armplan.collision import batch
from armplan.errors import ArgumentError, InputError
from armplan.model.robot import Robot
from armplan.model.shapes import Shape, WORLD
from armplan.model.urdf import robot_urdf

DEFAULT_MARGIN_M = 0.01
"""Clearance a plan keeps from everything by default (m)."""

GJK_TOLERANCE = 1e-10
"""coal's GJK/EPA convergence tolerance (m-scale): box-capsule and box-box distances go
through GJK, whose default tolerance (1e-6) would show in the 1e-9 comparisons."""


@dataclass(frozen=True)
class CheckedPair:
    """A pair of shapes whose clearance is checked.

    ``kind``: ``self`` (two robot shapes), ``environment`` (a robot shape or the held object
    against an obstacle), ``held`` (the held object against the robot). ``margin``: the
    clearance (m) the pair must keep.
    """

    a: str
    b: str
    kind: str
    margin: float

    @property
    def name(self) -> str:
        return f"{self.a}--{self.b}"


@dataclass(frozen=True)
class PairDistance:
    """The clearance of one checked pair at one configuration.

    ``distance`` in m (negative = penetration depth); ``point_a``/``point_b`` the witness
    points (3,) in the robot base frame on shape a and b; ``normal`` (3,) the unit direction
    from a to b along which the distance grows. ``frame_a``/``frame_b`` the link or tool frame
    each shape is fixed to (``world`` for obstacles); ``joint_a``/``joint_b`` the Pinocchio joint
    that moves it (``universe`` when fixed), to build the point's Jacobian with Pinocchio.
    """

    pair: CheckedPair
    distance: float
    point_a: np.ndarray
    point_b: np.ndarray
    normal: np.ndarray
    frame_a: str
    frame_b: str
    joint_a: str
    joint_b: str


def coal_geometry(shape: Shape):
    """The coal primitive of a shape (in its own frame; see :mod:`armplan.model.shapes`)."""
    if shape.kind == "box":
        return coal.Box(*shape.size)
    if shape.kind == "sphere":
        return coal.Sphere(shape.size[0])
    if shape.kind == "capsule":
        return coal.Capsule(shape.size[0], shape.size[1])
    if shape.kind == "cylinder":
        return coal.Cylinder(shape.size[0], shape.size[1])
    if shape.kind == "halfspace":
        return coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.0)
    raise ArgumentError(f"unknown shape kind {shape.kind}")


class CollisionModel:
    """Robot shapes (+ obstacles, + a held object) and the pairs that are checked.

    Built once (it parses the URDF into a Pinocchio model and makes one ``GeometryModel``);
    every query reuses it. Pairs checked:

    * robot against robot: every pair of the robot's shapes on different bodies, except the
      robot file's allowed pairs (``robot.geometry.allowed``);
    * obstacles against every robot shape that moves (shapes fixed to the base are never
      checked against fixed obstacles), and against the held object;
    * the held object (fixed to a tool frame) against every robot shape not on its own body.

    ``margin`` is the clearance every pair must keep (m); an obstacle's own ``margin``
    overrides it for its pairs. ``include_allowed=True`` checks the allowed pairs too (used to
    generate and test the allowed list).
    """

    def __init__(self, robot: Robot, *, obstacles: Sequence[Shape] = (),
                 held: Sequence[Shape] = (), margin: float = DEFAULT_MARGIN_M,
                 include_allowed: bool = False,
                 pairs: Iterable[tuple[str, str]] | None = None) -> None:
        self.robot = robot
        self.margin = float(margin)
        self.robot_shapes = tuple(robot.geometry.shapes)
        self.obstacles = tuple(obstacles)
        self.held = tuple(held)
        self.shapes: tuple[Shape, ...] = self.robot_shapes + self.held + self.obstacles
        names = [s.name for s in self.shapes]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise InputError(f"shape name '{dup[0]}' is used twice (the robot's shapes are "
                             f"{', '.join(s.name for s in self.robot_shapes)}); give obstacles "
                             "and the held object their own names", path="obstacles")
        self.model = pin.buildModelFromXML(robot_urdf(robot))
        self.data = self.model.createData()
        self.q_index = np.array([self.model.joints[self.model.getJointId(n)].idx_q
                                 for n in robot.joint_names], dtype=int)
        self.geom_model = pin.GeometryModel()
        self._joint: dict[str, int] = {}
        for s in self.shapes:
            if s.link == WORLD:
                jid, fid, T = 0, 0, s.placement
            else:
                if not self.model.existFrame(s.link):
                    raise InputError(f"shape '{s.name}': robot '{robot.name}' has no frame "
                                     f"'{s.link}'", path="link")
                fid = self.model.getFrameId(s.link)
                fr = self.model.frames[fid]
                jid = fr.parentJoint
                T = fr.placement.homogeneous @ s.placement
            obj = pin.GeometryObject(s.name, jid, fid, pin.SE3(T), coal_geometry(s))
            self.geom_model.addGeometryObject(obj)
            self._joint[s.name] = jid
        self.pairs = tuple(self._select_pairs(include_allowed, pairs))
        index = {n: i for i, n in enumerate(names)}
        for p in self.pairs:
            self.geom_model.addCollisionPair(pin.CollisionPair(index[p.a], index[p.b]))
        self.geom_data = pin.GeometryData(self.geom_model)
        for req in self.geom_data.distanceRequests:
            req.gjk_tolerance = GJK_TOLERANCE
            req.epa_tolerance = GJK_TOLERANCE
        self.margins = np.array([p.margin for p in self.pairs])
        # proxies to the C++ results, made once: reading through them costs ~0.3 us a pair
        self._results = list(self.geom_data.distanceResults)
        self._helper = None  # the second process of large batches (armplan.collision.batch)
        self._view = False   # the results' view (armplan.collision.batch.results_view), lazily

    # ------------------------------------------------------------------ pair selection

    def _select_pairs(self, include_allowed: bool, only) -> list[CheckedPair]:
        allowed = set() if include_allowed else self.robot.geometry.allowed_set
        joint = self._joint
        out = []
        rs = self.robot_shapes
        for i, a in enumerate(rs):
            for b in rs[i + 1:]:
                if joint[a.name] == joint[b.name] or frozenset((a.name, b.name)) in allowed:
                    continue
                out.append(CheckedPair(a.name, b.name, "self", self.margin))
        for h in self.held:
            for b in rs:
                if joint[b.name] != joint[h.name]:
                    out.append(CheckedPair(h.name, b.name, "held", self.margin))
        for o in self.obstacles:
            m = self.margin if o.margin is None else o.margin
            for b in rs + self.held:
                if joint[b.name] != 0:
                    out.append(CheckedPair(b.name, o.name, "environment", m))
        if only is not None:
            want = {frozenset(p) for p in only}
            out = [p for p in out if frozenset((p.a, p.b)) in want]
        return out

    # ------------------------------------------------------------------ queries

    @property
    def pair_names(self) -> list[str]:
        """``a--b`` for every checked pair, in the order of the distance columns."""
        return [p.name for p in self.pairs]

    def joint_of(self, shape: str) -> str:
        """The Pinocchio joint that moves ``shape`` (``universe`` when it is fixed)."""
        return self.model.names[self._joint[shape]]

    @cached_property
    def moving_joints(self) -> dict[str, tuple[int, ...]]:
        """For each shape, the robot joints (indices into robot.joint_names) that move it."""
        out = {}
        pin_to_robot = {int(q): i for i, q in enumerate(self.q_index)}
        for s in self.shapes:
            jid = self._joint[s.name]
            idx = []
            while jid > 0:
                idx.append(pin_to_robot[self.model.joints[jid].idx_q])
                jid = self.model.parents[jid]
            out[s.name] = tuple(sorted(idx))
        return out

    def _pin_q(self, q: np.ndarray) -> np.ndarray:
        qp = np.zeros(self.model.nq)
        qp[self.q_index] = q
        return qp

    def _check_q(self, q) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape[-1] != self.robot.nq:
            raise ArgumentError(f"expected configurations of {self.robot.nq} joints "
                             f"(robot.joint_names order), got shape {q.shape}")
        return q

    def pin_configurations(self, Q: np.ndarray) -> np.ndarray:
        """Pinocchio configurations (N, model.nq) of robot configurations Q (N, robot.nq)."""
        QP = np.zeros((Q.shape[0], self.model.nq))
        QP[:, self.q_index] = Q
        return QP

    def clearance(self, q, workers: int | None = None) -> np.ndarray:
        """Signed distance (m) of every checked pair: (P,) for q (nq,), (N, P) for (N, nq).

        Negative values are penetration depths. Columns follow :attr:`pairs`. The batch
        routine of :mod:`armplan.collision.batch`; ``workers=2`` splits batches of
        :data:`armplan.collision.batch.SPLIT_MIN` or more over two processes where there are
        two cores (None: :func:`armplan.collision.batch.workers_default`, one unless asked);
        the numbers are the same."""
        q = self._check_q(q)
        single = q.ndim == 1
        Q = np.atleast_2d(q)
        out = np.empty((Q.shape[0], len(self.pairs)))
        QP = self.pin_configurations(Q)
        if workers is None:
            workers = batch.workers_default()
        if workers >= 2 and Q.shape[0] >= batch.SPLIT_MIN and self.pairs:
            if self._helper is None:  # forked once; a helper that failed stays off
                self._helper = batch.TwoProcess(self)
            self._helper.compute(self, QP, out)
        else:
            batch.serial(self, QP, out)
        return out[0] if single else out

    def smallest(self, Q) -> tuple[np.ndarray, np.ndarray]:
        """(index (N,) into :attr:`pairs` of the pair at the smallest distance, that distance
        (N,) m) at robot configurations Q (N, nq): one value read per configuration. With
        per-pair margins use :meth:`clearance` (the smallest distance need not be the
        smallest excess over the margin)."""
        Q = np.atleast_2d(self._check_q(Q))
        if not self.pairs:
            return np.zeros(Q.shape[0], dtype=int), np.full(Q.shape[0], np.inf)
        return batch.smallest(self, self.pin_configurations(Q))

    def min_clearance(self, q) -> tuple[float, str]:
        """The smallest clearance over the pairs (and configurations) and its pair's name."""
        c = np.atleast_2d(self.clearance(q))
        if c.shape[1] == 0:
            return float("inf"), ""
        k = int(np.argmin(c.min(axis=0)))
        return float(c[:, k].min()), self.pairs[k].name

    def distances(self, q) -> list[PairDistance]:
        """Every checked pair's distance with witness points at one configuration q (nq,)."""
        q = self._check_q(q)
        pin.computeDistances(self.model, self.data, self.geom_model, self.geom_data,
                             self._pin_q(q))
        out = []
        for p, r in zip(self.pairs, self.geom_data.distanceResults):
            pa = np.array(r.getNearestPoint1())
            pb = np.array(r.getNearestPoint2())
            n = np.array(r.normal, dtype=float)
            nn = np.linalg.norm(n)
            n = n / nn if nn > 0 else n
            out.append(PairDistance(
                pair=p, distance=float(r.min_distance), point_a=pa, point_b=pb, normal=n,
                frame_a=self._frame(p.a), frame_b=self._frame(p.b),
                joint_a=self.joint_of(p.a), joint_b=self.joint_of(p.b)))
        return out

    def _frame(self, shape: str) -> str:
        return next(s.link for s in self.shapes if s.name == shape)

    def distance_jacobian(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Distances (P,) and their gradients d(distance)/dq (P, nq) at q (nq,), robot order.

        Each row is ``normal . (J_b - J_a)`` with J the linear Jacobians (3, nq) of the two
        witness points (points fixed to their bodies), from Pinocchio; valid where the
        witness points move smoothly (away from edges and faces changing)."""
        pds = self.distances(q)
        qp = self._pin_q(q)
        pin.computeJointJacobians(self.model, self.data, qp)
        pin.updateFramePlacements(self.model, self.data)
        grads = np.zeros((len(pds), self.robot.nq))
        for k, pd in enumerate(pds):
            ja = self._point_jacobian(pd.pair.a, pd.point_a)
            jb = self._point_jacobian(pd.pair.b, pd.point_b)
            grads[k] = pd.normal @ (jb - ja)
        return np.array([pd.distance for pd in pds]), grads

    def _point_jacobian(self, shape: str, point: np.ndarray) -> np.ndarray:
        jid = self._joint[shape]
        if jid == 0:
            return np.zeros((3, self.robot.nq))
        J = pin.getJointJacobian(self.model, self.data, jid, pin.ReferenceFrame.WORLD)
        # WORLD: the spatial velocity at the world origin; the point's velocity is v + w x p
        Jp = J[:3] + np.cross(J[3:].T, point).T
        return Jp[:, self.q_index]

    def shape_poses(self, q) -> dict[str, np.ndarray]:
        """Pose (4, 4) in the robot base frame of every shape at one configuration q (nq,)."""
        q = self._check_q(q)
        pin.updateGeometryPlacements(self.model, self.data, self.geom_model, self.geom_data,
                                     self._pin_q(q))
        return {s.name: self.geom_data.oMg[i].homogeneous.copy()
                for i, s in enumerate(self.shapes)}
