"""``armplan bench collision``: clearance of every checked pair over many configurations
(Pinocchio + coal, the model armplan checks with) beside PyBullet's ``getClosestPoints`` on
the same shapes at the same poses, with the agreement of the two."""

from __future__ import annotations

import os
import time

import numpy as np

TARGET_MS = 50.0
"""Aim: all checked pairs over 5,000 configurations within this (ms)."""


def _pybullet_world(cm):
    """One static PyBullet body per shape (same kind and size as the coal shape)."""
    from armplan.sim.contacts import collision_shape
    from armplan.sim.world import import_pybullet

    pb = import_pybullet()
    cid = pb.connect(pb.DIRECT)
    bodies = {s.name: pb.createMultiBody(baseMass=0,
                                         baseCollisionShapeIndex=collision_shape(pb, cid, s),
                                         physicsClientId=cid)
              for s in cm.shapes}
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


def _timed(f, repeat: int = 3, cpu_of=None) -> tuple[float, list[float], float]:
    """(best wall s, every wall s, CPU s of the best run) of ``repeat`` calls of f; the CPU
    time is this process's plus ``cpu_of()`` (another process's CPU seconds) when given."""
    best, walls, cpu = float("inf"), [], float("nan")
    for _ in range(repeat):
        c0 = time.process_time() + (cpu_of() if cpu_of else 0.0)
        t0 = time.perf_counter()
        f()
        w = time.perf_counter() - t0
        c = time.process_time() + (cpu_of() if cpu_of else 0.0) - c0
        walls.append(w)
        if w < best:
            best, cpu = w, c
    return best, walls, cpu


def _coal_direct(cm, Q: np.ndarray) -> tuple[float, float]:
    """Wall and CPU seconds of ``coal.distance`` called from Python for every checked pair at the
    configurations Q, the shapes' poses computed beforehand (not timed): the floor of feeding
    coal from a batch FK in numpy."""
    import coal
    import pinocchio as pin

    index = {s.name: i for i, s in enumerate(cm.shapes)}
    geoms = [o.geometry for o in cm.geom_model.geometryObjects]
    pairs = [(index[p.a], index[p.b]) for p in cm.pairs]
    poses = []
    for q in cm.pin_configurations(Q):
        pin.updateGeometryPlacements(cm.model, cm.data, cm.geom_model, cm.geom_data, q)
        poses.append([coal.Transform3s(M.rotation, M.translation) for M in cm.geom_data.oMg])
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    dist = coal.distance
    t0, c0 = time.perf_counter(), time.process_time()
    for T in poses:
        for a, b in pairs:
            res.clear()
            dist(geoms[a], T[a], geoms[b], T[b], req, res)
    return time.perf_counter() - t0, time.process_time() - c0


