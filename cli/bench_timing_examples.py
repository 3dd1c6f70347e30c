"""The jerk-limited CasADi path timing (pathipm, IPOPT as the fallback) of every bundled example
that plans: the path its path stage makes, the problem's own limits, ``timing.method: casadi``
whatever the file names; duration, wall and CPU time of the whole timing call (toppra start,
solves, 1 kHz rebuilds and checks) against issue 16's <= 0.5 s per example, and the duration
against IPOPT run to convergence (``ipopt-converged``, tol 1e-10: the reference; its build
takes 1-25 s per example)."""

from __future__ import annotations

import time
from pathlib import Path

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"
TARGET = 0.5
"""Target time (s) of the jerk-limited timing per bundled example (issue 16)."""


def example_rows(out) -> list[dict]:
    from armplan.collision.validate import collision_model
    from armplan.model.dynamics import Dynamics
    from armplan.model.moving import MovingJoints
    from armplan.pipeline import run_path, timing_limits
    from armplan.problem.build import load_problem
    from armplan.timing.optimize import optimize_path_timing

    rows = []
    print(f"\njerk-limited CasADi path timing of the bundled examples (timing.method casadi; "
          f"target <= {TARGET:g} s per example)", file=out)
    print(f"{'example':16s} {'intervals':>9s} {'T [s]':>7s} {'wall [ms]':>10s} {'CPU [ms]':>9s}"
          f" {'it (re-solves)':>15s} {'solver':>8s} {'max ratio':>9s} {'T ref [s]':>9s} "
          f"{'|dT|/T':>7s}  verdict", file=out)
    for f in sorted(PROBLEMS.glob("*.yaml")):
        if f.stem.startswith("fail_"):
            continue
        pr = load_problem(f)
        path = run_path(pr, collision_model(pr))
        dyn = Dynamics.from_robot(pr.robot, payload=pr.payload or None)
        moving = MovingJoints(pr.robot, path.chain)
        chain = moving.chain  # None: every robot joint
        limits, _ = timing_limits(pr, path.joint_names)
        o = pr.timing
        t0, c0 = time.perf_counter(), time.process_time()
        tr = optimize_path_timing(path, MovingJoints.of(dyn.robot, chain), dyn, limits,
                                  n_grid=o.grid_points,
                                  sd_start=o.start_velocity, sd_end=o.end_velocity,
                                  dt=pr.output.sample_period)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        ref = optimize_path_timing(path, MovingJoints.of(dyn.robot, chain), dyn, limits,
                                   n_grid=o.grid_points,
                                   sd_start=o.start_velocity, sd_end=o.end_velocity,
                                   dt=pr.output.sample_period,
                                   solvers=("ipopt-converged",)).duration
        inf = tr.report.as_dict()
        r = {"example": f.stem, "N": inf["grid_size"], "duration": tr.duration, "time": wall,
             "cpu": cpu, "iterations": inf["nlp_iterations"], "refits": inf["refits"],
             "solver": inf["solver"], "max_ratio": max(inf["limit_ratios"]["max"].values()),
             "reference": ref, "vs_reference": tr.duration / ref - 1}
        if all(w.segment == "joint" for t in pr.targets for w in t.waypoints):
            r["ruckig"] = _ruckig_row(path, moving, dyn, limits, pr)
        rows.append(r)
        its = f"{r['iterations']} ({r['refits']})"
        print(f"{r['example']:16s} {r['N']:9d} {r['duration']:7.3f} {1e3 * wall:10.0f} "
              f"{1e3 * cpu:9.0f} {its:>15s} {r['solver']:>8s}"
              f" {r['max_ratio']:9.4f} {ref:9.3f} {abs(r['vs_reference']):7.1e}  wall "
              f"{'met' if wall <= TARGET else 'missed'}, CPU {'met' if cpu <= TARGET else 'missed'}"
              f", duration {'met' if abs(r['vs_reference']) <= 1e-3 else 'missed'}",
              file=out, flush=True)
    _print_ruckig(rows, out)
    return rows


def _ruckig_row(path, moving, dyn, limits, pr) -> dict:
    """ruckig (``timing.method: ruckig``) on an example made only of joint moves: the same
    path stage's segment ends and the same limits as the CasADi row."""
    from armplan.timing.check import check_trajectory
    from armplan.timing.methods import TIMING_METHODS
    t0, c0 = time.perf_counter(), time.process_time()
    tr = TIMING_METHODS["ruckig"].run(path, moving, dyn, limits, pr.timing,
                                      pr.output.sample_period)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    rep = check_trajectory(tr, dyn, moving, limits)
    return {"duration": tr.duration, "time": wall, "cpu": cpu,
            "max_ratio": max(rep.max(k) for k in ("velocity", "acceleration", "jerk",
                                                  "effort"))}


def _print_ruckig(rows: list[dict], out) -> None:
    """The examples made only of joint moves: ruckig against the CasADi timing of the same
    joint path under the same limits (what the default would do for them)."""
    jm = [r for r in rows if "ruckig" in r]
    if not jm:
        return
    print("\nexamples made only of joint moves: ruckig between the segment ends (leaves the "
          "path stage's joint path) against the CasADi timing of that path, same limits",
          file=out)
    for r in jm:
        k = r["ruckig"]
        print(f"  {r['example']:14s} ruckig {k['duration']:.3f} s ({1e3 * k['time']:.0f} ms wall,"
              f" {1e3 * k['cpu']:.0f} ms CPU, max ratio {k['max_ratio']:.4f}); casadi "
              f"{r['duration']:.3f} s = {r['duration'] / k['duration']:.3f}x ruckig's",
              file=out)
