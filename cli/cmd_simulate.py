"""``armplan simulate TRAJ.csv``: track a planned trajectory in PyBullet and report it.

The trajectory CSV has ``t [s]`` then, per joint of the chain, ``<joint>.q [rad]``,
``<joint>.qd [rad/s]``, ``<joint>.qdd [rad/s^2]`` (``<joint>.tau [N m]`` and ``hand.*``
columns are optional and ignored). A trajectory with every robot joint (a ``hands: both``
plan, or ``--chain both``) is tracked with both hands. Options come from ``--problem FILE``
when the problem
(``armplan.problem.load_problem``: its controller, simulation, mismatch and tolerances),
and from the flags, which override it.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from armplan_cli.common import add_robot_arg, finite_arg, parse_floats, print_json, seed_arg

EPILOG = """examples:
  armplan simulate trajectory.csv --chain right
  armplan simulate trajectory.csv --kp 400 --kv 40 --mass-scale right_wrist_a=1.2,right_hand=1.2 \\
      --compare-exact --tol-hand-mm 5   # 20 % heavier hand: reach fails 5 mm (exit 3)
  armplan simulate trajectory.csv --payload 1.0 --observer 0.002 --out sim.csv
  armplan simulate trajectory.csv --problem problems/reach.yaml --json

Without --problem or --tol-* flags the problem schema's default tolerances apply (rms joint
error 0.01 rad, hand error 10 mm, limit ratio 1.01). The input trajectory is checked against the
robot's (or the problem's) position, velocity, acceleration and torque limits, and the simulated
joints against their position limits: a breach is a FAIL, never a PASS. Joints outside the
chain that move in the CSV are refused; those that stay put are held where the CSV has them.
With --problem, PyBullet contacts between the robot's shapes, the problem's obstacles and its
held object are counted at every step of the first controller's run: a contact is a FAIL.

