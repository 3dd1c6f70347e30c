"""What a simulation returns: the logged arrays (:class:`SimArrays`), one controller's run
(:class:`TrackingResult`), the report over the controllers (:class:`SimulationReport`) and
the sim.csv table (:func:`sim_table`, :func:`write_sim_csv`). Units: rad, rad/s, N m, s;
hand errors in mm.
"""

from __future__ import annotations

import io
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from armplan.sim.config import Tolerances
from armplan.sim.mismatch import Mismatch
from armplan.io.export import write_text_atomic
from armplan.sim.control import Gains


# --------------------------------------------------------------------------- results

@dataclass(eq=False)
class SimArrays:
    """The log of one run: t (N,) s; q, q_d, tau (N, n) over the trajectory's joints in
    ``joint_names`` order (rad, rad, N m); hand, hand_d (N, 3 H) m, robot base frame, H hands
    side by side (right then left for the 12-joint "both" case)."""

    joint_names: tuple[str, ...]
    t: np.ndarray
    q: np.ndarray
    q_d: np.ndarray
    tau: np.ndarray
    hand: np.ndarray
    hand_d: np.ndarray

    @property
    def e(self) -> np.ndarray:
        """Tracking error q_d - q (N, n), rad."""
        return self.q_d - self.q


@dataclass(eq=False)
class TrackingResult:
    """How well one controller tracked (figures over the trajectory's joints, all steps).

    rms_error, max_error: rad; *_per_joint (n,); final_error: rad, max |e| at the last step;
    held_max_error: rad, max |e| of the held joints (0 when locked or none);
    hand_error_max_mm, hand_error_rms_mm: mm; peak_torque (n,) N m and peak_torque_ratio (n,)
    |tau| / effort; saturated_fraction: fraction of steps with any controlled joint clipped,
    saturated_fraction_per_joint (n,); wall_time s; real_time_factor = simulated / wall time.
    """

    controller: str
    joint_names: tuple[str, ...]
    steps: int
    rms_error: float
    max_error: float
    rms_error_per_joint: np.ndarray
    max_error_per_joint: np.ndarray
    final_error: float
    held_max_error: float
    hand_error_max_mm: float
    hand_error_rms_mm: float
    peak_torque: np.ndarray
    peak_torque_ratio: np.ndarray
    saturated_fraction: float
    saturated_fraction_per_joint: np.ndarray
    wall_time: float
    real_time_factor: float
    diverged: bool
    passed: bool
    failures: list[str]
    arrays: SimArrays = field(repr=False)
    stepper: Literal["python", "c"] = "python"
    """Which stepping loop ran: "c" (:func:`track_fast`) or "python" (:func:`track`)."""
    contacts: object | None = None
    """The contacts counted during this run (armplan.sim.contacts.ContactReport), or None."""

    def figures(self) -> dict:
        """The scalar and per-joint figures (no arrays), for JSON."""
        d = {k: v for k, v in self.__dict__.items() if k != "arrays"}
        d["joint_names"] = list(self.joint_names)
        if self.contacts is not None:
            d["contacts"] = self.contacts.as_dict()
        return d


