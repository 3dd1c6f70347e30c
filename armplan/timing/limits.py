"""Per-joint timing limits (velocity, acceleration, jerk, torque) with scale factors.

Limits are symmetric: ``|qd_j| <= velocity_j``, ``|qdd_j| <= acceleration_j``,
``|jerk_j| <= jerk_j``, ``|tau_j| <= effort_j``. Units rad/s, rad/s^2, rad/s^3, N m.
The scale factors multiply the nominal values (a method that has to slow down, e.g. ruckig
under a torque limit it cannot see, reports the scale it applied).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from armplan.errors import ArgumentError
from armplan.model.moving import MovingJoints
from armplan.model.robot import Chain, Robot

KINDS = ("velocity", "acceleration", "jerk", "effort")


@dataclass(frozen=True)
class LocalScaling:
    """A limit shrunk locally by a timing method's re-solves: the smallest factor applied at
    any grid point and how many points were shrunk."""

    min_local_factor: float
    points: int

    def as_dict(self) -> dict:
        return {"min_local_factor": self.min_local_factor, "points": self.points}


@dataclass(frozen=True)
class LimitScaling:
    """The limit scale factors a timing method applied: ``factors`` per kind (the global
    scales of :class:`TimingLimits`) and, for a method that also shrinks limits locally
    (toppra, the CasADi path timing), ``local`` per kind shrunk. :meth:`as_dict` is
    summary.json's ``timing.scaling`` ({"global", "local"}, or the factors alone)."""

    factors: dict[str, float]
    local: dict[str, LocalScaling] | None = None

    @classmethod
    def of(cls, limits: "TimingLimits", local: dict | None = None) -> "LimitScaling":
        """``limits``' scales; ``local``: kind -> (M, n) factors per grid point (1: not
        shrunk), summarized per kind (None: no local shrinking)."""
        if local is None:
            return cls(limits.scales())
        return cls(limits.scales(), {k: LocalScaling(float(v.min()), int((v < 1).any(1).sum()))
                                     for k, v in local.items()})

    def as_dict(self) -> dict:
        if self.local is None:
            return dict(self.factors)
        return {"global": dict(self.factors),
                "local": {k: v.as_dict() for k, v in self.local.items()}}
"""Names of the limit kinds, in report order."""


@dataclass(frozen=True, eq=False)
class TimingLimits:
    """Symmetric per-joint limits of a chain (or of all robot joints).

    joint_names: (n,) names; velocity, acceleration, jerk, effort: (n,) nominal limits in
    rad/s, rad/s^2, rad/s^3, N m. ``*_scale`` multiply them (all 1 by default); the
    effective limits are the properties ``v``, ``a``, ``j``, ``tau``.
    """

    joint_names: tuple[str, ...]
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    effort: np.ndarray
    velocity_scale: float = 1.0
    acceleration_scale: float = 1.0
    jerk_scale: float = 1.0
    effort_scale: float = 1.0
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.joint_names)
        for k in KINDS:
            arr = np.asarray(getattr(self, k), dtype=float).ravel()
            if arr.shape != (n,):
                raise ArgumentError(f"TimingLimits.{k} must have shape ({n},), got {arr.shape}")
            if not np.all(arr > 0) or not np.all(np.isfinite(arr)):
                raise ArgumentError(f"TimingLimits.{k} must be finite and positive")
            object.__setattr__(self, k, arr)
        for k in KINDS:
            sc = getattr(self, f"{k}_scale")
            if not (np.isfinite(sc) and sc > 0):
                raise ArgumentError(f"TimingLimits.{k}_scale must be positive, got {sc}")

    @classmethod
    def from_chain(cls, chain: Chain) -> "TimingLimits":
        """The chain's nominal limits from the robot description."""
        return cls(tuple(chain.joint_names), chain.velocity.copy(), chain.acceleration.copy(),
                   chain.jerk.copy(), chain.effort.copy())

    @classmethod
    def from_robot(cls, robot: Robot) -> "TimingLimits":
        """Limits of all robot joints, in ``robot.joint_names`` order."""
        rows = robot.joint_rows
        get = lambda k: np.array([getattr(r.limits, k) for r in rows], dtype=float)  # noqa: E731
        return cls(tuple(robot.joint_names), get("velocity"), get("acceleration"),
                   get("jerk"), get("effort"))

    @classmethod
    def of(cls, moving: MovingJoints) -> "TimingLimits":
        """The limits of the ``moving`` joints: ``from_chain`` of the one chain, or
        ``from_robot`` for both hands (every robot joint)."""
        return cls.from_robot(moving.robot) if moving.both else cls.from_chain(moving.chain)

    @property
    def n(self) -> int:
        return len(self.joint_names)

    @property
    def v(self) -> np.ndarray:
        """Effective velocity limits (n,), rad/s."""
        return self.velocity * self.velocity_scale

    @property
    def a(self) -> np.ndarray:
        """Effective acceleration limits (n,), rad/s^2."""
        return self.acceleration * self.acceleration_scale

    @property
    def j(self) -> np.ndarray:
        """Effective jerk limits (n,), rad/s^3."""
        return self.jerk * self.jerk_scale

    @property
    def tau(self) -> np.ndarray:
        """Effective torque limits (n,), N m."""
        return self.effort * self.effort_scale

    def effective(self, kind: str) -> np.ndarray:
        """Effective limit of ``kind`` (one of :data:`KINDS`), (n,)."""
        return {"velocity": self.v, "acceleration": self.a, "jerk": self.j,
                "effort": self.tau}[kind]

    def scaled(self, **scales: float) -> "TimingLimits":
        """A copy with the given scale factors *multiplied* into the current ones,
        e.g. ``scaled(velocity=0.9)``."""
        kw = {}
        for k, f in scales.items():
            if k not in KINDS:
                raise ArgumentError(f"unknown limit kind '{k}' (known: {', '.join(KINDS)})")
            kw[f"{k}_scale"] = getattr(self, f"{k}_scale") * float(f)
        return replace(self, **kw)

    def scales(self) -> dict[str, float]:
        """The scale factors as a dict (for reports)."""
        return {k: float(getattr(self, f"{k}_scale")) for k in KINDS}
