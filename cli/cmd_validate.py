"""``armplan validate FILE [--json]``: check a problem file without planning."""

from __future__ import annotations

import argparse
import json
import sys

from armplan.errors import ArmplanError

EXAMPLES = """examples:
  armplan validate problems/reach.yaml
  armplan validate problems/both_arms.yaml --json | jq .waypoints

exit codes: 0 valid, 1 well-formed but infeasible (a waypoint out of reach or inside an
            obstacle or the body, an axis target a 5-joint arm cannot meet),
            2 bad input (the message names file:line key.path and what was expected)"""


def add_parser(sub) -> None:
    p = sub.add_parser(
        "validate", help="check a problem file (syntax, types, units, names, reach) without "
                         "planning",
        description="Load a problem file, validate every key against the schema (see "
                    "'armplan schema') and run the cheap semantic checks: the robot and "
                    "chain exist, start joints exist and lie within their limits, limits are "
                    "positive and in the expected units, waypoints are not duplicated, lie "
                    "within the arm's reach and do not put the hand inside an obstacle or the "
                    "body, and axis targets on a 5-joint arm are geometrically possible. "
                    "Nothing is planned and nothing is written.",
        epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("file", metavar="FILE", help="problem YAML file")
    p.add_argument("--json", action="store_true",
                   help="print a JSON summary (or, on failure, the error) on stdout")
    p.set_defaults(func=run)


def summary(problem) -> dict:
    """A JSON-able summary of a validated problem (SI units)."""
    return {
        "ok": True, "file": problem.source, "name": problem.name,
        "robot": problem.robot.name, "chain": problem.chain,
        "joints": list(problem.joint_names),
        "waypoints": {t.chain: len(t.waypoints) for t in problem.targets},
        "segments": {t.chain: [w.segment for w in t.waypoints] for t in problem.targets},
        "timing": problem.timing.method, "controller": problem.controller.kind,
        "simulation": problem.simulation.enabled, "seed": problem.seed,
    }


def _refuse_axis_targets(problem) -> None:
    """UnreachableError for an axis target the chain can never meet (closed form, joint limits
    aside), naming the waypoint's key and the nearest reachable direction."""
    if not any(getattr(w, "axis", None) is not None for t in problem.targets
               for w in t.waypoints):
        return  # (the IK modules are imported only when there is an axis target)
    from armplan.errors import UnreachableError
    from armplan.ik.axis import refused_axis_target

    for t in problem.targets:
        chain = problem.robot.chain(t.chain)
        for w in t.waypoints:
            if getattr(w, "axis", None) is None:
                continue
            why = refused_axis_target(chain, w.position, w.axis, w.direction)
            if why:
                raise UnreachableError(f"{w.where}.orientation.{w.axis}: {why}")


def run(args) -> int:
    from armplan.problem.build import load_problem

    try:
        problem = load_problem(args.file)
        # heavy: coal and Pinocchio (~0.1 s), imported once the file has parsed
        from armplan.collision.validate import collision_model, refuse_colliding_waypoints

        refuse_colliding_waypoints(problem, collision_model(problem))
        _refuse_axis_targets(problem)
    except ArmplanError as exc:
        if args.json:
            json.dump({"ok": False, "file": args.file, "exit_code": exc.exit_code,
                       "error": str(exc), "line": getattr(exc, "line", None),
                       "path": getattr(exc, "path", None)}, sys.stdout)
            sys.stdout.write("\n")
        raise
    info = summary(problem)
    if args.json:
        json.dump(info, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    counts = ", ".join(f"{n} waypoint{'s' if n != 1 else ''} ({c})"
                       for c, n in info["waypoints"].items())
    print(f"{problem.source}: ok: problem '{problem.name}', robot '{problem.robot.name}', "
          f"{len(problem.joint_names)} joints, {counts}, timing {problem.timing.method}"
          + ("" if problem.timing.named else " (the default)"))
    return 0
