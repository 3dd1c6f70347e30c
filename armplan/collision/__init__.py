"""Collision model and clearance checking (coal through Pinocchio's ``GeometryModel``).

The robot's shapes live in the robot file (``collision.shapes``, read into
``robot.geometry.shapes`` as :class:`armplan.model.shapes.Shape`: ``name``, ``kind`` (box,
sphere, capsule, cylinder, halfspace), ``link`` (the frame it moves with), ``size``,
``placement`` (4x4 in that frame)). Obstacles are the same ``Shape`` with ``link = "world"``
(the robot base frame); a held object is a ``Shape`` attached to a tool frame.

API (q: full robot configurations in ``robot.joint_names`` order, rad; lengths m; points in
the robot base frame)::

    from armplan.collision import CollisionModel
    cm = CollisionModel(robot, obstacles=[...], held=[...], margin=0.01)   # build once
    cm.pairs                 # tuple of CheckedPair(a, b, kind, margin), the checked pairs
    cm.pair_names            # ["right_forearm--torso_left", ...], the distance columns
    cm.clearance(q)          # (P,) signed distances; cm.clearance(Q) with Q (N, nq) -> (N, P)
    cm.min_clearance(Q)      # (smallest distance, its pair name)
    cm.distances(q)          # [PairDistance(pair, distance, point_a, point_b, normal,
                             #               frame_a, frame_b, joint_a, joint_b)]
    cm.distance_jacobian(q)  # distances (P,), d distance / dq (P, nq) from Pinocchio
    cm.moving_joints[name]   # robot joint indices that move a shape
    cm.shape_poses(q)        # {shape name: 4x4 pose in the base frame}

Modules: ``model`` (CollisionModel), ``pairs`` (the allowed-pair rule and its generator),
``check`` (a sampled trajectory's clearance and the bound on motion between samples:
``check_clearance(cm, t, Q, qd, qdd) -> ClearanceReport``), ``validate`` (the pipeline's
use: ``collision_model(problem)``, ``refuse_colliding_waypoints``, ``check_planned``,
``problem_urdf``, ``contact_spec``), ``outline`` (silhouettes for drawings), ``smooth``
(``SmoothClearance``: the pairs' clearance as CasADi rows of one chain's joints, lower bounds
of coal's, for the clearance constraints of ``timing.method: optimal``).

Signed distance: negative inside (minus the penetration depth). Pairs are the robot's own
shapes on different bodies minus the robot file's allowed pairs
(:mod:`armplan.collision.pairs`, ``armplan robot collision-pairs``), every moving robot
shape and the held object against every obstacle, and the held object against the robot's
shapes off its own body.
"""

from armplan.collision.model import (DEFAULT_MARGIN_M, CheckedPair, CollisionModel,
                                     PairDistance, coal_geometry)

__all__ = ["CollisionModel", "CheckedPair", "PairDistance", "DEFAULT_MARGIN_M",
           "coal_geometry"]
