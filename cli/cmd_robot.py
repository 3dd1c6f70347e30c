"""``armplan robot show|urdf``: the robot description as tables, JSON or URDF."""

from __future__ import annotations

import argparse
import math
import sys

from armplan_cli.common import add_robot_arg, print_json


def add_parser(sub) -> None:
    p = sub.add_parser(
        "robot", help="show the robot's DH tables, limits and masses, or write its URDF",
        description="Inspect the robot description.",
        epilog="examples:\n  armplan robot show\n  armplan robot show --json | jq .chains.right\n"
               "  armplan robot urdf -o humanoid.urdf",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    rs = p.add_subparsers(dest="robot_command", metavar="ACTION", required=True)
    s = rs.add_parser("show", help="DH tables (like the paper's Tables I and II), limits, masses",
                      description="The robot's DH rows per segment (Craig's modified DH: a_(i-1), "
                      "alpha_(i-1), d_i, theta_i = offset + q_i), its tool frames, and per joint "
                      "the limits and link masses. --json gives, per chain, the joints, base "
                      "(4x4), rows, tool (4x4) and limits in SI units (angles in rad).",
                      epilog="examples:\n  armplan robot show\n  armplan robot show --json\n"
                             "  armplan robot show --robot my_robot.yaml",
                      formatter_class=argparse.RawDescriptionHelpFormatter)
    add_robot_arg(s)
    s.add_argument("--json", action="store_true", help="machine-readable output")
    s.set_defaults(func=run_show)
    u = rs.add_parser("urdf", help="write the URDF generated from the DH description",
                      description="The URDF that Pinocchio and PyBullet load: one link per DH "
                      "frame, joint origins RotX(alpha) TransX(a) TransZ(d) RotZ(theta), 17 "
                      "significant digits, explicit inertial blocks.",
                      epilog="examples:\n  armplan robot urdf -o humanoid.urdf\n"
                             "  armplan robot urdf | grep '<joint'",
                      formatter_class=argparse.RawDescriptionHelpFormatter)
    add_robot_arg(u)
    u.add_argument("-o", "--output", metavar="FILE", help="output file (default: stdout)")
    u.set_defaults(func=run_urdf)
    c = rs.add_parser(
        "collision-pairs", help="generate the allowed (unchecked) pairs of the robot's shapes",
        description="Classify every pair of the robot's collision shapes as MoveIt's setup "
        "assistant does: 'adjacent' (same body, or bodies joined by a joint, skipping bodies "
        "without shapes), 'always' (in contact in every sampled configuration), 'never' "
        "(farther than 5 cm in every sampled configuration, uniform over the joint limits). "
        "Prints the robot file's collision.allowed_pairs block (paste it under 'collision:') "
        "and, for the pairs that stay checked, their smallest sampled distance.",
        epilog="examples:\n  armplan robot collision-pairs\n"
               "  armplan robot collision-pairs --samples 50000 --seed 1 --json",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    add_robot_arg(c)
    c.add_argument("--samples", type=int, default=20000,
                   help="uniformly sampled configurations (default 20000, at most 1000000)")
    c.add_argument("--seed", type=int, default=0, help="seed of the samples (default 0)")
    c.add_argument("--json", action="store_true", help="machine-readable output")
    c.set_defaults(func=run_collision_pairs)

    h = rs.add_parser("hand", help="what each axis of each hand's frame means on the body",
                      description="The hand (tool) frame of each hand chain: its axes at home, "
                      "the named axes that orientation targets can use (fingers, thumb, palm), "
                      "and a worked example in rpy and quaternion ('fingers forward, palm "
                      "down'). -o draws them on the bone model at home and at that pose.",
                      epilog="examples:\n  armplan robot hand\n"
                             "  armplan robot hand -o hand_frame.png",
                      formatter_class=argparse.RawDescriptionHelpFormatter)
    add_robot_arg(h)
    h.add_argument("-o", "--output", metavar="PNG", help="write the figure here")
    h.add_argument("--json", action="store_true", help="machine-readable output")
    h.set_defaults(func=run_hand)


def chain_json(chain) -> dict:
    return {
        "joints": chain.joint_names,
        "base": chain.base,
        "rows": [{"name": r.name, "a": r.a, "alpha": r.alpha, "d": r.d, "theta": r.theta,
                  "joint": r.joint} for r in chain.rows],
        "tool": chain.tool,
        "tool_frame": chain.tool_name,
        "limits": {r.name: {"lower": r.limits.lower, "upper": r.limits.upper,
                            "velocity": r.limits.velocity, "acceleration": r.limits.acceleration,
                            "jerk": r.limits.jerk, "effort": r.limits.effort}
                   for r in chain.joint_rows},
    }


def _deg(x: float) -> str:
    return f"{math.degrees(x):8.1f}"


def format_tables(robot) -> str:
    lines = [f"robot '{robot.name}' ({robot.nq} joints; modified DH: a_(i-1) [m], "
             "alpha_(i-1) [deg], d_i [m], theta_i [deg] = offset + q_i)", ""]
    for seg in robot.segments:
        lines.append(f"segment {seg.name}" + (f" (after {seg.parent})" if seg.parent else ""))
        lines.append(f"  {'row':18s} {'a_(i-1)':>9s} {'alpha_(i-1)':>11s} {'d_i':>9s} "
                     f"{'theta_i':>14s}")
        for r in seg.rows:
            th = f"q{'+' if r.theta >= 0 else '-'}{abs(math.degrees(r.theta)):.0f}" if r.joint \
                else f"{math.degrees(r.theta):.0f} fixed"
            lines.append(f"  {r.name:18s} {r.a:9.4f} {math.degrees(r.alpha):11.1f} {r.d:9.4f} "
                         f"{th:>14s}")
        if seg.tool is not None:
            x = seg.tool[:3, 3]
            lines.append(f"  tool {seg.tool_name}: xyz = ({x[0]:.4f}, {x[1]:.4f}, {x[2]:.4f}) m "
                         "in the last frame")
        lines.append("")
    lines.append(f"  {'joint':18s} {'lower':>8s} {'upper':>8s} {'vel':>6s} {'acc':>6s} "
                 f"{'jerk':>6s} {'effort':>7s} {'mass':>6s}")
    lines.append(f"  {'':18s} {'[deg]':>8s} {'[deg]':>8s} {'rad/s':>6s} {'rad/s2':>6s} "
                 f"{'rad/s3':>6s} {'[N m]':>7s} {'[kg]':>6s}")
    for r in robot.joint_rows:
        L = r.limits
        m = r.link.mass if r.link else 0.0
        lines.append(f"  {r.name:18s} {_deg(L.lower)} {_deg(L.upper)} {L.velocity:6.2f} "
                     f"{L.acceleration:6.1f} {L.jerk:6.0f} {L.effort:7.1f} {m:6.2f}")
    lines.append("")
    lines.append("chains: " + ", ".join(f"{n} ({robot.chain(n).n})" for n in robot.chain_names))
    return "\n".join(lines)


def run_show(args) -> int:
    from armplan.model.robot import load_robot

    robot = load_robot(args.robot)
    if args.json:
        print_json({"name": robot.name, "joints": robot.joint_names,
                    "chains": {n: chain_json(robot.chain(n)) for n in robot.chain_names},
                    "parameters": {k: {"value": v, "source": s}
                                   for k, (v, s) in robot.parameters.items()}})
    else:
        print(format_tables(robot))
    return 0


def run_urdf(args) -> int:
    from armplan.io.export import check_destination, write_text_atomic
    from armplan.model.robot import load_robot
    from armplan.model.urdf import robot_urdf

    if args.output:
        check_destination(args.output)
    text = robot_urdf(load_robot(args.robot))
    if args.output:
        write_text_atomic(args.output, text)
    else:
        sys.stdout.write(text)
    return 0


def run_collision_pairs(args) -> int:
    from armplan.collision.pairs import allowed_pairs, allowed_yaml
    from armplan.errors import InputError
    from armplan.model.robot import load_robot

    if not 1 <= args.samples <= 1_000_000:
        raise InputError(f"expected 1 to 1000000 samples, got {args.samples}",
                         source="<command line>", path="--samples")
    robot = load_robot(args.robot)
    if not robot.geometry.shapes:
        raise InputError(f"robot '{robot.name}' has no collision shapes (collision.shapes)",
                         source=robot.source, path="collision")
    study = allowed_pairs(robot, samples=args.samples, seed=args.seed)
    if args.json:
        print_json({"generated_by": study.command, "samples": study.samples, "seed": study.seed,
                    "allowed": [{"a": p.a, "b": p.b, "reason": p.reason} for p in study.allowed],
                    "checked": [{"a": a, "b": b, "min_sampled_distance_m": d}
                                for a, b, d in study.checked]})
        return 0
    sys.stdout.write(allowed_yaml(study))
    print(f"# {len(study.checked)} pairs stay checked (smallest sampled distance, m):")
    for a, b, d in study.checked:
        print(f"#   {a:16s} {b:16s} {d:8.4f}")
    return 0


def run_hand(args) -> int:
    from armplan.io.handframe import example_poses, hand_frame_table
    from armplan.model.robot import load_robot

    robot = load_robot(args.robot)
    if args.output:
        from armplan.io.export import check_destination

        dest = check_destination(args.output)
    table = hand_frame_table(robot)
    if args.output:
        import os
        import tempfile

        from armplan.io.handframe import hand_frame_panels
        from armplan.io.plots import plot_hand_frames

        # Drawn aside and renamed into place: an interrupted run leaves the old file.
        fd, tmp = tempfile.mkstemp(suffix=".png", dir=dest.parent)
        os.close(fd)
        try:
            plot_hand_frames(tmp, hand_frame_panels(robot, example_poses(robot)))
            os.chmod(tmp, 0o666 & ~_umask())
            os.replace(tmp, dest)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
    if args.json:
        print_json(table)
        return 0
    print("hand frame = the tool frame at the fingertips, robot base frame x forward, y left, "
          "z up; at home (q = 0: arms hanging, thumbs forward):")
    for side, t in table["hands"].items():
        print(f"  {side} ({t['tool_frame']}):")
        for name, a in t["axes"].items():
            print(f"    {name:8s} = {a['in_hand_frame']:3s} of the hand frame, at home "
                  f"{a['at_home']}")
    print("worked example (" + table["example"]["what"] + "):")
    for side, e in table["example"]["hands"].items():
        print(f"  {side}: rpy_deg {e['rpy_deg']} = quat {e['quat']} (w, x, y, z)")
    if args.output:
        print(f"figure: {args.output}")
    return 0


def _umask() -> int:
    import os

    m = os.umask(0)
    os.umask(m)
    return m
