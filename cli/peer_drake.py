"""Drake's TOPPRA (``pydrake.multibody.optimization.Toppra``) against armplan's toppra solve,
for ``armplan bench timing`` (optional: ``pip install -e ".[peers]"``).

Same problem on both sides: the bench's joint path (its cubic spline rebuilt exactly in Drake as
a cubic Hermite polynomial, error ~1e-16 rad), the same uniform grid of N intervals, the same
velocity and acceleration limits, and the same joint-torque limits from the same URDF (Drake's
MultibodyPlant parses armplan's own URDF, base welded to the world). Drake's torque limit has
no friction term, so both sides are solved without friction (armplan's ``"toppra"`` friction
mode with zero coefficients). All constraints use the Interpolation discretization. The joints
outside the chain stay at 0 (as in armplan's dynamics), with limits Drake never reaches.

Each row is timed from the path and grid to the profile, best of ``reps``: Drake builds its
Toppra object and solves; armplan evaluates its path data (RNEA) and solves. Drake's result is
resampled at 1 kHz and checked against the limits by an independent computation (RNEA of the
sampled q, qd, qdd).
"""

from __future__ import annotations

import re
import time

import numpy as np

FREE = 1e6
"""Velocity, acceleration (rad/s, rad/s^2) and torque (N m) limit of the robot joints outside
the chain: they never move, so the limit is never reached; Drake needs one for every joint."""
TORQUE_SCALE = 0.3
"""Torque limits of the torque row, times the rating: at 0.3 the torque limit binds on the
bench's default path (6.151 s against 5.974 s without it, N = 100); at 1.0 it does not."""
GRIDS = (100, 1000)
"""Uniform grid sizes (intervals) of the rows."""


def drake_plant(urdf: str):
    """A finalized continuous MultibodyPlant of ``urdf`` (its ``<dynamics>`` friction tags
    dropped: Drake's Toppra torque limit takes none), root link ``base_link`` welded."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(0.0)
    Parser(plant).AddModelsFromString(re.sub(r"<dynamics [^>]*/>", "", urdf), "urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link"))
    plant.Finalize()
    return plant


class DrakeToppra:
    """Drake's Toppra on a JointPath of ``chain``: :meth:`solve` -> (duration s, s(t))."""

    def __init__(self, plant, chain, jp) -> None:
        from pydrake.trajectories import PiecewisePolynomial

        self.plant, self.chain, self.jp = plant, chain, jp
        self.nq = plant.num_positions()
        self.cols = np.array([plant.GetJointByName(nm).position_start()
                              for nm in chain.joint_names])
        q = np.zeros((len(jp.s), self.nq))
        dq = np.zeros_like(q)
        q[:, self.cols] = jp.q
        dq[:, self.cols] = jp(jp.s, 1)
        # a cubic through the same values and slopes at the knots: the same spline exactly
        self.path = PiecewisePolynomial.CubicHermite(jp.s, q.T, dq.T)

    def _full(self, a: np.ndarray) -> np.ndarray:
        out = np.full(self.nq, FREE)
        out[self.cols] = a
        return out

    def solve(self, grid: np.ndarray, v: np.ndarray, a: np.ndarray,
              tau: np.ndarray | None):
        """Duration (s) and Drake's s(t) (PiecewisePolynomial), or (None, None) if Drake
        finds no profile. v, a, tau: (n,) limits of the chain's joints."""
        from pydrake.multibody.optimization import Toppra, ToppraDiscretization

        interp = ToppraDiscretization.kInterpolation
        tp = Toppra(self.path, self.plant, np.asarray(grid, dtype=float))
        tp.AddJointVelocityLimit(-self._full(v), self._full(v))
        tp.AddJointAccelerationLimit(-self._full(a), self._full(a), interp)
        if tau is not None:
            tp.AddJointTorqueLimit(-self._full(tau), self._full(tau), interp)
        st = tp.SolvePathParameterization()
        if st is None:
            return None, None
        return float(st.end_time() - st.start_time()), st

    def max_ratios(self, st, rb, v, a, tau, dt: float = 1e-3) -> dict[str, float]:
        """Max |qd|/v, |qdd|/a, |tau|/tau_lim of Drake's trajectory sampled every ``dt`` s
        (q, qd, qdd from the path and s(t); tau by RNEA without friction)."""
        t = np.append(np.arange(st.start_time(), st.end_time(), dt), st.end_time())
        s = st.vector_values(t)[0]
        sd = st.derivative(1).vector_values(t)[0][:, None]
        sdd = st.derivative(2).vector_values(t)[0][:, None]
        s = np.clip(s, self.jp.s[0], self.jp.s[-1])
        q, d1, d2 = self.jp(s), self.jp(s, 1), self.jp(s, 2)
        qd, qdd = d1 * sd, d1 * sdd + d2 * sd ** 2
        out = {"velocity": float(np.max(np.abs(qd) / v)),
               "acceleration": float(np.max(np.abs(qdd) / a))}
        if tau is not None:
            out["effort"] = float(np.max(np.abs(rb.tau(q, qd, qdd, friction=False)) / tau))
        return out


