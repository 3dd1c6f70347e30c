"""The simulation's options: the pass/fail tolerances (:class:`Tolerances`) and the run's
settings (:class:`SimConfig`); the model mismatch is :class:`armplan.sim.mismatch.Mismatch`.
Units: rad, rad/s, N m, s, kg, m (hand errors in mm) as each field says.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from armplan.errors import InputError
from armplan.sim.bounds import DT_MAX, DT_MIN, SETTLE_MAX
from armplan.sim.controllers import CONTROLLERS


# --------------------------------------------------------------------------- options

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

    def __post_init__(self) -> None:
        for name in ("rms_joint_error", "max_joint_error", "hand_error_mm"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise InputError(f"expected a tolerance > 0, got {v!r}",
                                 path=f"tolerances.{name}")
        v = self.saturation_fraction
        if v is not None and not (math.isfinite(v) and 0 <= v <= 1):
            raise InputError(f"expected a fraction from 0 to 1, got {v!r}",
                             path="tolerances.saturation_fraction")

    @property
    def given(self) -> bool:
        """Whether any tolerance is set (else a run has no verdict)."""
        return any(v is not None for v in (self.rms_joint_error, self.max_joint_error,
                                           self.hand_error_mm, self.saturation_fraction))


@dataclass(frozen=True)
class SimConfig:
    """Simulation options.

    dt: s, physics and control step; hold: "controlled" or "locked" (joints not in the
    trajectory); hold_q: rad, their values (default 0); settle: s, extra time holding the last
    sample; initial_offset: rad (n,) added to the trajectory's first q for the plant's start;
    controllers: names from :data:`armplan.sim.controllers.CONTROLLERS` run side by side;
    compare_exact: also run computed torque on the exact model and report the degradation;
    observer_time_constant: s, the computed-torque controller's disturbance observer filter
    (None: off, the paper's law); velocity_reference: "half_step" compares the measured
    velocity with the desired one at t_k - dt/2, "sample" at t_k (see :func:`simulate`);
    fast_loop: step the paper's law in C (:func:`armplan.sim.loops.track_fast`) where it
    applies and armplan.sim._fastsim was built; False: always the Python loops (the same
    numbers to ~1e-15 rad, tested).
    """

    dt: float = 1e-3
    hold: Literal["controlled", "locked"] = "controlled"
    hold_q: dict[str, float] = field(default_factory=dict)
    settle: float = 0.0
    initial_offset: tuple[float, ...] | None = None
    controllers: tuple[str, ...] = ("computed_torque", "pd_gravity")
    compare_exact: bool = False
    observer_time_constant: float | None = None
    velocity_reference: Literal["half_step", "sample"] = "half_step"
    pd_gains: Literal["scaled", "joint"] = "scaled"
    fast_loop: bool = True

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
        if not (math.isfinite(self.dt) and DT_MIN <= self.dt <= DT_MAX):
            raise InputError(f"time step must be within [{DT_MIN:g}, {DT_MAX:g}] s, got "
                             f"{self.dt!r}", path="simulation.dt")
        if self.hold not in ("controlled", "locked"):
            raise InputError(f"hold must be 'controlled' or 'locked', got {self.hold!r}",
                             path="simulation.hold")
        if not (math.isfinite(self.settle) and 0 <= self.settle <= SETTLE_MAX):
            raise InputError(f"settle must be within [0, {SETTLE_MAX:g}] s, got "
                             f"{self.settle!r}", path="simulation.settle")
        if not self.controllers:
            raise InputError(f"expected at least one controller ({', '.join(CONTROLLERS)})",
                             path="simulation.controllers")
        bad = [c for c in self.controllers if c not in CONTROLLERS]
        if bad:
            raise InputError(f"unknown controller(s) {bad}; known: {', '.join(CONTROLLERS)}",
                             path="simulation.controllers")
