"""Batch forward-kinematics throughput of the 7-DOF chain: numpy vs Pinocchio (loop)."""

from __future__ import annotations

import time

import numpy as np


def run(quick: bool, seed: int, out) -> dict:
    from armplan.model.dynamics import Dynamics
    from armplan.model.kinematics import fk_rp
    from armplan.model.robot import default_robot

    robot = default_robot()
    chain = robot.chain("right")
    n = 100_000 if quick else 1_000_000
    rng = np.random.default_rng(seed)
    Q = rng.uniform(chain.lower, chain.upper, (n, chain.n))
    fk_rp(chain, Q[:1000])  # warm up
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        fk_rp(chain, Q)
        best = min(best, time.perf_counter() - t0)
    numpy_rate = n / best
    dyn = Dynamics.from_robot(robot)
    m = 20_000
    t0 = time.perf_counter()
    for q in Q[:m]:
        dyn.frame_pose(chain, q)
    pin_rate = m / (time.perf_counter() - t0)
    print(f"chain right (7 DOF), {n} configurations", file=out)
    print(f"  numpy batch FK      : {numpy_rate:12,.0f} configurations/s", file=out)
    print(f"  Pinocchio, per call : {pin_rate:12,.0f} configurations/s (Python loop)", file=out)
    print(f"  ratio               : {numpy_rate / pin_rate:12.1f}x", file=out)
    return {"n": n, "numpy_per_s": numpy_rate, "pinocchio_loop_per_s": pin_rate}
