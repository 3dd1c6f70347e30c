"""Collision-free joint moves (``armplan bench avoid``).

100 seeded scenes (20 with ``--quick``) around the right arm (chain ``right``, 7 joints, the
left arm hanging): random boxes and spheres in front of and beside the body, a random start
and goal configuration within the joint limits that keep the margin (self and environment),
and one more obstacle placed where the arm is halfway along the straight joint move, so that
the straight move collides and every scene needs a planner. Success = a path proved clear of
the margin (every point, :mod:`armplan.path.jointplan`) within the time budget.

Rows, all on the same scenes, each with the same clearance function (coal through Pinocchio):

* armplan: OMPL RRTConnect + armplan's proofs, shortcutting and smoothing (the timed path);
* OMPL alone: RRTConnect's raw path (no shortcut, no smoothing), and OMPL's own
  ``simplifySolution`` after it; OMPL's discrete motion check only (no proof).

Also the cost of the collision constraints in the Cartesian QP: time per knot of a Cartesian
path with and without them.
"""

from __future__ import annotations

import math
import time

import numpy as np

MARGIN = 0.01        # m
BUDGET_S = 2.0       # s per move
REGION_LO = np.array([0.10, -0.75, 0.75])   # m, robot base frame: where obstacles go
REGION_HI = np.array([0.75, 0.25, 1.65])


def _scene(robot, rng, k: int):
    """(obstacles, q_start, q_goal, PlanClearance) of scene k, or None if rejected."""
    from armplan.collision import CollisionModel
    from armplan.model.shapes import Shape
    from armplan.path.clearance import PlanClearance

    chain = robot.chain("right")
    obs = []
    for i in range(int(rng.integers(2, 6))):
        T = np.eye(4)
        T[:3, 3] = rng.uniform(REGION_LO, REGION_HI)
        if rng.uniform() < 0.5:
            obs.append(Shape(f"box{i}", "box", "world", tuple(rng.uniform(0.04, 0.16, 3)), T))
        else:
            obs.append(Shape(f"ball{i}", "sphere", "world", (float(rng.uniform(0.03, 0.08)),), T))
    q_full = np.zeros(robot.nq)
    base = CollisionModel(robot, obstacles=obs, margin=MARGIN)
    pc = PlanClearance(base, chain.joint_names, q_full)
    need = MARGIN + 0.005
    Q = rng.uniform(chain.lower, chain.upper, (200, chain.n))
    ok = np.flatnonzero(pc(Q) >= need)
    if len(ok) < 2:
        return None
    qa, qb = Q[ok[0]], Q[ok[1]]
    # the blocking obstacle: a ball at the forearm's middle halfway along the straight move
    from armplan.model.kinematics import fk_frames

    qm = 0.5 * (qa + qb)
    P = fk_frames(chain, qm[None])[1][0]
    centre = 0.5 * (P[4] + P[-1])
    T = np.eye(4)
    T[:3, 3] = centre
    obs.append(Shape("blocker", "sphere", "world", (float(rng.uniform(0.04, 0.07)),), T))
    model = CollisionModel(robot, obstacles=obs, margin=MARGIN)
    pc = PlanClearance(model, chain.joint_names, q_full)
    c = pc(np.vstack([qa, qb]))
    if np.any(c < need):
        return None
    return obs, qa, qb, pc


def _load() -> str:
    try:
        with open("/proc/loadavg") as f:
            return f.read().split()[0]
    except OSError:
        return "unknown"


def scenes(robot, n: int, seed: int):
    rng = np.random.default_rng(seed)
    out, k = [], 0
    while len(out) < n and k < 50 * n:
        s = _scene(robot, rng, k)
        k += 1
        if s is not None:
            out.append(s)
    return out


def _stats(times, lengths, ok) -> dict:
    t = np.asarray(times, float)
    okk = np.asarray(ok, bool)
    L = np.asarray(lengths, float)[okk]
    return {"success": float(np.mean(okk)),
            "median_s": float(np.median(t[okk])) if okk.any() else math.nan,
            "p95_s": float(np.percentile(t[okk], 95)) if okk.any() else math.nan,
            "median_length_rad": float(np.median(L)) if L.size else math.nan}


