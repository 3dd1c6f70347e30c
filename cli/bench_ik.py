"""IK benchmark on the 7-DOF ``right`` chain (``armplan bench ik``).

1000 targets (100 with ``--quick``) from FK of seeded random configurations inside the joint
limits. Success means position error < 1e-6 m, orientation error < 1e-6 rad and q within the
limits. Figures: full 6-D and position-only success of the batch solver, batch throughput
(successful 6-D solves per second, best of 3), single-call median (``solve_ik`` one target at
a time, no seed, and seeded near the true configuration), the numerical fallback on its own
and IPOPT alone (both from mid-range; a success counts only within the 50 ms budget per
target; solvers are built before the clock starts, once per chain). The peer, Robotics
Toolbox's C++ ik_LM with random restarts, runs on the same chain (its ETS from armplan's URDF)
and the first 200 targets in the same process when it is installed (``.[peers]``); its
success is counted by the same rule, and the ratios are to armplan's figures of this run.
"""

from __future__ import annotations

import contextlib
import math
import time

import numpy as np

POS_TOL = 1e-6  # m
ROT_TOL = 1e-6  # rad
BUDGET_S = 0.05  # s per target: success of the fallback alone counts only answers within it
IPOPT_ALONE_ITERATIONS = 200  # IPOPT alone from mid-range and the restarts: iterations in all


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
        r = solve_numeric(chain, P[i], R[i], mid)
        tn.append(r.time_s)
        okn += bool(_ok(chain, r.q, T[i:i + 1])[0]) and r.time_s <= BUDGET_S
    fig["numeric_success_within_budget"] = okn / k
    fig["numeric_median_s"] = float(np.median(tn))
    fig["numeric_max_s"] = float(np.max(tn))
    ki = min(k, 20)
    ti, oki = [], 0
    for i in range(ki):
        r = ipopt_solve(chain, P[i], R[i], [mid] + list(restarts(chain)), mid,
                        iterations=IPOPT_ALONE_ITERATIONS)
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
    fig["command"] = command_rate(chain, seed, out, repeats=1 if quick else 7)
    fig["peer"] = peer_row(chain, T[:min(n, 200)], fig, out)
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


RTB_TOL = 1e-14
"""ik_LM's stopping tolerance on E = 0.5 e^T e (e: the 6-D pose error, m and rad). At 1e-12
3 % of its "successes" missed armplan's 1e-6 rule; at 1e-14 none did (200 targets)."""
RTB_SEARCHES = 100
"""ik_LM restarts from random configurations (``slimit``), 30 iterations each."""


def rtb_ik(chain, T: np.ndarray) -> dict:
    """Robotics Toolbox's C++ ``ETS.ik_LM`` (Levenberg-Marquardt, joint limits on, up to
    RTB_SEARCHES random restarts) on the targets T (N, 4, 4) of ``chain``, its ETS read from
    armplan's own URDF. Success by armplan's rule (:func:`_ok`), not RTB's. Raises ImportError
    without roboticstoolbox."""
    import os
    import tempfile
    import warnings

    import roboticstoolbox as rtb

    from armplan.model.robot import default_robot
    from armplan.model.urdf import robot_urdf

    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "humanoid.urdf")
        with open(path, "w") as f:
            f.write(robot_urdf(default_robot()))
        with warnings.catch_warnings():  # Robot.URDF is deprecated in 1.5, still the API
            warnings.simplefilter("ignore", DeprecationWarning)
            robot = rtb.Robot.URDF(path)
    ets = robot.ets(end=chain.tool_name)
    if ets.n != chain.n:
        raise RuntimeError(f"rtb chain has {ets.n} joints, armplan's {chain.n}")
    qs, claimed, times = [], [], []
    for Tt in T:
        t0 = time.perf_counter()
        sol = ets.ik_LM(Tt, ilimit=30, slimit=RTB_SEARCHES, tol=RTB_TOL, joint_limits=True)
        times.append(time.perf_counter() - t0)
        qs.append(np.asarray(sol.q, dtype=float))
        claimed.append(bool(sol.success))
    ok = _ok(chain, np.array(qs), T)
    total = float(sum(times))
    return {"targets": len(T), "success": float(np.mean(ok)),
            "rtb_claimed_success": float(np.mean(claimed)),
            "claimed_but_failed": int(np.sum(np.array(claimed) & ~ok)),
            "time_s": total, "successful_per_s": float(np.sum(ok) / total),
            "median_s": float(np.median(times))}


