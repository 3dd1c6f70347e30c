"""The tracking controllers behind one signature, each with its declared capabilities.

:data:`CONTROLLERS` maps a controller's name (the problem file's ``controller.kind``, ``armplan
simulate --controllers``) to a :class:`ControllerKind`: ``build(model, gains, config) ->
Controller`` and what it declares, so that the pipeline, the problem file and the command line
ask a controller what it does instead of testing its name (as
:data:`armplan.timing.methods.TIMING_METHODS` does for the timing methods). Light to import:
the control laws (:mod:`armplan.sim.control`, which loads Pinocchio, heavy) are imported when
one is built.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Literal

if TYPE_CHECKING:  # annotations only: reading a problem file must not load Pinocchio
    from armplan.sim.config import SimConfig
    from armplan.sim.control import Controller, Gains, JointModel

Builder = Callable[["JointModel", "Gains", "SimConfig"], "Controller"]


@dataclass(frozen=True)
class ControllerKind:
    """A controller and what it declares.

    model_based: it feeds forward the model's inverse dynamics M(q) qdd_d + h(q, qd) of the
      desired motion (on the exact model the error then decays by the gains alone);
    compensates_gravity: it applies the model's gravity torque g(q) (so it holds a still pose
      without steady error on the exact model);
    modal_gains: its gains can be given as ``natural_frequency`` (rad/s) and ``damping_ratio``
      (Kp = wn^2 in 1/s^2, Kv = 2 zeta wn in 1/s, scaled by the model's inertia);
    default_gains: (kp, kv) when the problem file gives none (computed torque: wn 20 rad/s,
      zeta 1; PD + gravity: joint gains in N m/rad, N m s/rad);
    problem_gains: how a problem file's kp/kv are read (:attr:`SimConfig.pd_gains`):
      "scaled" (per unit of inertia) or "joint" (N m/rad);
    uses_observer: ``SimConfig.observer_time_constant`` applies to it;
    baseline: the controller ``armplan plan`` runs beside it for comparison;
    c_loop: the C stepping loop (armplan.sim._fastsim, :func:`armplan.sim.loops.track_fast`)
      implements its law, so ``SimConfig.fast_loop`` steps it in C where the world allows;
    lean_loop: the Python loop written out for its law (:func:`armplan.sim.loops.track` with
      exact measurements: ``"computed_torque"`` or ``"pd_gravity"``), None: the general loop
      through ``Controller.command``.
    """

    name: str
    build: Builder
    model_based: bool
    compensates_gravity: bool
    modal_gains: bool
    default_gains: tuple[float, float]
    problem_gains: Literal["scaled", "joint"]
    uses_observer: bool
    baseline: str
    c_loop: bool = False
    lean_loop: Literal["computed_torque", "pd_gravity"] | None = None


# The control laws are imported inside the builders: armplan.sim.control loads Pinocchio.

def _computed_torque(model, gains, cfg) -> Controller:
    from armplan.sim.control import ComputedTorque  # heavy: pinocchio (armplan.sim.control)

    return ComputedTorque(model, gains, observer_time_constant=cfg.observer_time_constant)


def _pd_gravity(model, gains, cfg) -> Controller:
    from armplan.sim.control import PDGravity  # heavy: pinocchio (armplan.sim.control)

    return PDGravity(model, gains, joint_space=cfg.pd_gains == "joint")


CONTROLLERS: dict[str, ControllerKind] = {c.name: c for c in (
    ControllerKind("computed_torque", _computed_torque, model_based=True,
                   compensates_gravity=True, modal_gains=True, default_gains=(400.0, 40.0),
                   problem_gains="scaled", uses_observer=True, baseline="pd_gravity",
                   c_loop=True, lean_loop="computed_torque"),
    ControllerKind("pd_gravity", _pd_gravity, model_based=False, compensates_gravity=True,
                   modal_gains=False, default_gains=(100.0, 10.0), problem_gains="joint",
                   uses_observer=False, baseline="computed_torque", c_loop=False,
                   lean_loop="pd_gravity"),
)}

EXACT_REFERENCE = "computed_torque"
"""The controller run on the exact model when ``SimConfig.compare_exact`` asks for the
degradation a model mismatch causes."""