def run(quick: bool, seed: int, out) -> dict:
    from armplan.model.robot import default_robot
    from armplan.path import jointplan as jp

    robot = default_robot()
    chain = robot.chain("right")
    n = 20 if quick else 100
    t0 = time.perf_counter()
    sc = scenes(robot, n, seed)
    t_scenes = time.perf_counter() - t0
    fig: dict = {"scenes": len(sc), "seed": seed, "margin_m": MARGIN, "budget_s": BUDGET_S,
                 "scene_build_s": t_scenes}
    # warm up (imports, first OMPL setup)
    obs, qa, qb, pc = sc[0]
    jp.plan_joint_move(qa, qb, chain.lower, chain.upper, pc.pairwise, pc.pair_lipschitz,
                       jp.MoveOptions(margin=MARGIN, seed=seed))
    rows = {"armplan": ([], [], []), "ompl_raw": ([], [], []), "ompl_simplify": ([], [], [])}
    checks, straight = [], 0
    per_check = []
    for i, (obs, qa, qb, pc) in enumerate(sc):
        o = jp.MoveOptions(margin=MARGIN, seed=seed + i, time_budget=BUDGET_S)
        t1 = time.perf_counter()
        try:
            mv = jp.plan_joint_move(qa, qb, chain.lower, chain.upper, pc.pairwise,
                                    pc.pair_lipschitz, o)
            ok, L = True, mv.length_rad
            checks.append(mv.checks)
            straight += mv.straight
        except Exception:
            ok, L = False, math.nan
        rows["armplan"][0].append(time.perf_counter() - t1)
        rows["armplan"][1].append(L)
        rows["armplan"][2].append(ok)
        thr = MARGIN + o.state_slack
        for key, simp in (("ompl_raw", False), ("ompl_simplify", True)):
            t1 = time.perf_counter()
            raw = jp.ompl_plan(qa, qb, chain.lower, chain.upper,
                               lambda q: bool(pc(q[None])[0] >= thr), pc.lipschitz,
                               seconds=BUDGET_S, seed=seed + i, resolution=o.resolution,
                               simplify=simp)
            rows[key][0].append(time.perf_counter() - t1)
            rows[key][1].append(jp.path_length(raw) if raw is not None else math.nan)
            rows[key][2].append(raw is not None)
        Qc = np.random.default_rng(i).uniform(chain.lower, chain.upper, (200, chain.n))
        t1 = time.perf_counter()
        pc(Qc)
        per_check.append((time.perf_counter() - t1) / 200)
    for key, (t, L, ok) in rows.items():
        fig[key] = _stats(t, L, ok)
    fig["armplan"]["straight_clear"] = straight
    fig["armplan"]["median_checks"] = float(np.median(checks)) if checks else math.nan
    fig["clearance_per_config_s"] = float(np.median(per_check))
    fig["pairs_median"] = float(np.median([len(s[3].pairs) for s in sc]))

    print(f"chain right (7 DOF), {len(sc)} scenes (seed {seed}): 3-6 random boxes and balls, "
          f"a ball on the straight move; margin {1e3 * MARGIN:.0f} mm, budget {BUDGET_S:g} s "
          f"per move", file=out)
    print(f"  clearance of one configuration: {1e6 * fig['clearance_per_config_s']:.1f} us "
          f"({fig['pairs_median']:.0f} pairs, coal through Pinocchio)", file=out)
    labels = {"armplan": "armplan (RRTConnect + proof, shortcut, smoothing)",
              "ompl_raw": "OMPL RRTConnect alone (raw path)",
              "ompl_simplify": "OMPL RRTConnect + its simplifySolution"}
    for key, lab in labels.items():
        s = fig[key]
        print(f"  {lab:52s}: success {100 * s['success']:5.1f} %, median "
              f"{1e3 * s['median_s']:7.1f} ms, p95 {1e3 * s['p95_s']:7.1f} ms, median length "
              f"{s['median_length_rad']:.3f} rad", file=out)
    print(f"  armplan: {fig['armplan']['median_checks']:.0f} clearance checks per move "
          f"(median); load average {_load()}", file=out)
    fig["qp"] = _qp_cost(robot, out)
    from armplan_cli import bench_avoid_trajopt

    fig["trajopt"] = bench_avoid_trajopt.run(quick, out)
    return fig


def _qp_cost(robot, out) -> dict:
    """Time per knot of a Cartesian path (chain right, a line past a ball beside the forearm)
    with and without the collision constraints in the QP (best of 3 each)."""
    from armplan.collision import CollisionModel
    from armplan.model.shapes import Shape
    from armplan.path.follow import PathOptions, Waypoint, plan_path

    chain = robot.chain("right")
    T = np.eye(4)
    T[:3, 3] = [0.30, -0.42, 1.00]
    model = CollisionModel(robot, obstacles=[Shape("ball", "sphere", "world", (0.06,), T)],
                           margin=MARGIN)
    wps = [Waypoint(position=np.array([0.45, -0.30, 1.05])),
           Waypoint(position=np.array([0.40, 0.05, 1.05]))]
    q0 = np.array([0.0, 0.0, 0.0, -0.6, 0.0, -1.4, 0.0])
    fig = {}
    for key, cm in (("without", None), ("with", model)):
        best = math.inf
        for _ in range(3):
            t0 = time.perf_counter()
            p = plan_path(chain, wps, q_start=q0, options=PathOptions(), collision=cm)
            best = min(best, time.perf_counter() - t0)
        fig[key] = {"s": best, "knots": int(p.info["knots"]),
                    "per_knot_s": best / int(p.info["knots"]),
                    "qp_solves": int(p.info.get("qp_solves", 0))}
    fig["ratio_per_knot"] = fig["with"]["per_knot_s"] / fig["without"]["per_knot_s"]
    print(f"  Cartesian QP (line past a ball, chain right): {1e3 * fig['without']['per_knot_s']:.2f}"
          f" ms/knot without collision rows ({fig['without']['knots']} knots), "
          f"{1e3 * fig['with']['per_knot_s']:.2f} ms/knot with ({fig['with']['knots']} knots, "
          f"{len(model.pairs)} pairs checked): {fig['ratio_per_knot']:.1f}x", file=out)
    return fig
