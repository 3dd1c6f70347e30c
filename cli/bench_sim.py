"""Simulation benchmark: dynamics agreement, tracking targets, mismatch, speed.

Trajectories are minimum-jerk (quintic) moves of the 7-DOF ``right`` chain between two
in-limit configurations, as fast as the limits allow (stand-ins for the timing stage):
``limits``: within the velocity, acceleration and torque limits; ``torque``: with a 3 kg
payload in the hand that the model knows, so that the torque limit (98 %) sets the duration.
"""

from __future__ import annotations

import time

import numpy as np

Q0 = np.array([0.0, 0.0, -0.3, -0.2, 0.2, -0.5, 0.0])
Q1 = np.array([0.4, 0.2, -1.4, -0.6, 0.8, -1.6, 0.8])
HEAVY = {"right_wrist_a": 1.2, "right_hand": 1.2}
KNOWN_PAYLOAD = 3.0  # kg, for the torque-bound move


def _agreement(robot, dyn, seed: int, n: int) -> tuple[float, float]:
    from armplan.sim.world import import_pybullet

    p = import_pybullet()

    from armplan.sim.world import PyBulletWorld

    rng = np.random.default_rng(seed)
    w = PyBulletWorld(dyn.urdf, tuple(robot.joint_names))
    try:
        pos = {j: i for i, j in enumerate(w.movable)}
        dof = [pos[j] for j in w.joint_index]
        lo = np.array([r.limits.lower for r in robot.joint_rows])
        hi = np.array([r.limits.upper for r in robot.joint_rows])
        wm = wi = 0.0
        for _ in range(n):
            q, v, a = rng.uniform(lo, hi), rng.uniform(-2, 2, lo.shape), \
                rng.uniform(-10, 10, lo.shape)
            qb, vb, ab = np.zeros(len(dof)), np.zeros(len(dof)), np.zeros(len(dof))
            qb[dof], vb[dof], ab[dof] = q, v, a
            Mb = np.array(p.calculateMassMatrix(w.body, qb.tolist(), physicsClientId=w.cid))
            tb = np.array(p.calculateInverseDynamics(w.body, qb.tolist(), vb.tolist(),
                                                     ab.tolist(), physicsClientId=w.cid))
            wm = max(wm, np.max(np.abs(Mb[np.ix_(dof, dof)] - dyn.mass_matrix(None, q))))
            wi = max(wi, np.max(np.abs(
                tb[dof] - dyn.inverse_dynamics(None, q, v, a, with_friction=False))))
        return wm, wi
    finally:
        w.close()