COMMAND_TARGETS = (50, 5050)
"""``armplan ik --targets`` is timed on this many targets; the marginal rate is the extra
targets over the extra time (what reading, solving and writing one more target costs)."""


@contextlib.contextmanager
def _previous_path():
    """The command as it was before the vectorized CSV text: numpy's loadtxt reads the
    targets (:func:`armplan.io.tables.read_csv_columns` without :func:`parse_table`) and one
    ``%`` over all rows writes the joints (:func:`batch_csv_percent`)."""
    import armplan.io.tables as tables
    import armplan_cli.cmd_ik as cmd_ik

    saved = tables.parse_table, cmd_ik.batch_csv
    tables.parse_table = lambda text, ncols: None
    cmd_ik.batch_csv = cmd_ik.batch_csv_percent
    try:
        yield
    finally:
        tables.parse_table, cmd_ik.batch_csv = saved


def _interleaved(jobs: dict, repeats: int) -> dict:
    """(wall, CPU) s per job: the best of ``repeats`` rounds after a warm-up round, every
    round running each job once in turn (so that a change of load reaches all of them)."""
    best = {k: (math.inf, math.inf) for k in jobs}
    for r in range(repeats + 1):
        for k, f in jobs.items():
            t0, c0 = time.perf_counter(), time.process_time()
            f()
            w, c = time.perf_counter() - t0, time.process_time() - c0
            if r:
                best[k] = (min(best[k][0], w), min(best[k][1], c))
    return best


