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

This module runs the stage (:func:`simulate`); the options are in :mod:`armplan.sim.config`,
the PyBullet world in :mod:`armplan.sim.world`, the stepping loops in :mod:`armplan.sim.loops`,
the results and sim.csv in :mod:`armplan.sim.report`, test motions in :mod:`armplan.sim.motions`.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from armplan.errors import InputError
from armplan.model.dynamics import Dynamics
from armplan.model.kinematics import fk_rp
from armplan.model.moving import MovingJoints
from armplan.model.robot import Chain, Robot, default_robot
from armplan.sim.bounds import MAX_STEPS
from armplan.sim.config import SimConfig, Tolerances
from armplan.sim.contacts import ContactWorld
from armplan.sim.control import Controller, Gains, JointModel
from armplan.sim.controllers import CONTROLLERS, EXACT_REFERENCE
from armplan.sim.loops import track, track_fast, tracking_result
from armplan.sim.mismatch import Mismatch
from armplan.sim.report import SimulationReport, TrackingResult
from armplan.sim.world import compact_urdf, pybullet_world
from armplan.timing.trajectory import Trajectory


log = logging.getLogger(__name__)
log.addHandler(logging.NullHandler())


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


def check_trajectory(traj: Trajectory, chain: Chain | MovingJoints) -> None:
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

