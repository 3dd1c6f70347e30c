"""Tracking a trajectory in a PyBullet simulation, with an honest model mismatch.

The plant is PyBullet (DIRECT mode, fixed base, gravity -9.81 m/s^2 along z, time step
``dt``, 1 ms by default) loaded with the robot's inertias (``URDF_USE_INERTIA_FROM_FILE``);
its default velocity motors are disabled (VELOCITY_CONTROL with force 0), its link damping
(0.04 by default) and joint damping are set to 0, and the plant's own friction
``F_plant(qd)`` is applied as a joint torque each step, so that plant and controller model
can differ. The controller (:mod:`armplan.sim.control`) sees its own model.

One step ``k`` (time ``k dt``):
  1. read the plant state x_k = (q_k, qd_k) (getJointStates);
  2. the controller computes tau_k from the measurement x_{k-d} + noise_k (delay d steps);
  3. apply tau_k - F_plant(qd_k) with TORQUE_CONTROL (it lasts exactly one step);
  4. stepSimulation -> x_{k+1}.
The log holds x_k, the desired sample k and tau_k.

The PyBullet body is a *compact* URDF with one link per joint, written from the Pinocchio
model that ``armplan.model.urdf`` describes (fixed links merged exactly by Pinocchio): PyBullet
steps cost ~1 us per link including fixed ones, and PyBullet's own URDF_MERGE_FIXED_LINKS was
measured to get the mass matrix wrong (by 1.1 kg m^2 on this robot). The test suite checks
both this body and the full ``armplan.model.urdf`` body against Pinocchio to 1e-8.

Joints not in the trajectory are held at ``hold_q`` values (rad, default 0): by the controller
(``hold="controlled"``, default: every robot joint is simulated, 12 bodies) or welded in both
plant and model (``hold="locked"``: 7 bodies for one arm, about 1.5x faster, the held joints
have exactly zero error and the report says "other joints locked"). Locking is not the
default: a servo-held arm still couples dynamically through the waist, and with a model
mismatch the figures differ (on the ``bench sim`` cases by up to 4 % in rms and hand error;
a run that loses tracking ends somewhere else altogether).

Speed: PyBullet's own calls (read the state, set the torques, step) cost most of a step; the
body has no joint-limit constraints (``continuous`` joints), which PyBullet then skips, and a
run in which a joint reached one of its limits is run again on a body with them. The two give
the same numbers bit for bit while the joints stay inside their limits (tested). The paper's
law measured exactly is stepped by a lean loop (:func:`_track_plain`).

Units: rad, rad/s, rad/s^2, N m, s; hand positions in m in the robot base frame, hand errors
reported in mm.
"""

from __future__ import annotations

import logging
import math
import os
import operator
import struct
import tempfile
import time
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Iterator

import numpy as np
import pinocchio as pin

from armplan.sim.control import (CONTROLLERS, ComputedTorque, Controller, Gains, JointModel,
                             PDGravity)
from armplan.model.dynamics import Dynamics
from armplan.errors import InfeasibleError, InputError
from armplan.model.robot import Chain, Robot, default_robot
from armplan.timing.trajectory import Trajectory
from armplan.model.urdf import matrix_to_rpy

log = logging.getLogger(__name__)
log.addHandler(logging.NullHandler())

GRAVITY = 9.81
"""m/s^2, along -z of the robot base frame (as the Pinocchio model)."""


# --------------------------------------------------------------------------- options