@dataclass(eq=False)
class SimulationReport:
    """Computed torque and the baseline(s) side by side, with what the plant differed in.

    ``results`` by controller name; ``exact`` the computed-torque run on the exact model when
    asked for (``SimConfig.compare_exact``) and the plant was not exact;
    ``feedforward_ratio`` (n,): peak |M qdd_d + V + G + F| / effort along the desired motion on
    the controller's model, per trajectory joint (above 1: saturation is unavoidable).
    """

    chain: str
    dt: float
    hold: Literal["controlled", "locked"]
    mismatch: Mismatch
    tolerances: Tolerances
    gains: Gains
    results: dict[str, TrackingResult]
    exact: TrackingResult | None = None
    payload: float = 0.0
    observer_time_constant: float | None = None
    feedforward_ratio: np.ndarray | None = None
    input_failures: list[str] = field(default_factory=list)
    """What the input trajectory itself breaks (limits of the robot), found before tracking
    (``armplan simulate`` checks its CSV as ``armplan plan`` checks its trajectories)."""

    @property
    def primary(self) -> TrackingResult:
        """The result of the first controller run (computed torque by default)."""
        return next(iter(self.results.values()))

    @property
    def failures(self) -> list[str]:
        """The input trajectory's failures, then the first controller's."""
        return list(self.input_failures) + list(self.primary.failures)

    @property
    def passed(self) -> bool:
        """Whether the input kept the limits and the first controller's run met the
        tolerances (with no tolerance given, a run without failures has no verdict:
        see :attr:`verdict`)."""
        return not self.failures

    @property
    def verdict(self) -> str:
        """"PASS", "FAIL", or "NO VERDICT" (no failure, but no tolerance to pass either)."""
        if self.failures:
            return "FAIL"
        return "PASS" if self.tolerances.given else "NO VERDICT"

    def degradation(self) -> float | None:
        """Max hand error with the mismatch / on the exact model (None without ``exact``)."""
        if self.exact is None:
            return None
        return self.primary.hand_error_max_mm / max(self.exact.hand_error_max_mm, 1e-12)

    def summary_lines(self) -> list[str]:
        """A human-readable table of the figures, and the verdict."""
        r0 = self.primary
        g = self.gains
        lines = [f"simulation: chain {self.chain}, {r0.steps} steps of {self.dt * 1e3:g} ms "
                 f"({r0.steps * self.dt:.3f} s), PyBullet, other joints {self.hold}",
                 f"gains: Kp {_fmt_arr(g.kp)} 1/s^2, Kv {_fmt_arr(g.kv)} 1/s, "
                 f"Ki {_fmt_arr(g.ki)} 1/s^3, disturbance observer " + (
                     "off" if self.observer_time_constant is None else
                     f"T_f {self.observer_time_constant * 1e3:g} ms") +
                 (f", known payload {self.payload:g} kg" if self.payload else ""),
                 f"plant vs model: {self.mismatch.describe()}",
                 f"{'controller':17s} {'rms e [rad]':>11s} {'max e [rad]':>11s} "
                 f"{'hand [mm]':>10s} {'peak tau/lim':>12s} {'saturated':>9s} "
                 f"{'x real time':>11s}  verdict"]
        rows = list(self.results.values())
        if self.exact is not None:
            rows.append(self.exact)
        for r in rows:
            name = r.controller if r is not self.exact else "ct, exact model"
            verdict = "-" if r is self.exact else ("PASS" if r.passed else "FAIL")
            lines.append(f"{name:17s} {r.rms_error:11.3e} {r.max_error:11.3e} "
                         f"{r.hand_error_max_mm:10.3f} {np.max(r.peak_torque_ratio):12.3f} "
                         f"{100 * r.saturated_fraction:8.2f}% {r.real_time_factor:11.1f}"
                         f"  {verdict}" + ("  (stepped in C)" if r.stepper == "c" else ""))
        c = r0.contacts
        if c is not None:
            lines.append(f"contacts ({r0.controller}): {c.contact_samples} of {c.samples} steps "
                         f"in contact in PyBullet (checked during the simulation, every "
                         f"{c.every} step)" + (f"; first {c.first[0]} at t = {c.first[1]:.3f} s"
                                               if c.first else ""))
        lines.append(f"peak |tau| / effort per joint ({r0.controller}): " + ", ".join(
            f"{n} {v:.2f}" for n, v in zip(r0.joint_names, r0.peak_torque_ratio)))
        if r0.saturated_fraction > 0:
            sat = [f"{n} {100 * v:.2f}%" for n, v in
                   zip(r0.joint_names, r0.saturated_fraction_per_joint) if v > 0]
            lines.append(f"torque saturated ({r0.controller}): " + (", ".join(sat) or
                                                                   "held joints only"))
        ff = self.feedforward_ratio
        if ff is not None and np.max(ff) > 1.0:
            j = int(np.argmax(ff))
            lines.append(f"the trajectory itself needs {ff[j]:.2f} x the effort limit of "
                         f"{r0.joint_names[j]} on the controller's model: saturation is "
                         "unavoidable (re-time it for this model)")
        deg = self.degradation()
        if deg is not None:
            lines.append(f"model mismatch degrades tracking: max hand error "
                         f"{self.exact.hand_error_max_mm:.3f} mm on the exact model -> "
                         f"{r0.hand_error_max_mm:.3f} mm ({deg:.1f}x), rms joint error "
                         f"{self.exact.rms_error:.3e} -> {r0.rms_error:.3e} rad")
        if self.verdict == "FAIL":
            lines.append("verdict: FAIL: " + "; ".join(self.failures))
        elif self.verdict == "NO VERDICT":
            lines.append("verdict: no verdict (no tolerances given: the limits were kept, "
                         "tracking was not judged)")
        else:
            lines.append("verdict: PASS")
        return lines

    def as_dict(self) -> dict:
        """Figures (no arrays) for JSON."""
        return {"chain": self.chain, "dt": self.dt, "hold": self.hold, "payload": self.payload,
                "observer_time_constant": self.observer_time_constant,
                "mismatch": asdict(self.mismatch), "mismatch_text": self.mismatch.describe(),
                "tolerances": asdict(self.tolerances),
                "gains": {"kp": self.gains.kp, "kv": self.gains.kv, "ki": self.gains.ki},
                "passed": self.passed, "verdict": self.verdict,
                "failures": self.failures, "input_failures": list(self.input_failures),
                "results": {k: r.figures() for k, r in self.results.items()},
                "exact": self.exact.figures() if self.exact is not None else None,
                "feedforward_ratio": self.feedforward_ratio,
                "degradation": self.degradation()}


def _fmt_arr(a: np.ndarray) -> str:
    return f"{a[0]:g}" if np.all(a == a[0]) else "[" + ", ".join(f"{v:g}" for v in a) + "]"


# --------------------------------------------------------------------------- sim.csv

def sim_table(res: TrackingResult) -> tuple[list[str], np.ndarray]:
    """Header and rows of ``sim.csv``: t, then per joint q, q_d, e, tau, then hand x, y, z and
    the desired hand x, y, z (units in brackets)."""
    a = res.arrays
    header = ["t [s]"]
    cols = [a.t]
    for i, jn in enumerate(a.joint_names):
        header += [f"{jn}.q [rad]", f"{jn}.q_d [rad]", f"{jn}.e [rad]", f"{jn}.tau [N m]"]
        cols += [a.q[:, i], a.q_d[:, i], a.e[:, i], a.tau[:, i]]
    H = a.hand.shape[1] // 3
    prefixes = ["hand"] if H == 1 else [f"{s}_hand" for s in ("right", "left")[:H]]
    for h, pre in enumerate(prefixes):
        for k, ax in enumerate("xyz"):
            header.append(f"{pre}.{ax} [m]")
            cols.append(a.hand[:, 3 * h + k])
        for k, ax in enumerate("xyz"):
            header.append(f"{pre}_d.{ax} [m]")
            cols.append(a.hand_d[:, 3 * h + k])
    return header, np.column_stack(cols)


def write_sim_csv(path: str | Path, res: TrackingResult) -> None:
    """Write the run's log as ``sim.csv`` (atomically)."""
    header, data = sim_table(res)
    buf = io.StringIO()
    buf.write(",".join(header) + "\n")
    np.savetxt(buf, data, delimiter=",", fmt="%.12g")
    write_text_atomic(path, buf.getvalue())
