"""How the cost of ``armplan plan`` grows with the number of waypoints (10, 100, 1000).

Each size is the same kind of problem: chain ``right_arm``, position-only waypoints 9.8 mm
apart on a circle of radius 5 cm in front of the chest (32 per lap, so 1000 waypoints go
31 times round: the hand's travel, and so the work, is proportional to the count), starting
with the hand on the circle (no approach segment: no fixed cost of geometry), timing
toppra with 2 grid points per waypoint (at least 100), simulation and plots off. Each problem
goes through ``armplan.problem.parse_problem`` and ``armplan.pipeline.plan_problem``.

Two runs per size: one timed (wall time per pipeline stage), one under ``tracemalloc`` for the
peak of Python-tracked allocations (numpy arrays included; memory held by C libraries such as
OSQP, CasADi or Pinocchio is not seen). ``maxrss`` is the growth of the process's resident-set
high-water mark (``resource.getrusage``) during the timed run: it only moves when a run needs
more than any earlier one, so it is 0 for sizes that fit in what was already used.
"""

from __future__ import annotations

import math
import resource
import sys
import time
import tracemalloc

import numpy as np

SIZES = (10, 100, 1000)
QUICK_SIZES = (10, 100)
CENTRE = (0.40, -0.20, 1.15)  # m, robot base frame: in front of the right shoulder
RADIUS = 0.05  # m
PER_LAP = 32  # waypoints per lap: 2 pi 0.05 / 32 = 9.8 mm apart
GRID_PER_WAYPOINT = 2
STAGES = ("load", "model", "ik_and_path", "timing", "limit_check", "other")


def _circle(t: np.ndarray) -> np.ndarray:
    cx, cy, cz = CENTRE
    return np.column_stack([np.full(t.shape, cx), cy + RADIUS * np.sin(t),
                            cz + RADIUS * np.cos(t)])


def start_degrees() -> dict[str, float]:
    """The start configuration (deg): an IK solution with the hand on the circle's top, so
    that no approach segment from home adds a fixed cost to every size."""
    from armplan.ik import solve_ik
    from armplan.model.robot import default_robot

    chain = default_robot().chain("right_arm")
    seed = np.clip([0.0, -0.6, 0.0, -1.4, 0.0], chain.lower, chain.upper)  # elbow bent
    r = solve_ik(chain, _circle(np.zeros(1))[0], seed=seed)
    if not r.success:
        raise RuntimeError(f"bench scale: no IK solution for the start ({r.reason})")
    # rounded to 0.1 deg (the hand moves < 1 mm): the loader flags degree values within
    # 0.005 of a multiple of pi (6.2855 deg "looks like 2pi") as radians typed by mistake
    return {n: round(math.degrees(v), 1) for n, v in zip(chain.joint_names, r.q)}


def problem_doc(n: int, seed: int, start: dict[str, float]) -> dict:
    """The problem file (as a dict) of ``n`` waypoints, after the start on the circle."""
    pts = _circle(2 * math.pi * np.arange(1, n + 1) / PER_LAP)
    return {"name": f"scale{n}", "chain": "right_arm", "start": start,
            "waypoints": [{"position": [float(x) for x in p]} for p in pts],
            "timing": {"method": "toppra", "grid_points": max(100, GRID_PER_WAYPOINT * n)},
            "simulation": {"enabled": False}, "output": {"plots": False}, "seed": seed}


def _maxrss_mb() -> float:
    kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux, bytes on macOS
    return kb / (1024.0 ** 2 if sys.platform == "darwin" else 1024.0)


def plan_once(n: int, seed: int, start: dict[str, float]) -> dict:
    """Plan the problem of ``n`` waypoints; wall time per stage (s) and the run's figures."""
    from armplan.pipeline import plan_problem
    from armplan.problem.build import parse_problem

    doc = problem_doc(n, seed, start)
    t0 = time.perf_counter()
    problem = parse_problem(doc, source=f"<bench scale {n}>")
    t_load = time.perf_counter() - t0
    result = plan_problem(problem)
    total = time.perf_counter() - t0
    st = {"load": t_load, **{k: float(v) for k, v in result.stage_s.items()}}
    st["other"] = total - sum(st.values())
    return {"stages": st, "total_s": total, "knots": result.path.report.knots,
            "samples": int(result.traj.t.shape[0]), "duration_s": float(result.traj.duration),
            "passed": result.passed}


