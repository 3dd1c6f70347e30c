"""How the simulated plant differs from the controller's model (:class:`Mismatch`): the one type
the problem file's ``simulation.mismatch`` becomes and the simulation takes. Light on purpose
(no PyBullet, no Pinocchio), so reading a problem file does not load the simulator.
Units: kg, rad, rad/s, N m, N m s/rad, simulation steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from armplan.errors import InputError
from armplan.sim.bounds import DELAY_MAX_STEPS, FRICTION_SCALE_MAX, PAYLOAD_MAX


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
        if self.payload > PAYLOAD_MAX:
            raise InputError(f"expected at most {PAYLOAD_MAX:g} kg, got {self.payload!r}",
                             path="mismatch.payload")
        if self.friction_scale > FRICTION_SCALE_MAX:
            raise InputError(f"expected at most {FRICTION_SCALE_MAX:g}, got "
                             f"{self.friction_scale!r}", path="mismatch.friction_scale")
        for link, s in self.mass_scale.items():
            if not (math.isfinite(s) and s > 0):
                raise InputError(f"mass scale of '{link}' must be > 0, got {s!r}",
                                 path=f"mismatch.mass_scale.{link}")
        if int(self.delay_steps) != self.delay_steps or \
                not 0 <= self.delay_steps <= DELAY_MAX_STEPS:
            raise InputError(f"expected a whole number of steps from 0 to {DELAY_MAX_STEPS}, "
                             f"got {self.delay_steps!r}", path="mismatch.delay_steps")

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
