"""Collision-free joint moves (``armplan bench avoid``).

100 seeded scenes (12 with ``--quick``) around the right arm (chain ``right``, 7 joints, the
left arm hanging): 2-5 random boxes and spheres in front of and beside the body, a random
start and goal configuration within the joint limits that keep the margin + 5 mm (self and
environment), and one more ball placed where the forearm is halfway along the straight joint
move, so that the straight move collides and every scene needs a planner. **Every scene is
feasible by construction**: a witness path start -> via -> goal (a random via configuration)
is proved by conservative advancement to keep the margin + 5 mm everywhere; candidate scenes
with no such witness in 4 x 64 tries are not used (their count is printed), and none is
dropped after planning. Success = a path proved clear of the margin at every point
(:mod:`armplan.path.jointplan`) within the move's time budget, which bounds planning, proofs,
shortcuts and smoothing.

Rows, all on the same scenes and with the same start, goal and seed:

* armplan: OMPL RRTConnect + armplan's proofs, shortcutting and smoothing (the timed path);
* OMPL alone: RRTConnect's raw path (no shortcut, no smoothing), and OMPL's own
  ``simplifySolution`` after it: the same state test (coal, margin + 5 mm), OMPL's discrete
  motion check only;
* roboplan (``pip install roboplan``, when installed): its RRT-Connect on the same robot URDF,
  pairs and obstacles (inflated by the margin: it tests contact only; :mod:`armplan_cli.peer_roboplan`).

For the peers, the share of their paths that armplan's proof finds clear of the margin (and
of contact) at every point is printed too. Times are wall (``perf_counter``) and CPU
(``process_time``) per move, with the load average; the load inflates wall times.

Also the cost of the collision constraints in the Cartesian QP: time per knot of a Cartesian
path with and without them.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np

MARGIN = 0.01        # m
EXTRA = 0.005        # m: start, goal and witness keep MARGIN + EXTRA
BUDGET_S = 2.0       # s per move
SCENES = 100
QUICK_SCENES = 12
REGION_LO = np.array([0.10, -0.75, 0.75])   # m, robot base frame: where obstacles go
REGION_HI = np.array([0.75, 0.25, 1.65])


def _witness(pc, qa, qb, lower, upper, rng, need: float, tries: int = 4, batch: int = 64):
    """A via configuration V with qa -> V -> qb proved to keep ``need`` (m) everywhere, or
    None."""
    from armplan.path.jointplan import segments_clear

    for _ in range(tries):
        V = rng.uniform(lower, upper, (batch, qa.shape[0]))
        V = V[pc(V) >= need]
        if not len(V):
            continue
        V = V[segments_clear(np.repeat(qa[None], len(V), 0), V, pc.proof_clearance,
                             pc.pair_lipschitz, need)[0]]
        if not len(V):
            continue
        ok = segments_clear(V, np.repeat(qb[None], len(V), 0), pc.proof_clearance,
                            pc.pair_lipschitz, need)[0]
        if ok.any():
            return V[int(np.argmax(ok))]
    return None


def _scene(robot, rng, k: int):
    """(obstacles, q_start, q_goal, PlanClearance) of scene k, or the reason it is rejected."""
    from armplan.collision import CollisionModel
    from armplan.model.kinematics import fk_frames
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
    need = MARGIN + EXTRA
    Q = rng.uniform(chain.lower, chain.upper, (200, chain.n))
    ok = np.flatnonzero(pc(Q) >= need)
    if len(ok) < 2:
        return "ends"
    qa, qb = Q[ok[0]], Q[ok[1]]
    # the blocking obstacle: a ball at the forearm's middle halfway along the straight move
    qm = 0.5 * (qa + qb)
    P = fk_frames(chain, qm[None])[1][0]
    T = np.eye(4)
    T[:3, 3] = 0.5 * (P[4] + P[-1])
    obs.append(Shape("blocker", "sphere", "world", (float(rng.uniform(0.04, 0.07)),), T))
    model = CollisionModel(robot, obstacles=obs, margin=MARGIN)
    pc = PlanClearance(model, chain.joint_names, q_full)
    if np.any(pc(np.vstack([qa, qb])) < need):
        return "ends"
    if _witness(pc, qa, qb, chain.lower, chain.upper, rng, need) is None:
        return "witness"
    return obs, qa, qb, pc


def _load() -> str:
    try:
        return " ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "unknown"


def scenes(robot, n: int, seed: int, rejected: dict | None = None):
    """n feasible scenes (see the module docstring); ``rejected`` counts the candidates not
    used, by reason (``ends``: start or goal closer than margin + 5 mm; ``witness``: no
    proved witness path found)."""
    rng = np.random.default_rng(seed)
    out, k = [], 0
    rej = rejected if rejected is not None else {}
    while len(out) < n and k < 50 * n:
        s = _scene(robot, rng, k)
        k += 1
        if isinstance(s, str):
            rej[s] = rej.get(s, 0) + 1
        else:
            out.append(s)
    return out


def _stats(wall, cpu, lengths, ok) -> dict:
    w = np.asarray(wall, float)
    c = np.asarray(cpu, float)
    okk = np.asarray(ok, bool)
    L = np.asarray(lengths, float)[okk]
    some = bool(okk.any())
    return {"success": float(np.mean(okk)) if okk.size else math.nan,
            "solved": int(okk.sum()), "scenes": int(okk.size),
            "median_s": float(np.median(w[okk])) if some else math.nan,
            "p95_s": float(np.percentile(w[okk], 95)) if some else math.nan,
            "median_cpu_s": float(np.median(c[okk])) if some else math.nan,
            "p95_cpu_s": float(np.percentile(c[okk], 95)) if some else math.nan,
            "median_length_rad": float(np.median(L)) if L.size else math.nan}


class _Row:
    def __init__(self) -> None:
        self.wall, self.cpu, self.length, self.ok = [], [], [], []
        self.proved, self.contact_free = [], []

    def add(self, wall: float, cpu: float, length: float, ok: bool) -> None:
        self.wall.append(wall)
        self.cpu.append(cpu)
        self.length.append(length)
        self.ok.append(ok)

    def figures(self) -> dict:
        f = _stats(self.wall, self.cpu, self.length, self.ok)
        if self.proved:
            f["proved_margin"] = float(np.mean(self.proved))
            f["proved_contact_free"] = float(np.mean(self.contact_free))
        return f


def _check_path(row: _Row, P, pc) -> None:
    """Is a peer's path clear of the margin (and of contact) at every point? (armplan's
    proof, which the peers' discrete checks are not)."""
    from armplan.path.jointplan import segments_clear

    if P is None:
        return
    ok_m = segments_clear(P[:-1], P[1:], pc.proof_clearance, pc.pair_lipschitz, MARGIN)[0]
    ok_c = segments_clear(P[:-1], P[1:], pc.proof_clearance, pc.pair_lipschitz, 0.0)[0]
    row.proved.append(bool(ok_m.all()))
    row.contact_free.append(bool(ok_c.all()))


