"""Time parametrization on a 7-DOF path through 6 waypoints: toppra (armplan and alone),
CasADi jerk+torque path timing, free-path CasADi optimization, ruckig segments; and toppra and
the CasADi path timing on a second path, planned by armplan's path stage through 6 Cartesian
waypoints in front of the chest; a time-domain reference of the jerk-limited timing (a second,
independent formulation). Durations, compute times, 1 kHz limit ratios."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

JERK_TARGET = 50.0
"""Jerk limit of every joint for the CasADi target (rad/s^3)."""


def bench_path(chain, seed: int):
    """The joint-space bench path: (Q, JointPath), Q (6, n) seeded uniform in-limit joint
    configurations (rad) as the knots at s = 0..5, a clamped cubic spline (zero q' at the ends)."""
    from armplan.path.jointpath import JointPath
    rng = np.random.default_rng(seed)
    Q = rng.uniform(chain.lower, chain.upper, (6, chain.n))
    return Q, JointPath(chain.name, tuple(chain.joint_names), np.arange(6.0), Q,
                        bc_type="clamped")


def _toppra_alone(jp, chain, dyn, N: int):
    """toppra by itself: uniform grid, same limits, toppra's own dry-friction model."""
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as tc
    rows = chain.joint_rows
    fs = np.array([r.friction.coulomb + r.friction.viscous * r.limits.velocity for r in rows])
    t0 = time.perf_counter()
    path = ta.SplineInterpolator(jp.s, jp.q, bc_type="clamped")
    cons = [tc.JointVelocityConstraint(np.c_[-chain.velocity, chain.velocity]),
            tc.JointAccelerationConstraint(np.c_[-chain.acceleration, chain.acceleration],
                                           discretization_scheme=tc.DiscretizationType.Interpolation),
            tc.JointTorqueConstraint(
                lambda q, qd, qdd: dyn.inverse_dynamics(chain, q, qd, qdd, with_friction=False),
                np.c_[-chain.effort, chain.effort], fs,
                discretization_scheme=tc.DiscretizationType.Interpolation)]
    inst = algo.TOPPRA(cons, path, gridpoints=np.linspace(0, jp.s[-1], N + 1),
                       parametrizer="ParametrizeConstAccel")
    out = inst.compute_trajectory(0, 0)
    return float(out.duration), time.perf_counter() - t0


CARTESIAN_WAYPOINTS = ((0.40, -0.25, 1.05), (0.45, -0.15, 1.15), (0.35, -0.10, 1.25),
                       (0.30, -0.25, 1.20), (0.40, -0.35, 1.10), (0.45, -0.25, 1.00))
"""Second, representative path: hand positions (m, base frame) in front of the chest, planned
by armplan's own path stage (straight lines between them)."""


CARTESIAN_BLEND = 0.02
"""Corner blend distance (m) of the blended variant of the Cartesian path."""


def cartesian_path(chain, blend: float = 0.0):
    """The Cartesian bench path; ``blend`` (m): its corners blended (armplan.path.blend)."""
    from armplan.path.blend import blend_corners
    from armplan.path.figures import BlendFigures
    from armplan.ik import solve_ik
    from armplan.model.moving import MovingJoints
    from armplan.model.robot import default_robot
    from armplan.path.follow import plan_path
    from armplan.path.options import Waypoint
    q0 = solve_ik(chain, CARTESIAN_WAYPOINTS[0]).q
    wps = [Waypoint(p) for p in CARTESIAN_WAYPOINTS]
    bl = []
    if blend > 0:
        wps, bl = blend_corners(wps, [blend] * len(wps))
    path = plan_path(MovingJoints(default_robot(), chain.name), [wps], q_start=q0)
    blends = tuple(BlendFigures.of(b) for b in bl)
    return replace(path, report=replace(path.report, blends=blends))


def _casadi_row(jp, chain, dyn, ljerk, N: int, ref: float, label: str,
                warm: bool = True, solvers: tuple[str, ...] | None = None) -> dict:
    """The CasADi fixed-path timing, second call timed (the first builds the solver and
    warms the caches; ``warm`` False: one call, timed as it comes). ``solvers`` None: the
    default order: pathipm, then IPOPT (the fallback), then fatrop."""
    from armplan.model.moving import MovingJoints
    from armplan.timing.optimize import SOLVERS, optimize_path_timing
    sv = SOLVERS if solvers is None else solvers
    t0 = time.perf_counter()
    build = 0.0
    if warm:  # builds the solver
        build = optimize_path_timing(jp, MovingJoints.of(dyn.robot, chain), dyn, ljerk, n_grid=N,
                                     solvers=sv
                                     ).report.extras["build_time"]
    t_first = time.perf_counter() - t0
    t0, c0 = time.perf_counter(), time.process_time()
    tc_ = optimize_path_timing(jp, MovingJoints.of(dyn.robot, chain), dyn, ljerk, n_grid=N,
                               solvers=sv)
    el, cpu = time.perf_counter() - t0, time.process_time() - c0
    inf = tc_.report.extras
    it = max(1, inf["nlp_iterations"])
    # where the time of the (second) call goes, and what the first call adds
    split = (f"{inf['grid_size']} intervals, cpu {1e3 * cpu:.0f} ms; toppra start "
             f"{1e3 * inf['warm_start_time']:.0f} + {inf['solver']} "
             f"{1e3 * inf['nlp_time']:.0f} ({1e3 * inf['nlp_time'] / it:.1f}/it) + rebuild "
             f"and 1 kHz check {1e3 * inf['check_time']:.0f} + other "
             f"{1e3 * (el - inf['warm_start_time'] - inf['nlp_time'] - inf['check_time']):.0f}"
             f" ms; solver build {1e3 * (build if warm else inf['build_time']):.0f} ms")
    return {"method": label, "N": N, "duration": tc_.duration, "split": split,
            "grid_size": inf["grid_size"],
            "time": el, "cpu": cpu, "first_call": t_first,
            "nlp_time": tc_.report.extras["nlp_time"], "solver": tc_.report.extras["solver"],
            "iterations": tc_.report.extras["nlp_iterations"],
            "refits": tc_.report.extras["refits"],
            "ratios": tc_.report.limit_ratios.maxima, "vs_optimum": tc_.duration / ref,
            "vs_toppra": tc_.report.extras["duration_ratio_to_toppra"]}


def _solver_rows(jp, chain, dyn, ljerk, N: int, ref: float, label: str) -> list[dict]:
    """The same fixed-path timing by each NLP solver (pathipm, the default; fatrop when the
    CasADi build has it; IPOPT, the fallback; IPOPT run to convergence, the reference):
    durations and times side by side, each row's wall and CPU time against IPOPT's, the first
    call (with the solver build) against IPOPT's first call, and the duration against the
    converged IPOPT's; then the library-based alternative to pathipm: a CasADi solver built
    once, saved to a file and loaded (:func:`_saved_rows`)."""
    import casadi as ca
    names = [n for n in ("pathipm", "fatrop", "ipopt") if n == "pathipm" or ca.has_nlpsol(n)]
    rows = [_casadi_row(jp, chain, dyn, ljerk, N, ref, f"{label}, {name}", solvers=(name,))
            for name in names + ["ipopt-converged"]]
    cv, ip = rows[-1], rows[-2]
    for r in rows[:-1]:
        dT = f"|dT|/T {abs(r['duration'] / cv['duration'] - 1):.1e} against ipopt-converged"
        r["gain"] = dT if r is ip else (
            f"{ip['time'] / r['time']:.2f}x faster than IPOPT (CPU {ip['cpu'] / r['cpu']:.2f}x, "
            f"first call {ip['first_call'] / r['first_call']:.1f}x), {dT}")
    cv["gain"] = (f"the reference: IPOPT at tol 1e-10 ({cv['iterations']} it); "
                  f"{cv['duration'] / rows[0]['duration']:.6f}x pathipm's duration")
    # the saved solvers at the sizes where pathipm's target applies (N = 1000: files of GBs)
    return rows + (_saved_rows(jp, chain, dyn, ljerk, N, label, rows[0]) if N <= 200 else [])


def _saved_rows(jp, chain, dyn, ljerk, N: int, label: str, base: dict) -> list[dict]:
    """The library-based alternative to pathipm: IPOPT (and fatrop) built once for this grid
    size, saved with casadi.Function.save, then, as a new process would, loaded from the file
    and run (load + the whole timing call, wall and CPU) against pathipm's call ``base``."""
    import os
    import tempfile

    import casadi as ca
    from armplan.model.moving import MovingJoints
    from armplan.timing import optimize as op
    rows = []
    G = base["grid_size"]  # the grid of n_grid = N with every spline knot on it
    for name in ("ipopt", "fatrop"):
        if not ca.has_nlpsol(name):
            continue
        with tempfile.TemporaryDirectory() as tmp:
            f = os.path.join(tmp, f"{name}_{G}.casadi")
            c0 = time.process_time()
            op.save_solver(name, G, jp.n, f)
            build_save = time.process_time() - c0
            op.clear_solvers()  # as in a new process: the NLP's bounds are made again
            t0, c0 = time.perf_counter(), time.process_time()
            op.load_saved_solver(name, G, jp.n, f)
            t_load, c_load = time.perf_counter() - t0, time.process_time() - c0
            tr = op.optimize_path_timing(jp, MovingJoints.of(dyn.robot, chain), dyn, ljerk,
                                         n_grid=N, solvers=(name,))
            el, cpu = time.perf_counter() - t0, time.process_time() - c0
            size = os.path.getsize(f)
        op.clear_solvers()
        inf = tr.report.extras
        rows.append({"method": f"{label}, {name} saved+loaded", "N": N,
                     "duration": tr.duration, "time": el, "cpu": cpu,
                     "ratios": tr.report.limit_ratios.maxima,
                     "gain": f"load {1e3 * t_load:.0f} ms wall ({1e3 * c_load:.0f} CPU, "
                             f"{size / 1e6:.0f} MB file) + timing call {1e3 * (el - t_load):.0f}"
                             f" ms ({inf['nlp_iterations']} it, build {inf['build_time']:.2f} s);"
                             f" load+solve {el / base['time']:.2f}x pathipm's wall ({cpu / base['cpu']:.2f}x CPU); build+save once "
                             f"{build_save:.2f} s CPU"})
    return rows


TIME_DOMAIN_K = 200
"""Time steps of the time-domain reference on the default path (quick: 100)."""


def _time_domain_row(jp, chain, dyn, lim, ref: float, K: int) -> dict:
    """The jerk-limited timing of the same path by a second, independent formulation
    (:mod:`armplan.timing.timedomain`: equal time steps instead of an s grid), warm-started
    from the CasADi path timing at N = 100: where it lands is a property of the path."""
    from armplan.model.moving import MovingJoints
    from armplan.timing.optimize import optimize_path_timing
    from armplan.timing.timedomain import time_domain_timing
    ljerk = replace(lim, jerk=np.full(chain.n, JERK_TARGET))
    warm = optimize_path_timing(jp, MovingJoints.of(dyn.robot, chain), dyn, ljerk, n_grid=100)
    t0 = time.perf_counter()
    td = time_domain_timing(jp, MovingJoints.of(dyn.robot, chain), dyn, ljerk, warm, n_steps=K)
    T = td.report.extras["optimal_duration"]
    return {"method": f"time-domain reference, jerk {JERK_TARGET:g}", "N": K, "duration": T,
            "time": time.perf_counter() - t0, "ratios": td.report.limit_ratios.maxima,
            "reference": T / ref,
            "gain": f"{T / ref:.4f}x optimum (K equal time steps, limits at each step's start, "
                    "midpoint and end, finer at the ends; ipopt "
                    f"{td.report.extras['ipopt_time']:.1f} s)"}


SMOOTH_KNOTS = (8, 16)
"""Interior knots of the least-squares quintic B-spline fits of the blended path's joint
samples (the smoother-joint-path rows)."""


def _smoothed(path, L: int):
    """The joint samples of ``path`` fitted by a least-squares quintic B-spline with L
    uniform interior knots (ends weighted 1e4 so they stay put), resampled at 8 knots per
    B-spline interval as the usual cubic JointPath."""
    from scipy.interpolate import make_lsq_spline
    from armplan.path.jointpath import JointPath
    t = np.r_[[0.0] * 6, np.linspace(0.0, 1.0, L + 1)[1:-1], [1.0] * 6]
    w = np.ones(len(path.s))
    w[[0, -1]] = 1e4
    spl = make_lsq_spline(path.s, path.q, t, k=5, w=w)
    s2 = np.linspace(0.0, 1.0, 8 * L + 1)
    return JointPath(path.chain, path.joint_names, s2, spl(s2))


def _blend_bound_rows(bp, chain, dyn, lim, cref: float, quick: bool) -> list[dict]:
    """What bounds the jerk-limited duration of the blended Cartesian path: its own converged
    jerk-limited optimum (the s-grid timing at CONVERGED_N, and the time-domain reference),
    and what smoother joint paths (least-squares quintic fits, :func:`_smoothed`) gain, with
    the hand's distance from the blended path (its tolerance is 1 mm)."""
    from armplan.model.kinematics import fk_rp
    lj = replace(lim, jerk=np.full(chain.n, JERK_TARGET))
    conv = _casadi_row(bp, chain, dyn, lj, CONVERGED_N, cref,
                       f"casadi path, blended, N = {CONVERGED_N}", warm=False)
    conv["gain"] = (f"{conv['duration'] / cref:.4f}x the exact-corner optimum: the blended "
                    "path's converged jerk-limited optimum")
    rows = [conv]
    if not quick:  # 26 s CPU at K = 100 (load 9-12: 3.6 min wall)
        td = _time_domain_row(bp, chain, dyn, lim, cref, 100)
        td["method"] = "time-domain reference, blended"
        rows.append(td)
    sf = np.linspace(0.0, 1.0, 4001)
    p0 = fk_rp(chain, bp(sf))[1]
    for L in SMOOTH_KNOTS:
        jp = _smoothed(bp, L)
        dev = float(np.linalg.norm(fk_rp(chain, jp(sf))[1] - p0, axis=1).max())
        r = _casadi_row(jp, chain, dyn, lj, 100, cref, f"casadi path, blended, quintic L={L}")
        r["gain"] = (f"{r['duration'] / cref:.4f}x the exact-corner optimum; hand up to "
                     f"{1e3 * dev:.2f} mm from the blended path (tolerance 1 mm)")
        rows.append(r)
    return rows


SPEED_TARGET = 0.2
"""Target compute time (s) of the jerk-limited timing at N = 100 (issue 16)."""
SEEDS = 16
"""Seeded joint-space paths of the jerk-target table (seed, seed + 1, ...; quick: 3)."""
CONVERGED_N = 400
"""Grid of the converged reference of the jerk-limited optimum (the N = 100 result's
discretization gap is measured against it)."""


def _jerk_seeds(chain, dyn, lim, rb, seed: int, quick: bool) -> list[dict]:
    """The jerk-limited CasADi timing at N = 100 (second call timed) and at CONVERGED_N on
    several seeded paths, each against its own converged jerk-free optimum: how much of the
    ratio is the path (the jerk-limited optimum itself) and how much the grid; and the N = 100
    duration against IPOPT run to convergence on the same NLP."""
    from armplan.model.moving import MovingJoints
    from armplan.timing.optimize import optimize_path_timing
    from armplan.timing.toppra_ import make_grid, path_data, solve_profile, toppra_parametrize

    ljerk = replace(lim, jerk=np.full(chain.n, JERK_TARGET))
    rows = []
    for sd in range(seed, seed + (3 if quick else SEEDS)):
        _, jp = bench_path(chain, sd)
        ref = solve_profile(path_data(jp, make_grid(jp, 4000), dyn,
                                      MovingJoints.of(dyn.robot, chain)), lim, rb,
                            friction="tangent").duration
        tp = toppra_parametrize(jp, MovingJoints.of(dyn.robot, chain), dyn, lim, n_grid=100)
        r100 = _casadi_row(jp, chain, dyn, ljerk, 100, ref, "")
        conv = _casadi_row(jp, chain, dyn, ljerk, CONVERGED_N, ref, "", warm=False)
        # the same NLP by IPOPT run to convergence (the reference of the durations)
        ipc = optimize_path_timing(jp, MovingJoints.of(dyn.robot, chain), dyn, ljerk, n_grid=100,
                                   solvers=("ipopt-converged",)).duration
        rows.append({"seed": sd, "optimum": ref, "duration": r100["duration"],
                     "ipopt_converged": ipc,
                     "solver": r100["solver"],
                     "ratio": r100["vs_optimum"], "time": r100["time"],
                     "refits": r100["refits"], "ratios": r100["ratios"],
                     "toppra_gap": tp.duration / ref - 1,
                     "toppra_gap_est": tp.report.extras["gap"]["gap"],
                     "converged_duration": conv["duration"], "converged_ratio":
                     conv["vs_optimum"], "converged_time": conv["time"]})
    return rows


JERK_SWEEP = (400.0, 200.0, 100.0, 50.0)
"""Jerk limits (rad/s^3) of the jerk-sweep rows on the default path."""


def _jerk_sweep(jp, chain, dyn, lim, ref: float) -> list[dict]:
    """The CasADi timing at N = 100 for each jerk limit of JERK_SWEEP (the extra time grows
    about as 1/J; at large J what is left is the 100-point grid's own cost)."""
    return [_casadi_row(jp, chain, dyn, replace(lim, jerk=np.full(chain.n, J)), 100, ref,
                        f"jerk {J:g}") for J in JERK_SWEEP]


def _print_seeds(rows: list[dict], out) -> None:
    print(f"\njerk-limited CasADi path timing (jerk {JERK_TARGET:g} rad/s^3), seeded joint-space "
          f"paths (clamped spline through 6 waypoints); target: <= {SPEED_TARGET:g} s at N = 100 "
          f"(solver {rows[0]['solver'] if rows else '-'})\n(T*: the converged jerk-free optimum; toppra gap: "
          "armplan's toppra at 100 points against T*, and its own estimate)", file=out)
    print(f"{'seed':>4s} {'T* [s]':>8s} {'toppra gap (est)':>16s} {'T100 [s]':>9s} {'T100/T*':>8s} {'time [ms]':>10s} "
          f"{'refits':>6s} {'max ratio':>9s}  {'T' + str(CONVERGED_N) + '/T*':>8s}  verdict",
          file=out)
    for r in rows:
        worst = max(r["ratios"].values())
        verdict = (f"time {'met' if r['time'] <= SPEED_TARGET else 'missed'}; "
                   f"T100 {100 * (r['duration'] / r['converged_duration'] - 1):.2f} % above "
                   f"the N = {CONVERGED_N} solve; |dT|/T "
                   f"{abs(r['duration'] / r['ipopt_converged'] - 1):.1e} against ipopt-converged "
                   f"({r['ipopt_converged']:.4f} s)")
        gap = f"{100 * r['toppra_gap']:.2f} ({100 * r['toppra_gap_est']:.2f}) %"
        print(f"{r['seed']:4d} {r['optimum']:8.4f} {gap:>16s} {r['duration']:9.4f} {r['ratio']:8.4f} "
              f"{1e3 * r['time']:10.1f} {r['refits']:6d} {worst:9.4f}  "
              f"{r['converged_ratio']:8.4f}  {verdict}", file=out)


FREE_N = 30
"""Shooting intervals of the free-path rows."""


def _free_rows(chain, dyn, lim, Q) -> list[dict]:
    """Free-path optimization between the path's first and last waypoints, jerk JERK_TARGET and torque at half the rating so it binds, against
    the jerk-limited fixed straight joint path."""
    from armplan.timing.trajopt import optimize_free

    lj = replace(lim, jerk=np.full(chain.n, JERK_TARGET)).scaled(effort=0.5)
    rows = []
    for label, objective, q1 in (("min time", "time", Q[-1]), ("min effort", "effort", Q[-1])):
        optimize_free(chain, dyn, Q[0], q1, objective=objective, limits=lj,
                      n_intervals=FREE_N)  # builds and caches the solver
        t0 = time.perf_counter()
        tr = optimize_free(chain, dyn, Q[0], q1, objective=objective, limits=lj,
                           n_intervals=FREE_N)
        el = time.perf_counter() - t0
        g = tr.report.extras["gain"]
        if objective == "time":
            gain = (f"{g['duration_ratio']:.4f}x the fixed path's {g['reference_duration']:.3f} s"
                    f", ipopt {1e3 * tr.report.extras['ipopt_time']:.0f} ms")
        else:
            gain = (f"effort {g['effort_ratio']:.4f}x the fixed path's at equal duration"
                    f", ipopt {1e3 * tr.report.extras['ipopt_time']:.0f} ms")
        rows.append({"method": f"free path {label}", "N": FREE_N, "duration": tr.duration,
                     "time": el, "ratios": tr.report.limit_ratios.maxima, "gain": gain,
                     "reference_time": tr.report.extras["reference_time"], "info": g})
    return rows


def run(quick: bool, seed: int, out) -> dict:
    from armplan.model.moving import MovingJoints
    from armplan.model.dynamics import Dynamics
    from armplan.model.robot import default_robot
    from armplan.timing.check import RneaBatch
    from armplan.timing.limits import TimingLimits
    from armplan.timing.ruckig_ import ruckig_waypoints
    from armplan.timing.toppra_ import make_grid, path_data, solve_profile, toppra_parametrize

    robot = default_robot()
    chain = robot.chain("right")
    dyn = Dynamics.from_robot(robot)
    Q, jp = bench_path(chain, seed)
    lim = TimingLimits.from_chain(chain)
    rb = RneaBatch(dyn, MovingJoints.of(dyn.robot, chain))
    reps = 3 if quick else 7
    res: dict = {"seed": seed, "rows": []}
    # converged reference of the jerk-free optimum (armplan's end-refined grid, fine)
    ref = solve_profile(path_data(jp, make_grid(jp, 4000 if quick else 20000), dyn,
                                  MovingJoints.of(dyn.robot, chain)),
                        lim, rb, friction="tangent").duration
    res["converged_optimum"] = ref
    _toppra_alone(jp, chain, dyn, 50)  # warm up
    rows = []
    for N in (100, 1000):
        best_alone = min((_toppra_alone(jp, chain, dyn, N) for _ in range(reps)),
                         key=lambda r: r[1])
        # armplan on toppra's uniform grid with toppra's friction model: same problem
        g = make_grid(jp, N, "uniform")
        ts = []
        for _ in range(reps):
            t0 = time.perf_counter()
            prof = solve_profile(path_data(jp, g, dyn, MovingJoints.of(dyn.robot, chain)), lim, rb,
                                 friction="toppra")
            ts.append(time.perf_counter() - t0)
        rows.append({"method": "toppra alone (uniform, unchecked)", "N": N,
                     "duration": best_alone[0], "time": best_alone[1], "ratios": None})
        rows.append({"method": "armplan toppra solve, same grid+model", "N": N,
                     "duration": prof.duration, "time": min(ts), "ratios": None,
                     "match_rel": abs(prof.duration - best_alone[0]) / best_alone[0],
                     "cost_ratio": min(ts) / best_alone[1]})
        tts = []
        for _ in range(max(1, reps // 2)):
            tr = toppra_parametrize(jp, MovingJoints.of(dyn.robot, chain), dyn, lim, n_grid=N)
            tts.append(tr.report.extras["total_time"])
        rows.append({"method": "armplan toppra (adaptive grid, checked)", "N": N,
                     "duration": tr.duration, "time": min(tts), "solve_time":
                     tr.report.solve_time, "ratios": tr.report.limit_ratios.maxima,
                     "gap_est": tr.report.extras["gap"]["gap"], "gap_true": tr.duration / ref - 1,
                     "grid_size": tr.report.extras["grid_size"],
                     "gap_time": tr.report.extras["gap"]["time"]})
        if N == 100 or not quick:
            ljerk = replace(lim, jerk=np.full(chain.n, JERK_TARGET))
            rows += _solver_rows(jp, chain, dyn, ljerk, N, ref,
                                 f"casadi path, jerk {JERK_TARGET:g}")
    rows.append(_time_domain_row(jp, chain, dyn, lim, ref, 100 if quick else TIME_DOMAIN_K))
    # second path: 6 Cartesian waypoints through armplan's path stage
    cp = cartesian_path(chain)
    cref = solve_profile(path_data(cp, make_grid(cp, 4000 if quick else 20000), dyn,
                                   MovingJoints.of(dyn.robot, chain)),
                         lim, rb, friction="tangent").duration
    res["cartesian"] = {"converged_optimum": cref,
                        "max_position_deviation_m": cp.report.max_position_deviation_m}
    # the converged optimum extrapolated from the knot grid refined 8x and 16x (first order
    # from above: 2 T_2m - T_m), beside the fine end-refined grid's solve
    from armplan.timing.grid import split_grid
    gk = make_grid(cp, 100, knots=True)
    T8, T16 = (solve_profile(path_data(cp, split_grid(gk, m), dyn,
                                       MovingJoints.of(dyn.robot, chain)), lim, rb,
                             friction="tangent").duration for m in (8, 16))
    cext = 2 * T16 - T8
    res["cartesian"]["extrapolated_optimum"] = cext
    crows = []
    for kind, refine, label in (("ends", None, "armplan toppra, ends+knot grid (before)"),
                                ("adaptive", 1, "armplan toppra, adaptive grid as placed"),
                                ("adaptive", None, "armplan toppra, adaptive grid refined")):
        c0 = time.process_time()
        ctr = toppra_parametrize(cp, MovingJoints.of(dyn.robot, chain), dyn, lim, n_grid=100,
                                 grid_kind=kind,
                                 refine=refine)
        cpu = time.process_time() - c0
        crows.append({"method": label, "N": 100,
                      "duration": ctr.duration, "time": ctr.report.extras["total_time"],
                      "cpu_time": cpu, "ratios": ctr.report.limit_ratios.maxima,
                      "gap_est": ctr.report.extras["gap"]["gap"],
                      "gap_true": ctr.duration / cref - 1,
                      "grid_size": ctr.report.extras["grid_size"],
                      "gap_time": ctr.report.extras["gap"]["time"],
                      "placed_grid_size": ctr.report.extras["placed_grid_size"],
                      "gain": f"{100 * (ctr.duration / cext - 1):.2f} % above the extrapolated "
                              f"optimum, solve {1e3 * ctr.report.solve_time:.0f} ms, "
                              f"{ctr.report.extras['refits']} re-solve(s), cpu {1e3 * cpu:.0f} ms"
                              + (f", placed {ctr.report.extras['placed_grid_size']} intervals"
                                 if ctr.report.extras["placed_grid_size"] not in
                                 (None, ctr.report.extras["grid_size"]) else "")})
    crows += _solver_rows(cp, chain, dyn, replace(lim, jerk=np.full(chain.n, JERK_TARGET)),
                          100, cref, f"casadi path, jerk {JERK_TARGET:g}")
    # For scale: the path has corners at the waypoints, where any timing that follows it
    # nearly stops; stopping at each waypoint under the jerk limit takes at least ruckig's
    # time-optimal rest-to-rest moves through the waypoints' joint configurations.
    ku = np.asarray(cp.knot_u)
    Qw = cp.q[[0] + [i for i in range(1, len(ku)) if ku[i] == 1.0]]
    t0 = time.perf_counter()
    rr = ruckig_waypoints(MovingJoints.of(dyn.robot, chain), dyn, Qw, velocities=np.zeros_like(Qw),
                          limits=replace(lim, jerk=np.full(chain.n, JERK_TARGET)))
    crows.append({"method": "ruckig rest-to-rest (waypoint configs)", "N": None,
                  "duration": rr.duration, "time": time.perf_counter() - t0,
                  "ratios": rr.report.limit_ratios.maxima,
                  "gain": f"{rr.duration / cref:.4f}x optimum, stops at each waypoint, leaves "
                          "the Cartesian path: a bound for timings that stop there"})
    # the same waypoints with the corners blended (path.blend): a different, faster path
    bp = cartesian_path(chain, CARTESIAN_BLEND)
    btr = toppra_parametrize(bp, MovingJoints.of(dyn.robot, chain), dyn, lim, n_grid=100)
    note = (f"corners blended {1e2 * CARTESIAN_BLEND:g} cm (passed at up to "
            f"{1e3 * max(b.corner_cut_m for b in bp.report.blends):.1f} mm), "
            "{:.4f}x the exact-corner optimum")
    crows.append({"method": "armplan toppra, corners blended", "N": 100,
                  "duration": btr.duration, "time": btr.report.extras["total_time"],
                  "ratios": btr.report.limit_ratios.maxima,
                  "gain": note.format(btr.duration / cref)})
    brow = _casadi_row(bp, chain, dyn, replace(lim, jerk=np.full(chain.n, JERK_TARGET)), 100,
                       cref, f"casadi path, jerk {JERK_TARGET:g}, blended")
    brow["gain"] = note.format(brow["duration"] / cref)
    crows.append(brow)
    crows += _blend_bound_rows(bp, chain, dyn, lim, cref, quick)
    from armplan.timing.optimize import optimize_path_timing
    ct = optimize_path_timing(cp, MovingJoints.of(dyn.robot, chain), dyn,
                              replace(lim, jerk=np.full(chain.n, JERK_TARGET)),
                              n_grid=100)
    sw = cp.s[[0] + [i for i in range(1, len(ku)) if ku[i] == 1.0]][1:-1]
    k = np.clip(np.searchsorted(ct.s, sw), 0, len(ct.s) - 1)
    res["cartesian"]["casadi_waypoint_speed"] = float(np.abs(ct.qd[k]).max())
    res["cartesian"]["casadi_peak_speed"] = float(np.abs(ct.qd).max())
    res["cartesian"]["rows"] = crows
    rows += _free_rows(chain, dyn, lim, Q)
    t0 = time.perf_counter()
    rk = ruckig_waypoints(MovingJoints.of(dyn.robot, chain), dyn, Q, limits=lim)
    rows.append({"method": "ruckig segments (joint waypoints)", "N": None,
                 "duration": rk.duration, "time": time.perf_counter() - t0,
                 "ratios": rk.report.limit_ratios.maxima})
    # the same joint waypoints under the same limits (the robot file's jerk limits) by the
    # CasADi path timing of the spline through them: what the jerk-limited default would do
    # where ruckig (timing.method: ruckig, joint moves) moves from waypoint to waypoint
    from armplan.timing.optimize import optimize_path_timing
    t0 = time.perf_counter()
    cj = optimize_path_timing(jp, MovingJoints.of(dyn.robot, chain), dyn, lim, n_grid=100)
    rows.append({"method": "casadi path, same limits as ruckig", "N": 100,
                 "duration": cj.duration, "time": time.perf_counter() - t0,
                 "ratios": cj.report.limit_ratios.maxima,
                 "gain": f"{cj.duration / rk.duration:.4f}x ruckig's duration through the same "
                         f"joint waypoints ({cj.report.extras['solver']}, "
                         f"{cj.report.extras['nlp_iterations']} it); "
                         "ruckig leaves the spline between them, the CasADi timing keeps it"})
    res["rows"] = rows
    seeds = _jerk_seeds(chain, dyn, lim, rb, seed, quick)
    res["jerk_seeds"] = seeds
    sweep = _jerk_sweep(jp, chain, dyn, lim, ref)
    res["jerk_sweep"] = sweep
    print(f"chain right (7 DOF), clamped spline through 6 seeded waypoints (seed {seed}); "
          f"converged jerk-free optimum {ref:.4f} s", file=out)
    header = (f"{'method':40s} {'N':>5s} {'T [s]':>8s} {'time [ms]':>10s}  "
              f"{'qd':>6s} {'qdd':>6s} {'jerk':>7s} {'tau':>6s}  notes")
    print(header, file=out)
    _print_rows(rows, out)
    print(f"\nchain right, path stage through {len(CARTESIAN_WAYPOINTS)} Cartesian waypoints "
          f"in front of the chest (max hand deviation "
          f"{1e3 * cp.report.max_position_deviation_m:.2f} mm); converged jerk-free optimum "
          f"{cref:.4f} s (end-refined grid of {4000 if quick else 20000}), {cext:.4f} s "
          f"extrapolated (2 T_{16 * (len(gk) - 1)} - T_{8 * (len(gk) - 1)}); target: toppra "
          "within 1 % of it at <= 300 grid points", file=out)
    print(header, file=out)
    _print_rows(crows, out)
    print(f"  (the CasADi timing passes the 4 interior waypoints at <= "
          f"{res['cartesian']['casadi_waypoint_speed']:.3f} rad/s, peak "
          f"{res['cartesian']['casadi_peak_speed']:.3f} rad/s: it nearly stops at the corners)",
          file=out)
    res["goals"] = _goal_lines(rows, crows, cref, cext, quick, out)
    _print_seeds(seeds, out)
    print(f"\njerk limit against duration, CasADi path timing at N = 100 on the seed {seed} path "
          f"(jerk-free optimum {ref:.4f} s):", file=out)
    for r in sweep:
        print(f"  {r['method']:10s}: {r['duration']:.4f} s = {r['vs_optimum']:.4f}x, "
              f"{1e3 * r['time']:.0f} ms, {r['refits']} re-solve(s), max ratio "
              f"{max(r['ratios'].values()):.4f}", file=out)
    from armplan_cli.peer_drake import report as drake_report
    res["drake"] = drake_report(jp, chain, dyn, lim, reps, out)
    if not quick:  # each example's path stage first: about a minute unloaded
        from armplan_cli.bench_timing_examples import example_rows
        res["examples"] = example_rows(out)
    return res


GRID_TARGET, GAP_TARGET, RATIO_TARGET = 300, 0.01, 1.5
"""Issue 16's goals 1 and 3: toppra within GAP_TARGET of the converged optimum at <=
GRID_TARGET grid points; the jerk-limited blended Cartesian path at <= RATIO_TARGET times the
exact-corner jerk-free optimum."""


def _goal_lines(rows: list[dict], crows: list[dict], cref: float, cext: float, quick: bool,
                out) -> dict:
    """One line per goal of issue 16: today's figure beside the converged reference it is
    judged against (goal 1: the converged jerk-free optimum of the Cartesian path; goal 3:
    the blended path's own converged jerk-limited optimum, the bound of any timing of it)."""
    by = {r["method"]: r for r in crows}
    placed = by["armplan toppra, adaptive grid as placed"]
    fine = by["armplan toppra, adaptive grid refined"]
    conv = min(cref, cext)
    g1p, g1f = placed["duration"] / conv - 1, fine["duration"] / conv - 1
    print(f"\ngoals (issue 16), today against the converged references:", file=out)
    print(f"  1. toppra on the Cartesian path within {100 * GAP_TARGET:g} % of the converged "
          f"optimum {conv:.4f} s at <= {GRID_TARGET} grid points: the adaptive grid as placed "
          f"({placed['grid_size']} intervals) {100 * g1p:.2f} % "
          f"({'met' if g1p <= GAP_TARGET else 'not met'}); its final solve on that grid split "
          f"{fine['grid_size'] // max(placed['grid_size'], 1)}x ({fine['grid_size']} intervals,"
          f" the default) {100 * g1f:.2f} % ({'met' if g1f <= GAP_TARGET else 'not met'} at "
          f"{fine['grid_size']} points; cpu {1e3 * fine['cpu_time']:.0f} ms against "
          f"{1e3 * placed['cpu_time']:.0f} ms, both with the gap estimate)", file=out)
    sol = [r for r in rows if r["method"].startswith("casadi path, jerk") and r["N"] == 100]
    if sol:
        best = min(sol, key=lambda r: r["time"])
        print(f"  2. jerk-limited path timing at N = 100 in <= {SPEED_TARGET:g} s: "
              f"{1e3 * best['time']:.0f} ms wall ({best['method']}; see the solver rows)",
              file=out)
    today = by[f"casadi path, jerk {JERK_TARGET:g}, blended"]
    cv = by[f"casadi path, blended, N = {CONVERGED_N}"]
    td = by.get("time-domain reference, blended")
    tdt = (f"{td['duration'] / cref:.4f}x by the time-domain reference (K = {td['N']}, "
           "converging from above)" if td else "the time-domain reference: full run only")
    quint = [r for r in crows if "quintic" in r["method"]]
    qt = "; ".join(f"{r['method'].split(', ')[-1]} {r['duration'] / cref:.4f}x" for r in quint)
    print(f"  3. jerk-limited blended Cartesian path <= {RATIO_TARGET:g}x the exact-corner "
          f"optimum: today {today['duration'] / cref:.4f}x (N = 100); bound, the path's own "
          f"converged jerk-limited optimum: {cv['duration'] / cref:.4f}x (s grid, N = "
          f"{CONVERGED_N}), {tdt}: "
          f"{'not reachable on this path' if cv['duration'] / cref > RATIO_TARGET else 'reachable'}"
          f"; smoother joint paths leave it: {qt}", file=out)
    return {"goal1_placed_gap": g1p, "goal1_placed_grid": placed["grid_size"],
            "goal1_refined_gap": g1f, "goal1_refined_grid": fine["grid_size"],
            "goal3_today": today["duration"] / cref, "goal3_bound": cv["duration"] / cref,
            "goal3_time_domain": td["duration"] / cref if td else None}


def _print_rows(rows: list[dict], out) -> None:
    for r in rows:
        ra = r["ratios"]
        rr = (f"{ra['velocity']:6.4f} {ra['acceleration']:6.4f} {ra['jerk']:7.3f} "
              f"{ra['effort']:6.4f}" if ra else f"{'-':>6s} {'-':>6s} {'-':>7s} {'-':>6s}")
        notes = []
        if "match_rel" in r:
            notes.append(f"|dT|/T {r['match_rel']:.1e}, cost {r['cost_ratio']:.2f}x alone")
        if "gap_est" in r:
            notes.append(f"gap est {100 * r['gap_est']:.2f} %, true {100 * r['gap_true']:.2f} %"
                         f" (est {1e3 * r['gap_time']:.0f} ms)")
            if r.get("grid_size") not in (None, r["N"]):
                notes.append(f"grid {r['grid_size']} intervals")
        if "vs_optimum" in r:
            notes.append(f"{r['vs_toppra']:.4f}x toppra same grid, "
                         f"{r['vs_optimum']:.4f}x optimum, {r['solver']} {1e3 * r['nlp_time']:.0f} ms"
                         f" ({r['iterations']} it), refits {r['refits']}, first call "
                         f"{1e3 * r['first_call']:.0f} ms")
        if "split" in r:
            notes.append(r["split"])
        if "gain" in r:
            notes.append(r["gain"])
        print(f"{r['method']:40s} {str(r['N'] or '-'):>5s} {r['duration']:8.4f} "
              f"{1e3 * r['time']:10.1f}  {rr}  {'; '.join(notes)}", file=out)