def compare(jp, chain, dyn, lim, reps: int, grids=GRIDS) -> list[dict]:
    """Rows (dict) for each grid size and each limit set (velocity + acceleration; + torque
    at TORQUE_SCALE): both durations and best-of-``reps`` times, their ratios, and Drake's
    max 1 kHz limit ratios. Raises ImportError without pydrake."""
    import pydrake  # noqa: F401  (ImportError: not installed)

    from armplan.model.moving import MovingJoints
    from armplan.timing.check import RneaBatch
    from armplan.timing.toppra_ import path_data, solve_profile

    plant = drake_plant(dyn.urdf)
    dt = DrakeToppra(plant, chain, jp)
    rb = RneaBatch(dyn, MovingJoints.of(dyn.robot, chain))
    rb.fv = np.zeros(chain.n)  # frictionless on both sides (Drake's torque limit has none)
    rb.fc = np.zeros(chain.n)
    rows = []
    for N in grids:
        grid = np.linspace(jp.s[0], jp.s[-1], N + 1)
        for label, tscale in (("velocity + acceleration", None),
                              (f"+ torque at {TORQUE_SCALE:g}x rating", TORQUE_SCALE)):
            alim = lim.scaled(effort=FREE) if tscale is None else lim.scaled(effort=tscale)
            tau = None if tscale is None else alim.tau
            td, ta = [], []
            for _ in range(reps):
                t0 = time.perf_counter()
                T_d, st = dt.solve(grid, lim.v, lim.a, tau)
                td.append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                prof = solve_profile(path_data(jp, grid, dyn, MovingJoints.of(dyn.robot, chain)),
                                     alim, rb,
                                     friction="toppra")
                ta.append(time.perf_counter() - t0)
            row = {"N": N, "limits": label, "drake_duration": T_d,
                   "armplan_duration": prof.duration, "drake_time": min(td),
                   "armplan_time": min(ta), "speedup": min(td) / min(ta)}
            if T_d is not None:
                row["rel_diff"] = abs(T_d - prof.duration) / prof.duration
                row["drake_ratios"] = dt.max_ratios(st, rb, lim.v, lim.a, tau)
            rows.append(row)
    return rows


def report(jp, chain, dyn, lim, reps: int, out) -> list[dict] | None:
    """Print the Drake comparison (or why there is none) to ``out``; return its rows."""
    try:
        import pydrake  # noqa: F401
    except ImportError:
        print("\ndrake: not installed (pip install -e \".[peers]\"), not compared", file=out)
        return None
    rows = compare(jp, chain, dyn, lim, reps)
    print(f"\npeer: Drake's Toppra against armplan's toppra solve, the same path (the seed "
          f"path above), uniform grid, limits and URDF, no friction on either side; time from "
          f"path to profile, best of {reps}; Drake's output checked at 1 kHz", file=out)
    print(f"{'N':>5s} {'limits':28s} {'Drake T [s]':>11s} {'armplan T [s]':>13s} "
          f"{'|dT|/T':>8s} {'Drake [ms]':>10s} {'armplan [ms]':>12s} {'Drake/armplan':>13s}"
          f"  Drake max ratio (1 kHz)", file=out)
    for r in rows:
        if r["drake_duration"] is None:
            print(f"{r['N']:5d} {r['limits']:28s} {'failed':>11s} "
                  f"{r['armplan_duration']:13.6f}", file=out)
            continue
        ra = ", ".join(f"{k[:3]} {v:.4f}" for k, v in r["drake_ratios"].items())
        print(f"{r['N']:5d} {r['limits']:28s} {r['drake_duration']:11.6f} "
              f"{r['armplan_duration']:13.6f} {r['rel_diff']:8.1e} "
              f"{1e3 * r['drake_time']:10.2f} {1e3 * r['armplan_time']:12.2f} "
              f"{r['speedup']:12.2f}x  {ra}", file=out)
    return rows
