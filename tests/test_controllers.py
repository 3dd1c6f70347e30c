"""Every registered controller (armplan.sim.controllers.CONTROLLERS) is built through the one
signature and tracks in PyBullet as it declares: gravity compensation holds a still pose,
a model-based law tracks a move on the exact model to EXACT_RMS (and one that is not does
not), the observer option reaches the laws that use it, and a problem file's defaults are the
declared gains."""

from __future__ import annotations

import typing

import numpy as np
import pytest

from armplan.problem.build import parse_problem
from armplan.problem.schema import ControllerSpec
from armplan.problem.types import ControllerOptions
from armplan.sim.config import SimConfig
from armplan.sim.control import Gains, JointModel
from armplan.sim.controllers import CONTROLLERS, EXACT_REFERENCE
from armplan.sim.motions import quintic_trajectory
from armplan.sim.simulate import make_controller, simulate
from armplan.timing.trajectory import Trajectory

Q0 = np.array([0.0, 0.0, -0.3, -0.2, 0.2, -0.5, 0.0])
Q1 = np.array([0.2, 0.1, -0.8, -0.4, 0.5, -1.0, 0.4])
HOLD_TOL = 1e-4   # rad: drift of a still pose held with gravity compensation (exact model;
                  # measured 4e-5 for PD + gravity, 1e-8 for computed torque)
EXACT_RMS = 1e-5  # rad: a model-based law on the exact model over a 0.6 s move (measured ~1e-7)


def test_registry_names_are_the_problem_files_choices():
    choices = set(typing.get_args(ControllerSpec.model_fields["kind"].annotation))
    kinds = set(typing.get_args(typing.get_type_hints(ControllerOptions)["kind"]))
    assert set(CONTROLLERS) == choices == kinds
    assert all(c.name == name and c.baseline in CONTROLLERS and c.baseline != name
               for name, c in CONTROLLERS.items())
    assert EXACT_REFERENCE in CONTROLLERS and CONTROLLERS[EXACT_REFERENCE].model_based


def _sag(dyn, robot, chain, q, kp: float) -> float:
    """rad: the largest steady error a law without gravity compensation would leave holding
    ``q``, |g_i(q)| / (Kp M_ii(q)) (the gains scaled by the inertia, as ``pd_gains="scaled"``)."""
    m = JointModel.from_dynamics(dyn)
    full = np.zeros(robot.nq)
    full[[m.joint_names.index(j) for j in chain.joint_names]] = q
    z = np.zeros(robot.nq)
    g = m.rnea(full, z, z)
    return float(np.max(np.abs(g) / (kp * np.diag(m.mass_matrix(full)))))


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_every_controller_does_what_it_declares(robot, dyn, name):
    kind = CONTROLLERS[name]
    chain = robot.chain("right")
    # the same nominal bandwidth for every law (omega 20 rad/s, gains scaled by the inertia),
    # as armplan plan runs a baseline beside the problem's controller
    gains = Gains.from_frequency(robot.nq)
    cfg = SimConfig(controllers=(name,), pd_gains="scaled")
    # a still pose, started on it at rest
    n = 301
    Q = np.repeat(Q1[None], n, axis=0)
    still = Trajectory(chain.name, tuple(chain.joint_names), np.arange(n) * 1e-3, Q,
                       np.zeros_like(Q), np.zeros_like(Q))
    held = simulate(still, robot, gains=gains, config=cfg, dynamics=dyn).primary
    assert held.controller == name and not held.diverged
    assert _sag(dyn, robot, chain, Q1, 400.0) > 100 * HOLD_TOL  # the check can fail
    if kind.compensates_gravity:
        assert held.max_error < HOLD_TOL, held.max_error
    # a move, on the exact model
    move = quintic_trajectory(dyn, chain, Q0, Q1, 0.6)
    r = simulate(move, robot, gains=gains, config=cfg, dynamics=dyn).primary
    assert not r.diverged
    assert (r.rms_error < EXACT_RMS) == kind.model_based, (name, r.rms_error)
    # the observer option reaches the laws that declare it
    ctrl = make_controller(name, JointModel.from_dynamics(dyn), gains,
                           SimConfig(observer_time_constant=0.01))
    assert (getattr(ctrl, "observer_time_constant", None) == 0.01) == kind.uses_observer


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_a_problem_files_default_gains_are_the_declared_ones(name):
    kind = CONTROLLERS[name]
    doc = {"name": "g", "chain": "right", "controller": {"kind": name},
           "waypoints": [{"position": [0.40, -0.25, 1.05]}]}
    c = parse_problem(doc).controller
    assert (c.kp, c.kv) == kind.default_gains
    if not kind.modal_gains:
        from armplan.errors import InputError

        with pytest.raises(InputError, match="natural_frequency"):
            parse_problem({**doc, "controller": {"kind": name, "natural_frequency": 10.0,
                                                  "damping_ratio": 1.0}})


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_the_stepping_loop_is_the_declared_one(robot, dyn, name):
    """armplan.sim.loops picks the C loop and the written-out Python loops by what the
    registry declares (c_loop, lean_loop), not by the controller's class."""
    from armplan.sim.loops import c_loop_available, controller_kind

    kind = CONTROLLERS[name]
    ctrl = make_controller(name, JointModel.from_dynamics(dyn), Gains.from_frequency(robot.nq),
                           SimConfig())
    assert controller_kind(ctrl) is kind
    assert kind.lean_loop in (None, "computed_torque", "pd_gravity")
    move = quintic_trajectory(dyn, robot.chain("right"), Q0, Q1, 0.1)
    for fast in (True, False):
        r = simulate(move, robot, config=SimConfig(controllers=(name,), fast_loop=fast),
                     dynamics=dyn).primary
        assert r.stepper == ("c" if fast and kind.c_loop and c_loop_available() else "python")