def build_models(robot: Robot, chain: MovingJoints, mm: Mismatch, locked: dict[str, float],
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
        dyn = Dynamics.from_robot(robot, payload={tn: payload for tn in chain.tool_names}
                                  if payload else None)
    model = JointModel.from_dynamics(dyn, locked)
    if mm.mass_exact:
        plant = model
    else:
        total = payload + mm.payload
        plant_dyn = Dynamics.from_robot(robot, mass_scale=dict(mm.mass_scale),
                                        payload={tn: total for tn in chain.tool_names}
                                        if total else None)
        plant = JointModel.from_dynamics(plant_dyn, locked)
    if mm.friction_scale != 1.0 or mm.extra_viscous or mm.extra_coulomb:
        plant = plant.with_friction(scale=mm.friction_scale, extra_viscous=mm.extra_viscous,
                                    extra_coulomb=mm.extra_coulomb)
    return model, plant, dyn


POSITION_TOL = 1e-6
"""rad: how far a simulated joint may pass its position limit before the run fails."""


def _position_excess(Q: np.ndarray, lower: np.ndarray, upper: np.ndarray, names,
                     t: np.ndarray) -> str | None:
    """The worst excursion of the simulated joints (without PyBullet's joint-limit
    constraints) beyond their position limits, as a failure message, or None."""
    ex = np.maximum(Q - upper, lower - Q)
    ex = np.where(np.isfinite(ex), ex, -np.inf)
    k, j = np.unravel_index(int(np.argmax(ex)), ex.shape)
    if not ex[k, j] > POSITION_TOL:
        return None
    lim = upper[j] if Q[k, j] > upper[j] else lower[j]
    return (f"the simulated {names[j]} passes its position limit {math.degrees(lim):.4g} deg "
            f"by {math.degrees(ex[k, j]):.4g} deg (t = {t[min(k, len(t) - 1)]:.3f} s)")


def _contact_world(spec, joint_names, dt: float):
    """The contact world of ``spec`` for one controller run (see :mod:`armplan.sim.contacts`)."""
    return ContactWorld(spec, joint_names, dt)


def make_controller(name: str, model: JointModel, gains: Gains, cfg: SimConfig) -> Controller:
    """The controller called ``name`` (:data:`armplan.sim.controllers.CONTROLLERS`) with the
    options of ``cfg``."""
    return CONTROLLERS[name].build(model, gains, cfg)


def simulate(traj: Trajectory, robot: Robot | None = None, *, gains: Gains | None = None,
             mismatch: Mismatch | None = None, tolerances: Tolerances | None = None,
             config: SimConfig | None = None, payload: float = 0.0,
             dynamics: Dynamics | None = None, contacts=None) -> SimulationReport:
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

    ``contacts`` (an :class:`armplan.sim.contacts.ContactSpec`): the first controller's run
    (the primary, whose motion is validated) counts the contacts of the collision model's
    checked pairs during the simulation (every ``contacts.every`` steps, in the C or the
    Python loop, :mod:`armplan.sim.contacts`); the figures are its result's ``contacts`` (a
    ContactReport; None for the other runs), and a contact is one of its failures.
    """
    robot = robot or default_robot()
    mm = mismatch or Mismatch()
    tol = tolerances or Tolerances()
    cfg = config or SimConfig()
    if not (math.isfinite(payload) and payload >= 0):
        raise InputError(f"payload must be >= 0 kg, got {payload!r}", path="payload")
    chain = MovingJoints(robot, traj.chain)
    check_trajectory(traj, chain)
    T = float(traj.t[-1] - traj.t[0])
    if T < cfg.dt:
        raise InputError(f"the trajectory lasts {T:.3g} s, less than one simulation step "
                         f"({cfg.dt:g} s): nothing to track", path="t")
    steps = int(math.floor((T + cfg.settle) / cfg.dt)) + 1
    if steps > MAX_STEPS:
        raise InputError(f"{T:.6g} s of trajectory and {cfg.settle:g} s of settling at "
                         f"{cfg.dt:g} s per step make {steps} steps, more than the {MAX_STEPS} "
                         f"of one simulation ({MAX_STEPS * cfg.dt:g} s at this step)", path="t")
    unknown = [j for j in cfg.hold_q if j not in robot.joint_names]
    if unknown:
        raise InputError(f"unknown joint(s) in hold_q: {', '.join(unknown)}")
    hold_q = {j: float(cfg.hold_q.get(j, 0.0)) for j in robot.joint_names
              if j not in chain.joint_names}
    hold = cfg.hold
    locked = hold_q if hold == "locked" else {}
    model, plant, dyn = build_models(robot, chain, mm, locked, payload, dynamics)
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

    covers = chain.hand_chains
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
                cw = (_contact_world(contacts, model.joint_names, cfg.dt)
                      if track_contacts and name == names[0] else None)
                run = track_fast(world, ctrl, plant_, q_d, qd_ref, qdd_d, x0, mm_, cfg.dt,
                                 model_urdf, cw) if cfg.fast_loop else None
                stepper = "python" if run is None else "c"
                if run is None and cw is not None:
                    cw.reset()
                X, TAU, wall, div = run or track(world, ctrl, plant_, q_d, qd_ref, qdd_d, x0,
                                                  mm_, cfg.dt,
                                                  probe=cw.check if cw is not None else None)
                Q = X[:, :n]
                beyond = _position_excess(Q, lower, upper, model.joint_names, t)
                if div or not np.all((Q > lower) & (Q < upper)):
                    # a joint reached a limit: run it again with PyBullet's limit constraints
                    log.info("%s: a joint reached its limit; running with joint limits", name)
                    with pybullet_world(compact_urdf(plant_, robot), model.joint_names,
                                        cfg.dt) as limited:
                        ctrl = make_controller(name, model, gains, cfg)
                        if cw is not None:
                            cw.reset()
                        X, TAU, wall, div = track(limited, ctrl, plant_, q_d, qd_ref, qdd_d,
                                                   x0, mm_, cfg.dt,
                                                   probe=cw.check if cw is not None else None)
                        stepper = "python"
                r = tracking_result(name, ctrl, X, TAU, wall, div, t, q_d, sel, held,
                            hand_of(X[:, :n]), hand_d, tol, tuple(chain.joint_names))
                r.stepper = stepper
                if cw is not None:  # a contact fails the run
                    r.contacts = cw.report
                    cw.close()
                    r.failures.extend(r.contacts.failures)
                    r.passed = r.passed and not r.contacts.failures
                if beyond is not None:  # the plant went past a hard stop: never a pass
                    r.failures.append(beyond)
                    r.passed = False
                out[name] = r
                log.info("%s: rms %.3e rad, hand %.3f mm, %.1fx real time", name,
                         r.rms_error, r.hand_error_max_mm, r.real_time_factor)
        return out

    track_contacts = contacts is not None
    results = run_all(plant, mm, cfg.controllers)
    exact = None
    track_contacts = False  # the exact-model comparison run is not a motion of the robot
    if cfg.compare_exact and not mm.exact:
        exact = run_all(model, Mismatch(seed=mm.seed), (EXACT_REFERENCE,))[EXACT_REFERENCE]
    return SimulationReport(chain=chain.name, dt=cfg.dt, hold=hold, mismatch=mm,
                            tolerances=tol, gains=gains, results=results, exact=exact,
                            payload=payload, observer_time_constant=cfg.observer_time_constant,
                            feedforward_ratio=ff_ratio)
