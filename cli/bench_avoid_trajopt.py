"""A row of ``armplan bench avoid``: the cost of the clearance constraints in the free-path
trajectory optimization (``timing.method: optimal``), on the bundled example
``problems/around_post.yaml``.

The example's one move is solved three ways in the same run, each from a fresh NLP build:
without clearance rows from the straight joint path (what ``optimal`` did before, the move then
cuts through the post), without clearance rows from the path stage's collision-free move (the
same warm start and reference as with rows: the rows' own cost), and with the rows. Wall and
CPU time of the build and of IPOPT, iterations, the duration and coal's minimum clearance at
1 kHz of each; the load average beside them.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

EXAMPLE = Path(__file__).resolve().parents[1] / "problems" / "around_post.yaml"


def _load() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "-"


def run(quick: bool, out) -> dict:
    """Print the row (three solves, or two with ``quick``) and return its figures."""
    from armplan.collision.smooth import SmoothClearance
    from armplan.collision.validate import collision_model
    from armplan.model.dynamics import Dynamics
    from armplan.pipeline import run_path, timing_limits
    from armplan.problem.build import load_problem
    from armplan.timing.methods import segment_end_knots
    from armplan.timing import trajopt

    pb = load_problem(EXAMPLE)
    cm = collision_model(pb)
    path = run_path(pb, cm)
    robot = pb.robot
    chain = robot.chain(path.chain)
    dyn = Dynamics.from_robot(robot)
    lim, _ = timing_limits(pb, path.joint_names)
    q_full = np.array([pb.start.get(n, 0.0) for n in robot.joint_names])
    kn = segment_end_knots(path)
    qa, qb = path.q[kn[0]], path.q[kn[-1]]
    ref = trajopt.sub_path(path, int(kn[0]), int(kn[-1]))
    N = pb.timing.intervals
    cases = [("without rows, straight warm start", {}),
             ("without rows, path-stage warm start", {"reference_path": ref}),
             ("with clearance rows", {"reference_path": ref})]
    if quick:
        cases = [cases[0], cases[2]]
    fig: dict = {"example": EXAMPLE.name, "intervals": N, "rows": []}
    print(f"  timing.method optimal on {EXAMPLE.name} (one move, N = {N}), each from a fresh "
          f"NLP build (load {_load()}):", file=out)
    for label, kw in cases:
        trajopt.clear_builds()
        sc = SmoothClearance(cm, chain.joint_names, q_full) if label.startswith("with ") else None
        t0, c0 = time.perf_counter(), time.process_time()
        tr = trajopt.optimize_free(chain, dyn, qa, qb, limits=lim, n_intervals=N, dt=1e-3,
                                   clearance=sc, **kw)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        if sc is None:
            sc = SmoothClearance(cm, chain.joint_names, q_full)
        cmin = float(sc.coal(tr.q).min())
        info = tr.report.extras
        row = {"case": label, "wall_s": wall, "cpu_s": cpu, "build_s": info["build_time"],
               "ipopt_s": info["ipopt_time"], "iterations": info["ipopt_iterations"],
               "refits": info["refits"], "duration_s": tr.duration, "min_clearance_m": cmin,
               "rows_per_point": info.get("clearance", {}).get("rows_per_point", 0)}
        fig["rows"].append(row)
        print(f"    {label:36s}: {wall:6.2f} s wall, {cpu:6.2f} s cpu (build {row['build_s']:.2f} "
              f"s, IPOPT {row['ipopt_s']:.2f} s wall, {row['iterations']} it., {row['refits']} "
              f"re-solves), {row['rows_per_point']} rows/point, duration {tr.duration:.3f} s, "
              f"min clearance {1e3 * cmin:+.1f} mm", file=out)
    a, b = fig["rows"][-2], fig["rows"][-1]
    fig["ratio_cpu"] = b["cpu_s"] / a["cpu_s"]
    print(f"    clearance rows cost {fig['ratio_cpu']:.2f}x the CPU time of the solve beside "
          f"them (load {_load()})", file=out)
    return fig
