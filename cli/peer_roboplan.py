"""roboplan's RRT (``pip install roboplan``, Pinocchio + coal like armplan) as a peer of
``armplan bench avoid``: the same robot (armplan's URDF with its collision shapes), the same
allowed pairs, the same obstacles, the same start and goal.

How roboplan is used (checked against its own tests, ``roboplan_core/bindings/test``): a
``Scene`` from the URDF *with* its ``<collision>`` elements (``robot_urdf(geometry=True)``;
without them the scene has no robot geometry and reports no collision at all: the cause of
"no collision for overlapping spheres" seen before), the link pairs of which armplan checks
none of the shape pairs switched off with ``setCollisions`` (roboplan switches per link pair;
the others stay on, so it checks a few pairs armplan allows beside the ones it checks),
obstacles added to ``universe``, a joint group from the chain, ``RRTOptions(rrt_connect=True)``.

roboplan tests contact (distance < 0) at states ``collision_check_step_size`` rad apart along
its edges; it has no clearance margin. The obstacles are therefore inflated by the margin
(a sphere's radius + margin, a box's sides + 2 margin: a superset of the box's margin shell);
self pairs are checked for contact only. Its paths are then checked by armplan's proof
(every point, :func:`armplan.path.jointplan.segments_clear`) to say how many keep the margin.
"""

from __future__ import annotations

import numpy as np


def available() -> bool:
    try:
        import roboplan.core  # noqa: F401
        import roboplan.rrt  # noqa: F401
    except ImportError:
        return False
    return True


class RoboplanPeer:
    """One roboplan ``Scene`` of the robot, reused across scenes (obstacles swapped)."""

    def __init__(self, robot, chain_name: str = "right", margin: float = 0.01,
                 step: float = 0.05) -> None:
        import roboplan.core as rc

        from armplan.model.urdf import robot_urdf

        self.rc = rc
        self.robot = robot
        self.margin = float(margin)
        self.step = float(step)
        self.scene = rc.Scene("armplan", rc.loadUrdfSceneDescriptionFromXml(
            robot_urdf(robot, geometry=True)))
        from armplan.collision import CollisionModel

        # roboplan switches pairs per link pair: off where armplan checks none of the shape
        # pairs across the two links (its allowed pairs, and shapes moved by the same joint)
        checked = {frozenset((p.a, p.b)) for p in CollisionModel(robot).pairs}
        by_link: dict[str, list[str]] = {}
        for sh in robot.geometry.shapes:
            by_link.setdefault(sh.link, []).append(sh.name)
        names = sorted(by_link)
        off = [(la, lb) for i, la in enumerate(names) for lb in names[i + 1:]
               if not any(frozenset((a, b)) in checked
                          for a in by_link[la] for b in by_link[lb])]
        if off:
            self.scene.setCollisions(off, False)
        chain = robot.chain(chain_name)
        self.group = chain_name
        tip = f"{chain_name.split('_')[0]}_hand"     # the chain's tool frame (a URDF link)
        self.scene.addGroupFromChain(chain_name, "base_link", tip)
        self.joint_names = list(chain.joint_names)
        self._obstacles: list[str] = []
        names = self.scene.getJointNames()
        self._full_index = [names.index(n) for n in robot.joint_names]

    def full(self, q_robot: np.ndarray) -> np.ndarray:
        """roboplan's joint order from armplan's robot order (nq,)."""
        out = np.zeros(len(self._full_index))
        out[self._full_index] = q_robot
        return out

    def set_obstacles(self, obstacles) -> None:
        """Replace the world's obstacles (armplan Shapes: spheres and boxes), inflated by the
        margin."""
        rc = self.rc
        for name in self._obstacles:
            self.scene.removeGeometry(name)
        self._obstacles = []
        color = np.array([0.5, 0.5, 0.5, 0.5])
        m = self.margin
        for s in obstacles:
            T = np.asfortranarray(np.asarray(s.placement, dtype=float))
            if s.kind == "sphere":
                self.scene.addSphereGeometry(s.name, "universe", rc.Sphere(s.size[0] + m), T,
                                             color)
            elif s.kind == "box":
                x, y, z = (float(v) + 2 * m for v in s.size)
                self.scene.addBoxGeometry(s.name, "universe", rc.Box(x, y, z), T, color)
            else:
                raise ValueError(f"roboplan peer: obstacle kind {s.kind} not supported")
            self._obstacles.append(s.name)
        # armplan never checks obstacles against each other or the fixed body parts
        off = [(n, "base_link") for n in self._obstacles]
        off += [(a, b) for i, a in enumerate(self._obstacles) for b in self._obstacles[i + 1:]]
        if off:
            self.scene.setCollisions(off, False)

    def collides(self, q_robot: np.ndarray) -> bool:
        return bool(self.scene.hasCollisions(self.full(q_robot)))

    def plan(self, qa: np.ndarray, qb: np.ndarray, seconds: float, seed: int
             ) -> np.ndarray | None:
        """RRT-Connect from qa to qb (the chain's joints, rad) within ``seconds``; the path
        (R, n) or None."""
        import roboplan.rrt as rr

        rc = self.rc
        o = rr.RRTOptions()
        o.group_name = self.group
        o.rrt_connect = True
        o.max_planning_time = float(seconds)
        o.max_nodes = 100000
        o.collision_check_step_size = self.step
        self.scene.setRngSeed(int(seed))
        planner = rr.RRT(self.scene, o)
        start = rc.JointConfiguration(self.joint_names, np.asarray(qa, dtype=float))
        goal = rc.JointConfiguration(self.joint_names, np.asarray(qb, dtype=float))
        try:
            path = planner.plan(start, goal)
        except RuntimeError:
            return None
        P = np.asarray(path.positions, dtype=float) if path is not None else None
        if P is None or P.ndim != 2 or P.shape[0] < 2:
            return None
        return P


__all__ = ["RoboplanPeer", "available"]