exit codes: 0 tracked within the tolerances, 1 the --problem file cannot be planned (a waypoint
out of reach), 2 bad input, 3 the trajectory or its tracking failed (limits, tolerances or a
PyBullet contact).
"""


def add_parser(sub) -> None:
    p = sub.add_parser(
        "simulate", help="track a trajectory CSV with computed torque in PyBullet",
        description="Track a trajectory with the paper's computed-torque controller (and a "
                    "PD + gravity baseline) in a PyBullet simulation, with optional model "
                    "mismatch, and report tracking errors, torques and saturation.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("trajectory", metavar="TRAJ.csv", help="trajectory CSV (see above)")
    p.add_argument("--problem", metavar="FILE", help="problem file with the simulation, "
                   "mismatch and tolerance options (flags override it)")
    add_robot_arg(p)
    p.add_argument("--chain", help="chain of the trajectory, or 'both' for every joint with both "
                   "hands (default: from the CSV columns)")
    g = p.add_argument_group("controller")
    g.add_argument("--kp", help="Kp in 1/s^2, one value or one per controlled joint")
    g.add_argument("--kv", help="Kv in 1/s, one value or one per controlled joint")
    g.add_argument("--omega", type=finite_arg, help="natural frequency in rad/s (Kp = omega^2, "
                   "Kv = 2 zeta omega; default 20)")
    g.add_argument("--zeta", type=finite_arg, help="damping ratio (default 1, critically damped)")
    g.add_argument("--ki", help="integral gain in 1/s^3 (default 0: the paper's law)")
    g.add_argument("--observer", type=finite_arg, metavar="T_F",
                   help="disturbance observer filter time constant in s (default off)")
    g.add_argument("--controllers", default=None,
                   help="comma separated: computed_torque,pd_gravity (default both)")
    m = p.add_argument_group("plant mismatch")
    m.add_argument("--payload", type=finite_arg, help="kg in the hand the controller does not know")
    m.add_argument("--known-payload", type=finite_arg,
                   help="kg in the hand that the controller's model includes")
    m.add_argument("--mass-scale", metavar="LINK=F,...",
                   help="scale link masses and inertias in the plant, e.g. right_hand=1.2")
    m.add_argument("--friction-scale", type=finite_arg, help="plant friction / model friction")
    m.add_argument("--extra-viscous", type=finite_arg, help="unmodelled viscous friction, N m s/rad")
    m.add_argument("--extra-coulomb", type=finite_arg, help="unmodelled Coulomb friction, N m")
    m.add_argument("--noise-q", type=finite_arg, help="joint position sensor noise (std), rad")
    m.add_argument("--noise-qd", type=finite_arg, help="joint velocity sensor noise (std), rad/s")
    m.add_argument("--delay", type=int, help="control delay in steps")
    m.add_argument("--seed", type=seed_arg, help="seed of the sensor noise (default 0)")
    s = p.add_argument_group("simulation")
    s.add_argument("--dt", type=finite_arg, help="time step in s (default 0.001)")
    s.add_argument("--hold", choices=("controlled", "locked"),
                   help="joints not in the trajectory: held by the controller (default) or "
                        "welded")
    s.add_argument("--settle", type=finite_arg, help="extra time holding the last point, s")
    s.add_argument("--velocity-reference", choices=("half_step", "sample"),
                   help="desired velocity at t - dt/2 (default, matches PyBullet's "
                        "integrator) or at t")
    s.add_argument("--compare-exact", action="store_true",
                   help="also track on the exact model and report the degradation")
    t = p.add_argument_group("tolerances (the first controller must meet them, else exit 3)")
    t.add_argument("--tol-rms", type=finite_arg, metavar="RAD", help="rms joint error, rad")
    t.add_argument("--tol-max", type=finite_arg, metavar="RAD", help="max joint error, rad")
    t.add_argument("--tol-hand-mm", type=finite_arg, metavar="MM", help="max hand error, mm")
    t.add_argument("--tol-saturation", type=finite_arg, metavar="FRAC",
                   help="max fraction of time with a joint at its torque limit")
    p.add_argument("--out", metavar="CSV", help="write the computed-torque log as sim.csv here")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=run)


# --------------------------------------------------------------------------- trajectory

def read_trajectory_csv(path: str, robot, chain_name: str | None = None):
    """A :class:`armplan.timing.trajectory.Trajectory` from a trajectory CSV (see module doc); the
    chain is the largest whose joints all have columns, unless named."""
    from armplan.errors import InputError
    from armplan.io.trajcsv import check_trajectory_csv
    from armplan.model.moving import BOTH, MovingJoints
    from armplan.timing.trajectory import TimingReport, Trajectory

    from armplan.io.tables import csv_header, read_csv_columns

    header = csv_header(path)
    if chain_name is None:
        chains = sorted((robot.chain(c) for c in robot.chain_names), key=lambda c: -c.n)
        found = [c for c in chains if all(f"{j}.q" in header for j in c.joint_names)]
        if not found:
            raise InputError("no chain's joints found in the columns (expected "
                             "'<joint>.q [rad]' columns); pass --chain", source=path)
        # every robot joint and more than one hand's chain: the 'hands: both' trajectory
        both = all(f"{j}.q" in header for j in robot.joint_names) and \
            len({c.tool_name for c in found}) > 1
        chain_name = BOTH if both else found[0].name
    moving = MovingJoints(robot, chain_name)
    name, joints = moving.name, moving.joint_names
    cols = check_trajectory_csv(path, joints)
    t = cols["t"]
    # joints of the CSV outside the chain: refused if they move, else held where they are
    others = [j for j in robot.joint_names if j not in joints and f"{j}.q" in header]
    held: dict[str, float] = {}
    if others:
        q_other = read_csv_columns(path, [f"{j}.q" for j in others])
        moving = [j for j in others if np.ptp(q_other[f"{j}.q"]) > MOVING_TOL]
        if moving:
            raise InputError(f"joint(s) {', '.join(moving)} move in the trajectory but chain "
                             f"'{name}' does not include them (simulating it would drop their "
                             "motion); use --chain (or a --problem) whose chain covers them",
                             source=path)
        held = {j: float(q_other[f"{j}.q"][0]) for j in others}
    return Trajectory(chain=name, joint_names=joints, t=t - t[0],
                      q=cols["q"], qd=cols["qd"], qdd=cols["qdd"], tau=cols["tau"],
                      method="csv", report=TimingReport.of(source=path, held=held))


MOVING_TOL = 1e-9
"""rad: a joint whose column varies by more moves (and must be simulated)."""


# --------------------------------------------------------------------------- options

def _problem_options(path: str) -> tuple[object, dict]:
    """(robot, options named like this command's flags) from a problem file; ``opts["problem"]``
    is the problem itself (its limits and start configuration)."""
    from armplan.errors import InputError
    from armplan.model.moving import MovingJoints
    from armplan.problem.build import load_problem
    from armplan.sim.controllers import CONTROLLERS

    prob = load_problem(path)
    c, sim, tol = prob.controller, prob.simulation, prob.tolerances
    mm = sim.mismatch
    moving = MovingJoints(prob.robot, prob.chain)
    name = moving.name  # both hands: every joint, the payloads per hand (the largest known)
    known = float(max((prob.payload.get(t, 0.0) for t in moving.tool_names), default=0.0))
    opts = {"chain": name, "dt": sim.dt, "settle": sim.duration_pad,
            "known_payload": known, "payload": mm.payload, "mass_scale": dict(mm.mass_scale),
            "friction_scale": mm.friction_scale, "noise_q": mm.noise_q,
            "delay_steps": mm.delay_steps, "seed": mm.seed,
            "rms_joint_error": tol.rms_joint_error, "hand_error_mm": tol.max_hand_error * 1e3,
            "kp": c.kp, "kv": c.kv, "ki": c.integral, "problem": prob,
            "max_limit_ratio": tol.max_limit_ratio}
    kind = CONTROLLERS[c.kind]  # the problem's controller first, its baseline beside it
    opts.update(controllers=(c.kind, kind.baseline), pd_gains=kind.problem_gains)
    return prob.robot, opts


def _mass_scale(text) -> dict[str, float]:
    from armplan.errors import InputError

    if isinstance(text, dict):
        return {str(k): float(v) for k, v in text.items()}
    out = {}
    for part in str(text).split(","):
        if not part.strip():
            continue
        if "=" not in part:
            raise InputError(f"expected LINK=FACTOR, got '{part}'", source="<command line>",
                             path="--mass-scale")
        k, v = part.split("=", 1)
        out[k.strip()] = float(parse_floats(v, "--mass-scale", 1)[0])
    return out


def _gain(value, what: str):
    if value is None:
        return None
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, (list, tuple, np.ndarray)):
        return np.asarray(value, dtype=finite_arg)
    a = parse_floats(value, what)
    return float(a[0]) if a.shape[0] == 1 else a


def run(args) -> int:
    from armplan.sim.bounds import PAYLOAD_MAX
    from armplan.sim.control import Gains
    from armplan.errors import InputError, ValidationFailed
    from armplan.model.moving import MovingJoints
    from armplan.model.robot import load_robot
    from armplan.sim.config import SimConfig, Tolerances
    from armplan.sim.mismatch import Mismatch
    from armplan.sim.report import write_sim_csv
    from armplan.sim.simulate import simulate

    robot, opts = (None, {})
    if args.problem:
        robot, opts = _problem_options(args.problem)
    flags = {
        "chain": args.chain, "kp": args.kp, "kv": args.kv, "omega": args.omega,
        "zeta": args.zeta, "ki": args.ki, "observer_time_constant": args.observer,
        "payload": args.payload, "known_payload": args.known_payload,
        "mass_scale": args.mass_scale, "friction_scale": args.friction_scale,
        "extra_viscous": args.extra_viscous, "extra_coulomb": args.extra_coulomb,
        "noise_q": args.noise_q, "noise_qd": args.noise_qd, "delay_steps": args.delay,
        "seed": args.seed, "dt": args.dt, "hold": args.hold, "settle": args.settle,
        "velocity_reference": args.velocity_reference, "rms_joint_error": args.tol_rms,
        "max_joint_error": args.tol_max, "hand_error_mm": args.tol_hand_mm,
        "saturation_fraction": args.tol_saturation, "controllers": args.controllers,
    }
    opts.update({k: v for k, v in flags.items() if v is not None})
    if not any(k in opts for k in TOLERANCE_KEYS):  # never "PASS" without a tolerance
        opts.update(DEFAULT_TOLERANCES)
    if args.robot or robot is None:
        robot = load_robot(args.robot)
    if args.out:  # before the simulation, not after it
        from armplan.io.export import check_destination

        check_destination(args.out, option="--out")
    traj = read_trajectory_csv(args.trajectory, robot, opts.get("chain"))
    controllers = opts.get("controllers", ("computed_torque", "pd_gravity"))
    if isinstance(controllers, str):
        controllers = tuple(c.strip() for c in controllers.split(",") if c.strip())
    prob = opts.get("problem")
    hold_q = dict(prob.start) if prob is not None else {}
    hold_q.update(traj.report.extras.get("held", {}))
    with _flag_names(args):
        for k in ("omega", "zeta"):
            if k in opts and not float(opts[k]) > 0:
                raise InputError(f"expected a number > 0, got {opts[k]:g}", path=f"--{k}")
        cfg = SimConfig(dt=float(opts.get("dt", 1e-3)), hold=opts.get("hold", "controlled"),
                        hold_q={j: v for j, v in hold_q.items() if j not in traj.joint_names},
                        settle=float(opts.get("settle", 0.0)), controllers=tuple(controllers),
                        compare_exact=bool(args.compare_exact or opts.get("compare_exact",
                                                                          False)),
                        observer_time_constant=opts.get("observer_time_constant"),
                        velocity_reference=opts.get("velocity_reference", "half_step"),
                        pd_gains=opts.get("pd_gains", "scaled"))
        mm = Mismatch(payload=float(opts.get("payload", 0.0)),
                      mass_scale=_mass_scale(opts.get("mass_scale", {})),
                      friction_scale=float(opts.get("friction_scale", 1.0)),
                      extra_viscous=float(opts.get("extra_viscous", 0.0)),
                      extra_coulomb=float(opts.get("extra_coulomb", 0.0)),
                      noise_q=float(opts.get("noise_q", 0.0)),
                      noise_qd=float(opts.get("noise_qd", 0.0)),
                      delay_steps=int(opts.get("delay_steps", 0)),
                      seed=int(opts.get("seed", 0)))
        tol = Tolerances(**{k: (float(opts[k]) if k in opts else None)
                            for k in TOLERANCE_KEYS})
    # gains over the controller's joints (all robot joints, or the chain's when locked)
    n = robot.nq if cfg.hold == "controlled" else MovingJoints(robot, traj.chain).n
    kp, kv, ki = (_gain(opts.get(k), f"--{k}") for k in ("kp", "kv", "ki"))
    if (kp is None) != (kv is None):
        raise InputError("give both --kp and --kv, or neither (then --omega/--zeta)",
                         source="<command line>", path="--kp")
    ki = 0.0 if ki is None else ki
    if kp is not None:
        gains = Gains.from_values(n, kp, kv, ki)
    else:
        gains = Gains.from_frequency(n, float(opts.get("omega", 20.0)),
                                     float(opts.get("zeta", 1.0)), ki)
    known = float(opts.get("known_payload", 0.0))
    if not (math.isfinite(known) and 0 <= known <= PAYLOAD_MAX):
        raise InputError(f"expected 0 to {PAYLOAD_MAX:g} kg, got {known:g}",
                         source="<command line>", path="--known-payload")
    input_failures = _input_limit_failures(traj, robot, prob, known,
                                           float(opts.get("max_limit_ratio", 1.01)))
    contacts = None
    if prob is not None:  # the problem's shapes and obstacles: PyBullet contacts counted
        from armplan.collision.validate import collision_model, contact_spec

        spec = contact_spec(prob, collision_model(prob))
        names = robot.joint_names
        spec.q_start = np.array([cfg.hold_q.get(n, spec.q_start[i])
                                 for i, n in enumerate(names)], dtype=float)
        contacts = spec
    with _flag_names(args):
        rep = simulate(traj, robot, gains=gains, mismatch=mm, tolerances=tol, config=cfg,
                       payload=known, contacts=contacts)
    rep.input_failures = input_failures
    if args.out:
        write_sim_csv(Path(args.out), rep.primary)
    if args.json:
        print_json(rep.as_dict())
    else:
        print("\n".join(rep.summary_lines()))
        if args.out:
            print(f"wrote {args.out}")
    if not rep.passed:
        raise ValidationFailed("the trajectory or its tracking failed its limits or "
                               "tolerances: " + "; ".join(rep.failures))
    return 0


TOLERANCE_KEYS = ("rms_joint_error", "max_joint_error", "hand_error_mm", "saturation_fraction")
DEFAULT_TOLERANCES = {"rms_joint_error": 0.01, "hand_error_mm": 10.0}
"""The problem schema's defaults (tolerances.rms_joint_error_rad, max_hand_error_mm), used when
neither --problem nor a --tol-* flag gives one."""

FLAGS = {"simulation.dt": "--dt", "simulation.settle": "--settle", "simulation.hold": "--hold",
         "simulation.controllers": "--controllers",
         "simulation.observer_time_constant": "--observer",
         "simulation.velocity_reference": "--velocity-reference",
         "mismatch.payload": "--payload", "mismatch.friction_scale": "--friction-scale",
         "mismatch.extra_viscous": "--extra-viscous",
         "mismatch.extra_coulomb": "--extra-coulomb", "mismatch.noise_q": "--noise-q",
         "mismatch.noise_qd": "--noise-qd", "mismatch.delay_steps": "--delay",
         "mismatch.mass_scale": "--mass-scale", "tolerances.rms_joint_error": "--tol-rms",
         "tolerances.max_joint_error": "--tol-max", "tolerances.hand_error_mm": "--tol-hand-mm",
         "tolerances.saturation_fraction": "--tol-saturation", "t": None, "gains": "--kp"}
"""The library's names of the simulation settings -> this command's flags (the rules are
armplan.sim.bounds / armplan.sim.config, shared with the problem file's keys)."""


class _flag_names:
    """Re-raise the simulation settings' InputErrors in the command line's words."""

    def __init__(self, args) -> None:
        self.args = args

    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb):
        from armplan.errors import InputError

        if kind is None or not issubclass(kind, InputError) or exc.source:
            return False
        if exc.path == "t" or (exc.path or "").startswith("--"):
            source, path = (self.args.trajectory, "t") if exc.path == "t" else \
                ("<command line>", exc.path)
        else:
            flag = FLAGS.get(exc.path or "", exc.path)
            source = self.args.problem if self.args.problem and not _flag_given(
                self.args, flag) else "<command line>"
            path = flag if source == "<command line>" else exc.path
        raise InputError(exc.message, source=source, path=path) from None


def _flag_given(args, flag: str | None) -> bool:
    if not flag:
        return False
    return getattr(args, flag.lstrip("-").replace("-", "_"), None) is not None


def _input_limit_failures(traj, robot, prob, known_payload: float, max_ratio: float
                          ) -> list[str]:
    """The trajectory's breaches of the limits (the problem's, scaled, or the robot's)."""
    from armplan.model.dynamics import Dynamics
    from armplan.model.moving import MovingJoints
    from armplan.sim.inputcheck import limit_failures

    if prob is not None:
        from armplan.pipeline import timing_limits

        table = {}
        covered = [j for j in traj.joint_names]
        try:
            _, table = timing_limits(prob, tuple(covered))
        except KeyError:  # the CSV's chain differs from the problem's
            table = {}
    else:
        table = {}
    for r in robot.joint_rows:
        if r.name in traj.joint_names and r.name not in table:
            L = r.limits
            table[r.name] = {"lower": L.lower, "upper": L.upper, "velocity": L.velocity,
                             "acceleration": L.acceleration, "effort": L.effort}
    tools = MovingJoints(robot, traj.chain).tool_names
    dyn = Dynamics.from_robot(robot, payload={t: known_payload for t in tools}
                              if known_payload else None)
    return limit_failures(traj, dyn, table, max_ratio)
