"""IK benchmark on the 7-DOF ``right`` chain (``armplan bench ik``).

1000 targets (100 with ``--quick``) from FK of seeded random configurations inside the joint
limits. Success means position error < 1e-6 m, orientation error < 1e-6 rad and q within the
limits. Figures: full 6-D and position-only success of the batch solver, batch throughput
(successful 6-D solves per second, best of 3), single-call median (``solve_ik`` one target at
a time, no seed, and seeded near the true configuration), the numerical fallback on its own
and IPOPT alone (both from mid-range; a success counts only within the 50 ms budget per
target; solvers are built before the clock starts, once per chain). A peer library (Robotics Toolbox) is run in the same
process when it is installed.
"""

from __future__ import annotations

import math
import time

import numpy as np

POS_TOL = 1e-6  # m
ROT_TOL = 1e-6  # rad
BUDGET_S = 0.05  # s per target for the numerical fallback


def _ok(chain, q, T, pos_tol=POS_TOL, rot_tol=ROT_TOL) -> np.ndarray:
    from armplan.model.kinematics import fk_rp, rotation_angle

    R, p = fk_rp(chain, np.atleast_2d(q))
    pe = np.linalg.norm(p - T[:, :3, 3], axis=1)
    re = rotation_angle(R, T[:, :3, :3])
    return (pe < pos_tol) & (re < rot_tol) & chain.within_limits(q)


def run(quick: bool, seed: int, out) -> dict:
    from armplan.ik import solve_ik, solve_ik_batch
    from armplan.ik.numeric import ipopt_solve, restarts, solve_numeric, warm_up
    from armplan.model.kinematics import fk
    from armplan.model.robot import default_robot

    chain = default_robot().chain("right")
    n = 100 if quick else 1000
    rng = np.random.default_rng(seed)
    Q = rng.uniform(chain.lower, chain.upper, (n, chain.n))
    T = fk(chain, Q)
    P, R = T[:, :3, 3].copy(), T[:, :3, :3].copy()
    fig: dict = {"chain": "right", "targets": n, "seed": seed}

    solve_ik_batch(chain, P[:10], R[:10])  # warm up (caches, solver builds)
    warm_up(chain)
    best, res = math.inf, None
    for _ in range(3):
        t0 = time.perf_counter()
        res = solve_ik_batch(chain, P, R)
        best = min(best, time.perf_counter() - t0)
    ok6 = _ok(chain, res.q, T)
    fig["pose_success"] = float(np.mean(ok6))
    fig["pose_numeric_fraction"] = float(np.mean(res.method == "numeric"))
    fig["batch_time_s"] = best
    fig["batch_successful_per_s"] = float(np.sum(ok6) / best)

    t0 = time.perf_counter()
    rp = solve_ik_batch(chain, P, None)
    tpos = time.perf_counter() - t0
    okp = (rp.pos_err < POS_TOL) & rp.within_limits
    fig["position_success"] = float(np.mean(okp))
    fig["position_batch_time_s"] = tpos

    m = min(n, 200)
    times, ok1 = [], 0
    for i in range(m):
        t0 = time.perf_counter()
        r = solve_ik(chain, P[i], R[i])
        times.append(time.perf_counter() - t0)
        ok1 += bool(_ok(chain, r.q, T[i:i + 1])[0])
    fig["single_median_s"] = float(np.median(times))
    fig["single_success"] = ok1 / m
    near = np.clip(Q[:m] + rng.normal(0.0, 0.05, (m, chain.n)), chain.lower, chain.upper)
    times_s = []
    for i in range(m):
        t0 = time.perf_counter()
        solve_ik(chain, P[i], R[i], near[i])
        times_s.append(time.perf_counter() - t0)
    fig["single_seeded_median_s"] = float(np.median(times_s))

    k = min(n, 100 if not quick else 30)
    mid = 0.5 * (chain.lower + chain.upper)
    tn, okn = [], 0
    for i in range(k):
        r = solve_numeric(chain, P[i], R[i], mid, wall_time_s=BUDGET_S)
        tn.append(r.time_s)
        okn += bool(_ok(chain, r.q, T[i:i + 1])[0]) and r.time_s <= BUDGET_S
    fig["numeric_success_within_budget"] = okn / k
    fig["numeric_median_s"] = float(np.median(tn))
    fig["numeric_max_s"] = float(np.max(tn))
    ki = min(k, 20)
    ti, oki = [], 0
    for i in range(ki):
        r = ipopt_solve(chain, P[i], R[i], [mid] + list(restarts(chain)), mid,
                        wall_time_s=BUDGET_S)
        ti.append(r.time_s)
        oki += bool(_ok(chain, r.q, T[i:i + 1])[0]) and r.time_s <= BUDGET_S
    fig["ipopt_success_within_budget"] = oki / ki
    fig["ipopt_median_s"] = float(np.median(ti))

    print(f"chain right (7 DOF), {n} targets from FK of random in-limit configurations "
          f"(seed {seed}); success = pos < 1e-6 m, rot < 1e-6 rad, within limits", file=out)
    print(f"  6-D pose, batch          : {100 * fig['pose_success']:6.1f} % "
          f"({100 * fig['pose_numeric_fraction']:.1f} % needed the numerical fallback)",
          file=out)
    print(f"  position only, batch     : {100 * fig['position_success']:6.1f} %", file=out)
    print(f"  batch throughput         : {fig['batch_successful_per_s']:10,.0f} successful "
          f"6-D solves/s ({1e3 * best:.1f} ms for {n})", file=out)
    print(f"  single call, median      : {1e3 * fig['single_median_s']:8.3f} ms (no seed), "
          f"{1e3 * fig['single_seeded_median_s']:.3f} ms (seeded); success "
          f"{100 * fig['single_success']:.1f} %", file=out)
    print(f"  numeric fallback alone   : {100 * fig['numeric_success_within_budget']:6.1f} % "
          f"within {1e3 * BUDGET_S:.0f} ms, median {1e3 * fig['numeric_median_s']:.2f} ms, "
          f"max {1e3 * fig['numeric_max_s']:.1f} ms ({k} targets, from mid-range)", file=out)
    print(f"  IPOPT alone              : {100 * fig['ipopt_success_within_budget']:6.1f} % "
          f"within {1e3 * BUDGET_S:.0f} ms, median {1e3 * fig['ipopt_median_s']:.1f} ms "
          f"({ki} targets)", file=out)
    fig["peer"] = _peer(chain, T[:min(n, 200)], out)
    fig["axis"] = _axis_rows(quick, seed, out)
    return fig


