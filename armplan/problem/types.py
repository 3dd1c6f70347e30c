"""The typed, SI-unit problem the library stages receive: :class:`Problem` and its parts (frozen
dataclasses). SI units only (m, rad, s, kg, N m), numpy arrays, rotations as 3x3 matrices, the
robot loaded, defaults resolved; nothing here sees YAML or degrees. Built from the validated
file by :mod:`armplan.problem.build`. The path stage's own value objects
(:class:`~armplan.path.options.Waypoint`, :class:`~armplan.path.options.PathOptions`) and the
simulation's :class:`~armplan.sim.mismatch.Mismatch` are used as they are, so the
pipeline hands them on without conversion.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from armplan.errors import ArgumentError
from armplan.model.moving import BOTH, MovingJoints
from armplan.model.robot import Chain, Robot
from armplan.path.options import PathOptions, Waypoint
from armplan.problem.schema import ProblemFile
from armplan.sim.mismatch import Mismatch
from armplan.timing.methods import TimingOptions


# ----------------------------------------------------------------------------- typed problem


@dataclass(frozen=True, eq=False)
class HandTargets:
    """The waypoints of one hand and the chain that moves it."""

    chain: str
    waypoints: tuple[Waypoint, ...]


@dataclass(frozen=True)
class JointLimitOverride:
    """Absolute per-joint limits (None = keep the robot's, scaled): lower/upper rad, velocity
    rad/s, acceleration rad/s^2, jerk rad/s^3, effort N m."""

    lower: float | None = None
    upper: float | None = None
    velocity: float | None = None
    acceleration: float | None = None
    jerk: float | None = None
    effort: float | None = None


@dataclass(frozen=True, eq=False)
class ChainLimits:
    """Effective limits of a chain's joints, each (n,): lower/upper rad, velocity rad/s,
    acceleration rad/s^2, jerk rad/s^3, effort N m."""

    joint_names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    effort: np.ndarray


@dataclass(frozen=True)
class LimitOptions:
    """Dimensionless scale factors in (0, 1] and absolute per-joint overrides (SI)."""

    velocity_scale: float = 1.0
    acceleration_scale: float = 1.0
    jerk_scale: float = 1.0
    torque_scale: float = 1.0
    joints: dict[str, JointLimitOverride] = field(default_factory=dict)

    def apply(self, chain: Chain) -> ChainLimits:
        """The chain's limits with the scales applied, then the overrides substituted."""
        out = {"lower": chain.lower.copy(), "upper": chain.upper.copy(),
               "velocity": chain.velocity * self.velocity_scale,
               "acceleration": chain.acceleration * self.acceleration_scale,
               "jerk": chain.jerk * self.jerk_scale, "effort": chain.effort * self.torque_scale}
        for i, name in enumerate(chain.joint_names):
            ov = self.joints.get(name)
            if ov is None:
                continue
            for key, arr in out.items():
                v = getattr(ov, key)
                if v is not None:
                    arr[i] = v
        return ChainLimits(joint_names=tuple(chain.joint_names), **out)


@dataclass(frozen=True)
class ControllerOptions:
    """kind computed_torque|pd_gravity with resolved gains: kp (1/s^2 or N m/rad), kv (1/s or
    N m s/rad), integral (1/s^3 or N m/(rad s)); natural_frequency rad/s and damping_ratio
    when the gains came from them, else None."""

    kind: Literal["computed_torque", "pd_gravity"] = "computed_torque"
    kp: float = 400.0
    kv: float = 40.0
    integral: float = 0.0
    natural_frequency: float | None = 20.0
    damping_ratio: float | None = 1.0


@dataclass(frozen=True)
class SimulationOptions:
    """enabled; dt s; duration_pad s; mismatch."""

    enabled: bool = True
    dt: float = 0.001
    duration_pad: float = 0.5
    mismatch: Mismatch = field(default_factory=Mismatch)


@dataclass(frozen=True)
class PassFail:
    """rms_joint_error rad; max_hand_error m (the file says mm); max_limit_ratio."""

    rms_joint_error: float = 0.01
    max_hand_error: float = 0.010
    max_limit_ratio: float = 1.01


@dataclass(frozen=True)
class OutputOptions:
    """sample_period s; plots; frames (count); viewer (write viewer.html)."""

    sample_period: float = 0.001
    plots: bool = True
    frames: int = 8
    viewer: bool = True


@dataclass(frozen=True)
class CollisionOptions:
    """margin m (every checked pair); obstacles (Shape, link 'world', robot base frame);
    held: the held object's Shape at each planned hand (link = the tool frame)."""

    margin: float = 0.01
    obstacles: tuple = ()
    held: tuple = ()


@dataclass(frozen=True, eq=False)
class Problem:
    """A validated problem in SI units.

    ``targets`` holds one :class:`HandTargets` per moving hand (two for ``hands: both``, right
    first). ``joint_names`` are the moving joints in robot tree order; ``start`` maps every one
    of them to its initial angle (rad). ``payload`` maps each planned hand's tool frame to the
    point mass (kg) the planner's model carries (for ``Dynamics.from_robot(payload=...)``).
    """

    name: str
    source: str
    robot_spec: str
    robot: Robot
    targets: tuple[HandTargets, ...]
    joint_names: tuple[str, ...]
    start: dict[str, float]
    payload: dict[str, float]
    limits: LimitOptions
    timing: TimingOptions
    path: PathOptions
    controller: ControllerOptions
    simulation: SimulationOptions
    tolerances: PassFail
    output: OutputOptions
    seed: int
    spec: ProblemFile | None = None
    collision: CollisionOptions = field(default_factory=CollisionOptions)

    @property
    def both_hands(self) -> bool:
        return len(self.targets) == 2

    @property
    def chain(self) -> str:
        """The moving chain's name, or ``"both"``."""
        return BOTH if self.both_hands else self.targets[0].chain

    @property
    def moving(self) -> MovingJoints:
        """The joints that move: the chain, or both hands."""
        return MovingJoints(self.robot, self.chain)

    @property
    def waypoints(self) -> tuple[Waypoint, ...]:
        """The waypoints of a single-hand problem (for ``hands: both`` use ``targets``)."""
        if self.both_hands:
            raise ArgumentError("a hands: both problem has one waypoint list per hand; use targets")
        return self.targets[0].waypoints

    def start_q(self, chain: str | Chain) -> np.ndarray:
        """Initial configuration (n,) rad of ``chain`` (a name or a Chain)."""
        c = self.robot.chain(chain) if isinstance(chain, str) else chain
        return np.array([self.start.get(n, 0.0) for n in c.joint_names], dtype=float)

    def chain_limits(self, chain: str | Chain) -> ChainLimits:
        """Effective limits of ``chain`` after the scale factors and overrides."""
        c = self.robot.chain(chain) if isinstance(chain, str) else chain
        return self.limits.apply(c)