def run(quick: bool, seed: int, out) -> dict:
    import pinocchio as pin

    from armplan.collision import CollisionModel, batch
    from armplan.collision.pairs import sample_configurations
    from armplan.model.robot import default_robot
    from armplan.path.clearance import PlanClearance

    robot = default_robot()
    t0 = time.perf_counter()
    cm = CollisionModel(robot)
    build_s = time.perf_counter() - t0
    n = 1000 if quick else 5000
    P = len(cm.pairs)
    Q = sample_configurations(robot, n, seed)
    load0 = _load()
    scale = 5000 / n

    one_s, one_runs, one_cpu = _timed(lambda: cm.clearance(Q, workers=1))
    D = cm.clearance(Q, workers=1)
    # the obvious alternative inside armplan: the same calls, each pair's attribute read
    cm_attr = CollisionModel(robot)
    cm_attr._view = None
    attr_s, _, attr_cpu = _timed(lambda: cm_attr.clearance(Q, workers=1))
    view_ok = cm._view is not None
    same_attr = bool(np.array_equal(D, cm_attr.clearance(Q, workers=1)))
    # two processes: the helper is forked on the first call (timed apart), then reused
    cm2 = CollisionModel(robot)
    helper, fork_s, D2, two = None, 0.0, None, None
    if hasattr(os, "fork") and (os.cpu_count() or 1) >= 2:
        t0 = time.perf_counter()
        helper = batch.TwoProcess(cm2)
        fork_s = time.perf_counter() - t0

        def split():
            return helper.compute(cm2, cm2.pin_configurations(Q), np.empty((n, P)))

        D2 = split()
        if helper.alive:
            two = _timed(split, cpu_of=lambda: helper.cpu_s)
    same = D2 is None or bool(np.array_equal(D, D2))
    default_workers = batch.workers_default()
    used_s = two[0] if (two and default_workers == 2 and n >= batch.SPLIT_MIN) else one_s
    met = used_s * scale <= TARGET_MS * 1e-3

    # where the time goes: coal alone (no read-back), and the minimum-only query
    QP = cm.pin_configurations(Q)
    m, d, gm, gd = cm.model, cm.data, cm.geom_model, cm.geom_data

    def coal_only():
        for q in QP:
            pin.computeDistances(m, d, gm, gd, q)

    coal_s, _, coal_cpu = _timed(coal_only)
    small_s, _, small_cpu = _timed(lambda: cm.smallest(Q))
    # only the pairs a planned chain changes (the planners' PlanClearance): the right arm
    names = robot.chain_names
    chain = robot.chain("right" if "right" in names else names[0]) if names else None
    pc_line, pc = "", {}
    if chain is not None:
        plc = PlanClearance(cm, chain.joint_names, np.zeros(robot.nq))
        Qc = Q[:, plc.cols]
        plc.distances(Qc)  # forks its model's helper where it splits
        h = plc.model._helper
        pc_s, _, pc_cpu = _timed(lambda: plc.distances(Qc),
                                 cpu_of=(lambda: h.cpu_s) if h is not None else None)
        pcmin_s, _, pcmin_cpu = _timed(lambda: plc(Qc))
        pc = {"chain": chain.name, "pairs": len(plc.pairs), "ms": 1e3 * pc_s,
              "cpu_ms": 1e3 * pc_cpu, "min_only_ms": 1e3 * pcmin_s}
        pc_line = (f"  only the pairs a plan of {chain.name} ({len(chain.joint_names)} joints) "
                   f"changes ({len(plc.pairs)} of {P}, PlanClearance): {1e3 * pc_s:.1f} ms "
                   f"wall {1e3 * pc_cpu:.1f} ms CPU in all; its minimum only: {1e3 * pcmin_s:.1f} ms")
    n_direct = 100 if quick else 200
    direct_s, direct_cpu = _coal_direct(cm, Q[:n_direct])

    free = D.min(axis=1) > 0
    n_pb = 100 if quick else 500
    Dp, pb_s = pybullet_clearance(cm, Q[:n_pb])
    diff = np.abs(Dp - D[:n_pb])
    sep = D[:n_pb] > 0
    agree_sep = float(np.nanmax(np.where(sep, diff, np.nan)))
    agree_all = float(np.nanmax(diff))
    missing = int(np.isnan(Dp).sum())
    pb_per = pb_s / n_pb
    ours_per = used_s / n
    load1 = _load()

    def ms(x):
        return f"{1e3 * x:.1f} ms"

    print(f"model: {len(cm.shapes)} shapes, {P} checked pairs (all capsule-capsule or "
          f"capsule-sphere: coal's closed forms, no GJK), built in {ms(build_s)}; "
          f"load average {load0:.2f} at the start, {load1:.2f} at the end, "
          f"{os.cpu_count()} cores", file=out)
    print(f"{n} configurations (uniform in the joint limits, seed {seed}; "
          f"{100 * free.mean():.0f} % collision-free), every checked pair; best of 3, "
          f"wall and CPU time:", file=out)
    print(f"  armplan's batch routine, one process: {ms(one_s)} wall "
          f"({', '.join(f'{1e3 * r:.1f}' for r in one_runs)}), {ms(one_cpu)} CPU, "
          f"{1e6 * one_s / n:.1f} us per configuration; results read "
          + ("through a numpy view of coal's result vector" if view_ok else
             "attribute by attribute (no view could be proved)"), file=out)
    print(f"  the same reading each pair's min_distance attribute: {ms(attr_s)} wall "
          f"{ms(attr_cpu)} CPU ({attr_s / one_s:.1f}x; results "
          f"{'identical' if same_attr else 'DIFFERENT'})", file=out)
    if two:
        print(f"  the same split over two processes: {ms(two[0])} wall "
              f"({', '.join(f'{1e3 * r:.1f}' for r in two[1])}), {ms(two[2])} CPU in both; "
              f"the helper's fork {ms(fork_s)}, once per model; results "
              f"{'identical' if same else 'DIFFERENT'}", file=out)
    else:
        print("  two processes: not run (no second core, or no fork)", file=out)
    print(f"  of which coal (computeDistances, results not read): {ms(coal_s)} wall "
          f"{ms(coal_cpu)} CPU", file=out)
    print(f"  the smallest distance only (computeDistances' own argmin, one read): "
          f"{ms(small_s)} wall {ms(small_cpu)} CPU", file=out)
    if pc_line:
        print(pc_line, file=out)
    print(f"  coal.distance called per pair from Python (poses precomputed, as from a batch FK "
          f"in numpy; {n_direct} configurations): {1e9 * direct_cpu / (n_direct * P):.0f} ns CPU "
          f"per pair, {ms(direct_s * n / n_direct)} wall {ms(direct_cpu * n / n_direct)} CPU "
          f"for {n}, before any FK", file=out)
    used_cpu = two[2] if used_s is not one_s and two else one_cpu
    print(f"aim: {TARGET_MS:g} ms for 5000 configurations with armplan's default "
          f"({default_workers} process{'es' if default_workers > 1 else ''}): "
          f"{ms(used_s * scale)} wall: {'met' if met else 'NOT met'}"
          + ("" if met else f" at load {max(load0, load1):.1f} on {os.cpu_count()} cores")
          + f"; its CPU time {ms(used_cpu * scale)} (the wall time on an idle core)", file=out)
    print(f"pybullet getClosestPoints, same shapes at the same poses: {n_pb} configurations "
          f"in {ms(pb_s)}, {1e6 * pb_per:.1f} us per configuration "
          f"({pb_per / ours_per:.1f}x armplan's time)", file=out)
    print(f"agreement coal vs pybullet: max |difference| {agree_sep:.2e} m over the "
          f"{int(sep.sum())} separated pair samples, {agree_all:.2e} m including the "
          f"{int((~sep).sum())} overlapping ones (penetration depths: Bullet's EPA)"
          + (f"; {missing} pairs beyond pybullet's 10 m query" if missing else ""), file=out)
    if helper is not None:
        helper.close()
    return {"shapes": len(cm.shapes), "pairs": P, "configurations": n,
            "coal_ms": 1e3 * used_s, "workers": default_workers,
            "one_process_ms": 1e3 * one_s, "one_process_runs_ms": [1e3 * r for r in one_runs],
            "one_process_cpu_ms": 1e3 * one_cpu, "results_view": view_ok,
            "attribute_read_ms": 1e3 * attr_s, "attribute_read_cpu_ms": 1e3 * attr_cpu,
            "attribute_read_identical": same_attr,
            "two_process_ms": 1e3 * two[0] if two else None,
            "two_process_runs_ms": [1e3 * r for r in two[1]] if two else None,
            "two_process_cpu_ms": 1e3 * two[2] if two else None,
            "fork_ms": 1e3 * fork_s if two else None, "two_process_identical": same,
            "coal_only_ms": 1e3 * coal_s, "coal_only_cpu_ms": 1e3 * coal_cpu,
            "smallest_only_ms": 1e3 * small_s, "plan_pairs": pc,
            "coal_direct_cpu_ns_per_pair": 1e9 * direct_cpu / (n_direct * P),
            "coal_direct_cpu_ms_5000": 1e3 * direct_cpu * 5000 / n_direct,
            "coal_us_per_configuration": 1e6 * ours_per, "target_ms_5000": TARGET_MS,
            "target_met": bool(met), "cpu_ms_5000": 1e3 * used_cpu * scale,
            "collision_free_fraction": float(free.mean()),
            "pybullet_configurations": n_pb, "pybullet_ms": 1e3 * pb_s,
            "pybullet_us_per_configuration": 1e6 * pb_per,
            "ratio_pybullet_to_coal": pb_per / ours_per,
            "agreement_separated_m": agree_sep, "agreement_all_m": agree_all,
            "load_average": max(load0, load1), "build_ms": 1e3 * build_s}


def _load() -> float:
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