def run(quick: bool, seed: int, out) -> dict:
    from armplan.sim.control import Gains
    from armplan.model.dynamics import Dynamics
    from armplan.model.robot import default_robot
    from armplan.sim.config import SimConfig
    from armplan.sim.mismatch import Mismatch
    from armplan.sim.motions import fastest_quintic
    from armplan.sim.simulate import simulate

    robot = default_robot()
    chain = robot.chain("right")
    dyn = Dynamics.from_robot(robot)
    dyn_p = Dynamics.from_robot(robot, payload={chain.tool_name: KNOWN_PAYLOAD})
    res: dict = {}

    wm, wi = _agreement(robot, dyn, seed, 20 if quick else 200)
    res["agreement"] = {"mass_matrix": wm, "inverse_dynamics": wi}
    print(f"Pinocchio vs PyBullet on armplan.model.urdf ({20 if quick else 200} seeded states): "
          f"max |dM| {wm:.1e} kg m^2, max |d tau| {wi:.1e} N m", file=out)

    moves = {"limits": (fastest_quintic(dyn, chain, Q0, Q1), 0.0, dyn),
             "torque": (fastest_quintic(dyn_p, chain, Q0, Q1, torque_ratio=0.98),
                        KNOWN_PAYLOAD, dyn_p)}
    for name, (tr, pl, _) in moves.items():
        print(f"move '{name}': {tr.duration:.3f} s, set by the "
              f"{tr.report.extras['binding']} limit, "
              f"peak |tau|/effort {tr.report.extras['torque_ratio']:.3f}"
              + (f", {pl:g} kg known payload" if pl else ""), file=out)
    g400 = Gains.from_values(robot.nq, 400.0, 40.0)
    cases = [
        ("exact", "paper's law, half-step velocity reference", Mismatch(), {}),
        ("exact_sample", "paper's law, velocity reference at t_k", Mismatch(),
         {"velocity_reference": "sample"}),
        ("heavy", "forearm+hand +20 %, paper's law", Mismatch(mass_scale=HEAVY), {}),
        ("heavy_integral", "forearm+hand +20 %, + integral Ki = 8000",
         Mismatch(mass_scale=HEAVY), {"ki": 8000.0}),
        ("heavy_observer", "forearm+hand +20 %, + disturbance observer 2 ms",
         Mismatch(mass_scale=HEAVY), {"observer_time_constant": 0.002}),
        ("heavy_both", "forearm+hand +20 %, + observer 2 ms + Ki = 8000",
         Mismatch(mass_scale=HEAVY), {"observer_time_constant": 0.002, "ki": 8000.0}),
        ("payload_observer", "1 kg unknown payload, + disturbance observer 2 ms",
         Mismatch(payload=1.0), {"observer_time_constant": 0.002}),
    ]
    print(f"\n{'move':7s} {'case':52s} {'rms e [rad]':>11s} {'hand [mm]':>10s} "
          f"{'pd hand':>8s} {'sat':>6s}", file=out)
    res["tracking"] = {}
    for mname, (tr, pl, d) in moves.items():
        for key, label, mm, opt in cases:
            opt = dict(opt)
            ki = opt.pop("ki", 0.0)
            gains = Gains.from_values(robot.nq, 400.0, 40.0, ki) if ki else g400
            ctrls = ("computed_torque", "pd_gravity") if key in ("exact", "heavy") else \
                ("computed_torque",)
            rep = simulate(tr, robot, gains=gains, mismatch=mm, payload=pl, dynamics=d,
                           config=SimConfig(controllers=ctrls, **opt))
            ct = rep.primary
            pd = rep.results.get("pd_gravity")
            res["tracking"][f"{mname}/{key}"] = {
                "rms_error_rad": ct.rms_error, "hand_error_mm": ct.hand_error_max_mm,
                "saturated_fraction": ct.saturated_fraction,
                "pd_hand_error_mm": pd.hand_error_max_mm if pd else None}
            pds = f"{pd.hand_error_max_mm:8.2f}" if pd else f"{'':8s}"
            print(f"{mname:7s} {label:52s} {ct.rms_error:11.3e} {ct.hand_error_max_mm:10.3f} "
                  f"{pds} {100 * ct.saturated_fraction:5.1f}%", file=out)

    # speed: simulated time / wall time of the stepping loop, best and median of several runs
    # of a 2.5 s move, with the load average (the machine is shared)
    import os

    from armplan.sim.motions import quintic_trajectory

    reps = 3 if quick else 9
    tr = quintic_trajectory(dyn, chain, Q0, Q1, 2.5)
    load0 = os.getloadavg()
    print("\nspeed (stepping loop of a %.2f s move at 1 ms, %d runs; load average %.2f %.2f "
          "%.2f on %d cores):" % (tr.duration, reps, *load0, os.cpu_count() or 0), file=out)
    res["speed"] = {"load_average_before": list(load0)}
    cases = [("paper's law", {}, True), ("paper's law", {}, False),
             ("+ observer", {"observer_time_constant": 0.002}, True)]
    for hold in ("controlled", "locked"):
        for label, cfg, fast in cases:
            rtf, steppers = [], set()
            t0 = time.perf_counter()
            for _ in range(reps):
                rep = simulate(tr, robot, dynamics=dyn,
                               config=SimConfig(controllers=("computed_torque",), hold=hold,
                                                fast_loop=fast, **cfg))
                rtf.append(rep.primary.real_time_factor)
                steppers.add(rep.primary.stepper)
            total = (time.perf_counter() - t0) / reps
            nq = robot.nq if hold == "controlled" else chain.n
            loop = "C loop" if steppers == {"c"} else "Python loop"
            res["speed"][f"{hold}/{label}/{loop}"] = {
                "real_time_factor": max(rtf), "real_time_factor_median": float(np.median(rtf)),
                "call_seconds": total, "stepper": sorted(steppers)}
            print(f"  {hold:10s} ({nq:2d} joints) {label:12s} {loop:11s}: best "
                  f"{max(rtf):5.1f}x, median {np.median(rtf):5.1f}x real time (whole "
                  f"simulate() call {total * 1e3:.0f} ms)", file=out)
    # the ceiling of a Python loop: PyBullet's own calls per step from Python (read state,
    # zero torque, step), no control, on the body simulate() steps (no joint-limit constraints)
    from armplan.sim.control import JointModel
    from armplan.sim.world import PyBulletWorld, compact_urdf

    from armplan.sim.world import import_pybullet

    p = import_pybullet()

    for hold, locked in (("controlled", {}),
                         ("locked", {j: 0.0 for j in robot.joint_names
                                     if j not in chain.joint_names})):
        jm = JointModel.from_dynamics(dyn, locked)
        w = PyBulletWorld(compact_urdf(jm, robot, limits=False), jm.joint_names)
        try:
            zero = [0.0] * jm.n
            times = []
            for _ in range(reps):
                t0 = time.perf_counter()
                # positional arguments, as simulate()'s loops call them
                b, idx, cid, mode = w.body, w.joint_index, w.cid, p.TORQUE_CONTROL
                get, setc, step = p.getJointStates, p.setJointMotorControlArray, p.stepSimulation
                for _k in range(1000):
                    get(b, idx, cid)
                    setc(b, idx, mode, zero, zero, zero, zero, zero, cid)
                    step(cid)
                times.append(time.perf_counter() - t0)
        finally:
            w.close()
        best, med = min(times), float(np.median(times))
        res["speed"][f"{hold}/pybullet_only"] = {"real_time_factor": 1.0 / best,
                                                 "real_time_factor_median": 1.0 / med,
                                                 "us_per_step": best * 1e3}
        print(f"  {hold:10s} ({jm.n:2d} joints) PyBullet only: best {1.0 / best:5.1f}x, median "
              f"{1.0 / med:5.1f}x real time ({best * 1e3:.1f} us per step: read state, set "
              "torque, step from Python; no control)", file=out)
    load1 = os.getloadavg()
    res["speed"]["load_average_after"] = list(load1)
    print("  load average after: %.2f %.2f %.2f" % load1, file=out)
    return res