def _exponent(a: float, b: float, na: int, nb: int) -> float:
    """Growth exponent k of t ~ n^k between two sizes (1 = linear)."""
    if a <= 0 or b <= 0:
        return float("nan")
    return math.log(b / a) / math.log(nb / na)


def run(quick: bool, seed: int, out) -> dict:
    sizes = QUICK_SIZES if quick else SIZES
    start = start_degrees()
    plan_once(3, seed, start)  # warm-up: imports, the robot's caches, the solvers' first builds
    rows = []
    for n in sizes:
        rss0 = _maxrss_mb()
        r = plan_once(n, seed, start)
        r["maxrss_delta_mb"] = _maxrss_mb() - rss0
        tracemalloc.start()
        try:
            plan_once(n, seed, start)
            r["tracemalloc_peak_mb"] = tracemalloc.get_traced_memory()[1] / 2 ** 20
        finally:
            tracemalloc.stop()
        r["waypoints"] = n
        r["ms_per_waypoint"] = 1e3 * r["total_s"] / n
        rows.append(r)

    print(f"chain right_arm, waypoints {2 * math.pi * RADIUS / PER_LAP * 1e3:.1f} mm apart on "
          f"a {RADIUS * 100:g} cm circle ({PER_LAP} per lap), toppra with "
          f"{GRID_PER_WAYPOINT} grid points per waypoint (>= 100), simulation and plots off",
          file=out)
    head = (f"{'waypoints':>9} {'knots':>6} {'samples':>8} "
            + " ".join(f"{k:>11}" for k in STAGES)
            + f" {'total s':>8} {'ms/wp':>7} {'peak MB':>8} {'maxrss+MB':>9}")
    print(head, file=out)
    for r in rows:
        print(f"{r['waypoints']:>9} {r['knots']:>6} {r['samples']:>8} "
              + " ".join(f"{r['stages'].get(k, 0.0):>11.3f}" for k in STAGES)
              + f" {r['total_s']:>8.2f} {r['ms_per_waypoint']:>7.2f} "
              f"{r['tracemalloc_peak_mb']:>8.1f} {r['maxrss_delta_mb']:>9.1f}", file=out)
    print("  stage times in s (wall); peak MB: tracemalloc peak of the run; maxrss+MB: growth "
          "of the process's max RSS", file=out)
    growth = {}
    base = rows[0]
    for r in rows[1:]:
        key = f"{base['waypoints']}->{r['waypoints']}"
        g = {k: _exponent(base["stages"].get(k, 0.0), r["stages"].get(k, 0.0),
                          base["waypoints"], r["waypoints"]) for k in STAGES}
        g["total"] = _exponent(base["total_s"], r["total_s"], base["waypoints"], r["waypoints"])
        g["per_waypoint_ratio"] = r["ms_per_waypoint"] / base["ms_per_waypoint"]
        growth[key] = g
    for a, b in zip(rows[:-1], rows[1:]):
        key = f"{a['waypoints']}->{b['waypoints']}"
        g = {k: _exponent(a["stages"].get(k, 0.0), b["stages"].get(k, 0.0), a["waypoints"],
                          b["waypoints"]) for k in STAGES}
        g["total"] = _exponent(a["total_s"], b["total_s"], a["waypoints"], b["waypoints"])
        g["per_waypoint_ratio"] = b["ms_per_waypoint"] / a["ms_per_waypoint"]
        growth[key] = g
    print("growth exponent k of time ~ n^k (1 = linear) and ratio of time per waypoint:",
          file=out)
    for key, g in growth.items():
        print(f"  {key:>10}: " + ", ".join(f"{k} {g[k]:.2f}" for k in STAGES + ("total",))
              + f"; time per waypoint x{g['per_waypoint_ratio']:.2f}", file=out)
    return {"sizes": list(sizes), "rows": rows, "growth": growth,
            "memory": "tracemalloc_peak_mb: peak of Python-tracked allocations during a second "
                      "run of each size; maxrss_delta_mb: growth of getrusage max RSS during "
                      "the timed run"}