@dataclass(frozen=True)
class Mismatch:
    """How the simulated plant differs from the controller's model.

    payload: kg, a point mass at the trajectory chain's tool frame (the hand);
    mass_scale: link name (DH row name such as ``right_wrist_a``, or a tool name such as
      ``right_hand``) -> factor on that link's mass and inertia;
    friction_scale: plant friction = friction_scale * model friction + extra;
    extra_viscous: N m s/rad on every joint; extra_coulomb: N m on every joint;
    noise_q: rad, noise_qd: rad/s, standard deviations of Gaussian sensor noise (``seed``);
    delay_steps: the controller sees the state of ``delay_steps`` steps ago.
    """

    payload: float = 0.0
    mass_scale: dict[str, float] = field(default_factory=dict)
    friction_scale: float = 1.0
    extra_viscous: float = 0.0
    extra_coulomb: float = 0.0
    noise_q: float = 0.0
    noise_qd: float = 0.0
    delay_steps: int = 0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("payload", "friction_scale", "extra_viscous", "extra_coulomb",
                     "noise_q", "noise_qd"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise InputError(f"expected a finite number >= 0, got {v!r}",
                                 path=f"mismatch.{name}")
        for link, s in self.mass_scale.items():
            if not (math.isfinite(s) and s > 0):
                raise InputError(f"mass scale of '{link}' must be > 0, got {s!r}",
                                 path=f"mismatch.mass_scale.{link}")
        if int(self.delay_steps) != self.delay_steps or self.delay_steps < 0:
            raise InputError(f"expected an integer >= 0, got {self.delay_steps!r}",
                             path="mismatch.delay_steps")

    @property
    def exact(self) -> bool:
        """True when the plant is exactly the controller's model, measured exactly."""
        return self == Mismatch(seed=self.seed)

    @property
    def mass_exact(self) -> bool:
        return self.payload == 0.0 and all(s == 1.0 for s in self.mass_scale.values())

    def describe(self) -> str:
        """One line: what differs between plant and model."""
        parts = []
        if self.payload:
            parts.append(f"payload {self.payload:g} kg in the hand")
        scaled = {k: v for k, v in self.mass_scale.items() if v != 1.0}
        if scaled:
            parts.append("mass x" + ", x".join(f"{v:g} {k}" for k, v in scaled.items()))
        if self.friction_scale != 1.0 or self.extra_viscous or self.extra_coulomb:
            parts.append(f"friction x{self.friction_scale:g} + {self.extra_viscous:g} N m s/rad"
                         f" + {self.extra_coulomb:g} N m")
        if self.noise_q or self.noise_qd:
            parts.append(f"sensor noise {self.noise_q:g} rad, {self.noise_qd:g} rad/s "
                         f"(seed {self.seed})")
        if self.delay_steps:
            parts.append(f"control delay {self.delay_steps} steps")
        return "; ".join(parts) if parts else "none (plant = model)"


@dataclass(frozen=True)
class Tolerances:
    """Pass/fail limits for tracking (None: not checked).

    rms_joint_error, max_joint_error: rad over the trajectory's joints and all steps;
    hand_error_mm: max hand position error, mm; saturation_fraction: max fraction of steps
    with any joint at its effort limit.
    """

    rms_joint_error: float | None = None
    max_joint_error: float | None = None
    hand_error_mm: float | None = None
    saturation_fraction: float | None = None


@dataclass(frozen=True)
class SimConfig:
    """Simulation options.

    dt: s, physics and control step; hold: "controlled" or "locked" (joints not in the
    trajectory); hold_q: rad, their values (default 0); settle: s, extra time holding the last
    sample; initial_offset: rad (n,) added to the trajectory's first q for the plant's start;
    controllers: names from :data:`armplan.sim.control.CONTROLLERS` run side by side;
    compare_exact: also run computed torque on the exact model and report the degradation;
    observer_time_constant: s, the computed-torque controller's disturbance observer filter
    (None: off, the paper's law); velocity_reference: "half_step" compares the measured
    velocity with the desired one at t_k - dt/2, "sample" at t_k (see :func:`simulate`).
    """

    dt: float = 1e-3
    hold: str = "controlled"
    hold_q: dict[str, float] = field(default_factory=dict)
    settle: float = 0.0
    initial_offset: tuple[float, ...] | None = None
    controllers: tuple[str, ...] = ("computed_torque", "pd_gravity")
    compare_exact: bool = False
    observer_time_constant: float | None = None
    velocity_reference: str = "half_step"
    pd_gains: str = "scaled"

    def __post_init__(self) -> None:
        if self.pd_gains not in ("scaled", "joint"):
            raise InputError(f"pd_gains must be 'scaled' or 'joint', got {self.pd_gains!r}",
                             path="simulation.pd_gains")
        if self.velocity_reference not in ("half_step", "sample"):
            raise InputError("velocity_reference must be 'half_step' or 'sample', got "
                             f"{self.velocity_reference!r}", path="simulation.velocity_reference")
        if self.observer_time_constant is not None and not (
                math.isfinite(self.observer_time_constant) and self.observer_time_constant >= 0):
            raise InputError("observer time constant must be >= 0 s, got "
                             f"{self.observer_time_constant!r}",
                             path="simulation.observer_time_constant")
        if not (math.isfinite(self.dt) and 1e-5 <= self.dt <= 0.05):
            raise InputError(f"time step must be within [1e-5, 0.05] s, got {self.dt!r}",
                             path="simulation.dt")
        if self.hold not in ("controlled", "locked"):
            raise InputError(f"hold must be 'controlled' or 'locked', got {self.hold!r}",
                             path="simulation.hold")
        if not (math.isfinite(self.settle) and self.settle >= 0):
            raise InputError(f"settle must be >= 0 s, got {self.settle!r}",
                             path="simulation.settle")
        bad = [c for c in self.controllers if c not in CONTROLLERS]
        if bad or not self.controllers:
            raise InputError(f"unknown controller(s) {bad}; known: {', '.join(CONTROLLERS)}",
                             path="simulation.controllers")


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
    stepper: str = "python"
    """Which stepping loop ran: "c" (:func:`_track_fast`) or "python" (:func:`_track`)."""

    def figures(self) -> dict:
        """The scalar and per-joint figures (no arrays), for JSON."""
        d = {k: v for k, v in self.__dict__.items() if k != "arrays"}
        d["joint_names"] = list(self.joint_names)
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
    hold: str
    mismatch: Mismatch
    tolerances: Tolerances
    gains: Gains
    results: dict[str, TrackingResult]
    exact: TrackingResult | None = None
    payload: float = 0.0
    observer_time_constant: float | None = None
    feedforward_ratio: np.ndarray | None = None

    @property
    def primary(self) -> TrackingResult:
        """The result of the first controller run (computed torque by default)."""
        return next(iter(self.results.values()))

    @property
    def passed(self) -> bool:
        """Whether the first controller's run met the tolerances."""
        return self.primary.passed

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
        if r0.passed:
            lines.append("verdict: PASS" + ("" if any(
                v is not None for v in asdict(self.tolerances).values()) else
                " (no tolerances given)"))
        else:
            lines.append("verdict: FAIL: " + "; ".join(r0.failures))
        return lines

    def as_dict(self) -> dict:
        """Figures (no arrays) for JSON."""
        return {"chain": self.chain, "dt": self.dt, "hold": self.hold, "payload": self.payload,
                "observer_time_constant": self.observer_time_constant,
                "mismatch": asdict(self.mismatch), "mismatch_text": self.mismatch.describe(),
                "tolerances": asdict(self.tolerances),
                "gains": {"kp": self.gains.kp, "kv": self.gains.kv, "ki": self.gains.ki},
                "passed": self.passed,
                "results": {k: r.figures() for k, r in self.results.items()},
                "exact": self.exact.figures() if self.exact is not None else None,
                "feedforward_ratio": self.feedforward_ratio,
                "degradation": self.degradation()}


def _fmt_arr(a: np.ndarray) -> str:
    return f"{a[0]:g}" if np.all(a == a[0]) else "[" + ", ".join(f"{v:g}" for v in a) + "]"


# --------------------------------------------------------------------------- plant

_AXES = {"JointModelRX": "1 0 0", "JointModelRY": "0 1 0", "JointModelRZ": "0 0 1"}


def _f(x: float) -> str:
    return format(float(x) + 0.0, ".17g")


def compact_urdf(jm: JointModel, robot: Robot, limits: bool = True) -> str:
    """A URDF with one link per joint of ``jm.model`` (Pinocchio has merged the fixed links
    and any locked joints into their parents), 17 significant digits, no joint damping or
    friction (the simulation applies friction as torque). Joint limits from ``robot``;
    ``limits=False`` writes ``continuous`` joints (velocity and effort only), which PyBullet
    steps without joint-limit constraints (see :func:`simulate`)."""
    model = jm.model
    rows = {r.name: r for r in robot.joint_rows}
    out = ['<?xml version="1.0"?>', f'<robot name="{robot.name}_compact">',
           '  <link name="base_link"><inertial><origin xyz="0 0 0" rpy="0 0 0"/>'
           '<mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>'
           '</inertial></link>']
    for i in range(1, model.njoints):
        name = model.names[i]
        kind = model.joints[i].shortname()
        if kind not in _AXES:
            raise InputError(f"joint '{name}' is a {kind}; the simulation supports revolute "
                             "joints about a frame axis")
        inert = model.inertias[i]
        c = inert.lever
        I = inert.inertia
        parent = "base_link" if model.parents[i] == 0 else f"{model.names[model.parents[i]]}_body"
        M = model.jointPlacements[i]
        r, p, y = matrix_to_rpy(M.rotation)
        x = M.translation
        lim = rows[name].limits
        out.append(f'  <link name="{name}_body"><inertial><origin xyz="{_f(c[0])} {_f(c[1])} '
                   f'{_f(c[2])}" rpy="0 0 0"/><mass value="{_f(inert.mass)}"/>'
                   f'<inertia ixx="{_f(I[0, 0])}" ixy="{_f(I[0, 1])}" ixz="{_f(I[0, 2])}" '
                   f'iyy="{_f(I[1, 1])}" iyz="{_f(I[1, 2])}" izz="{_f(I[2, 2])}"/>'
                   '</inertial></link>')
        bounds = f'lower="{_f(lim.lower)}" upper="{_f(lim.upper)}" ' if limits else ""
        out.append(f'  <joint name="{name}" type="{"revolute" if limits else "continuous"}">'
                   f'<parent link="{parent}"/>'
                   f'<child link="{name}_body"/><origin xyz="{_f(x[0])} {_f(x[1])} {_f(x[2])}"'
                   f' rpy="{_f(r)} {_f(p)} {_f(y)}"/><axis xyz="{_AXES[kind]}"/>'
                   f'<limit {bounds}velocity="{_f(lim.velocity)}" effort="{_f(lim.effort)}"/>'
                   '<dynamics damping="0" friction="0"/></joint>')
    out.append("</robot>\n")
    return "\n".join(out)


def import_pybullet():
    """``import pybullet``, without the build banner it writes to stderr (fd 2) on import."""
    import sys

    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            import pybullet
    finally:
        os.dup2(saved, 2)
        os.close(saved)
    return pybullet


class PyBulletWorld:
    """A PyBullet DIRECT client holding one fixed-base body, set up as the module describes.

    ``joint_index`` are PyBullet joint indices of ``joint_names`` (the order of every state
    and torque vector here); PyBullet's indices count fixed joints too.
    """

    def __init__(self, urdf: str, joint_names: tuple[str, ...], dt: float = 1e-3) -> None:
        p = import_pybullet()

        self.p = p
        self.dt = dt
        self.urdf = urdf
        self.cid = p.connect(p.DIRECT)
        try:
            with tempfile.TemporaryDirectory(prefix="armplan-urdf-") as tmp:
                path = Path(tmp) / "robot.urdf"
                path.write_text(urdf, encoding="utf-8")
                self.body = p.loadURDF(str(path), useFixedBase=True,
                                       flags=p.URDF_USE_INERTIA_FROM_FILE,
                                       physicsClientId=self.cid)
            p.setGravity(0.0, 0.0, -GRAVITY, physicsClientId=self.cid)
            p.setTimeStep(dt, physicsClientId=self.cid)
            nj = p.getNumJoints(self.body, physicsClientId=self.cid)
            by_name = {}
            self.movable: list[int] = []
            for j in range(nj):
                info = p.getJointInfo(self.body, j, physicsClientId=self.cid)
                by_name[info[1].decode()] = j
                if info[2] != p.JOINT_FIXED:
                    self.movable.append(j)
            missing = [n for n in joint_names if n not in by_name]
            if missing:
                raise InputError(f"joint(s) {', '.join(missing)} not in the URDF")
            self.joint_names = tuple(joint_names)
            self.joint_index = [by_name[n] for n in joint_names]
            for j in range(-1, nj):
                p.changeDynamics(self.body, j, linearDamping=0.0, angularDamping=0.0,
                                 jointDamping=0.0, physicsClientId=self.cid)
            p.setJointMotorControlArray(self.body, self.movable, p.VELOCITY_CONTROL,
                                        forces=[0.0] * len(self.movable),
                                        physicsClientId=self.cid)
        except BaseException:
            p.disconnect(physicsClientId=self.cid)
            raise

    def reset(self, q: np.ndarray, qd: np.ndarray) -> None:
        """Set the joints (``joint_names`` order) to q (rad) and qd (rad/s)."""
        for j, a, v in zip(self.joint_index, q, qd):
            self.p.resetJointState(self.body, j, float(a), float(v), physicsClientId=self.cid)

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """q (rad), qd (rad/s) in ``joint_names`` order."""
        st = self.p.getJointStates(self.body, self.joint_index, physicsClientId=self.cid)
        return np.array([s[0] for s in st]), np.array([s[1] for s in st])

    def close(self) -> None:
        if self.cid is not None and self.p.isConnected(self.cid):
            self.p.disconnect(physicsClientId=self.cid)
        self.cid = None


@contextmanager
def pybullet_world(urdf: str, joint_names, dt: float = 1e-3) -> Iterator[PyBulletWorld]:
    """A :class:`PyBulletWorld`, disconnected on exit."""
    w = PyBulletWorld(urdf, tuple(joint_names), dt)
    try:
        yield w
    finally:
        w.close()


# --------------------------------------------------------------------------- desired

def resample(traj: Trajectory, dt: float, settle: float = 0.0
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Desired t (N,), q, qd, qdd (N, n) at step ``dt`` (s) from t = 0 to the end (+ settle).

    q and qd are cubic Hermite interpolations (q with qd, qd with qdd); qdd is linear. Samples
    already on the grid are used unchanged. The settle part holds the last q at rest.
    """
    t = np.asarray(traj.t, dtype=float) - float(traj.t[0])
    T = float(t[-1])
    N = int(math.floor(T / dt + 1e-9)) + 1
    ts = np.arange(N) * dt
    if t.shape[0] == N and np.allclose(t, ts, rtol=0, atol=1e-9 * max(1.0, T)):
        q, qd, qdd = (np.array(a, dtype=float) for a in (traj.q, traj.qd, traj.qdd))
    else:
        i = np.clip(np.searchsorted(t, ts, side="right") - 1, 0, t.shape[0] - 2)
        h = (t[i + 1] - t[i])[:, None]
        s = ((ts - t[i])[:, None] / h).clip(0.0, 1.0)

        def hermite(y, dy):
            h00 = 2 * s**3 - 3 * s**2 + 1
            h10 = s**3 - 2 * s**2 + s
            h01 = -2 * s**3 + 3 * s**2
            h11 = s**3 - s**2
            return h00 * y[i] + h10 * h * dy[i] + h01 * y[i + 1] + h11 * h * dy[i + 1]

        q = hermite(traj.q, traj.qd)
        qd = hermite(traj.qd, traj.qdd)
        qdd = traj.qdd[i] * (1 - s) + traj.qdd[i + 1] * s
    ns = int(round(settle / dt))
    if ns > 0:
        ts = np.concatenate([ts, ts[-1] + dt * np.arange(1, ns + 1)])
        q = np.vstack([q, np.repeat(q[-1:], ns, axis=0)])
        qd = np.vstack([qd, np.zeros((ns, q.shape[1]))])
        qdd = np.vstack([qdd, np.zeros((ns, q.shape[1]))])
    return ts, q, qd, qdd


def check_trajectory(traj: Trajectory, chain: Chain) -> None:
    """InputError unless ``traj`` is a trajectory of ``chain`` with increasing time."""
    if tuple(traj.joint_names) != tuple(chain.joint_names):
        raise InputError(f"trajectory joints {', '.join(traj.joint_names)} are not the joints "
                         f"of chain '{chain.name}' ({', '.join(chain.joint_names)})")
    t = np.asarray(traj.t)
    if t.ndim != 1 or t.shape[0] < 2:
        raise InputError("a trajectory needs at least two samples")
    for a, what in ((traj.q, "q"), (traj.qd, "qd"), (traj.qdd, "qdd")):
        if np.shape(a) != (t.shape[0], chain.n):
            raise InputError(f"trajectory {what} has shape {np.shape(a)}, expected "
                             f"({t.shape[0]}, {chain.n})")
        if not np.all(np.isfinite(a)):
            raise InputError(f"trajectory {what} has non-finite values")
    dtt = np.diff(t)
    if not np.all(np.isfinite(t)) or np.any(dtt <= 0):
        k = int(np.argmax(~(dtt > 0))) if np.any(dtt <= 0) else 0
        raise InputError(f"time must increase strictly: t[{k + 1}] = {t[k + 1]!r} after "
                         f"t[{k}] = {t[k]!r}", path="t")


# --------------------------------------------------------------------------- running

@dataclass(frozen=True, eq=False)
class _BothHands:
    """The 12-joint "both hands" case: every robot joint, both hands (right, left)."""

    robot: Robot
    name: str = "both"

    @property
    def joint_names(self) -> list[str]:
        return self.robot.joint_names

    @property
    def n(self) -> int:
        return self.robot.nq

    @property
    def hands(self) -> list[Chain]:
        return [self.robot.chain(s) for s in ("right", "left") if s in self.robot.chain_names]

    @property
    def tool_names(self) -> list[str]:
        return [c.tool_name for c in self.hands]

    def parse_q(self, values, what: str = "q") -> np.ndarray:
        q = np.asarray(values, dtype=float).ravel()
        if q.shape != (self.n,) or not np.all(np.isfinite(q)):
            raise InputError(f"expected {self.n} finite values", path=what)
        return q


def _tool_names(chain) -> list[str]:
    return chain.tool_names if isinstance(chain, _BothHands) else [chain.tool_name]


def _covering_chain(robot: Robot, chain: Chain) -> Chain:
    """The robot chain ending at the same tool with the most joints (for hand positions)."""
    best = chain
    for name in robot.chain_names:
        c = robot.chain(name)
        if c.tool_name == chain.tool_name and set(chain.joint_names) <= set(c.joint_names) \
                and c.n > best.n:
            best = c
    return best


def _sensor_noise(mm: Mismatch, N: int, n: int) -> np.ndarray | None:
    """The seeded measurement noise (N, 2n) added to [q, qd] (rad, rad/s), or None."""
    if not (mm.noise_q or mm.noise_qd):
        return None
    rng = np.random.default_rng(mm.seed)
    return np.hstack([rng.normal(0.0, mm.noise_q, (N, n)), rng.normal(0.0, mm.noise_qd, (N, n))])


FAST_LOOP = True
"""Step the paper's law in C (:func:`_track_fast`) where it applies and armplan.sim._fastsim was
built; False: always the Python loops (the tests compare the two)."""


def _fastsim():
    """The C stepping loop (armplan.sim._fastsim), or None where it was not built."""
    try:
        from armplan.sim import _fastsim
    except ImportError:
        return None
    return _fastsim


def _track_fast(world: PyBulletWorld, ctrl: Controller, plant: JointModel, q_d: np.ndarray,
                qd_d: np.ndarray, qdd_d: np.ndarray, x0: np.ndarray, mm: Mismatch, dt: float,
                model_urdf: str | None) -> tuple[np.ndarray, np.ndarray, float, bool] | None:
    """:func:`_track` for computed torque (the paper's law, eq 24-26, with armplan's integral
    action and disturbance observer when set; measurements delayed and noisy as ``mm`` says),
    stepped in C by armplan.sim._fastsim: the same law as :meth:`ComputedTorque.command`, the
    plant and world settings of :func:`_track`, with the controller's M tau' + V + G from
    PyBullet's inverse dynamics on ``model_urdf`` (the controller's model as a compact URDF,
    in a second PyBullet world that is never stepped) instead of Pinocchio's RNEA. The two loops agree to
    ~1e-15 rad in the state and ~1e-13 N m in the torque (tested). Returns None where it
    does not apply (another controller, a world with joint-limit constraints
    (``model_urdf`` None), another joint layout, or the module not built). Unmodelled friction
    stays in Python: the C loop would step it the same way, but near zero velocity the stiff
    Coulomb term makes the closed loop amplify rounding (1e-12 rad at step 78 became 2 mrad),
    so the two loops could not be checked against each other there."""
    fs = _fastsim() if FAST_LOOP else None
    if (fs is None or model_urdf is None or type(ctrl) is not ComputedTorque
            or not plant.same_friction(ctrl.model)):
        return None
    p, n, N = world.p, plant.n, q_d.shape[0]
    info = [p.getJointInfo(world.body, j, physicsClientId=world.cid) for j in world.joint_index]
    if (list(world.joint_index) != list(range(n)) or world.movable != list(range(n))
            or [i[3] for i in info] != list(range(7, 7 + n))
            or [i[4] for i in info] != list(range(6, 6 + n))):
        return None
    ctrl.reset(q_d, qd_d, qdd_d, dt)
    m, tf = ctrl.model, ctrl.observer_time_constant
    noise = _sensor_noise(mm, N, n)
    X = np.zeros((N, 2 * n))
    TAU = np.zeros((N, n))
    vec = lambda a: np.ascontiguousarray(np.broadcast_to(a, (n,)), dtype=float)  # noqa: E731
    with tempfile.TemporaryDirectory(prefix="armplan-urdf-") as tmp:
        plant_path, model_path = Path(tmp) / "plant.urdf", Path(tmp) / "model.urdf"
        plant_path.write_text(world.urdf, encoding="utf-8")
        model_path.write_text(model_urdf, encoding="utf-8")
        steps, wall, diverged = fs.track(
            p.__file__, str(plant_path), str(model_path), int(p.URDF_USE_INERTIA_FROM_FILE),
            GRAVITY, float(dt), n, N, np.arange(n, dtype=np.intc),
            np.arange(6, 6 + n, dtype=np.intc), np.ascontiguousarray(x0, dtype=float),
            np.ascontiguousarray(ctrl._c, dtype=float), vec(ctrl.gains.kp), vec(ctrl.gains.kv),
            vec(ctrl._lo), vec(ctrl._hi), vec(m.viscous), vec(m.coulomb), vec(m.smoothing),
            vec(plant.viscous), vec(plant.coulomb), vec(plant.smoothing),
            int(bool(np.any(ctrl.gains.ki))), vec(ctrl.gains.ki),
            np.ascontiguousarray(ctrl._q_d, dtype=float), int(tf is not None),
            0.0 if tf is None else ctrl._alpha, int(mm.delay_steps), int(noise is not None),
            np.zeros(1) if noise is None else np.ascontiguousarray(noise), X, TAU)
    if diverged or steps < N:
        X[steps:] = np.nan
    return X, TAU, wall, bool(diverged) or steps < N or not np.all(np.isfinite(X))


def _track(world: PyBulletWorld, ctrl: Controller, plant: JointModel, q_d: np.ndarray,
           qd_d: np.ndarray, qdd_d: np.ndarray, x0: np.ndarray, mm: Mismatch, dt: float,
           lean: bool = True) -> tuple[np.ndarray, np.ndarray, float, bool]:
    """Run one controller; return the state log X (N, 2n) = [q, qd], the torque log (N, n),
    the wall time (s) of the stepping loop and whether it diverged. ``lean``: step the
    paper's law measured exactly with :func:`_track_plain` (same numbers to rounding)."""
    p = world.p
    n = plant.n
    N = q_d.shape[0]
    world.reset(x0[:n], x0[n:])
    ctrl.reset(q_d, qd_d, qdd_d, dt)
    X = np.zeros((N, 2 * n))
    TAU = np.zeros((N, n))
    d = int(mm.delay_steps)
    exact_meas = d == 0 and mm.noise_q == 0 and mm.noise_qd == 0
    share_f = exact_meas and plant.same_friction(ctrl.model)
    noise = _sensor_noise(mm, N, n)
    if lean and share_f and isinstance(ctrl, ComputedTorque) and not np.any(ctrl.gains.ki):
        return _track_plain(world, ctrl, plant, N)
    if lean and exact_meas and type(ctrl) is PDGravity:
        return _track_pd(world, ctrl, plant, X, TAU)
    fv, fc, inv_eps = plant.viscous, plant.coulomb, 1.0 / plant.smoothing
    get, setc, step = p.getJointStates, p.setJointMotorControlArray, p.stepSimulation
    torque_mode = p.TORQUE_CONTROL
    body, idx, cid = world.body, world.joint_index, world.cid
    zeros = [0.0] * n  # positional PyBullet calls, as in _track_plain
    pack = struct.Struct(f"{2 * n}d").pack_into  # the state straight into its row of X
    command = ctrl.command
    tanh = np.tanh
    diverged = False
    t0 = time.perf_counter()
    for k, x in enumerate(X):
        z = zip(*get(body, idx, cid))
        pack(x, 0, *next(z), *next(z))  # x = X[k] = [q, qd]
        qd = x[n:]
        f = fv * qd + fc * tanh(qd * inv_eps)
        if share_f:
            tau = command(k, x[:n], qd, x, f)
        else:
            xm = X[max(k - d, 0)]
            if noise is not None:
                xm = xm + noise[k]
            tau = command(k, xm[:n], xm[n:], xm)
        TAU[k] = tau
        setc(body, idx, torque_mode, zeros, zeros, (tau - f).tolist(), zeros, zeros, cid)
        step(cid)
        if (k & 255) == 0 and not np.all(np.abs(x) < 1e3):
            diverged = True
            X[k:] = np.nan
            break
    return _finished(X, TAU, t0, diverged)


def _finished(X: np.ndarray, TAU: np.ndarray, t0: float, diverged: bool
              ) -> tuple[np.ndarray, np.ndarray, float, bool]:
    """The logs, the loop's wall time (s) since ``t0`` and whether it diverged (any NaN)."""
    wall = time.perf_counter() - t0
    return X, TAU, wall, diverged or not np.all(np.isfinite(X))


def _track_pd(world: PyBulletWorld, ctrl: PDGravity, plant: JointModel, X: np.ndarray,
              TAU: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, bool]:
    """:func:`_track` for the PD + gravity baseline measured exactly, with
    :meth:`PDGravity.command` written out in the loop: the same operations in the same order,
    so the same numbers bit for bit (tested; the baseline's wrist can oscillate from step to
    step, which amplifies any rounding difference), without the method call and with one clip
    ufunc (the same values as minimum(maximum())). The plant's friction is applied as in
    :func:`_track`."""
    p = world.p
    n = plant.n
    m = ctrl.model
    fv, fc, inv_eps = plant.viscous, plant.coulomb, 1.0 / plant.smoothing
    get, setc, step = p.getJointStates, p.setJointMotorControlArray, p.stepSimulation
    torque_mode = p.TORQUE_CONTROL
    body, idx, cid = world.body, world.joint_index, world.cid
    zeros = [0.0] * n
    pack = struct.Struct(f"{2 * n}d").pack_into
    grav, pm, pdat, K, lo, hi = pin.computeGeneralizedGravity, m.model, m.data, ctrl._K, \
        ctrl._lo, ctrl._hi
    tanh, clip = np.tanh, _clip_ufunc()
    diverged = False
    t0 = time.perf_counter()
    for k, (x, ck) in enumerate(zip(X, ctrl._c)):
        z = zip(*get(body, idx, cid))
        pack(x, 0, *next(z), *next(z))  # x = X[k] = [q, qd]
        qd = x[n:]
        f = fv * qd + fc * tanh(qd * inv_eps)
        tau = clip(ck - K @ x + grav(pm, pdat, x[:n]), lo, hi)
        TAU[k] = tau
        setc(body, idx, torque_mode, zeros, zeros, (tau - f).tolist(), zeros, zeros, cid)
        step(cid)
        if (k & 255) == 0 and not np.all(np.abs(x) < 1e3):
            diverged = True
            X[k:] = np.nan
            break
    return _finished(X, TAU, t0, diverged)


def _clip_ufunc():
    """clip(x, lo, hi[, out]) = minimum(maximum(x, lo), hi) as one ufunc call (numpy's own)."""
    f = getattr(getattr(np, "_core", None), "umath", None)
    f = getattr(f, "clip", None)
    if isinstance(f, np.ufunc):
        return f
    return lambda x, lo, hi, out=None: np.minimum(np.maximum(x, lo), hi, out=out)


def _track_plain(world: PyBulletWorld, ctrl: ComputedTorque, plant: JointModel, N: int
                 ) -> tuple[np.ndarray, np.ndarray, float, bool]:
    """:func:`_track` for the paper's law (eq 24-26) measured exactly, plant friction = model
    friction: the same numbers with the fewest Python operations per step.

    Everything that does not depend on the state is prepared before the loop. Per step, one
    list ``y = [q, qd, tanh(qd / smoothing), c_k, 1]`` (c_k = qdd_d + Kv qd_d + Kp q_d) goes
    through one matrix product ``W y = [tau', lo - F(qd), hi - F(qd)]``; one Pinocchio call
    gives ``r = rnea(q, qd, tau') = M tau' + V + G``; the plant receives
    ``clip(r, lo - F, hi - F) = clip(r + F, lo, hi) - F`` (the commanded torque minus the
    plant's friction). The commanded torque ``clip(r + F, lo, hi)`` is logged after the loop.
    With the disturbance observer (``observer_time_constant``), ``d = u_{k-1} -
    rnea(q_{k-1}, qd_{k-1}, (qd_k - qd_{k-1}) / dt)`` (u the torque applied to the plant, which
    is the commanded torque minus the friction) is filtered into ``d_hat`` and added to r.
    Only the summation order differs from :meth:`ComputedTorque.command` (rounding, ~1e-16).
    """
    p = world.p
    n = plant.n
    m = ctrl.model
    g = ctrl.gains
    # W acts on y = [q (n), qd (n), th (n), c_k (n), 1]
    W = np.zeros((3 * n, 4 * n + 1))
    eye = np.eye(n)
    W[:n, :n] = -np.diag(g.kp)
    W[:n, n:2 * n] = -np.diag(g.kv)
    W[:n, 3 * n:4 * n] = eye
    for blk, bound in ((1, ctrl._lo), (2, ctrl._hi)):
        rows = slice(blk * n, (blk + 1) * n)
        W[rows, n:2 * n] = -np.diag(m.viscous)
        W[rows, 2 * n:3 * n] = -np.diag(m.coulomb)
        W[rows, 4 * n] = bound
    inv_eps = (1.0 / m.smoothing).tolist()
    C = [tuple(row) + (1.0,) for row in ctrl._c.tolist()]
    n2 = 2 * n
    get, setc, step = p.getJointStates, p.setJointMotorControlArray, p.stepSimulation
    torque_mode = p.TORQUE_CONTROL
    body, idx, cid = world.body, world.joint_index, world.cid
    rnea, pm, pdat = pin.rnea, m.model, m.data
    tanh, mul, dot = math.tanh, operator.mul, W.dot
    clip = _clip_ufunc()
    # PyBullet's calls with positional arguments only (keyword parsing costs ~1 us a step);
    # target positions, velocities and gains are ignored in TORQUE_CONTROL (tested)
    zeros = [0.0] * n
    Y: list[tuple[float, ...]] = []
    R: list[np.ndarray] = []
    diverged = False
    # preallocated u = [y, c_k, 1], b = W u, the applied torque, and fixed views of them:
    # per step one struct pack fills u, W.dot writes b, the clip writes the torque
    u, b, app = np.empty(4 * n + 1), np.empty(3 * n), np.empty(n)
    uq, uv, btau, blo, bhi = u[:n], u[n:n2], b[:n], b[n:n2], b[n2:]
    pack = struct.Struct(f"{4 * n + 1}d").pack_into
    app_list = app.tolist
    if ctrl.observer_time_constant is not None:
        dt = ctrl.dt
        alpha = dt / (float(ctrl.observer_time_constant) + dt)
        dhat = np.zeros(n)
        # u alternates between two buffers: the previous step's q, qd stay in the other one;
        # app holds the previous step's applied torque until the clip overwrites it
        u2 = np.empty(4 * n + 1)
        cur, prev = (u, uq, uv), (u2, u2[:n], u2[n:n2])
        t0 = time.perf_counter()
        for k, ck in enumerate(C):
            z = zip(*get(body, idx, cid))
            v = next(z)
            w = next(z)
            y = v + w + tuple(map(tanh, map(mul, w, inv_eps)))
            Y.append(y)
            cur, prev = prev, cur
            uk, q, qd = cur
            pack(uk, 0, *y, *ck)
            dot(uk, b)
            r = rnea(pm, pdat, q, qd, btau)
            if k:
                _, q0, qd0 = prev
                dhat += alpha * (app - rnea(pm, pdat, q0, qd0, (qd - qd0) / dt) - dhat)
            r += dhat
            R.append(r)
            clip(r, blo, bhi, app)
            setc(body, idx, torque_mode, zeros, zeros, app_list(), zeros, zeros, cid)
            step(cid)
            if (k & 255) == 0 and not all(abs(a) < 1e3 for a in y[:n2]):
                diverged = True
                break
        return _plain_logs(Y, R, N, n, m, ctrl, diverged, time.perf_counter() - t0)
    t0 = time.perf_counter()
    for k, ck in enumerate(C):
        z = zip(*get(body, idx, cid))
        v = next(z)  # q; then qd, tanh(qd / smoothing)
        w = next(z)
        y = v + w + tuple(map(tanh, map(mul, w, inv_eps)))
        Y.append(y)
        pack(u, 0, *y, *ck)
        dot(u, b)
        r = rnea(pm, pdat, uq, uv, btau)
        R.append(r)
        clip(r, blo, bhi, app)
        setc(body, idx, torque_mode, zeros, zeros, app_list(), zeros, zeros, cid)
        step(cid)
        if (k & 255) == 0 and not all(abs(a) < 1e3 for a in y[:n2]):
            diverged = True
            break
    return _plain_logs(Y, R, N, n, m, ctrl, diverged, time.perf_counter() - t0)


def _plain_logs(Y, R, N: int, n: int, m: JointModel, ctrl: ComputedTorque, diverged: bool,
                wall: float) -> tuple[np.ndarray, np.ndarray, float, bool]:
    """State and commanded-torque logs of :func:`_track_plain` from its per-step rows."""
    n2, n3 = 2 * n, 3 * n
    X = np.full((N, 2 * n), np.nan)
    TAU = np.zeros((N, n))
    if Y:
        Ya = np.array(Y)
        K = len(Y) if not diverged else len(Y) - 1
        X[:K] = Ya[:K, :n2]
        F = m.viscous * Ya[:, n:n2] + m.coulomb * Ya[:, n2:n3]
        TAU[:len(R)] = np.minimum(np.maximum(np.array(R) + F, ctrl._lo), ctrl._hi)
    if not np.all(np.isfinite(X)):
        diverged = True
    return X, TAU, wall, diverged


def _result(name: str, ctrl: Controller, X: np.ndarray, TAU: np.ndarray, wall: float,
            diverged: bool, t: np.ndarray, q_d_full: np.ndarray, sel: np.ndarray,
            held: np.ndarray, hand: np.ndarray, hand_d: np.ndarray, tol: Tolerances,
            joint_names: tuple[str, ...]) -> TrackingResult:
    n = q_d_full.shape[1]
    q = X[:, :n]
    E = q_d_full - q
    e = E[:, sel]
    with np.errstate(invalid="ignore"):
        abs_e = np.abs(e)
        rms_j = np.sqrt(np.mean(e * e, axis=0))
        max_j = np.max(abs_e, axis=0)
        rms = float(np.sqrt(np.mean(e * e)))
        mx = float(np.max(abs_e))
        held_max = float(np.max(np.abs(E[:, held]))) if held.size else 0.0
        # per hand distance (hands side by side, 3 columns each), the worst hand
        d = (hand - hand_d).reshape(hand.shape[0], -1, 3)
        dh = np.max(np.linalg.norm(d, axis=2), axis=1) * 1e3
        hmax = float(np.max(dh))
        hrms = float(np.sqrt(np.mean(dh * dh)))
    effort = ctrl.model.effort
    peak = np.max(np.abs(TAU), axis=0)
    sat = np.abs(TAU) >= effort * (1.0 - 1e-12)
    sat_any = float(np.mean(np.any(sat, axis=1)))
    failures = []
    if diverged or not math.isfinite(mx):
        failures.append("the simulation diverged")
    if tol.rms_joint_error is not None and not rms <= tol.rms_joint_error:
        failures.append(f"rms joint error {rms:.3e} rad > {tol.rms_joint_error:.3e} rad")
    if tol.max_joint_error is not None and not mx <= tol.max_joint_error:
        failures.append(f"max joint error {mx:.3e} rad > {tol.max_joint_error:.3e} rad")
    if tol.hand_error_mm is not None and not hmax <= tol.hand_error_mm:
        failures.append(f"max hand error {hmax:.3f} mm > {tol.hand_error_mm:.3f} mm")
    if tol.saturation_fraction is not None and not sat_any <= tol.saturation_fraction:
        failures.append(f"torque saturated {100 * sat_any:.2f}% of the time > "
                        f"{100 * tol.saturation_fraction:.2f}%")
    steps = q.shape[0]
    arrays = SimArrays(joint_names=joint_names, t=t, q=q[:, sel].copy(),
                       q_d=q_d_full[:, sel].copy(), tau=TAU[:, sel].copy(), hand=hand,
                       hand_d=hand_d)
    return TrackingResult(
        controller=name, joint_names=joint_names, steps=steps, rms_error=rms, max_error=mx,
        rms_error_per_joint=rms_j, max_error_per_joint=max_j,
        final_error=float(np.max(abs_e[-1])), held_max_error=held_max,
        hand_error_max_mm=hmax, hand_error_rms_mm=hrms, peak_torque=peak[sel],
        peak_torque_ratio=(peak / effort)[sel], saturated_fraction=sat_any,
        saturated_fraction_per_joint=np.mean(sat, axis=0)[sel], wall_time=wall,
        real_time_factor=steps * (t[1] - t[0]) / wall if wall > 0 else math.inf,
        diverged=diverged, passed=not failures, failures=failures, arrays=arrays)


def _models(robot: Robot, chain: Chain, mm: Mismatch, locked: dict[str, float],
            payload: float, dyn: Dynamics | None
            ) -> tuple[JointModel, JointModel, Dynamics]:
    """The controller's model (robot + known payload), the plant (model + mismatch) and the
    model's :class:`Dynamics`."""
    known_links = {r.name for s in robot.segments for r in s.rows} | \
        {s.tool_name for s in robot.segments if s.tool_name}
    bad = [k for k in mm.mass_scale if k not in known_links]
    if bad:
        raise InputError(f"unknown link(s) {', '.join(bad)} in mass_scale; links: "
                         f"{', '.join(sorted(known_links))}", path="mismatch.mass_scale")
    if dyn is None:
        dyn = Dynamics.from_robot(robot, payload={tn: payload for tn in _tool_names(chain)}
                                  if payload else None)
    model = JointModel.from_dynamics(dyn, locked)
    if mm.mass_exact:
        plant = model
    else:
        total = payload + mm.payload
        plant_dyn = Dynamics.from_robot(robot, mass_scale=dict(mm.mass_scale),
                                        payload={tn: total for tn in _tool_names(chain)}
                                        if total else None)
        plant = JointModel.from_dynamics(plant_dyn, locked)
    if mm.friction_scale != 1.0 or mm.extra_viscous or mm.extra_coulomb:
        plant = plant.with_friction(scale=mm.friction_scale, extra_viscous=mm.extra_viscous,
                                    extra_coulomb=mm.extra_coulomb)
    return model, plant, dyn


def make_controller(name: str, model: JointModel, gains: Gains, cfg: SimConfig) -> Controller:
    """The controller called ``name`` with the options of ``cfg``."""
    if name == "computed_torque":
        return ComputedTorque(model, gains, observer_time_constant=cfg.observer_time_constant)
    if name == "pd_gravity":
        return PDGravity(model, gains, joint_space=cfg.pd_gains == "joint")
    return CONTROLLERS[name](model, gains)


def simulate(traj: Trajectory, robot: Robot | None = None, *, gains: Gains | None = None,
             mismatch: Mismatch | None = None, tolerances: Tolerances | None = None,
             config: SimConfig | None = None, payload: float = 0.0,
             dynamics: Dynamics | None = None) -> SimulationReport:
    """Track ``traj`` in PyBullet with each controller of ``config.controllers``.

    The controller's model is the robot with ``payload`` kg in the chain's hand (known to it;
    ``dynamics`` may pass that model already built, to reuse it); the plant is that model
    plus ``mismatch`` (which adds its own payload and mass scales on top). ``gains`` default
    to omega = 20 rad/s, zeta = 1 (Kp = 400, Kv = 40) on every controlled joint; per-joint
    gains are in the order of the controller model's joints (all robot joints in Pinocchio
    order, or the chain's when the other joints are locked; gains for all robot joints are
    then taken for the chain's joints); scalars are simplest.

    Velocity reference: PyBullet integrates semi-implicitly (v += a dt, then q += v dt), so its
    velocity at step k is the mean over the last step, i.e. the velocity at t_k - dt/2.
    ``velocity_reference="half_step"`` (default) compares it with qd_d(t_k - dt/2) =
    qd_d - qdd_d dt/2; "sample" uses qd_d(t_k) and leaves an error of about
    Kv dt qdd_d / (2 Kp) that is an artefact of the integrator (2.6e-4 rad rms on a fast
    move, against 7e-7 rad).

    One PyBullet world is built per plant and reused for every controller run.
    """
    robot = robot or default_robot()
    mm = mismatch or Mismatch()
    tol = tolerances or Tolerances()
    cfg = config or SimConfig()
    if not (math.isfinite(payload) and payload >= 0):
        raise InputError(f"payload must be >= 0 kg, got {payload!r}", path="payload")
    chain = _BothHands(robot) if traj.chain == "both" else robot.chain(traj.chain)
    check_trajectory(traj, chain)
    unknown = [j for j in cfg.hold_q if j not in robot.joint_names]
    if unknown:
        raise InputError(f"unknown joint(s) in hold_q: {', '.join(unknown)}")
    hold_q = {j: float(cfg.hold_q.get(j, 0.0)) for j in robot.joint_names
              if j not in chain.joint_names}
    hold = cfg.hold
    locked = hold_q if hold == "locked" else {}
    model, plant, dyn = _models(robot, chain, mm, locked, payload, dynamics)
    n = model.n
    full = tuple(dyn.model.names[1:])  # Pinocchio's order of all robot joints
    if gains is None:
        gains = Gains.from_frequency(n)
    elif locked and gains.kp.shape == (len(full),):
        # gains for every robot joint (as for hold="controlled"): those of the model's joints
        pick = [full.index(j) for j in model.joint_names]
        gains = Gains(gains.kp[pick], gains.kv[pick], gains.ki[pick])
    if gains.kp.shape != (n,):
        raise InputError(f"gains for {gains.kp.shape[0]} joints; the controller has {n} "
                         f"({', '.join(model.joint_names)})", path="gains")
    t, q_t, qd_t, qdd_t = resample(traj, cfg.dt, cfg.settle)
    N = t.shape[0]
    sel = model.index(chain.joint_names)
    held = np.array([i for i in range(n) if i not in set(sel.tolist())], dtype=int)
    q_d = np.zeros((N, n))
    qd_d = np.zeros((N, n))
    qdd_d = np.zeros((N, n))
    for i, jn in enumerate(model.joint_names):
        q_d[:, i] = hold_q.get(jn, 0.0)
    q_d[:, sel] = q_t
    qd_d[:, sel] = qd_t
    qdd_d[:, sel] = qdd_t
    x0 = np.concatenate([q_d[0], qd_d[0]])
    qd_ref = qd_d - 0.5 * cfg.dt * qdd_d if cfg.velocity_reference == "half_step" else qd_d
    if cfg.initial_offset is not None:
        x0[sel] += chain.parse_q(cfg.initial_offset, "initial_offset")
    # hand positions (robot base frame) through the chain that covers the hand
    from armplan.model.kinematics import fk_rp

    covers = chain.hands if isinstance(chain, _BothHands) else [_covering_chain(robot, chain)]
    pos = {jn: i for i, jn in enumerate(model.joint_names)}

    def hand_of(Q: np.ndarray) -> np.ndarray:
        """Hand positions (N, 3 H) m, H hands side by side (right then left for "both")."""
        outs = []
        for cover in covers:
            cols = [Q[:, pos[j]] if j in pos else np.full(Q.shape[0], locked[j])
                    for j in cover.joint_names]
            Qc = np.column_stack(cols)
            good = np.all(np.isfinite(Qc), axis=1)
            out = np.full((Q.shape[0], 3), np.nan)
            if np.any(good):
                out[good] = fk_rp(cover, Qc[good])[1]
            outs.append(out)
        return np.hstack(outs)

    hand_d = hand_of(q_d)
    ff = np.array([model.rnea(a, b, c) for a, b, c in zip(q_d, qd_d, qdd_d)]) \
        + model.friction(qd_d)
    ff_ratio = np.max(np.abs(ff[:, sel]), axis=0) / model.effort[sel]

    lower, upper = plant.lower, plant.upper

    model_urdf = compact_urdf(model, robot, limits=False)  # the C loop's controller model

    def run_all(plant_: JointModel, mm_: Mismatch, names) -> dict[str, TrackingResult]:
        out = {}
        with pybullet_world(compact_urdf(plant_, robot, limits=False), model.joint_names,
                            cfg.dt) as world:
            for name in names:
                ctrl = make_controller(name, model, gains, cfg)
                run = _track_fast(world, ctrl, plant_, q_d, qd_ref, qdd_d, x0, mm_, cfg.dt,
                                  model_urdf)
                stepper = "python" if run is None else "c"
                X, TAU, wall, div = run or _track(world, ctrl, plant_, q_d, qd_ref, qdd_d, x0,
                                                  mm_, cfg.dt)
                Q = X[:, :n]
                if div or not np.all((Q > lower) & (Q < upper)):
                    # a joint reached a limit: run it again with PyBullet's limit constraints
                    log.info("%s: a joint reached its limit; running with joint limits", name)
                    with pybullet_world(compact_urdf(plant_, robot), model.joint_names,
                                        cfg.dt) as limited:
                        ctrl = make_controller(name, model, gains, cfg)
                        X, TAU, wall, div = _track(limited, ctrl, plant_, q_d, qd_ref, qdd_d,
                                                   x0, mm_, cfg.dt)
                        stepper = "python"
                r = _result(name, ctrl, X, TAU, wall, div, t, q_d, sel, held,
                            hand_of(X[:, :n]), hand_d, tol, tuple(chain.joint_names))
                r.stepper = stepper
                out[name] = r
                log.info("%s: rms %.3e rad, hand %.3f mm, %.1fx real time", name,
                         r.rms_error, r.hand_error_max_mm, r.real_time_factor)
        return out

    results = run_all(plant, mm, cfg.controllers)
    exact = None
    if cfg.compare_exact and not mm.exact:
        exact = run_all(model, Mismatch(seed=mm.seed), ("computed_torque",))["computed_torque"]
    return SimulationReport(chain=chain.name, dt=cfg.dt, hold=hold, mismatch=mm,
                            tolerances=tol, gains=gains, results=results, exact=exact,
                            payload=payload, observer_time_constant=cfg.observer_time_constant,
                            feedforward_ratio=ff_ratio)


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
    import io

    from armplan.io.export import write_text_atomic

    header, data = sim_table(res)
    buf = io.StringIO()
    buf.write(",".join(header) + "\n")
    np.savetxt(buf, data, delimiter=",", fmt="%.12g")
    write_text_atomic(path, buf.getvalue())


# --------------------------------------------------------------------------- test motions

def quintic_trajectory(dyn: Dynamics, chain: Chain, q0, q1, duration: float,
                       dt: float = 1e-3) -> Trajectory:
    """A minimum-jerk (quintic, rest to rest) joint move q0 -> q1 (rad) in ``duration`` s,
    sampled every ``dt`` s, with tau from ``dyn``'s inverse dynamics (friction included).

    A stand-in for the timing stage's output when testing and benchmarking the simulation.
    """
    q0 = chain.parse_q(q0, "q0")
    q1 = chain.parse_q(q1, "q1")
    if not (math.isfinite(duration) and duration > 0):
        raise InputError(f"duration must be > 0 s, got {duration!r}")
    N = int(round(duration / dt)) + 1
    t = np.arange(N) * dt
    T = t[-1]
    s = (t / T)[:, None]
    dq = (q1 - q0)[None, :]
    q = q0 + dq * (10 * s**3 - 15 * s**4 + 6 * s**5)
    qd = dq * (30 * s**2 - 60 * s**3 + 30 * s**4) / T
    qdd = dq * (60 * s - 180 * s**2 + 120 * s**3) / T**2
    tau = np.array([dyn.inverse_dynamics(chain, a, b, c) for a, b, c in zip(q, qd, qdd)])
    return Trajectory(chain=chain.name, joint_names=tuple(chain.joint_names), t=t, q=q, qd=qd,
                      qdd=qdd, tau=tau, method="quintic",
                      info={"duration": float(T), "q0": q0, "q1": q1})


def _quintic_peak_ratio(dyn: Dynamics, chain: Chain, q0, q1, T: float, m: int = 201
                        ) -> float:
    s = np.linspace(0.0, 1.0, m)[:, None]
    dq = (q1 - q0)[None, :]
    q = q0 + dq * (10 * s**3 - 15 * s**4 + 6 * s**5)
    qd = dq * (30 * s**2 - 60 * s**3 + 30 * s**4) / T
    qdd = dq * (60 * s - 180 * s**2 + 120 * s**3) / T**2
    tau = np.array([dyn.inverse_dynamics(chain, a, b, c) for a, b, c in zip(q, qd, qdd)])
    return float(np.max(np.abs(tau) / chain.effort))


def fastest_quintic(dyn: Dynamics, chain: Chain, q0, q1, *, torque_ratio: float = 1.0,
                    limit_scale: float = 1.0, dt: float = 1e-3) -> Trajectory:
    """The fastest quintic move q0 -> q1 (rad) within the chain's velocity and acceleration
    limits (times ``limit_scale``) and with peak |tau| / effort at most ``torque_ratio``,
    sampled every ``dt`` s. ``info["binding"]`` names the limit that sets the duration
    ("torque", "velocity" or "acceleration"); ``info["torque_ratio"]`` is the peak ratio.

    The torque bound is found by bisection on the duration (to 1e-4 relative);
    InfeasibleError if even a slow move needs more torque (gravity alone).
    """
    q0 = chain.parse_q(q0, "q0")
    q1 = chain.parse_q(q1, "q1")
    dq = np.abs(q1 - q0)
    if not np.any(dq > 0):
        raise InputError("q0 and q1 are the same configuration")
    # quintic peaks: |qd| = 15/8 |dq| / T, |qdd| = 10 / sqrt(3) |dq| / T^2
    t_vel = float(np.max(15.0 / 8.0 * dq / (limit_scale * chain.velocity)))
    t_acc = float(np.max(np.sqrt(10.0 / math.sqrt(3.0) * dq / (limit_scale * chain.acceleration))))
    lo, hi = 0.01, 0.5
    while _quintic_peak_ratio(dyn, chain, q0, q1, hi) > torque_ratio:
        hi *= 2.0
        if hi > 200.0:
            raise InfeasibleError(f"no quintic move within {torque_ratio:g} of the torque limits "
                                  "(gravity alone exceeds them)")
    while hi - lo > 1e-4 * hi:
        mid = 0.5 * (lo + hi)
        if _quintic_peak_ratio(dyn, chain, q0, q1, mid) > torque_ratio:
            lo = mid
        else:
            hi = mid
    bounds = {"torque": hi, "velocity": t_vel, "acceleration": t_acc}
    binding = max(bounds, key=bounds.get)
    T = math.ceil(bounds[binding] / dt - 1e-9) * dt
    tr = quintic_trajectory(dyn, chain, q0, q1, T, dt)
    tr.info.update(binding=binding, bounds=bounds,
                   torque_ratio=float(np.max(np.abs(tr.tau) / chain.effort)))
    return tr