def _timed(fn):
    t0, c0 = time.perf_counter(), time.process_time()
    r = fn()
    return r, time.perf_counter() - t0, time.process_time() - c0


def run(quick: bool, seed: int, out) -> dict:
    from armplan.errors import PlanningError
    from armplan.model.robot import default_robot
    from armplan.path import jointplan as jp
    from armplan_cli import peer_roboplan

    robot = default_robot()
    chain = robot.chain("right")
    n = QUICK_SCENES if quick else SCENES
    rejected: dict = {}
    sc, t_scenes, _ = _timed(lambda: scenes(robot, n, seed, rejected))
    fig: dict = {"scenes": len(sc), "seed": seed, "margin_m": MARGIN, "budget_s": BUDGET_S,
                 "scene_build_s": t_scenes, "rejected_candidates": rejected,
                 "load_before": _load()}
    # warm up (imports, first OMPL setup) with a generous budget: not timed
    obs, qa, qb, pc = sc[0]
    jp.plan_joint_move(qa, qb, chain.lower, chain.upper, pc.proof_clearance, pc.pair_lipschitz,
                       jp.MoveOptions(margin=MARGIN, seed=seed, time_budget=60.0),
                       is_clear=pc.is_clear, exact=pc.pairwise)
    peer = peer_roboplan.RoboplanPeer(robot, "right", MARGIN) if peer_roboplan.available() \
        else None
    rows = {"armplan": _Row(), "ompl_raw": _Row(), "ompl_simplify": _Row()}
    if peer is not None:
        rows["roboplan"] = _Row()
    phases, checks, failures = [], [], []
    per_check = []
    thr = MARGIN + jp.MoveOptions().state_slack
    for i, (obs, qa, qb, pc) in enumerate(sc):
        o = jp.MoveOptions(margin=MARGIN, seed=seed + i, time_budget=BUDGET_S)

        def armplan():
            try:
                return jp.plan_joint_move(qa, qb, chain.lower, chain.upper, pc.proof_clearance,
                                          pc.pair_lipschitz, o, is_clear=pc.is_clear,
                                          exact=pc.pairwise)
            except PlanningError as exc:
                return exc
        mv, w, c = _timed(armplan)
        ok = not isinstance(mv, PlanningError)
        if ok and mv.min_clearance < MARGIN:     # would be a defect of the proofs: shown
            mv = PlanningError(f"knots at {1e3 * mv.min_clearance:.2f} mm, below the margin")
            ok = False
        rows["armplan"].add(w, c, mv.length_rad if ok else math.nan, ok)
        if ok:
            checks.append(mv.checks)
            phases.append((mv.plan_s, mv.prove_s, mv.shortcut_s, mv.smooth_s))
        else:
            failures.append({"scene": i, "error": str(mv)})
        for key, simp in (("ompl_raw", False), ("ompl_simplify", True)):
            raw, w, c = _timed(lambda: jp.ompl_plan(
                qa, qb, chain.lower, chain.upper, lambda q: pc.is_clear(q, thr),
                pc.pair_lipschitz.max(axis=0), seconds=BUDGET_S, seed=seed + i,
                resolution=o.resolution, simplify=simp))
            rows[key].add(w, c, jp.path_length(raw) if raw is not None else math.nan,
                          raw is not None)
            _check_path(rows[key], raw, pc)
        if peer is not None:
            peer.set_obstacles(obs)
            P, w, c = _timed(lambda: peer.plan(qa, qb, BUDGET_S, seed + i))
            rows["roboplan"].add(w, c, jp.path_length(P) if P is not None else math.nan,
                                 P is not None)
            _check_path(rows["roboplan"], P, pc)
        Qc = np.random.default_rng(i).uniform(chain.lower, chain.upper, (200, chain.n))
        _, w, _ = _timed(lambda: pc(Qc))
        per_check.append(w / 200)
    for key, row in rows.items():
        fig[key] = row.figures()
    fig["armplan"]["median_checks"] = float(np.median(checks)) if checks else math.nan
    fig["armplan"]["median_phase_s"] = dict(zip(("plan", "prove", "shortcut", "smooth"),
                                               np.median(np.array(phases), axis=0).tolist()
                                               if phases else [math.nan] * 4))
    fig["armplan"]["failures"] = failures
    fig["clearance_per_config_s"] = float(np.median(per_check))
    fig["pairs_median"] = float(np.median([len(s[3].pairs) for s in sc]))
    fig["load_after"] = _load()

    rej = ", ".join(f"{v} {k}" for k, v in sorted(rejected.items())) or "none"
    print(f"chain right (7 DOF), {len(sc)} scenes (seed {seed}): 2-5 random boxes and balls + "
          f"a ball on the straight move; each feasible by construction (a witness path proved "
          f"to keep {1e3 * (MARGIN + EXTRA):.0f} mm); candidates not used: {rej}", file=out)
    print(f"  margin {1e3 * MARGIN:.0f} mm, budget {BUDGET_S:g} s per move (planning, proofs, "
          f"shortcuts, smoothing); clearance of one configuration "
          f"{1e6 * fig['clearance_per_config_s']:.1f} us ({fig['pairs_median']:.0f} pairs, "
          "coal through Pinocchio)", file=out)
    labels = {"armplan": "armplan (RRTConnect + proofs, shortcut, smoothing)",
              "ompl_raw": "OMPL RRTConnect alone (raw path)",
              "ompl_simplify": "OMPL RRTConnect + its simplifySolution",
              "roboplan": "roboplan RRT-Connect (its raw path)"}
    print(f"  {'':52s}  success   median    p95 wall  median CPU  length   kept margin / "
          "contact-free (proof)", file=out)
    for key, row in rows.items():
        s = fig[key]
        tail = ("every point proved" if key == "armplan" else
                f"{100 * s.get('proved_margin', math.nan):5.1f} % / "
                f"{100 * s.get('proved_contact_free', math.nan):5.1f} %")
        print(f"  {labels[key]:52s}: {100 * s['success']:5.1f} %  {1e3 * s['median_s']:7.1f} ms "
              f"{1e3 * s['p95_s']:7.1f} ms  {1e3 * s['median_cpu_s']:7.1f} ms  "
              f"{s['median_length_rad']:6.3f} rad  {tail}", file=out)
    if peer is None:
        print("  roboplan: not installed (pip install roboplan, or the .[peers] extra)", file=out)
    ph = fig["armplan"]["median_phase_s"]
    print(f"  armplan: median {fig['armplan']['median_checks']:.0f} clearance checks per move; "
          f"median phase times (wall): OMPL {1e3 * ph['plan']:.1f} ms, proofs of its edges "
          f"{1e3 * ph['prove']:.1f} ms, shortcuts {1e3 * ph['shortcut']:.1f} ms, smoothing "
          f"{1e3 * ph['smooth']:.1f} ms", file=out)
    for f in failures:
        print(f"  armplan failed scene {f['scene']}: {f['error']}", file=out)
    print(f"  load average before {fig['load_before']}, after {fig['load_after']}", file=out)
    fig["qp"] = _qp_cost(robot, out, reps=1 if quick else 3)
    from armplan_cli import bench_avoid_trajopt

    fig["trajopt"] = bench_avoid_trajopt.run(quick, out)
    return fig