def _axis_rows(quick: bool, seed: int, out) -> list[dict]:
    """Axis targets (5-D: a hand axis along a direction, the rotation about it free), targets
    from FK of random in-limit configurations: the closed form (armplan.ik.axis, no fallback)
    against the numerical least squares alone (IPOPT, from mid-range) on the same targets."""
    from armplan.ik.axis import (axis_residuals, hand_axis, numeric_candidates,
                                 solve_axis_ik)
    from armplan.model.kinematics import fk
    from armplan.model.robot import default_robot

    robot = default_robot()
    n = 50 if quick else 300
    k = 10 if quick else 30
    rows = []
    print(f"axis targets, {n} targets from FK of random in-limit configurations (seed {seed}); "
          "success = pos < 1e-6 m, axis < 1e-6 rad, within limits", file=out)
    for cname, axis in (("right_arm", "palm"), ("right", "palm"), ("right", "fingers")):
        chain = robot.chain(cname)
        a = hand_axis(chain, axis)
        rng = np.random.default_rng(seed)
        Q = rng.uniform(chain.lower, chain.upper, (n, chain.n))
        T = fk(chain, Q)
        solve_axis_ik(chain, T[0, :3, 3], axis, T[0, :3, :3] @ a)   # warm up
        times, ok = [], 0
        for i in range(n):
            t0 = time.perf_counter()
            r = solve_axis_ik(chain, T[i, :3, 3], axis, T[i, :3, :3] @ a,
                              numeric_fallback=False)
            times.append(time.perf_counter() - t0)
            ok += r.success
        mid = 0.5 * (chain.lower + chain.upper)
        numeric_candidates(chain, T[0, :3, 3], a, T[0, :3, :3] @ a, mid, starts=1)  # build
        tn, okn = [], 0
        for i in range(k):
            t0 = time.perf_counter()
            Qn = numeric_candidates(chain, T[i, :3, 3], a, T[i, :3, :3] @ a, mid)
            tn.append(time.perf_counter() - t0)
            pe, ae = axis_residuals(chain, Qn, T[i, :3, 3], a, T[i, :3, :3] @ a)
            okn += bool(np.any((pe < POS_TOL) & (ae < ROT_TOL)
                               & chain.within_limits(Qn)))
        row = {"chain": cname, "axis": axis, "targets": n,
               "closed_form_success": ok / n, "closed_form_median_s": float(np.median(times)),
               "numeric_targets": k, "numeric_success": okn / k,
               "numeric_median_s": float(np.median(tn))}
        rows.append(row)
        print(f"  {cname:9s} {axis:7s} closed form: {100 * row['closed_form_success']:5.1f} %, "
              f"median {1e3 * row['closed_form_median_s']:.2f} ms; numeric alone: "
              f"{100 * row['numeric_success']:5.1f} % of {k}, median "
              f"{1e3 * row['numeric_median_s']:.1f} ms "
              f"({row['numeric_median_s'] / row['closed_form_median_s']:.0f}x)", file=out)
    return rows


def _peer(chain, T: np.ndarray, out) -> dict | None:
    """Robotics Toolbox's C++ ik_LM on the same targets, when installed (optional)."""
    try:
        import roboticstoolbox as rtb  # noqa: F401
    except ImportError:
        print("  peer (roboticstoolbox)   : not installed; install it to measure the ratio",
              file=out)
        return None
    try:
        import os
        import tempfile

        from armplan.model.robot import default_robot
        from armplan.model.urdf import robot_urdf

        with tempfile.TemporaryDirectory() as d:
            path = os.path.join(d, "humanoid.urdf")
            with open(path, "w") as f:
                f.write(robot_urdf(default_robot()))
            robot = rtb.Robot.URDF(path)
        ets = robot.ets(end=chain.tool_name)
        ok, times = 0, []
        for Tt in T:
            t0 = time.perf_counter()
            sol = ets.ik_LM(Tt, ilimit=30, slimit=100, tol=1e-12, joint_limits=True)
            times.append(time.perf_counter() - t0)
            ok += bool(sol[1])
        rate = len(T) / sum(times)
        print(f"  peer ik_LM (rtb)         : {100 * ok / len(T):6.1f} % success, "
              f"{rate:10,.0f} solves/s, median {1e3 * np.median(times):.3f} ms", file=out)
        return {"success": ok / len(T), "per_s": rate, "median_s": float(np.median(times))}
    except Exception as exc:  # an optional comparison must not break the benchmark
        print(f"  peer (roboticstoolbox)   : failed to run ({exc})", file=out)
        return None
