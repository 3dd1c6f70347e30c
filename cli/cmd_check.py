"""``armplan check TRAJ.csv --problem FILE``: limits and clearance of any trajectory CSV."""

from __future__ import annotations

import argparse

from armplan_cli.common import print_json

HELP = """\
Check a trajectory CSV (armplan's columns: t [s], per joint <joint>.q [rad], .qd [rad/s],
.qdd [rad/s^2], .tau [N m]; other columns are ignored) against a problem file, as
'armplan plan' checks its own trajectories: every sample against the joint position,
velocity, acceleration, torque (and, unless the problem times with toppra, jerk) limits of
the problem, and the clearance of every checked pair of shapes (the robot's own, the
problem's obstacles and held object) against the problem's margin, with a bound on how far
any shape moves between two samples. Joints the problem does not move are held at its start.
Nothing is written. A trajectory from another tool can be checked this way.
"""

EPILOG = """\
exit codes:
  0  every limit and the clearance margin hold
  2  bad input (problem file, CSV columns, non-numbers, time not increasing)
  3  a limit or the clearance margin is violated (the report says where)

examples:
  armplan check results/reach/trajectory.csv --problem problems/reach.yaml
  armplan check other_tool.csv --problem problems/pick_place.yaml --json
"""


def add_parser(sub) -> None:
    p = sub.add_parser("check", help="check a trajectory CSV's limits and clearance against a "
                                     "problem file", description=HELP, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("trajectory", metavar="TRAJ.csv", help="trajectory CSV (armplan's columns)")
    p.add_argument("--problem", required=True, metavar="FILE",
                   help="problem file: robot, chain, start, limits, obstacles, margin")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=run)


def check_csv(trajectory: str, problem_file: str) -> dict:
    """The report of ``armplan check`` as a dict (passed, failures, figures)."""
    from armplan.collision.validate import check_planned
    from armplan.failures import limit_failures, messages
    from armplan.model.moving import MovingJoints
    from armplan.model.dynamics import Dynamics
    from armplan.pipeline import position_limit_excess, timing_limits
    from armplan.problem.build import load_problem
    from armplan.timing import check_trajectory
    from armplan.timing.methods import TIMING_METHODS
    from armplan_cli.cmd_simulate import read_trajectory_csv

    problem = load_problem(problem_file)
    robot = problem.robot
    traj = read_trajectory_csv(trajectory, robot, problem.chain)
    moving = MovingJoints(robot, traj.chain)
    dyn = Dynamics.from_robot(robot, payload=problem.payload or None)
    limits, table = timing_limits(problem, traj.joint_names)
    rep = check_trajectory(traj, dyn, moving, limits)
    ratios = {k: float(rep.max(k)) for k in ("velocity", "acceleration", "jerk", "effort")}
    failures = []
    over = position_limit_excess(traj, table)
    if over:
        failures.append(over)
    checked = ("velocity", "acceleration", "effort") + (
        ("jerk",) if TIMING_METHODS[problem.timing.method].limits_jerk else ())
    tol = problem.tolerances.max_limit_ratio
    failures += limit_failures(ratios, checked, tol)
    clearance, col_fail = check_planned(problem, None, traj)
    failures += col_fail
    return {"trajectory": trajectory, "problem": problem_file, "chain": traj.chain,
            "joints": list(traj.joint_names), "samples": int(traj.t.shape[0]),
            "duration_s": traj.duration, "max_limit_ratio": ratios,
            "limits_checked": list(checked), "limit_tolerance": tol,
            "collision": clearance.as_dict(), "passed": not failures,
            "failures": messages(failures)}


def run(args) -> int:
    r = check_csv(args.trajectory, args.problem)
    if args.json:
        print_json(r)
    else:
        c = r["collision"]
        lines = [f"check {r['trajectory']} against {r['problem']}: chain {r['chain']}, "
                 f"{r['samples']} samples, {r['duration_s']:.3f} s",
                 "  max |x| / limit " + ", ".join(f"{k} {r['max_limit_ratio'][k]:.4f}"
                                                  for k in r["limits_checked"])
                 + f" (tolerance {r['limit_tolerance']})"]
        if c["min_clearance_m"] is not None:
            lines.append(f"  clearance       min {1e3 * c['min_clearance_m']:.1f} mm "
                         f"({c['min_pair']}, t = {c['min_time_s']:.3f} s; margin "
                         f"{1e3 * c['margin_m']:g} mm), {c['pairs_checked']} pairs x "
                         f"{c['samples_checked']} samples, <= "
                         f"{1e3 * c['max_motion_between_samples_m']:.2f} mm between samples")
        lines.append("  verdict         " + ("PASS" if r["passed"] else
                                             "FAIL: " + "; ".join(r["failures"])))
        print("\n".join(lines))
    return 0 if r["passed"] else 3