def _qp_cost(robot, out, reps: int = 3) -> dict:
    """Time per knot of a Cartesian path (chain right, a line past a ball beside the forearm)
    with and without the collision constraints in the QP (best of ``reps`` each, wall and
    CPU)."""
    from armplan.collision import CollisionModel
    from armplan.model.shapes import Shape
    from armplan.path.follow import PathOptions, Waypoint, plan_path
    from armplan.model.moving import MovingJoints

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
        best, best_cpu = math.inf, math.inf
        for _ in range(reps):
            p, w, c = _timed(lambda: plan_path(MovingJoints(robot, chain.name), [wps], q_start=q0,
                                               options=PathOptions(),
                                               collision=cm))
            best, best_cpu = min(best, w), min(best_cpu, c)
        fig[key] = {"s": best, "cpu_s": best_cpu, "knots": p.report.knots,
                    "per_knot_s": best / p.report.knots,
                    "per_knot_cpu_s": best_cpu / p.report.knots,
                    "qp_solves": p.report.qp_solves}
    fig["ratio_per_knot"] = fig["with"]["per_knot_s"] / fig["without"]["per_knot_s"]
    fig["ratio_per_knot_cpu"] = fig["with"]["per_knot_cpu_s"] / fig["without"]["per_knot_cpu_s"]
    print(f"  Cartesian QP (line past a ball, chain right): without collision rows "
          f"{1e3 * fig['without']['per_knot_s']:.2f} ms/knot wall, "
          f"{1e3 * fig['without']['per_knot_cpu_s']:.2f} CPU ({fig['without']['knots']} knots); "
          f"with: {1e3 * fig['with']['per_knot_s']:.2f} wall, "
          f"{1e3 * fig['with']['per_knot_cpu_s']:.2f} CPU ({fig['with']['knots']} knots, "
          f"{len(model.pairs)} pairs checked): {fig['ratio_per_knot']:.1f}x wall, "
          f"{fig['ratio_per_knot_cpu']:.1f}x CPU", file=out)
    return fig
