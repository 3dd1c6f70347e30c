"""``armplan bench collision``: clearance of every checked pair over many configurations
(Pinocchio + coal, the model armplan checks with) beside PyBullet's ``getClosestPoints`` on
the same shapes at the same poses, with the agreement of the two."""

from __future__ import annotations

import time

import numpy as np

TARGET_MS = 50.0
"""Aim: all checked pairs over 5,000 configurations within this (ms)."""


def _pybullet_world(cm):
    """One static PyBullet body per shape (same kind and size as the coal shape)."""
    import pybullet as pb

    cid = pb.connect(pb.DIRECT)
    bodies = {}
    for s in cm.shapes:
        if s.kind == "box":
            col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[x / 2 for x in s.size],
                                          physicsClientId=cid)
        elif s.kind == "sphere":
            col = pb.createCollisionShape(pb.GEOM_SPHERE, radius=s.radius, physicsClientId=cid)
        elif s.kind == "capsule":
            col = pb.createCollisionShape(pb.GEOM_CAPSULE, radius=s.radius, height=s.length,
                                          physicsClientId=cid)
        elif s.kind == "cylinder":
            col = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=s.radius, height=s.length,
                                          physicsClientId=cid)
        else:
            col = pb.createCollisionShape(pb.GEOM_PLANE, planeNormal=[0, 0, 1],
                                          physicsClientId=cid)
        bodies[s.name] = pb.createMultiBody(baseMass=0, baseCollisionShapeIndex=col,
                                            physicsClientId=cid)
    return pb, cid, bodies


def _quat_xyzw(R: np.ndarray) -> list[float]:
    from scipy.spatial.transform import Rotation

    return list(Rotation.from_matrix(R).as_quat())


def pybullet_clearance(cm, Q: np.ndarray) -> tuple[np.ndarray, float]:
    """(N, P) distances from PyBullet at the shapes' poses from ``cm``, and the seconds spent
    in PyBullet (placing the bodies and the getClosestPoints calls)."""
    pb, cid, bodies = _pybullet_world(cm)
    out = np.full((Q.shape[0], len(cm.pairs)), np.nan)
    spent = 0.0
    try:
        for k, q in enumerate(Q):
            poses = cm.shape_poses(q)
            place = [(bodies[n], list(T[:3, 3]), _quat_xyzw(T[:3, :3])) for n, T in poses.items()]
            t0 = time.perf_counter()
            for b, p, o in place:
                pb.resetBasePositionAndOrientation(b, p, o, physicsClientId=cid)
            for j, pr in enumerate(cm.pairs):
                pts = pb.getClosestPoints(bodies[pr.a], bodies[pr.b], 10.0, physicsClientId=cid)
                if pts:
                    out[k, j] = min(c[8] for c in pts)
            spent += time.perf_counter() - t0
    finally:
        pb.disconnect(cid)
    return out, spent


def run(quick: bool, seed: int, out) -> dict:
    from armplan.collision import CollisionModel
    from armplan.collision.pairs import sample_configurations
    from armplan.model.robot import default_robot

    robot = default_robot()
    t0 = time.perf_counter()
    cm = CollisionModel(robot)
    build_s = time.perf_counter() - t0
    n = 1000 if quick else 5000
    Q = sample_configurations(robot, n, seed)
    runs = []
    for _ in range(3):
        t0 = time.perf_counter()
        D = cm.clearance(Q)
        runs.append(time.perf_counter() - t0)
    best = min(runs)
    free = D.min(axis=1) > 0
    n_pb = 100 if quick else 500
    Dp, pb_s = pybullet_clearance(cm, Q[:n_pb])
    diff = np.abs(Dp - D[:n_pb])
    sep = D[:n_pb] > 0
    agree_sep = float(np.nanmax(np.where(sep, diff, np.nan)))
    agree_all = float(np.nanmax(diff))
    missing = int(np.isnan(Dp).sum())
    pb_per = pb_s / n_pb
    ours_per = best / n
    import os
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"model: {len(cm.shapes)} shapes, {len(cm.pairs)} checked pairs, built in "
          f"{1e3 * build_s:.1f} ms (load average {load:.2f})", file=out)
    print(f"coal via pinocchio.computeDistances: {n} configurations (uniform in the limits, "
          f"seed {seed}; {100 * free.mean():.0f} % collision-free) in {1e3 * best:.1f} ms "
          f"(best of 3: {', '.join(f'{1e3 * r:.1f}' for r in runs)} ms), "
          f"{1e6 * ours_per:.1f} us per configuration, "
          f"{1e9 * ours_per / len(cm.pairs):.0f} ns per pair; aim {TARGET_MS:g} ms for 5000: "
          f"{'met' if best * 5000 / n <= TARGET_MS * 1e-3 else 'NOT met'}", file=out)
    print(f"pybullet getClosestPoints, same shapes at the same poses: {n_pb} configurations "
          f"in {1e3 * pb_s:.1f} ms, {1e6 * pb_per:.1f} us per configuration "
          f"({pb_per / ours_per:.1f}x coal's time)", file=out)
    print(f"agreement coal vs pybullet: max |difference| {agree_sep:.2e} m over the "
          f"{int(sep.sum())} separated pair samples, {agree_all:.2e} m including the "
          f"{int((~sep).sum())} overlapping ones (penetration depths: Bullet's EPA)"
          + (f"; {missing} pairs beyond pybullet's 10 m query" if missing else ""), file=out)
    return {"shapes": len(cm.shapes), "pairs": len(cm.pairs), "configurations": n,
            "coal_ms": 1e3 * best, "coal_runs_ms": [1e3 * r for r in runs],
            "coal_us_per_configuration": 1e6 * ours_per, "target_ms_5000": TARGET_MS,
            "target_met": bool(best * 5000 / n <= TARGET_MS * 1e-3),
            "collision_free_fraction": float(free.mean()),
            "pybullet_configurations": n_pb, "pybullet_ms": 1e3 * pb_s,
            "pybullet_us_per_configuration": 1e6 * pb_per,
            "ratio_pybullet_to_coal": pb_per / ours_per,
            "agreement_separated_m": agree_sep, "agreement_all_m": agree_all,
            "load_average": load, "build_ms": 1e3 * build_s}