def command_rate(chain, seed: int, out, repeats: int = 3) -> dict:
    """``armplan ik --chain right --targets T.csv -o Q.csv`` run in this process (main([...]))
    on 50 and 5,050 targets (FK of seeded random in-limit configurations, 17 significant
    digits): the marginal rate (5,000 targets over the time difference), by wall-clock time and
    by the process's CPU time, each the best of ``repeats`` rounds (each round runs both sizes
    and both paths in turn); for this path and the previous one (:func:`_previous_path`),
    their outputs compared byte for byte. Then the split: reading the CSV, the batch solve and
    formatting the output, each timed alone on both sizes (marginal ms per 5,000 targets,
    CPU)."""
    import io
    import tempfile
    from pathlib import Path

    from armplan.ik import solve_ik_batch
    from armplan.io.tables import read_csv_columns
    from armplan.model.kinematics import fk, matrix_from_quat, quat_from_matrix
    from armplan_cli import cmd_ik
    from armplan_cli.main import main

    rng = np.random.default_rng(seed)
    cmd_jobs, split_jobs, dsts = {}, {}, {}
    cols = ["x", "y", "z"], ["qw", "qx", "qy", "qz"]
    with tempfile.TemporaryDirectory() as tmp:
        for n in COMMAND_TARGETS:
            Q = rng.uniform(chain.lower, chain.upper, (n, chain.n))
            T = fk(chain, Q)
            quat = np.array([quat_from_matrix(t[:3, :3]) for t in T])
            rows = np.column_stack([T[:, :3, 3], quat])
            src = Path(tmp) / f"targets{n}.csv"
            src.write_text("x,y,z,qw,qx,qy,qz\n" + "".join(
                ",".join(f"{v:.17g}" for v in r) + "\n" for r in rows))
            for path in ("new", "previous"):
                dst = dsts[path, n] = Path(tmp) / f"q{n}_{path}.csv"
                argv = ["ik", "--chain", chain.name, "--targets", str(src), "-o", str(dst)]

                def run_cmd(argv=argv, path=path):
                    with contextlib.redirect_stderr(io.StringIO()), \
                            _previous_path() if path == "previous" else contextlib.nullcontext():
                        rc = main(argv)
                    if rc != 0:
                        raise RuntimeError(f"armplan {' '.join(argv)} exited {rc}")

                cmd_jobs[path, n] = run_cmd
            got = read_csv_columns(src, *cols)
            P = np.column_stack([got[c] for c in "xyz"])
            qv = np.column_stack([got[c] for c in ("qw", "qx", "qy", "qz")])
            R = matrix_from_quat(qv / np.linalg.norm(qv, axis=1)[:, None])
            res = solve_ik_batch(chain, P, R)

            def parse(src=src):
                read_csv_columns(src, *cols)

            def parse_previous(src=src):
                with _previous_path():
                    read_csv_columns(src, *cols)

            split_jobs.update({
                ("parse", n): parse, ("parse_previous", n): parse_previous,
                ("solve", n): lambda P=P, R=R: solve_ik_batch(chain, P, R),
                ("format", n): lambda res=res: cmd_ik.batch_csv(chain.joint_names, res),
                ("format_previous", n): lambda res=res: cmd_ik.batch_csv_percent(
                    chain.joint_names, res)})
        best = _interleaved(cmd_jobs, repeats)
        for n in COMMAND_TARGETS:
            if dsts["new", n].read_bytes() != dsts["previous", n].read_bytes():
                raise RuntimeError(f"ik --targets: the output of {n} targets differs from the "
                                   "previous path's")
        sb = _interleaved(split_jobs, repeats)  # the split (CPU s, best of the rounds)
    split = {n: {k: sb[k, n][1] for k, m in sb if m == n} for n in COMMAND_TARGETS}
    best = {path: {n: best[path, n] for n in COMMAND_TARGETS} for path in ("new", "previous")}
    n0, n1 = COMMAND_TARGETS
    dn = n1 - n0
    fig = {"targets": [n0, n1]}
    for path in ("new", "previous"):
        (w0, c0), (w1, c1) = best[path][n0], best[path][n1]
        key = "" if path == "new" else "previous_"
        fig.update({f"{key}wall_s": [w0, w1], f"{key}cpu_s": [c0, c1],
                    f"{key}marginal_per_s_wall": dn / max(w1 - w0, 1e-9),
                    f"{key}marginal_per_s_cpu": dn / max(c1 - c0, 1e-9)})
    fig["split_ms_per_5000"] = {k: 1e3 * (split[n1][k] - split[n0][k]) * 5000 / dn
                                for k in split[n1]}
    (w0, _), (w1, _) = best["new"][n0], best["new"][n1]
    print(f"  ik --targets (command)   : {fig['marginal_per_s_wall']:10,.0f} targets/s marginal "
          f"by wall time, {fig['marginal_per_s_cpu']:,.0f} by CPU time ({n1:,} targets "
          f"{1e3 * w1:.0f} ms, {n0} targets {1e3 * w0:.0f} ms wall; best of {repeats}; goal "
          f">= 100,000)", file=out)
    print(f"    previous path          : {fig['previous_marginal_per_s_wall']:10,.0f} by wall "
          f"time, {fig['previous_marginal_per_s_cpu']:,.0f} by CPU time (loadtxt in, one % "
          f"out); this path {fig['marginal_per_s_cpu'] / fig['previous_marginal_per_s_cpu']:.2f}x"
          f" by CPU, {fig['marginal_per_s_wall'] / fig['previous_marginal_per_s_wall']:.2f}x by "
          "wall; outputs byte-identical", file=out)
    sp = fig["split_ms_per_5000"]
    print(f"    split, CPU ms / 5,000  : parse {sp['parse']:.1f} (previous "
          f"{sp['parse_previous']:.1f}), solve {sp['solve']:.1f}, format {sp['format']:.1f} "
          f"(previous {sp['format_previous']:.1f})", file=out)
    return fig


def peer_row(chain, T: np.ndarray, fig: dict, out) -> dict | None:
    """The RTB row and its ratios to armplan's figures of the same run (optional peer)."""
    try:
        import roboticstoolbox  # noqa: F401
    except ImportError:
        print("  peer (roboticstoolbox)   : not installed (pip install -e \".[peers]\"), "
              "not compared", file=out)
        return None
    r = rtb_ik(chain, T)
    r["batch_speedup"] = fig["batch_successful_per_s"] / max(r["successful_per_s"], 1e-300)
    r["single_speedup"] = r["median_s"] / fig["single_median_s"]
    print(f"  peer ik_LM (rtb, C++)    : {100 * r['success']:6.1f} % by the rule above "
          f"(rtb claims {100 * r['rtb_claimed_success']:.1f} %), {r['successful_per_s']:10,.0f} "
          f"successful solves/s, median {1e3 * r['median_s']:.3f} ms ({r['targets']} targets, "
          f"up to {RTB_SEARCHES} restarts)", file=out)
    print(f"  armplan / rtb            : batch {r['batch_speedup']:.1f}x the successful "
          f"solves/s, single call {r['single_speedup']:.1f}x faster (median)", file=out)
    return r
